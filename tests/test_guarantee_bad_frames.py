"""Guarantee 3 — bad frames: a clear error or a failed homing, and through the Navigator a safe
command (dense: the recorded feed-forward only for ``dense_blind_s``, then a ramp to a stop;
sparse: a ramp to a stop).

The scene is a textured wall seen through a Kinect-like camera (640×480): good frames are that
image (described once), bad frames are camera frames that are black, saturated, uniform, tiny,
huge, of the wrong dtype or channels, or carry a depth image of the wrong size or dtype; NaN and
inf depth are missing measurements (the fallback depth), not errors. Stamps that repeat or go back
are rejected with an immediate stop. A degenerate match set on which OpenCV's USAC estimator raises
becomes a failed homing with its reason.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import cv2
import numpy as np
import pytest
from numpy.typing import NDArray

import snapnav
from snapnav.core.features import FeatureConfig
from snapnav.core.frame import Frame
from snapnav.core.homing import HomingConfig, VisualHoming, geometric_prefilter
from snapnav.core.homing.result import FailureReason
from snapnav.core.navigator import Navigator, NavigatorConfig, NavigatorStep
from snapnav.core.path import MapMetadata, TaughtPath, Variant
from snapnav.core.supervisor import SupervisorState, Trigger
from snapnav.core.view import View
from snapnav.errors import DepthError, ImageError, InputError

CAM = snapnav.kinect_camera()
H, W = CAM.height, CAM.width
DT = 0.1
RECORDED = (0.3, 0.0, 0.0, 0.0, 0.0, 0.0)
SAFETY = NavigatorConfig().arbiter.safety


def textured(seed: int = 0) -> NDArray[np.uint8]:
    """A 640×480 wall of random 8×8-pixel blocks (plenty of BRISK corners)."""
    rng = np.random.default_rng(seed)
    small = rng.integers(0, 256, (H // 8, W // 8), dtype=np.uint8)
    return np.kron(small, np.ones((8, 8), dtype=np.uint8))


def zoomed(image: NDArray[np.uint8], scale: float) -> NDArray[np.uint8]:
    """The image as seen from closer: the centre scaled up by ``scale``."""
    M = cv2.getRotationMatrix2D((W / 2.0, H / 2.0), 0.0, scale)
    return np.asarray(cv2.warpAffine(image, M, (W, H), flags=cv2.INTER_LINEAR), dtype=np.uint8)


WALL = textured()
HCFG = HomingConfig(features=FeatureConfig(max_features=300))
HOMING = VisualHoming(CAM, HCFG)
GOOD = HOMING.describe(WALL)


def good(stamp: float) -> View:
    return dataclasses.replace(GOOD, stamp=stamp)


#: Bad camera frames: (name, frame at a stamp, what describe says).
BAD_FRAMES: dict[str, tuple[Callable[[float], Frame], type[Exception] | None]] = {
    "black": (lambda t: Frame(np.zeros((H, W), np.uint8), t), None),
    "saturated": (lambda t: Frame(np.full((H, W), 255, np.uint8), t), None),
    "uniform_grey_bgr": (lambda t: Frame(np.full((H, W, 3), 128, np.uint8), t), None),
    "tiny": (lambda t: Frame(np.zeros((4, 4), np.uint8), t), ImageError),
    "empty": (lambda t: Frame(np.zeros((0, W), np.uint8), t), ImageError),
    "huge": (lambda t: Frame(np.zeros((3000, 4000), np.uint8), t), ImageError),
    "uint16": (lambda t: Frame(WALL.astype(np.uint16) * 256, t), ImageError),
    "float32": (lambda t: Frame(WALL.astype(np.float32) / 255, t), ImageError),
    "bool": (lambda t: Frame(WALL > 128, t), ImageError),
    "seven_channels": (lambda t: Frame(np.zeros((H, W, 7), np.uint8), t), ImageError),
    "depth_wrong_size": (
        lambda t: Frame(WALL, t, depth=np.ones((H // 2, W), np.float32)), DepthError
    ),
    "depth_int32": (lambda t: Frame(WALL, t, depth=np.ones((H, W), np.int32)), DepthError),
}  # fmt: skip


# -- describe and home -----------------------------------------------------------------------------
@pytest.mark.parametrize("kind", sorted(BAD_FRAMES))
def test_bad_frame_is_a_clear_error_or_a_failed_homing(kind: str) -> None:
    make, error = BAD_FRAMES[kind]
    frame = make(1.0)
    if error is not None:
        with pytest.raises(error) as info:
            HOMING.describe(frame.image, frame.depth, frame.stamp)
        assert isinstance(info.value, InputError)
        assert len(str(info.value)) > 20  # says what was wrong
        return
    view = HOMING.describe(frame.image, frame.depth, frame.stamp)
    assert view.n < 10
    result = HOMING.home(view, GOOD)
    assert not result.ok
    assert result.reason is FailureReason.TOO_FEW_FEATURES
    assert result.magnitude == math.inf


@pytest.mark.parametrize("depth_value", [math.nan, math.inf, -math.inf, 0.0])
def test_nan_or_inf_depth_is_missing_depth_not_an_error(depth_value: float) -> None:
    """Depth of NaN/inf/0 is a missing measurement (Kinect): the fallback depth; homing works."""
    view = HOMING.describe(WALL, np.full((H, W), depth_value, np.float32), 1.0)
    assert view.n == GOOD.n
    assert not view.depth_valid.any()
    assert np.all(view.depth_m == CAM.depth.fallback_m)
    result = HOMING.home(view, GOOD)
    assert result.ok
    assert result.fallback_fraction == 1.0
    assert result.magnitude < 0.01


# -- through the Navigator -------------------------------------------------------------------------
def dense_path(n: int = 60) -> TaughtPath:
    """A dense path along the wall: every node the wall, recorded command 0.3 m/s ahead."""
    path = TaughtPath(MapMetadata(camera=CAM, variant="dense"))
    for i in range(n):
        path.append(good(i * DT), i * DT, RECORDED)
    return path


def sparse_path() -> TaughtPath:
    """Two sparse nodes ahead of the robot (the wall seen from closer), so homing drives on."""
    path = TaughtPath(MapMetadata(camera=CAM, variant="sparse"))
    for i, scale in enumerate((1.25, 1.5)):
        path.append(HOMING.describe(zoomed(WALL, scale), None, float(i)), float(i))
    return path


PATHS = {"dense": dense_path(), "sparse": sparse_path()}


def repeat_with_bad_frames(
    variant: Variant, kind: str, good_s: float = 1.0, bad_s: float = 3.2
) -> tuple[list[NavigatorStep], float]:
    """Good frames for ``good_s``, then bad frames of ``kind``; (steps, last good stamp)."""
    nav = Navigator(CAM, NavigatorConfig(variant=variant, homing=HCFG, thumbnail_px=None))
    nav.start_repeat(PATHS[variant], localize=False)
    steps, t, last_ok = [], 10.0, math.nan
    for _ in range(round(good_s / DT)):
        step = nav.step(good(t))
        assert step.homing is not None
        assert step.homing.ok
        steps.append(step)
        last_ok, t = t, t + DT
    make, _ = BAD_FRAMES[kind]
    for _ in range(round(bad_s / DT)):
        step = nav.step(make(t))
        assert step.homing is None or not step.homing.ok  # None: stopped (LOST), no target
        steps.append(step)
        t += DT
    return steps, last_ok


@pytest.mark.parametrize("kind", sorted(BAD_FRAMES))
def test_dense_keeps_the_feed_forward_for_a_bounded_time_then_stops(kind: str) -> None:
    steps, last_ok = repeat_with_bad_frames("dense", kind)
    before = [s for s in steps if s.stamp <= last_ok]
    assert before[-1].command.twist_robot[0] == pytest.approx(RECORDED[0], abs=0.02)
    blind, ramp = SAFETY.dense_blind_s, SAFETY.stop_ramp_s
    previous = math.inf
    for s in steps:
        age = s.stamp - last_ok
        if age <= 0:
            continue
        vx = abs(s.command.twist_robot[0])
        assert np.all(np.isfinite(s.command.actuators))
        if age < blind - 1e-9:  # driving blind on the recorded command
            assert vx == pytest.approx(RECORDED[0], abs=0.02), (age, vx)
        elif age >= blind + ramp - 1e-6:  # then stopped, and it stays stopped
            assert vx <= 1e-12, (age, vx)  # (the end of the ramp, up to rounding of the ages)
            if age > blind + ramp + 1e-6:
                assert vx == 0.0, (age, vx)
                assert not s.command.actuators.any()
        else:  # on the ramp: never faster than the tick before
            assert vx <= previous + 1e-12
        previous = vx
    assert steps[-1].state is SupervisorState.LOST  # homing failed beyond lost_after_s


@pytest.mark.parametrize("kind", sorted(BAD_FRAMES))
def test_sparse_stops_when_homing_fails(kind: str) -> None:
    steps, last_ok = repeat_with_bad_frames("sparse", kind, bad_s=2.5)
    assert abs(steps[9].command.twist_robot[0]) > 0.1  # it was driving towards the node
    first_failure = last_ok + DT
    previous = np.full(2, math.inf)
    for s in steps:
        if s.stamp <= last_ok:
            continue
        age = s.stamp - first_failure
        speed = np.abs(s.command.twist_robot[[0, 5]])
        assert np.all(speed <= previous + 1e-12)  # falls from the first failed frame on
        if age >= SAFETY.stop_ramp_s - 1e-6:  # zero within stop_ramp_s of the first failure
            assert np.all(speed <= 1e-12), (age, speed)
            if age > SAFETY.stop_ramp_s + 1e-6:
                assert not speed.any(), (age, speed)
        previous = speed
    assert steps[-1].state is SupervisorState.LOST


def test_out_of_order_and_repeated_stamps_get_a_stop_and_the_run_goes_on() -> None:
    nav = Navigator(CAM, NavigatorConfig(variant="dense", homing=HCFG, thumbnail_px=None))
    nav.start_repeat(PATHS["dense"], localize=False)
    for k in range(10):
        out = nav.step(good(10.0 + k * DT))
    assert out.command.source == "autonomy"
    last = out.stamp
    for stamp in (last, last - 0.05, last - 5.0, math.nan, math.inf, -math.inf):
        out = nav.step(good(stamp))
        assert out.command.source == "stop"
        assert not out.command.twist_robot.any()
        assert not out.command.actuators.any()
        assert [e.trigger for e in out.events] == [Trigger.FRAME_REJECTED]
        assert out.homing is None  # the supervisor and the arbiter never saw it
        assert out.state is SupervisorState.REPEATING
    out = nav.step(good(last + DT))
    assert out.command.source == "autonomy"
    assert out.command.twist_robot[0] == pytest.approx(RECORDED[0], abs=0.02)


def test_bad_frames_during_teach() -> None:
    """Teaching through black, tiny, wrong-dtype and wrong-depth frames: the operator's command
    still goes out; frames describe rejects are not stored; a black frame is a dense node without
    keypoints (dense is a video: the node keeps its time and recorded command, and homing to it in
    repeat fails, which is blind driving) and never a sparse node (the sparse rule stores the last
    frame that still homed instead)."""
    kinds = ["black", "tiny", "uint16", "depth_wrong_size"]
    for variant, expected in (("dense", [0, 3, 4, 6, 8, 9]), ("sparse", [0, 4, 8])):
        nav = Navigator(CAM, NavigatorConfig(variant=variant, homing=HCFG, thumbnail_px=None))
        path = TaughtPath(MapMetadata(camera=CAM, variant=variant))  # type: ignore[arg-type]
        nav.start_teach(path)
        stored, described_failed = [], 0
        for k in range(12):
            t = k * DT
            frame: Frame | View = good(t) if k % 3 == 0 else BAD_FRAMES[kinds[k % 4]][0](t)
            step = nav.teach_step(frame, RECORDED)
            assert step.command.source == "operator"
            if k > 0:  # (the wheels cannot change speed in the first tick: no time step yet)
                np.testing.assert_array_equal(step.command.twist_robot, RECORDED)
            described_failed += any(e.trigger is Trigger.DESCRIBE_FAILED for e in step.events)
            if step.stored_node is not None:
                stored.append(k)
        nav.stop_teach()
        assert stored == expected, variant
        assert described_failed == 6  # tiny ×2, uint16 ×2, depth of the wrong size ×2
        stamps = [path.stamp(i) for i in range(len(path))]
        keypoints = [path.view(i).n for i in range(len(path))]
        if variant == "dense":
            assert stamps == pytest.approx([0.0, 0.3, 0.4, 0.6, 0.8, 0.9])
            assert keypoints == [GOOD.n, GOOD.n, 0, GOOD.n, 0, GOOD.n]
        else:  # homing to the last node failed at a black frame: the last good frame is stored
            assert stamps == pytest.approx([0.0, 0.3, 0.6])
            assert keypoints == [GOOD.n] * 3


# -- OpenCV's USAC on a degenerate match set -------------------------------------------------------
#: 9 matches on which OpenCV 4.x's USAC MAGSAC++ fundamental-matrix estimator raises
#: ``(-215:Assertion failed) !model.empty() in function 'setModelParameters'``
#: (the same set as ``tests/test_homing.py::DEGENERATE_F_SET``).
DEGENERATE_F_SET = np.array(
    [[6, 30, 4, 28], [47, 7, 49, 8], [10, 8, 12, 7], [44, 22, 44, 23], [9, 21, 9, 21],
     [8, 27, 9, 28], [20, 6, 21, 8], [39, 17, 40, 16], [11, 28, 12, 27]], dtype=np.float64,
)  # fmt: skip


def points_view(uv: NDArray[np.float64], stamp: float | None = None) -> View:
    n = uv.shape[0]
    desc = np.random.default_rng(0).integers(0, 256, (n, 64), dtype=np.uint8)
    return View(
        uv=uv.copy(), size=np.full(n, 10, np.float32), angle=np.zeros(n, np.float32),
        response=np.ones(n, np.float32), octave=np.zeros(n, np.int32), descriptors=desc,
        depth_m=np.full(n, 3.0), depth_valid=np.zeros(n, bool), feature_type="brisk",
        image_width=W, image_height=H, stamp=stamp,
    )  # fmt: skip


def usac_params() -> Any:
    params = cv2.UsacParams()
    params.threshold, params.confidence, params.maxIterations = 3.0, 0.999, 1000
    params.sampler, params.score = cv2.SAMPLING_UNIFORM, cv2.SCORE_METHOD_MAGSAC
    params.loMethod, params.final_polisher = cv2.LOCAL_OPTIM_SIGMA, cv2.MAGSAC
    params.loIterations, params.loSampleSize = 10, 14
    return params


def test_degenerate_match_set_makes_usac_raise_and_becomes_a_failed_homing() -> None:
    p, q = DEGENERATE_F_SET[:, :2].copy(), DEGENERATE_F_SET[:, 2:].copy()
    # 1. the raw OpenCV call raises on this set (this is what the guard is for)
    with pytest.raises(cv2.error, match=r"!model\.empty\(\)"):
        cv2.findFundamentalMat(p, q, usac_params())
    # 2. the guarded pre-filter turns it into a reason
    reason = geometric_prefilter(p, q, "fundamental")
    assert isinstance(reason, str)
    assert "!model.empty()" in reason
    # 3. through the Navigator (sparse, fundamental-matrix pre-filter): a failed homing with
    #    that reason on every frame, and a stop command — never an exception
    homing = HomingConfig(prefilter="fundamental", features=FeatureConfig(type="brisk"))
    config = NavigatorConfig(variant="sparse", homing=homing, thumbnail_px=None)
    path = TaughtPath(MapMetadata(camera=CAM, variant="sparse", feature_type="brisk"))
    path.append(points_view(q), 0.0)
    nav = Navigator(CAM, config)
    nav.start_repeat(path, localize=False)
    for k in range(5):
        out = nav.step(points_view(p, stamp=1.0 + k * DT))
        assert out.homing is not None
        assert not out.homing.ok
        assert out.homing.reason is FailureReason.ESTIMATOR_FAILED
        assert "!model.empty()" in out.homing.detail
        assert out.homing.magnitude == math.inf
        assert not out.command.twist_robot.any()


# -- images of a few pixels; stamps that are not numbers ------------------------------------------


@pytest.mark.parametrize("size", [1, 2, 3])
@pytest.mark.parametrize("detector", ["brisk", "orb", "akaze", "sift"])
def test_images_of_three_pixels_or_less_are_image_errors_or_empty_views(
    size: int, detector: str
) -> None:
    """Case: 1×1, 2×2 and 3×3 images (and a camera model that small) raised cv2.error out of
    ``describe``, ``snapnav home`` and ``Navigator.teach_step``. Now an ImageError naming the
    size, or an empty view, and through the Navigator a failed describe, never an exception."""
    cam = CAM.with_(width=size, height=size, cx=(size - 1) / 2, cy=(size - 1) / 2)
    image = np.random.default_rng(size).integers(0, 256, (size, size), dtype=np.uint8)
    config = FeatureConfig(type=detector)
    try:
        outcome = f"{snapnav.core.features.describe(image, camera=cam, config=config).n} features"
    except ImageError as exc:
        outcome = "ImageError naming the size" if f"{size}×{size}" in str(exc) else str(exc)
    assert outcome in ("0 features", "ImageError naming the size")
    nav = Navigator(cam, NavigatorConfig(homing=HomingConfig(features=config)))
    nav.start_teach(TaughtPath(MapMetadata(camera=cam)))
    for k in range(3):
        step = nav.teach_step(Frame(image, 0.1 * k), (0.2, 0, 0, 0, 0, 0))
        assert np.all(np.isfinite(step.command.twist_robot))


@pytest.mark.parametrize("size", [1, 2, 3])
def test_snapnav_home_on_tiny_images_is_a_one_line_error(tmp_path: Any, size: int) -> None:
    from typer.testing import CliRunner

    from snapnav import cli as cli_module

    cli_module._register_all()
    a, b = tmp_path / "a.png", tmp_path / "b.png"
    rng = np.random.default_rng(0)
    for f in (a, b):
        cv2.imwrite(str(f), rng.integers(0, 256, (size, size), dtype=np.uint8))
    result = CliRunner().invoke(cli_module.app, ["home", str(a), str(b)])
    assert result.exception is None or isinstance(result.exception, SystemExit), result.exception
    assert result.exit_code == 2, result.output
    assert len(result.stderr.strip().splitlines()) == 1
    assert f"{size}×{size}" in result.stderr


@pytest.mark.parametrize("stamp", [object(), "1.5", b"1", None, [1.0], True, 1 + 2j])
def test_a_stamp_that_is_not_a_number_is_an_input_error(stamp: Any) -> None:
    """Case: ``stamp=object()`` gave a bare TypeError out of the Navigator; the stamp is now
    coerced where it first enters, at Frame and View construction."""
    image = np.zeros((H, W), np.uint8)
    with pytest.raises(InputError, match="stamp must be a real number"):
        Frame(image, stamp)
    if stamp is not None:
        with pytest.raises(InputError, match="stamp must be a real number"):
            View.empty("brisk", W, H, stamp=stamp)
        with pytest.raises(InputError, match="stamp must be a real number"):
            HOMING.describe(WALL, None, stamp)


def test_numeric_stamps_of_any_kind_are_seconds() -> None:
    for stamp in (1, np.float32(1.5), np.int64(2), np.float64(math.nan), math.inf):
        frame = Frame(WALL, stamp)  # NaN and inf pass: the Navigator answers with a stop
        assert type(frame.stamp) is float


def test_a_stamp_far_in_the_future_is_a_rejected_jump_and_the_run_goes_on() -> None:
    """One stamp of 1e300 (or nanoseconds passed as seconds) used to make every later frame "go
    back": a stop for good. Now it is rejected as a jump and the next sane frame drives on."""
    nav = Navigator(CAM, NavigatorConfig(variant="dense", homing=HCFG, thumbnail_px=None))
    nav.start_repeat(PATHS["dense"], localize=False)
    for k in range(10):
        out = nav.step(good(10.0 + k * DT))
    last = out.stamp
    for wild in (1e300, last * 1e9):  # a corrupt stamp; the same clock in nanoseconds
        out = nav.step(good(wild))
        assert out.command.source == "stop"
        assert not out.command.twist_robot.any()
        assert [e.trigger for e in out.events] == [Trigger.FRAME_REJECTED]
        assert "clock jump" in out.events[0].reason
        last += DT
        out = nav.step(good(last))  # the next sane frame: not "before the previous one"
        assert out.command.source == "autonomy", out.command.notes
        assert out.state is SupervisorState.REPEATING


def test_a_clock_that_really_jumps_ahead_re_anchors_on_the_next_frame() -> None:
    """The camera's clock jumps 2 h ahead and stays there: the first frame is rejected as a jump,
    the next (agreeing with it) re-anchors the clock, and the supervisor and arbiter see the
    stamps continue one frame interval after the last good frame."""
    nav = Navigator(CAM, NavigatorConfig(variant="dense", homing=HCFG, thumbnail_px=None))
    nav.start_repeat(PATHS["dense"], localize=False)
    for k in range(10):
        out = nav.step(good(10.0 + k * DT))
    last, node = out.stamp, out.node_index
    jumped = last + 7200.0
    out = nav.step(good(jumped))
    assert out.command.source == "stop"
    out = nav.step(good(jumped + DT))
    assert Trigger.CLOCK_REANCHORED in [e.trigger for e in out.events]
    assert out.command.source == "autonomy"
    assert out.stamp == pytest.approx(last + DT)  # the internal clock went on by one interval
    assert out.node_index is not None
    assert node is not None
    assert 0 <= out.node_index - node <= 2  # the playback did not leap 2 h along the path
    for k in range(2, 6):
        out = nav.step(good(jumped + k * DT))
        assert out.command.source == "autonomy"
