"""Homing on real photographs: OpenCV's graffiti pair with its ground-truth homography.

``graf1.png``, ``graf3.png`` and ``H1to3p.xml`` (Mikolajczyk et al.'s affine-covariant dataset)
ship in the Debian package ``opencv-doc`` that ``scripts/setup.sh`` installs; Debian may store them
gzip-compressed. H1to3p maps graf1 pixels to graf3 pixels *on the wall plane*; a parked car in
front of the wall fills the bottom of graf1 (rows below about 470), where the homography does not
hold (its matches disagree with it by up to 8 px), so the strict 3 px check uses both images cropped
to the rows above it. Cropping from the top-left keeps pixel coordinates, so H1to3p still applies.
"""

from __future__ import annotations

import gzip
from functools import cache
from pathlib import Path

import cv2
import numpy as np
import pytest
from numpy.typing import NDArray

from snapnav import CameraModel
from snapnav.core.features import FeatureConfig
from snapnav.core.homing import HomingConfig, VisualHoming

DOC_ROOT = Path("/usr/share/doc/opencv-doc")
CAR_ROW = 470  # graf1 rows below this show the car, not the wall


def _find(name: str) -> bytes | None:
    """Bytes of a sample file under the opencv-doc tree, decompressing ``name.gz`` if needed."""
    if not DOC_ROOT.is_dir():
        return None
    for candidate in sorted(DOC_ROOT.rglob(f"{name}*")):
        if candidate.name == name:
            return candidate.read_bytes()
        if candidate.name == f"{name}.gz":
            return gzip.decompress(candidate.read_bytes())
    return None


@cache
def _graf() -> tuple[NDArray[np.uint8], NDArray[np.uint8], NDArray[np.float64]] | None:
    raw1, raw3, rawH = _find("graf1.png"), _find("graf3.png"), _find("H1to3p.xml")
    if raw1 is None or raw3 is None or rawH is None:
        return None
    img1 = np.asarray(cv2.imdecode(np.frombuffer(raw1, np.uint8), cv2.IMREAD_COLOR), np.uint8)
    img3 = np.asarray(cv2.imdecode(np.frombuffer(raw3, np.uint8), cv2.IMREAD_COLOR), np.uint8)
    fs = cv2.FileStorage(rawH.decode(), cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY)
    H = np.asarray(fs.getFirstTopLevelNode().mat(), dtype=np.float64)
    fs.release()
    return img1, img3, H


@pytest.fixture
def graf() -> tuple[NDArray[np.uint8], NDArray[np.uint8], NDArray[np.float64]]:
    data = _graf()
    if data is None:
        pytest.skip("OpenCV sample data missing: install opencv-doc (bash scripts/setup.sh)")
    return data


def _camera(img: NDArray[np.uint8]) -> CameraModel:
    h, w = img.shape[:2]
    return CameraModel(fx=float(w), fy=float(w), cx=(w - 1) / 2, cy=(h - 1) / 2, width=w, height=h)


def _gt_error(current_uv: NDArray[np.float64], target_uv: NDArray[np.float64],
              H: NDArray[np.float64]) -> NDArray[np.float64]:  # fmt: skip
    mapped = cv2.perspectiveTransform(current_uv.reshape(-1, 1, 2), H).reshape(-1, 2)
    return np.asarray(np.linalg.norm(mapped - target_uv, axis=1), dtype=np.float64)


def test_sample_data_is_readable(
    graf: tuple[NDArray[np.uint8], NDArray[np.uint8], NDArray[np.float64]],
) -> None:
    img1, img3, H = graf
    assert img1.shape == img3.shape == (640, 800, 3)
    assert H.shape == (3, 3)
    assert H[2, 2] == pytest.approx(1.0)


@pytest.mark.parametrize("normalize", ["none", "clahe"])
@pytest.mark.parametrize("feature_type", ["brisk", "fast_brisk", "orb", "akaze", "sift"])
def test_inliers_agree_with_ground_truth_homography(
    feature_type: str,
    normalize: str,
    graf: tuple[NDArray[np.uint8], NDArray[np.uint8], NDArray[np.float64]],
) -> None:
    img1, img3, H = graf
    wall1, wall3 = img1[:CAR_ROW].copy(), img3[:CAR_ROW].copy()
    # every keypoint: graf 1 → 3 is a 40° change of viewpoint, far beyond a repeat's; with the
    # default cap of 500 the inliers still agree with the homography, but AKAZE keeps only 10
    # (bench/homing.py measures the capped defaults on this pair, ``photo_viewpoint``).
    # CLAHE (the default) costs inliers on this pair (ORB 15 → 10, BRISK 109 → 99, SIFT 101 →
    # 109, measured) but not their agreement with the homography.
    cfg = HomingConfig(
        features=FeatureConfig(type=feature_type, max_features=None, normalize=normalize),  # type: ignore[arg-type]
        prefilter="homography", prefilter_threshold_px=2.0,
    )  # fmt: skip
    homing = VisualHoming(_camera(wall1), cfg)
    result = homing.home(homing.describe(wall1), homing.describe(wall3))
    assert result.ok, result.detail
    assert result.n_inliers >= (15 if normalize == "none" else 8)
    err = _gt_error(result.current_uv, result.target_uv, H)
    assert err.max() < 3.0
    assert np.median(err) < 1.5
    assert np.all(np.isfinite(result.twist_robot))
    assert 0.0 < result.magnitude < np.inf


def test_default_config_homes_on_the_graffiti_pair(
    graf: tuple[NDArray[np.uint8], NDArray[np.uint8], NDArray[np.float64]],
) -> None:
    """Default settings (BRISK, velocity RANSAC only): most inliers are true wall matches."""
    img1, img3, H = graf
    homing = VisualHoming(_camera(img1))
    result = homing.home(homing.describe(img1), homing.describe(img3))
    assert result.ok, result.detail
    err = _gt_error(result.current_uv, result.target_uv, H)
    wall = result.current_uv[:, 1] < CAR_ROW
    assert np.median(err[wall]) < 2.0
    assert np.mean(err[wall] < 3.0) > 0.8


def test_homing_to_itself_is_zero(
    graf: tuple[NDArray[np.uint8], NDArray[np.uint8], NDArray[np.float64]],
) -> None:
    img1, _, _ = graf
    homing = VisualHoming(_camera(img1))
    view = homing.describe(img1)
    result = homing.home(view, view)
    assert result.ok
    assert result.n_inliers == result.n_matches
    assert result.magnitude < 1e-9
