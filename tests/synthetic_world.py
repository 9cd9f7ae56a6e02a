"""Synthetic inputs for tests: scripted homing results and views, and a world of 3D points.

Two halves:

* **Scripted** — :func:`homing_ok`, :func:`homing_fail`, :func:`tiny_view`, :func:`scripted_path`:
  hand-made values that drive the supervisor through chosen transitions.
* **World** — :class:`PointWorld`, :class:`Unicycle`: random 3D points in a corridor seen through
  a camera model; a View is made by projecting the visible points (no rendering), with a fixed
  random 32-byte descriptor per point so that the real matcher works, and depth from the geometry.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from snapnav import CameraModel, FailureReason, HomingResult, View, kinect_camera
from snapnav.core.path import MapMetadata, TaughtPath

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
) -> TaughtPath:
    """A path of ``n`` tiny views at stamps 0, dt, 2·dt, …, each with ``command``."""
    meta = MapMetadata(camera=kinect_camera(), variant=variant)  # type: ignore[arg-type]
    path = TaughtPath(meta)
    for i in range(n):
        path.append(tiny_view(seed=i), i * dt, command)
    return path


# -- a world of 3D points ----------------------------------------------------------------------


def _rot_z(theta: float) -> FloatArray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass
class PointWorld:
    """Random 3D points on the walls, floor texture and end wall of a corridor, world frame W
    (x along the corridor, y left, z up), each with a fixed random 32-byte descriptor.

    ``view(x, y, theta, stamp)`` projects the points visible from a robot pose through ``camera``
    (with its ``T_robot_camera``): the View's keypoints are the projections (plus Gaussian pixel
    noise ``noise_px``), its descriptors those of the points, its depths the points' camera Z
    where the camera's depth model accepts them (else the fallback constant, ``depth_valid``
    False) — as a Kinect would report.
    """

    camera: CameraModel = field(default_factory=kinect_camera)
    length_m: float = 4.5
    half_width_m: float = 1.0
    height_m: float = 2.5
    points_per_m2: float = 25.0
    noise_px: float = 0.3
    seed: int = 0
    points_W: FloatArray = field(init=False)
    descriptors: NDArray[np.uint8] = field(init=False)

    def __post_init__(self) -> None:
        rng = np.random.default_rng(self.seed)
        L, w, h = self.length_m, self.half_width_m, self.height_m
        x0 = -3.0
        chunks = []
        for side in (-1.0, 1.0):  # the two walls
            n = int(self.points_per_m2 * (L - x0) * h)
            chunks.append(
                np.column_stack(
                    (rng.uniform(x0, L, n), np.full(n, side * w), rng.uniform(0.0, h, n))
                )
            )
        n_end = int(self.points_per_m2 * 2 * w * h)  # the end wall
        chunks.append(
            np.column_stack(
                (np.full(n_end, L), rng.uniform(-w, w, n_end), rng.uniform(0, h, n_end))
            )
        )
        n_floor = int(0.5 * self.points_per_m2 * (L - x0) * 2 * w)
        chunks.append(
            np.column_stack(
                (rng.uniform(x0, L, n_floor), rng.uniform(-w, w, n_floor), np.zeros(n_floor))
            )
        )
        self.points_W = np.vstack(chunks)
        self.descriptors = rng.integers(0, 256, (self.points_W.shape[0], 32), dtype=np.uint8)
        self._rng = np.random.default_rng(self.seed + 1)

    def camera_points(self, x: float, y: float, theta: float) -> FloatArray:
        """All points in the camera frame (N×3) from the robot pose (x, y, θ)."""
        R_WR = _rot_z(theta)
        p_R = (self.points_W - np.array([x, y, 0.0])) @ R_WR  # R_WRᵀ·(p − t), row-wise
        A_RC, r_RC = self.camera.A_RC, self.camera.r_RC
        return np.asarray((p_R - r_RC) @ A_RC, dtype=np.float64)  # A_RCᵀ·(p_R − r_RC)

    def view(self, x: float, y: float, theta: float, stamp: float | None = None) -> View:
        """The View from robot pose (x, y, θ)."""
        cam = self.camera
        P = self.camera_points(x, y, theta)
        front = P[:, 2] > 0.2
        idx = np.flatnonzero(front)
        uv = cam.project(P[idx])
        if self.noise_px > 0:
            uv = uv + self._rng.normal(0.0, self.noise_px, uv.shape)
        inside = cam.in_image(uv)
        idx, uv = idx[inside], uv[inside]
        Z = P[idx, 2]
        valid = cam.depth.valid(Z)
        depth = np.where(valid, Z, cam.depth.fallback_m)
        n = idx.shape[0]
        return View(
            uv=uv,
            size=np.full(n, 7.0, np.float32),
            angle=np.zeros(n, np.float32),
            response=np.ones(n, np.float32),
            octave=np.zeros(n, np.int32),
            descriptors=self.descriptors[idx],
            depth_m=depth,
            depth_valid=valid,
            feature_type="synthetic",
            image_width=cam.width,
            image_height=cam.height,
            stamp=stamp,
        )


@dataclass
class Unicycle:
    """A unicycle robot (pose x, y, θ in the world) integrated exactly under (vx, ωz)."""

    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0

    def move(self, vx: float, wz: float, dt: float) -> None:
        if abs(wz) < 1e-9:
            self.x += vx * dt * math.cos(self.theta)
            self.y += vx * dt * math.sin(self.theta)
        else:
            r = vx / wz
            th1 = self.theta + wz * dt
            self.x += r * (math.sin(th1) - math.sin(self.theta))
            self.y -= r * (math.cos(th1) - math.cos(self.theta))
            self.theta = th1

    @property
    def pose(self) -> tuple[float, float, float]:
        return (self.x, self.y, self.theta)


def distance_to_polyline(px: float, py: float, line: FloatArray) -> tuple[float, float]:
    """(distance, arc length of the closest point) from (px, py) to a polyline (N×2)."""
    a, b = line[:-1], line[1:]
    ab = b - a
    seg = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12)
    t = np.clip(np.einsum("ij,ij->i", np.array([px, py]) - a, ab) / seg, 0.0, 1.0)
    closest = a + t[:, None] * ab
    d = np.hypot(closest[:, 0] - px, closest[:, 1] - py)
    k = int(np.argmin(d))
    arc = float(np.sum(np.sqrt(seg[:k])) + t[k] * math.sqrt(seg[k]))
    return float(d[k]), arc
