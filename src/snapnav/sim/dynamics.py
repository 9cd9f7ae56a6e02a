"""Robot dynamics for the simulator: a differential-drive ground robot and a catamaran boat.

Both take the navigator's robot-frame twist command (vx, ω_z) — held constant between camera
frames — and integrate at a fixed step ``dt_s`` (default 10 ms, semi-implicit Euler with a
midpoint heading). Both expose the same small interface (:class:`RobotDynamics`): ``reset``,
``step``, ``pose``, ``T_world_robot``, and the rates the sensor model needs for motion blur.

**Differential drive** (:class:`DiffDrivePlant`; the robot's :class:`DiffDriveParams` and the
simulated :class:`DiffDrivePhysics`). Commanded wheel
speeds from the unicycle command (track b):

    v_L* = v − ω·b/2,   v_R* = v + ω·b/2,   clipped to ±v_max (scaled together, so ω/v is kept),

and each wheel speed follows its set-point with an acceleration limit a_max:

    v_i ← v_i + clip(v_i* − v_i, −a_max·Δt, a_max·Δt).

With a motor time constant τ > 0 (``DiffDrivePhysics.motor_tau_s``, default 0: no lag) the wheel
speed is a first-order lag v̇_i = (v_i* − v_i)/τ, integrated exactly over each step and still
bounded by the acceleration limit:

    v_i ← v_i + clip((v_i* − v_i)·(1 − e^{−Δt/τ}), −a_max·Δt, a_max·Δt).

Slip: each wheel's ground speed is v_i·(1 + s_i), s_i an Ornstein–Uhlenbeck process with standard
deviation σ_s and correlation time τ_s (s ← s·e^{−Δt/τ} + σ_s·√(1 − e^{−2Δt/τ})·n, n ~ N(0, 1)).
Body motion: v = (v_R′ + v_L′)/2, ω = (v_R′ − v_L′)/b, x += v·cos(ψ + ω·Δt/2)·Δt, etc.

**Catamaran** (:class:`BoatPlant`, :class:`BoatPhysics`, environment :class:`Water`). Body
velocities relative to the water, surge u, sway v, yaw rate r (Fossen's 3-DOF manoeuvring model
with diagonal added mass and linear + quadratic drag):

    (m + X_a)·u̇ = T_L + T_R + (m + Y_a)·v·r − X_u·u − X_uu·|u|·u + F_wind,x + F_wave,x
    (m + Y_a)·v̇ = −(m + X_a)·u·r − Y_v·v − Y_vv·|v|·v + F_wind,y + F_wave,y
    (I_z + N_a)·ṙ = (T_R − T_L)·d/2 − N_r·r − N_rr·|r|·r + N_wind + N_wave

Thrust sets *acceleration*, not speed (thesis 7.2). Position over ground adds the current c:
ẋ = u·cosψ − v·sinψ + c_x, ẏ = u·sinψ + v·cosψ + c_y, ψ̇ = r.

Thrust allocation (:func:`boat_thrusts`): the command (v*, ω*) is turned into the thrusts that
would hold that speed in calm water at steady state, T_L + T_R = X_u·v* + X_uu·|v*|·v*,
(T_R − T_L)·d/2 = N_r·ω* + N_rr·|ω*|·ω*, each clipped to ±T_max — like the thesis's boat, where a
speed command sets motor thrust and the speed follows with a lag of (m + X_a)/(X_u + 2·X_uu·|u|).

Wind: apparent wind V_a = V_wind − V_ground in the body frame (a_x, a_y);
F_wind,x = ½·ρ_air·C_xA·a_x·|a_x|, F_wind,y = ½·ρ_air·C_yA·a_y·|a_y|, N_wind = ℓ_w·F_wind,y; gusts
scale the wind speed by (1 + g), g an Ornstein–Uhlenbeck process (σ_g, τ_g). Waves of height H
and period T_w: a mean drift force c_drift·H² along the wave direction, a random yaw moment, and
camera motion from roll, pitch and heave,

    φ(t) = k_φ·H·(sin(2πt/T_w + p₁) + 0.3·sin(3.4πt/T_w + p₂)),   θ(t) = k_θ·H·sin(2πt/T_w + p₃),
    z(t) = H/2·sin(2πt/T_w + p₄)

(kinematic: roll and pitch move the camera, not the planar dynamics).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from snapnav.core.arbiter.robots import BoatParams, DiffDriveParams
from snapnav.errors import ConfigError
from snapnav.sim.poses import Pose2D, T_world_robot, wrap_angle

FloatArray = NDArray[np.float64]


def _ou_step(s: float, sigma: float, tau: float, dt: float, rng: np.random.Generator) -> float:
    """One exact step of an Ornstein–Uhlenbeck process with stationary std ``sigma``."""
    if sigma <= 0:
        return 0.0
    a = math.exp(-dt / tau)
    return s * a + sigma * math.sqrt(1.0 - a * a) * float(rng.standard_normal())


def _command(twist: Any) -> tuple[float, float]:
    t = np.asarray(twist, dtype=np.float64).reshape(-1)
    if t.shape != (6,) or not np.all(np.isfinite(t)):
        raise ConfigError(f"a twist command must be 6 finite numbers, got {t.tolist()}")
    return float(t[0]), float(t[5])


class RobotDynamics(Protocol):
    """What the runner needs from a robot model."""

    dt_s: float

    def reset(self, pose: Pose2D, stamp: float = 0.0) -> None: ...

    def reseed(self, seed: int) -> None: ...

    def step(self, twist_robot: Any, duration_s: float) -> None: ...

    @property
    def pose(self) -> Pose2D: ...

    @property
    def stamp(self) -> float: ...

    def T_world_robot(self) -> FloatArray: ...

    @property
    def yaw_rate(self) -> float: ...

    @property
    def pitch_rate(self) -> float: ...

    @property
    def speed(self) -> float: ...


# --------------------------------------------------------------------------------------------------
# Differential drive
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class DiffDrivePhysics:
    """What only the simulated ground robot has (a small indoor robot like the thesis's BIBA).

    Its geometry and wheel-speed limit are the robot's own :class:`DiffDriveParams`, shared with
    the arbiter. ``motor_accel_mps2`` is what the simulated motors can do (a_max above), which a
    real robot's arbiter limit (``DiffDriveParams.max_wheel_accel_mps2``) need not know.
    ``motor_tau_s`` is the motors' first-order time constant τ (0: the wheels follow their
    set-points as fast as the acceleration limit allows).
    """

    motor_accel_mps2: float = 1.0
    slip_sigma: float = 0.02
    slip_tau_s: float = 0.5
    dt_s: float = 0.01
    seed: int = 0
    motor_tau_s: float = 0.0

    def __post_init__(self) -> None:
        for name in ("motor_accel_mps2", "slip_tau_s", "dt_s"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"DiffDrivePhysics.{name} must be positive")
        if not (self.motor_tau_s >= 0 and math.isfinite(self.motor_tau_s)):
            raise ConfigError("DiffDrivePhysics.motor_tau_s must be ≥ 0")


class DiffDrivePlant:
    """Differential-drive ground robot (equations in the module docstring)."""

    def __init__(
        self, robot: DiffDriveParams | None = None, physics: DiffDrivePhysics | None = None
    ) -> None:
        self.robot = robot or DiffDriveParams()
        self.physics = physics or DiffDrivePhysics()
        self.dt_s = self.physics.dt_s
        self._rng = np.random.default_rng(self.physics.seed)
        self.reset(Pose2D(0.0, 0.0, 0.0))

    def reseed(self, seed: int) -> None:
        """Restart the wheel-slip noise from ``seed``."""
        self._rng = np.random.default_rng(seed)

    def reset(self, pose: Pose2D, stamp: float = 0.0) -> None:
        """Place the robot at rest at ``pose``."""
        self._x, self._y, self._yaw = pose.x, pose.y, pose.yaw
        self.wheel_mps = np.zeros(2)  # (left, right) wheel surface speeds
        self._slip = np.zeros(2)
        self._v = 0.0
        self._w = 0.0
        self._t = stamp

    def wheel_setpoints(self, v: float, w: float) -> FloatArray:
        """(v_L*, v_R*) for a unicycle command, scaled together into ±max_wheel_mps."""
        b, v_max = self.robot.wheel_base_m, self.robot.max_wheel_mps
        sp = np.array([v - w * b / 2, v + w * b / 2])
        peak = float(np.abs(sp).max())
        if peak > v_max:
            sp *= v_max / peak
        return sp

    def step(self, twist_robot: Any, duration_s: float) -> None:
        """Hold the command (vx, ω_z of a (6,) twist) for ``duration_s``, integrating at dt_s."""
        v_cmd, w_cmd = _command(twist_robot)
        p, track = self.physics, self.robot.wheel_base_m
        sp = self.wheel_setpoints(v_cmd, w_cmd)
        n = max(1, round(duration_s / p.dt_s))
        dt = duration_s / n
        dv = p.motor_accel_mps2 * dt
        lag = 1.0 if p.motor_tau_s == 0 else -math.expm1(-dt / p.motor_tau_s)
        for _ in range(n):
            self.wheel_mps += np.clip(lag * (sp - self.wheel_mps), -dv, dv)
            for i in range(2):
                self._slip[i] = _ou_step(self._slip[i], p.slip_sigma, p.slip_tau_s, dt, self._rng)
            ground = self.wheel_mps * (1.0 + np.clip(self._slip, -0.5, 0.5))
            v = float(ground.mean())
            w = float((ground[1] - ground[0]) / track)
            mid = self._yaw + 0.5 * w * dt
            self._x += v * math.cos(mid) * dt
            self._y += v * math.sin(mid) * dt
            self._yaw = wrap_angle(self._yaw + w * dt)
            self._v, self._w = v, w
        self._t += duration_s

    @property
    def pose(self) -> Pose2D:
        return Pose2D(self._x, self._y, self._yaw)

    @property
    def stamp(self) -> float:
        return self._t

    def T_world_robot(self) -> FloatArray:
        return T_world_robot(self._x, self._y, self._yaw)

    @property
    def yaw_rate(self) -> float:
        return self._w

    @property
    def pitch_rate(self) -> float:
        return 0.0

    @property
    def speed(self) -> float:
        return self._v


# --------------------------------------------------------------------------------------------------
# Boat
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class BoatPhysics:
    """What only the simulated catamaran has (a small ASV like the thesis's Lizhbeth; SI units).

    The thruster separation d is the robot's own (``BoatParams.model.thruster_separation_m``,
    shared with the arbiter); the true mass, drag and thrust limit here differ on purpose from the
    arbiter's :class:`~snapnav.core.arbiter.robots.BoatModel`, which is only a model of them.
    """

    mass_kg: float = 45.0
    inertia_kgm2: float = 12.0
    added_mass_surge_kg: float = 5.0  # X_a = −X_u̇
    added_mass_sway_kg: float = 30.0  # Y_a = −Y_v̇
    added_inertia_kgm2: float = 4.0  # N_a = −N_ṙ
    drag_surge_lin: float = 12.0  # X_u, N·s/m
    drag_surge_quad: float = 25.0  # X_uu, N·s²/m²
    drag_sway_lin: float = 40.0  # Y_v
    drag_sway_quad: float = 80.0  # Y_vv
    drag_yaw_lin: float = 8.0  # N_r, N·m·s
    drag_yaw_quad: float = 6.0  # N_rr, N·m·s²
    thrust_limit_n: float = 20.0  # per thruster, forward and reverse
    wind_area_x_m2: float = 0.35  # C_x·A_x (frontal)
    wind_area_y_m2: float = 0.9  # C_y·A_y (lateral)
    wind_arm_m: float = 0.1  # ℓ_w, centre of lateral pressure ahead of the centre of gravity
    air_density: float = 1.2
    roll_per_wave_m: float = 0.15  # k_φ, rad per metre of wave height
    pitch_per_wave_m: float = 0.10  # k_θ
    wave_drift_n_per_m2: float = 10.0  # c_drift
    wave_yaw_sigma_nm: float = 0.5  # σ of the random wave yaw moment per metre of wave height
    dt_s: float = 0.01
    seed: int = 0
    thrust_lag_s: float = 0.0  # τ_T, the thrusters' first-order lag (0: thrust applied at once)

    def __post_init__(self) -> None:
        if not (self.mass_kg > 0 and self.inertia_kgm2 > 0 and self.dt_s > 0):
            raise ConfigError("BoatPhysics: mass, inertia and dt_s must be positive")
        if not (self.thrust_lag_s >= 0 and math.isfinite(self.thrust_lag_s)):
            raise ConfigError("BoatPhysics.thrust_lag_s must be finite and ≥ 0")
        if not self.thrust_limit_n > 0:
            raise ConfigError("BoatPhysics: the thrust limit must be positive")

    def scaled(self, mass: float = 1.0, drag: float = 1.0, thrust: float = 1.0) -> BoatPhysics:
        """Another hull: masses, inertia and added masses × ``mass``, every drag coefficient
        × ``drag``, the thrust limit × ``thrust`` (the rest unchanged)."""
        if not all(f > 0 and math.isfinite(f) for f in (mass, drag, thrust)):
            raise ConfigError(f"BoatPhysics.scaled: factors must be > 0, got {mass, drag, thrust}")
        return replace(
            self,
            mass_kg=mass * self.mass_kg, inertia_kgm2=mass * self.inertia_kgm2,
            added_mass_surge_kg=mass * self.added_mass_surge_kg,
            added_mass_sway_kg=mass * self.added_mass_sway_kg,
            added_inertia_kgm2=mass * self.added_inertia_kgm2,
            drag_surge_lin=drag * self.drag_surge_lin, drag_surge_quad=drag * self.drag_surge_quad,
            drag_sway_lin=drag * self.drag_sway_lin, drag_sway_quad=drag * self.drag_sway_quad,
            drag_yaw_lin=drag * self.drag_yaw_lin, drag_yaw_quad=drag * self.drag_yaw_quad,
            thrust_limit_n=thrust * self.thrust_limit_n,
        )  # fmt: skip


@dataclass(frozen=True)
class Water:
    """The boat's environment. Wind and current are world-frame vectors (m/s)."""

    wind_mps: tuple[float, float] = (0.0, 0.0)
    gust_sigma: float = 0.0  # σ_g, relative
    gust_tau_s: float = 3.0
    current_mps: tuple[float, float] = (0.0, 0.0)
    wave_height_m: float = 0.0
    wave_period_s: float = 2.0
    wave_direction_rad: float = 0.0  # direction the waves travel to

    @classmethod
    def calm(cls) -> Water:
        return cls()

    @classmethod
    def windy(cls, speed_mps: float = 3.0, direction_rad: float = -math.pi / 2) -> Water:
        """Wind of ``speed_mps`` blowing towards ``direction_rad`` with gusts and 0.25 m waves."""
        return cls(
            wind_mps=(speed_mps * math.cos(direction_rad), speed_mps * math.sin(direction_rad)),
            gust_sigma=0.2, wave_height_m=0.25, wave_period_s=2.0,
            wave_direction_rad=direction_rad,
        )  # fmt: skip


def boat_thrusts(
    v_cmd: float, w_cmd: float, p: BoatPhysics, separation_m: float
) -> tuple[float, float]:
    """(T_L, T_R) in N that hold (v*, ω*) at steady state in calm water, clipped to ±T_max;
    ``separation_m`` is the thruster separation d."""
    total = p.drag_surge_lin * v_cmd + p.drag_surge_quad * abs(v_cmd) * v_cmd
    moment = p.drag_yaw_lin * w_cmd + p.drag_yaw_quad * abs(w_cmd) * w_cmd
    diff = 2.0 * moment / separation_m  # T_R − T_L
    tl, tr = (total - diff) / 2.0, (total + diff) / 2.0
    m = p.thrust_limit_n
    return float(np.clip(tl, -m, m)), float(np.clip(tr, -m, m))


@dataclass
class _BoatState:
    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0
    u: float = 0.0
    v: float = 0.0
    r: float = 0.0
    gust: float = 0.0
    wave_phases: FloatArray = field(default_factory=lambda: np.zeros(4))


class BoatPlant:
    """Differential-thrust catamaran (equations in the module docstring)."""

    def __init__(
        self,
        physics: BoatPhysics | None = None,
        water: Water | None = None,
        robot: BoatParams | None = None,
    ) -> None:
        self.physics = physics or BoatPhysics()
        self.robot = robot or BoatParams()
        self.separation_m = self.robot.model.thruster_separation_m
        self.water = water or Water.calm()
        self.dt_s = self.physics.dt_s
        self._rng = np.random.default_rng(self.physics.seed)
        self.thrusts = (0.0, 0.0)
        self.reset(Pose2D(0.0, 0.0, 0.0))

    def with_water(self, water: Water) -> BoatPlant:
        """A fresh boat with the same parameters in other water."""
        return BoatPlant(replace(self.physics), water, self.robot)

    def reseed(self, seed: int) -> None:
        """Restart the gusts', waves' and yaw disturbance's noise from ``seed``."""
        self._rng = np.random.default_rng(seed)

    def reset(self, pose: Pose2D, stamp: float = 0.0) -> None:
        """Place the boat at rest (relative to the water) at ``pose``."""
        self._s = _BoatState(pose.x, pose.y, pose.yaw)
        self._thrust = np.zeros(2)  # the thrust acting (lags the set-point by thrust_lag_s)
        self._s.wave_phases = self._rng.uniform(0.0, 2 * math.pi, size=4)
        self._t = stamp

    def forces(self, thrust_l: float, thrust_r: float) -> FloatArray:
        """Generalised forces (X, Y, N) on the boat now, excluding Coriolis and drag."""
        p, w, s = self.physics, self.water, self._s
        c, sn = math.cos(s.yaw), math.sin(s.yaw)
        # ground velocity in the world frame
        gx = s.u * c - s.v * sn + w.current_mps[0]
        gy = s.u * sn + s.v * c + w.current_mps[1]
        k = 1.0 + s.gust
        ax_w, ay_w = w.wind_mps[0] * k - gx, w.wind_mps[1] * k - gy
        ax, ay = c * ax_w + sn * ay_w, -sn * ax_w + c * ay_w  # apparent wind in the body frame
        half_rho = 0.5 * p.air_density
        fx = half_rho * p.wind_area_x_m2 * ax * abs(ax)
        fy = half_rho * p.wind_area_y_m2 * ay * abs(ay)
        n = p.wind_arm_m * fy
        h = w.wave_height_m
        if h > 0:
            f = p.wave_drift_n_per_m2 * h * h
            dx, dy = math.cos(w.wave_direction_rad), math.sin(w.wave_direction_rad)
            fx += f * (c * dx + sn * dy)
            fy += f * (-sn * dx + c * dy)
            n += p.wave_yaw_sigma_nm * h * float(self._rng.standard_normal())
        return np.array(
            [fx + thrust_l + thrust_r, fy, n + (thrust_r - thrust_l) * self.separation_m / 2]
        )

    def step(self, twist_robot: Any, duration_s: float) -> None:
        """Hold the command (via :func:`boat_thrusts`) for ``duration_s``, integrating at dt_s."""
        v_cmd, w_cmd = _command(twist_robot)
        self.step_thrust(*boat_thrusts(v_cmd, w_cmd, self.physics, self.separation_m), duration_s)

    def step_thrust(self, thrust_l: float, thrust_r: float, duration_s: float) -> None:
        """Apply thrust set-points (N, clipped to ±T_max) for ``duration_s``; with
        ``thrust_lag_s`` τ_T > 0 the acting thrust follows them as Ṫ = (T* − T)/τ_T."""
        p, s = self.physics, self._s
        m = p.thrust_limit_n
        sp = np.clip(np.array([thrust_l, thrust_r], dtype=np.float64), -m, m)
        self.thrusts = (float(sp[0]), float(sp[1]))
        mx = p.mass_kg + p.added_mass_surge_kg
        my = p.mass_kg + p.added_mass_sway_kg
        mz = p.inertia_kgm2 + p.added_inertia_kgm2
        n = max(1, round(duration_s / p.dt_s))
        dt = duration_s / n
        lag = 1.0 if p.thrust_lag_s == 0 else -math.expm1(-dt / p.thrust_lag_s)
        for _ in range(n):
            self._thrust += lag * (sp - self._thrust)
            tl, tr = float(self._thrust[0]), float(self._thrust[1])
            s.gust = _ou_step(s.gust, self.water.gust_sigma, self.water.gust_tau_s, dt, self._rng)
            fx, fy, fn = self.forces(tl, tr)
            du = (
                fx + my * s.v * s.r - p.drag_surge_lin * s.u - p.drag_surge_quad * abs(s.u) * s.u
            ) / mx
            dv = (
                fy - mx * s.u * s.r - p.drag_sway_lin * s.v - p.drag_sway_quad * abs(s.v) * s.v
            ) / my
            dr = (fn - p.drag_yaw_lin * s.r - p.drag_yaw_quad * abs(s.r) * s.r) / mz
            s.u += du * dt
            s.v += dv * dt
            s.r += dr * dt
            mid = s.yaw + 0.5 * s.r * dt
            c, sn = math.cos(mid), math.sin(mid)
            s.x += (s.u * c - s.v * sn + self.water.current_mps[0]) * dt
            s.y += (s.u * sn + s.v * c + self.water.current_mps[1]) * dt
            s.yaw = wrap_angle(s.yaw + s.r * dt)
        self._t += duration_s

    # -- waves (kinematic camera motion) ----------------------------------------------------------
    def _omega(self) -> float:
        return 2.0 * math.pi / self.water.wave_period_s

    @property
    def roll(self) -> float:
        h = self.water.wave_height_m
        if h <= 0:
            return 0.0
        w, p = self._omega(), self._s.wave_phases
        return (
            self.physics.roll_per_wave_m
            * h
            * (math.sin(w * self._t + p[0]) + 0.3 * math.sin(1.7 * w * self._t + p[1]))
        )

    @property
    def pitch(self) -> float:
        h = self.water.wave_height_m
        if h <= 0:
            return 0.0
        return (
            self.physics.pitch_per_wave_m
            * h
            * math.sin(self._omega() * self._t + self._s.wave_phases[2])
        )

    @property
    def heave(self) -> float:
        h = self.water.wave_height_m
        return (
            0.0 if h <= 0 else 0.5 * h * math.sin(self._omega() * self._t + self._s.wave_phases[3])
        )

    @property
    def pitch_rate(self) -> float:
        h = self.water.wave_height_m
        if h <= 0:
            return 0.0
        w = self._omega()
        return (
            self.physics.pitch_per_wave_m * h * w * math.cos(w * self._t + self._s.wave_phases[2])
        )

    # -- state ----------------------------------------------------------------------------------
    @property
    def pose(self) -> Pose2D:
        return Pose2D(float(self._s.x), float(self._s.y), float(self._s.yaw))

    @property
    def stamp(self) -> float:
        return self._t

    @property
    def velocity_body(self) -> FloatArray:
        """(u, v, r): surge and sway relative to the water (m/s) and yaw rate (rad/s)."""
        return np.array([self._s.u, self._s.v, self._s.r])

    def T_world_robot(self) -> FloatArray:
        s = self._s
        return T_world_robot(s.x, s.y, s.yaw, z=self.heave, roll=self.roll, pitch=self.pitch)

    @property
    def yaw_rate(self) -> float:
        return self._s.r

    @property
    def speed(self) -> float:
        return self._s.u


def make_dynamics(
    robot: str,
    water: Water | None = None,
    seed: int = 0,
    slip_sigma: float = 0.02,
    motor_tau_s: float = 0.0,
    boat_physics: BoatPhysics | None = None,
) -> RobotDynamics:
    """``"diff_drive"`` → :class:`DiffDrivePlant` (with ``slip_sigma`` and the motor time
    constant ``motor_tau_s``), ``"boat"`` → :class:`BoatPlant` (in ``water``, with
    ``boat_physics``, reseeded with ``seed``; None: the default :class:`BoatPhysics`)."""
    if robot == "diff_drive":
        return DiffDrivePlant(
            physics=DiffDrivePhysics(seed=seed, slip_sigma=slip_sigma, motor_tau_s=motor_tau_s)
        )
    if robot == "boat":
        physics = BoatPhysics() if boat_physics is None else boat_physics
        return BoatPlant(replace(physics, seed=seed), water)
    raise ConfigError(f"unknown robot {robot!r}; choose diff_drive or boat")
