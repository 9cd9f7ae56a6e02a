"""Appearance change between the teach and the repeat run: light, camera response and season.

A path is taught under one light and repeated under another (thesis 7.2: auto exposure and a
changing sun made the boat fail). An :class:`Appearance` describes how the repeat run's images
differ from the teach run's; :data:`PRESETS` names the documented ones (``snapnav sim office
--appearance dusk``). Two kinds of effect:

**Image effects** (:func:`apply_appearance`, applied to each clean render before the sensor
model, so sensor noise and blur come on top). With I ∈ [0, 1] the render, u ∈ [0, W) the column
and t the time since the start of the run:

    exposure     I₁ = I · 2^e(t),   e(t) = e₀ + a·sin(2πt / T)          (EV; a: hunting)
    tint         I₂ = I₁ · c                                             (per-channel gains)
    sun          I₃ = I₂ · (1 + s·(2u/W − 1))                            (light from one side)
    shadows      I₄ = I₃ · (1 − d·σ(k·sin(2π(u·cos φ + v·sin φ)/P + ωt)))  (moving bands)
    gamma        I₅ = clip(I₄, 0, 1)^γ

σ(x) = 1/(1 + e^(−x)) is a soft shadow edge (k = 6), P the band period in pixels, φ the bands'
angle and ω their drift (rad/s): shadows of branches or clouds passing over the scene. They are
drawn in the image, not cast by the geometry (MuJoCo renders here without shadow maps).

**Season** (:func:`season_world`, applied to the world's textures, so it stays fixed to the
surfaces as the camera moves): every texture is recoloured — hue rotated by ``hue_deg``,
saturation scaled by ``saturation``, washed towards white by ``wash`` (snow, fading) — and a
share ``replaced`` of its area is covered by patches of another surface (foliage, a crop of
scikit-image's ``grass``), so some of the taught structure is simply gone.

Presets combine with ``+`` (``--appearance dusk+season``, :func:`combine`): one pass of the
equations above with the exposures and sun gradients added and the tints and gammas multiplied.

Everything is deterministic: the patches are seeded, the image effects depend only on t.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import cv2
import numpy as np
from numpy.typing import NDArray

from snapnav.errors import InputError
from snapnav.sim import textures
from snapnav.sim.worlds import World

RGB = NDArray[np.uint8]

_SHADOW_EDGE = 6.0


@dataclass(frozen=True)
class Season:
    """Texture changes: hue rotation (degrees), saturation factor, wash towards white (0–1),
    the share of each texture covered by foliage patches (0–1), and the patches' seed."""

    hue_deg: float = 0.0
    saturation: float = 1.0
    wash: float = 0.0
    replaced: float = 0.0
    seed: int = 0


@dataclass(frozen=True)
class Appearance:
    """How the repeat run looks different from the teach run (see the module docstring).

    ``exposure_ev`` e₀ (EV, +1 doubles the light), ``gamma`` γ, ``tint`` c (RGB gains),
    ``hunting_ev`` a and ``hunting_period_s`` T (an exposure that oscillates, like a camera
    searching for its exposure), ``sun_gradient`` s, ``shadow_depth`` d (0: no shadows),
    ``shadow_period_px`` P at 640 px width (scaled with the image), ``shadow_angle_rad`` φ,
    ``shadow_speed_rad_s`` ω, and ``season`` (None: the taught textures).
    """

    name: str = "same"
    description: str = "the teach run's appearance"
    exposure_ev: float = 0.0
    gamma: float = 1.0
    tint: tuple[float, float, float] = (1.0, 1.0, 1.0)
    hunting_ev: float = 0.0
    hunting_period_s: float = 3.0
    sun_gradient: float = 0.0
    shadow_depth: float = 0.0
    shadow_period_px: float = 180.0
    shadow_angle_rad: float = 0.3
    shadow_speed_rad_s: float = 0.8
    season: Season | None = field(default=None)

    def __post_init__(self) -> None:
        checks = (
            (math.isfinite(self.exposure_ev), "exposure_ev must be finite"),
            (self.gamma > 0 and math.isfinite(self.gamma), "gamma must be > 0"),
            (all(c >= 0 and math.isfinite(c) for c in self.tint), "tint gains must be ≥ 0"),
            (math.isfinite(self.hunting_ev), "hunting_ev must be finite"),
            (self.hunting_period_s > 0, "hunting_period_s must be > 0"),
            (abs(self.sun_gradient) < 1, "sun_gradient must be in (−1, 1)"),
            (0 <= self.shadow_depth < 1, "shadow_depth must be in [0, 1)"),
            (self.shadow_period_px > 0, "shadow_period_px must be > 0"),
        )
        for ok, message in checks:
            if not ok:
                raise InputError(f"appearance {self.name!r}: {message}")

    @property
    def changes_image(self) -> bool:
        """Whether :func:`apply_appearance` changes anything."""
        return (
            self.exposure_ev != 0.0 or self.gamma != 1.0 or self.tint != (1.0, 1.0, 1.0)
            or self.hunting_ev != 0.0 or self.sun_gradient != 0.0 or self.shadow_depth > 0.0
        )  # fmt: skip


def apply_appearance(rgb: RGB, appearance: Appearance, stamp_s: float) -> RGB:
    """The render ``rgb`` (H×W×3 uint8) as it looks under ``appearance`` at time ``stamp_s``
    (the equations of the module docstring); the input itself when nothing changes."""
    a = appearance
    if not a.changes_image:
        return rgb
    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
        raise InputError(f"render must be H×W×3 uint8, got {rgb.dtype} {rgb.shape}")
    h, w = rgb.shape[:2]
    ev = a.exposure_ev + a.hunting_ev * math.sin(2.0 * math.pi * stamp_s / a.hunting_period_s)
    gains = np.asarray(a.tint, dtype=np.float32) * np.float32(2.0**ev / 255.0)
    img = rgb.astype(np.float32) * gains[None, None, :]
    light = np.ones((h, w), np.float32)
    if a.sun_gradient:
        u = np.linspace(-1.0, 1.0, w, dtype=np.float32)
        light *= (1.0 + np.float32(a.sun_gradient) * u)[None, :]
    if a.shadow_depth > 0:
        period = a.shadow_period_px * w / 640.0
        uu, vv = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
        phase = (uu * math.cos(a.shadow_angle_rad) + vv * math.sin(a.shadow_angle_rad)) * (
            2.0 * math.pi / period
        ) + a.shadow_speed_rad_s * stamp_s
        shade = 1.0 / (1.0 + np.exp(-_SHADOW_EDGE * np.sin(phase)))
        light *= 1.0 - np.float32(a.shadow_depth) * shade
    img *= light[:, :, None]
    np.clip(img, 0.0, 1.0, out=img)
    if a.gamma != 1.0:
        np.power(img, np.float32(a.gamma), out=img)
    out: RGB = (img * 255.0 + 0.5).astype(np.uint8)
    return out


# -- season: the world's textures ---------------------------------------------------------------


def recolour(rgb: RGB, season: Season, seed: int = 0) -> RGB:
    """One texture (H×W×3 RGB uint8) in another season (see :class:`Season`)."""
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV).astype(np.float32)  # H in [0, 180)
    hsv[:, :, 0] = np.mod(hsv[:, :, 0] + season.hue_deg / 2.0, 180.0)
    hsv[:, :, 1] = np.clip(hsv[:, :, 1] * season.saturation, 0.0, 255.0)
    out = cv2.cvtColor(hsv.astype(np.uint8), cv2.COLOR_HSV2RGB).astype(np.float32)
    if season.wash > 0:
        out = (1.0 - season.wash) * out + season.wash * 255.0
    img = out.astype(np.uint8)
    if season.replaced > 0:
        img = _cover(img, season.replaced, season.seed * 7919 + seed)
    return img


def _cover(img: RGB, share: float, seed: int) -> RGB:
    """Cover about ``share`` of ``img`` with rectangular foliage patches (seeded)."""
    rng = np.random.default_rng(seed)
    h, w = img.shape[:2]
    leaves = textures.photo("grass")
    covered = np.zeros((h, w), bool)
    out = img.copy()
    for _ in range(200):
        if covered.mean() >= share:
            break
        ph = max(2, int(h * rng.uniform(0.15, 0.4)))
        pw = max(2, int(w * rng.uniform(0.15, 0.4)))
        y, x = int(rng.integers(0, max(1, h - ph + 1))), int(rng.integers(0, max(1, w - pw + 1)))
        sy = int(rng.integers(0, max(1, leaves.shape[0] - ph + 1)))
        sx = int(rng.integers(0, max(1, leaves.shape[1] - pw + 1)))
        crop = leaves[sy : sy + ph, sx : sx + pw]
        if crop.shape[:2] != (ph, pw):
            crop = np.asarray(cv2.resize(leaves, (pw, ph), interpolation=cv2.INTER_AREA), np.uint8)
        out[y : y + ph, x : x + pw] = crop
        covered[y : y + ph, x : x + pw] = True
    return out


def season_world(world: World, season: Season) -> World:
    """``world`` with every texture asset recoloured and partly covered (:func:`recolour`)."""
    assets: dict[str, bytes] = {}
    for i, (name, data) in enumerate(sorted(world.assets.items())):
        bgr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
        if bgr is None:  # not an image: keep it as it is
            assets[name] = data
            continue
        rgb: RGB = np.ascontiguousarray(np.asarray(bgr, np.uint8)[:, :, ::-1])
        assets[name] = textures.png_bytes(recolour(rgb, season, seed=i))
    return replace(world, assets=assets)


# -- the presets ----------------------------------------------------------------------------------

#: The named appearances of the repeat run (``--appearance NAME``).
PRESETS: Mapping[str, Appearance] = {
    a.name: a
    for a in (
        Appearance(),
        Appearance("bright", "1.5 EV brighter: a sunny hour, highlights clip", exposure_ev=1.5),
        Appearance("dark", "1.5 EV darker: an overcast hour, shadows crush", exposure_ev=-1.5),
        Appearance(
            "dusk",
            "1 EV darker, warm light from the left, a darker gamma (γ 1.4)",
            exposure_ev=-1.0, gamma=1.4, tint=(1.15, 0.95, 0.7), sun_gradient=-0.3,
        ),
        Appearance(
            "gamma", "a flatter camera response (γ 0.6): a different camera or haze", gamma=0.6
        ),
        Appearance(
            "hunting",
            "an auto exposure hunting ±1 EV with a 3 s period",
            hunting_ev=1.0, hunting_period_s=3.0,
        ),
        Appearance(
            "shadows",
            "sun from the right and moving shadow bands taking half the light",
            sun_gradient=0.3, shadow_depth=0.5,
        ),
        Appearance(
            "season",
            "textures recoloured (hue +40°, saturation ×0.6, 25 % wash to white) and "
            "a quarter of each covered by foliage; 0.5 EV darker",
            exposure_ev=-0.5,
            season=Season(hue_deg=40.0, saturation=0.6, wash=0.25, replaced=0.25, seed=1),
        ),
    )
}  # fmt: skip


def appearance_preset(name: str) -> Appearance:
    """The preset ``name`` of :data:`PRESETS`, or presets joined by ``+`` (``"dusk+season"``:
    :func:`combine`); a clear error for an unknown name."""
    parts = name.split("+")
    if len(parts) > 1:
        return combine(*(appearance_preset(p.strip()) for p in parts))
    try:
        return PRESETS[name]
    except KeyError:
        raise InputError(
            f"unknown appearance {name!r}; choose from {', '.join(PRESETS)}, "
            "or join them with '+' (dusk+season)"
        ) from None


def combine(*parts: Appearance) -> Appearance:
    """The appearances ``parts`` at once, as one pass of :func:`apply_appearance`: exposures
    and sun gradients add, tints and gammas multiply (γ = Π γₖ, exact since clip(I)^γ₁ stays
    in [0, 1]), and the hunting exposure, the shadows and the season come from the one part
    that has each. Two parts that both hunt, both cast shadows or both bring a season, or one
    appearance named twice, are an :class:`InputError`: what they would mean together is
    not defined. ``same`` parts are dropped; one part left is returned as it is.

    >>> combine(PRESETS["dusk"], PRESETS["season"]).name
    'dusk+season'
    >>> combine(PRESETS["bright"], PRESETS["dark"]).exposure_ev
    0.0
    """
    names = [p.name for p in parts]
    if len(set(names)) != len(names):
        raise InputError(f"appearance {'+'.join(names)!r} names one appearance twice")
    real = [p for p in parts if p != PRESETS["same"]]
    if not real:
        return PRESETS["same"]
    if len(real) == 1:
        return real[0]
    name = "+".join(p.name for p in real)

    def only(what: str, has: list[Appearance]) -> Appearance | None:
        if len(has) > 1:
            raise InputError(
                f"appearance {name!r}: {' and '.join(p.name for p in has)} both have {what}; "
                "combine at most one of them"
            )
        return has[0] if has else None

    hunting = only("a hunting exposure", [p for p in real if p.hunting_ev != 0.0])
    shadows = only("moving shadows", [p for p in real if p.shadow_depth > 0.0])
    season = only("a season", [p for p in real if p.season is not None])
    base = Appearance()
    return Appearance(
        name=name,
        description="; ".join(p.description for p in real),
        exposure_ev=sum(p.exposure_ev for p in real),
        gamma=math.prod(p.gamma for p in real),
        tint=(
            math.prod(p.tint[0] for p in real),
            math.prod(p.tint[1] for p in real),
            math.prod(p.tint[2] for p in real),
        ),
        hunting_ev=hunting.hunting_ev if hunting else 0.0,
        hunting_period_s=hunting.hunting_period_s if hunting else base.hunting_period_s,
        sun_gradient=sum(p.sun_gradient for p in real),
        shadow_depth=shadows.shadow_depth if shadows else 0.0,
        shadow_period_px=shadows.shadow_period_px if shadows else base.shadow_period_px,
        shadow_angle_rad=shadows.shadow_angle_rad if shadows else base.shadow_angle_rad,
        shadow_speed_rad_s=shadows.shadow_speed_rad_s if shadows else base.shadow_speed_rad_s,
        season=season.season if season else None,
    )


#: Combinations the benchmarks measure (``bench/appearance_heading.py``,
#: ``bench/localize_map.py``, ``bench/appearance.py``): a season at dusk, a sunny hour with
#: moving shadows, and a hunting exposure in another season.
COMBINATIONS: tuple[str, ...] = ("dusk+season", "bright+shadows", "hunting+season")
