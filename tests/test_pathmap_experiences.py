"""Experiences in a map: the same path seen under other conditions (format version 2 on)."""

from __future__ import annotations

import shutil
import sqlite3
from pathlib import Path as FilePath

import numpy as np
import pytest

from snapnav.core.path import TaughtPath
from snapnav.errors import InputError, MapWriteError
from snapnav.io.pathmap import FORMAT_VERSION, PathMap
from test_pathmap import assert_views_match, make_view, metadata

V1 = FilePath(__file__).parent / "data" / "map_v1.snapmap"


def test_a_version_1_map_opens_and_gains_experiences_without_losing_a_node(
    tmp_path: FilePath,
) -> None:
    file = tmp_path / "v1.snapmap"
    shutil.copyfile(V1, file)
    with PathMap.open(file) as m:
        assert m.format_version == 1
        assert m.experience_names() == []
        assert m.experiences(0) == {}
        before = [m.node(i) for i in range(len(m))]
    rng = np.random.default_rng(0)
    dusk = make_view(rng, 30, stamp=5.0)
    with PathMap.resume(file) as m:
        m.add_experience("dusk", 2, dusk, offset=(0.05, -0.02, 0.01))
        assert m.format_version == FORMAT_VERSION == 3
    with PathMap.open(file) as m:  # the migration is on disk, the header agrees with the meta
        assert m.format_version == 3
        assert m.experience_names() == ["dusk"]
        assert list(m.experiences(2)) == ["dusk"]
        assert_views_match(dusk, m.experiences(2)["dusk"].view)
        assert m.experiences(2)["dusk"].offset == (0.05, -0.02, 0.01)
        assert m.experiences(1) == {}
        for i, node in enumerate(before):
            again = m.node(i)
            assert again.stamp == node.stamp
            np.testing.assert_array_equal(again.view.descriptors, node.view.descriptors)
            np.testing.assert_array_equal(again.command_twist, node.command_twist)
            assert (again.thumbnail is None) == (node.thumbnail is None)
    conn = sqlite3.connect(file)
    assert conn.execute("PRAGMA user_version").fetchone()[0] == 3
    assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    conn.close()


def test_experiences_replace_per_node_and_survive_save_and_to_path(tmp_path: FilePath) -> None:
    rng = np.random.default_rng(1)
    views = [make_view(rng, 20) for _ in range(4)]
    file = tmp_path / "m.snapmap"
    with PathMap.create(file, metadata()) as m:
        for i, v in enumerate(views):
            m.append(v, float(i))
        first, second = make_view(rng, 10), make_view(rng, 12)
        m.add_experience("snow", 1, first)
        m.add_experience("snow", 1, second)  # a later view of the same node replaces it
        m.add_experience("dusk", 1, make_view(rng, 5))
        m.add_experience("dusk", 3, make_view(rng, 6))
    with PathMap.open(file) as m:
        assert m.experience_names() == ["dusk", "snow"]
        got = m.experiences(1)
        assert sorted(got) == ["dusk", "snow"]
        assert_views_match(second, got["snow"].view)
        path = m.to_path()
    assert path.experience_names() == ["dusk", "snow"]
    assert sorted(path.experiences(1)) == ["dusk", "snow"]
    assert list(path.experiences(3)) == ["dusk"]
    PathMap.save(path, tmp_path / "copy.snapmap")
    with PathMap.open(tmp_path / "copy.snapmap") as c:
        assert c.experience_names() == ["dusk", "snow"]
        assert_views_match(got["snow"].view, c.experiences(1)["snow"].view)


def test_bad_experience_calls_are_refused_and_change_nothing(tmp_path: FilePath) -> None:
    rng = np.random.default_rng(2)
    file = tmp_path / "m.snapmap"
    with PathMap.create(file, metadata()) as m:
        m.append(make_view(rng, 10), 0.0)
        for name in ("", "x" * 65, "tab\there", 7):
            with pytest.raises(InputError, match="experience name"):
                m.add_experience(name, 0, make_view(rng, 3))  # type: ignore[arg-type]
        with pytest.raises(IndexError):
            m.add_experience("dusk", 5, make_view(rng, 3))
        with pytest.raises(InputError, match="View"):
            m.add_experience("dusk", 0, "not a view")  # type: ignore[arg-type]
        for bad in ((0.0, float("nan"), 0.0), (1.0, 2.0), "xyz"):
            with pytest.raises(InputError, match="offset"):
                m.add_experience("dusk", 0, make_view(rng, 3), offset=bad)
        assert m.experience_names() == []
    before = file.read_bytes()
    with PathMap.open(file) as m, pytest.raises(MapWriteError, match="read-only"):
        m.add_experience("dusk", 0, make_view(rng, 3))
    assert file.read_bytes() == before
    path = TaughtPath(metadata())
    path.append(make_view(rng, 4), 0.0)
    with pytest.raises(InputError):
        path.add_experience("", 0, make_view(rng, 3))
    with pytest.raises(IndexError):
        path.experiences(3)
