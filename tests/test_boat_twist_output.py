"""The twist a boat sends through ``cmd_vel``: the twist of the thrusts it wants
(``BoatControlConfig.twist_output = "thrust"``), for a driver that turns a twist into thrusts
by its boat's steady-state inverse; the wanted twist itself as ``ArbiterOutput.setpoint``."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from boat_world import homing_from_truth
from snapnav.core.arbiter import Arbiter, ArbiterConfig, ArbiterInput, ArbiterMode, BoatStage
from snapnav.core.arbiter.config import BoatControlConfig
from snapnav.core.arbiter.robots import BoatModel
from snapnav.errors import ConfigError
from snapnav.sim.dynamics import BoatPhysics, boat_thrusts
from snapnav.sim.poses import Pose2D


def _drive(stage: BoatStage, vx: float, wz: float, seconds: float, dt: float = 0.1) -> None:
    for _ in range(round(seconds / dt)):
        stage.command(vx, wz, dt)


def test_once_the_boat_runs_at_the_wanted_speed_the_thrust_twist_is_that_speed() -> None:
    stage = BoatStage()
    _drive(stage, 0.3, 0.1, 30.0)
    vx, wz = stage.thrust_twist()
    assert vx == pytest.approx(0.3, abs=1e-3)
    assert wz == pytest.approx(0.1, abs=1e-3)


def test_braking_through_the_twist_asks_for_reverse_where_the_setpoint_asks_for_nothing() -> None:
    """From 0.3 m/s to a stop: the wanted twist is 0, whose steady-state thrust is 0 (the boat
    would coast); the thrust twist asks for a reverse speed, whose thrust brakes."""
    stage = BoatStage()
    _drive(stage, 0.3, 0.0, 30.0)
    stage.command(0.0, 0.0, 0.1)
    vx, _ = stage.thrust_twist()
    assert vx < -0.2
    _drive(stage, 0.0, 0.0, 30.0)
    assert stage.thrust_twist() == pytest.approx((0.0, 0.0), abs=1e-3)


@settings(max_examples=60, deadline=None)
@given(
    vx=st.floats(-0.5, 0.5), wz=st.floats(-1.0, 1.0), seconds=st.floats(0.1, 5.0),
)  # fmt: skip
def test_a_driver_inverting_the_model_applies_the_stage_thrusts(
    vx: float, wz: float, seconds: float
) -> None:
    """A steady-state inverse with the model's own drag turns the thrust twist back into the
    thrusts the stage sent, whatever the command and however far the boat is from it."""
    model = BoatModel()
    stage = BoatStage(model)
    _drive(stage, vx, wz, seconds)
    tv, tw = stage.thrust_twist()
    assert math.isfinite(tv)
    assert math.isfinite(tw)
    physics = BoatPhysics(
        drag_surge_quad=model.drag_surge_quad_nsm2, drag_surge_lin=model.drag_surge_lin_nsm,
        drag_yaw_quad=model.drag_yaw_quad_nms2, drag_yaw_lin=model.drag_yaw_lin_nms,
        thrust_limit_n=1e9,
    )  # fmt: skip
    tl, tr = boat_thrusts(tv, tw, physics, model.thruster_separation_m)
    assert (tl, tr) == pytest.approx(stage.thrusts_n, abs=1e-6)


def _arbiter(twist_output: str) -> Arbiter:
    cfg = ArbiterConfig(boat=BoatControlConfig(twist_output=twist_output))  # type: ignore[arg-type]
    return Arbiter(cfg, robot=BoatStage())


def test_the_arbiter_sends_the_thrust_twist_and_reports_the_setpoint() -> None:
    rng = np.random.default_rng(0)
    arb, plain = _arbiter("thrust"), _arbiter("setpoint")
    recorded = np.array([0.3, 0, 0, 0, 0, 0.0])
    for k in range(30):
        h = homing_from_truth(Pose2D(0.0, 0.2, 0.0), 0.0, rng, 0.0)
        out = arb.step(ArbiterInput(0.1 * k, ArbiterMode.DENSE, h, recorded_twist=recorded))
        ref = plain.step(ArbiterInput(0.1 * k, ArbiterMode.DENSE, h, recorded_twist=recorded))
        assert out.setpoint is not None
        assert np.array_equal(out.wanted, out.setpoint)
        assert np.array_equal(out.setpoint, ref.twist_robot)  # the law itself is unchanged
        assert np.array_equal(out.actuators, ref.actuators)
        assert np.array_equal(ref.wanted, ref.twist_robot)
        lim = arb.config.limits
        assert abs(out.twist_robot[0]) <= lim.max_vx_mps
        assert abs(out.twist_robot[5]) <= lim.max_wz_radps
    assert not np.allclose(out.twist_robot, out.setpoint)  # still accelerating after 3 s


def test_a_ground_robot_sends_its_setpoint() -> None:
    arb = Arbiter(ArbiterConfig())
    op = np.array([0.2, 0, 0, 0, 0, 0.1])
    for k in range(10):
        out = arb.step(ArbiterInput(0.1 * k, ArbiterMode.TEACH, operator_twist=op))
        assert np.array_equal(out.twist_robot, out.wanted)


def test_while_teaching_a_boat_the_wanted_twist_is_the_operator_s() -> None:
    """What a taught path records (``wanted``) is the operator's command, not the thrust twist
    that accelerates the boat towards it."""
    arb = _arbiter("thrust")
    op = np.array([0.3, 0, 0, 0, 0, 0.0])
    outs = [
        arb.step(ArbiterInput(0.1 * k, ArbiterMode.TEACH, operator_twist=op)) for k in range(40)
    ]
    assert outs[-1].wanted[0] == pytest.approx(0.3)
    assert max(o.twist_robot[0] for o in outs) > 0.35  # accelerating: more than the speed wanted


def test_a_bad_twist_output_is_a_clear_error() -> None:
    with pytest.raises(ConfigError, match="twist_output"):
        BoatControlConfig(twist_output="thrusts")  # type: ignore[arg-type]


@pytest.mark.parametrize("value", ["yes", 1, None])
def test_a_surge_lead_that_is_not_a_boolean_is_a_clear_error(value: object) -> None:
    with pytest.raises(ConfigError, match="surge_lead"):
        BoatControlConfig(surge_lead=value)  # type: ignore[arg-type]
