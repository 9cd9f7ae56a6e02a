"""ROS adapters (an edge): message conversion and the ROS 1 / ROS 2 nodes.

Importing this package imports nothing from ROS: :mod:`snapnav.ros.convert` is NumPy only and
serves rospy, rclpy and rosbags messages alike (they are duck-typed). The nodes live in
:mod:`snapnav.ros.ros1_node` (rospy) and :mod:`snapnav.ros.ros2_node` (rclpy); both wrap the
middleware-free :class:`snapnav.ros.adapter.NavigatorAdapter`, which holds everything a node does
besides talking to the middleware.
"""

from __future__ import annotations

from snapnav.ros.convert import (
    DEPTH_ENCODINGS,
    IMAGE_ENCODINGS,
    ImageFields,
    JoyMapping,
    camera_info_fields,
    camera_info_to_model,
    depth_to_fields,
    depth_to_metres,
    fill_twist,
    image_to_array,
    image_to_bgr_or_gray,
    joy_to_twist,
    stamp_to_seconds,
    to_image_fields,
    twist_to_array,
)

__all__ = [
    "DEPTH_ENCODINGS",
    "IMAGE_ENCODINGS",
    "ImageFields",
    "JoyMapping",
    "camera_info_fields",
    "camera_info_to_model",
    "depth_to_fields",
    "depth_to_metres",
    "fill_twist",
    "image_to_array",
    "image_to_bgr_or_gray",
    "joy_to_twist",
    "stamp_to_seconds",
    "to_image_fields",
    "twist_to_array",
]
