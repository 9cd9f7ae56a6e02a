"""People on the path: a person-sized box that moves during a repeat (never during teach).

Two scripts, both placed relative to a *spot* on the taught path (a point and the path's heading
there) and started when the robot's origin comes within ``trigger_m`` of the spot:

- ``crossing`` — the person waits ``start_lateral_m`` beside the path (on side ``side``: +1 left,
  −1 right of the path direction), then walks straight across it at ``walk_mps`` and stops
  ``end_lateral_m`` beyond it, on the other side;
- ``standing`` — the person waits beside the path like the crossing one, then steps onto it at
  ``walk_mps`` and stands on it, facing the robot, for ``stand_s``; then it walks off to
  ``end_lateral_m`` on the other side.

:func:`trigger_m` gives the trigger distance at which the person steps into the robot's corridor
just beyond the robot's stopping distance.

The person is a box 0.5 m wide (shoulders), 0.3 m deep and 1.7 m tall; walking across the path
its shoulders are along the path. Its footprint (a rectangle in the world, see
:meth:`ObstacleRun.footprint`) gives the ground-truth clearance to the robot's footprint
(:func:`snapnav.sim.metrics.polygon_gap`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from snapnav.errors import InputError
from snapnav.sim.poses import Pose2D

ObstacleKind = Literal["crossing", "standing"]
OBSTACLE_KINDS: tuple[ObstacleKind, ...] = ("crossing", "standing")

#: The person: half sizes (m) of the box along its own x (depth: the way it faces), y (shoulders)
#: and z.
PERSON_HALF_M = (0.15, 0.25, 0.85)
#: Where a hidden obstacle waits (below the floor, beyond every world's far clipping plane).
HIDDEN = (0.0, 0.0, -100.0)


@dataclass(frozen=True)
class ObstacleScript:
    """How the person moves (module docstring). ``spot`` is a point of the taught path and
    ``heading_rad`` the path's direction there (world frame)."""

    kind: ObstacleKind
    spot: tuple[float, float]
    heading_rad: float
    trigger_m: float = 2.0
    walk_mps: float = 0.8
    side: int = -1
    start_lateral_m: float = 1.0
    end_lateral_m: float = 1.2
    stand_s: float = 10.0

    def __post_init__(self) -> None:
        if self.kind not in OBSTACLE_KINDS:
            raise InputError(f"obstacle kind must be one of {OBSTACLE_KINDS}, got {self.kind!r}")
        if self.side not in (-1, 1):
            raise InputError(f"side must be -1 (right) or +1 (left), got {self.side!r}")
        for name in ("trigger_m", "walk_mps", "start_lateral_m", "end_lateral_m"):
            if not getattr(self, name) > 0:
                raise InputError(f"ObstacleScript.{name} must be > 0")
        if not self.stand_s >= 0:
            raise InputError("ObstacleScript.stand_s must be >= 0")


class ObstacleRun:
    """One repeat's person: :meth:`pose` at each frame, started by the robot's approach."""

    def __init__(self, script: ObstacleScript) -> None:
        self.script = script
        self.triggered_at: float | None = None

    def _lateral_pose(self, lateral_m: float, yaw_offset: float) -> Pose2D:
        s = self.script
        spot = Pose2D(s.spot[0], s.spot[1], s.heading_rad)
        return spot.offset(lateral_m=lateral_m, heading_rad=yaw_offset)

    def pose(self, t: float, robot: Pose2D) -> Pose2D:
        """The person's pose at time ``t`` with the robot at ``robot`` (its box's x axis is the
        way it faces)."""
        s = self.script
        if self.triggered_at is None and math.hypot(robot.x - s.spot[0], robot.y - s.spot[1]) <= (
            s.trigger_m
        ):
            self.triggered_at = t
        since = -math.inf if self.triggered_at is None else t - self.triggered_at
        if s.kind == "crossing":
            start, end = s.side * s.start_lateral_m, -s.side * s.end_lateral_m
            walked = max(0.0, since) * s.walk_mps if math.isfinite(since) else 0.0
            lateral = start + math.copysign(min(walked, abs(end - start)), end - start)
            return self._lateral_pose(lateral, math.pi / 2)  # shoulders along the path
        walk_in = s.start_lateral_m / s.walk_mps
        if not math.isfinite(since) or since < walk_in:
            walked = max(0.0, since) * s.walk_mps if math.isfinite(since) else 0.0
            lateral = s.side * (s.start_lateral_m - walked)
        else:
            walked = max(0.0, since - walk_in - s.stand_s) * s.walk_mps
            lateral = -s.side * min(walked, s.end_lateral_m)
        return self._lateral_pose(lateral, 0.0)  # facing along the path (towards the robot)

    def footprint(self, pose: Pose2D) -> tuple[tuple[float, float], ...]:
        """The box's four floor corners in the world at ``pose``."""
        return rectangle(pose, PERSON_HALF_M[0], PERSON_HALF_M[0], PERSON_HALF_M[1])


def trigger_m(kind: ObstacleKind, speed_mps: float, walk_mps: float, start_lateral_m: float = 1.0,
              front_m: float = 0.25, half_width_m: float = 0.325, margin_m: float = 0.1,
              stopping_m: float = 0.58) -> float:  # fmt: skip
    """How far from the spot the robot's origin must be when the person sets off, so that the
    person steps into the robot's corridor (half width ``half_width_m``) when the robot's front
    is ``margin_m`` beyond its stopping distance ``stopping_m`` (at the taught ``speed_mps``):
    the robot has to brake at once and can just stop at its clearance. The person's near face
    is its half depth (crossing: half shoulder width) before the spot::

        trigger = front + face + stopping + margin + v·(start_lateral − half_width − side)/walk

    with ``side`` the person's half extent across the path.

    >>> round(trigger_m("crossing", 0.3, 0.4, stopping_m=0.58), 2)
    1.57
    """
    face, side = (PERSON_HALF_M[1], PERSON_HALF_M[0]) if kind == "crossing" else PERSON_HALF_M[:2]
    enter_s = max(0.0, start_lateral_m - half_width_m - side) / walk_mps
    return front_m + face + stopping_m + margin_m + speed_mps * enter_s


def rectangle(
    pose: Pose2D, front_m: float, rear_m: float, half_width_m: float
) -> tuple[tuple[float, float], ...]:
    """Corners (counter-clockwise) of a rectangle reaching ``front_m`` ahead of and ``rear_m``
    behind ``pose`` along its heading, ``half_width_m`` to each side."""
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    corners = ((front_m, -half_width_m), (front_m, half_width_m),
               (-rear_m, half_width_m), (-rear_m, -half_width_m))  # fmt: skip
    return tuple((pose.x + c * a - s * b, pose.y + s * a + c * b) for a, b in corners)
