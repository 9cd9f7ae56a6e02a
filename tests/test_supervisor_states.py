"""The transition table itself: every listed transition is reachable and exercised; others raise."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from snapnav.core.homing.result import HomingResult
from snapnav.core.localize import localize_magnitudes
from snapnav.core.supervisor import (
    TRANSITIONS,
    DenseConfig,
    Drive,
    Event,
    EventLog,
    Supervisor,
    SupervisorConfig,
    SupervisorState,
    Trigger,
    next_state,
)
from snapnav.errors import StateError
from synthetic_world import homing_fail, homing_ok, scripted_path, tiny_view

S = SupervisorState
N = 60


def curve(best: int, second: int | None) -> np.ndarray:
    i = np.arange(N)
    c = 1.5 - 1.3 * np.exp(-(((i - best) / 3.0) ** 2))
    if second is not None:
        c = np.minimum(c, 1.5 - 1.2 * np.exp(-(((i - second) / 3.0) ** 2)))
    return c


def new(**kw: object) -> Supervisor:
    dense = DenseConfig(
        double_check_after_nodes=5, double_check_after_m=0, pause_timeout_s=0.5,
        finish_timeout_s=0.2, playback="pause",
    )  # fmt: skip
    cfg = SupervisorConfig(dense=dense, double_check_settle_s=0.0, lost_after_s=0.3, **kw)  # type: ignore[arg-type]
    return Supervisor("dense", cfg)


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self, dt: float = 0.1) -> float:
        self.t += dt
        return self.t


def run(sup: Supervisor, clock: Clock, homing: Callable[[], HomingResult], until: S) -> None:
    for _ in range(400):
        if sup.state is until:
            return
        t = clock()
        step = sup.update(t, homing(), tiny_view(n=12))
        sup.commanded(t, step.recorded_twist if step.drive is not Drive.STOP else np.zeros(6))
    raise AssertionError(f"stuck in {sup.state}")


def good() -> HomingResult:
    return homing_ok(0.01)


def localized(sup: Supervisor, clock: Clock, best: int, second: int | None) -> None:
    sup.start_repeat(clock(), scripted_path(N), localize=True)
    sup.feed_localization(
        clock(), localize_magnitudes(curve(best, second), sup.localization_config)
    )


def double_check(sup: Supervisor, clock: Clock, found: int) -> None:
    run(sup, clock, good, S.DOUBLE_CHECK)
    t = clock()
    req = sup.localization_request(t)
    assert req is not None
    sup.feed_localization(t, localize_magnitudes(curve(found, None), req.config))


def scenario_teach_and_restarts(sup: Supervisor, clock: Clock) -> None:
    sup.start_teach(clock())
    sup.teach(clock(), tiny_view(), np.zeros(6))
    sup.stop_teach(clock())
    sup.start_repeat(clock(), scripted_path(N), localize=False, start_index=N - 3)
    run(sup, clock, good, S.FINISHED)
    sup.start_teach(clock())
    sup.stop_teach(clock())
    sup.start_repeat(clock(), scripted_path(N), localize=False, start_index=N - 3)
    run(sup, clock, good, S.FINISHED)
    sup.start_repeat(clock(), scripted_path(N), localize=False, start_index=N - 3)
    run(sup, clock, homing_fail, S.LOST)  # REPEATING → LOST (homing lost)
    sup.start_teach(clock())
    sup.stop_teach(clock())
    sup.start_repeat(clock(), scripted_path(N), localize=False)
    run(sup, clock, homing_fail, S.LOST)
    sup.start_repeat(clock(), scripted_path(N), localize=False)  # LOST → REPEATING
    run(sup, clock, homing_fail, S.LOST)
    sup.start_repeat(clock(), scripted_path(N), localize=True)  # LOST → LOCALIZING
    sup.feed_localization(clock(), localize_magnitudes(np.full(N, math.inf)))  # → LOST
    sup.reset(clock())
    sup.start_repeat(clock(), scripted_path(N), localize=False, start_index=N - 2)
    run(sup, clock, good, S.FINISHED)
    sup.start_repeat(clock(), scripted_path(N), localize=True)  # FINISHED → LOCALIZING
    sup.reset(clock())


def scenario_pause(sup: Supervisor, clock: Clock) -> None:
    sup.start_repeat(clock(), scripted_path(N), localize=False)
    run(sup, clock, lambda: homing_ok(0.5), S.PAUSED)
    run(sup, clock, good, S.REPEATING)
    run(sup, clock, lambda: homing_ok(0.5), S.PAUSED)
    run(sup, clock, lambda: homing_ok(0.5), S.LOST)  # pause timeout
    sup.start_repeat(clock(), scripted_path(N), localize=False)
    run(sup, clock, lambda: homing_ok(0.5), S.PAUSED)
    run(sup, clock, homing_fail, S.LOST)  # PAUSED → LOST (homing lost)


def scenario_recovery(sup: Supervisor, clock: Clock) -> None:
    localized(sup, clock, 30, 10)
    double_check(sup, clock, 35)  # passes
    run(sup, clock, good, S.FINISHED)
    localized(sup, clock, 30, 10)
    double_check(sup, clock, 50)  # fails → REVERSING
    run(sup, clock, good, S.REPEATING)  # REVERSE_DONE
    double_check(sup, clock, 50)  # the second fails too → LOST
    localized(sup, clock, 30, None)
    double_check(sup, clock, 50)  # no second candidate → LOST
    sup.reset(clock())
    localized(sup, clock, 30, 10)
    double_check(sup, clock, 50)
    run(sup, clock, homing_fail, S.LOST)  # REVERSING → LOST (homing lost)


def scenario_relocalized(sup: Supervisor, clock: Clock) -> None:
    """Place scores with a look-alike at the start: the belief finds the place on the way and
    the double check re-anchors the playback there (DOUBLE_CHECK → RELOCALIZED → REPEATING)."""
    from test_supervisor_belief import N, drive, located, scores_at

    sup.start_repeat(clock(), scripted_path(N), localize=True)
    while sup.state is S.LOCALIZING:
        sup.feed_localization(clock(), located(scores_at(10, 40, 14), sup))
    start = sup.candidates[0]
    assert start is not None
    t = drive(sup, clock(), {"start": 10, "played_from": start.index},
              lambda k: scores_at(k, 40, 14), {S.DOUBLE_CHECK})  # fmt: skip
    node = list(sup.log)[-1].node_index
    assert node is not None
    sup.feed_localization(t + 0.5, located(scores_at(10 + node - start.index, 40, 14), sup))
    assert sup.state is S.REPEATING


def scenario_deferred(sup: Supervisor, clock: Clock) -> None:
    """A weak look under another light that agrees with the expected place: the double check
    is deferred (DOUBLE_CHECK → DOUBLE_CHECK_DEFERRED → REPEATING)."""
    from test_supervisor_belief import N, drive, located, scores_at, weakly_located

    sup.start_repeat(clock(), scripted_path(N), localize=True)
    while sup.state is S.LOCALIZING:
        sup.feed_localization(clock(), located(scores_at(0), sup))
    t = drive(sup, clock(), {"start": 0, "played_from": 0}, scores_at, {S.DOUBLE_CHECK})
    node = list(sup.log)[-1].node_index
    assert node is not None
    sup.feed_localization(t + 0.5, weakly_located(node, sup))
    assert sup.state is S.REPEATING


def test_every_listed_transition_is_exercised() -> None:
    seen: set[tuple[S, Trigger]] = set()
    scenarios = (scenario_teach_and_restarts, scenario_pause, scenario_recovery)
    for scenario in (*scenarios, scenario_relocalized, scenario_deferred):
        sup = new(event_log_size=10_000)
        scenario(sup, Clock())
        for e in sup.log:
            if e.is_transition and e.trigger is not Trigger.RESET:
                assert TRANSITIONS[(e.source, e.trigger)] is e.target
                seen.add((e.source, e.trigger))
    missing = set(TRANSITIONS) - seen
    assert not missing, (
        f"transitions never exercised: {sorted((s.name, t.name) for s, t in missing)}"
    )


def test_pairs_not_in_the_table_raise_state_error() -> None:
    sup = new()
    with pytest.raises(StateError):
        sup.stop_teach(0.0)
    with pytest.raises(StateError):
        sup.feed_localization(0.1, localize_magnitudes([0.1]))  # IDLE expects no localization
    assert next_state(S.IDLE, Trigger.LAGGING) is None
    assert next_state(S.LOST, Trigger.RESET) is S.IDLE
    assert next_state(S.REPEATING, Trigger.ARRIVED) is S.REPEATING  # a note


def test_update_while_teaching_and_repeat_while_repeating_raise() -> None:
    sup = new()
    sup.start_teach(0.0)
    with pytest.raises(StateError):
        sup.update(0.1, good())
    sup.stop_teach(0.2)
    sup.start_repeat(0.3, scripted_path(5), localize=False)
    with pytest.raises(StateError):
        sup.start_repeat(0.4, scripted_path(5), localize=False)
    with pytest.raises(StateError):
        sup.start_teach(0.5)


def test_terminal_states_leave_only_by_a_new_start_or_reset() -> None:
    for state in (S.FINISHED, S.LOST):
        outgoing = {t for (s, t) in TRANSITIONS if s is state}
        assert outgoing == {Trigger.START_TEACH, Trigger.START_REPEAT, Trigger.START_LOCALIZE}


def test_every_state_is_reachable_from_idle() -> None:
    reached, frontier = {S.IDLE}, [S.IDLE]
    while frontier:
        s = frontier.pop()
        for (src, _), dst in TRANSITIONS.items():
            if src is s and dst not in reached:
                reached.add(dst)
                frontier.append(dst)
    assert reached == set(S)


def test_stopped_states_drive_stop_and_moving_states_drive() -> None:
    sup = new()
    assert sup.drive is Drive.STOP
    sup.start_teach(0.0)
    assert sup.drive is Drive.TEACH
    sup.stop_teach(0.1)
    sup.start_repeat(0.2, scripted_path(5), localize=True)
    assert sup.drive is Drive.STOP  # localizing: stand still
    assert not S.LOCALIZING.moving
    assert S.REVERSING.moving


def test_event_log_is_bounded_and_events_print() -> None:
    log = EventLog(3)
    for k in range(5):
        log.append(Event(float(k), Trigger.ARRIVED, S.REPEATING, S.REPEATING, f"n{k}", k))
    assert [e.reason for e in log] == ["n2", "n3", "n4"]
    assert "ARRIVED".lower() in str(log.last()[0]).lower()
    t = Event(1.0, Trigger.LAGGING, S.REPEATING, S.PAUSED, "behind", 4)
    assert str(t) == "t=1.000 REPEATING → PAUSED [lagging] @node 4: behind"


def test_supervisor_log_is_bounded_by_config() -> None:
    sup = new(event_log_size=4)
    for k in range(5):
        sup.start_teach(2.0 * k)
        sup.stop_teach(2.0 * k + 1)
    assert len(sup.log) == 4


def test_end_run_finishes_a_dense_repeat_and_nothing_else() -> None:
    """``end_run`` (the navigator's call when an obstacle beyond the path's end never clears):
    FINISHED from a dense forward repeat, with its reason; a no-op when idle or finished."""
    sup, clock = new(), Clock()
    assert sup.end_run(clock(), "blocked") == ()  # IDLE: nothing
    sup.start_repeat(clock(), scripted_path(N), localize=False)
    run(sup, clock, good, S.REPEATING)
    events = sup.end_run(clock(), "held 10 s for an obstacle beyond the path's end")
    assert [e.trigger for e in events] == [Trigger.END_OF_PATH]
    assert sup.state is S.FINISHED
    assert "beyond the path's end" in events[0].reason
    assert sup.end_run(clock(), "again") == ()  # FINISHED: nothing
