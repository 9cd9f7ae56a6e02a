"""Compass / IMU headings in a map (format version 3), and older maps that have none."""

from __future__ import annotations

import dataclasses
import math
import shutil
import sqlite3
from pathlib import Path as FilePath

import numpy as np
import pytest

from snapnav.errors import CorruptMapError
from snapnav.io.pathmap import FORMAT_VERSION, PathMap
from test_pathmap import assert_views_match, make_view, metadata

V2 = FilePath(__file__).parent / "data" / "map_v2.snapmap"


def test_headings_round_trip_through_append_save_and_to_path(tmp_path: FilePath) -> None:
    rng = np.random.default_rng(1)
    headings = [0.5, None, 0.0, -math.pi]
    file = tmp_path / "h.snapmap"
    with PathMap.create(file, metadata()) as m:
        for i, h in enumerate(headings):
            m.append(dataclasses.replace(make_view(rng, 25), heading_rad=h), float(i))
    with PathMap.open(file) as m:
        assert m.format_version == FORMAT_VERSION == 3
        assert [m.view(i).heading_rad for i in range(4)] == headings
        assert [v.heading_rad for v in m.views()] == headings
        path = m.to_path()
    PathMap.save(path, tmp_path / "copy.snapmap")  # the in-memory path keeps the headings
    assert [n.view.heading_rad for n in path] == headings
    with PathMap.open(tmp_path / "copy.snapmap") as m:
        assert [m.view(i).heading_rad for i in range(4)] == headings


def test_a_version_2_map_opens_without_headings_and_gains_them(tmp_path: FilePath) -> None:
    file = tmp_path / "v2.snapmap"
    shutil.copyfile(V2, file)
    with PathMap.open(file) as m:
        assert m.format_version == 2
        before = [m.node(i) for i in range(len(m))]
        assert all(n.view.heading_rad is None for n in before)
        assert m.experience_names() == ["dusk"]
    rng = np.random.default_rng(2)
    with PathMap.resume(file) as m:
        m.append(make_view(rng, 20), 10.0)  # no heading: the file stays version 2
        assert m.format_version == 2
        m.append(dataclasses.replace(make_view(rng, 20), heading_rad=1.25), 11.0)
        assert m.format_version == 3
    with PathMap.open(file) as m:  # migrated on disk: header and metadata agree
        assert m.format_version == 3
        assert [m.view(i).heading_rad for i in range(len(m))] == [None] * 4 + [1.25]
        for old, new in zip(before, (m.node(i) for i in range(3)), strict=True):
            assert_views_match(old.view, new.view)
            np.testing.assert_array_equal(old.command_twist, new.command_twist)
        assert m.experience_names() == ["dusk"]
        assert m.experiences(1)["dusk"].view.heading_rad is None


@pytest.mark.parametrize("value", ["north", float("inf"), b"\x00"])
def test_a_damaged_heading_is_a_corrupt_map(tmp_path: FilePath, value: object) -> None:
    file = tmp_path / "bad.snapmap"
    rng = np.random.default_rng(3)
    with PathMap.create(file, metadata()) as m:
        m.append(dataclasses.replace(make_view(rng, 20), heading_rad=0.3), 0.0)
    conn = sqlite3.connect(file)
    with conn:
        conn.execute("UPDATE headings SET heading = ? WHERE idx = 0", (value,))
    conn.close()
    with PathMap.open(file) as m, pytest.raises(CorruptMapError, match="heading"):
        m.view(0)


def test_a_heading_of_a_node_that_does_not_exist_is_a_corrupt_map(tmp_path: FilePath) -> None:
    file = tmp_path / "orphan.snapmap"
    with PathMap.create(file, metadata()) as m:
        m.append(dataclasses.replace(make_view(np.random.default_rng(4), 20), heading_rad=0.3), 0.0)
    conn = sqlite3.connect(file)
    with conn:
        conn.execute("INSERT INTO headings (idx, heading) VALUES (7, 0.1)")
    conn.close()
    with PathMap.open(file) as m, pytest.raises(CorruptMapError, match="heading of node 7"):
        m.views()
