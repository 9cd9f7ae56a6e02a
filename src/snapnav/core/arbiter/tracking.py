"""Dense path tracking with time-constant gains scheduled on the loop delay (``docs/arbiter.md``).

Replaces the thesis's dense combination (6.2.1 sum of recorded and homing twists, 6.2.2
``cθ = clip(k7·vx·vy, k8)``), whose gains are per unit of speed and per homing rate, by a law whose
gains are **time constants** chosen from the loop's delay, so that the same defaults are stable at
any frame rate, motor lag and latency (within the stated margin).

Measurements (from one homing result, :meth:`HomingResult.pose_error`): the snapshot pose
(x, y, θ) in the robot frame. The robot's pose in the snapshot's frame, the path's local frame
at that node, is then (:func:`path_error`)::

    along  a = −x·cos θ − y·sin θ        (robot ahead of the node: a > 0)
    cross  d =  x·sin θ − y·cos θ        (robot left of the path: d > 0)
    heading ψ = −θ                       (robot turned left of the path: ψ > 0)

For a unicycle at speed v along a path of curvature κ: ḋ = v·sin ψ, ψ̇ = ωz − κ·v, ȧ = v − v_ref.

The law (:func:`track`), with the feed-forward (v_ff, ω_ff) the recorded command at the playback
rate, ``lead`` how far the playback reference is past the node::

    vx = v_ff − clip((a − lead)/T_x, Δv_max)
    ψ* = −atan(d / (v·T_y))              (a look-ahead of v·T_y metres: pure pursuit / Stanley)
    ωz = ω_ff − clip((ψ − ψ*)/T_θ, Δω_max)

Linearised, d̈ + d·/T_θ + d/(T_y·T_θ) = 0: ζ = ½·√(T_y/T_θ), ωn = 1/√(T_y·T_θ); with
T_y = 4ζ²·T_θ, ωn = 1/(2ζ·T_θ). The time constants (:func:`loop_timing`) are
T = max(margin·D, T_min) with D = latency + motor lag + Δt.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from snapnav.core.arbiter.config import DenseControlConfig
from snapnav.core.arbiter.stages import Planar, StageOut, _saturate, clip


class PathError(NamedTuple):
    """The robot's pose relative to a path node, in the node's frame (see the module docstring).

    ``along_m`` > 0: ahead of the node; ``cross_m`` > 0: left of the path; ``heading_rad`` > 0:
    turned left of the path direction.
    """

    along_m: float
    cross_m: float
    heading_rad: float


def path_error(x: float, y: float, theta: float) -> PathError:
    """The robot pose in the frame of a snapshot at (x, y, θ) in the robot frame.

    The inverse of the snapshot pose: p = R(−θ)·(−x, −y), ψ = −θ.

    >>> path_error(0.0, 0.3, 0.0)  # snapshot 0.3 m to the left: the robot is right of the path
    PathError(along_m=-0.0, cross_m=-0.3, heading_rad=-0.0)
    >>> e = path_error(0.2, 0.0, 0.1)  # snapshot ahead, turned left: the robot turned right
    >>> round(e.along_m, 4), round(e.cross_m, 4), e.heading_rad
    (-0.199, 0.02, -0.1)
    """
    c, s = math.cos(theta), math.sin(theta)
    return PathError(-c * x - s * y, s * x - c * y, -theta)


class LoopTiming(NamedTuple):
    """The time constants of one tick (s): frame interval, delay D and T_θ, T_y, T_x."""

    frame_s: float
    delay_s: float
    heading_s: float
    cross_s: float
    along_s: float


def loop_timing(frame_s: float, config: DenseControlConfig) -> LoopTiming:
    """Time constants from the frame interval Δt and the configured latency and motor lag.

    D = latency + motor_lag + Δt (a zero-order hold delays by Δt/2 on average and the
    measurement is up to one frame old: Δt bounds both). Then
    T_θ = max(margin·D, T_θ,min, 2·Δt), T_y = 4ζ²·T_θ, T_x = max(margin·D, T_x,min, 2·Δt), so the
    discrete gain per tick Δt/T ≤ min(1/margin, ½) < 1.

    >>> t = loop_timing(0.1, DenseControlConfig())
    >>> round(t.delay_s, 3), round(t.heading_s, 3), round(t.cross_s, 3), round(t.along_s, 3)
    (0.35, 0.7, 2.8, 0.7)
    """
    c = config
    dt = frame_s if (math.isfinite(frame_s) and frame_s > 0.0) else c.frame_interval_s
    delay = c.latency_s + c.motor_lag_s + dt
    heading = max(c.margin * delay, c.min_heading_time_s, 2.0 * dt)
    along = max(c.margin * delay, c.min_along_time_s, 2.0 * dt)
    return LoopTiming(dt, delay, heading, 4.0 * c.damping**2 * heading, along)


class FrameInterval:
    """The frame interval Δt measured from the stamps of successive homing results.

    Rises at once to a longer interval (a slower loop needs slower gains now) and decays towards
    shorter ones with weight ``decay`` per frame (jitter does not make the gains jump). Intervals
    are capped at ``max_s``. Before two frames were seen it is ``prior_s``.

    >>> f = FrameInterval(0.1)
    >>> f.update(0.0); f.update(0.2); f.value
    0.2
    >>> f.update(0.25); round(f.value, 3)
    0.185
    """

    def __init__(self, prior_s: float, decay: float = 0.1, max_s: float = 2.0) -> None:
        self.prior_s = prior_s
        self.decay = decay
        self.max_s = max_s
        self.reset()

    def reset(self) -> None:
        self._last: float | None = None
        self._value: float | None = None

    @property
    def value(self) -> float:
        return self._value if self._value is not None else self.prior_s

    def update(self, stamp: float) -> None:
        """A frame (a homing result, successful or not) arrived at ``stamp``."""
        if not math.isfinite(stamp):
            return
        last, self._last = self._last, stamp
        if last is None or not stamp > last:
            return
        dt = min(stamp - last, self.max_s)
        if self._value is None or dt > self._value:
            self._value = dt
        else:
            self._value += self.decay * (dt - self._value)


def track(
    feed_forward: Planar,
    error: PathError | None,
    lead_m: float,
    timing: LoopTiming,
    config: DenseControlConfig,
    weight: float = 1.0,
) -> StageOut:
    """The dense tracking law (module docstring): feed-forward plus along, cross and heading terms.

    ``error`` None (no usable homing): the feed-forward alone. ``weight`` ∈ [0, 1] scales the
    corrections (the watchdog fades them as the last homing result ages). The cross-track look-
    ahead uses the feed-forward speed v (signed, so driving backwards steers the other way);
    below ``min_lookahead_speed_mps`` the cross-track term fades linearly with v.

    >>> cfg = DenseControlConfig()
    >>> t = loop_timing(0.1, cfg)
    >>> cmd, _ = track(Planar(0.35, 0.0, 0.0), path_error(0.0, 0.1, 0.0), 0.0, t, cfg)
    >>> round(cmd.vx, 3), round(cmd.wz, 3)   # right of the path: turn left, same speed
    (0.35, 0.145)
    """
    if error is None or weight <= 0.0:
        return Planar(feed_forward.vx, 0.0, feed_forward.wz), ""
    c = config
    v = feed_forward.vx
    dv = weight * clip((error.along_m - lead_m) / timing.along_s, c.max_along_correction_mps)
    v_min = c.min_lookahead_speed_mps
    v_look = max(abs(v), v_min)
    inv_look = (v / v_look) / (v_look * timing.cross_s)  # 1/(v·T_y), fading below v_min
    psi_ref = -clip(math.atan(error.cross_m * inv_look), c.max_approach_rad)
    dw = weight * clip(
        (error.heading_rad - psi_ref) / timing.heading_s, c.max_turn_correction_radps
    )
    dv, dw = (dv if math.isfinite(dv) else 0.0), (dw if math.isfinite(dw) else 0.0)
    out = Planar(_saturate(v - dv), 0.0, _saturate(feed_forward.wz - dw))
    return out, (
        f"tracking: vx {-dv:+.3g}, ωz {-dw:+.3g} (T_θ {timing.heading_s:.2g} s, "
        f"T_x {timing.along_s:.2g} s, D {timing.delay_s:.2g} s)"
    )
