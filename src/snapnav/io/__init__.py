"""Files in and out (an edge over the core): the path map on disk, bags, camera YAML, images, and
the message conversion shared by bags and ROS nodes. Nothing here imports ROS, the simulator or the
CLI.
"""
