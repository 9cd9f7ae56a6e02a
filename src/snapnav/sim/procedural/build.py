"""Procedural worlds as MuJoCo scenes: recoloured photo textures and the MJCF of a plan."""

from __future__ import annotations

import functools

import cv2
import numpy as np
from numpy.typing import NDArray

from snapnav.errors import InputError
from snapnav.sim import textures
from snapnav.sim.procedural.plans import KINDS, Plan, plan
from snapnav.sim.worlds import SceneBuilder, World

FloatArray = NDArray[np.float64]
RGB = NDArray[np.uint8]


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
