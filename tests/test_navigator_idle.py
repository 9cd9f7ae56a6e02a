"""Navigator.idle: control ticks without a camera frame."""

from __future__ import annotations

import itertools

import numpy as np

import snapnav
from snapnav.core.navigator import Navigator, NavigatorConfig
from snapnav.core.path import MapMetadata, TaughtPath
from synthetic_world import PointWorld


def _repeating(variant: str) -> tuple[Navigator, float]:
    world = PointWorld(seed=2)
    path = TaughtPath(MapMetadata(camera=world.camera))
    for i in range(30):
        path.append(world.view(0.03 * i, 0.0, 0.0, stamp=0.1 * i), 0.1 * i, (0.3, 0, 0, 0, 0, 0))
    nav = Navigator(world.camera, NavigatorConfig(variant=variant))  # type: ignore[arg-type]
    nav.start_repeat(path, localize=False)
    t = 10.0
    for k in range(5):
        t = 10.0 + 0.1 * k
        nav.step(world.view(0.03 * k, 0.0, 0.0, stamp=t))
    return nav, t


def test_idle_ticks_stop_a_sparse_robot_within_the_watchdog_time() -> None:
    nav, t = _repeating("sparse")
    watchdog = nav.config.arbiter.safety.watchdog_s
    speeds = []
    for k in range(1, 40):
        out = nav.idle(t + 0.05 * k)
        speeds.append(float(np.hypot(out.command.twist_robot[0], out.command.twist_robot[5])))
        assert np.all(np.isfinite(out.command.actuators))
    assert speeds[int(watchdog / 0.05) + 1] == 0.0
    assert all(b <= a + 1e-12 for a, b in itertools.pairwise(speeds))


def test_idle_lets_the_operator_win_and_rejects_stale_stamps() -> None:
    nav, t = _repeating("dense")
    joystick = np.array([0.0, 0.0, 0.0, 0.0, 0.0, -0.4])
    out = nav.idle(t + 0.05, joystick)
    assert out.command.source == "operator"
    assert out.command.twist_robot[5] < 0.0  # towards the joystick, within the wheels' limits
    again = nav.idle(t + 0.05)  # the same stamp twice
    assert again.command.source == "stop"
    assert not again.command.twist_robot.any()
    nan_joystick = nav.idle(t + 0.1, np.full(6, np.nan))
    assert np.all(np.isfinite(nan_joystick.command.twist_robot))
    assert snapnav.SupervisorState.REPEATING is nav.state  # idle ticks do not step the supervisor
