"""The scenario runner's mechanics, with a navigator double that replays the taught commands.

(The closed loop with the real navigator is tests/test_closed_loop.py.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest

from snapnav.core.camera import CameraModel
from snapnav.core.frame import Frame
from snapnav.core.view import View
from snapnav.sim.operator import Operator, Segment, arc, straight
from snapnav.sim.runner import repeat, repeat_start, teach, time_limit
from snapnav.sim.scenarios import SCENARIOS, make_scenario
from snapnav.sim.simulation import Simulation


@dataclass
class Command:
    twist_robot: np.ndarray
    actuators: np.ndarray | None = None


@dataclass
class Step:
    command: Command
    state: str
    node_index: int | None
    homing: Any = None
    events: tuple[Any, ...] = ()


@dataclass
class ReplayNavigator:
    """Teach: store one (empty) node per frame with its command. Repeat: replay them blind."""

    camera: CameraModel
    store: Any = None
    commands: list[np.ndarray] = field(default_factory=list)
    k: int = 0

    def start_teach(self, store: Any) -> None:
        self.store = store

    def teach_step(self, frame: Frame, operator_twist: np.ndarray) -> Step:
        self.store.append(View.empty("brisk", 320, 240), frame.stamp, operator_twist)
        return Step(Command(operator_twist), "TEACHING", len(self.store) - 1)

    def stop_teach(self) -> None:
        return None

    def start_repeat(self, path: Any, localize: bool = True) -> None:
        self.commands = [path.command(i) for i in range(len(path))]
        self.k = 0

    def step(self, frame: Frame, operator_twist: np.ndarray | None = None) -> Step:
        if self.k >= len(self.commands):
            return Step(Command(np.zeros(6)), "FINISHED", len(self.commands) - 1)
        self.k += 1
        return Step(Command(self.commands[self.k - 1]), "REPEATING", self.k - 1)


def replay_factory(camera: CameraModel, variant: str, robot: str) -> ReplayNavigator:
    return ReplayNavigator(camera)


def test_operator_script_is_smooth_and_ends_at_rest() -> None:
    op = Operator([straight(1.0, 0.5), arc(math.pi / 2, 1.0, 0.5)], smoothing_s=0.3, stop_s=1.0)
    assert op.duration_s == pytest.approx(2.0 + math.pi + 1.0)
    assert op.command(0.0)[0] < 0.05  # the stick starts from rest
    assert op.command(1.9)[0] == pytest.approx(0.5, abs=1e-3)
    assert op.command(4.5)[5] == pytest.approx(0.5, abs=1e-2)
    assert np.all(op.command(op.duration_s) == 0)
    assert op.done(op.duration_s)
    with pytest.raises(ValueError, match="segment"):
        Operator([Segment(0.0, 1.0)])


def test_scenarios_are_complete() -> None:
    for name in SCENARIOS:
        sc = make_scenario(name)
        assert sc.script
        assert sc.camera_hz > 0
    assert repeat_start(make_scenario("twin_walls")).x == pytest.approx(1.8)
    assert repeat_start(make_scenario("mini"), 0.2, 0.1).y == pytest.approx(0.2)


def test_teach_and_blind_replay_in_the_mini_world() -> None:
    sc = make_scenario("mini")
    seen: list[str] = []
    with Simulation(sc) as sim:
        taught = teach(
            sim, ["dense"], replay_factory, progress=lambda label, t, total: seen.append(label)
        )
        n = len(taught.paths["dense"])
        assert n == len(taught.log.stamps) == len(taught.node_poses["dense"])
        assert taught.duration_s == pytest.approx(Operator(sc.script).duration_s, abs=0.11)
        end = taught.log.poses[-1]
        assert end[0] == pytest.approx(sc.start.x + 2.2, abs=0.15)  # drove the 2.2 m script
        result = repeat(
            sim, taught.paths["dense"], taught.path_poses(), "dense", sc.start,
            time_limit(sc, taught.duration_s), replay_factory,
            progress=lambda label, t, total: seen.append(label),
        )  # fmt: skip
    m = result.metrics
    assert result.log.states[-1] == "FINISHED"
    assert m.finished
    assert m.nodes == n
    # replaying blind, the wheel slip (2 %, correlated over 0.5 s) drifts the robot by
    # centimetres to decimetres over 1.6 m, what the visual homing has to correct (lateral max
    # 0.02-0.25 m over six simulation seeds; 0.25 m with this one)
    assert 0.0 < m.lateral_max_m < 0.3
    assert m.final_position_error_m < 0.3
    assert m.completed
    assert "teach" in seen
    assert "dense" in seen
    assert result.summary()["final_state"] == "FINISHED"


def test_another_light_adds_one_repeat_in_that_light_and_restores_the_scenario() -> None:
    """``run_scenario(another_light=…)`` (what ``snapnav demo`` shows): after the usual repeats,
    the first variant once more under the preset, closed loop, on ground truth."""
    from snapnav.sim.appearance import PRESETS
    from snapnav.sim.runner import run_scenario

    sc = make_scenario("mini")
    result = run_scenario(sc, ("dense",), another_light=PRESETS["dark"],
                          with_localization_curve=False)  # fmt: skip
    labels = [r.label for r in result.repeats]
    assert labels == ["dense", "dense at dark"]
    dark = result.repeats[-1]
    assert dark.log.states[-1] == "FINISHED"
    assert dark.metrics.completed
    assert dark.metrics.lateral_rms_m < 0.05
    assert result.scenario.repeat_appearance == PRESETS["same"]  # the scenario is unchanged


def _blind(sim: Simulation, taught: Any, start: Any) -> np.ndarray:
    r = repeat(sim, taught.paths["dense"], taught.path_poses(), "dense", start,
               time_limit(sim.scenario, taught.duration_s), replay_factory)  # fmt: skip
    return r.log.pose_array()


def test_a_repeat_sees_the_same_noise_whichever_runs_came_before_it() -> None:
    """Each repeat restarts the slip and sensor noise from (seed, its start): a start measured
    after other starts in one simulation drives exactly as when it runs alone, so a benchmark's
    runs do not depend on their order; two starts still get different noise."""
    sc = make_scenario("mini")
    a, b = sc.start, sc.start.offset(lateral_m=0.1)
    with Simulation(sc) as sim:
        taught = teach(sim, ["dense"], replay_factory)
        b_alone = _blind(sim, taught, b)
    with Simulation(sc) as sim:
        taught = teach(sim, ["dense"], replay_factory)
        a_first = _blind(sim, taught, a)
        b_after = _blind(sim, taught, b)
        a_again = _blind(sim, taught, a)
        sim.place(a, stream="one")
        one = sim.capture(0.0).image
        sim.place(a, stream="two")
        two = sim.capture(0.0).image
        sim.place(a, stream="one")
        one_again = sim.capture(0.0).image
    np.testing.assert_array_equal(b_after, b_alone)
    np.testing.assert_array_equal(a_again, a_first)
    # the same slip noise from another start: the blind drive's drift differs
    drift_a = a_first[:, 1] - a_first[0, 1]
    drift_b = b_after[: len(drift_a), 1] - b_after[0, 1]
    assert np.abs(drift_a[: len(drift_b)] - drift_b[: len(drift_a)]).max() > 1e-4
    np.testing.assert_array_equal(one, one_again)
    assert np.any(one != two)


def test_after_the_end_a_ground_robot_is_at_rest_at_once() -> None:
    """``repeat(coast_s=…)`` goes on after FINISHED with the navigator's commands until the robot
    is at rest: a ground robot told to stop stops where the run ended."""
    sc = make_scenario("mini")
    with Simulation(sc) as sim:
        taught = teach(sim, ["dense"])
        r = repeat(sim, taught.paths["dense"], taught.path_poses(), "dense", sc.start,
                   time_limit(sc, taught.duration_s), coast_s=10.0)  # fmt: skip
    assert r.log.states[-1] == "FINISHED"
    assert r.rest is not None
    assert r.rest.at_rest
    assert r.rest.coast_m < 0.01
    assert r.rest.coast_s <= 1.5  # the first second-long window at rest
    assert abs(r.rest.rest_position_error_m - r.metrics.final_position_error_m) < 0.01
    assert r.summary()["rest"]["at_rest"] is True
