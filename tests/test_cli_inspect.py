"""``snapnav inspect``: the summary, the JSON, the contact sheet and the one-line errors."""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path as FilePath

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from snapnav import View, kinect_camera
from snapnav.cli.inspect import register
from snapnav.core.path import MapMetadata
from snapnav.io.pathmap import FORMAT_VERSION, PathMap
from snapnav.report.contact_sheet import evenly_spaced, write_contact_sheet


def _app() -> typer.Typer:
    app = typer.Typer(add_completion=False)

    @app.callback()
    def main() -> None:  # a group, so the command keeps its name as in snapnav's CLI
        """snapnav (test)."""

    register(app)
    return app


def _view(n: int, n_valid: int) -> View:
    rng = np.random.default_rng(n)
    valid = np.zeros(n, bool)
    valid[:n_valid] = True
    return View(
        uv=rng.random((n, 2)) * 300, size=np.full(n, 10.0, np.float32),
        angle=np.zeros(n, np.float32), response=np.ones(n, np.float32),
        octave=np.zeros(n, np.int32), descriptors=rng.integers(0, 256, (n, 64), dtype=np.uint8),
        depth_m=np.where(valid, 1.5, 3.0), depth_valid=valid, feature_type="brisk",
        image_width=320, image_height=240,
    )  # fmt: skip


@pytest.fixture
def map_file(tmp_path: FilePath) -> FilePath:
    """Five nodes: 10, 20, 30, 40, 50 features, a quarter on fallback depth; thumbnails."""
    file = tmp_path / "corridor.snapmap"
    meta = MapMetadata(camera=kinect_camera(), name="corridor", variant="sparse")
    with PathMap.create(file, meta) as m:
        for i in range(5):
            n = 10 * (i + 1)
            thumb = np.full((12, 16), 40 * i, np.uint8)
            m.append(_view(n, n * 3 // 4 + (1 if i == 0 else 0)), 2.0 + 0.5 * i,
                     [0.1 * i, 0, 0, 0, 0, 0.2 - 0.1 * i], thumbnail=thumb)  # fmt: skip
    return file


def test_json_summary(map_file: FilePath) -> None:
    result = CliRunner().invoke(_app(), ["inspect", str(map_file), "--json"])
    assert result.exit_code == 0, result.output
    s = json.loads(result.stdout)
    assert (s["name"], s["variant"], s["robot"], s["nodes"]) == ("corridor", "sparse",
                                                                 "diff_drive", 5)  # fmt: skip
    assert s["format_version"] == FORMAT_VERSION
    assert s["duration_s"] == pytest.approx(2.0)
    assert s["node_rate_hz"] == pytest.approx(2.0)
    assert s["features_per_node"] == {"min": 10, "median": 30.0, "max": 50}
    # valid: 8, 15, 22, 30, 37 of 10…50 → fallback 38 of 150
    assert s["keypoints"] == 150
    assert s["fallback_depth_fraction"] == pytest.approx(38 / 150)
    assert s["command_ranges"]["vx"] == pytest.approx([0.0, 0.4])
    assert s["command_ranges"]["wz"] == pytest.approx([-0.2, 0.2])
    assert s["command_ranges"]["vy"] == [0.0, 0.0]
    assert s["thumbnails"] == 5
    assert s["file_bytes"] == map_file.stat().st_size
    assert s["bytes_per_node"] == pytest.approx(map_file.stat().st_size / 5, abs=0.1)
    assert s["unfolded_log"] is False


def test_table_summary(map_file: FilePath) -> None:
    result = CliRunner().invoke(_app(), ["inspect", str(map_file)])
    assert result.exit_code == 0, result.output
    out = result.stdout
    for text in ("corridor", "sparse / diff_drive", "min 10, median 30, max 50", "25.3 %",
                 "KB per node", "+0.000 … +0.400 m/s"):  # fmt: skip
        assert text in out, text


def test_contact_sheet(map_file: FilePath, tmp_path: FilePath) -> None:
    sheet = tmp_path / "sheet.png"
    result = CliRunner().invoke(
        _app(), ["inspect", str(map_file), "--sheet", str(sheet), "--max-thumbnails", "3", "--json"]
    )
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["sheet"] == {"file": str(sheet), "thumbnails": 3}
    assert sheet.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    import matplotlib.image

    img = matplotlib.image.imread(sheet)
    assert img.shape[0] > 50
    assert img.shape[1] > 50


def test_sheet_without_thumbnails(tmp_path: FilePath) -> None:
    file = tmp_path / "bare.snapmap"
    with PathMap.create(file, MapMetadata(camera=kinect_camera())) as m:
        m.append(_view(5, 5), 0.0)
    sheet = tmp_path / "sheet.png"
    result = CliRunner().invoke(_app(), ["inspect", str(file), "--sheet", str(sheet)])
    assert result.exit_code == 1
    assert "no thumbnails" in result.stderr
    assert not sheet.exists()


def test_evenly_spaced_keeps_ends() -> None:
    picks = evenly_spaced(list(range(1000)), 100)
    assert len(picks) == 100
    assert (picks[0], picks[-1]) == (0, 999)
    assert np.all(np.diff(picks) >= 9)
    assert evenly_spaced([3, 5], 10) == [3, 5]


def test_write_contact_sheet_colour_and_grey(tmp_path: FilePath) -> None:
    thumbs = [(0, np.zeros((6, 8), np.uint8)), (7, np.zeros((6, 8, 3), np.uint8))]
    out = write_contact_sheet(thumbs, tmp_path / "s.png", columns=2, title="t")
    assert out.stat().st_size > 100


def _foreign(f: FilePath) -> None:
    conn = sqlite3.connect(f)
    conn.execute("CREATE TABLE t (x)")
    conn.commit()
    conn.close()


@pytest.mark.parametrize(
    ("make", "expect"),
    [
        (lambda f: None, "not found"),
        (lambda f: f.write_bytes(b""), "empty file"),
        (lambda f: f.write_bytes(bytes(range(256)) * 40), "not an SQLite"),
        (_foreign, "not a snapnav path map"),
        (lambda f: f.mkdir(), "directory"),
    ],
    ids=["missing", "empty", "random", "foreign", "directory"],
)
def test_bad_files_one_line_exit_2(tmp_path: FilePath, make: object, expect: str) -> None:
    file = tmp_path / "bad.snapmap"
    make(file)  # type: ignore[operator]
    result = CliRunner().invoke(_app(), ["inspect", str(file)])
    assert result.exit_code == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("snapnav inspect: error:")
    assert expect in lines[0]
    assert result.stdout == ""


def test_truncated_and_newer_maps_exit_2(map_file: FilePath, tmp_path: FilePath) -> None:
    cut = tmp_path / "cut.snapmap"
    cut.write_bytes(map_file.read_bytes()[:5000])
    newer = tmp_path / "newer.snapmap"
    newer.write_bytes(map_file.read_bytes())
    conn = sqlite3.connect(newer)
    conn.execute(f"PRAGMA user_version = {FORMAT_VERSION + 1}")
    conn.commit()
    conn.close()
    for file, expect in ((cut, "truncated"), (newer, f"version {FORMAT_VERSION + 1}")):
        result = CliRunner().invoke(_app(), ["inspect", str(file), "--json"])
        assert result.exit_code == 2
        assert expect in result.stderr
        assert len(result.stderr.strip().splitlines()) == 1
