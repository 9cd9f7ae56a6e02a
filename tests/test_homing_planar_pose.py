"""The planar pose refinement (snapnav.core.homing.planar_pose, ``HomingConfig.refine_pose``):
synthetic scenes with known depth and a known snapshot pose across large heading differences,
the first-order solve against the refinement, and what happens with wrong or no depth."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from snapnav.core.homing.pipeline import HomingConfig, VisualHoming
from snapnav.core.homing.planar_pose import refine_planar_pose
from snapnav.errors import ConfigError
from test_homing_derotate import CAM, _views


def _pose(snapshot: tuple[float, float, float], **cfg: object) -> np.ndarray:
    current, target = _views(snapshot)
    res = VisualHoming(CAM, HomingConfig(**cfg)).home(current, target)  # type: ignore[arg-type]
    assert res.ok
    return np.asarray(res.pose_error())


@pytest.mark.parametrize("snapshot", [(0.5, 0.8, 0.4), (0.3, -1.0, -0.42), (0.2, 0.5, 0.3)])
def test_a_crab_angle_and_its_offset_are_found_from_the_snapshots_depth(snapshot) -> None:
    """At 17-24° and up to 1 m the first-order solve is off by degrees and decimetres; with the
    snapshot's depth the refinement finds the pose to millimetres and a hundredth of a degree."""
    truth = np.array(snapshot)
    first = np.abs(_pose(snapshot) - truth)
    refined = np.abs(_pose(snapshot, refine_pose="on") - truth)
    assert first[2] > math.radians(1.0) or first[1] > 0.1  # the first-order model's error
    assert refined[2] < math.radians(0.05)
    assert refined[1] < 0.01
    assert refined[0] < 0.01


def test_small_headings_are_left_to_the_first_order_solve() -> None:
    snapshot = (0.5, 0.1, 0.05)  # below refine_min_rad
    assert np.array_equal(_pose(snapshot, refine_pose="on"), _pose(snapshot))


def test_depths_that_do_not_fit_give_the_first_order_pose_or_a_bounded_one() -> None:
    """Snapshot depths three times too far: the refinement may move the pose, never by more
    than its bounds, and never to a non-finite value."""
    current, target = _views((0.3, -1.0, -0.42))
    wrong = dataclasses.replace(target, depth_m=3.0 * target.depth_m)
    first = VisualHoming(CAM, HomingConfig()).home(current, wrong)
    res = VisualHoming(CAM, HomingConfig(refine_pose="on")).home(current, wrong)
    assert res.ok
    pose, start = np.asarray(res.pose_error()), np.asarray(first.pose_error())
    assert np.all(np.isfinite(pose))
    assert np.hypot(*(pose[:2] - start[:2])) <= 2.0 + 1e-9
    assert abs(pose[2] - start[2]) <= 0.35 + 1e-9


def test_refinement_refuses_what_it_cannot_trust() -> None:
    rng = np.random.default_rng(0)
    uv = rng.uniform(0, 300, (10, 2))
    assert refine_planar_pose(CAM, uv[:2], uv[:2], np.ones(2), np.zeros(3)) is None  # too few
    assert refine_planar_pose(CAM, uv, uv, np.ones(10), np.array([np.nan, 0, 0])) is None
    # points behind the camera at the start: refused, not "refined" through the image plane
    assert refine_planar_pose(CAM, uv, uv, np.ones(10), np.array([-5.0, 0.0, 0.0])) is None


@pytest.mark.parametrize("bad", [{"refine_pose": "auto"}, {"refine_min_rad": -0.1},
                                 {"refine_min_rad": math.nan}])  # fmt: skip
def test_bad_refine_options_are_refused(bad) -> None:
    with pytest.raises(ConfigError):
        HomingConfig(**bad)
