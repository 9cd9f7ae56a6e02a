"""The monitor in the simulator's loop: the runner's step hook and the stop it applies.

:class:`RunnerMonitor` is the simulator runner's step hook (:class:`snapnav.sim.runner.StepHook`):
per step it publishes to the hub and applies the page's requests, so that a stop forces a zero
command on the very step it is seen and every step after it until a ``start_repeat``.
:func:`stopped_step` is that zero command as a step.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from types import SimpleNamespace
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from snapnav.core.supervisor import SupervisorState
from snapnav.monitor.hub import MonitorHub

#: The size of the snapshot pictures kept while teaching (width, height).
SNAPSHOT_PX = (320, 240)


def zero_command(n_actuators: int = 2) -> Any:
    """A command with zero twist and zero actuators (``source == "monitor stop"``)."""
    twist, act = np.zeros(6), np.zeros(n_actuators)
    twist.setflags(write=False)
    act.setflags(write=False)
    try:
        from snapnav.core.arbiter import ArbiterOutput

        return ArbiterOutput(twist, act, "monitor stop", (("monitor", "stop from the page"),))
    except TypeError:  # pragma: no cover - a different ArbiterOutput signature
        return SimpleNamespace(twist_robot=twist, actuators=act, source="monitor stop")


def stopped_step(step: Any) -> Any:
    """``step`` with a zero command and the IDLE state (the navigator was stopped)."""
    command = getattr(step, "command", None)
    n = int(np.size(getattr(command, "actuators", np.zeros(2))))
    zero = zero_command(n)
    if dataclasses.is_dataclass(step) and not isinstance(step, type):
        try:
            return dataclasses.replace(step, command=zero, state=SupervisorState.IDLE)
        except (TypeError, ValueError):
            pass
    return SimpleNamespace(
        stamp=getattr(step, "stamp", math.nan), command=zero, state=SupervisorState.IDLE,
        node_index=None, homing=None, events=tuple(getattr(step, "events", ()) or ()),
    )  # fmt: skip


def snapshot_picture(image: NDArray[Any]) -> NDArray[np.uint8]:
    """A small grey copy of a teach frame, the picture shown as its node's snapshot."""
    img = np.asarray(image)
    if img.ndim == 3:
        img = cv2.cvtColor(img[:, :, :3], cv2.COLOR_BGR2GRAY)
    if img.dtype != np.uint8:
        img = np.clip(img, 0, 255).astype(np.uint8)
    w, h = SNAPSHOT_PX
    if img.shape[1] > w:
        img = cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(img)


def path_picture(path: Any, index: int) -> NDArray[Any] | None:
    """The stored thumbnail of node ``index`` of ``path`` (a ``PathLike``), or None."""
    try:
        node = path.node(int(index))
    except Exception:  # a path without the node or without node access: no picture
        return None
    thumb = getattr(node, "thumbnail", None)
    return None if thumb is None else np.asarray(thumb)


class RunnerMonitor:
    """The simulator runner's step hook: publish, and obey the page (stop, start repeat).

    Teach pictures are kept by frame stamp (node stamps are frame stamps), so the target
    snapshot of any variant's node is the frame it was taught from. ``taught_xy`` fills the
    top-down view as the teach drives.
    """

    def __init__(self, hub: MonitorHub) -> None:
        self.hub = hub
        self.hub.capabilities = frozenset({"stop", "start_repeat"})
        self._pictures: dict[float, NDArray[np.uint8]] = {}
        self._taught: list[tuple[float, float]] = []
        self._run: tuple[int, Any] | None = None  # (id of the navigator, its path)
        self.stop_stamps: list[float] = []  # when a stop took effect (sim time)

    def __call__(self, nav: Any, step: Any, frame: Any, pose: Any) -> Any:
        stamp = float(getattr(step, "stamp", getattr(frame, "stamp", math.nan)))
        state = getattr(step, "state", None)
        teaching = state is SupervisorState.TEACHING
        if teaching:
            self._teach_step(step, frame, pose)
        elif self._run is None or self._run[0] != id(nav):
            self._begin_repeat(nav)
        for command in self.hub.commands(stamp):
            if command == "stop":
                if not teaching:
                    nav.stop("stop from the monitor page")
                self.stop_stamps.append(stamp)
                self.hub.note(stamp, "monitor_stop", "stop from the monitor page")
            elif command == "start_repeat" and not teaching and self.hub.stopped:
                path = getattr(nav, "path", None)
                if path is not None:
                    nav.start_repeat(path, True)
                    self.hub.clear_stop()
                    self.hub.note(stamp, "monitor_start_repeat", "repeat again from here")
        if self.hub.stopped and not teaching and getattr(nav, "state", None) not in (
            None, SupervisorState.IDLE,
        ):  # fmt: skip
            nav.stop("stop from the monitor page")  # latched since an earlier run
        if self.hub.stopped:
            step = stopped_step(step) if not teaching else dataclasses.replace(
                step, command=zero_command(int(np.size(step.command.actuators)))
            )  # fmt: skip
        self.hub.publish(step, frame, self._target_picture(nav, step), pose)
        return step

    def _teach_step(self, step: Any, frame: Any, pose: Any) -> None:
        if self._run is not None:
            self._run = None
            self._taught = []
        image = getattr(frame, "image", None)
        if image is not None:
            self._pictures[float(frame.stamp)] = snapshot_picture(image)
        if pose is not None:
            self._taught.append((float(pose.x), float(pose.y)))
            if len(self._taught) % 10 == 1:
                self.hub.set_path("teach", len(self._pictures), self._taught)
        self.hub.set_mode("teach")

    def _begin_repeat(self, nav: Any) -> None:
        path = getattr(nav, "path", None)
        self._run = (id(nav), path)
        n = len(path) if path is not None else 0
        label = f"repeat {getattr(nav, 'variant', '')}".strip()
        self.hub.set_path(label, n, self._taught)
        self.hub.set_mode("repeat")

    def _target_picture(self, nav: Any, step: Any) -> Callable[[], NDArray[Any] | None]:
        def picture() -> NDArray[Any] | None:
            path = getattr(nav, "path", None)
            index = getattr(step, "node_index", None)
            if path is None or index is None or not getattr(step, "from_map", True):
                return None
            try:
                stamp = float(path.stamp(int(index)))
            except Exception:
                return path_picture(path, int(index))
            found = self._pictures.get(stamp)
            return found if found is not None else path_picture(path, int(index))

        return picture
