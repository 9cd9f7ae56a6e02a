"""ROS adapters (an edge): message conversion and the ROS 1 / ROS 2 nodes.

Importing this package imports nothing from ROS. Message conversion lives in
:mod:`snapnav.io.messages` (NumPy only; it serves rospy, rclpy and rosbags messages alike). The
nodes live in :mod:`snapnav.ros.ros1_node` (rospy) and :mod:`snapnav.ros.ros2_node` (rclpy); both
wrap the middleware-free :class:`snapnav.ros.adapter.NavigatorAdapter`, which holds everything a
node does besides talking to the middleware.
"""
