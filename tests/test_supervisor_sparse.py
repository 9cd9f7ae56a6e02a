"""Sparse repeat (thesis 5.2.1): arrival by threshold and by flattening (Vardy), end of path."""

from __future__ import annotations

import math

import pytest

from snapnav.core.supervisor import (
    Drive,
    FlatteningArrival,
    SparseConfig,
    Supervisor,
    SupervisorConfig,
    SupervisorState,
    ThresholdArrival,
    Trigger,
)
from snapnav.errors import ConfigError
from synthetic_world import homing_fail, homing_ok, scripted_path


def start(n: int = 4, **sparse: object) -> Supervisor:
    cfg = SupervisorConfig(sparse=SparseConfig(**sparse))  # type: ignore[arg-type]
    sup = Supervisor("sparse", cfg)
    sup.start_repeat(0.0, scripted_path(n, 1.0, variant="sparse"), localize=False)
    return sup


def run(sup: Supervisor, magnitudes: list[float], t0: float = 0.1) -> list[int | None]:
    """Feed one magnitude per 0.1 s frame; the node homed to next after each."""
    out = []
    for k, m in enumerate(magnitudes):
        t = t0 + 0.1 * k
        target = sup.target(t)
        assert target is not None
        assert target.from_map
        h = homing_ok(m) if math.isfinite(m) else homing_fail()
        out.append(sup.update(t, h).node_index)
    return out


def test_threshold_arrival_moves_to_the_next_node() -> None:
    sup = start(arrival="threshold", arrival_magnitude=0.08)
    assert run(sup, [0.3, 0.2, 0.1, 0.07, 0.3]) == [0, 0, 0, 1, 1]
    assert sup.log.last(1)[0].trigger is Trigger.ARRIVED
    assert sup.drive is Drive.SPARSE


def test_flattening_arrival_needs_the_filtered_slope_to_flatten() -> None:
    sup = start(arrival="flattening", flatten_rate=0.08)
    # the sum of magnitudes grows by m·dt; its filtered derivative, (0.1 + 2·0.07 + 0.05)/4 at
    # the fifth frame, falls below 0.08 one frame after the magnitude itself does
    nodes = run(sup, [0.3, 0.2, 0.1, 0.07, 0.05, 0.3])
    assert nodes == [0, 0, 0, 0, 1, 1]


def test_a_single_small_magnitude_fools_the_threshold_but_not_the_flattening() -> None:
    noisy = [0.3, 0.3, 0.05, 0.3, 0.3, 0.3]
    assert run(start(arrival="threshold", arrival_magnitude=0.08), noisy)[2] == 1
    assert run(start(arrival="flattening", flatten_rate=0.08), noisy) == [0] * 6


def test_a_failed_homing_is_never_an_arrival() -> None:
    for method in ("threshold", "flattening"):
        sup = start(arrival=method)
        assert run(sup, [math.inf] * 8) == [0] * 8


def test_arrival_at_the_last_node_finishes() -> None:
    sup = start(n=2, arrival="threshold")
    run(sup, [0.05])
    step = sup.update(0.5, homing_ok(0.05))
    assert step.state is SupervisorState.FINISHED
    assert [e.trigger for e in step.events] == [Trigger.ARRIVED, Trigger.END_OF_PATH]
    assert step.node_index == 1
    assert step.drive is Drive.STOP


def test_sparse_sends_no_feed_forward() -> None:
    sup = start()
    step = sup.update(0.1, homing_ok(0.3))
    assert not step.recorded_twist.any()


def test_homing_lost_in_sparse() -> None:
    sup = Supervisor("sparse", SupervisorConfig(lost_after_s=0.3))
    sup.start_repeat(0.0, scripted_path(3, 1.0), localize=False)
    states = [sup.update(0.1 * k, homing_fail()).state for k in range(1, 6)]
    assert states[-1] is SupervisorState.LOST


def test_detectors_directly() -> None:
    th = ThresholdArrival(0.1)
    assert not th.update(0.0, math.inf)
    assert th.update(0.1, 0.05)
    fl = FlatteningArrival(0.1)
    # uneven frame times: the derivative is per second, so it is a magnitude
    samples = [(0.0, 1.0), (0.1, 0.05), (0.3, 0.05), (0.35, 0.05)]
    assert [fl.update(t, m) for t, m in samples] == [False, False, False, True]
    assert fl.value == pytest.approx(0.05)


def test_arrival_must_lie_below_node_creation() -> None:
    from snapnav.errors import ConfigError

    with pytest.raises(ConfigError, match="reachable"):
        SparseConfig(new_node_magnitude=0.1, arrival_magnitude=0.2)


def test_with_passing_a_node_the_robot_is_past_counts_as_reached() -> None:
    """``sparse.passing = "on"`` (a boat's default): past the node (its snapshot behind the
    robot) is an arrival, however large the magnitude; the node's recorded command is sent as
    the feed-forward, and zero at the last node, which only the arrival rules reach."""
    sup = start(n=3, passing="on")
    ahead, behind = homing_ok(0.4, (0.4, 0, 0, 0, 0, 0)), homing_ok(0.4, (-0.05, 0, 0, 0, 0, 0))
    step = sup.update(0.1, ahead)
    assert step.node_index == 0
    assert step.recorded_twist[0] == pytest.approx(0.3)
    step = sup.update(0.2, behind)
    assert step.node_index == 1
    assert "passed the node" in step.events[0].reason
    assert sup.update(0.3, behind).node_index == 2
    for k in range(4, 12):  # the last node: past it is not the end …
        step = sup.update(0.1 * k, behind)
    assert step.state is SupervisorState.REPEATING
    assert not step.recorded_twist.any()
    for k in range(12, 20):  # … converging on it is
        step = sup.update(0.1 * k, homing_ok(0.01, (0.01, 0, 0, 0, 0, 0)))
    assert step.state is SupervisorState.FINISHED


def test_without_passing_a_node_behind_is_not_reached() -> None:
    sup = start(n=3, passing="off", stall_s=None)
    behind = homing_ok(0.4, (-0.4, 0, 0, 0, 0, 0))
    assert [sup.update(0.1 * k, behind).node_index for k in range(1, 8)] == [0] * 7
    with pytest.raises(ConfigError, match="passing"):
        SparseConfig(passing="sometimes")  # type: ignore[arg-type]
