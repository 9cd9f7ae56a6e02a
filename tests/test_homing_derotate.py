"""Rotation compensation (snapnav.core.homing.derotate): a second solve after the first-pass
yaw is removed exactly. Synthetic planar scenes with known depth and a known snapshot pose."""

from __future__ import annotations

import math

import numpy as np
import pytest

from snapnav.core.camera import kinect_camera
from snapnav.core.homing.control_law import camera_to_robot, robot_to_camera
from snapnav.core.homing.derotate import composed_pose, derotated_points, pose_with_known_yaw
from snapnav.core.homing.pipeline import HomingConfig, VisualHoming
from snapnav.core.view import View
from snapnav.errors import ConfigError, InputError

CAM = kinect_camera((0.3, 0.0, 0.5))


def _rz(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _seen(points: np.ndarray, x: float, y: float, yaw: float):
    p_r = (points - np.array([x, y, 0.0])) @ _rz(yaw)
    p_c = (p_r - CAM.r_RC) @ CAM.A_RC
    return CAM.project(p_c), p_c[:, 2]


def _views(snapshot: tuple[float, float, float], seed: int = 0):
    """The current view at the origin and the snapshot's at ``snapshot`` (x, y, yaw) of a
    scene 4–14 m around the snapshot's line of sight, every point with its true depth."""
    rng = np.random.default_rng(seed)
    n = 600
    x0, y0, th = snapshot
    d, b = rng.uniform(4.0, 14.0, n), rng.uniform(-0.45, 0.45, n)
    pts = np.stack((x0 + d * np.cos(th + b), y0 + d * np.sin(th + b), rng.uniform(0, 2.5, n)), 1)
    uv_c, z_c = _seen(pts, 0.0, 0.0, 0.0)
    uv_t, z_t = _seen(pts, x0, y0, th)
    ok = CAM.in_image(uv_c) & CAM.in_image(uv_t) & (z_c > 0) & (z_t > 0)
    desc = rng.integers(0, 256, size=(int(ok.sum()), 64), dtype=np.uint8)

    def view(uv: np.ndarray, z: np.ndarray) -> View:
        k = uv.shape[0]
        return View(
            uv=uv, size=np.full(k, 12, np.float32), angle=np.zeros(k, np.float32),
            response=np.ones(k, np.float32), octave=np.zeros(k, np.int32), descriptors=desc,
            depth_m=z, depth_valid=np.ones(k, bool), feature_type="brisk",
            image_width=CAM.width, image_height=CAM.height,
        )  # fmt: skip

    return view(uv_c[ok], z_c[ok]), view(uv_t[ok], z_t[ok])


def _pose(derotate: str, snapshot: tuple[float, float, float]) -> np.ndarray:
    current, target = _views(snapshot)
    res = VisualHoming(CAM, HomingConfig(derotate=derotate)).home(current, target)  # type: ignore[arg-type]
    assert res.ok
    return np.asarray(res.twist_robot)[[0, 1, 5]] / res.gain


@pytest.mark.parametrize("snapshot", [(0.5, 0.8, 0.4), (0.3, -1.0, -0.42), (0.2, 0.5, 0.3)])
def test_a_large_heading_difference_is_found_instead_of_a_sideways_offset(snapshot) -> None:
    truth = np.array(snapshot)
    off, on = _pose("off", snapshot), _pose("on", snapshot)
    err_off, err_on = np.abs(off - truth), np.abs(on - truth)
    assert err_on[2] < 0.5 * err_off[2]  # the yaw
    assert err_on[2] < math.radians(1.0)
    assert err_on[1] < 0.5 * err_off[1]  # the sideways offset
    assert err_on[1] < 0.3  # the rest is the first-order model of the translation itself


def test_small_headings_are_left_to_the_first_pass() -> None:
    snapshot = (0.5, 0.1, 0.02)  # below derotate_min_rad
    assert np.array_equal(_pose("on", snapshot), _pose("off", snapshot))


def test_derotating_by_the_true_yaw_leaves_only_the_translation() -> None:
    current, target = _views((0.0, 0.0, 0.35))  # a turn on the spot, about the robot origin
    uv, z = derotated_points(CAM, current.uv, current.depth_m, 0.35)
    # the camera is 0.3 m ahead of the turning axis: what is left is its swing, small
    assert np.median(np.abs(uv - target.uv)) < 0.06 * CAM.fx
    assert np.all(z > 0)
    pose = composed_pose(CAM, 0.35, np.array([0.0, 0.0, 0.0]))
    r = np.asarray(CAM.r_RC)[:2]
    assert np.allclose(pose[:2], r - _rz(0.35)[:2, :2] @ r)  # the swing, back in the robot frame
    assert pose[2] == pytest.approx(0.35)


def test_robot_to_camera_inverts_camera_to_robot() -> None:
    rng = np.random.default_rng(1)
    for _ in range(20):
        nu = rng.normal(size=6)
        assert np.allclose(camera_to_robot(CAM, robot_to_camera(CAM, nu)), nu)


@pytest.mark.parametrize("bad", [{"derotate": "auto"}, {"derotate_min_rad": -0.1}])
def test_bad_derotate_options_are_refused(bad) -> None:
    with pytest.raises(ConfigError):
        HomingConfig(**bad)


def test_derotation_keeps_points_at_infinity_and_fails_safely_on_nothing() -> None:
    uv = np.array([[100.0, 200.0], [400.0, 250.0]])
    turned, z = derotated_points(CAM, uv, np.array([np.inf, 8.0]), 0.3)
    assert np.all(np.isfinite(turned))
    assert np.isinf(z[0])
    assert np.isfinite(z[1])
    black = np.zeros((CAM.height, CAM.width), np.uint8)
    homing = VisualHoming(CAM, HomingConfig(derotate="on"))
    res = homing.home(homing.describe(black), homing.describe(black))
    assert not res.ok
    assert res.reason.name == "TOO_FEW_FEATURES"


@pytest.mark.parametrize("snapshot", [(0.2, 1.0, 0.42), (0.3, -1.0, -0.35), (0.2, 0.5, -0.42)])
def test_a_known_yaw_gives_the_sideways_offset(snapshot: tuple[float, float, float]) -> None:
    """With the snapshot's yaw known (a compass on both runs) the translation is solved on its
    own: 20–24° turned and up to a metre beside, the first-order solve puts 0.6–1.5 m of
    forward and 0.2–0.6 m of sideways error into the pose; the known-yaw solve is within a
    tenth of the offset (measured 0–10 %, its own first-order error in the translation)."""
    current, target = _views(snapshot)
    res = VisualHoming(CAM, HomingConfig()).home(current, target)
    assert res.ok
    x, y, yaw = snapshot
    pose = pose_with_known_yaw(CAM, res.current_uv, res.target_uv, res.inlier_depth_m, yaw)
    assert pose is not None
    assert pose[2] == yaw
    assert abs(pose[0] - x) < 0.05
    assert abs(pose[1] - y) < 0.12 * abs(y) + 0.01
    first = np.asarray(res.twist_robot)[[0, 1, 5]] / res.gain
    assert abs(first[1] - y) > 2.0 * abs(pose[1] - y)  # the first-order solve: far worse


def test_a_known_yaw_that_cannot_be_used_gives_none() -> None:
    uv = np.array([[100.0, 200.0], [500.0, 260.0], [320.0, 100.0]])
    assert pose_with_known_yaw(CAM, uv, uv, np.full(3, 4.0), math.nan) is None
    assert pose_with_known_yaw(CAM, uv[:1], uv[:1], np.full(1, 4.0), 0.1) is None
    assert pose_with_known_yaw(CAM, uv, uv, np.full(3, 4.0), 0.1, gain=0.0) is None
    assert pose_with_known_yaw(CAM, uv, uv, np.full(3, np.nan), 0.1) is None  # no usable depth
    with pytest.raises(InputError, match="N×2"):
        pose_with_known_yaw(CAM, uv, uv[:2], np.full(3, 4.0), 0.1)
    with pytest.raises(InputError, match="N×2"):
        pose_with_known_yaw(CAM, uv, uv, np.full(2, 4.0), 0.1)
