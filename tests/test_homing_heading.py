"""The heading prior: histogram voting of horizontal shifts, reported and used as a seed."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from skimage import data

from snapnav import Navigator, NavigatorConfig
from snapnav.core.camera import CameraModel
from snapnav.core.homing import HomingConfig, VisualHoming
from snapnav.core.homing.heading import centre_shifts, vote_horizontal_shift
from snapnav.errors import ConfigError

W, H = 640, 480
CAM = CameraModel(fx=525.0, fy=525.0, cx=319.5, cy=239.5, width=W, height=H)


def photo() -> np.ndarray:
    grey = cv2.cvtColor(data.astronaut(), cv2.COLOR_RGB2GRAY)
    return np.asarray(cv2.resize(grey, (W + 200, H)), np.uint8)


def window(img: np.ndarray, x0: int) -> np.ndarray:
    return np.ascontiguousarray(img[:, x0 : x0 + W])


def test_the_vote_survives_a_majority_of_scattered_matches() -> None:
    rng = np.random.default_rng(1)
    du = np.r_[rng.normal(-57.0, 1.0, 40), rng.uniform(-600, 600, 60)]
    vote = vote_horizontal_shift(du, W)
    assert vote is not None
    assert vote.shift_px == pytest.approx(-57.0, abs=1.5)
    assert 0.35 < vote.support < 0.6
    assert vote.n == 100
    assert vote_horizontal_shift(np.zeros(0), W) is None
    assert vote_horizontal_shift(np.array([math.nan]), W) is None


def test_shifts_beyond_the_image_width_never_give_a_nan_vote() -> None:
    # centre-equivalent shifts near a 90° azimuth difference are huge: they fell into the edge
    # bin, nothing lay near its centre, and the vote's shift was the median of nothing (NaN)
    huge = np.array([5000.0, -8000.0, 1e6, 700.0])
    assert vote_horizontal_shift(huge, W) is None
    vote = vote_horizontal_shift(np.r_[huge, np.full(3, 12.0)], W)
    assert vote is not None
    assert vote.shift_px == pytest.approx(12.0)
    assert vote.n == 3
    assert vote.support == pytest.approx(1.0)


def test_the_bin_scales_with_the_image_width() -> None:
    du = np.r_[np.full(10, 100.0), np.full(12, 112.0)]  # one bin apart at 640, the same at 1280
    assert vote_horizontal_shift(du, 640, bin_px=4.0).shift_px == pytest.approx(112.0)  # type: ignore[union-attr]
    wide = vote_horizontal_shift(du, 1280, bin_px=4.0)
    assert wide is not None
    assert 100.0 <= wide.shift_px <= 112.0


def turned(img: np.ndarray, shift_px: float) -> np.ndarray:
    """The view of the camera at ``window(img, 100)`` turned right by ψ = atan(shift/fx): the
    wide photo seen through K·R_y·K_wide⁻¹ (a pure rotation), so every point's azimuth falls
    by ψ and target − current is fx·tan ψ = ``shift_px`` at the image centre."""
    psi = math.atan(shift_px / CAM.fx)
    K = CAM.K
    K_wide = K.copy()
    K_wide[0, 2] += 100.0
    c, s = math.cos(psi), math.sin(psi)
    R = np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])
    M = K @ R @ np.linalg.inv(K_wide)
    return np.asarray(cv2.warpPerspective(img, M, (W, H), flags=cv2.INTER_LINEAR), np.uint8)


@pytest.mark.parametrize(("prior", "shift"), [("report", 40.0), ("seed", 40.0), ("report", 130.0)])
def test_homing_reports_the_turn_of_a_turned_view(prior: str, shift: float) -> None:
    img = photo()
    homing = VisualHoming(CAM, HomingConfig(heading_prior=prior))  # type: ignore[arg-type]
    target = homing.describe(window(img, 100))
    current = homing.describe(turned(img, shift))
    result = homing.home(current=current, target=target)
    assert result.ok
    # the camera turned right by ψ: the snapshot's scene lies fx·tan ψ to the left of the view's
    # centre, target − current = +shift there (and more towards the edges: the votes are
    # centre-equivalent, :func:`centre_shifts`, so every match says the same)
    assert result.shift_px == pytest.approx(shift, abs=2.0)
    assert result.inlier_shift_px == pytest.approx(shift, abs=2.0)
    assert result.shift_support > 0.5
    if shift > 100:  # the raw shifts u* − u of the inliers would have said much more
        raw = np.median(result.target_uv[:, 0] - result.current_uv[:, 0])
        assert raw > shift + 3.0
    # the homing turns left (ω_z > 0) or moves left (v_y > 0); without depth (every point at
    # the fallback depth Z) the two move the image alike (fx·ω_z and fx·v_y/Z) and the solve may
    # split it either way, never the other way
    vy, wz = result.twist_robot[1], result.twist_robot[5]
    assert CAM.fx * (wz + vy / CAM.depth.fallback_m) == pytest.approx(shift, rel=0.15)
    assert vy >= 0
    assert wz > -1e-3


def test_a_failed_homing_still_reports_the_vote() -> None:
    img = photo()
    homing = VisualHoming(CAM, HomingConfig(min_inliers=10_000))
    target = homing.describe(window(img, 100))
    result = homing.home(current=homing.describe(turned(img, -40.0)), target=target)
    assert not result.ok
    assert result.shift_px == pytest.approx(-40.0, abs=2.0)
    assert math.isnan(result.inlier_shift_px)


def test_centre_shifts_of_a_pure_turn_are_equal_everywhere() -> None:
    rng = np.random.default_rng(3)
    u = rng.uniform(0, W, 200)
    for turn_deg in (-25.0, -5.0, 0.0, 14.0, 25.0):
        psi = math.radians(turn_deg)
        u_star = CAM.cx + CAM.fx * np.tan(np.arctan((u - CAM.cx) / CAM.fx) + psi)
        shifts = centre_shifts(u, u_star, CAM.cx, CAM.fx)
        np.testing.assert_allclose(shifts, CAM.fx * math.tan(psi), atol=1e-6)
    # azimuths 90° or more apart have no centre shift
    assert math.isnan(float(centre_shifts(np.array([-2.0]), np.array([2.0]), 0.0, 1.0)[0]))


def test_bad_heading_options_are_refused() -> None:
    with pytest.raises(ConfigError, match="heading_prior"):
        HomingConfig(heading_prior="vote")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="heading_window"):
        HomingConfig(heading_window=0.0)
    with pytest.raises(ConfigError, match="heading_check_tolerance"):
        HomingConfig(heading_check_tolerance=0.0)
    with pytest.raises(ConfigError, match="heading_check_max_inliers"):
        HomingConfig(heading_check_max_inliers=-1)


def _seen_from(x: np.ndarray, y: np.ndarray, z: np.ndarray, turn: float, step: float) -> np.ndarray:
    """Pixels of camera points (x right, y down, z forward) in a camera stepped ``step`` m to
    the left and turned ``turn`` rad to the left: X₁ = X + t, then X' = X₁ cos Δ + Z sin Δ,
    Z' = −X₁ sin Δ + Z cos Δ (every azimuth grows by Δ)."""
    x1 = x + step
    xt, zt = x1 * math.cos(turn) + z * math.sin(turn), -x1 * math.sin(turn) + z * math.cos(turn)
    return np.stack([CAM.cx + CAM.fx * xt / zt, CAM.cy + CAM.fy * y / zt], 1)


def weak_wrong_consensus(seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Matches (current uv, target uv, current depth) where RANSAC's largest consensus is wrong:
    14 far points (8–12 m) of a snapshot turned 8° to the left, every one shifted fx·tan 8° ≈
    74 px at the centre (a sharp vote), and 20 near points of a snapshot turned 6° to the right
    and stepped 0.3 m to the left, whose centre shifts −fx·tan 6° + fx·t/Z scatter over
    −5…395 px (no mode). Returns the turn's shift too."""
    rng = np.random.default_rng(seed)
    u, v, z = rng.uniform(80, 560, 14), rng.uniform(40, 440, 14), rng.uniform(8.0, 12.0, 14)
    far = np.stack([u, v], 1)
    far_t = _seen_from((u - CAM.cx) / CAM.fx * z, (v - CAM.cy) / CAM.fy * z, z, math.radians(8), 0)
    zs = CAM.fx * 0.3 / rng.uniform(50.0, 450.0, 20)
    us, vs = rng.uniform(150, 500, 20), rng.uniform(40, 440, 20)
    near = np.stack([us, vs], 1)
    xs, ys = (us - CAM.cx) / CAM.fx * zs, (vs - CAM.cy) / CAM.fy * zs
    near_t = _seen_from(xs, ys, zs, math.radians(-6), 0.3)
    return (
        np.concatenate([far, near]),
        np.concatenate([far_t, near_t]),
        np.concatenate([z, zs]),
        CAM.fx * math.tan(math.radians(8)),
    )


def test_the_vote_checks_a_weak_twist_it_contradicts() -> None:
    cur, tgt, depth, turn_px = weak_wrong_consensus()
    valid = np.ones(depth.size, dtype=bool)
    plain = VisualHoming(CAM, HomingConfig(heading_prior="report")).home_matches(
        cur, tgt, depth, valid
    )
    checked = VisualHoming(CAM, HomingConfig(heading_prior="check")).home_matches(
        cur, tgt, depth, valid
    )
    assert plain.ok
    assert checked.ok
    assert plain.shift_px == pytest.approx(turn_px, abs=3.0)  # the vote is right …
    assert math.degrees(plain.pose_error()[2]) < -4.0  # … RANSAC's larger consensus is not
    assert not plain.heading_checked
    assert checked.heading_checked
    assert math.degrees(checked.pose_error()[2]) == pytest.approx(8.0, abs=1.0)
    assert checked.n_inliers >= 14
    # a homing with at least heading_check_max_inliers inliers is never second-guessed
    strong = VisualHoming(CAM, HomingConfig(heading_prior="check", heading_check_max_inliers=20))
    kept = strong.home_matches(cur, tgt, depth, valid)
    assert not kept.heading_checked
    np.testing.assert_allclose(kept.twist_robot, plain.twist_robot)


def test_the_check_leaves_a_twist_that_agrees_with_the_vote() -> None:
    img = photo()
    homing = VisualHoming(CAM, HomingConfig(heading_prior="check"))
    plain = VisualHoming(CAM, HomingConfig(heading_prior="report"))
    target, current = homing.describe(window(img, 100)), homing.describe(turned(img, 40.0))
    a, b = homing.home(current=current, target=target), plain.home(current=current, target=target)
    assert a.ok
    assert not a.heading_checked
    np.testing.assert_allclose(a.twist_robot, b.twist_robot)


def test_the_navigator_checks_a_ground_robots_twists_and_reports_a_boats() -> None:
    ground = Navigator(CAM, NavigatorConfig(variant="dense"))
    boat = Navigator(CAM, NavigatorConfig(variant="dense", robot="boat"))
    assert ground.homing.config.heading_prior == "check"
    assert boat.homing.config.heading_prior == "report"
    cur, tgt, depth, _ = weak_wrong_consensus()
    valid = np.ones(depth.size, dtype=bool)
    assert ground.homing.home_matches(cur, tgt, depth, valid).heading_checked
    assert not boat.homing.home_matches(cur, tgt, depth, valid).heading_checked
