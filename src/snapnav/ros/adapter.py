"""What a snapnav ROS node does, without the middleware: the ROS-agnostic adapter.

(Just over 500 lines: one class, whose service handlers and publishing step share its state;
the message conversion it uses is :mod:`snapnav.io.messages`.)

:class:`NavigatorAdapter` takes messages (duck-typed, converted by :mod:`snapnav.io.messages`),
service calls and a clock, and returns what to publish. The ROS 1 node
(:mod:`snapnav.ros.ros1_node`) and the ROS 2 node (:mod:`snapnav.ros.ros2_node`) only wire
subscriptions, publishers and services to it, so everything here is shared and tested without
ROS. All navigation logic stays in the core (:class:`snapnav.core.navigator.Navigator`); this class
only decides *when* to call it and what to do when there is nothing to call it with:

- **one process, three stages**: homing, supervisor and arbiter run in-process in the Navigator
  (the thesis ran three ROS nodes, ch. 3). No image is copied between processes, there is one
  clock, and one place — :meth:`NavigatorAdapter.tick` — where the image watchdog lives;
- **newest frame wins**: camera callbacks only store the message
  (:class:`snapnav.runtime.realtime.LatestFrame`); the control loop converts and processes the
  newest frame, so a slow step drops frames instead of queueing latency;
- **operator priority**: a joystick (dead-man button held) or operator ``cmd_vel`` overrides
  autonomy, passed to the Navigator's arbiter with each frame, and forwarded (clipped to the
  arbiter's limits) even when no frames arrive;
- **image watchdog**: while repeating, if no image arrived for ``image_timeout_s`` the command is
  zero until images return (the arbiter cannot stop a robot it is no longer called for).
"""

from __future__ import annotations

import enum
import math
import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from snapnav.config import Settings, map_metadata
from snapnav.core.camera import CameraModel, forward_looking_pose
from snapnav.core.frame import Frame
from snapnav.errors import SnapnavError
from snapnav.io.messages import (
    camera_info_to_model,
    depth_to_metres,
    image_to_bgr_or_gray,
    joy_to_twist,
    stamp_to_seconds,
    twist_to_array,
)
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
        rate_hz: control loop rate; ``cmd_vel`` is published at this rate.
        image_timeout_s: while repeating, no image for this long stops the robot (watchdog).
        operator_timeout_s: an operator command counts for this long after it arrived when no
            frame comes to carry it to the arbiter.
        depth_tolerance_s: a depth image pairs with a camera image within this time difference.
        use_camera_info: take the intrinsics from CameraInfo even when the config has a camera
            (the config's pose on the robot and depth model are kept).
        publish_when_idle: publish ``cmd_vel`` (zero or the operator's) while idle; set False
            when another node owns ``cmd_vel`` until a run starts.
    """

    map_path: str = "snapnav.snapmap"
    rate_hz: float = 20.0
    image_timeout_s: float = 0.5
    operator_timeout_s: float = 0.5
    depth_tolerance_s: float = 0.05
    use_camera_info: bool = False
    publish_when_idle: bool = True

    def __post_init__(self) -> None:
        for name in ("rate_hz", "image_timeout_s", "operator_timeout_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise SnapnavError(f"parameter {name} must be a positive number, got {v!r}")


#: The nodes' parameters and defaults (``~name`` in ROS 1, ``name`` in ROS 2).
NODE_PARAMETERS: dict[str, Any] = {
    "image_topic": "/camera/rgb/image_raw",
    "depth_topic": "/camera/depth/image_raw",  # "" disables depth
    "camera_info_topic": "/camera/rgb/camera_info",  # "" ignores CameraInfo
    "joy_topic": "/joy",  # "" disables the joystick
    "operator_cmd_topic": "/teleop/cmd_vel",  # "" disables operator Twist input
    "cmd_topic": "/cmd_vel",
    "config": "",  # snapnav YAML configuration; "" for the defaults
    "map": AdapterParams.map_path,
    "rate_hz": AdapterParams.rate_hz,
    "image_timeout_s": AdapterParams.image_timeout_s,
    "operator_timeout_s": AdapterParams.operator_timeout_s,
    "depth_tolerance_s": AdapterParams.depth_tolerance_s,
    "use_camera_info": AdapterParams.use_camera_info,
    "publish_when_idle": AdapterParams.publish_when_idle,
    "autostart": "",  # "", "repeat" (from the first node) or "localize" (localize, then repeat)
    "monitor_port": 0,  # > 0: serve the live monitor page on this port (snapnav.monitor)
    "monitor_host": "127.0.0.1",  # any other interface needs monitor_token (or gets one)
    "monitor_token": "",
}


def adapter_params(values: dict[str, Any]) -> AdapterParams:
    """:class:`AdapterParams` from node parameter values (keys of :data:`NODE_PARAMETERS`)."""
    v = {**NODE_PARAMETERS, **values}
    return AdapterParams(
        map_path=str(v["map"]), rate_hz=float(v["rate_hz"]),
        image_timeout_s=float(v["image_timeout_s"]),
        operator_timeout_s=float(v["operator_timeout_s"]),
        depth_tolerance_s=float(v["depth_tolerance_s"]),
        use_camera_info=bool(v["use_camera_info"]), publish_when_idle=bool(v["publish_when_idle"]),
    )  # fmt: skip


@dataclass(frozen=True, eq=False)
class TickOutput:
    """What to publish after one control tick.

    ``twist`` (6,) goes to ``cmd_vel`` when ``publish`` is True; ``state``, ``node_index`` (-1 when
    none) and ``magnitude`` (NaN without a homing result, +inf for a failed one) are monitoring.
    ``source`` says who decided the command: ``"navigator"``, ``"operator"``, ``"watchdog"``,
    ``"hold"`` (between frames) or ``"idle"``. ``log`` holds messages for the node's log.
    """

    twist: FloatArray
    publish: bool
    mode: Mode
    state: str
    node_index: int
    magnitude: float
    source: str
    log: tuple[str, ...] = ()


@dataclass(frozen=True)
class Publishers:
    """The node's outputs as plain callables, so that the ROS 1 and ROS 2 nodes share one
    publishing step (:func:`publish_tick`) and only wrap their message types."""

    cmd: Callable[[FloatArray], None]
    state: Callable[[str], None]
    node_index: Callable[[int], None]
    magnitude: Callable[[float], None]
    warn: Callable[[str], None]


def publish_tick(out: TickOutput, pubs: Publishers, last_state: str | None) -> str:
    """Publish one tick's outputs (the state only when it changed); returns the state sent."""
    for line in out.log:
        pubs.warn(f"snapnav: {line}")
    if out.publish:
        pubs.cmd(out.twist)
    state = f"{out.mode.value}:{out.state}"
    if state != last_state:
        pubs.state(state)
    pubs.node_index(out.node_index)
    pubs.magnitude(float(out.magnitude))
    return state


@dataclass
class AdapterStats:
    frames: int = 0
    frames_dropped_stamp: int = 0
    step_errors: int = 0
    watchdog_trips: int = 0
    mailbox: dict[str, int] = field(default_factory=dict)


class NavigatorAdapter:
    """The middleware-free part of a snapnav node (thread-safe inputs, one control loop).

    ``clock()`` returns the node's time in seconds (``rospy.get_time``, the rclpy clock), so
    simulated time works. ``navigator_factory(camera, navigator_config)`` and ``map_store`` (an
    object with ``create(path, navigator, camera)`` and ``open(path)``) are injectable for tests;
    by default they are :class:`snapnav.core.navigator.Navigator` and
    :class:`snapnav.io.pathmap.PathMap`.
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
        self.params = params or AdapterParams()
        self.clock = clock
        self._navigator_factory = navigator_factory
        self._map_store = map_store
        #: an optional live monitor hub (``publish(step, frame, target_image)``), set by the node
        self.monitor: Any = None
        self._lock = threading.RLock()  # input state (callbacks)
        self._run_lock = threading.RLock()  # the navigator's life cycle: start, step, stop
        self._frames: LatestFrame[tuple[float, float, Any]] = LatestFrame()
        self._depths: deque[tuple[float, Any]] = deque(maxlen=16)
        self._camera: CameraModel | None = settings.camera
        self._camera_from_info = False
        self._operator: FloatArray | None = None
        self._operator_t = -math.inf
        self._operator_new = False
        self.mode = Mode.IDLE
        self._navigator: Any = None
        self._store: Any = None
        self._last_frame_t = -math.inf  # clock time the last image arrived
        self._last_stamp = -math.inf
        self._last_twist: FloatArray = ZERO.copy()
        self._state = "idle"
        self._node_index = -1
        self._magnitude = math.nan
        self._watchdog_tripped = False
        self.stats = AdapterStats()
        limits = getattr(getattr(settings.navigator, "arbiter", None), "limits", None)
        self._max_vx = float(getattr(limits, "max_vx_mps", math.inf))
        self._max_wz = float(getattr(limits, "max_wz_radps", math.inf))

    # -- inputs (called from middleware threads) ------------------------------------------------
    def on_image(self, msg: Any) -> None:
        """A camera image message; only stored (converted in the control loop)."""
        now = self.clock()
        stamp = _msg_stamp(msg) or now
        self._frames.put((now, stamp, msg))

    def on_depth(self, msg: Any) -> None:
        with self._lock:
            self._depths.append((_msg_stamp(msg) or self.clock(), msg))

    def on_camera_info(self, msg: Any) -> None:
        """Adopt the camera model of the first CameraInfo (unless the config has a camera)."""
        with self._lock:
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
            try:
                store = self._store_api().open(path)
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
            return True, f"repeating {path} ({len(store)} nodes), {how}"

    def stop(self) -> tuple[bool, str]:
        """Stop teach (the map is closed and kept) or repeat; the robot is commanded to stop."""
        with self._run_lock:
            mode, nav, store = self.mode, self._navigator, self._store
            self.mode, self._navigator, self._store = Mode.IDLE, None, None
            self._last_twist = ZERO.copy()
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
        self._last_stamp = -math.inf
        self._last_twist = ZERO.copy()
        self._watchdog_tripped = False
        self._state, self._node_index, self._magnitude = self.mode.value, -1, math.nan

    # -- the control loop -----------------------------------------------------------------------
    def _clip_operator(self, twist: FloatArray) -> FloatArray:
        out = np.zeros(6)
        out[0] = float(np.clip(twist[0], -self._max_vx, self._max_vx))
        out[5] = float(np.clip(twist[5], -self._max_wz, self._max_wz))
        return out

    def _build_frame(self, stamp: float, msg: Any) -> Frame:
        image = image_to_bgr_or_gray(msg)
        depth = None
        with self._lock:
            best = min(self._depths, key=lambda d: abs(d[0] - stamp), default=None)
        if best is not None and abs(best[0] - stamp) <= self.params.depth_tolerance_s:
            d = depth_to_metres(best[1])
            if d.shape == image.shape[:2]:
                depth = d
        return Frame(image=image, stamp=stamp, depth=depth)

    def tick(self, block_s: float = 0.0) -> TickOutput:
        """One control step: wait up to ``block_s`` for a new frame, then decide the command."""
        item = self._frames.take(timeout=block_s) if block_s > 0 else self._frames.take(0.0)
        with self._run_lock:
            return self._tick(item)

    def _tick(self, item: tuple[float, float, Any] | None) -> TickOutput:
        log: list[str] = []
        with self._lock:
            now = self.clock()
            operator_active = (
                self._operator is not None
                and now - self._operator_t <= self.params.operator_timeout_s
            )
            mode, nav = self.mode, self._navigator
            operator_new = None
            if item is not None and mode is not Mode.IDLE:  # delivered with a frame only
                operator_new = self._operator if self._operator_new else None
                self._operator_new = False
            if item is not None:
                self._last_frame_t = item[0]
        source = "hold"
        twist = self._last_twist
        if mode is not Mode.IDLE and item is not None and nav is not None:
            _, stamp, msg = item
            if stamp <= self._last_stamp:
                self.stats.frames_dropped_stamp += 1
                log.append(f"dropped an image whose stamp {stamp} does not increase")
            else:
                self._last_stamp = stamp
                try:
                    frame = self._build_frame(stamp, msg)
                    if mode is Mode.TEACH:  # the operator's command in effect, or stand still
                        held = self._operator if operator_active else None
                        step = nav.teach_step(frame, held if held is not None else ZERO)
                    else:
                        step = nav.step(frame, operator_new)
                    twist, source = self._read_step(step), "navigator"
                    if self.monitor is not None:
                        self.monitor.publish(step, frame, _snapshot(nav, step))
                    self.stats.frames += 1
                    if self._watchdog_tripped:
                        log.append("images are back: watchdog released")
                        self._watchdog_tripped = False
                except SnapnavError as exc:
                    self.stats.step_errors += 1
                    twist, source = ZERO.copy(), "error"
                    log.append(f"frame at {stamp:.3f} not used: {exc}")
        elif mode is Mode.IDLE:
            twist, source = ZERO.copy(), "idle"
        if source in ("hold", "idle"):
            images_stale = now - self._last_frame_t > self.params.image_timeout_s
            if operator_active and self._operator is not None:
                twist, source = self._clip_operator(self._operator), "operator"
            elif mode is Mode.REPEAT and images_stale:
                twist, source = ZERO.copy(), "watchdog"
                if not self._watchdog_tripped:
                    self.stats.watchdog_trips += 1
                    self._watchdog_tripped = True
                    gap = now - self._last_frame_t
                    log.append(
                        f"no image for {gap:.2f} s: stopping the robot"
                        if math.isfinite(gap)
                        else "no image yet: the robot stands still"
                    )
            elif mode is Mode.TEACH:
                twist, source = ZERO.copy(), "hold"  # the operator drives; none: stand still
        with self._lock:
            self._last_twist = np.asarray(twist, dtype=np.float64).copy()
            mailbox = self._frames.stats
            self.stats.mailbox = {"put": mailbox.put, "taken": mailbox.taken,
                                  "dropped": mailbox.dropped}  # fmt: skip
            publish = mode is not Mode.IDLE or self.params.publish_when_idle
            return TickOutput(
                twist=self._last_twist.copy(), publish=publish, mode=mode, state=self._state,
                node_index=self._node_index, magnitude=self._magnitude, source=source,
                log=tuple(log),
            )  # fmt: skip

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
        command = getattr(step, "command", None)
        twist = getattr(command, "twist_robot", None) if command is not None else None
        if twist is None:
            return ZERO.copy()
        t = np.asarray(twist, dtype=np.float64).reshape(6)
        return t if np.all(np.isfinite(t)) else ZERO.copy()

    def close(self) -> None:
        """Stop whatever runs and release the frame mailbox."""
        self.stop()
        self._frames.close()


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

    def open(self, path: Path) -> Any:
        from snapnav.io.pathmap import PathMap

        return PathMap.open(path)
