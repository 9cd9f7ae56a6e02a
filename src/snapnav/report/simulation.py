"""The report of a simulated scenario: figures like the thesis's, a metrics table, one HTML page.

:func:`write_report` takes a :class:`snapnav.sim.runner.ScenarioResult` (and optionally basin
results) and writes into a directory:

- ``trajectories.png`` — teach, sparse and dense repeat, nodes and transitions (fig. 7.2);
- ``offset.png`` — repeats started off the path and their lateral error (fig. 7.3), if any;
- ``localization.png`` — the magnitude curve of the first repeat's start frame (fig. 5.1/5.2);
- ``recovery.png`` — a repeat whose double check failed, with its reverse recovery (fig. 7.5);
- ``run_<label>.png`` — magnitude, inliers and command along each repeat;
- ``basin.png`` — the basin-of-attraction grid, if given;
- ``metrics.png``, ``summary.json`` and ``report.html`` (self-contained, images embedded).
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from snapnav.report import plots
from snapnav.report.html import Page
from snapnav.sim.metrics import project_onto_path
from snapnav.sim.runner import RepeatResult, ScenarioResult
from snapnav.sim.worlds import make_world

#: Columns of the metrics table.
COLUMNS: tuple[str, ...] = (
    "label", "completed", "final_state", "lateral_rms_m", "lateral_max_m",
    "lateral_rms_settled_m", "heading_rms_rad", "final_position_error_m", "progress_fraction",
    "duration_s", "nodes", "localized_node", "double_check_failed", "reverse_done",
)  # fmt: skip


def _slug(label: str) -> str:
    return re.sub(r"[^a-z0-9]+", "_", label.lower()).strip("_") or "run"


def nearest_node(node_poses: Any, pose: Sequence[float], heading_weight_m: float = 0.5) -> int:
    """Index of the node pose closest to ``pose``: ‖Δp‖ + ℓ·|Δψ| (ℓ in m/rad)."""
    n = np.asarray(node_poses, dtype=np.float64).reshape(-1, 3)
    if len(n) == 0:
        return -1
    d = np.linalg.norm(n[:, :2] - np.asarray(pose[:2]), axis=1)
    dpsi = np.abs(np.arctan2(np.sin(n[:, 2] - pose[2]), np.cos(n[:, 2] - pose[2])))
    return int(np.argmin(d + heading_weight_m * dpsi))


def _marks(r: RepeatResult) -> dict[str, tuple[float, ...]]:
    marks: dict[str, tuple[float, ...]] = {"starting position": (r.start.x, r.start.y, r.start.yaw)}
    for trig, name in (
        ("double_check_due", "double check position"),
        ("reverse_done", "back at the start (reverse done)"),
    ):
        ev = r.events(trig)
        if ev:
            marks[name] = tuple(ev[0].pose)
    return marks


def write_report(
    result: ScenarioResult,
    out_dir: str | Path,
    basin: Sequence[RepeatResult] = (),
    basin_grid: tuple[Sequence[float], Sequence[float]] | None = None,
    title: str | None = None,
    notes: Sequence[str] = (),
) -> Path:
    """Write the figures, ``summary.json`` and ``report.html`` to ``out_dir``; returns the HTML."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sc = result.scenario
    world = make_world(sc.world)
    teach_poses = result.teach.path_poses()
    page = Page(title or f"snapnav simulation: {sc.name}")
    page.text(
        f"Scenario {sc.name} ({sc.description}); robot {sc.robot}; camera {sc.camera.width}×"
        f"{sc.camera.height} at {sc.camera_hz:g} Hz; teach {result.teach.duration_s:.1f} s, nodes "
        + ", ".join(f"{v}: {len(p)}" for v, p in result.teach.paths.items())
        + "."
    )
    for note in notes:
        page.text(note)

    rows = [r.summary() for r in result.repeats] + [r.summary() for r in basin]
    page.heading("Metrics (ground truth)")
    page.table(rows, COLUMNS)
    plots.save(plots.metrics_table(rows, COLUMNS), out / "metrics.png")

    straight = [r for r in result.repeats if (r.start.x, r.start.y) == (sc.start.x, sc.start.y)]
    base = straight or result.repeats
    fig = plots.trajectories(
        teach_poses, {r.label: r.log.pose_array() for r in base},
        nodes=result.teach.node_poses.get("sparse"),
        transitions={r.label: r.log.transitions for r in base if r.variant == "sparse"},
        walls=world.walls, objects=world.objects, title=f"Trajectories: {sc.name}",
    )  # fmt: skip
    page.heading("Path tracking (thesis fig. 7.2)")
    page.image(plots.save(fig, out / "trajectories.png"), "learned path and playbacks from above")

    offset = [r for r in result.repeats if r not in straight] + list(basin)
    if offset:
        errs = {}
        for r in offset:
            proj = project_onto_path(r.log.pose_array(), teach_poses)
            errs[r.label] = (proj.progress_m, proj.lateral_m)
        fig = plots.offset_correction(
            teach_poses, {r.label: r.log.pose_array() for r in offset}, errs, walls=world.walls
        )
        page.heading("y-offset correction (thesis fig. 7.3)")
        page.image(plots.save(fig, out / "offset.png"), "repeats started off the path")

    first = next((r for r in result.repeats if r.localization_curve is not None), None)
    if first is not None and first.localization_curve is not None:
        localized = first.summary()["localized_node"]
        true = nearest_node(
            result.teach.node_poses.get(first.variant, []),
            (first.start.x, first.start.y, first.start.yaw),
        )
        fig = plots.localization_curve(
            first.localization_curve, localized, true if true >= 0 else None,
            title=f"Localization at the start of '{first.label}'",
        )  # fmt: skip
        page.heading("Localization curve (thesis fig. 5.1/5.2)")
        page.image(plots.save(fig, out / "localization.png"), "homing magnitude to every node")

    for r in result.repeats:
        if r.summary()["double_check_failed"]:
            fig = plots.recovery(teach_poses, r.log.pose_array(), _marks(r), walls=world.walls)
            page.heading(f"Recovery from a failed localization: {r.label} (thesis fig. 7.5)")
            page.image(plots.save(fig, out / f"recovery_{_slug(r.label)}.png"))

    if basin and basin_grid is not None:
        lat, head = basin_grid
        fig = plots.basin(
            lat, head, [r.metrics.completed for r in basin],
            [r.metrics.final_position_error_m for r in basin],
        )  # fmt: skip
        page.heading("Basin of attraction")
        page.image(plots.save(fig, out / "basin.png"), "completed dense repeats per start offset")

    page.heading("Along each run")
    for r in result.repeats:
        lg = r.log
        fig = plots.along_run(lg.stamps, lg.magnitude, lg.inliers, lg.command, lg.states, r.label)
        page.image(plots.save(fig, out / f"run_{_slug(r.label)}.png"), r.label)
        transitions = [e for e in lg.events if e.source != e.target]
        if transitions:
            page.code(
                "\n".join(
                    f"t={e.stamp:6.1f} s  {e.source} → {e.target}  [{e.trigger}] node "
                    f"{e.node_index}: {e.reason}"
                    for e in transitions[:40]
                )
            )

    summary = result.summary()
    summary["basin"] = [r.summary() for r in basin]
    (out / "summary.json").write_text(json.dumps(jsonable(summary), indent=2), encoding="utf-8")
    return page.write(out / "report.html")


def jsonable(x: Any) -> Any:
    """``x`` with NumPy scalars made Python numbers, tuples lists and non-finite floats None."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [jsonable(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, np.generic):
        return jsonable(x.item())
    return x
