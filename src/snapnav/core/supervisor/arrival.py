"""Arrival detection at a sparse node (thesis 2.2.2, 5.2.1).

Two of Vardy's four methods (thesis 2.2.2) fit a homing vector:

* :class:`ThresholdArrival` — item 3 and thesis 5.2.1: arrival when the homing magnitude falls
  below a threshold.
* :class:`FlatteningArrival` — item 4: the sum of the magnitudes over time, S(t) = ∫ m dt, is
  filtered with a length-3 triangle filter and differentiated; arrival when the derivative falls
  below a threshold ("the sum stops increasing, the curve flattens").

Note what item 4 amounts to: with samples m_k at times t_k, S_k − S_{k−1} = m_k·Δt_k, so the
derivative of the triangle-filtered sum is the triangle-weighted mean of the last three
magnitudes, D_k = (a_{k−2} + 2a_{k−1} + a_k) / (Δt_{k−2} + 2Δt_{k−1} + Δt_k) with a = m·Δt. It is
the threshold test on a low-passed magnitude: it costs one frame of delay and ignores a single
frame whose homing happens to come out small (noise, a lucky RANSAC sample), which would make the
threshold method jump to the next node too early — and a premature jump is the one error the
sparse chain cannot afford (the next node may lie outside the catchment area). That is why it is
the default. Both are computed from increments, so no unbounded sum is kept; a failed homing (+∞)
in the last three samples means "not arrived".
"""

from __future__ import annotations

import math
from collections import deque
from typing import Protocol

from snapnav.core.supervisor.config import SparseConfig


class ArrivalDetector(Protocol):
    """Fed one magnitude per frame while homing to one node; says when the node is reached."""

    @property
    def value(self) -> float:
        """The quantity last compared with the threshold (for logs and plots)."""
        ...

    def reset(self) -> None:
        """Forget the history: a new target node."""
        ...

    def update(self, stamp: float, magnitude: float) -> bool:
        """Add the magnitude at ``stamp`` (+∞ for a failed homing); True when arrived."""
        ...


class ThresholdArrival:
    """Arrived when the magnitude is below ``threshold`` (thesis 5.2.1; Vardy item 3)."""

    def __init__(self, threshold: float) -> None:
        self.threshold = threshold
        self._value = math.inf

    @property
    def value(self) -> float:
        return self._value

    def reset(self) -> None:
        self._value = math.inf

    def update(self, stamp: float, magnitude: float) -> bool:
        self._value = magnitude
        return math.isfinite(magnitude) and magnitude < self.threshold


class FlatteningArrival:
    """Arrived when d/dt of the triangle-filtered ∫ m dt falls below ``rate`` (Vardy item 4).

    >>> a = FlatteningArrival(rate=0.1)
    >>> [a.update(0.1 * k, m) for k, m in enumerate([0.5, 0.3, 0.2, 0.05, 0.05, 0.05])]
    [False, False, False, False, True, True]
    """

    def __init__(self, rate: float) -> None:
        self.rate = rate
        self._last_stamp: float | None = None
        self._increments: deque[tuple[float, float]] = deque(maxlen=3)  # (m·Δt, Δt)
        self._value = math.inf

    @property
    def value(self) -> float:
        return self._value

    def reset(self) -> None:
        self._last_stamp = None
        self._increments.clear()
        self._value = math.inf

    def update(self, stamp: float, magnitude: float) -> bool:
        if self._last_stamp is None:
            self._last_stamp = stamp
            return False
        dt = stamp - self._last_stamp
        self._last_stamp = stamp
        if dt <= 0.0:
            return False
        area = magnitude * dt if math.isfinite(magnitude) else math.inf
        self._increments.append((area, dt))
        if len(self._increments) < 3:
            self._value = math.inf
            return False
        (a0, t0), (a1, t1), (a2, t2) = self._increments
        self._value = (a0 + 2.0 * a1 + a2) / (t0 + 2.0 * t1 + t2)
        return math.isfinite(self._value) and self._value < self.rate


class StallArrival:
    """``inner``'s arrival, or a stall near the node: over the last ``window_s`` the magnitude
    fell by less than ``progress`` and it is below ``max_magnitude`` (see
    :class:`~snapnav.core.supervisor.config.SparseConfig`). Compared are the means of the three
    newest samples and of the three around ``now − window_s``; a failed homing restarts the window.

    >>> a = StallArrival(ThresholdArrival(0.05), window_s=1.0, progress=0.02, max_magnitude=0.25)
    >>> [a.update(0.25 * k, 0.2) for k in range(6)]
    [False, False, False, False, True, True]
    """

    def __init__(
        self, inner: ArrivalDetector, window_s: float, progress: float, max_magnitude: float
    ) -> None:
        self.inner = inner
        self.window_s = window_s
        self.progress = progress
        self.max_magnitude = max_magnitude
        self._history: deque[tuple[float, float]] = deque()
        self.stalled = False

    @property
    def value(self) -> float:
        return self.inner.value

    def reset(self) -> None:
        self.inner.reset()
        self._history.clear()
        self.stalled = False

    def update(self, stamp: float, magnitude: float) -> bool:
        arrived = self.inner.update(stamp, magnitude)
        self.stalled = False
        if not math.isfinite(magnitude):
            self._history.clear()
            return arrived
        h = self._history
        h.append((stamp, magnitude))
        while len(h) > 4 and h[1][0] <= stamp - self.window_s:
            h.popleft()
        if arrived or h[0][0] > stamp - self.window_s or len(h) < 4:
            return arrived
        samples = list(h)
        old = sum(m for _, m in samples[:3]) / 3.0
        new = sum(m for _, m in samples[-3:]) / 3.0
        self.stalled = new < self.max_magnitude and old - new < self.progress
        return self.stalled


def make_arrival(config: SparseConfig) -> ArrivalDetector:
    """The detector chosen by ``config.arrival``, with the stall rule unless disabled."""
    inner: ArrivalDetector = (
        ThresholdArrival(config.arrival_magnitude)
        if config.arrival == "threshold"
        else FlatteningArrival(config.flatten_rate)
    )
    if config.stall_s is None:
        return inner
    return StallArrival(inner, config.stall_s, config.stall_progress, config.stall_magnitude)
