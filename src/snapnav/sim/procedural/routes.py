"""Taught routes of the procedural worlds: legs (straights and arcs), their points, random ones."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from snapnav.errors import InputError
from snapnav.sim.operator import Operator, Segment, arc, straight
from snapnav.sim.poses import Pose2D

FloatArray = NDArray[np.float64]
RGB = NDArray[np.uint8]


# --------------------------------------------------------------------------------------------------
# Routes
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Leg:
    """One piece of a route: a straight (``angle_rad`` 0) or an arc (left positive)."""

    length_m: float
    angle_rad: float = 0.0

    @property
    def radius_m(self) -> float:
        return math.inf if self.angle_rad == 0 else self.length_m / abs(self.angle_rad)

    def segment(self, speed_mps: float) -> Segment:
        if self.angle_rad == 0:
            return straight(self.length_m, speed_mps)
        return arc(self.angle_rad, self.radius_m, speed_mps)


def truncate(legs: Sequence[Leg], length_m: float | None) -> tuple[Leg, ...]:
    """The first ``length_m`` metres of a route (all of it for None); a cut arc keeps its
    radius."""
    if length_m is None:
        return tuple(legs)
    if not length_m > 0:
        raise InputError(f"a route length must be positive, got {length_m}")
    out: list[Leg] = []
    left = float(length_m)
    for leg in legs:
        if left <= 1e-9:
            break
        if leg.length_m <= left:
            out.append(leg)
        else:
            out.append(Leg(left, leg.angle_rad * left / leg.length_m))
        left -= min(left, leg.length_m)
    return tuple(out)


def route_points(start: Pose2D, legs: Sequence[Leg], step_m: float = 0.05) -> FloatArray:
    """The ideal route (N×3 poses) through ``legs`` from ``start``, every ``step_m``."""
    x, y, yaw = start.x, start.y, start.yaw
    out = [(x, y, yaw)]
    for leg in legs:
        n = max(1, math.ceil(leg.length_m / step_m))
        ds, dpsi = leg.length_m / n, leg.angle_rad / n
        for _ in range(n):
            mid = yaw + dpsi / 2
            if dpsi == 0:
                x, y = x + ds * math.cos(yaw), y + ds * math.sin(yaw)
            else:  # exact chord of the arc piece
                chord = 2 * (ds / dpsi) * math.sin(dpsi / 2)
                x, y = x + chord * math.cos(mid), y + chord * math.sin(mid)
            yaw += dpsi
            out.append((x, y, yaw))
    return np.asarray(out, dtype=np.float64)


def driven_route(start: Pose2D, legs: Sequence[Leg], speed_mps: float) -> FloatArray:
    """Where the scripted operator's (smoothed) commands take an ideal unicycle (N×3, 100 Hz):
    the taught path without slip or motor lag."""
    op = Operator([leg.segment(speed_mps) for leg in legs])
    dt = Operator.SAMPLE_S
    x, y, yaw = start.x, start.y, start.yaw
    out = [(x, y, yaw)]
    for k in range(int(op.duration_s / dt)):
        cmd = op.command(k * dt)
        v, w = float(cmd[0]), float(cmd[5])
        mid = yaw + 0.5 * w * dt
        x, y, yaw = x + v * math.cos(mid) * dt, y + v * math.sin(mid) * dt, yaw + w * dt
        out.append((x, y, yaw))
    return np.asarray(out, dtype=np.float64)


def _random_route(rng: np.random.Generator, length_m: float) -> tuple[Leg, ...]:
    """Alternating straights and arcs of total ``length_m``, not coming back near itself."""
    for _ in range(200):
        legs: list[Leg] = [Leg(float(rng.uniform(1.5, 3.0)))]
        total = legs[0].length_m
        while total < length_m:
            if legs[-1].angle_rad == 0:
                ang = math.radians(float(rng.uniform(40, 100))) * float(rng.choice((-1.0, 1.0)))
                leg = Leg(abs(ang) * float(rng.uniform(1.0, 2.5)), ang)
                if total + leg.length_m > length_m - 1.0:
                    leg = Leg(length_m - total)  # finish on a straight
            else:
                leg = Leg(min(float(rng.uniform(1.5, 3.5)), length_m - total))
            legs.append(leg)
            total += leg.length_m
        if abs(sum(leg.angle_rad for leg in legs)) > math.radians(200):
            continue
        pts = route_points(Pose2D(0, 0, 0), legs, 0.1)[:, :2]
        s = np.arange(len(pts)) * 0.1
        d = np.linalg.norm(pts[:, None] - pts[None], axis=2)
        far_along = np.abs(s[:, None] - s[None]) > 4.0
        if np.all(d[far_along] > 2.0):
            return tuple(legs)
    raise RuntimeError("no route found")  # pragma: no cover - 200 tries never all fail
