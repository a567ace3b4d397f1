"""Recordings written here from the frames of the ``tiny`` traverse, in the formats 'warpsplat import'
reads, with the libraries those formats' own tools use (rosbags, OpenCV, plain text): what went in is
known exactly, so an import must give it back."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from warpsplat.camera import Z_UP_FROM_OPENCV, intrinsics_to_opencv
from warpsplat.dataset import TraverseDataset

STAMP0 = 1_700_000_000.25  # s; a ROS-like epoch stamp (float64 keeps ~0.2 us at this size)
FRAME_DT = 1.0  # s between the tiny traverse's frames
# the left optical frame on the rover body (REP 103 body: x forward, y left, z up): optical z = body x,
# optical x = -body y, optical y = -body z, 1.2 m up and 0.3 m forward
T_BASE_CAMERA = np.array([[0, 0, 1, 0.3], [-1, 0, 0, 0.0], [0, -1, 0, 1.2], [0, 0, 0, 1]], dtype=np.float64)
LEFT, RIGHT = "/stereo/left/image_raw", "/stereo/right/image_raw"
LEFT_INFO, RIGHT_INFO = "/stereo/left/camera_info", "/stereo/right/camera_info"
CAMERA_FRAME, BASE_FRAME, WORLD_FRAME = "left_camera_optical", "base_link", "odom"


@dataclass
class Tiny:
    """The tiny traverse's frames as numpy: what every recording below is made of."""

    left: list  # [H, W, 3] uint8
    right: list
    depth: list  # [H, W] float32, inf = sky
    c2w: np.ndarray  # [N, 4, 4] float64
    K: np.ndarray  # [3, 3] ours (pixel centres at +0.5)
    baseline: float
    stamps: np.ndarray  # [N] s

    @classmethod
    def load(cls, root) -> "Tiny":
        ds = TraverseDataset(root)
        frames = [ds[i] for i in range(len(ds))]
        return cls([f.rgb.numpy() for f in frames], [f.right.numpy() for f in frames],
                   [f.depth.numpy() for f in frames], ds.c2w.double().numpy(), ds.K.double().numpy(),
                   float(ds.baseline), STAMP0 + FRAME_DT * np.arange(len(frames)))

    @property
    def size(self) -> tuple:
        return self.left[0].shape[1], self.left[0].shape[0]

    def K_opencv(self) -> np.ndarray:
        return intrinsics_to_opencv(self.K).numpy()


def _bgr(rgb):
    return np.ascontiguousarray(rgb[..., ::-1])


# -- KITTI ---------------------------------------------------------------------------------------------------

def write_kitti(tiny: Tiny, folder: Path, left_offset: float = 0.06, calib_lines=("P0", "P1", "P2", "P3")) -> Path:
    """A KITTI odometry sequence folder: image_2/ image_3/, calib.txt, times.txt and poses.txt (of camera
    0, which sits ``left_offset`` m right of camera 2, in KITTI's OpenCV-axes world)."""
    for d in ("image_2", "image_3"):
        (folder / d).mkdir(parents=True)
    for i, (l, r) in enumerate(zip(tiny.left, tiny.right)):
        cv2.imwrite(str(folder / f"image_2/{i:06d}.png"), _bgr(l))
        cv2.imwrite(str(folder / f"image_3/{i:06d}.png"), _bgr(r))
    K = tiny.K_opencv()
    fx = K[0, 0]

    def P(x_centre):  # a rectified camera whose centre sits x_centre m along camera 0's x axis
        return np.hstack([K, K @ np.array([[-x_centre], [0.0], [0.0]])])

    projections = {"P0": P(0.0), "P1": P(tiny.baseline), "P2": P(-left_offset),
                   "P3": P(-left_offset + tiny.baseline)}
    assert np.isclose(projections["P2"][0, 3], fx * left_offset)
    (folder / "calib.txt").write_text("".join(f"{k}: {' '.join(f'{v:.12e}' for v in projections[k].ravel())}\n"
                                              for k in calib_lines))
    (folder / "times.txt").write_text("".join(f"{t - STAMP0:.6e}\n" for t in tiny.stamps))
    offset = np.eye(4)
    offset[0, 3] = left_offset  # camera 0 in camera 2's frame
    poses = np.linalg.inv(np.asarray(Z_UP_FROM_OPENCV)) @ tiny.c2w @ offset
    (folder / "poses.txt").write_text("".join(" ".join(f"{v:.12e}" for v in T[:3].ravel()) + "\n" for T in poses))
    return folder


# -- TUM RGB-D ------------------------------------------------------------------------------------------------

def write_tum(tiny: Tiny, folder: Path, depth_offset: float = 0.004, gt_rate: int = 4) -> Path:
    """A TUM RGB-D folder: rgb/, depth/ (uint16 PNG, metres x 5000, 0 where sky), rgb.txt, depth.txt
    (stamps ``depth_offset`` s after the colour ones) and groundtruth.txt (``gt_rate`` poses per frame
    gap, the frames' own poses at the colour stamps)."""
    (folder / "rgb").mkdir(parents=True)
    (folder / "depth").mkdir()
    rgb_lines, depth_lines = ["# color images\n", "# timestamp filename\n"], ["# depth maps\n"]
    for t, rgb, d in zip(tiny.stamps, tiny.left, tiny.depth):
        cv2.imwrite(str(folder / f"rgb/{t:.6f}.png"), _bgr(rgb))
        cv2.imwrite(str(folder / f"depth/{t + depth_offset:.6f}.png"), depth_png(d))
        rgb_lines.append(f"{t:.6f} rgb/{t:.6f}.png\n")
        depth_lines.append(f"{t + depth_offset:.6f} depth/{t + depth_offset:.6f}.png\n")
    (folder / "rgb.txt").write_text("".join(rgb_lines))
    (folder / "depth.txt").write_text("".join(depth_lines))
    stamps, poses = dense_poses(tiny, gt_rate)
    gt = ["# ground truth trajectory\n", "# timestamp tx ty tz qx qy qz qw\n"]
    for t, T in zip(stamps, poses):
        q = Rotation.from_matrix(T[:3, :3]).as_quat()
        gt.append(f"{t:.6f} " + " ".join(f"{v:.9f}" for v in (*T[:3, 3], *q)) + "\n")
    (folder / "groundtruth.txt").write_text("".join(gt))
    return folder


def depth_png(depth: np.ndarray) -> np.ndarray:
    """TUM's encoding of z-depth: uint16 metres x 5000, 0 = no value (sky, or beyond 13.1 m).  # [H, W]"""
    d = np.where(np.isfinite(depth) & (depth * 5000 < 65535), depth * 5000, 0)
    return np.round(d).astype(np.uint16)


def dense_poses(tiny: Tiny, rate: int) -> tuple[np.ndarray, np.ndarray]:
    """``rate`` poses per frame gap: the frames' own at their stamps and slerp / lerp between them.  # [M], [M, 4, 4]"""
    n = len(tiny.stamps)
    t = np.concatenate([tiny.stamps[i] + FRAME_DT * np.arange(rate) / rate for i in range(n - 1)] + [tiny.stamps[-1:]])
    rot = Slerp(tiny.stamps, Rotation.from_matrix(tiny.c2w[:, :3, :3]))(t).as_matrix()
    T = np.tile(np.eye(4), (len(t), 1, 1))
    T[:, :3, :3] = rot
    for k in range(3):
        T[:, k, 3] = np.interp(t, tiny.stamps, tiny.c2w[:, k, 3])
    return t, T


# -- ROS bags ------------------------------------------------------------------------------------------------

def write_bag(tiny: Tiny, path: Path, ros: int = 1, compressed: bool = False, camera_track=None,
              base_camera: np.ndarray = T_BASE_CAMERA, drop_right_info: bool = False, distortion=None,
              header_stamps=None) -> Path:
    """A stereo bag (ROS 1 .bag file or ROS 2 folder) with the tiny frames on LEFT / RIGHT (raw bgr8 or
    png CompressedImage) at the frames' stamps, both camera_info, /odom (the rover body in 'odom'), the
    same on /tf and the body-to-camera transform ``base_camera`` on /tf_static. ``camera_track``:
    (stamps [M], left camera poses [M, 4, 4]) the body's poses are made from (default: the frames' own
    poses, 4 per frame gap). ``distortion``: (D [5], R [3, 3]) for a camera_info of an unrectified pair
    (the images are not changed). ``header_stamps``: the images' header stamps [N] (default: their
    record times, the frames' stamps)."""
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC if ros == 1 else Stores.ROS2_HUMBLE)
    if "tf2_msgs/msg/TFMessage" not in store.types:  # rosbags' ROS 1 store lacks it: its definition, from tf2_msgs
        from rosbags.typesys import get_types_from_msg

        store.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
    T_ = store.types
    Time, Header = T_["builtin_interfaces/msg/Time"], T_["std_msgs/msg/Header"]

    def header(t, frame):
        stamp = Time(sec=int(np.floor(t)), nanosec=int(round((t - np.floor(t)) * 1e9)))
        return Header(seq=0, stamp=stamp, frame_id=frame) if ros == 1 else Header(stamp=stamp, frame_id=frame)

    def image(t, rgb, frame):
        if compressed:
            ok, data = cv2.imencode(".png", _bgr(rgb))
            return T_["sensor_msgs/msg/CompressedImage"](header=header(t, frame), format="png", data=data.ravel())
        h, w = rgb.shape[:2]
        return T_["sensor_msgs/msg/Image"](header=header(t, frame), height=h, width=w, encoding="bgr8",
                                           is_bigendian=0, step=3 * w, data=_bgr(rgb).ravel())

    def info(t, frame, x_centre):
        W, H = tiny.size
        K = tiny.K_opencv()
        P = np.hstack([K, K @ np.array([[-x_centre], [0.0], [0.0]])])
        D, R = (np.zeros(5), np.eye(3)) if distortion is None else distortion
        fields = dict(header=header(t, frame), height=H, width=W, distortion_model="plumb_bob",
                      binning_x=0, binning_y=0,
                      roi=T_["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0,
                                                                   do_rectify=False))
        arrays = {"D": np.asarray(D, np.float64), "K": K.ravel(), "R": np.asarray(R, np.float64).ravel(),
                  "P": P.ravel()}
        fields.update({k if ros == 1 else k.lower(): v for k, v in arrays.items()})
        return T_["sensor_msgs/msg/CameraInfo"](**fields)

    def pose_fields(T):
        q = Rotation.from_matrix(T[:3, :3]).as_quat()
        return (T_["geometry_msgs/msg/Point"](x=T[0, 3], y=T[1, 3], z=T[2, 3]),
                T_["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]))

    def transform(t, parent, child, T):
        p, q = pose_fields(T)
        return T_["geometry_msgs/msg/TransformStamped"](
            header=header(t, parent), child_frame_id=child,
            transform=T_["geometry_msgs/msg/Transform"](translation=T_["geometry_msgs/msg/Vector3"](x=p.x, y=p.y, z=p.z),
                                                        rotation=q))

    def odometry(t, T):
        p, q = pose_fields(T)
        pose = T_["geometry_msgs/msg/PoseWithCovariance"](pose=T_["geometry_msgs/msg/Pose"](position=p, orientation=q),
                                                          covariance=np.zeros(36))
        zero = T_["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
        twist = T_["geometry_msgs/msg/TwistWithCovariance"](twist=T_["geometry_msgs/msg/Twist"](linear=zero, angular=zero),
                                                            covariance=np.zeros(36))
        return T_["nav_msgs/msg/Odometry"](header=header(t, WORLD_FRAME), child_frame_id=BASE_FRAME, pose=pose,
                                           twist=twist)

    stamps, cam_poses = dense_poses(tiny, 4) if camera_track is None else camera_track
    body = cam_poses @ np.linalg.inv(base_camera)  # T_odom_base at the frames' times
    messages = []  # (stamp, topic, msgtype, message)
    img_type = "sensor_msgs/msg/CompressedImage" if compressed else "sensor_msgs/msg/Image"
    stamped = tiny.stamps if header_stamps is None else header_stamps
    for t, h, l, r in zip(tiny.stamps, stamped, tiny.left, tiny.right):
        messages += [(t, LEFT, img_type, image(h, l, CAMERA_FRAME)), (t, RIGHT, img_type, image(h, r, "right_optical")),
                     (t, LEFT_INFO, "sensor_msgs/msg/CameraInfo", info(t, CAMERA_FRAME, 0.0))]
        if not drop_right_info:
            messages.append((t, RIGHT_INFO, "sensor_msgs/msg/CameraInfo", info(t, "right_optical", tiny.baseline)))
    TF = "tf2_msgs/msg/TFMessage"
    for t, T in zip(stamps, body):
        messages += [(t, "/odom", "nav_msgs/msg/Odometry", odometry(t, T)),
                     (t, "/tf", TF, T_[TF](transforms=[transform(t, WORLD_FRAME, BASE_FRAME, T)]))]
    messages.append((stamps[0] - 0.5, "/tf_static", TF,
                     T_[TF](transforms=[transform(0.0, BASE_FRAME, CAMERA_FRAME, base_camera)])))
    messages.sort(key=lambda m: m[0])
    if ros == 1:
        from rosbags.rosbag1 import Writer

        writer, serialize = Writer(path), store.serialize_ros1
    else:
        from rosbags.rosbag2 import Writer

        writer, serialize = Writer(path, version=9), store.serialize_cdr
    with writer:
        conns = {}
        for t, topic, msgtype, msg in messages:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=store)
            writer.write(conns[topic], int(round(t * 1e9)), serialize(msg, msgtype))
    return path


# -- checks shared by the import tests ----------------------------------------------------------------------

# the fastest mapping the map command offers: coarse voxels, one optimiser step, few frames, no checkpoints
FAST_MAP = ["--voxel-size", "0.3", "--iterations-per-frame", "1", "--final-iterations", "1", "--mode", "sync",
            "--device", "cpu", "--no-progress", "--max-frames", "3", "--checkpoint-every", "0"]


def run_import(source: Path, out: Path, fmt: str, *options) -> int:
    from warpsplat.cli import main

    return main(["import", str(source), "--out", str(out), "--format", fmt, "--no-progress", *map(str, options)])


def assert_gives_back(out: Path, tiny: Tiny, frames=None, stereo: bool = True, depth=None,
                      stamp_origin: float = 0.0) -> TraverseDataset:
    """The data set in ``out`` holds the tiny frames ``frames`` (default: all): images bit for bit,
    poses to 1e-5, stamps (less ``stamp_origin``) to 1e-5 s, K and baseline to 1e-9 (depth, when given:
    [N] arrays, to float32 rounding)."""
    ds = TraverseDataset(out).validate()
    frames = list(range(len(tiny.left))) if frames is None else list(frames)
    assert len(ds) == len(frames)
    np.testing.assert_allclose(ds.c2w.double().numpy(), tiny.c2w[frames], atol=1e-5, rtol=0)
    np.testing.assert_allclose(ds.timestamps.numpy(), tiny.stamps[frames] - stamp_origin, atol=1e-5, rtol=0)
    assert np.abs(np.asarray(ds.meta["K"]) - tiny.K).max() < 1e-9
    assert ds.has("right") == stereo and not ds.has("labels") and not ds.has_ground_truth
    if stereo:
        assert abs(ds.baseline - tiny.baseline) < 1e-9
    for n, i in enumerate(frames):
        np.testing.assert_array_equal(ds.rgb(n).numpy(), tiny.left[i])
        if stereo:
            np.testing.assert_array_equal(ds.rgb(n, "right").numpy(), tiny.right[i])
        if depth is not None:
            np.testing.assert_allclose(ds.depth(n).numpy(), depth[n], rtol=1e-7, atol=0)
    return ds


def assert_refused(capsys, code: int, *words) -> str:
    """The command failed with exit code 1 and one line of error naming every word."""
    err = capsys.readouterr().err.strip()
    assert code == 1, err
    assert len(err.splitlines()) == 1, err
    for w in words:
        assert str(w) in err, (w, err)
    return err


def assert_nothing_left(out: Path) -> None:
    """No data set, and no temporary folder beside where it would have been."""
    assert not out.exists()
    assert not [p for p in out.parent.iterdir() if p.name.startswith(f".{out.name}.import-")]


def rectified_reference(raw: np.ndarray, K, D, R, P):
    """Rectified image by the plumb_bob model in numpy: pixel (u, v) of the rectified camera P looks
    along R^T inv(P) [u, v, 1] in the raw camera, distorted by D, sampled bilinearly.  # [H, W, 3], [H, W] bool"""
    H, W = raw.shape[:2]
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    rays = np.stack([u, v, np.ones_like(u)], -1) @ np.linalg.inv(P).T @ R  # rows: (R^T inv(P) p)^T
    x, y = rays[..., 0] / rays[..., 2], rays[..., 1] / rays[..., 2]
    k1, k2, p1, p2, k3 = D
    r2 = x * x + y * y
    radial = 1 + k1 * r2 + k2 * r2 ** 2 + k3 * r2 ** 3
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    su, sv = K[0, 0] * xd + K[0, 2], K[1, 1] * yd + K[1, 2]
    inside = (su >= 0) & (su <= W - 2) & (sv >= 0) & (sv <= H - 2)
    u0, v0 = np.clip(np.floor(su), 0, W - 2).astype(int), np.clip(np.floor(sv), 0, H - 2).astype(int)
    a, b = (su - u0)[..., None], (sv - v0)[..., None]
    out = ((1 - a) * (1 - b) * raw[v0, u0] + a * (1 - b) * raw[v0, u0 + 1] + (1 - a) * b * raw[v0 + 1, u0]
           + a * b * raw[v0 + 1, u0 + 1])
    return out, inside
