"""Floor plans of the procedural worlds around a route: surfaces, blocks, clearance, kinds."""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from snapnav.errors import InputError
from snapnav.sim.operator import Segment
from snapnav.sim.poses import Pose2D
from snapnav.sim.procedural.routes import Leg, _random_route, route_points, truncate
from snapnav.sim.worlds import PX_PER_M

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
