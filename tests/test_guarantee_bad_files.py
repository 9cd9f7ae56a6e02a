"""Guarantee 2 — bad files: truncated, corrupted, foreign, newer-version and empty files each give
one clear, documented error; fuzzed map files and bag files raise nothing but the documented
``snapnav.errors`` family.

The fuzz targets and mutators live here and are reused by ``bench/fuzz.py`` (which runs many more
cases): the map reader (``PathMap.open`` and every read) over mutated map files must raise only a
``MapError``, or read back exactly what was written; the bag ingestion
(``snapnav.io.bags.RunReader``: open, camera, every event) over mutated ROS 1 ``.bag`` files and
ROS 2 bags (sqlite3 and mcap, written with ``snapnav.io.bags.write_run_bag``) must raise only a
``SnapnavError``.
"""

from __future__ import annotations

import os
import shutil
import sqlite3
import struct
import subprocess
import sys
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path as FilePath
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from snapnav.core.camera import kinect_camera
from snapnav.core.frame import Frame
from snapnav.core.path import MapMetadata
from snapnav.core.view import View
from snapnav.errors import (
    BagError,
    CorruptMapError,
    MapError,
    MapNotFoundError,
    MapVersionError,
    NotAMapError,
    SnapnavError,
)
from snapnav.io.bags import RunReader, write_run_bag
from snapnav.io.pathmap import FORMAT_VERSION, PathMap

# -- the files ------------------------------------------------------------------------------------


def small_view(rng: np.random.Generator, n: int) -> View:
    return View(
        uv=rng.random((n, 2)) * [639.0, 479.0], size=np.full(n, 9.0, np.float32),
        angle=(rng.random(n) * 360).astype(np.float32),
        response=rng.random(n).astype(np.float32), octave=rng.integers(0, 4, n).astype(np.int32),
        descriptors=rng.integers(0, 256, (n, 64), dtype=np.uint8), depth_m=rng.random(n) + 0.5,
        depth_valid=rng.random(n) > 0.3, feature_type="brisk", image_width=640, image_height=480,
    )  # fmt: skip


def build_map(file: FilePath) -> None:
    """A small map: 4 nodes of 20–50 keypoints, one thumbnail (about 20 KB)."""
    rng = np.random.default_rng(9)
    meta = MapMetadata(camera=kinect_camera(), name="fuzzed", extra={"run": 1})
    with PathMap.create(file, meta) as m:
        for i in range(4):
            thumb = rng.integers(0, 256, (6, 8), dtype=np.uint8) if i == 1 else None
            m.append(small_view(rng, 20 + 10 * i), 0.1 * i, rng.normal(size=6), thumbnail=thumb)


def read_map(file: FilePath) -> dict[str, Any]:
    """Everything a user can read from a map (what inspect, repeat and evaluate read)."""
    with PathMap.open(file) as m:
        out: dict[str, Any] = {
            "n": len(m), "meta": m.metadata, "views": m.views(), "commands": m.commands(),
            "stamps": m.stamps(), "counts": m.keypoint_counts(), "fallback": m.fallback_counts(),
            "thumbs": {i: m.node(i).thumbnail for i in m.thumbnail_indices()},
        }  # fmt: skip
        out["path"] = m.to_path()
    return out


def same_map(a: dict[str, Any], b: dict[str, Any]) -> bool:
    """Whether two reads of a map hold exactly the same data."""
    ma, mb = a["meta"], b["meta"]
    if a["n"] != b["n"] or ma.camera.to_dict() != mb.camera.to_dict():
        return False
    if any(
        getattr(ma, f) != getattr(mb, f)
        for f in ("feature_type", "feature_params", "variant", "robot", "created", "name", "extra")
    ):
        return False
    for key in ("commands", "stamps", "counts", "fallback"):
        if not np.array_equal(a[key], b[key]):
            return False
    if a["thumbs"].keys() != b["thumbs"].keys():
        return False
    if any(not np.array_equal(a["thumbs"][i], b["thumbs"][i]) for i in a["thumbs"]):
        return False
    fields = ("uv", "size", "angle", "response", "octave", "descriptors", "depth_m", "depth_valid")
    return all(
        np.array_equal(getattr(v, f), getattr(w, f))
        for v, w in zip(a["views"], b["views"], strict=True)
        for f in fields
    )


BAG_CAM = kinect_camera().with_(width=32, height=24, cx=15.5, cy=11.5, fx=30.0, fy=30.0)
BAG_KINDS = ("ros1", "ros2_sqlite3", "ros2_mcap")


def build_bag(directory: FilePath, kind: str) -> FilePath:
    """A 3-frame run (32×24 images, depth, camera info, commands, poses) as a bag."""
    rng = np.random.default_rng(4)
    frames = [
        Frame(rng.integers(0, 256, (24, 32), dtype=np.uint8), 1.0 + 0.1 * i,
              np.full((24, 32), 1.5, np.float32))
        for i in range(3)
    ]  # fmt: skip
    commands = [(f.stamp, [0.2, 0, 0, 0, 0, 0.1]) for f in frames]
    poses = [(f.stamp, (0.1 * i, 0.0, 0.0)) for i, f in enumerate(frames)]
    path = directory / ("run.bag" if kind == "ros1" else kind)
    storage: Any = "mcap" if kind == "ros2_mcap" else "sqlite3"
    write_run_bag(path, frames, commands, poses, BAG_CAM, storage=storage)
    return path


def bag_data_file(bag: FilePath) -> FilePath:
    """The file holding the messages: the .bag itself, or the ROS 2 bag's storage file."""
    if bag.is_file():
        return bag
    return next(p for p in sorted(bag.iterdir()) if p.suffix in (".db3", ".mcap"))


def read_bag(bag: FilePath) -> int:
    """Ingest a run as ``snapnav teach --bag`` does: open, camera, every event."""
    with RunReader(bag) as run:
        run.camera()
        return sum(1 for _ in run.events())


# -- mutations ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Mutation:
    """One edit of a file's bytes; positions are fractions of the length (any file size)."""

    op: str  # flip, overwrite, truncate, insert, delete, zero_page, duplicate
    at: float
    size: int
    value: int

    def apply(self, data: bytes) -> bytes:
        n = len(data)
        i = min(int(self.at * n), max(n - 1, 0))
        rng = np.random.default_rng(self.value)
        if self.op == "flip" and n:
            b = bytearray(data)
            b[i] ^= self.value % 255 + 1
            return bytes(b)
        if self.op == "overwrite":
            return data[:i] + rng.bytes(self.size) + data[i + self.size :]
        if self.op == "truncate":
            return data[:i]
        if self.op == "insert":
            return data[:i] + rng.bytes(self.size) + data[i:]
        if self.op == "delete":
            return data[:i] + data[i + self.size :]
        if self.op == "zero_page":
            page = 4096 * (i // 4096)
            return data[:page] + bytes(min(4096, n - page)) + data[page + 4096 :]
        if self.op == "duplicate":
            return data[:i] + data[i : i + self.size] + data[i:]
        return data


#: The edits, flips weighted up (the commonest damage of a storage medium).
OPS = (
    "flip",
    "flip",
    "flip",
    "overwrite",
    "truncate",
    "insert",
    "delete",
    "zero_page",
    "duplicate",
)
MUTATION = st.builds(
    Mutation,
    op=st.sampled_from(OPS),
    at=st.floats(0.0, 1.0),
    size=st.integers(1, 64),
    value=st.integers(0, 2**32 - 1),
)
MUTATIONS = st.lists(MUTATION, min_size=1, max_size=4)


def mutate(data: bytes, mutations: list[Mutation]) -> bytes:
    for m in mutations:
        data = m.apply(data)
    return data


# -- the fuzz targets (also run by bench/fuzz.py) --------------------------------------------------


class UndocumentedError(AssertionError):
    """A fuzz case raised something outside the documented error family."""


def fuzz_map_once(original: bytes, reference: dict[str, Any], data: bytes, work: FilePath) -> str:
    """Read a mutated map; the outcome ("same", or the MapError's class name)."""
    file = work / "fuzz.snapmap"
    for side in ("", "-wal", "-shm", "-journal"):
        file.with_name(file.name + side).unlink(missing_ok=True)
    file.write_bytes(data)
    try:
        got = read_map(file)
    except MapError as exc:
        return type(exc).__name__
    except Exception as exc:
        raise UndocumentedError(f"map reader raised {type(exc).__name__}: {exc}") from exc
    if not same_map(got, reference):
        raise UndocumentedError("a damaged map opened and read back different data")
    return "same"


def fuzz_bag_once(original: FilePath, data_name: str, data: bytes, work: FilePath) -> str:
    """Ingest a bag whose data file was replaced by ``data``; the outcome."""
    bag = work / original.name
    if bag.exists():
        shutil.rmtree(bag) if bag.is_dir() else bag.unlink()
    if original.is_dir():
        shutil.copytree(original, bag)
        (bag / data_name).write_bytes(data)
    else:
        bag.write_bytes(data)
    try:
        read_bag(bag)
    except SnapnavError as exc:
        return type(exc).__name__
    except Exception as exc:
        raise UndocumentedError(f"bag ingestion raised {type(exc).__name__}: {exc}") from exc
    return "read"


class Corpus:
    """The pristine files the fuzzers mutate."""

    def __init__(
        self,
        map_bytes: bytes,
        map_reference: dict[str, Any],
        bags: dict[str, tuple[FilePath, str, bytes]],  # kind → (bag, data file name, its bytes)
    ) -> None:
        self.map_bytes, self.map_reference, self.bags = map_bytes, map_reference, bags

    def __repr__(self) -> str:
        return f"Corpus(map {len(self.map_bytes)} B)"


def build_corpus(directory: FilePath) -> Corpus:
    directory.mkdir(parents=True, exist_ok=True)
    file = directory / "pristine.snapmap"
    build_map(file)
    bags = {}
    for kind in BAG_KINDS:
        bag = build_bag(directory, kind)
        data = bag_data_file(bag)
        bags[kind] = (bag, data.name, data.read_bytes())
    return Corpus(file.read_bytes(), read_map(file), bags)


@pytest.fixture(scope="module")
def corpus(tmp_path_factory: pytest.TempPathFactory) -> Corpus:
    return build_corpus(tmp_path_factory.mktemp("corpus"))


@pytest.fixture(scope="module")
def work(tmp_path_factory: pytest.TempPathFactory) -> FilePath:
    return tmp_path_factory.mktemp("fuzz")


FUZZ = settings(
    max_examples=200,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


@FUZZ
@given(mutations=MUTATIONS)
def test_fuzz_map_reader_raises_only_map_errors(
    corpus: Corpus, work: FilePath, mutations: list[Mutation]
) -> None:
    data = mutate(corpus.map_bytes, mutations)
    outcome = fuzz_map_once(corpus.map_bytes, corpus.map_reference, data, work)
    assert outcome in ("same", "NotAMapError", "CorruptMapError", "MapVersionError", "MapError")


@FUZZ
@given(kind=st.sampled_from(BAG_KINDS), mutations=MUTATIONS)
def test_fuzz_bag_ingestion_raises_only_snapnav_errors(
    corpus: Corpus, work: FilePath, kind: str, mutations: list[Mutation]
) -> None:
    bag, name, original = corpus.bags[kind]
    outcome = fuzz_bag_once(bag, name, mutate(original, mutations), work)
    assert outcome == "read" or outcome.endswith("Error")


# -- each kind of bad file: one clear error -------------------------------------------------------


def foreign_sqlite(file: FilePath, _: bytes) -> None:
    conn = sqlite3.connect(file)
    conn.execute("CREATE TABLE photos (id INTEGER PRIMARY KEY, data BLOB)")
    conn.commit()
    conn.close()


def newer_version(file: FilePath, original: bytes) -> None:
    file.write_bytes(original)
    conn = sqlite3.connect(file)
    conn.execute(f"PRAGMA user_version = {FORMAT_VERSION + 1}")
    conn.commit()
    conn.close()


def flipped_in_a_node(file: FilePath, original: bytes) -> None:
    """Bytes changed inside the descriptors of node 2 (SQLite cannot notice; the CRC does)."""
    rng = np.random.default_rng(9)
    views = [small_view(rng, 20 + 10 * i) for i in range(4)]  # as build_map made them
    for _ in range(4):
        rng.normal(size=6)
    needle = views[2].descriptors[5].tobytes()
    at = original.find(needle)
    assert at > 0
    data = bytearray(original)
    for k in range(0, 16, 3):
        data[at + k] ^= 0x5A
    file.write_bytes(bytes(data))


BAD_MAPS: dict[str, tuple[Callable[[FilePath, bytes], None], type[MapError], str]] = {
    "empty": (lambda f, _: f.write_bytes(b""), NotAMapError, "empty file"),
    "random_bytes": (
        lambda f, _: f.write_bytes(np.random.default_rng(0).bytes(5000)),
        NotAMapError,
        "SQLite",
    ),
    "foreign_sqlite": (foreign_sqlite, NotAMapError, "application_id"),
    "truncated_header": (lambda f, d: f.write_bytes(d[:60]), CorruptMapError, "truncated"),
    "truncated_half": (lambda f, d: f.write_bytes(d[: len(d) // 2]), CorruptMapError, "truncated"),
    "flipped_bytes": (flipped_in_a_node, CorruptMapError, r"node 2.*checksum"),
    "newer_version": (newer_version, MapVersionError, "newer than this snapnav reads"),
}


@pytest.mark.parametrize("kind", sorted(BAD_MAPS))
def test_each_bad_map_file_gives_one_documented_error(
    corpus: Corpus, tmp_path: FilePath, kind: str
) -> None:
    make, error, message = BAD_MAPS[kind]
    file = tmp_path / "bad.snapmap"
    make(file, corpus.map_bytes)
    damaged = file.read_bytes()
    with pytest.raises(error, match=message) as info:
        read_map(file)
    assert type(info.value) is error  # exactly that kind
    assert str(file) in str(info.value)  # names the file
    if kind != "flipped_bytes":  # (a damaged node payload is found when that node is read)
        with pytest.raises(MapError):
            PathMap.resume(file)  # a writer refuses it too, before writing anything
    assert file.read_bytes() == damaged  # and neither changed it


@pytest.mark.parametrize("kind", sorted(BAD_MAPS))
def test_inspect_reports_a_bad_map_in_one_line(
    corpus: Corpus, tmp_path: FilePath, kind: str
) -> None:
    from typer.testing import CliRunner

    from snapnav import cli as cli_module

    cli_module._register_all()
    make, error, _ = BAD_MAPS[kind]
    file = tmp_path / "bad.snapmap"
    make(file, corpus.map_bytes)
    result = CliRunner().invoke(cli_module.app, ["inspect", str(file)])
    if error is CorruptMapError and kind == "flipped_bytes":
        # inspect reads the small columns only; a damaged descriptor is found when it is used
        assert result.exit_code == 0, result.output
        return
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1
    assert lines[0].startswith("snapnav inspect: error:")


def test_a_missing_map_is_map_not_found(tmp_path: FilePath) -> None:
    with pytest.raises(MapNotFoundError, match="nowhere"):
        PathMap.open(tmp_path / "nowhere.snapmap")


BAD_BAGS: dict[str, Callable[[FilePath, FilePath], FilePath]] = {
    "missing": lambda d, _: d / "nope.bag",
    "empty_ros1": lambda d, _: (d / "e.bag", (d / "e.bag").write_bytes(b""))[0],
    "text_as_ros1": lambda d, _: (d / "t.bag", (d / "t.bag").write_text("not a bag\n" * 9))[0],
    "truncated_ros1": lambda d, b: (d / "c.bag", (d / "c.bag").write_bytes(b.read_bytes()[:300]))[
        0
    ],
    "empty_directory": lambda d, _: (d / "r2", (d / "r2").mkdir())[0],
}


@pytest.mark.parametrize("kind", sorted(BAD_BAGS))
def test_each_bad_bag_gives_a_bag_error(corpus: Corpus, tmp_path: FilePath, kind: str) -> None:
    bag = BAD_BAGS[kind](tmp_path, corpus.bags["ros1"][0])
    with pytest.raises(BagError, match=str(bag.name)):
        read_bag(bag)


# -- files that are not files, columns that lie, thumbnails that explode, indexes that lie ---------


def _run_cli_subprocess(args: list[str], timeout: float = 60.0) -> subprocess.CompletedProcess[str]:
    """Run ``snapnav ARGS`` in a child (a hang fails the test instead of hanging it)."""
    src = FilePath(__file__).resolve().parents[1] / "src"
    code = "import sys; from snapnav.cli import main; sys.argv[0] = 'snapnav'; main()"
    env = {**os.environ, "PYTHONPATH": f"{src}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    return subprocess.run(
        [sys.executable, "-c", code, *args],
        capture_output=True, text=True, timeout=timeout, env=env, check=False,
    )  # fmt: skip


def test_a_named_pipe_is_refused_at_once_not_waited_on(tmp_path: FilePath) -> None:
    """Case: ``mkfifo x.snapmap`` made inspect, evaluate --map and PathMap.open hang forever."""
    fifo = tmp_path / "x.snapmap"
    os.mkfifo(fifo)
    for opener in (PathMap.open, PathMap.resume, PathMap.repair):
        with pytest.raises(NotAMapError, match="named pipe"):
            opener(fifo)
    result = _run_cli_subprocess(["inspect", str(fifo)], timeout=60)
    assert result.returncode == 2, result.stderr
    assert result.stderr.strip().count("\n") == 0
    assert "named pipe" in result.stderr
    with pytest.raises(NotAMapError, match="character device"):
        PathMap.open("/dev/zero")  # a device that never ends


NUMERIC_DAMAGE = {
    "text_command": "UPDATE nodes SET vx = 'abc' WHERE idx = 1",
    "blob_command": "UPDATE nodes SET wz = x'00ff' WHERE idx = 2",
    "text_count": "UPDATE nodes SET n = 'abc' WHERE idx = 0",
    "blob_count": "UPDATE nodes SET n = x'0102' WHERE idx = 3",
    "negative_count": "UPDATE nodes SET n = -7 WHERE idx = 1",
    "huge_count": "UPDATE nodes SET n = 4000000000000 WHERE idx = 2",
    "real_count": "UPDATE nodes SET n = 2.5 WHERE idx = 2",
}


@pytest.mark.parametrize("kind", sorted(NUMERIC_DAMAGE))
def test_text_or_a_blob_in_a_numeric_column_is_a_corrupt_map_error(
    corpus: Corpus, tmp_path: FilePath, kind: str
) -> None:
    """Case: ``UPDATE nodes SET vx='abc'`` made inspect crash with a ValueError traceback out of
    ``PathMap.commands()`` / ``keypoint_counts()``; every read is a CorruptMapError instead."""
    from typer.testing import CliRunner

    from snapnav import cli as cli_module

    file = tmp_path / "bad.snapmap"
    file.write_bytes(corpus.map_bytes)
    conn = sqlite3.connect(file)
    conn.execute(NUMERIC_DAMAGE[kind])
    conn.commit()
    conn.close()
    with PathMap.open(file) as m:
        readers = [m.commands, m.keypoint_counts, m.fallback_counts, m.views, m.to_path]
        outcomes = [_outcome(read) for read in readers]
    assert set(outcomes) <= {"ok", "CorruptMapError naming the file"}, outcomes
    assert "CorruptMapError naming the file" in outcomes
    cli_module._register_all()
    result = CliRunner().invoke(cli_module.app, ["inspect", str(file)])
    assert result.exit_code == 2, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit)
    assert len(result.stderr.strip().splitlines()) == 1


def _outcome(read: Callable[[], Any]) -> str:
    try:
        read()
    except CorruptMapError as exc:
        return "CorruptMapError naming the file" if "bad.snapmap" in str(exc) else str(exc)
    return "ok"


def png_bomb(width: int, height: int) -> bytes:
    """A valid grey 8-bit PNG of ``width``×``height`` zeros, compressed without ever holding
    the image: about 1 KB per 1 Mpx."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        body = kind + data
        return struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body))

    comp = zlib.compressobj(9)
    row = bytes(width + 1)  # filter byte 0, then the pixels
    parts = [comp.compress(row * 256) for _ in range(height // 256)]
    parts += [comp.compress(row * (height % 256)), comp.flush()]
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", b"".join(parts))
            + chunk(b"IEND", b""))  # fmt: skip


@pytest.fixture(scope="module")
def bomb_map(corpus: Corpus, tmp_path_factory: pytest.TempPathFactory) -> FilePath:
    """The 4-node map with three 20000×20000 thumbnails (+1.2 MB): a decompression bomb."""
    file = tmp_path_factory.mktemp("bomb") / "bomb.snapmap"
    file.write_bytes(corpus.map_bytes)
    bomb = png_bomb(20000, 20000)
    conn = sqlite3.connect(file)
    conn.executemany("UPDATE nodes SET thumbnail = ? WHERE idx = ?", [(bomb, i) for i in (0, 2, 3)])
    conn.commit()
    conn.close()
    return file


def test_a_thumbnail_bomb_is_refused_before_it_is_decoded(bomb_map: FilePath) -> None:
    """Case: three crafted 20000×20000 PNGs made ``PathMap.node(0)`` take 850 MB and
    ``inspect --sheet`` grow to 23.9 GB. The PNG header is read first; 400 Mpx is refused."""
    import resource

    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    with PathMap.open(bomb_map) as m:
        with pytest.raises(CorruptMapError, match=r"node 0: damaged thumbnail.*20000×20000"):
            m.node(0)
        assert m.node(1).thumbnail is not None  # the honest thumbnail still reads
        assert len(m.views()) == 4  # and so do the views (they never touch the thumbnails)
    grown_mb = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) / 1024
    assert grown_mb < 100, f"peak RSS grew by {grown_mb:.0f} MB"


def test_inspect_sheet_on_a_thumbnail_bomb_stays_within_its_memory_ceiling(
    bomb_map: FilePath, tmp_path: FilePath
) -> None:
    """``inspect --sheet`` on the bomb: a one-line error, and the child's peak RSS is bounded."""
    # VmHWM is this process's own peak; ru_maxrss would include the forking pytest's RSS
    # (Linux carries the parent's high-water mark across fork + exec)
    code = (
        "import sys\nfrom snapnav.cli import main\n"
        "sys.argv = ['snapnav', *sys.argv[1:]]\n"
        "try:\n    main()\nexcept SystemExit as e:\n    code = e.code\n"
        "hwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM')][0]\n"
        "print(hwm.split()[1], file=sys.stderr)\n"
        "sys.exit(code)\n"
    )
    src = FilePath(__file__).resolve().parents[1] / "src"
    env = {**os.environ, "PYTHONPATH": f"{src}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    sheet = tmp_path / "sheet.png"
    result = subprocess.run(
        [sys.executable, "-c", code, "inspect", str(bomb_map), "--sheet", str(sheet)],
        capture_output=True, text=True, timeout=120, env=env, check=False,
    )  # fmt: skip
    *lines, rss_kb = result.stderr.strip().splitlines()
    assert result.returncode == 2, result.stderr
    assert len(lines) == 1
    assert "damaged thumbnail" in lines[0]
    assert int(rss_kb) / 1024 < 400, f"peak RSS {int(rss_kb) / 1024:.0f} MB"


def test_a_thumbnail_blob_beyond_the_cap_is_refused_without_loading_it(
    corpus: Corpus, tmp_path: FilePath
) -> None:
    from snapnav.io.pathmap.schema import MAX_THUMBNAIL_BYTES

    file = tmp_path / "big.snapmap"
    file.write_bytes(corpus.map_bytes)
    conn = sqlite3.connect(file)
    conn.execute(
        "UPDATE nodes SET thumbnail = zeroblob(?) WHERE idx = 1", (MAX_THUMBNAIL_BYTES + 1,)
    )
    conn.commit()
    conn.close()
    with PathMap.open(file) as m, pytest.raises(CorruptMapError, match="byte cap"):
        m.node(1)


def test_thumbnails_beyond_the_pixel_cap_are_refused_when_written(tmp_path: FilePath) -> None:
    """What the reader refuses is never written: a thumbnail larger than the map's camera
    image (and 1 Mpx) is an InputError at ``append`` and ``save``."""
    from snapnav.errors import InputError

    meta = MapMetadata(camera=kinect_camera())
    with PathMap.create(tmp_path / "m.snapmap", meta) as m:
        with pytest.raises(InputError, match="pixel cap"):
            m.append(View.empty("brisk", 640, 480), 0.0, thumbnail=np.zeros((1100, 1000), np.uint8))
        m.append(View.empty("brisk", 640, 480), 0.0, thumbnail=np.zeros((480, 640), np.uint8))
    with PathMap.open(tmp_path / "m.snapmap") as m:
        assert m.node(0).thumbnail.shape == (480, 640)


def _crafted_index(data: bytes, edit: str) -> bytes:
    """A stored place index with one structural lie (the CRC is recomputed by store_derived)."""
    from snapnav.core.localize.place_index import _arrays_of, _pack_arrays

    with _arrays_of(data) as z:
        arrays = {k: np.array(z[k]) for k in z.files}
    levels = sorted(k for k in arrays if k.startswith("level:"))
    if edit == "narrow_level":  # one level's centroids of another width
        arrays[levels[3]] = arrays[levels[3]][:, : arrays[levels[3]].shape[1] // 2].copy()
    elif edit == "missing_level":
        del arrays[levels[-1]]
    elif edit == "extra_rows":
        arrays[levels[0]] = np.concatenate([arrays[levels[0]]] * 2)
    elif edit == "float_centroids":
        arrays[levels[1]] = arrays[levels[1]].astype(np.float32)
    elif edit == "negative_counts":
        arrays["counts"] = -arrays["counts"]
    elif edit == "all_levels_narrow":  # consistent, but not the map's descriptor width
        for k in levels:
            arrays[k] = arrays[k][:, : arrays[k].shape[1] // 2].copy()
    return _pack_arrays(arrays)


@pytest.fixture(scope="module")
def indexed_map(tmp_path_factory: pytest.TempPathFactory) -> tuple[FilePath, Any, Any]:
    """A 60-node dense map taught with the place index stored in it."""
    import sys as _sys

    _sys.path.insert(0, str(FilePath(__file__).parent))
    from snapnav.core.localize.place_index import PlaceIndexConfig
    from snapnav.core.navigator import Navigator, NavigatorConfig
    from synthetic_world import PointWorld

    world = PointWorld(length_m=20.0, points_per_m2=10.0, seed=4)
    cfg = NavigatorConfig(
        variant="dense", localization="index", place_index=PlaceIndexConfig(branching=8, depth=2)
    )
    file = tmp_path_factory.mktemp("indexed") / "taught.snapmap"
    nav = Navigator(world.camera, cfg)
    with PathMap.create(file, MapMetadata(camera=world.camera)) as store:
        nav.start_teach(store)
        for i in range(60):
            nav.teach_step(
                world.view(-2.0 + 0.1 * i, 0.0, 0.0, stamp=0.1 * i), (0.3, 0, 0, 0, 0, 0)
            )
        nav.stop_teach()
    return file, world, cfg


@pytest.mark.parametrize(
    "edit", ["narrow_level", "missing_level", "extra_rows", "float_centroids", "negative_counts"]
)
def test_a_crafted_stored_place_index_is_rebuilt_not_trusted(
    indexed_map: tuple[FilePath, Any, Any], tmp_path: FilePath, edit: str
) -> None:
    """Case: a stored index with a recomputed checksum but a wrong centroid width or a missing
    level raised faiss's AssertionError / a KeyError out of ``Navigator.step`` on the first
    repeat frame. It is refused structurally (``InputError``) and the index rebuilt."""
    from snapnav.core.localize.place_index import PlaceIndex
    from snapnav.core.navigator import PLACE_INDEX_KEY, Navigator
    from snapnav.errors import InputError

    original, world, cfg = indexed_map
    file = tmp_path / "crafted.snapmap"
    shutil.copy(original, file)
    with PathMap.resume(file) as m:
        data = m.read_derived(PLACE_INDEX_KEY)
        assert data is not None
        crafted = _crafted_index(data, edit)
        m.store_derived(PLACE_INDEX_KEY, crafted)
    with pytest.raises(InputError, match="place index"):
        PlaceIndex.from_bytes(crafted, cfg.place_index)
    with PathMap.open(file) as m:
        nav = Navigator(world.camera, cfg)
        nav.start_repeat(m)
        for k in range(3):
            step = nav.step(world.view(0.5 + 0.1 * k, 0.02, 0.0, stamp=100.0 + 0.1 * k))
            assert np.all(np.isfinite(step.command.twist_robot))
        assert nav.place_index(m).n_nodes == len(m)  # rebuilt from the nodes


def test_a_stored_index_of_another_descriptor_width_is_rebuilt(
    indexed_map: tuple[FilePath, Any, Any], tmp_path: FilePath
) -> None:
    """All levels consistent, but half the map's descriptor width: ``from_bytes`` cannot know
    the map's width, so the map's loader compares it and rebuilds instead of reaching faiss."""
    from snapnav.core.localize.place_index import PlaceIndex
    from snapnav.core.localize.search import stored_index
    from snapnav.core.navigator import PLACE_INDEX_KEY, Navigator

    original, world, cfg = indexed_map
    file = tmp_path / "narrow.snapmap"
    shutil.copy(original, file)
    with PathMap.resume(file) as m:
        data = m.read_derived(PLACE_INDEX_KEY)
        assert data is not None
        crafted = _crafted_index(data, "all_levels_narrow")
        m.store_derived(PLACE_INDEX_KEY, crafted)
    PlaceIndex.from_bytes(crafted, cfg.place_index)  # structurally fine on its own
    with PathMap.open(file) as m:
        assert stored_index(m, cfg.place_index) is None
        nav = Navigator(world.camera, cfg)
        nav.start_repeat(m)
        for k in range(3):
            step = nav.step(world.view(0.5 + 0.1 * k, 0.02, 0.0, stamp=100.0 + 0.1 * k))
            assert np.all(np.isfinite(step.command.twist_robot))
        assert nav.place_index(m).n_nodes == len(m)
