"""Recorded runs in ROS bags, without ROS (an edge: the ``rosbags`` library reads and writes files).

Reading (:class:`RunReader`): a ROS 1 ``.bag`` file or a ROS 2 bag directory (sqlite3 or mcap)
becomes one time-ordered stream of

- :class:`snapnav.Frame` — an image with the nearest depth image within a tolerance (REP 118
  units converted to float32 metres) and the image's header stamp,
- :class:`OperatorCommand` — a ``Twist``/``TwistStamped`` on the command topic or a ``Joy``
  message mapped by a :class:`snapnav.io.messages.JoyMapping`,
- :class:`PoseSample` — a ground-truth ``PoseStamped`` or ``Odometry`` pose,

plus the camera model of the first ``CameraInfo`` message. Events come in the order of the bag's
receive times; a frame waits only until its best depth match can have arrived.

Writing (:class:`RunBagWriter`, :func:`write_run_bag`): a run — frames with depth, camera info,
operator commands and ground-truth poses as ``geometry_msgs/PoseStamped`` — as a ROS 2 bag
(sqlite3, the default of ``ros2 bag record``), or a ROS 1 bag when the path ends in ``.bag``,
so a user can replay a simulated run through their own pipeline (``ros2 bag play``).

Converting (:func:`convert_bag`): ROS 2 ↔ ROS 1 with the destination's own message
definitions, so ``rosbag play`` and rospy accept every message (plain ``rosbags-convert`` keeps
the ROS 2 CameraInfo, which ROS 1 refuses).

Image conversion is :mod:`snapnav.io.messages` (NumPy, shared with the ROS nodes);
``rosbags-image`` is not used (it needs an OpenCV build of its own).
"""

from snapnav.io.bags.convert import convert_bag
from snapnav.io.bags.reader import RunReader
from snapnav.io.bags.types import (
    BagEvent,
    OperatorCommand,
    PoseSample,
    ReadStats,
    RunTopics,
    as_pose_matrix,
    matrix_to_quaternion,
    quaternion_to_matrix,
)
from snapnav.io.bags.writer import BagFormat, RunBagWriter, write_run_bag

__all__ = [
    "BagEvent",
    "BagFormat",
    "OperatorCommand",
    "PoseSample",
    "ReadStats",
    "RunBagWriter",
    "RunReader",
    "RunTopics",
    "as_pose_matrix",
    "convert_bag",
    "matrix_to_quaternion",
    "quaternion_to_matrix",
    "write_run_bag",
]
