"""Snapshot depth triangulated between taught nodes (snapnav.core.taught_depth).

Synthetic two-view geometry with known truth: points 5–40 m in front of a Kinect-like camera,
seen from a node and from a partner 1 m further on that turned by a yaw the recorded commands do
not show (a motor lag in a turn), with pixel noise. The yaw must come from the images and the
depths must match the truth; measured depths are never overwritten; too little to work with leaves
the snapshot as it was.
"""

from __future__ import annotations

import math
from dataclasses import replace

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
    command_scale,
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
        {"far_min_m": 0.0},
        {"fill_radius_px": -1.0},
        {"fill_radius_px": math.inf},
        {"fill_min": 0},
        {"scale_nodes": 1},
    ],
)
def test_bad_options_are_refused(bad: dict[str, float]) -> None:
    with pytest.raises(ConfigError):
        TaughtDepthConfig(**bad)  # type: ignore[arg-type]


def _lake(seed: int, n_near: int = 200, n_far: int = 200):
    """A boathouse-like cluster 6–15 m ahead and a far shore 80–300 m away, both in view."""
    rng = np.random.default_rng(seed)
    near = np.stack((rng.uniform(6, 15, n_near), rng.uniform(-2, 2, n_near),
                     rng.uniform(-0.3, 2.5, n_near)), axis=1)  # fmt: skip
    dist, bearing = rng.uniform(80, 300, n_far), rng.uniform(-0.45, 0.45, n_far)
    far = np.stack((dist * np.cos(bearing), dist * np.sin(bearing),
                    rng.uniform(0.0, 20.0, n_far)), axis=1)  # fmt: skip
    pts = np.vstack((near, far))
    return rng, pts, rng.integers(0, 256, size=(pts.shape[0], 64), dtype=np.uint8)


def _lake_pair(seed: int, unmatched: float = 0.0):
    rng, pts, desc = _lake(seed)
    uv_i, z_i = _project(pts, 0.0, 0.0, 0.0)
    uv_j, z_j = _project(pts, 1.0, 0.0, 0.0)
    seen = CAM.in_image(uv_i) & CAM.in_image(uv_j) & (z_i > 0) & (z_j > 0)
    uv_i, z_i, uv_j, z_j, d = uv_i[seen], z_i[seen], uv_j[seen], z_j[seen], desc[seen]
    d_j = d.copy()
    lost = rng.random(d.shape[0]) < unmatched  # the partner does not see these again
    d_j[lost] = rng.integers(0, 256, size=(int(lost.sum()), 64), dtype=np.uint8)
    none = np.zeros(d.shape[0], bool)
    view_i = _view(uv_i + rng.normal(0, 0.3, uv_i.shape), z_i, none, d)
    view_j = _view(uv_j + rng.normal(0, 0.3, uv_j.shape), z_j, none, d_j)
    return view_i, view_j, z_i, lost


def test_far_points_get_a_far_depth_and_near_points_are_never_taken_for_far() -> None:
    """Points beyond what a metre of baseline can range get the lower bound of their depth
    (≥ far_min_m) instead of the fallback: they then measure rotation, not translation."""
    view_i, view_j, z_true, _ = _lake_pair(4)
    motion = PlanarMotion(1.0, 0.0, 0.0, 1.0)
    off = triangulate_view(CAM, view_i, view_j, motion, TaughtDepthConfig(far_points=False))
    on = triangulate_view(CAM, view_i, view_j, motion, TaughtDepthConfig(far_points=True))
    cfg = TaughtDepthConfig()
    far = on.view.depth_valid & (on.view.depth_m >= cfg.far_min_m)
    assert np.count_nonzero(far) >= 0.2 * np.count_nonzero(z_true > 80)
    assert np.all(z_true[far] >= cfg.far_min_m)  # a lower bound: never a near point
    assert np.all(on.view.depth_m[far] <= z_true[far] * 1.05)
    assert np.count_nonzero(off.view.depth_valid & (z_true > 80)) < np.count_nonzero(far)
    near = off.view.depth_valid  # the points ranged without the option keep their depth
    assert np.array_equal(on.view.depth_m[near], off.view.depth_m[near])


def test_unmatched_keypoints_take_the_depth_of_their_neighbours() -> None:
    view_i, view_j, z_true, lost = _lake_pair(5, unmatched=0.5)
    motion = PlanarMotion(1.0, 0.0, 0.0, 1.0)
    plain = triangulate_view(CAM, view_i, view_j, motion, TaughtDepthConfig(fill_radius_px=0.0))
    filled = triangulate_view(CAM, view_i, view_j, motion, TaughtDepthConfig(fill_radius_px=60.0))
    got = filled.view.depth_valid & ~plain.view.depth_valid
    assert np.count_nonzero(got) >= 0.3 * np.count_nonzero(lost)
    assert filled.n_triangulated == plain.n_triangulated + np.count_nonzero(got)
    near = got & (z_true < 20)  # on the cluster the neighbours' depth is the point's
    inv_err = np.abs(1 / filled.view.depth_m[near] - 1 / z_true[near])
    assert np.median(inv_err) < 0.03
    kept = plain.view.depth_valid
    assert np.array_equal(filled.view.depth_m[kept], plain.view.depth_m[kept])


def _overstated_path(factor: float, n: int = 12):
    """Nodes 0.35 m apart in truth whose commands claim 0.35/``factor`` m; every snapshot measures
    the points nearer than 4 m (a Kinect)."""
    rng = np.random.default_rng(6)
    m = 400
    pts = np.stack((rng.uniform(2.5, 30.0, m), rng.uniform(-3, 3, m), rng.uniform(-0.3, 2.0, m)),
                   axis=1)  # fmt: skip
    desc = rng.integers(0, 256, size=(m, 64), dtype=np.uint8)
    views = []
    for k in range(n):
        uv, z = _project(pts, 0.35 * k, 0.0, 0.0)
        seen = CAM.in_image(uv) & (z > 0)
        uv_s = np.full_like(uv, -100.0)
        uv_s[seen] = uv[seen] + rng.normal(0, 0.3, (int(seen.sum()), 2))
        view = _view(uv_s, z, seen & (z < 4.0), desc).subset(np.flatnonzero(seen))
        views.append(view)
    stamps = 0.1 * np.arange(n)
    commands = np.zeros((n, 6))
    commands[:, 0] = 3.5 / factor  # m/s over 0.1 s: 0.35/factor m per node
    return PathOdometry.of(stamps, commands), views


@pytest.mark.parametrize("factor", [0.7, 1.0, 1.3])
def test_the_command_scale_is_measured_where_the_snapshots_measured_depth(factor: float) -> None:
    odometry, views = _overstated_path(factor)
    k = command_scale(CAM, odometry, views.__getitem__, TaughtDepthConfig())
    assert k == pytest.approx(factor, rel=0.05)
    # scaled, the translation between nodes is the true one
    j = odometry.partner(0, TaughtDepthConfig())
    assert j is not None
    assert odometry.scaled(k).motion(0, j).x == pytest.approx(0.35 * j, rel=0.05)


def test_without_measured_depth_the_command_scale_is_one() -> None:
    odometry, views = _overstated_path(0.7)
    blind = [replace(v, depth_valid=np.zeros(v.n, bool)) for v in views]
    assert command_scale(CAM, odometry, blind.__getitem__, TaughtDepthConfig()) == 1.0


def test_the_boat_gets_far_points_fill_and_scale_a_ground_robot_none() -> None:
    boat = TaughtDepthConfig().resolved("boat", 320)
    assert (boat.far_points, boat.fill_radius_px, boat.calibrate_scale) == (True, 40.0, True)
    ground = TaughtDepthConfig().resolved("diff_drive", 320)
    assert (ground.far_points, ground.fill_radius_px, ground.calibrate_scale) == (False, 0.0, False)
    mine = TaughtDepthConfig(fill_radius_px=0.0, far_points=False).resolved("boat", 320)
    assert (mine.far_points, mine.fill_radius_px) == (False, 0.0)  # a choice is kept


def test_damaged_depths_never_spread_or_rescale() -> None:
    """A snapshot whose 'measured' depths are NaN, zero or infinite (a damaged map, a driver
    that flags garbage as valid) keeps them as they are; they neither rescale the triangulation
    nor fill a neighbour, and every depth given is finite and positive."""
    view_i, view_j, _, _ = _lake_pair(7, unmatched=0.5)
    bad = np.zeros(view_i.n, bool)
    bad[::4] = True
    depth = view_i.depth_m.copy()
    depth[bad] = np.resize(np.array([np.nan, 0.0, np.inf]), int(bad.sum()))
    damaged = replace(view_i, depth_m=depth, depth_valid=bad)
    cfg = TaughtDepthConfig(far_points=True, fill_radius_px=60.0)
    tri = triangulate_view(CAM, damaged, view_j, PlanarMotion(1.0, 0.0, 0.0, 1.0), cfg)
    assert tri.scale == 1.0
    assert math.isnan(tri.ratio)
    given = tri.view.depth_valid & ~bad
    assert np.count_nonzero(given) > 0
    assert np.all(np.isfinite(tri.view.depth_m[given]) & (tri.view.depth_m[given] > 0))
    assert np.array_equal(tri.view.depth_m[bad], depth[bad], equal_nan=True)


def test_the_command_scale_of_a_path_too_short_or_blind_is_one() -> None:
    odometry, views = _overstated_path(0.7)
    one = PathOdometry(odometry.poses[:1], odometry.arc[:1])
    assert command_scale(CAM, one, views.__getitem__) == 1.0
    nan = [replace(v, depth_m=np.full(v.n, np.nan)) for v in views]
    assert command_scale(CAM, odometry, nan.__getitem__) == 1.0
