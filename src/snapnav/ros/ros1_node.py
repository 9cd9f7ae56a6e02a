"""The snapnav ROS 1 node (rospy): homing, supervisor and arbiter in one process.

Run it with the project's Python (the venv), which reaches Debian's rospy packages through
``/usr/lib/python3/dist-packages`` appended to ``sys.path`` here, at the ROS edge only and after
the venv's own packages, so the venv's NumPy and OpenCV are the ones loaded. Two threads drive
the adapter: this one steps frames (:meth:`NavigatorAdapter.process`) that a second one has
converted and described (:meth:`NavigatorAdapter.describe_stage`: describing frame t+1 overlaps
stepping frame t), and a ``rospy.Timer`` at ``~rate_hz`` makes sure a command goes out every
tick (:meth:`NavigatorAdapter.control_tick`)::

    python -m snapnav.ros.ros1_node _config:=snapnav.yaml _map:=hallway.snapmap

Subscribed: ``~image_topic`` (sensor_msgs/Image, default ``/camera/rgb/image_raw``),
``~depth_topic`` (``/camera/depth/image_raw``; empty to disable), ``~camera_info_topic``
(``/camera/rgb/camera_info``), ``~joy_topic`` (sensor_msgs/Joy, ``/joy``),
``~operator_cmd_topic`` (geometry_msgs/Twist, ``/teleop/cmd_vel``) and, when set, ``~imu_topic``
(sensor_msgs/Imu: its orientation's heading goes with the frames stamped near it).
Published: ``~cmd_topic``
(geometry_msgs/Twist, ``/cmd_vel``; at least every control tick, ``~rate_hz``), optionally
``~cmd_stamped_topic`` (geometry_msgs/TwistStamped, stamped with the command's image),
``~state`` (std_msgs/String), ``~node_index`` (std_msgs/Int32), ``~homing_magnitude``
(std_msgs/Float32), ``~diagnostics`` (diagnostic_msgs/DiagnosticArray). Services: ``~start_teach``,
``~stop_teach``, ``~stop`` (std_srvs/Trigger), ``~start_repeat`` (std_srvs/SetBool: ``data`` true
localizes first). Everything else is :class:`snapnav.ros.adapter.NavigatorAdapter`; see
``docs/ros.md``.
"""

from __future__ import annotations

import contextlib
import importlib
import sys
import threading
from collections.abc import Sequence
from typing import Any

DIST_PACKAGES = "/usr/lib/python3/dist-packages"


def import_rospy() -> Any:
    """Import rospy from Debian's packages, appending (never prepending) their path."""
    if DIST_PACKAGES not in sys.path:
        sys.path.append(DIST_PACKAGES)
    import rospy

    return rospy


def _params(rospy: Any) -> dict[str, Any]:
    from snapnav.ros.adapter import NODE_PARAMETERS, adapter_params

    values = {k: rospy.get_param(f"~{k}", v) for k, v in NODE_PARAMETERS.items()}
    return {**values, "adapter": adapter_params(values)}


def _settings(config: str) -> Any:
    from snapnav.config import Settings, read_config

    if config:
        return read_config(config)
    from snapnav.core.navigator import NavigatorConfig

    return Settings(camera=None, navigator=NavigatorConfig())


def main(argv: Sequence[str] | None = None) -> int:
    rospy = import_rospy()
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import Twist, TwistStamped
    from sensor_msgs.msg import CameraInfo, Image, Imu, Joy
    from std_msgs.msg import Float32, Int32, String
    from std_srvs.srv import SetBool, SetBoolResponse, Trigger, TriggerResponse

    from snapnav.errors import SnapnavError
    from snapnav.io.messages import fill_twist
    from snapnav.ros import obstacle
    from snapnav.ros.adapter import NavigatorAdapter, Publishers, TickPublisher

    rospy.init_node("snapnav", argv=list(argv) if argv is not None else sys.argv)
    p = _params(rospy)
    try:
        settings = _settings(p["config"])
        adapter = NavigatorAdapter(settings, p["adapter"], clock=rospy.get_time)
    except SnapnavError as exc:
        rospy.logfatal(f"snapnav: {exc}")
        return 2

    big = 2**24  # room for a full image in the socket buffer: no queueing behind a partial one
    rospy.Subscriber(p["image_topic"], Image, adapter.on_image, queue_size=2, buff_size=big)
    if p["depth_topic"]:
        rospy.Subscriber(p["depth_topic"], Image, adapter.on_depth, queue_size=2, buff_size=big)
    if p["camera_info_topic"]:
        info_cb = _guarded(rospy, adapter.on_camera_info)
        rospy.Subscriber(p["camera_info_topic"], CameraInfo, info_cb, queue_size=2)
    if p["joy_topic"]:
        rospy.Subscriber(p["joy_topic"], Joy, _guarded(rospy, adapter.on_joy), queue_size=10)
    if p["imu_topic"]:
        rospy.Subscriber(p["imu_topic"], Imu, _guarded(rospy, adapter.on_imu), queue_size=50)
    if p["operator_cmd_topic"]:
        rospy.Subscriber(
            p["operator_cmd_topic"], Twist, _guarded(rospy, adapter.on_operator_twist),
            queue_size=10,
        )  # fmt: skip
    cmd_pub = rospy.Publisher(p["cmd_topic"], Twist, queue_size=1)
    stamped_pub = (
        rospy.Publisher(p["cmd_stamped_topic"], TwistStamped, queue_size=10)  # a record: keep all
        if p["cmd_stamped_topic"]
        else None
    )
    state_pub = rospy.Publisher("~state", String, queue_size=1, latch=True)
    index_pub = rospy.Publisher("~node_index", Int32, queue_size=1)
    magnitude_pub = rospy.Publisher("~homing_magnitude", Float32, queue_size=1)
    diag_pub = rospy.Publisher("~diagnostics", DiagnosticArray, queue_size=1)

    def trigger(fn: Any) -> Any:
        def handle(_req: Any) -> Any:
            ok, message = fn()
            (rospy.loginfo if ok else rospy.logwarn)(f"snapnav: {message}")
            return TriggerResponse(success=ok, message=message)

        return handle

    def start_repeat(req: Any) -> Any:
        ok, message = adapter.start_repeat(localize=bool(req.data))
        (rospy.loginfo if ok else rospy.logwarn)(f"snapnav: {message}")
        return SetBoolResponse(success=ok, message=message)

    def publish_cmd(twist: Any, stamp: float) -> None:
        cmd_pub.publish(fill_twist(Twist(), twist))
        if stamped_pub is not None:
            msg = TwistStamped()
            msg.header.stamp = rospy.Time.from_sec(stamp)
            fill_twist(msg.twist, twist)
            stamped_pub.publish(msg)

    adapter.sink = TickPublisher(
        Publishers(
            cmd=publish_cmd,
            state=lambda state: state_pub.publish(String(data=state)),
            node_index=lambda index: index_pub.publish(Int32(data=index)),
            magnitude=lambda m: magnitude_pub.publish(Float32(data=m)),
            warn=rospy.logwarn,
        )
    )
    rospy.Service("~start_teach", Trigger, trigger(adapter.start_teach))
    rospy.Service("~stop_teach", Trigger, trigger(adapter.stop_teach))
    rospy.Service("~stop", Trigger, trigger(adapter.stop))
    rospy.Service("~start_repeat", SetBool, start_repeat)

    if p["autostart"] in ("repeat", "localize"):
        ok, message = adapter.start_repeat(localize=p["autostart"] == "localize")
        (rospy.loginfo if ok else rospy.logerr)(f"snapnav: autostart: {message}")

    monitor = _monitor(rospy, p, adapter)
    obstacle.install_ros1(rospy, adapter)  # /snapnav/obstacle, fed from each step
    period = p["adapter"].period_s

    def control_tick(_event: Any) -> None:
        try:
            adapter.control_tick()
        except Exception as exc:  # the timer thread must live on: log and keep ticking
            rospy.logerr_throttle(5.0, f"snapnav: control tick failed: {exc!r}")

    def diagnostics(_event: Any) -> None:
        diag_pub.publish(_diagnostic_array(rospy, adapter.diagnostics()))

    def describe_loop() -> None:  # the pipeline's first stage: describe t+1 while t is stepped
        while not rospy.is_shutdown():
            try:
                adapter.describe_stage(block_s=period)
            except Exception as exc:  # keep describing: log and go on with the next frame
                rospy.logerr_throttle(5.0, f"snapnav: describing failed: {exc!r}")

    describer = threading.Thread(target=describe_loop, name="snapnav-describe", daemon=True)
    describer.start()
    timers = [rospy.Timer(rospy.Duration.from_sec(period), control_tick)]
    if float(p["diagnostics_period_s"]) > 0:
        diag_period = rospy.Duration.from_sec(float(p["diagnostics_period_s"]))
        timers.append(rospy.Timer(diag_period, diagnostics))
    rospy.loginfo(
        f"snapnav: listening on {p['image_topic']}, commanding {p['cmd_topic']} "
        f"(map {p['adapter'].map_path})"
    )
    try:
        while not rospy.is_shutdown():
            if monitor is not None:
                _obey(rospy, monitor[0], adapter)
            adapter.process(block_s=period)
    except rospy.ROSInterruptException:
        pass
    finally:
        for timer in timers:
            timer.shutdown()
        _, message = adapter.stop()
        adapter.close()
        with contextlib.suppress(rospy.ROSException):
            cmd_pub.publish(Twist())  # a last zero command, if the connection still stands
        rospy.loginfo(f"snapnav: shut down ({message})")
        if monitor is not None:
            monitor[1].close()
    return 0


def _diagnostic_array(rospy: Any, diag: Any) -> Any:
    """A ``diagnostic_msgs/DiagnosticArray`` of one status, ``snapnav: node``."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    array = DiagnosticArray()
    array.header.stamp = rospy.Time.now()
    status = DiagnosticStatus(level=int(diag.level), name="snapnav: node",
                              message=diag.message, hardware_id="snapnav")  # fmt: skip
    status.values = [KeyValue(key=k, value=v) for k, v in diag.values]
    array.status = [status]
    return array


def _monitor(rospy: Any, p: dict[str, Any], adapter: Any) -> tuple[Any, Any] | None:
    """The live monitor page when ``~monitor_port`` > 0 (imported only then: an edge)."""
    port = int(p.get("monitor_port", 0) or 0)
    if port <= 0:
        return None
    monitor = importlib.import_module("snapnav.monitor")  # lazily: the node runs without it
    hub = monitor.MonitorHub()
    hub.capabilities = frozenset(monitor.COMMANDS)
    token = str(p.get("monitor_token", "") or "") or None
    server = monitor.serve(hub, str(p.get("monitor_host", "127.0.0.1")), port, token)
    adapter.monitor = hub
    rospy.loginfo(f"snapnav: monitor page at {server.url}")
    return hub, server


def _obey(rospy: Any, hub: Any, adapter: Any) -> None:
    """Apply the page's requests before the tick, so a stop zeroes this tick's command."""
    for command in hub.commands():
        if command == "stop":
            _, message = adapter.stop()
        elif command == "start_teach":
            hub.clear_stop()
            _, message = adapter.start_teach()
        elif command == "stop_teach":
            _, message = adapter.stop_teach()
        else:
            hub.clear_stop()
            _, message = adapter.start_repeat(localize=True)
        hub.set_mode(adapter.mode.value)
        hub.publish(None if adapter.mode.value != "idle" else _Idle(float(rospy.get_time())))
        rospy.loginfo(f"snapnav: monitor {command}: {message}")


def _guarded(rospy: Any, fn: Any) -> Any:
    """A callback that logs bad messages instead of raising into rospy's thread."""
    from snapnav.errors import SnapnavError

    def callback(msg: Any) -> None:
        try:
            fn(msg)
        except SnapnavError as exc:
            rospy.logwarn_throttle(5.0, f"snapnav: ignored a message: {exc}")

    return callback


if __name__ == "__main__":
    sys.exit(main())


class _Idle:
    """What the page shows after a stop: the node is idle."""

    def __init__(self, stamp: float) -> None:
        self.stamp = stamp
        self.state = "idle"
