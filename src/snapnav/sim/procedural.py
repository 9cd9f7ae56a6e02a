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

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any, Literal

import cv2
import numpy as np
from numpy.typing import NDArray

from snapnav.errors import InputError
from snapnav.sim import textures
from snapnav.sim.operator import Operator, Segment, arc, straight
from snapnav.sim.poses import Pose2D
from snapnav.sim.scenarios import Scenario, ground_camera
from snapnav.sim.scenarios import half_resolution as half_resolution_camera
from snapnav.sim.worlds import PX_PER_M, SceneBuilder, World

FloatArray = NDArray[np.float64]
RGB = NDArray[np.uint8]

Kind = Literal["corridor", "hall", "open"]
KINDS: tuple[Kind, ...] = ("corridor", "hall", "open")

#: Least distance (m) from the route to any wall or object.
CLEARANCE_M = 0.7

_KIND_CODE = {"corridor": 1, "hall": 2, "open": 3}
_VARIATION_STREAM = 99

Point = tuple[float, float]


# --------------------------------------------------------------------------------------------------
# Variation of robot and sensor
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Variation:
    """Robot and sensor variation of one run; the defaults are the simulator's nominal robot.

    ``camera_hz`` → :attr:`Scenario.camera_hz`; ``latency_s`` → :attr:`Scenario.latency_s` (the
    command computed from a frame is applied that long after its capture); ``motor_tau_s`` →
    :attr:`Scenario.motor_tau_s` (first-order lag of the wheel speeds); ``slip_sigma`` →
    :attr:`Scenario.slip_sigma`; ``teach_speed_mps`` — the operator's speed on every segment.
    """

    camera_hz: float = 10.0
    latency_s: float = 0.0
    motor_tau_s: float = 0.0
    slip_sigma: float = 0.02
    teach_speed_mps: float = 0.3

    #: Ranges :meth:`sample` draws from (documented in docs/simulator.md).
    CAMERA_HZ = (10.0, 15.0, 30.0)
    LATENCY_S = (0.0, 0.1)
    MOTOR_TAU_S = (0.05, 0.3)
    SLIP_SIGMA = (0.0, 0.05)
    TEACH_SPEED_MPS = (0.2, 0.8)

    def __post_init__(self) -> None:
        if not (self.camera_hz > 0 and math.isfinite(self.camera_hz)):
            raise InputError(f"camera_hz must be positive, got {self.camera_hz}")
        for name in ("latency_s", "motor_tau_s", "slip_sigma"):
            v = getattr(self, name)
            if not (v >= 0 and math.isfinite(v)):
                raise InputError(f"Variation.{name} must be finite and ≥ 0, got {v}")
        if not 0 < self.teach_speed_mps <= 1.0:
            raise InputError(f"teach speed must be in (0, 1] m/s, got {self.teach_speed_mps}")

    @classmethod
    def sample(cls, seed: int) -> Variation:
        """A variation drawn from the ranges above (uniform; the camera rate from its three)."""
        rng = np.random.default_rng((int(seed), _VARIATION_STREAM))
        return cls(
            camera_hz=float(rng.choice(cls.CAMERA_HZ)),
            latency_s=round(float(rng.uniform(*cls.LATENCY_S)), 3),
            motor_tau_s=round(float(rng.uniform(*cls.MOTOR_TAU_S)), 3),
            slip_sigma=round(float(rng.uniform(*cls.SLIP_SIGMA)), 4),
            teach_speed_mps=round(float(rng.uniform(*cls.TEACH_SPEED_MPS)), 3),
        )

    @classmethod
    def fixed(cls) -> Variation:
        """The reference condition: 10 Hz camera, τ = 0.15 s, 3 % slip, 0.35 m/s, no latency."""
        return cls(
            camera_hz=10.0, latency_s=0.0, motor_tau_s=0.15, slip_sigma=0.03, teach_speed_mps=0.35
        )

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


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


# --------------------------------------------------------------------------------------------------
# Plans: what goes where (cheap, no textures)
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Surface:
    """A textured vertical rectangle a → b (x, y), heights z0..z1, facing the route."""

    a: Point
    b: Point
    z0: float
    z1: float
    texture: str
    plot: bool = True


@dataclass(frozen=True)
class Block:
    """A box: centre (x, y, z), half sizes, yaw, texture."""

    center: tuple[float, float, float]
    half: tuple[float, float, float]
    yaw_rad: float
    texture: str


@dataclass(frozen=True)
class Plan:
    """A procedural world before its textures are made: route, surfaces, boxes, texture recipes.

    ``textures`` maps a texture name to its recipe (kind, seed, width px, height px); surfaces
    and blocks name the texture they wear, so a name worn several times is a repeated texture.
    """

    kind: Kind
    seed: int
    start: Pose2D
    legs: tuple[Leg, ...]
    surfaces: tuple[Surface, ...]
    blocks: tuple[Block, ...]
    textures: tuple[tuple[str, tuple[str, int, int, int]], ...]
    ground: str  # "floor" (indoor, with ceiling at ceiling_m) or "grass" / "gravel"
    ceiling_m: float | None
    extent_m: float
    description: str

    @property
    def name(self) -> str:
        return f"proc:{self.kind}:{self.seed}"

    @property
    def route_length_m(self) -> float:
        return float(sum(leg.length_m for leg in self.legs))

    def script(self, speed_mps: float, route_m: float | None = None) -> tuple[Segment, ...]:
        """The operator's teach script at ``speed_mps`` (only the first ``route_m`` metres of
        the route when given)."""
        return tuple(leg.segment(speed_mps) for leg in truncate(self.legs, route_m))

    def route(self, step_m: float = 0.05) -> FloatArray:
        """The ideal route (N×3)."""
        return route_points(self.start, self.legs, step_m)

    def texture_uses(self) -> dict[str, int]:
        """How many surfaces and boxes wear each texture."""
        uses: dict[str, int] = {}
        for tex in [s.texture for s in self.surfaces] + [b.texture for b in self.blocks]:
            uses[tex] = uses.get(tex, 0) + 1
        return uses

    def obstacles(self) -> list[FloatArray]:
        """Every wall (2-point polyline) and box footprint (closed polygon) as point arrays."""
        out = [np.array([s.a, s.b], dtype=np.float64) for s in self.surfaces]
        for b in self.blocks:
            c, s = math.cos(b.yaw_rad), math.sin(b.yaw_rad)
            hx, hy = b.half[0], b.half[1]
            corners = [
                (b.center[0] + c * px - s * py, b.center[1] + s * px + c * py)
                for px, py in ((hx, hy), (-hx, hy), (-hx, -hy), (hx, -hy), (hx, hy))
            ]
            out.append(np.array(corners, dtype=np.float64))
        return out


def _seg_dist(p: FloatArray, a: FloatArray, b: FloatArray) -> FloatArray:
    """Distance of points p (N×2) to the segment a–b."""
    d = b - a
    L2 = float(d @ d)
    t = np.zeros(len(p)) if L2 == 0 else np.clip((p - a) @ d / L2, 0.0, 1.0)
    return np.asarray(np.linalg.norm(p - (a + t[:, None] * d), axis=1), dtype=np.float64)


def clearance(plan: Plan, route: Any | None = None) -> float:
    """Least distance (m) from the route (default: the plan's ideal route; or any N×2/N×3
    trajectory) to any wall or box edge."""
    pts = np.asarray(plan.route() if route is None else route, dtype=np.float64)[:, :2]
    best = math.inf
    for poly in plan.obstacles():
        for i in range(len(poly) - 1):
            best = min(best, float(_seg_dist(pts, poly[i], poly[i + 1]).min()))
    return best


def _distance_to(route_xy: FloatArray, q: Sequence[float]) -> float:
    return float(np.linalg.norm(route_xy - np.asarray(q[:2]), axis=1).min())


def _face_route(a: Point, b: Point, route_xy: FloatArray) -> tuple[Point, Point]:
    """(a, b) or (b, a): the order that makes the surface face the nearest route point."""
    mid = np.array([(a[0] + b[0]) / 2, (a[1] + b[1]) / 2])
    near = route_xy[int(np.argmin(np.linalg.norm(route_xy - mid, axis=1)))]
    tx, ty = b[0] - a[0], b[1] - a[1]
    normal = np.array([ty, -tx])  # the side SceneBuilder.wall is seen from
    return (a, b) if float(normal @ (near - mid)) >= 0 else (b, a)


def _pool(
    rng: np.random.Generator, prefix: str, n: int, w_px: int, h_px: int
) -> list[tuple[str, tuple[str, int, int, int]]]:
    kinds = ("photo", "recolour", "mosaic")
    return [
        (f"{prefix}{i}", (str(rng.choice(kinds)), int(rng.integers(1 << 30)), w_px, h_px))
        for i in range(n)
    ]


def _panelled_wall(
    a: Point, b: Point, height: float, panel_m: float, pool: Sequence[str], phase: int,
    rng: np.random.Generator, route_xy: FloatArray, extra: dict[str, tuple[str, int, int, int]],
) -> list[Surface]:  # fmt: skip
    """Split a wall into panels of ``panel_m`` wearing the pool in a cycle (some plain)."""
    length = math.hypot(b[0] - a[0], b[1] - a[1])
    tx, ty = (b[0] - a[0]) / length, (b[1] - a[1]) / length
    out: list[Surface] = []
    n_full = int(length // panel_m)
    for i in range(n_full + 1):
        s0, s1 = i * panel_m, min(length, (i + 1) * panel_m)
        if s1 - s0 < 1e-6:
            continue
        p0 = (a[0] + tx * s0, a[1] + ty * s0)
        p1 = (a[0] + tx * s1, a[1] + ty * s1)
        if i == n_full or rng.uniform() < 0.15:  # partial last panel, and some plain ones
            tex = f"plain{int(rng.integers(3))}"
            extra.setdefault(tex, ("plain", int(rng.integers(1 << 30)), 128, 128))
        else:
            tex = pool[(i + phase) % len(pool)]
        q0, q1 = _face_route(p0, p1, route_xy)
        out.append(Surface(q0, q1, 0.0, height, tex, plot=True))
    return out


def _corridor(seed: int) -> Plan:
    rng = np.random.default_rng((seed, _KIND_CODE["corridor"]))
    W, Z = float(rng.uniform(2.0, 3.0)), 2.5
    total = float(rng.uniform(8.0, 15.0))
    shaped = bool(rng.uniform() < 0.6)
    panel_m = float(rng.uniform(1.0, 2.0))
    end_gap = float(rng.uniform(0.8, 3.0))
    back = 1.0
    if shaped:
        side = float(rng.choice((-1.0, 1.0)))
        r = float(rng.uniform(0.8, min(1.5, W / 2 + 0.2)))
        rest = total - math.pi / 2 * r
        a_len = float(rng.uniform(0.35, 0.65)) * rest
        legs: tuple[Leg, ...] = (
            Leg(a_len),
            Leg(math.pi / 2 * r, side * math.pi / 2),
            Leg(rest - a_len),
        )
        xc = a_len + r  # centre line of leg 2
        y_end = side * (r + rest - a_len + end_gap)
        h = W / 2
        # outer and inner walls (for a left turn: outer is y = −h then x = xc + h)
        walls = [
            ((-back, -side * h), (xc + h, -side * h)),
            ((xc + h, -side * h), (xc + h, y_end)),
            ((-back, side * h), (xc - h, side * h)),
            ((xc - h, side * h), (xc - h, y_end)),
        ]
        ends = [((-back, -h), (-back, h)), ((xc - h, y_end), (xc + h, y_end))]
        desc = f"L-shaped corridor {W:.1f} m wide, {'left' if side > 0 else 'right'} turn"
    else:
        legs = (Leg(total),)
        h = W / 2
        x_end = total + end_gap
        walls = [((-back, -h), (x_end, -h)), ((-back, h), (x_end, h))]
        ends = [((-back, -h), (-back, h)), ((x_end, -h), (x_end, h))]
        desc = f"straight corridor {W:.1f} m wide"
    route_xy = route_points(Pose2D(0, 0, 0), legs)[:, :2]
    n_pool = int(rng.integers(2, 5))
    w_px, h_px = int(panel_m * PX_PER_M), int(Z * PX_PER_M)
    pool = _pool(rng, "panel", n_pool, w_px, h_px)
    names = [p[0] for p in pool]
    extra: dict[str, tuple[str, int, int, int]] = {}
    surfaces: list[Surface] = []
    for i, (a, b) in enumerate(walls):
        surfaces += _panelled_wall(
            a, b, Z, panel_m, names, int(rng.integers(n_pool)) + i, rng, route_xy, extra
        )
    end_tex = ("end", ("mosaic", int(rng.integers(1 << 30)), int(W * 150), int(Z * 150)))
    back_tex = ("back", ("plain", int(rng.integers(1 << 30)), 128, 128))
    for (a, b), tex in zip(ends, (back_tex[0], end_tex[0]), strict=True):
        q0, q1 = _face_route(a, b, route_xy)
        surfaces.append(Surface(q0, q1, 0.0, Z, tex))
    return Plan(
        kind="corridor", seed=seed, start=Pose2D(0.0, 0.0, 0.0), legs=legs,
        surfaces=tuple(surfaces), blocks=(),
        textures=(*pool, *sorted(extra.items()), end_tex, back_tex),
        ground="floor", ceiling_m=Z, extent_m=total + 5.0,
        description=(
            f"{desc}, route {total:.1f} m, {panel_m:.2f} m panels from a pool of {n_pool}"
        ),
    )  # fmt: skip


def _hall(seed: int) -> Plan:
    rng = np.random.default_rng((seed, _KIND_CODE["hall"]))
    total = float(rng.uniform(8.0, 15.0))
    legs = _random_route(rng, total)
    route_xy = route_points(Pose2D(0, 0, 0), legs)[:, :2]
    lo, hi = route_xy.min(axis=0), route_xy.max(axis=0)
    margins = rng.uniform(1.5, 5.0, size=4)  # west, east, south, north
    x0, x1 = float(lo[0] - max(margins[0], 1.5)), float(hi[0] + margins[1])
    y0, y1 = float(lo[1] - margins[2]), float(hi[1] + margins[3])
    Z = float(rng.uniform(3.0, 4.0))
    n_pool = int(rng.integers(2, 5))
    pool = _pool(rng, "poster", n_pool, 240, 300)
    names = [p[0] for p in pool]
    plain = ("wall", ("plain", int(rng.integers(1 << 30)), 128, 128))
    surfaces: list[Surface] = []
    corners = [(x0, y0), (x0, y1), (x1, y1), (x1, y0)]
    k = 0
    for i in range(4):
        a, b = corners[i], corners[(i + 1) % 4]
        q0, q1 = _face_route(a, b, route_xy)
        surfaces.append(Surface(q0, q1, 0.0, Z, plain[0]))
        # sparse posters 1 cm in front of the wall
        length = math.hypot(b[0] - a[0], b[1] - a[1])
        tx, ty = (b[0] - a[0]) / length, (b[1] - a[1]) / length
        nx, ny = -ty, tx
        mid = ((a[0] + b[0]) / 2, (a[1] + b[1]) / 2)
        if _distance_to(route_xy, (mid[0] + nx, mid[1] + ny)) > _distance_to(route_xy, mid):
            nx, ny = -nx, -ny  # inward
        s = float(rng.uniform(0.5, 2.0))
        while s < length - 1.0:
            width = float(rng.uniform(0.8, 1.6))
            if rng.uniform() < 0.6 and s + width < length - 0.3:
                p0 = (a[0] + tx * s + 0.01 * nx, a[1] + ty * s + 0.01 * ny)
                p1 = (p0[0] + tx * width, p0[1] + ty * width)
                q0, q1 = _face_route(p0, p1, route_xy)
                z0 = float(rng.uniform(0.2, 0.6))
                surfaces.append(Surface(q0, q1, z0, z0 + 1.25 * width, names[k % n_pool]))
                k += 1
            s += width + float(rng.uniform(1.0, 4.0))
    blocks: list[Block] = []
    n_blocks = int(rng.integers(3, 8))
    for _ in range(300):
        if len(blocks) >= n_blocks:
            break
        half = (float(rng.uniform(0.25, 0.6)), float(rng.uniform(0.25, 0.6)))
        hz = float(rng.uniform(0.3, 0.8))
        c = (float(rng.uniform(x0 + 0.7, x1 - 0.7)), float(rng.uniform(y0 + 0.7, y1 - 0.7)))
        if _distance_to(route_xy, c) < CLEARANCE_M + 0.3 + math.hypot(*half):
            continue
        if any(math.hypot(c[0] - o.center[0], c[1] - o.center[1]) < 1.8 for o in blocks):
            continue
        yaw = float(rng.uniform(0, math.pi))
        blocks.append(Block((c[0], c[1], hz), (half[0], half[1], hz), yaw, names[k % n_pool]))
        k += 1
    return Plan(
        kind="hall", seed=seed, start=Pose2D(0.0, 0.0, 0.0), legs=legs,
        surfaces=tuple(surfaces), blocks=tuple(blocks), textures=(*pool, plain),
        ground="floor", ceiling_m=Z, extent_m=max(x1 - x0, y1 - y0) + 4.0,
        description=(
            f"hall {x1 - x0:.1f} m × {y1 - y0:.1f} m, route {total:.1f} m, "
            f"{len(blocks)} boxes, pool of {n_pool}"
        ),
    )  # fmt: skip


def _open(seed: int) -> Plan:
    rng = np.random.default_rng((seed, _KIND_CODE["open"]))
    total = float(rng.uniform(8.0, 15.0))
    legs = _random_route(rng, total)
    route = route_points(Pose2D(0, 0, 0), legs)
    route_xy = route[:, :2]
    n_pool = int(rng.integers(3, 6))
    pool = _pool(rng, "tex", n_pool, 240, 240)
    names = [p[0] for p in pool]
    surfaces: list[Surface] = []
    blocks: list[Block] = []
    n_obj = int(rng.integers(10, 21))
    k = 0
    for _ in range(400):
        if k >= n_obj:
            break
        p = route[int(rng.integers(len(route)))]
        side = float(rng.choice((-1.0, 1.0)))
        d = float(rng.uniform(1.0, 8.0))
        ahead = float(rng.uniform(-1.0, 3.0))
        c = (
            p[0] + ahead * math.cos(p[2]) - side * d * math.sin(p[2]),
            p[1] + ahead * math.sin(p[2]) + side * d * math.cos(p[2]),
        )
        size = float(rng.uniform(0.4, 1.2))
        if _distance_to(route_xy, c) < CLEARANCE_M + 0.2 + size:
            continue
        if any(math.hypot(c[0] - b.center[0], c[1] - b.center[1]) < 1.5 for b in blocks):
            continue
        tex = names[k % n_pool]
        if rng.uniform() < 0.5:  # a poster facing the route
            near = route_xy[int(np.argmin(np.linalg.norm(route_xy - np.asarray(c), axis=1)))]
            nx, ny = near[0] - c[0], near[1] - c[1]
            n = math.hypot(nx, ny)
            tx, ty = -ny / n, nx / n
            a = (c[0] - tx * size, c[1] - ty * size)
            b = (c[0] + tx * size, c[1] + ty * size)
            q0, q1 = _face_route(a, b, route_xy)
            z0 = float(rng.uniform(0.0, 0.4))
            surfaces.append(Surface(q0, q1, z0, z0 + 1.5 * size, tex))
        else:
            hz = float(rng.uniform(0.3, 1.0))
            blocks.append(
                Block((c[0], c[1], hz), (size / 2, size / 2, hz), float(rng.uniform(0, 3)), tex)
            )
        k += 1
    far: list[Block] = []
    centre = route_xy.mean(axis=0)
    for bearing in rng.uniform(-math.pi, math.pi, size=int(rng.integers(3, 7))):
        dist = float(rng.uniform(15.0, 30.0))
        hz = float(rng.uniform(2.0, 6.0))
        c3 = (centre[0] + dist * math.cos(bearing), centre[1] + dist * math.sin(bearing), hz)
        far.append(Block(c3, (1.5, float(rng.uniform(3, 8)), hz), float(bearing), "building"))
    building = ("building", ("mosaic", int(rng.integers(1 << 30)), 320, 240))
    return Plan(
        kind="open", seed=seed, start=Pose2D(0.0, 0.0, 0.0), legs=legs,
        surfaces=tuple(surfaces), blocks=(*blocks, *far), textures=(*pool, building),
        ground=str(rng.choice(("grass", "gravel"))), ceiling_m=None, extent_m=40.0,
        description=f"open ground, route {total:.1f} m, {k} objects, pool of {n_pool}",
    )  # fmt: skip


_PLANNERS = {"corridor": _corridor, "hall": _hall, "open": _open}


@functools.lru_cache(maxsize=64)
def plan(kind: str, seed: int) -> Plan:
    """The plan of world ``proc:kind:seed`` (cached; cheap, no textures)."""
    if kind not in _PLANNERS:
        raise InputError(f"unknown procedural kind {kind!r}; choose from {', '.join(KINDS)}")
    return _PLANNERS[kind](int(seed))


# --------------------------------------------------------------------------------------------------
# Textures and the world
# --------------------------------------------------------------------------------------------------


def _recolour(img: RGB, rng: np.random.Generator) -> RGB:
    """A channel permutation, a hue shift or a contrast/gamma change (one of them)."""
    choice = int(rng.integers(3))
    if choice == 0:
        perm = [int(i) for i in rng.permutation(3)]
        if perm == [0, 1, 2]:
            perm = [2, 0, 1]
        return np.ascontiguousarray(img[:, :, perm])
    if choice == 1:
        hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV)
        hsv[:, :, 0] = ((hsv[:, :, 0].astype(np.int32) + int(rng.integers(30, 150))) % 180).astype(
            np.uint8
        )
        return np.asarray(cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB), dtype=np.uint8)
    gamma = float(rng.uniform(0.6, 1.6))
    gain = float(rng.uniform(0.8, 1.3))
    f = np.clip(gain * (img.astype(np.float32) / 255.0) ** gamma, 0.0, 1.0)
    return np.asarray(255.0 * f, dtype=np.float32).astype(np.uint8)


def make_texture(recipe: tuple[str, int, int, int]) -> RGB:
    """A texture from its recipe (kind ``photo``/``recolour``/``mosaic``/``plain``, seed, w, h)."""
    kind, seed, w, h = recipe
    rng = np.random.default_rng(seed)
    if kind == "plain":
        grey = int(rng.integers(170, 235))
        tint = rng.integers(-12, 13, size=3)
        color = tuple(int(np.clip(grey + t, 0, 255)) for t in tint)
        return textures.paint(w, h, (color[0], color[1], color[2]), seed=seed % 1000)
    if kind == "mosaic":
        mosaic: RGB = textures.mosaic(w, h, seed=seed % (1 << 31), row_height_px=max(48, h // 3))
        return mosaic
    src = textures.photo(str(rng.choice(textures.POSTER_PHOTOS)))
    sh, sw = src.shape[:2]
    aspect = w / h
    ch = int(rng.integers(int(0.5 * sh), sh + 1))
    cw = min(sw, max(16, int(ch * aspect)))
    ch = min(sh, max(16, int(cw / aspect)))
    y0, x0 = int(rng.integers(0, sh - ch + 1)), int(rng.integers(0, sw - cw + 1))
    img = np.asarray(
        cv2.resize(src[y0 : y0 + ch, x0 : x0 + cw], (w, h), interpolation=cv2.INTER_AREA),
        dtype=np.uint8,
    )
    if kind == "recolour":
        img = _recolour(img, rng)
    return np.ascontiguousarray(img)


def build_world(p: Plan) -> World:
    """The :class:`World` of a plan (textures made here)."""
    sb = SceneBuilder(p.name, extent_m=p.extent_m, far_m=80.0 if p.kind == "open" else 40.0)
    pts = p.route()[:, :2]
    if p.kind != "open":  # the floor and ceiling cover the walls' footprint
        pts = np.concatenate([pts, *[o[:, :2] for o in p.obstacles()]])
    lo, hi = pts.min(axis=0) - 0.5, pts.max(axis=0) + 0.5
    centre, half = (lo + hi) / 2, (hi - lo) / 2
    if p.kind == "open":
        sb.lighting(ambient=0.45, headlight=0.4, overhead=0.35)
        sb.sky(top=(0.35, 0.55, 0.85), horizon=(0.85, 0.9, 0.95))
        photo = textures.photo(p.ground)
        ground = sb.material("ground", photo, texrepeat=(0.5, 0.5), texuniform=True)
        sb.floor(ground, (float(centre[0]), float(centre[1])), (60.0, 60.0))
    else:
        sb.lighting(ambient=0.4, headlight=0.45, overhead=0.45)
        w_px = int(min(2048, 2 * half[0] * 64))
        h_px = int(min(2048, 2 * half[1] * 64))
        floor = sb.material("floor", textures.floor_tiles(w_px, h_px, seed=p.seed % 997 + 100))
        sb.floor(floor, (float(centre[0]), float(centre[1])), (float(half[0]), float(half[1])))
        ceiling = sb.material("ceiling", textures.paint(64, 64, (235, 235, 235)))
        assert p.ceiling_m is not None
        sb.ceiling(
            ceiling, (float(centre[0]), float(centre[1])), (float(half[0]), float(half[1])),
            p.ceiling_m,
        )  # fmt: skip
    used = p.texture_uses()
    for name, recipe in p.textures:
        if name in used:
            sb.material(name, make_texture(recipe))
    for s in p.surfaces:
        sb.wall(s.a, s.b, s.z0, s.z1, s.texture, s.plot)
    for b in p.blocks:
        sb.box(b.center, b.half, b.texture, b.yaw_rad)
    return sb.build(p.description)


@functools.lru_cache(maxsize=8)
def world(kind: str, seed: int) -> World:
    """The world ``proc:kind:seed`` (cached)."""
    return build_world(plan(kind, seed))


def parse_name(name: str) -> tuple[str, int, str]:
    """``proc:KIND:SEED[:VARIATION]`` → (kind, seed, variation name, default ``sampled``)."""
    parts = name.split(":")
    if len(parts) not in (3, 4) or parts[0] != "proc":
        raise InputError(f"a procedural name is proc:KIND:SEED[:VARIATION], got {name!r}")
    kind, seed_s = parts[1], parts[2]
    var = parts[3] if len(parts) == 4 else "sampled"
    if kind not in KINDS:
        raise InputError(f"unknown procedural kind {kind!r}; choose from {', '.join(KINDS)}")
    try:
        seed = int(seed_s)
    except ValueError:
        raise InputError(f"the seed of {name!r} must be an integer") from None
    if var not in ("sampled", "fixed", "nominal"):
        raise InputError(f"variation must be sampled, fixed or nominal, got {var!r}")
    return kind, seed, var


def world_from_name(name: str) -> World:
    """The world of a ``proc:KIND:SEED[:…]`` name (the variation part does not change it)."""
    kind, seed, _ = parse_name(name)
    return world(kind, seed)


# --------------------------------------------------------------------------------------------------
# Scenarios
# --------------------------------------------------------------------------------------------------


def procedural_scenario(
    kind: str,
    seed: int,
    variation: Variation | None = None,
    half_resolution: bool = False,
    time_limit_factor: float = 3.0,
    route_m: float | None = None,
) -> Scenario:
    """A ground-robot :class:`~snapnav.sim.scenarios.Scenario` in world ``proc:kind:seed`` with
    ``variation`` (default: the nominal :class:`Variation`); ``half_resolution`` renders at
    320×240 instead of 640×480 (same field of view); ``route_m`` teaches only the first metres
    of the route (short tests)."""
    v = variation or Variation()
    p = plan(kind, seed)
    cam = ground_camera()
    if half_resolution:
        cam = half_resolution_camera(cam)
    return Scenario(
        name=p.name, world=p.name, robot="diff_drive", camera=cam, start=p.start,
        script=p.script(v.teach_speed_mps, route_m), camera_hz=v.camera_hz, slip_sigma=v.slip_sigma,
        motor_tau_s=v.motor_tau_s, latency_s=v.latency_s, time_limit_factor=time_limit_factor,
        description=p.description,
    )  # fmt: skip


def scenario_from_name(name: str) -> Scenario:
    """The scenario ``proc:KIND:SEED[:sampled|fixed|nominal]``: the world of (kind, seed) with
    :meth:`Variation.sample` (seed), :meth:`Variation.fixed` or the nominal variation."""
    kind, seed, var = parse_name(name)
    v = {"sampled": Variation.sample(seed), "fixed": Variation.fixed(), "nominal": Variation()}[var]
    return procedural_scenario(kind, seed, v)
