"""The simulator's person on the path: its scripts, the ground-truth gap, and that the renderer
shows it where the script puts it (and nowhere while hidden)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from snapnav.errors import InputError
from snapnav.sim.metrics import obstacle_metrics, polygon_gap
from snapnav.sim.obstacles import ObstacleRun, ObstacleScript, rectangle
from snapnav.sim.poses import Pose2D
from snapnav.sim.scenarios import make_scenario, with_obstacle
from snapnav.sim.simulation import Simulation

FAR = Pose2D(-10.0, 0.0, 0.0)  # a robot too far away to start the script
NEAR = Pose2D(0.0, 0.0, 0.0)


def test_polygon_gap_of_rotated_rectangles() -> None:
    a = rectangle(Pose2D(0.0, 0.0, 0.0), 0.25, 0.2, 0.225)
    b = rectangle(Pose2D(1.0, 0.0, math.pi / 4), 0.15, 0.15, 0.25)
    corner = 1.0 - math.hypot(0.15, 0.25) * math.cos(math.atan2(0.25, 0.15) - math.pi / 4)
    assert polygon_gap(a, b) == pytest.approx(corner - 0.25, abs=1e-9)
    assert polygon_gap(a, rectangle(Pose2D(0.3, 0.0, 0.0), 0.1, 0.1, 0.1)) == 0.0
    with pytest.raises(InputError):
        polygon_gap([(0, 0), (1, 0)], a)


def test_crossing_waits_then_walks_across_and_stays_beside() -> None:
    run = ObstacleRun(ObstacleScript("crossing", (2.0, 0.0), 0.0, trigger_m=2.0))
    assert run.pose(0.0, FAR).y == pytest.approx(-1.0)  # waiting on the right
    assert run.triggered_at is None
    assert run.pose(1.0, NEAR).y == pytest.approx(-1.0)  # triggered now
    assert run.pose(2.25, FAR).y == pytest.approx(0.0)  # on the path 1.25 s later (0.8 m/s)
    assert run.pose(10.0, FAR).y == pytest.approx(1.2)  # and stays beside it, on the left
    assert run.pose(10.0, FAR).yaw == pytest.approx(math.pi / 2)  # shoulders along the path


def test_standing_steps_in_stands_then_leaves() -> None:
    script = ObstacleScript("standing", (2.0, 0.0), 0.0, trigger_m=2.0, stand_s=3.0)
    run = ObstacleRun(script)
    assert run.pose(0.0, FAR).y == pytest.approx(-1.0)  # waiting beside the path
    assert run.pose(1.0, NEAR).y == pytest.approx(-1.0)  # triggered: steps in at 0.8 m/s
    assert run.pose(1.625, FAR).y == pytest.approx(-0.5)
    assert run.pose(2.25, FAR).y == pytest.approx(0.0)  # on the path, facing the robot
    assert run.pose(5.25, FAR).y == pytest.approx(0.0)  # for stand_s
    assert run.pose(5.75, FAR).y == pytest.approx(0.4)  # leaving to the left
    assert run.pose(20.0, FAR).y == pytest.approx(1.2)
    assert run.pose(20.0, FAR).yaw == 0.0


def test_trigger_puts_the_person_in_the_corridor_beyond_the_stopping_distance() -> None:
    from snapnav.sim.obstacles import trigger_m

    speed, walk, stop = 0.5, 0.4, 0.8
    d = trigger_m("crossing", speed, walk, stopping_m=stop)
    run = ObstacleRun(ObstacleScript("crossing", (5.0, 0.0), 0.0, trigger_m=d, walk_mps=walk))
    x, t = 0.0, 0.0
    while run.triggered_at is None or abs(run.pose(t, Pose2D(x, 0.0, 0.0)).y) > 0.325 + 0.15:
        run.pose(t, Pose2D(x, 0.0, 0.0))
        x, t = x + speed * 0.01, t + 0.01
    face = 5.0 - 0.25
    assert face - (x + 0.25) == pytest.approx(stop + 0.1, abs=0.01)


def test_obstacle_metrics_count_pauses() -> None:
    m = obstacle_metrics([1.0, 0.5, math.nan], [False, True, False], [True, False, False], 0.1)
    assert (m.min_clearance_m, m.stops, m.resumes) == (0.5, 1, 1)
    assert m.paused_s == pytest.approx(0.1)


def test_with_obstacle_needs_a_spot_and_a_kind() -> None:
    with pytest.raises(InputError, match="no obstacle spot"):
        with_obstacle(make_scenario("harbor"), "standing")
    with pytest.raises(InputError, match="crossing"):
        with_obstacle(make_scenario("mini"), "dancing")


@pytest.mark.slow
def test_the_renderer_shows_the_person_only_during_a_repeat() -> None:
    sc = with_obstacle(make_scenario("mini"), "standing", trigger_m=5.0, walk_mps=100.0)
    with Simulation(sc) as sim:
        sim.place(sc.start)
        h, w = sc.camera.height, sc.camera.width
        empty = sim.capture(0.0).depth[h // 2, w // 2]  # teach: nobody there
        sim.start_obstacle()
        sim.capture(0.1)  # starts the script: the person steps onto the path at once
        seen = sim.capture(0.2).depth[h // 2, w // 2]
        gap = sim.clearance_m()
        sim.stop_obstacle()
        again = sim.capture(0.3).depth[h // 2, w // 2]
    camera_to_face = 2.1 - 0.15 - (sc.start.x + 0.1)
    assert seen == pytest.approx(camera_to_face, abs=0.02)
    assert empty > seen + 1.0
    assert again == pytest.approx(empty, abs=0.08)  # the sensor noise at 3.5 m: σ ≈ 2 cm
    assert gap == pytest.approx(2.1 - 0.15 - (sc.start.x + 0.25), abs=1e-6)
    assert np.isnan(sim.clearance_m())
