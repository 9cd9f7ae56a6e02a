"""The stages of the arbiter (thesis ch. 6), each small, pure or with its own tiny state.

Every stage takes a :class:`Planar` command and returns ``(command, reason)``: the reason is the
empty string when the stage left the command unchanged, otherwise a short explanation that the
arbiter records as a note. Sign conventions (robot frame R, DESIGN.md): x forward, y left, z up;
``vy > 0`` from visual homing means the snapshot is to the robot's **left**, ``ωz > 0`` turns left.

The chain, in order (see ``docs/arbiter.md``)::

    planar_reduction → [fuse (dense)] → sparse/dense correction → theta_first
        → rate_limit → clip_limits → stop_envelope (ramp_down) → operator → robot
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from snapnav.core.arbiter.config import (
    DenseCorrectionConfig,
    LimitsConfig,
    SparseCorrectionConfig,
    ThetaFirstConfig,
)

FloatArray = NDArray[np.float64]

#: Largest finite float; sums of huge inputs saturate here instead of overflowing to inf.
_FLOAT_MAX = float(np.finfo(np.float64).max)


class Planar(NamedTuple):
    """The planar part of a robot-frame twist: vx (m/s), vy (m/s), ωz (rad/s).

    Only vx and ωz are sent to a robot; vy is carried until the y-offset correction has turned it
    into ωz (thesis 6.1.1) and dropped by :meth:`to_twist`.
    """

    vx: float
    vy: float
    wz: float

    @classmethod
    def zero(cls) -> Planar:
        return cls(0.0, 0.0, 0.0)

    def to_twist(self) -> FloatArray:
        """The (6,) twist (vx, 0, 0, 0, 0, ωz) a robot can execute."""
        return np.array([self.vx, 0.0, 0.0, 0.0, 0.0, self.wz], dtype=np.float64)

    def scaled(self, factor: float) -> Planar:
        return Planar(self.vx * factor, self.vy * factor, self.wz * factor)

    def is_finite(self) -> bool:
        return math.isfinite(self.vx) and math.isfinite(self.vy) and math.isfinite(self.wz)


StageOut = tuple[Planar, str]

#: Changes smaller than this (SI units) are applied but not worth a note.
NOTE_TOL = 1e-6


def clip(x: float, x_max: float) -> float:
    """The thesis's clip(x, xmax) (6.1.1): limit |x| to x_max (x_max ≥ 0).

    >>> clip(0.7, 0.5), clip(-0.7, 0.5), clip(0.2, 0.5)
    (0.5, -0.5, 0.2)
    """
    return max(-x_max, min(x_max, x))


def _saturate(x: float) -> float:
    """x limited to the finite float range (inf → ±max float); NaN is left for the caller."""
    return max(-_FLOAT_MAX, min(_FLOAT_MAX, x))


def planar_reduction(twist_robot: FloatArray) -> StageOut:
    """Keep the controllable (vx, ωz) and vy for the correction (thesis 6.1.1).

    A ground robot or a boat controls only vx and ωz; vy is reached by a combination of both.
    vz, ωx and ωy are dropped; the reason reports the largest dropped component.

    >>> planar_reduction(np.array([0.1, 0.2, 0.0, 0.0, 0.0, 0.3]))
    (Planar(vx=0.1, vy=0.2, wz=0.3), '')
    """
    t = np.asarray(twist_robot, dtype=np.float64).reshape(6)
    cmd = Planar(float(t[0]), float(t[1]), float(t[5]))
    dropped = float(np.max(np.abs(t[2:5])))
    reason = f"dropped vz, ωx, ωy (max |·| = {dropped:.3g})" if dropped > 0 else ""
    return cmd, reason


def fuse(recorded: Planar, homing: Planar) -> StageOut:
    """Sum of the recorded and the homing velocity (thesis 6.2.1): ν = ν_recorded + ν_homing.

    Pointing the same way they accelerate the robot, opposite ways they slow it down. Sums of
    huge values saturate at the largest finite float (later stages clip them).

    >>> fuse(Planar(0.3, 0.0, 0.1), Planar(-0.1, 0.05, 0.0))[0]
    Planar(vx=0.19999999999999998, vy=0.05, wz=0.1)
    """
    cmd = Planar(
        _saturate(recorded.vx + homing.vx),
        _saturate(recorded.vy + homing.vy),
        _saturate(recorded.wz + homing.wz),
    )
    return cmd, ("added homing to recorded feed-forward" if homing != Planar.zero() else "")


class SparseCorrection:
    """Sparse y-offset correction with its integral cθ (thesis 6.1.1).

    On each *new* successful homing result (the thesis's loop runs once per new desired velocity)::

        cθ ← clip(cθ + ki·clip(vy, k1), k2)

    and on every tick ``ωz ← ωz + cθ·clip(k3·vx, k4)``. cθ is an integral because vy shrinks as
    the robot turns towards the path; scaling by vx lets homing remove the θ error near the
    snapshot. vy > 0 (snapshot to the left) gives cθ > 0 and, driving forward, a left turn;
    driving backward (vx < 0) the product turns the robot the other way, again towards the path.
    The integral is reset on a node change, a mode change and :meth:`reset`.

    >>> s = SparseCorrection(SparseCorrectionConfig(ki=0.5, k1=0.2, k2=0.3, k3=2.0, k4=1.0))
    >>> s.update(0.1); s.c_theta
    0.05
    >>> s.apply(Planar(0.25, 0.1, 0.0))[0].wz
    0.025
    """

    def __init__(self, config: SparseCorrectionConfig) -> None:
        self.config = config
        self._c_theta = 0.0

    @property
    def c_theta(self) -> float:
        """The integral cθ (rad/s)."""
        return self._c_theta

    def reset(self) -> None:
        self._c_theta = 0.0

    def update(self, vy: float) -> None:
        """Integrate one new homing result's vy: cθ ← clip(cθ + ki·clip(vy, k1), k2)."""
        c = self.config
        self._c_theta = clip(self._c_theta + c.ki * clip(vy, c.k1), c.k2)

    def apply(self, cmd: Planar) -> StageOut:
        """ωz ← ωz + cθ·clip(k3·vx, k4)."""
        c = self.config
        delta = self._c_theta * clip(c.k3 * cmd.vx, c.k4)
        if delta == 0.0:
            return cmd, ""
        out = cmd._replace(wz=_saturate(cmd.wz + delta))
        return out, f"ωz += {delta:.3g} (cθ = {self._c_theta:.3g})"


def dense_correction(cmd: Planar, config: DenseCorrectionConfig) -> StageOut:
    """Dense y-offset correction (thesis 6.2.2): cθ = clip(k7·vx·vy, k8), ωz ← ωz + cθ.

    Applied after :func:`fuse`, so vx, vy, ωz hold recorded plus homing velocity. Not an integral:
    in dense repeat the x error is small and vy does not collapse as the robot turns. vy > 0
    (path to the left) driving forward gives cθ > 0, a left turn towards the path.

    >>> dense_correction(Planar(0.5, 0.1, 0.0), DenseCorrectionConfig(k7=2.0, k8=0.3))[0].wz
    0.1
    """
    c_theta = clip(config.k7 * cmd.vx * cmd.vy, config.k8)
    if c_theta == 0.0:
        return cmd, ""
    return cmd._replace(wz=_saturate(cmd.wz + c_theta)), f"ωz += cθ = {c_theta:.3g}"


def theta_first_coefficient(wz: float, k5: float = 30.0, k6: float = 0.45) -> float:
    """cvx(ωz) = 1 / (1 + exp(k5·(|ωz| − k6))) (thesis eq. 6.1), in [0, 1].

    Evaluated as ½·(1 − tanh(k5·(|ωz| − k6)/2)), the same function without overflow.

    >>> theta_first_coefficient(0.45)
    0.5
    >>> round(theta_first_coefficient(0.0), 6), round(theta_first_coefficient(1.0), 6)
    (0.999999, 0.0)
    """
    return 0.5 * (1.0 - math.tanh(0.5 * k5 * (abs(wz) - k6)))


def theta_first(cmd: Planar, config: ThetaFirstConfig) -> StageOut:
    """Correct theta first (thesis 6.1.3): vx ← vx·cvx(ωz), suppressing the camera retreat.

    >>> theta_first(Planar(0.4, 0.0, 0.45), ThetaFirstConfig())[0].vx
    0.2
    """
    c = theta_first_coefficient(cmd.wz, config.k5, config.k6)
    out = cmd._replace(vx=cmd.vx * c)
    if abs(out.vx - cmd.vx) <= NOTE_TOL:  # cvx(0) = 1 − 1.4e-6: not worth a note
        return out, ""
    return out, f"vx × cvx(ωz={cmd.wz:.3g}) = {c:.3g}"


def rate_limit(target: Planar, previous: Planar, dt_s: float, limits: LimitsConfig) -> StageOut:
    """Per-component rate limit (thesis 6.1.2): |Δvx| ≤ a_x·dt, |Δωz| ≤ α·dt from the last sent.

    ``previous`` is the command actually sent last tick; dt_s ≥ 0 (0 holds the previous command).
    vy is not rate limited (it is never sent).

    >>> rate_limit(Planar(1.0, 0.0, -1.0), Planar.zero(), 0.1, LimitsConfig())[0]
    Planar(vx=0.05, vy=0.0, wz=-0.2)
    """
    dvx = clip(target.vx - previous.vx, limits.max_ax_mps2 * dt_s)
    dwz = clip(target.wz - previous.wz, limits.max_alpha_radps2 * dt_s)
    out = Planar(previous.vx + dvx, target.vy, previous.wz + dwz)
    changed = []
    if out.vx != target.vx:
        changed.append("vx")
    if out.wz != target.wz:
        changed.append("ωz")
    return out, (f"{' and '.join(changed)} rate limited (dt = {dt_s:.3g} s)" if changed else "")


def clip_limits(cmd: Planar, limits: LimitsConfig) -> StageOut:
    """Absolute clipping (thesis 6.1.2): |vx| ≤ max_vx_mps, |ωz| ≤ max_wz_radps.

    >>> clip_limits(Planar(0.9, 0.0, -3.0), LimitsConfig())[0]
    Planar(vx=0.5, vy=0.0, wz=-1.0)
    """
    out = Planar(clip(cmd.vx, limits.max_vx_mps), cmd.vy, clip(cmd.wz, limits.max_wz_radps))
    if out == cmd:
        return cmd, ""
    return out, f"clipped to |vx| ≤ {limits.max_vx_mps:g}, |ωz| ≤ {limits.max_wz_radps:g}"


def ramp_down(age_s: float, start_s: float, ramp_s: float) -> float:
    """A linear stop factor: 1 until ``age_s = start_s``, exactly 0 from ``start_s + ramp_s``.

    ``factor = clip01(1 − (age_s − start_s) / ramp_s)``; an infinite age gives 0.

    >>> ramp_down(0.0, 0.5, 0.5), ramp_down(0.75, 0.5, 0.5), ramp_down(1.0, 0.5, 0.5)
    (1.0, 0.5, 0.0)
    """
    x = 1.0 - (age_s - start_s) / ramp_s
    if math.isnan(x):
        return 0.0
    return max(0.0, min(1.0, x))


def stop_envelope(cmd: Planar, factor: float, limits: LimitsConfig) -> StageOut:
    """Ramp to zero: |vx| ≤ factor·max_vx_mps, |ωz| ≤ factor·max_wz_radps.

    With ``factor`` from :func:`ramp_down` the bound falls linearly from the limits to exactly
    zero, so the command reaches zero on time whatever the rate limits, decelerating at most at
    max/ramp (a ramp, not a jump). A bound rather than a scale: the arbiter rate limits from the
    command it sent, and a scale would compound from one call to the next.

    >>> stop_envelope(Planar(0.4, 0.0, -0.2), 0.5, LimitsConfig())[0]
    Planar(vx=0.25, vy=0.0, wz=-0.2)
    """
    out = Planar(
        clip(cmd.vx, factor * limits.max_vx_mps), cmd.vy, clip(cmd.wz, factor * limits.max_wz_radps)
    )
    if out == cmd:
        return cmd, ""
    return out, f"bounded to {factor:.3g} × the limits"
