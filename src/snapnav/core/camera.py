"""Camera model: pinhole intrinsics, image size, pose on the robot, and the depth model.

Frames (docs/conventions.md): camera C is x right, y down, z forward; robot R is x forward, y left,
z up. ``T_robot_camera`` maps camera coordinates into robot coordinates, p_R = A_RC·p_C + r_RC, with
A_RC its rotation (columns: the camera axes in R) and r_RC the vector from the robot origin to the
camera origin, expressed in R (thesis 4.2.5).

Depth (thesis 4.2.1): a depth image gives Z per pixel only within a valid range (a Kinect: about
0.5–4 m); where it has no valid value the homing uses a configurable constant depth instead.

This module is pure: it reads no files (see :mod:`snapnav.io.camera_yaml` for ROS CameraInfo YAML).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from snapnav.errors import CameraModelError

FloatArray = NDArray[np.float64]

#: Rotation of a forward-looking camera in the robot frame (columns: camera x, y, z in R).
A_RC_FORWARD: FloatArray = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def forward_looking_pose(
    offset_m: Sequence[float] = (0.0, 0.0, 0.0), pitch_down_rad: float = 0.0
) -> FloatArray:
    """``T_robot_camera`` (4×4) of a camera looking along the robot's x axis.

    ``offset_m`` is r_RC, the camera origin in the robot frame (x forward, y left, z up).
    ``pitch_down_rad`` tilts the optical axis down towards the floor (rotation about camera x).

    >>> T = forward_looking_pose((0.2, 0.0, 0.3))
    >>> T[:3, 2].tolist(), T[:3, 3].tolist()   # optical axis = robot x; camera origin
    ([1.0, 0.0, 0.0], [0.2, 0.0, 0.3])
    """
    offset = np.asarray(offset_m, dtype=np.float64)
    if offset.shape != (3,) or not np.all(np.isfinite(offset)):
        raise CameraModelError(
            f"camera offset must be 3 finite numbers (x, y, z) in m, got {offset_m!r}"
        )
    c, s = math.cos(pitch_down_rad), math.sin(pitch_down_rad)
    # Pitching the camera down is a rotation about camera x: z (forward) tips towards +y (down).
    R_cam_pitched = np.array([[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]])
    T = np.eye(4)
    T[:3, :3] = A_RC_FORWARD @ R_cam_pitched
    T[:3, 3] = offset
    return T


@dataclass(frozen=True)
class DepthModel:
    """Which depth values to trust, and the constant used where there is none (thesis 4.2.1).

    Attributes:
        min_m: nearest valid depth (Kinect: 0.5 m).
        max_m: farthest valid depth (Kinect: about 4 m).
        fallback_m: the constant depth Z assumed for keypoints without a valid measurement
            (and without one in the snapshot). Default 10 m, 2.5 × the Kinect's range: a
            range-limited sensor mostly misses points *beyond* its range, and in a long
            corridor a fallback inside the range (the thesis's 3 m) makes far points explain
            rotation as sideways translation — from 0.3 m beside the path the repeat then
            settled 20–45 cm off it (bench/generalize.py); with 10 m it converged.
        scale: factor from stored depth units to metres (1.0 for float metres, 0.001 for the
            uint16 millimetres that OpenNI and most ROS drivers publish).
    """

    min_m: float = 0.5
    max_m: float = 4.0
    fallback_m: float = 10.0
    scale: float = 1.0

    def __post_init__(self) -> None:
        vals = (self.min_m, self.max_m, self.fallback_m, self.scale)
        if not all(math.isfinite(v) for v in vals):
            raise CameraModelError(f"depth model values must be finite, got {self!r}")
        if not 0.0 < self.min_m < self.max_m:
            raise CameraModelError(
                f"depth range must satisfy 0 < min_m < max_m, got {self.min_m} .. {self.max_m}"
            )
        if self.fallback_m <= 0.0:
            raise CameraModelError(f"fallback depth must be positive, got {self.fallback_m}")
        if self.scale <= 0.0:
            raise CameraModelError(f"depth scale must be positive, got {self.scale}")

    def valid(self, depth_m: NDArray[Any]) -> NDArray[np.bool_]:
        """Mask of depths (already in metres) that lie within [min_m, max_m] and are finite."""
        d = np.asarray(depth_m, dtype=np.float64)
        with np.errstate(invalid="ignore"):
            return np.isfinite(d) & (d >= self.min_m) & (d <= self.max_m)


@dataclass(frozen=True, eq=False)
class CameraModel:
    """Pinhole camera with image size, pose on the robot and depth model.

    Pixel coordinates (u, v) have their origin at the top-left pixel centre; (cx, cy) is the
    principal point, fx and fy the focal lengths in pixels. Images are assumed rectified; non-zero
    ``distortion`` (OpenCV order k1, k2, p1, p2[, k3]) is applied to keypoints, not to images.

    >>> cam = CameraModel(fx=525.0, fy=525.0, cx=319.5, cy=239.5, width=640, height=480)
    >>> round(math.degrees(cam.horizontal_fov_rad), 1)
    62.7
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    T_robot_camera: FloatArray = field(
        default_factory=lambda: forward_looking_pose((0.0, 0.0, 0.3))
    )
    depth: DepthModel = field(default_factory=DepthModel)
    distortion: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        for name in ("fx", "fy", "cx", "cy"):
            v = getattr(self, name)
            if not isinstance(v, int | float) or not math.isfinite(v):
                raise CameraModelError(f"{name} must be a finite number, got {v!r}")
        if self.fx <= 0 or self.fy <= 0:
            raise CameraModelError(
                f"focal lengths must be positive, got fx={self.fx}, fy={self.fy}"
            )
        if int(self.width) != self.width or int(self.height) != self.height:
            raise CameraModelError(
                f"image size must be whole pixels, got {self.width}×{self.height}"
            )
        if self.width <= 0 or self.height <= 0:
            raise CameraModelError(f"image size must be positive, got {self.width}×{self.height}")
        T = np.asarray(self.T_robot_camera, dtype=np.float64)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise CameraModelError(
                f"T_robot_camera must be a finite 4×4 matrix, got shape {T.shape}"
            )
        R = T[:3, :3]
        if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or not np.isclose(np.linalg.det(R), 1.0):
            raise CameraModelError("T_robot_camera's rotation part must be a proper rotation")
        if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0]):
            raise CameraModelError("T_robot_camera's last row must be [0, 0, 0, 1]")
        object.__setattr__(self, "T_robot_camera", T)
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))
        dist = tuple(float(d) for d in self.distortion)
        if len(dist) not in (0, 4, 5, 8) or not all(math.isfinite(d) for d in dist):
            raise CameraModelError(f"distortion must be 0, 4, 5 or 8 finite numbers, got {dist}")
        object.__setattr__(self, "distortion", dist)

    # -- derived quantities ------------------------------------------------------------------
    @property
    def K(self) -> FloatArray:
        """The 3×3 intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def A_RC(self) -> FloatArray:
        """Rotation from camera to robot frame (3×3)."""
        return self.T_robot_camera[:3, :3].copy()

    @property
    def r_RC(self) -> FloatArray:
        """Camera origin in the robot frame, metres (3,)."""
        return self.T_robot_camera[:3, 3].copy()

    @property
    def horizontal_fov_rad(self) -> float:
        return 2.0 * math.atan2(self.width / 2.0, self.fx)

    @property
    def vertical_fov_rad(self) -> float:
        return 2.0 * math.atan2(self.height / 2.0, self.fy)

    @property
    def has_distortion(self) -> bool:
        return any(d != 0.0 for d in self.distortion)

    def project(self, points_camera: NDArray[Any]) -> FloatArray:
        """Project camera points (N×3, Z > 0) to pixels (N×2): u = fx·X/Z + cx, v = fy·Y/Z + cy."""
        P = np.asarray(points_camera, dtype=np.float64).reshape(-1, 3)
        Z = P[:, 2]
        return np.column_stack((self.fx * P[:, 0] / Z + self.cx, self.fy * P[:, 1] / Z + self.cy))

    def back_project(self, uv: NDArray[Any], depth_m: NDArray[Any]) -> FloatArray:
        """Camera-frame points (N×3) of pixels (N×2) at depths Z (N,)."""
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        Z = np.asarray(depth_m, dtype=np.float64).reshape(-1)
        return np.column_stack(
            ((uv[:, 0] - self.cx) * Z / self.fx, (uv[:, 1] - self.cy) * Z / self.fy, Z)
        )

    def in_image(self, uv: NDArray[Any]) -> NDArray[np.bool_]:
        """Mask of pixel positions (N×2) that lie inside the image."""
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        return (
            (uv[:, 0] >= 0)
            & (uv[:, 0] <= self.width - 1)
            & (uv[:, 1] >= 0)
            & (uv[:, 1] <= self.height - 1)
        )

    def with_(self, **changes: Any) -> CameraModel:
        """A copy with some fields changed (``cam.with_(depth=DepthModel(fallback_m=10.0))``)."""
        kw: dict[str, Any] = {
            "fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy, "width": self.width,
            "height": self.height, "T_robot_camera": self.T_robot_camera, "depth": self.depth,
            "distortion": self.distortion,
        }  # fmt: skip
        kw.update(changes)
        return CameraModel(**kw)

    # -- conversion ----------------------------------------------------------------------------
    @classmethod
    def from_camera_info(
        cls,
        info: Mapping[str, Any],
        T_robot_camera: FloatArray | None = None,
        depth: DepthModel | None = None,
    ) -> CameraModel:
        """Build from a ROS ``CameraInfo``-style mapping.

        Accepts the calibration-file layout (``image_width``, ``image_height``,
        ``camera_matrix: {data: [9]}``, ``distortion_coefficients: {data: [...]}``) and the message
        layout (``width``, ``height``, ``K`` or ``k`` with 9 numbers, ``D`` or ``d``).
        """
        try:
            width = info.get("image_width", info.get("width"))
            height = info.get("image_height", info.get("height"))
            Kraw: Any = info.get("camera_matrix", info.get("K", info.get("k")))
            if isinstance(Kraw, Mapping):
                Kraw = Kraw["data"]
            Draw: Any = info.get("distortion_coefficients", info.get("D", info.get("d", ())))
            if isinstance(Draw, Mapping):
                Draw = Draw.get("data", ())
            if width is None or height is None or Kraw is None:
                raise KeyError("image_width/width, image_height/height and camera_matrix/K")
            Kmat = np.asarray(Kraw, dtype=np.float64).reshape(3, 3)
        except (KeyError, TypeError, ValueError) as exc:
            raise CameraModelError(f"not a CameraInfo mapping: missing or malformed {exc}") from exc
        kwargs: dict[str, Any] = {
            "fx": float(Kmat[0, 0]), "fy": float(Kmat[1, 1]), "cx": float(Kmat[0, 2]),
            "cy": float(Kmat[1, 2]), "width": int(width), "height": int(height),
            "distortion": tuple(float(d) for d in (Draw or ())),
        }  # fmt: skip
        if T_robot_camera is not None:
            kwargs["T_robot_camera"] = T_robot_camera
        if depth is not None:
            kwargs["depth"] = depth
        return cls(**kwargs)

    def to_dict(self) -> dict[str, Any]:
        """A JSON/YAML-friendly description (stored in path maps)."""
        return {
            "fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy,
            "width": self.width, "height": self.height,
            "T_robot_camera": self.T_robot_camera.tolist(),
            "depth": {"min_m": self.depth.min_m, "max_m": self.depth.max_m,
                      "fallback_m": self.depth.fallback_m, "scale": self.depth.scale},
            "distortion": list(self.distortion),
        }  # fmt: skip

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> CameraModel:
        """Inverse of :meth:`to_dict`."""
        try:
            return cls(
                fx=float(d["fx"]), fy=float(d["fy"]), cx=float(d["cx"]), cy=float(d["cy"]),
                width=int(d["width"]), height=int(d["height"]),
                T_robot_camera=np.asarray(
                    d.get("T_robot_camera", forward_looking_pose()), dtype=np.float64
                ),
                depth=DepthModel(**d.get("depth", {})),
                distortion=tuple(d.get("distortion", ())),
            )  # fmt: skip
        except (KeyError, TypeError, ValueError) as exc:
            raise CameraModelError(f"malformed camera description: {exc}") from exc


def kinect_camera(offset_m: Sequence[float] = (0.0, 0.0, 0.3)) -> CameraModel:
    """A Kinect-like RGB-D camera: 640×480, about 57° horizontal field of view, depth 0.5–4 m."""
    fx = 320.0 / math.tan(math.radians(57.0) / 2.0)
    return CameraModel(
        fx=fx, fy=fx, cx=319.5, cy=239.5, width=640, height=480,
        T_robot_camera=forward_looking_pose(offset_m), depth=DepthModel(0.5, 4.0, 10.0),
    )  # fmt: skip
