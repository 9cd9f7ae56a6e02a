"""A scripted operator: joystick-like teach commands from a list of segments.

A script is a sequence of :class:`Segment` (duration, forward speed, yaw rate). A person's stick
does not jump, so the commanded twist follows the segment targets through a first-order filter
with time constant τ (``smoothing_s``):

    u̇ = (u_target(t) − u)/τ,    sampled at 100 Hz and held between samples,

and the script ends with ``stop_s`` seconds of zero command (the robot comes to rest before the
teach run stops). :meth:`Operator.command` is a pure function of time.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from snapnav.errors import ConfigError

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Segment:
    """Hold forward speed ``v_mps`` and yaw rate ``w_radps`` for ``duration_s``."""

    duration_s: float
    v_mps: float
    w_radps: float = 0.0


def straight(distance_m: float, speed_mps: float) -> Segment:
    """Drive ``distance_m`` straight at ``speed_mps`` (ignoring the smoothing lag)."""
    return Segment(abs(distance_m / speed_mps), math.copysign(speed_mps, distance_m), 0.0)


def arc(angle_rad: float, radius_m: float, speed_mps: float) -> Segment:
    """Turn by ``angle_rad`` (left positive) on a circle of ``radius_m`` at ``speed_mps``."""
    w = speed_mps / radius_m
    return Segment(abs(angle_rad) / w, speed_mps, math.copysign(w, angle_rad))


def turn_in_place(angle_rad: float, rate_radps: float) -> Segment:
    """Turn on the spot by ``angle_rad`` at ``rate_radps``."""
    return Segment(abs(angle_rad / rate_radps), 0.0, math.copysign(rate_radps, angle_rad))


#: ``brake_stick``: the robot counts as at rest below this speed (m/s) …
REST_SPEED_MPS = 0.02
#: … and the operator brakes at most this long after the script (s).
BRAKE_LIMIT_S = 20.0


def brake_stick(speed_mps: float, limit_mps: float = 0.3) -> FloatArray:
    """The stick of an operator bringing a coasting robot to rest after the script: backwards
    at the speed it still makes, at most ``limit_mps``, vx = −clip(u, −limit, limit); through
    a boat's steady-state inverse that is the reverse thrust which would hold that speed
    astern, a brake that fades as the boat slows.

    >>> [float(brake_stick(u)[0]) for u in (0.5, 0.1, -0.05)]
    [-0.3, -0.1, 0.05]
    """
    v = float(speed_mps) if math.isfinite(speed_mps) else 0.0
    out = np.zeros(6)
    out[0] = -max(-limit_mps, min(limit_mps, v))
    return out


def braking(speed_mps: float, braked_s: float) -> bool:
    """Whether the operator of :func:`brake_stick` still brakes: the robot moves at least
    :data:`REST_SPEED_MPS` and the brake has not yet lasted :data:`BRAKE_LIMIT_S`."""
    return abs(speed_mps) >= REST_SPEED_MPS and braked_s < BRAKE_LIMIT_S


class Operator:
    """Joystick commands (6,) from a script of segments, smoothed (see the module docstring)."""

    SAMPLE_S = 0.01

    def __init__(
        self, segments: Sequence[Segment], smoothing_s: float = 0.3, stop_s: float = 1.5
    ) -> None:
        if not segments:
            raise ConfigError("an operator script needs at least one segment")
        for s in segments:
            if not (s.duration_s > 0 and math.isfinite(s.v_mps) and math.isfinite(s.w_radps)):
                raise ConfigError(f"bad segment {s}: duration must be > 0 and speeds finite")
        if smoothing_s < 0 or stop_s < 0:
            raise ConfigError("smoothing_s and stop_s must be ≥ 0")
        self.segments = tuple(segments)
        self.smoothing_s = smoothing_s
        self.stop_s = stop_s
        self.duration_s = sum(s.duration_s for s in segments) + stop_s
        n = math.ceil(self.duration_s / self.SAMPLE_S) + 1
        ends = np.cumsum([s.duration_s for s in segments])
        targets = np.zeros((n, 2))
        t = np.arange(n) * self.SAMPLE_S
        idx = np.searchsorted(ends, t, side="right")
        inside = idx < len(segments)
        targets[inside, 0] = [segments[i].v_mps for i in idx[inside]]
        targets[inside, 1] = [segments[i].w_radps for i in idx[inside]]
        out = np.zeros_like(targets)
        a = 1.0 if smoothing_s == 0 else 1.0 - math.exp(-self.SAMPLE_S / smoothing_s)
        state = np.zeros(2)
        for k in range(n):
            state = state + a * (targets[k] - state)
            out[k] = state
        self._profile = out

    def command(self, stamp: float) -> FloatArray:
        """The operator's twist (vx, 0, 0, 0, 0, ω_z) at time ``stamp`` since the start (s)."""
        if stamp < 0 or stamp >= self.duration_s:
            return np.zeros(6)
        v, w = self._profile[min(len(self._profile) - 1, int(stamp / self.SAMPLE_S))]
        return np.array([v, 0.0, 0.0, 0.0, 0.0, w])

    def done(self, stamp: float) -> bool:
        """True once the script (including the final stop) is over."""
        return stamp >= self.duration_s
