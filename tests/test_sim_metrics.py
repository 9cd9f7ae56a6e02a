"""Ground-truth metrics on hand-made trajectories."""

from __future__ import annotations

import math

import numpy as np
import pytest

from snapnav.errors import InputError
from snapnav.sim.metrics import (
    basin_fraction,
    lateral_after,
    path_length,
    project_onto_path,
    repeat_metrics,
    rms,
)

#: An L-shaped taught path: 0 → 4 m along x, then 3 m along y (heading 0, then π/2).
L_PATH = np.array(
    [[x, 0.0, 0.0] for x in np.linspace(0, 4, 9)] + [[4.0, y, math.pi / 2] for y in (1.0, 2.0, 3.0)]
)


def test_lateral_error_is_signed_left_positive() -> None:
    traj = np.array([[1.0, 0.1, 0.0], [2.0, -0.2, 0.0], [4.3, 2.0, math.pi / 2]])
    proj = project_onto_path(traj, L_PATH)
    # left of +x is +y; left of +y is -x: (4.3, 2) is 0.3 m to the right of the second leg
    assert proj.lateral_m.tolist() == pytest.approx([0.1, -0.2, -0.3])
    assert proj.progress_m.tolist() == pytest.approx([1.0, 2.0, 6.0])
    assert proj.path_length_m == pytest.approx(7.0)
    assert proj.heading_rad.tolist() == pytest.approx([0.0, 0.0, 0.0], abs=1e-12)


def test_heading_error_wraps() -> None:
    proj = project_onto_path(
        np.array([[1.0, 0.0, math.pi - 0.1]]), np.array([[0, 0, 0], [2, 0, 0]])
    )
    assert proj.heading_rad[0] == pytest.approx(math.pi - 0.1)
    proj = project_onto_path(
        np.array([[1.0, 0.0, -3.1]]), np.array([[2.0, 0.0, math.pi], [0.0, 0.0, math.pi]])
    )
    assert proj.heading_rad[0] == pytest.approx(-3.1 + 2 * math.pi - math.pi)


def test_repeat_metrics_of_a_converging_run() -> None:
    # starts 0.3 m left, converges exponentially to the straight path, ends 2 cm short
    x = np.linspace(0.0, 3.98, 200)
    y = 0.3 * np.exp(-3.0 * x)
    traj = np.column_stack([x, y, np.zeros_like(x)])
    path = np.array([[0.0, 0.0, 0.0], [4.0, 0.0, 0.0]])
    stamps = np.linspace(0.0, 20.0, 200)
    m = repeat_metrics(traj, path, stamps, finished=True, nodes=42)
    assert m.lateral_max_m == pytest.approx(0.3)
    assert m.lateral_rms_m == pytest.approx(rms(y))
    assert m.lateral_rms_settled_m < 0.02  # after the first metre only the tail is left
    assert m.final_position_error_m == pytest.approx(0.02, abs=1e-9)
    assert m.completed
    assert m.finished
    assert m.duration_s == pytest.approx(20.0)
    assert m.progress_fraction == pytest.approx(3.98 / 4.0)
    assert m.nodes == 42
    assert m.to_dict()["nodes"] == 42


def test_a_run_that_stops_early_or_is_not_finished_is_not_completed() -> None:
    path = np.array([[0.0, 0.0, 0.0], [4.0, 0.0, 0.0]])
    short = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    m = repeat_metrics(short, path, [0.0, 1.0], finished=True, nodes=3)
    assert not m.completed
    assert m.progress_fraction == pytest.approx(0.5)
    close = np.array([[0.0, 0.0, 0.0], [3.9, 0.0, 0.0]])
    assert not repeat_metrics(close, path, [0.0, 1.0], finished=False, nodes=3).completed


def test_helpers_and_errors() -> None:
    assert path_length(L_PATH) == pytest.approx(7.0)
    assert math.isnan(rms([math.nan]))
    assert basin_fraction([[True, False], [True, True]]) == pytest.approx(0.75)
    with pytest.raises(InputError):
        project_onto_path(np.zeros((3, 4)), L_PATH)
    with pytest.raises(InputError, match="one stamp per pose"):
        repeat_metrics(L_PATH, L_PATH, [0.0], finished=True, nodes=1)
    still = project_onto_path(np.array([[1.0, 1.0, 0.0]]), np.array([[0.0, 0.0, 0.0]] * 2))
    assert still.lateral_m[0] == pytest.approx(math.sqrt(2))


def test_lateral_after_ignores_the_start_transient() -> None:
    # 0.5 m off for the first 2 m of progress, then 0.1 m left, then 0.05 m right on the y leg
    traj = np.array(
        [[x, 0.5, 0.0] for x in (0.0, 1.0, 2.0)]
        + [[x, 0.1, 0.0] for x in (3.0, 3.5)]
        + [[4.05, y, math.pi / 2] for y in (1.5, 2.5)]
    )
    after = lateral_after(traj, L_PATH, 3.0)
    assert after.samples == 4
    assert after.max_m == pytest.approx(0.1)
    assert after.rms_m == pytest.approx(math.sqrt((2 * 0.01 + 2 * 0.0025) / 4))
    everything = lateral_after(traj, L_PATH, 0.0)
    assert everything.samples == len(traj)
    assert everything.max_m == pytest.approx(0.5)
    never = lateral_after(traj[:2], L_PATH, 3.0)  # never got 3 m along
    assert never.samples == 0
    assert math.isnan(never.rms_m)
    assert math.isnan(never.max_m)
    with pytest.raises(InputError):
        lateral_after(traj, L_PATH, -1.0)
