"""The snapnav ROS 2 node (rclpy): the same adapter as the ROS 1 node, wired to rclpy.

Only wiring lives here; message conversion (:mod:`snapnav.io.messages`) and all behaviour
(:class:`snapnav.ros.adapter.NavigatorAdapter`) are shared with the ROS 1 node and tested
without ROS. rclpy is not installable on the development machine, so **this file is not run by
the test suite** (docs/ros.md says what is tested). Run it in a sourced ROS 2 environment whose
Python also sees snapnav (e.g. ``pip install`` into a venv created with
``--system-site-packages``)::

    python -m snapnav.ros.ros2_node --ros-args -p config:=snapnav.yaml -p map:=hallway.snapmap

Parameters, topics and services have the same names as in ROS 1, without the ``~``:
``image_topic``, ``depth_topic``, ``camera_info_topic``, ``joy_topic``, ``imu_topic``,
``operator_cmd_topic``,
``cmd_topic``, ``cmd_stamped_topic``, ``config``, ``map``, ``rate_hz``, ``image_timeout_s``,
``operator_timeout_s``, ``sync_slop_s``, ``sync_wait_s``, ``use_camera_info``,
``publish_when_idle``, ``imu_max_age_s``, ``autostart``, ``diagnostics_period_s``; publishers
``~/state``,
``~/node_index``, ``~/homing_magnitude``, ``~/diagnostics``; services ``~/start_teach``,
``~/stop_teach``, ``~/stop`` (std_srvs/Trigger) and ``~/start_repeat`` (std_srvs/SetBool).
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Sequence
from typing import Any


def main(argv: Sequence[str] | None = None) -> int:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from geometry_msgs.msg import Twist, TwistStamped
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import CameraInfo, Image, Imu, Joy
    from std_msgs.msg import Float32, Int32, String
    from std_srvs.srv import SetBool, Trigger

    from snapnav.config import Settings, read_config
    from snapnav.io.messages import fill_twist
    from snapnav.ros import obstacle
    from snapnav.ros.adapter import (
        NODE_PARAMETERS,
        NavigatorAdapter,
        Publishers,
        TickPublisher,
        adapter_params,
    )

    rclpy.init(args=list(argv) if argv is not None else sys.argv)
    node = rclpy.create_node("snapnav")
    values = {k: node.declare_parameter(k, v).value for k, v in NODE_PARAMETERS.items()}
    clock = node.get_clock()

    def now() -> float:
        return float(clock.now().nanoseconds) * 1e-9

    if values["config"]:
        settings = read_config(values["config"])
    else:
        from snapnav.core.navigator import NavigatorConfig

        settings = Settings(camera=None, navigator=NavigatorConfig())
    adapter = NavigatorAdapter(settings, adapter_params(values), clock=now)
    log = node.get_logger()

    def guarded(fn: Any) -> Any:
        def callback(msg: Any) -> None:
            try:
                fn(msg)
            except Exception as exc:  # a bad message must not kill the executor
                log.warning(f"snapnav: ignored a message: {exc}")

        return callback

    sensor = qos_profile_sensor_data
    node.create_subscription(Image, values["image_topic"], adapter.on_image, sensor)
    if values["depth_topic"]:
        node.create_subscription(Image, values["depth_topic"], adapter.on_depth, sensor)
    if values["camera_info_topic"]:
        node.create_subscription(
            CameraInfo, values["camera_info_topic"], guarded(adapter.on_camera_info), sensor
        )
    if values["joy_topic"]:
        node.create_subscription(Joy, values["joy_topic"], guarded(adapter.on_joy), 10)
    if values["imu_topic"]:
        node.create_subscription(Imu, values["imu_topic"], guarded(adapter.on_imu), 50)
    if values["operator_cmd_topic"]:
        node.create_subscription(
            Twist, values["operator_cmd_topic"], guarded(adapter.on_operator_twist), 10
        )
    cmd_pub = node.create_publisher(Twist, values["cmd_topic"], 1)
    state_pub = node.create_publisher(String, "~/state", 1)
    index_pub = node.create_publisher(Int32, "~/node_index", 1)
    magnitude_pub = node.create_publisher(Float32, "~/homing_magnitude", 1)
    diag_pub = node.create_publisher(DiagnosticArray, "~/diagnostics", 1)
    obstacle.install_ros2(node, adapter)  # /snapnav/obstacle, fed from each step
    stamped_topic = values["cmd_stamped_topic"]
    stamped_pub = node.create_publisher(TwistStamped, stamped_topic, 1) if stamped_topic else None

    def trigger(fn: Any) -> Any:
        def handle(_req: Any, response: Any) -> Any:
            response.success, response.message = fn()
            return response

        return handle

    def start_repeat(req: Any, response: Any) -> Any:
        response.success, response.message = adapter.start_repeat(localize=bool(req.data))
        return response

    node.create_service(Trigger, "~/start_teach", trigger(adapter.start_teach))
    node.create_service(Trigger, "~/stop_teach", trigger(adapter.stop_teach))
    node.create_service(Trigger, "~/stop", trigger(adapter.stop))
    node.create_service(SetBool, "~/start_repeat", start_repeat)
    if values["autostart"] in ("repeat", "localize"):
        ok, message = adapter.start_repeat(localize=values["autostart"] == "localize")
        (log.info if ok else log.error)(f"snapnav: autostart: {message}")

    def publish_cmd(twist: Any, stamp: float) -> None:
        cmd_pub.publish(fill_twist(Twist(), twist))
        if stamped_pub is not None:
            msg = TwistStamped()
            msg.header.stamp.sec = int(stamp)
            msg.header.stamp.nanosec = round((stamp - int(stamp)) * 1e9) % 1_000_000_000
            fill_twist(msg.twist, twist)
            stamped_pub.publish(msg)

    adapter.sink = TickPublisher(
        Publishers(
            cmd=publish_cmd,
            state=lambda state: state_pub.publish(String(data=state)),
            node_index=lambda index: index_pub.publish(Int32(data=index)),
            magnitude=lambda m: magnitude_pub.publish(Float32(data=m)),
            warn=log.warning,
        )
    )

    def diagnostics() -> None:
        diag = adapter.diagnostics()
        status = DiagnosticStatus(level=bytes([diag.level]), name="snapnav: node",
                                  message=diag.message, hardware_id="snapnav")  # fmt: skip
        status.values = [KeyValue(key=k, value=v) for k, v in diag.values]
        array = DiagnosticArray(status=[status])
        array.header.stamp = clock.now().to_msg()
        diag_pub.publish(array)

    period = adapter.params.period_s
    node.create_timer(period, adapter.control_tick)  # a command every tick (as in ROS 1)
    if float(values["diagnostics_period_s"]) > 0:
        node.create_timer(float(values["diagnostics_period_s"]), diagnostics)
    # callbacks and timers on the executor's thread, the frame loop on this one (as in ROS 1)
    spinner = threading.Thread(target=rclpy.spin, args=(node,), daemon=True)
    spinner.start()

    def describe_loop() -> None:  # the pipeline's first stage, as in ROS 1
        while rclpy.ok():
            try:
                adapter.describe_stage(block_s=period)
            except Exception as exc:
                log.error(f"snapnav: describing failed: {exc!r}")

    threading.Thread(target=describe_loop, name="snapnav-describe", daemon=True).start()
    try:
        while rclpy.ok():
            adapter.process(block_s=period)
    except KeyboardInterrupt:
        pass
    finally:
        adapter.close()
        if rclpy.ok():
            cmd_pub.publish(Twist())
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
