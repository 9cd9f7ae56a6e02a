"""Localization through the place-index shortlist agrees with exhaustive homing."""

from __future__ import annotations

import numpy as np
import pytest

import snapnav
from snapnav.core.localize.place_index import PlaceIndex
from snapnav.core.navigator import Navigator, NavigatorConfig
from snapnav.core.path import MapMetadata, TaughtPath
from snapnav.errors import ConfigError
from synthetic_world import PointWorld


@pytest.fixture(scope="module")
def long_path() -> tuple[PointWorld, TaughtPath]:
    # A 30 m corridor is mostly beyond a Kinect's 4 m: give the camera long-range depth so that
    # the magnitude curve measures the index, not the constant-depth fallback.
    camera = snapnav.kinect_camera().with_(depth=snapnav.DepthModel(0.5, 40.0, 3.0))
    world = PointWorld(
        camera=camera, length_m=32.0, half_width_m=1.0, points_per_m2=12.0, noise_px=0.2, seed=3
    )
    path = TaughtPath(MapMetadata(camera=world.camera, feature_type="synthetic"))
    for i in range(300):  # a straight 30 m corridor, a node every 10 cm, driven at 1 m/s
        x = -2.0 + 0.1 * i
        path.append(world.view(x, 0.0, 0.0, stamp=0.1 * i), 0.1 * i, (1.0, 0, 0, 0, 0, 0))
    return world, path


def _nav(world: PointWorld, mode: str) -> Navigator:
    return Navigator(world.camera, NavigatorConfig(variant="dense", localization=mode))  # type: ignore[arg-type]


def test_index_localization_matches_exhaustive(long_path: tuple[PointWorld, TaughtPath]) -> None:
    world, path = long_path
    exhaustive, indexed = _nav(world, "exhaustive"), _nav(world, "auto")
    rng = np.random.default_rng(0)
    agree = 0
    for k, node in enumerate(rng.choice(np.arange(10, 290), 12, replace=False)):
        x = -2.0 + 0.1 * node + 0.03
        y, th = rng.uniform(-0.1, 0.1), rng.uniform(-0.05, 0.05)
        query = world.view(x, y, th, stamp=100.0 + k)
        ref = exhaustive.localize(query, path)
        fast = indexed.localize(query, path)
        assert ref.ok
        assert fast.ok
        assert abs(int(ref.best.index) - node) <= 2  # type: ignore[union-attr]
        agree += int(ref.best.index == fast.best.index)  # type: ignore[union-attr]
        # the indexed curve homed against only a shortlist: most of it is +inf
        assert np.isinf(fast.raw).sum() > 200
        assert np.isfinite(ref.raw).sum() > 50
    assert agree == 12


def test_place_index_built_once_and_config_checked(
    long_path: tuple[PointWorld, TaughtPath],
) -> None:
    world, path = long_path
    nav = _nav(world, "index")
    first = nav.place_index(path)
    assert nav.place_index() is first
    assert first.n_nodes == len(path)
    with pytest.raises(ConfigError):
        NavigatorConfig(localization="fast")  # type: ignore[arg-type]
    with pytest.raises(ConfigError):
        NavigatorConfig(exhaustive_max_nodes=-1)


def test_public_names_reexported() -> None:
    assert PlaceIndex is not None
    assert snapnav.NavigatorConfig().localization == "auto"


def test_index_walks_from_a_coarse_peak_to_the_homing_minimum(
    long_path: tuple[PointWorld, TaughtPath],
) -> None:
    """Even a one-node shortlist with no widening ends at exhaustive homing's best node: the
    evaluated stretch grows around the best node until it lies well inside."""
    from snapnav.core.localize.place_index import PlaceIndexConfig

    world, path = long_path
    coarse = Navigator(
        world.camera,
        NavigatorConfig(
            localization="index", place_index=PlaceIndexConfig(shortlist=1, neighbourhood=0)
        ),
    )
    exhaustive = _nav(world, "exhaustive")
    for k, node in enumerate((40, 155, 260)):
        query = world.view(-2.0 + 0.1 * node + 0.04, 0.05, 0.02, stamp=200.0 + k)
        fast, ref = coarse.localize(query, path), exhaustive.localize(query, path)
        assert fast.best is not None
        assert ref.best is not None
        assert fast.best.index == ref.best.index
        assert np.isfinite(fast.raw).sum() < 60  # it homed to a stretch, not the whole map
