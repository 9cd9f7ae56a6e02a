"""The boat's snapshot depth on the water, in closed loop against ground truth: the whole
``harbor`` approach (320×240, calm water), started 5° turned to the right. Without depth for
the snapshot's far points homing cannot tell the boat's sideways offset from a turn, and the
boat weaves towards the boathouse; with the triangulated, filled and rescaled depth (the boat's
default) it holds the path (about 40 s on 2 cores)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from snapnav.core.navigator import Navigator, NavigatorConfig
from snapnav.core.taught_depth import TaughtDepthConfig
from snapnav.sim.runner import repeat, repeat_start, teach, time_limit
from snapnav.sim.scenarios import half_resolution, make_scenario
from snapnav.sim.simulation import Simulation

pytestmark = pytest.mark.slow

SCENARIO = make_scenario("harbor")
SCENARIO = SCENARIO.with_(camera=half_resolution(SCENARIO.camera))


@pytest.fixture(scope="module")
def taught() -> Any:
    with Simulation(SCENARIO) as sim:
        return teach(sim, ["dense"])


def run(taught: Any, depth: TaughtDepthConfig) -> Any:
    def make(camera: Any, variant: Any, robot: Any) -> Navigator:
        return Navigator(camera, NavigatorConfig(variant=variant, robot=robot, taught_depth=depth))

    with Simulation(SCENARIO) as sim:
        return repeat(
            sim, taught.paths["dense"], taught.path_poses(), "dense",
            repeat_start(SCENARIO, 0.0, math.radians(-5.0)),
            time_limit(SCENARIO, taught.duration_s), factory=make,
        )  # fmt: skip


def test_the_snapshot_depth_keeps_a_turned_boat_on_its_path(taught: Any) -> None:
    with_depth = run(taught, TaughtDepthConfig())
    without = run(taught, TaughtDepthConfig(boat=False))
    s, b = with_depth.summary(), without.summary()
    assert s["final_state"] == "FINISHED"
    assert s["final_position_error_m"] < 0.2
    assert s["lateral_rms_m"] < 0.12
    # the same start without the depth weaves off the path by far more
    assert b["lateral_rms_m"] > 1.5 * s["lateral_rms_m"]
    poses = with_depth.log.pose_array()
    assert np.all(np.isfinite(poses))
