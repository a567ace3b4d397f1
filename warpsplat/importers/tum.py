"""TUM RGB-D folders (https://cvg.cit.tum.de/data/datasets/rgbd-dataset/file_formats)::

    rgb.txt          "timestamp filename" per line ('#' comments): colour PNGs
    depth.txt        optional, the same for 16-bit depth PNGs (value / 5000 = metres, 0 = no value)
    groundtruth.txt  "timestamp tx ty tz qx qy qz qw": the colour camera's optical centre in the world
                     (the motion-capture frame, z up), OpenCV camera axes

Colour, depth and ground truth are associated by nearest stamps as TUM's associate.py does (closest
pairs first, each stamp once, at most ``--max-time-diff`` apart); colour frames without a partner are
left out. The intrinsics come from ``--tum-camera fr1|fr2|fr3|ros-default`` or ``--fx --fy --cx --cy``;
a camera with lens distortion (fr1, fr2, ``--distortion``) is undistorted (colour bilinear, depth
nearest) to the same K. There is no right camera.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from ..camera import intrinsics_from_opencv
from ..constants import TUM_CAMERAS
from .poses import associate, check_sorted, pose_matrix
from .recording import FrameImages, Recording

RGB_FILE, DEPTH_FILE, GROUNDTRUTH_FILE = "rgb.txt", "depth.txt", "groundtruth.txt"


def read_list(path: Path, columns: int) -> tuple[np.ndarray, list[list[str]]]:
    """Stamps (increasing) and the other columns of a TUM list file.  # [N], N x (columns - 1)"""
    if not path.is_file():
        raise ValueError(f"{path}: missing file")
    stamps, rows = [], []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        words = line.replace(",", " ").split()
        if not words or words[0].startswith("#"):
            continue
        try:
            t = float(words[0])
        except ValueError:
            t = None
        if t is None or len(words) != columns:
            raise ValueError(f"{path}:{n}: expected {columns} columns (timestamp first), got {line.strip()[:60]!r}")
        if stamps and t <= stamps[-1]:
            raise ValueError(f"{path}:{n}: timestamps are not sorted: {t:.6f} s follows {stamps[-1]:.6f} s")
        stamps.append(t)
        rows.append(words[1:])
    if not stamps:
        raise ValueError(f"{path}: holds no entry")
    return check_sorted(stamps, str(path)), rows


def camera(args) -> tuple[np.ndarray, np.ndarray]:
    """(K in TUM's convention [3, 3], distortion [5]) from --tum-camera or --fx --fy --cx --cy."""
    manual = [args.fx, args.fy, args.cx, args.cy]
    if args.tum_camera and any(v is not None for v in manual):
        raise ValueError("--tum-camera: give it or --fx --fy --cx --cy, not both")
    if args.tum_camera:
        if args.distortion:
            raise ValueError(f"--distortion: only with --fx --fy --cx --cy (--tum-camera {args.tum_camera} has its own)")
        (fx, fy, cx, cy), dist = TUM_CAMERAS[args.tum_camera]
    elif all(v is not None for v in manual):
        fx, fy, cx, cy = manual
        dist = (0.0,) * 5
        if args.distortion:
            try:
                dist = tuple(float(v) for v in args.distortion.split(","))
            except ValueError:
                dist = ()
            if len(dist) != 5:
                raise ValueError(f"--distortion: expected K1,K2,P1,P2,K3, got {args.distortion!r}")
    else:
        raise ValueError("--tum-camera: give the camera (fr1, fr2, fr3 or ros-default) or all of --fx --fy --cx --cy")
    if not (fx > 0 and fy > 0):
        raise ValueError(f"--fx/--fy: focal lengths must be positive, got {fx}, {fy}")
    return np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1]], dtype=np.float64), np.array(dist, dtype=np.float64)


def _read(path: Path, flags) -> np.ndarray:
    image = cv2.imread(str(path), flags)
    if image is None:
        raise ValueError(f"{path}: missing or cannot be decoded as an image")
    return image


def open_recording(source: Path, args) -> Recording:
    if not source.is_dir():
        raise ValueError(f"{source}: not a folder (a TUM RGB-D folder holds rgb.txt and groundtruth.txt)")
    K, dist = camera(args)
    if not args.max_time_diff > 0:
        raise ValueError(f"--max-time-diff: must be positive, got {args.max_time_diff}")
    if not args.depth_scale > 0:
        raise ValueError(f"--depth-scale: must be positive, got {args.depth_scale}")
    rgb_t, rgb_rows = read_list(source / RGB_FILE, 2)
    gt_t, gt_rows = read_list(source / GROUNDTRUTH_FILE, 8)
    has_depth = (source / DEPTH_FILE).is_file()
    frames = {i: [rgb_rows[i][0], None] for i in range(len(rgb_t))}
    if has_depth:
        depth_t, depth_rows = read_list(source / DEPTH_FILE, 2)
        pairs = associate(rgb_t, depth_t, args.max_time_diff)
        frames = {i: [rgb_rows[i][0], depth_rows[j][0]] for i, j in pairs}
    gt_of = dict(associate(rgb_t, gt_t, args.max_time_diff))
    kept = [i for i in sorted(frames) if i in gt_of]
    if not kept:
        raise ValueError(f"{source / RGB_FILE}: no colour frame has {'depth and ' if has_depth else ''}ground truth "
                         f"within --max-time-diff {args.max_time_diff:g} s")
    c2w = np.stack([pose_matrix([float(v) for v in gt_rows[gt_of[i]][:3]], [float(v) for v in gt_rows[gt_of[i]][3:]],
                                f"{source / GROUNDTRUTH_FILE}: stamp {gt_t[gt_of[i]]:.6f}") for i in kept])
    first = _read(source / frames[kept[0]][0], cv2.IMREAD_COLOR)
    size = (first.shape[1], first.shape[0])
    maps = None
    if np.any(dist != 0):
        maps = cv2.initUndistortRectifyMap(K, dist, None, K, size, cv2.CV_32FC1)

    def read(indices):
        for n in indices:
            rgb_name, depth_name = frames[kept[n]]
            bgr = _read(source / rgb_name, cv2.IMREAD_COLOR)
            depth = None
            if depth_name is not None:
                raw = _read(source / depth_name, cv2.IMREAD_UNCHANGED)
                if raw.dtype != np.uint16 or raw.ndim != 2:
                    raise ValueError(f"{source / depth_name}: depth must be a 16-bit single-channel PNG, got "
                                     f"{raw.dtype} {raw.shape}")
                depth = raw.astype(np.float32) / np.float32(args.depth_scale)
            if maps is not None and bgr.shape[:2] == (size[1], size[0]):
                bgr = cv2.remap(bgr, *maps, cv2.INTER_LINEAR)
                if depth is not None and depth.shape == (size[1], size[0]):
                    depth = cv2.remap(depth, *maps, cv2.INTER_NEAREST)
            yield FrameImages(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), depth=depth,
                              where=f"{source / rgb_name}" + (f" / {source / depth_name}" if depth_name else ""))

    return Recording(K=intrinsics_from_opencv(K).numpy(), size=size, stamps=rgb_t[kept], c2w=c2w, read=read,
                     has_depth=has_depth, world="TUM's motion-capture frame (z up)",
                     where=[f"{source / GROUNDTRUTH_FILE}: stamp {gt_t[gt_of[i]]:.6f}" for i in kept],
                     facts={"frames_in_source": len(rgb_t), "frames_associated": len(kept),
                            "camera": args.tum_camera or "options", "distortion": dist.tolist(),
                            "undistorted": maps is not None})
