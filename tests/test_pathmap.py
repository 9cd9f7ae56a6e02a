"""PathMap: the SQLite path map — round trips, read-only opening, and every kind of bad file."""

from __future__ import annotations

import contextlib
import os
import shutil
import sqlite3
import subprocess
from collections.abc import Iterator
from pathlib import Path as FilePath
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from snapnav import View, kinect_camera
from snapnav.core.path import MapMetadata, PathLike, TaughtPath
from snapnav.errors import (
    CorruptMapError,
    InputError,
    MapError,
    MapVersionError,
    MapWriteError,
    NotAMapError,
    StateError,
)
from snapnav.io.pathmap import (
    APPLICATION_ID,
    FORMAT_NAME,
    FORMAT_VERSION,
    MapExistsError,
    MapNotFoundError,
    PathMap,
)

# Documented precision of the stored encodings (docs/pathmap.md).
UV_TOL_PX = 2.0**-7  # a 640-pixel axis: shift 6, error ≤ 2⁻⁷ px
FLOAT16_REL = 2.0**-11
ANGLE_TOL_DEG = 360.0 / 65535 / 2


def make_view(
    rng: np.random.Generator,
    n: int,
    *,
    kind: str = "brisk",
    stamp: float | None = None,
    integral_sift: bool = False,
) -> View:
    """A synthetic View with n keypoints: 64-byte binary (brisk) or 128-float (sift)."""
    if kind == "sift":
        desc: np.ndarray[Any, Any] = (rng.random((n, 128)) * 255).astype(np.float32)
        if integral_sift:
            desc = np.rint(desc)
        octave = rng.integers(0, 4, n) | (rng.integers(1, 4, n) << 8) | (255 << 16)
    else:
        desc = rng.integers(0, 256, (n, 64), dtype=np.uint8)
        octave = rng.integers(0, 6, n)
    angle = (rng.random(n) * 360).astype(np.float32)
    angle[: n // 10] = -1.0  # detectors without orientation
    return View(
        uv=(rng.random((n, 2)) * [639.0, 479.0]).astype(np.float32).astype(np.float64),
        size=(rng.random(n) * 60 + 7).astype(np.float32),
        angle=angle,
        response=(rng.random(n) * 200).astype(np.float32),
        octave=octave.astype(np.int32),
        descriptors=desc,
        depth_m=rng.random(n) * 3.5 + 0.5,
        depth_valid=rng.random(n) > 0.3,
        feature_type=kind,
        image_width=640,
        image_height=480,
        stamp=stamp,
    )


def metadata(**kw: Any) -> MapMetadata:
    base: dict[str, Any] = {
        "camera": kinect_camera(),
        "feature_type": "brisk",
        "feature_params": {"thresh": 30, "octaves": 3},
        "variant": "dense",
        "robot": "boat",
        "name": "hallway",
        "extra": {"operator": "ada", "weather": ["sun", 21.5]},
    }
    base.update(kw)
    return MapMetadata(**base)


def assert_views_match(a: View, b: View) -> None:
    """b is a read back from storage: equal up to the documented quantisation, dtypes kept."""
    assert b.n == a.n
    assert b.feature_type == a.feature_type
    assert (b.image_width, b.image_height, b.stamp) == (a.image_width, a.image_height, a.stamp)
    for name in ("uv", "size", "angle", "response", "octave", "descriptors", "depth_m"):
        assert getattr(b, name).dtype == getattr(a, name).dtype, name
    assert b.depth_valid.dtype == np.bool_
    np.testing.assert_array_equal(b.descriptors, a.descriptors)
    np.testing.assert_array_equal(b.octave, a.octave)
    np.testing.assert_array_equal(b.depth_valid, a.depth_valid)
    np.testing.assert_allclose(b.uv, a.uv, rtol=0, atol=UV_TOL_PX)
    np.testing.assert_allclose(b.depth_m, a.depth_m, rtol=FLOAT16_REL, atol=0)
    np.testing.assert_allclose(b.size, a.size, rtol=FLOAT16_REL, atol=0)
    if a.n:
        scale = float(np.abs(a.response).max())
        np.testing.assert_allclose(b.response, a.response, rtol=0, atol=FLOAT16_REL * scale)
        np.testing.assert_array_equal(b.angle < 0, a.angle < 0)
        diff = np.abs(b.angle - a.angle)[a.angle >= 0]
        assert np.all(np.minimum(diff, 360 - diff) <= ANGLE_TOL_DEG + 1e-4)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(42)


@pytest.fixture
def small_map(tmp_path: FilePath, rng: np.random.Generator) -> tuple[FilePath, list[View]]:
    """A closed 6-node map with thumbnails on two nodes."""
    file = tmp_path / "small.snapmap"
    views = [make_view(rng, n) for n in (40, 0, 25, 60, 1, 33)]
    with PathMap.create(file, metadata()) as m:
        for i, v in enumerate(views):
            thumb = rng.integers(0, 256, (12, 16), dtype=np.uint8) if i in (0, 3) else None
            m.append(v, 10.0 + 0.1 * i, [0.1 * i, 0, 0, 0, 0, -0.05 * i], thumbnail=thumb)
    return file, views


# -- round trips ----------------------------------------------------------------------------------


def test_round_trip_every_field(tmp_path: FilePath, rng: np.random.Generator) -> None:
    file = tmp_path / "rt.snapmap"
    views = [
        make_view(rng, 500),
        make_view(rng, 0),
        View.empty("brisk", 640, 480, stamp=3.5),
        make_view(rng, 7, stamp=99.25),
        make_view(rng, 1),
    ]
    commands = rng.normal(size=(len(views), 6))
    stamps = np.cumsum(rng.random(len(views)) + 0.01) + 1e9  # epoch-like stamps stay exact
    thumbs = [
        rng.integers(0, 256, (60, 80), dtype=np.uint8),
        None,
        rng.integers(0, 256, (6, 8, 3), dtype=np.uint8),
        None,
        None,
    ]
    meta_in = metadata()
    with PathMap.create(file, meta_in) as m:
        assert m.writable
        for i, (v, s, c, t) in enumerate(zip(views, stamps, commands, thumbs, strict=True)):
            assert m.append(v, s, c, thumbnail=t) == i
            assert len(m) == i + 1
    with PathMap.open(file) as m:
        assert isinstance(m, PathLike)
        assert len(m) == len(views)
        md = m.metadata
        assert md.camera.to_dict() == meta_in.camera.to_dict()
        assert (md.feature_type, md.feature_params, md.variant, md.robot, md.name, md.extra) == (
            "brisk", {"thresh": 30, "octaves": 3}, "dense", "boat", "hallway",
            {"operator": "ada", "weather": ["sun", 21.5]},
        )  # fmt: skip
        assert md.created.endswith("+00:00")  # set at creation, ISO 8601 UTC
        np.testing.assert_array_equal(m.stamps(), stamps)
        np.testing.assert_array_equal(m.commands(), commands)  # exact float64
        for i, v in enumerate(views):
            node = m.node(i)
            assert node.index == i
            assert node.stamp == stamps[i] == m.stamp(i)
            np.testing.assert_array_equal(m.command(i), commands[i])
            assert_views_match(v, m.view(i))
            if thumbs[i] is None:
                assert node.thumbnail is None
            else:
                np.testing.assert_array_equal(node.thumbnail, thumbs[i])
        for v, w in zip(views, m.views(), strict=True):
            assert_views_match(v, w)
        assert m.view(-1).n == 1
        with pytest.raises(IndexError, match="out of range"):
            m.node(len(views))


@pytest.mark.parametrize("integral", [True, False], ids=["opencv_sift", "float_sift"])
def test_round_trip_float_descriptors(
    tmp_path: FilePath, rng: np.random.Generator, integral: bool
) -> None:
    file = tmp_path / "sift.snapmap"
    v = make_view(rng, 300, kind="sift", integral_sift=integral)
    with PathMap.create(file, metadata(feature_type="sift")) as m:
        m.append(v, 0.0)
    with PathMap.open(file) as m:
        w = m.view(0)
    assert w.descriptors.dtype == np.float32
    assert w.descriptors.shape == (300, 128)
    np.testing.assert_array_equal(w.descriptors, v.descriptors)
    np.testing.assert_array_equal(w.octave, v.octave)  # SIFT's packed int32 octaves
    assert_views_match(v, w)
    # OpenCV's SIFT values are integers 0…255: stored as bytes, a quarter of the size
    size = file.stat().st_size
    assert (size < 300 * 128 * 2) == integral


def test_empty_views_of_either_kind(tmp_path: FilePath) -> None:
    file = tmp_path / "empty.snapmap"
    views = [View.empty("brisk", 640, 480), View.empty("sift", 320, 240, 128, binary=False)]
    with PathMap.create(file, metadata()) as m:
        for i, v in enumerate(views):
            m.append(v, float(i))
    with PathMap.open(file) as m:
        for v, w in zip(views, m.views(), strict=True):
            assert w.n == 0
            assert w.descriptors.shape == v.descriptors.shape
            assert w.descriptors.dtype == v.descriptors.dtype
            assert (w.image_width, w.image_height) == (v.image_width, v.image_height)
            assert w.fallback_fraction == 1.0


def test_saving_a_loaded_map_is_lossless(small_map: tuple[FilePath, list[View]]) -> None:
    file, _ = small_map
    copy = file.with_name("copy.snapmap")
    with PathMap.open(file) as m:
        path = m.to_path()
    assert isinstance(path, TaughtPath)
    assert len(path) == 6
    PathMap.save(path, copy)
    with PathMap.open(copy) as a, PathMap.open(file) as b:
        assert a.metadata.created == b.metadata.created
        for va, vb in zip(a.views(), b.views(), strict=True):
            for name in ("uv", "size", "angle", "response", "depth_m", "descriptors"):
                np.testing.assert_array_equal(getattr(va, name), getattr(vb, name))
        np.testing.assert_array_equal(a.commands(), b.commands())
        np.testing.assert_array_equal(a.node(3).thumbnail, b.node(3).thumbnail)


def test_save_in_memory_path(tmp_path: FilePath, rng: np.random.Generator) -> None:
    p = TaughtPath(metadata(variant="sparse", robot="diff_drive"))
    views = [make_view(rng, 20) for _ in range(4)]
    for i, v in enumerate(views):
        p.append(v, 0.5 * i, [0.2, 0, 0, 0, 0, 0.1 * i])
    file = tmp_path / "saved.snapmap"
    PathMap.save(p, file)
    with PathMap.open(file) as m:
        assert m.metadata.variant == "sparse"
        assert len(m) == 4
        np.testing.assert_array_equal(m.commands()[:, 5], [0.0, 0.1, 0.2, 0.30000000000000004])
        for v, w in zip(views, m.views(), strict=True):
            assert_views_match(v, w)
    with pytest.raises(MapExistsError, match="exists"):
        PathMap.save(p, file)


def test_resume_appends_after_the_last_node(small_map: tuple[FilePath, list[View]]) -> None:
    file, _ = small_map
    with PathMap.resume(file) as m:
        assert len(m) == 6
        with pytest.raises(InputError, match="increase"):
            m.append(View.empty("brisk", 640, 480), m.stamp(-1))
        assert m.append(View.empty("brisk", 640, 480), 20.0) == 6
    with PathMap.open(file) as m:
        assert len(m) == 7
        assert m.stamp(6) == 20.0


def test_commands_are_the_nodes_commands_also_after_appending(
    small_map: tuple[FilePath, list[View]],
) -> None:
    """command(i) reads all commands at once on first use; appending a node extends them."""
    file, _ = small_map
    with PathMap.resume(file) as m:
        for i in range(-6, 6):
            np.testing.assert_array_equal(m.command(i), m.node(i).command_twist)
        m.command(2)[0] = 99.0  # a copy: the map's commands do not change
        assert m.command(2)[0] == pytest.approx(0.2)
        m.append(View.empty("brisk", 640, 480), 20.0, [0.3, 0, 0, 0, 0, 0.1])
        np.testing.assert_array_equal(m.command(6), [0.3, 0, 0, 0, 0, 0.1])
        with pytest.raises(IndexError):
            m.command(7)


# -- writing rules --------------------------------------------------------------------------------


def test_stamps_must_increase(tmp_path: FilePath, rng: np.random.Generator) -> None:
    with PathMap.create(tmp_path / "s.snapmap", metadata()) as m:
        m.append(make_view(rng, 3), 1.0)
        for bad in (1.0, 0.5, float("nan"), float("inf")):
            with pytest.raises(InputError, match="stamp"):
                m.append(make_view(rng, 3), bad)
        assert len(m) == 1


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"command_twist": [1.0, 2.0]}, "6 components"),
        ({"command_twist": [float("nan")] * 6}, "finite"),
        ({"thumbnail": np.zeros((4, 4), np.float32)}, "thumbnail"),
        ({"thumbnail": np.zeros((0, 4), np.uint8)}, "thumbnail"),
    ],
)
def test_bad_append_arguments(
    tmp_path: FilePath, rng: np.random.Generator, kwargs: dict[str, Any], match: str
) -> None:
    with PathMap.create(tmp_path / "b.snapmap", metadata()) as m:
        with pytest.raises(InputError, match=match):
            m.append(make_view(rng, 3), 1.0, **kwargs)
        assert len(m) == 0


def test_descriptor_dtype_must_be_storable(tmp_path: FilePath, rng: np.random.Generator) -> None:
    v = make_view(rng, 3)
    bad = View(
        v.uv, v.size, v.angle, v.response, v.octave, v.descriptors.astype(np.int16), v.depth_m,
        v.depth_valid, "brisk", 640, 480,
    )  # fmt: skip
    with (
        PathMap.create(tmp_path / "d.snapmap", metadata()) as m,
        pytest.raises(InputError, match="uint8"),
    ):
        m.append(bad, 0.0)


def test_create_refuses_to_overwrite(small_map: tuple[FilePath, list[View]]) -> None:
    file, _ = small_map
    before = file.read_bytes()
    with pytest.raises(MapExistsError, match="overwrite=True") as info:
        PathMap.create(file, metadata())
    assert isinstance(info.value, FileExistsError)
    assert isinstance(info.value, MapWriteError)
    assert file.read_bytes() == before
    assert not [p for p in file.parent.iterdir() if p.name.endswith(".tmp")]
    with PathMap.create(file, metadata(name="new"), overwrite=True) as m:
        assert len(m) == 0
    with PathMap.open(file) as m:
        assert (len(m), m.metadata.name) == (0, "new")


def test_overwrite_discards_a_stale_log(
    small_map: tuple[FilePath, list[View]], rng: np.random.Generator
) -> None:
    """A crashed teach run's -wal must never be replayed into the map that replaces it."""
    file, _ = small_map
    victim = PathMap.resume(file)
    victim.append(make_view(rng, 5), 100.0)
    stale = file.with_name(file.name + "-wal").read_bytes()
    victim._conn.close()  # type: ignore[union-attr]  # as if killed: the log is left behind
    victim._conn = None
    victim._writer_lock.release()  # type: ignore[union-attr]  # the kernel drops a dead writer's lock
    file.with_name(file.name + "-wal").write_bytes(stale)
    with PathMap.create(file, metadata(), overwrite=True):
        pass
    with PathMap.open(file) as m:
        assert len(m) == 0


def test_bad_metadata(tmp_path: FilePath) -> None:
    with pytest.raises(InputError, match="JSON"):
        PathMap.create(tmp_path / "m.snapmap", metadata(extra={"x": object()}))
    with pytest.raises(InputError, match="variant"):
        PathMap.create(tmp_path / "m.snapmap", metadata(variant="medium"))
    assert not list(tmp_path.iterdir())


def test_closed_map_refuses_calls(small_map: tuple[FilePath, list[View]]) -> None:
    m = PathMap.open(small_map[0])
    m.close()
    m.close()  # idempotent
    assert m.closed
    with pytest.raises(StateError, match="closed"):
        m.views()


# -- read-only opening ----------------------------------------------------------------------------


def test_open_is_really_read_only(small_map: tuple[FilePath, list[View]]) -> None:
    file, _ = small_map
    os.utime(file, ns=(1_000_000_000_000_000_000, 1_000_000_000_000_000_000))
    before, mtime = file.read_bytes(), file.stat().st_mtime_ns
    listing = sorted(p.name for p in file.parent.iterdir())
    with PathMap.open(file) as m:
        assert not m.writable
        with pytest.raises(MapWriteError, match="read-only"):
            m.append(View.empty("brisk", 640, 480), 1e6)
        conn = m._conn
        assert conn is not None
        # even the raw connection cannot write: SQLite itself opened the file with mode=ro
        for sql in ("DELETE FROM nodes", "UPDATE meta SET value = '\"x\"' WHERE key = 'name'",
                    "PRAGMA user_version = 7", "CREATE TABLE t (x)"):  # fmt: skip
            with pytest.raises(sqlite3.OperationalError, match="readonly"):
                conn.execute(sql)
        m.views()
        m.to_path()
    assert file.read_bytes() == before
    assert file.stat().st_mtime_ns == mtime
    assert sorted(p.name for p in file.parent.iterdir()) == listing  # no -wal, -shm, -journal


# -- bad files -------------------------------------------------------------------------------------


def foreign_sqlite(file: FilePath) -> None:
    conn = sqlite3.connect(file)
    conn.execute("CREATE TABLE photos (id INTEGER PRIMARY KEY, data BLOB)")
    conn.execute("INSERT INTO photos (data) VALUES (x'00ff')")
    conn.commit()
    conn.close()


def test_missing_file(tmp_path: FilePath) -> None:
    file = tmp_path / "nowhere.snapmap"
    with pytest.raises(MapNotFoundError, match=r"nowhere\.snapmap") as info:
        PathMap.open(file)
    assert isinstance(info.value, FileNotFoundError)
    assert not file.exists()
    with pytest.raises(MapNotFoundError):
        PathMap.resume(file)


@pytest.mark.parametrize(
    ("maker", "match"),
    [
        (lambda f: f.write_bytes(b""), "empty file"),
        (lambda f: f.write_bytes(np.random.default_rng(1).bytes(10_000)), "not an SQLite"),
        (lambda f: f.write_text("hallway,0.1,0.2\n" * 50), "not an SQLite"),
        (foreign_sqlite, "application_id 0x0"),
        (lambda f: f.mkdir(), "directory"),
    ],
    ids=["empty", "random_bytes", "text", "foreign_sqlite", "directory"],
)
def test_not_a_map(tmp_path: FilePath, maker: Any, match: str) -> None:
    file = tmp_path / "x.snapmap"
    maker(file)
    before = file.read_bytes() if file.is_file() else None
    with pytest.raises(NotAMapError, match=match):
        PathMap.open(file)
    with pytest.raises(NotAMapError):
        PathMap.resume(file)
    if before is not None:
        assert file.read_bytes() == before  # a failed open never touches the file
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.snapmap"]


def test_snapnav_id_without_tables_is_corrupt(tmp_path: FilePath) -> None:
    file = tmp_path / "bare.snapmap"
    conn = sqlite3.connect(file)
    conn.execute(f"PRAGMA application_id = {APPLICATION_ID}")
    conn.execute(f"PRAGMA user_version = {FORMAT_VERSION}")
    conn.execute("CREATE TABLE other (x)")
    conn.commit()
    conn.close()
    with pytest.raises(CorruptMapError, match="metadata"):
        PathMap.open(file)


def test_newer_version_names_both(small_map: tuple[FilePath, list[View]]) -> None:
    file, _ = small_map
    conn = sqlite3.connect(file)
    conn.execute(f"PRAGMA user_version = {FORMAT_VERSION + 1}")
    conn.commit()
    conn.close()
    before = file.read_bytes()
    with pytest.raises(
        MapVersionError, match=f"version {FORMAT_VERSION + 1}.*version {FORMAT_VERSION}"
    ):
        PathMap.open(file)
    with pytest.raises(MapVersionError):
        PathMap.resume(file)
    assert file.read_bytes() == before


@pytest.mark.parametrize("cut", [10, 50, 100, 4096, 5000, "half", "page", "minus1"])
def test_truncated(small_map: tuple[FilePath, list[View]], cut: int | str) -> None:
    file, _ = small_map
    data = file.read_bytes()
    offsets = {"half": len(data) // 2, "page": len(data) - 4096, "minus1": len(data) - 1}
    n = offsets[cut] if isinstance(cut, str) else cut
    file.write_bytes(data[:n])
    with pytest.raises(CorruptMapError, match="truncated"):
        PathMap.open(file)
    assert file.read_bytes() == data[:n]


def test_damaged_node_payload_is_reported(small_map: tuple[FilePath, list[View]]) -> None:
    """Bytes changed inside a descriptor BLOB: SQLite cannot notice, the node checksum does."""
    file, views = small_map
    data = bytearray(file.read_bytes())
    needle = views[3].descriptors[10].tobytes()
    at = bytes(data).find(needle)
    assert at > 0
    data[at + 5] ^= 0x40
    file.write_bytes(bytes(data))
    with PathMap.open(file) as m:  # the file's structure is intact
        m.view(2)
        with pytest.raises(CorruptMapError, match=r"node 3.*checksum"):
            m.view(3)
        with pytest.raises(CorruptMapError, match="node 3"):
            m.views()


@pytest.mark.parametrize(
    ("value", "why"),
    [("'fast'", "text"), ("x'00ff'", "blob"), ("9e999", "infinite"), ("-9e999", "infinite")],
)
def test_damaged_command_column_is_reported(
    small_map: tuple[FilePath, list[View]], value: str, why: str
) -> None:
    """A command column holding text, a BLOB or ±inf (SQLite's REAL affinity keeps them) is a
    damaged map, named by node, never a number the arbiter would play back."""
    file, _ = small_map
    with sqlite3.connect(file) as conn:
        conn.execute(f"UPDATE nodes SET wz = {value} WHERE idx = 4")
    with PathMap.open(file) as m:
        assert np.isfinite(m.stamps()).all()
        with pytest.raises(CorruptMapError, match="node 4: damaged command"):
            m.commands()


def test_commands_read_back_in_bulk(small_map: tuple[FilePath, list[View]]) -> None:
    file, _ = small_map
    with PathMap.open(file) as m:
        c = m.commands()
        assert c.shape == (6, 6)
        assert c.dtype == np.float64
        assert c.flags.c_contiguous
        np.testing.assert_allclose(c[:, 0], 0.1 * np.arange(6))
        np.testing.assert_allclose(c[:, 5], -0.05 * np.arange(6))
        np.testing.assert_array_equal(c[:, 1:5], 0.0)
        np.testing.assert_array_equal(c[2], m.command(2))


def test_damaged_metadata_is_reported(small_map: tuple[FilePath, list[View]]) -> None:
    file, _ = small_map
    data = file.read_bytes()
    at = data.find(b'"hallway"')
    assert at > 0
    file.write_bytes(data[:at] + b'"hallwax"' + data[at + 9 :])
    damaged = file.read_bytes()
    with pytest.raises(CorruptMapError, match="metadata checksum"):
        PathMap.open(file)
    with pytest.raises(CorruptMapError, match="metadata checksum"):
        PathMap.resume(file)  # validated before anything is written
    assert file.read_bytes() == damaged


def test_a_map_written_by_the_first_release_layout_still_opens(tmp_path: FilePath) -> None:
    """tests/data/map_v1.snapmap was written by snapnav 0.1.0 before the package layout changed
    (4 dense nodes, 320×240 BRISK, depth 1.5–1.8 m, thumbnails): it opens and reads back whole."""
    file = tmp_path / "v1.snapmap"
    shutil.copyfile(FilePath(__file__).parent / "data" / "map_v1.snapmap", file)
    with PathMap.open(file) as m:
        assert m.format_version == 1
        assert m.metadata.name == "v1 reference"
        assert m.metadata.variant == "dense"
        assert m.metadata.camera.width == 320
        assert len(m) == 4
        assert np.allclose(m.commands()[:, 5], [0.0, 0.05, 0.1, 0.15])
        for i in range(4):
            view = m.view(i)
            assert view.n > 20
            assert view.descriptors.shape[0] == view.n
            assert np.allclose(view.depth_m, 1.5 + 0.1 * i, atol=2e-3)  # stored as float16
        assert m.thumbnail_indices() == [0, 1, 2, 3]
    with sqlite3.connect(file) as conn:
        fmt = conn.execute("SELECT value FROM meta WHERE key = 'format'").fetchone()
    assert fmt == (f'"{FORMAT_NAME}"',) == ('"snapnav.pathmap"',)  # never a module path


class Pristine:
    """The bytes of a small map and the map itself (with a short repr for hypothesis)."""

    def __init__(self, data: bytes, reference: PathMap) -> None:
        self.data, self.reference = data, reference

    def __repr__(self) -> str:
        return f"Pristine({len(self.data)} bytes)"


@pytest.fixture(scope="module")
def pristine(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Pristine]:
    rng = np.random.default_rng(7)
    file = tmp_path_factory.mktemp("pristine") / "p.snapmap"
    with PathMap.create(file, metadata()) as m:
        for i in range(5):
            thumb = rng.integers(0, 256, (6, 8), dtype=np.uint8) if i == 2 else None
            m.append(make_view(rng, 30 + 10 * i), float(i), rng.normal(size=6), thumbnail=thumb)
    with PathMap.open(file) as reference:
        yield Pristine(file.read_bytes(), reference)


@settings(
    max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.data())
def test_flipped_bytes_never_pass_silently(
    tmp_path: FilePath, pristine: Pristine, data: st.DataObject
) -> None:
    """Any flipped byte: a MapError, or a map that reads back exactly as written."""
    original, reference = pristine.data, pristine.reference
    pos = data.draw(st.integers(0, len(original) - 1), label="position")
    mask = data.draw(st.integers(1, 255), label="xor mask")
    damaged = bytearray(original)
    damaged[pos] ^= mask
    file = tmp_path / f"flip_{pos}_{mask}.snapmap"
    file.write_bytes(bytes(damaged))
    try:
        with PathMap.open(file) as m:
            path = m.to_path()
            views = m.views()
            commands = m.commands()
    except MapError:
        return
    finally:
        file.unlink()
        for side in ("-wal", "-shm", "-journal"):
            file.with_name(file.name + side).unlink(missing_ok=True)
    # it opened: then nothing may differ from what was written
    assert len(path) == len(reference)
    assert path.metadata.name == reference.metadata.name
    assert path.metadata.extra == reference.metadata.extra
    np.testing.assert_array_equal(commands, reference.commands())
    for i, (v, w) in enumerate(zip(views, reference.views(), strict=True)):
        assert path.stamp(i) == reference.stamp(i)
        for name in ("uv", "size", "angle", "response", "octave", "depth_m", "descriptors"):
            np.testing.assert_array_equal(getattr(v, name), getattr(w, name))
        np.testing.assert_array_equal(v.depth_valid, w.depth_valid)
    np.testing.assert_array_equal(path.node(2).thumbnail, reference.node(2).thumbnail)


# -- write failures ------------------------------------------------------------------------------


@contextlib.contextmanager
def read_only_directory(directory: FilePath) -> Iterator[None]:
    """Make ``directory`` unwritable: chmod, or (as root, which ignores modes) chattr +i."""
    directory.chmod(0o555)
    immutable = False
    try:
        probe = directory / ".probe"
        try:
            probe.touch()
        except OSError:
            pass
        else:
            probe.unlink()
            chattr = shutil.which("chattr")
            ok = chattr and subprocess.run([chattr, "+i", str(directory)], check=False).returncode
            if not chattr or ok != 0:
                pytest.skip("cannot make a directory read-only here (root without chattr)")
            immutable = True
        yield
    finally:
        if immutable:
            subprocess.run(["chattr", "-i", str(directory)], check=True)
        directory.chmod(0o755)


def test_read_only_directory(tmp_path: FilePath, rng: np.random.Generator) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    p = TaughtPath(metadata())
    p.append(make_view(rng, 5), 0.0)
    with read_only_directory(ro):
        with pytest.raises(MapWriteError, match="cannot write") as info:
            PathMap.create(ro / "new.snapmap", metadata())
        assert "new.snapmap" in str(info.value)
        with pytest.raises(MapWriteError):
            PathMap.save(p, ro / "saved.snapmap")
        assert list(ro.iterdir()) == []


def test_map_in_read_only_directory_still_opens(small_map: tuple[FilePath, list[View]]) -> None:
    """A finished map is one self-contained file: readable from read-only media."""
    file, views = small_map
    with read_only_directory(file.parent):
        with PathMap.open(file) as m:
            assert len(m.views()) == len(views)
        with pytest.raises(MapWriteError, match="for writing"):
            PathMap.resume(file)  # the log file cannot be created


def test_full_disk_leaves_the_map_as_it_was(tmp_path: FilePath, rng: np.random.Generator) -> None:
    file = tmp_path / "full.snapmap"
    m = PathMap.create(file, metadata())
    for i in range(3):
        m.append(make_view(rng, 100), float(i))
    conn = m._conn
    assert conn is not None
    pages = conn.execute("PRAGMA page_count").fetchone()[0]
    conn.execute(f"PRAGMA max_page_count = {pages + 1}")  # room for less than one more node
    with pytest.raises(MapWriteError, match=r"node 3 was not written.*full.*keeps its 3 nodes"):
        m.append(make_view(rng, 300), 3.0)
    assert len(m) == 3
    with pytest.raises(MapWriteError):  # and again: no half-open transaction stays behind
        m.append(make_view(rng, 300), 3.0)
    conn.execute("PRAGMA max_page_count = 1073741823")
    assert m.append(make_view(rng, 2), 3.0) == 3  # space again: the teach run goes on
    m.close()
    with PathMap.open(file) as r:
        assert len(r) == 4
        assert [v.n for v in r.views()] == [100, 100, 100, 2]


class _FullDisk:
    """Stands in for the SQLite connection of a disk that fills up at the commit."""

    def __init__(self, conn: sqlite3.Connection) -> None:
        self.conn = conn
        self.in_transaction = False

    def execute(self, sql: str, *args: Any) -> Any:
        if sql == "COMMIT":
            self.conn.execute("ROLLBACK")
            raise sqlite3.OperationalError("database or disk is full")
        out = self.conn.execute(sql, *args)
        self.in_transaction = self.conn.in_transaction
        return out


def test_full_disk_at_commit(tmp_path: FilePath, rng: np.random.Generator) -> None:
    file = tmp_path / "fullc.snapmap"
    m = PathMap.create(file, metadata())
    m.append(make_view(rng, 10), 0.0)
    real = m._conn
    assert real is not None
    m._conn = _FullDisk(real)  # type: ignore[assignment]
    with pytest.raises(MapWriteError, match="disk is full"):
        m.append(make_view(rng, 10), 1.0)
    m._conn = real
    assert len(m) == 1
    m.close()
    with PathMap.open(file) as r:
        assert len(r) == 1


def test_full_disk_while_creating(tmp_path: FilePath, monkeypatch: pytest.MonkeyPatch) -> None:
    """The disk fills up while the new file is built: no map, no temporary file left behind."""
    real_connect = sqlite3.connect

    def small_disk(*args: Any, **kwargs: Any) -> sqlite3.Connection:
        conn: sqlite3.Connection = real_connect(*args, **kwargs)
        conn.execute("PRAGMA max_page_count = 2")  # the schema alone needs more pages
        return conn

    monkeypatch.setattr(sqlite3, "connect", small_disk)
    with pytest.raises(MapWriteError, match="full"):
        PathMap.create(tmp_path / "new.snapmap", metadata())
    assert list(tmp_path.iterdir()) == []


def test_write_protected_map_cannot_be_resumed(small_map: tuple[FilePath, list[View]]) -> None:
    file, views = small_map
    before = file.read_bytes()
    file.chmod(0o444)
    immutable = False
    try:
        if os.access(file, os.W_OK):  # root ignores modes: make the file immutable instead
            chattr = shutil.which("chattr")
            if not chattr or subprocess.run([chattr, "+i", str(file)], check=False).returncode:
                pytest.skip("cannot write-protect a file here")
            immutable = True
        with pytest.raises(MapWriteError, match="for writing"):
            PathMap.resume(file)
        with PathMap.open(file) as m:  # reading is still fine
            assert len(m) == len(views)
    finally:
        if immutable:
            subprocess.run(["chattr", "-i", str(file)], check=True)
        file.chmod(0o644)
    assert file.read_bytes() == before


def test_interrupted_rollback_write_needs_resume(small_map: tuple[FilePath, list[View]]) -> None:
    """A -journal beside a finished map means a write was cut short: say how to finish it."""
    file, views = small_map
    journal = file.with_name(file.name + "-journal")
    journal.write_bytes(b"\0" * 512)  # an unfinished (here: empty) rollback journal
    before = file.read_bytes()
    with pytest.raises(MapError, match=r"interrupted.*snapnav repair"):
        PathMap.open(file)
    assert file.read_bytes() == before
    with PathMap.resume(file):  # SQLite rolls the journal back (an empty one: nothing to undo)
        pass
    assert not journal.exists()
    with PathMap.open(file) as m:
        assert len(m.views()) == len(views)
