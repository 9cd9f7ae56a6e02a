"""A glance: the whole-image descriptor that finds places through changes of light.

The bag-of-words :class:`~snapnav.core.localize.place_index.PlaceIndex` votes with local
features; under another light most of them change (a frame 1.5 EV brighter keeps ~15 % of
its corners' matches and its words move), so on a 10,000-node map its shortlist held the true
place for only 37 % of such queries. A *glance* compares the whole picture at very low
resolution after normalising every pixel by its neighbourhood (the patch normalisation of
SeqSLAM, Milford & Wyeth 2012), which removes any locally affine change of brightness —
exposure, gamma to first order, a tint, a sun gradient — and keeps the layout of the scene.

Definition. The frame is shrunk (area interpolation) to the thumbnail the map keeps of every
node (80×60 grey: ``View.thumbnail``, :func:`snapnav.core.features.thumbnail`), then to
``width`` × ``height`` pixels g(u, v), and each pixel normalised over the k×k window around
it (k = ``window``):

    n(u, v) = clip((g − μ_k(u, v)) / √(σ²_k(u, v) + ε), −3, 3),   ε = 4 grey levels²

A node's code is the central crop of n, ``shift`` pixels narrower on each side, cut into
``rows`` × ``cols`` blocks b = 1 … B, each with its mean removed and scaled to unit length;
the query's codes are the same crops moved by s = −shift … +shift pixels. The similarity of
query q to node j is the best, over those shifts, of the mean of the K = round(``keep``·B)
highest block correlations,

    c_j = max_s (1/K) · Σ_{b ∈ top K} ⟨q_{s,b}, m_{j,b}⟩ ∈ [−1, 1],

so a turn of up to ``shift`` pixels (±5° with the defaults at a 60° field of view) costs
nothing, and a part of the picture that changed — foliage over a wall, a parked car, a
season's new surface — costs only the blocks it covers: the worst B − K blocks do not count.
With one block and ``keep`` = 1 it is the normalised cross correlation of the whole crop
(the glance of maps whose index was stored before blocks: read as such). Measured on the
10,000-node map of ``bench/localize_map.py`` under the ``season`` preset (a quarter of every
texture covered by foliage): the true place among the glance's first 42 places for 97.0 % of
the queries with one block, 98.5 % with 3 × 4 blocks and the best 9 kept; unchanged (99.9 %)
under the other lights. :func:`fused_scores` combines it with the bag-of-words score. Pure
NumPy and OpenCV.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Final

import cv2
import numpy as np
from numpy.typing import NDArray

from snapnav.errors import ConfigError

FloatArray = NDArray[np.float64]

_EPS: Final = 4.0
_CLIP: Final = 3.0


@dataclass(frozen=True)
class GlanceConfig:
    """Size of the normalised image (``width`` × ``height`` pixels), the normalisation window
    ``window`` (odd, pixels), the horizontal ``shift`` (pixels) searched at query time, the
    ``rows`` × ``cols`` blocks the code is cut into (each must divide the crop: ``height`` by
    ``rows``, ``width`` − 2·``shift`` by ``cols``) and the share ``keep`` ∈ (0, 1] of the best
    block correlations averaged (module docstring)."""

    width: int = 32
    height: int = 24
    window: int = 5
    shift: int = 2
    rows: int = 3
    cols: int = 4
    keep: float = 0.75

    def __post_init__(self) -> None:
        if not (8 <= self.width <= 256 and 6 <= self.height <= 256):
            raise ConfigError(
                f"glance size must be 8..256 × 6..256, got {self.width}×{self.height}"
            )
        if self.window < 3 or self.window % 2 == 0:
            raise ConfigError(f"glance window must be odd and ≥ 3, got {self.window}")
        if not 0 <= self.shift <= (self.width - 4) // 2:
            raise ConfigError(f"glance shift must be in 0..{(self.width - 4) // 2}")
        crop = self.width - 2 * self.shift
        if not (1 <= self.rows <= self.height and 1 <= self.cols <= crop):
            raise ConfigError(f"glance blocks must be 1..{self.height} × 1..{crop}")
        if self.height % self.rows or crop % self.cols:
            raise ConfigError(
                f"glance blocks {self.rows}×{self.cols} must divide the crop "
                f"{self.height}×{crop} (height × (width − 2·shift))"
            )
        if not (0.0 < self.keep <= 1.0):
            raise ConfigError(f"glance keep must be in (0, 1], got {self.keep}")

    @property
    def code_size(self) -> int:
        """Values in one code: (width − 2·shift) × height."""
        return (self.width - 2 * self.shift) * self.height

    @property
    def blocks(self) -> int:
        """B = rows × cols."""
        return self.rows * self.cols

    @property
    def kept(self) -> int:
        """K = round(keep · B), at least 1: the block correlations averaged."""
        return max(1, round(self.keep * self.blocks))


def normalised(grey: NDArray[Any], config: GlanceConfig) -> NDArray[np.float32] | None:
    """n(u, v) of the module docstring for a grey image of any size; None if it is not a
    non-empty 2-D array with finite values."""
    g = np.asarray(grey)
    if g.ndim != 2 or g.size == 0:
        return None
    g = g.astype(np.float32, copy=False)
    if not np.isfinite(g).all():
        return None
    g = cv2.resize(g, (config.width, config.height), interpolation=cv2.INTER_AREA)
    k = (config.window, config.window)
    mu = cv2.blur(g, k, borderType=cv2.BORDER_REFLECT)
    var = np.maximum(cv2.blur(g * g, k, borderType=cv2.BORDER_REFLECT) - mu * mu, 0.0)
    code: NDArray[np.float32] = np.clip((g - mu) / np.sqrt(var + _EPS), -_CLIP, _CLIP).astype(
        np.float32
    )
    return code


def _block_codes(crops: NDArray[np.float32], config: GlanceConfig) -> NDArray[np.float32]:
    """Crops (N, height, width − 2·shift) as codes (N, D): block after block (row-major), each
    block's values with their mean removed, unit length (zeros for a uniform block) and scaled
    by 1/√B, so that the dot product of two codes is the mean of their block correlations."""
    r, c = config.rows, config.cols
    n, h, w = crops.shape[0], crops.shape[1] // r, crops.shape[2] // c
    b = crops.reshape(n, r, h, c, w).transpose(0, 1, 3, 2, 4).reshape(n, r * c, h * w)
    b = b - b.mean(axis=2, keepdims=True)
    norm = np.linalg.norm(b, axis=2, keepdims=True)
    out = np.where(norm > 1e-6, b / np.maximum(norm, 1e-6), 0.0) / math.sqrt(r * c)
    return np.asarray(out.reshape(n, -1), dtype=np.float32)


def node_code(grey: NDArray[Any] | None, config: GlanceConfig) -> NDArray[np.float32]:
    """A node's code (``config.code_size``,): the central crop in blocks (:func:`_block_codes`);
    zeros (similar to nothing) for a missing or unusable thumbnail or a uniform one."""
    n = None if grey is None else normalised(grey, config)
    if n is None:
        return np.zeros(config.code_size, np.float32)
    s = config.shift
    code: NDArray[np.float32] = _block_codes(n[None, :, s : config.width - s], config)[0]
    return code


def reblocked(
    codes: NDArray[np.float32], made: GlanceConfig, config: GlanceConfig
) -> NDArray[np.float32] | None:
    """Node codes (N, D) made with ``made`` as ``config`` would make them, without the
    thumbnails, where that is exact: both must have the same size, window and shift, and
    ``made`` one block or the same blocks as ``config``. A one-block code is the crop's
    normalised values c·(n − μ) with c > 0, and a block's code, zero-mean and unit length, does
    not change when its values are scaled and offset: so each block of ``config`` is cut from
    it and normalised. ``keep`` does not change codes. None where it is not exact (the caller
    codes the thumbnails afresh)."""
    same_image = (made.width, made.height, made.window, made.shift) == (
        config.width, config.height, config.window, config.shift,
    )  # fmt: skip
    if not same_image or codes.ndim != 2 or codes.shape[1] != config.code_size:
        return None
    if (made.rows, made.cols) == (config.rows, config.cols):
        return codes
    if made.blocks != 1:
        return None
    crop_w = config.width - 2 * config.shift
    return _block_codes(codes.reshape(codes.shape[0], config.height, crop_w), config)


def query_codes(grey: NDArray[Any] | None, config: GlanceConfig) -> NDArray[np.float32] | None:
    """The query's codes (2·shift + 1, code_size): the crop moved by −shift … +shift pixels;
    None for a missing or unusable image."""
    n = None if grey is None else normalised(grey, config)
    if n is None:
        return None
    w = config.width - 2 * config.shift
    return _block_codes(np.stack([n[:, o : o + w] for o in range(2 * config.shift + 1)]), config)


def similarities(
    codes: NDArray[np.float32], query: NDArray[np.float32], config: GlanceConfig
) -> FloatArray:
    """c_j (N,) of the module docstring: the query codes (S, D) against the node codes (N, D),
    both made with ``config``."""
    if codes.shape[0] == 0:
        return np.zeros(0)
    nb = config.blocks
    if nb == 1:
        return np.asarray((codes @ query.T).max(axis=1), dtype=np.float64)
    d = codes.shape[1] // nb
    per = np.empty((codes.shape[0], query.shape[0], nb), np.float32)
    for b in range(nb):  # one block's correlations with every shift: (N, d) @ (d, S)
        per[:, :, b] = codes[:, b * d : (b + 1) * d] @ query[:, b * d : (b + 1) * d].T
    k = config.kept
    if k < nb:
        per = -np.partition(-per, k - 1, axis=2)[:, :, :k]
    return np.asarray(per.mean(axis=2).max(axis=1) * nb, dtype=np.float64)


def robust_z(scores: FloatArray, reference: FloatArray | None = None) -> FloatArray:
    """Scores rescaled so that the median node is 0 and the 99th percentile is 1:
    z = (s − median) / (p₉₉ − median), the median and percentile those of ``reference``
    (default: the scores themselves; the taught nodes' scores for experience views, so both
    are on one scale); all zeros when the reference does not spread."""
    ref = scores if reference is None else reference
    if scores.size == 0 or ref.size == 0:
        return np.zeros_like(scores)
    med = float(np.median(ref))
    spread = float(np.percentile(ref, 99)) - med
    return (scores - med) / spread if spread > 1e-12 else np.zeros_like(scores)


def fused_scores(bow: FloatArray, glance: FloatArray | None) -> FloatArray:
    """The shortlist's ranking score: s_j = max(z(bow)_j, z(glance)_j) (:func:`robust_z`), so
    a node ranks high when either the local features or the whole picture say it is the place;
    the bag-of-words scores alone when there is no glance."""
    if glance is None or glance.shape != bow.shape:
        return bow
    return np.maximum(robust_z(bow), robust_z(glance))
