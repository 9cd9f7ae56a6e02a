"""Depth for a match: the current view's, else the snapshot's, else the constant (depth_source)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import snapnav
from snapnav.core.homing import HomingConfig, VisualHoming
from snapnav.errors import ConfigError
from synthetic_world import PointWorld

# the thesis's 3 m constant (the default is 10 m): borrowing must beat a constant inside the range
CAM = snapnav.kinect_camera().with_(depth=snapnav.DepthModel(0.5, 4.0, 3.0))
WORLD = PointWorld(camera=CAM, length_m=6.0, half_width_m=1.5, seed=1, noise_px=0.3)
TARGET_X = 2.3  # the snapshot stands 3.7 m from the end wall, within the Kinect's range


def test_snapshot_depth_replaces_the_constant() -> None:
    target = WORLD.view(TARGET_X, 0.0, 0.0)
    current = WORLD.view(TARGET_X - 1.0, 0.05, 0.0)  # 4.7 m from the wall: beyond 4 m
    assert current.fallback_fraction > 0.5
    constant = VisualHoming(CAM, HomingConfig(depth_source="current")).home(current, target)
    borrowed = VisualHoming(CAM, HomingConfig()).home(current, target)
    assert constant.ok
    assert borrowed.ok
    assert constant.fallback_fraction > 0.5
    assert borrowed.fallback_fraction < 0.05
    # the inlier depths are now measurements near the true ones, not the 3 m constant
    assert np.median(borrowed.inlier_depth_m) > 3.3


def _steps_to_converge(config: HomingConfig, start: tuple[float, float, float]) -> int:
    """Integrate a holonomic robot under the homing twist until it stands on the snapshot."""
    homing = VisualHoming(CAM, config)
    target = WORLD.view(TARGET_X, 0.0, 0.0)
    x, y, th = start
    dt = 0.1
    for k in range(400):
        r = homing.home(WORLD.view(x, y, th), target)
        assert r.ok
        vx, vy, wz = r.twist_robot[[0, 1, 5]]
        c, s = math.cos(th), math.sin(th)
        x, y, th = x + (c * vx - s * vy) * dt, y + (s * vx + c * vy) * dt, th + wz * dt
        if math.hypot(x - TARGET_X, y) < 0.01 and abs(th) < 0.01:
            return k
    raise AssertionError(f"no convergence from {start}: ended at {(x, y, th)}")


@pytest.mark.parametrize("start", [(1.3, 0.0, 0.0), (1.5, 0.15, 0.1), (1.0, -0.2, -0.15)])
def test_borrowed_depth_converges_no_slower(start: tuple[float, float, float]) -> None:
    with_constant = _steps_to_converge(HomingConfig(depth_source="current"), start)
    with_snapshot = _steps_to_converge(HomingConfig(), start)
    assert with_snapshot <= with_constant


def test_depth_source_validated() -> None:
    with pytest.raises(ConfigError, match="depth_source"):
        HomingConfig(depth_source="snapshot")  # type: ignore[arg-type]
