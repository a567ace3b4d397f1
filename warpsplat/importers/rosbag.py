"""ROS 1 ``.bag`` files and ROS 2 bag folders, read with ``rosbags`` (no ROS install needed).

- Images: ``--left`` / ``--right`` topics, ``sensor_msgs/Image`` (rgb8, bgr8, rgba8, bgra8, mono8, bayer_*8)
  or ``sensor_msgs/CompressedImage``, paired by header stamp (within ``--max-stereo-gap``).
- Camera: the two ``camera_info`` topics (default: ``camera_info`` beside each image topic). Their P
  matrices give the rectified K and the baseline ``(P_left[0, 3] - P_right[0, 3]) / fx``; a pair that is
  not rectified yet (distortion, R not identity, or K != P) is rectified with OpenCV from D, K, R, P,
  and the left pose turned by R (the rectified camera's). Or, for a rectified pair without
  camera_info: ``--fx --fy --cx --cy --baseline`` (the principal point as ROS / OpenCV write it).
- Poses of the left camera frame (``--camera-frame``, default: the left images' frame_id): from an
  odometry topic (``--odom``: ``nav_msgs/Odometry``, the pose of its child frame, chained to the camera
  with ``/tf_static``) or from ``/tf`` + ``/tf_static`` between ``--world-frame`` and the camera,
  interpolated at each image stamp between poses at most ``--max-pose-gap`` apart. Images before the
  first pose or after the last one are left out (counted in meta.json). The world frame is the
  odometry's or ``--world-frame`` (ROS's REP 103: z up).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import cv2
import numpy as np

from ..camera import intrinsics_from_opencv
from .poses import PoseTrack, associate, check_sorted, pose_matrix
from .recording import FrameImages, Recording
from .tf import TfTree

IMAGE, COMPRESSED = "sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage"
CAMERA_INFO, ODOMETRY, TF_MESSAGE = "sensor_msgs/msg/CameraInfo", "nav_msgs/msg/Odometry", "tf2_msgs/msg/TFMessage"
TF_TOPIC, TF_STATIC_TOPIC = "/tf", "/tf_static"
RAW_CONVERSIONS = {"rgb8": None, "bgr8": cv2.COLOR_BGR2RGB, "rgba8": cv2.COLOR_RGBA2RGB,
                   "bgra8": cv2.COLOR_BGRA2RGB, "mono8": cv2.COLOR_GRAY2RGB, "8UC1": cv2.COLOR_GRAY2RGB,
                   "8UC3": cv2.COLOR_BGR2RGB, "bayer_rggb8": cv2.COLOR_BayerRGGB2RGB,
                   "bayer_bggr8": cv2.COLOR_BayerBGGR2RGB, "bayer_gbrg8": cv2.COLOR_BayerGBRG2RGB,
                   "bayer_grbg8": cv2.COLOR_BayerGRBG2RGB}
CHANNELS = {"rgb8": 3, "bgr8": 3, "8UC3": 3, "rgba8": 4, "bgra8": 4}


def info_topic(image_topic: str) -> str:
    """The camera_info topic beside an image topic: ``/cam/left/image_raw[/compressed]`` -> ``/cam/left/camera_info``."""
    parts = image_topic.rstrip("/").split("/")
    if parts[-1] == "compressed":
        parts = parts[:-1]
    return "/".join(parts[:-1] + ["camera_info"])


def stamp_of(msg) -> float:
    return float(msg.header.stamp.sec) + 1e-9 * float(msg.header.stamp.nanosec)


def decode_image(msg, msgtype: str, where: str) -> np.ndarray:
    """A sensor_msgs Image or CompressedImage as RGB uint8.  # [H, W, 3]"""
    if msgtype == COMPRESSED:
        image = cv2.imdecode(np.asarray(msg.data, dtype=np.uint8), cv2.IMREAD_COLOR)
        if image is None:
            raise ValueError(f"{where}: the compressed image ({msg.format!r}) cannot be decoded")
        return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
    enc = msg.encoding
    if enc not in RAW_CONVERSIONS:
        raise ValueError(f"{where}: image encoding {enc!r} is not supported (8-bit: {', '.join(RAW_CONVERSIONS)})")
    c, h, w = CHANNELS.get(enc, 1), int(msg.height), int(msg.width)
    data = np.asarray(msg.data, dtype=np.uint8)
    if msg.step < w * c or data.size < msg.step * h:
        raise ValueError(f"{where}: image data holds {data.size} bytes, {h} rows of {msg.step} expected")
    rows = data[:msg.step * h].reshape(h, msg.step)[:, :w * c]
    image = rows.reshape(h, w, c) if c > 1 else rows.reshape(h, w)
    code = RAW_CONVERSIONS[enc]
    return np.ascontiguousarray(image if code is None else cv2.cvtColor(image, code))


@dataclass
class StereoCamera:
    """The rectified left camera (K with ROS's pixel centres), the baseline and, for a pair that needs
    it, the OpenCV remap tables of each side and the left camera's rectifying rotation ``R``."""

    K: np.ndarray  # [3, 3]
    size: tuple[int, int]  # (W, H)
    baseline: Optional[float]
    maps: tuple = (None, None)  # (left, right): (map_x, map_y) or None
    R: np.ndarray = None  # [3, 3] raw left camera -> rectified (identity when rectified already)


def _matrix(msg, name: str) -> np.ndarray:
    """A camera_info matrix: ROS 1 names them D, K, R, P; ROS 2 d, k, r, p."""
    return np.asarray(getattr(msg, name) if hasattr(msg, name) else getattr(msg, name.lower()), dtype=np.float64)


def _info(msg, topic: str) -> dict:
    info = {"K": _matrix(msg, "K").reshape(3, 3), "D": _matrix(msg, "D").reshape(-1),
            "R": _matrix(msg, "R").reshape(3, 3), "P": _matrix(msg, "P").reshape(3, 4),
            "size": (int(msg.width), int(msg.height)), "model": msg.distortion_model}
    if not np.isfinite(info["P"]).all() or info["P"][0, 0] <= 0:
        raise ValueError(f"{topic}: camera_info P must be finite with P[0, 0] > 0 (a calibrated camera)")
    return info


def _rectify_maps(info: dict, topic: str):
    size, K, D, R, P = info["size"], info["K"], info["D"], info["R"], info["P"][:, :3]
    if not np.any(D) and np.allclose(R, np.eye(3), atol=1e-9) and np.allclose(K, P, atol=1e-9):
        return None
    if info["model"] == "equidistant":
        return cv2.fisheye.initUndistortRectifyMap(K, D[:4], R, P, size, cv2.CV_32FC1)
    if info["model"] not in ("plumb_bob", "rational_polynomial", ""):
        raise ValueError(f"{topic}: distortion model {info['model']!r} is not supported "
                         "(plumb_bob, rational_polynomial, equidistant)")
    return cv2.initUndistortRectifyMap(K, D, R, P, size, cv2.CV_32FC1)


def stereo_camera(left: Optional[dict], right: Optional[dict], args, topics: tuple) -> StereoCamera:
    """From the camera_info of both sides (``topics``: their names), or from the options."""
    manual = [args.fx, args.fy, args.cx, args.cy]
    if any(v is not None for v in manual):
        if not all(v is not None for v in manual) or (args.right and args.baseline is None):
            raise ValueError("--fx: give all of --fx --fy --cx --cy" + (" and --baseline" if args.right else ""))
        K = np.array([[args.fx, 0, args.cx], [0, args.fy, args.cy], [0, 0, 1]], dtype=np.float64)
        if args.right and not args.baseline > 0:
            raise ValueError(f"--baseline: must be positive (m), got {args.baseline}")
        return StereoCamera(K, None, args.baseline if args.right else None, R=np.eye(3))
    if left is None or (args.right and right is None):
        missing = topics[0] if left is None else topics[1]
        raise ValueError(f"{missing}: no camera_info on this topic; give --left-info/--right-info or "
                         "--fx --fy --cx --cy --baseline")
    PL = left["P"]
    baseline = None
    if right is not None:
        PR = right["P"]
        if not np.allclose(PL[:, :3], PR[:, :3], rtol=1e-6, atol=1e-6):
            raise ValueError(f"{topics[1]}: camera_info P differs from {topics[0]}'s in its 3x3 block "
                             "(not a pair rectified together)")
        if left["size"] != right["size"]:
            raise ValueError(f"{topics[1]}: camera_info size {left['size'][0]}x{left['size'][1]} expected "
                             f"(as {topics[0]}), got {right['size'][0]}x{right['size'][1]}")
        baseline = float((PL[0, 3] - PR[0, 3]) / PL[0, 0])
        if not baseline > 0:
            raise ValueError(f"{topics[1]}: the right camera must lie right of the left one (baseline from P: "
                             f"{baseline:g} m)")
    maps = (_rectify_maps(left, topics[0]), _rectify_maps(right, topics[1]) if right is not None else None)
    R = left["R"] if maps[0] is not None else np.eye(3)
    return StereoCamera(PL[:, :3].copy(), left["size"], baseline, maps, R)


def _open(source: Path):
    from rosbags.highlevel import AnyReader, AnyReaderError

    if not source.exists() or (source.is_file() and source.suffix != ".bag"):
        raise ValueError(f"{source}: not a bag (a ROS 1 bag is a .bag file, a ROS 2 bag a folder with "
                         "metadata.yaml)")
    try:
        return AnyReader([source])
    except AnyReaderError as exc:
        raise ValueError(f"{source}: cannot be read as a ROS bag (truncated or damaged?): {exc}") from None


def _reader_error():
    from rosbags.highlevel import AnyReaderError

    return AnyReaderError


def _topic(reader, source: Path, topic: str, types: tuple, option: str):
    topics = reader.topics
    if topic not in topics:
        listed = ", ".join(f"{t} ({i.msgtype})" for t, i in sorted(topics.items()))
        raise ValueError(f"{option} {topic}: no such topic in {source} (it has: {listed or 'none'})")
    if topics[topic].msgtype not in types:
        raise ValueError(f"{option} {topic}: is {topics[topic].msgtype}, expected {' or '.join(types)}")
    return topics[topic].connections


@dataclass
class _Scan:
    """What the first pass over the bag found."""

    stamps: dict  # side -> [stamps] of its image messages, in bag order
    sizes: dict  # side -> (W, H) of its first image
    frame_id: str
    infos: dict  # topic -> info dict (the first message)
    odom: list  # [(stamp, T_parent_child)]
    odom_frames: tuple  # (parent, child)
    tf: TfTree


def _scan(reader, source: Path, args, info_topics: tuple) -> _Scan:
    conns = {"left": _topic(reader, source, args.left, (IMAGE, COMPRESSED), "--left")}
    if args.right:
        conns["right"] = _topic(reader, source, args.right, (IMAGE, COMPRESSED), "--right")
    role = {id(c): side for side, cs in conns.items() for c in cs}
    wanted = [c for cs in conns.values() for c in cs]
    for topic in info_topics:
        if topic in reader.topics:
            wanted += _topic(reader, source, topic, (CAMERA_INFO,), "camera_info")
            role.update({id(c): ("info", topic) for c in reader.topics[topic].connections})
    if args.odom:
        cs = _topic(reader, source, args.odom, (ODOMETRY,), "--odom")
        wanted += cs
        role.update({id(c): "odom" for c in cs})
    for topic in (TF_TOPIC, TF_STATIC_TOPIC):
        if topic in reader.topics:
            cs = _topic(reader, source, topic, (TF_MESSAGE,), "transforms")
            wanted += cs
            role.update({id(c): ("tf", topic) for c in cs})
    scan = _Scan({side: [] for side in conns}, {}, "", {}, [], ("", ""), TfTree())
    for conn, _, raw in reader.messages(connections=wanted):
        r = role[id(conn)]
        if r in ("left", "right"):
            msg = reader.deserialize(raw, conn.msgtype)
            scan.stamps[r].append(stamp_of(msg))
            if r not in scan.sizes:
                image = decode_image(msg, conn.msgtype, f"--{r} {getattr(args, r)} at {stamp_of(msg):.6f} s")
                scan.sizes[r] = (image.shape[1], image.shape[0])
            if r == "left" and not scan.frame_id:
                scan.frame_id = msg.header.frame_id.strip("/")
        elif r == "odom":
            msg = reader.deserialize(raw, conn.msgtype)
            p = msg.pose.pose
            where = f"--odom {args.odom} at {stamp_of(msg):.6f} s"
            scan.odom.append((stamp_of(msg), pose_matrix([p.position.x, p.position.y, p.position.z],
                                                          [p.orientation.x, p.orientation.y, p.orientation.z,
                                                           p.orientation.w], where)))
            scan.odom_frames = (msg.header.frame_id.strip("/"), msg.child_frame_id.strip("/"))
        elif r[0] == "info":
            if r[1] not in scan.infos:
                scan.infos[r[1]] = _info(reader.deserialize(raw, conn.msgtype), r[1])
        else:
            for tr in reader.deserialize(raw, conn.msgtype).transforms:
                q, v = tr.transform.rotation, tr.transform.translation
                stamp = stamp_of(tr) if r[1] == TF_TOPIC else 0.0
                T = pose_matrix([v.x, v.y, v.z], [q.x, q.y, q.z, q.w],
                                f"{r[1]}: '{tr.header.frame_id}' -> '{tr.child_frame_id}' at {stamp:.6f} s")
                scan.tf.add(tr.header.frame_id, tr.child_frame_id, stamp, T, r[1])
    for side, topic in (("left", args.left), ("right", args.right)):
        if side in scan.stamps:
            if not scan.stamps[side]:
                raise ValueError(f"--{side} {topic}: holds no image")
            check_sorted(scan.stamps[side], f"--{side} {topic}")
    if args.right and scan.sizes["right"] != scan.sizes["left"]:
        raise ValueError(f"--right {args.right}: images are {_wxh(scan.sizes['right'])}, those of --left "
                         f"{args.left} {_wxh(scan.sizes['left'])} (the two cameras must have one size)")
    return scan


def _wxh(size) -> str:
    return f"{size[0]}x{size[1]}"


def _poses(scan: _Scan, args, stamps: np.ndarray, camera_frame: str):
    """(c2w of the raw left camera [M, 4, 4], which stamps got one [N] bool, world frame name)."""
    if args.odom:
        if not scan.odom:
            raise ValueError(f"--odom {args.odom}: holds no message")
        parent, child = scan.odom_frames
        track = PoseTrack.from_samples(scan.odom, f"frame '{child}' on --odom {args.odom}")
        if child == camera_frame:
            ok = np.array([track.covers(t) for t in stamps], dtype=bool)
            return np.stack([track.at(t, args.max_pose_gap) for t in stamps[ok]]).reshape(-1, 4, 4), ok, parent
        if not scan.tf.connected(child, camera_frame):
            raise ValueError(f"--odom {args.odom}: no transform from its child frame '{child}' to the camera frame "
                             f"'{camera_frame}' on /tf or /tf_static (frames: {', '.join(scan.tf.frames) or 'none'}); "
                             "record /tf_static or give --camera-frame")
        # the camera on the body: usually static, but a panning mast moves it (interpolated as /tf is)
        ok = np.array([track.covers(t) and scan.tf.covers(child, camera_frame, t) for t in stamps], dtype=bool)
        c2w = [track.at(t, args.max_pose_gap) @ scan.tf.lookup(child, camera_frame, t, args.max_pose_gap)
               for t in stamps[ok]]
        return np.stack(c2w).reshape(-1, 4, 4), ok, parent
    world = args.world_frame.strip("/")
    if world not in scan.tf.frames:
        raise ValueError(f"--world-frame {world}: not a frame of /tf or /tf_static (frames: "
                         f"{', '.join(scan.tf.frames) or 'none'})")
    ok = np.array([scan.tf.covers(world, camera_frame, t) for t in stamps], dtype=bool)
    c2w = [scan.tf.lookup(world, camera_frame, t, args.max_pose_gap) for t in stamps[ok]]
    return np.stack(c2w).reshape(-1, 4, 4), ok, world


def open_recording(source: Path, args) -> Recording:
    if not args.left:
        raise ValueError("--left: give the left image topic (and --right for a stereo pair)")
    if bool(args.odom) == bool(args.world_frame):
        raise ValueError("--odom: give the odometry topic, or --world-frame FRAME to take the poses from /tf "
                         "(one of the two)")
    for name in ("max_pose_gap", "max_stereo_gap"):
        if not getattr(args, name) > 0:
            raise ValueError(f"--{name.replace('_', '-')}: must be positive, got {getattr(args, name)}")
    info_topics = (args.left_info or info_topic(args.left),) + ((args.right_info or info_topic(args.right),)
                                                                 if args.right else ())
    reader = _open(source)
    try:
        with reader:
            scan = _scan(reader, source, args, info_topics)
    except _reader_error() as exc:
        raise ValueError(f"{source}: cannot be read as a ROS bag (truncated or damaged?): {exc}") from None
    cam = stereo_camera(scan.infos.get(info_topics[0]), scan.infos.get(info_topics[-1]) if args.right else None,
                        args, info_topics)
    if cam.size is not None and cam.size != scan.sizes["left"]:
        raise ValueError(f"{info_topics[0]}: camera_info is for {_wxh(cam.size)} images, --left {args.left}'s are "
                         f"{_wxh(scan.sizes['left'])}")
    camera_frame = (args.camera_frame or scan.frame_id).strip("/")
    if not camera_frame:
        raise ValueError(f"--camera-frame: the images of {args.left} name no frame_id; give the camera's frame")
    left_t = np.asarray(scan.stamps["left"])
    pairs = (associate(left_t, scan.stamps["right"], args.max_stereo_gap) if args.right
             else [(i, None) for i in range(len(left_t))])
    if not pairs:
        raise ValueError(f"--right {args.right}: no image within --max-stereo-gap {args.max_stereo_gap:g} s of "
                         f"a --left {args.left} image")
    raw_c2w, ok, world = _poses(scan, args, left_t[[i for i, _ in pairs]], camera_frame)
    rect = np.eye(4)
    rect[:3, :3] = cam.R.T  # rectified camera -> raw camera
    pairs = [p for p, good in zip(pairs, ok) if good]
    if not pairs:
        raise ValueError(f"{source}: no image of {args.left} lies within the poses' time span")
    return Recording(K=intrinsics_from_opencv(cam.K).numpy(), size=scan.sizes["left"], stamps=left_t[[i for i, _ in pairs]],
                     c2w=raw_c2w @ rect, read=_reader_of(source, args, pairs, cam), baseline=cam.baseline,
                     world=f"ROS frame '{world}' (REP 103: z up)",
                     where=[f"--left {args.left} at {left_t[i]:.6f} s" for i, _ in pairs],
                     facts={"left": args.left, "right": args.right, "camera_info": list(info_topics),
                            "poses": f"--odom {args.odom}" if args.odom else f"/tf from '{world}'",
                            "camera_frame": camera_frame, "rectified_here": cam.maps[0] is not None,
                            "images": len(left_t), "pairs_with_pose": len(pairs),
                            "left_out_without_pose": int((~ok).sum())})


def _reader_of(source: Path, args, pairs: list, cam: StereoCamera):
    """``read(indices)``: a second pass over the bag decoding (and rectifying) the chosen pairs only."""

    def read(indices):
        want = {"left": {pairs[n][0]: k for k, n in enumerate(indices)},
                "right": {pairs[n][1]: k for k, n in enumerate(indices)} if args.right else {}}
        done: dict[int, dict] = {}
        count = {"left": 0, "right": 0}
        nxt = 0
        reader = _open(source)
        try:
            with reader:
                conns = {id(c): "left" for c in reader.topics[args.left].connections}
                if args.right:
                    conns.update({id(c): "right" for c in reader.topics[args.right].connections})
                wanted = [c for t in ((args.left, args.right) if args.right else (args.left,))
                          for c in reader.topics[t].connections]
                for conn, _, raw in reader.messages(connections=wanted):
                    side = conns[id(conn)]
                    ordinal, count[side] = count[side], count[side] + 1
                    if ordinal not in want[side]:
                        continue
                    msg = reader.deserialize(raw, conn.msgtype)
                    where = f"--{side} {getattr(args, side)} at {stamp_of(msg):.6f} s"
                    image = decode_image(msg, conn.msgtype, where)
                    maps = cam.maps[0 if side == "left" else 1]
                    if maps is not None and image.shape[:2] == maps[0].shape:
                        image = cv2.remap(image, *maps, cv2.INTER_LINEAR)
                    k = want[side][ordinal]
                    done.setdefault(k, {})[side] = image
                    if side == "left":
                        done[k]["where"] = where
                    while nxt in done and len(done[nxt]) == (3 if args.right else 2):
                        f = done.pop(nxt)
                        yield FrameImages(f["left"], f.get("right"), where=f["where"])
                        nxt += 1
        except _reader_error() as exc:
            raise ValueError(f"{source}: cannot be read as a ROS bag (truncated or damaged?): {exc}") from None

    return read
