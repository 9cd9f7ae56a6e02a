"""The taught path ahead of a node, dead-reckoned from the recorded commands."""

from __future__ import annotations

import math

import numpy as np
import pytest

from snapnav.core.path_ahead import dead_reckoned_poses, path_ahead


def _arc_path(n: int = 60, v: float = 0.3, w: float = 0.3, dt: float = 0.1):
    stamps = np.arange(n) * dt
    commands = np.tile([v, 0, 0, 0, 0, w], (n, 1))
    return dead_reckoned_poses(stamps, commands)


def test_a_constant_turn_is_a_circle() -> None:
    poses = _arc_path()  # radius 1 m, 3 cm per node
    r = 1.0
    np.testing.assert_allclose(
        poses[:, 0], r * np.sin(poses[:, 2]), atol=1e-3
    )  # midpoint integration: 4e-5 per step of 0.03 rad
    np.testing.assert_allclose(
        poses[:, 1], r * (1 - np.cos(poses[:, 2])), atol=1e-3
    )  # midpoint integration: 4e-5 per step of 0.03 rad


def test_path_ahead_is_in_the_nodes_frame_and_thinned() -> None:
    poses = _arc_path()
    ahead = path_ahead(poses, 20, 1.0, step_m=0.1)
    assert ahead is not None
    np.testing.assert_allclose(ahead[0], [0.0, 0.0])
    steps = np.hypot(*np.diff(ahead, axis=0).T)
    assert np.all(steps >= 0.1 - 1e-9)
    # the same arc from any node: a left turn of radius 1 in the node's frame
    phi = np.arctan2(ahead[:, 0], 1.0 - ahead[:, 1])
    np.testing.assert_allclose(
        ahead[:, 0], np.sin(phi), atol=1e-3
    )  # midpoint integration: 4e-5 per step of 0.03 rad
    assert float(np.hypot(*ahead[-1])) == pytest.approx(2 * math.sin(0.5 * 1.0 / 1.0), abs=0.1)


def test_no_path_ahead_at_the_end_or_standing() -> None:
    poses = _arc_path()
    assert path_ahead(poses, 59, 1.0) is None
    assert path_ahead(poses, 70, 1.0) is None
    standing = dead_reckoned_poses(np.arange(5.0), np.zeros((5, 6)))
    assert path_ahead(standing, 0, 1.0) is None
