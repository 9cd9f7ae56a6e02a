"""Procedurally generated evaluation worlds, each with a taught route, and robot/sensor variation.

A world is named ``proc:KIND:SEED`` and is a pure function of (kind, seed): the same name always
gives the same MJCF, textures, route and start. Kinds:

- ``corridor`` — a straight or L-shaped corridor 2–3 m wide, 2.5 m high, its walls papered with
  fixed-length photo panels (1–2 m) taken in a cycle from a small pool (2–4 textures), so the same
  panel returns every few metres; some panels are plain. The route runs along the centre line (a
  90° arc of radius 0.8–1.5 m at the corner) and stops 0.8–3 m before the end wall.
- ``hall`` — a large plain room whose walls lie 1.5–5 m beyond the route's bounding box (so far
  walls are often beyond the 4 m depth range), with sparse posters on the walls and 3–7 textured
  boxes, posters and boxes sharing a pool of 2–4 textures.
- ``open`` — outdoor-like: a grass or gravel ground under a sky, 10–20 boxes and posters at
  1–8 m from the route (many beyond 4 m) sharing a pool of 3–5 textures, and a few large
  buildings 15–30 m away.

Textures are photographs from :mod:`snapnav.sim.textures` (random crops, some recoloured: channel
permutations, hue shifts, contrast/gamma changes) or photo mosaics. **Repetition is deliberate**:
every texture of a world's pool is used on several surfaces along the route.

Routes (hall, open) are random sequences of straights (1.5–3.5 m) and arcs (40–100°, radius
1–2.5 m) of 8–15 m in total, rejected when they come back within 2 m of themselves or turn
more than 200° overall; corridors have a straight or straight–arc–straight route of 8–15 m.
Everything is placed around the route so that every wall and object keeps at least
:data:`CLEARANCE_M` from it (:func:`clearance`).

:class:`Variation` is the robot and sensor variation of one run (camera rate, image → command
latency, motor time constant, wheel slip, teach speed); :meth:`Variation.sample` draws it from a
seed and :meth:`Variation.fixed` is the reference condition (10 Hz camera, 0.15 s motor lag, 3 %
slip, taught at 0.35 m/s, no latency). :func:`procedural_scenario` combines a world and a
variation into a :class:`~snapnav.sim.scenarios.Scenario`; :func:`scenario_from_name` reads
``proc:KIND:SEED[:sampled|fixed|nominal]`` (default ``sampled``).
"""

from snapnav.sim.procedural.build import (
    build_world,
    make_texture,
    parse_name,
    world,
    world_from_name,
)
from snapnav.sim.procedural.plans import (
    CLEARANCE_M,
    KINDS,
    Block,
    Kind,
    Plan,
    Surface,
    clearance,
    plan,
)
from snapnav.sim.procedural.routes import Leg, driven_route, route_points, truncate
from snapnav.sim.procedural.scenario import procedural_scenario, scenario_from_name
from snapnav.sim.procedural.variation import Variation

__all__ = [
    "CLEARANCE_M",
    "KINDS",
    "Block",
    "Kind",
    "Leg",
    "Plan",
    "Surface",
    "Variation",
    "build_world",
    "clearance",
    "driven_route",
    "make_texture",
    "parse_name",
    "plan",
    "procedural_scenario",
    "route_points",
    "scenario_from_name",
    "truncate",
    "world",
    "world_from_name",
]
