"""Procedural harbours: plans are pure functions of their seed, vary, and end in the boathouse."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from snapnav.errors import ConfigError, InputError
from snapnav.sim import runner
from snapnav.sim.dynamics import BoatPhysics
from snapnav.sim.operator import BRAKE_LIMIT_S, REST_SPEED_MPS, Operator
from snapnav.sim.procedural.harbors import (
    START,
    build_harbor,
    harbor_plan,
    harbor_scenario,
    parse_harbor_name,
)
from snapnav.sim.scenarios import make_scenario
from snapnav.sim.simulation import Simulation
from snapnav.sim.worlds import make_world


def test_a_plan_is_a_pure_function_of_its_seed_and_seeds_differ() -> None:
    assert harbor_plan(3) == harbor_plan(3)
    plans = [harbor_plan(s) for s in range(12)]
    assert len({p.mass_factor for p in plans}) == 12
    assert {p.camera_hz for p in plans} <= {10.0, 15.0, 30.0}
    assert len({p.camera_hz for p in plans}) > 1
    for p in plans:
        assert 0.8 <= p.mass_factor <= 2.5
        assert 0.5 <= p.drag_factor <= 1.5
        assert 0.0 <= p.thrust_lag_s <= 1.0
        assert p.turn1_rad * p.turn2_rad < 0  # an S: the second turn goes back
        physics = p.physics()
        assert physics.mass_kg == pytest.approx(p.mass_factor * BoatPhysics().mass_kg)
        assert physics.thrust_lag_s == p.thrust_lag_s


def test_the_approach_is_an_s_of_metres_and_the_boathouse_is_built_around_its_end() -> None:
    for seed in (0, 4, 8):
        plan = harbor_plan(seed)
        end = plan.end_pose()
        length = math.hypot(end.x - START.x, end.y - START.y)
        assert 10.0 < length < 30.0
        assert abs(math.degrees(end.yaw)) < 10.0  # the S straightens out before the boathouse
        xml = build_harbor(plan).xml
        assert "bh_0" in xml
        assert "bh_out" in xml
    assert make_world("harbor:4").name == "harbor:4"


def test_the_simulated_teach_ends_where_the_plan_put_the_boathouse() -> None:
    """Ground truth: the simulator's teach run (rendered, the default navigator's thrusts) ends
    where :meth:`HarborPlan.end_pose` predicted, so the boat stops inside the boathouse — at
    rest: the operator brakes after the script (``Scenario.teach_to_rest``)."""
    seed = 21  # a 10 Hz camera and one of the shortest approaches
    sc = harbor_scenario(seed, half_resolution=True)
    assert sc.boat_physics == harbor_plan(seed).physics()
    with Simulation(sc, seed=seed) as sim:
        taught = runner.teach(sim, ["dense"])
        end = sim.dynamics.pose
        assert abs(sim.dynamics.speed) < REST_SPEED_MPS
    assert taught.duration_s < Operator(sc.script).duration_s + BRAKE_LIMIT_S
    predicted = harbor_plan(seed).end_pose()
    assert math.hypot(end.x - predicted.x, end.y - predicted.y) < 0.05
    poses = np.asarray(taught.path_poses())
    assert np.ptp(poses[:, 1]) > 0.5  # the approach swings sideways, not a straight line
    # the end lies between the boathouse's side walls and in front of its back wall
    plan = harbor_plan(seed)
    c, s = math.cos(predicted.yaw), math.sin(predicted.yaw)
    dx, dy = end.x - predicted.x, end.y - predicted.y
    assert abs(-s * dx + c * dy) < plan.house_half_width_m
    assert c * dx + s * dy < plan.house_gap_m


def test_a_twist_only_scenario_drives_the_boat_by_its_twist_and_ignores_thrusts() -> None:
    """``Scenario.twist_only``: the thrusts a navigator sends are not applied; the boat's own
    inverse turns the twist into thrusts (ground truth: the plant's pose)."""
    twist = np.array([0.3, 0.0, 0.0, 0.0, 0.0, 0.1])
    poses = []
    for twist_only, thrusts in ((True, (20.0, -20.0)), (True, None), (False, None)):
        sc = harbor_scenario(4, half_resolution=True, twist_only=twist_only)
        with Simulation(sc) as sim:
            sim.place(sc.start)
            for _ in range(30):
                sim.actuate(SimpleNamespace(twist_robot=twist, actuators=thrusts))
            poses.append(sim.dynamics.pose)
    assert poses[0] == poses[1]  # the thrusts were ignored
    assert poses[0] == poses[2]  # as a boat that was sent no thrusts
    assert poses[0].x > 0.01  # and it moved ahead on the twist


def test_a_scaled_hull_scales_masses_drags_and_thrust_and_refuses_bad_factors() -> None:
    p = BoatPhysics()
    assert p.scaled() == p
    q = p.scaled(mass=2.0, drag=0.5, thrust=1.5)
    assert q.added_mass_sway_kg == 2.0 * p.added_mass_sway_kg
    assert q.drag_yaw_quad == 0.5 * p.drag_yaw_quad
    assert q.thrust_limit_n == 1.5 * p.thrust_limit_n
    assert q.wind_area_y_m2 == p.wind_area_y_m2  # the rest unchanged
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ConfigError, match="factors must be > 0"):
            p.scaled(mass=bad)


def test_harbour_names_parse_and_bad_names_fail_clearly() -> None:
    assert parse_harbor_name("harbor:12") == (12, False)
    assert parse_harbor_name("harbor:12:twist") == (12, True)
    assert make_scenario("harbor:2").boat_physics == harbor_plan(2).physics()
    assert make_scenario("harbor:2:twist").twist_only
    assert make_world("harbor:2:twist").name == "harbor:2:twist"
    # the cmd_vel version is another approach (the boat turns as much as it is asked)
    assert harbor_plan(2, twist_only=True).end_pose() != harbor_plan(2).end_pose()
    for bad in ("harbor", "harbor:x", "harbor:-1", "harbour:3", "harbor:1:2", "harbor:1:twist:2"):
        with pytest.raises(InputError):
            parse_harbor_name(bad)
    with pytest.raises(InputError):
        harbor_plan(-1)
