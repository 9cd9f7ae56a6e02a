"""The snapshot's planar pose from its 3-D points across a large heading difference.

The interaction matrix (thesis eq. 4.1) is a first-order model: across the 20–25° a boat crabs
into a cross wind it underestimates the heading difference by 4–5° and, since at one depth a
sideways offset and a turn move the image alike, the offset by half
(``bench/boat_observability.py``: 1 m beside the path and turned 20–24°, lateral error 0.65 m
with the simulator's *true* depth). Where the snapshot's points have depth, the pose is what a
perspective-n-point solve gives, with no linearisation in the rotation:

- the snapshot's inliers as 3-D points in its robot frame,
  P*ᵢ = A_RC·Zᵢ*·K⁻¹·(u*ᵢ, v*ᵢ, 1)ᵀ + r_RC (a point without depth at ``FAR_M``);
- the snapshot at (x, y, θ) in the robot frame moves them to Pᵢ = R_z(θ)·P*ᵢ + (x, y, 0)ᵀ,
  which the camera sees at π(A_RCᵀ·(Pᵢ − r_RC));
- minimise Σ ρ(‖π(…) − pᵢ‖) over (x, y, θ) by Gauss–Newton, Huber's ρ (IRLS, ``huber_px``),
  from the first-order estimate.

The result is kept only when it lowers the robust reprojection cost of the first-order pose,
every point stays in front of the camera and the step is bounded (``max_step_m``,
``max_step_rad``); else the first-order pose stands (None).

It is as good as the depths: with the simulator's true depth the placed boat's lateral error at
20–24° falls from 0.65 to 0.09 m (heading 4.7° → 0.6°); with depths triangulated along the taught
path (:mod:`snapnav.core.taught_depth`) it rises from 0.43 to 0.62 m, so
``HomingConfig.refine_pose`` is off by default (``docs/boat.md``). The essential matrix, which
needs no depth, does not help either: for a camera of 57° the yaw and the sideways translation
are nearly ambiguous (0.3 px of noise turned a 23° rotation into 20.5°).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from snapnav.core.camera import CameraModel

FloatArray = NDArray[np.float64]

#: depth given to a snapshot point without a finite depth (a direction: it measures rotation)
FAR_M = 1.0e4


def snapshot_points(cam: CameraModel, uv_star: FloatArray, depth_m: FloatArray) -> FloatArray:
    """The snapshot's pixels (N×2) at ``depth_m`` (N,) as points in its robot frame (N×3); a
    depth that is not finite and positive is ``FAR_M``."""
    z = np.where(np.isfinite(depth_m) & (depth_m > 0.0), depth_m, FAR_M)
    A = np.asarray(cam.A_RC, dtype=np.float64)
    out: FloatArray = cam.back_project(uv_star, z) @ A.T + np.asarray(cam.r_RC, dtype=np.float64)
    return out


def reproject(
    cam: CameraModel, points_r: FloatArray, pose: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Pixels (N×2) and camera depths (N,) of snapshot points (its robot frame, N×3) for the
    snapshot at ``pose`` = (x, y, θ) in the current robot frame.

    >>> from snapnav.core.camera import kinect_camera
    >>> cam = kinect_camera()
    >>> P = snapshot_points(cam, np.array([[cam.cx, cam.cy]]), np.array([4.0]))
    >>> uv, z = reproject(cam, P, np.array([0.0, 0.0, 0.0]))
    >>> np.allclose(uv, [[cam.cx, cam.cy]]), round(float(z[0]), 6)
    (True, 4.0)
    """
    c, s = math.cos(float(pose[2])), math.sin(float(pose[2]))
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    moved = points_r @ R.T + np.array([float(pose[0]), float(pose[1]), 0.0])
    A = np.asarray(cam.A_RC, dtype=np.float64)
    r = np.asarray(cam.r_RC, dtype=np.float64)
    pc = (moved - r) @ A  # A_RCᵀ·(P − r), row-wise
    with np.errstate(divide="ignore", invalid="ignore"):  # behind the camera: checked by callers
        uv = cam.project(pc)
    return uv, pc[:, 2]


def _robust_cost(res: FloatArray, huber_px: float) -> float:
    e = np.sqrt(np.sum(res * res, axis=1))
    quad = e <= huber_px
    return float(np.sum(np.where(quad, 0.5 * e * e, huber_px * (e - 0.5 * huber_px))))


def refine_planar_pose(
    cam: CameraModel,
    uv: FloatArray,
    uv_star: FloatArray,
    depth_star_m: FloatArray,
    pose0: FloatArray,
    *,
    huber_px: float = 2.0,
    iterations: int = 10,
    max_step_m: float = 2.0,
    max_step_rad: float = 0.35,
    min_depth_m: float = 0.05,
) -> FloatArray | None:
    """The snapshot pose (x, y, θ) in the robot frame that reprojects the snapshot's inliers
    (``uv_star`` at ``depth_star_m``) onto the current ``uv`` (module docstring), started from
    ``pose0``; None when it does not improve on ``pose0`` or is not trustworthy.

    >>> from snapnav.core.camera import kinect_camera
    >>> cam = kinect_camera()
    >>> rng = np.random.default_rng(0)
    >>> P = np.c_[rng.uniform(3, 12, 60), rng.uniform(-4, 4, 60), rng.uniform(-0.5, 1.5, 60)]
    >>> truth = np.array([0.3, -1.0, 0.4])       # 1 m to the right, turned 23°
    >>> uv_star, z_star = reproject(cam, P, np.zeros(3))
    >>> uv, _ = reproject(cam, P, truth)
    >>> seen = (z_star > 0) & np.all(np.isfinite(uv), axis=1)
    >>> start = np.array([0.2, -0.5, 0.33])     # a first-order estimate
    >>> pose = refine_planar_pose(cam, uv[seen], uv_star[seen], z_star[seen], start)
    >>> np.round(pose, 4)
    array([ 0.3, -1. ,  0.4])
    """
    uv = np.asarray(uv, dtype=np.float64)
    if uv.shape[0] < 3:
        return None
    P = snapshot_points(cam, np.asarray(uv_star, dtype=np.float64), np.asarray(depth_star_m, float))
    x0 = np.asarray(pose0, dtype=np.float64).reshape(3)
    if not np.all(np.isfinite(x0)):
        return None

    def residual(x: FloatArray) -> tuple[FloatArray, FloatArray]:
        proj, z = reproject(cam, P, x)
        return proj - uv, z

    r0, z0 = residual(x0)
    if not (np.all(z0 > min_depth_m) and np.all(np.isfinite(r0))):
        return None
    cost0 = _robust_cost(r0, huber_px)
    x, r = x0.copy(), r0
    steps = np.array([1e-4, 1e-4, 1e-5])
    for _ in range(iterations):
        J = np.empty((r.size, 3))
        for k in range(3):
            d = np.zeros(3)
            d[k] = steps[k]
            rp, _ = residual(x + d)
            rm, _ = residual(x - d)
            J[:, k] = ((rp - rm) / (2.0 * steps[k])).reshape(-1)
        e = np.sqrt(np.sum(r * r, axis=1))
        w = np.where(e <= huber_px, 1.0, huber_px / np.maximum(e, 1e-12))
        W = np.repeat(w, 2)
        H = J.T @ (J * W[:, None])
        g = J.T @ (W * r.reshape(-1))
        try:
            dx = -np.linalg.solve(H + 1e-9 * np.eye(3), g)
        except np.linalg.LinAlgError:
            return None
        if not np.all(np.isfinite(dx)):
            return None
        x = x + dx
        r, _ = residual(x)
        if not np.all(np.isfinite(r)):
            return None
        if float(np.max(np.abs(dx[:2]))) < 1e-5 and abs(float(dx[2])) < 1e-6:
            break
    _, z = residual(x)
    moved = x - x0
    if (
        not np.all(z > min_depth_m)
        or float(np.hypot(moved[0], moved[1])) > max_step_m
        or abs(float(moved[2])) > max_step_rad
        or _robust_cost(r, huber_px) >= cost0
    ):
        return None
    return x
