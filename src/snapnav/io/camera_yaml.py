"""Read a camera model from a ROS ``CameraInfo``-style YAML file (an edge: it reads files).

The file is what ``camera_calibration`` writes (``image_width``, ``camera_matrix``, …) or a dump
of a ``sensor_msgs/CameraInfo`` message (``width``, ``K``, …). Two optional snapnav keys extend it:

.. code-block:: yaml

    camera_offset_m: [0.2, 0.0, 0.3]   # r_RC: camera origin in the robot frame (x, y, z)
    camera_pitch_down_rad: 0.0          # tilt of the optical axis towards the floor
    T_robot_camera: [[...4 rows...]]    # or the full 4×4 pose instead of the two keys above
    depth: {min_m: 0.5, max_m: 4.0, fallback_m: 3.0, scale: 0.001}
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import yaml

from snapnav.core.camera import CameraModel, DepthModel, forward_looking_pose
from snapnav.errors import CameraModelError


def camera_from_mapping(data: dict[str, Any]) -> CameraModel:
    """Build a :class:`CameraModel` from a parsed CameraInfo YAML mapping with snapnav's extras."""
    if "T_robot_camera" in data:
        T = np.asarray(data["T_robot_camera"], dtype=np.float64)
    else:
        T = forward_looking_pose(
            data.get("camera_offset_m", (0.0, 0.0, 0.3)),
            float(data.get("camera_pitch_down_rad", 0.0)),
        )
    depth_raw = data.get("depth", {})
    if not isinstance(depth_raw, dict):
        raise CameraModelError(f"'depth' must be a mapping, got {type(depth_raw).__name__}")
    try:
        depth = DepthModel(**{k: float(v) for k, v in depth_raw.items()})
    except TypeError as exc:
        raise CameraModelError(f"unknown key in 'depth': {exc}") from exc
    return CameraModel.from_camera_info(data, T_robot_camera=T, depth=depth)


def load_camera_yaml(path: str | Path) -> CameraModel:
    """Load a camera model from a YAML file; raises :class:`CameraModelError` with the reason."""
    p = Path(path)
    try:
        data = yaml.safe_load(p.read_text())
    except OSError as exc:
        raise CameraModelError(f"cannot read camera file {p}: {exc.strerror}") from exc
    except yaml.YAMLError as exc:
        raise CameraModelError(f"camera file {p} is not valid YAML: {exc}") from exc
    if not isinstance(data, dict):
        raise CameraModelError(f"camera file {p} must hold a mapping, got {type(data).__name__}")
    return camera_from_mapping(data)
