"""What a recorded run holds besides frames: topics, operator commands, poses, read statistics,
and the quaternion ↔ matrix conversion of poses."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from snapnav.core.frame import Frame
from snapnav.errors import InputError

FloatArray = NDArray[np.float64]


# -- value types ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class RunTopics:
    """Topic names of a recorded run; ``None`` leaves a stream out.

    The defaults are those of an OpenNI/Kinect driver and a ``teleop_twist_joy`` setup, and the
    names :func:`write_run_bag` writes.
    """

    image: str = "/camera/rgb/image_raw"
    depth: str | None = "/camera/depth/image_raw"
    camera_info: str | None = "/camera/rgb/camera_info"
    cmd: str | None = "/cmd_vel"
    joy: str | None = None
    pose: str | None = "/ground_truth/pose"


@dataclass(frozen=True, eq=False)
class OperatorCommand:
    """An operator command at ``stamp`` (s): a robot-frame twist (6,), or ``None`` when the
    operator released the joystick's dead-man button. ``source`` is ``"cmd"`` or ``"joy"``."""

    stamp: float
    twist: FloatArray | None
    source: str = "cmd"


@dataclass(frozen=True, eq=False)
class PoseSample:
    """A ground-truth pose: ``T_world_robot`` (4×4) at ``stamp`` (s)."""

    stamp: float
    T_world_robot: FloatArray

    @property
    def xy_yaw(self) -> tuple[float, float, float]:
        """Planar pose (x, y in m, yaw in rad)."""
        T = self.T_world_robot
        return float(T[0, 3]), float(T[1, 3]), math.atan2(T[1, 0], T[0, 0])


BagEvent = Frame | OperatorCommand | PoseSample


@dataclass
class ReadStats:
    """What a :class:`RunReader` saw: counts per stream and why frames or depths were dropped."""

    images: int = 0
    frames: int = 0
    frames_with_depth: int = 0
    depth_images: int = 0
    depth_size_mismatch: int = 0
    frames_out_of_order: int = 0
    commands: int = 0
    poses: int = 0
    notes: list[str] = field(default_factory=list)


# -- pose helpers --------------------------------------------------------------------------------
def quaternion_to_matrix(qx: float, qy: float, qz: float, qw: float) -> FloatArray:
    """3×3 rotation of a unit quaternion (x, y, z, w); the quaternion is normalised first."""
    q = np.array([qw, qx, qy, qz], dtype=np.float64)
    n = float(np.linalg.norm(q))
    if not math.isfinite(n) or n == 0.0:
        raise InputError(f"quaternion must be finite and non-zero, got {(qx, qy, qz, qw)}")
    w, x, y, z = q / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quaternion(R: FloatArray) -> tuple[float, float, float, float]:
    """Unit quaternion (x, y, z, w) of a 3×3 rotation, w ≥ 0."""
    m = np.asarray(R, dtype=np.float64)
    t = float(np.trace(m))
    if t > 0.0:
        s = 2.0 * math.sqrt(t + 1.0)
        w, x = 0.25 * s, (m[2, 1] - m[1, 2]) / s
        y, z = (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        w, x = (m[2, 1] - m[1, 2]) / s, 0.25 * s
        y, z = (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        w, x = (m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s
        y, z = 0.25 * s, (m[1, 2] + m[2, 1]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        w, x = (m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s
        y, z = (m[1, 2] + m[2, 1]) / s, 0.25 * s
    sign = -1.0 if w < 0 else 1.0
    return sign * x, sign * y, sign * z, sign * w


def as_pose_matrix(pose: Any) -> FloatArray:
    """``T_world_robot`` (4×4) of a 4×4 matrix, (x, y, z, qx, qy, qz, qw) or planar (x, y, yaw)."""
    p = np.asarray(pose, dtype=np.float64)
    if p.shape == (4, 4):
        T = p.copy()
    elif p.shape == (7,):
        T = np.eye(4)
        T[:3, :3] = quaternion_to_matrix(*p[3:])
        T[:3, 3] = p[:3]
    elif p.shape == (3,):
        c, s = math.cos(p[2]), math.sin(p[2])
        T = np.eye(4)
        T[:2, :2] = [[c, -s], [s, c]]
        T[:2, 3] = p[:2]
    else:
        raise InputError(
            f"a pose must be 4×4, (x, y, z, qx, qy, qz, qw) or (x, y, yaw), got shape {p.shape}"
        )
    if not np.all(np.isfinite(T)):
        raise InputError("a pose must be finite")
    return T
