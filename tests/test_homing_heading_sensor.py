"""Homing with a compass / IMU heading (``HomingConfig.heading_sensor``): synthetic scenes with
known geometry, a robot turned 22° and 1 m beside its snapshot, as a boat crabbing into wind."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from snapnav.core.camera import CameraModel, kinect_camera
from snapnav.core.frame import Frame
from snapnav.core.homing.pipeline import HomingConfig, VisualHoming
from snapnav.core.navigator import Navigator
from snapnav.core.path import MapMetadata, TaughtPath
from snapnav.errors import ConfigError, InputError

CAM = kinect_camera((0.3, 0.0, 0.5))


def _project(cam: CameraModel, points: np.ndarray, pose: tuple[float, float, float]):
    """Pixels and camera depths of world points (snapshot's robot frame) seen from a robot at
    ``pose`` = (x, y, θ) in that frame."""
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    robot = (points - np.array([x, y, 0.0])) @ R
    cam_pts = (robot - np.asarray(cam.r_RC)) @ np.asarray(cam.A_RC)
    uv = np.stack(
        (
            cam.fx * cam_pts[:, 0] / cam_pts[:, 2] + cam.cx,
            cam.fy * cam_pts[:, 1] / cam_pts[:, 2] + cam.cy,
        ),
        axis=1,
    )
    return uv, cam_pts[:, 2]


def _scene(robot: tuple[float, float, float], seed: int = 0):
    """Matched pixels (current, snapshot), the current depths and the true snapshot pose
    (x, y, θ) in the robot frame."""
    rng = np.random.default_rng(seed)
    n = 400
    pts = np.stack((rng.uniform(3, 15, n), rng.uniform(-6, 6, n), rng.uniform(-0.3, 2.0, n)), 1)
    uv_s, _ = _project(CAM, pts, (0.0, 0.0, 0.0))
    uv, z = _project(CAM, pts, robot)

    def inside(p: np.ndarray) -> np.ndarray:
        return (p[:, 0] > 0) & (p[:, 0] < CAM.width) & (p[:, 1] > 0) & (p[:, 1] < CAM.height)

    keep = inside(uv) & inside(uv_s) & (z > 0)
    uv = uv[keep] + rng.normal(0.0, 0.5, (int(keep.sum()), 2))
    x, y, th = robot
    c, s = math.cos(th), math.sin(th)
    truth = np.array([-(c * x + s * y), -(-s * x + c * y), -th])
    return uv, uv_s[keep], z[keep], truth


CRAB = (0.0, -1.0, math.radians(22.0))  # 1 m right of the snapshot, bow 22° to the left


def test_a_held_heading_gives_the_sideways_offset_the_image_alone_gets_wrong() -> None:
    uv, uv_s, _, truth = _scene(CRAB)
    fallback = np.full(uv.shape[0], 10.0)  # no depth: the boat's far shore
    homing = VisualHoming(CAM, HomingConfig(heading_sensor="hold"))
    alone = homing.home_matches(uv, uv_s, fallback)
    held = homing.home_matches(uv, uv_s, fallback, sensor_yaw_rad=truth[2])
    assert alone.ok
    assert held.ok
    assert math.isnan(alone.sensor_yaw_rad)
    assert held.sensor_yaw_rad == truth[2]
    # the image alone trades the turn for a sideways offset: wrong side of the path
    assert np.sign(alone.pose_error()[1]) != np.sign(truth[1])
    x, y, th = held.pose_error()
    assert th == pytest.approx(truth[2], abs=1e-9)
    assert abs(y - truth[1]) < 0.05
    assert abs(x - truth[0]) < 0.15  # along the axis the constant depth still misjudges


def test_a_degree_of_compass_error_costs_a_bounded_offset() -> None:
    uv, uv_s, z, truth = _scene(CRAB, seed=1)
    homing = VisualHoming(CAM, HomingConfig(heading_sensor="hold"))
    valid = np.ones(z.shape, dtype=bool)
    for error_deg in (-1.0, 1.0):
        r = homing.home_matches(
            uv, uv_s, z, valid, sensor_yaw_rad=truth[2] + math.radians(error_deg)
        )
        assert abs(r.pose_error()[1] - truth[1]) < 0.2  # measured 0.12 m at these depths


@pytest.mark.parametrize(("robot", "sensor_wins"), [(CRAB, True), ((0.0, -0.3, 0.02), False)])
def test_fuse_trusts_the_image_near_the_snapshot_and_the_sensor_across_a_turn(
    robot: tuple[float, float, float], sensor_wins: bool
) -> None:
    uv, uv_s, z, truth = _scene(robot, seed=2)
    valid = np.ones(z.shape, dtype=bool)  # measured depth near the snapshot …
    if sensor_wins:  # … none across the turn (the boat's far shore): the image is 4–6° off
        z, valid = np.full(z.shape, 10.0), ~valid
    sensor = truth[2] + math.radians(2.0)  # a compass 2° off
    image = VisualHoming(CAM, HomingConfig(heading_sensor="off"))
    fuse = VisualHoming(CAM)  # "fuse" is the default
    assert fuse.config.heading_sensor == "fuse"
    th_image = image.home_matches(uv, uv_s, z, valid).pose_error()[2]
    fused = fuse.home_matches(uv, uv_s, z, valid, sensor_yaw_rad=sensor)
    th_fused = fused.pose_error()[2]
    assert fused.sensor_yaw_rad == sensor
    assert fused.image_yaw_rad == pytest.approx(th_image)
    if sensor_wins:  # the sensor's 2° is nearer than the image's error: it gets most weight
        assert abs(th_image - truth[2]) > math.radians(4.0)
        assert min(sensor, th_image) < th_fused < max(sensor, th_image)
        assert abs(th_fused - truth[2]) < 0.6 * abs(th_image - truth[2])
    else:  # at 1° the image is right to a fraction of a degree: the sensor's 2° weighs 0.16
        assert abs(th_fused - th_image) < math.radians(0.5)
        assert abs(th_fused - truth[2]) < math.radians(0.5)


def test_off_and_a_missing_heading_leave_the_image_alone() -> None:
    uv, uv_s, z, truth = _scene((0.2, 0.3, 0.1), seed=3)
    plain = VisualHoming(CAM).home_matches(uv, uv_s, z)
    off = VisualHoming(CAM, HomingConfig(heading_sensor="off"))
    r = off.home_matches(uv, uv_s, z, sensor_yaw_rad=truth[2] + 0.2)
    np.testing.assert_allclose(r.twist_robot, plain.twist_robot)
    assert math.isnan(r.sensor_yaw_rad)
    nan = VisualHoming(CAM).home_matches(uv, uv_s, z, sensor_yaw_rad=math.nan)
    np.testing.assert_allclose(nan.twist_robot, plain.twist_robot)
    with pytest.raises(InputError):
        VisualHoming(CAM).home_matches(uv, uv_s, z, sensor_yaw_rad="north")  # type: ignore[arg-type]


def test_views_carry_the_heading_and_home_uses_the_wrapped_difference() -> None:
    rng = np.random.default_rng(4)
    img = cv_texture(rng)
    homing = VisualHoming(CAM)
    target = homing.describe(img, None, 0.0, heading_rad=math.pi - 0.01)
    current = homing.describe(img, None, 1.0, heading_rad=-math.pi + 0.01)
    assert current.heading_rad == pytest.approx(-math.pi + 0.01)
    assert current.subset(np.arange(5)).heading_rad == current.heading_rad
    r = homing.home(current, target)
    assert r.ok
    assert r.sensor_yaw_rad == pytest.approx(-0.02)  # not 2π − 0.02
    no_heading = dataclasses.replace(current, heading_rad=None)
    assert math.isnan(homing.home(no_heading, target).sensor_yaw_rad)


def cv_texture(rng: np.random.Generator) -> np.ndarray:
    import cv2

    small = (rng.random((60, 80)) * 255).astype(np.uint8)
    return np.ascontiguousarray(
        cv2.resize(small, (CAM.width, CAM.height), interpolation=cv2.INTER_CUBIC)
    )


def test_a_frame_heading_is_checked_and_taught_into_the_path() -> None:
    img = cv_texture(np.random.default_rng(5))
    assert Frame(img, 0.0, heading_rad=math.nan).heading_rad is None  # an IMU not settled yet
    assert Frame(img, 0.0, heading_rad=np.float32(0.25)).heading_rad == pytest.approx(0.25)
    for bad in ("north", True, [0.1]):
        with pytest.raises(InputError, match="heading_rad"):
            Frame(img, 0.0, heading_rad=bad)  # type: ignore[arg-type]
    nav = Navigator(CAM)
    store = TaughtPath(MapMetadata(camera=CAM))
    nav.start_teach(store)
    for k in range(3):
        nav.teach_step(Frame(img, 0.1 * k, heading_rad=0.5 + 0.01 * k), np.zeros(6))
    nav.stop_teach()
    assert len(store) >= 1
    assert store.view(0).heading_rad == pytest.approx(0.5)


def test_bad_heading_sensor_config_is_a_clear_error() -> None:
    with pytest.raises(ConfigError, match="heading_sensor"):
        HomingConfig(heading_sensor="always")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="heading_sensor_sigma_rad"):
        HomingConfig(heading_sensor_sigma_rad=0.0)
    with pytest.raises(ConfigError, match="heading_image_sigma_rad"):
        HomingConfig(heading_image_sigma_rad=math.inf)
    with pytest.raises(ConfigError, match="heading_image_sigma_per_rad"):
        HomingConfig(heading_image_sigma_per_rad=-0.1)
