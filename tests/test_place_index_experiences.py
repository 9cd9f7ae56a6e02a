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
