"""`snapnav sim --record`: a simulated run written as a ROS 2 bag, read back and taught from."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from typer.testing import CliRunner

from snapnav.cli import _register_all, app
from snapnav.io.bags import RunReader


def test_sim_record_writes_a_bag_that_reads_back_in_order(tmp_path: Path) -> None:
    _register_all()
    bag = tmp_path / "run"
    result = CliRunner().invoke(
        app,
        ["sim", "mini", "--variant", "dense", "--quiet", "--out", str(tmp_path / "report"),
         "--record", str(bag)],
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    assert (bag / "metadata.yaml").exists()
    with RunReader(bag) as reader:
        frames = list(reader.frames())
    assert len(frames) > 100  # the teach run and the repeat
    stamps = np.array([f.stamp for f in frames])
    assert np.all(np.diff(stamps) > 0)  # one clock for both runs
    assert frames[0].depth is not None
    assert frames[0].image.shape[:2] == (frames[0].depth.shape[0], frames[0].depth.shape[1])
