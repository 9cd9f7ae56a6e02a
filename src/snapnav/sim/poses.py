"""Planar robot poses and the 4×4 transforms the renderer needs.

The robot frame R is x forward, y left, z up (docs/conventions.md). A planar pose is (x, y, ψ) in
the world frame W (z up); a boat adds roll φ and pitch θ from waves. With R = Rz(ψ)·Ry(θ)·Rx(φ),

    T_world_robot = [[R, (x, y, z)], [0, 0, 0, 1]],
    T_world_camera = T_world_robot · T_robot_camera.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def wrap_angle(a: float) -> float:
    """Angle wrapped to (−π, π]."""
    return math.atan2(math.sin(a), math.cos(a))


@dataclass(frozen=True)
class Pose2D:
    """A planar pose: position (m) and heading ψ (rad, from the world x axis, counter-clockwise)."""

    x: float
    y: float
    yaw: float

    def offset(
        self, lateral_m: float = 0.0, heading_rad: float = 0.0, forward_m: float = 0.0
    ) -> Pose2D:
        """This pose moved ``lateral_m`` left and ``forward_m`` ahead, turned by ``heading_rad``."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return Pose2D(
            self.x + forward_m * c - lateral_m * s,
            self.y + forward_m * s + lateral_m * c,
            wrap_angle(self.yaw + heading_rad),
        )

    def as_array(self) -> FloatArray:
        return np.array([self.x, self.y, self.yaw])


def T_world_robot(
    x: float, y: float, yaw: float, z: float = 0.0, roll: float = 0.0, pitch: float = 0.0
) -> FloatArray:
    """4×4 robot pose in the world: R = Rz(yaw)·Ry(pitch)·Rx(roll), origin (x, y, z)."""
    cz, sz = math.cos(yaw), math.sin(yaw)
    cy, sy = math.cos(pitch), math.sin(pitch)
    cx, sx = math.cos(roll), math.sin(roll)
    Rz = np.array([[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]])
    Ry = np.array([[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]])
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, cx, -sx], [0.0, sx, cx]])
    T = np.eye(4)
    T[:3, :3] = Rz @ Ry @ Rx
    T[:3, 3] = (x, y, z)
    return T
