"""Upright detectors and image normalisation before detection."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from numpy.typing import NDArray

from snapnav import CameraModel
from snapnav.core.features import (
    FeatureConfig,
    UprightDetector,
    create_detector,
    describe,
    detector_names,
    normalize_grey,
)
from snapnav.core.homing import HomingConfig, VisualHoming
from snapnav.errors import ConfigError

W, H = 320, 240
CAM = CameraModel(fx=300.0, fy=300.0, cx=159.5, cy=119.5, width=W, height=H)
CONTRIB = hasattr(cv2, "xfeatures2d")


@pytest.fixture
def texture() -> NDArray[np.uint8]:
    """Random rectangles and discs on grey (deterministic)."""
    rng = np.random.default_rng(0)
    img = np.full((H, W), 128, np.uint8)
    for _ in range(120):
        x, y = (int(v) for v in rng.integers(0, [W, H]))
        c = int(rng.integers(0, 256))
        if rng.random() < 0.5:
            w, h = (int(v) for v in rng.integers(6, 40, 2))
            cv2.rectangle(img, (x, y), (x + w, y + h), c, -1)
        else:
            cv2.circle(img, (x, y), int(rng.integers(4, 20)), c, -1)
    return img


def upright_names() -> list[str]:
    names = ["orb_upright", "akaze_upright"]
    return names + (["brisk_teblid", "orb_teblid", "star_brief"] if CONTRIB else [])


def test_the_upright_detectors_are_registered() -> None:
    assert set(upright_names()) <= set(detector_names())


@pytest.mark.parametrize("name", upright_names())
def test_upright_detectors_describe_at_orientation_zero(
    name: str, texture: NDArray[np.uint8]
) -> None:
    view = describe(texture, camera=CAM, config=FeatureConfig(type=name))
    assert view.feature_type == name
    assert view.n > 20
    assert view.descriptors.shape[0] == view.n
    assert view.is_binary
    if name != "akaze_upright":  # AKAZE reports no angle for its upright descriptor
        np.testing.assert_array_equal(view.angle, 0.0)


def test_an_upright_descriptor_ignores_the_estimated_orientation(
    texture: NDArray[np.uint8],
) -> None:
    """The same keypoints give the same descriptors whatever angle the detector estimated."""
    orb = cv2.ORB.create(nfeatures=300)
    upright = UprightDetector(orb, orb)
    _, a = upright.detectAndCompute(texture, None)
    kps = orb.detect(texture, None)
    _, steered = orb.compute(texture, kps)
    assert a is not None
    assert steered is not None
    assert a.shape == steered.shape
    assert not np.array_equal(a, steered)  # ORB itself steers by the estimated angle
    assert upright.descriptorSize() == 32
    assert upright.descriptorType() == cv2.CV_8U


def test_an_upright_detector_on_a_blank_image_gives_an_empty_view() -> None:
    view = describe(np.zeros((H, W), np.uint8), camera=CAM, config=FeatureConfig("orb_upright"))
    assert view.n == 0
    assert view.descriptors.shape == (0, 32)


def test_clahe_restores_the_local_contrast_of_a_dark_photograph() -> None:
    from skimage import data

    photo = cv2.cvtColor(data.astronaut(), cv2.COLOR_RGB2GRAY)
    dark = (photo.astype(np.float64) * 0.35).astype(np.uint8)
    eq = normalize_grey(dark, "clahe")
    assert eq.dtype == np.uint8
    assert eq.shape == dark.shape
    assert float(eq.std()) > 1.5 * float(dark.std())
    assert normalize_grey(photo, "none") is photo


def test_normalisation_is_an_option_of_the_feature_config(texture: NDArray[np.uint8]) -> None:
    dark = (texture.astype(np.float64) * 0.3).astype(np.uint8)
    plain = describe(dark, camera=CAM, config=FeatureConfig(normalize="none"))
    eq = describe(dark, camera=CAM, config=FeatureConfig(normalize="clahe"))
    assert eq.n > plain.n  # the dark image's weak corners are found again
    auto = describe(dark, camera=CAM, config=FeatureConfig())  # the default: CLAHE
    assert np.array_equal(auto.descriptors, eq.descriptors)
    assert create_detector(FeatureConfig(normalize="clahe")) is create_detector(FeatureConfig())
    with pytest.raises(ConfigError, match="normalize"):
        FeatureConfig(normalize="histogram")  # type: ignore[arg-type]


@pytest.mark.parametrize("name", upright_names())
def test_upright_detectors_home_under_a_darker_exposure(
    name: str, texture: NDArray[np.uint8]
) -> None:
    homing = VisualHoming(CAM, HomingConfig(features=FeatureConfig(name, normalize="clahe")))
    shifted = np.roll(texture, 12, axis=1)
    dark = np.asarray(np.clip(shifted.astype(np.float64) * 0.4 + 10, 0, 255), np.uint8)
    result = homing.home(current=homing.describe(dark), target=homing.describe(texture))
    assert result.ok
    assert result.shift_px == pytest.approx(-12.0, abs=2.0)


@pytest.mark.parametrize("level", [3, 252])
@pytest.mark.parametrize("name", ["brisk", "orb_upright"])
def test_clahe_finds_nothing_in_a_frame_too_dark_or_washed_out(
    level: int, name: str, texture: NDArray[np.uint8]
) -> None:
    """Equalisation must not turn sensor noise into features: a lens-capped or blinded frame
    is still a failed homing (and so a stop), not a twist."""
    rng = np.random.default_rng(level)
    frame = np.asarray(np.clip(rng.normal(level, 2.0, (H, W)), 0, 255), np.uint8)
    homing = VisualHoming(CAM, HomingConfig(features=FeatureConfig(name, normalize="clahe")))
    result = homing.home(current=homing.describe(frame), target=homing.describe(texture))
    assert not result.ok
    assert not result.twist_robot.any()
