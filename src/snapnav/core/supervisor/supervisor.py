"""The supervisor state machine (thesis ch. 5): teach, localize, repeat, double check, recover.

The supervisor is pure: it is fed one homing result (or localization result) at a time with the
time passed in, and answers which node to home to next, the recorded command to feed forward, how
the arbiter should drive and what happened. It never homes, reads a clock or touches a file; the
:class:`snapnav.Navigator` does the homing around it. One tick of a repeat is::

    target = sup.target(stamp)                  # which node (a map index, or a recovery view)
    homing = home(view, target view)
    extra  = home(view, sup.record_reference)   # only when that is not None (sparse recording)
    step   = sup.update(stamp, homing, view, extra)
    command = arbiter(step.drive, homing, step.recorded_twist, …)
    sup.commanded(stamp, command.twist_robot)   # what was sent: recorded for the way back

and in LOCALIZING, or DOUBLE_CHECK once ``localization_request`` is not None, the magnitudes to
the requested nodes go to :meth:`Supervisor.feed_localization` instead.

See ``docs/supervisor.md`` for the transition table and diagram.

(Over 500 lines: it is one state machine, and every handler reads and moves the same state —
the playback, the belief, the candidates, the recovery recording. The pieces that need no state
of the machine are modules of their own: ``states`` (the transition table), ``teach`` (node
rules), ``repeat`` (playback clocks and the arrival chain), ``arrival``, and
:mod:`snapnav.core.localize` for the curve and the belief. Splitting the handlers further would
pass that state around instead of holding it.)
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from snapnav.core.arbiter.tracking import path_error
from snapnav.core.homing.result import HomingResult
from snapnav.core.localize.belief import NodeBelief, StartEvidence
from snapnav.core.localize.config import BeliefConfig, LocalizationConfig, recognised
from snapnav.core.localize.curve import Candidate, LocalizationResult, filtered_scores
from snapnav.core.path import PathLike, Variant
from snapnav.core.supervisor.arrival import make_arrival
from snapnav.core.supervisor.config import SupervisorConfig, align_nodes
from snapnav.core.supervisor.repeat import (
    DensePlayback,
    SparseFollower,
    behind_m,
    has_caught_up,
    is_lagging,
    node_spacing_m,
    playback_rate,
    reverse_times,
)
from snapnav.core.supervisor.states import (
    Drive,
    Event,
    EventLog,
    SupervisorState,
    Trigger,
    next_state,
)
from snapnav.core.supervisor.teach import DenseNodeRule, NodeRecord, NodeRule, SparseNodeRule
from snapnav.core.view import View
from snapnav.errors import FrameError, InputError, StateError

FloatArray = NDArray[np.float64]
S = SupervisorState
_ZERO = np.zeros(6)
_ZERO.flags.writeable = False


@dataclass(frozen=True, eq=False)
class Target:
    """The node to home the current view to.

    ``from_map`` True: node ``index`` of the taught path (the caller fetches ``path.view(index)``).
    False: node ``index`` of the recovery recording, whose ``view`` is given here.
    """

    index: int
    from_map: bool
    view: View | None = None


@dataclass(frozen=True)
class LocalizationRequest:
    """Home the current view to nodes ``first … stop − 1`` and pass the magnitudes (failed: +∞)
    through :func:`~snapnav.core.localize.curve.localize_magnitudes` with ``config``
    (``first_index=first``), then to :meth:`Supervisor.feed_localization`."""

    first: int
    stop: int
    config: LocalizationConfig
    purpose: str  # "start" or "double check"
    expected_index: int | None = None
    #: nodes to home in any case (the double check's tolerance around the expected node and
    #: around the belief's modes), also when a place index shortlists the others
    include: tuple[int, ...] = ()


@dataclass(frozen=True)
class TrackingRequest:
    """While repeating: home the frame also to ``nodes`` (map indices; the played-back ``node``
    is among them, its homing is the target's) and, with a place index, to the best
    ``shortlist`` nodes of its shortlist; pass the place scores to :meth:`Supervisor.observe`.
    The set is bounded (:class:`~snapnav.core.localize.config.BeliefConfig`)."""

    node: int
    nodes: tuple[int, ...]
    shortlist: int = 0


@dataclass(frozen=True, eq=False)
class TeachStep:
    """The answer to one teach frame: the node to store (or None) and the events."""

    store: NodeRecord | None
    state: SupervisorState
    events: tuple[Event, ...]
    n_nodes: int


@dataclass(frozen=True, eq=False)
class SupervisorStep:
    """The answer to one repeat tick.

    ``node_index`` is the node homed to next (a map index; during REVERSING an index into the
    recovery recording, ``from_map`` False). ``recorded_twist`` (6,) is the feed-forward command
    (dense; zero in sparse, at the end of playback and when stopped). ``node_changed`` is True when
    ``node_index`` differs from the previous step's. ``held`` is True while dense playback is held
    (PAUSED, or a reverse playback held by the lag test). ``reference_lead_m`` is how far the
    dense playback reference has moved past ``node_index`` (m, signed like the recorded vx; for
    the arbiter's along-track error) and ``playback_rate`` the dense playback rate r by which
    ``recorded_twist`` is already scaled.
    """

    state: SupervisorState
    drive: Drive
    node_index: int | None
    from_map: bool
    recorded_twist: FloatArray
    node_changed: bool
    events: tuple[Event, ...]
    localization: LocalizationResult | None = None
    held: bool = False
    arrival_value: float = math.nan
    reference_lead_m: float = 0.0
    playback_rate: float = 1.0


def _stamps_and_commands(path: PathLike, n: int) -> tuple[FloatArray, FloatArray]:
    """All node stamps (N,) and recorded commands (N×6) of ``path``: with one query each where
    the path reads them in bulk (a ``PathMap``: ``stamps()``, ``commands()``), else node by
    node."""
    bulk_stamps, bulk_commands = getattr(path, "stamps", None), getattr(path, "commands", None)
    if callable(bulk_stamps) and callable(bulk_commands):
        stamps = np.asarray(bulk_stamps(), dtype=np.float64).reshape(-1)
        commands = np.asarray(bulk_commands(), dtype=np.float64).reshape(-1, 6)
        if stamps.shape[0] == n and commands.shape[0] == n:
            return stamps, commands
    stamps = np.array([path.stamp(i) for i in range(n)], dtype=np.float64)
    return stamps, np.array([path.command(i) for i in range(n)], dtype=np.float64).reshape(-1, 6)


class Supervisor:
    """The state machine of thesis ch. 5 for one robot and one variant (``"dense"`` or
    ``"sparse"``). See the module docstring for the calling sequence."""

    def __init__(self, variant: Variant = "dense", config: SupervisorConfig | None = None) -> None:
        if variant not in ("dense", "sparse"):
            raise InputError(f"variant must be 'dense' or 'sparse', got {variant!r}")
        self.variant: Variant = variant
        self.config = config if config is not None else SupervisorConfig()
        self.log = EventLog(self.config.event_log_size)
        self._state = S.IDLE
        self._last_stamp = -math.inf
        self._step_events: list[Event] = []
        self._clear_run()

    # -- state and bookkeeping -----------------------------------------------------------------
    def _clear_run(self) -> None:
        self._rule: NodeRule | None = None  # teach, or the recording on the way out
        self._n_nodes = 0
        self._stamps: FloatArray = np.zeros(0)
        self._commands: FloatArray = np.zeros((0, 6))
        self._spacing_m = 0.0  # median node spacing of the path (m)
        self._loc_config = self._localization_config(0.0)  # resolved once per path
        self._surge_lead_s = 0.0  # the dense feed-forward's speed taken this far ahead
        self._localized = False
        self._best: Candidate | None = None
        self._second: Candidate | None = None
        self._attempt = 0
        self._start = 0
        self._check_index: int | None = None
        self._check_from = 0  # the node the due double check's N nodes were counted from
        self._deferred = 0  # double checks of this start deferred on a weak look
        self._playback: DensePlayback | None = None
        self._follower: SparseFollower | None = None
        self._recording = False
        self._recovery: list[NodeRecord] = []
        self._pending: tuple[float, View, HomingResult | None] | None = None
        self._reverse_end_stamp = 0.0
        self._fail_since: float | None = None
        self._pause_since: float | None = None
        self._settled_since: float | None = None  # first frame of the end's settle below m
        self._rate_at: float | None = None  # stamp of the last playback-rate update
        self._dc_since: float | None = None
        self._last_node: int | None = None
        self._prev_key: tuple[int | None, bool] | None = None
        self._belief: NodeBelief | None = None  # the filter over the nodes (repeat)
        self._belief_node = 0  # the played-back node the belief was last predicted to
        self._start_evidence: StartEvidence | None = None
        self._start_belief: NodeBelief | None = None  # kept for the restart after a reversal
        self._observed_at = -math.inf  # stamp of the last observation of the belief

    @property
    def state(self) -> SupervisorState:
        return self._state

    @property
    def n_nodes(self) -> int:
        """Nodes of the path being repeated (0 when none is loaded)."""
        return self._n_nodes

    @property
    def candidates(self) -> tuple[Candidate | None, Candidate | None]:
        """The best and second candidate of the start localization."""
        return self._best, self._second

    @property
    def belief(self) -> NodeBelief | None:
        """The belief over the nodes (None before a localization with place scores)."""
        return self._belief

    @property
    def belief_config(self) -> BeliefConfig:
        """The filter's options for this variant."""
        return self.config.dense.belief if self.variant == "dense" else self.config.sparse.belief

    def _dense_nodes(self, nodes: int, metres: float) -> int:
        """At least ``nodes``, and at least ``metres`` of the taught path (dense only)."""
        if self.variant != "dense" or not self._spacing_m > 0:
            return nodes
        return max(nodes, round(metres / self._spacing_m))

    @property
    def _tolerance(self) -> int:
        d = self.config.dense
        if self.variant == "dense":
            return self._dense_nodes(d.double_check_tolerance_nodes, d.double_check_tolerance_m)
        return self.config.sparse.double_check_tolerance_nodes

    def _check_window(self, expected: int) -> tuple[int, int]:
        """The nodes a double check accepts, as (centre, radius): ``expected`` ± the tolerance,
        and for a dense playback that never stops (``dense.playback`` ``"rate"`` or ``"auto"``
        with ``min_rate`` > 0, a boat's) also every node back to where its N nodes were counted
        from.

        Such a playback runs on, at least at ``min_rate``, ahead of a robot that lags it — a
        heavy boat gathering speed for seconds after its start (it cannot pause while it
        lags). A fresh look that puts the robot between the start and the played-back node
        says the start was right and the robot is behind; only a place ahead of the playback
        by more than the tolerance, or behind its start, speaks against the start. A playback
        that may stop waits for a robot that lags (a ground robot's), and a sparse repeat
        advances node by node on arrival: both keep the symmetric window (thesis 5.3).

        >>> sup = Supervisor("sparse")
        >>> sup._check_window(20)
        (20, 1)
        """
        tol, d = self._tolerance, self.config.dense
        if self.variant != "dense" or d.playback == "pause" or not d.min_rate > 0.0:
            return expected, tol
        lo, hi = min(self._check_from, expected) - tol, expected + tol
        centre = (lo + hi + 1) // 2
        return centre, max(centre - lo, hi - centre)

    @staticmethod
    def _window_text(expected: int, centre: int, radius: int) -> str:
        lo, hi = centre - radius, centre + radius
        return f"expected node {expected} (nodes {max(lo, 0)}–{hi} accepted)"

    @property
    def taught_motion(self) -> tuple[FloatArray, FloatArray]:
        """The repeated path's node stamps (N,) and recorded commands (N×6), read once by
        :meth:`start_repeat` (empty before)."""
        return self._stamps, self._commands

    @property
    def attempt(self) -> int:
        """0 while following the best candidate, 1 after a recovery to the second."""
        return self._attempt

    @property
    def recovery(self) -> Sequence[NodeRecord]:
        """What was recorded since the localized start (the way back for a recovery)."""
        return tuple(self._recovery)

    @property
    def drive(self) -> Drive:
        if self._state is S.TEACHING:
            return Drive.TEACH
        if self._state in (S.REPEATING, S.PAUSED):
            return Drive.DENSE if self.variant == "dense" else Drive.SPARSE
        if self._state is S.REVERSING:
            return Drive.REVERSE
        return Drive.STOP

    def _check_stamp(self, stamp: float, *, new_run: bool = False) -> None:
        """Stamps must be finite and must not go back within a run; a new run (start_teach,
        start_repeat, reset) may restart the clock."""
        if not math.isfinite(stamp):
            raise FrameError(f"stamp must be finite, got {stamp}")
        if not new_run and stamp < self._last_stamp:
            raise FrameError(f"stamp {stamp} is before the previous one, {self._last_stamp}")
        self._last_stamp = stamp

    def _fire(self, stamp: float, trigger: Trigger, reason: str, node: int | None = None) -> Event:
        target = next_state(self._state, trigger)
        if target is None:
            raise StateError(f"{trigger.value} is not allowed in state {self._state.name}")
        event = Event(stamp, trigger, self._state, target, reason, node)
        self._state = target
        self.log.append(event)
        self._step_events.append(event)
        return event

    def _take_events(self) -> tuple[Event, ...]:
        events = tuple(self._step_events)
        self._step_events.clear()
        return events

    def note(self, stamp: float, trigger: Trigger, reason: str, node: int | None = None) -> Event:
        """Log a note (a trigger with ``is_note``) without changing state; returns the event."""
        if not trigger.is_note:
            raise InputError(f"{trigger.value} is a transition, not a note")
        event = self._fire(stamp, trigger, reason, node)
        self._step_events.clear()
        return event

    def reset(self, stamp: float, reason: str = "reset") -> tuple[Event, ...]:
        """Back to IDLE from any state (stop everything, forget the run)."""
        self._check_stamp(stamp, new_run=True)
        self._fire(stamp, Trigger.RESET, reason)
        self._clear_run()
        return self._take_events()

    # -- teach (thesis 5.1) --------------------------------------------------------------------
    def start_teach(self, stamp: float) -> tuple[Event, ...]:
        """Begin recording a path: sparse or dense per ``variant``."""
        self._check_stamp(stamp, new_run=True)
        self._fire(stamp, Trigger.START_TEACH, f"{self.variant} teach")
        self._clear_run()
        self._rule = (
            SparseNodeRule(self.config.sparse) if self.variant == "sparse" else DenseNodeRule()
        )
        return self._take_events()

    @property
    def teach_reference(self) -> View | None:
        """Sparse teach: the last node's view, to home the current frame to before
        :meth:`teach` (None: no homing needed — dense, or before node 0)."""
        if self._state is not S.TEACHING or self._rule is None:
            return None
        return self._rule.reference

    def teach(
        self,
        stamp: float,
        view: View,
        command_twist: FloatArray | Sequence[float],
        homing: HomingResult | None = None,
    ) -> TeachStep:
        """One teach frame: ``view`` with the command sent at ``stamp`` and, in sparse, the homing
        result from ``view`` to :attr:`teach_reference`. Returns the node to store, if any."""
        if self._state is not S.TEACHING or self._rule is None:
            raise StateError(f"teach() needs state TEACHING, not {self._state.name}")
        self._check_stamp(stamp)
        decision = self._rule.update(view, stamp, np.asarray(command_twist, np.float64), homing)
        if self.variant == "sparse" and (decision.store is not None or decision.skipped):
            trigger = Trigger.NODE_STORED if decision.store is not None else Trigger.NODE_SKIPPED
            node = self._rule.n_stored - 1 if decision.store is not None else None
            self._fire(stamp, trigger, decision.reason, node)
        return TeachStep(decision.store, self._state, self._take_events(), self._rule.n_stored)

    def stop_teach(self, stamp: float) -> TeachStep:
        """End teaching; sparse may return a final node (the last good frame) to store."""
        if self._state is not S.TEACHING or self._rule is None:
            raise StateError(f"stop_teach() needs state TEACHING, not {self._state.name}")
        self._check_stamp(stamp)
        decision = self._rule.finish()
        n = self._rule.n_stored
        if decision.store is not None:
            self._fire(stamp, Trigger.NODE_STORED, decision.reason, n - 1)
        self._fire(stamp, Trigger.STOP_TEACH, f"{n} nodes taught")
        self._rule = None
        return TeachStep(decision.store, self._state, self._take_events(), n)

    def set_surge_lead(self, seconds: float) -> None:
        """Take the dense feed-forward's forward speed ``seconds`` ahead on the taught path
        (0 beyond its end): vx_ff = v_rec(σ + L·r)·r at playback time σ and rate r (the
        recorded speed the playback reaches L seconds from now), the yaw rate and the rest
        unchanged.

        For a robot whose speed responds much slower than its arbiter's model — a boat
        commanded through ``cmd_vel`` only, with more mass or less drag than configured — the
        recorded speed then changes L early, as much as its response lags: it slows for the end
        of the path in time instead of coasting past it. The navigator sets L from the boat's
        measured surge response (``BoatControlConfig.measure_response``); 0 (the default) is the
        recorded command itself. Non-finite or negative values are 0.
        """
        self._surge_lead_s = float(seconds) if math.isfinite(seconds) and seconds > 0 else 0.0

    def _feed_forward(self, node: int, rate: float) -> FloatArray:
        """The recorded command of ``node`` × ``rate`` with its forward speed ``_surge_lead_s``
        ahead (:meth:`set_surge_lead`): L·rate of the path's time, which the playback covers in
        L seconds."""
        out = np.asarray(self._commands[node] * rate, dtype=np.float64)
        if self._surge_lead_s > 0.0 and rate > 0.0:
            when = self._stamps[node] + self._surge_lead_s * rate
            ahead = int(np.searchsorted(self._stamps, when))
            out[0] = self._commands[ahead, 0] * rate if ahead < self._n_nodes else 0.0
        return out

    # -- repeat: start and localization (thesis 5.2, 5.3) --------------------------------------
    def start_repeat(
        self, stamp: float, path: PathLike, *, localize: bool = True, start_index: int = 0
    ) -> tuple[Event, ...]:
        """Begin a repeat of ``path``: localize first (LOCALIZING), or start at ``start_index``.

        Only the stamps and recorded commands are read from ``path`` (once, here); views are
        fetched by the caller for each :class:`Target`.
        """
        self._check_stamp(stamp, new_run=True)
        n = len(path)
        if n == 0:
            raise InputError("cannot repeat a path with no nodes")
        if not 0 <= start_index < n:
            raise InputError(f"start_index {start_index} out of range for {n} nodes")
        if self._state not in (S.IDLE, S.FINISHED, S.LOST):
            raise StateError(f"start_repeat() needs IDLE, FINISHED or LOST, not {self._state.name}")
        self._clear_run()
        self._n_nodes = n
        self._stamps, self._commands = _stamps_and_commands(path, n)
        if np.any(np.diff(self._stamps) <= 0.0):
            raise InputError("the path's node stamps must increase")
        self._spacing_m = node_spacing_m(self._stamps, self._commands)
        self._loc_config = self._localization_config(self._spacing_m)
        if localize:
            self._fire(stamp, Trigger.START_LOCALIZE, f"localizing on {n} nodes")
        else:
            self._fire(stamp, Trigger.START_REPEAT, f"starting at node {start_index}", start_index)
            self._begin_forward(stamp, start_index)
        return self._take_events()

    @property
    def localization_config(self) -> LocalizationConfig:
        """How this variant reads the magnitude curve (dense: aligned over ``align_m`` of the
        repeated path's node spacing, :func:`~snapnav.core.supervisor.config.align_nodes`;
        resolved when the repeat starts, not at every frame that asks)."""
        return self._loc_config

    def localization_config_for(self, path: PathLike) -> LocalizationConfig:
        """:attr:`localization_config` for a localization on ``path``, which need not be the
        path being repeated (its own node spacing)."""
        if self.variant != "dense" or self.config.dense.align_m <= 0.0:
            return self._localization_config(0.0)
        return self._localization_config(node_spacing_m(*_stamps_and_commands(path, len(path))))

    def _localization_config(self, spacing_m: float) -> LocalizationConfig:
        if self.variant != "dense":
            return self.config.sparse.localization
        d = self.config.dense
        radius = (
            0
            if d.align == "off"
            else align_nodes(d.align_m, spacing_m, d.localization.align_radius)
        )
        if radius == d.localization.align_radius:
            return d.localization
        return dataclasses.replace(d.localization, align_radius=radius)

    def localization_request(self, stamp: float) -> LocalizationRequest | None:
        """Which nodes to home to for a localization now, or None (no localization due)."""
        cfg = self.localization_config
        if self._state is S.LOCALIZING:
            return LocalizationRequest(0, self._n_nodes, cfg, "start")
        if self._state is S.DOUBLE_CHECK and self._dc_since is not None:
            if stamp - self._dc_since < self.config.double_check_settle_s:
                return None
            expected = self._current_node()
            include = self._check_nodes(expected)
            w = self.config.double_check_window_nodes
            if w is None:
                return LocalizationRequest(0, self._n_nodes, cfg, "double check", expected, include)
            lo, hi = max(0, expected - w), min(self._n_nodes, expected + w + 1)
            return LocalizationRequest(lo, hi, cfg, "double check", expected, include)
        return None

    def _check_nodes(self, expected: int) -> tuple[int, ...]:
        """The nodes a double check judges: the window it accepts (:meth:`_check_window`) and ±
        the tolerance around each tracked mode of the belief (where a re-anchoring would go)."""
        tol = self._tolerance
        centre, radius = self._check_window(expected)
        nodes = {k for k in range(centre - radius, centre + radius + 1) if 0 <= k < self._n_nodes}
        prior = self._predicted(expected)
        if prior is not None:
            sep = max(self.localization_config.min_separation_nodes, 1)
            for c in prior.modes(self.belief_config.track_modes, sep):
                nodes.update(k for k in range(c - tol, c + tol + 1) if 0 <= k < self._n_nodes)
        return tuple(sorted(nodes))

    def feed_localization(self, stamp: float, result: LocalizationResult) -> SupervisorStep:
        """The localization asked for by :meth:`localization_request` (start or double check)."""
        self._check_stamp(stamp)
        if self._state is S.LOCALIZING:
            result = self._start_localized(stamp, result)
        elif self._state is S.DOUBLE_CHECK:
            result = self._double_checked(stamp, result)
        else:
            raise StateError(f"no localization expected in state {self._state.name}")
        return self._step(localization=result)

    def _start_localized(self, stamp: float, result: LocalizationResult) -> LocalizationResult:
        if result.first_index != 0 or result.raw.shape[0] != self._n_nodes:
            raise InputError(
                f"the start localization must cover all {self._n_nodes} nodes, got "
                f"{result.raw.shape[0]} from node {result.first_index}"
            )
        if not result.ok or result.best is None:
            self._fire(stamp, Trigger.LOCALIZATION_FAILED, result.reason or "localization failed")
            return result
        if result.scores is None:  # magnitudes only: thesis 5.3, one frame
            self._hand_over(stamp, result.best, result.second, "")
            return result
        # place scores: the belief from the start frames (standing still, averaged)
        bcfg = self.belief_config
        if self._start_evidence is None:
            self._start_evidence = StartEvidence(self._n_nodes, bcfg)
        self._start_evidence.add(filtered_scores(result, self.localization_config), result.filtered)
        belief = self._start_evidence.belief()
        conf = belief.confidence
        result = dataclasses.replace(result, confidence=conf, posterior=belief.p.copy())
        frames = self._start_evidence.frames
        if conf < bcfg.confident and frames < bcfg.start_max_frames:
            return result  # stay LOCALIZING: one more frame
        best, second = self._belief_candidates(belief, result)
        unsure = (
            ""
            if conf >= bcfg.confident
            else f"confidence {conf:.2f} < {bcfg.confident:.2f} after {frames} start frames"
        )
        self._hand_over(stamp, best, second, f"; confidence {conf:.2f}", unsure)
        self._belief, self._belief_node = belief, best.index
        self._start_belief = belief.copy()
        return result

    def _belief_candidates(
        self, belief: NodeBelief, result: LocalizationResult
    ) -> tuple[Candidate, Candidate | None]:
        """The best and second candidates where the belief puts them: the result's own when it
        agrees, else the raw magnitude minimum within ± radius of the belief's mode."""
        cfg = self.localization_config
        assert result.best is not None
        assert result.scores is not None
        scores = result.scores

        def at(mode: int) -> Candidate:
            lo, hi = max(0, mode - cfg.radius), min(self._n_nodes, mode + cfg.radius + 1)
            w = result.raw[lo:hi]
            k = lo + int(np.argmin(w)) if np.isfinite(w).any() else mode
            return Candidate(k, float(result.raw[k]), float(result.filtered[k]),
                             float(scores[k]))  # fmt: skip

        r = self.belief_config.confidence_radius
        sep = max(cfg.min_separation_nodes, 1)
        modes = belief.modes(2, sep)
        best = result.best if abs(result.best.index - modes[0]) <= r else at(modes[0])
        second = result.second
        if second is None or abs(second.index - best.index) < sep:
            second = at(modes[1]) if len(modes) > 1 else None
        return best, second

    def _hand_over(
        self,
        stamp: float,
        best: Candidate,
        second: Candidate | None,
        extra: str,
        unsure: str = "",
    ) -> None:
        self._best, self._second = best, second
        text = (
            f"; second candidate node {second.index} (m={second.filtered:.3f})"
            if second is not None
            else "; no second candidate"
        )
        self._fire(
            stamp, Trigger.LOCALIZED,
            f"best node {best.index} (filtered m={best.filtered:.3f}){text}{extra}", best.index,
        )  # fmt: skip
        if unsure:
            self._fire(stamp, Trigger.LOCALIZED_UNSURE, unsure, best.index)
        self._localized = True
        self._begin_forward(stamp, best.index)

    # -- repeat: tracking the belief along the sequence ---------------------------------------
    def _predicted(self, node: int) -> NodeBelief | None:
        if self._belief is None:
            return None
        b = self._belief.copy()
        b.predict(node - self._belief_node)
        return b

    def tracking_request(self, stamp: float) -> TrackingRequest | None:
        """While repeating with a belief: the nodes to score this frame (a pure query), else
        None (also within ``track_period_s`` of the last observation). The set is the
        played-back node and ``track_offsets`` around each of the ``track_modes`` separated
        modes of the predicted belief."""
        if self._state not in (S.REPEATING, S.PAUSED) or self._belief is None:
            return None
        if stamp - self._observed_at < self.belief_config.track_period_s:
            return None
        node = self._map_node_at(stamp)
        b = self._predicted(node)
        assert b is not None
        cfg = self.belief_config
        sep = max(self.localization_config.min_separation_nodes, 1)
        nodes = {node}
        for m in b.modes(cfg.track_modes, sep):
            nodes.update(min(max(m + o, 0), self._n_nodes - 1) for o in cfg.track_offsets)
        return TrackingRequest(node, tuple(sorted(nodes)), cfg.track_shortlist)

    def observe(
        self,
        stamp: float,
        nodes: Sequence[int] | NDArray[np.intp],
        scores: Sequence[float] | NDArray[np.float64],
        magnitudes: Sequence[float] | NDArray[np.float64] | None = None,
        *,
        seen_at: int | None = None,
    ) -> None:
        """One repeat frame's place scores (and homing magnitudes) at ``nodes``
        (:meth:`tracking_request`): predict the belief by the playback's progress, update it; a
        confident belief far from the played-back node brings a pending double check forward.
        Call before :meth:`update`.

        ``seen_at``: the played-back node when the scored view was taken (the request's
        ``node``), for scores homed over the frames since: each observed node moves on by the
        playback's progress since then, node − ``seen_at`` (nodes moved off the path drop)."""
        if self._state not in (S.REPEATING, S.PAUSED) or self._belief is None:
            return
        self._check_stamp(stamp)
        self._observed_at = stamp
        node = self._map_node_at(stamp)
        self._belief.predict(node - self._belief_node)
        self._belief_node = node
        if seen_at is not None and node != seen_at:
            moved = np.asarray(nodes, dtype=np.intp) + (node - seen_at)
            on = (moved >= 0) & (moved < self._n_nodes)
            if not on.any():
                return
            nodes, scores = moved[on], np.asarray(scores, dtype=np.float64)[on]
            if magnitudes is not None:
                magnitudes = np.asarray(magnitudes, dtype=np.float64)[on]
        self._belief.update(nodes, scores, magnitudes=magnitudes)
        cfg = self.belief_config
        tol = self._tolerance
        where, conf = self._belief.map_index, self._belief.confidence
        if (
            self._state is S.REPEATING
            and self._check_index is not None
            and conf >= cfg.diverge_confidence
            and abs(where - node) > tol
            and node > self._start
        ):
            self._enter_double_check(
                stamp, node,
                f"the belief moved to node {where} (confidence {conf:.2f}), {abs(where - node)} "
                f"nodes from the played-back node {node}: stop and localize again",
            )  # fmt: skip

    def _double_checked(self, stamp: float, result: LocalizationResult) -> LocalizationResult:
        expected = self._current_node()
        centre, radius = self._check_window(expected)
        window = self._window_text(expected, centre, radius)
        prior = self._predicted(expected) if result.scores is not None else None
        if prior is None or result.scores is None:  # thesis 5.3: a fresh localization
            found = result.index
            passed = found is not None and abs(found - centre) <= radius
            detail = ""
        else:
            fs = filtered_scores(result, self.localization_config)
            first = result.first_index
            nodes = np.arange(first, first + fs.shape[0])
            post = NodeBelief(prior.posterior(nodes, fs, magnitudes=result.filtered), prior.config)
            mass = post.mass_near(centre, radius)
            bcfg = self.belief_config
            known, s_exp, s_far = recognised(result.scores, first, centre, radius, bcfg)
            passed = result.ok and mass >= bcfg.check_mass and known
            found = post.map_index if result.ok else None
            detail = (
                f"; posterior mass {mass:.2f} there (need {bcfg.check_mass:.2f}), "
                f"place score {s_exp:.2f} there (need {bcfg.check_min_score:.2f}, or "
                f"{bcfg.check_distinct_score:.2f} and {bcfg.check_distinct_ratio:g}× the "
                f"{s_far:.2f} elsewhere)"
            )
            result = dataclasses.replace(
                result, confidence=post.confidence, posterior=post.p.copy()
            )
            if passed:
                self._belief, self._belief_node = post, expected
            elif result.ok and (
                self._relocate(stamp, result, prior, post, expected, detail)
                or self._defer(stamp, result, post, expected, s_exp, s_far, detail)
            ):
                return result  # re-anchored where the robot is, or checking again later
        if passed:
            self._fire(
                stamp, Trigger.DOUBLE_CHECK_PASSED,
                f"localized at node {found}, {window}{detail}", expected,
            )  # fmt: skip
            self._check_index = None
            self._recording = False
            self._recovery = []
            self._rule = None
            self._resume_forward(stamp)
            return result
        what = f"node {found}" if found is not None else f"nothing ({result.reason})"
        why = f"double check found {what}, {window}{detail}"
        if self._attempt > 0:
            self._fire(stamp, Trigger.SECOND_FAILED, f"{why}; the second candidate failed too")
        elif self._second is None:
            self._fire(stamp, Trigger.NO_SECOND_CANDIDATE, f"{why}; no second candidate")
        elif not self._recovery:
            self._fire(stamp, Trigger.NO_SECOND_CANDIDATE, f"{why}; nothing recorded to reverse")
        else:
            self._fire(
                stamp, Trigger.DOUBLE_CHECK_FAILED,
                f"{why}; reversing {len(self._recovery)} recorded nodes to the start, then "
                f"node {self._second.index}",
            )  # fmt: skip
            self._begin_reverse(stamp)
        return result

    def _defer(
        self,
        stamp: float,
        result: LocalizationResult,
        post: NodeBelief,
        expected: int,
        s_near: float,
        s_far: float,
        detail: str,
    ) -> bool:
        """Defer an inconclusive check by another N nodes (``check_defer_max`` times a start):
        the fresh look recognises no place clearly (every score below ``check_min_score``:
        another light or season), prefers the expected place to every place well away from it
        and homed to it for real (s_near > s_far and s_near ≥ ``check_distinct_score``, with
        s_near and s_far of :func:`recognised`, if not by its ratio) and the posterior's most
        likely node lies in the window the check accepts. Such a look says nothing
        against where the robot believes it is, so the robot goes on (its way back still being
        recorded) instead of reversing on it; a later check decides. Returns False (nothing
        done) otherwise."""
        bcfg = self.belief_config
        centre, radius = self._check_window(expected)
        scores = result.scores
        weak = scores is None or not bool(np.nanmax(scores, initial=0.0) >= bcfg.check_min_score)
        preferred = s_near > s_far and s_near >= bcfg.check_distinct_score
        found = post.map_index
        if (
            self._deferred >= bcfg.check_defer_max
            or not (weak and preferred)
            or abs(found - centre) > radius
        ):
            return False
        check = min(expected + self._check_after(), self._n_nodes - 1)
        if check <= expected:
            return False
        self._deferred += 1
        self._fire(
            stamp, Trigger.DOUBLE_CHECK_DEFERRED,
            f"double check inconclusive at node {expected} (nodes {max(centre - radius, 0)}–"
            f"{centre + radius} accepted): the posterior's most "
            f"likely node is {found}, but no place scores {bcfg.check_min_score:.2f}{detail}; "
            f"checking again at node {check} ({self._deferred} of {bcfg.check_defer_max})",
            expected,
        )  # fmt: skip
        self._belief, self._belief_node = post, expected
        self._check_index, self._check_from = check, expected
        self._recording = self._attempt == 0 and self._second is not None and self._rule is not None
        self._resume_forward(stamp)
        return True

    def _relocate(
        self,
        stamp: float,
        result: LocalizationResult,
        prior: NodeBelief,
        post: NodeBelief,
        expected: int,
        detail: str,
    ) -> bool:
        """Re-anchor the playback at the posterior's node when the check found the robot
        confidently elsewhere and the belief before the check agreed (``relocate_confidence``,
        ``relocate_prior_mass``): the place was right, only the played-back node was off (a start
        localization a few decimetres along, a playback clock that ran ahead). The re-anchored
        run is a new start: its own double check after N nodes, its own way back, and the
        posterior's second mode as its second candidate. Returns False (nothing done) otherwise.
        """
        bcfg, tol = self.belief_config, self._tolerance
        found, conf = post.map_index, post.confidence
        support = prior.mass_near(found, tol)
        if conf < bcfg.relocate_confidence or support < bcfg.relocate_prior_mass:
            return False
        first, n_res = result.first_index, result.raw.shape[0]
        if not first <= found < first + n_res:
            return False
        scores = result.scores

        def candidate(k: int) -> Candidate:
            j = k - first
            score = float(scores[j]) if scores is not None else math.nan
            return Candidate(k, float(result.raw[j]), float(result.filtered[j]), score)

        if not recognised(scores, first, found, tol, bcfg)[0]:
            return False
        sep = max(self.localization_config.min_separation_nodes, 1)
        others = [m for m in post.modes(2, sep) if m != found and first <= m < first + n_res]
        self._fire(
            stamp, Trigger.RELOCALIZED,
            f"double check found node {found}, expected {expected} (± {tol}){detail}; posterior "
            f"confidence {conf:.2f} there, the belief before the check held {support:.2f}: "
            f"playing back from node {found}",
            found,
        )  # fmt: skip
        self._best = candidate(found)
        self._second = candidate(others[0]) if others else None
        self._attempt = 0
        self._belief, self._belief_node = post, found
        self._start_belief = post.copy()
        self._begin_forward(stamp, found)
        return True

    # -- repeat: the forward run ---------------------------------------------------------------
    def _begin_forward(self, stamp: float, start: int) -> None:
        self._start = self._check_from = start
        self._settled_since = None
        self._rate_at = None
        self._fail_since = None
        self._pause_since = None
        check = min(start + self._check_after(), self._n_nodes - 1)
        self._deferred = 0
        self._check_index = (
            check if (self._localized and self.config.double_check and check > start) else None
        )
        # Record the way out only while a recovery to a second candidate is still possible.
        self._recording = (
            self._check_index is not None and self._attempt == 0 and self._second is not None
        )
        self._recovery = []
        self._rule = (
            (SparseNodeRule(self.config.sparse) if self.variant == "sparse" else DenseNodeRule())
            if self._recording
            else None
        )
        if self.variant == "dense":
            times = self._stamps[start:] - self._stamps[start]
            self._playback = DensePlayback(times, float(times[-1]))
        else:
            self._follower = SparseFollower(self._n_nodes - start, make_arrival(self.config.sparse))
        self._last_node = start

    def end_run(self, stamp: float, reason: str) -> tuple[Event, ...]:
        """End a dense forward repeat where the robot stands (``end_of_path`` → FINISHED, the
        ``reason`` logged): the navigator's call when the way to the path's end stays blocked
        by an obstacle beyond it. Nothing happens in any other state or variant."""
        self._check_stamp(stamp)
        if self._state is not S.REPEATING or self._playback is None:
            return ()
        self._fire(stamp, Trigger.END_OF_PATH, reason, self._current_node())
        return self._take_events()

    def _check_after(self) -> int:
        """N, the nodes after a start (or a deferred check) at which the double check is due."""
        d = self.config.dense
        if self.variant == "dense":
            return self._dense_nodes(d.double_check_after_nodes, d.double_check_after_m)
        return self.config.sparse.double_check_after_nodes

    def _resume_forward(self, stamp: float) -> None:
        if self._playback is not None:
            self._playback.release_at_next_tick()
        if self._follower is not None:
            # the arrival that triggered the check counts: go on to the next node, or finish
            if self._follower.at_last:
                self._fire(
                    stamp, Trigger.END_OF_PATH, "arrived at the last node", self._n_nodes - 1
                )
            else:
                self._follower.advance()

    def _current_node(self) -> int:
        """The map node of the forward run's current position."""
        if self._playback is not None:
            assert self._last_node is not None
            return self._last_node
        if self._follower is not None:
            return self._start + self._follower.position
        return self._start

    def _map_node_at(self, stamp: float) -> int:
        if self._playback is not None:
            return self._start + self._playback.index(stamp)
        return self._current_node()

    # -- repeat: the way back (thesis 5.3) -----------------------------------------------------
    def _begin_reverse(self, stamp: float) -> None:
        self._recording = False
        self._rule = None
        self._fail_since = None
        self._pause_since = None
        rec = self._recovery
        if self.variant == "dense":
            end = self._dc_since if self._dc_since is not None else stamp
            sigma, t_end = reverse_times([r.stamp for r in rec], max(end, rec[-1].stamp))
            self._playback = DensePlayback(sigma, t_end)
            self._follower = None
        else:
            self._follower = SparseFollower(len(rec), make_arrival(self.config.sparse))
            self._playback = None

    def _reverse_node(self, stamp: float) -> int:
        """Index into the recovery recording of the reverse run's position."""
        m = len(self._recovery) - 1
        if self._playback is not None:
            return m - self._playback.index(stamp)
        assert self._follower is not None
        return m - self._follower.position

    def _end_reverse(self, stamp: float, why: str) -> None:
        assert self._second is not None
        self._fire(
            stamp, Trigger.REVERSE_DONE,
            f"{why}; restarting from the second candidate, node {self._second.index}",
            self._second.index,
        )  # fmt: skip
        self._attempt = 1
        self._recovery = []
        if self._start_belief is not None and self._best is not None:
            # the prior at the start again, given that the robot was not at the first candidate
            self._belief = self._start_belief.excluding(self._best.index, self._tolerance)
            self._belief_node = self._second.index
        self._begin_forward(stamp, self._second.index)

    # -- the tick ------------------------------------------------------------------------------
    def target(self, stamp: float) -> Target | None:
        """The node to home the frame at ``stamp`` to (None: no homing this tick)."""
        if self._state in (S.REPEATING, S.PAUSED):
            return Target(self._map_node_at(stamp), True)
        if self._state is S.REVERSING and self._recovery:
            k = self._reverse_node(stamp)
            return Target(k, False, self._recovery[k].view)
        return None

    @property
    def record_reference(self) -> View | None:
        """While recording the way out in sparse: the view to home the current frame to, and to
        pass to :meth:`update` as ``record_homing`` (None: not needed)."""
        if self._recording and self._rule is not None and self._state in (S.REPEATING, S.PAUSED):
            return self._rule.reference
        return None

    def update(
        self,
        stamp: float,
        homing: HomingResult | None,
        view: View | None = None,
        record_homing: HomingResult | None = None,
    ) -> SupervisorStep:
        """One tick: ``homing`` from the frame at ``stamp`` to :meth:`target` (None when there was
        no target or the frame was unusable; counts as a failed homing while moving)."""
        if self._state is S.TEACHING:
            raise StateError("update() is for repeat; use teach() while TEACHING")
        self._check_stamp(stamp)
        if self._state.moving:
            if view is not None and self._recording:
                self._pending = (stamp, view, record_homing)
            if self._homing_lost(stamp, homing):
                return self._step()
        if self._state in (S.REPEATING, S.PAUSED):
            if self.variant == "dense":
                return self._tick_dense(stamp, homing)
            return self._tick_sparse(stamp, homing)
        if self._state is S.REVERSING:
            if self.variant == "dense":
                return self._tick_dense_reverse(stamp, homing)
            return self._tick_sparse_reverse(stamp, homing)
        return self._step()

    def _homing_lost(self, stamp: float, homing: HomingResult | None) -> bool:
        if homing is not None and homing.ok:
            self._fail_since = None
            return False
        if self._fail_since is None:
            self._fail_since = stamp
        elapsed = stamp - self._fail_since
        if elapsed >= self.config.lost_after_s:
            why = "no homing" if homing is None else (homing.detail or "homing failed")
            self._fire(
                stamp, Trigger.HOMING_LOST,
                f"homing failed for {elapsed:.2f} s (≥ {self.config.lost_after_s} s): {why}",
                self._last_node,
            )  # fmt: skip
            return True
        return False

    def _tick_dense(self, stamp: float, homing: HomingResult | None) -> SupervisorStep:
        pb = self._playback
        assert pb is not None
        pb.tick(stamp)
        cfg = self.config.dense
        if cfg.playback != "pause":  # "rate", or "auto" (rate unless the Navigator says so)
            return self._tick_dense_rate(stamp, homing, pb)
        if self._state is S.PAUSED:
            held_node = self._last_node if self._last_node is not None else 0
            if has_caught_up(
                homing, cfg.resume_magnitude, self._commands[held_node],
                self.config.direction_length_m, cfg.lag_measure,
            ):  # fmt: skip
                pb.release(stamp)
                self._pause_since = None
                assert homing is not None
                self._fire(
                    stamp, Trigger.CAUGHT_UP,
                    f"lag ({cfg.lag_measure}) below {cfg.resume_magnitude:.3f}; "
                    f"magnitude {homing.magnitude:.3f}",
                    self._last_node,
                )  # fmt: skip
            elif self._pause_since is not None and stamp - self._pause_since > cfg.pause_timeout_s:
                self._fire(
                    stamp, Trigger.PAUSE_TIMEOUT,
                    f"paused for more than {cfg.pause_timeout_s} s: the robot cannot catch up",
                    self._last_node,
                )  # fmt: skip
            return self._step(held=pb.held)
        node = self._start + pb.index(stamp)
        if self._check_index is not None and node >= self._check_index:
            self._enter_double_check(stamp, self._check_index)
            return self._step()
        if pb.ended(stamp):
            return self._dense_end(stamp, homing, pb, node)
        recorded = self._commands[node]
        if is_lagging(
            homing, recorded, cfg.pause_magnitude, self.config.direction_length_m, cfg.lag_measure
        ):
            assert homing is not None
            pb.hold(stamp)
            self._pause_since = stamp
            self._fire(
                stamp, Trigger.LAGGING,
                f"lag ({cfg.lag_measure}) above {cfg.pause_magnitude:.3f}; magnitude "
                f"{homing.magnitude:.3f} in the direction of the recorded command",
                node,
            )  # fmt: skip
        return self._step(node=node, recorded=self._feed_forward(node, 1.0), held=pb.held)

    def _dense_end(
        self, stamp: float, homing: HomingResult | None, pb: DensePlayback, node: int
    ) -> SupervisorStep:
        """After the playback's end: home on the last node until settled (the magnitude below
        ``finish_magnitude`` for ``finish_hold_s``) or timed out."""
        cfg = self.config.dense
        assert pb.ended_at is not None
        near = homing is not None and homing.ok and homing.magnitude < cfg.finish_magnitude
        if not near:
            self._settled_since = None
        elif self._settled_since is None:
            self._settled_since = stamp
        if near and stamp - (self._settled_since or stamp) >= cfg.finish_hold_s:
            assert homing is not None
            held = f" for {cfg.finish_hold_s:g} s" if cfg.finish_hold_s > 0 else ""
            self._fire(
                stamp, Trigger.END_OF_PATH,
                f"settled on the last node (m={homing.magnitude:.3f}{held})", node,
            )  # fmt: skip
        elif stamp - pb.ended_at >= cfg.finish_timeout_s:
            m = homing.magnitude if homing is not None else math.inf
            self._fire(
                stamp, Trigger.END_OF_PATH,
                f"end of playback; settling timed out after {cfg.finish_timeout_s} s "
                f"(m={m:.3f})", node,
            )  # fmt: skip
        return self._step(node=node, recorded=_ZERO)

    def _tick_dense_rate(
        self, stamp: float, homing: HomingResult | None, pb: DensePlayback
    ) -> SupervisorStep:
        """Dense forward playback with a playback rate (``dense.playback = "rate"``).

        The rate follows :func:`~snapnav.core.supervisor.repeat.playback_rate` on the lag
        behind the reference measured by homing; PAUSED is the rate at zero (LAGGING when it
        gets there, CAUGHT_UP when it rises again, PAUSE_TIMEOUT if it stays too long).
        """
        cfg = self.config.dense
        node = self._start + pb.index(stamp)
        if self._state is S.REPEATING:
            if self._check_index is not None and node >= self._check_index:
                self._enter_double_check(stamp, self._check_index)
                return self._step()
            if pb.ended(stamp):
                return self._dense_end(stamp, homing, pb, node)
        raw = self._commands[node]
        lead = float(raw[0]) * pb.lead_s(stamp)
        dt = stamp - self._rate_at if self._rate_at is not None else 0.0
        self._rate_at = stamp
        rate = playback_rate(
            pb.rate, behind_m(homing, float(raw[0]), lead), float(raw[0]), dt, cfg.rate_band_m,
            cfg.rate_time_s, cfg.min_rate, cfg.max_rate, cfg.rate_change_per_s,
        )  # fmt: skip
        pb.set_rate(stamp, rate)
        stopped = rate <= 0.0
        if self._state is S.REPEATING and stopped:
            self._pause_since = stamp
            self._fire(
                stamp, Trigger.LAGGING,
                "playback rate down to 0: the robot is behind the reference by more than "
                f"{cfg.rate_band_m:.2f} m + v·{cfg.rate_time_s:g} s",
                node,
            )  # fmt: skip
        elif self._state is S.PAUSED and not stopped:
            self._pause_since = None
            self._fire(stamp, Trigger.CAUGHT_UP, f"playback rate back up to {rate:.2f}", node)
        elif (
            self._state is S.PAUSED
            and self._pause_since is not None
            and stamp - self._pause_since > cfg.pause_timeout_s
        ):
            self._fire(
                stamp, Trigger.PAUSE_TIMEOUT,
                f"playback stopped for more than {cfg.pause_timeout_s} s: the robot cannot "
                "catch up",
                node,
            )  # fmt: skip
            return self._step()
        ff = self._feed_forward(node, rate)
        return self._step(node=node, recorded=ff, held=stopped, lead_m=lead, rate=rate)

    def _enter_double_check(self, stamp: float, node: int, why: str = "") -> None:
        if self._playback is not None:
            self._playback.hold(stamp)
        self._last_node = node
        self._dc_since = stamp
        self._rate_at = None
        self._recording = False
        self._fire(
            stamp, Trigger.DOUBLE_CHECK_DUE,
            why or f"{node - self._start} nodes since the start at node {self._start}: stop and "
            "localize again",
            node,
        )  # fmt: skip

    def _tick_sparse(self, stamp: float, homing: HomingResult | None) -> SupervisorStep:
        fol = self._follower
        assert fol is not None
        node = self._start + fol.position
        m = homing.magnitude if (homing is not None and homing.ok) else math.inf
        along = self._passed(homing) if not fol.at_last else None
        if fol.arrived(stamp, m) or along is not None:
            value = fol.detector.value
            how = "stalled near the node" if getattr(fol.detector, "stalled", False) else "by"
            what = f"{how} {self.config.sparse.arrival} {value:.3f}"
            if along is not None:
                what = f"passed the node (along {along:+.3f} m)"
            self._fire(stamp, Trigger.ARRIVED, what, node)
            if self._check_index is not None and node >= self._check_index:
                self._enter_double_check(stamp, node)
                return self._step(arrival_value=value)
            if fol.at_last:
                self._fire(stamp, Trigger.END_OF_PATH, "arrived at the last node", node)
                return self._step(arrival_value=value)
            fol.advance()
            return self._step(arrival_value=value)
        return self._step(arrival_value=fol.detector.value)

    def _passes_through(self, node: int | None, from_map: bool) -> bool:
        """Whether this step drives through sparse node ``node`` with its recorded command."""
        return (
            self.config.sparse.passing == "on"
            and self.variant == "sparse"
            and self._state is S.REPEATING
            and from_map
            and node is not None
            and 0 <= node < self._n_nodes
        )

    def _passed(self, homing: HomingResult | None) -> float | None:
        """With ``sparse.passing = "on"``: the robot's position along its node (m, ≥ 0) when a
        good homing puts it past the node, else None."""
        if self.config.sparse.passing != "on" or homing is None or not homing.ok:
            return None
        along = path_error(*homing.pose_error()).along_m
        return along if math.isfinite(along) and along >= 0.0 else None

    def _tick_dense_reverse(self, stamp: float, homing: HomingResult | None) -> SupervisorStep:
        pb = self._playback
        assert pb is not None
        pb.tick(stamp)
        cfg = self.config.dense
        k = self._reverse_node(stamp)
        if pb.ended(stamp):
            assert pb.ended_at is not None
            if homing is not None and homing.ok and homing.magnitude < cfg.finish_magnitude:
                self._end_reverse(stamp, f"back at the start (m={homing.magnitude:.3f})")
                return self._step()
            if stamp - pb.ended_at >= cfg.finish_timeout_s:
                self._end_reverse(
                    stamp, f"reverse playback ended, settled {cfg.finish_timeout_s} s"
                )
                return self._step()
            return self._step(node=k, from_map=False, recorded=_ZERO)
        recorded = -self._recovery[k].command_twist
        lead = 0.0
        if pb.held:
            if has_caught_up(
                homing, cfg.resume_magnitude, recorded, self.config.direction_length_m,
                cfg.lag_measure,
            ):  # fmt: skip
                pb.release(stamp)
                self._fire(stamp, Trigger.REVERSE_RESUMED, "caught up", k)
                k = self._reverse_node(stamp)
                recorded = -self._recovery[k].command_twist
        elif is_lagging(
            homing, recorded, cfg.pause_magnitude, self.config.direction_length_m, cfg.lag_measure
        ):
            pb.hold(stamp)
            self._fire(stamp, Trigger.REVERSE_HELD, "lagging behind the reverse playback", k)
        if not pb.held:
            lead = float(recorded[0]) * pb.lead_s(stamp)
        return self._step(node=k, from_map=False, recorded=recorded, held=pb.held, lead_m=lead)

    def _tick_sparse_reverse(self, stamp: float, homing: HomingResult | None) -> SupervisorStep:
        fol = self._follower
        assert fol is not None
        k = self._reverse_node(stamp)
        m = homing.magnitude if (homing is not None and homing.ok) else math.inf
        if fol.arrived(stamp, m):
            self._fire(stamp, Trigger.ARRIVED, f"recovery node {k} reached", k)
            if fol.at_last:
                self._end_reverse(stamp, "back at the first recorded node")
                return self._step()
            fol.advance()
        return self._step(node=self._reverse_node(stamp), from_map=False)

    def commanded(
        self, stamp: float, twist_robot: FloatArray | Sequence[float]
    ) -> tuple[Event, ...]:
        """The command actually sent for the frame at ``stamp`` (the arbiter's output). While the
        way out is being recorded, it completes that frame's recovery node (thesis 5.3: the
        commands recorded are the arbiter's)."""
        pending, self._pending = self._pending, None
        if pending is None or not self._recording or self._rule is None:
            return self._take_events()
        t, view, record_homing = pending
        if t != stamp:
            raise InputError(f"commanded({stamp}) does not follow update({t})")
        twist = np.asarray(twist_robot, dtype=np.float64).reshape(6)
        decision = self._rule.update(view, stamp, twist, record_homing)
        if decision.store is not None:
            if self._recovery and decision.store.stamp <= self._recovery[-1].stamp:
                return self._take_events()
            self._recovery.append(decision.store)
            if self.variant == "sparse":
                self._fire(
                    stamp, Trigger.RECOVERY_NODE_STORED, decision.reason, len(self._recovery) - 1
                )
        return self._take_events()

    def _step(
        self,
        *,
        node: int | None = None,
        from_map: bool = True,
        recorded: FloatArray | None = None,
        held: bool = False,
        localization: LocalizationResult | None = None,
        arrival_value: float = math.nan,
        lead_m: float = 0.0,
        rate: float = 1.0,
    ) -> SupervisorStep:
        """The step for the current state; ``node`` defaults to the next target's node."""
        if node is None:
            if self._state in (S.REPEATING, S.PAUSED, S.DOUBLE_CHECK):
                node = self._current_node()
            elif self._state is S.REVERSING and self._recovery:
                node, from_map = self._reverse_node(self._last_stamp), False
            elif self._state is S.FINISHED:
                node = self._n_nodes - 1
        dense_forward = self._state in (S.REPEATING, S.PAUSED) and self.variant == "dense"
        if dense_forward and node is not None and recorded is None:
            recorded = self._commands[node]
        if self._passes_through(node, from_map):
            # sparse with passing: the node's recorded command, zero at the last node (homed on)
            recorded = self._commands[node] if node != self._n_nodes - 1 else _ZERO
        elif self.variant == "sparse":
            recorded = _ZERO
        if recorded is None or self.drive is Drive.STOP:
            recorded = _ZERO
        key = (node, from_map)
        changed = node is not None and key != self._prev_key
        self._prev_key = key
        if node is not None and from_map:
            self._last_node = node
        return SupervisorStep(
            state=self._state, drive=self.drive, node_index=node, from_map=from_map,
            recorded_twist=np.array(recorded, dtype=np.float64), node_changed=changed,
            events=self._take_events(), localization=localization, held=held,
            arrival_value=arrival_value, reference_lead_m=lead_m, playback_rate=rate,
        )  # fmt: skip
