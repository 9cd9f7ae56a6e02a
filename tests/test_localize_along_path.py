"""The node within a place: where the homings' forward components cross zero
(``along_path_node``), against the single smallest magnitude, on ground truth."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray

import snapnav
from snapnav.core.localize import LocalizationConfig, localize_places
from snapnav.core.localize.curve import along_path_node
from snapnav.core.navigator import Navigator, NavigatorConfig
from snapnav.core.path import MapMetadata, TaughtPath
from snapnav.core.supervisor import Supervisor
from snapnav.core.supervisor.config import DenseConfig, SupervisorConfig, align_nodes
from snapnav.errors import ConfigError, InputError
from synthetic_world import PointWorld

STEP_M = 0.035  # a dense path taught at 30 Hz and about 1 m/s


def test_the_crossing_of_noisy_forward_components_is_the_frame() -> None:
    rng = np.random.default_rng(0)
    errors = []
    for _ in range(200):
        true = rng.uniform(20.0, 40.0)
        i = np.arange(60)
        forward = 0.3 * STEP_M * (i - true) + rng.normal(0.0, 0.01, 60)
        forward[rng.choice(60, 4, replace=False)] = rng.uniform(-1.0, 1.0, 4)  # wild homings
        node = along_path_node(forward, round(true) + int(rng.integers(-3, 4)), 8)
        assert node is not None
        errors.append(abs(node - true))
    assert np.percentile(errors, 95) <= 1.0  # the nearest node, or the one next to it


def test_no_line_no_alignment() -> None:
    assert along_path_node([0.3, 0.1, -0.1, -0.3], 1, 3) is None  # slope not positive
    assert along_path_node([np.nan, 0.1, np.nan, 0.2, np.nan], 2, 2) is None  # 2 homed
    assert along_path_node([0.0, 0.0, 0.0], 1, 1) is None  # flat
    usable = np.array([True, False, True, True, True])
    node = along_path_node([-0.2, -0.01, 0.0, 0.1, 0.2], 2, 2, usable)
    assert node == 2  # the nearest usable node: node 1 failed its homing


def test_localize_places_aligns_only_with_forward_components() -> None:
    mags = np.array([0.9, 0.8, 0.2, 0.5, 0.6, 0.5, 0.4, 0.5, 0.8, 0.9])
    scores = 0.3 - 0.02 * np.abs(np.arange(10) - 4)  # the place: node 4
    forward = 0.1 * (np.arange(10) - 5.2)  # the frame: between nodes 5 and 6
    cfg = LocalizationConfig(median_window=1, refine_radius=3, align_radius=4)
    off = LocalizationConfig(median_window=1, refine_radius=3, align_radius=0)
    for config, fwd, want in ((cfg, None, 2), (cfg, forward, 5), (off, forward, 2)):
        best = localize_places(mags, scores, config, forward=fwd).best
        assert best is not None
        assert best.index == want
    with pytest.raises(InputError, match="forward"):
        localize_places(mags, scores, cfg, forward=forward[:-1])
    with pytest.raises(ConfigError, match="align_radius"):
        LocalizationConfig(align_radius=-1)


def _path(n: int, spacing_m: float, speed: float = 0.35) -> TaughtPath:
    camera = snapnav.kinect_camera()
    world = PointWorld(camera=camera, length_m=4.0, half_width_m=1.0, points_per_m2=3.0, seed=1)
    path = TaughtPath(MapMetadata(camera=camera, feature_type="synthetic"))
    dt = spacing_m / speed if speed > 0 else 0.1
    for i in range(n):
        path.append(world.view(0.0, 0.0, 0.0, stamp=dt * i), dt * i, (speed, 0, 0, 0, 0, 0))
    return path


def test_the_stretch_that_aligns_is_metres_of_a_dense_path() -> None:
    assert align_nodes(0.3, 0.035) == 8
    assert align_nodes(0.3, 0.2) == 0  # one node a side: no line
    assert align_nodes(0.3, 0.0) == 0  # no recorded speed: the spacing is unknown
    assert align_nodes(0.3, 0.2, at_least=3) == 3  # the configured radius is a minimum
    dense, sparse = Supervisor("dense"), Supervisor("sparse")
    assert dense.localization_config_for(_path(30, 0.035)).align_radius == 8
    assert dense.localization_config_for(_path(30, 1.5)).align_radius == 0  # photos metres apart
    assert dense.localization_config_for(_path(30, 0.035, speed=0.0)).align_radius == 0
    assert sparse.localization_config_for(_path(30, 0.035)).align_radius == 0
    off = Supervisor("dense", SupervisorConfig(dense=DenseConfig(align_m=0.0)))
    assert off.localization_config_for(_path(30, 0.035)).align_radius == 0
    with pytest.raises(ConfigError, match="align_m"):
        DenseConfig(align_m=-0.1)
    with pytest.raises(ConfigError, match="align"):
        DenseConfig(align="maybe")  # type: ignore[arg-type]
    # "off" keeps the magnitude's minimum whatever the radius configured
    none = Supervisor("dense", SupervisorConfig(dense=DenseConfig(align="off")))
    assert none.localization_config_for(_path(30, 0.035)).align_radius == 0


def test_a_boat_keeps_the_magnitudes_minimum_a_ground_robot_aligns() -> None:
    """On open water the along-track translation is barely observed (features beyond the
    depth range): the navigator resolves ``dense.align = "auto"`` off for a boat, on for a
    ground robot (a supervisor alone reads it as on)."""
    cam = snapnav.kinect_camera()
    for robot, align, radius in (("boat", "off", 0), ("diff_drive", "on", 8)):
        nav = Navigator(cam, NavigatorConfig(variant="dense", robot=robot))
        assert nav.supervisor.config.dense.align == align
        assert nav.supervisor.localization_config_for(_path(30, 0.035)).align_radius == radius
    assert Supervisor("dense").localization_config_for(_path(30, 0.035)).align_radius == 8


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.one_of(st.floats(-1e6, 1e6), st.just(math.nan)), min_size=1, max_size=40),
    st.integers(0, 45),
    st.integers(0, 12),
)
def test_along_path_node_is_a_homed_node_near_the_centre_or_none(
    forward: list[float], centre: int, radius: int
) -> None:
    node = along_path_node(forward, centre, radius)
    if node is not None:
        assert abs(node - centre) <= radius
        assert 0 <= node < len(forward)
        assert math.isfinite(forward[node])


def _noisy_corridor() -> tuple[PointWorld, TaughtPath]:
    camera = snapnav.kinect_camera().with_(depth=snapnav.DepthModel(0.5, 40.0, 3.0))
    # few points, 2.5 px of noise: each homing is poor, as under another light
    world = PointWorld(camera=camera, length_m=12.0, half_width_m=1.0, points_per_m2=3.0,
                       noise_px=2.5, seed=5)  # fmt: skip
    path = TaughtPath(MapMetadata(camera=camera, feature_type="synthetic"))
    for i in range(int(8.0 / STEP_M)):  # 228 nodes: the place index's shortlist, then homing
        path.append(world.view(-2.0 + STEP_M * i, 0.0, 0.0, stamp=0.1 * i), 0.1 * i,
                    (0.3, 0, 0, 0, 0, 0))  # fmt: skip
    return world, path


def _node_errors(world: PointWorld, path: TaughtPath, align_m: float) -> NDArray[np.float64]:
    cfg = NavigatorConfig(
        variant="dense", supervisor=SupervisorConfig(dense=DenseConfig(align_m=align_m))
    )
    nav = Navigator(world.camera, cfg)
    rng = np.random.default_rng(3)
    errors = []
    for k, node in enumerate(rng.choice(np.arange(15, len(path) - 15), 40, replace=False)):
        u = rng.uniform(0.1, 0.9)  # between node and node + 1
        query = world.view(-2.0 + STEP_M * (node + u), rng.uniform(-0.05, 0.05),
                           rng.uniform(-0.03, 0.03), 50.0 + k)  # fmt: skip
        res = nav.localize(query, path)
        assert res.ok
        assert res.best is not None
        errors.append(abs(res.best.index - (node + u)))
    return np.asarray(errors)


def test_dense_localization_is_within_two_nodes_where_the_magnitude_is_not() -> None:
    world, path = _noisy_corridor()
    aligned = _node_errors(world, path, align_m=0.3)  # the default: 8 nodes either side
    by_magnitude = _node_errors(world, path, align_m=0.0)
    assert np.mean(aligned <= 2.0) >= 0.95
    assert np.mean(aligned) < 0.7
    # the same queries, the node of the smallest magnitude: measured 1.04 nodes off on average
    assert np.mean(by_magnitude) > np.mean(aligned) + 0.3
