"""KITTI-style stereo folders (KITTI odometry's ``sequences/NN/`` layout, also used by planetary-analogue
sets)::

    image_2/NNNNNN.png image_3/NNNNNN.png   rectified colour pair (or image_0/ image_1/, grey)
    calib.txt                               lines "P0: 12 numbers" .. "P3: ...", the rectified 3x4 projections
    times.txt                               optional: one timestamp (s) per frame (else 10 Hz)
    poses.txt (or --poses FILE)             12 numbers a line: the 3x4 camera-to-world pose of camera 0

Conventions, and how they become ours: KITTI's poses are of camera 0 in a world frame that is camera 0's
first pose, with OpenCV axes (x right, y down, z forward). The left camera (2 or 0) sits at
``-inv(K) P[:, 3]`` in camera 0's frame (its P's fourth column), so its pose is camera 0's moved by
that; the world is then turned to ours (z up) by :data:`warpsplat.camera.Z_UP_FROM_OPENCV`
(x stays, forward becomes north, down becomes -z). Intrinsics are P's left 3x3 with pixel centres moved
to ours (+0.5); the baseline is ``(P_left[0, 3] - P_right[0, 3]) / fx``.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from ..camera import Z_UP_FROM_OPENCV, intrinsics_from_opencv
from ..constants import KITTI_FRAME_RATE
from .options import CAMERA_PAIRS
from .poses import check_rigid_pose, check_sorted
from .recording import FrameImages, Recording

CALIB_FILE, TIMES_FILE, POSES_FILE = "calib.txt", "times.txt", "poses.txt"


def read_calib(path: Path) -> dict[str, np.ndarray]:
    """``{"P0": [3, 4], ...}`` from a KITTI calib.txt (other lines, e.g. Tr, are kept too)."""
    if not path.is_file():
        raise ValueError(f"{path}: missing file (KITTI calibration, lines P0: .. P3:)")
    out = {}
    for n, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        key, sep, rest = line.partition(":")
        try:
            values = np.array([float(v) for v in rest.split()], dtype=np.float64)
        except ValueError:
            raise ValueError(f"{path}:{n}: not 'NAME: numbers': {line.strip()[:60]!r}") from None
        if not sep or not np.isfinite(values).all():
            raise ValueError(f"{path}:{n}: not 'NAME: numbers': {line.strip()[:60]!r}")
        if key.strip().startswith("P") and values.size != 12:
            raise ValueError(f"{path}:{n}: {key.strip()} needs 12 numbers, has {values.size}")
        out[key.strip()] = values.reshape(3, 4) if values.size == 12 else values
    return out


def read_poses(path: Path) -> np.ndarray:
    """Camera-to-world poses, 12 numbers a line (a 3x4 matrix row by row), each checked rigid.  # [N, 4, 4]"""
    if not path.is_file():
        raise ValueError(f"{path}: missing poses file (12 numbers a line; give it with --poses FILE)")
    poses = []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            values = np.array([float(v) for v in line.split()], dtype=np.float64)
        except ValueError:
            values = np.zeros(0)
        if values.size != 12:
            raise ValueError(f"{path}:{n}: a pose needs 12 numbers, got {line.strip()[:60]!r}")
        T = np.eye(4)
        T[:3] = values.reshape(3, 4)
        poses.append(check_rigid_pose(T, f"{path}:{n}"))
    if not poses:
        raise ValueError(f"{path}: holds no pose")
    return np.stack(poses)


def _default_poses(source: Path) -> Path:
    here = source / POSES_FILE
    kitti = source.parent.parent / "poses" / f"{source.name}.txt"  # dataset/sequences/NN -> dataset/poses/NN.txt
    return here if here.is_file() or not kitti.is_file() else kitti


def _read_rgb(path: Path) -> np.ndarray:
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise ValueError(f"{path}: cannot be decoded as an image")
    if image.dtype != np.uint8:
        raise ValueError(f"{path}: must be 8-bit, got {image.dtype}")
    if image.ndim == 2:
        return cv2.cvtColor(image, cv2.COLOR_GRAY2RGB)
    return cv2.cvtColor(image, cv2.COLOR_BGRA2RGB if image.shape[2] == 4 else cv2.COLOR_BGR2RGB)


def open_recording(source: Path, args) -> Recording:
    if not source.is_dir():
        raise ValueError(f"{source}: not a folder (a KITTI-style folder holds image_2/, image_3/ and calib.txt)")
    pair = args.cameras or ("colour" if (source / "image_2").is_dir() else "grey")
    left_dir, right_dir = (source / d for d in CAMERA_PAIRS[pair])
    for d in (left_dir, right_dir):
        if not d.is_dir():
            raise ValueError(f"{d}: missing folder ({pair} pair: {', '.join(CAMERA_PAIRS[pair])})")
    names = sorted(p.name for p in left_dir.glob("*.png"))
    if not names:
        raise ValueError(f"{left_dir}: holds no .png image")
    missing = [n for n in names if not (right_dir / n).is_file()]
    if missing:
        raise ValueError(f"{right_dir / missing[0]}: missing file (the right image of {left_dir / missing[0]})")
    calib_path = source / CALIB_FILE
    calib = read_calib(calib_path)
    keys = ("P0", "P" + CAMERA_PAIRS[pair][0][-1], "P" + CAMERA_PAIRS[pair][1][-1])
    for key in keys:
        if key not in calib:
            raise ValueError(f"{calib_path}: missing line '{key}:' (12 numbers, the rectified projection)")
    P0, PL, PR = (calib[k] for k in keys)
    K = PL[:, :3]
    if not np.allclose(PR[:, :3], K, rtol=1e-6, atol=1e-6) or not np.allclose(P0[:, :3], K, rtol=1e-6, atol=1e-6):
        raise ValueError(f"{calib_path}: {', '.join(keys)} must share one 3x3 intrinsic block (a rectified rig)")
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        raise ValueError(f"{calib_path}: {keys[1]} focal lengths must be positive")
    baseline = float((PL[0, 3] - PR[0, 3]) / K[0, 0])
    if not baseline > 0:
        raise ValueError(f"{calib_path}: {keys[2]} must lie right of {keys[1]} (baseline {baseline:g} m)")
    poses_path = Path(args.poses) if args.poses else _default_poses(source)
    c2w0 = read_poses(poses_path)
    if len(c2w0) != len(names):
        raise ValueError(f"{poses_path}: has {len(c2w0)} poses for the {len(names)} images of {left_dir}")
    offset = np.eye(4)
    offset[:3, 3] = -np.linalg.solve(K, PL[:, 3])  # the left camera's centre in camera 0's frame
    c2w = np.asarray(Z_UP_FROM_OPENCV) @ c2w0 @ offset
    stamps = _stamps(source / TIMES_FILE, len(names))
    first = _read_rgb(left_dir / names[0])

    def read(indices):
        for i in indices:
            left, right = left_dir / names[i], right_dir / names[i]
            yield FrameImages(_read_rgb(left), _read_rgb(right), where=f"{left} / {right}")

    return Recording(K=intrinsics_from_opencv(K).numpy(), size=(first.shape[1], first.shape[0]), stamps=stamps,
                     c2w=c2w, read=read, baseline=baseline,
                     world="KITTI's world (camera 0's first pose) turned to z up: x right, y forward, z up",
                     where=[f"{poses_path}:{i + 1}" for i in range(len(names))],
                     facts={"cameras": list(CAMERA_PAIRS[pair]), "poses_file": str(poses_path)})


def _stamps(path: Path, n: int) -> np.ndarray:
    if not path.is_file():
        return np.arange(n, dtype=np.float64) / KITTI_FRAME_RATE
    try:
        stamps = np.array([float(v) for v in path.read_text().split()], dtype=np.float64)
    except ValueError:
        raise ValueError(f"{path}: must hold one number (s) per line") from None
    if len(stamps) != n:
        raise ValueError(f"{path}: has {len(stamps)} timestamps for {n} images")
    return check_sorted(stamps, str(path))
