"""The one localization search loop: the homing magnitude of a frame to a stretch of the path.

Thesis 5.3 homes the frame to every node and reads the minima of that curve. On a long path that
is too slow, so the bag-of-words :class:`~snapnav.core.localize.place_index.PlaceIndex` gives a
shortlist first and only those nodes are homed to; the rest count as +∞. When no shortlisted
node scores at least ``second_look_below`` (a weak look: another light or season, where the true
place can rank far down), the peak nodes of the next ``second_look`` distinct places are homed
to as well (one homing each, about 0.1 s for 42). The evaluated stretch is
then grown around the best node and around the best one well separated from it until each lies
at least ``margin = 2·(median_window // 2) + radius`` nodes inside it, so the median-filtered curve
near both candidates is exactly what exhaustive homing would give.

Every caller that needs a localization curve (the :class:`~snapnav.core.navigator.Navigator`, the
simulator's report, ``snapnav evaluate``) uses :func:`homing_curves` (or :func:`magnitude_curve`,
its magnitudes), so they see one curve. Each homing gives two numbers: the magnitude (a control
error, used to align on the best place) and the place score (the fraction of verified inliers,
used to rank places: :mod:`snapnav.core.localize.belief`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from snapnav.core.homing.result import HomingResult
from snapnav.core.localize.config import LocalizationConfig
from snapnav.core.localize.place_index import PlaceIndex, PlaceIndexConfig
from snapnav.core.view import View
from snapnav.errors import InputError

FloatArray = NDArray[np.float64]

#: Key of the place index among a map's derived data (``PathMap.store_derived``).
PLACE_INDEX_KEY = "place_index"


class Homer(Protocol):
    """What the search needs of :class:`~snapnav.core.homing.VisualHoming`."""

    def home(self, current: View, target: View) -> HomingResult: ...


def build_index(path: Any, config: PlaceIndexConfig) -> PlaceIndex:
    """A :class:`PlaceIndex` over every node of ``path`` (reads each view and thumbnail once)."""
    views_of = getattr(path, "views", None)
    views = list(views_of()) if callable(views_of) else [path.view(i) for i in range(len(path))]
    thumbs = node_thumbnails(path) if config.glance else None
    return PlaceIndex.build(views, config, thumbnails=thumbs)


def node_thumbnails(path: Any) -> list[Any]:
    """Every node's thumbnail (None where it has none): one query on a ``PathMap``
    (``thumbnails()``), else ``node(i).thumbnail``."""
    bulk = getattr(path, "thumbnails", None)
    if callable(bulk):
        return list(bulk())
    return [getattr(path.node(i), "thumbnail", None) for i in range(len(path))]


def stored_index(path: Any, config: PlaceIndexConfig) -> PlaceIndex | None:
    """The index a map stores for its current nodes, if any and built with ``config``."""
    read = getattr(path, "read_derived", None)
    data = read(PLACE_INDEX_KEY) if callable(read) else None
    if data is None:
        return None
    try:
        index = PlaceIndex.from_bytes(data, config)
    except InputError:
        return None  # another vocabulary configuration or damaged: build afresh
    if index.n_nodes != len(path):
        return None
    width = _descriptor_width(path)
    if width is not None and index.vocabulary.descriptor_width != width:
        return None  # trained on other descriptors than the map's: never handed to faiss
    if config.glance and not index.has_glance:
        index.attach_glances(node_thumbnails(path))  # stored before the glance, or other options
    return index


def _descriptor_width(path: Any) -> int | None:
    """The descriptor width of the map's first node that has features (None if none has)."""
    for i in range(min(len(path), 16)):
        desc = path.view(i).descriptors
        if desc.ndim == 2 and desc.shape[0] > 0:
            return int(desc.shape[1])
    return None


def two_candidates(curve: FloatArray, separation: int) -> list[int]:
    """The index of the lowest finite value of ``curve`` and of the lowest one more than
    ``separation`` away from it (those that exist).

    >>> two_candidates(np.array([3.0, 1.0, 2.0, 5.0, 0.5, 4.0]), 1)
    [4, 1]
    """
    if not np.isfinite(curve).any():
        return []
    best = int(np.argmin(curve))
    rest = curve.copy()
    rest[max(0, best - separation) : best + separation + 1] = math.inf
    return [best, int(np.argmin(rest))] if np.isfinite(rest).any() else [best]


def place_score(result: HomingResult) -> float:
    """The place similarity s = n_in / √(n_c · n_t) ∈ [0, 1] of one homing: its RANSAC-verified
    inlier matches relative to the features of both views (the Ochiai coefficient of the two
    feature sets; 0 for a failed homing). Normalising by both views makes it peak where the two
    views show the same scene: a node further back sees more than the frame (n_t larger), one
    further ahead less (fewer inliers). See :mod:`snapnav.core.localize.belief`."""
    if not result.ok or result.n_current_features <= 0 or result.n_target_features <= 0:
        return 0.0
    return float(result.n_inliers / math.sqrt(result.n_current_features * result.n_target_features))


def homing_curves(
    homing: Homer,
    view: View,
    node_view: Callable[[int], View],
    first: int,
    stop: int,
    config: LocalizationConfig,
    index: Callable[[], PlaceIndex] | None = None,
    results: dict[int, HomingResult] | None = None,
    include: Sequence[int] = (),
    alternatives: Callable[[int], Sequence[View]] | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Homing magnitudes and place scores (each (stop − first,)) of ``view`` to nodes
    ``first..stop-1``, from one homing per evaluated node.

    A magnitude is +∞ where a homing failed or, with the place index, where a node was not
    homed to; a score (:func:`place_score`, fraction of verified inliers) is 0 where the homing
    failed and NaN where the node was not homed to. ``node_view(i)`` returns node i's
    snapshot; ``index`` (None: exhaustive) returns the place index of the whole path, asked for
    only when it is used. With the index, the evaluated stretch is grown around the best two
    candidates by magnitude **and** by score until each lies ``margin`` nodes inside it.
    ``results``, if given, receives every homing result by node index (for callers that need
    more than the curves, without homing again). ``include`` (map indices) are homed in any
    case: the nodes a double check must judge, whether or not the index shortlists them.
    ``alternatives(i)`` (map index) are other views of node i (its experiences,
    :mod:`snapnav.core.experiences`): the node's homing is the one of the highest place score
    among its views.
    """
    n = stop - first
    out = np.full(n, math.inf)
    score = np.full(n, math.nan)
    done = np.zeros(n, bool)

    def home(local: NDArray[np.intp]) -> None:
        for i in local:
            r = homing.home(view, node_view(first + int(i)))
            for other in alternatives(first + int(i)) if alternatives is not None else ():
                r2 = homing.home(view, other)
                if place_score(r2) > place_score(r):
                    r = r2
            out[i] = r.magnitude
            score[i] = place_score(r)
            if results is not None:
                results[first + int(i)] = r
        done[local] = True

    if index is None or view.n == 0:
        home(np.arange(n))
        return out, score
    must = np.asarray(sorted(set(include)), dtype=np.intp) - first
    must = must[(must >= 0) & (must < n)]
    pi = index()
    shortlist = pi.shortlist(view, more=pi.config.second_look)
    verify = shortlist.verify - first
    verify = verify[(verify >= 0) & (verify < n)].astype(np.intp)
    home(np.union1d(verify, must).astype(np.intp))
    if np.nan_to_num(score[done]).max(initial=0.0) < pi.config.second_look_below:
        # a weak look (another light, another season): the true place may rank lower, so home
        # the peaks of the next distinct places too; the growth below widens the best of them
        more = shortlist.more - first
        more = more[(more >= 0) & (more < n)].astype(np.intp)
        home(more[~done[more]])
    margin = 2 * (config.median_window // 2) + config.radius
    for _ in range(64):  # each round walks at most ``margin`` nodes down a slope
        missing: set[int] = set()
        with np.errstate(divide="ignore"):
            cost = np.where(done, 1.0 / np.nan_to_num(score), math.inf)
        for curve in (out, cost):
            for b in two_candidates(curve, config.min_separation_nodes):
                lo, hi = max(0, b - margin), min(n, b + margin + 1)
                missing.update((np.flatnonzero(~done[lo:hi]) + lo).tolist())
        if not missing:
            break
        home(np.array(sorted(missing), dtype=np.intp))
    return out, score


def magnitude_curve(
    homing: Homer,
    view: View,
    node_view: Callable[[int], View],
    first: int,
    stop: int,
    config: LocalizationConfig,
    index: Callable[[], PlaceIndex] | None = None,
) -> FloatArray:
    """Homing magnitudes (stop − first,) of ``view`` to nodes ``first..stop-1``; +∞ where a
    homing failed or, with the place index, where a node was not homed to
    (:func:`homing_curves` without the scores)."""
    return homing_curves(homing, view, node_view, first, stop, config, index)[0]
