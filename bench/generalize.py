"""Generalization benchmark: dense teach-and-repeat in procedural worlds nobody tuned to.

For each world i = 0 … N−1 (kind ``kinds[i % len(kinds)]``, seed ``first_seed + i``; worlds from
:mod:`snapnav.sim.procedural`) the robot is taught the world's route once, then repeats it with
the README's default navigator (``Navigator(cam, NavigatorConfig(variant="dense"))``; its speed
limits raised to 1.25 × the teach speed where that exceeds 0.5 m/s, as a faster robot would be
configured) from every start offset (default: taught start, 0.3 m left, 0.3 m right,
+10°, −10°). Robot and sensor vary per seed (:meth:`Variation.sample`: camera 10/15/30 Hz,
latency 0–100 ms, motor lag 0.05–0.3 s, slip 0–5 %, teach speed 0.2–0.8 m/s) or, with
``--fixed``, are the reference condition for every world (10 Hz camera, motor lag 0.15 s, 3 %
slip, taught at 0.35 m/s, no latency).

Measured on the simulator's ground truth, per run: completed (FINISHED within 0.3 m of the
path's end), lateral RMS and max after the first 3 m of the path, final position error, the
start localization (the first ``localized`` event: the localized node against the node nearest
to the true pose at that moment, as a distance along the taught path; *wrong* when more than
0.5 m off), false double checks (a double check failed although the start localization was
right), LOST with its cause, time-outs, and the commanded forward speed.

    .venv/bin/python bench/generalize.py --fixed --jobs 2    # → results/generalize.json + .png
    .venv/bin/python bench/generalize.py --jobs 2            # varied → generalize_sampled.json
    .venv/bin/python bench/generalize.py --seeds 3 --kinds corridor --starts 0:0,0.3:0
    .venv/bin/python bench/generalize.py --replot bench/results/generalize.json --markdown
    .venv/bin/python bench/generalize.py --fixed --homing far_points=fallback --out /tmp/fb.json

Images are rendered at 320×240 (``--full-res`` for 640×480, ≈ 3× slower), a repeat is stopped
after 2× the teach duration + 20 s (``--time-factor``). A benchmark, never a test: it asserts
nothing; a run whose navigator raised is recorded with its error.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import os
import platform
import sys
import time
import traceback
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from provenance import git_commit
from snapnav.report.simulation import jsonable, nearest_node
from snapnav.sim.metrics import lateral_after
from snapnav.sim.procedural import KINDS, Variation, procedural_scenario

RESULTS = Path(__file__).parent / "results" / "generalize.json"
DEFAULT_STARTS = "0:0,0.3:0,-0.3:0,0:10,0:-10"
SKIP_M = 3.0  # lateral error counts after this much progress
WRONG_M = 0.5  # a localization more than this far along the path from the truth is wrong


def log(msg: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", flush=True)


def parse_starts(text: str) -> list[tuple[float, float]]:
    """``"0:0,0.3:0,0:-10"`` → [(lateral m, heading deg), …] (lateral positive to the left)."""
    out = []
    for tok in text.split(","):
        lat, _, head = tok.strip().partition(":")
        out.append((float(lat), float(head or 0.0)))
    return out


def start_label(lat: float, head_deg: float) -> str:
    if lat == 0 and head_deg == 0:
        return "taught start"
    parts = []
    if lat:
        parts.append(f"{lat:+.2g} m")
    if head_deg:
        parts.append(f"{head_deg:+.0f}°")
    return " ".join(parts)


def _arc_length(node_poses: np.ndarray) -> np.ndarray:
    d = np.linalg.norm(np.diff(node_poses[:, :2], axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(d)])


def evaluate(result: Any, node_poses: list[tuple[float, float, float]]) -> dict[str, Any]:
    """The benchmark's figures of one repeat (see the module docstring)."""
    m = result.metrics
    ref = None
    row: dict[str, Any] = {
        "completed": m.completed, "finished": m.finished,
        "final_state": result.log.states[-1] if result.log.states else "",
        "final_position_error_m": m.final_position_error_m,
        "progress_fraction": m.progress_fraction, "duration_s": m.duration_s,
        "path_length_m": m.path_length_m, "frames": len(result.log.stamps),
        "lateral_rms_all_m": m.lateral_rms_m, "lateral_max_all_m": m.lateral_max_m,
    }  # fmt: skip
    ref = result.reference
    after = lateral_after(result.log.pose_array(), ref, SKIP_M)
    row.update(lateral_rms_after3_m=after.rms_m, lateral_max_after3_m=after.max_m)
    nodes = np.asarray(node_poses, dtype=np.float64).reshape(-1, 3)
    s = _arc_length(nodes)
    events = result.log.events
    loc = next((e for e in events if e.trigger == "localized"), None)
    row["localized"] = loc is not None
    row["localizations"] = sum(1 for e in events if e.trigger == "localized")
    if loc is not None and loc.node_index is not None and len(nodes):
        true = nearest_node(nodes, loc.pose)
        k = min(max(int(loc.node_index), 0), len(nodes) - 1)
        err = float(abs(s[k] - s[true]))
        row.update(
            localized_node=int(loc.node_index), true_node=true, localization_error_m=err,
            localization_wrong=err > WRONG_M, localized_at_s=loc.stamp,
        )  # fmt: skip
    else:
        row.update(localized_node=None, true_node=None, localization_error_m=None,
                   localization_wrong=None, localized_at_s=None)  # fmt: skip
    dc_failed = any(e.trigger == "double_check_failed" for e in events)
    row["double_check_failed"] = dc_failed
    row["double_check_passed"] = any(e.trigger == "double_check_passed" for e in events)
    row["false_double_check"] = bool(dc_failed and row["localization_wrong"] is False)
    lost = next((e for e in events if e.target == "LOST"), None)
    if row["final_state"] == "LOST":
        row["outcome"] = "lost"
        row["lost_cause"] = f"{lost.trigger}: {lost.reason}" if lost is not None else "?"
        row["lost_trigger"] = lost.trigger if lost is not None else "?"
    elif row["final_state"] == "FINISHED":
        row["outcome"] = "completed" if m.completed else "finished off the end"
    else:
        row["outcome"] = "timeout"
    v = np.asarray([c[0] for c in result.log.command], dtype=np.float64)
    moving = v[np.abs(v) > 0.02]
    if moving.size:
        row["cmd_speed_p5"], row["cmd_speed_p50"], row["cmd_speed_p95"] = (
            float(x) for x in np.percentile(moving, [5, 50, 95])
        )
    return row


def parse_options(items: list[str]) -> dict[str, Any]:
    """``["motion=free", "translation_prior=0"]`` → {"motion": "free", "translation_prior": 0.0}
    (numbers become floats or ints, the rest stays text)."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep:
            raise SystemExit(f"--homing wants KEY=VALUE, got {item!r}")
        value: Any = text
        for cast in (int, float):
            try:
                value = cast(text)
                break
            except ValueError:
                continue
        out[key.strip()] = value
    return out


def _factory(homing_options: dict[str, Any], teach_speed_mps: float) -> Any:
    """The runner's default navigator, with these :class:`HomingConfig` fields changed, on a
    robot fast enough for the teach speed: the default limits (0.5 m/s, wheels 0.8 m/s) are
    raised to 1.25 × the teach speed and the wheel speed that allows at full turn rate. (A
    robot taught at 0.8 m/s by an operator whose commands the arbiter clipped to 0.5 m/s would
    follow the time-scripted route short of its turns — through a wall, in corridor 6.)"""
    import dataclasses

    from snapnav.core.homing import HomingConfig
    from snapnav.core.navigator import Navigator, NavigatorConfig

    homing = dataclasses.replace(HomingConfig(), **homing_options)
    base = NavigatorConfig()
    limits = base.arbiter.limits
    vmax = max(limits.max_vx_mps, 1.25 * teach_speed_mps)
    limits = dataclasses.replace(limits, max_vx_mps=vmax)
    wheel = max(
        base.diff_drive.max_wheel_mps,
        vmax + 0.5 * base.diff_drive.wheel_base_m * limits.max_wz_radps,
    )
    diff = dataclasses.replace(base.diff_drive, max_wheel_mps=wheel)
    arbiter = dataclasses.replace(base.arbiter, limits=limits)

    def make(camera: Any, variant: Any, robot: Any) -> Any:
        cfg = NavigatorConfig(
            variant=variant, robot=robot, homing=homing, arbiter=arbiter, diff_drive=diff
        )
        return Navigator(camera, cfg)

    return make


def run_world(task: dict[str, Any]) -> dict[str, Any]:
    """Teach one world and repeat it from every start (runs in a worker process)."""
    from snapnav.sim.runner import repeat, repeat_start, teach, time_limit
    from snapnav.sim.simulation import Simulation

    options = task.get("homing", {})
    kind, seed = task["kind"], task["seed"]
    var = Variation(**task["variation"])
    factory = _factory(options, var.teach_speed_mps)
    sc = procedural_scenario(
        kind, seed, var, half_resolution=not task["full_res"],
        time_limit_factor=task["time_factor"],
    )  # fmt: skip
    out: dict[str, Any] = {
        "world": sc.name, "kind": kind, "seed": seed, "variation": var.to_dict(),
        "description": sc.description, "rows": [],
    }  # fmt: skip
    t0 = time.perf_counter()
    try:
        with Simulation(sc) as sim:
            taught = teach(sim, ["dense"], factory=factory)
            out["teach"] = {
                "duration_s": taught.duration_s, "nodes": len(taught.paths["dense"]),
                "wall_s": time.perf_counter() - t0,
            }  # fmt: skip
            ref = taught.path_poses()
            limit = time_limit(sc, taught.duration_s)
            for lat, head in task["starts"]:
                label = start_label(lat, head)
                t1 = time.perf_counter()
                row: dict[str, Any] = {
                    "world": sc.name, "kind": kind, "seed": seed, "start": label,
                    "lateral_m": lat, "heading_deg": head,
                }  # fmt: skip
                try:
                    r = repeat(
                        sim, taught.paths["dense"], ref, "dense",
                        repeat_start(sc, lat, math.radians(head)), limit, factory=factory,
                        label=label,
                    )  # fmt: skip
                    r.reference = ref  # type: ignore[attr-defined]
                    row.update(evaluate(r, taught.node_poses["dense"]))
                except Exception as exc:  # report, do not stop
                    row.update(outcome="error", completed=False, error=repr(exc),
                               trace=traceback.format_exc())  # fmt: skip
                row["wall_s"] = time.perf_counter() - t1
                out["rows"].append(row)
    except Exception as exc:
        out["error"] = repr(exc)
        out["trace"] = traceback.format_exc()
    out["wall_s"] = time.perf_counter() - t0
    return out


# -- summary --------------------------------------------------------------------------------------


def _stats(values: list[Any]) -> dict[str, Any]:
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], dtype=np.float64)
    if v.size == 0:
        return {"n": 0}
    return {
        "n": int(v.size), "median": float(np.median(v)), "p90": float(np.percentile(v, 90)),
        "max": float(v.max()), "mean": float(v.mean()),
    }  # fmt: skip


def summarize(rows: list[dict[str, Any]]) -> dict[str, Any]:
    n = len(rows)
    if n == 0:
        return {"runs": 0}
    loc_known = [r for r in rows if r.get("localization_wrong") is not None]
    return {
        "runs": n,
        "completed": sum(bool(r.get("completed")) for r in rows),
        "completion_rate": sum(bool(r.get("completed")) for r in rows) / n,
        "lateral_rms_after3_m": _stats([r.get("lateral_rms_after3_m") for r in rows]),
        "lateral_max_after3_m": _stats([r.get("lateral_max_after3_m") for r in rows]),
        "lateral_rms_after3_completed_m": _stats(
            [r.get("lateral_rms_after3_m") for r in rows if r.get("completed")]
        ),
        "final_position_error_m": _stats([r.get("final_position_error_m") for r in rows]),
        "localization_error_m": _stats([r.get("localization_error_m") for r in rows]),
        "localized": len(loc_known),
        "localization_wrong": sum(bool(r["localization_wrong"]) for r in loc_known),
        "false_double_checks": sum(bool(r.get("false_double_check")) for r in rows),
        "double_checks_failed": sum(bool(r.get("double_check_failed")) for r in rows),
        "outcomes": dict(Counter(r.get("outcome", "?") for r in rows)),
        "lost_causes": dict(Counter(r["lost_trigger"] for r in rows if "lost_trigger" in r)),
        "cmd_speed_p50": _stats([r.get("cmd_speed_p50") for r in rows]),
    }


def _fmt_cm(st: dict[str, Any], key: str = "median") -> str:
    return "–" if not st.get("n") else f"{100 * st[key]:.1f}"


def print_table(summary: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    t = Table(title="dense repeat in procedural worlds (lateral after the first 3 m)")
    for col in ("start", "runs", "completed", "lat RMS cm med/p90", "lat max cm med/p90",
                "final cm med", "loc wrong", "false DC", "LOST", "timeout"):  # fmt: skip
        t.add_column(col, justify="right")
    for name, s in summary.items():
        if not s.get("runs"):
            continue
        o = s["outcomes"]
        t.add_row(
            name, str(s["runs"]), f"{s['completed']} ({100 * s['completion_rate']:.0f} %)",
            f"{_fmt_cm(s['lateral_rms_after3_m'])} / {_fmt_cm(s['lateral_rms_after3_m'], 'p90')}",
            f"{_fmt_cm(s['lateral_max_after3_m'])} / {_fmt_cm(s['lateral_max_after3_m'], 'p90')}",
            _fmt_cm(s["final_position_error_m"]),
            f"{s['localization_wrong']}/{s['localized']}", str(s["false_double_checks"]),
            str(o.get("lost", 0)), str(o.get("timeout", 0)),
        )  # fmt: skip
    Console(width=160).print(t)


def markdown_table(summary: dict[str, Any]) -> str:
    """The summary as a Markdown table (for docs/simulator.md)."""
    head = ("| runs | start | completed | lateral RMS after 3 m, median / p90 / max | lateral max "
            "after 3 m, median / p90 / max | final error, median / p90 | start localization "
            "wrong | false double checks | LOST | time-outs |")  # fmt: skip
    lines = [head, "|" + " --- |" * 10]

    def cm3(st: dict[str, Any]) -> str:
        if not st.get("n"):
            return "–"
        return " / ".join(f"{100 * st[k]:.1f}" for k in ("median", "p90", "max")) + " cm"

    for name, s in summary.items():
        if not s.get("runs"):
            continue
        fe = s["final_position_error_m"]
        fin = "–" if not fe.get("n") else f"{100 * fe['median']:.1f} / {100 * fe['p90']:.1f} cm"
        o = s["outcomes"]
        lines.append(
            f"| {s['runs']} | {name} | {s['completed']} ({100 * s['completion_rate']:.0f} %) | "
            f"{cm3(s['lateral_rms_after3_m'])} | {cm3(s['lateral_max_after3_m'])} | {fin} | "
            f"{s['localization_wrong']} of {s['localized']} | {s['false_double_checks']} | "
            f"{o.get('lost', 0)} | {o.get('timeout', 0)} |"
        )
    return "\n".join(lines)


def plot(rows: list[dict[str, Any]], starts: list[str], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 2, figsize=(12, 8))
    rate = [np.mean([bool(r.get("completed")) for r in rows if r["start"] == s]) for s in starts]
    ax[0, 0].bar(starts, [100 * x for x in rate], color="tab:green")
    ax[0, 0].set_ylabel("completed (%)")
    ax[0, 0].set_ylim(0, 100)
    for a, key, name in (
        (ax[0, 1], "lateral_rms_after3_m", "lateral RMS after 3 m (cm)"),
        (ax[1, 0], "lateral_max_after3_m", "lateral max after 3 m (cm)"),
        (ax[1, 1], "final_position_error_m", "final position error (cm)"),
    ):
        data = [
            [100 * r[key] for r in rows if r["start"] == s and r.get(key) is not None
             and math.isfinite(r[key])]
            for s in starts
        ]  # fmt: skip
        for i, s in enumerate(starts):
            for done_, color, name_ in ((True, "tab:blue", "completed"),
                                        (False, "tab:red", "not completed")):  # fmt: skip
                pts = [100 * r[key] for r in rows if r["start"] == s
                       and bool(r.get("completed")) == done_ and r.get(key) is not None
                       and math.isfinite(r[key])]  # fmt: skip
                xs = np.full(len(pts), i + 1) + np.linspace(-0.15, 0.15, len(pts))
                a.scatter(xs, pts, s=10, color=color, label=name_ if i == 0 else None)
        a.boxplot([d if d else [math.nan] for d in data], showfliers=False)
        a.set_xticks(range(1, len(starts) + 1), starts)
        a.set_yscale("log")
        a.set_ylabel(name)
    ax[0, 1].legend(loc="upper left", fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--seeds", type=int, default=20, help="number of worlds (default 20)")
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--kinds", default=",".join(KINDS), help="comma-separated, cycled over seeds")
    ap.add_argument("--starts", default=DEFAULT_STARTS, help="lateral_m:heading_deg,… ")
    ap.add_argument(
        "--fixed", action="store_true",
        help="10 Hz camera, 0.15 s motor lag, 3 %% slip, 0.35 m/s in every world",
    )  # fmt: skip
    ap.add_argument("--full-res", action="store_true", help="640×480 instead of 320×240")
    ap.add_argument("--time-factor", type=float, default=2.0,
                    help="repeat time limit: factor × teach duration + 20 s")  # fmt: skip
    ap.add_argument("--jobs", type=int, default=1, help="worker processes (one world each)")
    ap.add_argument(
        "--out", type=Path, default=None,
        help="default: results/generalize.json with --fixed, else results/generalize_sampled.json",
    )  # fmt: skip
    ap.add_argument("--png", type=Path, default=None, help="default: --out with .png")
    ap.add_argument("--replot", type=Path, default=None,
                    help="only redraw the PNG and tables of an existing JSON")  # fmt: skip
    ap.add_argument("--markdown", action="store_true", help="also print a Markdown table")
    ap.add_argument(
        "--homing", action="append", default=[], metavar="KEY=VALUE",
        help="change a HomingConfig field (repeatable), e.g. far_points=fallback",
    )  # fmt: skip
    args = ap.parse_args(argv)
    homing_options = parse_options(args.homing)
    if args.replot is not None:
        old = json.loads(args.replot.read_text())
        labels = [start_label(lat, h) for lat, h in old["config"]["starts"]]
        png = args.png or args.replot.with_suffix(".png")
        n_worlds = len(old["config"]["seeds"])
        title = old.get("title") or (
            f"{n_worlds} procedural worlds × {len(labels)} starts, {old['config']['variation']}"
        )
        plot(old["rows"], labels, png, title)
        print_table(old["summary"])
        if args.markdown:
            print(markdown_table(old["summary"]))
        log(f"wrote {png}")
        return 0
    out = args.out or (RESULTS if args.fixed else RESULTS.with_name("generalize_sampled.json"))
    commit = git_commit()
    kinds = [k.strip() for k in args.kinds.split(",") if k.strip()]
    for k in kinds:
        if k not in KINDS:
            ap.error(f"unknown kind {k!r}; choose from {', '.join(KINDS)}")
    starts = parse_starts(args.starts)
    tasks = []
    for i in range(args.seeds):
        seed = args.first_seed + i
        var = Variation.fixed() if args.fixed else Variation.sample(seed)
        tasks.append({
            "kind": kinds[i % len(kinds)], "seed": seed, "variation": var.to_dict(),
            "starts": starts, "full_res": args.full_res, "time_factor": args.time_factor,
            "homing": homing_options,
        })  # fmt: skip
    log(f"{len(tasks)} worlds × {len(starts)} starts, {args.jobs} job(s), "
        f"{'fixed' if args.fixed else 'sampled'} variation, "
        f"{'640×480' if args.full_res else '320×240'}")  # fmt: skip
    started = time.perf_counter()
    worlds: list[dict[str, Any]] = []

    def done(w: dict[str, Any]) -> None:
        worlds.append(w)
        rows = w["rows"]
        elapsed = time.perf_counter() - started
        eta = elapsed / len(worlds) * (len(tasks) - len(worlds))
        oc = Counter(r.get("outcome", "?") for r in rows)
        teach = w.get("teach", {})
        log(f"[{len(worlds)}/{len(tasks)}] {w['world']} ({w['variation']['camera_hz']:.0f} Hz, "
            f"τ {w['variation']['motor_tau_s']:.2f} s, {w['variation']['teach_speed_mps']:.2f} "
            f"m/s, {teach.get('nodes', '?')} nodes): {dict(oc)}"
            f"{' ERROR ' + w['error'] if 'error' in w else ''}; {w['wall_s']:.0f} s, "
            f"ETA {eta / 60:.0f} min")  # fmt: skip

    if args.jobs > 1:
        ctx = multiprocessing.get_context("spawn")
        with ctx.Pool(args.jobs, maxtasksperchild=1) as pool:
            for w in pool.imap_unordered(run_world, tasks):
                done(w)
    else:
        for t in tasks:
            done(run_world(t))
    worlds.sort(key=lambda w: w["seed"])
    rows = [r for w in worlds for r in w["rows"]]
    labels = [start_label(lat, h) for lat, h in starts]
    summary: dict[str, Any] = {"all": summarize(rows)}
    for lab in labels:
        summary[lab] = summarize([r for r in rows if r["start"] == lab])
    for k in kinds:
        summary[f"kind {k}"] = summarize([r for r in rows if r["kind"] == k])
    results: dict[str, Any] = {
        "benchmark": "generalize",
        "commit": commit,
        "command": " ".join(["python bench/generalize.py", *(argv or sys.argv[1:])]),
        "machine": {
            "cpus": os.cpu_count(),
            "python": sys.version.split()[0],
            "platform": platform.platform(),
            "loadavg_at_start": os.getloadavg(),
        },
        "config": {
            "seeds": [t["seed"] for t in tasks],
            "kinds": kinds,
            "starts": starts,
            "variation": "fixed" if args.fixed else "sampled per seed",
            "resolution": "640x480" if args.full_res else "320x240",
            "time_limit": f"{args.time_factor} × teach duration + 20 s",
            "navigator": "snapnav.Navigator(cam, NavigatorConfig(variant='dense'))"
            + (f" with HomingConfig changes {homing_options}" if homing_options else ""),
            "lateral_after_m": SKIP_M,
            "wrong_localization_rule": (
                f"first 'localized' event: |s(localized node) − s(node nearest the true pose)| "
                f"> {WRONG_M} m along the taught path"
            ),
            "false_double_check_rule": (
                "double check failed while the start localization was right"
            ),
        },
        "summary": summary,
        "worlds": [{k: v for k, v in w.items() if k != "rows"} for w in worlds],
        "rows": rows,
        "wall_s": time.perf_counter() - started,
    }
    cond = "fixed: 10 Hz, τ 0.15 s, 3 % slip, 0.35 m/s" if args.fixed else "sampled variation"
    results["title"] = f"{len(tasks)} procedural worlds × {len(starts)} starts, {cond}"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(jsonable(results), indent=2) + "\n", encoding="utf-8")
    png = args.png or out.with_suffix(".png")
    plot(rows, labels, png, results["title"])
    log(f"wrote {out} and {png} ({results['wall_s'] / 60:.1f} min)")
    print_table(summary)
    if args.markdown:
        print(markdown_table(summary))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
