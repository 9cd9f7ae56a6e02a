"""The heading prior: histogram voting of horizontal shifts, reported and used as a seed."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from skimage import data

from snapnav.core.camera import CameraModel
from snapnav.core.homing import HomingConfig, VisualHoming
from snapnav.core.homing.heading import vote_horizontal_shift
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


def test_the_bin_scales_with_the_image_width() -> None:
    du = np.r_[np.full(10, 100.0), np.full(12, 112.0)]  # one bin apart at 640, the same at 1280
    assert vote_horizontal_shift(du, 640, bin_px=4.0).shift_px == pytest.approx(112.0)  # type: ignore[union-attr]
    wide = vote_horizontal_shift(du, 1280, bin_px=4.0)
    assert wide is not None
    assert 100.0 <= wide.shift_px <= 112.0


@pytest.mark.parametrize("prior", ["report", "seed"])
def test_homing_reports_the_shift_of_a_sideways_view(prior: str) -> None:
    img = photo()
    homing = VisualHoming(CAM, HomingConfig(heading_prior=prior))  # type: ignore[arg-type]
    target = homing.describe(window(img, 100))
    result = homing.home(current=homing.describe(window(img, 140)), target=target)
    assert result.ok
    # the snapshot's scene sits 40 px to the right in the current view: target − current = +40…
    assert result.shift_px == pytest.approx(40.0, abs=2.0)
    assert result.inlier_shift_px == pytest.approx(40.0, abs=2.0)
    assert result.shift_support > 0.5
    # …so the homing moves the scene 40 px to the right, as the vote says: by turning left
    # (ω_z > 0) or moving left (v_y > 0). Without depth (every point at the fallback depth Z)
    # the two move the image alike (fx·ω_z and fx·v_y/Z), and the solve may split it either way
    vy, wz = result.twist_robot[1], result.twist_robot[5]
    assert CAM.fx * (wz + vy / CAM.depth.fallback_m) == pytest.approx(40.0, rel=0.1)
    assert vy >= 0  # neither part points the other way
    assert wz > -1e-3


def test_a_failed_homing_still_reports_the_vote() -> None:
    img = photo()
    homing = VisualHoming(CAM, HomingConfig(min_inliers=10_000))
    target = homing.describe(window(img, 100))
    result = homing.home(current=homing.describe(window(img, 60)), target=target)
    assert not result.ok
    assert result.shift_px == pytest.approx(-40.0, abs=2.0)
    assert math.isnan(result.inlier_shift_px)


def test_bad_heading_options_are_refused() -> None:
    with pytest.raises(ConfigError, match="heading_prior"):
        HomingConfig(heading_prior="vote")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="heading_window"):
        HomingConfig(heading_window=0.0)
