"""What a snapnav ROS node does, without the middleware: the ROS-agnostic adapter.

(Over 500 lines: one class, whose inputs, service handlers, frame step and control tick share
its state; synchronization, the output stage and the diagnostics are their own modules.)

:class:`NavigatorAdapter` takes messages (duck-typed, converted by :mod:`snapnav.io.messages`),
service calls and a clock, and returns what to publish. The ROS 1 node
(:mod:`snapnav.ros.ros1_node`) and the ROS 2 node (:mod:`snapnav.ros.ros2_node`) only wire
subscriptions, publishers, services and two threads to it, so everything here is shared and
tested without ROS. All navigation logic stays in the core
(:class:`snapnav.core.navigator.Navigator`); this class only decides *when* to call it and what to
do when there is nothing to call it with:

- **one process, three stages**: homing, supervisor and arbiter run in-process in the Navigator
  (the thesis ran three ROS nodes, ch. 3). No image is copied between processes, there is one
  clock, and one place where the image watchdog lives;
- **synchronized RGB-D**: image, depth and camera info are paired by stamp
  (:class:`snapnav.ros.sync.ApproximateSync`, message_filters' ApproximateTime rule with
  ``sync_slop_s``); an image whose depth never comes is used without it after ``sync_wait_s``;
- **newest frame wins**: a synchronized frame waits in a one-slot mailbox
  (:class:`snapnav.runtime.realtime.LatestFrame`); :meth:`NavigatorAdapter.process` converts and
  steps the newest, so a slow step drops frames instead of queueing latency, and publishes its
  command at once;
- **a command every control tick**: :meth:`NavigatorAdapter.control_tick`, called by a timer at
  ``rate_hz``, publishes whenever no frame did during the last period — the last command
  between frames, :meth:`Navigator.idle` once frames stall (the arbiter's watchdog ramps), a
  ramp to zero while a long step (localizing, double-checking) keeps the Navigator busy, zero
  after ``image_timeout_s`` without images (image watchdog), the operator's command while idle;
- **one output stage**: every command passes :class:`snapnav.ros.output.CommandSmoother` (the
  arbiter's rate limits and clipping), so neither a stop nor an operator's command jumps;
- **operator priority**: a joystick (dead-man button held) or operator ``cmd_vel`` overrides
  autonomy, passed to the Navigator's arbiter with each frame, and forwarded between frames.
"""

from __future__ import annotations

import enum
import math
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from snapnav.config import Settings, map_metadata
from snapnav.core.arbiter.config import LimitsConfig
from snapnav.core.camera import CameraModel, forward_looking_pose
from snapnav.core.frame import Frame
from snapnav.errors import SnapnavError
from snapnav.io.messages import (
    camera_info_to_model,
    depth_to_metres,
    image_to_bgr_or_gray,
    imu_to_heading,
    imu_to_yaw_rate,
    joy_to_twist,
    stamp_to_seconds,
    twist_to_array,
)
from snapnav.ros.diagnostics import Diagnostics, NodeMeter
from snapnav.ros.headings import HeadingBuffer
from snapnav.ros.output import CommandSmoother
from snapnav.ros.sync import PARTNERS, ApproximateSync, SyncedFrame
from snapnav.runtime.realtime import LatestFrame

FloatArray = NDArray[np.float64]
ZERO = np.zeros(6)


class Mode(enum.Enum):
    """What the node is doing."""

    IDLE = "idle"  # forwards the operator's commands, otherwise zero
    TEACH = "teach"  # records a map while the operator drives
    REPEAT = "repeat"  # localizes (optionally) and drives the taught path


@dataclass(frozen=True)
class AdapterParams:
    """Node parameters that are not navigation options (those are in the config file).

    Attributes:
        map_path: the map file taught into (start_teach) and repeated from (start_repeat).
        rate_hz: control tick rate: at least one ``cmd_vel`` per tick (one per processed frame
            when frames come faster).
        image_timeout_s: while repeating, no image for this long ramps the command to zero
            (image watchdog).
        operator_timeout_s: an operator command counts for this long after it arrived when no
            frame comes to carry it to the arbiter.
        sync_slop_s: image, depth and camera info whose stamps spread less than this are one
            frame (message_filters' ApproximateTime ``slop``).
        sync_wait_s: the longest an image waits (node clock) for a depth image or camera info
            that may still come; then it is used without (counted in the diagnostics).
        sync_roles: the partners awaited: ``"depth"``, ``"info"`` (an empty topic drops one).
        use_camera_info: take the intrinsics from CameraInfo even when the config has a camera
            (the config's pose on the robot and depth model are kept).
        publish_when_idle: publish ``cmd_vel`` (zero or the operator's) while idle; set False
            when another node owns ``cmd_vel`` until a run starts.
        imu_max_age_s: a frame takes the heading of the IMU message stamped nearest it when
            that is at most this far from the frame's stamp (``imu_topic``; else none).
    """

    map_path: str = "snapnav.snapmap"
    rate_hz: float = 20.0
    image_timeout_s: float = 0.5
    operator_timeout_s: float = 0.5
    sync_slop_s: float = 0.02
    sync_wait_s: float = 0.1
    sync_roles: tuple[str, ...] = PARTNERS
    use_camera_info: bool = False
    publish_when_idle: bool = True
    imu_max_age_s: float = 0.05

    def __post_init__(self) -> None:
        for name in ("rate_hz", "image_timeout_s", "operator_timeout_s", "sync_slop_s",
                     "imu_max_age_s"):  # fmt: skip
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise SnapnavError(f"parameter {name} must be a positive number, got {v!r}")
        if not (math.isfinite(self.sync_wait_s) and self.sync_wait_s >= 0):
            raise SnapnavError(f"parameter sync_wait_s must be >= 0, got {self.sync_wait_s!r}")

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz


#: The nodes' parameters and defaults (``~name`` in ROS 1, ``name`` in ROS 2).
NODE_PARAMETERS: dict[str, Any] = {
    "image_topic": "/camera/rgb/image_raw",
    "depth_topic": "/camera/depth/image_raw",  # "" disables depth
    "camera_info_topic": "/camera/rgb/camera_info",  # "" ignores CameraInfo
    "joy_topic": "/joy",  # "" disables the joystick
    "imu_topic": "",  # sensor_msgs/Imu whose orientation gives the heading; "" disables
    "operator_cmd_topic": "/teleop/cmd_vel",  # "" disables operator Twist input
    "cmd_topic": "/cmd_vel",
    "cmd_stamped_topic": "",  # "" disables; TwistStamped stamped with the command's image
    "config": "",  # snapnav YAML configuration; "" for the defaults
    "map": AdapterParams.map_path,
    "rate_hz": AdapterParams.rate_hz,
    "image_timeout_s": AdapterParams.image_timeout_s,
    "operator_timeout_s": AdapterParams.operator_timeout_s,
    "sync_slop_s": AdapterParams.sync_slop_s,
    "sync_wait_s": AdapterParams.sync_wait_s,
    "use_camera_info": AdapterParams.use_camera_info,
    "publish_when_idle": AdapterParams.publish_when_idle,
    "imu_max_age_s": AdapterParams.imu_max_age_s,
    "autostart": "",  # "", "repeat" (from the first node) or "localize" (localize, then repeat)
    "diagnostics_period_s": 1.0,  # /snapnav/diagnostics; <= 0 disables
    "monitor_port": 0,  # > 0: serve the live monitor page on this port (snapnav.monitor)
    "monitor_host": "127.0.0.1",  # any other interface needs monitor_token (or gets one)
    "monitor_token": "",
}


def adapter_params(values: dict[str, Any]) -> AdapterParams:
    """:class:`AdapterParams` from node parameter values (keys of :data:`NODE_PARAMETERS`)."""
    v = {**NODE_PARAMETERS, **values}
    roles = tuple(r for r, topic in (("depth", "depth_topic"), ("info", "camera_info_topic"))
                  if v[topic])  # fmt: skip
    return AdapterParams(
        map_path=str(v["map"]), rate_hz=float(v["rate_hz"]),
        image_timeout_s=float(v["image_timeout_s"]),
        operator_timeout_s=float(v["operator_timeout_s"]),
        sync_slop_s=float(v["sync_slop_s"]), sync_wait_s=float(v["sync_wait_s"]),
        sync_roles=roles,
        use_camera_info=bool(v["use_camera_info"]), publish_when_idle=bool(v["publish_when_idle"]),
        imu_max_age_s=float(v["imu_max_age_s"]),
    )  # fmt: skip


@dataclass(frozen=True, eq=False)
class TickOutput:
    """What to publish: one command and the monitoring values with it.

    ``twist`` (6,) goes to ``cmd_vel`` when ``publish`` is True; ``stamp`` is the stamp of the
    image it was computed from (the node clock for a control tick without a frame); ``state``,
    ``node_index`` (-1 when none) and ``magnitude`` (NaN without a homing result, +inf for a failed
    one) are monitoring. ``source`` says who decided the command: ``"navigator"`` (a frame),
    ``"idle"`` (``Navigator.idle``: frames stalled), ``"operator"``, ``"watchdog"``, ``"hold"``
    (between frames), ``"busy"`` (the Navigator is busy with a long step), ``"error"`` or
    ``"stop"`` (no run). ``log`` holds messages for the node's log.
    """

    twist: FloatArray
    publish: bool
    mode: Mode
    state: str
    node_index: int
    magnitude: float
    source: str
    stamp: float = math.nan
    log: tuple[str, ...] = ()


@dataclass(frozen=True)
class Publishers:
    """The node's outputs as plain callables, so that the ROS 1 and ROS 2 nodes share one
    publishing step (:class:`TickPublisher`) and only wrap their message types.
    ``cmd(twist, stamp)`` publishes ``cmd_vel`` (and the stamped copy, if enabled)."""

    cmd: Callable[[FloatArray, float], None]
    state: Callable[[str], None]
    node_index: Callable[[int], None]
    magnitude: Callable[[float], None]
    warn: Callable[[str], None]


class TickPublisher:
    """Publishes :class:`TickOutput` s through :class:`Publishers` (the state only when it
    changed, index and magnitude only with frames); the adapter calls it under its output lock,
    so commands from the frame thread and the timer go out in order."""

    def __init__(self, pubs: Publishers) -> None:
        self.pubs = pubs
        self.last_state: str | None = None

    def __call__(self, out: TickOutput) -> None:
        for line in out.log:
            self.pubs.warn(f"snapnav: {line}")
        if out.publish:
            self.pubs.cmd(out.twist, out.stamp)
        state = f"{out.mode.value}:{out.state}"
        if state != self.last_state:
            self.pubs.state(state)
            self.last_state = state
        if out.source == "navigator" or out.mode is Mode.IDLE:
            self.pubs.node_index(out.node_index)
            self.pubs.magnitude(float(out.magnitude))


@dataclass
class AdapterStats:
    """Counters of the node (also in ``/snapnav/diagnostics``)."""

    images: int = 0
    frames: int = 0
    frames_with_depth: int = 0
    frames_dropped_stamp: int = 0
    depth_size_mismatch: int = 0
    imu_messages: int = 0
    imu_without_orientation: int = 0
    frames_with_heading: int = 0
    frames_with_yaw_rate: int = 0
    step_errors: int = 0
    watchdog_trips: int = 0
    idle_ticks: int = 0
    busy_ticks: int = 0
    mailbox: dict[str, int] = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class _Prepared:
    """A synchronized frame converted (``frame``; None with ``error`` when conversion failed)
    and, while repeating, already described (``view``)."""

    item: SyncedFrame
    frame: Frame | None
    view: Any | None
    error: str = ""


class NavigatorAdapter:
    """The middleware-free part of a snapnav node (thread-safe inputs, a frame thread calling
    :meth:`process`, a timer calling :meth:`control_tick`).

    ``clock()`` returns the node's time in seconds (``rospy.get_time``, the rclpy clock), so
    simulated time works. ``navigator_factory(camera, navigator_config)`` and ``map_store`` (an
    object with ``create(path, navigator, camera)`` and ``open(path)``) are injectable for tests;
    by default they are :class:`snapnav.core.navigator.Navigator` and
    :class:`snapnav.io.pathmap.PathMap`. ``sink``, if set, is called with every output under the
    output lock (the nodes publish there).
    """

    def __init__(
        self,
        settings: Settings,
        params: AdapterParams | None = None,
        *,
        clock: Callable[[], float],
        navigator_factory: Callable[[CameraModel, Any], Any] | None = None,
        map_store: Any = None,
    ) -> None:
        self.settings = settings
        self.params = p = params or AdapterParams()
        self.clock = clock
        self._navigator_factory = navigator_factory
        self._map_store = map_store
        #: an optional live monitor hub (``publish(step, frame, target_image)``), set by the node
        self.monitor: Any = None
        self.sink: Callable[[TickOutput], None] | None = None
        self._lock = threading.RLock()  # input state (callbacks)
        self._run_lock = threading.RLock()  # the navigator's life cycle: start, step, stop
        self._out_lock = threading.Lock()  # the output stage and publishing order
        self._sync = ApproximateSync(p.sync_slop_s, p.sync_wait_s, p.sync_roles)
        self._frames: LatestFrame[SyncedFrame] = LatestFrame()
        self._prepared: LatestFrame[_Prepared] = LatestFrame()  # the pipeline's second slot
        self._pipelined = False
        self._camera: CameraModel | None = settings.camera
        self._camera_from_info = False
        self._operator: FloatArray | None = None
        self._operator_t = -math.inf
        self._operator_new = False
        self.mode = Mode.IDLE
        self._navigator: Any = None
        self._store: Any = None
        self._last_image_t = -math.inf  # clock time the last image arrived
        self._last_stamp = -math.inf  # stamp of the last frame stepped
        self._last_arrival = -math.inf  # clock time that frame arrived
        self._idle_stamp = -math.inf  # the last stamp given to Navigator.idle
        self._busy_since: float | None = None
        self._interval_s = 0.0  # smoothed interval between frames stepped (node clock)
        self._state = "idle"
        self._node_index = -1
        self._magnitude = math.nan
        self._watchdog_tripped = False
        self.stats = AdapterStats()
        self.meter = NodeMeter()
        limits = getattr(getattr(settings.navigator, "arbiter", None), "limits", None)
        self._smoother = CommandSmoother(limits if isinstance(limits, LimitsConfig) else None)
        self._last_emit_t = -math.inf
        self._headings = HeadingBuffer(p.imu_max_age_s)
        self._yaw_rates = HeadingBuffer(p.imu_max_age_s)  # the gyro's, for a boat's rate loop

    # -- inputs (called from middleware threads) ------------------------------------------------
    def on_imu(self, msg: Any) -> None:
        """A ``sensor_msgs/Imu`` message: its orientation's heading and its yaw rate
        (``angular_velocity.z``), kept for the frames stamped near it
        (:mod:`snapnav.ros.headings`); one without orientation is counted, not kept."""
        heading = imu_to_heading(msg)
        rate = imu_to_yaw_rate(msg)
        stamp = _msg_stamp(msg)
        with self._lock:
            self.stats.imu_messages += 1
            if heading is None:
                self.stats.imu_without_orientation += 1
        if stamp is not None:
            self._headings.add(stamp, heading)
            self._yaw_rates.add(stamp, rate)

    def on_image(self, msg: Any) -> None:
        """A camera image message; queued for synchronization (converted in :meth:`process`)."""
        self._add("image", msg)

    def on_depth(self, msg: Any) -> None:
        """A depth image registered to the camera image (16UC1 mm or 32FC1 m)."""
        self._add("depth", msg)

    def on_camera_info(self, msg: Any) -> None:
        """Adopt the camera model of the first CameraInfo (unless the config has a camera)."""
        with self._lock:
            self._adopt_camera(msg)
        self._add("info", msg)

    def _add(self, role: str, msg: Any) -> None:
        with self._lock:
            now = self.clock()
            if role == "image":
                self._last_image_t = now
                self.stats.images += 1
                self.meter.image(now)
            ready = self._sync.add(role, _msg_stamp(msg) or now, msg, now)
        for item in ready:
            self._frames.put(item)

    def _adopt_camera(self, msg: Any) -> None:
        if self._camera_from_info:
            return
        if self._camera is not None and not self.params.use_camera_info:
            return
        base = self._camera
        T = base.T_robot_camera if base is not None else forward_looking_pose((0, 0, 0.3))
        depth = base.depth if base is not None else None
        self._camera = camera_info_to_model(msg, T_robot_camera=T, depth=depth)
        self._camera_from_info = True

    def on_joy(self, msg: Any) -> None:
        twist = joy_to_twist(msg, self.settings.joy)
        self._set_operator(twist)

    def on_operator_twist(self, msg: Any) -> None:
        self._set_operator(twist_to_array(msg))

    def _set_operator(self, twist: FloatArray | None) -> None:
        with self._lock:
            self._operator = twist
            self._operator_t = self.clock()
            self._operator_new = twist is not None

    @property
    def camera(self) -> CameraModel | None:
        return self._camera

    # -- services ------------------------------------------------------------------------------
    def _navigator_for(self, camera: CameraModel) -> Any:
        if self._navigator_factory is not None:
            return self._navigator_factory(camera, self.settings.navigator)
        from snapnav.core.navigator import Navigator  # lazily: the core façade loads OpenCV

        return Navigator(camera, self.settings.navigator)

    def _store_api(self) -> Any:
        if self._map_store is not None:
            return self._map_store
        return _PathMapStore()

    def start_teach(self) -> tuple[bool, str]:
        """Start recording a new map at ``params.map_path`` (refused if the file exists)."""
        with self._run_lock:
            if self.mode is not Mode.IDLE:
                return False, f"cannot start teach while {self.mode.value}; call stop first"
            if self._camera is None:
                return False, "no camera model yet: no CameraInfo received and none in the config"
            path = Path(self.params.map_path)
            if path.exists():
                return False, f"map {path} exists already; choose another ~map or remove it"
            try:
                nav = self._navigator_for(self._camera)
                store = self._store_api().create(path, nav, self._camera)
                nav.start_teach(store)
            except (SnapnavError, OSError) as exc:
                return False, f"cannot start teach: {exc}"
            self._navigator, self._store, self.mode = nav, store, Mode.TEACH
            self._reset_run()
            return True, f"teaching into {path}"

    def start_repeat(self, localize: bool = True) -> tuple[bool, str]:
        """Repeat the map at ``params.map_path``, localizing first unless ``localize`` is False."""
        with self._run_lock:
            if self.mode is not Mode.IDLE:
                return False, f"cannot start repeat while {self.mode.value}; call stop first"
            path = Path(self.params.map_path)
            # experiences.auto: the repeat may record an experience of its own into the map
            experiences = getattr(self.settings.navigator, "experiences", None)
            record = bool(getattr(experiences, "auto", False))
            try:
                store = (
                    self._store_api().open(path, writable=True)
                    if record
                    else self._store_api().open(path)
                )
            except (SnapnavError, OSError) as exc:
                return False, f"cannot open map {path}: {exc}"
            camera = self._camera or store.metadata.camera
            try:
                nav = self._navigator_for(camera)
                nav.start_repeat(store, localize=localize)
            except (SnapnavError, OSError) as exc:
                store.close()
                return False, f"cannot start repeat: {exc}"
            self._navigator, self._store, self.mode = nav, store, Mode.REPEAT
            self._reset_run()
            how = "localizing first" if localize else "from the first node"
            name = getattr(nav, "recording_experience", None)
            also = f"; recording the weak nodes as experience {name}" if name else ""
            return True, f"repeating {path} ({len(store)} nodes), {how}{also}"

    def stop(self) -> tuple[bool, str]:
        """Stop teach (the map is closed and kept) or repeat; the robot is commanded to stop."""
        with self._run_lock:
            mode, nav, store = self.mode, self._navigator, self._store
            self.mode, self._navigator, self._store = Mode.IDLE, None, None
            self._state, self._node_index, self._magnitude = "idle", -1, math.nan
            if mode is Mode.IDLE:
                return True, "already idle"
            message = f"stopped {mode.value}"
            try:
                if mode is Mode.TEACH and nav is not None:
                    nav.stop_teach()
                    message += f"; map {self.params.map_path} has {len(store)} nodes"
                elif nav is not None and callable(getattr(nav, "stop", None)):
                    nav.stop()
            except SnapnavError as exc:
                message += f"; stopping teach failed: {exc}"
            finally:
                if store is not None:
                    store.close()
            return True, message

    def stop_teach(self) -> tuple[bool, str]:
        with self._run_lock:
            if self.mode is not Mode.TEACH:
                return False, f"not teaching (mode {self.mode.value})"
        return self.stop()

    def _reset_run(self) -> None:
        self._last_stamp = self._idle_stamp = self._last_arrival = -math.inf
        self._interval_s = 0.0
        self._watchdog_tripped = False
        self._state, self._node_index, self._magnitude = self.mode.value, -1, math.nan

    # -- the frame step (the frame thread) -------------------------------------------------------
    def _take(self, block_s: float) -> SyncedFrame | None:
        """The newest synchronized frame, waiting up to ``block_s``; images whose partners are
        overdue are released on the way."""
        import time

        deadline = time.monotonic() + max(block_s, 0.0)
        while True:
            with self._lock:
                released = self._sync.expire(self.clock())
                pending = self._sync.next_deadline() is not None
            for synced in released:
                self._frames.put(synced)
            left = deadline - time.monotonic()
            # poll in small steps while an image waits for its partners (they may never come)
            wait = min(left, 0.005) if pending else left
            item = self._frames.take(timeout=max(wait, 0.0))
            if item is not None or left <= 0:
                return item

    def describe_stage(self, block_s: float = 0.0) -> bool:
        """The first stage of the frame pipeline, on a thread of its own: convert the newest
        synchronized frame and, while repeating, describe it (features, depth per keypoint), so
        that describing frame t+1 overlaps stepping frame t on another core (OpenCV releases
        the GIL). Once this runs, :meth:`process` steps what it prepared. Returns whether a
        frame was prepared."""
        self._pipelined = True
        item = self._take(block_s)
        if item is None:
            return False
        self._prepared.put(self._prepare(item))
        return True

    def _prepare(self, item: SyncedFrame) -> _Prepared:
        try:
            frame = self._build_frame(item)
        except SnapnavError as exc:
            return _Prepared(item, None, None, str(exc))
        nav = self._navigator
        if self.mode is not Mode.REPEAT or nav is None:
            return _Prepared(item, frame, None)  # teaching keeps the image for the thumbnail
        try:
            if frame.heading_rad is None:
                view = nav.homing.describe(frame.image, frame.depth, item.stamp)
            else:
                view = nav.homing.describe(
                    frame.image, frame.depth, item.stamp, heading_rad=frame.heading_rad
                )
            return _Prepared(item, frame, view)
        except (SnapnavError, AttributeError):
            return _Prepared(item, frame, None)  # the step describes it again and says why

    def process(self, block_s: float = 0.0) -> TickOutput | None:
        """Step the newest synchronized frame (waiting up to ``block_s`` for one) and publish its
        command; None when no frame came or none is needed (idle). With :meth:`describe_stage`
        running on another thread, the frame comes described from there."""
        if self._pipelined:
            prepared = self._prepared.take(timeout=max(block_s, 0.0))
        else:
            item = self._take(block_s)
            prepared = self._prepare(item) if item is not None else None
        if prepared is None:
            return None
        with self._run_lock:
            self._busy_since = self.clock()
            try:
                return self._frame_tick(prepared)
            finally:
                self._busy_since = None

    def _build_frame(self, item: SyncedFrame) -> Frame:
        image = image_to_bgr_or_gray(item.image)
        depth = None
        if item.depth is not None:
            d = depth_to_metres(item.depth)
            if d.shape == image.shape[:2]:
                depth = d
            else:
                self.stats.depth_size_mismatch += 1
        heading = self._headings.at(item.stamp)
        if heading is not None:
            self.stats.frames_with_heading += 1
        rate = self._yaw_rates.at(item.stamp)
        if rate is not None:
            self.stats.frames_with_yaw_rate += 1
        return Frame(
            image=image, stamp=item.stamp, depth=depth, heading_rad=heading, yaw_rate_radps=rate
        )

    def _frame_tick(self, prepared: _Prepared) -> TickOutput | None:
        item = prepared.item
        log: list[str] = []
        with self._lock:
            now = self.clock()
            mode, nav = self.mode, self._navigator
            operator_active = self._operator_active(now)
            operator_new = self._operator if self._operator_new else None
            self._operator_new = False
            held = self._operator if operator_active else None
        if mode is Mode.IDLE or nav is None:
            return None
        stamp = item.stamp
        if stamp <= self._last_stamp or stamp <= self._idle_stamp:
            self.stats.frames_dropped_stamp += 1
            log.append(f"dropped an image whose stamp {stamp} does not increase")
            return self._emit(self._smoother.last, "hold", now, log=log)
        if math.isfinite(self._last_arrival):  # the frames' interval, for stall detection
            gap = min(item.arrived - self._last_arrival, self.params.image_timeout_s)
            k = 0.2 if self._interval_s > 0 else 1.0
            self._interval_s += k * (max(gap, 0.0) - self._interval_s)
        prev, self._last_stamp, self._last_arrival = self._last_stamp, stamp, item.arrived
        try:
            frame = prepared.frame
            if frame is None:
                raise SnapnavError(prepared.error)
            if mode is Mode.TEACH:  # the operator's command in effect, or stand still
                step = nav.teach_step(frame, held if held is not None else ZERO)
            else:
                view = prepared.view
                gyro = (
                    {} if frame.yaw_rate_radps is None else {"yaw_rate_radps": frame.yaw_rate_radps}
                )
                step = nav.step(view if view is not None else frame, operator_new, **gyro)
            twist = self._read_step(step)
            if self.monitor is not None:
                self.monitor.publish(step, frame, _snapshot(nav, step))
            self.stats.frames += 1
            self.stats.frames_with_depth += frame.depth is not None
            if self._watchdog_tripped:
                log.append("images are back: watchdog released")
                self._watchdog_tripped = False
        except SnapnavError as exc:
            self.stats.step_errors += 1
            log.append(f"frame at {stamp:.3f} not used: {exc}")
            return self._emit(ZERO, "error", self.clock(), log=log)
        now = self.clock()
        self.meter.frame(now, stamp, item.arrived, frame.depth is not None)
        dt = stamp - prev if math.isfinite(prev) else 0.0
        return self._emit(twist, "navigator", now, min_dt_s=dt, stamp=stamp, log=log)

    # -- the control tick (the timer) -----------------------------------------------------------
    def _operator_active(self, now: float) -> bool:
        return (
            self._operator is not None and now - self._operator_t <= self.params.operator_timeout_s
        )

    def control_tick(self, force: bool = False) -> TickOutput | None:
        """The timer's tick: publish a command unless a frame did within the last period
        (``force``: publish anyway). See the module docstring for what it publishes."""
        now = self.clock()
        with self._out_lock:
            if not force and now - self._last_emit_t < 0.9 * self.params.period_s:
                return None
        with self._lock:
            operator = self._operator if self._operator_active(now) else None
        if not self._run_lock.acquire(blocking=False):  # a long step (localizing) is running
            self.stats.busy_ticks += 1
            busy_s = now - (self._busy_since if self._busy_since is not None else now)
            if operator is not None:
                return self._emit(operator, "operator", now)
            if busy_s < 2.0 * self.params.period_s:
                return self._emit(self._smoother.last, "hold", now)
            return self._emit(ZERO, "busy", now)  # ramps down within the limits
        try:
            return self._idle_tick(now, operator)
        finally:
            self._run_lock.release()

    def _idle_tick(self, now: float, operator: FloatArray | None) -> TickOutput:
        log: list[str] = []
        mode, nav = self.mode, self._navigator
        if mode is Mode.IDLE or nav is None:
            if operator is not None:
                return self._emit(operator, "operator", now)
            return self._emit(ZERO, "stop", now)
        stale = now - self._last_image_t > self.params.image_timeout_s
        if mode is Mode.REPEAT and stale and operator is None:
            if not self._watchdog_tripped:
                self.stats.watchdog_trips += 1
                self._watchdog_tripped = True
                gap = now - self._last_image_t
                log.append(
                    f"no image for {gap:.2f} s: stopping the robot"
                    if math.isfinite(gap)
                    else "no image yet: the robot stands still"
                )
            self._idle(now, operator)  # keeps the arbiter's clock and watchdog running
            return self._emit(ZERO, "watchdog", now, log=log)
        stalled = now - self._last_arrival >= self._stall_s()
        if stalled:
            twist = self._idle(now, operator)
            if twist is not None:
                return self._emit(twist, "idle", now, log=log)
        if operator is not None:
            return self._emit(operator, "operator", now, log=log)
        if mode is Mode.TEACH:  # the operator drives; none: stand still
            return self._emit(ZERO, "hold", now, log=log)
        return self._emit(self._smoother.last, "hold", now, log=log)

    def _stall_s(self) -> float:
        """Frames count as stalled after two control periods or 1.5 frame intervals."""
        return max(2.0 * self.params.period_s, 1.5 * self._interval_s)

    def _idle(self, now: float, operator: FloatArray | None) -> FloatArray | None:
        """``Navigator.idle`` at the stamp the next frame would have had, on the frames' clock
        (stamps need not be the node clock); None before the first frame."""
        if not math.isfinite(self._last_stamp):
            return None
        # lag the stall detection, so a late frame still stamps after the idle ticks
        stamp = self._last_stamp + max(0.0, now - self._last_arrival - self._stall_s())
        if stamp <= max(self._idle_stamp, self._last_stamp):
            return None
        self._idle_stamp = stamp
        self.stats.idle_ticks += 1
        try:
            step = self._navigator.idle(stamp, operator)
        except SnapnavError:
            return ZERO.copy()
        return self._read_command(step)

    # -- the output stage -----------------------------------------------------------------------
    def _emit(
        self, twist: FloatArray, source: str, now: float, *, min_dt_s: float = 0.0,
        stamp: float = math.nan, log: list[str] | None = None,
    ) -> TickOutput:  # fmt: skip
        with self._out_lock:
            publish = self.mode is not Mode.IDLE or self.params.publish_when_idle
            if publish:
                out_twist = self._smoother.apply(twist, now, min_dt_s)
            else:  # another node owns cmd_vel: start the next run from rest
                self._smoother.reset(now)
                out_twist = ZERO.copy()
            self._last_emit_t = now
            if publish:
                self.meter.cmd(now)
            mailbox, second = self._frames.stats, self._prepared.stats
            self.stats.mailbox = {"put": mailbox.put, "taken": mailbox.taken,
                                  "dropped": mailbox.dropped + second.dropped}  # fmt: skip
            out = TickOutput(
                twist=out_twist, publish=publish, mode=self.mode, state=self._state,
                node_index=self._node_index, magnitude=self._magnitude, source=source,
                stamp=stamp if math.isfinite(stamp) else now, log=tuple(log or ()),
            )  # fmt: skip
            if self.sink is not None:
                self.sink(out)
            return out

    def tick(self, block_s: float = 0.0) -> TickOutput:
        """One frame step if a frame is ready, else a control tick (for callers without a
        timer: tests, simple loops)."""
        out = self.process(block_s)
        if out is not None:
            return out
        tick = self.control_tick(force=True)
        assert tick is not None
        return tick

    def diagnostics(self) -> Diagnostics:
        """The values of ``/snapnav/diagnostics`` (rates, drops, latency, depth coverage)."""
        with self._lock:
            sync = self._sync.stats
            st = self.stats
            counters = {
                "images": st.images, "frames": st.frames,
                "frames_with_depth": st.frames_with_depth,
                "frames_without_depth_sync": sync.without_depth,
                "frames_without_info_sync": sync.without_info,
                "sync_complete": sync.complete, "sync_superseded": sync.superseded,
                "sync_overflow": sync.overflow,
                "frames_dropped_mailbox": st.mailbox.get("dropped", 0),
                "frames_dropped_stamp": st.frames_dropped_stamp,
                "depth_size_mismatch": st.depth_size_mismatch, "step_errors": st.step_errors,
                "watchdog_trips": st.watchdog_trips, "idle_ticks": st.idle_ticks,
                "busy_ticks": st.busy_ticks, "imu_messages": st.imu_messages,
                "imu_without_orientation": st.imu_without_orientation,
                "frames_with_heading": st.frames_with_heading,
                "frames_with_yaw_rate": st.frames_with_yaw_rate,
            }  # fmt: skip
            state = f"{self.mode.value}:{self._state}"
            depth = "depth" in self.params.sync_roles
            return self.meter.report(self.clock(), counters, state, depth)

    def _read_command(self, step: Any) -> FloatArray:
        command = getattr(step, "command", None)
        twist = getattr(command, "twist_robot", None) if command is not None else None
        if twist is None:
            return ZERO.copy()
        t = np.asarray(twist, dtype=np.float64).reshape(6)
        return t if np.all(np.isfinite(t)) else ZERO.copy()

    def _read_step(self, step: Any) -> FloatArray:
        state = getattr(step, "state", None)
        self._state = str(getattr(state, "value", state)) if state is not None else self._state
        index = getattr(step, "node_index", None)
        if index is not None:
            self._node_index = int(index)
        elif self.mode is not Mode.TEACH:  # teaching: keep the last stored node's index
            self._node_index = -1
        homing = getattr(step, "homing", None)
        self._magnitude = float(homing.magnitude) if homing is not None else math.nan
        return self._read_command(step)

    def close(self) -> None:
        """Stop whatever runs and release the frame mailbox."""
        self.stop()
        self._frames.close()
        self._prepared.close()


def _snapshot(nav: Any, step: Any) -> Callable[[], Any]:
    """The target node's stored thumbnail, read only when the monitor asks for it."""

    def read() -> Any:
        index, path = getattr(step, "node_index", None), getattr(nav, "path", None)
        if index is None or path is None or not getattr(step, "from_map", True):
            return None
        try:
            return getattr(path.node(int(index)), "thumbnail", None)
        except SnapnavError:
            return None

    return read


def _msg_stamp(msg: Any) -> float | None:
    header = getattr(msg, "header", None)
    if header is None:
        return None
    t = stamp_to_seconds(header.stamp)
    return t if t > 0 else None


class _PathMapStore:
    """Map storage for the adapter: :class:`snapnav.io.pathmap.PathMap` files."""

    def create(self, path: Path, navigator: Any, camera: CameraModel) -> Any:
        from snapnav.io.pathmap import PathMap

        return PathMap.create(path, map_metadata(camera, getattr(navigator, "config", None)))

    def open(self, path: Path, writable: bool = False) -> Any:
        from snapnav.io.pathmap import PathMap

        return PathMap.resume(path) if writable else PathMap.open(path)
