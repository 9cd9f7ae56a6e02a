"""Following a sequence of nodes: the dense video-player clock and the sparse arrival chain
(thesis 5.2), shared by the forward repeat and the reverse recovery (5.3).

Dense (5.2.2): node *j* of a sequence becomes current at playback time σ_j (σ_0 = 0). Playback
time runs with the stamps passed in, from the first tick of the playback (not from the call that
set it up: a localization over many nodes may take seconds), minus the time it was held: a held
(paused) playback keeps its node, and the time spent held shifts every later node. After ``end``
the feed-forward ends and the robot homes on the last node.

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
        self.held_total = 0.0
        self._held_since: float | None = None
        self._release_pending = False
        self._ended_at: float | None = None

    def tick(self, stamp: float) -> None:
        """Called once per tick before the queries: starts the clock, ends a pending hold."""
        if self.start_stamp is None:
            self.start_stamp = stamp
        if self._release_pending:
            self._release_pending = False
            self.release(stamp)

    @property
    def held(self) -> bool:
        return self._held_since is not None

    def position(self, stamp: float) -> float:
        """Playback time at ``stamp``: elapsed time minus the time held (0 before the start)."""
        if self.start_stamp is None:
            return 0.0
        now = self._held_since if self._held_since is not None else stamp
        return now - self.start_stamp - self.held_total

    def index(self, stamp: float) -> int:
        """The current position in the sequence at ``stamp``."""
        j = int(np.searchsorted(self.times, self.position(stamp), side="right")) - 1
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
            self._held_since = stamp

    def release(self, stamp: float) -> None:
        if self._held_since is not None:
            self.held_total += max(0.0, stamp - self._held_since)
            self._held_since = None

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
