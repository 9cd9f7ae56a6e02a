"""Features on the water do not vote (core/homing/water.py): which keypoints lie on the water
follows from the camera's height and pitch; the hook in homing drops them before RANSAC."""

from __future__ import annotations

import math

import numpy as np
import pytest

from snapnav.core.camera import CameraModel, forward_looking_pose, kinect_camera
from snapnav.core.homing import HomingConfig, VisualHoming
from snapnav.core.homing.water import off_water, on_water
from snapnav.errors import ConfigError


def boat_camera(pitch_down_rad: float = 0.0) -> CameraModel:
    cam = kinect_camera((0.3, 0.0, 0.5))
    if pitch_down_rad == 0.0:
        return cam
    c, s = math.cos(pitch_down_rad), math.sin(pitch_down_rad)
    tilt = np.array([[c, 0.0, s, 0.0], [0.0, 1.0, 0.0, 0.0], [-s, 0.0, c, 0.0], [0, 0, 0, 1.0]])
    return cam.with_(T_robot_camera=tilt @ forward_looking_pose((0.3, 0.0, 0.5)))


def project(cam: CameraModel, p_robot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels and depths Z of robot-frame points."""
    T = np.linalg.inv(cam.T_robot_camera)
    pc = (T[:3, :3] @ p_robot.T).T + T[:3, 3]
    return cam.project(pc), pc[:, 2]


@pytest.mark.parametrize("pitch", [0.0, math.radians(8.0)])
def test_points_on_the_water_are_on_the_water_whatever_the_pitch(pitch: float) -> None:
    cam = boat_camera(pitch)
    water = np.array([[2.0, 0.3, 0.0], [3.5, -0.5, 0.05], [1.8, 0.0, 0.0], [20.0, 2.0, 0.0]])
    solid = np.array([[3.0, 0.0, 0.6], [2.0, 0.5, 1.5], [80.0, 5.0, 0.5], [100.0, -3.0, 10.0]])
    uv, z = project(cam, np.vstack([water, solid]))
    measured = z <= cam.depth.max_m  # the sensor has depth only within its range …
    measured[2] = False  # … and none where the water swallowed the pattern
    got = on_water(cam, uv, np.where(measured, z, cam.depth.fallback_m), measured)
    # near water (measured, or unmeasured but too steep below the horizon for the far shore) …
    assert got[:3].all()
    # … and far water within atan(h/Z_max) + margin of the horizon is kept (the far shore's line)
    assert not got[3]
    assert not got[4:].any()  # above the water: kept


def test_the_hook_drops_water_matches_before_the_solve() -> None:
    cam = boat_camera()
    rng = np.random.default_rng(1)
    # the far shore: points 60-150 m away above the waterline, the boat turned 3° between views
    far = np.column_stack(
        [rng.uniform(60, 150, 40), rng.uniform(-40, 40, 40), rng.uniform(0.5, 8, 40)]
    )
    uv_t, _ = project(cam, far)
    a = math.radians(3.0)
    rot = np.array([[math.cos(a), math.sin(a), 0.0], [-math.sin(a), math.cos(a), 0.0], [0, 0, 1.0]])
    uv_c, _ = project(cam, far @ rot.T)
    # glitter on the water: random pairs below the horizon, no depth
    glitter_t = np.column_stack([rng.uniform(0, 639, 30), rng.uniform(380, 460, 30)])
    glitter_c = glitter_t + rng.normal(0.0, 8.0, glitter_t.shape)
    p = np.vstack([uv_c, glitter_c])
    ps = np.vstack([uv_t, glitter_t])
    depth = np.full(len(p), cam.depth.fallback_m)
    valid = np.zeros(len(p), dtype=bool)
    keep = off_water(cam, p, ps, depth, valid)
    assert keep[:40].all()
    assert not keep[40:].any()
    cfg = HomingConfig(far_points="infinity", water_features="drop")
    assert cfg.water_features == "drop"
    h = VisualHoming(cam, cfg).home_matches(p[keep], ps[keep], depth[keep], valid[keep])
    assert h.ok
    assert h.twist_robot[5] == pytest.approx(-a, abs=0.003)  # back by the 3°


def test_a_bad_water_option_is_a_clear_error() -> None:
    with pytest.raises(ConfigError, match="water_features"):
        HomingConfig(water_features="ignore")  # type: ignore[arg-type]
