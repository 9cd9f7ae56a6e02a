"""The belief over the nodes on a path whose appearance repeats (scripted place scores, no
homing): one frame picks the wrong repetition, the sequence of frames along the playback finds
the right one within a few nodes, the double check weighs the expected node by the belief, and
the confidence says when one frame cannot tell."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray

from snapnav.core.localize import (
    BeliefConfig,
    LocalizationResult,
    NodeBelief,
    StartEvidence,
    localize_places,
)
from snapnav.core.localize.belief import magnitude_penalty
from snapnav.core.supervisor import (
    DenseConfig,
    Supervisor,
    SupervisorConfig,
    SupervisorState,
    TrackingRequest,
    Trigger,
)
from snapnav.errors import ConfigError
from synthetic_world import homing_ok, scripted_path, tiny_view

S = SupervisorState
N = 120


def scores_at(
    t: int, alias_shift: int = 0, alias_until: int = -1, alias_gain: float = 1.06
) -> NDArray[np.float64]:
    """Place scores (N,) of a frame taken at node ``t``: a peak at t and, while t is before
    ``alias_until``, a look-alike peak ``alias_shift`` nodes on, ``alias_gain`` × higher."""
    i = np.arange(N, dtype=np.float64)
    s = 0.02 + 0.6 * np.exp(-(((i - t) / 3.0) ** 2))
    if t < alias_until:
        s = s + alias_gain * 0.6 * np.exp(-(((i - t - alias_shift) / 3.0) ** 2))
    return s


def located(s: NDArray[np.float64], sup: Supervisor, first: int = 0) -> LocalizationResult:
    """A localization result as the navigator makes it; the magnitude grows 2.5 cm per node from
    each place that scores (a dense path) and says nothing about which place is right."""
    i = np.arange(s.shape[0])
    left, right = np.r_[-1.0, s[:-1]], np.r_[s[1:], -1.0]
    places = np.flatnonzero((s > 0.3) & (s >= left) & (s >= right))  # the peaks
    dist = np.abs(i[:, None] - places[None, :]).min(axis=1) if places.size else np.full(i.size, 99)
    mags = np.minimum(0.05 + 0.025 * dist, 1.0)
    return localize_places(mags, s, sup.localization_config, first_index=first)


def drive(
    sup: Supervisor, stamp: float, true_of: dict[str, int], scores: object, stop_at: set[S]
) -> float:
    """Tick the repeat at 10 Hz with the belief fed the scores at the true node (the start's
    true node plus the playback's progress) until the state is in ``stop_at``."""
    fn = scores  # callable t -> scores
    for _ in range(400):
        stamp += 0.1
        if sup.state in stop_at:
            return stamp
        req = sup.tracking_request(stamp)
        if req is not None:
            t = true_of["start"] + (req.node - true_of["played_from"])
            s = fn(t)  # type: ignore[operator]
            sup.observe(stamp, list(req.nodes), [float(s[i]) for i in req.nodes])
        sup.update(stamp, homing_ok(0.05), tiny_view(stamp=stamp))
        sup.commanded(stamp, np.zeros(6))
    raise AssertionError(f"never reached {stop_at}; state {sup.state}")


def test_one_frame_picks_the_repetition_but_the_sequence_finds_the_place() -> None:
    t0, shift, until = 10, 40, 14  # nodes 0..13 and 40..53 look alike; then they differ

    def scene(t: int) -> NDArray[np.float64]:
        return scores_at(t, shift, until)

    single = located(scene(t0), Supervisor("dense"))
    assert single.best is not None
    assert single.best.index == t0 + shift

    sup = Supervisor("dense")
    sup.start_repeat(0.0, scripted_path(N), localize=True)
    stamp = 0.0
    while sup.state is S.LOCALIZING:  # standing still: the bounded start
        step = sup.feed_localization(stamp, located(scene(t0), sup))
        stamp += 0.1
    assert step.localization is not None
    assert step.localization.confidence < 0.6
    triggers = [e.trigger for e in step.events]
    assert Trigger.LOCALIZED in triggers
    assert Trigger.LOCALIZED_UNSURE in triggers
    start = sup.candidates[0]
    assert start is not None
    assert start.index == t0 + shift
    assert sup.belief is not None
    assert sup.belief.mass_near(t0, 10) > 0.3

    stamp = drive(sup, stamp, {"start": t0, "played_from": start.index}, scene, {S.DOUBLE_CHECK})
    check = next(e for e in reversed(list(sup.log)) if e.trigger is Trigger.DOUBLE_CHECK_DUE)
    assert check.node_index is not None
    driven = check.node_index - start.index
    assert driven <= 10  # brought forward: the scheduled check was 20 nodes on
    assert "belief moved" in check.reason
    assert sup.belief is not None
    assert abs(sup.belief.map_index - (t0 + driven)) <= 2
    assert sup.belief.confidence > 0.8  # motion disambiguated the look-alikes

    # the double check (a full-path localization) agrees with the belief: the playback is
    # re-anchored where the robot is, no way back to the start and no second candidate
    stamp += 0.5
    req = sup.localization_request(stamp)
    assert req is not None
    step = sup.feed_localization(stamp, located(scene(t0 + driven), sup))
    assert sup.state is S.REPEATING
    assert step.events[-1].trigger is Trigger.RELOCALIZED
    assert step.events[-1].node_index is not None
    assert abs(step.events[-1].node_index - (t0 + driven)) <= 2
    target = sup.target(stamp + 0.1)
    assert target is not None
    assert abs(target.index - (t0 + driven)) <= 3
    assert sup.attempt == 0


def test_a_double_check_against_the_belief_still_reverses() -> None:
    """The fresh look confidently elsewhere while the belief before it held nothing there: not
    a re-anchoring (the sequence does not support it) but the thesis's way back."""
    sup = Supervisor("dense")
    sup.start_repeat(0.0, scripted_path(N), localize=True)
    sup.feed_localization(0.0, located(scores_at(0), sup))
    assert sup.state is S.REPEATING
    stamp = drive(sup, 0.0, {"start": 0, "played_from": 0}, scores_at, {S.DOUBLE_CHECK})
    stamp += 0.5
    step = sup.feed_localization(stamp, located(scores_at(90), sup))  # a frame from node 90
    triggers = [e.trigger for e in step.events]
    assert Trigger.RELOCALIZED not in triggers
    assert sup.state is S.REVERSING, [e.reason for e in step.events]


def test_double_check_with_the_prior_passes_where_the_single_frame_argmin_is_wrong() -> None:
    sup = Supervisor("dense")
    sup.start_repeat(0.0, scripted_path(N), localize=True)
    step = sup.feed_localization(0.0, located(scores_at(0), sup))
    assert sup.state is S.REPEATING  # one unique place: confident on the first frame
    assert step.localization is not None
    assert step.localization.confidence >= BeliefConfig().confident

    stamp = drive(sup, 0.0, {"start": 0, "played_from": 0}, scores_at, {S.DOUBLE_CHECK})
    expected = list(sup.log)[-1].node_index
    assert expected == 20
    stamp += 0.5
    # at the check the frame looks a little more like node 56 than like node 20 (a repetition)
    frame = scores_at(20, alias_shift=36, alias_until=21, alias_gain=1.05)
    single = located(frame, sup)
    assert single.best is not None
    assert single.best.index == 56
    step = sup.feed_localization(stamp, single)
    assert sup.state is S.REPEATING, [e.reason for e in step.events]
    assert step.events[-1].trigger is Trigger.DOUBLE_CHECK_PASSED


def test_double_check_fails_when_the_expected_place_is_not_recognised() -> None:
    sup = Supervisor("dense")
    sup.start_repeat(0.0, scripted_path(N), localize=True)
    sup.feed_localization(0.0, located(scores_at(0, 60, 99, 0.98), sup))
    stamp = 0.0
    while sup.state is S.LOCALIZING:
        stamp += 0.1
        sup.feed_localization(stamp, located(scores_at(0, 60, 99, 0.98), sup))
    first = sup.candidates[0]
    assert first is not None
    # the repeat sees both look-alikes all the way: the belief stays split, no early check
    stamp = drive(
        sup, stamp, {"start": 0, "played_from": first.index},
        lambda t: scores_at(t, 60, 99, 0.98), {S.DOUBLE_CHECK},
    )  # fmt: skip
    stamp += 0.5
    nothing = np.full(N, 0.03)  # the robot is somewhere the path never went
    sup.feed_localization(stamp, located(nothing, sup))
    assert sup.state is S.REVERSING
    assert "place score" in list(sup.log)[-1].reason


def dim(t: int, look_alike: float = 0.0) -> NDArray[np.float64]:
    """Place scores in another light: every homing weaker, the right place peaks at 0.08 (below
    ``check_min_score``), optionally a look-alike 60 nodes on peaking at ``look_alike``."""
    i = np.arange(N, dtype=np.float64)
    s = 0.01 + 0.07 * np.exp(-(((i - t) / 3.0) ** 2))
    return s + look_alike * np.exp(-(((i - t - 60) / 3.0) ** 2))


def test_double_check_recognises_the_place_in_another_light() -> None:
    """Scores below ``check_min_score`` still recognise the place when the fresh look prefers
    it to everything far away (``check_distinct_ratio``); a look-alike scoring nearly as high
    does not let such a check pass."""
    for look_alike, passes in ((0.0, True), (0.07, False)):
        sup = Supervisor("dense")
        sup.start_repeat(0.0, scripted_path(N), localize=True)
        sup.feed_localization(0.0, located(scores_at(0), sup))
        stamp = drive(sup, 0.0, {"start": 0, "played_from": 0}, scores_at, {S.DOUBLE_CHECK})
        expected = list(sup.log)[-1].node_index
        assert expected is not None
        step = sup.feed_localization(stamp + 0.5, located(dim(expected, look_alike), sup))
        reasons = [e.reason for e in step.events]
        if passes:
            assert step.events[-1].trigger is Trigger.DOUBLE_CHECK_PASSED, reasons
            assert sup.state is S.REPEATING
        else:
            assert Trigger.DOUBLE_CHECK_PASSED not in [e.trigger for e in step.events], reasons
            assert "place score 0.08" in reasons[-1]


def test_confidence_is_low_for_look_alikes_and_high_for_one_place() -> None:
    cfg = BeliefConfig()
    alike = StartEvidence(N, cfg)
    alike.add(scores_at(10, 40, 99, 1.0))
    unique = StartEvidence(N, cfg)
    unique.add(scores_at(10))
    assert alike.belief().confidence < 0.55
    assert unique.belief().confidence > 0.65


def test_the_belief_follows_the_progress_and_never_loses_a_node() -> None:
    b = NodeBelief.uniform(N, BeliefConfig())
    b.update(np.arange(N), scores_at(30))
    b.predict(7)
    assert abs(b.map_index - 37) <= 1
    assert float(b.p.min()) > 0.0  # the uniform jump keeps every node possible
    assert abs(float(b.p.sum()) - 1.0) < 1e-12


@pytest.mark.parametrize("bad", [0, -1, 2.5, True, "3"])
def test_track_homings_per_frame_must_be_a_positive_integer(bad: object) -> None:
    with pytest.raises(ConfigError, match="track_homings_per_frame"):
        BeliefConfig(track_homings_per_frame=bad)  # type: ignore[arg-type]


def _observe_late(seen_at: bool, delay: int = 5) -> list[tuple[int, int]]:
    """Repeat from node 10 at 10 Hz; each observation's scores are of the view taken when it was
    requested (the true node is then the played-back one) but reach the supervisor ``delay``
    frames later, as the navigator's spread homings do. (belief's best node, played-back node)
    at each frame that observes."""
    sup = Supervisor("dense")
    sup.start_repeat(0.0, scripted_path(N), localize=True)
    stamp = 0.0
    while sup.state is S.LOCALIZING:
        sup.feed_localization(stamp, located(scores_at(10), sup))
        stamp += 0.1
    pending: list[tuple[int, TrackingRequest]] = []
    out: list[tuple[int, int]] = []
    for k in range(40):
        stamp += 0.1
        req = sup.tracking_request(stamp)
        if req is not None and not pending:
            pending.append((k + delay, req))
        best = None
        if pending and pending[0][0] == k:
            _, r = pending.pop()
            s = scores_at(r.node)
            sup.observe(stamp, list(r.nodes), [float(s[i]) for i in r.nodes],
                        seen_at=r.node if seen_at else None)  # fmt: skip
            assert sup.belief is not None
            best = sup.belief.map_index
        step = sup.update(stamp, homing_ok(0.05), tiny_view(stamp=stamp))
        if best is not None:
            assert step.node_index is not None
            out.append((best, step.node_index))
        sup.commanded(stamp, np.zeros(6))
    return out


def test_scores_homed_over_later_frames_are_moved_on_by_the_progress_since_their_view() -> None:
    """The navigator homes one observation's nodes over several frames from the view of the first
    (``Navigator._track_step``); the supervisor moves them on by the playback's progress since
    (``seen_at``), so the belief is where the robot is now, not where it was."""
    late = _observe_late(seen_at=True)
    naive = _observe_late(seen_at=False)
    assert len(late) >= 2
    assert all(abs(best - played) <= 1 for best, played in late[:2]), late
    # without seen_at the belief lags the robot by the progress since the view
    assert any(played - best >= 2 for best, played in naive[:2]), naive


@settings(max_examples=200, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.integers(0, 40),
            st.one_of(st.floats(0.0, 2.0), st.just(math.nan), st.just(math.inf)),
        ),
        min_size=1,
        max_size=30,
    ),
    st.integers(0, 5),
)
def test_magnitude_penalty_is_its_definition(obs: list[tuple[int, float]], radius: int) -> None:
    """½((m_i − m̲_i)/σ)² with m̲_i the smallest finite magnitude observed within ± radius nodes
    of node i (repeated nodes included), 0 where m_i is not finite: the vectorised sliding
    minimum against the definition written out."""
    nodes = np.array([n for n, _ in obs])
    mags = np.array([m for _, m in obs])
    sigma = 0.1
    want = np.zeros(len(obs))
    for k, (n, m) in enumerate(obs):
        if math.isfinite(m):
            near = [v for j, v in obs if abs(j - n) <= radius and math.isfinite(v)]
            want[k] = 0.5 * ((m - min(near)) / sigma) ** 2
    np.testing.assert_allclose(magnitude_penalty(nodes, mags, radius, sigma), want, atol=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_a_weakly_recognised_start_outranks_the_nodes_it_could_not_be_homed_to(seed: int) -> None:
    """Under another light the right place scores only 0.02–0.05 and its magnitudes scatter
    (the office at +1.5 EV, turned 20°: measured), every other node's homing fails (s = 0,
    m = +∞). Three start frames must put the belief's mode at that place: the magnitude term
    sharpens a place but may not rank a recognised node below a failed one (with it unbounded
    the mode fell 100–430 nodes away, where nothing had been homed)."""
    rng = np.random.default_rng(seed)
    n, cfg = 440, BeliefConfig()
    ev = StartEvidence(n, cfg)
    for _ in range(3):
        s = np.zeros(n)
        m = np.full(n, math.inf)
        s[0:14] = rng.uniform(0.02, 0.05, 14)
        m[0:14] = rng.uniform(0.25, 1.3, 14)
        ev.add(s, m)
    belief = ev.belief()
    assert belief.map_index <= cfg.confidence_radius + 13
    far = max(belief.mass_near(k, cfg.confidence_radius) for k in range(40, n))
    assert belief.confidence > far


def weakly_located(t: int, sup: Supervisor, place: int | None = None) -> LocalizationResult:
    """A look under another light from node ``t``: every place scores 0.05 and the place a
    little more (0.056 at its peak: below ``check_min_score``, and not the distinct 1.25× of the
    best elsewhere), the magnitudes grow from the place ``place`` (default: the true node)."""
    s = 0.05 + 0.01 * scores_at(t)
    i = np.arange(N)
    mags = np.minimum(0.05 + 0.025 * np.abs(i - (t if place is None else place)), 1.0)
    return localize_places(mags, s, sup.localization_config)


@pytest.mark.parametrize("defer_max", [0, 2])
def test_a_weak_look_that_agrees_defers_the_double_check(defer_max: int) -> None:
    """Another light: every place score is low, so no check passes on the score, but the look
    says nothing against the expected place either. The check is deferred by another N nodes
    (``double_check_deferred``) ``check_defer_max`` times, then fails as before (reverses)."""
    from snapnav.core.supervisor import DenseConfig, SupervisorConfig

    belief = BeliefConfig(check_defer_max=defer_max)
    sup = Supervisor("dense", SupervisorConfig(dense=DenseConfig(belief=belief)))
    sup.start_repeat(0.0, scripted_path(N), localize=True)
    stamp = 0.0
    while sup.state is S.LOCALIZING:
        sup.feed_localization(stamp, located(scores_at(0), sup))
        stamp += 0.1
    deferred = []
    for _ in range(defer_max + 1):
        stamp = drive(sup, stamp, {"start": 0, "played_from": 0}, scores_at, {S.DOUBLE_CHECK})
        node = list(sup.log)[-1].node_index
        assert node is not None
        stamp += 0.5
        step = sup.feed_localization(stamp, weakly_located(node, sup))
        triggers = [e.trigger for e in step.events]
        if Trigger.DOUBLE_CHECK_DEFERRED not in triggers:
            break
        assert sup.state is S.REPEATING
        deferred.append(node)
    assert len(deferred) == defer_max
    assert all(b - a >= 10 for a, b in itertools.pairwise(deferred))
    assert sup.state is S.REVERSING  # the bound reached: the thesis's way back


def test_a_weak_look_elsewhere_is_not_deferred() -> None:
    """A weak look whose posterior puts the robot far from the expected node fails at once."""
    sup = Supervisor("dense")
    sup.start_repeat(0.0, scripted_path(N), localize=True)
    sup.feed_localization(0.0, located(scores_at(0), sup))
    stamp = drive(sup, 0.0, {"start": 0, "played_from": 0}, scores_at, {S.DOUBLE_CHECK})
    stamp += 0.5
    step = sup.feed_localization(stamp, weakly_located(90, sup))
    assert Trigger.DOUBLE_CHECK_DEFERRED not in [e.trigger for e in step.events]
    assert sup.state is S.REVERSING


def _lagging_check(config: SupervisorConfig, seen_at: int) -> tuple[list[Trigger], list[str]]:
    """Start confidently at node 0, let the robot make a tenth of the playback's progress, and
    feed the double check (due 20 nodes on) a look from node ``seen_at``."""
    sup = Supervisor("dense", config)
    sup.start_repeat(0.0, scripted_path(N), localize=True)
    sup.feed_localization(0.0, located(scores_at(0), sup))
    assert sup.state is S.REPEATING

    def lagging(t: int) -> NDArray[np.float64]:
        return scores_at(t // 10)

    stamp = drive(sup, 0.0, {"start": 0, "played_from": 0}, lagging, {S.DOUBLE_CHECK})
    assert list(sup.log)[-1].node_index == 20
    step = sup.feed_localization(stamp + 0.5, located(scores_at(seen_at), sup))
    return [e.trigger for e in step.events], [e.reason for e in step.events]


#: A boat's dense playback: the rate bounded below, so it never stops to wait (the Navigator's).
NEVER_STOPS = SupervisorConfig(dense=DenseConfig(min_rate=0.3))


@pytest.mark.parametrize(("seen_at", "passes"), [(2, True), (0, True), (45, False)])
def test_a_boat_behind_its_playback_passes_the_double_check(seen_at: int, passes: bool) -> None:
    """A playback that never stops runs on the taught clock ahead of a heavy boat gathering
    speed. At the check (20 nodes played back) the boat has made 2: a look that puts it between
    its start and the played-back node confirms the start; one well ahead of the playback does
    not."""
    triggers, reasons = _lagging_check(NEVER_STOPS, seen_at)
    if passes:
        assert triggers[-1] is Trigger.DOUBLE_CHECK_PASSED, reasons
        assert "nodes 0–30 accepted" in reasons[-1]
    else:
        assert Trigger.DOUBLE_CHECK_PASSED not in triggers, reasons


def test_a_playback_that_may_stop_keeps_the_symmetric_double_check() -> None:
    """A ground robot's playback waits for a robot that lags (min_rate 0): the thesis's ± the
    tolerance around the played-back node, so the same look 18 nodes behind does not pass."""
    triggers, reasons = _lagging_check(SupervisorConfig(), 2)
    assert Trigger.DOUBLE_CHECK_PASSED not in triggers, reasons
    assert "nodes 10–30 accepted" in reasons[-1], reasons
