"""Replay a recorded run against a map offline (``snapnav evaluate``): the localization curve on
frames spread over the run and the homing magnitude along it, as CSV and PNG.

The curves come from the one search loop (:func:`~snapnav.core.localize.search.magnitude_curve`)
and the map's own detector, so they are what the Navigator would see.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from snapnav.config import Settings
from snapnav.core.frame import Frame
from snapnav.core.homing import HomingConfig, HomingResult, VisualHoming
from snapnav.core.localize import LocalizationConfig
from snapnav.core.localize.search import homing_curves, magnitude_curve
from snapnav.errors import SnapnavError
from snapnav.io import jsonout
from snapnav.io.bags import PoseSample, RunReader, RunTopics
from snapnav.io.pathmap import PathMap
from snapnav.report import plots


@dataclasses.dataclass
class AlongRun:
    """One row of the homing-along-the-run table."""

    frame: int
    stamp: float
    node: int
    magnitude: float
    ok: bool
    n_inliers: int
    localized: bool
    x: float = math.nan
    y: float = math.nan
    yaw: float = math.nan


def homing_for_map(pathmap: PathMap, settings: Settings) -> VisualHoming:
    """The homing a navigator would repeat ``pathmap`` with: the config's options with the
    map's own detector, and the normalisation and heading prior for the map's robot."""
    homing_cfg = getattr(settings.navigator, "homing", None) or HomingConfig()
    meta = pathmap.metadata
    resolved = homing_cfg.for_robot(meta.robot)  # as the navigator
    features = dataclasses.replace(
        resolved.features, type=meta.feature_type, params=dict(meta.feature_params)
    )  # the map's detector, whatever the config says: descriptors must be comparable
    return VisualHoming(meta.camera, dataclasses.replace(resolved, features=features))


def evaluate_run(
    map_path: Path,
    bag: Path,
    out: Path,
    topics: RunTopics,
    settings: Settings,
    *,
    curve_frames: int = 30,
    window: int = 5,
    every: int = 1,
    depth_tolerance_s: float = 0.05,
) -> dict[str, Any]:
    """Replay a run against a map (opened read-only) and write CSV and PNG results to ``out``.

    - Localization curve: for ``curve_frames`` frames spread over the run, the homing magnitude
      to every node and the localized node (the supervisor's
      :func:`~snapnav.core.localize.curve.localize_magnitudes`).
    - Along the run: every ``every``-th frame is homed to the nodes within ± ``window`` of the
      previous best node (all nodes until the first localization, and again after a loss); the
      row records the best node and its magnitude, plus the ground-truth pose if the bag has one.
    """
    from snapnav.core.frame import Frame
    from snapnav.core.localize.curve import localize_magnitudes
    from snapnav.io.bags import PoseSample
    from snapnav.io.pathmap import PathMap

    if window < 0 or every < 1 or curve_frames < 1:
        raise SnapnavError(
            f"window must be ≥ 0, every ≥ 1 and curve_frames ≥ 1, got {window}, {every}, "
            f"{curve_frames}"
        )
    _output_directory(out)
    with PathMap.open(map_path) as pathmap:
        n_nodes = len(pathmap)
        # the localization rules of the map's variant (supervisor.sparse / supervisor.dense)
        supervisor = getattr(settings.navigator, "supervisor", None)
        variant_cfg = getattr(supervisor, pathmap.metadata.variant, None)
        loc_cfg = getattr(variant_cfg, "localization", None) or LocalizationConfig()
        if n_nodes == 0:
            raise SnapnavError(f"map {map_path} has no nodes")
        homing = homing_for_map(pathmap, settings)
        views = [pathmap.view(i) for i in range(n_nodes)]
        with RunReader(bag, topics, depth_tolerance_s=depth_tolerance_s, joy=settings.joy) as run:
            frames: list[tuple[int, Frame]] = []
            poses: list[PoseSample] = []
            for event in run.events():
                if isinstance(event, Frame):
                    frames.append((len(frames), event))
                elif isinstance(event, PoseSample):
                    poses.append(event)
        if not frames:
            raise SnapnavError(f"no frames on {topics.image} in {bag}")
        pose_t = np.array([p.stamp for p in poses])

        def pose_at(t: float) -> tuple[float, float, float]:
            if not poses:
                return math.nan, math.nan, math.nan
            return poses[int(np.argmin(np.abs(pose_t - t)))].xy_yaw

        # the localization curve on frames spread over the run
        count = max(1, min(curve_frames, len(frames)))
        picks = sorted({round(float(x)) for x in np.linspace(0, len(frames) - 1, count)})
        curve_rows: list[tuple[int, float, int, float]] = []
        curves: list[np.ndarray] = []
        best_nodes: list[int] = []
        for k in picks:
            _, frame = frames[k]
            view = homing.describe(frame.image, frame.depth, stamp=frame.stamp)
            mags = magnitude_curve(homing, view, views.__getitem__, 0, n_nodes, loc_cfg)
            curves.append(mags)
            result = localize_magnitudes(mags, loc_cfg)
            best_nodes.append(result.index if result.index is not None else -1)
            curve_rows.extend((k, frame.stamp, i, float(m)) for i, m in enumerate(mags))

        # homing along the run, tracking the best node within a window
        rows: list[AlongRun] = []
        best: int | None = None
        for k, frame in frames[:: max(1, every)]:
            view = homing.describe(frame.image, frame.depth, stamp=frame.stamp)
            lo, hi = (0, n_nodes) if best is None else (
                max(0, best - window), min(n_nodes, best + window + 1))  # fmt: skip
            homed: dict[int, HomingResult] = {}
            mags, _ = homing_curves(homing, view, views.__getitem__, lo, hi, loc_cfg, None, homed)
            i_best = lo + int(np.argmin(mags))
            r_best = homed[i_best]
            localized = bool(r_best.ok)
            best = i_best if localized else None
            x, y, yaw = pose_at(frame.stamp)
            rows.append(AlongRun(k, frame.stamp, i_best if localized else -1, r_best.magnitude,
                                 r_best.ok, r_best.n_inliers, localized, x, y, yaw))  # fmt: skip

    try:
        return _write_outputs(out, map_path, bag, n_nodes, frames, picks, curve_rows, curves,
                              best_nodes, rows)  # fmt: skip
    except OSError as exc:
        raise SnapnavError(f"cannot write the results to {out}: {exc.strerror or exc}") from exc


def _output_directory(out: Path) -> None:
    """Create ``out`` (a directory) before the run, so a bad ``--out`` fails at once."""
    if out.exists() and not out.is_dir():
        raise SnapnavError(f"{out} exists and is not a directory; --out names a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SnapnavError(f"cannot create the output directory {out}: {exc.strerror}") from exc
    if not os.access(out, os.W_OK | os.X_OK):
        raise SnapnavError(f"cannot write to the output directory {out}: permission denied")


def _write_outputs(
    out: Path, map_path: Path, bag: Path, n_nodes: int, frames: list[tuple[int, Frame]],
    picks: list[int], curve_rows: list[tuple[int, float, int, float]], curves: list[Any],
    best_nodes: list[int], rows: list[AlongRun],
) -> dict[str, Any]:  # fmt: skip
    """Write the CSV, PNG and JSON results; returns the summary."""
    write_csv(out / "localization_curve.csv", ["frame", "stamp", "node", "magnitude"],
               curve_rows)  # fmt: skip
    write_csv(
        out / "localization_best.csv", ["frame", "stamp", "best_node"],
        [(k, frames[k][1].stamp, b) for k, b in zip(picks, best_nodes, strict=True)],
    )  # fmt: skip
    fields = [f.name for f in dataclasses.fields(AlongRun)]
    write_csv(out / "homing_along_run.csv", fields,
               [dataclasses.astuple(r) for r in rows])  # fmt: skip
    plots.save(
        plots.localization_curves(picks, np.array(curves), best_nodes),
        out / "localization_curve.png",
    )
    plots.save(
        plots.homing_along_run(
            np.array([r.stamp for r in rows]),
            np.array([r.magnitude for r in rows]),
            np.array([r.ok for r in rows]),
            np.array([r.node for r in rows]),
        ),
        out / "homing_along_run.png",
    )
    finite = [r.magnitude for r in rows if math.isfinite(r.magnitude)]
    summary = {
        "map": str(map_path), "bag": str(bag), "nodes": n_nodes, "frames": len(frames),
        "curve_frames": len(picks), "rows": len(rows),
        "localized_fraction": sum(r.localized for r in rows) / max(1, len(rows)),
        "median_magnitude": float(np.median(finite)) if finite else math.inf,
        "outputs": sorted(p.name for p in out.iterdir()),
    }  # fmt: skip
    (out / "summary.json").write_text(jsonout.dumps(summary, indent=2) + "\n")  # ∞ → null
    return summary


def write_csv(path: Path, header: list[str], rows: Any) -> None:
    with path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(header)
        writer.writerows(rows)
