"""Closed loop under another light, against ground truth: teach the small simulated room in its
own light, repeat it at +1.5 EV from the path turned 20° to the right, and check on true poses
that the start was localized where the robot stands and the repeat reached the end.

Under +1.5 EV the right place scores only a few hundredths (a washed-out frame verifies few
inliers) while every other node's homing fails; the start's belief must still put the robot
there (with the within-place magnitude term unbounded it settled on node 51 of 103, half way
along the path: ``docs/localization.md`` §2)."""

from __future__ import annotations

import math

import pytest

from snapnav.sim.appearance import PRESETS
from snapnav.sim.metrics import project_onto_path
from snapnav.sim.runner import repeat, repeat_start, teach, time_limit
from snapnav.sim.scenarios import make_scenario
from snapnav.sim.simulation import Simulation

pytestmark = pytest.mark.slow


def test_a_turned_start_in_brighter_light_is_localized_where_it_stands_and_completes() -> None:
    sc = make_scenario("mini")
    with Simulation(sc) as sim:
        taught = teach(sim, ["dense"])
        reference = taught.path_poses()
        sim.scenario = sc.with_(repeat_appearance=PRESETS["bright"])
        start = repeat_start(sc, 0.0, math.radians(-20.0))
        result = repeat(
            sim, taught.paths["dense"], reference, "dense", start,
            time_limit(sc, taught.duration_s),
        )  # fmt: skip
    summary = result.summary()
    # the robot stands at the taught start (node 0), turned: localized within 10 nodes (0.2 m)
    assert summary["localized_node"] is not None
    assert summary["localized_node"] <= 10, [e.reason for e in result.log.events[:4]]
    assert result.log.states[-1] == "FINISHED"
    assert result.metrics.completed
    assert result.metrics.final_position_error_m < 0.10
    proj = project_onto_path(result.log.pose_array(), reference)
    assert abs(proj.lateral_m).max() < 0.15  # never far off the line it was taught
