"""Dynamics of the simulated robots: limits, steady states and disturbances."""

from __future__ import annotations

import math

import numpy as np
import pytest

from snapnav.core.arbiter.robots import DiffDriveParams
from snapnav.errors import ConfigError
from snapnav.sim.dynamics import (
    BoatPhysics,
    BoatPlant,
    DiffDrivePhysics,
    DiffDrivePlant,
    Water,
    boat_thrusts,
    make_dynamics,
)
from snapnav.sim.poses import Pose2D


def twist(v: float, w: float = 0.0) -> np.ndarray:
    return np.array([v, 0.0, 0.0, 0.0, 0.0, w])


def test_diff_drive_reaches_commanded_speed_within_acceleration_limit() -> None:
    robot = DiffDrivePlant(physics=DiffDrivePhysics(slip_sigma=0.0, motor_accel_mps2=1.0))
    robot.step(twist(0.5), 0.2)
    assert robot.speed == pytest.approx(0.2, abs=1e-9)  # a·t, still accelerating
    robot.step(twist(0.5), 0.5)
    assert robot.speed == pytest.approx(0.5, abs=1e-9)
    # distance: ramp 0.5 s (0.125 m) then cruise 0.2 s at 0.5 m/s (0.1 m)
    assert robot.pose.x == pytest.approx(0.225, abs=5e-3)
    assert robot.pose.y == pytest.approx(0.0, abs=1e-12)


def test_diff_drive_clips_wheels_keeping_the_curvature() -> None:
    robot = DiffDrivePlant(
        DiffDriveParams(wheel_base_m=0.4, max_wheel_mps=0.5), DiffDrivePhysics(slip_sigma=0.0)
    )
    sp = robot.wheel_setpoints(1.0, 1.0)  # wants 0.8 and 1.2 m/s
    assert np.abs(sp).max() == pytest.approx(0.5)
    assert (sp[1] - sp[0]) / 0.4 / sp.mean() == pytest.approx(1.0)  # ω/v unchanged


def test_diff_drive_turns_a_circle_of_the_commanded_radius() -> None:
    robot = DiffDrivePlant(physics=DiffDrivePhysics(slip_sigma=0.0, motor_accel_mps2=100.0))
    robot.step(twist(0.3, 0.3), math.pi / 0.3)  # half a circle of radius 1 m
    assert robot.pose.x == pytest.approx(0.0, abs=0.02)
    assert robot.pose.y == pytest.approx(2.0, abs=0.02)
    assert abs(robot.pose.yaw) == pytest.approx(math.pi, abs=0.02)


def test_diff_drive_slip_perturbs_but_is_seeded() -> None:
    def run(seed: int) -> Pose2D:
        r = DiffDrivePlant(physics=DiffDrivePhysics(slip_sigma=0.05, seed=seed))
        r.step(twist(0.4), 10.0)
        return r.pose

    a, b, c = run(1), run(1), run(2)
    assert (a.x, a.y) == (b.x, b.y)
    assert a.y != c.y
    assert abs(a.y) > 1e-4
    assert a.x == pytest.approx(3.8, abs=0.3)


def test_boat_thrust_sets_acceleration_not_speed() -> None:
    p = BoatPhysics()
    boat = BoatPlant(p)
    boat.step_thrust(10.0, 10.0, 0.01)
    # from rest: u̇ = (T_L + T_R) / (m + X_a)
    assert boat.velocity_body[0] / 0.01 == pytest.approx(
        20.0 / (p.mass_kg + p.added_mass_surge_kg), rel=1e-6
    )
    boat.step_thrust(10.0, 10.0, 1.0)
    assert 0.0 < boat.speed < 0.6  # still far from the steady state


def test_boat_top_speed_is_drag_limited() -> None:
    p = BoatPhysics(air_density=0.0)  # water drag only
    boat = BoatPlant(p)
    boat.step_thrust(p.thrust_limit_n, p.thrust_limit_n, 60.0)
    # X_u·u + X_uu·u² = 2·T_max
    expected = (
        -p.drag_surge_lin
        + math.sqrt(p.drag_surge_lin**2 + 8 * p.drag_surge_quad * p.thrust_limit_n)
    ) / (2 * p.drag_surge_quad)
    assert boat.speed == pytest.approx(expected, rel=1e-3)
    boat.step_thrust(2 * p.thrust_limit_n, 2 * p.thrust_limit_n, 10.0)  # clipped
    assert boat.speed == pytest.approx(expected, rel=1e-3)


def test_boat_allocation_holds_commanded_speed_in_calm_water() -> None:
    boat = BoatPlant()
    for _ in range(300):
        boat.step(twist(0.4), 0.1)
    assert boat.velocity_body[0] == pytest.approx(0.4, abs=0.005)  # air drag costs a little
    spin = BoatPlant()
    for _ in range(300):
        spin.step(twist(0.0, 0.3), 0.1)
    assert spin.velocity_body[2] == pytest.approx(0.3, abs=1e-3)
    tl, tr = boat_thrusts(0.4, 0.2, boat.physics, boat.separation_m)
    assert tr > tl


def test_wind_drifts_a_boat_downwind() -> None:
    boat = BoatPlant(water=Water(wind_mps=(0.0, -3.0)))  # blowing towards -y, boat heading +x
    boat.reset(Pose2D(0.0, 0.0, 0.0))
    for _ in range(200):
        boat.step(twist(0.0), 0.1)
    assert boat.pose.y < -0.5  # drifted south by more than half a metre in 20 s
    assert abs(boat.pose.x) < 0.2
    calm = BoatPlant()
    calm.step(twist(0.0), 20.0)
    assert calm.pose.y == 0.0


def test_current_carries_the_boat_over_ground() -> None:
    boat = BoatPlant(water=Water(current_mps=(0.1, 0.0)))
    boat.step(twist(0.0), 10.0)
    assert boat.pose.x == pytest.approx(1.0, abs=0.01)  # less a little air drag


def test_waves_roll_and_pitch_the_camera_only_when_there_are_waves() -> None:
    calm = BoatPlant()
    calm.step(twist(0.3), 3.0)
    assert calm.roll == 0.0
    assert calm.pitch == 0.0
    assert calm.heave == 0.0
    rough = BoatPlant(water=Water(wave_height_m=0.3, wave_period_s=2.0))
    rolls = []
    for _ in range(40):
        rough.step(twist(0.3), 0.05)
        rolls.append(rough.roll)
    assert 0.01 < max(np.abs(rolls)) <= 1.3 * 0.15 * 0.3 + 1e-9
    T = rough.T_world_robot()
    assert np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3))
    assert abs(T[2, 3]) <= 0.15 + 1e-9


def test_make_dynamics_and_bad_commands() -> None:
    assert isinstance(make_dynamics("diff_drive"), DiffDrivePlant)
    assert isinstance(make_dynamics("boat"), BoatPlant)
    with pytest.raises(ConfigError):
        make_dynamics("hovercraft")
    with pytest.raises(ConfigError):
        DiffDrivePlant().step([math.nan, 0, 0, 0, 0, 0], 0.1)
