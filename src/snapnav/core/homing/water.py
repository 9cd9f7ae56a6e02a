"""Features on the water do not vote (thesis 7.2: the water has no stable features).

Waves, reflections and glitter give keypoints that move with the water, not with the boat; a
mirror image of the shore even moves the wrong way vertically. Which keypoints lie on the water
follows from the camera's mounting alone — its height h above the water and its pitch, in
``CameraModel.T_robot_camera`` (the robot frame's origin on the waterline, z up):

- the ray of pixel (u, v) in the robot frame is r_R = A_RC·((u − c_x)/f_x, (v − c_y)/f_y, 1);
  its elevation is ε = atan2(r_R,z, ‖(r_R,x, r_R,y)‖), negative below the horizon;
- a keypoint **with depth** Z is on the water when its point p_R = A_RC·(Z·r_C) + r_RC lies
  less than ``height_tol_m`` above the water (z_R < tol: the water surface and its waves);
- a keypoint **without depth** is on the water when it lies further below the horizon than the
  water at the sensor's range would be seen, ε < −atan(h/Z_max) − ``tilt_margin_rad``: water
  nearer than Z_max would have had a depth if it had been something solid; further away the
  waterline of the far shore lies within atan(h/Z_max) of the horizon and is kept. The margin
  covers the roll and pitch of the hull in a swell.

Pure functions; :meth:`VisualHoming.home` calls :func:`off_water` when
``HomingConfig.water_features = "drop"``.

>>> from snapnav.core.camera import kinect_camera
>>> cam = kinect_camera((0.3, 0.0, 0.5))
>>> uv = np.array([[320.0, 100.0], [320.0, 239.5], [320.0, 470.0]])   # sky, horizon, water
>>> on_water(cam, uv, np.full(3, 10.0), np.zeros(3, dtype=bool)).tolist()
[False, False, True]
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from snapnav.core.camera import CameraModel

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


def rays_robot(camera: CameraModel, uv: FloatArray) -> FloatArray:
    """The (N, 3) rays r_R = A_RC·((u − c_x)/f_x, (v − c_y)/f_y, 1) of pixels (N, 2)."""
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    r_c = np.stack(
        [(uv[:, 0] - camera.cx) / camera.fx, (uv[:, 1] - camera.cy) / camera.fy, np.ones(len(uv))],
        axis=1,
    )
    return np.asarray(r_c @ camera.A_RC.T, dtype=np.float64)


def on_water(
    camera: CameraModel,
    uv: FloatArray,
    depth_m: FloatArray,
    depth_valid: BoolArray,
    height_tol_m: float = 0.15,
    tilt_margin_rad: float = 0.05,
) -> BoolArray:
    """True for the keypoints (N, 2) on the water (module docstring); ``depth_m`` (N,) is Z
    along the optical axis, ``depth_valid`` (N,) where it was measured."""
    r_r = rays_robot(camera, uv)
    depth = np.asarray(depth_m, dtype=np.float64).reshape(-1)
    valid = np.asarray(depth_valid, dtype=bool).reshape(-1)
    h = float(camera.r_RC[2])
    height = camera.r_RC[2] + depth * r_r[:, 2]
    solid_water = valid & (height < height_tol_m)
    elevation = np.arctan2(r_r[:, 2], np.hypot(r_r[:, 0], r_r[:, 1]))
    if h <= 0.0:  # a camera at or below the waterline: nothing can be told from the horizon
        return np.asarray(solid_water, dtype=bool)
    dip = math.atan2(h, camera.depth.max_m) + tilt_margin_rad
    return np.asarray(solid_water | (~valid & (elevation < -dip)), dtype=bool)


def off_water(
    camera: CameraModel,
    current_uv: FloatArray,
    target_uv: FloatArray,
    depth_m: FloatArray,
    depth_valid: BoolArray,
) -> BoolArray:
    """The matches (N,) to keep: neither the current nor the snapshot keypoint is on the water
    (the current view's depths for both: a match is one point)."""
    return ~(
        on_water(camera, current_uv, depth_m, depth_valid)
        | on_water(camera, target_uv, depth_m, depth_valid)
    )
