"""Textures for the simulated worlds, made from scikit-image's BSD-licensed photographs.

Everything here is deterministic (seeded) and returns RGB uint8 images (H×W×3); ``png_bytes``
encodes one for MuJoCo's asset dictionary, so no texture file is ever written to disk.

- :func:`photo` — one named photograph from :mod:`skimage.data`, as RGB.
- :func:`mosaic` — a wall of randomly cropped and scaled photographs in a brick-like layout, so that
  a long wall has no repeated pattern (repeats would confuse matching outside of ``twin_walls``).
- :func:`paint` — a nearly uniform colour with faint low-frequency shading: a feature-poor surface.
- :func:`water` — faint ripples in blue-grey; :func:`floor_tiles` — a low-contrast floor.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import cv2
import numpy as np
from numpy.typing import NDArray

from snapnav.errors import InputError, import_extra

RGB = NDArray[np.uint8]

#: Photographs that ship with scikit-image (no download) and make good wall posters.
PHOTOS: tuple[str, ...] = (
    "astronaut", "coffee", "chelsea", "rocket", "camera", "brick", "grass", "gravel",
    "coins", "moon", "immunohistochemistry", "hubble_deep_field", "clock", "text", "page",
    "colorwheel", "cell",
)  # fmt: skip

#: The ones with strong, varied structure (used first in mosaics).
POSTER_PHOTOS: tuple[str, ...] = (
    "astronaut", "coffee", "chelsea", "rocket", "camera", "coins", "immunohistochemistry",
    "clock", "text", "hubble_deep_field", "brick", "page",
)  # fmt: skip


@functools.lru_cache(maxsize=32)
def _photo_cached(name: str) -> RGB:
    skimage_data = import_extra("skimage.data", "sim")  # heavy-ish, only when textures are built

    if name not in PHOTOS:
        raise InputError(f"unknown photograph {name!r}; choose from {', '.join(PHOTOS)}")
    img = np.asarray(getattr(skimage_data, name)())
    if img.dtype == np.bool_:
        img = img.astype(np.uint8) * 255
    elif img.dtype != np.uint8:
        f = img.astype(np.float64)
        img = (255.0 * (f - f.min()) / max(1e-12, float(f.max() - f.min()))).astype(np.uint8)
    if img.ndim == 2:
        img = np.repeat(img[:, :, None], 3, axis=2)
    img = np.ascontiguousarray(img[:, :, :3])
    img.setflags(write=False)
    return img


def photo(name: str) -> RGB:
    """The scikit-image photograph ``name`` as RGB uint8 (H×W×3), a fresh copy."""
    return _photo_cached(name).copy()


def mosaic(
    width_px: int,
    height_px: int,
    seed: int = 0,
    names: Sequence[str] = POSTER_PHOTOS,
    row_height_px: int | None = None,
    gap_px: int = 6,
    grout: tuple[int, int, int] = (205, 200, 190),
) -> RGB:
    """A wall of photograph crops (H×W×3 RGB): rows of random-width tiles, no tile twice in a row.

    Each tile is a random crop of a random photograph, scaled to the row height, so features appear
    at different scales; ``gap_px`` of ``grout`` colour separates tiles.
    """
    if width_px <= 0 or height_px <= 0:
        raise InputError(f"mosaic size must be positive, got {width_px}×{height_px}")
    rng = np.random.default_rng(seed)
    row_h = row_height_px or max(32, height_px // 2)
    out = np.empty((height_px, width_px, 3), dtype=np.uint8)
    out[:] = grout
    y = 0
    last = ""
    while y < height_px:
        h = min(row_h, height_px - y)
        x = int(rng.integers(0, row_h // 2)) - row_h // 2
        while x < width_px:
            choices = [n for n in names if n != last]
            name = choices[int(rng.integers(len(choices)))]
            last = name
            src = _photo_cached(name)
            sh, sw = src.shape[:2]
            crop_h = int(rng.integers(int(sh * 0.45), sh + 1))
            aspect = float(rng.uniform(0.7, 1.6))
            crop_w = min(sw, max(16, int(crop_h * aspect)))
            y0 = int(rng.integers(0, sh - crop_h + 1))
            x0 = int(rng.integers(0, sw - crop_w + 1))
            crop = src[y0 : y0 + crop_h, x0 : x0 + crop_w]
            tile_h = max(1, h - gap_px)
            tile_w = max(8, round(crop_w * tile_h / crop_h))
            tile = cv2.resize(crop, (tile_w, tile_h), interpolation=cv2.INTER_AREA)
            xa, xb = max(x, 0), min(x + tile_w, width_px)
            if xb > xa:
                out[y : y + tile_h, xa:xb] = tile[:, xa - x : xb - x]
            x += tile_w + gap_px
        y += h
    return out


def paint(
    width_px: int, height_px: int, color: tuple[int, int, int] = (225, 222, 214), seed: int = 0,
    shading: float = 0.04,
) -> RGB:  # fmt: skip
    """A feature-poor painted surface: ``color`` times a smooth ±``shading`` variation."""
    rng = np.random.default_rng(seed)
    low = rng.normal(0.0, 1.0, size=(4, 4)).astype(np.float32)
    field = np.asarray(
        cv2.resize(low, (width_px, height_px), interpolation=cv2.INTER_CUBIC), np.float32
    )
    field = (field / max(1e-6, float(np.abs(field).max()))).astype(np.float32)
    f = 1.0 + shading * field[:, :, None]
    return np.clip(np.asarray(color, np.float32)[None, None, :] * f, 0, 255).astype(np.uint8)


def floor_tiles(
    width_px: int = 1024, height_px: int = 1024, seed: int = 1, tile_px: int = 96,
    contrast: float = 1.0,
) -> RGB:  # fmt: skip
    """A non-repeating floor: random crops of the gravel and grass photographs, rotated by
    multiples of 90°, in ``tile_px`` squares, pulled towards a beige-grey by ``contrast``.

    Map it once over the whole floor (``texrepeat`` 1, not uniform): a small texture repeated
    every metre would give the matcher identical features in many places.
    """
    rng = np.random.default_rng(seed)
    base = np.array([150, 140, 125], np.float32)
    out = np.empty((height_px, width_px, 3), np.float32)
    for y in range(0, height_px, tile_px):
        for x in range(0, width_px, tile_px):
            src = _photo_cached(("gravel", "grass")[int(rng.integers(2))])
            size = int(rng.integers(tile_px, 2 * tile_px + 1))
            y0 = int(rng.integers(0, src.shape[0] - size + 1))
            x0 = int(rng.integers(0, src.shape[1] - size + 1))
            crop = np.rot90(src[y0 : y0 + size, x0 : x0 + size], int(rng.integers(4)))
            tile = np.asarray(
                cv2.resize(np.ascontiguousarray(crop), (tile_px, tile_px)), np.float32
            )
            h, w = min(tile_px, height_px - y), min(tile_px, width_px - x)
            shade = float(rng.uniform(0.85, 1.15))
            out[y : y + h, x : x + w] = shade * (
                base + contrast * (tile[:h, :w] - float(tile.mean()))
            )
    return np.clip(out, 0, 255).astype(np.uint8)


def water(size_px: int = 512, seed: int = 2) -> RGB:
    """Faint blue-grey ripples: water has few stable features, as on a real lake."""
    rng = np.random.default_rng(seed)
    noise = rng.normal(0.0, 1.0, size=(size_px // 16, size_px // 16)).astype(np.float32)
    field = np.asarray(
        cv2.GaussianBlur(
            cv2.resize(noise, (size_px, size_px), interpolation=cv2.INTER_CUBIC), (0, 0), 3.0
        ),
        np.float32,
    )
    field = (field / max(1e-6, float(np.abs(field).max()))).astype(np.float32)
    base = np.array([60, 92, 112], np.float32)
    return np.clip(base[None, None, :] * (1.0 + 0.08 * field[:, :, None]), 0, 255).astype(np.uint8)


def png_bytes(image: RGB) -> bytes:
    """PNG encoding of an RGB image, for MuJoCo's ``assets`` dictionary."""
    img = np.asarray(image)
    if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
        raise InputError(f"expected an H×W×3 uint8 RGB image, got {img.dtype} {img.shape}")
    ok, buf = cv2.imencode(".png", cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
    if not ok:  # pragma: no cover - OpenCV always encodes uint8 RGB
        raise InputError("PNG encoding failed")
    return bytes(buf.tobytes())
