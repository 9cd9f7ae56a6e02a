"""``snapnav teach --experience``: a hand-driven run under another light added to a map."""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from snapnav.core.features import FeatureConfig
from snapnav.core.frame import Frame
from snapnav.core.homing import HomingConfig, VisualHoming
from snapnav.io.bags import write_run_bag
from snapnav.io.pathmap import PathMap
from test_bags import WALL_CAM, cli, synthetic_run

CONFIG = (
    "variant: sparse\nhoming: {features: {max_features: 300}}\n"
    "camera: {fx: 300, fy: 300, cx: 159.5, cy: 119.5, width: 320, height: 240}\n"
)
TOPICS = ["--image-topic", "/camera/rgb/image_raw", "--depth-topic", "/camera/depth/image_raw",
          "--camera-info-topic", "/camera/rgb/camera_info"]  # fmt: skip


def dusk(frames: list[Frame]) -> list[Frame]:
    """The frames as at dusk: a third of the light, gamma 1.4."""
    out = []
    for f in frames:
        x = (np.asarray(f.image, np.float32) / 255.0) ** 1.4 * 0.35
        out.append(Frame(image=np.asarray(np.clip(x * 255.0, 0, 255), np.uint8), stamp=f.stamp,
                         depth=f.depth))  # fmt: skip
    return out


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture
def taught(tmp_path: Path) -> tuple[Path, Path, Any]:
    from typer.testing import CliRunner

    cfg = tmp_path / "cfg.yaml"
    cfg.write_text(CONFIG)
    frames, commands, poses = synthetic_run(n=24)
    bag = tmp_path / "teach.bag"
    write_run_bag(bag, frames, commands, poses, WALL_CAM)
    map_path = tmp_path / "wall.snapmap"
    runner = CliRunner()
    result = runner.invoke(cli(), ["teach", "--bag", str(bag), *TOPICS, "--cmd-topic", "/cmd_vel",
                                   "--config", str(cfg), "--out", str(map_path)])  # fmt: skip
    assert result.exit_code == 0, result.output
    return map_path, cfg, runner


def test_a_run_at_dusk_becomes_an_experience_of_every_node(tmp_path: Path, taught: Any) -> None:
    map_path, cfg, runner = taught
    with PathMap.open(map_path) as m:
        n = len(m)
        before = [m.view(i).descriptors.copy() for i in range(n)]
    frames, commands, poses = synthetic_run(n=24, x_m=0.03, t0=80.0)  # 3 cm to the right
    bag = tmp_path / "dusk"
    write_run_bag(bag, dusk(frames), commands, poses, WALL_CAM)
    result = runner.invoke(cli(), ["teach", "--bag", str(bag), *TOPICS, "--config", str(cfg),
                                   "--out", str(map_path), "--experience", "dusk"])  # fmt: skip
    assert result.exit_code == 0, result.output
    assert f"of {n} nodes recorded" in result.output
    homing = VisualHoming(WALL_CAM, HomingConfig(features=FeatureConfig(max_features=300)))
    with PathMap.open(map_path) as m:
        assert len(m) == n  # no node added, none changed
        assert all(np.array_equal(m.view(i).descriptors, before[i]) for i in range(n))
        assert m.experience_names() == ["dusk"]
        # 24 nodes are searched exhaustively: no place index, so no experiences' index stored
        assert m.read_derived("place_index") is None
        assert m.read_derived("place_index/experiences") is None
        recorded = {i: m.experiences(i)["dusk"] for i in range(n) if m.experiences(i)}
        assert len(recorded) == n
        offsets = np.array([e.offset for e in recorded.values()])
        # the node lies 3 cm to the left of the frame closest to it; on a plain wall 4–5 m
        # ahead homing tells a sideways step from a turn only roughly (it reads 2–8 cm)
        assert np.all((offsets[:, 1] > 0.01) & (offsets[:, 1] < 0.1)), offsets
        assert np.all(np.abs(offsets[:, 0]) < 0.06)
        assert np.all(np.abs(offsets[:, 2]) < 0.03)
        # a dusk frame finds more inliers in the dusk experience than in the taught view
        last = dusk([synthetic_run(n=24, x_m=0.03, t0=80.0)[0][-1]])[0]
        view = homing.describe(last.image, last.depth)
        taught_view, dusk_view = m.view(n - 1), recorded[n - 1].view
        assert homing.home(view, dusk_view).n_inliers > homing.home(view, taught_view).n_inliers


def test_experience_errors_leave_the_map_alone(tmp_path: Path, taught: Any) -> None:
    map_path, cfg, runner = taught
    frames, commands, poses = synthetic_run(n=8, t0=80.0)
    bag = tmp_path / "again.bag"
    write_run_bag(bag, frames, commands, poses, WALL_CAM)
    before = digest(map_path)

    def run(*args: str) -> Any:
        return runner.invoke(cli(), ["teach", "--bag", str(bag), *TOPICS, "--config", str(cfg),
                                     *args])  # fmt: skip

    missing = run("--out", str(tmp_path / "none.snapmap"), "--experience", "dusk")
    assert missing.exit_code == 1
    assert "does not exist" in missing.output
    assert not (tmp_path / "none.snapmap").exists()
    bad_name = run("--out", str(map_path), "--experience", "")
    assert bad_name.exit_code == 1
    assert "experience name" in bad_name.output
    # a run somewhere else: nothing homes, nothing is written
    from test_bags import wall_texture, wall_view

    other = wall_texture(seed=7)
    elsewhere = [Frame(image=wall_view(other, 5.0 - 0.05 * i), stamp=f.stamp, depth=f.depth)
                 for i, f in enumerate(frames)]  # fmt: skip
    bag2 = tmp_path / "elsewhere.bag"
    write_run_bag(bag2, elsewhere, commands, poses, WALL_CAM)
    foreign = runner.invoke(cli(), ["teach", "--bag", str(bag2), *TOPICS, "--config", str(cfg),
                                    "--out", str(map_path), "--experience", "dusk"])  # fmt: skip
    assert foreign.exit_code == 1
    assert "unchanged" in foreign.output
    assert digest(map_path) == before
