"""Depth images by ray casting a floor and boxes, for the obstacle stage's tests.

Everything is in the robot frame R at the moment of the image (x forward, y left, z up, floor at
z = 0): a box is its centre (x, y) in R, its half sizes (hx, hy) and its height, standing on the
floor and axis-aligned with R. Depth is the camera Z of the first hit; pixels whose hit is out of
the camera's depth range get NaN, like the simulator's sensor model.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from snapnav.core.camera import CameraModel

FloatArray = NDArray[np.float64]
Box = tuple[float, float, float, float, float]  # x, y, hx, hy, height


def render_depth(
    camera: CameraModel, boxes: Sequence[Box] = (), floor: bool = True, far_m: float = 40.0
) -> NDArray[np.float32]:
    """The H×W float32 depth image (NaN outside the depth range) of a floor and ``boxes``."""
    vs, us = np.mgrid[0 : camera.height, 0 : camera.width]
    rays_c = np.stack(
        [(us - camera.cx) / camera.fx, (vs - camera.cy) / camera.fy, np.ones(us.shape)], axis=-1
    ).reshape(-1, 3)
    rays = rays_c @ camera.A_RC.T  # per metre of camera depth
    o = camera.r_RC
    t = np.full(rays.shape[0], far_m)
    if floor:
        dz = rays[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            tf = np.where(dz < -1e-12, -o[2] / dz, np.inf)
        t = np.minimum(t, tf)
    for x, y, hx, hy, h in boxes:
        lo = np.array([x - hx, y - hy, 0.0])
        hi = np.array([x + hx, y + hy, h])
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (lo[None, :] - o[None, :]) / rays
            t2 = (hi[None, :] - o[None, :]) / rays
        tmin = np.nanmax(np.minimum(t1, t2), axis=1)
        tmax = np.nanmin(np.maximum(t1, t2), axis=1)
        hit = (tmax >= tmin) & (tmax > 0)
        t = np.where(hit & (tmin > 0), np.minimum(t, tmin), t)
    depth = t.reshape(camera.height, camera.width)
    valid = camera.depth.valid(depth)
    return np.where(valid, depth, np.nan).astype(np.float32)


def person(distance_m: float, lateral_m: float = 0.0, camera_x_m: float = 0.1) -> Box:
    """A person-sized box (0.5 m wide, 0.3 m deep, 1.7 m tall) whose near face is
    ``distance_m`` ahead of the point ``camera_x_m`` metres ahead of the robot origin."""
    return (camera_x_m + distance_m + 0.15, lateral_m, 0.15, 0.25, 1.7)


def noisy(depth: NDArray[np.float32], sigma_m: float, seed: int = 0) -> NDArray[np.float32]:
    """Kinect-like noise σ(Z) = 1 mm + sigma_m·Z² (NaN stays NaN)."""
    rng = np.random.default_rng(seed)
    z = depth.astype(np.float64)
    out = z + rng.standard_normal(z.shape) * (1e-3 + sigma_m * z * z)
    return out.astype(np.float32)


def holes(depth: NDArray[np.float32], fraction: float, seed: int = 0) -> NDArray[np.float32]:
    """The image with a random ``fraction`` of its pixels set to NaN."""
    rng = np.random.default_rng(seed)
    out = depth.copy()
    out[rng.random(depth.shape) < fraction] = math.nan
    return out
