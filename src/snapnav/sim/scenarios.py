"""The named scenarios: a world, a robot, its camera, the operator's teach script and the starts.

=============  ==========  ==================================================================
scenario       robot       teach path
=============  ==========  ==================================================================
``office``     diff_drive  U-shaped loop of ≈13 m at 0.3 m/s (4.2 m, left arc r = 1 m, 2.4 m,
                           left arc, 3 m) past photo walls, objects and a plain stretch
``twin_walls`` diff_drive  towards wall 1 (camera 1.2 m away), turn right on the spot, towards
                           wall 2 (to 1.05 m), turn left, past a poster (thesis fig. 7.5); the
                           repeat starts with the camera 1.1 m before wall 1. No wheel slip:
                           the two approaches must be straight for the views to be twins, as
                           the thesis's operator drove them deliberately
``harbor``     boat        S-curve from open water into the boathouse entrance, ≈13 m (the
                           stick asks 0.4 m/s; the boat, slowed by drag, makes ≈0.27 m/s)
``harbor_short`` boat      the last ≈4 m of ``harbor`` into the boathouse (CI: 320×240)
``mini``       diff_drive  2.2 m straight towards a photo wall (CI: seconds long, 320×240)
=============  ==========  ==================================================================

Procedural scenarios ``proc:KIND:SEED[:sampled|fixed|nominal]`` (:mod:`snapnav.sim.procedural`)
are made on demand by :func:`make_scenario` and are not listed in :data:`SCENARIOS`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

from snapnav.core.camera import CameraModel, DepthModel, kinect_camera
from snapnav.core.path import RobotType
from snapnav.errors import InputError
from snapnav.sim.appearance import Appearance
from snapnav.sim.dynamics import BoatPhysics, Water
from snapnav.sim.obstacles import OBSTACLE_KINDS, ObstacleScript, trigger_m
from snapnav.sim.operator import Segment, arc, straight, turn_in_place
from snapnav.sim.poses import Pose2D
from snapnav.sim.sensors import SensorConfig


def ground_camera() -> CameraModel:
    """The Kinect on the ground robot: 0.1 m ahead of the axle, 0.3 m above the floor."""
    return kinect_camera((0.1, 0.0, 0.3))


def half_resolution(cam: CameraModel) -> CameraModel:
    """The same camera at 320×240 (same field of view)."""
    return cam.with_(
        fx=cam.fx / 2, fy=cam.fy / 2, cx=(cam.width / 2 - 1) / 2, cy=(cam.height / 2 - 1) / 2,
        width=cam.width // 2, height=cam.height // 2,
    )  # fmt: skip


def boat_camera() -> CameraModel:
    """The camera on the catamaran: 0.3 m ahead, 0.5 m above the water; 10 m fallback depth
    (thesis 7.2: a constant of 10 m is sensible towards the boathouse)."""
    cam = kinect_camera((0.3, 0.0, 0.5))
    return cam.with_(depth=DepthModel(0.5, 4.0, 10.0))


@dataclass(frozen=True)
class Scenario:
    """Everything needed to teach and repeat in one world.

    ``repeat_start`` overrides where repeats start (default: the teach start, moved by the
    offset); ``water`` is the boat's environment; ``time_limit_factor`` bounds a repeat to
    that many times the teach duration plus 20 s; ``slip_sigma`` is the ground robot's wheel
    slip and ``motor_tau_s`` its motors' first-order time constant (0: no lag); ``latency_s``
    is the delay from a frame's capture to the application of the command computed from it
    (the robot keeps the previous command meanwhile; 0: applied at once). ``obstacle`` is a
    person who moves during repeats (:mod:`snapnav.sim.obstacles`; None: nobody);
    ``footprint_m`` the ground robot's (front, rear, half width) from its origin, for the
    ground-truth clearance (the defaults of the arbiter's ``ObstacleConfig``: front 0.25 m,
    width 0.45 m);
    ``repeat_appearance`` is how the repeat runs look different from the teach run (light,
    exposure, season: :mod:`snapnav.sim.appearance`; default the same). ``boat_physics`` is the
    simulated boat's own mass, drag and thrust lag (:class:`~snapnav.sim.dynamics.BoatPhysics`;
    None: the default catamaran), for boats the arbiter's model was not made for;
    ``twist_only`` drives the robot by ``twist_robot`` alone, ignoring ``actuators`` (a boat
    wired through ``cmd_vel``, its driver's steady-state inverse making the thrusts), in the
    teach run as in the repeats. ``teach_to_rest``: after the script the operator brakes until
    the robot is at rest (:func:`~snapnav.sim.operator.brake_stick`) before the teach run
    stops, as a person docking a boat does — a boat told to stop coasts on, and a path taught
    while it still moves ends short of where the boat comes to rest.
    """

    name: str
    world: str
    robot: RobotType
    camera: CameraModel
    start: Pose2D
    script: tuple[Segment, ...]
    camera_hz: float = 10.0
    sensor: SensorConfig = field(default_factory=SensorConfig)
    water: Water = field(default_factory=Water.calm)
    repeat_start: Pose2D | None = None
    time_limit_factor: float = 3.0
    slip_sigma: float = 0.02  # the ground robot's wheel slip (DiffDriveParams.slip_sigma)
    description: str = ""
    motor_tau_s: float = 0.0  # DiffDrivePhysics.motor_tau_s
    latency_s: float = 0.0  # image → command latency (the runner's command queue)
    obstacle: ObstacleScript | None = None
    footprint_m: tuple[float, float, float] = (0.25, 0.2, 0.225)
    repeat_appearance: Appearance = field(default_factory=Appearance)
    boat_physics: BoatPhysics | None = None
    twist_only: bool = False
    teach_to_rest: bool = False

    def with_(self, **changes: object) -> Scenario:
        """A copy with some fields changed."""
        return replace(self, **changes)  # type: ignore[arg-type]


def office(speed_mps: float = 0.3) -> Scenario:
    """The office U. ``speed_mps`` is the taught speed on the straight legs; the arcs (radius
    1 m) are driven at no more than 0.3 m/s, so that their turn rate stays below theta first's
    k6 = 0.45 rad/s."""
    v, va = speed_mps, min(speed_mps, 0.3)
    name = "office" if speed_mps == 0.3 else f"office@{speed_mps:g}"
    return Scenario(
        name=name, world="office", robot="diff_drive", camera=ground_camera(),
        start=Pose2D(1.2, 1.2, 0.0),
        script=(
            straight(4.2, v), arc(math.pi / 2, 1.0, va), straight(2.4, v),
            arc(math.pi / 2, 1.0, va), straight(3.0, v),
        ),
        description="indoor U-shaped path of about 13 m",
    )  # fmt: skip


def twin_walls() -> Scenario:
    return Scenario(
        name="twin_walls", world="twin_walls", robot="diff_drive", camera=ground_camera(),
        start=Pose2D(0.0, 0.0, 0.0),
        script=(
            straight(1.7, 0.25), turn_in_place(-math.pi / 2, 0.8), straight(4.45, 0.25),
            turn_in_place(math.pi / 2, 0.8), straight(2.5, 0.25),
        ),
        repeat_start=Pose2D(1.8, 0.0, 0.0), slip_sigma=0.0,
        description="two identical walls; the repeat starts closer to wall 1 than taught",
    )  # fmt: skip


def harbor() -> Scenario:
    v = 0.4
    return Scenario(
        name="harbor", world="harbor", robot="boat", camera=boat_camera(),
        start=Pose2D(0.0, -1.0, 0.0),
        script=(
            straight(1.0, v), arc(0.35, 6.0, v), arc(-0.35, 6.0, v), straight(14.0, v),
        ),
        description="boat from open water into the boathouse, about 13 m",
    )  # fmt: skip


def harbor_short() -> Scenario:
    return Scenario(
        name="harbor_short", world="harbor", robot="boat",
        camera=half_resolution(boat_camera()), start=Pose2D(8.5, -0.85, 0.0),
        script=(straight(6.0, 0.4),), time_limit_factor=2.5,
        description="the boat's last 4 m into the boathouse (CI)",
    )  # fmt: skip


def mini() -> Scenario:
    return Scenario(
        name="mini", world="mini", robot="diff_drive", camera=half_resolution(ground_camera()),
        start=Pose2D(0.4, 0.0, 0.0), script=(straight(2.2, 0.25),),
        time_limit_factor=2.5, description="2.2 m straight towards a photo wall (CI)",
    )  # fmt: skip


#: The scenarios by name.
SCENARIOS: dict[str, Callable[[], Scenario]] = {
    "office": office,
    "twin_walls": twin_walls,
    "harbor": harbor,
    "harbor_short": harbor_short,
    "mini": mini,
}


def person_trigger_m(kind: str, speed_mps: float, walk_mps: float) -> float:
    """:func:`snapnav.sim.obstacles.trigger_m` with the ground robot's defaults (front 0.25 m,
    corridor half width 0.325 m, ``ObstacleConfig``'s stopping distance at ``speed_mps``): the
    person steps into the corridor 0.1 m beyond the robot's stopping distance.

    >>> round(person_trigger_m("crossing", 0.3, 0.4), 2)
    1.57
    >>> round(person_trigger_m("standing", 0.5, 0.8), 2)
    1.57
    """
    from snapnav.core.arbiter.config import ObstacleConfig
    from snapnav.core.arbiter.safety import stopping_distance

    stopping = stopping_distance(speed_mps, ObstacleConfig())
    return trigger_m(kind, speed_mps, walk_mps, stopping_m=stopping)  # type: ignore[arg-type]


#: How the person walks: crossing slowly (0.4 m/s: 2.4 s inside the corridor), stepping onto the
#: path at 0.8 m/s to stand there.
WALK_MPS = {"crossing": 0.4, "standing": 0.8}

#: Where a person meets the robot in each world: a point of the taught path, the path's heading
#: there and the script's settings per kind (the trigger distance for the world's taught speed,
#: :func:`person_trigger_m`). In ``office`` it is the first leg, 2.4 m from the start; the person
#: waits on the right (south) of the path and leaves, or ends its crossing, on the left, short of
#: the crate; the standing one stays 10 s. In ``mini`` (the CI world, 0.25 m/s) it is 1.7 m into
#: the 2.2 m straight, with a 4 s stand.
OBSTACLE_SPOTS: dict[str, tuple[tuple[float, float], float, dict[str, dict[str, float]]]] = {
    "office": (
        (3.6, 1.2), 0.0,
        {"crossing": {"trigger_m": person_trigger_m("crossing", 0.3, 0.4), "walk_mps": 0.4},
         "standing": {"trigger_m": person_trigger_m("standing", 0.3, 0.8), "walk_mps": 0.8,
                      "stand_s": 10.0}},
    ),
    "mini": (
        (2.1, 0.0), 0.0,
        {"crossing": {"trigger_m": person_trigger_m("crossing", 0.25, 0.4), "walk_mps": 0.4},
         "standing": {"trigger_m": person_trigger_m("standing", 0.25, 0.8), "walk_mps": 0.8,
                      "stand_s": 4.0}},
    ),
}  # fmt: skip


def with_obstacle(scenario: Scenario, kind: str, **overrides: Any) -> Scenario:
    """``scenario`` with a person ``kind`` (``"crossing"`` or ``"standing"``) on its path at the
    world's :data:`OBSTACLE_SPOTS` entry; ``overrides`` change the :class:`ObstacleScript`."""
    if kind not in OBSTACLE_KINDS:
        raise InputError(f"obstacle must be one of {', '.join(OBSTACLE_KINDS)}, got {kind!r}")
    if scenario.world not in OBSTACLE_SPOTS:
        raise InputError(
            f"no obstacle spot in world {scenario.world!r}; worlds with one: "
            f"{', '.join(OBSTACLE_SPOTS)}"
        )
    spot, heading, settings = OBSTACLE_SPOTS[scenario.world]
    script = ObstacleScript(kind, spot, heading, **{**settings[kind], **overrides})
    return scenario.with_(obstacle=script, name=f"{scenario.name}+{kind}")


def make_scenario(name: str) -> Scenario:
    """The scenario ``name``: one of :data:`SCENARIOS`, or a procedural one named
    ``proc:KIND:SEED[:VARIATION]`` (see :func:`snapnav.sim.procedural.scenario_from_name`), or a
    procedural harbour ``harbor:SEED`` (:mod:`snapnav.sim.procedural.harbors`)."""
    if name.startswith("proc:"):
        from snapnav.sim.procedural import scenario_from_name

        return scenario_from_name(name)
    if name.startswith("harbor:"):
        from snapnav.sim.procedural.harbors import harbor_scenario, parse_harbor_name

        seed, twist_only = parse_harbor_name(name)
        return harbor_scenario(seed, twist_only=twist_only)
    try:
        return SCENARIOS[name]()
    except KeyError:
        raise InputError(f"unknown scenario {name!r}; choose from {', '.join(SCENARIOS)}") from None
