"""Localization on the taught path from the curve of homing magnitudes (thesis 5.3, 8.1).

The current view is homed to every node (or to a window, or to a shortlist from a place index);
the magnitude of each homing vector is a distance in appearance. This module turns that curve into
the most likely node and a second, well-separated candidate, and nothing else: it is a pure
function of the magnitudes (no homing, no views), so the curve may come from full homing, from a
descriptor index's shortlist (:func:`scatter_magnitudes`) or from a test script.

Rules:

1. A failed homing is +∞ (infinitely far, 5.3); NaN means "not evaluated" and is treated alike.
2. The curve is median filtered (8.1: "a median filter could be used to remove the worst
   outliers"), window ``median_window``, shrinking at the ends of the curve so that the first
   and last nodes are filtered too. A window where at least half the values are +∞ gives +∞.
3. **Best**: the minimum of the filtered curve (ties broken by the raw magnitude), then refined to
   the raw minimum within ± ``refine_radius`` nodes, so the reported node is a real one — or,
   given the homings' forward components, to where they cross zero (:func:`along_path_node`).
4. **Second**: the lowest local minimum of the filtered curve that is *well separated* from the
   best: at least
   ``min_separation_nodes`` away **and** with a ridge between them, the filtered curve rising to
   ``ridge_ratio ×`` the larger of the two (each test can be disabled, see
   :class:`~snapnav.core.supervisor.config.LocalizationConfig`). The ridge test tells a second
   valley (thesis fig. 5.2, two look-alike places) from the slope of the first one.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from snapnav.core.localize.config import LocalizationConfig
from snapnav.errors import InputError

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Candidate:
    """One candidate position on the path: the node ``index``, its raw ``magnitude``, the
    ``filtered`` magnitude there and, when places were ranked by similarity
    (:func:`localize_places`), its place ``score`` (fraction of verified inliers; NaN otherwise)."""

    index: int
    magnitude: float
    filtered: float
    score: float = math.nan


@dataclass(frozen=True, eq=False)
class LocalizationResult:
    """The outcome of :func:`localize_magnitudes`.

    ``raw`` and ``filtered`` (L,) are the curve before and after the median filter, for the nodes
    ``first_index … first_index + L − 1``. ``ok`` is False when no node is reachable (every
    magnitude +∞) or the best is above ``max_magnitude``; ``reason`` says which.

    ``scores`` (L,) are the place scores (fraction of verified inliers, NaN where not
    evaluated) when the candidates were ranked by place similarity (:func:`localize_places`),
    else None.
    ``confidence`` is the posterior mass near the best node when a belief over the nodes was
    kept (:class:`~snapnav.core.localize.belief.NodeBelief`; NaN when none was), and
    ``posterior`` (n_nodes,) that belief.
    """

    ok: bool
    best: Candidate | None
    second: Candidate | None
    raw: FloatArray
    filtered: FloatArray
    first_index: int = 0
    reason: str = ""
    scores: FloatArray | None = None
    confidence: float = math.nan
    posterior: FloatArray | None = None

    @property
    def index(self) -> int | None:
        """The best node's index, or None if localization failed."""
        return self.best.index if (self.ok and self.best is not None) else None

    @property
    def indices(self) -> NDArray[np.intp]:
        """Node index of each curve entry (L,)."""
        return np.arange(self.first_index, self.first_index + self.raw.shape[0])

    @property
    def ambiguity(self) -> float:
        """best / second filtered magnitude (with place scores: second / best score), in [0, 1]:
        near 1 means two equally likely places (0 when there is no second candidate)."""
        if self.best is None or self.second is None:
            return 0.0
        if math.isfinite(self.best.score) and math.isfinite(self.second.score):
            if self.best.score <= 0.0:
                return 1.0
            return float(min(self.second.score / self.best.score, 1.0))
        if not math.isfinite(self.second.filtered):
            return 0.0
        if self.second.filtered <= 0.0:
            return 1.0
        return float(self.best.filtered / self.second.filtered)


def _as_curve(magnitudes: ArrayLike) -> FloatArray:
    m = np.array(magnitudes, dtype=np.float64).reshape(-1)
    m[np.isnan(m)] = math.inf
    if np.any(m < 0.0):
        raise InputError("homing magnitudes must be non-negative (a failure is +inf)")
    return m


def median_filter(values: ArrayLike, window: int) -> FloatArray:
    """Running median (L,) of ``values`` (L,), window ``window`` (odd), shrinking at both ends;
    +∞ values count as the largest ones (a window mostly of failures stays +∞).

    >>> median_filter([1.0, 1.0, 0.0, 1.0, 1.0], 3).tolist()   # a single dip is removed
    [1.0, 1.0, 1.0, 1.0, 1.0]
    >>> median_filter([0.2, math.inf, 0.1, math.inf, math.inf], 3).tolist()
    [inf, 0.2, inf, inf, inf]
    """
    v = _as_curve(values)
    if window < 1 or window % 2 == 0:
        raise InputError(f"median window must be odd and ≥ 1, got {window}")
    h = window // 2
    if h == 0 or v.shape[0] == 0:
        return v.copy()
    padded = np.concatenate((np.full(h, np.nan), v, np.full(h, np.nan)))
    windows = np.lib.stride_tricks.sliding_window_view(padded, window)
    # NaN marks padding (ignored); the mean of two middle values of an even window is +∞ if one
    # of them is, which keeps failures conservative.
    with np.errstate(invalid="ignore"):
        return np.asarray(np.nanmedian(windows, axis=1), dtype=np.float64)


def scatter_magnitudes(
    n_nodes: int, indices: Sequence[int] | ArrayLike, values: ArrayLike
) -> FloatArray:
    """A full curve (n_nodes,) from magnitudes of some nodes (a shortlist); the others are +∞."""
    idx = np.asarray(indices, dtype=np.intp).reshape(-1)
    val = _as_curve(values)
    if idx.shape != val.shape:
        raise InputError(f"{idx.shape[0]} indices but {val.shape[0]} magnitudes")
    if idx.size and (idx.min() < 0 or idx.max() >= n_nodes):
        raise InputError(f"node indices must lie in 0..{n_nodes - 1}")
    curve = np.full(n_nodes, math.inf)
    curve[idx] = val
    return curve


def _separated(
    filtered: FloatArray, i: int, j: int, f_i: float, config: LocalizationConfig
) -> bool:
    if abs(j - i) < max(config.min_separation_nodes, 1):
        return False
    if config.ridge_ratio > 1.0:
        lo, hi = (i, j) if i < j else (j, i)
        between = filtered[lo + 1 : hi]
        ridge = float(between.max()) if between.size else -math.inf
        if ridge < config.ridge_ratio * max(f_i, float(filtered[j])):
            return False
    return True


def _pick(
    cost: FloatArray, filtered: FloatArray, refine: FloatArray, cfg: LocalizationConfig
) -> tuple[int, int, int | None]:
    """(filtered best i, refined best k, second j or None) of a cost curve (lower is better):
    the rules 3 and 4 of the module docstring; ``refine`` is the curve whose raw minimum within
    ± ``cfg.radius`` of i is reported."""
    n = cost.shape[0]
    finite = np.isfinite(filtered)
    order = np.lexsort((cost, filtered))  # filtered ascending, ties by raw
    i = int(order[0])
    f_i = float(filtered[i])
    lo, hi = max(0, i - cfg.radius), min(n, i + cfg.radius + 1)
    window = refine[lo:hi]
    k = lo + int(np.argmin(window)) if np.isfinite(window).any() else i
    # Second-candidate search: only local minima (non-strict, so plateaus count) of the filtered
    # curve, lowest first; a point on a slope is never a place of its own.
    left = np.concatenate(([math.inf], filtered[:-1]))
    right = np.concatenate((filtered[1:], [math.inf]))
    is_min = finite & (filtered <= left) & (filtered <= right)
    for j in order[1:]:
        j = int(j)
        if not finite[j]:
            break
        if is_min[j] and _separated(filtered, i, j, f_i, cfg):
            return i, k, j
    return i, k, None


def localize_magnitudes(
    magnitudes: ArrayLike,
    config: LocalizationConfig | None = None,
    *,
    first_index: int = 0,
) -> LocalizationResult:
    """The best and second-best well-separated nodes from a curve of homing magnitudes.

    ``magnitudes`` (L,) are the magnitudes from the current view to the nodes
    ``first_index … first_index + L − 1`` (+∞ or NaN where homing failed or was not run).
    Implements thesis 5.3 with the median filter of 8.1; see the module docstring for the rules.
    The magnitude is a control error, not a place similarity: :func:`localize_places` ranks
    places by the fraction of verified inliers instead and keeps the magnitude for the fine
    alignment.

    >>> curve = [2.0, 1.5, 1.0, 0.3, 1.0, 1.5, 2.0, 1.5, 1.0, 0.4, 1.0, 1.5]
    >>> r = localize_magnitudes(curve, LocalizationConfig(median_window=1, min_separation_nodes=3))
    >>> r.best.index, r.second.index
    (3, 9)
    """
    cfg = config if config is not None else LocalizationConfig()
    raw = _as_curve(magnitudes)
    filtered = median_filter(raw, cfg.median_window)
    n = raw.shape[0]
    if n == 0 or not np.isfinite(filtered).any():
        return LocalizationResult(
            False, None, None, raw, filtered, first_index,
            "no node could be homed to (every magnitude is infinite)"
            if n else "the path has no nodes",
        )  # fmt: skip
    i, k, j = _pick(raw, filtered, raw, cfg)
    f_i = float(filtered[i])
    best = Candidate(first_index + k, float(raw[k]), f_i)
    second = None if j is None else Candidate(first_index + j, float(raw[j]), float(filtered[j]))
    if f_i > cfg.max_magnitude:
        return LocalizationResult(
            False, best, second, raw, filtered, first_index,
            f"best filtered magnitude {f_i:.3f} exceeds max_magnitude {cfg.max_magnitude:.3f}",
        )  # fmt: skip
    return LocalizationResult(True, best, second, raw, filtered, first_index, "")


def score_cost(magnitudes: ArrayLike, scores: ArrayLike) -> FloatArray:
    """The cost c_i = 1 / s_i (L,) of place scores s_i (:func:`~snapnav.core.localize.search.
    place_score`); +∞ where the homing failed (magnitude +∞, or s = 0) or the node was not
    evaluated (score NaN). Lower is better, so the candidate rules of the magnitude curve apply
    unchanged: the ridge test asks that the score between two places dips below
    1/``ridge_ratio`` of the lower one.

    >>> score_cost([0.2, math.inf, 0.4, 0.3], [0.5, 0.0, math.nan, 0.0]).tolist()
    [2.0, inf, inf, inf]
    """
    m = _as_curve(magnitudes)
    sc = np.array(scores, dtype=np.float64).reshape(-1)
    if sc.shape != m.shape:
        raise InputError(f"{m.shape[0]} magnitudes but {sc.shape[0]} scores")
    ok = np.isfinite(m) & np.isfinite(sc) & (sc > 0.0)
    return np.where(ok, 1.0 / np.where(ok, sc, 1.0), math.inf)


def along_path_node(
    forward: ArrayLike, centre: int, radius: int, usable: ArrayLike | None = None
) -> int | None:
    """Where along the path the frame was taken, from the homings to the nodes near ``centre``:
    the node nearest to the zero crossing of a line fitted to their forward components.

    The forward component vₓ,ᵢ of the homing to node i (robot frame, m/s; ``forward`` (L,),
    NaN where node i was not homed or the homing failed) is positive for a node ahead of the
    frame and negative behind it, and on a stretch of path it grows with the node's distance:
    vₓ,ᵢ ≈ a·(i − i*) with a > 0, the frame lying at i* (between nodes). With the homed nodes
    i ∈ W = [centre − radius, centre + radius] (and ``usable``, when given), the Theil–Sen
    estimate (the median of the pairwise slopes, then the median intercept) of vₓ = a·i + c
    gives i* = −c/a; the reported node is the usable node of W nearest to i*. None (keep the
    magnitude's choice) when fewer than 3 nodes of W were homed or the fitted slope is not
    positive.

    One homing's magnitude is that node's whole pose error, its smallest value the homing with
    the least noise; under another light, with a few dozen inliers per homing, that is often a
    node 3–8 away (nodes 3.5 cm apart on a dense path). The line uses every homing nearby.

    >>> fwd = [np.nan, -0.31, -0.2, -0.12, 0.02, 0.1, 0.22, 0.3, np.nan]   # frame near node 4
    >>> along_path_node(fwd, centre=5, radius=4)
    4
    >>> along_path_node([0.3, 0.1, -0.1], centre=1, radius=1) is None      # slope not positive
    True
    """
    f = np.asarray(forward, dtype=np.float64).reshape(-1)
    n = f.shape[0]
    lo, hi = max(0, centre - radius), min(n, centre + radius + 1)
    idx = np.arange(lo, hi)
    ok = np.isfinite(f[lo:hi])
    if usable is not None:
        ok &= np.asarray(usable, dtype=bool).reshape(-1)[lo:hi]
    x, y = idx[ok].astype(np.float64), f[lo:hi][ok]
    if x.shape[0] < 3:
        return None
    i, j = np.triu_indices(x.shape[0], 1)
    slope = float(np.median((y[j] - y[i]) / (x[j] - x[i])))
    if not slope > 0.0:
        return None
    crossing = float(np.median(x - y / slope))
    return int(idx[ok][np.argmin(np.abs(x - crossing))])


def localize_places(
    magnitudes: ArrayLike,
    scores: ArrayLike,
    config: LocalizationConfig | None = None,
    *,
    first_index: int = 0,
    forward: ArrayLike | None = None,
) -> LocalizationResult:
    """The best and second well-separated places ranked by place similarity (thesis 5.3, 8.1,
    with the score in place of the magnitude).

    ``scores`` (L,) are place scores s_i — the fraction of RANSAC-verified inlier matches of
    the homing to node i (:func:`~snapnav.core.localize.search.place_score`), NaN where not
    evaluated — and ``magnitudes`` (L,) the homing magnitudes of the same homings. The rules of
    the module docstring run on the cost c_i = 1/s_i (:func:`score_cost`): median filter,
    best = filtered minimum of the cost (the highest score), second = the best
    well-separated local minimum (separation and ridge tests on the cost). Only the refinement
    uses the magnitude: the reported node is the raw magnitude minimum within ± ``radius`` of
    the best place — the magnitude is a control error and aligns within a place, but does not
    rank places. ``max_magnitude`` applies to the filtered magnitude there.

    >>> mags = [0.9, 0.5, 0.3, 0.5, 0.9, 0.6, 0.2, 0.6]   # the magnitude prefers node 6 …
    >>> inl = [.2, .6, .9, .6, .05, .08, .12, .08]        # … the place score node 2
    >>> r = localize_places(mags, inl, LocalizationConfig(median_window=1, min_separation_nodes=3))
    >>> r.best.index, r.second.index
    (2, 6)
    """
    cfg = config if config is not None else LocalizationConfig()
    raw = _as_curve(magnitudes)
    sc = np.array(scores, dtype=np.float64).reshape(-1)
    cost = score_cost(raw, sc)
    fcost = median_filter(cost, cfg.median_window)
    fmag = median_filter(raw, cfg.median_window)
    n = raw.shape[0]
    if n == 0 or not np.isfinite(fcost).any():
        return LocalizationResult(
            False, None, None, raw, fmag, first_index,
            "no node could be homed to (every magnitude is infinite)"
            if n else "the path has no nodes", scores=sc,
        )  # fmt: skip
    i, k, j = _pick(cost, fcost, raw, cfg)
    if forward is not None and cfg.align_radius > 0:
        fwd = np.asarray(forward, dtype=np.float64).reshape(-1)
        if fwd.shape != raw.shape:
            raise InputError(f"forward has shape {fwd.shape}, the magnitudes {raw.shape}")
        aligned = along_path_node(fwd, i, cfg.align_radius, np.isfinite(raw))
        k = k if aligned is None else aligned
    best = Candidate(first_index + k, float(raw[k]), float(fmag[k]), float(sc[k]))
    second = (
        None
        if j is None
        else Candidate(first_index + j, float(raw[j]), float(fmag[j]), float(sc[j]))
    )
    if best.filtered > cfg.max_magnitude:
        return LocalizationResult(
            False, best, second, raw, fmag, first_index,
            f"best filtered magnitude {best.filtered:.3f} exceeds max_magnitude "
            f"{cfg.max_magnitude:.3f}", scores=sc,
        )  # fmt: skip
    return LocalizationResult(True, best, second, raw, fmag, first_index, "", scores=sc)


def filtered_scores(result: LocalizationResult, config: LocalizationConfig) -> FloatArray:
    """The median-filtered place scores (L,) of a :func:`localize_places` result: 1/c̃ of
    the filtered cost c̃ (:func:`score_cost`), 0 where c̃ is +∞ (failed or not evaluated); the
    scores the belief is fed at the start and the double check (8.1's filter against spurious
    matches). Raises :class:`InputError` for a result without scores."""
    if result.scores is None:
        raise InputError("the localization has no place scores (use localize_places)")
    fcost = median_filter(score_cost(result.raw, result.scores), config.median_window)
    with np.errstate(divide="ignore"):
        return np.where(np.isfinite(fcost), 1.0 / fcost, 0.0)
