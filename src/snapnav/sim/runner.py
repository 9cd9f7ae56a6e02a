"""The scenario runner: teach a path with a scripted operator, repeat it in closed loop, measure.

One simulated camera frame at a time, at the scenario's ``camera_hz``:

1. the robot's true pose T_world_robot (from the dynamics) and T_robot_camera place the camera;
2. the world is rendered (RGB + depth) and passed through the sensor model → a :class:`Frame`;
3. the navigator gets the frame (teach: with the operator's joystick twist) and returns a step
   whose command is applied to the dynamics for 1/``camera_hz`` seconds (zero-order hold).

With a scenario ``latency_s`` L > 0 the command computed from the frame captured at t_k reaches
the robot only at t_k + L; until then the robot keeps the command it had (a FIFO,
:class:`~snapnav.sim.simulation.CommandDelay`; L may exceed the frame period). With L = 0 it is
applied at once.

The boat takes the navigator's actuator values (thrusts in N) when it provides two, so that the
navigator's own thrust allocation is what is being tested; the ground robot takes the twist
(its dynamics model wheels and slip itself).

Teach feeds the *same* frames to one navigator per variant, so sparse and dense maps are learned
from the same drive (as in thesis 7.1); with several navigators the frame is described once (by
the first navigator's ``homing``) and the :class:`~snapnav.core.view.View` is given to all.
Each repeat uses a fresh navigator, starts at rest at its
start pose at t = 0 and ends on FINISHED or LOST or after the time limit (scenario
``time_limit_factor`` × teach duration + 20 s). Metrics: :mod:`snapnav.sim.metrics`.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from snapnav.core.camera import CameraModel
from snapnav.core.frame import Frame
from snapnav.core.homing import VisualHoming
from snapnav.core.localize.config import LocalizationConfig
from snapnav.core.localize.search import magnitude_curve
from snapnav.core.path import MapMetadata, RobotType, TaughtPath, Variant
from snapnav.errors import InputError
from snapnav.sim.appearance import Appearance
from snapnav.sim.metrics import (
    ObstacleMetrics,
    RepeatMetrics,
    RestMetrics,
    obstacle_metrics,
    repeat_metrics,
    rest_metrics,
)
from snapnav.sim.operator import Operator, brake_stick, braking
from snapnav.sim.poses import Pose2D
from snapnav.sim.scenarios import Scenario
from snapnav.sim.sensors import SensorConfig
from snapnav.sim.simulation import Recorder, Simulation

FloatArray = NDArray[np.float64]

#: Progress callback: (label, sim seconds done, sim seconds expected at most).
Progress = Callable[[str, float, float], None]


class NavigatorLike(Protocol):
    """What the runner uses of :class:`snapnav.Navigator`."""

    def start_teach(self, store: Any) -> Any: ...

    def teach_step(self, frame: Frame, operator_twist: FloatArray) -> Any: ...

    def stop_teach(self) -> Any: ...

    def start_repeat(self, path: Any, *args: Any, **kwargs: Any) -> Any: ...

    def step(self, frame: Frame, operator_twist: FloatArray | None = None) -> Any: ...


#: Builds a navigator for (camera, variant, robot).
NavigatorFactory = Callable[[CameraModel, Variant, RobotType], NavigatorLike]


def default_navigator(camera: CameraModel, variant: Variant, robot: RobotType) -> NavigatorLike:
    """``snapnav.Navigator(camera, NavigatorConfig(variant=variant, robot=robot))``."""
    from snapnav.core.navigator import Navigator, NavigatorConfig

    nav: NavigatorLike = Navigator(camera, NavigatorConfig(variant=variant, robot=robot))
    return nav


def auto_experience_navigator(
    camera: CameraModel, variant: Variant, robot: RobotType
) -> NavigatorLike:
    """The default navigator with ``experiences.auto`` on: each repeat of a writable path
    records the nodes it serves only weakly as a new experience (``snapnav.core.experiences``)."""
    from snapnav.core.experiences import ExperienceConfig
    from snapnav.core.navigator import Navigator, NavigatorConfig

    cfg = NavigatorConfig(variant=variant, robot=robot, experiences=ExperienceConfig(auto=True))
    nav: NavigatorLike = Navigator(camera, cfg)
    return nav


def state_name(state: Any) -> str:
    """Upper-case name of a supervisor state (enum or string)."""
    return str(getattr(state, "name", state)).upper()


class StepHook(Protocol):
    """Sees every step of a run with its frame and true pose, and returns the step to use: the
    same or one with another command (the live monitor's stop, :mod:`snapnav.monitor`)."""

    def __call__(self, nav: NavigatorLike, step: Any, frame: Frame, pose: Pose2D) -> Any: ...


# --------------------------------------------------------------------------------------------------
# Logs
# --------------------------------------------------------------------------------------------------


@dataclass
class EventRecord:
    """A navigator event with the robot's true pose at that moment."""

    stamp: float
    trigger: str
    source: str
    target: str
    node_index: int | None
    reason: str
    pose: tuple[float, float, float]


@dataclass
class RunLog:
    """Per-frame ground truth and navigator outputs of one teach or repeat run."""

    label: str
    stamps: list[float] = field(default_factory=list)
    poses: list[tuple[float, float, float]] = field(default_factory=list)
    states: list[str] = field(default_factory=list)
    node_index: list[int | None] = field(default_factory=list)
    magnitude: list[float] = field(default_factory=list)
    inliers: list[int] = field(default_factory=list)
    command: list[tuple[float, float]] = field(default_factory=list)
    gain: list[float] = field(default_factory=list)
    events: list[EventRecord] = field(default_factory=list)
    transitions: list[tuple[float, float, float]] = field(default_factory=list)
    #: the obstacle stage per frame: free distance (m, inf: none), zone, the run paused for it
    obstacle_distance: list[float] = field(default_factory=list)
    obstacle_zone: list[str] = field(default_factory=list)
    obstacle_hold: list[bool] = field(default_factory=list)
    #: ground truth per frame: robot–person gap (m, NaN: nobody) and the person's pose
    clearance: list[float] = field(default_factory=list)
    person: list[tuple[float, float, float] | None] = field(default_factory=list)

    def pose_array(self) -> FloatArray:
        return np.asarray(self.poses, dtype=np.float64).reshape(-1, 3)

    def to_dict(self) -> dict[str, Any]:
        return {
            "label": self.label, "stamps": self.stamps, "poses": self.poses,
            "states": self.states, "node_index": self.node_index,
            "magnitude": [None if not math.isfinite(m) else m for m in self.magnitude],
            "inliers": self.inliers, "command": self.command, "gain": self.gain,
            "events": [e.__dict__ for e in self.events], "transitions": self.transitions,
            "obstacle_distance": [d if math.isfinite(d) else None for d in self.obstacle_distance],
            "obstacle_zone": self.obstacle_zone, "obstacle_hold": self.obstacle_hold,
            "clearance": [c if math.isfinite(c) else None for c in self.clearance],
            "person": self.person,
        }  # fmt: skip


def _pose_tuple(p: Pose2D) -> tuple[float, float, float]:
    return (float(p.x), float(p.y), float(p.yaw))


def _record(log: RunLog, sim: Simulation, stamp: float, step: Any) -> None:
    pose = _pose_tuple(sim.dynamics.pose)
    log.stamps.append(stamp)
    log.poses.append(pose)
    log.states.append(state_name(getattr(step, "state", "")))
    node = getattr(step, "node_index", None)
    log.node_index.append(None if node is None else int(node))
    homing = getattr(step, "homing", None)
    log.magnitude.append(float(homing.magnitude) if homing is not None else math.nan)
    log.inliers.append(int(homing.n_inliers) if homing is not None else 0)
    cmd = getattr(getattr(step, "command", None), "twist_robot", None)
    c = np.zeros(6) if cmd is None else np.asarray(cmd, dtype=np.float64)
    log.command.append((float(c[0]), float(c[5])))
    log.gain.append(sim.sensor.gain)
    status = getattr(getattr(step, "command", None), "obstacle", None)
    log.obstacle_distance.append(float(getattr(status, "distance_m", math.inf)))
    log.obstacle_zone.append(str(getattr(status, "zone", "off")))
    log.obstacle_hold.append(bool(getattr(step, "obstacle_hold", False)))
    log.clearance.append(sim.clearance_m())
    person = sim.obstacle_pose
    log.person.append(None if person is None else _pose_tuple(person))
    for e in getattr(step, "events", ()) or ():
        node_e = getattr(e, "node_index", None)
        log.events.append(
            EventRecord(
                stamp=float(getattr(e, "stamp", stamp)),
                trigger=str(getattr(getattr(e, "trigger", ""), "value", getattr(e, "trigger", ""))),
                source=state_name(getattr(e, "source", "")),
                target=state_name(getattr(e, "target", "")),
                node_index=None if node_e is None else int(node_e),
                reason=str(getattr(e, "reason", "")),
                pose=pose,
            )
        )


# --------------------------------------------------------------------------------------------------
# Teach
# --------------------------------------------------------------------------------------------------


@dataclass
class TeachResult:
    """The teach drive and, per variant, the learned path and where its nodes were stored."""

    log: RunLog
    paths: dict[str, Any]
    node_poses: dict[str, list[tuple[float, float, float]]]
    duration_s: float

    def path_poses(self) -> FloatArray:
        """The taught trajectory (N×3), the reference for every metric."""
        return self.log.pose_array()


def teach(
    sim: Simulation,
    variants: Sequence[Variant],
    factory: NavigatorFactory = default_navigator,
    progress: Progress | None = None,
    monitor: StepHook | None = None,
) -> TeachResult:
    """Drive the scenario's script once, teaching one navigator per variant on the same frames."""
    sc = sim.scenario
    operator = Operator(sc.script)
    sim.set_appearance(None)  # teach under the scenario's own light
    sim.place(sc.start)
    navs: dict[str, NavigatorLike] = {}
    stores: dict[str, TaughtPath] = {}
    node_poses: dict[str, list[tuple[float, float, float]]] = {}
    for v in variants:
        navs[v] = factory(sc.camera, v, sc.robot)
        stores[v] = TaughtPath(
            MapMetadata(camera=sc.camera, variant=v, robot=sc.robot, name=sc.name)
        )
        navs[v].start_teach(stores[v])
        node_poses[v] = []
    log = RunLog("teach")
    describer = getattr(next(iter(navs.values())), "homing", None) if len(navs) > 1 else None
    if describer is not None and not callable(getattr(describer, "describe", None)):
        describer = None
    k = 0
    while True:
        t = k * sim.dt_s
        if operator.done(t):
            braked = t - operator.duration_s
            if not (sc.teach_to_rest and braking(sim.dynamics.speed, braked)):
                break
            joystick = brake_stick(sim.dynamics.speed)
        else:
            joystick = operator.command(t)
        frame = sim.capture(t)
        first: Any = None
        given: Any = frame
        if describer is not None:
            given = describer.describe(
                frame.image, frame.depth, stamp=frame.stamp, heading_rad=frame.heading_rad
            )
        for name, nav in navs.items():
            before = len(stores[name])
            step = nav.teach_step(given, joystick)
            if len(stores[name]) > before:
                node_poses[name].append(_pose_tuple(sim.dynamics.pose))
            if first is None:
                first = step
        if monitor is not None:
            first = monitor(next(iter(navs.values())), first, frame, sim.dynamics.pose)
        _record(log, sim, t, first)
        sim.actuate(getattr(first, "command", None), fallback_twist=joystick)
        if progress is not None:
            progress("teach", t, operator.duration_s)
        k += 1
    paths: dict[str, Any] = {}
    for name, nav in navs.items():
        returned = nav.stop_teach()
        paths[name] = (
            returned if hasattr(returned, "view") and hasattr(returned, "__len__") else stores[name]
        )
    return TeachResult(log, paths, node_poses, k * sim.dt_s)


# --------------------------------------------------------------------------------------------------
# Repeat
# --------------------------------------------------------------------------------------------------


def _start_repeat(
    nav: NavigatorLike, path: Any, stamp: float, experience: str | None = None
) -> None:
    try:
        params = inspect.signature(nav.start_repeat).parameters
    except (TypeError, ValueError):  # pragma: no cover - builtins
        params = {}  # type: ignore[assignment]
    kwargs: dict[str, Any] = {}
    if experience is not None:
        if "experience" not in params:
            raise InputError("this navigator cannot record experiences")
        kwargs["experience"] = experience
    if "localize" in params:
        kwargs["localize"] = True
    if "stamp" in params:
        kwargs["stamp"] = stamp
    nav.start_repeat(path, **kwargs)


@dataclass
class RepeatResult:
    """One repeat run: its log, metrics and what the localization did."""

    label: str
    variant: str
    start: Pose2D
    log: RunLog
    metrics: RepeatMetrics
    localization_curve: list[float] | None = None
    obstacle: ObstacleMetrics | None = None
    rest: RestMetrics | None = None  # where the robot came to rest after the end (``coast_s``)

    def events(self, trigger: str) -> list[EventRecord]:
        return [e for e in self.log.events if e.trigger == trigger]

    def summary(self) -> dict[str, Any]:
        d = self.metrics.to_dict()
        d.update(
            label=self.label, variant=self.variant,
            start=[self.start.x, self.start.y, self.start.yaw],
            final_state=self.log.states[-1] if self.log.states else "",
            localized_node=next(
                (e.node_index for e in self.log.events if e.trigger == "localized"), None
            ),
            double_check_failed=bool(self.events("double_check_failed")),
            double_check_passed=bool(self.events("double_check_passed")),
            reverse_done=bool(self.events("reverse_done")),
        )  # fmt: skip
        if self.obstacle is not None:
            d["obstacle"] = self.obstacle.to_dict()
        if self.rest is not None:
            d["rest"] = self.rest.to_dict()
        return d


def localization_curve(homing: VisualHoming, frame: Frame, path: Any) -> list[float]:
    """Homing magnitude from ``frame`` to every node of ``path`` (thesis fig. 5.1/5.2), through
    the one search loop (:func:`~snapnav.core.localize.search.magnitude_curve`), exhaustive;
    +∞ where homing fails. ``homing`` should be the navigator's own, so the curve is its curve."""
    view = homing.describe(frame.image, frame.depth)
    curve = magnitude_curve(homing, view, path.view, 0, len(path), LocalizationConfig())
    return [float(m) for m in curve]


def repeat(
    sim: Simulation,
    path: Any,
    reference: FloatArray,
    variant: Variant,
    start: Pose2D,
    time_limit_s: float,
    factory: NavigatorFactory = default_navigator,
    label: str = "",
    progress: Progress | None = None,
    with_localization_curve: bool = False,
    completion_radius_m: float = 0.3,
    monitor: StepHook | None = None,
    experience: str | None = None,
    coast_s: float = 0.0,
) -> RepeatResult:
    """Repeat ``path`` from ``start`` and measure against ``reference`` (the taught poses, N×3).
    ``experience``: record the run as that experience of ``path`` (a writable path).
    ``coast_s`` > 0: after a FINISHED run the simulation goes on with the navigator's commands
    for up to that long, until the robot is at rest (:class:`~snapnav.sim.metrics.RestMetrics`,
    ``RepeatResult.rest``; a boat coasts on after its end); the run's log and metrics end where
    the navigator reported the end."""
    sc = sim.scenario
    label = label or variant
    nav = factory(sc.camera, variant, sc.robot)
    sim.set_appearance(sc.repeat_appearance)
    # the run's noise depends on the run alone, not on the runs before it in this simulation
    sim.place(start, stream=f"repeat {variant} {start.x:.6f} {start.y:.6f} {start.yaw:.6f}")
    sim.start_obstacle()
    _start_repeat(nav, path, 0.0, experience)
    log = RunLog(label)
    curve: list[float] | None = None
    last_node: int | None = None
    k = 0
    while True:
        t = k * sim.dt_s
        frame = sim.capture(t)
        step = nav.step(frame)
        if monitor is not None:
            step = monitor(nav, step, frame, sim.dynamics.pose)
        if with_localization_curve and curve is None:
            loc = getattr(step, "localization", None)
            raw = getattr(loc, "raw", None)
            if raw is not None and getattr(loc, "first_index", 0) == 0 and len(raw) == len(path):
                curve = [float(m) for m in np.asarray(raw)]  # the navigator's own localization
            else:
                homing = getattr(nav, "homing", None)
                if not isinstance(homing, VisualHoming):
                    homing = VisualHoming(sc.camera)
                curve = localization_curve(homing, frame, path)
        _record(log, sim, t, step)
        node = log.node_index[-1]
        state = log.states[-1]
        if node is not None and last_node is not None and node != last_node:
            log.transitions.append(log.poses[-1])
        last_node = node if node is not None else last_node
        if progress is not None:
            progress(label, t, time_limit_s)
        if state in ("FINISHED", "LOST") or t >= time_limit_s:
            break
        sim.actuate(getattr(step, "command", None))
        k += 1
    finished = log.states[-1] == "FINISHED"
    rest = _coast(sim, nav, step, t, coast_s, reference) if finished and coast_s > 0 else None
    sim.stop_obstacle()
    stop = getattr(nav, "stop", None)
    if experience is not None and callable(stop):
        stop("the run ended")  # writes what the experience recorded last
    metrics = repeat_metrics(
        log.pose_array(), reference, log.stamps, finished, len(path), completion_radius_m
    )
    slowed = [z == "slow" for z in log.obstacle_zone]
    obstacle = obstacle_metrics(log.clearance, log.obstacle_hold, slowed, sim.dt_s)
    return RepeatResult(label, variant, start, log, metrics, curve, obstacle, rest)


def _coast(
    sim: Simulation, nav: Any, step: Any, t_end: float, limit_s: float, reference: FloatArray
) -> RestMetrics:
    """Go on after the end with the navigator's commands until at rest or ``limit_s``."""
    poses, stamps = [_pose_tuple(sim.dynamics.pose)], [t_end]
    window = math.ceil(1.0 / sim.dt_s - 1e-9)  # frames in rest_metrics' one-second window
    k, t = 0, t_end
    while t - t_end < limit_s:
        sim.actuate(getattr(step, "command", None))
        k += 1
        t = t_end + k * sim.dt_s
        poses.append(_pose_tuple(sim.dynamics.pose))
        stamps.append(t)
        # rest_metrics' judgement of the last second alone: not the whole coast every frame
        tail = slice(-1 - window, None)
        if k >= window and rest_metrics(poses[tail], stamps[tail], reference).at_rest:
            break
        step = nav.step(sim.capture(t))
    return rest_metrics(poses, stamps, reference)


def time_limit(scenario: Scenario, teach_duration_s: float) -> float:
    """The repeat time limit: ``time_limit_factor`` × the teach duration + 20 s."""
    return scenario.time_limit_factor * teach_duration_s + 20.0


def repeat_start(scenario: Scenario, lateral_m: float = 0.0, heading_rad: float = 0.0) -> Pose2D:
    """Where a repeat starts: the scenario's ``repeat_start`` or the teach start, then offset."""
    base = scenario.repeat_start or scenario.start
    return base.offset(lateral_m=lateral_m, heading_rad=heading_rad)


# --------------------------------------------------------------------------------------------------
# Whole scenarios
# --------------------------------------------------------------------------------------------------


@dataclass
class ScenarioResult:
    """A teach run and its repeats."""

    scenario: Scenario
    teach: TeachResult
    repeats: list[RepeatResult]

    def summary(self) -> dict[str, Any]:
        return {
            "scenario": self.scenario.name,
            "robot": self.scenario.robot,
            "teach_duration_s": self.teach.duration_s,
            "nodes": {v: len(p) for v, p in self.teach.paths.items()},
            "repeats": [r.summary() for r in self.repeats],
        }


def run_scenario(
    scenario: Scenario,
    variants: Sequence[Variant] = ("dense", "sparse"),
    offsets: Iterable[tuple[float, float]] = ((0.0, 0.0),),
    factory: NavigatorFactory = default_navigator,
    progress: Progress | None = None,
    with_localization_curve: bool = True,
    sensor: SensorConfig | None = None,
    recorder: Recorder | None = None,
    monitor: StepHook | None = None,
    experience: str | None = None,
    another_light: Appearance | None = None,
) -> ScenarioResult:
    """Teach ``scenario`` once, then repeat every variant from every (lateral m, heading rad).

    ``recorder``: also hand every frame, command and true pose to it, e.g. a
    :class:`snapnav.sim.recording.BagRecorder` (closed with the simulation). ``monitor``: a
    :class:`StepHook` that sees every teach and repeat step. ``experience``: first repeat each
    variant once from the taught start recording that experience of its path (under the
    scenario's repeat appearance; labelled ``"<variant> records <name>"``), so the repeats
    after it home to it. ``another_light``: last, one more repeat of the first variant from the
    taught start under that appearance (labelled ``"<variant> at <name>"``): the same path in
    another light, as ``snapnav demo`` shows it.
    """
    with Simulation(scenario, sensor, recorder=recorder) as sim:
        taught = teach(sim, variants, factory, progress, monitor)
        reference = taught.path_poses()
        limit = time_limit(scenario, taught.duration_s)
        results: list[RepeatResult] = []
        for v in variants if experience is not None else ():
            results.append(
                repeat(
                    sim, taught.paths[v], reference, v, repeat_start(scenario), limit, factory,
                    f"{v} records {experience}", progress, monitor=monitor,
                    experience=experience,
                )
            )  # fmt: skip
        for lat, head in offsets:
            for v in variants:
                label = (
                    v
                    if (lat, head) == (0.0, 0.0)
                    else f"{v} {lat:+.2f} m {math.degrees(head):+.0f}°"
                )
                results.append(
                    repeat(
                        sim, taught.paths[v], reference, v, repeat_start(scenario, lat, head),
                        limit, factory, label, progress,
                        with_localization_curve=with_localization_curve and not results,
                        monitor=monitor,
                    )
                )  # fmt: skip
        if another_light is not None and variants:
            v = variants[0]
            sim.scenario = scenario.with_(repeat_appearance=another_light)
            try:
                results.append(
                    repeat(
                        sim, taught.paths[v], reference, v, repeat_start(scenario), limit,
                        factory, f"{v} at {another_light.name}", progress, monitor=monitor,
                    )
                )  # fmt: skip
            finally:
                sim.scenario = scenario
    return ScenarioResult(scenario, taught, results)


def run_basin(
    sim: Simulation,
    taught: TeachResult,
    lateral_m: Sequence[float],
    heading_rad: Sequence[float],
    variant: Variant = "dense",
    factory: NavigatorFactory = default_navigator,
    progress: Progress | None = None,
) -> list[RepeatResult]:
    """Repeat from every start offset of a grid (lateral × heading) with the same taught path."""
    reference = taught.path_poses()
    limit = time_limit(sim.scenario, taught.duration_s)
    out = []
    for lat in lateral_m:
        for head in heading_rad:
            label = f"basin {lat:+.2f} m {math.degrees(head):+.0f}°"
            out.append(
                repeat(
                    sim, taught.paths[variant], reference, variant,
                    repeat_start(sim.scenario, lat, head), limit, factory, label, progress,
                )
            )  # fmt: skip
    return out


def summaries(results: Iterable[RepeatResult]) -> list[Mapping[str, Any]]:
    """JSON-ready summaries of several repeats."""
    return [r.summary() for r in results]
