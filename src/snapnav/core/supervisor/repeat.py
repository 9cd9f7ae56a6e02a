"""Following a sequence of nodes: the dense video-player clock and the sparse arrival chain
(thesis 5.2), shared by the forward repeat and the reverse recovery (5.3).

Dense (5.2.2): node *j* of a sequence becomes current at playback time σ_j (σ_0 = 0). Playback
time runs with the stamps passed in, from the first tick of the playback (not from the call that
set it up: a localization over many nodes may take seconds), at a playback rate r (σ̇ = r,
default 1: the taught speed), and not while held: a held (paused) playback keeps its node, and
the time spent held shifts every later node. After ``end`` the feed-forward ends and the robot
homes on the last node.

The playback rate (snapnav's ``dense.playback = "rate"``, :func:`playback_rate`): homing measures
how far the robot is behind the playback reference along the path; beyond a band the rate falls
(or rises) smoothly, rate limited, instead of the playback stepping between held and running.
The feed-forward is the recorded command × r, so the robot follows the same path slower.

The lag test (5.2.2): the thesis pauses when the homing magnitude exceeds the pause threshold
**and** the homing vector points the way of the recorded command (a positive dot product of the
planar parts (v_x, v_y, ℓ·ω_z)), and resumes when the magnitude falls below the resume threshold.
A differential-drive robot started beside the path cannot remove its sideways error without
driving on, so with that rule it pauses and never resumes. snapnav's default
(``lag_measure="along_command"``) measures the lag instead as the magnitude's component along
the recorded command,

    lag = m · cos∠(h, r) = m · ⟨h, r⟩ / (‖h‖·‖r‖)   (planar parts, weighted by ℓ),

and pauses when lag > pause threshold, resumes when lag < resume threshold: being behind pauses
the video, being beside the path does not. ``lag_measure="magnitude"`` is the thesis's rule.
A failed homing has no direction and never pauses.

Sparse (5.2.1): the nodes of a sequence are homed to one after the other; an
:class:`~snapnav.core.supervisor.arrival.ArrivalDetector` decides when each is reached.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from snapnav.core.arbiter.stages import clip
from snapnav.core.arbiter.tracking import path_error
from snapnav.core.homing.result import HomingResult
from snapnav.core.supervisor.arrival import ArrivalDetector
from snapnav.errors import InputError

FloatArray = NDArray[np.float64]


def planar_dot(a: FloatArray, b: FloatArray, length_m: float) -> float:
    """(a_vx·b_vx + a_vy·b_vy + ℓ²·a_ωz·b_ωz) of two twists (6,)."""
    return float(a[0] * b[0] + a[1] * b[1] + (length_m**2) * a[5] * b[5])


def lag_along(homing: HomingResult, recorded_twist: FloatArray, length_m: float) -> float:
    """m · cos∠(h, r): the homing magnitude's component along the recorded command (0 when
    either planar part is zero: no direction to lag in)."""
    h, r = homing.twist_robot, recorded_twist
    hh, rr = planar_dot(h, h, length_m), planar_dot(r, r, length_m)
    if not (hh > 0.0 and rr > 0.0 and math.isfinite(homing.magnitude)):
        return 0.0
    return homing.magnitude * planar_dot(h, r, length_m) / math.sqrt(hh * rr)


def is_lagging(
    homing: HomingResult | None,
    recorded_twist: FloatArray,
    pause_magnitude: float,
    length_m: float,
    measure: str = "along_command",
) -> bool:
    """The dense lag test (thesis 5.2.2, see the module docstring for both measures)."""
    if homing is None or not homing.ok:
        return False
    if measure == "along_command":
        return lag_along(homing, recorded_twist, length_m) > pause_magnitude
    if not homing.magnitude > pause_magnitude:
        return False
    return planar_dot(homing.twist_robot, recorded_twist, length_m) > 0.0


def has_caught_up(
    homing: HomingResult | None,
    resume_magnitude: float,
    recorded_twist: FloatArray | None = None,
    length_m: float = 0.5,
    measure: str = "magnitude",
) -> bool:
    """A paused playback resumes when the lag (``"along_command"``, needs ``recorded_twist``)
    or the magnitude (``"magnitude"``, the thesis) falls below ``resume_magnitude``."""
    if homing is None or not homing.ok:
        return False
    if measure == "along_command" and recorded_twist is not None:
        return lag_along(homing, recorded_twist, length_m) < resume_magnitude
    return homing.magnitude < resume_magnitude


def behind_m(homing: HomingResult | None, recorded_vx: float, lead_m: float) -> float | None:
    """How far the robot is behind the playback reference along the path (m; < 0: ahead).

    The reference is ``lead_m`` past the node homed to (signed like ``recorded_vx``); the robot's
    along-track position relative to the node comes from the homing pose error
    (:func:`~snapnav.core.arbiter.tracking.path_error`). "Behind" is against the direction of
    travel, so it has the sign of −(a − lead)·sgn(v). None: no usable homing or no travel.
    """
    if homing is None or not homing.ok or recorded_vx == 0.0 or not math.isfinite(recorded_vx):
        return None
    a = path_error(*homing.pose_error()).along_m
    if not math.isfinite(a):
        return None
    return -(a - lead_m) * math.copysign(1.0, recorded_vx)


def playback_rate(
    rate: float,
    behind: float | None,
    speed_mps: float,
    dt_s: float,
    band_m: float,
    time_s: float,
    min_rate: float,
    max_rate: float,
    change_per_s: float,
    min_speed_mps: float = 0.05,
) -> float:
    """The next playback rate: r* = clip(1 − e/(v·T_r), r_min, r_max), |Δr| ≤ ṙ_max·dt.

    e is the lag beyond the band, ``behind`` − band (or + band ahead of the reference; 0 inside
    it), v = max(|speed|, ``min_speed_mps``) the taught speed, T_r = ``time_s``. Without a lag
    measurement (None) the rate keeps its value.

    >>> round(playback_rate(1.0, 0.4, 0.3, 0.1, 0.1, 2.0, 0.0, 1.25, 0.5), 3)  # behind: slows
    0.95
    >>> round(playback_rate(0.9, 0.05, 0.3, 0.1, 0.1, 2.0, 0.0, 1.25, 0.5), 3)  # in the band: to 1
    0.95
    """
    if behind is None or not math.isfinite(behind):
        return rate
    excess = behind - band_m if behind > band_m else (behind + band_m if behind < -band_m else 0.0)
    target = 1.0 - excess / (max(abs(speed_mps), min_speed_mps) * time_s)
    target = min(max(target, min_rate), max_rate)
    return rate + clip(target - rate, change_per_s * max(dt_s, 0.0))


#: Rounding tolerance of playback times (s).
_TIME_TOL_S = 1e-9


class DensePlayback:
    """The video-player clock over a node sequence with start times ``times`` (L,), σ_0 = 0.

    The clock starts at the first :meth:`tick`; :meth:`release_at_next_tick` ends a hold at the
    next tick (after a double check, whose localization may take a while).

    >>> p = DensePlayback([0.0, 0.1, 0.2], end=0.2)
    >>> p.tick(10.0); p.index(10.15), p.hold(10.15), p.index(11.0), p.release(11.0), p.index(11.1)
    (1, None, 1, None, 2)
    """

    def __init__(self, times: ArrayLike, end: float) -> None:
        t = np.asarray(times, dtype=np.float64).reshape(-1)
        if t.size == 0 or t[0] != 0.0 or np.any(np.diff(t) < 0.0) or not np.all(np.isfinite(t)):
            raise InputError("playback times must start at 0 and not decrease")
        if not end >= t[-1]:
            raise InputError(f"playback end {end} precedes the last node's time {t[-1]}")
        self.times = t
        self.end = float(end)
        self.start_stamp: float | None = None
        self.rate = 1.0
        self._pos = 0.0  # playback time at stamp self._at
        self._at = 0.0
        self.held_total = 0.0
        self._held_since: float | None = None
        self._release_pending = False
        self._ended_at: float | None = None

    def tick(self, stamp: float) -> None:
        """Called once per tick before the queries: starts the clock, ends a pending hold."""
        if self.start_stamp is None:
            self.start_stamp = self._at = stamp
        self._advance(stamp)
        if self._release_pending:
            self._release_pending = False
            self.release(stamp)

    @property
    def held(self) -> bool:
        return self._held_since is not None

    def _advance(self, stamp: float) -> None:
        if self._held_since is None and stamp > self._at:
            self._pos += self.rate * (stamp - self._at)
            self._at = stamp

    def set_rate(self, stamp: float, rate: float) -> None:
        """From ``stamp`` on, playback time runs at ``rate`` (≥ 0) × the stamps' time."""
        self._advance(stamp)
        self.rate = max(0.0, float(rate))

    def position(self, stamp: float) -> float:
        """Playback time at ``stamp``: ∫ rate over the time not held (0 before the start)."""
        if self.start_stamp is None:
            return 0.0
        if self._held_since is not None:
            return self._pos
        return self._pos + self.rate * max(0.0, stamp - self._at)

    def lead_s(self, stamp: float) -> float:
        """Playback time since the current node became current (σ − σ_j, ≥ 0)."""
        j = self.index(stamp)
        return max(0.0, min(self.position(stamp), self.end) - float(self.times[j]))

    def index(self, stamp: float) -> int:
        """The current position in the sequence at ``stamp``.

        A node is current from its time on, up to a rounding tolerance of 1 ns: frames stamped
        at the taught frames' times (the same camera rate) land on their node, not the one before.
        """
        j = int(np.searchsorted(self.times, self.position(stamp) + _TIME_TOL_S, side="right")) - 1
        return min(max(j, 0), self.times.shape[0] - 1)

    def ended(self, stamp: float) -> bool:
        """True once playback time reached ``end``; remembers the first stamp it did."""
        if self.start_stamp is not None and self.position(stamp) >= self.end:
            if self._ended_at is None:
                self._ended_at = stamp
            return True
        return False

    @property
    def ended_at(self) -> float | None:
        return self._ended_at

    def hold(self, stamp: float) -> None:
        if self._held_since is None:
            self._advance(stamp)
            self._held_since = stamp

    def release(self, stamp: float) -> None:
        if self._held_since is not None:
            self.held_total += max(0.0, stamp - self._held_since)
            self._held_since = None
            self._at = max(self._at, stamp)

    def release_at_next_tick(self) -> None:
        self._release_pending = True


class SparseFollower:
    """Position in a sparse node sequence of ``length`` nodes, advanced on arrival."""

    def __init__(self, length: int, detector: ArrivalDetector) -> None:
        if length < 1:
            raise InputError("a sparse sequence needs at least one node")
        self.length = length
        self.detector = detector
        self.position = 0
        detector.reset()

    @property
    def at_last(self) -> bool:
        return self.position == self.length - 1

    def arrived(self, stamp: float, magnitude: float) -> bool:
        """Feed the magnitude to the current node; True when it is reached (not advanced yet)."""
        return self.detector.update(stamp, magnitude)

    def advance(self) -> None:
        self.position = min(self.position + 1, self.length - 1)
        self.detector.reset()


def node_spacing_m(stamps: ArrayLike, commands: ArrayLike) -> float:
    """The median distance between consecutive nodes the robot drove: |v_k|·(t_{k+1} − t_k)
    over the intervals with a recorded forward speed above 1 cm/s (0 when there is none).

    >>> node_spacing_m([0.0, 0.1, 0.2, 0.3], [[0.35, 0, 0, 0, 0, 0]] * 4)
    0.035
    """
    t = np.asarray(stamps, dtype=np.float64)
    v = np.abs(np.asarray(commands, dtype=np.float64).reshape(-1, 6)[:-1, 0])
    moving = v > 0.01
    if t.size < 2 or not np.any(moving):
        return 0.0
    return round(float(np.median((v * np.diff(t))[moving])), 12)


def reverse_times(stamps: ArrayLike, end_stamp: float) -> tuple[FloatArray, float]:
    """Start times and end of the reversed playback of a recording (thesis 5.3).

    Recorded node k (stamp t_k, command c_k applied until t_{k+1}; t_{m+1} = ``end_stamp``, when
    recording stopped) is undone by driving −c_k while homing to node k, during reverse time
    [T − t_{k+1}, T − t_k), T = ``end_stamp``. Sequence position j is node m − j, so
    σ_j = T − t_{m+1−j} and the reversal ends at T − t_0.

    >>> reverse_times([0.0, 1.0, 3.0], 4.0)
    (array([0., 1., 3.]), 4.0)
    """
    t = np.asarray(stamps, dtype=np.float64).reshape(-1)
    if t.size == 0:
        raise InputError("nothing was recorded to reverse")
    if not end_stamp >= t[-1] or not math.isfinite(end_stamp):
        raise InputError(f"recording end {end_stamp} precedes its last node {t[-1]}")
    nxt = np.append(t[1:], end_stamp)  # t_{k+1}
    sigma = (end_stamp - nxt)[::-1].copy()
    return sigma, float(end_stamp - t[0])
