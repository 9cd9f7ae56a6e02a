"""Synthetic inputs for tests: scripted homing results and views, and a world of 3D points.

Two halves:

* **Scripted** — :func:`homing_ok`, :func:`homing_fail`, :func:`tiny_view`, :func:`scripted_path`:
  hand-made values that drive the supervisor through chosen transitions.
* **World** — :class:`PointWorld`, :class:`Unicycle`: random 3D points in a corridor seen through
  a camera model; a View is made by projecting the visible points (no rendering), with a fixed
  random 32-byte descriptor per point so that the real matcher works, and depth from the geometry.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from snapnav import FailureReason, HomingResult, View, kinect_camera
from snapnav.path import MapMetadata, Path

FloatArray = NDArray[np.float64]

# -- scripted inputs ---------------------------------------------------------------------------


def homing_ok(magnitude: float, twist: Sequence[float] | None = None) -> HomingResult:
    """A successful homing result with the given magnitude (twist default: straight ahead)."""
    t = np.array(twist if twist is not None else (magnitude, 0, 0, 0, 0, 0), dtype=np.float64)
    return HomingResult(
        ok=True,
        twist_camera=np.zeros(6),
        twist_robot=t,
        magnitude=float(magnitude),
        n_matches=50,
        n_inliers=40,
        current_uv=np.zeros((0, 2)),
        target_uv=np.zeros((0, 2)),
        fallback_fraction=0.0,
    )


def homing_fail(reason: FailureReason = FailureReason.TOO_FEW_MATCHES) -> HomingResult:
    """A failed homing result (magnitude +∞)."""
    return HomingResult.failure(reason)


def tiny_view(n: int = 30, stamp: float | None = None, seed: int = 0) -> View:
    """A view of ``n`` random keypoints with random 32-byte descriptors."""
    rng = np.random.default_rng(seed)
    return View(
        uv=rng.uniform(0, 600, (n, 2)),
        size=np.full(n, 7.0, np.float32),
        angle=np.zeros(n, np.float32),
        response=np.ones(n, np.float32),
        octave=np.zeros(n, np.int32),
        descriptors=rng.integers(0, 256, (n, 32), dtype=np.uint8),
        depth_m=np.full(n, 2.0),
        depth_valid=np.ones(n, bool),
        feature_type="orb",
        image_width=640,
        image_height=480,
        stamp=stamp,
    )


def scripted_path(
    n: int,
    dt: float = 0.1,
    command: Sequence[float] = (0.3, 0.0, 0.0, 0.0, 0.0, 0.0),
    variant: str = "dense",
) -> Path:
    """A path of ``n`` tiny views at stamps 0, dt, 2·dt, …, each with ``command``."""
    meta = MapMetadata(camera=kinect_camera(), variant=variant)  # type: ignore[arg-type]
    path = Path(meta)
    for i in range(n):
        path.append(tiny_view(seed=i), i * dt, command)
    return path
