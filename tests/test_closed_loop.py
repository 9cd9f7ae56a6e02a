"""Closed loop against ground truth: teach in the small simulated room, repeat from a lateral
offset with the real navigator, and check on true poses that the robot converged onto the taught
path and reached its end (seconds long on 2 cores)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from snapnav.sim.metrics import project_onto_path
from snapnav.sim.runner import repeat, repeat_start, teach, time_limit
from snapnav.sim.scenarios import make_scenario
from snapnav.sim.simulation import Simulation

pytestmark = pytest.mark.slow

OFFSET_M = 0.2


def test_dense_repeat_converges_onto_the_path_and_reaches_the_end(tmp_path: Path) -> None:
    sc = make_scenario("mini")
    with Simulation(sc) as sim:
        taught = teach(sim, ["dense"])
        reference = taught.path_poses()
        assert len(taught.paths["dense"]) > 50
        result = repeat(
            sim, taught.paths["dense"], reference, "dense", repeat_start(sc, OFFSET_M, 0.0),
            time_limit(sc, taught.duration_s),
        )  # fmt: skip
    m = result.metrics
    proj = project_onto_path(result.log.pose_array(), reference)
    # it started 20 cm to the left of the taught path …
    assert proj.lateral_m[0] == pytest.approx(OFFSET_M, abs=1e-6)
    # … reached the end of the path and stopped there …
    assert result.log.states[-1] == "FINISHED"
    assert m.completed
    assert m.progress_fraction > 0.97
    assert m.final_position_error_m < 0.10
    # … and converged: the lateral error shrank steadily and ends at a fraction of the offset
    last = np.abs(proj.lateral_m[proj.progress_m > 0.8 * proj.path_length_m])
    assert last.max() < 0.35 * OFFSET_M
    halfway = np.abs(proj.lateral_m[np.argmin(np.abs(proj.progress_m - 0.5 * m.path_length_m))])
    assert halfway < 0.75 * OFFSET_M
    assert m.lateral_max_m < OFFSET_M + 0.02  # no overshoot beyond the start offset
    assert np.abs(proj.heading_rad).max() < 0.3


def test_sim_command_writes_a_report(tmp_path: Path) -> None:
    from snapnav.cli import _register_all, app

    _register_all()
    out = tmp_path / "report"
    res = CliRunner().invoke(
        app, ["sim", "mini", "--variant", "sparse", "--out", str(out), "--quiet"]
    )
    assert res.exit_code == 0, res.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scenario"] == "mini"
    (run,) = summary["repeats"]
    assert run["variant"] == "sparse"
    assert run["completed"] is True
    html = (out / "report.html").read_text()
    assert "data:image/png;base64" in html
    for png in ("trajectories.png", "localization.png", "metrics.png"):
        assert (out / png).stat().st_size > 5000


def test_sim_command_with_a_compass_repeats_with_the_heading_fused(tmp_path: Path) -> None:
    """``snapnav sim … --compass``: the frames carry a compass heading on both runs; the
    ground robot's dense repeat of ``mini`` still completes to the centimetre (near the
    snapshot the fusion keeps the image's heading)."""
    from snapnav.cli import _register_all, app

    _register_all()
    out = tmp_path / "report"
    res = CliRunner().invoke(
        app, ["sim", "mini", "--variant", "dense", "--compass", "--out", str(out), "--quiet"]
    )
    assert res.exit_code == 0, res.output
    (run,) = json.loads((out / "summary.json").read_text())["repeats"]
    assert run["completed"] is True
    assert run["lateral_rms_m"] < 0.02
