"""Guarantee 7 — commands fail in one line: every ``snapnav`` command, whatever its arguments and
files, ends with exit code 0, 1 (a documented error) or 2 (a usage error or an input file the
command cannot use), and a failure is one line on stderr, never a traceback.

The CLI fuzzer (:func:`fuzz_cli_once`, also run by ``bench/fuzz.py`` for many more cases) draws a
command, options and values — numbers out of range, text, and files of every kind: missing, a
directory, a named pipe, empty, random bytes, non-UTF-8, a map, a damaged map, a map with a hot
journal, images of 1×1 and 32×24, configurations good and bad, a bag — and runs it in-process.
"""

from __future__ import annotations

import json
import os
import shutil
import sqlite3
import time
from pathlib import Path as FilePath
from typing import Any

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from snapnav import cli as cli_module
from snapnav.core.camera import kinect_camera
from snapnav.core.frame import Frame
from snapnav.core.path import MapMetadata
from snapnav.core.view import View
from snapnav.io.bags import write_run_bag
from snapnav.io.pathmap import PathMap
from test_guarantee_bad_files import BAG_CAM, build_bag, build_map

cli_module._register_all()
RUNNER = CliRunner()


def invoke(*args: str) -> Any:
    return RUNNER.invoke(cli_module.app, [str(a) for a in args])


def assert_one_line_failure(result: Any, code: int) -> str:
    """The command ended with ``code`` and one line on stderr (no traceback); that line."""
    assert result.exception is None or isinstance(result.exception, SystemExit), (
        f"{type(result.exception).__name__}: {result.exception}"
    )
    assert result.exit_code == code, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert "Traceback" not in result.output
    return str(lines[0])


# -- the cases that broke -------------------------------------------------------------------------


def test_config_check_on_a_non_utf8_file_is_one_line(tmp_path: FilePath) -> None:
    cfg = tmp_path / "latin1.yaml"
    cfg.write_bytes("name: caf\xe9\n".encode("latin-1"))
    line = assert_one_line_failure(invoke("config", "--check", cfg), 1)
    assert "not UTF-8" in line


BAD_CONFIGS = {
    "wheel_base_zero": ("diff_drive: {wheel_base_m: 0}\n", "wheel_base_m"),
    "negative_wheel_speed": ("diff_drive: {max_wheel_mps: -1}\n", "max_wheel_mps"),
    "unknown_detector_param": ("homing: {features: {params: {thresholdd: 30}}}\n", "detector"),
    "brisk_12_octaves": (
        "homing: {features: {type: brisk, params: {octaves: 12}}}\n",
        "test frame",
    ),
}


@pytest.mark.parametrize("kind", sorted(BAD_CONFIGS))
def test_config_check_builds_and_runs_what_it_validates(tmp_path: FilePath, kind: str) -> None:
    """Case: ``config --check`` said "valid" for values that failed later (ConfigError at use,
    cv2.error on every frame). It now builds the navigator, robot model and detector and runs
    them on a test frame; "valid" means it runs."""
    text, needle = BAD_CONFIGS[kind]
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(text)
    line = assert_one_line_failure(invoke("config", "--check", cfg), 1)
    assert needle in line
    assert str(cfg) in line


def test_config_check_passes_the_default_file(tmp_path: FilePath) -> None:
    cfg = tmp_path / "default.yaml"
    assert invoke("config", "--default", "--out", cfg).exit_code == 0
    result = invoke("config", "--check", cfg)
    assert result.exit_code == 0, result.output
    assert "valid" in result.stdout
    assert "test frame" in result.stdout


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, FilePath]:
    """The fuzzer's files (also what the named cases use); built once, copied per case."""
    return build_files(tmp_path_factory.mktemp("cli_files"))


def build_files(d: FilePath) -> dict[str, FilePath]:
    """Write the CLI fuzzer's files into ``d``; name → path."""
    d.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(3)
    out: dict[str, FilePath] = {}
    build_map(d / "map.snapmap")
    out["map"] = d / "map.snapmap"
    damaged = bytearray((d / "map.snapmap").read_bytes())
    damaged[len(damaged) // 2 : len(damaged) // 2 + 64] = bytes(64)
    (d / "damaged.snapmap").write_bytes(bytes(damaged))
    out["damaged_map"] = d / "damaged.snapmap"
    hot = d / "hot.snapmap"
    shutil.copy(d / "map.snapmap", hot)
    hot.with_name(hot.name + "-journal").write_bytes(b"\0" * 512)
    out["hot_map"] = hot
    (d / "empty").write_bytes(b"")
    out["empty"] = d / "empty"
    (d / "random.bin").write_bytes(rng.bytes(3000))
    out["random"] = d / "random.bin"
    (d / "latin1.yaml").write_bytes("name: caf\xe9\n".encode("latin-1"))
    out["nonutf8"] = d / "latin1.yaml"
    (d / "good.yaml").write_text("variant: sparse\n")
    out["yaml"] = d / "good.yaml"
    (d / "bad.yaml").write_text("diff_drive: {wheel_base_m: 0}\n")
    out["bad_yaml"] = d / "bad.yaml"
    (d / "notyaml.yaml").write_text("a: [1, 2\n")
    out["broken_yaml"] = d / "notyaml.yaml"
    (d / "cam.yaml").write_text("fx: 30\nfy: 30\ncx: 15.5\ncy: 11.5\nwidth: 32\nheight: 24\n")
    out["camera"] = d / "cam.yaml"
    cv2.imwrite(str(d / "img.png"), rng.integers(0, 256, (24, 32), dtype=np.uint8))
    out["image"] = d / "img.png"
    cv2.imwrite(str(d / "tiny.png"), rng.integers(0, 256, (1, 1), dtype=np.uint8))
    out["tiny_image"] = d / "tiny.png"
    np.save(d / "depth.npy", np.full((24, 32), 1.5, np.float32))
    out["depth"] = d / "depth.npy"
    out["bag"] = build_bag(d, "ros1")
    tiny = [Frame(rng.integers(0, 256, (1, 1), dtype=np.uint8), 1.0 + 0.1 * i) for i in range(3)]
    write_run_bag(d / "tiny.bag", tiny, [], [], BAG_CAM.with_(width=1, height=1, cx=0, cy=0))
    out["tiny_bag"] = d / "tiny.bag"
    (d / "adir").mkdir()
    out["directory"] = d / "adir"
    out["missing"] = d / "missing.snapmap"
    return out


def test_evaluate_rejects_a_negative_window_as_a_usage_error(files: dict[str, FilePath]) -> None:
    line = assert_one_line_failure(
        invoke("evaluate", "--map", files["map"], "--bag", files["bag"], "--window", "-3"), 2
    )
    assert "--window" in line


def test_evaluate_out_onto_an_existing_file_is_one_line(
    files: dict[str, FilePath], tmp_path: FilePath
) -> None:
    target = tmp_path / "results.txt"
    target.write_text("keep me\n")
    line = assert_one_line_failure(
        invoke("evaluate", "--map", files["map"], "--bag", files["bag"], "--out", target), 1
    )
    assert "not a directory" in line
    assert target.read_text() == "keep me\n"


def test_sim_out_an_unwritable_folder_fails_before_the_run(tmp_path: FilePath) -> None:
    """Case: ``sim --out`` an unwritable folder gave a traceback after the whole run."""
    blocker = tmp_path / "file"
    blocker.write_text("")
    start = time.perf_counter()
    line = assert_one_line_failure(invoke("sim", "mini", "--quiet", "--out", blocker / "r"), 1)
    assert time.perf_counter() - start < 10  # refused up front, not after the simulation
    assert "cannot write the report" in line


def test_teach_on_a_bag_of_1x1_frames_leaves_no_map(
    files: dict[str, FilePath], tmp_path: FilePath
) -> None:
    """Case: ``snapnav teach`` on 1×1 frames left a 0-node map behind and exited 0."""
    out = tmp_path / "tiny.snapmap"
    line = assert_one_line_failure(
        invoke("teach", "--bag", files["tiny_bag"], "--out", out,
               "--camera-info-topic", "/camera/rgb/camera_info"), 1,
    )  # fmt: skip
    assert "no node taught" in line
    assert "1×1" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_teach_with_a_camera_info_of_another_size_is_an_error_and_leaves_no_map(
    tmp_path: FilePath,
) -> None:
    """Decision: teach exited 0 with an empty map when CameraInfo's size did not match the
    images. Now exit 1, a line naming both sizes, no map."""
    rng = np.random.default_rng(5)
    frames = [
        Frame(rng.integers(0, 256, (24, 32), dtype=np.uint8), 1.0 + 0.1 * i) for i in range(3)
    ]
    bag = tmp_path / "mismatch.bag"
    write_run_bag(bag, frames, [], [], BAG_CAM.with_(width=64, height=48, cx=31.5, cy=23.5))
    out = tmp_path / "m.snapmap"
    line = assert_one_line_failure(
        invoke("teach", "--bag", bag, "--out", out,
               "--camera-info-topic", "/camera/rgb/camera_info"), 1,
    )  # fmt: skip
    assert "32×24" in line
    assert "64×48" in line
    assert not out.exists()


def test_teach_with_the_depth_topic_equal_to_the_image_topic_is_refused(
    files: dict[str, FilePath], tmp_path: FilePath
) -> None:
    out = tmp_path / "m.snapmap"
    line = assert_one_line_failure(
        invoke("teach", "--bag", files["bag"], "--out", out,
               "--image-topic", "/camera/rgb/image_raw", "--depth-topic", "/camera/rgb/image_raw"),
        1,
    )  # fmt: skip
    assert "depth topic is the image topic" in line
    assert not out.exists()


def test_inspect_json_is_strict_json_with_null_for_infinity(tmp_path: FilePath) -> None:
    """Decision: ``inspect --json`` wrote ``Infinity`` (not JSON); a non-finite number is null."""
    file = tmp_path / "dense.snapmap"
    with PathMap.create(file, MapMetadata(camera=kinect_camera())) as m:
        m.append(View.empty("brisk", 640, 480), 0.0)
        m.append(View.empty("brisk", 640, 480), 5e-324)  # 1 node per 5e-324 s: ∞ nodes/s
    result = invoke("inspect", "--json", file)
    assert result.exit_code == 0, result.output

    def refuse(name: str) -> None:
        raise AssertionError(f"{name} is not JSON")

    summary = json.loads(result.stdout, parse_constant=refuse)
    assert summary["node_rate_hz"] is None


# -- the CLI fuzzer (also run by bench/fuzz.py) ----------------------------------------------------

FILE_KEYS = (
    "map", "damaged_map", "hot_map", "empty", "random", "nonutf8", "yaml", "bad_yaml",
    "broken_yaml", "camera", "image", "tiny_image", "depth", "bag", "tiny_bag", "directory",
    "missing", "fifo", "new",
)  # fmt: skip
NUMBERS = ("-3", "-1", "0", "1", "2", "7", "1e9", "nan", "-inf", "x", "", "9" * 30)
TEXT = (
    "brisk", "orb", "sift", "akaze", "none", "fundamental", "homography", "dense", "sparse",
    "boat", "diff_drive", "0.3,10deg", "/camera/rgb/image_raw", "/cmd_vel",
    "/camera/rgb/camera_info", "/camera/depth/image_raw", "zzz", "", "-", "--", "é\x00",
)  # fmt: skip

#: Per command: positional kinds, then option name → value kind (None: a flag).
COMMANDS: dict[str, tuple[tuple[str, ...], dict[str, str | None]]] = {
    "inspect": (("file",), {"--sheet": "file", "--json": None, "--max-thumbnails": "number"}),
    "repair": (("file",), {}),
    "home": (("file", "file"), {
        "--depth-current": "file", "--depth-target": "file", "--camera": "file",
        "--features": "text", "--prefilter": "text", "--out": "file"}),
    "config": ((), {"--default": None, "--check": "file", "--out": "file"}),
    "teach": ((), {
        "--bag": "file", "--out": "file", "--image-topic": "text", "--depth-topic": "text",
        "--camera-info-topic": "text", "--cmd-topic": "text", "--config": "file",
        "--depth-tolerance": "number"}),
    "evaluate": ((), {
        "--map": "file", "--bag": "file", "--out": "file", "--window": "number",
        "--every": "number", "--curve-frames": "number", "--config": "file",
        "--image-topic": "text"}),
    "sim": (("scenario",), {"--variant": "text", "--robot": "text", "--offset": "text",
                            "--out": "file", "--quiet": None}),
}  # fmt: skip
#: Scenario names that exist are left out: a real simulation takes minutes.
NOT_SCENARIOS = ("nowhere", "", "office2", "--help")


@st.composite
def cli_case(draw: Any) -> tuple[str, list[str]]:
    """A command and its argument tokens; ``@name`` stands for the file of that kind."""
    command = draw(st.sampled_from(sorted(COMMANDS)))
    positional, options = COMMANDS[command]

    def value(kind: str) -> str:
        if kind == "file":
            return "@" + draw(st.sampled_from(FILE_KEYS))
        if kind == "number":
            return draw(st.sampled_from(NUMBERS))
        if kind == "scenario":
            return draw(st.sampled_from(NOT_SCENARIOS))
        return draw(st.sampled_from(TEXT))

    args = [value(k) for k in positional if draw(st.integers(0, 9)) > 0]
    for name in draw(st.lists(st.sampled_from(sorted(options) or ["--help"]), max_size=5)):
        kind = options.get(name)
        args += [name] if kind is None else [name, value(kind)]
    if draw(st.integers(0, 9)) == 0:
        args.insert(draw(st.integers(0, len(args))), draw(st.sampled_from(["--bogus", "-x", "42"])))
    return command, args


def prepare_case(files: dict[str, FilePath], work: FilePath) -> dict[str, FilePath]:
    """A fresh copy of the files for one case (commands may write or repair them)."""
    if work.exists():
        shutil.rmtree(work)
    work.mkdir(parents=True)
    paths: dict[str, FilePath] = {}
    for key, src in files.items():
        dst = work / src.name
        if src.is_dir():
            shutil.copytree(src, dst)
        elif src.exists():
            shutil.copy(src, dst)
            for side in ("-journal",):
                extra = src.with_name(src.name + side)
                if extra.exists():
                    shutil.copy(extra, dst.with_name(dst.name + side))
        paths[key] = dst
    os.mkfifo(work / "fifo")
    paths["fifo"] = work / "fifo"
    paths["new"] = work / "new" / "out.png"
    return paths


def fuzz_cli_once(files: dict[str, FilePath], work: FilePath, command: str, args: list[str]) -> str:
    """Run one CLI case; its outcome ("exit 0", "exit 1", "exit 2"), or AssertionError."""
    paths = prepare_case(files, work)
    argv = [command] + [str(paths[a[1:]]) if a.startswith("@") else a for a in args]
    result = RUNNER.invoke(cli_module.app, argv)
    where = f"snapnav {' '.join(argv)}"
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise AssertionError(f"{where}: {type(result.exception).__name__}: {result.exception}")
    if result.exit_code not in (0, 1, 2):
        raise AssertionError(f"{where}: exit code {result.exit_code}")
    if "Traceback" in result.output:
        raise AssertionError(f"{where}: a traceback\n{result.output}")
    if "--help" in argv and result.exit_code == 0:
        return "exit 0"
    lines = result.stderr.strip().splitlines()
    homing_failed = command == "home" and result.exit_code == 1 and "homing failed" in result.stdout
    if result.exit_code != 0 and not homing_failed and len(lines) != 1:
        raise AssertionError(f"{where}: exit {result.exit_code} with stderr {result.stderr!r}")
    return f"exit {result.exit_code}"


CLI_FUZZ = settings(
    max_examples=int(os.environ.get("SNAPNAV_CLI_FUZZ_CASES", "120")),
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


@CLI_FUZZ
@given(case=cli_case())
def test_fuzz_cli_every_exit_is_a_documented_code_and_one_line(
    files: dict[str, FilePath], tmp_path_factory: pytest.TempPathFactory, case: Any
) -> None:
    command, args = case
    work = tmp_path_factory.getbasetemp() / "cli_fuzz_case"
    assert fuzz_cli_once(files, work, command, args) in ("exit 0", "exit 1", "exit 2")


def test_the_cli_fuzz_files_are_what_they_claim(files: dict[str, FilePath]) -> None:
    """The fuzzer's good files do work (so its cases reach past the first check)."""
    assert invoke("inspect", files["map"]).exit_code == 0
    assert invoke("config", "--check", files["yaml"]).exit_code == 0
    home = invoke("home", files["image"], files["image"], "--camera", files["camera"])
    assert home.exit_code in (0, 1)
    conn = sqlite3.connect(files["map"])
    assert conn.execute("SELECT count(*) FROM nodes").fetchone()[0] == 4
    conn.close()


def test_sim_unknown_appearance_is_one_line(tmp_path: FilePath) -> None:
    line = assert_one_line_failure(
        invoke("sim", "mini", "--quiet", "--appearance", "noon", "--out", tmp_path / "r"), 1
    )
    assert "unknown appearance 'noon'" in line
    assert "dusk" in line
    assert not (tmp_path / "r").exists()
