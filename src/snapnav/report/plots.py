"""Plots of simulated (or recorded) runs, like the thesis's figures — matplotlib, no display.

Every function takes plain arrays (poses N×3 ``(x, y, ψ)`` in metres/radians, stamps in s) and
returns a :class:`matplotlib.figure.Figure` built without ``pyplot`` (no global state, no GUI
backend); :func:`save` writes it as PNG.

- :func:`trajectories` — teach, sparse and dense repeat from above, with nodes and sparse
  transitions (thesis fig. 7.2), over the world's floor plan.
- :func:`offset_correction` — repeats started with a y offset and their lateral error against
  progress along the path (fig. 7.3).
- :func:`localization_curve` — homing magnitude from the start frame to every node (fig. 5.1/5.2).
- :func:`recovery` — the path with a failed localization, the double check and the reverse
  recovery (fig. 7.5).
- :func:`along_run` — magnitude, inliers and command over time, with state changes.
- :func:`basin` — completed / not completed over a grid of start offsets.
- :func:`metrics_table` — a table of figures as an image.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from snapnav.errors import import_extra

import_extra("matplotlib", "report")  # a clear error before the imports below

from matplotlib.axes import Axes  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.patches import Polygon  # noqa: E402
from numpy.typing import NDArray  # noqa: E402

FloatArray = NDArray[np.float64]
Segment2 = tuple[tuple[float, float], tuple[float, float]]

#: Line styles of the runs, by label prefix.
COLORS = {"teach": "black", "dense": "tab:blue", "sparse": "tab:orange", "boat": "tab:green"}


def _color(label: str, k: int) -> str:
    """The variant's colour for a plain ``dense``/``sparse`` label, else one of a cycle."""
    return COLORS.get(label, f"C{(k + 2) % 10}")


def _arr(poses: Any) -> FloatArray:
    a = np.asarray(poses, dtype=np.float64)
    return a.reshape(-1, a.shape[-1]) if a.size else np.zeros((0, 3))


def floor_plan(
    ax: Axes, walls: Sequence[Segment2] = (), objects: Sequence[Sequence[tuple[float, float]]] = ()
) -> None:
    """Draw walls (grey lines) and object footprints (light grey polygons)."""
    for (x0, y0), (x1, y1) in walls:
        ax.plot([x0, x1], [y0, y1], color="0.45", lw=2.5, solid_capstyle="butt", zorder=1)
    for poly in objects:
        ax.add_patch(Polygon(np.asarray(poly), closed=True, fc="0.85", ec="0.6", zorder=1))


def _wall_points(walls: Sequence[Segment2]) -> list[FloatArray]:
    return [np.array([[a[0], a[1], 0.0], [b[0], b[1], 0.0]]) for a, b in walls]


def _frame_axes(ax: Axes, everything: Sequence[FloatArray], margin: float = 0.6) -> None:
    pts = (
        np.concatenate([p[:, :2] for p in everything if len(p)]) if everything else np.zeros((0, 2))
    )
    if len(pts):
        lo, hi = pts.min(axis=0) - margin, pts.max(axis=0) + margin
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)


def trajectories(
    teach: Any,
    repeats: Mapping[str, Any],
    nodes: Any = None,
    transitions: Mapping[str, Any] | None = None,
    walls: Sequence[Segment2] = (),
    objects: Sequence[Sequence[tuple[float, float]]] = (),
    title: str = "Trajectory",
) -> Figure:
    """Teach and repeat trajectories from above with nodes and transitions (thesis fig. 7.2)."""
    fig = Figure(figsize=(7.0, 6.0), dpi=100)
    ax = fig.add_subplot()
    floor_plan(ax, walls, objects)
    t = _arr(teach)
    ax.plot(t[:, 0], t[:, 1], color="black", lw=2.0, label="learned path", zorder=3)
    drawn = [t]
    for k, (label, poses) in enumerate(repeats.items()):
        p = _arr(poses)
        drawn.append(p)
        ax.plot(
            p[:, 0], p[:, 1], color=_color(label, k), lw=1.4, label=f"playback {label}", zorder=4
        )
        ax.plot(p[:1, 0], p[:1, 1], "o", color=_color(label, k), ms=5, zorder=5)
    if nodes is not None and len(_arr(nodes)):
        n = _arr(nodes)
        ax.plot(
            n[:, 0], n[:, 1], "s", mfc="none", mec="tab:red", ms=6, label="sparse nodes", zorder=6
        )
    for label, tr in (transitions or {}).items():
        tr_a = _arr(tr)
        if len(tr_a):
            ax.plot(tr_a[:, 0], tr_a[:, 1], "x", color="tab:purple", ms=7, mew=1.5,
                    label=f"{label} transitions", zorder=7)  # fmt: skip
    _frame_axes(ax, drawn + _wall_points(walls), margin=0.3)
    ax.set_title(title)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    return fig


def offset_correction(
    teach: Any,
    repeats: Mapping[str, Any],
    lateral_errors: Mapping[str, tuple[Any, Any]],
    walls: Sequence[Segment2] = (),
    title: str = "y-offset correction",
) -> Figure:
    """Left: trajectories of repeats started off the path; right: lateral error against progress
    (``lateral_errors[label] = (progress_m, lateral_m)``) — thesis fig. 7.3."""
    fig = Figure(figsize=(11.0, 4.6), dpi=100)
    ax, ax2 = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.2, 1.0]})
    floor_plan(ax, walls)
    t = _arr(teach)
    ax.plot(t[:, 0], t[:, 1], color="black", lw=2.0, label="learned path")
    drawn = [t]
    for k, (label, poses) in enumerate(repeats.items()):
        p = _arr(poses)
        drawn.append(p)
        ax.plot(p[:, 0], p[:, 1], color=f"C{k}", lw=1.3, label=label)
        ax.plot(p[:1, 0], p[:1, 1], "o", color=f"C{k}", ms=4)
    _frame_axes(ax, drawn)
    ax.set_title(title)
    ax.legend(fontsize=7, loc="best")
    for k, (label, (s, e)) in enumerate(lateral_errors.items()):
        ax2.plot(np.asarray(s), 100.0 * np.asarray(e), color=f"C{k}", lw=1.2, label=label)
    ax2.axhline(0.0, color="black", lw=0.8)
    ax2.set_xlabel("progress along the path [m]")
    ax2.set_ylabel("lateral error [cm] (left +)")
    ax2.grid(True, alpha=0.3)
    ax2.set_title("lateral error")
    fig.tight_layout()
    return fig


def localization_curve(
    magnitudes: Any,
    chosen: int | None = None,
    true_node: int | None = None,
    title: str = "Localization",
) -> Figure:
    """Homing magnitude against node index (thesis fig. 5.1/5.2); failed homings (∞) as crosses
    at the top."""
    m = np.asarray(magnitudes, dtype=np.float64)
    fig = Figure(figsize=(7.0, 3.4), dpi=100)
    ax = fig.add_subplot()
    idx = np.arange(len(m))
    finite = np.isfinite(m)
    top = float(np.max(m[finite])) * 1.1 if np.any(finite) else 1.0
    ax.plot(idx[finite], m[finite], ".-", color="tab:blue", lw=1.0, ms=3, label="magnitude")
    if np.any(~finite):
        ax.plot(idx[~finite], np.full(int(np.sum(~finite)), top), "x", color="tab:red",
                ms=4, label="homing failed")  # fmt: skip
    if chosen is not None:
        ax.axvline(chosen, color="tab:green", ls="--", label=f"localized: node {chosen}")
    if true_node is not None:
        ax.axvline(true_node, color="black", ls=":", label=f"ground truth: node {true_node}")
    ax.set_xlabel("node index")
    ax.set_ylabel("homing magnitude")
    ax.set_ylim(0.0, top * 1.05)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title)
    fig.tight_layout()
    return fig


def recovery(
    teach: Any,
    repeat: Any,
    marks: Mapping[str, Sequence[float]],
    walls: Sequence[Segment2] = (),
    title: str = "Recovery from a failed localization",
) -> Figure:
    """The learned path and a dense playback that localized wrongly, stopped for the double check,
    reversed and completed (thesis fig. 7.5). ``marks`` name poses (x, y[, ψ]) — start, double
    check, … — drawn as dots with an arrow for the heading (a turn on the spot shows as arrows
    at one point)."""
    fig = Figure(figsize=(6.5, 6.5), dpi=100)
    ax = fig.add_subplot()
    floor_plan(ax, walls)
    t, r = _arr(teach), _arr(repeat)
    ax.plot(t[:, 0], t[:, 1], color="black", lw=2.0, label="learned path")
    ax.plot(r[:, 0], r[:, 1], color="tab:blue", lw=1.4, label="playback dense")
    for k, (name, pose) in enumerate(marks.items()):
        color = f"C{k + 3}"
        ax.plot([pose[0]], [pose[1]], "o", color=color, ms=8 - 1.5 * k, label=name, zorder=6)
        if len(pose) > 2:
            ax.annotate(
                "", xy=(pose[0] + 0.6 * math.cos(pose[2]), pose[1] + 0.6 * math.sin(pose[2])),
                xytext=(pose[0], pose[1]), zorder=7,
                arrowprops={"arrowstyle": "->", "color": color, "lw": 1.8},
            )  # fmt: skip
    _frame_axes(ax, [t, r, *_wall_points(walls)], margin=0.3)
    ax.legend(fontsize=8, loc="best")
    ax.set_title(title)
    fig.tight_layout()
    return fig


def along_run(
    stamps: Any, magnitude: Any, inliers: Any, command: Any, states: Sequence[str], title: str = ""
) -> Figure:
    """Homing magnitude, inliers and commanded (v, ω) over time; state changes as vertical lines."""
    t = np.asarray(stamps, dtype=np.float64)
    fig = Figure(figsize=(8.0, 5.0), dpi=100)
    ax1, ax2, ax3 = fig.subplots(3, 1, sharex=True)
    m = np.asarray(magnitude, dtype=np.float64)
    ax1.plot(t, np.where(np.isfinite(m), m, np.nan), color="tab:blue", lw=1.0)
    ax1.set_ylabel("magnitude")
    ax2.plot(t, np.asarray(inliers), color="tab:gray", lw=1.0)
    ax2.set_ylabel("inliers")
    c = np.asarray(command, dtype=np.float64).reshape(-1, 2)
    ax3.plot(t, c[:, 0], label="v [m/s]", lw=1.0)
    ax3.plot(t, c[:, 1], label="ω [rad/s]", lw=1.0)
    ax3.set_ylabel("command")
    ax3.set_xlabel("t [s]")
    ax3.legend(fontsize=7, loc="upper right")
    for i in range(1, len(states)):
        if states[i] != states[i - 1]:
            for ax in (ax1, ax2, ax3):
                ax.axvline(t[i], color="tab:red", lw=0.7, alpha=0.6)
            ax1.text(t[i], ax1.get_ylim()[1], states[i].lower(), fontsize=6, rotation=90,
                     va="top", ha="right", color="tab:red")  # fmt: skip
    for ax in (ax1, ax2, ax3):
        ax.grid(True, alpha=0.3)
    ax1.set_title(title)
    fig.tight_layout()
    return fig


def basin(
    lateral_m: Sequence[float],
    heading_rad: Sequence[float],
    completed: Any,
    final_error_m: Any | None = None,
    title: str = "Basin of attraction (dense)",
) -> Figure:
    """Completed (green) or not (red) per start offset: ``completed[i][j]`` for lateral i and
    heading j."""
    c = np.asarray(completed, dtype=bool).reshape(len(lateral_m), len(heading_rad))
    fig = Figure(figsize=(5.5, 4.2), dpi=100)
    ax = fig.add_subplot()
    ax.imshow(
        np.where(c, 1.0, 0.0).T, cmap="RdYlGn", vmin=0, vmax=1, origin="lower", aspect="auto",
        extent=(-0.5, len(lateral_m) - 0.5, -0.5, len(heading_rad) - 0.5),
    )  # fmt: skip
    if final_error_m is not None:
        e = np.asarray(final_error_m, dtype=np.float64).reshape(c.shape)
        for i in range(c.shape[0]):
            for j in range(c.shape[1]):
                ax.text(i, j, f"{100 * e[i, j]:.0f} cm", ha="center", va="center", fontsize=7)
    ax.set_xticks(range(len(lateral_m)), [f"{v:+.2f}" for v in lateral_m])
    ax.set_yticks(range(len(heading_rad)), [f"{math.degrees(v):+.0f}°" for v in heading_rad])
    ax.set_xlabel("lateral start offset [m]")
    ax.set_ylabel("heading start offset")
    ax.set_title(f"{title}: {100 * c.mean():.0f} % completed")
    fig.tight_layout()
    return fig


def metrics_table(rows: Sequence[Mapping[str, Any]], columns: Sequence[str]) -> Figure:
    """A table (one row per run) of the given columns, as an image."""
    cells = [[_fmt(r.get(c)) for c in columns] for r in rows]
    fig = Figure(figsize=(min(16.0, 1.3 * len(columns) + 1.0), 0.4 * len(rows) + 0.8), dpi=100)
    ax = fig.add_subplot()
    ax.axis("off")
    table = ax.table(cellText=cells or [[""] * len(columns)], colLabels=list(columns), loc="center")
    table.auto_set_font_size(False)
    table.set_fontsize(8)
    table.scale(1.0, 1.3)
    fig.tight_layout()
    return fig


def _fmt(v: Any) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return "—" if math.isnan(v) else f"{v:.3g}"
    return "" if v is None else str(v)


def save(fig: Figure, path: str | Path) -> Path:
    """Write ``fig`` as PNG to ``path`` (parent directories created) and return the path."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p, format="png")
    return p


def localization_curves(picks: Sequence[int], curves: FloatArray, best: Sequence[int]) -> Figure:
    """Localization of a recorded run: the magnitude curve of the first and last sampled frame,
    and log10 magnitude over sampled frame × node with the localized node of each frame.

    ``curves`` (len(picks), n_nodes) holds the magnitudes (+∞: failed, not drawn); ``best`` the
    localized node per sampled frame (−1: none)."""
    fig = Figure(figsize=(11, 4))
    ax_curve, ax_map = fig.subplots(1, 2)
    finite = np.where(np.isfinite(curves), curves, np.nan)
    ax_curve.plot(finite[0], marker=".", label=f"frame {picks[0]}")
    if len(picks) > 1:
        ax_curve.plot(finite[-1], marker=".", label=f"frame {picks[-1]}")
    ax_curve.set_xlabel("node")
    ax_curve.set_ylabel("homing magnitude (failed: not drawn)")
    ax_curve.set_title("localization curve")
    ax_curve.legend()
    with np.errstate(divide="ignore", invalid="ignore"):
        img = np.log10(finite)
    extent = (-0.5, curves.shape[1] - 0.5, -0.5, len(picks) - 0.5)
    im = ax_map.imshow(img, aspect="auto", origin="lower", interpolation="nearest", extent=extent)
    rows = [i for i, b in enumerate(best) if b >= 0]
    ax_map.plot([best[i] for i in rows], rows, "r.", label="localized node")
    ax_map.set_xlabel("node")
    ax_map.set_ylabel("sampled frame #")
    ax_map.set_title("log10 magnitude, frame × node")
    fig.colorbar(im, ax=ax_map)
    ax_map.legend(loc="upper left")
    fig.tight_layout()
    return fig


def homing_along_run(
    stamps: FloatArray, magnitudes: FloatArray, ok: NDArray[np.bool_], nodes: NDArray[np.int64]
) -> Figure:
    """Homing along a recorded run: the magnitude to the best node (failures marked) and the best
    node (−1: lost) against time since the first frame."""
    fig = Figure(figsize=(9, 6))
    ax_m, ax_n = fig.subplots(2, 1, sharex=True)
    t = stamps - stamps[0] if stamps.size else stamps
    mags = np.where(np.isfinite(magnitudes), magnitudes, np.nan)
    ax_m.plot(t, mags, ".-")
    if (~ok).any():
        ax_m.plot(t[~ok], np.zeros(int((~ok).sum())), "rx", label="homing failed")
        ax_m.legend()
    ax_m.set_ylabel("homing magnitude to best node")
    ax_n.step(t, nodes, where="post")
    ax_n.set_ylabel("best node (-1: lost)")
    ax_n.set_xlabel("time since first frame, s")
    fig.tight_layout()
    return fig
