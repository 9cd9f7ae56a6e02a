"""The obstacle stage (snapnav.core.arbiter.safety): perception on ray-cast depth images, the
braking curve, the stop latch and its release, closed loops on a unicycle with ground truth,
and properties over generated (also malformed) depth images and commands."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from depth_world import holes, noisy, person, render_depth
from snapnav.core.arbiter import (
    Arbiter,
    ArbiterConfig,
    ArbiterInput,
    ArbiterMode,
    DepthScanner,
    LimitsConfig,
    ObstacleConfig,
    ObstacleStage,
    Planar,
    allowed_speed,
    rate_limit,
    stopping_distance,
)
from snapnav.core.arbiter.safety import along_arc, along_path, corridor_for
from snapnav.core.camera import kinect_camera
from snapnav.errors import ConfigError, InputError

CAM = kinect_camera((0.1, 0.0, 0.3))
SMALL = CAM.with_(fx=CAM.fx / 4, fy=CAM.fy / 4, cx=79.5, cy=59.5, width=160, height=120)
CFG = ObstacleConfig()
LIM = LimitsConfig()
CAMERA_TO_FRONT = CFG.front_m - 0.1  # the camera is 0.1 m ahead of the origin, the front 0.25


def test_braking_curve_is_the_inverse_of_the_stopping_distance() -> None:
    for d in (0.41, 0.5, 0.8, 1.3, 3.0):
        v = allowed_speed(d, CFG)
        assert stopping_distance(v, CFG) == pytest.approx(d, abs=1e-9)
    assert allowed_speed(CFG.clearance_m, CFG) == 0.0
    assert allowed_speed(math.nan, CFG) == 0.0


def test_along_arc_right_turn_and_behind() -> None:
    s, e = along_arc(np.array([1.0, -0.5]), np.array([-1.0, 0.0]), -1.0)
    assert s[0] == pytest.approx(math.pi / 2)
    assert e[0] == pytest.approx(0.0, abs=1e-12)
    assert s[1] > 4.0  # behind the robot: almost a whole turn along the arc, out of the corridor


@pytest.mark.parametrize("gap", [0.6, 0.8, 1.0, 1.4])
def test_scan_measures_the_free_distance_to_a_person(gap: float) -> None:
    scanner = DepthScanner(CAM, CFG, LIM)
    scan = scanner.scan(render_depth(CAM, [person(gap)]), Planar(0.3, 0.0, 0.0))
    assert not scan.blind
    assert scan.distance_m == pytest.approx(gap - CAMERA_TO_FRONT, abs=0.02)


def test_floor_noise_holes_and_single_pixels_are_not_obstacles() -> None:
    scanner = DepthScanner(CAM, CFG, LIM)
    floor = render_depth(CAM)
    image = holes(noisy(floor, 0.0014), 0.2)
    image[300, 320] = 0.8  # a lone spike, inside the corridor
    image[310:312, 300:302] = 0.9  # four pixels: 2 × 2 mm² each at 0.9 m, far below the area
    scan = scanner.scan(image, Planar(0.3, 0.0, 0.0))
    assert scan.distance_m == math.inf
    assert not scan.blind
    assert scan.unseen_fraction == pytest.approx(0.2, abs=0.05)


def test_corridor_follows_the_arc() -> None:
    scanner = DepthScanner(CAM, CFG, LIM)
    image = render_depth(CAM, [person(1.0, lateral_m=0.8)])
    assert scanner.scan(image, Planar(0.3, 0.0, 0.0)).distance_m == math.inf
    assert math.isfinite(scanner.scan(image, Planar(0.3, 0.0, 0.3)).distance_m)  # turning left
    assert scanner.scan(image, Planar(0.3, 0.0, -0.3)).distance_m == math.inf


def test_corridor_curvature_is_bounded_and_straight_when_standing() -> None:
    assert corridor_for(Planar(0.0, 0.0, 1.0), CFG, LIM).curvature_1pm == 0.0
    half = 0.5 * CFG.robot_width_m + CFG.side_margin_m
    assert corridor_for(Planar(0.01, 0.0, 1.0), CFG, LIM).curvature_1pm == pytest.approx(1 / half)


@pytest.mark.parametrize(
    "image",
    [
        None,
        np.zeros((0, 0), dtype=np.float32),
        np.full((480, 640), np.nan, dtype=np.float32),
        np.zeros((480, 640), dtype=np.uint16),  # a Kinect's "no reading"
        np.ones((240, 320), dtype=np.float32),  # another resolution
        np.full((480, 640), "x"),
        [[1.0, 2.0]],
    ],
    ids=["none", "empty", "nan", "zeros", "shape", "strings", "list"],
)
def test_unusable_depth_is_cannot_see(image: object) -> None:
    scan = DepthScanner(CAM, CFG, LIM).scan(image, Planar(0.3, 0.0, 0.0))
    assert scan.blind
    assert scan.reason


def test_closer_than_the_minimum_range_is_blind() -> None:
    scanner = DepthScanner(CAM, CFG, LIM)
    for gap in (0.2, 0.35, 0.45):  # the near face closer than 0.5 m to the camera
        assert scanner.scan(render_depth(CAM, [person(gap)]), Planar(0.2, 0.0, 0.0)).blind


def test_config_is_checked() -> None:
    with pytest.raises(ConfigError, match="blind_fraction"):
        ObstacleConfig(blind_fraction=1.5)
    with pytest.raises(ConfigError, match="samples_across"):
        ObstacleConfig(samples_across=2)
    with pytest.raises(ConfigError, match="clearance_m"):
        ObstacleConfig(clearance_m=-1.0)


# -- closed loop: a unicycle, the stage, the truth -------------------------------------------


def drive(
    speed: float,
    obstacle_x: float,
    present: object,
    seconds: float,
    approach: float = 0.0,
    camera: object = SMALL,
) -> dict[str, list[float]]:
    """A unicycle commanded ``speed`` straight ahead (rate limited, then bounded by the stage)
    towards a person whose near face is at world x = ``obstacle_x`` (moving by ``approach`` m/s
    towards the robot) while ``present(t)``; 10 Hz. Returns the true gap front → person, the
    speed sent, the stage's stopped flag."""
    stage = ObstacleStage(CFG, LIM, camera)  # type: ignore[arg-type]
    dt, x, sent = 0.1, 0.0, Planar.zero()
    log: dict[str, list[float]] = {"gap": [], "v": [], "stopped": [], "zone": []}
    face = obstacle_x
    for k in range(int(seconds / dt)):
        t = k * dt
        here = bool(present(t))  # type: ignore[operator]
        boxes = [person(face - x - 0.1, camera_x_m=0.1)] if here else []
        stage.update(dt, render_depth(camera, boxes), sent, True)  # type: ignore[arg-type]
        cmd, _ = rate_limit(Planar(speed, 0.0, 0.0), sent, dt, LIM)
        sent, _ = stage.apply(cmd, sent, dt)
        x += sent.vx * dt
        face -= approach * dt if here else 0.0
        log["gap"].append(face - (x + CFG.front_m) if here else math.inf)
        log["v"].append(sent.vx)
        log["stopped"].append(float(stage.status.stopped))
    return log


@pytest.mark.parametrize("speed", [0.3, 0.5])
def test_stops_before_a_standing_person_and_resumes_when_it_leaves(speed: float) -> None:
    leave_at = 12.0
    log = drive(speed, obstacle_x=3.0, present=lambda t: t < leave_at, seconds=20.0)
    gaps = np.array(log["gap"])
    assert np.min(gaps) >= 0.3  # never closer than 0.3 m, truth
    assert np.min(gaps) <= CFG.clearance_m + 0.1  # … and it did drive up to the clearance
    stopped = np.array(log["stopped"], dtype=bool)
    k_leave = int(leave_at / 0.1)
    assert stopped[k_leave - 1]
    assert log["v"][k_leave - 1] == 0.0
    resumed = np.nonzero(~stopped[k_leave:])[0]
    # clear for long enough: the first clear frame counts its frame interval
    assert resumed.size
    assert (resumed[0] + 1) * 0.1 >= CFG.resume_after_s - 1e-9
    assert log["v"][-1] == pytest.approx(speed)  # and back to speed
    dv = np.diff(log["v"])
    assert np.all(dv >= -CFG.decel_mps2 * 0.1 - 1e-9)  # never braked harder than the limit


def test_slows_in_the_zone_before_stopping() -> None:
    log = drive(0.5, obstacle_x=2.5, present=lambda t: True, seconds=10.0)
    v, gaps = np.array(log["v"]), np.array(log["gap"])
    for k in range(len(v)):
        if gaps[k] > stopping_distance(0.5, CFG) + 0.2:
            continue
        assert v[k] <= allowed_speed(gaps[k] + 0.05, CFG) + 1e-9 or v[k] < v[k - 1]


def test_a_person_walking_into_the_blind_spot_keeps_the_robot_stopped() -> None:
    # robot stopped before a person who then walks up to it, closer than the depth range
    log = drive(0.3, obstacle_x=2.0, present=lambda t: t < 14.0, seconds=13.9, approach=0.05)
    stopped = np.array(log["stopped"], dtype=bool)
    first = int(np.argmax(stopped))
    assert stopped[first:].all()  # never released while the person stands in the blind spot
    v = np.array(log["v"][first:])
    assert np.all(np.diff(v) <= 0.0)
    assert v[-1] == 0.0


def test_arbiter_wiring_pause_source_notes_and_operator() -> None:
    arb = Arbiter(ArbiterConfig(), camera=SMALL)
    close = render_depth(SMALL, [person(0.52)])  # 0.37 m from the front: inside the clearance
    rec = np.array([0.3, 0, 0, 0, 0, 0.0])
    out = None
    for k in range(30):
        out = arb.step(ArbiterInput(0.1 * k, ArbiterMode.DENSE, recorded_twist=rec, depth_m=close))
    assert out is not None
    assert out.obstacle is not None
    assert out.obstacle.stopped
    assert out.source == "stop"
    assert out.twist_robot[0] == 0.0
    assert any(stage == "obstacle" for stage, _ in out.notes)
    op = arb.step(
        ArbiterInput(3.0, ArbiterMode.DENSE, operator_twist=np.array([-0.2, 0, 0, 0, 0, 0.3]),
                     depth_m=close)
    )  # fmt: skip
    assert op.source == "operator"
    assert op.twist_robot[0] == pytest.approx(-0.2)


def test_arbiter_without_depth_is_unchanged() -> None:
    a, b = Arbiter(), Arbiter(camera=SMALL)
    rec = np.array([0.3, 0, 0, 0, 0, 0.1])
    for k in range(20):
        inp = ArbiterInput(0.1 * k, ArbiterMode.DENSE, recorded_twist=rec)
        oa, ob = a.step(inp), b.step(inp)
        assert np.array_equal(oa.twist_robot, ob.twist_robot)
        assert ob.obstacle is not None
        assert ob.obstacle.zone == "off"


def test_stale_depth_stops_once_armed() -> None:
    stage = ObstacleStage(CFG, LIM, SMALL)
    sent = Planar(0.3, 0.0, 0.0)
    stage.update(0.1, render_depth(SMALL), sent, True)
    assert not stage.status.stopped
    for _ in range(6):
        stage.update(0.1, None, sent, False)
    assert stage.status.zone == "blind"
    assert stage.status.stopped


# -- properties -------------------------------------------------------------------------------

PROPERTY = settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
wild = st.floats(allow_nan=True, allow_infinity=True)
planars = st.builds(Planar, st.one_of(st.floats(-2, 2), wild), st.just(0.0),
                    st.one_of(st.floats(-3, 3), wild))  # fmt: skip
pixel = st.one_of(st.floats(0.0, 6.0), wild, st.just(math.nan))


@st.composite
def depth_images(draw: st.DrawFn) -> object:
    kind = draw(st.sampled_from(["scene", "random", "nan", "empty", "shape", "int", "none"]))
    if kind == "scene":
        gap = draw(st.floats(0.1, 3.0))
        lat = draw(st.floats(-1.0, 1.0))
        img = render_depth(SMALL, [person(gap, lat)])
        if draw(st.booleans()):
            img = holes(img, draw(st.floats(0.0, 0.9)), seed=draw(st.integers(0, 9)))
        return img
    if kind == "random":
        value = draw(pixel)
        img = np.full((120, 160), value, dtype=np.float64)
        img[draw(st.integers(0, 119)), :] = draw(pixel)
        return img
    if kind == "nan":
        return np.full((120, 160), np.nan, dtype=np.float32)
    if kind == "empty":
        return np.zeros((0, 160), dtype=np.float32)
    if kind == "shape":
        return np.ones((draw(st.integers(1, 50)), draw(st.integers(1, 50))))
    if kind == "int":
        return np.full((120, 160), draw(st.integers(0, 65535)), dtype=np.uint16)
    return None


@PROPERTY
@given(
    steps=st.lists(
        st.tuples(depth_images(), planars, planars, st.one_of(st.floats(0, 1), wild)),
        min_size=1, max_size=8,
    )
)  # fmt: skip
def test_stage_never_speeds_up_and_stays_finite(
    steps: list[tuple[object, Planar, Planar, float]],
) -> None:
    stage = ObstacleStage(CFG, LIM, SMALL)
    for depth, cmd, sent, dt in steps:
        status = stage.update(dt, depth, sent, depth is not None)
        if not cmd.is_finite():
            continue  # the arbiter never hands the stage a non-finite command
        out, _ = stage.apply(cmd, sent, dt)
        assert out.is_finite()
        assert abs(out.vx) <= abs(cmd.vx)
        assert abs(out.wz) <= abs(cmd.wz)
        assert np.sign(out.vx) in (0.0, np.sign(cmd.vx))
        assert status.zone in ("off", "clear", "slow", "stop", "blind")


@PROPERTY
@given(
    kind=st.sampled_from(["nan", "empty", "zeros"]),
    cmd=st.builds(Planar, st.floats(-0.5, 0.5), st.just(0.0), st.floats(-1, 1)),
)
def test_nan_or_empty_depth_is_cannot_see(kind: str, cmd: Planar) -> None:
    image = {
        "nan": np.full((120, 160), np.nan),
        "empty": np.zeros((0, 0)),
        "zeros": np.zeros((120, 160), dtype=np.uint16),
    }[kind]
    stage = ObstacleStage(CFG, LIM, SMALL)
    status = stage.update(0.1, image, cmd, True)
    assert status.zone == "blind"
    assert status.stopped
    out, _ = stage.apply(cmd, cmd, 0.1)
    assert abs(out.vx) <= max(0.0, abs(cmd.vx) - CFG.decel_mps2 * 0.1) + 1e-12


def test_a_malformed_depth_image_arms_nothing_but_blinds_an_armed_stage() -> None:
    stage = ObstacleStage(CFG, LIM, SMALL)
    sent = Planar(0.3, 0.0, 0.0)
    wrong = np.ones((60, 80), dtype=np.float32)
    assert stage.update(0.1, wrong, sent, True).zone == "off"  # not this camera's depth sensor
    assert stage.update(0.1, render_depth(SMALL), sent, True).zone == "clear"
    status = stage.update(0.1, wrong, sent, True)
    assert status.zone == "blind"
    assert status.stopped


# -- the corridor along the taught path ------------------------------------------------------------


def _left_turn(radius: float = 0.6, straight: float = 0.3) -> np.ndarray:
    """A polyline that drives ``straight`` metres ahead, then turns left by 90° (radius)."""
    phi = np.linspace(0.0, math.pi / 2, 10)
    arc = np.stack((straight + radius * np.sin(phi), radius * (1 - np.cos(phi))), axis=1)
    return np.vstack(([0.0, 0.0], arc, arc[-1] + [0.0, 0.5]))


def test_along_path_matches_along_arc_on_a_sampled_arc() -> None:
    kappa = 0.8
    phi = np.linspace(0.0, 1.5, 400)
    poly = np.stack((np.sin(phi) / kappa, (1 - np.cos(phi)) / kappa), axis=1)
    rng = np.random.default_rng(0)
    x, y = rng.uniform(0.1, 1.2, 200), rng.uniform(-0.3, 0.6, 200)
    s_arc, e_arc = along_arc(x, y, kappa)
    s_path, e_path = along_path(x, y, poly)
    near = np.abs(e_arc) < 0.5  # away from the centre of the turn, where nearest points jump
    np.testing.assert_allclose(s_path[near], s_arc[near], atol=2e-3)
    np.testing.assert_allclose(e_path[near], e_arc[near], atol=2e-3)
    s_back, _ = along_path(np.array([-0.4]), np.array([0.0]), poly)
    assert s_back[0] == pytest.approx(-0.4, abs=1e-6)  # behind the robot: negative


def test_a_wall_the_taught_path_turns_away_from_is_not_in_its_corridor() -> None:
    """Driving straight at a wall 1.5 m ahead, the arc of the command sent meets it; the taught
    path turns left 0.6 m before it, so its corridor stays clear — and a person on that path
    is still seen."""
    scanner = DepthScanner(CAM, CFG, LIM)
    wall = (1.6, 0.0, 0.1, 3.0, 1.0)  # x, y, half sizes, height: a wall across, 1.5 m ahead
    image = render_depth(CAM, [wall])
    straight = Planar(0.4, 0.0, 0.0)
    assert math.isfinite(scanner.scan(image, straight).distance_m)
    path = _left_turn()
    assert scanner.scan(image, straight, path).distance_m == math.inf
    on_path = render_depth(CAM, [wall, person(0.7, lateral_m=0.15)])
    seen = scanner.scan(on_path, straight, path).distance_m
    assert 0.2 < seen < 0.7 - CAMERA_TO_FRONT + 0.05  # along the turn, the person is no farther


def test_path_ahead_is_rejected_or_ignored_when_unusable() -> None:
    ok = ArbiterInput(0.0, ArbiterMode.DENSE, path_ahead=np.array([[0.0, 0.0], [1.0, 0.0]]))
    assert ok.path_ahead is not None
    assert ArbiterInput(0.0, ArbiterMode.DENSE, path_ahead=np.zeros((1, 2))).path_ahead is None
    nan = np.array([[0.0, 0.0], [math.nan, 1.0]])
    assert ArbiterInput(0.0, ArbiterMode.DENSE, path_ahead=nan).path_ahead is None
    with pytest.raises(InputError):
        ArbiterInput(0.0, ArbiterMode.DENSE, path_ahead=np.zeros((3, 3)))
