"""Closed loop with a person on the path, against ground truth: teach in the small simulated room
(320×240), then repeat with the real navigator while a person stands on the path for a few
seconds or walks across it. On true poses: the robot never came closer than 0.3 m to the
person, it stopped and resumed by itself, and it finished the path as accurately as without the
person. Without a person the obstacle stage changes nothing (seconds long on 2 cores)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from snapnav.core.arbiter import ArbiterConfig, ObstacleConfig
from snapnav.core.camera import CameraModel
from snapnav.core.navigator import Navigator, NavigatorConfig
from snapnav.core.path import RobotType, Variant
from snapnav.sim.runner import NavigatorLike, RepeatResult, TeachResult, repeat, teach, time_limit
from snapnav.sim.scenarios import Scenario, make_scenario, with_obstacle
from snapnav.sim.simulation import Simulation

pytestmark = pytest.mark.slow

MIN_CLEARANCE_M = 0.3


@pytest.fixture(scope="module")
def taught() -> TeachResult:
    with Simulation(make_scenario("mini")) as sim:
        return teach(sim, ["dense"])


def run(sc: Scenario, taught: TeachResult, obstacle: ObstacleConfig | None = None) -> RepeatResult:
    def factory(camera: CameraModel, variant: Variant, robot: RobotType) -> NavigatorLike:
        arbiter = ArbiterConfig(obstacle=obstacle or ObstacleConfig())
        return Navigator(camera, NavigatorConfig(variant=variant, robot=robot, arbiter=arbiter))

    with Simulation(sc) as sim:
        return repeat(
            sim, taught.paths["dense"], taught.path_poses(), "dense", sc.start,
            time_limit(sc, taught.duration_s), factory,
        )  # fmt: skip


@pytest.mark.parametrize("kind", ["standing", "crossing"])
def test_stops_for_a_person_resumes_and_finishes(kind: str, taught: TeachResult) -> None:
    result = run(with_obstacle(make_scenario("mini"), kind), taught)
    o, m = result.obstacle, result.metrics
    assert o is not None
    assert o.min_clearance_m >= MIN_CLEARANCE_M  # ground truth: footprint to footprint
    assert o.stops >= 1  # it paused for the person …
    assert o.resumes == o.stops  # … and drove on by itself every time
    hold = np.array(result.log.obstacle_hold)
    speed = np.abs(np.array(result.log.command)[:, 0])
    assert speed[hold].max() <= 0.25  # paused: ramping down, never driving on
    assert result.log.states[-1] == "FINISHED"
    assert m.completed
    assert m.final_position_error_m < 0.05
    assert m.lateral_max_m < 0.05
    triggers = [e.trigger for e in result.log.events]
    assert triggers.count("obstacle_stop") == triggers.count("obstacle_clear") == o.stops
    assert "pause_timeout" not in triggers  # the supervisor waited: its clock stood still


def test_without_a_person_the_stage_changes_nothing(taught: TeachResult) -> None:
    sc = make_scenario("mini")
    on = run(sc, taught)
    off = run(sc, taught, replace(ObstacleConfig(), enabled=False))
    assert on.obstacle is not None
    assert on.obstacle.stops == 0  # no phantom stop from the floor, the walls or noise
    assert on.obstacle.slowed_s == 0.0
    assert np.array_equal(on.log.pose_array(), off.log.pose_array())
    assert on.metrics.completed


def test_a_person_who_stays_beyond_the_end_lets_the_run_finish(taught: TeachResult) -> None:
    """A person standing for good 0.6 m beyond the path's last pose, inside the stopping
    corridor that runs on past the end: the robot stops short of them, waits
    ``dense.pause_timeout_s`` for the way to clear, then ends the repeat where it stands
    (FINISHED) instead of waiting for ever; on true poses it never came closer than 0.3 m and
    ended within the completion radius of the end."""
    from snapnav.sim.obstacles import ObstacleScript
    from snapnav.sim.scenarios import person_trigger_m

    end = taught.path_poses()[-1]
    person = ObstacleScript(
        "standing", (float(end[0]) + 0.6, float(end[1])), 0.0,
        trigger_m=person_trigger_m("standing", 0.25, 0.8), stand_s=600.0,
    )  # fmt: skip
    sc = make_scenario("mini").with_(obstacle=person, name="mini+beyond_the_end")
    result = run(sc, taught)
    o = result.obstacle
    assert o is not None
    assert o.stops >= 1
    assert o.min_clearance_m >= MIN_CLEARANCE_M
    assert result.log.states[-1] == "FINISHED"
    assert result.metrics.completed
    end_event = next(e for e in result.log.events if e.trigger == "end_of_path")
    assert "beyond the path's end" in end_event.reason
    speed = np.abs(np.array(result.log.command)[:, 0])
    hold = np.array(result.log.obstacle_hold)
    assert speed[hold].max() <= 0.25  # held: ramping down, never driving on
