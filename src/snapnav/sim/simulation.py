"""The simulation of one scenario: its world, renderer, sensor model and robot dynamics, stepped one
camera frame at a time (:class:`Simulation`), with the image → command latency
(:class:`CommandDelay`) and an optional :class:`Recorder` that sees every frame and command.

With a scenario ``latency_s`` L > 0 the command computed from the frame captured at t_k reaches
the robot only at t_k + L; until then the robot keeps the command it had (a FIFO; L may exceed the
frame period). With L = 0 it is applied at once. The boat takes the navigator's actuator values
(thrusts in N) when it provides two, so that the navigator's own thrust allocation is what is
being tested; the ground robot takes the twist (its dynamics model wheels and slip itself).
"""

from __future__ import annotations

import math
import zlib
from collections import deque
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from snapnav.core.frame import Frame
from snapnav.errors import ConfigError
from snapnav.sim import render
from snapnav.sim.appearance import Appearance, apply_appearance, season_world
from snapnav.sim.dynamics import BoatPlant, RobotDynamics, make_dynamics
from snapnav.sim.metrics import polygon_gap
from snapnav.sim.obstacles import HIDDEN, PERSON_HALF_M, ObstacleRun, rectangle
from snapnav.sim.poses import Pose2D
from snapnav.sim.scenarios import Scenario
from snapnav.sim.sensors import RGBDSensor, SensorConfig
from snapnav.sim.textures import photo
from snapnav.sim.worlds import make_world, with_mocap_box

#: The mocap body of a scenario's obstacle (:mod:`snapnav.sim.obstacles`).
OBSTACLE_BODY = "obstacle"

FloatArray = NDArray[np.float64]


def limit_matcher_threads(n: int = 1) -> None:
    """Run FAISS (the matcher's backend) on ``n`` OpenMP threads.

    On the 2-core CI machine FAISS's default of one thread per core made a 1 663 × 1 663 binary
    k-NN search take ≈ 680 ms instead of ≈ 20 ms with one thread; the simulator runs one closed
    loop per process, so one thread is also the fair setting. A process-wide setting: called by
    :class:`Simulation` (``matcher_threads``), the ``demo``/``sim`` commands and the benchmark.
    """
    try:
        import faiss
    except ImportError:  # pragma: no cover - faiss is a dependency, OpenCV is the fallback
        return
    faiss.omp_set_num_threads(int(n))


class Recorder(Protocol):
    """Sees what a :class:`Simulation` captures and commands (e.g. a bag writer,
    :class:`snapnav.sim.recording.BagRecorder`)."""

    def captured(self, frame: Frame, T_world_robot: FloatArray) -> None: ...

    def commanded(self, twist_robot: FloatArray) -> None: ...

    def close(self) -> None: ...


class CommandDelay:
    """A FIFO that applies each command ``latency_s`` after it was issued (see the module docs).

    :meth:`advance` issues a command at ``now`` and runs the plant for ``duration_s`` through
    ``apply(command, seconds)``, switching to each queued command at its due time; before the
    first one is due the plant gets ``idle`` (the robot at rest: a zero twist).
    """

    def __init__(self, latency_s: float, idle: Any = None) -> None:
        if not (latency_s >= 0 and math.isfinite(latency_s)):
            raise ConfigError(f"latency must be a finite number ≥ 0, got {latency_s}")
        self.latency_s = float(latency_s)
        self._idle = idle
        self.reset()

    def reset(self) -> None:
        """Forget queued commands; the robot holds ``idle`` again."""
        self._queue: deque[tuple[float, Any]] = deque()
        self.current: Any = self._idle

    def advance(
        self, now: float, duration_s: float, command: Any, apply: Callable[[Any, float], None]
    ) -> None:
        """Issue ``command`` at ``now`` and run ``apply`` piecewise over [now, now + duration]."""
        if self.latency_s == 0:
            self.current = command
            apply(command, duration_s)
            return
        self._queue.append((now + self.latency_s, command))
        t, end, eps = now, now + duration_s, 1e-9
        while end - t > eps:
            if self._queue and self._queue[0][0] <= t + eps:
                self.current = self._queue.popleft()[1]
                continue
            nxt = min(end, self._queue[0][0]) if self._queue else end
            apply(self.current, nxt - t)
            t = nxt


class Simulation:
    """One scenario's world with its renderer, sensor and robot dynamics. Close when done."""

    def __init__(
        self,
        scenario: Scenario,
        sensor: SensorConfig | None = None,
        seed: int = 0,
        matcher_threads: int | None = 1,
        recorder: Recorder | None = None,
    ) -> None:
        self.recorder = recorder
        self.seed = seed
        if matcher_threads is not None:
            limit_matcher_threads(matcher_threads)
        self.scenario = scenario
        self.camera = scenario.camera
        world = make_world(scenario.world)
        if scenario.obstacle is not None:
            world = with_mocap_box(world, OBSTACLE_BODY, PERSON_HALF_M, photo("astronaut"), HIDDEN)
        self._world = world
        self.model = render.compile_world(world)
        self.renderer = render.WorldRenderer(self.model, scenario.camera)
        self.appearance = Appearance()
        self.sensor = RGBDSensor(scenario.camera, sensor or scenario.sensor)
        self.dynamics: RobotDynamics = make_dynamics(
            scenario.robot, scenario.water, seed, scenario.slip_sigma, scenario.motor_tau_s,
            scenario.boat_physics,
        )  # fmt: skip
        self.dt_s = 1.0 / scenario.camera_hz
        self.delay = CommandDelay(scenario.latency_s, idle=(np.zeros(6), None))
        self.obstacle: ObstacleRun | None = None
        self.obstacle_pose: Pose2D | None = None

    def start_obstacle(self) -> None:
        """From the next :meth:`capture` on, the scenario's person (if any) moves by its script,
        started afresh (a repeat); teach never calls this, so it never sees the person."""
        script = self.scenario.obstacle
        self.obstacle = ObstacleRun(script) if script is not None else None

    def stop_obstacle(self) -> None:
        """Hide the person again."""
        if self.obstacle is not None:
            self.renderer.set_body(OBSTACLE_BODY, HIDDEN)
        self.obstacle, self.obstacle_pose = None, None

    def clearance_m(self) -> float:
        """Ground truth: the gap between the robot's footprint (``Scenario.footprint_m``) and
        the person's at the last capture (NaN without a person)."""
        if self.obstacle is None or self.obstacle_pose is None:
            return math.nan
        front, rear, half = self.scenario.footprint_m
        robot = rectangle(self.dynamics.pose, front, rear, half)
        return polygon_gap(robot, self.obstacle.footprint(self.obstacle_pose))

    def place(self, pose: Pose2D, stream: str | None = None) -> None:
        """Put the robot at rest at ``pose``, empty the command queue and reset the camera's
        exposure. ``stream`` (a run's name) restarts the sensor's and the dynamics' random
        noise from (``seed``, ``stream``), so that a run sees the same noise whichever runs
        came before it in this simulation; None keeps the streams going."""
        if stream is not None:
            sensor_seed, dynamics_seed = (
                int(v)
                for v in np.random.SeedSequence(
                    [self.seed, zlib.crc32(stream.encode("utf-8"))]
                ).generate_state(2)
            )  # fmt: skip
            self.sensor.reseed(sensor_seed)
            self.dynamics.reseed(dynamics_seed)
        self.dynamics.reset(pose)
        self.delay.reset()
        self.sensor.reset()

    def set_appearance(self, appearance: Appearance | None) -> None:
        """Render from now on under ``appearance`` (None: the teach run's). A change of season
        rebuilds the world with recoloured textures (:func:`~snapnav.sim.appearance.season_world`).
        """
        new = appearance if appearance is not None else Appearance()
        if new.season != self.appearance.season:
            world = self._world if new.season is None else season_world(self._world, new.season)
            self.renderer.close()
            self.model = render.compile_world(world)
            self.renderer = render.WorldRenderer(self.model, self.camera)
        self.appearance = new

    def T_world_camera(self) -> FloatArray:
        T: FloatArray = self.dynamics.T_world_robot() @ self.camera.T_robot_camera
        return T

    def capture(self, stamp: float) -> Frame:
        """Render and sense one frame at the robot's current pose (and the person's, when one
        moves: :meth:`start_obstacle`)."""
        if self.obstacle is not None:
            pose = self.obstacle.pose(stamp, self.dynamics.pose)
            self.renderer.set_body(OBSTACLE_BODY, (pose.x, pose.y, PERSON_HALF_M[2]), pose.yaw)
            self.obstacle_pose = pose
        out = self.renderer.render(self.T_world_camera())
        rgb = apply_appearance(out.rgb, self.appearance, stamp)
        frame = self.sensor.measure(
            rgb, out.depth_m, stamp, self.dynamics.yaw_rate, self.dynamics.pitch_rate,
            self.dynamics.pose.yaw,
        )  # fmt: skip
        if self.recorder is not None:
            self.recorder.captured(frame, self.dynamics.T_world_robot())
        return frame

    def actuate(self, command: Any, fallback_twist: FloatArray | None = None) -> None:
        """Issue a navigator command (``.twist_robot``, ``.actuators``) and run the robot for
        one frame period (the command takes effect after the scenario's ``latency_s``). A
        scenario with ``twist_only`` ignores ``.actuators``."""
        dyn = self.dynamics
        twist = getattr(command, "twist_robot", None) if command is not None else None
        if twist is None:
            twist = fallback_twist if fallback_twist is not None else np.zeros(6)
        twist = np.asarray(twist, dtype=np.float64)
        if self.recorder is not None:
            self.recorder.commanded(twist)
        actuators = getattr(command, "actuators", None) if command is not None else None
        if self.scenario.twist_only:
            actuators = None  # the robot takes cmd_vel only: its own inverse makes the thrusts
        thrusts = None
        if isinstance(dyn, BoatPlant) and actuators is not None and np.size(actuators) == 2:
            thrusts = np.asarray(actuators, dtype=np.float64)
        self.delay.advance(dyn.stamp, self.dt_s, (twist, thrusts), self._apply)

    def _apply(self, command: tuple[FloatArray, FloatArray | None], duration_s: float) -> None:
        twist, thrusts = command
        dyn = self.dynamics
        if thrusts is not None and isinstance(dyn, BoatPlant):
            dyn.step_thrust(float(thrusts[0]), float(thrusts[1]), duration_s)
        else:
            dyn.step(twist, duration_s)

    def close(self) -> None:
        try:
            if self.recorder is not None:
                self.recorder.close()
        finally:
            self.renderer.close()

    def __enter__(self) -> Simulation:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
