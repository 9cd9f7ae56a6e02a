"""Procedural harbours: a random lake, boathouse, far shore, S-shaped approach and boat.

The one ``harbor`` world is a single lake, boathouse and boat; a boat controller that works only
there is tuned to it. A procedural harbour ``harbor:SEED`` is a pure function of its seed:

- the **approach** the operator drives (stick speed 0.35–0.5 m/s): a lead-in of 1–3 m, a turn
  of ±(1.2–2.0) rad asked on a 2.5–4 m radius, a turn back of 0.8–1.2 times that on another,
  and a run-in of 10–18 m. The boat turns at about a third of what the stick asks (the teach
  run's thrusts come from the arbiter's ``BoatModel``, which underestimates the yaw drag) and
  makes about two thirds of its speed, so what it drives is an S of 14–25 m through the water,
  1–3 m to the side, headings up to 16–33° (seeds 0–11) — a person steering until the boat
  turns;
- the **boat** (:class:`~snapnav.sim.dynamics.BoatPhysics`): masses and inertias × 0.8–2.5
  (36–112 kg where the default catamaran has 45), every drag coefficient × 0.5–1.5, the thrust
  limit × 0.8–1.5 and a thrust lag of 0–1 s — a boat the arbiter's ``BoatModel`` was not made
  for;
- the **boathouse**, placed where the taught approach ends (the approach is driven through
  the boat's dynamics, camera-free, to find that pose: :meth:`HarborPlan.end_pose`), its axis
  along the boat's heading there, the boat stopping 1–2 m before its back wall: 3.2–5 m wide,
  4–6 m deep, 2.5–3.5 m high, its inside darker (× 0.35–0.8) than its facade (a photograph
  of brick, grass, gravel, coffee beans or text), its inner walls photo mosaics of the plan's
  own seeds in rows of about 0.5 m;
- the **far shore**: 10–18 buildings and hills 40–150 m away at random bearings (beyond the
  depth sensor's range), each a photo mosaic, and 0–4 moored boats (boxes) 8–20 m beside the
  start's heading, so the scenery differs in layout, distance and texture from seed to seed.

:func:`harbor_scenario` is the boat :class:`~snapnav.sim.scenarios.Scenario` (camera 10, 15 or
30 Hz); ``snapnav sim harbor:7`` and ``make_scenario("harbor:7")`` use it, and
``bench/harbor_generalize.py`` measures the boat's repeat over many of them.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from snapnav.errors import InputError
from snapnav.sim import textures
from snapnav.sim.dynamics import BoatPhysics, BoatPlant, Water
from snapnav.sim.operator import Operator, Segment, arc, brake_stick, braking, straight
from snapnav.sim.poses import Pose2D
from snapnav.sim.worlds import SceneBuilder, World

if TYPE_CHECKING:
    from snapnav.sim.scenarios import Scenario

#: The random stream of the harbour plans (apart from the ground worlds' streams).
_HARBOR_STREAM = 77
#: The facades' photographs (a brick-like, plank-like or stone-like surface).
_FACADES = ("brick", "grass", "gravel", "coffee", "text")
CAMERA_HZ = (10.0, 15.0, 30.0)


@dataclass(frozen=True)
class Shore:
    """One far-shore building or hill: bearing (rad) and distance (m) from the start, width and
    height (m), and its mosaic's seed."""

    bearing_rad: float
    distance_m: float
    width_m: float
    height_m: float
    seed: int


@dataclass(frozen=True)
class HarborPlan:
    """Everything random about one procedural harbour (see the module docstring)."""

    seed: int
    speed_mps: float
    lead_m: float
    turn1_rad: float
    radius1_m: float
    turn2_rad: float
    radius2_m: float
    run_in_m: float
    mass_factor: float
    drag_factor: float
    thrust_factor: float
    thrust_lag_s: float
    house_half_width_m: float
    house_depth_m: float
    house_height_m: float
    house_gap_m: float
    darkness: float
    facade: str
    shore: tuple[Shore, ...]
    moored: tuple[tuple[float, float, float], ...]  # (along m, beside m, yaw rad) from the start
    camera_hz: float
    twist_only: bool = False  # taught and repeated through cmd_vel (Scenario.twist_only)

    @property
    def name(self) -> str:
        return f"harbor:{self.seed}" + (":twist" if self.twist_only else "")

    def script(self) -> tuple[Segment, ...]:
        """The operator's approach (stick segments). Through ``cmd_vel`` (``twist_only``) the
        boat turns as much as the stick asks, so the operator asks a third of the turns."""
        v = self.speed_mps
        k = 1.0 / 3.0 if self.twist_only else 1.0
        return (
            straight(self.lead_m, v),
            arc(k * self.turn1_rad, self.radius1_m, v),
            arc(k * self.turn2_rad, self.radius2_m, v),
            straight(self.run_in_m, v),
        )

    def physics(self) -> BoatPhysics:
        """This harbour's boat: the default catamaran scaled (module docstring)."""
        hull = BoatPhysics().scaled(self.mass_factor, self.drag_factor, self.thrust_factor)
        return replace(hull, thrust_lag_s=self.thrust_lag_s)

    def end_pose(self) -> Pose2D:
        """Where the taught approach ends: the script driven through this boat's dynamics in calm
        water from the start, one camera frame at a time and through the default navigator's
        arbiter — its thrusts, or with ``twist_only`` its twist turned into thrusts by the
        boat's own steady-state inverse — as the simulator's teach run does."""
        return _end_pose(self)


@functools.lru_cache(maxsize=16)
def _end_pose(plan: HarborPlan) -> Pose2D:
    # the teach run's actuation: the default navigator's arbiter (TEACH mode) turns the stick
    # into thrusts, which the simulator applies for one frame period (runner.teach)
    from snapnav.core.arbiter import ArbiterInput, ArbiterMode
    from snapnav.core.navigator import Navigator, NavigatorConfig
    from snapnav.sim.scenarios import boat_camera

    arbiter = Navigator(boat_camera(), NavigatorConfig(variant="dense", robot="boat")).arbiter
    plant = BoatPlant(plan.physics(), Water.calm())
    plant.reset(START)
    operator = Operator(plan.script())
    dt = 1.0 / plan.camera_hz
    k = 0
    while True:
        t = k * dt
        if operator.done(t):  # then brakes to rest, as the teach run (Scenario.teach_to_rest)
            if not braking(plant.speed, t - operator.duration_s):
                break
            stick = brake_stick(plant.speed)
        else:
            stick = operator.command(t)
        command = arbiter.step(ArbiterInput(t, ArbiterMode.TEACH, operator_twist=stick))
        thrusts = None if plan.twist_only else command.actuators
        if thrusts is not None and np.size(thrusts) == 2:
            plant.step_thrust(float(thrusts[0]), float(thrusts[1]), dt)
        else:
            plant.step(np.asarray(command.twist_robot, dtype=np.float64), dt)
        k += 1
    return plant.pose


#: Where every procedural harbour's approach starts (open water, heading east).
START = Pose2D(0.0, 0.0, 0.0)


def harbor_plan(seed: int, twist_only: bool = False) -> HarborPlan:
    """The plan of harbour ``seed`` (any integer ≥ 0; the same seed, the same harbour);
    ``twist_only``: the same harbour for a boat wired through ``cmd_vel`` (the teach run drives
    it by the twist, so its approach, and the boathouse at its end, lie elsewhere)."""
    if seed < 0:
        raise InputError(f"a harbour's seed must be ≥ 0, got {seed}")
    rng = np.random.default_rng((int(seed), _HARBOR_STREAM))
    turn1 = float(rng.choice((-1.0, 1.0)) * rng.uniform(1.2, 2.0))
    shore = tuple(
        Shore(
            bearing_rad=float(rng.uniform(-math.pi, math.pi)),
            distance_m=float(rng.uniform(40.0, 150.0)),
            width_m=float(rng.uniform(12.0, 40.0)),
            height_m=float(rng.uniform(5.0, 20.0)),
            seed=int(rng.integers(1 << 20)),
        )
        for _ in range(int(rng.integers(10, 19)))
    )
    moored = tuple(
        (
            float(rng.uniform(2.0, 10.0)),
            float(rng.choice((-1.0, 1.0)) * rng.uniform(8.0, 20.0)),
            float(rng.uniform(-math.pi, math.pi)),
        )
        for _ in range(int(rng.integers(0, 5)))
    )
    return HarborPlan(
        seed=int(seed),
        speed_mps=float(rng.uniform(0.35, 0.5)),
        lead_m=float(rng.uniform(1.0, 3.0)),
        turn1_rad=turn1,
        radius1_m=float(rng.uniform(2.5, 4.0)),
        turn2_rad=-turn1 * float(rng.uniform(0.8, 1.2)),
        radius2_m=float(rng.uniform(2.5, 4.0)),
        run_in_m=float(rng.uniform(10.0, 18.0)),
        mass_factor=float(rng.uniform(0.8, 2.5)),
        drag_factor=float(rng.uniform(0.5, 1.5)),
        thrust_factor=float(rng.uniform(0.8, 1.5)),
        thrust_lag_s=float(rng.uniform(0.0, 1.0)),
        house_half_width_m=float(rng.uniform(1.6, 2.5)),
        house_depth_m=float(rng.uniform(4.0, 6.0)),
        house_height_m=float(rng.uniform(2.5, 3.5)),
        house_gap_m=float(rng.uniform(1.0, 2.0)),
        darkness=float(rng.uniform(0.35, 0.8)),
        facade=str(rng.choice(_FACADES)),
        shore=shore,
        moored=moored,
        camera_hz=float(rng.choice(CAMERA_HZ)),
        twist_only=twist_only,
    )


def _local(end: Pose2D, ahead: float, left: float) -> tuple[float, float]:
    """The point ``ahead`` m along the end pose's heading and ``left`` m to its left."""
    c, s = math.cos(end.yaw), math.sin(end.yaw)
    return (end.x + ahead * c - left * s, end.y + ahead * s + left * c)


def build_harbor(plan: HarborPlan) -> World:
    """The :class:`World` of a harbour plan."""
    end = plan.end_pose()
    sb = SceneBuilder(plan.name, extent_m=100.0, near_m=0.05, far_m=400.0)
    sb.lighting(ambient=0.45, headlight=0.45)
    sb.sky(top=(0.35, 0.55, 0.85), horizon=(0.85, 0.9, 0.95))
    water = sb.material("water", textures.water(seed=plan.seed % 997 + 3),
                        texrepeat=(0.25, 0.25), texuniform=True)  # fmt: skip
    sb.floor(water, (end.x / 2, end.y / 2), (250.0, 250.0))
    back, hw, h = plan.house_gap_m, plan.house_half_width_m, plan.house_height_m
    front = back - plan.house_depth_m
    dark = (plan.darkness, plan.darkness, plan.darkness, 1.0)
    # photo mosaics in rows of about 0.5 m, so that a view from a metre away (about 1.1 m of
    # wall) holds several tiles: with rows of 1.5 m one flat tile can fill the whole view
    px_m = 800 / h
    width_px = int(min(1600, px_m * plan.house_depth_m))
    seeds = [plan.seed * 10 + k for k in range(3)]
    inside = [sb.material(f"bh_{k}", textures.mosaic(w, 800, seed=s, row_height_px=int(px_m / 2)),
                          rgba=dark)
              for k, (w, s) in enumerate(zip((int(px_m * 2 * hw), width_px, width_px), seeds,
                                             strict=True))]  # fmt: skip
    facade = sb.material("bh_out", textures.photo(plan.facade), texrepeat=(0.5, 0.5),
                         texuniform=True)  # fmt: skip
    bl, br = _local(end, back, hw), _local(end, back, -hw)
    fl, fr = _local(end, front, hw), _local(end, front, -hw)
    sb.wall(bl, br, 0, h, inside[0])  # back wall, seen from the opening
    sb.wall(fl, bl, 0, h, inside[1])  # left wall, seen from inside
    sb.wall(br, fr, 0, h, inside[2])  # right wall
    ol, or_ = _local(end, back, hw + 0.05), _local(end, back, -hw - 0.05)
    ofl, ofr = _local(end, front, hw + 0.05), _local(end, front, -hw - 0.05)
    sb.wall(ol, ofl, 0, h, facade)  # outer faces
    sb.wall(ofr, or_, 0, h, facade)
    sb.wall(_local(end, front, hw + 1.5), ofl, 0, h, facade)  # the facade beside the opening
    sb.wall(ofr, _local(end, front, -hw - 1.5), 0, h, facade)
    roof = sb.material("roof", textures.paint(64, 64, (90, 70, 60)))
    cx, cy = _local(end, (back + front) / 2, 0.0)
    sb.box((cx, cy, h + 0.1), (plan.house_depth_m / 2 + 0.1, hw + 0.2, 0.1), roof,
           yaw_rad=end.yaw)  # fmt: skip
    for i, sh in enumerate(plan.shore):
        x, y = sh.distance_m * math.cos(sh.bearing_rad), sh.distance_m * math.sin(sh.bearing_rad)
        mat = sb.material(f"shore{i}", textures.mosaic(
            480, int(480 * sh.height_m / sh.width_m) + 8, seed=sh.seed))  # fmt: skip
        sb.box((x, y, sh.height_m / 2), (1.5, sh.width_m / 2, sh.height_m / 2), mat,
               yaw_rad=sh.bearing_rad)  # fmt: skip
    for i, (along, beside, yaw) in enumerate(plan.moored):
        mat = sb.material(f"moored{i}", textures.mosaic(240, 96, seed=plan.seed * 31 + i))
        sb.box((along, beside, 0.4), (2.0, 0.8, 0.4), mat, yaw_rad=yaw)
    return sb.build(
        f"procedural harbour {plan.seed}: a {2 * hw:.1f} m wide boathouse after an S-shaped "
        f"approach, {len(plan.shore)} far-shore buildings, a {plan.mass_factor:.1f}× heavy boat"
    )


@functools.lru_cache(maxsize=8)
def harbor_world(seed: int, twist_only: bool = False) -> World:
    """The world ``harbor:SEED`` (``harbor:SEED:twist`` with ``twist_only``; cached)."""
    return build_harbor(harbor_plan(seed, twist_only))


def parse_harbor_name(name: str) -> tuple[int, bool]:
    """``harbor:SEED`` → (SEED, False), ``harbor:SEED:twist`` → (SEED, True); a clear error
    for anything else."""
    parts = name.split(":")
    if len(parts) not in (2, 3) or parts[0] != "harbor" or parts[2:] not in ([], ["twist"]):
        raise InputError(f"a procedural harbour is named harbor:SEED[:twist], got {name!r}")
    try:
        seed = int(parts[1])
    except ValueError:
        raise InputError(f"the seed of {name!r} must be an integer") from None
    if seed < 0:
        raise InputError(f"the seed of {name!r} must be ≥ 0")
    return seed, len(parts) == 3


def harbor_scenario(seed: int, half_resolution: bool = False, twist_only: bool = False) -> Scenario:
    """The boat :class:`~snapnav.sim.scenarios.Scenario` of harbour ``seed``: its world, approach,
    boat (``boat_physics``) and camera rate; ``half_resolution`` renders at 320×240;
    ``twist_only``: the boat wired through ``cmd_vel`` (``Scenario.twist_only``), taught and
    repeated so, in its own version of the harbour (``harbor:SEED:twist``)."""
    from snapnav.sim.scenarios import Scenario, boat_camera
    from snapnav.sim.scenarios import half_resolution as half

    plan = harbor_plan(seed, twist_only)
    cam = boat_camera()
    return Scenario(
        name=plan.name, world=plan.name, robot="boat", camera=half(cam) if half_resolution else cam,
        start=START, script=plan.script(), camera_hz=plan.camera_hz,
        boat_physics=plan.physics(), twist_only=twist_only, teach_to_rest=True,
        description=f"procedural harbour {seed}: an S-shaped approach into a boathouse",
    )  # fmt: skip
