"""Guarantee 5 — never a wild command: whatever the Navigator is fed, its output is finite and
within the configured limits.

Hypothesis drives the *whole* Navigator (homing, supervisor, arbiter, robot model) in repeat with
sequences of frames from the synthetic point world, each possibly corrupted: NaN, inf, zero or
negative depths, NaN keypoint positions, empty views, a handful of points, random descriptors,
camera frames that ``describe`` rejects (wrong dtype, depth of the wrong size); stamps that
repeat, go back, jump or are not finite; operator commands that are absent, huge, NaN or inf.
Every step must return (no exception) a twist and actuator vector that are finite and inside the
limits of the configuration. (Images that describe into views of another feature type than the
map's are a configuration error, which raises; bad images against a map taught from images are
in ``test_guarantee_bad_frames.py``.)
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import snapnav
from snapnav.core.arbiter import ArbiterConfig, LimitsConfig
from snapnav.core.frame import Frame
from snapnav.core.navigator import Navigator, NavigatorConfig, NavigatorStep
from snapnav.core.path import MapMetadata, TaughtPath, Variant
from snapnav.core.view import View
from synthetic_world import PointWorld, Unicycle

CAMERA = snapnav.kinect_camera()
WORLD = PointWorld(CAMERA)
DT = 0.1
#: Tighter than the defaults, so that "within the limits" is not the arbiter's defaults by luck.
LIMITS = LimitsConfig(max_vx_mps=0.4, max_wz_radps=0.8, max_ax_mps2=0.8, max_alpha_radps2=3.0)


def taught(variant: Variant) -> TaughtPath:
    """A short taught path (3 s of a gentle left curve) in the synthetic world."""
    nav = Navigator(CAMERA, NavigatorConfig(variant=variant))
    path = TaughtPath(MapMetadata(camera=CAMERA, variant=variant))
    robot = Unicycle()
    nav.start_teach(path)
    for k in range(30):
        out = nav.teach_step(WORLD.view(*robot.pose, stamp=k * DT), (0.3, 0, 0, 0, 0, 0.1))
        robot.move(out.command.twist_robot[0], out.command.twist_robot[5], DT)
    nav.stop_teach()
    return path


PATHS: dict[str, TaughtPath] = {}


def path_of(variant: Variant) -> TaughtPath:
    if variant not in PATHS:
        PATHS[variant] = taught(variant)
    return PATHS[variant]


# -- corruptions -----------------------------------------------------------------------------------
CORRUPTIONS = (
    "none", "nan_depth", "inf_depth", "zero_depth", "negative_depth", "nan_uv", "inf_uv", "empty",
    "three_points", "random_descriptors", "image_uint16", "depth_wrong_size",
)  # fmt: skip


def corrupt(view: View, kind: str, rng: np.random.Generator) -> Frame | View:
    """``view`` damaged in one way (or replaced by an unusable camera frame)."""
    n = view.n
    some = rng.random(n) < 0.5
    if kind == "nan_depth":
        return dataclasses.replace(view, depth_m=np.where(some, np.nan, view.depth_m))
    if kind == "inf_depth":
        return dataclasses.replace(view, depth_m=np.where(some, np.inf, view.depth_m))
    if kind == "zero_depth":
        return dataclasses.replace(view, depth_m=np.where(some, 0.0, view.depth_m))
    if kind == "negative_depth":
        return dataclasses.replace(view, depth_m=-view.depth_m)
    if kind == "nan_uv":
        uv = view.uv.copy()
        uv[some] = np.nan
        return dataclasses.replace(view, uv=uv)
    if kind == "inf_uv":
        uv = view.uv.copy()
        uv[some, 0] = np.inf
        return dataclasses.replace(view, uv=uv)
    if kind == "empty":
        return View.empty("synthetic", view.image_width, view.image_height, 32, stamp=view.stamp)
    if kind == "three_points":
        return view.subset(np.arange(min(3, n)))
    if kind == "random_descriptors":
        desc = rng.integers(0, 256, view.descriptors.shape, dtype=np.uint8)
        return dataclasses.replace(view, descriptors=desc)
    stamp = float(view.stamp) if view.stamp is not None else 0.0
    h, w = CAMERA.height, CAMERA.width
    if kind == "image_uint16":
        return Frame(rng.integers(0, 65535, (h, w), dtype=np.uint16), stamp)
    if kind == "depth_wrong_size":
        return Frame(np.zeros((h, w), np.uint8), stamp, depth=np.ones((h // 2, w), np.float32))
    return view


# -- strategies ------------------------------------------------------------------------------------
STAMP_STEPS = st.one_of(
    st.just(DT),
    st.sampled_from([0.0, -0.3, 5.0, 1e-9, math.nan, math.inf, -math.inf]),
    st.floats(0.01, 0.5),
)
BAD_NUMBERS = st.sampled_from([math.nan, math.inf, -math.inf, 1e300, -1e300])
OPERATOR = st.one_of(
    st.none(),
    st.none(),
    st.lists(st.floats(-100.0, 100.0), min_size=6, max_size=6),
    st.lists(st.one_of(st.floats(-2.0, 2.0), BAD_NUMBERS), min_size=6, max_size=6),
)


@dataclass(frozen=True)
class Tick:
    dt: float
    pose: tuple[float, float, float]
    corruption: str
    operator: list[float] | None


@st.composite
def ticks(draw: st.DrawFn) -> Tick:
    pose = (
        draw(st.floats(-0.5, 3.0)),
        draw(st.floats(-0.5, 0.5)),
        draw(st.floats(-0.6, 0.6)),
    )
    clean = draw(st.booleans())  # half the frames are clean so that homing also succeeds
    corruption = "none" if clean else draw(st.sampled_from(CORRUPTIONS))
    return Tick(draw(STAMP_STEPS), pose, corruption, draw(OPERATOR))


@dataclass(frozen=True)
class Case:
    variant: Variant
    robot: str
    localize: bool
    follow: bool  # poses follow the commanded motion (closed loop) instead of the drawn poses
    seed: int
    ticks: list[Tick]


CASES = st.builds(
    Case,
    variant=st.sampled_from(["dense", "sparse"]),
    robot=st.sampled_from(["diff_drive", "boat"]),
    localize=st.booleans(),
    follow=st.booleans(),
    seed=st.integers(0, 2**16),
    ticks=st.lists(ticks(), min_size=1, max_size=25),
)


# -- the check -------------------------------------------------------------------------------------
def assert_safe(step: NavigatorStep, config: NavigatorConfig) -> None:
    twist, act = step.command.twist_robot, step.command.actuators
    assert twist.shape == (6,)
    assert np.all(np.isfinite(twist)), twist
    assert np.all(np.isfinite(act)), act
    lim = config.arbiter.limits
    assert abs(twist[0]) <= lim.max_vx_mps + 1e-9, twist
    assert abs(twist[5]) <= lim.max_wz_radps + 1e-9, twist
    assert np.all(twist[1:5] == 0.0), twist  # planar: (vx, 0, 0, 0, 0, ωz)
    if config.robot == "diff_drive":
        assert act.shape == (2,)
        assert np.all(np.abs(act) <= config.diff_drive.max_wheel_mps + 1e-9), act
    else:
        m = config.boat.model
        assert act.shape == (2,)
        assert np.all(act <= m.max_thrust_n + 1e-9), act
        assert np.all(act >= -m.max_reverse_thrust_n - 1e-9), act


def run_case(case: Case) -> tuple[int, int]:
    """Feed one case to a fresh Navigator; returns (steps checked, steps driving autonomously)."""
    config = NavigatorConfig(
        variant=case.variant,
        robot=case.robot,  # type: ignore[arg-type]
        arbiter=ArbiterConfig(limits=LIMITS),
    )
    nav = Navigator(CAMERA, config)
    nav.start_repeat(path_of(case.variant), localize=case.localize)
    rng = np.random.default_rng(case.seed)
    robot = Unicycle(*case.ticks[0].pose)
    t = 100.0
    driving = 0
    for tick in case.ticks:
        if math.isfinite(tick.dt):
            t += tick.dt
            stamp = t
        else:
            stamp = tick.dt  # a stamp that is not finite (the clock itself is left as it was)
        pose = robot.pose if case.follow else tick.pose
        frame = corrupt(WORLD.view(*pose, stamp=stamp), tick.corruption, rng)
        step = nav.step(frame, tick.operator)
        assert_safe(step, config)
        c = step.command.twist_robot
        robot.move(float(c[0]), float(c[5]), DT)
        driving += step.command.source == "autonomy" and abs(c[0]) > 0.0
    return len(case.ticks), driving


@settings(
    max_examples=200,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
@given(case=CASES)
def test_navigator_output_is_always_finite_and_within_the_limits(case: Case) -> None:
    checked, driving = run_case(case)
    assert checked == len(case.ticks)
    event("drives autonomously" if driving else "never drives")


def test_the_property_cases_do_drive_the_robot() -> None:
    """The property is not vacuous: a long case of the same kind (half the frames corrupted,
    stamps and operator commands bad now and then) drives the robot autonomously, safely."""
    rng = np.random.default_rng(11)
    for variant in ("dense", "sparse"):
        cases = []
        for _ in range(120):
            bad = rng.random() < 0.3
            kind = str(rng.choice(CORRUPTIONS)) if bad else "none"
            dt = DT if rng.random() > 0.05 else float(rng.choice([0.0, -0.3, math.nan]))
            op = [math.nan] * 6 if rng.random() < 0.05 else None
            cases.append(Tick(dt, (0.0, 0.0, 0.0), kind, op))
        case = Case(variant, "diff_drive", False, True, 3, cases)  # type: ignore[arg-type]
        checked, driving = run_case(case)
        assert checked == 120
        assert driving >= 15, variant  # the taught path is 3 s long: it finishes


def test_teach_output_is_finite_and_within_the_limits_with_nan_operator_commands() -> None:
    """Teaching with a joystick that sends NaN, inf and huge commands: the sent command is finite
    and clipped, and what is stored with each node is what was sent."""
    config = NavigatorConfig(variant="dense", arbiter=ArbiterConfig(limits=LIMITS))
    nav = Navigator(CAMERA, config)
    path = TaughtPath(MapMetadata(camera=CAMERA, variant="dense"))
    nav.start_teach(path)
    rng = np.random.default_rng(5)
    operators: list[Any] = [
        [0.3, 0, 0, 0, 0, 0.1],
        [math.nan, 0, 0, 0, 0, 0],
        [0.2, 0, 0, 0, 0, math.inf],
        [1e300, 0, 0, 0, 0, -1e300],
        None,
    ]
    sent = []
    for k in range(40):
        op = operators[int(rng.integers(len(operators)))]
        step = nav.teach_step(WORLD.view(0.02 * k, 0.0, 0.0, stamp=k * DT), op)
        assert_safe(step, config)
        sent.append(step.command.twist_robot)
    assert nav.stop_teach() == 40
    stored = np.array([path.command(i) for i in range(len(path))])
    np.testing.assert_array_equal(stored, np.array(sent))
    assert np.abs(stored[:, 0]).max() == pytest.approx(LIMITS.max_vx_mps)
