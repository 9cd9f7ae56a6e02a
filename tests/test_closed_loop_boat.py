"""The boat in closed loop against ground truth: teach the last 4 m into the boathouse
(``harbor_short``, 320×240) in calm water, repeat it in gusting cross wind with waves and check
the true poses and every thrust sent (tens of seconds on 2 cores)."""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from snapnav.core.arbiter.config import BoatControlConfig
from snapnav.core.arbiter.robots import BoatModel
from snapnav.sim.runner import repeat, repeat_start, teach, time_limit
from snapnav.sim.scenarios import make_scenario
from snapnav.sim.simulation import Simulation

sys.path.insert(0, str(Path(__file__).parent.parent / "bench"))
from harbor import DOCK_RADIUS_M, water

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def taught() -> Any:
    with Simulation(make_scenario("harbor_short")) as sim:
        return teach(sim, ["dense"])


class Watch:
    """Every thrust sent and every state, from the navigator's own output."""

    def __init__(self) -> None:
        self.thrusts: list[np.ndarray] = []
        self.states: list[str] = []
        self.vx: list[float] = []

    def __call__(self, nav: Any, step: Any, frame: Any, pose: Any) -> Any:
        self.thrusts.append(np.asarray(step.command.actuators, dtype=np.float64))
        self.states.append(step.state.name)
        self.vx.append(float(step.command.twist_robot[0]))
        return step


def run(taught: Any, wind: float, watch: Watch) -> Any:
    sc = make_scenario("harbor_short")
    with Simulation(sc.with_(water=water(wind, 0))) as sim:
        return repeat(
            sim, taught.paths["dense"], taught.path_poses(), "dense", repeat_start(sc),
            time_limit(sc, taught.duration_s), monitor=watch,
        )  # fmt: skip


def check_thrusts(watch: Watch) -> None:
    m = BoatModel()
    t = np.array(watch.thrusts)
    assert np.all(np.isfinite(t))
    assert np.all(t <= m.max_thrust_n + 1e-9)
    assert np.all(t >= -m.max_reverse_thrust_n - 1e-9)


def test_in_moderate_wind_the_boat_docks(taught: Any) -> None:
    watch = Watch()
    result = run(taught, 1.5, watch)
    m = result.metrics
    assert result.log.states[-1] == "FINISHED"
    assert m.final_position_error_m <= DOCK_RADIUS_M
    assert m.lateral_max_m < 0.6
    assert "PAUSED" not in watch.states  # lag changes the speed, never whether it moves
    check_thrusts(watch)


def test_in_the_hardest_wind_every_thrust_is_safe_and_the_boat_never_waits(taught: Any) -> None:
    """4.5 m/s of gusting cross wind and 0.375 m waves: the boat does not dock here (homing
    loses the boathouse, docs/boat.md), but it never pauses to drift, keeps steerage while it
    repeats, sends only finite thrusts within the limits, and stays within reach of the path
    until homing is lost."""
    watch = Watch()
    result = run(taught, 4.5, watch)
    check_thrusts(watch)
    assert "PAUSED" not in watch.states
    steer = BoatControlConfig().min_steerage_mps
    repeating = [v for v, s in zip(watch.vx, watch.states, strict=True) if s == "REPEATING"]
    # past the start's acceleration, and before homing failed (then the stop ramp rules)
    assert min(repeating[20:-30]) >= steer - 1e-9
    assert result.log.states[-1] in ("FINISHED", "LOST")
    assert result.metrics.lateral_max_m < 2.5
    assert math.isfinite(result.metrics.final_position_error_m)
