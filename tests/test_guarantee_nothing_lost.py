"""Guarantee 1 — nothing lost: a teach run killed at any moment keeps every node committed; a map
is never modified by repeat, localize, inspect or evaluate; a full disk or a read-only location
fails with a clear ``MapWriteError`` and leaves the map as it was.

The SIGKILL test here kills a whole *Navigator* teach run (synthetic frames through homing, the
supervisor, the arbiter and ``PathMap.append``) in a subprocess; ``tests/test_pathmap_kill.py``
does the same for bare ``PathMap.append`` calls (20 runs, two killed during ``create``). Power
loss is not simulated: it rests on SQLite's ``synchronous=FULL`` in WAL mode (docs/pathmap.md).
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import os
import shutil
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path as FilePath
from typing import Any

import cv2
import numpy as np
import pytest

import snapnav
from snapnav.core.camera import CameraModel
from snapnav.core.features import FeatureConfig
from snapnav.core.frame import Frame
from snapnav.core.homing import HomingConfig
from snapnav.core.navigator import Navigator, NavigatorConfig
from snapnav.core.path import MapMetadata, TaughtPath
from snapnav.errors import MapWriteError
from snapnav.io.bags import write_run_bag
from snapnav.io.pathmap import PathMap
from synthetic_world import PointWorld, Unicycle

TESTS = FilePath(__file__).resolve().parent

# -- a Navigator teach run killed with SIGKILL -----------------------------------------------------
#: Shared by the child (run with -c) and this test: the teach run is fully deterministic, so the
#: test can recompute what every node must hold.
TEACH_SOURCE = """
import numpy as np
import snapnav
from snapnav.core.navigator import Navigator, NavigatorConfig
from synthetic_world import PointWorld, Unicycle

def teach_run(store, report=None, frames=None):
    '''Teach a circle (0.15 m/s, 0.3 rad/s) in the point world into store, for ever or frames.'''
    camera = snapnav.kinect_camera()
    world = PointWorld(camera)
    nav = Navigator(camera, NavigatorConfig(variant="dense", thumbnail_px=None))
    robot = Unicycle(0.0, -0.5, 0.0)
    nav.start_teach(store)
    k = 0
    while frames is None or k < frames:
        step = nav.teach_step(world.view(*robot.pose, stamp=0.05 * k), (0.15, 0, 0, 0, 0, 0.3))
        if step.stored_node is not None and report is not None:
            report(step.stored_node)  # append() has returned: the node is committed
        robot.move(step.command.twist_robot[0], step.command.twist_robot[5], 0.05)
        k += 1
    return nav
"""

CHILD_SOURCE = (
    "import sys\nsys.path.insert(0, sys.argv[2])\n"
    + TEACH_SOURCE
    + """
from snapnav.core.path import MapMetadata
from snapnav.io.pathmap import PathMap

store = PathMap.create(sys.argv[1], MapMetadata(camera=snapnav.kinect_camera(), name="killed"))
print("ready", flush=True)
teach_run(store, report=lambda i: print(i, flush=True))
"""
)

_namespace: dict[str, Any] = {}
exec(TEACH_SOURCE, _namespace)
teach_run = _namespace["teach_run"]

KILL_RUNS = 6


def teach_and_kill(file: FilePath, delay_s: float) -> list[int]:
    """Start a teach child, SIGKILL it ``delay_s`` after it is ready; the indices it reported."""
    proc = subprocess.Popen(
        [sys.executable, "-c", CHILD_SOURCE, str(file), str(TESTS)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None
    try:
        first = proc.stdout.readline()
        assert first == "ready\n", f"child failed: {first!r} {proc.communicate()[1]!r}"
        try:
            proc.wait(timeout=delay_s)
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=20)
        # read through the text streams: readline() above may have buffered the first
        # indices, which communicate() (reading the pipes directly) would never return
        out = proc.stdout.read()
        err = proc.stderr.read()  # type: ignore[union-attr]
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL, f"child ended by itself: {err}"
    return [int(s) for s in out.split("\n")[:-1]]  # the last piece: empty or unfinished


_REFERENCE: list[TaughtPath] = []


def reference(n: int) -> TaughtPath:
    """The same teach run, in memory, of at least ``n`` nodes: what a killed run must hold."""
    if not _REFERENCE or len(_REFERENCE[0]) < n:
        path = TaughtPath(MapMetadata(camera=snapnav.kinect_camera()))
        teach_run(path, frames=max(400, 2 * n))
        _REFERENCE[:] = [path]
    return _REFERENCE[0]


@pytest.mark.slow
def test_sigkill_during_a_navigator_teach_run_keeps_every_committed_node(
    tmp_path: FilePath,
) -> None:
    rng = np.random.default_rng(77)
    total = 0
    for run in range(KILL_RUNS):
        file = tmp_path / f"teach{run}.snapmap"
        reported = teach_and_kill(file, float(rng.uniform(0.05, 0.8)))
        assert reported == list(range(len(reported)))
        total += len(reported)
        with PathMap.open(file) as m:  # read-only, straight after the kill
            assert len(m) >= len(reported), f"run {run}: lost nodes"
            assert len(m) <= len(reported) + 1  # at most the node being reported
            want_path = reference(len(m))
            for i in range(len(m)):
                node, want = m.node(i), want_path.node(i)
                assert node.stamp == want.stamp
                np.testing.assert_array_equal(node.command_twist, want.command_twist)
                np.testing.assert_array_equal(node.view.descriptors, want.view.descriptors)
                np.testing.assert_allclose(node.view.uv, want.view.uv, atol=2.0**-7, rtol=0)
            n = len(m)
            if n >= 2:  # and the map drives: repeat its first nodes straight from the killed map
                nav = Navigator(m.metadata.camera, NavigatorConfig(variant="dense"))
                nav.start_repeat(m, localize=False)
                out = nav.step(dataclass_view_at(m, 0, 1000.0))
                assert out.homing is not None
                assert out.homing.ok
        with PathMap.resume(file):  # the next writer folds the log back into the map
            pass
        with PathMap.open(file) as m:
            assert len(m) == n
    assert total > 20 * KILL_RUNS  # the kills landed in the middle of teach runs


def dataclass_view_at(m: PathMap, index: int, stamp: float) -> Any:
    """Node ``index``'s own view as a frame at ``stamp``."""
    return dataclasses.replace(m.view(index), stamp=stamp)


# -- a map is never modified by repeat, localize, inspect or evaluate ------------------------------
CAM = CameraModel(fx=300.0, fy=300.0, cx=159.5, cy=119.5, width=320, height=240)
CONFIG_YAML = (
    "variant: dense\nhoming: {features: {max_features: 200}}\n"
    "camera: {fx: 300, fy: 300, cx: 159.5, cy: 119.5, width: 320, height: 240}\n"
)
HOMING = HomingConfig(features=FeatureConfig(max_features=200))


def wall(scale: float) -> np.ndarray:
    """A textured wall (320×240) seen from closer by ``scale``."""
    rng = np.random.default_rng(3)
    img = np.kron(rng.integers(0, 256, (30, 40), dtype=np.uint8), np.ones((8, 8), np.uint8))
    M = cv2.getRotationMatrix2D((160.0, 120.0), 0.0, scale)
    return np.asarray(cv2.warpAffine(img, M, (320, 240)), dtype=np.uint8)


def run_frames(t0: float, n: int = 12) -> list[Frame]:
    return [Frame(wall(1.0 + 0.03 * k), t0 + 0.1 * k, np.full((240, 320), 2.0, np.float32))
            for k in range(n)]  # fmt: skip


class Fingerprint:
    """A map file's bytes (hash), mtime and its directory's listing."""

    def __init__(self, file: FilePath) -> None:
        self.file = file
        self.digest = hashlib.sha256(file.read_bytes()).hexdigest()
        self.mtime_ns = file.stat().st_mtime_ns
        self.listing = sorted(p.name for p in file.parent.iterdir())

    def assert_unchanged(self) -> None:
        assert hashlib.sha256(self.file.read_bytes()).hexdigest() == self.digest
        assert self.file.stat().st_mtime_ns == self.mtime_ns
        assert sorted(p.name for p in self.file.parent.iterdir()) == self.listing  # no -wal/-shm


@pytest.fixture
def taught_map(tmp_path: FilePath) -> FilePath:
    """A map taught through the Navigator from images (with thumbnails), closed."""
    (tmp_path / "map").mkdir()
    file = tmp_path / "map" / "wall.snapmap"
    nav = Navigator(CAM, NavigatorConfig(variant="dense", homing=HOMING))
    with PathMap.create(file, MapMetadata(camera=CAM, feature_type=HOMING.features.type)) as store:
        nav.start_teach(store)
        for frame in run_frames(0.0):
            nav.teach_step(frame, (0.3, 0, 0, 0, 0, 0))
        assert nav.stop_teach() == 12
    return file


def test_repeat_and_localize_never_modify_the_map(taught_map: FilePath) -> None:
    before = Fingerprint(taught_map)
    with PathMap.open(taught_map) as m:
        nav = Navigator(CAM, NavigatorConfig(variant="dense", homing=HOMING))
        loc = nav.localize(run_frames(50.0)[4], m)
        assert loc.ok
        assert loc.best is not None
        assert loc.best.index == 4
        nav.start_repeat(m, localize=True)
        steps = [nav.step(f) for f in run_frames(60.0)]
        assert steps[0].localization is not None
        assert any(s.homing is not None and s.homing.ok for s in steps)
        nav.stop()
    before.assert_unchanged()


def cli() -> Any:
    from snapnav import cli as cli_module

    cli_module._register_all()
    return cli_module.app


def test_inspect_never_modifies_the_map(taught_map: FilePath, tmp_path: FilePath) -> None:
    from typer.testing import CliRunner

    before = Fingerprint(taught_map)
    runner = CliRunner()
    result = runner.invoke(cli(), ["inspect", str(taught_map)])
    assert result.exit_code == 0, result.output
    result = runner.invoke(
        cli(), ["inspect", str(taught_map), "--json", "--sheet", str(tmp_path / "sheet.png")]
    )
    assert result.exit_code == 0, result.output
    assert (tmp_path / "sheet.png").stat().st_size > 0
    before.assert_unchanged()


def test_evaluate_never_modifies_the_map(taught_map: FilePath, tmp_path: FilePath) -> None:
    from typer.testing import CliRunner

    bag = tmp_path / "repeat.bag"
    frames = run_frames(80.0)
    commands = [(f.stamp, [0.3, 0, 0, 0, 0, 0]) for f in frames]
    write_run_bag(bag, frames, commands, [], CAM)
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text(CONFIG_YAML)
    before = Fingerprint(taught_map)
    result = CliRunner().invoke(cli(), [
        "evaluate", "--map", str(taught_map), "--bag", str(bag), "--out", str(tmp_path / "eval"),
        "--depth-topic", "/camera/depth/image_raw", "--config", str(cfg), "--curve-frames", "3",
    ])  # fmt: skip
    assert result.exit_code == 0, result.output
    assert "localized" in result.output
    before.assert_unchanged()


# -- full disk and read-only locations -------------------------------------------------------------
def test_full_disk_during_a_teach_run_is_a_map_write_error_and_keeps_the_map(
    tmp_path: FilePath,
) -> None:
    camera = snapnav.kinect_camera()
    world = PointWorld(camera)
    file = tmp_path / "full.snapmap"
    store = PathMap.create(file, MapMetadata(camera=camera))
    nav = Navigator(camera, NavigatorConfig(variant="dense", thumbnail_px=None))
    nav.start_teach(store)
    robot = Unicycle()
    for k in range(5):
        nav.teach_step(world.view(*robot.pose, stamp=0.1 * k), (0.2, 0, 0, 0, 0, 0))
        robot.move(0.2, 0.0, 0.1)
    conn = store._conn  # the disk fills up: room for less than one more node
    assert conn is not None
    conn.execute(f"PRAGMA max_page_count = {conn.execute('PRAGMA page_count').fetchone()[0]}")
    for k in (5, 6):
        with pytest.raises(MapWriteError, match=r"was not written.*full.*keeps its 5 nodes"):
            nav.teach_step(world.view(*robot.pose, stamp=0.1 * k), (0.2, 0, 0, 0, 0, 0))
        assert len(store) == 5
    with PathMap.open(file) as reader:  # meanwhile, a reader sees the 5 nodes intact
        assert len(reader.views()) == 5
    conn.execute("PRAGMA max_page_count = 1073741823")  # space again: the teach run goes on
    step = nav.teach_step(world.view(*robot.pose, stamp=0.7), (0.2, 0, 0, 0, 0, 0))
    assert step.stored_node == 5
    nav.stop_teach()
    store.close()
    with PathMap.open(file) as m:
        assert [m.stamp(i) for i in range(len(m))] == pytest.approx([0, 0.1, 0.2, 0.3, 0.4, 0.7])


@contextlib.contextmanager
def write_protected(target: FilePath) -> Iterator[None]:
    """chmod a-w; as root (which ignores modes) chattr +i. Skips where neither works."""
    mode = target.stat().st_mode
    target.chmod(0o555 if target.is_dir() else 0o444)
    immutable = False
    try:
        if os.access(target, os.W_OK):
            chattr = shutil.which("chattr")
            if not chattr or subprocess.run([chattr, "+i", str(target)], check=False).returncode:
                pytest.skip("cannot write-protect a file here (root without chattr)")
            immutable = True
        yield
    finally:
        if immutable:
            subprocess.run(["chattr", "-i", str(target)], check=True)
        target.chmod(mode)


def test_read_only_location_is_a_map_write_error_and_leaves_the_map(
    taught_map: FilePath, tmp_path: FilePath
) -> None:
    before = Fingerprint(taught_map)
    with write_protected(taught_map):  # a finished map on write-protected storage
        with pytest.raises(MapWriteError, match="for writing"):
            PathMap.resume(taught_map)
        with PathMap.open(taught_map) as m:  # still readable and repeatable
            nav = Navigator(CAM, NavigatorConfig(variant="dense", homing=HOMING))
            nav.start_repeat(m, localize=False)
            assert nav.step(run_frames(9.0)[0]).homing is not None
    before.assert_unchanged()
    ro = tmp_path / "ro"
    ro.mkdir()
    with write_protected(ro):  # a teach run into a read-only directory cannot start
        with pytest.raises(MapWriteError, match="cannot write") as info:
            PathMap.create(ro / "new.snapmap", MapMetadata(camera=CAM))
        assert "new.snapmap" in str(info.value)
        assert list(ro.iterdir()) == []


# -- a hot journal is repaired; one writer per map; readers leave the directory untouched ----------
SRC = TESTS.parent / "src"


def _child_env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": f"{SRC}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}


HOT_JOURNAL_CHILD = """
import os, signal, sqlite3, sys
conn = sqlite3.connect(sys.argv[1], isolation_level=None)
conn.execute("PRAGMA journal_mode = DELETE")
conn.execute("PRAGMA cache_size = 1")  # spill: changed pages reach the file before the commit
conn.execute("BEGIN IMMEDIATE")
conn.execute("UPDATE nodes SET vx = vx + 1, stamp = stamp + 1000")
os.kill(os.getpid(), signal.SIGKILL)  # killed mid-write, as inside PathMap.close()
"""


def test_a_hot_journal_is_rolled_back_by_snapnav_repair(taught_map: FilePath) -> None:
    """Case: SIGKILL inside ``PathMap.close()`` left a hot ``-journal``; open and inspect then
    refused and named a Python call. ``snapnav repair MAP`` rolls it back (as does the next
    writable open) and the map reads back exactly as it was before the interrupted write."""
    from typer.testing import CliRunner

    from snapnav import cli as cli_module

    with PathMap.open(taught_map) as m:
        before = (m.stamps(), m.commands())
    proc = subprocess.run([sys.executable, "-c", HOT_JOURNAL_CHILD, str(taught_map)], check=False)
    assert proc.returncode == -signal.SIGKILL
    journal = taught_map.with_name(taught_map.name + "-journal")
    assert journal.stat().st_size > 0  # hot
    with pytest.raises(snapnav.errors.MapError, match="snapnav repair"):
        PathMap.open(taught_map)
    cli_module._register_all()
    runner = CliRunner()
    refused = runner.invoke(cli_module.app, ["inspect", str(taught_map)])
    assert refused.exit_code == 2
    assert "snapnav repair" in refused.stderr
    result = runner.invoke(cli_module.app, ["repair", str(taught_map)])
    assert result.exit_code == 0, result.output
    assert "rolled back an interrupted write" in result.stdout
    assert not journal.exists()
    with PathMap.open(taught_map) as m:
        np.testing.assert_array_equal(m.stamps(), before[0])
        np.testing.assert_array_equal(m.commands(), before[1])
    again = runner.invoke(cli_module.app, ["repair", str(taught_map)])  # nothing left to do
    assert again.exit_code == 0
    assert "nothing to repair" in again.stdout


def test_a_hot_journal_is_rolled_back_by_the_next_writable_open(taught_map: FilePath) -> None:
    with PathMap.open(taught_map) as m:
        n, stamps = len(m), m.stamps()
    subprocess.run([sys.executable, "-c", HOT_JOURNAL_CHILD, str(taught_map)], check=False)
    with PathMap.resume(taught_map) as m:
        assert len(m) == n
    with PathMap.open(taught_map) as m:
        np.testing.assert_array_equal(m.stamps(), stamps)


WRITER_CHILD = """
import sys, time
import numpy as np
from snapnav.core.view import View
from snapnav.io.pathmap import PathMap
m = PathMap.resume(sys.argv[1])
print("ready", flush=True)
for line in sys.stdin:  # one node per line the parent sends
    i = m.append(View.empty("brisk", 320, 240), 1000.0 + len(m))
    print("appended", i, flush=True)
"""


def test_a_second_writer_is_refused_and_names_the_first(taught_map: FilePath) -> None:
    """Case: ``PathMap.resume`` in a second process while the first still taught was not
    refused; the first writer's next appends failed and the map mixed two runs. Now the second
    writer gets ``MapLockedError`` with the holder's PID and the first goes on."""
    from snapnav.errors import MapLockedError

    proc = subprocess.Popen(
        [sys.executable, "-c", WRITER_CHILD, str(taught_map)], stdin=subprocess.PIPE,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_child_env(),
    )  # fmt: skip
    assert proc.stdin is not None
    assert proc.stdout is not None
    try:
        assert proc.stdout.readline() == "ready\n", proc.stderr.read() if proc.stderr else ""
        with pytest.raises(MapLockedError, match=f"process {proc.pid} is writing") as info:
            PathMap.resume(taught_map)
        assert info.value.pid == proc.pid
        with pytest.raises(MapLockedError):  # nor replaced under it
            PathMap.create(taught_map, MapMetadata(camera=CAM), overwrite=True)
        with pytest.raises(MapLockedError):
            PathMap.repair(taught_map)
        proc.stdin.write("go\n")
        proc.stdin.flush()
        assert proc.stdout.readline() == "appended 12\n"  # the first writer goes on
        with PathMap.open(taught_map) as m:  # readers are never refused
            assert len(m) == 13
        proc.send_signal(signal.SIGKILL)  # a killed writer's lock dies with it
        proc.wait(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    with PathMap.resume(taught_map) as m:  # the stale lock file is taken over
        assert len(m) == 13
    assert not taught_map.with_name(taught_map.name + "-lock").exists()  # gone after close


def test_two_writers_in_one_process_are_refused_too(taught_map: FilePath) -> None:
    from snapnav.errors import MapLockedError

    with PathMap.resume(taught_map), pytest.raises(MapLockedError, match=f"process {os.getpid()}"):
        PathMap.resume(taught_map)
    with PathMap.resume(taught_map):  # released by close
        pass


def test_reading_a_wal_mode_map_leaves_the_directory_untouched(taught_map: FilePath) -> None:
    """Decision: a read-only open of a WAL-mode map created a ``-shm`` beside it. A map closed
    cleanly (no ``-wal``/``-journal``) is opened ``immutable=1``: no file appears, none changes."""
    import sqlite3

    conn = sqlite3.connect(taught_map)
    assert conn.execute("PRAGMA journal_mode = WAL").fetchone()[0] == "wal"
    conn.close()  # the last connection: SQLite deletes -wal and -shm, the header stays WAL
    before = Fingerprint(taught_map)
    with PathMap.open(taught_map) as m:
        m.to_path()
        m.views()
        nav = Navigator(CAM, NavigatorConfig(variant="dense", homing=HOMING))
        nav.start_repeat(m)
        for frame in run_frames(0.2)[:3]:
            nav.step(frame)
    before.assert_unchanged()
