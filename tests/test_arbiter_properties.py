"""Property tests of the arbiter's safety invariants, over generated sequences of inputs.

Generated inputs include NaN, ±inf, huge values, stamps that repeat, go backwards or are not
finite, every mode, node changes, successful, failed and non-finite homing results.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from snapnav.core.arbiter import (
    Arbiter,
    ArbiterConfig,
    ArbiterInput,
    ArbiterMode,
    BoatStage,
    DiffDriveStage,
    LimitsConfig,
    RobotModel,
    SafetyConfig,
)
from snapnav.core.homing.result import FailureReason, HomingResult

PROPERTY = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
EPS_T = 1e-9  # the arbiter's ages are sums of time steps: allow float rounding of the stamps

wild = st.floats(allow_nan=True, allow_infinity=True)
component = st.one_of(st.floats(-3.0, 3.0), wild)
vectors = st.lists(component, min_size=6, max_size=6).map(lambda v: np.array(v, dtype=float))
finite_vectors = st.lists(st.floats(-3.0, 3.0), min_size=6, max_size=6).map(np.array)
twists = st.one_of(st.none(), vectors)


def success(t: np.ndarray) -> HomingResult:
    """A successful homing result with twist t; t may hold NaN/inf (the arbiter must cope)."""
    t = np.asarray(t, dtype=np.float64)
    mag = math.hypot(t[0], t[1], t[5]) if np.all(np.isfinite(t)) else math.nan
    return HomingResult(
        ok=True, twist_camera=t.copy(), twist_robot=t, magnitude=mag, n_matches=30,
        n_inliers=20, current_uv=np.zeros((0, 2)), target_uv=np.zeros((0, 2)),
        fallback_fraction=0.0,
    )  # fmt: skip


FAILED = HomingResult.failure(FailureReason.TOO_FEW_INLIERS)
homings = st.one_of(st.none(), st.just(FAILED), vectors.map(success))
no_success = st.one_of(st.none(), st.just(FAILED), st.just(success(np.full(6, math.nan))))
modes = st.sampled_from(list(ArbiterMode))


@st.composite
def stamp_sequences(draw: st.DrawFn, n: int) -> list[float]:
    """Mostly increasing stamps, with repeats, jumps back, huge jumps and non-finite values."""
    t, out = 0.0, []
    for _ in range(n):
        kind = draw(st.sampled_from(["step", "step", "step", "repeat", "wild"]))
        if kind == "step":
            t = t + draw(st.floats(0.0, 0.7))
            out.append(t)
        elif kind == "repeat":
            out.append(t)
        else:
            s = draw(wild)
            out.append(s)
            if math.isfinite(s):
                t = s
    return out


@st.composite
def input_sequences(draw: st.DrawFn, max_size: int = 40) -> list[ArbiterInput]:
    n = draw(st.integers(1, max_size))
    stamps = draw(stamp_sequences(n))
    return [
        ArbiterInput(
            stamp=s,
            mode=draw(modes),
            homing=draw(homings),
            recorded_twist=draw(twists),
            operator_twist=draw(st.one_of(st.none(), st.none(), vectors)),
            node_changed=draw(st.booleans()),
        )
        for s in stamps
    ]


limits_configs = st.builds(
    LimitsConfig,
    max_vx_mps=st.floats(0.01, 3.0),
    max_wz_radps=st.floats(0.01, 3.0),
    max_ax_mps2=st.floats(0.01, 10.0),
    max_alpha_radps2=st.floats(0.01, 10.0),
    max_dt_s=st.floats(0.01, 2.0),
)
configs = st.one_of(
    st.just(ArbiterConfig()), limits_configs.map(lambda lim: ArbiterConfig(limits=lim))
)


@dataclass
class RobotCase:
    robot: RobotModel | None

    def check(self, actuators: np.ndarray) -> None:
        assert actuators.shape == (2,)
        assert np.all(np.isfinite(actuators))
        if isinstance(self.robot, DiffDriveStage):
            assert np.all(np.abs(actuators) <= self.robot.max_wheel_mps + 1e-12)
        if isinstance(self.robot, BoatStage):
            m = self.robot.model
            assert np.all(actuators <= m.max_thrust_n + 1e-12)
            assert np.all(actuators >= -m.max_reverse_thrust_n - 1e-12)


robots = st.sampled_from(["none", "diff_drive", "boat"]).map(
    lambda name: RobotCase(
        {"none": None, "diff_drive": DiffDriveStage(), "boat": BoatStage()}[name]
    )
)


def within_limits(out_twist: np.ndarray, lim: LimitsConfig) -> None:
    assert out_twist.shape == (6,)
    assert np.all(np.isfinite(out_twist))
    assert abs(out_twist[0]) <= lim.max_vx_mps
    assert abs(out_twist[5]) <= lim.max_wz_radps
    assert np.all(out_twist[1:5] == 0.0)


@PROPERTY
@given(config=configs, robot=robots, inputs=input_sequences())
def test_output_is_always_finite_and_within_limits(
    config: ArbiterConfig, robot: RobotCase, inputs: list[ArbiterInput]
) -> None:
    arb = Arbiter(config, robot.robot)
    for inp in inputs:
        out = arb.step(inp)
        within_limits(out.twist_robot, config.limits)
        robot.check(out.actuators)
        assert out.source in ("operator", "autonomy", "stop")
        assert all(isinstance(s, str) and isinstance(r, str) and r for s, r in out.notes)


@PROPERTY
@given(config=configs, inputs=input_sequences(), operator=finite_vectors, mode=modes)
def test_an_operator_command_always_wins(
    config: ArbiterConfig, inputs: list[ArbiterInput], operator: np.ndarray, mode: ArbiterMode
) -> None:
    arb = Arbiter(config)
    for inp in inputs:
        arb.step(inp)
    last = inputs[-1].stamp
    stamp = last + 0.1 if math.isfinite(last) else 0.0
    out = arb.step(ArbiterInput(stamp, mode, homing=success(np.ones(6)), operator_twist=operator))
    lim = config.limits
    expected = [
        float(np.clip(operator[0], -lim.max_vx_mps, lim.max_vx_mps)),
        0.0, 0.0, 0.0, 0.0,
        float(np.clip(operator[5], -lim.max_wz_radps, lim.max_wz_radps)),
    ]  # fmt: skip
    assert out.source == "operator"
    assert out.twist_robot.tolist() == expected


@st.composite
def tails(draw: st.DrawFn) -> tuple[list[float], list[HomingResult | None]]:
    """Strictly increasing stamp offsets after the last success, and no-success homings."""
    n = draw(st.integers(5, 60))
    dts = draw(st.lists(st.floats(0.001, 0.3), min_size=n, max_size=n))
    offsets = list(np.cumsum(dts))
    return offsets, [draw(no_success) for _ in range(n)]


@PROPERTY
@given(
    prefix=input_sequences(max_size=15),
    tail=tails(),
    t0=st.floats(-1e6, 1e6),
    watchdog=st.floats(0.1, 3.0),
    ramp_fraction=st.floats(0.05, 1.0),
)
def test_without_fresh_homing_the_command_reaches_zero_within_the_watchdog_time(
    prefix: list[ArbiterInput],
    tail: tuple[list[float], list[HomingResult | None]],
    t0: float,
    watchdog: float,
    ramp_fraction: float,
) -> None:
    safety = SafetyConfig(watchdog_s=watchdog, watchdog_ramp_s=watchdog * ramp_fraction)
    arb = Arbiter(ArbiterConfig(safety=safety))
    for inp in prefix:
        arb.step(inp)
    arb.step(ArbiterInput(t0, ArbiterMode.SPARSE, homing=success(np.array([1, 0.3, 0, 0, 0, 0.2]))))
    offsets, homing_tail = tail
    for offset, h in zip(offsets, homing_tail, strict=True):
        out = arb.step(ArbiterInput(t0 + offset, ArbiterMode.SPARSE, homing=h))
        # an operator command from the prefix still counts until its timeout
        deadline = max(watchdog, safety.operator_timeout_s)
        if (t0 + offset) - t0 >= deadline + EPS_T * max(1.0, abs(t0)):
            assert out.twist_robot.tolist() == [0.0] * 6  # reached zero and stays there
            assert out.source == "stop"


@PROPERTY
@given(
    offsets=st.lists(st.floats(0.001, 0.05), min_size=10, max_size=80).map(
        lambda d: list(np.cumsum(d))
    ),
    homing_twist=finite_vectors,
)
def test_the_watchdog_ramps_rather_than_jumps(
    offsets: list[float], homing_twist: np.ndarray
) -> None:
    """After fresh homing stops, each step changes by at most the ramp slope plus rate limit."""
    arb = Arbiter()
    lim, s = arb.config.limits, arb.config.safety
    for i in range(40):
        arb.step(ArbiterInput(0.05 * i, ArbiterMode.SPARSE, homing=success(homing_twist)))
    prev = arb.step(ArbiterInput(2.0, ArbiterMode.SPARSE, homing=success(homing_twist))).twist_robot
    last_t = 2.0
    for offset in offsets:
        out = arb.step(ArbiterInput(2.0 + offset, ArbiterMode.SPARSE)).twist_robot
        dt = 2.0 + offset - last_t
        assert (
            abs(out[0] - prev[0])
            <= lim.max_vx_mps * dt / s.watchdog_ramp_s + lim.max_ax_mps2 * dt + 1e-9
        )
        assert (
            abs(out[5] - prev[5])
            <= lim.max_wz_radps * dt / s.watchdog_ramp_s + lim.max_alpha_radps2 * dt + 1e-9
        )
        prev, last_t = out, 2.0 + offset


@PROPERTY
@given(
    prefix=input_sequences(max_size=15),
    tail=tails(),
    mode=st.sampled_from([ArbiterMode.DENSE, ArbiterMode.REVERSE]),
    recorded=finite_vectors,
    t0=st.floats(-1e6, 1e6),
    blind=st.floats(0.0, 3.0),
    ramp=st.floats(0.05, 1.0),
)
def test_dense_without_successful_homing_stops_within_blind_time_plus_ramp(
    prefix: list[ArbiterInput],
    tail: tuple[list[float], list[HomingResult | None]],
    mode: ArbiterMode,
    recorded: np.ndarray,
    t0: float,
    blind: float,
    ramp: float,
) -> None:
    arb = Arbiter(ArbiterConfig(safety=SafetyConfig(dense_blind_s=blind, stop_ramp_s=ramp)))
    for inp in prefix:
        arb.step(inp)
    arb.step(ArbiterInput(t0, mode, homing=success(np.zeros(6)), recorded_twist=recorded))
    offsets, homing_tail = tail
    for offset, h in zip(offsets, homing_tail, strict=True):
        out = arb.step(ArbiterInput(t0 + offset, mode, homing=h, recorded_twist=recorded))
        deadline = max(blind + ramp, arb.config.safety.operator_timeout_s)
        if (t0 + offset) - t0 >= deadline + EPS_T * max(1.0, abs(t0)):
            assert out.twist_robot.tolist() == [0.0] * 6
            assert out.source == "stop"
