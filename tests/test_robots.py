"""Robot models, the arbiter's last stage: diff drive wheel limits and boat thrust mapping."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from snapnav.core.arbiter import Arbiter, ArbiterInput, ArbiterMode, RobotModel, Unicycle
from snapnav.core.arbiter.robots import BoatModel, BoatStage, DiffDriveStage
from snapnav.errors import ConfigError

speeds = st.floats(min_value=-5.0, max_value=5.0, allow_nan=False)


def test_models_implement_the_protocol() -> None:
    for robot in (Unicycle(), DiffDriveStage(), BoatStage()):
        assert isinstance(robot, RobotModel)
        assert len(robot.actuator_names) == 2


# -- diff drive ---------------------------------------------------------------------------------


def test_diff_drive_kinematics_round_trip() -> None:
    robot = DiffDriveStage(wheel_base_m=0.5)
    assert robot.wheel_speeds(0.5, 1.0) == (0.25, 0.75)
    assert robot.twist(0.25, 0.75) == (0.5, 1.0)
    assert robot.wheel_speeds(0.0, 2.0) == (-0.5, 0.5)  # turning in place


@given(vx=speeds, wz=speeds)
def test_diff_drive_saturation_keeps_curvature_and_limits(vx: float, wz: float) -> None:
    robot = DiffDriveStage(wheel_base_m=0.4, max_wheel_mps=0.8, max_wheel_accel_mps2=math.inf)
    cmd = robot.command(vx, wz, 0.1)
    vl, vr = cmd.actuators
    assert max(abs(vl), abs(vr)) <= 0.8 + 1e-12
    # same direction in (vx, ωz): the cross product vanishes and no sign flips
    assert cmd.vx_mps * wz - cmd.wz_radps * vx == pytest.approx(0.0, abs=1e-9)
    assert cmd.vx_mps * vx >= 0
    assert cmd.wz_radps * wz >= 0
    unsaturated = max(abs(vx - 0.2 * wz), abs(vx + 0.2 * wz)) <= 0.8
    if unsaturated:
        assert (cmd.vx_mps, cmd.wz_radps) == pytest.approx((vx, wz))
        assert cmd.reason == ""
    else:
        assert "wheel speed limit" in cmd.reason


def test_diff_drive_saturation_example_keeps_the_arc() -> None:
    robot = DiffDriveStage(wheel_base_m=0.5, max_wheel_mps=1.0, max_wheel_accel_mps2=math.inf)
    cmd = robot.command(2.0, 2.0, 0.1)  # wheels (1.5, 2.5) → × 0.4
    np.testing.assert_allclose(cmd.actuators, [0.6, 1.0])
    assert cmd.wz_radps / cmd.vx_mps == pytest.approx(1.0)  # curvature 1/m kept


@given(steps=st.lists(st.tuples(speeds, speeds, st.floats(0.0, 0.5)), min_size=1, max_size=30))
def test_diff_drive_acceleration_limit(steps: list[tuple[float, float, float]]) -> None:
    robot = DiffDriveStage(wheel_base_m=0.4, max_wheel_mps=0.8, max_wheel_accel_mps2=2.0)
    prev = np.zeros(2)
    for vx, wz, dt in steps:
        wheels = robot.command(vx, wz, dt).actuators
        assert np.all(np.abs(wheels) <= 0.8 + 1e-12)
        assert np.all(np.abs(wheels - prev) <= 2.0 * dt + 1e-12)
        prev = wheels


def test_diff_drive_holds_at_zero_dt_and_resets() -> None:
    robot = DiffDriveStage(max_wheel_accel_mps2=1.0)
    np.testing.assert_array_equal(robot.command(0.5, 0.0, 0.0).actuators, [0.0, 0.0])
    np.testing.assert_allclose(robot.command(0.5, 0.0, 0.1).actuators, [0.1, 0.1])
    robot.reset()
    assert robot.wheels_mps == (0.0, 0.0)


@pytest.mark.parametrize(
    "kwargs",
    [{"wheel_base_m": 0.0}, {"max_wheel_mps": -1.0}, {"max_wheel_accel_mps2": math.nan}],
)
def test_diff_drive_config_errors(kwargs: dict[str, float]) -> None:
    with pytest.raises(ConfigError, match=next(iter(kwargs))):
        DiffDriveStage(**kwargs)


# -- boat ---------------------------------------------------------------------------------------


def simulate(
    boat: BoatStage, commands: list[tuple[float, float]], dt: float
) -> list[tuple[float, ...]]:
    """Drive the boat's thrust mapping against its own model; (u, r, T_l, T_r) per step."""
    u = r = 0.0
    out: list[tuple[float, ...]] = []
    for vx, wz in commands:
        tl, tr = boat.command(vx, wz, dt).actuators
        u, r = boat.model.step(u, r, tl, tr, dt)  # the "true" boat: here the same model
        out.append((u, r, float(tl), float(tr)))
    return out


def test_boat_reaches_and_holds_a_commanded_surge_speed() -> None:
    boat, dt = BoatStage(), 0.05
    trace = simulate(boat, [(0.5, 0.0)] * int(30 / dt), dt)
    u = np.array([s[0] for s in trace])
    settled = u[int(6 / dt) :]
    assert np.all(np.abs(settled - 0.5) < 0.005)  # reached within 6 s, then held
    assert np.max(u) < 0.5 * 1.05  # without a large overshoot
    tl, tr = trace[-1][2:]
    assert tl + tr == pytest.approx(boat.model.surge_force_n(0.5), rel=1e-3)  # drag fed forward


def test_boat_reaches_a_yaw_rate_and_stops_again() -> None:
    boat, dt = BoatStage(), 0.05
    trace = simulate(boat, [(0.0, 0.5)] * 200 + [(0.0, 0.0)] * 200, dt)
    assert trace[199][1] == pytest.approx(0.5, abs=0.005)
    assert trace[199][0] == pytest.approx(0.0, abs=1e-9)  # pure yaw: no surge
    assert abs(trace[-1][1]) < 0.005  # and it stops turning when told


def test_boat_respects_thrust_and_rate_limits() -> None:
    model = BoatModel(max_thrust_n=20.0, max_reverse_thrust_n=8.0, max_thrust_rate_nps=30.0)
    boat, dt = BoatStage(model), 0.05
    rng = np.random.default_rng(1)
    commands = [(float(a), float(b)) for a, b in rng.uniform(-3, 3, size=(400, 2))]
    trace = simulate(boat, commands, dt)
    thrusts = np.array([s[2:] for s in trace])
    assert np.all(thrusts <= 20.0 + 1e-12)
    assert np.all(thrusts >= -8.0 - 1e-12)
    steps = np.abs(np.diff(np.vstack([np.zeros(2), thrusts]), axis=0))
    assert np.all(steps <= 30.0 * dt + 1e-9)


def test_boat_allocation_gives_yaw_priority() -> None:
    boat = BoatStage(BoatModel(max_thrust_n=30.0, max_reverse_thrust_n=15.0))
    tl, tr, saturated = boat.allocate(force_n=100.0, moment_nm=4.0)  # differential 10 N
    assert saturated
    assert tr - tl == pytest.approx(10.0)  # the yaw moment is kept
    assert tr == pytest.approx(30.0)  # the common thrust is shifted to fit
    tl, tr, saturated = boat.allocate(force_n=10.0, moment_nm=0.0)
    assert (tl, tr, saturated) == (5.0, 5.0, False)


def test_boat_model_steady_state_is_exact() -> None:
    model = BoatModel()
    half = 0.5 * model.surge_force_n(0.8)
    u, r = model.step(0.8, 0.0, half, half, 1.0)
    assert u == pytest.approx(0.8, rel=1e-12)
    assert r == 0.0


def test_boat_config_errors() -> None:
    with pytest.raises(ConfigError, match="mass_kg"):
        BoatModel(mass_kg=0.0)
    with pytest.raises(ConfigError, match="surge_gain_per_s"):
        BoatStage(surge_gain_per_s=-1.0)


# -- in the arbiter -----------------------------------------------------------------------------


def test_arbiter_with_diff_drive_sends_wheel_speeds() -> None:
    robot = DiffDriveStage(wheel_base_m=0.4, max_wheel_mps=0.8, max_wheel_accel_mps2=math.inf)
    arb = Arbiter(robot=robot)
    op = np.array([0.3, 0.0, 0.0, 0.0, 0.0, 0.5])
    out = arb.step(ArbiterInput(0.0, ArbiterMode.TEACH, operator_twist=op))
    np.testing.assert_allclose(out.actuators, [0.2, 0.4])
    np.testing.assert_allclose(out.twist_robot, op)


def test_arbiter_with_a_slow_diff_drive_reports_the_wheels_actually_sent() -> None:
    arb = Arbiter(robot=DiffDriveStage(max_wheel_accel_mps2=1.0))
    op = np.array([0.5, 0.0, 0.0, 0.0, 0.0, 0.0])
    arb.step(ArbiterInput(0.0, ArbiterMode.TEACH, operator_twist=op))
    out = arb.step(ArbiterInput(0.1, ArbiterMode.TEACH, operator_twist=op))
    np.testing.assert_allclose(out.actuators, [0.1, 0.1])
    assert out.twist_robot[0] == pytest.approx(0.1)
    assert any(stage == "robot" for stage, _ in out.notes)


def test_arbiter_with_boat_sends_thrusts() -> None:
    boat = BoatStage()
    arb = Arbiter(robot=boat)
    op = np.array([0.4, 0.0, 0.0, 0.0, 0.0, 0.0])
    for i in range(200):
        out = arb.step(ArbiterInput(0.05 * i, ArbiterMode.TEACH, operator_twist=op))
    assert out.actuators[0] == pytest.approx(0.5 * boat.model.surge_force_n(0.4), rel=1e-3)
    assert boat.estimate[0] == pytest.approx(0.4, abs=1e-3)
    np.testing.assert_allclose(out.twist_robot, op)
