<?xml version="1.0"?>
<!--
  snapnav's ROS 1 node, started by path (no catkin package, no workspace):

    roslaunch launch/snapnav.launch map:=$PWD/hallway.snapmap config:=$PWD/snapnav.yaml

  Any argument below can be set on the command line (name:=value). The node runs with the
  project's venv Python (argument "python"). roslaunch can only start a <node> whose type it finds
  in a ROS package, and snapnav is a Python package, not a ROS one: the <node> names rostopic's
  executable (installed by scripts/setup.sh) as its type and runs snapnav through launch-prefix,
  which roslaunch puts in front of it; the node ignores the extra argument. docs/ros.md explains
  each parameter and shows how to remap topics from your own launch file.
-->
<launch>
  <!-- files: map taught into and repeated from, configuration ("" for the defaults) -->
  <arg name="map" default="$(env PWD)/snapnav.snapmap"/>
  <arg name="config" default=""/>
  <arg name="python" default="$(dirname)/../.venv/bin/python"/>
  <!-- the camera driver's topics (an OpenNI/Kinect driver's names by default) -->
  <arg name="image" default="/camera/rgb/image_raw"/>
  <arg name="depth" default="/camera/depth/image_raw"/>
  <arg name="camera_info" default="/camera/rgb/camera_info"/>
  <!-- the robot base's command topic, the joystick and an operator Twist (teleop) -->
  <arg name="cmd_vel" default="/cmd_vel"/>
  <arg name="joy" default="/joy"/>
  <arg name="teleop" default="/teleop/cmd_vel"/>
  <!-- timing: control tick rate, image watchdog, RGB-D synchronization -->
  <arg name="rate_hz" default="20.0"/>
  <arg name="image_timeout_s" default="0.5"/>
  <arg name="sync_slop_s" default="0.02"/>
  <arg name="sync_wait_s" default="0.1"/>
  <!-- "", "repeat" (from the first node) or "localize" (localize first) -->
  <arg name="autostart" default=""/>
  <arg name="use_camera_info" default="false"/>
  <arg name="publish_when_idle" default="true"/>
  <arg name="monitor_port" default="0"/>

  <node name="snapnav" pkg="rostopic" type="rostopic" output="screen" required="true"
        launch-prefix="$(arg python) -m snapnav.ros.ros1_node">
    <remap from="/camera/rgb/image_raw" to="$(arg image)"/>
    <remap from="/camera/depth/image_raw" to="$(arg depth)"/>
    <remap from="/camera/rgb/camera_info" to="$(arg camera_info)"/>
    <remap from="/cmd_vel" to="$(arg cmd_vel)"/>
    <remap from="/joy" to="$(arg joy)"/>
    <remap from="/teleop/cmd_vel" to="$(arg teleop)"/>
    <param name="map" value="$(arg map)"/>
    <param name="config" value="$(arg config)"/>
    <param name="rate_hz" value="$(arg rate_hz)"/>
    <param name="image_timeout_s" value="$(arg image_timeout_s)"/>
    <param name="sync_slop_s" value="$(arg sync_slop_s)"/>
    <param name="sync_wait_s" value="$(arg sync_wait_s)"/>
    <param name="autostart" value="$(arg autostart)"/>
    <param name="use_camera_info" value="$(arg use_camera_info)"/>
    <param name="publish_when_idle" value="$(arg publish_when_idle)"/>
    <param name="monitor_port" value="$(arg monitor_port)"/>
  </node>
</launch>
