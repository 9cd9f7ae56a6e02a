"""``MonitorHub``: the one object a control loop shares with the live monitor's server.

The loop calls :meth:`MonitorHub.publish` once per step and :meth:`MonitorHub.commands` once per
tick; the server thread reads snapshots and pushes requests. Everything the control thread does
here is O(1) under one short lock: append a small row to bounded histories and, at most
``image_hz`` times a second and only while a page is connected, keep a reference to the frame's
image (a copy when the caller asks). JPEG encoding, drawing and JSON happen on the server thread
(:mod:`snapnav.monitor.render`). A slow or vanished page therefore never slows the loop: it only
reads the newest snapshot when it is ready for one (newest wins).

The stop request is latched here: :attr:`MonitorHub.stopped` stays True from the moment the server
accepts a ``stop`` until the loop starts a new run (:meth:`MonitorHub.clear_stop`), whatever the
page or the network does in between.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

#: The control requests a page may send.
COMMANDS: tuple[str, ...] = ("stop", "start_teach", "stop_teach", "start_repeat")


@dataclass(frozen=True)
class Sample:
    """One step as the plots see it (NaN where there is nothing)."""

    seq: int
    stamp: float
    state: str
    node_index: int
    magnitude: float
    inliers: int
    matches: int
    vx: float
    wz: float
    x: float
    y: float
    yaw: float
    obstacle_m: float = math.nan  # the obstacle stage's free distance (inf: none; NaN: off)
    obstacle_zone: str = ""  # off, clear, slow, stop or blind


@dataclass(frozen=True)
class EventRow:
    """A supervisor event (transition or note) or a monitor note, for the timeline."""

    seq: int
    stamp: float
    trigger: str
    source: str
    target: str
    node_index: int | None
    reason: str


@dataclass(frozen=True, eq=False)
class Picture:
    """What the server needs to draw the camera panel of one step (references, no encoding)."""

    seq: int
    stamp: float
    image: NDArray[Any]
    inlier_uv: NDArray[np.float64]  # current → target pairs, K×4
    rejected_uv: NDArray[np.float64]  # L×4
    target_image: NDArray[Any] | None
    node_index: int


@dataclass
class PathInfo:
    """The path being repeated or taught, as the page draws it."""

    label: str = ""
    n_nodes: int = 0
    taught_xy: list[tuple[float, float]] = field(default_factory=list)
    version: int = 0


def _name(value: Any) -> str:
    """Lower-case name of an enum member (or the string itself)."""
    v = getattr(value, "value", value)
    return "" if v is None else str(v).lower()


def _finite(x: Any) -> float:
    try:
        f = float(x)
    except (TypeError, ValueError):
        return math.nan
    return f if math.isfinite(f) else math.nan


def _pairs(homing: Any, cur: str, tgt: str) -> NDArray[np.float64]:
    a = getattr(homing, cur, None)
    b = getattr(homing, tgt, None)
    if a is None or b is None:
        return np.zeros((0, 4))
    a, b = np.asarray(a, dtype=np.float64).reshape(-1, 2), np.asarray(b).reshape(-1, 2)
    if a.shape != b.shape:
        return np.zeros((0, 4))
    return np.hstack([a, b])


class MonitorHub:
    """Newest-wins hand-over between a control loop and the monitor server (thread-safe).

    ``history`` bounds the rolling plots (steps kept), ``image_hz`` the camera panel's rate,
    ``copy_images`` copies each kept image (set it when the caller reuses its buffers).
    ``clock`` is the wall clock of the rate limit (injectable for tests).
    """

    def __init__(
        self,
        *,
        history: int = 3000,
        events: int = 500,
        image_hz: float = 10.0,
        copy_images: bool = False,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if not (image_hz > 0 and math.isfinite(image_hz)):
            raise ValueError(f"image_hz must be positive, got {image_hz}")
        self._lock = threading.Lock()
        self._samples: deque[Sample] = deque(maxlen=history)
        self._events: deque[EventRow] = deque(maxlen=events)
        self._seq = 0
        self._event_seq = 0
        self._picture: Picture | None = None
        self._picture_t = -math.inf
        self._image_period = 1.0 / image_hz
        self._copy = copy_images
        self._clock = clock
        self._requests: deque[str] = deque(maxlen=16)
        self._stopped = False
        self._clients = 0
        self._path = PathInfo()
        self._last_node = -1
        self._target_image: NDArray[Any] | None = None
        self._mode = "idle"
        self.capabilities: frozenset[str] = frozenset(COMMANDS)
        self._poll_stamp = math.nan
        #: the loop's time (last poll, else newest step) when the latest stop arrived
        self.stop_requested_at = math.nan
        self.publish_seconds = 0.0  # time spent in publish(), for the benchmark
        self.published = 0

    # -- the control thread ----------------------------------------------------------------------
    def publish(
        self,
        step: Any,
        frame: Any = None,
        target_image: NDArray[Any] | Callable[[], NDArray[Any] | None] | None = None,
        pose: Any = None,
    ) -> None:
        """Record one step (a :class:`~snapnav.core.navigator.NavigatorStep` or anything with
        its attributes; None for a tick without a navigator). ``frame`` (with ``.image``) is
        the camera frame; ``target_image`` the target node's snapshot picture or a function
        that returns it (called only when a new picture is due and the node changed);
        ``pose`` the robot's (x, y, yaw) or an object with those attributes (simulator)."""
        t0 = time.perf_counter()
        homing = getattr(step, "homing", None)
        command = getattr(step, "command", None)
        twist = getattr(command, "twist_robot", None)
        vx = wz = 0.0
        if twist is not None:
            tw = np.asarray(twist, dtype=np.float64).reshape(-1)
            if tw.size == 6:
                vx, wz = _finite(tw[0]), _finite(tw[5])
        x = y = yaw = math.nan
        if pose is not None:
            if isinstance(pose, Sequence | np.ndarray):
                x, y, yaw = (_finite(v) for v in list(pose)[:3])
            else:
                x, y, yaw = (_finite(getattr(pose, k, math.nan)) for k in ("x", "y", "yaw"))
        node = getattr(step, "node_index", None)
        node_i = -1 if node is None else int(node)
        stamp = _finite(getattr(step, "stamp", getattr(frame, "stamp", math.nan)))
        state = _name(getattr(step, "state", None)) or self._mode
        events = tuple(getattr(step, "events", ()) or ())
        obstacle = getattr(command, "obstacle", None)
        zone = str(getattr(obstacle, "zone", ""))
        distance = float(getattr(obstacle, "distance_m", math.nan))
        with self._lock:
            self._seq += 1
            seq = self._seq
            self._samples.append(
                Sample(
                    seq, stamp, state, node_i,
                    _finite(getattr(homing, "magnitude", math.nan)),
                    int(getattr(homing, "n_inliers", 0) or 0),
                    int(getattr(homing, "n_matches", 0) or 0),
                    vx, wz, x, y, yaw, distance, zone,
                )
            )  # fmt: skip
            for e in events:
                self._add_event(
                    _finite(getattr(e, "stamp", stamp)), _name(getattr(e, "trigger", "")),
                    _name(getattr(e, "source", "")), _name(getattr(e, "target", "")),
                    getattr(e, "node_index", None), str(getattr(e, "reason", "")),
                )  # fmt: skip
            now = self._clock()
            image = getattr(frame, "image", None)
            # 0.8: frames that come at just the picture rate are not dropped by jitter
            due = self._clients > 0 and now - self._picture_t >= 0.8 * self._image_period
            if due and isinstance(image, np.ndarray):
                if node_i != self._last_node:
                    self._last_node = node_i
                    got = target_image() if callable(target_image) else target_image
                    self._target_image = None if node_i < 0 else got
                self._picture_t = now
                self._picture = Picture(
                    seq, stamp, image.copy() if self._copy else image,
                    _pairs(homing, "current_uv", "target_uv"),
                    _pairs(homing, "rejected_current_uv", "rejected_target_uv"),
                    self._target_image, node_i,
                )  # fmt: skip
        self.published += 1
        self.publish_seconds += time.perf_counter() - t0

    def commands(self, stamp: float = math.nan) -> list[str]:
        """The control requests accepted since the last call, oldest first (drained).
        ``stamp`` is the loop's time at this poll (a later stop counts as arriving then)."""
        with self._lock:
            self._poll_stamp = float(stamp)
            out = list(self._requests)
            self._requests.clear()
        return out

    @property
    def stopped(self) -> bool:
        """True from an accepted ``stop`` until :meth:`clear_stop` (latched)."""
        return self._stopped

    def clear_stop(self) -> None:
        """The loop started a new run on purpose (a ``start_*`` request): release the latch."""
        with self._lock:
            self._stopped = False

    def set_mode(self, mode: str) -> None:
        """What the loop is doing (``idle``, ``teach``, ``repeat``): shown when no step says."""
        with self._lock:
            self._mode = mode

    def set_path(self, label: str, n_nodes: int, taught_xy: Sequence[Any] = ()) -> None:
        """The path now taught or repeated: its name, node count and (simulator) the taught
        trajectory as (x, y) pairs."""
        xy = [(float(p[0]), float(p[1])) for p in taught_xy]
        with self._lock:
            self._path = PathInfo(label, int(n_nodes), xy, self._path.version + 1)
            self._last_node = -2  # fetch the target picture again

    def note(self, stamp: float, what: str, reason: str = "") -> None:
        """A monitor event on the timeline (a stop, a start requested from the page)."""
        with self._lock:
            self._add_event(_finite(stamp), what, "", "", None, reason)

    def _add_event(
        self, stamp: float, trigger: str, source: str, target: str, node: Any, reason: str
    ) -> None:
        self._event_seq += 1
        self._events.append(
            EventRow(self._event_seq, stamp, trigger, source, target,
                     None if node is None else int(node), reason)
        )  # fmt: skip

    # -- the server thread -----------------------------------------------------------------------
    def request(self, command: str) -> None:
        """Accept a validated control request (the server validates; this only queues).
        ``stop`` latches at once, before the loop has seen it."""
        if command not in COMMANDS:
            raise ValueError(f"unknown command {command!r}")
        with self._lock:
            if command == "stop":
                self._stopped = True
                newest = self._samples[-1].stamp if self._samples else math.nan
                poll = self._poll_stamp
                self.stop_requested_at = poll if math.isfinite(poll) else newest
                if "stop" in self._requests:
                    return  # the page sends it two ways at once; once is enough
            self._requests.append(command)

    def client_connected(self, delta: int) -> None:
        with self._lock:
            self._clients = max(0, self._clients + delta)

    @property
    def clients(self) -> int:
        return self._clients

    def picture(self) -> Picture | None:
        with self._lock:
            return self._picture

    def since(self, seq: int, event_seq: int) -> tuple[list[Sample], list[EventRow]]:
        """Samples after ``seq`` and events after ``event_seq`` (what a page has not seen)."""
        with self._lock:
            samples = [s for s in self._samples if s.seq > seq] if (
                self._samples and self._samples[-1].seq > seq
            ) else []  # fmt: skip
            events = [e for e in self._events if e.seq > event_seq]
        return samples, events

    def path(self) -> PathInfo:
        with self._lock:
            return self._path

    def status(self) -> dict[str, Any]:
        with self._lock:
            return {"stopped": self._stopped, "mode": self._mode,
                    "capabilities": sorted(self.capabilities)}  # fmt: skip
