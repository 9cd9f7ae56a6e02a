"""``snapnav monitor``: a simulated robot driven from the page — teach, repeat, stop.

The robot stands in a scenario's world (the camera runs at the scenario's rate). *start teach*
puts it at the scenario's start and lets the scenario's scripted operator drive the teach (it
ends by itself with the script, or at *stop teach*); *start repeat* puts it at the repeat start
and repeats what was taught; *stop* forces a zero command on the very next tick and stops the
navigator. Requests are read once per tick, before the step, so a stop takes effect within one
tick of arriving. ``realtime`` paces the loop to the wall clock (a person can watch); without it
the loop runs as fast as it can.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from snapnav.core.navigator import Navigator, NavigatorConfig
from snapnav.core.path import MapMetadata, TaughtPath, Variant
from snapnav.core.supervisor import SupervisorState
from snapnav.monitor.hub import MonitorHub
from snapnav.monitor.loop import RunnerMonitor, zero_command
from snapnav.sim.operator import Operator
from snapnav.sim.runner import repeat_start
from snapnav.sim.scenarios import Scenario
from snapnav.sim.simulation import Simulation


@dataclass
class SessionLog:
    """Per tick: sim stamp, mode, commanded (vx, ωz), the true forward speed at the end of the
    tick (stamp + dt), and the stamps of the ticks that applied a stop."""

    stamps: list[float] = field(default_factory=list)
    modes: list[str] = field(default_factory=list)
    command: list[tuple[float, float]] = field(default_factory=list)
    speed: list[float] = field(default_factory=list)
    stops: list[float] = field(default_factory=list)
    frame_seconds: list[float] = field(default_factory=list)


class SimSession:
    """The interactive simulated robot behind ``snapnav monitor`` (run :meth:`run` in a thread
    or the main thread; :meth:`close` ends it)."""

    def __init__(
        self,
        scenario: Scenario,
        hub: MonitorHub,
        variant: Variant = "dense",
        realtime: bool = True,
        max_s: float = math.inf,
    ) -> None:
        self.scenario = scenario
        self.hub = hub
        self.variant: Variant = variant
        self.realtime = realtime
        self.max_s = max_s
        self.mode = "idle"
        self.path: TaughtPath | None = None
        self.log = SessionLog()
        self._closed = threading.Event()
        self._nav: Navigator | None = None
        self._operator: Operator | None = None
        self._teach_t0 = 0.0
        self._store: TaughtPath | None = None
        self._pics = RunnerMonitor(hub)  # its teach pictures and target lookup
        hub.capabilities = frozenset({"stop", "start_teach", "stop_teach", "start_repeat"})

    def close(self) -> None:
        self._closed.set()

    def _navigator(self) -> Navigator:
        sc = self.scenario
        return Navigator(sc.camera, NavigatorConfig(variant=self.variant, robot=sc.robot))

    def _apply(self, sim: Simulation, command: str, t: float) -> None:
        sc = self.scenario
        if command == "stop":
            if self._nav is not None and self.mode == "teach":
                self._finish_teach(t)
            elif self._nav is not None:
                self._nav.stop("stop from the monitor page")
            self.mode = "idle"
            self.log.stops.append(t)
            self.hub.note(t, "monitor_stop", "stop from the monitor page")
        elif command == "start_teach" and self.mode != "teach":
            self.hub.clear_stop()
            sim.place(sc.start)
            self._nav = self._navigator()
            self._store = TaughtPath(
                MapMetadata(camera=sc.camera, variant=self.variant, robot=sc.robot, name=sc.name)
            )
            self._nav.start_teach(self._store)
            self._operator, self._teach_t0 = Operator(sc.script), t
            self._pics._taught = []
            self.mode = "teach"
            self.hub.set_mode("teach")
            self.hub.note(t, "monitor_start_teach", f"teach {sc.name} ({self.variant})")
        elif command == "stop_teach" and self.mode == "teach":
            self._finish_teach(t)
        elif command == "start_repeat" and self.mode != "teach":
            if self.path is None or len(self.path) == 0:
                self.hub.note(t, "monitor_refused", "start repeat: nothing taught yet")
                return
            self.hub.clear_stop()
            sim.place(repeat_start(sc))
            self._nav = self._navigator()
            self._nav.start_repeat(self.path)
            self.mode = "repeat"
            self.hub.set_mode("repeat")
            self.hub.set_path(f"repeat {self.variant}", len(self.path), self._pics._taught)
            self.hub.note(t, "monitor_start_repeat", f"{len(self.path)} nodes")

    def _finish_teach(self, t: float) -> None:
        assert self._nav is not None
        self._nav.stop_teach(t)
        self.path = self._store
        n = len(self.path) if self.path is not None else 0
        self.hub.set_path(f"taught {self.variant}", n, self._pics._taught)
        self.hub.note(t, "monitor_taught", f"{n} nodes")
        self.mode = "idle"
        self.hub.set_mode("idle")

    def run(self) -> SessionLog:
        """Tick until :meth:`close` (or ``max_s`` of sim time)."""
        sc = self.scenario
        with Simulation(sc) as sim:
            sim.place(sc.start)
            k = 0
            wall0 = time.perf_counter()
            while not self._closed.is_set():
                t = k * sim.dt_s
                if t > self.max_s:
                    break
                tick0 = time.perf_counter()
                for request in self.hub.commands(t):
                    self._apply(sim, request, t)
                frame = sim.capture(t)
                step: Any = None
                if self.mode == "teach" and self._nav is not None and self._operator:
                    if self._operator.done(t - self._teach_t0):
                        self._finish_teach(t)
                    else:
                        joystick = self._operator.command(t - self._teach_t0)
                        step = self._nav.teach_step(frame, joystick)
                        self._pics._teach_step(step, frame, sim.dynamics.pose)
                elif self.mode == "repeat" and self._nav is not None:
                    step = self._nav.step(frame)
                    if step.state in (SupervisorState.FINISHED, SupervisorState.LOST):
                        self.mode = "idle"
                        self.hub.set_mode("idle")
                command: Any = getattr(step, "command", None)
                if self.hub.stopped or command is None:
                    command = zero_command()
                pose = sim.dynamics.pose
                nav = self._nav
                self.hub.publish(
                    step if step is not None else _IdleStep(t, self.mode), frame,
                    self._pics._target_picture(nav, step) if nav is not None else None, pose,
                )  # fmt: skip
                sim.actuate(command)
                tw = np.asarray(command.twist_robot, dtype=np.float64)
                self.log.stamps.append(t)
                self.log.modes.append(self.mode)
                self.log.command.append((float(tw[0]), float(tw[5])))
                self.log.speed.append(float(getattr(sim.dynamics, "speed", math.nan)))
                self.log.frame_seconds.append(time.perf_counter() - tick0)
                k += 1
                if self.realtime:
                    ahead = (wall0 + k * sim.dt_s) - time.perf_counter()
                    if ahead > 0:
                        self._closed.wait(ahead)
                    elif ahead < -1.0:
                        wall0 -= ahead  # fell behind: do not run to catch up
        return self.log


@dataclass(frozen=True)
class _IdleStep:
    """A tick without a navigator."""

    stamp: float
    mode: str
    events: tuple[Any, ...] = ()

    @property
    def state(self) -> str:
        return "idle" if self.mode != "teach" else "teaching"
