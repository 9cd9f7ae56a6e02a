"""Dense path tracking for a drifting, underactuated boat (thesis 7.2; ``docs/arbiter.md``).

The thesis's boat failed where thrust sets acceleration and wind pushes the hull sideways. This
law (``control.law = "boat"``, the default for :class:`~snapnav.core.arbiter.robots.BoatStage`)
keeps the recorded command as the feed-forward — which the boat stage turns into thrusts
through its :class:`~snapnav.core.arbiter.robots.BoatModel`, with its surge and yaw-rate loops
— and closes three loops around it on what homing measures (:func:`~snapnav.core.arbiter.
tracking.path_error`: along a, cross d, heading ψ in the node's frame).

Plant, with the drift w (m/s, sideways over ground, from wind, waves and current) unknown::

    ḋ = v·sin ψ + w        ψ̇ = ωz − κ·v        ȧ = v − v_ref

The law (:func:`boat_track`), feed-forward (v_ff, ω_ff), drift estimate ŵ (:class:`DriftEstimate`)::

    vx = (v_ff − clip((a − lead)/T_x, Δv_max))/cos ψ*,  |vx| ≥ min(v_steer, |v_ff|) while v_ff ≠ 0
    ψ* = −clip(atan(d/(v·T_y)), ψ_approach) − clip(atan(ŵ/v), ψ_crab)     crab into the drift
    ωz = ω_ff − clip((ψ − ψ*)/T_θ, Δω_max) − b
    dŵ/dt = d/(T_y·T_I)                                                  (integral of d)
    db/dt = (ψ − ψ*)/(T_θ·T_b),  T_b = 9·T_θ                             (integral of ψ − ψ*)

Linearised with x = v·ψ (sideways speed from the heading) and the heading loop first order::

    ẋ = −(x + d/T_y + ŵ)/T_θ,  ḋ = x + w,  dŵ/dt = d/(T_y·T_I)
    ⇒ T_θ·s³ + s² + s/T_y + 1/(T_y·T_I) = 0

With T_y = 4·T_θ and T_I = 16·T_θ, in x = s·T_θ: x³ + x² + x/4 + 1/64 = 0, three real poles
at x = −0.65, −0.25 and −0.095 (no overshoot; the slowest, T_θ/0.095 ≈ 10.5·T_θ, is the drift
being learned), and a constant drift w leaves no lasting cross-track error (ŵ → w; the bow holds
the crab angle atan(w/v) into the wind). Anti-windup: ŵ is clipped to |v|·tan(ψ_crab) and is
not integrated while the homing is stale or failed, or |v| < v_look,min; the cross-track error
it integrates is clipped to where the approach angle saturates, d_sat = |v|·T_y·tan(ψ_approach).

The yaw bias b (:class:`YawBias`) makes the heading loop follow ψ* although the boat turns
slower than its model says and the wind turns its bow downwind: without it the heading error
stays, the drift estimate saturates at the crab limit and the boat drifts off its line.

The 1/cos ψ* (``crab_speed``) keeps the speed along the path while the bow is turned from it:
without it a boat crabbing 40° made 0.77 of its speed along the path, fell behind, the playback
slowed its feed-forward, and the crab limit |v|·tan ψ_crab shrank with it until the wind won.

There is no pause while lagging: a boat that stops drifts. The playback rate (the supervisor's
``dense.playback = "rate"``, with a lower bound for a boat) slows the reference, and the boat
keeps at least the steerage speed.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Literal, NamedTuple

from snapnav.core.arbiter.config import BoatControlConfig
from snapnav.core.arbiter.stages import Planar, StageOut, _saturate, clip
from snapnav.core.arbiter.tracking import PathError

#: T_y = CROSS_PER_HEADING·T_θ and T_I = DRIFT_PER_HEADING·T_θ place the lateral poles together.
CROSS_PER_HEADING = 4.0
DRIFT_PER_HEADING = 16.0
#: T_b = BIAS_PER_HEADING·T_θ: the yaw-rate bias integral (critically damped heading loop).
BIAS_PER_HEADING = 9.0
#: T_o = OBSERVER_PER_HEADING·T_θ: the drift observer's double pole. Between the cross-track
#: loop (T_y = 4·T_θ) and the integral (T_I = 16·T_θ): the homing's offset of a boat turned
#: 15–20° towards its path scatters by ±0.3–0.4 m, and an observer at 2·T_θ turned that
#: scatter into a drift of 0.1 m/s that held a boat started 1 m beside the path in calm water
#: 0.5–0.7 m off it (docs/boat.md).
OBSERVER_PER_HEADING = 12.0
#: The homing offset's scatter (m) the ``"uncertain"`` drift start assumes against its prior:
#: how much the first measurements of a run move the drift from 0 (``DriftEstimate``).
#: Measured in ``harbor``: 0.2 m a frame with the boat crabbing 20–40°; 0.1–0.4 m changed the
#: camera-free lateral RMS by less than 3 cm.
OBSERVER_PRIOR_NOISE_M = 0.2


class BoatTiming(NamedTuple):
    """The time constants of one tick (s): frame interval, delay D, T_θ, T_y, T_I and T_x."""

    frame_s: float
    delay_s: float
    heading_s: float
    cross_s: float
    drift_s: float
    along_s: float
    observer_s: float = math.nan


def boat_timing(
    frame_s: float,
    config: BoatControlConfig,
    prior_s: float = 0.1,
    yaw_response_s: float = math.nan,
) -> BoatTiming:
    """Time constants from the frame interval Δt: D = latency + response + Δt,
    T_θ = max(margin·D, T_θ,min, 2Δt), T_y = 4·T_θ, T_I = 16·T_θ, T_x = max(margin·D_x, T_x,min,
    2Δt) with D_x = latency + ``response_s`` + Δt.

    ``yaw_response_s`` is the yaw response still to schedule on after the arbiter's
    compensation (:mod:`snapnav.core.arbiter.response_estimate`; NaN: none measured): the
    heading loop's D uses max(``response_s``, it), at most ``max_response_s`` — never faster
    than configured.

    >>> t = boat_timing(0.1, BoatControlConfig())
    >>> round(t.delay_s, 3), round(t.heading_s, 3), round(t.cross_s, 3), round(t.drift_s, 3)
    (0.7, 1.4, 5.6, 22.4)
    >>> round(boat_timing(0.1, BoatControlConfig(), yaw_response_s=4.0).heading_s, 3)
    8.4
    """
    c = config
    dt = frame_s if (math.isfinite(frame_s) and frame_s > 0.0) else prior_s

    yaw = c.response_s
    if math.isfinite(yaw_response_s):
        yaw = max(c.response_s, min(yaw_response_s, c.max_response_s))
    delay = c.latency_s + yaw + dt
    delay_x = c.latency_s + c.response_s + dt
    heading = max(c.margin * delay, c.min_heading_time_s, 2.0 * dt)
    along = max(c.margin * delay_x, c.min_along_time_s, 2.0 * dt)
    return BoatTiming(
        dt, delay, heading, CROSS_PER_HEADING * heading, DRIFT_PER_HEADING * heading, along,
        OBSERVER_PER_HEADING * heading,
    )  # fmt: skip


class YawBias:
    """b, the yaw rate (rad/s) the heading loop adds to hold a heading against what it cannot
    see — a boat that turns slower than its model says, the wind's and the waves' yaw moment:
    the integral of the heading error, db/dt = (ψ − ψ*)/(T_θ·T_b) with T_b = 9·T_θ, so that the
    heading loop alone is overdamped (s² + s/T_θ + 1/(T_θ·T_b): real poles at −0.13/T_θ and
    −0.87/T_θ). Clipped to ±``max_turn_correction_radps`` (anti-windup).

    >>> b = YawBias(); cfg = BoatControlConfig(); t = boat_timing(0.1, cfg)
    >>> b.update(0.1, 1.0, t, cfg); round(b.value, 5)
    0.00567
    """

    def __init__(self) -> None:
        self.value = 0.0

    def reset(self) -> None:
        self.value = 0.0

    def update(
        self, heading_error_rad: float, dt_s: float, timing: BoatTiming, config: BoatControlConfig
    ) -> None:
        """Integrate one tick of the heading error ψ − ψ* (clipped to the turn correction's
        linear range)."""
        if not (math.isfinite(dt_s) and dt_s > 0.0 and math.isfinite(heading_error_rad)):
            return
        e = clip(heading_error_rad, config.max_turn_correction_radps * timing.heading_s)
        step = dt_s * e / (timing.heading_s * BIAS_PER_HEADING * timing.heading_s)
        self.value = clip(self.value + step, config.max_turn_correction_radps)


class DriftEstimate:
    """ŵ, the sideways drift over ground (m/s, > 0 pushes the boat left of the path), estimated
    online (module docstring), with anti-windup; reset on a mode change. Two parts, summed and
    clipped to the crab limit |v|·tan(ψ_crab):

    - the integral of the cross-track error, dŵ_I/dt = d/(T_y·T_I) (slow: it learns what the
      model below gets wrong — leeway, a biased heading);
    - with ``BoatControlConfig.drift_observer``, a Luenberger observer of the plant
      ḋ = u·sin ψ + w (u: the boat's speed through the water, ψ its heading to the path, both
      measured every tick), with a double pole at −1/T_o, T_o = 12·T_θ::

          d̂ ← d̂ + Δt·(u·sin ψ + ŵ_o) + Δt·(2/T_o)·(d − d̂)      ŵ_o ← ŵ_o + Δt·(d − d̂)/T_o²

      It follows the drift the model explains (the boat crabbing into the wind) within
      T_o (17 s by default), where the integral of d alone takes T_y·T_I and left the boat a
      metre off its line in 3 m/s of wind.

      With ``BoatControlConfig.drift_start = "uncertain"`` the observer is instead a Kalman
      filter of the same plant on the feed-forward speed v, state (d̂, ŵ_o), the drift a random
      walk, the measured d with variance R (only P/R enters, so R need not be known)::

          predict  d̂ ← d̂ + Δt·(v·sin ψ + ŵ_o),  P ← F·P·Fᵀ + diag(0, Δt²/T_o⁴)·R
                   F = [[1, Δt], [0, 1]]
          update   K = P·Hᵀ/(H·P·Hᵀ + R), H = [1, 0];  (d̂, ŵ_o) += K·(d − d̂);  P ← (I − K·H)·P

      whose P/R starts at diag(1, (|v|·tan ψ_crab / ``OBSERVER_PRIOR_NOISE_M``)²): the drift
      unknown, learnt as fast as the measurements allow, then the steady-state poles of
      s² + √2·s/T_o + 1/T_o². Fast where the wind meets a boat on its path, and fooled where
      the homing's offset changes with the turn of an approach (``docs/boat.md``).

    >>> est = DriftEstimate()
    >>> cfg, t = BoatControlConfig(drift_observer="off"), boat_timing(0.1, BoatControlConfig())
    >>> _ = est.update(PathError(0.0, -0.2, 0.0), 0.3, 1.0, t, cfg); round(est.value, 5)
    -0.00159
    """

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.value = 0.0
        self.integral = 0.0
        self.observed = 0.0
        self._d_hat: float | None = None
        self._p: tuple[float, float, float] | None = None  # (P_dd, P_dw, P_ww)/R, "uncertain"
        self._last_cross: float | None = None

    def _observe(
        self,
        error: PathError,
        speed_mps: float,
        dt_s: float,
        timing: BoatTiming,
        bound: float,
        uncertain: bool,
    ) -> None:
        d, psi = error.cross_m, error.heading_rad
        if self._d_hat is None or not (math.isfinite(psi) and math.isfinite(speed_mps)):
            # (re)start from this measurement; the drift keeps what was learnt of it
            self._d_hat = d
            if uncertain:
                p_w = (bound / OBSERVER_PRIOR_NOISE_M) ** 2 if self._p is None else self._p[2]
                self._p = (1.0, 0.0, p_w)
            return
        t_o = timing.observer_s
        if not math.isfinite(t_o):
            t_o = OBSERVER_PER_HEADING * timing.heading_s
        d_pred = self._d_hat + dt_s * (speed_mps * math.sin(psi) + self.observed)
        e = d - d_pred
        if uncertain and self._p is not None:
            p_dd, p_dw, p_ww = self._p  # predict, then update (class docstring)
            p_dd, p_dw = p_dd + 2.0 * dt_s * p_dw + dt_s * dt_s * p_ww, p_dw + dt_s * p_ww
            p_ww += (dt_s / (t_o * t_o)) ** 2
            gain_d, gain_w = p_dd / (p_dd + 1.0), p_dw / (p_dd + 1.0)
            self._d_hat = d_pred + gain_d * e
            self.observed = clip(self.observed + gain_w * e, bound)
            self._p = ((1.0 - gain_d) * p_dd, (1.0 - gain_d) * p_dw, p_ww - gain_w * p_dw)
            return
        self._d_hat = d - e + dt_s * (2.0 / t_o) * e
        self.observed = clip(self.observed + dt_s * e / (t_o * t_o), bound)

    def update(
        self,
        error: PathError,
        v: float,
        dt_s: float,
        timing: BoatTiming,
        config: BoatControlConfig,
        speed_mps: float | None = None,
    ) -> str:
        """Integrate one tick of ``dt_s`` with the cross-track error of the last homing
        (``speed_mps``: the boat's speed through the water for the observer; None: ``v``, the
        feed-forward); the reason is not empty when anti-windup held the estimate."""
        c = config
        speed = abs(v)
        if not (math.isfinite(dt_s) and dt_s > 0.0 and math.isfinite(error.cross_m)):
            return ""
        if not math.isfinite(v):  # never integrate a speed that is not one: the state stays
            return "drift estimate held: feed-forward speed not finite"
        if speed < c.min_lookahead_speed_mps:
            self._d_hat = None  # the observer starts again from the next measurement
            return "drift estimate held: too slow"
        bound = speed * math.tan(c.max_crab_rad)
        if c.drift_observer == "on":
            uncertain = c.drift_start == "uncertain"  # on the feed-forward's speed (docstring)
            speed_in = v if (speed_mps is None or uncertain) else speed_mps
            self._observe(error, speed_in, dt_s, timing, bound, uncertain)
        # while the approach angle is saturated and the boat closes in (a start beside the
        # path) the offset is the approach's to remove, not a drift: integrating it would
        # overshoot. Saturated and not closing in, the drift is stronger than the approach:
        # integrate the error at the saturation's value (anti-windup both ways)
        d_sat = speed * timing.cross_s * math.tan(c.max_approach_rad)
        last, self._last_cross = self._last_cross, error.cross_m
        held = ""
        if abs(error.cross_m) >= d_sat and last is not None and abs(error.cross_m) < abs(last):
            held = "drift estimate held: approach angle saturated, closing in"
        else:
            d = clip(error.cross_m, d_sat)
            self.integral = clip(
                self.integral + dt_s * d / (timing.cross_s * timing.drift_s), bound
            )
        if held and c.drift_observer != "on":
            return held  # the estimate stays as it was
        value = self.integral + self.observed
        self.value = clip(value, bound)
        if held:
            return held
        return "drift estimate at the crab limit" if abs(value) > bound else ""


@functools.lru_cache(maxsize=16)  # called every tick with one of two answers
def heading_aided(config: BoatControlConfig, aided: bool) -> BoatControlConfig:
    """``config`` with its ``"auto"`` options resolved: ``drift_observer`` and ``crab_speed``
    are on while homing takes its heading from a compass / IMU (``aided``), off otherwise.

    >>> heading_aided(BoatControlConfig(), True).drift_observer
    'on'
    """
    if "auto" not in (config.drift_observer, config.crab_speed):
        return config
    resolved: Literal["on", "off"] = "on" if aided else "off"
    return dataclasses.replace(
        config,
        drift_observer=resolved if config.drift_observer == "auto" else config.drift_observer,
        crab_speed=resolved if config.crab_speed == "auto" else config.crab_speed,
    )


def heading_reference(
    error: PathError, v: float, drift_mps: float, timing: BoatTiming, config: BoatControlConfig
) -> float:
    """ψ* = −clip(atan(d/(v·T_y)), ψ_approach) − clip(atan(ŵ/v), ψ_crab), with v the signed
    feed-forward speed (fading linearly below ``min_lookahead_speed_mps``).

    >>> cfg = BoatControlConfig(); t = boat_timing(0.1, cfg)
    >>> round(heading_reference(PathError(0.0, 0.0, 0.0), 0.3, -0.1, t, cfg), 4)  # crab left
    0.3218
    """
    c = config
    v_look = max(abs(v), c.min_lookahead_speed_mps)
    fade = v / v_look  # signed: driving backwards steers the other way; fades below v_look
    approach = clip(math.atan(error.cross_m / (v_look * timing.cross_s)), c.max_approach_rad)
    crab = clip(math.atan(drift_mps / v_look), c.max_crab_rad)
    return -fade * (approach + crab)


def steerage(vx: float, v_ff: float, config: BoatControlConfig) -> float:
    """vx held at least at the steerage speed while the feed-forward v_ff moves:
    |vx| ≥ min(v_steer, |v_ff|), in v_ff's direction (a boat that stops drifts); vx itself when
    v_ff = 0, and when the feed-forward is slower than v_steer and vx goes the other way — a
    recorded braking (the teacher's reverse thrust at the dock) played back while the boat is
    still behind it: the along-track correction brings the boat on instead of the floor
    turning it into the braking's reverse.

    >>> steerage(0.02, 0.3, BoatControlConfig()), steerage(-0.1, 0.3, BoatControlConfig())
    (0.12, 0.12)
    >>> steerage(0.1, -0.05, BoatControlConfig())  # braking played back, the boat behind
    0.1
    """
    if v_ff == 0.0 or (vx * v_ff < 0.0 and abs(v_ff) < config.min_steerage_mps):
        return vx
    floor = min(config.min_steerage_mps, abs(v_ff))
    return math.copysign(max(abs(vx) if vx * v_ff > 0 else 0.0, floor), v_ff)


def boat_track(
    feed_forward: Planar,
    error: PathError | None,
    lead_m: float,
    drift_mps: float,
    timing: BoatTiming,
    config: BoatControlConfig,
    weight: float = 1.0,
    yaw_bias_radps: float = 0.0,
) -> StageOut:
    """The boat law (module docstring): feed-forward, along-track speed, crab and approach angle.

    ``error`` None (no usable homing): the feed-forward alone, still at least the steerage
    speed. ``weight`` ∈ [0, 1] fades the corrections as the last homing ages.

    >>> cfg = BoatControlConfig()
    >>> t = boat_timing(0.1, cfg)
    >>> cmd, _ = boat_track(Planar(0.3, 0.0, 0.0), PathError(0.0, 0.0, 0.0), 0.0, -0.05, t, cfg)
    >>> round(cmd.vx, 3), round(cmd.wz, 3)   # drift to the right: bow turns left into it
    (0.3, 0.118)
    """
    c = config
    v = feed_forward.vx
    w_ff = feed_forward.wz
    dv = dw = 0.0
    along = 1.0
    if error is not None and weight > 0.0:
        dv = weight * clip((error.along_m - lead_m) / timing.along_s, c.max_along_correction_mps)
        psi_ref = heading_reference(error, v, drift_mps, timing, c)
        dw = weight * (
            clip((error.heading_rad - psi_ref) / timing.heading_s, c.max_turn_correction_radps)
            + yaw_bias_radps
        )
        dv, dw = (dv if math.isfinite(dv) else 0.0), (dw if math.isfinite(dw) else 0.0)
        if c.crab_speed == "on" and math.isfinite(psi_ref):  # |ψ*| < π/2 (config): cos > 0
            along = 1.0 + weight * (1.0 / math.cos(psi_ref) - 1.0)
    out = Planar(_saturate(steerage(along * (v - dv), v, c)), 0.0, _saturate(w_ff - dw))
    if error is None or weight <= 0.0:
        return out, ""
    return out, (
        f"boat tracking: vx {out.vx - v:+.3g}, ωz {-dw:+.3g}, drift {drift_mps:+.3g} m/s "
        f"(T_θ {timing.heading_s:.2g} s, T_x {timing.along_s:.2g} s, D {timing.delay_s:.2g} s)"
    )
