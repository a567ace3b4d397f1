"""Each format's own options of ``warpsplat import`` (``--left``, ``--poses``, ``--tum-camera``, ...) and
their names, apart from the importers, so that the command line shows them without OpenCV or SciPy."""

from __future__ import annotations

from ..constants import IMPORT_MAX_POSE_GAP, IMPORT_MAX_STEREO_GAP, TUM_CAMERAS, TUM_DEPTH_SCALE, TUM_MAX_TIME_DIFF

CAMERA_PAIRS = {"colour": ("image_2", "image_3"), "grey": ("image_0", "image_1")}  # kitti: --cameras


def _rosbag_options(p) -> None:
    g = p.add_argument_group("rosbag (a ROS 1 .bag file or a ROS 2 bag folder)")
    g.add_argument("--left", metavar="TOPIC", help="left image topic (Image or CompressedImage); required, no default")
    g.add_argument("--right", metavar="TOPIC", help="right image topic (default: none, a single camera)")
    g.add_argument("--left-info", metavar="TOPIC", help="left camera_info topic (default: camera_info beside --left)")
    g.add_argument("--right-info", metavar="TOPIC", help="right camera_info topic (default: beside --right)")
    g.add_argument("--odom", metavar="TOPIC", help="poses from this nav_msgs/Odometry topic (default: none; else --world-frame)")
    g.add_argument("--world-frame", metavar="FRAME", help="poses from /tf: the world frame, e.g. map or odom (default: none; else --odom)")
    g.add_argument("--camera-frame", metavar="FRAME", help="the left camera's frame (default: its images' frame_id)")
    g.add_argument("--max-pose-gap", type=float, default=IMPORT_MAX_POSE_GAP,
                   help="s; poses farther apart around an image stamp are an error")
    g.add_argument("--max-stereo-gap", type=float, default=IMPORT_MAX_STEREO_GAP,
                   help="s; left and right stamps further apart are not a pair")
    g.add_argument("--baseline", type=float, default=None, help="m; with --fx --fy --cx --cy, instead of camera_info (default: none)")


def _kitti_options(p) -> None:
    g = p.add_argument_group("kitti (a KITTI-style stereo folder)")
    g.add_argument("--poses", default=None, metavar="FILE",
                   help="poses file, 12 numbers a line (default: SOURCE/poses.txt, else SOURCE/../../poses/NAME.txt "
                        "as in KITTI odometry)")
    g.add_argument("--cameras", choices=sorted(CAMERA_PAIRS), default=None,
                   help="colour (image_2, image_3) or grey (image_0, image_1) pair (default: colour if present)")


def _tum_options(p) -> None:
    g = p.add_argument_group("tum (a TUM RGB-D folder)")
    g.add_argument("--tum-camera", choices=sorted(TUM_CAMERAS), default=None,
                   help="the TUM camera's published intrinsics and distortion (no default: this or --fx --fy --cx --cy)")
    g.add_argument("--distortion", default=None, metavar="K1,K2,P1,P2,K3",
                   help="OpenCV distortion of the camera given by --fx..--cy (default: none)")
    g.add_argument("--max-time-diff", type=float, default=TUM_MAX_TIME_DIFF,
                   help="s; colour, depth and ground truth further apart are not associated")
    g.add_argument("--depth-scale", type=float, default=TUM_DEPTH_SCALE, help="depth PNG units per metre")


ADD_OPTIONS = {"rosbag": _rosbag_options, "kitti": _kitti_options, "tum": _tum_options}
OPTIONS = {  # format: the names (args' attributes) of its options
    "rosbag": ("left", "right", "left_info", "right_info", "odom", "world_frame", "camera_frame", "max_pose_gap",
               "max_stereo_gap", "baseline"),
    "kitti": ("poses", "cameras"),
    "tum": ("tum_camera", "distortion", "max_time_diff", "depth_scale"),
}
