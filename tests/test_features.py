"""Feature detection and ``describe``: registry, input checks, depth per keypoint, distortion."""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from typing import Any

import cv2
import numpy as np
import pytest
from numpy.typing import NDArray

from snapnav import CameraModel, DepthModel, FailureReason, View
from snapnav.core.features import (
    Detector,
    FeatureConfig,
    create_detector,
    describe,
    detector_names,
    register_detector,
    sample_depth,
)
from snapnav.core.homing import HomingConfig, VisualHoming
from snapnav.errors import ConfigError, DepthError, ImageError

W, H = 320, 240


@pytest.fixture
def cam() -> CameraModel:
    return CameraModel(fx=300.0, fy=300.0, cx=159.5, cy=119.5, width=W, height=H,
                       depth=DepthModel(0.5, 4.0, 3.0, 0.001))  # fmt: skip


@pytest.fixture
def texture() -> NDArray[np.uint8]:
    """A 240×320 grey image of random rectangles and discs: plenty of corners, deterministic."""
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


def test_registry_has_the_detectors() -> None:
    assert {"brisk", "orb", "akaze", "sift", "fast_brisk", "fast_orb"} <= set(detector_names())
    assert FeatureConfig().type == "fast_brisk"


@pytest.mark.parametrize("name", ["brisk", "orb", "akaze", "sift", "fast_brisk", "fast_orb"])
def test_each_detector_describes(name: str, cam: CameraModel, texture: NDArray[np.uint8]) -> None:
    view = describe(texture, camera=cam, config=FeatureConfig(type=name))
    assert view.feature_type == name
    assert view.n > 20
    assert view.uv.shape == (view.n, 2)
    assert view.descriptors.shape[0] == view.n
    assert view.is_binary == (name != "sift")
    assert np.all(cam.in_image(view.uv))
    assert not view.depth_valid.any()
    np.testing.assert_array_equal(view.depth_m, 3.0)


def test_register_a_custom_detector(cam: CameraModel, texture: NDArray[np.uint8]) -> None:
    def fast_brief(params: Mapping[str, Any], max_features: int | None) -> Detector:
        det: Detector = cv2.ORB.create(nfeatures=max_features or 200, **params)
        return det

    register_detector("test-orb200", fast_brief)
    assert "test-orb200" in detector_names()
    view = describe(
        texture, camera=cam, config=FeatureConfig(type="test-orb200", max_features=None)
    )
    assert 0 < view.n <= 200  # without a cap the factory's own budget of 200
    assert view.feature_type == "test-orb200"


def test_detectors_are_cached_per_configuration() -> None:
    a = create_detector(FeatureConfig(type="orb", params={"nfeatures": 300}))
    b = create_detector(FeatureConfig(type="orb", params={"nfeatures": 300}))
    c = create_detector(FeatureConfig(type="orb", params={"nfeatures": 301}))
    assert a is b
    assert a is not c


def test_unknown_type_and_bad_params_raise_config_error() -> None:
    with pytest.raises(ConfigError, match="unknown feature type"):
        create_detector(FeatureConfig(type="surf"))
    with pytest.raises(ConfigError, match="cannot create"):
        create_detector(FeatureConfig(type="brisk", params={"no_such_option": 1}))
    with pytest.raises(ConfigError):
        FeatureConfig(max_features=0)


def test_max_features_without_a_grid_keeps_the_strongest(
    cam: CameraModel, texture: NDArray[np.uint8]
) -> None:
    full = describe(texture, camera=cam, config=FeatureConfig(max_features=None))
    capped = describe(texture, camera=cam, config=FeatureConfig(max_features=25, grid=None))
    assert full.n > 25
    assert capped.n == 25
    threshold = np.sort(full.response)[-25]
    assert capped.response.min() >= threshold


def test_the_grid_cap_keeps_every_cells_strongest(
    cam: CameraModel, texture: NDArray[np.uint8]
) -> None:
    full = describe(texture, camera=cam, config=FeatureConfig(max_features=None))
    grid = (4, 3)
    capped = describe(texture, camera=cam, config=FeatureConfig(max_features=24, grid=grid))
    assert capped.n == 24

    def cells(v: View) -> NDArray[np.intp]:
        cx = np.minimum((v.uv[:, 0] * grid[0] / W).astype(np.intp), grid[0] - 1)
        cy = np.minimum((v.uv[:, 1] * grid[1] / H).astype(np.intp), grid[1] - 1)
        return np.asarray(cy * grid[0] + cx)

    have = cells(full)
    for cell in np.unique(have):  # each cell with keypoints keeps its strongest (12 cells, 24)
        strongest = full.uv[have == cell][np.argmax(full.response[have == cell])]
        assert np.any(np.all(np.isclose(capped.uv, strongest), axis=1))
    # a grid spreads the points: more cells covered than by the strongest 24 of the image
    strongest = describe(texture, camera=cam, config=FeatureConfig(max_features=24, grid=None))
    assert len(np.unique(cells(capped))) >= len(np.unique(cells(strongest)))


def test_selecting_before_describing_gives_the_descriptors_of_the_whole_image(
    cam: CameraModel, texture: NDArray[np.uint8]
) -> None:
    """BRISK describes only the kept keypoints, and their descriptors are those it computes
    when it describes every keypoint of the image (OpenCV's ``compute`` on ``detect``'s
    keypoints equals ``detectAndCompute``)."""
    full = describe(texture, camera=cam, config=FeatureConfig(max_features=None))
    capped = describe(texture, camera=cam, config=FeatureConfig(max_features=40))
    assert capped.n == 40
    for uv, desc in zip(capped.uv, capped.descriptors, strict=True):
        same = np.flatnonzero(np.all(np.isclose(full.uv, uv), axis=1))
        assert any(np.array_equal(full.descriptors[i], desc) for i in same)


def test_grid_must_be_two_positive_ints() -> None:
    with pytest.raises(ConfigError, match="grid"):
        FeatureConfig(grid=(0, 3))
    with pytest.raises(ConfigError, match="grid"):
        FeatureConfig(grid=(8,))  # type: ignore[arg-type]
    assert FeatureConfig(grid=[4, 3]).grid == (4, 3)  # type: ignore[arg-type]


def test_bgr_is_converted_to_grey(cam: CameraModel, texture: NDArray[np.uint8]) -> None:
    bgr = np.dstack([texture] * 3)
    a, b = describe(texture, camera=cam), describe(bgr, camera=cam)
    np.testing.assert_array_equal(a.uv, b.uv)
    np.testing.assert_array_equal(a.descriptors, b.descriptors)


def test_stamp_is_copied(cam: CameraModel, texture: NDArray[np.uint8]) -> None:
    assert describe(texture, camera=cam, stamp=12.5).stamp == 12.5


@pytest.mark.parametrize(
    ("image", "match"),
    [
        (np.zeros((0, 0), np.uint8), "empty"),
        (np.zeros((H, W), np.float32), "uint8"),
        (np.zeros((H, W), np.uint16), "uint8"),
        (np.zeros((H, W, 4), np.uint8), "shape"),
        (np.zeros((H, W, 3, 1), np.uint8), "shape"),
        (np.zeros((H // 2, W), np.uint8), "camera model"),
    ],
)
def test_bad_images_raise(image: NDArray[Any], match: str, cam: CameraModel) -> None:
    with pytest.raises(ImageError, match=match):
        describe(image, camera=cam)


def test_non_array_image_raises(cam: CameraModel) -> None:
    with pytest.raises(ImageError, match="numpy array"):
        describe([[0, 1], [2, 3]], camera=cam)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("depth", "match"),
    [
        (np.ones((H, W // 2), np.float32), "shape"),
        (np.ones((H, W), np.int32), "dtype"),
        (np.ones((H, W), np.uint8), "dtype"),
    ],
)
def test_bad_depth_raises(
    depth: NDArray[Any], match: str, cam: CameraModel, texture: NDArray[np.uint8]
) -> None:
    with pytest.raises(DepthError, match=match):
        describe(texture, depth, camera=cam)


def test_black_and_uniform_images_give_empty_views(cam: CameraModel) -> None:
    for value in (0, 200):
        view = describe(np.full((H, W), value, np.uint8), camera=cam)
        assert view.n == 0
        assert view.descriptors.shape == (0, 64)
    sift = describe(np.zeros((H, W), np.uint8), camera=cam, config=FeatureConfig(type="sift"))
    assert sift.descriptors.dtype == np.float32


def test_black_image_homing_is_too_few_features(
    cam: CameraModel, texture: NDArray[np.uint8]
) -> None:
    homing = VisualHoming(cam)
    result = homing.home(homing.describe(np.zeros((H, W), np.uint8)), homing.describe(texture))
    assert not result.ok
    assert result.reason is FailureReason.TOO_FEW_FEATURES
    assert result.n_current_features == 0


def test_float_depth_in_metres(cam: CameraModel, texture: NDArray[np.uint8]) -> None:
    depth = np.full((H, W), 2.0, np.float32)
    depth[:, W // 2 :] = 3.5
    view = describe(texture, depth, camera=cam)
    assert view.depth_valid.all()
    left = view.uv[:, 0] < W // 2 - 3
    right = view.uv[:, 0] > W // 2 + 3
    np.testing.assert_allclose(view.depth_m[left], 2.0)
    np.testing.assert_allclose(view.depth_m[right], 3.5)
    assert view.fallback_fraction == 0.0


def test_uint16_depth_is_scaled(cam: CameraModel, texture: NDArray[np.uint8]) -> None:
    depth = np.full((H, W), 1500, np.uint16)  # millimetres, camera scale 0.001
    view = describe(texture, depth, camera=cam)
    np.testing.assert_allclose(view.depth_m, 1.5)
    assert view.depth_valid.all()


def test_missing_and_out_of_range_depth_fall_back(
    cam: CameraModel, texture: NDArray[np.uint8]
) -> None:
    depth = np.full((H, W), 2.0, np.float64)
    depth[: H // 4] = np.nan  # Kinect: no measurement
    depth[H // 4 : H // 2] = 0.0  # OpenNI: no measurement
    depth[H // 2 : 3 * H // 4] = 9.0  # beyond max_m
    view = describe(texture, depth, camera=cam)
    v = view.uv[:, 1]
    missing = v < H / 2 - 3
    far = (v > H / 2 + 3) & (v < 3 * H / 4 - 3)
    good = v > 3 * H / 4 + 3
    assert not view.depth_valid[missing | far].any()
    np.testing.assert_array_equal(view.depth_m[missing | far], 3.0)
    assert view.depth_valid[good].all()
    np.testing.assert_allclose(view.depth_m[good], 2.0)
    assert 0.0 < view.fallback_fraction < 1.0


@pytest.mark.parametrize("fill", [np.nan, np.inf, 0.0])
def test_all_missing_depth_is_all_fallback(
    fill: float, cam: CameraModel, texture: NDArray[np.uint8]
) -> None:
    view = describe(texture, np.full((H, W), fill, np.float32), camera=cam)
    assert view.n > 0
    assert view.fallback_fraction == 1.0
    np.testing.assert_array_equal(view.depth_m, cam.depth.fallback_m)


def test_depth_median_ignores_holes_and_outliers(cam: CameraModel) -> None:
    depth = np.full((20, 20), 2.0, np.float32)
    depth[9, 9] = np.nan
    depth[10, 10] = 0.0
    depth[9, 10] = 3.9  # a single outlier within range
    d, ok = sample_depth(depth, np.array([[10.0, 10.0], [0.0, 0.0], [19.4, 19.4]]), cam)
    np.testing.assert_allclose(d, 2.0)
    assert ok.all()


def test_depth_median_of_even_count_is_the_mean_of_the_middle_two(cam: CameraModel) -> None:
    depth = np.full((5, 5), np.nan, np.float32)
    depth[0, 0], depth[4, 4] = 1.0, 2.0
    d, ok = sample_depth(depth, np.array([[2.0, 2.0]]), cam)
    assert ok[0]
    assert d[0] == pytest.approx(1.5)


def test_distorted_keypoints_are_undistorted(texture: NDArray[np.uint8]) -> None:
    plain = CameraModel(fx=300.0, fy=300.0, cx=159.5, cy=119.5, width=W, height=H)
    dist = plain.with_(distortion=(-0.25, 0.08, 0.0, 0.0))
    a, b = describe(texture, camera=plain), describe(texture, camera=dist)
    np.testing.assert_array_equal(a.descriptors, b.descriptors)
    expected = cv2.undistortPoints(a.uv.reshape(-1, 1, 2), dist.K, np.array(dist.distortion),
                                   P=dist.K).reshape(-1, 2)  # fmt: skip
    np.testing.assert_allclose(b.uv, expected, atol=1e-9)
    far = np.hypot(a.uv[:, 0] - 159.5, a.uv[:, 1] - 119.5) > 100
    assert np.all(np.hypot(*(b.uv - a.uv)[far].T) > 0.5)  # barrel distortion moves edges out


def test_depth_is_sampled_at_the_raw_position(texture: NDArray[np.uint8]) -> None:
    """The depth image is registered to the raw image, so undistortion must not shift sampling."""
    cam = CameraModel(fx=300.0, fy=300.0, cx=159.5, cy=119.5, width=W, height=H,
                      distortion=(-0.3, 0.1, 0.0, 0.0))  # fmt: skip
    depth = np.full((H, W), 1.0, np.float32)
    depth[:, : W // 2] = 2.0
    view = describe(texture, depth, camera=cam)
    raw = describe(texture, camera=cam.with_(distortion=()))
    np.testing.assert_array_equal(
        view.depth_m[np.abs(raw.uv[:, 0] - W / 2) > 3],
        np.where(raw.uv[:, 0] < W / 2, 2.0, 1.0)[np.abs(raw.uv[:, 0] - W / 2) > 3],
    )


def test_view_round_trip_types(cam: CameraModel, texture: NDArray[np.uint8]) -> None:
    view = describe(texture, camera=cam)
    assert isinstance(view, View)
    assert view.uv.dtype == np.float64
    assert view.size.dtype == view.angle.dtype == view.response.dtype == np.float32
    assert view.octave.dtype == np.int32
    assert view.depth_m.dtype == np.float64


@pytest.mark.parametrize("name", ["fast_brisk", "fast_orb"])
def test_pyramid_corner_detectors_on_blank_and_too_small_images(
    name: str, cam: CameraModel
) -> None:
    """A uniform frame has no corners (an empty view, no error); a frame smaller than the
    descriptor's pattern is an ImageError naming the size, not an OpenCV exception."""
    cfg = FeatureConfig(type=name)
    assert describe(np.full((cam.height, cam.width), 90, np.uint8), camera=cam, config=cfg).n == 0
    small = cam.with_(width=40, height=30, cx=20.0, cy=15.0)
    with pytest.raises(ImageError, match="too small"):
        describe(np.zeros((30, 40), np.uint8), camera=small, config=cfg)


@pytest.mark.parametrize("name", ["fast_brisk", "fast_orb"])
def test_downscale_finds_the_same_corners_in_full_image_pixels(
    name: str, texture: NDArray[np.uint8]
) -> None:
    """``downscale=2`` finds and describes corners on the image reduced by 2 and reports them
    in the full image's pixels: each lies where the full-resolution detector found one (within
    2 px for most), with twice the keypoint size, and its depth is sampled there."""
    big = cv2.resize(texture, (2 * W, 2 * H), interpolation=cv2.INTER_CUBIC)
    cam2 = CameraModel(fx=600.0, fy=600.0, cx=319.5, cy=239.5, width=2 * W, height=2 * H,
                       depth=DepthModel(0.5, 4.0, 3.0, 0.001))  # fmt: skip
    depth = np.tile(np.linspace(1.0, 3.0, 2 * W, dtype=np.float32), (2 * H, 1))
    full = describe(big, depth, camera=cam2, config=FeatureConfig(type=name, max_features=None))
    half_cfg = FeatureConfig(type=name, params={"downscale": 2}, max_features=None)
    half = describe(big, depth, camera=cam2, config=half_cfg)
    assert half.n > 50
    offsets = half.uv[:, None, :] - full.uv[None, :, :]
    nearest = offsets[np.arange(half.n), np.linalg.norm(offsets, axis=2).argmin(axis=1)]
    dist = np.linalg.norm(nearest, axis=1)
    assert np.median(dist) <= 1.5
    assert np.mean(dist <= 3.0) > 0.85
    # no bias: reduced-image pixel centres mapped as d·(u + ½) − ½ (d·u would be 0.5 px off)
    assert np.linalg.norm(nearest[dist <= 3.0].mean(axis=0)) < 0.3
    level0 = half.octave == 0
    same = full.size[full.octave == 0][0]
    np.testing.assert_allclose(half.size[level0], 2 * same)
    np.testing.assert_allclose(half.depth_m, 1.0 + 2.0 * half.uv[:, 0] / (2 * W - 1), atol=0.02)
    assert half.thumbnail is not None
    assert half.thumbnail.shape == full.thumbnail.shape


def test_downscale_homes_a_shifted_view() -> None:
    """Homing between two views described with ``downscale=2`` matches the same places: a
    frame shifted 12 px right gives matches displaced 12 px in full image pixels."""
    rng = np.random.default_rng(3)
    img = cv2.GaussianBlur(rng.integers(0, 256, (520, 680), dtype=np.uint8), (0, 0), 2.0)
    cam = CameraModel(fx=525.0, fy=525.0, cx=319.5, cy=239.5, width=640, height=480)
    homing = VisualHoming(cam, HomingConfig(features=FeatureConfig(params={"downscale": 2})))
    snapshot = homing.describe(np.ascontiguousarray(img[20:500, 20:660]))
    current = homing.describe(np.ascontiguousarray(img[20:500, 8:648]))  # the scene 12 px right
    r = homing.home(current, snapshot)
    assert r.ok
    assert r.n_inliers > 30
    shift = np.median(r.current_uv - r.target_uv, axis=0)
    assert abs(shift[0] - 12.0) < 1.0
    assert abs(shift[1]) < 1.0


@pytest.mark.parametrize("bad", [0, 5, 1.5, "2"])
def test_downscale_must_be_a_small_integer(bad: Any) -> None:
    with pytest.raises(ConfigError, match="downscale"):
        create_detector(FeatureConfig(type="fast_brisk", params={"downscale": bad}))


def test_a_navigator_warns_when_the_map_was_described_at_another_downscale(
    texture: NDArray[np.uint8], cam: CameraModel
) -> None:
    """Snapshots described on the image reduced by 2, repeated by a navigator that describes
    the full image: the keypoint sizes give it away and a warning names the factor to set."""
    from snapnav import Frame, MapMetadata, Navigator, NavigatorConfig, TaughtPath
    from snapnav.core.features import taught_downscale

    half = HomingConfig(features=FeatureConfig(params={"downscale": 2}))
    teacher = Navigator(cam, NavigatorConfig(variant="dense", homing=half))
    path = TaughtPath(MapMetadata(camera=cam, variant="dense"))
    teacher.start_teach(path)
    for k in range(3):
        teacher.teach_step(
            Frame(np.roll(texture, 2 * k, axis=1), 0.5 * k), np.array([0.2, 0, 0, 0, 0, 0.0])
        )
    teacher.stop_teach()
    assert taught_downscale(path.view(0), teacher.homing.detector) == 2
    nav = Navigator(cam, NavigatorConfig(variant="dense"))
    nav.start_repeat(path)
    with pytest.warns(UserWarning, match="reduced by 2"):  # checked with the first frame
        nav.step(Frame(texture, 10.0))
    same = Navigator(cam, NavigatorConfig(variant="dense", homing=half))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        same.start_repeat(path)
        same.step(Frame(texture, 10.0))


def test_a_forked_child_builds_its_own_extractors(
    cam: CameraModel, texture: NDArray[np.uint8]
) -> None:
    """BRISK's extractor is built on a worker thread; a process forked after that thread
    started (a multiprocessing pool) gets a worker of its own and describes as the parent."""
    import multiprocessing

    describe(texture, camera=cam, config=FeatureConfig())  # starts the parent's worker
    cfg = FeatureConfig(params={"threshold": 25})  # a detector the child must build anew
    ctx = multiprocessing.get_context("fork")
    with ctx.Pool(1) as pool:
        n = pool.apply_async(_describe_count, (texture, cam, 25)).get(timeout=60)
    assert n == describe(texture, camera=cam, config=cfg).n > 0


def _describe_count(image: NDArray[np.uint8], cam: CameraModel, threshold: int) -> int:
    cfg = FeatureConfig(params={"threshold": threshold})
    return describe(image, camera=cam, config=cfg).n


def test_an_image_too_small_for_its_downscale_says_so(cam: CameraModel) -> None:
    """A 320×240 frame reduced by 4 is 80×60, less than fast_orb's 63-pixel pattern needs in
    height: an ImageError names the full and the reduced size, never an OpenCV exception."""
    cfg = FeatureConfig(type="fast_orb", params={"downscale": 4})
    with pytest.raises(ImageError, match=r"320×240 image reduced by 4 \(80×60\) is too small"):
        describe(np.zeros((cam.height, cam.width), np.uint8), camera=cam, config=cfg)
