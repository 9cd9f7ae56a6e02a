"""The supervisor's states, the triggers that move it, and the explicit transition table.

The supervisor (thesis ch. 5) is a finite state machine. Every change of state is an
:class:`Event` caused by a named :class:`Trigger` and carrying a human-readable reason; the
allowed ``(state, trigger) → state`` pairs are listed once, in :data:`TRANSITIONS`, and anything
else is a programming error (:class:`snapnav.errors.StateError`). A few triggers are *notes*:
they leave the state unchanged but are worth a line in the log (a sparse node stored, an arrival,
a rejected frame).

States:

========  =================================================================================
IDLE      nothing loaded or running; the robot must not move
TEACHING  recording a path from the operator's drive (5.1)
LOCALIZING waiting for the magnitudes to every node to pick the start node (5.3)
REPEATING following the taught path (5.2.1 sparse, 5.2.2 dense)
PAUSED    dense playback held because the robot lags behind (5.2.2)
DOUBLE_CHECK stopped after N nodes to localize again (5.3)
REVERSING driving back to the start along what was recorded since it (5.3, 7.1.2)
FINISHED  the end of the path was reached
LOST      stopped: localization, the double check or homing failed beyond recovery
========  =================================================================================
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from enum import Enum


class SupervisorState(Enum):
    """Where the supervisor is (thesis ch. 5); see the module docstring for each meaning."""

    IDLE = "idle"
    TEACHING = "teaching"
    LOCALIZING = "localizing"
    REPEATING = "repeating"
    PAUSED = "paused"
    DOUBLE_CHECK = "double_check"
    REVERSING = "reversing"
    FINISHED = "finished"
    LOST = "lost"

    @property
    def moving(self) -> bool:
        """True in the states where the robot may be commanded to move autonomously."""
        return self in (
            SupervisorState.REPEATING,
            SupervisorState.PAUSED,
            SupervisorState.REVERSING,
        )


class Trigger(Enum):
    """What caused an event. Transitions change the state; notes (``is_note``) do not."""

    START_TEACH = "start_teach"
    STOP_TEACH = "stop_teach"
    START_REPEAT = "start_repeat"
    START_LOCALIZE = "start_localize"
    LOCALIZED = "localized"
    LOCALIZATION_FAILED = "localization_failed"
    LAGGING = "lagging"
    CAUGHT_UP = "caught_up"
    DOUBLE_CHECK_DUE = "double_check_due"
    DOUBLE_CHECK_PASSED = "double_check_passed"
    DOUBLE_CHECK_FAILED = "double_check_failed"
    RELOCALIZED = "relocalized"  # the double check re-anchored the playback where the robot is
    DOUBLE_CHECK_DEFERRED = "double_check_deferred"  # a weak look, not against: check again later
    NO_SECOND_CANDIDATE = "no_second_candidate"
    SECOND_FAILED = "second_failed"
    REVERSE_DONE = "reverse_done"
    END_OF_PATH = "end_of_path"
    HOMING_LOST = "homing_lost"
    PAUSE_TIMEOUT = "pause_timeout"
    RESET = "reset"
    # notes: the state stays as it is
    NODE_STORED = "node_stored"
    NODE_SKIPPED = "node_skipped"
    ARRIVED = "arrived"
    RECOVERY_NODE_STORED = "recovery_node_stored"
    REVERSE_HELD = "reverse_held"  # dense reverse playback held by the lag test (stays REVERSING)
    REVERSE_RESUMED = "reverse_resumed"
    FRAME_REJECTED = "frame_rejected"
    CLOCK_REANCHORED = "clock_reanchored"
    DESCRIBE_FAILED = "describe_failed"
    LOCALIZED_UNSURE = "localized_unsure"  # the start handed over below the confidence wanted
    OBSTACLE_STOP = "obstacle_stop"  # the run pauses: something stands in the way
    OBSTACLE_CLEAR = "obstacle_clear"  # the way is clear again: the run resumes

    @property
    def is_note(self) -> bool:
        return self in _NOTES


_NOTES = frozenset(
    {
        Trigger.NODE_STORED,
        Trigger.NODE_SKIPPED,
        Trigger.ARRIVED,
        Trigger.RECOVERY_NODE_STORED,
        Trigger.REVERSE_HELD,
        Trigger.REVERSE_RESUMED,
        Trigger.FRAME_REJECTED,
        Trigger.CLOCK_REANCHORED,
        Trigger.DESCRIBE_FAILED,
        Trigger.LOCALIZED_UNSURE,
        Trigger.OBSTACLE_STOP,
        Trigger.OBSTACLE_CLEAR,
    }
)

S = SupervisorState
T = Trigger

#: Every allowed transition ``(state, trigger) → next state``. ``RESET`` (any state → IDLE) and the
#: notes (state unchanged) are allowed everywhere and not listed.
TRANSITIONS: Mapping[tuple[SupervisorState, Trigger], SupervisorState] = {
    (S.IDLE, T.START_TEACH): S.TEACHING,
    (S.FINISHED, T.START_TEACH): S.TEACHING,
    (S.LOST, T.START_TEACH): S.TEACHING,
    (S.TEACHING, T.STOP_TEACH): S.IDLE,
    (S.IDLE, T.START_REPEAT): S.REPEATING,
    (S.FINISHED, T.START_REPEAT): S.REPEATING,
    (S.LOST, T.START_REPEAT): S.REPEATING,
    (S.IDLE, T.START_LOCALIZE): S.LOCALIZING,
    (S.FINISHED, T.START_LOCALIZE): S.LOCALIZING,
    (S.LOST, T.START_LOCALIZE): S.LOCALIZING,
    (S.LOCALIZING, T.LOCALIZED): S.REPEATING,
    (S.LOCALIZING, T.LOCALIZATION_FAILED): S.LOST,
    (S.REPEATING, T.LAGGING): S.PAUSED,
    (S.PAUSED, T.CAUGHT_UP): S.REPEATING,
    (S.PAUSED, T.PAUSE_TIMEOUT): S.LOST,
    (S.REPEATING, T.DOUBLE_CHECK_DUE): S.DOUBLE_CHECK,
    (S.DOUBLE_CHECK, T.DOUBLE_CHECK_PASSED): S.REPEATING,
    (S.DOUBLE_CHECK, T.DOUBLE_CHECK_FAILED): S.REVERSING,
    (S.DOUBLE_CHECK, T.RELOCALIZED): S.REPEATING,
    (S.DOUBLE_CHECK, T.DOUBLE_CHECK_DEFERRED): S.REPEATING,
    (S.DOUBLE_CHECK, T.NO_SECOND_CANDIDATE): S.LOST,
    (S.DOUBLE_CHECK, T.SECOND_FAILED): S.LOST,
    (S.REVERSING, T.REVERSE_DONE): S.REPEATING,
    (S.REPEATING, T.END_OF_PATH): S.FINISHED,
    (S.REPEATING, T.HOMING_LOST): S.LOST,
    (S.PAUSED, T.HOMING_LOST): S.LOST,
    (S.REVERSING, T.HOMING_LOST): S.LOST,
}


def next_state(state: SupervisorState, trigger: Trigger) -> SupervisorState | None:
    """The state after ``trigger`` in ``state``, or None if the pair is not allowed."""
    if trigger is Trigger.RESET:
        return SupervisorState.IDLE
    if trigger.is_note:
        return state
    return TRANSITIONS.get((state, trigger))


@dataclass(frozen=True)
class Event:
    """One entry of the supervisor's log: a transition (``source != target`` or a listed pair) or
    a note (``trigger.is_note``), with the stamp, the node concerned and the reason."""

    stamp: float
    trigger: Trigger
    source: SupervisorState
    target: SupervisorState
    reason: str
    node_index: int | None = None

    @property
    def is_transition(self) -> bool:
        return not self.trigger.is_note

    def __str__(self) -> str:
        node = "" if self.node_index is None else f" @node {self.node_index}"
        if self.is_transition:
            return (
                f"t={self.stamp:.3f} {self.source.name} → {self.target.name} "
                f"[{self.trigger.value}]{node}: {self.reason}"
            )
        return f"t={self.stamp:.3f} {self.source.name} [{self.trigger.value}]{node}: {self.reason}"


class EventLog:
    """The last ``maxlen`` events, oldest first (bounded: a long run does not grow memory)."""

    def __init__(self, maxlen: int) -> None:
        self._events: deque[Event] = deque(maxlen=maxlen)

    def append(self, event: Event) -> None:
        self._events.append(event)

    def __len__(self) -> int:
        return len(self._events)

    def __iter__(self) -> Iterator[Event]:
        return iter(self._events)

    def last(self, n: int = 1) -> tuple[Event, ...]:
        """The ``n`` most recent events, oldest first."""
        return tuple(self._events)[-n:] if n > 0 else ()

    def clear(self) -> None:
        self._events.clear()


class Drive(Enum):
    """How the arbiter should treat this tick (mirrors ``snapnav.core.arbiter.ArbiterMode`` by name,
    without importing it: the supervisor does not depend on the arbiter)."""

    TEACH = "teach"  # pass the operator's command through
    SPARSE = "sparse"  # home to the target node (thesis 6.1)
    DENSE = "dense"  # recorded command as feed-forward plus homing (thesis 6.2)
    REVERSE = "reverse"  # drive back along the recovery recording (thesis 5.3)
    STOP = "stop"  # command zero
