"""The place index stored in the map at the end of teaching, and loaded instead of rebuilt."""

from __future__ import annotations

import io
import json
import sqlite3
from pathlib import Path as FilePath

import numpy as np
import pytest

import snapnav
from snapnav.core.localize.place_index import PlaceIndex, PlaceIndexConfig, _arrays_of, _pack_arrays
from snapnav.core.navigator import PLACE_INDEX_KEY, Navigator, NavigatorConfig
from snapnav.errors import InputError
from synthetic_world import PointWorld
from test_place_index import _path_of_places, _view

CFG = PlaceIndexConfig(branching=8, depth=2)


def test_bytes_round_trip_scores_the_same() -> None:
    rng = np.random.default_rng(0)
    views = [_view(d) for d in _path_of_places(40, rng)]
    index = PlaceIndex.build(views, CFG)
    back = PlaceIndex.from_bytes(index.to_bytes(), CFG)
    assert back.n_nodes == 40
    for v in views[::7]:
        np.testing.assert_allclose(back.scores(v), index.scores(v))
    assert PlaceIndex.from_bytes(index.to_bytes()).config.branching == 8  # config from the data


def _rewritten(
    data: bytes, drop: tuple[str, ...] = (), npz: bool = False, **replace: np.ndarray
) -> bytes:
    """Stored index bytes with some arrays dropped or replaced; ``npz``: as a NumPy ``.npz``,
    the way maps stored their index before the packed format."""
    with _arrays_of(data) as z:
        arrays = {k: np.array(z[k]) for k in z.files if k not in drop}
    arrays.update(replace)
    if not npz:
        return _pack_arrays(arrays)
    buf = io.BytesIO()
    np.savez(buf, **arrays)  # type: ignore[arg-type]
    return buf.getvalue()


def test_the_stored_inverted_file_loads_as_built_and_without_it_is_rebuilt() -> None:
    """The inverted file is stored (loading skips the rebuild); bytes without it (as indexes
    were stored before) load to the same scores, and an inconsistent one is refused."""
    rng = np.random.default_rng(3)
    views = [_view(d) for d in _path_of_places(30, rng)]
    index = PlaceIndex.build(views, CFG)
    data = index.to_bytes()
    assert data.startswith(b"SNAPIDX1")  # packed: read back as views, without a copy
    old = _rewritten(data, drop=("ptr", "entry_node", "entry_weight", "idf"))
    npz = _rewritten(data, npz=True)  # as older maps stored it
    old_npz = _rewritten(data, drop=("ptr", "entry_node", "entry_weight", "idf"), npz=True)
    for stored in (data, old, npz, old_npz):
        loaded = PlaceIndex.from_bytes(stored, CFG)
        for v in views[::5]:
            np.testing.assert_array_equal(loaded.scores(v), index.scores(v))
    with _arrays_of(data) as z:
        node, ptr = np.array(z["entry_node"]), np.array(z["ptr"])
    node[0] = 30  # a node the map does not have
    ptr[-1] += 1  # more entries than there are
    for bad in (_rewritten(data, entry_node=node), _rewritten(data, ptr=ptr)):
        with pytest.raises(InputError, match="inverted file"):
            PlaceIndex.from_bytes(bad, CFG)


def test_entries_are_stored_compact_and_wide_ones_still_load() -> None:
    """The inverted file's entries are stored as uint16 nodes and float32 weights (a third of
    the bytes of int32 + float64, read before the first localization); an index stored with the
    wide types loads to the same scores."""
    rng = np.random.default_rng(4)
    views = [_view(d) for d in _path_of_places(30, rng)]
    index = PlaceIndex.build(views, CFG)
    data = index.to_bytes()
    with _arrays_of(data) as z:
        assert z["entry_node"].dtype == np.uint16
        assert z["entry_weight"].dtype == np.float32
        wide = _rewritten(data, entry_node=np.array(z["entry_node"], np.int32),
                          entry_weight=np.array(z["entry_weight"], np.float64))  # fmt: skip
    assert len(wide) > len(data)
    loaded = PlaceIndex.from_bytes(wide, CFG)
    for v in views[::6]:
        np.testing.assert_allclose(loaded.scores(v), index.scores(v), rtol=1e-12)
    back = PlaceIndex.from_bytes(loaded.to_bytes(), CFG)  # re-stored as it was read
    np.testing.assert_allclose(back.scores(views[3]), index.scores(views[3]), rtol=1e-12)


def test_foreign_or_mismatched_bytes_are_refused() -> None:
    rng = np.random.default_rng(1)
    index = PlaceIndex.build([_view(d) for d in _path_of_places(10, rng)], CFG)
    with pytest.raises(InputError):
        PlaceIndex.from_bytes(b"not an index")
    data = index.to_bytes()
    with _arrays_of(data) as z:
        arrays = {k: np.array(z[k]) for k in z.files}
    head = json.dumps([{"name": "counts", "dtype": "<i4", "shape": [-1], "offset": 0}]).encode()
    negative = b"SNAPIDX1" + len(head).to_bytes(8, "little") + head + bytes(64)
    assert PlaceIndex.from_bytes(_pack_arrays(arrays)).n_nodes == 10  # repacked: the same
    for bad in (data[:100], data[:-64], b"SNAPIDX1" + (10**9).to_bytes(8, "little"), negative):
        with pytest.raises(InputError):
            PlaceIndex.from_bytes(bad)  # cut short or a header that lies
    with pytest.raises(InputError, match="another vocabulary"):
        PlaceIndex.from_bytes(index.to_bytes(), PlaceIndexConfig(branching=16, depth=2))


def _map(tmp_path: FilePath, n: int) -> snapnav.PathMap:
    rng = np.random.default_rng(2)
    store = snapnav.PathMap.create(
        tmp_path / "m.snapmap", snapnav.MapMetadata(camera=snapnav.kinect_camera())
    )
    for i, d in enumerate(_path_of_places(n, rng)):
        store.append(_view(d), float(i))
    return store


def test_derived_data_is_dropped_when_nodes_change_or_bytes_flip(tmp_path: FilePath) -> None:
    store = _map(tmp_path, 5)
    assert store.read_derived("x") is None  # no table yet
    store.store_derived("x", b"hello")
    assert store.read_derived("x") == b"hello"
    store.close()
    with snapnav.PathMap.open(tmp_path / "m.snapmap") as ro:
        assert ro.read_derived("x") == b"hello"  # readable from a read-only map
    with snapnav.PathMap.resume(tmp_path / "m.snapmap") as again:
        again.append(_view(np.zeros((3, 64), np.uint8)), 99.0)
        assert again.read_derived("x") is None  # computed for 5 nodes, the map has 6
        again.store_derived("x", b"world")
    con = sqlite3.connect(tmp_path / "m.snapmap")
    con.execute("UPDATE derived SET value = ? WHERE key = 'x'", (b"wOrld",))
    con.commit()
    con.close()
    with snapnav.PathMap.open(tmp_path / "m.snapmap") as ro:
        assert ro.read_derived("x") is None  # CRC mismatch: recompute, never trust


def test_teach_into_a_map_stores_the_index_and_repeat_loads_it(tmp_path: FilePath) -> None:
    world = PointWorld(length_m=20.0, points_per_m2=10.0, seed=4)
    cfg = NavigatorConfig(variant="dense", localization="index", place_index=CFG)
    nav = Navigator(world.camera, cfg)
    file = tmp_path / "taught.snapmap"
    with snapnav.PathMap.create(file, snapnav.MapMetadata(camera=world.camera)) as store:
        nav.start_teach(store)
        for i in range(60):
            nav.teach_step(
                world.view(-2.0 + 0.1 * i, 0.0, 0.0, stamp=0.1 * i), (0.3, 0, 0, 0, 0, 0)
            )
        nav.stop_teach()
        assert store.read_derived(PLACE_INDEX_KEY) is not None
    with snapnav.PathMap.open(file) as path:
        fresh = PlaceIndex.build(path.views(), CFG)
        loaded = Navigator(world.camera, cfg).place_index(path)
        query = world.view(1.03, 0.05, 0.0)
        np.testing.assert_allclose(loaded.scores(query), fresh.scores(query))
        other = NavigatorConfig(localization="index", place_index=PlaceIndexConfig(branching=4))
        rebuilt = Navigator(world.camera, other).place_index(path)  # another vocabulary: rebuilt
        assert rebuilt.config.branching == 4
