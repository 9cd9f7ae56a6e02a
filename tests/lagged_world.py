"""A kinematic closed loop with the dynamics a real robot adds: motor lag, latency, wheel slip.

:class:`LaggedUnicycle` is a unicycle whose speeds follow the command through a first-order lag
(time constant ``lag_s``) after a pure delay ``latency_s`` (image → command on the wheels), and
realise only ``1 − slip`` of it. :func:`teach_and_repeat` teaches a gentle S-shaped path in a
long :class:`~synthetic_world.PointWorld` corridor with that robot (the recorded commands are
the operator's, the motion lags them, as on a real robot) and repeats it from a start offset,
with the real matcher, homing, supervisor and arbiter; it returns the ground-truth trace.
No rendering: a run of 25 s at 10 Hz takes a few seconds.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

import snapnav
from snapnav.core.camera import DepthModel
from snapnav.core.navigator import Navigator, NavigatorConfig
from snapnav.core.path import MapMetadata, TaughtPath
from snapnav.core.supervisor import SupervisorState
from synthetic_world import PointWorld, Unicycle, distance_to_polyline

FloatArray = NDArray[np.float64]

TAUGHT_SPEED_MPS = 0.35


@dataclass
class LaggedUnicycle:
    """A unicycle with latency, a first-order motor lag and slip, integrated in small substeps.

    ``command(t, v, w)`` is sent at time t and reaches the motors at t + ``latency_s``; the
    realised speeds then follow ``v̇ = (v_cmd − v)/lag_s`` (same for ω) and the pose moves with
    ``(1 − slip)·(v, ω)``.
    """

    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0
    lag_s: float = 0.15
    latency_s: float = 0.05
    slip: float = 0.03
    substep_s: float = 0.005
    t: float = 0.0
    v: float = 0.0
    w: float = 0.0
    _cmd: tuple[float, float] = (0.0, 0.0)
    _queue: deque[tuple[float, float, float]] = field(default_factory=deque)

    def command(self, t: float, v: float, w: float) -> None:
        self._queue.append((t + self.latency_s, float(v), float(w)))

    def advance_to(self, t_end: float) -> None:
        body = Unicycle(self.x, self.y, self.theta)
        while self.t < t_end - 1e-12:
            while self._queue and self._queue[0][0] <= self.t + 1e-12:
                _, v, w = self._queue.popleft()
                self._cmd = (v, w)
            h = min(self.substep_s, t_end - self.t)
            if self._queue:
                h = min(h, max(self._queue[0][0] - self.t, 1e-9))
            a = 1.0 - math.exp(-h / self.lag_s) if self.lag_s > 0 else 1.0
            self.v += a * (self._cmd[0] - self.v)
            self.w += a * (self._cmd[1] - self.w)
            k = 1.0 - self.slip
            body.move(k * self.v, k * self.w, h)
            self.t += h
        self.x, self.y, self.theta = body.pose

    @property
    def pose(self) -> tuple[float, float, float]:
        return (self.x, self.y, self.theta)


def operator(t: float) -> tuple[float, float]:
    """The taught drive: 0.35 m/s; straight, a left curve, straight, a right curve, straight."""
    v = TAUGHT_SPEED_MPS
    if t < 3.0:
        return v, 0.0
    if t < 9.0:
        return v, 0.05
    if t < 12.0:
        return v, 0.0
    if t < 18.0:
        return v, -0.05
    return v, 0.0


@dataclass
class Taught:
    path: TaughtPath
    poses: FloatArray  # (N, 3) true pose at every teach frame
    world: PointWorld
    duration_s: float


@dataclass
class Trace:
    """Ground truth of one repeat, one row per frame."""

    state: SupervisorState
    t: FloatArray  # seconds since the start of the repeat
    lateral_m: FloatArray  # unsigned distance to the taught trajectory
    progress_m: FloatArray  # arc length of the closest point on it
    v_cmd: FloatArray  # commanded vx
    w_cmd: FloatArray  # commanded ωz
    path_length_m: float

    def after(self, t0: float) -> NDArray[np.bool_]:
        """Frames from t0 on that are still on the path (not past its end, not settling)."""
        return (self.t >= t0) & (self.progress_m < self.path_length_m - 0.3)


def make_world(seed: int = 0) -> PointWorld:
    """A 15 m corridor seen by an RGB-D camera whose depth covers it (0.5–20 m).

    With the Kinect's 4 m range most points down a long corridor get the 3 m fallback depth,
    which biases homing's lateral estimate (even its sign); this world isolates the control loop
    from that.
    """
    cam = dataclasses.replace(snapnav.kinect_camera(), depth=DepthModel(0.5, 20.0, 3.0))
    return PointWorld(cam, length_m=12.0, half_width_m=1.8, seed=seed)


def teach(
    world: PointWorld,
    hz: float = 10.0,
    lag_s: float = 0.15,
    latency_s: float = 0.05,
    duration_s: float = 24.0,
) -> Taught:
    cam = world.camera
    nav = Navigator(cam, NavigatorConfig(variant="dense"))
    path = TaughtPath(MapMetadata(camera=cam, variant="dense"))
    robot = LaggedUnicycle(lag_s=lag_s, latency_s=latency_s, slip=0.0)
    nav.start_teach(path)
    dt = 1.0 / hz
    poses = []
    for k in range(round(duration_s * hz) + 1):
        t = k * dt
        robot.advance_to(t)
        vx, wz = operator(t) if t < duration_s else (0.0, 0.0)
        out = nav.teach_step(world.view(*robot.pose, stamp=t), (vx, 0, 0, 0, 0, wz))
        poses.append(robot.pose)
        robot.command(t, out.command.twist_robot[0], out.command.twist_robot[5])
    nav.stop_teach()
    return Taught(path, np.array(poses), world, duration_s)


def repeat(
    taught: Taught,
    start: tuple[float, float] = (0.3, math.radians(10.0)),
    hz: float = 10.0,
    lag_s: float = 0.3,
    latency_s: float = 0.05,
    slip: float = 0.03,
    config: NavigatorConfig | None = None,
    max_s: float = 60.0,
    seed: int = 1,
    jitter_s: float = 0.0,
) -> Trace:
    """Repeat from ``start`` = (lateral offset to the right, heading offset to the left); the
    world's pixel noise restarts from ``seed``, so a run does not depend on the runs before.
    Frame ``k`` is taken at ``k/hz`` plus a uniform jitter of ± ``jitter_s`` (a real camera's
    frames do not fall on the taught frames' times)."""
    taught.world._rng = np.random.default_rng(seed)
    jitter = np.random.default_rng(seed + 100)
    x0, y0, th0 = taught.poses[0]
    lat, head = start
    robot = LaggedUnicycle(
        x0 + lat * math.sin(th0), y0 - lat * math.cos(th0), th0 + head,
        lag_s=lag_s, latency_s=latency_s, slip=slip,
    )  # fmt: skip
    nav = Navigator(taught.path.metadata.camera, config or NavigatorConfig(variant="dense"))
    nav.start_repeat(taught.path, localize=False)
    line = taught.poses[:, :2]
    seg = np.diff(line, axis=0)
    length = float(np.sum(np.hypot(seg[:, 0], seg[:, 1])))
    t0 = 100.0
    dt = 1.0 / hz
    rows = []
    state = nav.state
    for k in range(int(max_s * hz)):
        t = k * dt + (float(jitter.uniform(-jitter_s, jitter_s)) if k > 0 else 0.0)
        robot.advance_to(t)
        out = nav.step(taught.world.view(*robot.pose, stamp=t0 + t))
        c = out.command.twist_robot
        robot.command(t, c[0], c[5])
        d, arc = distance_to_polyline(robot.x, robot.y, line)
        rows.append((t, d, arc, c[0], c[5]))
        state = out.state
        if state in (SupervisorState.FINISHED, SupervisorState.LOST):
            break
    a = np.array(rows)
    return Trace(state, a[:, 0], a[:, 1], a[:, 2], a[:, 3], a[:, 4], length)


def settled_metrics(trace: Trace, after_s: float = 10.0) -> dict[str, float]:
    """Lateral RMS and max and the commanded speed's spread from ``after_s`` on."""
    m = trace.after(after_s)
    lat = trace.lateral_m[m]
    v = trace.v_cmd[m]
    err = v - TAUGHT_SPEED_MPS
    signs = np.sign(err - np.mean(err))
    return {
        "lateral_rms_m": float(np.sqrt(np.mean(lat**2))),
        "lateral_max_m": float(np.max(lat)),
        "speed_min_mps": float(np.min(v)),
        "speed_max_mps": float(np.max(v)),
        "speed_std_mps": float(np.std(v)),
        "speed_max_rel_error": float(np.max(np.abs(err)) / TAUGHT_SPEED_MPS),
        "speed_sign_changes": float(np.count_nonzero(signs[1:] * signs[:-1] < 0)),
        "yaw_rate_std_radps": float(np.std(trace.w_cmd[m])),
        "frames": float(np.count_nonzero(m)),
    }
