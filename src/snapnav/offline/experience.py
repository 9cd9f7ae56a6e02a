"""Add a recorded run to an existing map as an experience (``snapnav teach --experience NAME``).

A person drives the taught path again under other conditions (dusk, another season) while a bag
records the camera; this module turns that run into experience ``NAME`` of the map
(:mod:`snapnav.core.experiences`), as a repeat run recording it would, but without the robot
driving itself: the operator drove, so every frame only has to be placed on the path.

Each frame is described with the map's own detector and homed to the nodes within ±``window`` of
the node the previous frame was closest to (to every node, through the map's place index when it
has one, at the start and after a frame that homed to none). For every node *k* the frame whose
homing to *k* has the smallest magnitude (at least ``min_inliers`` inliers) is kept, with the
node's pose relative to it, o = ν_R/λ of that homing (eq. 4.6, first order; what
:meth:`~snapnav.core.experiences.Experiences.observe` records on the robot). Nothing is written
until the whole run has been read: a bag that fails half way leaves the map as it was. Then the
kept views are added to the map in one pass (:meth:`~snapnav.io.pathmap.PathMap.add_experience`,
a version-1 map is migrated in the first write).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from snapnav.config import Settings
from snapnav.core.experiences import ExperienceConfig
from snapnav.core.frame import Frame
from snapnav.core.homing import HomingResult
from snapnav.core.localize import LocalizationConfig, localize_places
from snapnav.core.localize.place_index import PlaceIndexConfig
from snapnav.core.localize.search import PLACE_INDEX_KEY, homing_curves, stored_index
from snapnav.core.path import check_experience_name
from snapnav.core.view import View
from snapnav.errors import SnapnavError
from snapnav.io.bags import RunReader, RunTopics
from snapnav.io.pathmap import PathMap
from snapnav.offline.evaluate import homing_for_map


def record_experience(
    bag: Path,
    map_path: Path,
    name: str,
    topics: RunTopics,
    settings: Settings,
    *,
    window: int = 5,
    depth_tolerance_s: float = 0.05,
) -> dict[str, Any]:
    """Record the run in ``bag`` as experience ``name`` of the map at ``map_path`` (see the
    module docstring); returns a summary (frames, nodes recorded, median inliers)."""
    check_experience_name(name)
    if window < 1:
        raise SnapnavError(f"window must be ≥ 1, got {window}")
    if not map_path.exists():
        raise SnapnavError(f"{map_path} does not exist: teach the path first (without "
                           "--experience), then add experiences to it")  # fmt: skip
    experiences = getattr(settings.navigator, "experiences", None) or ExperienceConfig()
    supervisor = getattr(settings.navigator, "supervisor", None)
    with PathMap.open(map_path) as pathmap:
        n = len(pathmap)
        if n == 0:
            raise SnapnavError(f"map {map_path} has no nodes")
        variant_cfg = getattr(supervisor, pathmap.metadata.variant, None)
        loc_cfg = getattr(variant_cfg, "localization", None) or LocalizationConfig()
        homing = homing_for_map(pathmap, settings)
        views = [pathmap.view(i) for i in range(n)]
        index_cfg = getattr(settings.navigator, "place_index", None) or PlaceIndexConfig()
        index = stored_index(pathmap, index_cfg)
        kept, frames, localized = _best_frames(
            bag, topics, settings, depth_tolerance_s, homing, views, index, loc_cfg, window,
            experiences.min_inliers,
        )  # fmt: skip
    if frames == 0:
        raise SnapnavError(f"no frames on {topics.image} in {bag}; the map is unchanged")
    if not kept:
        raise SnapnavError(
            f"no frame of {bag} homed to a node of {map_path} with {experiences.min_inliers} "
            "inliers or more (another place, or a detector the map was not taught with?); "
            "the map is unchanged"
        )
    with PathMap.resume(map_path) as store:
        for k in sorted(kept):
            _, view, offset, _ = kept[k]
            store.add_experience(name, k, view, offset)
        indexed = _store_experience_index(store, settings)
    inliers = [v[3] for v in kept.values()]
    return {"map": str(map_path), "experience": name, "frames": frames, "nodes": n,
            "recorded": len(kept), "localized_frames": localized,
            "experience_index_stored": indexed,
            "median_inliers": float(np.median(inliers))}  # fmt: skip


def _best_frames(
    bag: Path,
    topics: RunTopics,
    settings: Settings,
    depth_tolerance_s: float,
    homing: Any,
    views: list[View],
    index: Any,
    loc_cfg: LocalizationConfig,
    window: int,
    min_inliers: int,
) -> tuple[dict[int, tuple[float, View, tuple[float, float, float], int]], int, int]:
    """Per node the best frame (magnitude, view, offset, inliers), the frames read and how many
    of them homed to some node."""
    n = len(views)
    kept: dict[int, tuple[float, View, tuple[float, float, float], int]] = {}
    best: int | None = None
    frames = localized = 0
    with RunReader(bag, topics, depth_tolerance_s=depth_tolerance_s, joy=settings.joy) as run:
        for event in run.events():
            if not isinstance(event, Frame):
                continue
            frames += 1
            view = homing.describe(event.image, event.depth, stamp=event.stamp)
            homed: dict[int, HomingResult] = {}
            if best is None:
                curves = homing_curves(homing, view, views.__getitem__, 0, n, loc_cfg,
                                       (lambda: index) if index is not None else None,
                                       homed)  # fmt: skip
                place = localize_places(*curves, loc_cfg)
                best = place.best.index if place.ok and place.best is not None else None
                if best is None:
                    continue
            lo, hi = max(0, best - window), min(n, best + window + 1)
            todo = [k for k in range(lo, hi) if k not in homed]
            for k in todo:
                homed[k] = homing.home(view, views[k])
            good = {k: r for k, r in homed.items() if lo <= k < hi and r.ok}
            if not good:
                best = None
                continue
            localized += 1
            best = min(good, key=lambda k: good[k].magnitude)
            for k, r in good.items():
                if r.n_inliers < min_inliers:
                    continue
                if k not in kept or r.magnitude < kept[k][0]:
                    kept[k] = (float(r.magnitude), view, r.pose_error(), int(r.n_inliers))
    return kept, frames, localized


def _store_experience_index(store: PathMap, settings: Settings) -> bool:
    """Store the index of the map's experiences for its place index, as a repeat on the
    writable map would (``Navigator.place_index``), so that a repeat of the map does not read
    every experience view before its first localization; only where the map stores a place
    index (a path short enough to be searched exhaustively has none). Whether it did."""
    from snapnav.core.navigator import Navigator, NavigatorConfig

    if store.read_derived(PLACE_INDEX_KEY) is None:
        return False
    cfg = settings.navigator if isinstance(settings.navigator, NavigatorConfig) else None
    nav = Navigator(store.metadata.camera, cfg or NavigatorConfig())
    nav.start_repeat(store)
    return nav.place_index().has_experiences
