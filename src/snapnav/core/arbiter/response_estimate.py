"""How long the boat takes to follow a command, identified online from what homing measures.

The boat law's time constants are scheduled on the loop delay D = latency + response + Δt
(:func:`~snapnav.core.arbiter.boat_tracking.boat_timing`). A boat slower than its configured
``response_s`` — heavier, less drag, lagging thrusters, a ``cmd_vel`` → thrust driver of its
own — makes a heading loop tuned for the faster one oscillate with a growing amplitude (a boat
with 2× mass, ½ drag and 1 s thrust lag, commanded through the twist only, swings ±70° in
`harbor`'s calm water before it is LOST). So the response is measured, not only configured.

:class:`ResponseEstimate` compares a bank of first-order models of the response to one command
channel (yaw rate, or surge speed), each with its own time constant τ_i on a geometric grid::

    ṙ_i = (c − r_i)/τ_i                  c: the command sent, r_i: the model's response

with what homing measures of the same motion: the error e against the path (heading ψ for the
yaw rate, along-track a for the surge speed), whose rate is the response less the path's own
rate p (the recorded command, scaled by the playback)::

    ė = r − p     ⇒  over a window W:  y = Δe_meas(W) + ∫_W p dt ≈ K·x_i,  x_i = ∫_W r_i dt

for the right model, with an unknown steady-state gain K (a boat that turns at half the
commanded rate) and an offset (a constant disturbance — the wind's yaw moment, a current). Per
model, K_i and the offset are fitted by least squares over the windows (exponentially weighted
moments, memory ``memory_s``); the model with the smallest residual variance wins, and the
estimate is the minimum of a parabola through its and its neighbours' variances in log τ. It
is reported only once the models have been told apart — ``min_data_s`` of windows, the best
variance at most ``1/min_contrast`` of the worst (a boat driving straight at a constant
command tells every τ the same story) — and when the best model's gain is at least
:data:`MIN_GAIN` (the response follows the command). Later estimates move towards the best
model by at most ×2 per ``doubling_s``.

Pure (no clock is read: dt and stamps are passed in), with a short ring of window samples.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
from numpy.typing import NDArray

#: A best model whose gain is below this does not describe a response to the command (it
#: moves the other way, hardly at all, or the wind turns the bow more than the command does):
#: nothing is reported from it.
MIN_GAIN = 0.5
#: The candidate time constants (s): 0.25 s to 16 s, a factor √2 apart.
CANDIDATES_S: NDArray[np.float64] = 0.25 * np.sqrt(2.0) ** np.arange(13)


class ResponseEstimate:
    """The first-order time constant τ̂ (s) of one command channel (module docstring).

    >>> est = ResponseEstimate()
    >>> r = 0.0; e = 0.0; t = 0.0
    >>> for k in range(600):                  # a 4 s boat, commanded a 0.2 rad/s square wave
    ...     c = 0.2 if (k // 80) % 2 else -0.2
    ...     r += (c - r) * (1 - math.exp(-0.1 / 4.0)); e += r * 0.1; t += 0.1
    ...     est.update(c, 0.0, 0.1, e, t)
    >>> round(est.value, 1)
    4.1
    """

    def __init__(
        self,
        window_s: float = 2.0,
        memory_s: float = 30.0,
        min_data_s: float = 2.0,
        min_contrast: float = 3.0,
        doubling_s: float = 5.0,
        wrap: bool = True,
    ) -> None:
        if not (
            window_s > 0 and memory_s >= window_s and min_data_s >= 0 and min_contrast > 1
            and doubling_s > 0
        ):  # fmt: skip
            raise ValueError(
                "ResponseEstimate needs window_s > 0, memory_s ≥ window_s, min_contrast > 1, "
                "doubling_s > 0"
            )
        self.window_s = float(window_s)
        self.memory_s = float(memory_s)
        self.min_data_s = float(min_data_s)
        self.min_contrast = float(min_contrast)
        self.doubling_s = float(doubling_s)
        self.wrap = bool(wrap)
        self.reset()

    def reset(self) -> None:
        """Forget everything (a new boat)."""
        n = CANDIDATES_S.size
        self._r = np.zeros(n)  # each model's response
        self._integral = np.zeros(n)  # ∫ r_i dt (unit gain)
        self._path = 0.0  # ∫ p dt
        self._mx = np.zeros(n)  # exponentially weighted moments of x_i and y
        self._mxx = np.zeros(n)
        self._mxy = np.zeros(n)
        self._my = 0.0
        self._myy = 0.0
        self._data_s = 0.0
        self._samples: deque[tuple[float, float, float, NDArray[np.float64]]] = deque()
        self._value = math.nan

    def restart_window(self) -> None:
        """Drop the window's samples but keep what was learnt: the error jumps (a new target
        node after a relocalization, a mode change) and must not be read as a motion."""
        self._samples.clear()

    @property
    def value(self) -> float:
        """τ̂ in seconds, NaN until the models have been told apart."""
        return self._value

    @property
    def informed_s(self) -> float:
        """How many seconds of windows the estimate rests on."""
        return self._data_s

    def variances(self) -> NDArray[np.float64]:
        """Each candidate's residual variance after its best gain and offset (rad² or m²)."""
        vx = np.maximum(self._mxx - self._mx**2, 0.0)
        vy = max(self._myy - self._my**2, 0.0)
        cxy = self._mxy - self._mx * self._my
        with np.errstate(divide="ignore", invalid="ignore"):
            explained = np.where(vx > 1e-15, cxy**2 / vx, 0.0)
        return np.maximum(vy - explained, 0.0)

    def gains(self) -> NDArray[np.float64]:
        """Each candidate's steady-state gain K_i (response per unit command)."""
        vx = self._mxx - self._mx**2
        cxy = self._mxy - self._mx * self._my
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(vx > 1e-15, cxy / vx, math.nan)

    def gain_at(self, tau_s: float) -> float:
        """K̂ of the candidate nearest to ``tau_s`` (s): the steady-state gain, response per unit
        command, of a first-order model with that time constant, fitted with its offset as every
        candidate is (module docstring); NaN before any window or for a ``tau_s`` that is not a
        positive number. Unlike :attr:`value` it is given whatever the gain.

        >>> est = ResponseEstimate()
        >>> r = 0.0; e = 0.0; t = 0.0
        >>> for k in range(600):          # a boat that turns at a third of the commanded rate
        ...     c = 0.2 if (k // 80) % 2 else -0.2
        ...     r += (c / 3 - r) * (1 - math.exp(-0.1 / 0.5)); e += r * 0.1; t += 0.1
        ...     est.update(c, 0.0, 0.1, e, t)
        >>> round(est.gain_at(0.5), 2)
        0.33
        """
        i = self._learnt_candidate(tau_s)
        return math.nan if i is None else float(self.gains()[i])

    def fit_ratio(self, tau_s: float) -> float:
        """How much worse the candidate nearest to ``tau_s`` explains the measured motion than
        the best candidate: its residual variance over the smallest (≥ 1; NaN before any
        window). Near 1: a response that fast describes the boat, whatever its gain; large: the
        boat is slower (its low gain at ``tau_s`` is lag).

        >>> est = ResponseEstimate()
        >>> r = 0.0; e = 0.0; t = 0.0
        >>> for k in range(600):                  # a 4 s boat, as in the class's example
        ...     c = 0.2 if (k // 80) % 2 else -0.2
        ...     r += (c - r) * (1 - math.exp(-0.1 / 4.0)); e += r * 0.1; t += 0.1
        ...     est.update(c, 0.0, 0.1, e, t)
        >>> est.fit_ratio(4.0) < 1.5 < est.fit_ratio(0.5)
        True
        """
        i = self._learnt_candidate(tau_s)
        if i is None:
            return math.nan
        var = self.variances()
        return float(var[i] / max(float(var.min()), 1e-15))

    def _learnt_candidate(self, tau_s: float) -> int | None:
        """The candidate nearest to ``tau_s`` once a window was learnt; None before, or for a
        ``tau_s`` that is not a positive number."""
        if not (math.isfinite(tau_s) and tau_s > 0.0) or self._data_s <= 0.0:
            return None
        return _nearest(tau_s)

    def predicted(self, tau_s: float | None = None) -> tuple[float, float]:
        """(r̂, K̂): the response the measured model predicts now for the commands sent so far,
        and its gain — of the candidate nearest to τ̂ (or to ``tau_s``, a τ̂ the caller
        bounded); (NaN, NaN) until measured."""
        tau = self._value if tau_s is None else float(tau_s)
        if not (math.isfinite(self._value) and math.isfinite(tau) and tau > 0.0):
            return math.nan, math.nan
        i = _nearest(tau)
        gain = float(self.gains()[i])
        return gain * float(self._r[i]), gain

    def update(
        self, command: float, path_rate: float, dt_s: float, error: float | None, stamp: float
    ) -> None:
        """Advance the models by ``dt_s`` with the ``command`` sent over it and the path's rate
        ``path_rate``; ``error`` is this tick's measured error against the path (None or NaN:
        no fresh homing), taken at ``stamp``."""
        if not (math.isfinite(dt_s) and dt_s > 0.0 and math.isfinite(command)):
            return
        p = path_rate if math.isfinite(path_rate) else 0.0
        k = -np.expm1(-dt_s / CANDIDATES_S)
        self._r += k * (command - self._r)
        self._integral += self._r * dt_s
        self._path += p * dt_s
        if error is None or not math.isfinite(error) or not math.isfinite(stamp):
            return
        if self._samples and stamp <= self._samples[-1][0]:
            return  # not newer than the last sample
        tick = stamp - self._samples[-1][0] if self._samples else 0.0
        reference = None
        while self._samples and stamp - self._samples[0][0] >= self.window_s:
            reference = self._samples.popleft()
        if reference is not None and stamp - reference[0] <= 1.5 * self.window_s:
            _, old_error, old_path, old_integral = reference
            moved = error - old_error
            if self.wrap:
                moved = math.atan2(math.sin(moved), math.cos(moved))
            self._learn(tick, moved + (self._path - old_path), self._integral - old_integral)
        self._samples.append((stamp, error, self._path, self._integral.copy()))

    def _learn(self, tick_s: float, y: float, x: NDArray[np.float64]) -> None:
        """One window: y = Δe + ∫p (the response's own motion), x_i = ∫ r_i (model i, unit
        gain), weighted by the time since the last sample."""
        a = -math.expm1(-tick_s / self.memory_s) if self._data_s > 0.0 else 1.0
        self._mx += a * (x - self._mx)
        self._mxx += a * (x * x - self._mxx)
        self._mxy += a * (x * y - self._mxy)
        self._my += a * (y - self._my)
        self._myy += a * (y * y - self._myy)
        self._data_s += tick_s
        var = self.variances()
        i = int(np.argmin(var))
        if self._data_s < self.min_data_s or var.max() < self.min_contrast * max(var[i], 1e-12):
            return
        if not self.gains()[i] > MIN_GAIN:  # the response does not follow the command
            return
        best = _parabola_minimum(var, i)
        if not math.isfinite(self._value):  # first told apart
            self._value = best
            return
        step = math.log(2.0) * tick_s / self.doubling_s  # at most ×2 per doubling_s
        change = max(-step, min(step, math.log(best / self._value)))
        self._value *= math.exp(change)


def _nearest(tau_s: float) -> int:
    """The index of the candidate time constant nearest to ``tau_s`` > 0 (in log τ)."""
    return int(np.argmin(np.abs(np.log(CANDIDATES_S / tau_s))))


def _parabola_minimum(var: NDArray[np.float64], i: int) -> float:
    """The minimum of the parabola in log τ through candidate i and its neighbours (at the ends
    of the grid: the end candidate)."""
    if i == 0 or i == var.size - 1:
        return float(CANDIDATES_S[i])
    y0, y1, y2 = float(var[i - 1]), float(var[i]), float(var[i + 1])
    curvature = y0 - 2.0 * y1 + y2
    step = math.log(math.sqrt(2.0))
    shift = 0.5 * (y0 - y2) / curvature if curvature > 0.0 else 0.0
    return float(CANDIDATES_S[i] * math.exp(max(-0.5, min(0.5, shift)) * step))
