"""Snapshot depth triangulated between taught nodes (snapnav.core.taught_depth).

Synthetic two-view geometry with known truth: points 5–40 m in front of a Kinect-like camera,
seen from a node and from a partner 1 m further on that turned by a yaw the recorded commands do
not show (a motor lag in a turn), with pixel noise. The yaw must come from the images and the
depths must match the truth; measured depths are never overwritten; too little to work with leaves
the snapshot as it was.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from snapnav.core.camera import kinect_camera
from snapnav.core.path import MapMetadata, TaughtPath
from snapnav.core.taught_depth import (
    PathOdometry,
    PlanarMotion,
    TaughtDepthConfig,
    integrate_commands,
    partner_node,
    triangulate_view,
    triangulated_view,
)
from snapnav.core.view import View
from snapnav.errors import ConfigError

CAM = kinect_camera((0.1, 0.0, 0.4))


def _rz(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _project(points_robot: np.ndarray, x: float, y: float, yaw: float) -> tuple[np.ndarray, ...]:
    """Pixels and camera depths of robot-frame points seen by a robot at (x, y, yaw)."""
    p_r = (points_robot - np.array([x, y, 0.0])) @ _rz(yaw)  # into the robot's frame
    p_c = (p_r - CAM.r_RC) @ CAM.A_RC  # robot → camera (A_RC maps camera to robot)
    return CAM.project(p_c), p_c[:, 2]


def _view(uv: np.ndarray, depth: np.ndarray, valid: np.ndarray, desc: np.ndarray) -> View:
    n = uv.shape[0]
    return View(
        uv=uv, size=np.full(n, 12, np.float32), angle=np.zeros(n, np.float32),
        response=np.ones(n, np.float32), octave=np.zeros(n, np.int32), descriptors=desc,
        depth_m=np.where(valid, depth, CAM.depth.fallback_m), depth_valid=valid,
        feature_type="brisk", image_width=CAM.width, image_height=CAM.height,
    )  # fmt: skip


def _scene(seed: int, n: int = 300, near_m: float = 5.0, far_m: float = 40.0):
    rng = np.random.default_rng(seed)
    dist = rng.uniform(near_m, far_m, n)
    bearing = rng.uniform(-0.4, 0.4, n)
    height = rng.uniform(-1.0, 3.0, n)
    pts = np.stack((dist * np.cos(bearing), dist * np.sin(bearing), height), axis=1)
    desc = rng.integers(0, 256, size=(n, 64), dtype=np.uint8)
    return rng, pts, desc


def _pair(seed: int, true_pose=(1.0, 0.04, 0.03), noise_px: float = 0.3, measured_below=0.0):
    rng, pts, desc = _scene(seed)
    uv_i, z_i = _project(pts, 0.0, 0.0, 0.0)
    uv_j, z_j = _project(pts, *true_pose)
    seen = CAM.in_image(uv_i) & CAM.in_image(uv_j) & (z_i > 0) & (z_j > 0)
    uv_i, z_i, uv_j, z_j, d = uv_i[seen], z_i[seen], uv_j[seen], z_j[seen], desc[seen]
    uv_i = uv_i + rng.normal(0, noise_px, uv_i.shape)
    uv_j = uv_j + rng.normal(0, noise_px, uv_j.shape)
    valid_i = z_i < measured_below
    view_i = _view(uv_i, z_i, valid_i, d)
    view_j = _view(uv_j, z_j, z_j < measured_below, d)
    return view_i, view_j, z_i


def test_yaw_comes_from_the_images_and_depths_match_the_truth() -> None:
    view_i, view_j, z_true = _pair(0)
    odometry = PlanarMotion(1.0, 0.04, 0.0, 1.0)  # the commands missed the 0.03 rad turn
    tri = triangulate_view(CAM, view_i, view_j, odometry)
    assert tri.yaw == pytest.approx(0.03, abs=1e-3)
    new = tri.view.depth_valid & ~view_i.depth_valid
    assert tri.n_triangulated == int(np.count_nonzero(new)) >= 0.5 * view_i.n
    inv_err = 1.0 / tri.view.depth_m[new] - 1.0 / z_true[new]
    assert np.median(np.abs(inv_err)) < 0.005  # 1/m: 5 % at 10 m
    assert np.all(tri.view.depth_m[~new] == view_i.depth_m[~new])


def test_without_the_yaw_from_the_images_the_depths_would_be_wrong() -> None:
    """The yaw search is what makes it work: pinned to the commands' yaw, few points fit and
    those that do are off."""
    view_i, view_j, z_true = _pair(1)
    pinned = TaughtDepthConfig(yaw_search_rad=1e-4)
    tri = triangulate_view(CAM, view_i, view_j, PlanarMotion(1.0, 0.04, 0.0, 1.0), pinned)
    good = triangulate_view(CAM, view_i, view_j, PlanarMotion(1.0, 0.04, 0.0, 1.0))
    assert tri.n_triangulated < 0.35 * good.n_triangulated

    def inv_err(t):  # median |1/Z − 1/Z_true| of the new depths, 1/m
        new = t.view.depth_valid & ~view_i.depth_valid
        return float(np.median(np.abs(1 / t.view.depth_m[new] - 1 / z_true[new])))

    assert inv_err(tri) > 3 * inv_err(good)


def test_measured_depths_are_kept_and_rescale_the_slip() -> None:
    view_i, view_j, z_true = _pair(2, measured_below=12.0)
    assert np.count_nonzero(view_i.depth_valid) >= 30
    slipped = PlanarMotion(0.9, 0.036, 0.0, 0.9)  # odometry 10 % short
    tri = triangulate_view(CAM, view_i, view_j, slipped)
    assert np.array_equal(tri.view.depth_m[view_i.depth_valid], view_i.depth_m[view_i.depth_valid])
    assert tri.scale == pytest.approx(1 / 0.9, rel=0.03)
    new = tri.view.depth_valid & ~view_i.depth_valid
    assert np.median(np.abs(tri.view.depth_m[new] / z_true[new] - 1)) < 0.08


@settings(max_examples=25, deadline=None)
@given(yaw=st.floats(-0.1, 0.1), lateral=st.floats(-0.1, 0.1), seed=st.integers(0, 10_000))
def test_depths_are_finite_positive_and_within_range(yaw: float, lateral: float, seed: int) -> None:
    view_i, view_j, _ = _pair(seed, (1.0, lateral, yaw), noise_px=0.5)
    cfg = TaughtDepthConfig()
    tri = triangulate_view(CAM, view_i, view_j, PlanarMotion(1.0, lateral, 0.0, 1.0), cfg)
    z = tri.view.depth_m
    assert np.all(np.isfinite(z))
    assert np.all(z > 0)
    assert np.all(z[tri.view.depth_valid & ~view_i.depth_valid] <= cfg.max_depth_m)


def test_too_little_leaves_the_snapshot_as_it_was() -> None:
    view_i, view_j, _ = _pair(3)
    few = view_j.subset(np.arange(5))
    for partner, motion in (
        (few, PlanarMotion(1.0, 0.0, 0.0, 1.0)),  # five matches
        (view_j, PlanarMotion(0.05, 0.0, 0.0, 0.05)),  # no baseline
        (View.empty("brisk", CAM.width, CAM.height), PlanarMotion(1.0, 0.0, 0.0, 1.0)),
    ):
        tri = triangulate_view(CAM, view_i, partner, motion)
        assert tri.view is view_i
        assert tri.n_triangulated == 0


def _straight_path(n: int, v: float = 0.35, w: float = 0.0, dt: float = 0.1) -> TaughtPath:
    path = TaughtPath(MapMetadata(CAM))
    empty = View.empty("brisk", CAM.width, CAM.height)
    for k in range(n):
        path.append(empty, k * dt, (v, 0.0, 0.0, 0.0, 0.0, w))
    return path


def test_commands_integrate_to_the_unicycle_pose_and_invert_backwards() -> None:
    path = _straight_path(40, v=0.5, w=0.5)
    fwd = integrate_commands(path, 0, 20)  # 2 s on an arc of radius 1 m
    assert fwd.yaw == pytest.approx(1.0)
    assert fwd.x == pytest.approx(math.sin(1.0), abs=1e-3)
    assert fwd.y == pytest.approx(1 - math.cos(1.0), abs=1e-3)
    assert fwd.length_m == pytest.approx(1.0)
    back = integrate_commands(path, 20, 0)
    # composing there and back is the identity
    c, s = math.cos(fwd.yaw), math.sin(fwd.yaw)
    assert fwd.x + c * back.x - s * back.y == pytest.approx(0.0, abs=1e-9)
    assert fwd.y + s * back.x + c * back.y == pytest.approx(0.0, abs=1e-9)
    assert back.yaw == pytest.approx(-1.0)


def test_the_partner_is_a_baseline_ahead_or_behind_at_the_end() -> None:
    path = _straight_path(100)  # 3.5 cm per node
    cfg = TaughtDepthConfig(baseline_m=1.0)
    assert partner_node(path, 0, cfg) == 29  # 29 × 3.5 cm ≥ 1 m
    assert partner_node(path, 99, cfg) == 70  # nothing ahead: behind
    assert partner_node(_straight_path(3), 1, cfg) is None  # 3.5 cm either way
    standing = _straight_path(50, v=0.0)
    assert partner_node(standing, 10, cfg) is None
    tri = triangulated_view(CAM, standing, 10, standing.view, cfg)
    assert tri.n_triangulated == 0
    assert tri.view is standing.view(10)


@settings(max_examples=60, deadline=None)
@given(
    speeds=st.lists(st.floats(-0.2, 0.6), min_size=2, max_size=60),
    turn=st.floats(-0.8, 0.8),
    index=st.integers(0, 59),
    baseline=st.floats(0.1, 1.5),
)
def test_the_path_odometry_gives_the_same_partner_and_motion_as_the_walk(
    speeds: list[float], turn: float, index: int, baseline: float
) -> None:
    """The navigator integrates the path once (PathOdometry); the partner it finds and the
    motion to it are those of walking the recorded commands node by node."""
    path = TaughtPath(MapMetadata(CAM))
    empty = View.empty("brisk", CAM.width, CAM.height)
    for k, v in enumerate(speeds):
        path.append(empty, 0.1 * k, (v, 0.0, 0.0, 0.0, 0.0, turn))
    index = min(index, len(speeds) - 1)
    cfg = TaughtDepthConfig(baseline_m=baseline, min_baseline_m=0.5 * baseline)
    stamps = [path.stamp(k) for k in range(len(path))]
    odometry = PathOdometry.of(stamps, np.array([path.command(k) for k in range(len(path))]))
    j = partner_node(path, index, cfg)
    assert odometry.partner(index, cfg) == j
    if j is not None:
        walked, once = integrate_commands(path, index, j), odometry.motion(index, j)
        for a, b in ((walked.x, once.x), (walked.y, once.y), (walked.length_m, once.length_m)):
            assert b == pytest.approx(a, abs=1e-9)
        assert math.sin(once.yaw - walked.yaw) == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize(
    "bad",
    [
        {"baseline_m": 0.0},
        {"min_baseline_m": 2.0},
        {"min_parallax_deg": -1.0},
        {"max_depth_m": math.nan},
        {"inlier_px": 0.0},
        {"min_points": 2},
        {"match_ratio": 1.5},
    ],
)
def test_bad_options_are_refused(bad: dict[str, float]) -> None:
    with pytest.raises(ConfigError):
        TaughtDepthConfig(**bad)  # type: ignore[arg-type]
