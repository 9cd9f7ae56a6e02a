"""Dense repeat on a robot with motor lag, latency and slip, on ground truth (``lagged_world``).

The taught path is 8.4 m of straight and gently curved drive at 0.35 m/s; the repeat starts 0.3 m
beside it, turned 10°, on a robot whose speeds lag the command by 0.3 s after 50 ms, with 3 %
slip, at 10 frames per second with ±20 ms jitter. After 10 s the robot must be on the path
(lateral RMS ≤ 3 cm, max ≤ 8 cm) at the taught speed (within ±15 %, and steady: standard
deviation ≤ 3 % of it).
"""

from __future__ import annotations

import dataclasses
import math

import pytest

from lagged_world import TAUGHT_SPEED_MPS, Taught, make_world, repeat, settled_metrics, teach
from snapnav.core.arbiter import ArbiterConfig
from snapnav.core.arbiter.config import BoatControlConfig, DenseControlConfig
from snapnav.core.homing import HomingConfig
from snapnav.core.navigator import BOAT_MIN_RATE, Navigator, NavigatorConfig
from snapnav.core.supervisor import DenseConfig, SupervisorConfig, SupervisorState

TEN_DEG = math.radians(10.0)
STARTS = [(0.3, TEN_DEG), (0.3, -TEN_DEG), (-0.3, TEN_DEG)]
JITTER_S = 0.02  # frames do not fall on the taught frames' times


def settled_ok(m: dict[str, float]) -> bool:
    return (
        m["lateral_rms_m"] <= 0.03
        and m["lateral_max_m"] <= 0.08
        and m["speed_max_rel_error"] <= 0.15
        and m["speed_std_mps"] <= 0.03 * TAUGHT_SPEED_MPS
    )


def thesis_config(gain: float = 1.0) -> NavigatorConfig:
    """The thesis's system: its dense law (6.2.1 sum, 6.2.2 k7/k8), hold-and-resume playback
    and its 6-DOF homing solve (4.2.4). With the planar solve the thesis's law no longer
    chatters at gain 1 here: the cleaner along-track measurement is half of the fix."""
    return NavigatorConfig(
        variant="dense",
        homing=HomingConfig(gain=gain, motion="free"),
        arbiter=ArbiterConfig(control=DenseControlConfig(law="thesis")),
        supervisor=SupervisorConfig(dense=DenseConfig(playback="pause")),
    )


@pytest.fixture(scope="module")
def taught_10hz() -> Taught:
    return teach(make_world(), hz=10.0)


@pytest.fixture(scope="module")
def taught_5hz() -> Taught:
    return teach(make_world(), hz=5.0)


@pytest.mark.parametrize("start", STARTS)
def test_default_law_converges_onto_the_path_at_the_taught_speed(
    taught_10hz: Taught, start: tuple[float, float]
) -> None:
    trace = repeat(
        taught_10hz, start, hz=10.0, lag_s=0.3, latency_s=0.05, slip=0.03, jitter_s=JITTER_S
    )
    assert trace.state is SupervisorState.FINISHED
    assert trace.lateral_m[0] == pytest.approx(abs(start[0]), abs=1e-6)
    m = settled_metrics(trace, after_s=10.0)
    assert m["frames"] > 100
    assert m["lateral_rms_m"] <= 0.03, m
    assert m["lateral_max_m"] <= 0.08, m
    assert m["speed_max_rel_error"] <= 0.15, m
    assert m["speed_std_mps"] <= 0.03 * TAUGHT_SPEED_MPS, m
    assert trace.lateral_m.max() <= abs(start[0]) + 0.05  # no swing out beyond the start


@pytest.mark.parametrize(("gain", "start"), [(1.0, STARTS[0]), (3.0, STARTS[1])])
def test_the_thesis_law_fails_the_same_condition(
    taught_10hz: Taught, gain: float, start: tuple[float, float]
) -> None:
    """Same condition, the thesis's law (6.2.1, 6.2.2) and hold-and-resume playback: it
    converges laterally here, but its speed chatters (its along-track gain is the homing gain,
    acting on a node that jumps every frame, with frames that do not fall on its times)."""
    trace = repeat(
        taught_10hz,
        start,
        hz=10.0,
        lag_s=0.3,
        latency_s=0.05,
        config=thesis_config(gain),
        jitter_s=JITTER_S,
    )
    m = settled_metrics(trace, after_s=10.0)
    assert not settled_ok(m), m
    assert m["speed_std_mps"] > 0.03 * TAUGHT_SPEED_MPS, m
    new = settled_metrics(
        repeat(taught_10hz, start, hz=10.0, lag_s=0.3, latency_s=0.05,
               config=NavigatorConfig(variant="dense", homing=HomingConfig(gain=gain)),
               jitter_s=JITTER_S)
    )  # fmt: skip
    assert settled_ok(new), new


def test_gains_do_not_depend_on_the_homing_gain_or_the_frame_rate(taught_5hz: Taught) -> None:
    """At 5 Hz with 100 ms latency and a homing gain of 3 the same condition holds: the time
    constants follow the measured frame interval and the homing gain is divided out."""
    cfg = NavigatorConfig(variant="dense", homing=HomingConfig(gain=3.0))
    trace = repeat(taught_5hz, STARTS[0], hz=5.0, lag_s=0.3, latency_s=0.1, config=cfg)
    assert trace.state is SupervisorState.FINISHED
    m = settled_metrics(trace)
    assert settled_ok(m), m


def test_a_boat_gets_the_boat_law_and_a_ground_robot_the_time_constant_law() -> None:
    cam = make_world().camera
    boat = Navigator(cam, NavigatorConfig(variant="dense", robot="boat"))
    ground = Navigator(cam, NavigatorConfig(variant="dense"))
    assert (boat.arbiter.dense_law, boat.supervisor.config.dense.playback) == ("boat", "rate")
    assert boat.supervisor.config.dense.min_rate == BOAT_MIN_RATE  # it never pauses to wait
    assert ground.arbiter.dense_law == "time_constant"
    assert ground.supervisor.config.dense.playback == "rate"
    assert ground.supervisor.config.dense.min_rate == 0.0
    thesis = NavigatorConfig(
        variant="dense",
        robot="boat",
        arbiter=ArbiterConfig(control=DenseControlConfig(law="thesis")),
    )
    old = Navigator(cam, thesis)  # the thesis's boat: its law and hold-and-resume playback
    assert (old.arbiter.dense_law, old.supervisor.config.dense.playback) == ("thesis", "pause")
    # a sparse boat drives through its nodes unless on the thesis's law or told otherwise
    assert boat.supervisor.config.sparse.passing == "on"
    assert (ground.supervisor.config.sparse.passing, old.supervisor.config.sparse.passing) == (
        "off", "off",
    )  # fmt: skip
    homes = dataclasses.replace(thesis.arbiter, control=DenseControlConfig(),
                                boat=BoatControlConfig(sparse=False))  # fmt: skip
    no_pass = Navigator(cam, dataclasses.replace(thesis, arbiter=homes))
    assert no_pass.supervisor.config.sparse.passing == "off"
