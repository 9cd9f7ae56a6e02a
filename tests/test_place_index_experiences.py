"""Experience views rank their nodes in the place index's shortlist (a season the taught views
no longer match): closed on ground truth of a synthetic corridor."""

from __future__ import annotations

import numpy as np
import pytest

import snapnav
from snapnav.core.localize.place_index import PlaceIndex, PlaceIndexConfig
from snapnav.core.navigator import Navigator, NavigatorConfig
from snapnav.core.path import MapMetadata, TaughtPath
from snapnav.errors import InputError
from synthetic_world import PointWorld, tiny_view

N = 260


def _worlds() -> tuple[PointWorld, PointWorld]:
    camera = snapnav.kinect_camera().with_(depth=snapnav.DepthModel(0.5, 40.0, 3.0))
    kw = {"camera": camera, "length_m": 28.0, "half_width_m": 1.0, "points_per_m2": 12.0,
          "noise_px": 0.2, "seed": 5}  # fmt: skip
    taught, season = PointWorld(**kw), PointWorld(**kw)  # type: ignore[arg-type]
    # the same points, every one looking different: no taught descriptor matches any more
    season.descriptors = np.random.default_rng(99).integers(
        0, 256, season.descriptors.shape, dtype=np.uint8
    )
    return taught, season


@pytest.fixture(scope="module")
def corridor() -> tuple[PointWorld, PointWorld, TaughtPath]:
    taught, season = _worlds()
    path = TaughtPath(MapMetadata(camera=taught.camera, feature_type="synthetic"))
    for i in range(N):  # a straight corridor, a node every 10 cm
        x = -2.0 + 0.1 * i
        path.append(taught.view(x, 0.0, 0.0, stamp=0.1 * i), 0.1 * i, (0.3, 0, 0, 0, 0, 0))
    return taught, season, path


def _localize(path: TaughtPath, season: PointWorld, with_experience: bool) -> list[int]:
    """Node errors of season queries localized while repeating ``path`` (shortlist only: no
    second look, so the ranking alone decides which places are verified)."""
    cfg = NavigatorConfig(variant="dense", place_index=PlaceIndexConfig(second_look=0))
    nav = Navigator(season.camera, cfg)
    nav.start_repeat(path)
    assert nav.place_index().has_experiences is with_experience
    rng = np.random.default_rng(2)
    errors = []
    for k, node in enumerate(rng.choice(np.arange(15, N - 15), 8, replace=False)):
        query = season.view(-2.0 + 0.1 * node + 0.04, rng.uniform(-0.05, 0.05), 0.0, 50.0 + k)
        res = nav.localize(query)
        errors.append(abs(res.best.index - int(node)) if res.ok and res.best else 10**6)
    return errors


def test_experience_views_rank_their_nodes(
    corridor: tuple[PointWorld, PointWorld, TaughtPath],
) -> None:
    _, season, taught_only = corridor
    path = TaughtPath(MapMetadata(camera=season.camera, feature_type="synthetic"))
    for i in range(N):
        node = taught_only.node(i)
        path.append(node.view, node.stamp, node.command_twist)
        # recorded by a repeat in the season, 2 cm beside the node
        path.add_experience("season", i, season.view(-2.0 + 0.1 * i, 0.02, 0.0, 30.0 + i))
    without = _localize(taught_only, season, with_experience=False)
    with_exp = _localize(path, season, with_experience=True)
    assert sum(e <= 2 for e in without) <= 2  # the taught views alone do not find the place
    assert all(e <= 2 for e in with_exp)


def test_bad_experience_views_are_refused() -> None:
    views = [tiny_view(seed=i) for i in range(20)]
    index = PlaceIndex.build(views, PlaceIndexConfig(branching=8, depth=2))
    with pytest.raises(InputError):
        index.attach_experiences([tiny_view(seed=40)], [0, 1])
    with pytest.raises(InputError):
        index.attach_experiences([tiny_view(seed=40)], [20])
    index.attach_experiences([tiny_view(n=0, seed=41)], [3])  # a view without features: none
    assert not index.has_experiences
    index.attach_experiences([tiny_view(seed=42)], [3])
    assert index.has_experiences
    assert int(index.shortlist(tiny_view(seed=42)).nodes[0]) == 3
    index.attach_experiences([], [])
    assert not index.has_experiences


def test_a_map_stores_its_experiences_index_and_reads_it_back_while_current(
    corridor: tuple[PointWorld, PointWorld, TaughtPath], tmp_path, monkeypatch
) -> None:
    """Reading and indexing every experience view took 23 s before the first localization on
    a 10,000-node map. A writable map stores the experiences' index once; a map opened later
    reads it back instead (the same shortlists), and ignores it once the experiences change or
    it is damaged."""
    from snapnav.core.experiences import Experiences
    from snapnav.core.navigator import EXPERIENCE_INDEX_KEY

    _, season, taught_only = corridor
    file = tmp_path / "corridor.snapmap"
    with snapnav.PathMap.create(file, taught_only.metadata) as m:
        for i in range(N):
            node = taught_only.node(i)
            m.append(node.view, node.stamp, node.command_twist)
        for i in range(N):
            m.add_experience("season", i, season.view(-2.0 + 0.1 * i, 0.02, 0.0, 30.0 + i))
    query = season.view(-2.0 + 0.1 * 120 + 0.04, 0.01, 0.0, 77.0)

    def shortlist(path: object) -> tuple[bool, list[int]]:
        nav = Navigator(season.camera, NavigatorConfig(variant="dense"))
        nav.start_repeat(path)  # type: ignore[arg-type]
        index = nav.place_index()
        return index.has_experiences, index.shortlist(query).nodes.tolist()

    with snapnav.PathMap.resume(file) as m:
        assert m.read_derived(EXPERIENCE_INDEX_KEY) is None
        made = shortlist(m)  # made from the views, and stored
        assert m.read_derived(EXPERIENCE_INDEX_KEY) is not None
    assert made[0]
    assert abs(made[1][0] - 120) <= 2

    calls: list[int] = []
    real = Experiences.all_views

    def counting(self: Experiences, n: int) -> object:
        calls.append(n)
        return real(self, n)

    monkeypatch.setattr(Experiences, "all_views", counting)
    with snapnav.PathMap.open(file) as m:
        assert shortlist(m) == made  # read back: no view read
    assert calls == []

    with snapnav.PathMap.resume(file) as m:  # one more experience view: the stored one is stale
        m.add_experience("dusk", 5, season.view(-1.5, 0.0, 0.0, 99.0))
    with snapnav.PathMap.open(file) as m:
        assert shortlist(m)[0]
    assert len(calls) == 1

    with snapnav.PathMap.resume(file) as m:  # damaged behind a valid stamp: made afresh
        stored = m.read_derived(EXPERIENCE_INDEX_KEY)
        assert stored is not None
        stamp = stored[: stored.index(b"\0") + 1]
        m.store_derived(EXPERIENCE_INDEX_KEY, stamp + b"not an index")
    with snapnav.PathMap.open(file) as m:
        assert shortlist(m)[0]
    assert len(calls) == 2
