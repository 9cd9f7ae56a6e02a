"""The node's last stage before ``cmd_vel``: every command within the arbiter's limits.

A node publishes commands from three places — the Navigator after a frame, the Navigator's
:meth:`~snapnav.core.navigator.Navigator.idle` between frames, and the node itself (the
operator's command while idle, a ramp while the Navigator is busy localizing, the image
watchdog). :class:`CommandSmoother` puts all of them through the same rate limit and clipping as
the arbiter (:func:`snapnav.core.arbiter.stages.rate_limit` and ``clip_limits``, with the
arbiter's :class:`~snapnav.core.arbiter.config.LimitsConfig`), measured on the node clock between
two published commands, so that no source can make the command jump: an operator's 0.5 m/s
arrives in 1 s at 0.5 m/s², a watchdog stop ramps down at the same rate. A velocity smoother
after the controller, as in navigation2.

>>> import numpy as np
>>> s = CommandSmoother(LimitsConfig(max_ax_mps2=0.5))
>>> float(s.apply(np.array([0.5, 0, 0, 0, 0, 0.0]), now=10.0)[0])  # the first: from rest
0.0
>>> round(float(s.apply(np.array([0.5, 0, 0, 0, 0, 0.0]), now=10.1)[0]), 3)
0.05
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from snapnav.core.arbiter.config import LimitsConfig
from snapnav.core.arbiter.stages import Planar, clip_limits, rate_limit

FloatArray = NDArray[np.float64]


class CommandSmoother:
    """Rate limit and clip each published command against the previous one (module docstring).

    ``apply(twist, now, min_dt_s)`` returns the (6,) command to publish; ``min_dt_s`` widens the
    step for a command the arbiter already rate limited over its own (frame stamp) interval, so
    that publishing jitter does not trim it twice. A non-finite twist counts as zero.
    """

    def __init__(self, limits: LimitsConfig | None = None) -> None:
        self.limits = limits or LimitsConfig()
        self._last = Planar.zero()
        self._last_t: float | None = None

    @property
    def last(self) -> FloatArray:
        """The command published last, (6,)."""
        return self._last.to_twist()

    def reset(self, now: float) -> None:
        """Forget the last command (the robot is known to stand still)."""
        self._last, self._last_t = Planar.zero(), now

    def apply(self, twist: FloatArray, now: float, min_dt_s: float = 0.0) -> FloatArray:
        t = np.asarray(twist, dtype=np.float64).reshape(6)
        target = Planar(float(t[0]), 0.0, float(t[5])) if np.all(np.isfinite(t)) else Planar.zero()
        dt = 0.0 if self._last_t is None else max(0.0, now - self._last_t)
        dt = min(max(dt, min_dt_s if math.isfinite(min_dt_s) else 0.0), self.limits.max_dt_s)
        cmd, _ = rate_limit(target, self._last, dt, self.limits)
        cmd, _ = clip_limits(cmd, self.limits)
        self._last, self._last_t = cmd, now
        return cmd.to_twist()
