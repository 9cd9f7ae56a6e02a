"""Localization at the start, the double check and the reverse recovery (thesis 5.3, 7.1.2)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from snapnav.core.localize import LocalizationResult, localize_magnitudes
from snapnav.core.supervisor import (
    DenseConfig,
    Drive,
    SparseConfig,
    Supervisor,
    SupervisorConfig,
    SupervisorState,
    Trigger,
)
from snapnav.errors import InputError, StateError
from synthetic_world import homing_ok, scripted_path, tiny_view

N = 100


def two_walls(best: int, second: int | None, n: int = N, width: float = 4.0) -> np.ndarray:
    """A magnitude curve with a valley at ``best`` and, optionally, a shallower one at ``second``
    (thesis 7.1.2: two identical walls)."""
    i = np.arange(n)
    curve = 1.5 - 1.3 * np.exp(-(((i - best) / width) ** 2))
    if second is not None:
        curve = np.minimum(curve, 1.5 - 1.2 * np.exp(-(((i - second) / width) ** 2)))
    return curve


def localize(sup: Supervisor, t: float, curve: np.ndarray) -> LocalizationResult:
    req = sup.localization_request(t)
    assert req is not None
    return localize_magnitudes(curve[req.first : req.stop], req.config, first_index=req.first)


def dense_sup(**kw: object) -> Supervisor:
    cfg = SupervisorConfig(
        dense=DenseConfig(
            double_check_after_nodes=20, double_check_tolerance_nodes=3, double_check_tolerance_m=0
        ),
        double_check_settle_s=0.3,
        **kw,  # type: ignore[arg-type]
    )
    return Supervisor("dense", cfg)


class Driver:
    """Runs dense ticks at 10 Hz, feeding back a distinct command per frame."""

    def __init__(self, sup: Supervisor, t: float) -> None:
        self.sup, self.t, self.k = sup, t, 0
        self.sent: list[tuple[object, np.ndarray]] = []  # (view, command) recorded on the way out

    def tick(self, m: float = 0.01) -> tuple[object, object]:
        self.t += 0.1
        self.k += 1
        target = self.sup.target(self.t)
        view = tiny_view(seed=1000 + self.k)
        step = self.sup.update(self.t, homing_ok(m), view)
        cmd = np.array([0.3, 0.0, 0.0, 0.0, 0.0, 0.01 * self.k])
        out = cmd if step.drive is not Drive.STOP else np.zeros(6)
        recording_before = len(self.sup.recovery)
        self.sup.commanded(self.t, out)
        if len(self.sup.recovery) > recording_before:
            self.sent.append((view, cmd))
        return target, step

    def until(self, state: SupervisorState, limit: int = 500, m: float = 0.01) -> None:
        for _ in range(limit):
            if self.sup.state is state:
                return
            self.tick(m)
        raise AssertionError(f"never reached {state}, stuck in {self.sup.state}")


def start_localized(sup: Supervisor, best: int, second: int | None) -> Driver:
    sup.start_repeat(0.0, scripted_path(N), localize=True)
    assert sup.state is SupervisorState.LOCALIZING
    step = sup.feed_localization(0.0, localize(sup, 0.0, two_walls(best, second)))
    assert step.localization is not None
    return Driver(sup, 0.0)


def test_localization_starts_the_repeat_at_the_best_node() -> None:
    sup = dense_sup()
    sup.start_repeat(0.0, scripted_path(N), localize=True)
    assert sup.target(0.0) is None  # nothing to home to while localizing
    assert sup.update(0.0, None).drive is Drive.STOP
    req = sup.localization_request(0.0)
    assert req is not None
    assert (req.first, req.stop, req.purpose) == (0, N, "start")
    step = sup.feed_localization(0.05, localize(sup, 0.05, two_walls(60, 10)))
    assert step.state is SupervisorState.REPEATING
    assert step.events[0].trigger is Trigger.LOCALIZED
    assert step.node_index == 60
    best, second = sup.candidates
    assert best is not None
    assert second is not None
    assert (best.index, second.index) == (60, 10)


def test_localization_failure_is_lost() -> None:
    sup = dense_sup()
    sup.start_repeat(0.0, scripted_path(N), localize=True)
    step = sup.feed_localization(0.1, localize_magnitudes(np.full(N, math.inf)))
    assert step.state is SupervisorState.LOST
    assert step.events[0].trigger is Trigger.LOCALIZATION_FAILED


def test_a_partial_start_localization_is_rejected() -> None:
    sup = dense_sup()
    sup.start_repeat(0.0, scripted_path(N), localize=True)
    with pytest.raises(InputError, match="cover all"):
        sup.feed_localization(0.1, localize_magnitudes([0.1, 0.2], first_index=5))


def test_double_check_after_n_nodes_accepts_the_expected_place() -> None:
    sup = dense_sup()
    d = start_localized(sup, 60, 10)
    d.until(SupervisorState.DOUBLE_CHECK)
    assert sup.log.last()[0].node_index == 80  # 20 nodes after the start at 60
    _, step = d.tick()
    assert step.drive is Drive.STOP
    assert not step.recorded_twist.any()
    assert sup.localization_request(d.t) is None  # still settling (0.3 s)
    d.t += 0.3
    req = sup.localization_request(d.t)
    assert req is not None
    assert req.purpose == "double check"
    assert req.expected_index == 80
    step = sup.feed_localization(d.t, localize(sup, d.t, two_walls(81, None)))
    assert step.state is SupervisorState.REPEATING
    assert step.events[0].trigger is Trigger.DOUBLE_CHECK_PASSED
    assert sup.recovery == ()  # the way back is no longer needed
    # playback resumes from node 80 (the clock was held during the check)
    target, _ = d.tick()
    assert target is not None
    assert target.index in (80, 81)  # type: ignore[attr-defined]


@pytest.mark.parametrize(("found", "state"), [(+40, "repeating"), (-40, "repeating"),
                                               (+80, "reversing")])  # fmt: skip
def test_dense_double_check_counts_metres_on_a_path_with_close_nodes(
    found: int, state: str
) -> None:
    """A 30 Hz camera taught at 0.2 m/s: a node every 6.7 mm. The check comes 0.6 m after the
    start (90 nodes, not 20) and accepts a localization within 0.3 m (45 nodes, not 10)."""
    sup = Supervisor("dense", SupervisorConfig(double_check_settle_s=0.3))
    n = 400
    sup.start_repeat(0.0, scripted_path(n, dt=1 / 30, command=(0.2, 0, 0, 0, 0, 0)), localize=True)
    sup.feed_localization(0.0, localize(sup, 0.0, two_walls(60, 300, n=n)))
    d = Driver(sup, 0.0)
    d.until(SupervisorState.DOUBLE_CHECK)
    expected = sup.log.last()[0].node_index
    assert expected == 150  # 60 + 0.6 m / 6.7 mm
    d.t += 0.4
    res = localize(sup, d.t, two_walls(expected + found, None, n=n))
    assert sup.feed_localization(d.t, res).state is SupervisorState(state)


def test_double_check_rejecting_reverses_the_recording_then_restarts_from_the_second() -> None:
    sup = dense_sup()
    d = start_localized(sup, 60, 10)
    d.until(SupervisorState.DOUBLE_CHECK)
    recorded = list(sup.recovery)
    assert len(recorded) == len(d.sent) >= 19
    for rec, (view, cmd) in zip(recorded, d.sent, strict=True):
        assert rec.view is view
        np.testing.assert_allclose(rec.command_twist, cmd)  # the arbiter's commands, fed back
    d.t += 0.4
    # the double check finds the robot near node 30 (really in front of the other wall)
    step = sup.feed_localization(d.t, localize(sup, d.t, two_walls(30, 80)))
    assert step.state is SupervisorState.REVERSING
    assert step.events[0].trigger is Trigger.DOUBLE_CHECK_FAILED
    assert step.drive is Drive.REVERSE
    # reverse playback: the recorded views from last to first, each with its command negated
    replay: list[tuple[object, np.ndarray]] = []
    while sup.state is SupervisorState.REVERSING:
        d.t += 0.1
        target = sup.target(d.t)
        s = sup.update(d.t, homing_ok(0.01))
        if target is not None and s.state is SupervisorState.REVERSING and s.recorded_twist.any():
            assert not target.from_map
            replay.append((target.view, s.recorded_twist))
        sup.commanded(d.t, -s.recorded_twist)
        assert d.t < 100.0
    views = [v for v, _ in replay]
    assert views[0] is recorded[-1].view
    assert views[-1] is recorded[0].view
    dedup = [v for i, v in enumerate(views) if i == 0 or v is not views[i - 1]]
    assert dedup == [r.view for r in reversed(recorded)]
    by_view = {id(r.view): r.command_twist for r in recorded}
    for v, twist in replay:
        np.testing.assert_allclose(twist, -by_view[id(v)])
    # back at the start: restart from the second candidate of the first localization
    assert sup.state is SupervisorState.REPEATING
    assert sup.log.last()[0].trigger is Trigger.REVERSE_DONE
    assert sup.attempt == 1
    target = sup.target(d.t + 0.01)
    assert target is not None
    assert target.index == 10


def test_lost_when_the_second_candidate_fails_the_double_check_too() -> None:
    sup = dense_sup()
    d = start_localized(sup, 60, 10)
    d.until(SupervisorState.DOUBLE_CHECK)
    d.t += 0.4
    sup.feed_localization(d.t, localize(sup, d.t, two_walls(30, 80)))
    d.until(SupervisorState.REPEATING)
    assert sup.attempt == 1
    d.until(SupervisorState.DOUBLE_CHECK)
    assert sup.log.last()[0].node_index == 30
    assert sup.recovery == ()  # no third candidate: nothing recorded
    d.t += 0.4
    step = sup.feed_localization(d.t, localize(sup, d.t, two_walls(70, None)))
    assert step.state is SupervisorState.LOST
    assert step.events[0].trigger is Trigger.SECOND_FAILED
    assert "second candidate failed too" in step.events[0].reason
    assert step.drive is Drive.STOP


def test_the_second_candidate_passing_its_double_check_goes_on_to_finish() -> None:
    sup = dense_sup()
    d = start_localized(sup, 60, 10)
    d.until(SupervisorState.DOUBLE_CHECK)
    d.t += 0.4
    sup.feed_localization(d.t, localize(sup, d.t, two_walls(30, 80)))
    d.until(SupervisorState.REPEATING)
    d.until(SupervisorState.DOUBLE_CHECK)
    d.t += 0.4
    sup.feed_localization(d.t, localize(sup, d.t, two_walls(30, None)))
    d.until(SupervisorState.FINISHED)
    assert sup.log.last()[0].trigger is Trigger.END_OF_PATH


def test_no_second_candidate_means_lost_when_the_double_check_fails() -> None:
    sup = dense_sup()
    d = start_localized(sup, 60, None)
    assert sup.candidates[1] is None
    d.until(SupervisorState.DOUBLE_CHECK)
    assert sup.recovery == ()  # no recovery possible: nothing recorded
    d.t += 0.4
    step = sup.feed_localization(d.t, localize(sup, d.t, two_walls(20, None)))
    assert step.state is SupervisorState.LOST
    assert step.events[0].trigger is Trigger.NO_SECOND_CANDIDATE


def test_double_check_window_limits_the_nodes_compared() -> None:
    sup = dense_sup(double_check_window_nodes=5)
    d = start_localized(sup, 60, 10)
    d.until(SupervisorState.DOUBLE_CHECK)
    d.t += 0.4
    req = sup.localization_request(d.t)
    assert req is not None
    assert (req.first, req.stop) == (75, 86)
    # the best within the window is at its edge: too far from the expected node
    res = localize(sup, d.t, two_walls(30, 90))
    assert res.index == 85
    assert sup.feed_localization(d.t, res).state is SupervisorState.REVERSING


def test_no_double_check_without_localization_or_when_disabled() -> None:
    sup = dense_sup()
    sup.start_repeat(0.0, scripted_path(N), localize=False, start_index=60)
    d = Driver(sup, 0.0)
    d.until(SupervisorState.FINISHED)
    assert all(e.trigger is not Trigger.DOUBLE_CHECK_DUE for e in sup.log)
    sup2 = dense_sup(double_check=False)
    d2 = start_localized(sup2, 60, 10)
    d2.until(SupervisorState.FINISHED)
    assert all(e.trigger is not Trigger.DOUBLE_CHECK_DUE for e in sup2.log)


def test_feed_localization_outside_a_localization_is_a_state_error() -> None:
    sup = dense_sup()
    sup.start_repeat(0.0, scripted_path(N), localize=False)
    with pytest.raises(StateError):
        sup.feed_localization(0.1, localize_magnitudes(np.ones(N)))


# -- sparse ---------------------------------------------------------------------------------------


def test_sparse_recovery_records_with_the_teach_rule_and_homes_back_node_by_node() -> None:
    cfg = SupervisorConfig(
        sparse=SparseConfig(
            arrival="threshold",
            arrival_magnitude=0.08,
            new_node_magnitude=0.3,
            double_check_after_nodes=2,
        ),
        double_check_settle_s=0.0,
    )
    sup = Supervisor("sparse", cfg)
    n = 14
    sup.start_repeat(0.0, scripted_path(n, 1.0, variant="sparse"), localize=True)
    sup.feed_localization(0.0, localize(sup, 0.0, two_walls(8, 2, n, 1.5)))
    assert sup.target(0.1).index == 8  # type: ignore[union-attr]
    t = 0.0
    # drive: magnitude to the current node falls 0.3 → 0.05; magnitude to the last recovery node
    # rises 0.1 → 0.4, so one recovery node is stored per map node
    outward = [0.3, 0.2, 0.1, 0.05]
    away = [0.1, 0.2, 0.35, 0.4]
    stored_views = []
    while sup.state is SupervisorState.REPEATING:
        for m, a in zip(outward, away, strict=True):
            t += 0.1
            view = tiny_view(seed=int(t * 10))
            ref = sup.record_reference
            extra = homing_ok(a) if ref is not None else None
            step = sup.update(t, homing_ok(m), view, extra)
            before = len(sup.recovery)
            sup.commanded(
                t, np.zeros(6) if step.drive is Drive.STOP else np.array([0.2, 0, 0, 0, 0, 0])
            )
            if len(sup.recovery) > before:
                stored_views.append(view)
            if sup.state is not SupervisorState.REPEATING:
                break
    assert sup.state is SupervisorState.DOUBLE_CHECK
    assert sup.log.last()[0].node_index == 10
    assert [r.view for r in sup.recovery] == stored_views
    assert len(stored_views) >= 3
    assert any(e.trigger is Trigger.RECOVERY_NODE_STORED for e in sup.log)
    step = sup.feed_localization(t, localize(sup, t, two_walls(3, None, n, 1.5)))
    assert step.state is SupervisorState.REVERSING
    targets = []
    while sup.state is SupervisorState.REVERSING:
        t += 0.1
        target = sup.target(t)
        assert target is not None
        targets.append(target.view)
        sup.update(t, homing_ok(0.05))  # arrives at every recovery node in one frame
        assert t < 50
    assert targets == list(reversed(stored_views))
    assert sup.state is SupervisorState.REPEATING
    assert sup.target(t + 0.1).index == 2  # type: ignore[union-attr]
