"""Guarantee 4 — stale input: when frames stop arriving or homing stops succeeding, the command
ramps to zero within the watchdog time; when the operator touches the joystick, autonomy yields
at once (the same tick).

Closed loop on ground truth, as in ``tests/test_navigator_kinematic.py``: a path taught in the
synthetic point world, repeated by a unicycle robot that moves exactly as commanded. The times the
command must be zero by are the arbiter's (``SafetyConfig``):

- frames stop, sparse: ``watchdog_s`` after the last successful homing;
- frames stop or homing fails, dense: the recorded feed-forward for ``dense_blind_s``, then zero
  ``stop_ramp_s`` later;
- homing fails, sparse: ``stop_ramp_s`` after the first failed frame.

"Frames stop arriving" means the control loop keeps ticking the Navigator's arbiter with no new
homing result (a loop that keeps its command rate when the camera dies); the ROS node does this
with its own image watchdog as well (``tests/test_ros1_node.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import snapnav
from snapnav.core.arbiter import ArbiterInput, ArbiterMode, ArbiterOutput, RobotModel
from snapnav.core.arbiter import Unicycle as NoWheelLimits
from snapnav.core.navigator import Navigator, NavigatorConfig, NavigatorStep
from snapnav.core.path import MapMetadata, TaughtPath, Variant
from snapnav.core.supervisor import SupervisorState
from snapnav.core.view import View
from synthetic_world import PointWorld, Unicycle

CAM = snapnav.kinect_camera()
WORLD = PointWorld(CAM)
DT = 0.1
CONFIG = NavigatorConfig()
SAFETY, LIMITS = CONFIG.arbiter.safety, CONFIG.arbiter.limits


def teach(variant: Variant) -> TaughtPath:
    """6 s at 0.3 m/s with a gentle left turn in the middle."""
    nav = Navigator(CAM, NavigatorConfig(variant=variant))
    path = TaughtPath(MapMetadata(camera=CAM, variant=variant))
    robot = Unicycle()
    nav.start_teach(path)
    for k in range(60):
        wz = 0.08 if 15 <= k < 40 else 0.0
        out = nav.teach_step(WORLD.view(*robot.pose, stamp=k * DT), (0.3, 0, 0, 0, 0, wz))
        robot.move(out.command.twist_robot[0], out.command.twist_robot[5], DT)
    nav.stop_teach()
    return path


@pytest.fixture(scope="module")
def paths() -> dict[str, TaughtPath]:
    return {"dense": teach("dense"), "sparse": teach("sparse")}


@dataclass
class Loop:
    """A repeat in progress: the Navigator, the robot and the time."""

    nav: Navigator
    robot: Unicycle
    t: float = 100.0
    last_ok: float = math.nan
    last: NavigatorStep | None = None

    def step(self, view: View | None = None, operator: object = None) -> NavigatorStep:
        frame = view if view is not None else WORLD.view(*self.robot.pose, stamp=self.t)
        out = self.nav.step(frame, operator)
        if out.homing is not None and out.homing.ok:
            self.last_ok = self.t
        self.last = out
        self.move(out.command)
        return out

    def move(self, command: ArbiterOutput, dt: float = DT) -> None:
        self.robot.move(float(command.twist_robot[0]), float(command.twist_robot[5]), dt)
        self.t += dt


def start(
    paths: dict[str, TaughtPath], variant: Variant, seconds: float, robot: RobotModel | None = None
) -> Loop:
    """Repeat ``variant`` from 5 cm beside the start for ``seconds`` with good frames."""
    nav = Navigator(CAM, NavigatorConfig(variant=variant), robot_model=robot)
    nav.start_repeat(paths[variant], localize=False)
    loop = Loop(nav, Unicycle(0.0, 0.05, 0.0))
    for _ in range(round(seconds / DT)):
        out = loop.step()
        assert out.state is SupervisorState.REPEATING
    assert out.command.source == "autonomy"
    assert out.command.twist_robot[0] > 0.1  # driving
    return loop


def speed(command: ArbiterOutput) -> float:
    return float(max(abs(command.twist_robot[0]), abs(command.twist_robot[5])))


# -- frames stop arriving --------------------------------------------------------------------------
@pytest.mark.parametrize("variant", ["dense", "sparse"])
def test_frames_stop_the_command_ramps_to_zero_within_the_watchdog_time(
    paths: dict[str, TaughtPath], variant: Variant
) -> None:
    loop = start(paths, variant, 2.0)
    assert loop.last is not None
    mode = ArbiterMode[loop.last.drive.name]  # what the supervisor asked for last
    assert mode is (ArbiterMode.DENSE if variant == "dense" else ArbiterMode.SPARSE)
    deadline = (
        SAFETY.dense_blind_s + SAFETY.stop_ramp_s if variant == "dense" else SAFETY.watchdog_s
    )
    feed_forward = SAFETY.dense_blind_s if variant == "dense" else 0.0
    last_ok, tick = loop.last_ok, 0.05  # the control loop keeps its 20 Hz without frames
    x_stop = None
    previous = math.inf
    while loop.t < last_ok + deadline + 1.0:
        out = loop.nav.idle(loop.t).command  # no frame, no homing: the Navigator's idle tick
        age = loop.t - last_ok
        assert np.all(np.isfinite(out.twist_robot))
        assert np.all(np.isfinite(out.actuators))
        if age < feed_forward - 1e-6:  # dense: the recorded command alone, unchanged
            assert out.twist_robot[0] == pytest.approx(0.3, abs=0.05), age
        elif age > deadline + 1e-6:
            assert speed(out) == 0.0, (age, out.twist_robot)
            assert not out.actuators.any()
            if x_stop is None:
                x_stop = loop.robot.pose
        if age > feed_forward + 1e-6:
            assert speed(out) <= previous + 1e-12, age  # only ever slower
        previous = speed(out)
        loop.move(out, tick)
    assert x_stop is not None
    assert loop.robot.pose == x_stop  # it really stands


# -- homing stops succeeding -----------------------------------------------------------------------
@pytest.mark.parametrize("variant", ["dense", "sparse"])
def test_homing_stops_succeeding_the_command_ramps_to_zero(
    paths: dict[str, TaughtPath], variant: Variant
) -> None:
    loop = start(paths, variant, 2.0)
    last_ok = loop.last_ok
    first_failure = loop.t
    if variant == "dense":
        feed_forward, deadline = SAFETY.dense_blind_s, SAFETY.dense_blind_s + SAFETY.stop_ramp_s
    else:
        feed_forward, deadline = 0.0, first_failure - last_ok + SAFETY.stop_ramp_s
    x0 = np.array(loop.robot.pose[:2])
    previous = math.inf
    stopped_at = None
    while loop.t < last_ok + max(deadline, CONFIG.supervisor.lost_after_s) + 0.5:
        covered = View.empty("synthetic", CAM.width, CAM.height, 32, stamp=loop.t)  # lens cap
        out = loop.step(covered)
        assert out.homing is None or not out.homing.ok
        age = out.stamp - last_ok
        if age < feed_forward - 1e-6:
            assert out.command.twist_robot[0] == pytest.approx(0.3, abs=0.05), age
        elif age > deadline + 1e-6:
            assert speed(out.command) == 0.0, (age, out.command.twist_robot)
            if stopped_at is None:
                stopped_at = np.array(loop.robot.pose[:2])
        if age > feed_forward + 1e-6:
            assert speed(out.command) <= previous + 1e-12, age
        previous = speed(out.command)
    assert stopped_at is not None
    driven_blind = float(np.linalg.norm(stopped_at - x0))
    top = LIMITS.max_vx_mps
    assert driven_blind <= top * (deadline - (first_failure - last_ok)) + 1e-9
    assert np.array_equal(np.array(loop.robot.pose[:2]), stopped_at)
    assert loop.nav.state is SupervisorState.LOST  # and the run is stopped for good


# -- the operator touches the joystick -------------------------------------------------------------
@pytest.mark.parametrize("variant", ["dense", "sparse"])
@pytest.mark.parametrize(
    "operator",
    [
        (0.0, 0, 0, 0, 0, 0.0),
        (0.1, 0, 0, 0, 0, -0.4),
        (-0.2, 0, 0, 0, 0, 0.0),
        (5.0, 0, 0, 0, 0, 9),
    ],
    ids=["stop", "slow_right", "back", "too_fast"],
)
def test_operator_touch_yields_at_once(
    paths: dict[str, TaughtPath], variant: Variant, operator: tuple[float, ...]
) -> None:
    """The arbiter's command is the operator's (clipped) on the tick it arrives. (The wheels then
    follow it within their own acceleration limit; see the diff-drive test below.)"""
    loop = start(paths, variant, 2.0, NoWheelLimits())
    expected = np.array(operator, dtype=np.float64)
    expected[0] = np.clip(expected[0], -LIMITS.max_vx_mps, LIMITS.max_vx_mps)
    expected[5] = np.clip(expected[5], -LIMITS.max_wz_radps, LIMITS.max_wz_radps)
    for _ in range(5):  # the same tick, every tick the operator holds the stick
        out = loop.step(operator=operator)
        assert out.command.source == "operator"
        np.testing.assert_allclose(out.command.twist_robot, expected, atol=1e-12)
    # released: the dead-man holds the last command for operator_timeout_s, then autonomy
    # resumes from the command sent: faster only within the rate limits, slower at most as fast
    # as a stop ramp (homing may fail where the operator drove to: then it stops)
    sent, released, resumed = expected, loop.t, None
    for _ in range(round((SAFETY.operator_timeout_s + 1.0) / DT)):
        out = loop.step()
        now = out.command.twist_robot
        if out.command.source == "operator":
            assert resumed is None
            np.testing.assert_allclose(now, expected, atol=1e-12)
        else:
            resumed = out.stamp if resumed is None else resumed
            for i, up, limit in ((0, LIMITS.max_ax_mps2, LIMITS.max_vx_mps),
                                 (5, LIMITS.max_alpha_radps2, LIMITS.max_wz_radps)):  # fmt: skip
                down = max(up, limit / SAFETY.stop_ramp_s)
                if abs(now[i]) > abs(sent[i]) or now[i] * sent[i] < 0:
                    assert abs(now[i] - sent[i]) <= up * DT + 1e-9, (i, sent, now)
                else:
                    assert abs(now[i] - sent[i]) <= down * DT + 1e-9, (i, sent, now)
        sent = now
    assert resumed is not None
    assert resumed - released <= SAFETY.operator_timeout_s + DT + 1e-9


@pytest.mark.parametrize("variant", ["dense", "sparse"])
def test_operator_touch_on_a_diff_drive_robot(
    paths: dict[str, TaughtPath], variant: Variant
) -> None:
    """With the default diff-drive model the operator wins the same tick (source "operator"); the
    wheel speeds move towards the operator's command at the wheels' acceleration limit and reach
    it as soon as that limit allows (here: within two ticks)."""
    loop = start(paths, variant, 2.0)
    accel = CONFIG.diff_drive.max_wheel_accel_mps2
    before = np.array(loop.last.command.actuators) if loop.last is not None else np.zeros(2)
    for k in range(4):
        out = loop.step(operator=(0.0, 0, 0, 0, 0, 0.0))  # the operator says stop
        assert out.command.source == "operator"
        wheels = np.asarray(out.command.actuators)
        assert np.all(np.abs(wheels - before) <= accel * DT + 1e-9)
        assert np.all(np.abs(wheels) <= np.abs(before) + 1e-12)  # only ever slower
        if k >= 1:
            assert not wheels.any(), wheels
        before = wheels


def test_operator_yields_at_once_without_frames(paths: dict[str, TaughtPath]) -> None:
    """Frames stopped and the robot ramping down: the joystick still commands at once."""
    loop = start(paths, "dense", 2.0, NoWheelLimits())
    for _ in range(5):
        loop.move(loop.nav.arbiter.step(ArbiterInput(loop.t, ArbiterMode.DENSE)), 0.05)
    touch = np.array([0.0, 0, 0, 0, 0, 0.5])
    out = loop.nav.arbiter.step(ArbiterInput(loop.t, ArbiterMode.DENSE, operator_twist=touch))
    assert out.source == "operator"
    np.testing.assert_allclose(out.twist_robot, touch, atol=1e-12)


# -- only ever slower, whatever stops the robot -----------------------------------------------
STOP_PATHS = ("frames stop", "homing fails", "lost", "operator released")


@given(
    mode=st.sampled_from([ArbiterMode.SPARSE, ArbiterMode.DENSE]),
    path=st.sampled_from(STOP_PATHS),
    driven_ticks=st.integers(1, 30),  # stop while still accelerating, or later
    target=st.floats(0.2, 1.0),
    turn=st.floats(-0.8, 0.8),
    dt=st.sampled_from([0.033, 0.05, 0.1]),
)
@settings(max_examples=150, deadline=None)
def test_once_a_stop_begins_the_command_is_only_ever_slower(
    mode: ArbiterMode, path: str, driven_ticks: int, target: float, turn: float, dt: float
) -> None:
    """Every stop path, sparse and dense: from the tick the stop begins, |vx| and |ωz| never
    rise, and the command is zero within the longest stop time of the safety config. The stop
    begins at once for sparse without new homing, a failed sparse homing and STOP (LOST); after
    the blind feed-forward (``dense_blind_s``) for dense; after ``operator_timeout_s`` once the
    operator lets go."""
    from snapnav.core.arbiter import Arbiter, ArbiterConfig
    from synthetic_world import homing_fail, homing_ok

    arb = Arbiter(ArbiterConfig())
    recorded = np.array([target, 0, 0, 0, 0, turn])
    twist = (target, 0.05, 0, 0, 0, turn)
    t = 0.0
    operator = path == "operator released"
    for _ in range(driven_ticks):  # accelerating towards the target
        t += dt
        if operator:
            arb.step(ArbiterInput(t, ArbiterMode.TEACH, operator_twist=recorded))
        else:
            arb.step(ArbiterInput(t, mode, homing=homing_ok(0.3, twist), recorded_twist=recorded))
    previous = (math.inf, math.inf)
    if operator:
        begins = t + SAFETY.operator_timeout_s
    elif path == "lost" or mode is ArbiterMode.SPARSE:
        begins = t
    else:
        begins = t + SAFETY.dense_blind_s
    deadline = t + SAFETY.watchdog_s + SAFETY.dense_blind_s + 2 * SAFETY.stop_ramp_s
    while t < deadline + 0.5:
        t += dt
        if path == "frames stop":
            inp = ArbiterInput(t, mode)
        elif path == "homing fails":
            inp = ArbiterInput(t, mode, homing=homing_fail(), recorded_twist=recorded)
        elif path == "lost":
            inp = ArbiterInput(t, ArbiterMode.STOP)
        else:
            inp = ArbiterInput(t, ArbiterMode.TEACH)
        out = arb.step(inp).twist_robot
        now = (abs(float(out[0])), abs(float(out[5])))
        if t > begins + 1e-9:
            assert now[0] <= previous[0] + 1e-9, (path, t, now, previous)
            assert now[1] <= previous[1] + 1e-9, (path, t, now, previous)
        previous = now
        if t > deadline:
            assert now == (0.0, 0.0), (path, t, now)
