"""Read a camera model from YAML: a ROS ``CameraInfo`` file or the ``camera`` section of the
configuration (an edge: it reads files).

The intrinsics come in one of three layouts: what ``camera_calibration`` writes
(``image_width``, ``camera_matrix: {data: [9]}``, …), a dump of a ``sensor_msgs/CameraInfo``
message (``width``, ``K``, …) or snapnav's plain form (``fx, fy, cx, cy, width, height`` and
``distortion``). snapnav's optional keys add what CameraInfo does not know:

.. code-block:: yaml

    camera_offset_m: [0.2, 0.0, 0.3]   # r_RC: camera origin in the robot frame (x, y, z)
    camera_pitch_down_rad: 0.0          # tilt of the optical axis towards the floor
    T_robot_camera: [[...4 rows...]]    # or the full 4×4 pose instead of the two keys above
    depth: {min_m: 0.5, max_m: 4.0, fallback_m: 3.0, scale: 0.001}

Errors are :class:`snapnav.errors.CameraModelError` naming the key (``depth.min: unknown key
(did you mean 'min_m'?)``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from snapnav.core.camera import CameraModel, DepthModel, forward_looking_pose
from snapnav.errors import CameraModelError, describe, did_you_mean
from snapnav.io.files import special_kind

_CAMERA_INFO_KEYS = {
    "image_width", "image_height", "width", "height", "camera_name", "camera_matrix", "K", "k",
    "distortion_model", "distortion_coefficients", "D", "d", "rectification_matrix", "R", "r",
    "projection_matrix", "P", "p",
}  # fmt: skip
_PLAIN_KEYS = {"fx", "fy", "cx", "cy", "distortion"}
_POSE_KEYS = {"camera_offset_m", "camera_pitch_down_rad", "T_robot_camera", "depth"}
#: Every key a camera mapping may hold (the configuration's camera section allows no others).
CAMERA_KEYS = sorted(_CAMERA_INFO_KEYS | _PLAIN_KEYS | _POSE_KEYS)


def _number(value: Any, where: str, *, integer: bool = False) -> Any:
    ok = isinstance(value, int) if integer else isinstance(value, int | float)
    if isinstance(value, bool) or not ok:
        kind = "an integer" if integer else "a number"
        raise CameraModelError(f"{where}: expected {kind}, got {describe(value)}")
    return value if integer else float(value)


def depth_from_mapping(data: Any, where: str = "depth") -> DepthModel:
    """The ``depth`` entry: a mapping of :class:`DepthModel` fields (null: the defaults)."""
    if data is None:
        return DepthModel()
    if not isinstance(data, Mapping):
        raise CameraModelError(
            f"{where}: expected a mapping of DepthModel fields, got {describe(data)}"
        )
    names = [f.name for f in dataclasses.fields(DepthModel)]
    for key in data:
        if key not in names:
            raise CameraModelError(f"{where}.{key}: unknown key{did_you_mean(str(key), names)}")
    values = {k: _number(v, f"{where}.{k}") for k, v in data.items()}
    try:
        return DepthModel(**values)
    except CameraModelError as exc:
        raise CameraModelError(f"{where}: {exc}") from exc


def _plain_intrinsics(data: Mapping[str, Any], at: Callable[[str], str]) -> dict[str, Any]:
    """``fx, fy, cx, cy, width, height, distortion`` of snapnav's plain form, type-checked."""
    for key in ("fy", "cx", "cy", "width", "height"):
        if key not in data:
            raise CameraModelError(f"{at(key)}: missing required key (fx is given)")
    plain = {
        k: _number(data[k], at(k), integer=k in ("width", "height"))
        for k in ("fx", "fy", "cx", "cy", "width", "height")
    }
    distortion, key = data.get("distortion", ()), at("distortion")
    if not isinstance(distortion, list | tuple):
        raise CameraModelError(f"{key}: expected a list, got {describe(distortion)}")
    plain["distortion"] = tuple(_number(d, f"{key}[{i}]") for i, d in enumerate(distortion))
    return plain


def camera_from_mapping(
    data: Mapping[str, Any], *, where: str = "", strict: bool = False
) -> CameraModel:
    """A :class:`CameraModel` from a parsed camera mapping in any of the module's layouts.

    ``where`` prefixes the key paths of error messages (``camera`` for the configuration's
    section). ``strict`` rejects unknown keys; it is off for CameraInfo files, which carry keys
    snapnav does not use (``header``, ``roi``, ``binning_x``, …).
    """

    def at(key: str) -> str:
        return f"{where}.{key}" if where else key

    unknown = [k for k in data if k not in CAMERA_KEYS] if strict else []
    if unknown:
        hint = did_you_mean(str(unknown[0]), CAMERA_KEYS)
        raise CameraModelError(f"{at(unknown[0])}: unknown key{hint}")
    depth = depth_from_mapping(data.get("depth"), at("depth"))
    pitch = _number(data.get("camera_pitch_down_rad", 0.0), at("camera_pitch_down_rad"))
    plain = _plain_intrinsics(data, at) if "fx" in data else None
    try:
        if "T_robot_camera" in data:
            T = np.asarray(data["T_robot_camera"], dtype=np.float64)
        else:
            T = forward_looking_pose(data.get("camera_offset_m", (0.0, 0.0, 0.3)), pitch)
        if plain is not None:
            return CameraModel(**plain, T_robot_camera=T, depth=depth)
        return CameraModel.from_camera_info(data, T_robot_camera=T, depth=depth)
    except (CameraModelError, ValueError, TypeError) as exc:
        raise CameraModelError(f"{where}: {exc}" if where else str(exc)) from exc


def load_camera_yaml(path: str | Path) -> CameraModel:
    """Load a camera model from a YAML file; raises :class:`CameraModelError` with the reason."""
    p = Path(path)
    if (kind := special_kind(p)) is not None:
        raise CameraModelError(f"cannot read camera file {p}: it is {kind}, not a regular file")
    try:
        data = yaml.safe_load(p.read_bytes().decode("utf-8"))
    except OSError as exc:
        raise CameraModelError(f"cannot read camera file {p}: {exc.strerror}") from exc
    except UnicodeDecodeError as exc:
        raise CameraModelError(f"camera file {p} is not UTF-8 text: {exc.reason}") from exc
    except yaml.YAMLError as exc:
        raise CameraModelError(f"camera file {p} is not valid YAML: {exc}") from exc
    if not isinstance(data, dict):
        raise CameraModelError(f"camera file {p} must hold a mapping, got {type(data).__name__}")
    return camera_from_mapping(data)
