"""Robot models: the last stage of the arbiter, mapping (vx, ωz) to what the robot takes.

Robot types differ only here and in their dynamics (docs/conventions.md). A :class:`RobotModel`
takes the arbiter's limited command and a time step and returns a :class:`RobotCommand`: the
actuator values and the twist those actuators realise (or track), plus the reason if it had to
change the command. Models keep the little state they need (last wheel speeds, last thrusts, the
boat's estimated speed) and are reset with the arbiter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from snapnav.errors import ConfigError

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class RobotCommand:
    """What a robot model made of a command.

    ``actuators`` (k,) are the values sent to the robot, named by the model's
    ``actuator_names``; ``vx_mps``/``wz_radps`` the twist they realise (a boat: the twist its
    thrusts track); ``reason`` is empty when the model did not change the command.
    """

    actuators: FloatArray
    vx_mps: float
    wz_radps: float
    reason: str = ""


@runtime_checkable
class RobotModel(Protocol):
    """The last stage of the arbiter: (vx, ωz) → actuators, within the robot's limits."""

    @property
    def actuator_names(self) -> tuple[str, ...]:
        """Names (with units) of the actuator values, e.g. ``("v_left_mps", "v_right_mps")``."""
        ...

    def command(self, vx_mps: float, wz_radps: float, dt_s: float) -> RobotCommand:
        """Map a command to actuators; dt_s ≥ 0 is the time since the previous call."""
        ...

    def reset(self) -> None:
        """Forget all state (as at rest)."""
        ...


class Unicycle:
    """The identity robot: actuators are (v_mps, w_radps) themselves, no limits of its own.

    Used when the arbiter has no robot model; the arbiter's own clipping still applies.

    >>> Unicycle().command(0.2, 0.1, 0.05).actuators.tolist()
    [0.2, 0.1]
    """

    @property
    def actuator_names(self) -> tuple[str, ...]:
        return ("v_mps", "w_radps")

    def command(self, vx_mps: float, wz_radps: float, dt_s: float) -> RobotCommand:
        return RobotCommand(np.array([vx_mps, wz_radps], dtype=np.float64), vx_mps, wz_radps)

    def reset(self) -> None:
        return None


def _require(cls: str, name: str, value: float, *, allow_inf: bool = False) -> float:
    """value as a float if > 0 (and finite unless allow_inf), else a ConfigError naming it."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{cls}.{name} must be a number, got {value!r}")
    v = float(value)
    if math.isnan(v) or not v > 0 or (math.isinf(v) and not allow_inf):
        limit = "> 0" if allow_inf else "finite and > 0"
        raise ConfigError(f"{cls}.{name} must be {limit}, got {value!r}")
    return v


def _time_step(dt_s: float) -> float:
    """A usable time step: NaN, inf or negative count as 0 (no integration)."""
    return dt_s if math.isfinite(dt_s) and dt_s > 0 else 0.0


class DiffDriveStage:
    """A differential-drive ground robot: (vx, ωz) ↔ wheel surface speeds (v_left, v_right).

    Inverse kinematics with wheel base b (the distance between the wheels' contact points)::

        v_left = vx − ωz·b/2,    v_right = vx + ωz·b/2
        vx = (v_left + v_right)/2,    ωz = (v_right − v_left)/b

    Limits, each preserving the direction of the command:

    - wheel speed: if max(|v_left|, |v_right|) > max_wheel_mps both wheels are scaled by the
      same factor, which keeps the curvature ωz/vx (the robot follows the same arc, slower);
    - wheel acceleration: the change of both wheels since the last call is scaled by the same
      factor so that neither exceeds ``max_wheel_accel_mps2·dt`` (``math.inf`` disables it).

    ``actuators`` are ``(v_left_mps, v_right_mps)``; the returned twist is the forward kinematics
    of the wheel speeds actually sent. Defaults (b = 0.4 m, 0.8 m/s, 3.0 m/s²) suit a small
    indoor robot and leave the arbiter's default limits (0.5 m/s, 1 rad/s) unsaturated.

    >>> robot = DiffDriveStage(wheel_base_m=0.5, max_wheel_mps=1.0, max_wheel_accel_mps2=math.inf)
    >>> robot.command(0.5, 1.0, 0.1).actuators.tolist()
    [0.25, 0.75]
    >>> robot.command(2.0, 2.0, 0.1).actuators.round(6).tolist()  # (1.5, 2.5) × 1/2.5
    [0.6, 1.0]
    """

    def __init__(
        self,
        wheel_base_m: float = 0.4,
        max_wheel_mps: float = 0.8,
        max_wheel_accel_mps2: float = 3.0,
    ) -> None:
        self.wheel_base_m = _require("DiffDriveStage", "wheel_base_m", wheel_base_m)
        self.max_wheel_mps = _require("DiffDriveStage", "max_wheel_mps", max_wheel_mps)
        self.max_wheel_accel_mps2 = _require(
            "DiffDriveStage", "max_wheel_accel_mps2", max_wheel_accel_mps2, allow_inf=True
        )
        self._wheels = (0.0, 0.0)

    @property
    def actuator_names(self) -> tuple[str, ...]:
        return ("v_left_mps", "v_right_mps")

    @property
    def wheels_mps(self) -> tuple[float, float]:
        """The wheel speeds sent last (v_left, v_right)."""
        return self._wheels

    def wheel_speeds(self, vx_mps: float, wz_radps: float) -> tuple[float, float]:
        """(v_left, v_right) = (vx − ωz·b/2, vx + ωz·b/2), no limits."""
        half = 0.5 * self.wheel_base_m * wz_radps
        return vx_mps - half, vx_mps + half

    def twist(self, v_left_mps: float, v_right_mps: float) -> tuple[float, float]:
        """(vx, ωz) = ((v_left + v_right)/2, (v_right − v_left)/b)."""
        return 0.5 * (v_left_mps + v_right_mps), (v_right_mps - v_left_mps) / self.wheel_base_m

    def command(self, vx_mps: float, wz_radps: float, dt_s: float) -> RobotCommand:
        dt = _time_step(dt_s)
        reasons = []
        vl, vr = self.wheel_speeds(vx_mps, wz_radps)
        peak = max(abs(vl), abs(vr))
        if peak > self.max_wheel_mps:
            k = self.max_wheel_mps / peak
            vl, vr = vl * k, vr * k
            reasons.append(f"wheel speed limit: both wheels × {k:.3g}")
        pl, pr = self._wheels
        change = max(abs(vl - pl), abs(vr - pr))
        a = self.max_wheel_accel_mps2
        allowed = math.inf if math.isinf(a) else a * dt  # inf·0 would be NaN
        if change > allowed:
            k = allowed / change
            vl, vr = pl + k * (vl - pl), pr + k * (vr - pr)
            reasons.append(f"wheel acceleration limit: change × {k:.3g}")
        self._wheels = (vl, vr)
        vx, wz = self.twist(vl, vr)
        return RobotCommand(np.array([vl, vr], dtype=np.float64), vx, wz, "; ".join(reasons))

    def reset(self) -> None:
        self._wheels = (0.0, 0.0)


@dataclass(frozen=True)
class BoatModel:
    """A small surge/yaw model of a differential-thrust catamaran (thesis 7.2: thrust sets
    acceleration, not speed). u is the surge speed (m/s), r the yaw rate (rad/s)::

        m·u̇ = T_l + T_r − d_u·u·|u| − d_u1·u
        I·ṙ = (T_r − T_l)·b/2 − d_r·r·|r| − d_r1·r

    m includes the added mass, b is the distance between the thrusters. Sway is not modelled
    (the hulls resist it). Thrusts are limited to [−max_reverse_thrust_n, max_thrust_n] (a
    propeller pushes less in reverse) and change at most ``max_thrust_rate_nps`` per second.

    Defaults describe a small catamaran (≈ 30 kg with added mass, thrusters 0.8 m apart,
    30 N forward each): top speed ≈ 1.6 m/s, 0.5 m/s needs 7.5 N in total. The simulator holds
    the *true* dynamics; this model only inverts the thrust → speed relation.

    Attributes:
        drag_surge_quad_nsm2: d_u, N·s²/m²
        drag_surge_lin_nsm: d_u1, N·s/m
        drag_yaw_quad_nms2: d_r, N·m·s²
        drag_yaw_lin_nms: d_r1, N·m·s
    """

    mass_kg: float = 30.0
    inertia_kgm2: float = 4.0
    thruster_separation_m: float = 0.8
    drag_surge_quad_nsm2: float = 20.0
    drag_surge_lin_nsm: float = 5.0
    drag_yaw_quad_nms2: float = 5.0
    drag_yaw_lin_nms: float = 2.0
    max_thrust_n: float = 30.0
    max_reverse_thrust_n: float = 15.0
    max_thrust_rate_nps: float = 60.0

    def __post_init__(self) -> None:
        for f in fields(self):
            object.__setattr__(self, f.name, _require("BoatModel", f.name, getattr(self, f.name)))

    def surge_force_n(self, u_mps: float) -> float:
        """The drag d_u·u·|u| + d_u1·u, which a steady surge speed u needs as total thrust."""
        return self.drag_surge_quad_nsm2 * u_mps * abs(u_mps) + self.drag_surge_lin_nsm * u_mps

    def yaw_moment_nm(self, r_radps: float) -> float:
        """The drag d_r·r·|r| + d_r1·r, which a steady yaw rate r needs as moment."""
        return self.drag_yaw_quad_nms2 * r_radps * abs(r_radps) + self.drag_yaw_lin_nms * r_radps

    def steady_surge_mps(self, force_n: float) -> float:
        """The steady surge speed u that a total thrust F holds: the inverse of
        :meth:`surge_force_n`, u = sign(F)·(√(d_u1² + 4·d_u·|F|) − d_u1)/(2·d_u).

        >>> m = BoatModel(); round(m.steady_surge_mps(m.surge_force_n(-0.3)), 12)
        -0.3
        """
        return _drag_inverse(force_n, self.drag_surge_quad_nsm2, self.drag_surge_lin_nsm)

    def steady_yaw_radps(self, moment_nm: float) -> float:
        """The steady yaw rate r that a yaw moment N holds (the inverse of
        :meth:`yaw_moment_nm`)."""
        return _drag_inverse(moment_nm, self.drag_yaw_quad_nms2, self.drag_yaw_lin_nms)

    def step(
        self, u_mps: float, r_radps: float, thrust_left_n: float, thrust_right_n: float, dt_s: float
    ) -> tuple[float, float]:
        """(u, r) after dt_s with constant thrusts, integrated in steps of at most 0.01 s.

        Each step treats the drag implicitly (u ← (u + h·T/m) / (1 + h·(d_u·|u| + d_u1)/m)),
        stable for any step and exact at steady state.
        """
        dt = _time_step(dt_s)
        if dt == 0.0:
            return u_mps, r_radps
        n = min(10_000, max(1, math.ceil(dt / 0.01)))
        h = dt / n
        force = thrust_left_n + thrust_right_n
        moment = (thrust_right_n - thrust_left_n) * 0.5 * self.thruster_separation_m
        u, r = u_mps, r_radps
        m, inertia = self.mass_kg, self.inertia_kgm2
        for _ in range(n):
            u = (u + h * force / m) / (
                1.0 + h * (self.drag_surge_quad_nsm2 * abs(u) + self.drag_surge_lin_nsm) / m
            )
            r = (r + h * moment / inertia) / (
                1.0 + h * (self.drag_yaw_quad_nms2 * abs(r) + self.drag_yaw_lin_nms) / inertia
            )
        return u, r


def _drag_inverse(load: float, quad: float, lin: float) -> float:
    """x ≥ 0 with quad·x² + lin·x = |load|, signed as ``load`` (the inverse of a drag law)."""
    a = abs(load)
    if quad > 0.0:
        x = 2.0 * a / (lin + math.sqrt(lin * lin + 4.0 * quad * a))  # no cancellation
    elif lin > 0.0:
        x = a / lin
    else:
        return 0.0
    return math.copysign(x, load) if x else 0.0


class BoatStage:
    """Desired twist → thrusts of a differential-thrust catamaran, by inverting :class:`BoatModel`.

    The boat has no speed sensor here, so it estimates its speed (û, r̂) by integrating the same
    model with the thrusts it has sent. Each call, after advancing that estimate by dt with the
    thrusts sent last time::

        F = d_u·u*·|u*| + d_u1·u*  +  m·k_u·(u* − û)        total thrust (feed-forward + P)
        N = d_r·r*·|r*| + d_r1·r*  +  I·k_r·(r* − r̂)        yaw moment
        T_r − T_l = 2·N/b,   T_r + T_l = F

    The feed-forward holds the desired speed against drag; the proportional term (gains in 1/s:
    the inverse time constant of the speed error) accelerates towards it. Allocation gives yaw
    priority: the differential is kept and the common thrust shifted to fit the limits, then
    each thruster is rate limited. Without a measured yaw rate a mismatch between this model
    and the real boat is not corrected; the visual homing loop closes around it.

    **With a gyro** (:meth:`observe_yaw_rate` before the tick's :meth:`command`, from
    ``Frame.yaw_rate_radps``) the yaw moment closes a PI loop on the measured rate r_m::

        r̂ = r_m,   N = d_r·r*·|r*| + d_r1·r* + I·k_r·(r* − r_m) + N_I,
        Ṅ_I = k_I·I·(r* − r_m)                         (held while the thrusts saturate)

    with k_I = ``yaw_integral_per_s`` (0.5/s: a time constant of 2 s, slower than a thrust lag
    of 1 s, with which 2/s left a heavy boat 1.3 m off its line in calm water), N_I
    bounded by the moment the thrusters can make and cleared by a stop command (zero speed
    and rate: the stage never holds a rate on its own). The integral learns what the
    model lacks — the simulated catamaran's yaw drag is four times the default model's, and
    in 3 m/s of cross wind the bow otherwise turns into the wind at an eighth of the rate asked
    for (``docs/boat.md``, *A gyro*). A tick without a measurement falls back to the model's
    estimate and holds N_I.

    ``actuators`` are ``(thrust_left_N, thrust_right_N)``; the returned twist is the desired one
    (what the thrusts track), ``estimate`` the modelled speed, and :meth:`thrust_twist` the
    twist for a boat driven through ``cmd_vel`` instead: the one whose steady-state thrusts
    are the thrusts just sent.
    """

    def __init__(
        self,
        model: BoatModel | None = None,
        surge_gain_per_s: float = 1.0,
        yaw_gain_per_s: float = 2.0,
        yaw_integral_per_s: float = 0.5,
    ) -> None:
        self.model = model if model is not None else BoatModel()
        if not isinstance(self.model, BoatModel):
            raise ConfigError(f"BoatStage.model must be a BoatModel, got {type(model).__name__}")
        self.surge_gain_per_s = _require("BoatStage", "surge_gain_per_s", surge_gain_per_s)
        self.yaw_gain_per_s = _require("BoatStage", "yaw_gain_per_s", yaw_gain_per_s)
        self.yaw_integral_per_s = _require("BoatStage", "yaw_integral_per_s", yaw_integral_per_s)
        self.reset()

    @property
    def actuator_names(self) -> tuple[str, ...]:
        return ("thrust_left_N", "thrust_right_N")

    @property
    def estimate(self) -> tuple[float, float]:
        """The modelled (surge speed m/s, yaw rate rad/s) given the thrusts sent so far."""
        return self._u, self._r

    @property
    def thrusts_n(self) -> tuple[float, float]:
        """The thrusts sent last (left, right)."""
        return self._thrusts

    def reset(self) -> None:
        self._u, self._r = 0.0, 0.0
        self._thrusts = (0.0, 0.0)
        self._r_measured: float | None = None
        self._moment_integral = 0.0

    def observe_yaw_rate(self, yaw_rate_radps: float | None) -> None:
        """The gyro's yaw rate (rad/s) for the next :meth:`command`; None or non-finite: none.

        >>> st = BoatStage(); st.observe_yaw_rate(0.0)
        >>> for _ in range(50): _ = st.command(0.3, 0.2, 0.1); st.observe_yaw_rate(0.0)
        >>> st.yaw_moment_integral_nm > 0   # a boat that does not turn: the integral grows
        True
        """
        r = None if yaw_rate_radps is None else float(yaw_rate_radps)
        self._r_measured = r if r is not None and math.isfinite(r) else None

    @property
    def yaw_moment_integral_nm(self) -> float:
        """N_I, the yaw moment the gyro's rate loop has learnt (N·m; 0 without a gyro)."""
        return self._moment_integral

    def thrust_twist(self) -> tuple[float, float]:
        """(vx, ωz) whose steady state needs the thrusts sent last, under the model:

            vx = F⁻¹(T_l + T_r),   ωz = N⁻¹((T_r − T_l)·b/2)

        with F⁻¹, N⁻¹ the inverses of the drag laws (:meth:`BoatModel.steady_surge_mps`,
        :meth:`BoatModel.steady_yaw_radps`). A ``cmd_vel`` driver that turns a twist into
        thrusts by the steady-state inverse of its boat's drag (thrust = drag at the commanded
        speed) then applies these thrusts, with the acceleration and braking in them, where the
        desired twist would give it only the drag of the speed wanted: braking from 0.3 m/s,
        a desired 0 is no thrust at all. Once the modelled speed has reached the desired one
        the two twists are equal.

        >>> st = BoatStage(); _ = st.command(0.3, 0.0, 0.1)   # accelerating from rest
        >>> vx, wz = st.thrust_twist(); round(vx, 3), round(wz, 3)
        (0.66, 0.0)
        """
        m, (tl, tr) = self.model, self._thrusts
        moment = (tr - tl) * m.thruster_separation_m / 2.0
        return m.steady_surge_mps(tl + tr), m.steady_yaw_radps(moment)

    def allocate(self, force_n: float, moment_nm: float) -> tuple[float, float, bool]:
        """(T_l, T_r, saturated) for a total thrust and yaw moment, yaw first within limits."""
        m = self.model
        hi, lo = m.max_thrust_n, -m.max_reverse_thrust_n
        diff = 2.0 * moment_nm / m.thruster_separation_m
        diff_c = max(lo - hi, min(hi - lo, diff))
        common = 0.5 * force_n
        common_c = max(lo + 0.5 * abs(diff_c), min(hi - 0.5 * abs(diff_c), common))
        saturated = diff_c != diff or common_c != common
        return common_c - 0.5 * diff_c, common_c + 0.5 * diff_c, saturated

    def command(self, vx_mps: float, wz_radps: float, dt_s: float) -> RobotCommand:
        m, dt = self.model, _time_step(dt_s)
        self._u, self._r = m.step(self._u, self._r, *self._thrusts, dt)
        measured, self._r_measured = self._r_measured, None
        stop = vx_mps == 0.0 and wz_radps == 0.0
        if stop:
            self._moment_integral = 0.0  # never hold a rate on the integral's behalf
        if measured is not None:
            self._r = measured
        force = m.surge_force_n(vx_mps) + m.mass_kg * self.surge_gain_per_s * (vx_mps - self._u)
        moment = (
            m.yaw_moment_nm(wz_radps)
            + m.inertia_kgm2 * self.yaw_gain_per_s * (wz_radps - self._r)
            + self._moment_integral
        )
        tl, tr, saturated = self.allocate(force, moment)
        if measured is not None and not saturated and not stop:
            most = (m.max_thrust_n + m.max_reverse_thrust_n) * m.thruster_separation_m / 2.0
            grown = self._moment_integral + (
                self.yaw_integral_per_s * m.inertia_kgm2 * (wz_radps - measured) * dt
            )
            self._moment_integral = max(-most, min(most, grown))
        reasons = ["thrust limit (yaw first)"] if saturated else []
        step = m.max_thrust_rate_nps * dt
        pl, pr = self._thrusts
        tl_c = max(pl - step, min(pl + step, tl))
        tr_c = max(pr - step, min(pr + step, tr))
        if (tl_c, tr_c) != (tl, tr):
            reasons.append("thrust rate limit")
        self._thrusts = (tl_c, tr_c)
        return RobotCommand(
            np.array([tl_c, tr_c], dtype=np.float64), vx_mps, wz_radps, "; ".join(reasons)
        )


@dataclass(frozen=True)
class DiffDriveParams:
    """A differential-drive robot: the one description shared by the arbiter's
    :class:`DiffDriveStage` and the simulated plant (``snapnav.sim.dynamics.DiffDrivePlant``).

    Attributes:
        wheel_base_m: b, the distance between the wheels' contact points.
        max_wheel_mps: the fastest a wheel may be driven.
        max_wheel_accel_mps2: the arbiter's limit on the change of a wheel's speed.
    """

    wheel_base_m: float = 0.4
    max_wheel_mps: float = 0.8
    max_wheel_accel_mps2: float = 3.0

    def stage(self) -> DiffDriveStage:
        """The arbiter's last stage for this robot."""
        return DiffDriveStage(self.wheel_base_m, self.max_wheel_mps, self.max_wheel_accel_mps2)


@dataclass(frozen=True)
class BoatParams:
    """A differential-thrust boat: the one description shared by the arbiter's :class:`BoatStage`
    and the simulated plant (``snapnav.sim.dynamics.BoatPlant`` takes the thruster separation).

    Attributes:
        model: the surge/yaw model the arbiter inverts (:class:`BoatModel`).
        surge_gain_per_s, yaw_gain_per_s: the speed loops' gains (1/time constant).
        yaw_integral_per_s: k_I, the gain of the gyro's yaw-rate integral (1/s; used only
            with a measured yaw rate, :meth:`BoatStage.observe_yaw_rate`).
    """

    model: BoatModel = field(default_factory=BoatModel)
    surge_gain_per_s: float = 1.0
    yaw_gain_per_s: float = 2.0
    yaw_integral_per_s: float = 0.5

    def stage(self) -> BoatStage:
        """The arbiter's last stage for this robot."""
        return BoatStage(
            self.model, self.surge_gain_per_s, self.yaw_gain_per_s, self.yaw_integral_per_s
        )
