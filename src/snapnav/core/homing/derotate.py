"""Rotation compensation for homing across a large heading difference (``docs/homing.md``).

The interaction matrix (thesis eq. 4.1) is first order: a heading difference of 20–25° — a
boat crabbing into a cross wind, a robot started turned — is underestimated, and what is left
of it is explained as a sideways offset (at one depth for most points the two look alike). The
second pass removes the rotation first, exactly, and solves only for what is left:

1. the first solve gives the snapshot's yaw θ̂ in the robot frame;
2. every current point P_C = Z·(x, y, 1) is turned into a camera rotated by θ̂ about the
   robot's z axis, P' = M·P_C with M = A_RCᵀ·R_z(θ̂)ᵀ·A_RC (points at infinity keep their
   direction), and projected again: (u', v', Z');
3. the second solve, on the same inliers, gives the snapshot pose (x₂, y₂, θ₂) relative to
   that turned frame D, whose camera the solve assumes at r_RC although it is at
   R_z(−θ̂)·r_RC in D; so the snapshot in the robot frame is

       (x, y) = R_z(θ̂)·((x₂, y₂) + R_z(−θ̂)·r_RC − r_RC),   θ = θ̂ + θ₂.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from snapnav.core.camera import CameraModel
from snapnav.core.homing.control_law import _jacobian_blocks, motion_basis
from snapnav.errors import InputError

FloatArray = NDArray[np.float64]


def _rz(yaw: float) -> FloatArray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def derotated_points(
    cam: CameraModel, uv: FloatArray, depth_m: FloatArray, yaw_rad: float
) -> tuple[FloatArray, FloatArray]:
    """Pixels (N×2) and depths (N,) of ``uv`` at ``depth_m`` as seen by the camera turned by
    ``yaw_rad`` about the robot's z axis (step 2; +∞ depths stay +∞).

    >>> from snapnav.core.camera import kinect_camera
    >>> cam = kinect_camera()
    >>> uv, z = derotated_points(cam, np.array([[cam.cx, cam.cy]]), np.array([5.0]), 0.1)
    >>> bool(uv[0, 0] > cam.cx), round(float(z[0]), 3)   # the point moves right, turning left
    (True, 4.975)
    """
    A = np.asarray(cam.A_RC, dtype=np.float64)
    M = A.T @ _rz(yaw_rad).T @ A
    rays = np.stack(
        ((uv[:, 0] - cam.cx) / cam.fx, (uv[:, 1] - cam.cy) / cam.fy, np.ones(uv.shape[0])),
        axis=1,
    )
    turned = rays @ M.T
    z = turned[:, 2]
    out = np.stack((cam.fx * turned[:, 0] / z + cam.cx, cam.fy * turned[:, 1] / z + cam.cy), 1)
    return out, np.asarray(depth_m, dtype=np.float64) * z


def composed_pose(cam: CameraModel, yaw_rad: float, pose_in_turned: FloatArray) -> FloatArray:
    """The snapshot pose (x, y, θ) in the robot frame from its pose in the turned frame
    (step 3).

    >>> from snapnav.core.camera import kinect_camera
    >>> composed_pose(kinect_camera((0.0, 0.0, 0.4)), 0.2, np.array([1.0, 0.0, 0.05])).round(3)
    array([0.98 , 0.199, 0.25 ])
    """
    r = np.asarray(cam.r_RC, dtype=np.float64)[:2]
    Rt = _rz(yaw_rad)[:2, :2]
    xy = Rt @ (np.asarray(pose_in_turned[:2], dtype=np.float64) + Rt.T @ r - r)
    return np.array([xy[0], xy[1], yaw_rad + float(pose_in_turned[2])])


def pose_with_known_yaw(
    cam: CameraModel,
    uv: FloatArray,
    uv_star: FloatArray,
    depth_m: FloatArray,
    yaw_rad: float,
    gain: float = 1.0,
) -> FloatArray | None:
    """The snapshot pose (x, y, θ) in the robot frame when its yaw θ is known from outside the
    image — a compass or an IMU heading recorded on both runs, θ = ψ_snapshot − ψ_robot.

    Steps 2 and 3 with θ̂ = θ and no rotation left to solve: the current points ``uv`` (N×2, at
    ``depth_m``, matched to ``uv_star``) are turned by θ, then only the translation is solved,
    λ·(p* − p′) = J_v(p′, Z′)·(vx, vy) (eq. 4.6 with the ωz column of the planar motion
    removed), and (x₂, y₂) = (vx, vy)/λ composed as in step 3 with θ₂ = 0. With the rotation
    known the sideways offset no longer trades against it. None when θ, a point or the solve is
    not finite, or fewer than two points are left; :class:`InputError` for arrays of the wrong
    shape.

    >>> from snapnav.core.camera import kinect_camera
    >>> cam = kinect_camera()
    >>> uv = np.array([[100.0, 200.0], [500.0, 260.0], [320.0, 100.0]])
    >>> pose_with_known_yaw(cam, uv, uv, np.full(3, 4.0), 0.0).round(6).tolist()
    [0.0, 0.0, 0.0]
    """
    if not math.isfinite(yaw_rad) or not (math.isfinite(gain) and gain > 0.0):
        return None
    p, ps = np.asarray(uv, dtype=np.float64), np.asarray(uv_star, dtype=np.float64)
    z = np.asarray(depth_m, dtype=np.float64)
    if p.ndim != 2 or p.shape[1:] != (2,) or ps.shape != p.shape or z.shape != p.shape[:1]:
        raise InputError(
            f"uv and uv_star must be N×2 and depth_m (N,), got {p.shape}, {ps.shape}, {z.shape}"
        )
    p2, z2 = derotated_points(cam, p, z, yaw_rad)
    keep = np.all(np.isfinite(p2), axis=1) & np.all(np.isfinite(ps), axis=1) & (z2 > 0.0)
    if np.count_nonzero(keep) < 2:
        return None
    basis = motion_basis(cam, "planar")
    assert basis is not None
    J = _jacobian_blocks(cam, p2[keep], z2[keep]).reshape(-1, 6) @ basis[:, :2]
    b = gain * (ps[keep] - p2[keep]).reshape(-1)
    v, *_ = np.linalg.lstsq(J, b, rcond=None)
    if not np.all(np.isfinite(v)):
        return None
    return composed_pose(cam, yaw_rad, np.array([v[0] / gain, v[1] / gain, 0.0]))
