"""Importers of real recordings into warpsplat data sets (``warpsplat import``, docs/dataset.md).

One module per source format, each with ``open_recording(source, args) -> Recording`` (its options,
in :mod:`.options`, are the command line's): :mod:`.rosbag` (ROS 1 / ROS 2 bags), :mod:`.kitti`
(KITTI-style stereo folders), :mod:`.tum` (TUM RGB-D folders). :func:`.writer.write_recording` writes
the data set; :mod:`.poses` and :mod:`.tf` hold the pose arithmetic they share.
"""

FORMATS = {"rosbag": "warpsplat.importers.rosbag", "kitti": "warpsplat.importers.kitti",
           "tum": "warpsplat.importers.tum"}
