"""Supervisor teach (thesis 5.1): sparse node creation and its failure rule, dense every frame."""

from __future__ import annotations

import numpy as np
import pytest

from snapnav.core.supervisor import (
    SparseConfig,
    Supervisor,
    SupervisorConfig,
    SupervisorState,
    Trigger,
)
from snapnav.errors import FrameError, InputError, StateError
from synthetic_world import homing_fail, homing_ok, tiny_view

CMD = np.array([0.2, 0, 0, 0, 0, 0.1])


def sparse_sup(**kw: float) -> Supervisor:
    return Supervisor("sparse", SupervisorConfig(sparse=SparseConfig(**kw)))  # type: ignore[arg-type]


def test_start_and_stop_teach_are_transitions() -> None:
    sup = Supervisor("dense")
    events = sup.start_teach(0.0)
    assert sup.state is SupervisorState.TEACHING
    assert [(e.source, e.trigger, e.target) for e in events] == [
        (SupervisorState.IDLE, Trigger.START_TEACH, SupervisorState.TEACHING)
    ]
    step = sup.stop_teach(1.0)
    assert step.state is SupervisorState.IDLE
    assert step.events[-1].trigger is Trigger.STOP_TEACH


def test_dense_teach_stores_every_frame_with_command_and_stamp() -> None:
    sup = Supervisor("dense")
    sup.start_teach(0.0)
    assert sup.teach_reference is None  # dense needs no homing
    stored = []
    for k in range(5):
        step = sup.teach(0.1 * k, tiny_view(seed=k), CMD * k)
        assert step.store is not None
        stored.append(step.store)
    assert [s.stamp for s in stored] == pytest.approx([0.0, 0.1, 0.2, 0.3, 0.4])
    np.testing.assert_allclose(stored[3].command_twist, CMD * 3)
    assert sup.stop_teach(0.5).n_nodes == 5


def test_sparse_first_frame_is_node_zero_and_becomes_the_reference() -> None:
    sup = sparse_sup()
    sup.start_teach(0.0)
    assert sup.teach_reference is None
    v0 = tiny_view(seed=0)
    step = sup.teach(0.0, v0, CMD)
    assert step.store is not None
    assert step.store.view is v0
    assert sup.teach_reference is v0
    assert step.events[0].trigger is Trigger.NODE_STORED


def test_sparse_new_node_when_magnitude_exceeds_threshold() -> None:
    sup = sparse_sup(new_node_magnitude=0.3)
    sup.start_teach(0.0)
    sup.teach(0.0, tiny_view(seed=0), CMD)
    for k, m in enumerate([0.1, 0.2, 0.29], start=1):
        assert sup.teach(0.1 * k, tiny_view(seed=k), CMD, homing_ok(m)).store is None
    v4 = tiny_view(seed=4)
    step = sup.teach(0.4, v4, CMD, homing_ok(0.31))
    assert step.store is not None
    assert step.store.view is v4
    assert step.n_nodes == 2
    assert sup.teach_reference is v4


def test_sparse_failed_homing_stores_the_last_good_frame() -> None:
    sup = sparse_sup()
    sup.start_teach(0.0)
    sup.teach(0.0, tiny_view(seed=0), CMD)
    good = tiny_view(seed=1)
    sup.teach(0.1, good, CMD * 2, homing_ok(0.2))
    step = sup.teach(0.2, tiny_view(seed=2), CMD, homing_fail())
    assert step.store is not None
    assert step.store.view is good
    assert step.store.stamp == 0.1
    np.testing.assert_allclose(step.store.command_twist, CMD * 2)
    assert sup.teach_reference is good
    assert "last frame that still homed" in step.events[0].reason


def test_sparse_failure_right_after_a_node_stores_the_current_frame_and_says_so() -> None:
    sup = sparse_sup()
    sup.start_teach(0.0)
    sup.teach(0.0, tiny_view(seed=0), CMD)
    current = tiny_view(seed=1)
    step = sup.teach(0.1, current, CMD, homing_fail())
    assert step.store is not None
    assert step.store.view is current
    assert "chain broken" in step.events[0].reason


def test_sparse_never_stores_a_featureless_frame() -> None:
    sup = sparse_sup(min_node_features=10)
    sup.start_teach(0.0)
    step = sup.teach(0.0, tiny_view(n=3), CMD)
    assert step.store is None
    assert step.events[0].trigger is Trigger.NODE_SKIPPED
    assert sup.teach(0.1, tiny_view(n=30), CMD).store is not None  # the next usable frame


def test_sparse_stop_teach_stores_the_final_frame_when_distinct() -> None:
    sup = sparse_sup(arrival_magnitude=0.05)
    sup.start_teach(0.0)
    sup.teach(0.0, tiny_view(seed=0), CMD)
    last = tiny_view(seed=1)
    sup.teach(0.1, last, CMD, homing_ok(0.2))
    step = sup.stop_teach(0.2)
    assert step.store is not None
    assert step.store.view is last
    assert step.n_nodes == 2
    assert step.state is SupervisorState.IDLE


def test_sparse_stop_teach_skips_a_final_frame_at_the_last_node() -> None:
    sup = sparse_sup(arrival_magnitude=0.05)
    sup.start_teach(0.0)
    sup.teach(0.0, tiny_view(seed=0), CMD)
    sup.teach(0.1, tiny_view(seed=1), CMD, homing_ok(0.01))
    assert sup.stop_teach(0.2).store is None


def test_sparse_teach_requires_the_homing_result() -> None:
    sup = sparse_sup()
    sup.start_teach(0.0)
    sup.teach(0.0, tiny_view(), CMD)
    with pytest.raises(InputError, match="homing"):
        sup.teach(0.1, tiny_view(), CMD, None)


def test_teach_outside_teaching_and_backwards_stamps_raise() -> None:
    sup = Supervisor("dense")
    with pytest.raises(StateError):
        sup.teach(0.0, tiny_view(), CMD)
    sup.start_teach(1.0)
    with pytest.raises(FrameError):
        sup.teach(0.5, tiny_view(), CMD)
