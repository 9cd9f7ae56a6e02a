"""Closed-loop benchmark in simulation against ground truth (thesis ch. 7 used a Vicon for it).

Suites (each teaches once, then repeats with fresh navigators; poses are the simulator's truth):

- ``office`` (ground robot): dense and sparse repeat from the taught start; a basin-of-attraction
  grid of dense repeats from lateral × heading start offsets (default ±0.5 m × ±20°, 5 × 3).
  Targets: dense lateral RMS ≤ 3 cm and final position error ≤ 5 cm; sparse completes;
  ≥ 95 % of the basin's dense repeats complete.
- ``twin_walls`` (ground robot): the dense repeat starts in front of wall 1, closer than taught,
  so that the first localization picks wall 2 (thesis 7.1.2, fig. 7.5). Target: the wrong first
  localization is detected by the double check, the robot reverses to the start and completes.
- ``harbor`` (boat): dense and sparse repeat in calm water (target: completes) and in 3 m/s wind
  with gusts and 0.25 m waves (reported: how far along the path it gets).

    .venv/bin/python bench/closed_loop.py                  # all → results/closed_loop.json
    .venv/bin/python bench/closed_loop.py --quick          # 3 × 3 basin grid
    .venv/bin/python bench/closed_loop.py --suite harbor   # one suite (repeatable)
    .venv/bin/python bench/closed_loop.py --reports /tmp/cl  # also HTML reports per suite

This is a benchmark, never a test: it asserts nothing and reports what it measured. A run whose
navigator raised is recorded with its error instead of aborting the suite.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from provenance import git_commit
from snapnav.report.simulation import jsonable, nearest_node, write_report
from snapnav.sim import render
from snapnav.sim.dynamics import Water
from snapnav.sim.runner import (
    RepeatResult,
    ScenarioResult,
    repeat,
    repeat_start,
    run_basin,
    teach,
    time_limit,
)
from snapnav.sim.scenarios import make_scenario
from snapnav.sim.simulation import Simulation

RESULTS = Path(__file__).parent / "results" / "closed_loop.json"


def log(msg: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", flush=True)


def progress_printer(every_s: float = 10.0) -> Callable[[str, float, float], None]:
    """A progress callback printing one line per label every ``every_s`` simulated seconds."""
    last: dict[str, float] = {}

    def cb(label: str, t: float, total: float) -> None:
        if label not in last or t - last[label] >= every_s:
            last[label] = t
            log(f"  {label}: {t:5.1f} s simulated (limit {total:.0f} s)")

    return cb


def safe_repeat(*args: Any, **kwargs: Any) -> RepeatResult | dict[str, Any]:
    try:
        return repeat(*args, **kwargs)
    except Exception as exc:  # the benchmark reports failures instead of stopping
        return {
            "label": kwargs.get("label", "?"),
            "error": repr(exc),
            "trace": traceback.format_exc(),
        }


def summary_of(r: RepeatResult | dict[str, Any], wall_s: float) -> dict[str, Any]:
    if isinstance(r, dict):
        return {**r, "wall_s": wall_s}
    s = r.summary()
    s["wall_s"] = wall_s
    s["frames"] = len(r.log.stamps)
    return s


def render_speed(frames: int = 60) -> dict[str, Any]:
    """Milliseconds per 640×480 frame: render (RGB + depth), the sensor model, and both."""
    from snapnav.sim.poses import Pose2D

    out: dict[str, Any] = {}
    for name in ("office", "harbor"):
        sc = make_scenario(name)
        with Simulation(sc) as sim:
            sim.place(sc.start)
            poses = [
                sc.start.offset(forward_m=0.02 * k, heading_rad=0.01 * k) for k in range(frames)
            ]
            render_ms, sense_ms = [], []
            for k, p in enumerate(poses):
                sim.place(Pose2D(p.x, p.y, p.yaw))
                t0 = time.perf_counter()
                r = sim.renderer.render(sim.T_world_camera())
                t1 = time.perf_counter()
                sim.sensor.measure(r.rgb, r.depth_m, 0.1 * k)
                t2 = time.perf_counter()
                render_ms.append(1000 * (t1 - t0))
                sense_ms.append(1000 * (t2 - t1))
        out[name] = {
            "width": sc.camera.width, "height": sc.camera.height, "frames": frames,
            "render_ms_median": float(np.median(render_ms)),
            "render_ms_p95": float(np.percentile(render_ms, 95)),
            "sensor_ms_median": float(np.median(sense_ms)),
            "frame_ms_median": float(np.median(np.add(render_ms, sense_ms))),
        }  # fmt: skip
        log(f"render {name}: {out[name]}")
    return out


def office(grid: tuple[list[float], list[float]], out_dir: Path | None) -> dict[str, Any]:
    sc = make_scenario("office")
    res: dict[str, Any] = {"scenario": "office", "robot": sc.robot}
    cb = progress_printer()
    with Simulation(sc) as sim:
        t0 = time.perf_counter()
        taught = teach(sim, ["dense", "sparse"], progress=cb)
        res["teach"] = {
            "duration_s": taught.duration_s, "wall_s": time.perf_counter() - t0,
            "nodes": {v: len(p) for v, p in taught.paths.items()},
        }  # fmt: skip
        log(f"office taught: {res['teach']}")
        ref, limit = taught.path_poses(), time_limit(sc, taught.duration_s)
        runs: list[RepeatResult] = []
        for v in ("dense", "sparse"):
            t0 = time.perf_counter()
            r = safe_repeat(sim, taught.paths[v], ref, v, repeat_start(sc), limit, label=v,
                            progress=cb, with_localization_curve=True)  # fmt: skip
            res[v] = summary_of(r, time.perf_counter() - t0)
            log(f"office {v}: {_short(res[v])}")
            if isinstance(r, RepeatResult):
                runs.append(r)
        t0 = time.perf_counter()
        basin = run_basin(sim, taught, grid[0], grid[1], "dense", progress=cb)
        res["basin"] = {
            "lateral_m": grid[0], "heading_rad": grid[1], "wall_s": time.perf_counter() - t0,
            "runs": [summary_of(b, math.nan) for b in basin],
            "completed_fraction": float(np.mean([b.metrics.completed for b in basin])),
        }  # fmt: skip
        log(f"office basin: {100 * res['basin']['completed_fraction']:.0f} % completed")
    d, s = res.get("dense", {}), res.get("sparse", {})
    res["targets"] = {
        "dense_lateral_rms_le_3cm": _le(d.get("lateral_rms_m"), 0.03),
        "dense_final_error_le_5cm": _le(d.get("final_position_error_m"), 0.05),
        "sparse_completes": bool(s.get("completed")),
        "basin_ge_95pct": res["basin"]["completed_fraction"] >= 0.95,
    }
    if out_dir is not None:
        write_report(
            ScenarioResult(sc, taught, runs), out_dir / "office", basin=basin, basin_grid=grid
        )
    return res


def twin_walls(out_dir: Path | None) -> dict[str, Any]:
    sc = make_scenario("twin_walls")
    res: dict[str, Any] = {"scenario": "twin_walls", "robot": sc.robot}
    cb = progress_printer()
    with Simulation(sc) as sim:
        t0 = time.perf_counter()
        taught = teach(sim, ["dense"], progress=cb)
        res["teach"] = {"duration_s": taught.duration_s, "wall_s": time.perf_counter() - t0,
                        "nodes": len(taught.paths["dense"])}  # fmt: skip
        start = repeat_start(sc)
        t0 = time.perf_counter()
        r = safe_repeat(sim, taught.paths["dense"], taught.path_poses(), "dense", start,
                        time_limit(sc, taught.duration_s), label="dense", progress=cb,
                        with_localization_curve=True)  # fmt: skip
        res["dense"] = summary_of(r, time.perf_counter() - t0)
    true = nearest_node(taught.node_poses["dense"], (start.x, start.y, start.yaw))
    loc = res["dense"].get("localized_node")
    res["true_start_node"] = true
    res["first_localization_wrong"] = loc is not None and abs(int(loc) - true) > 10
    res["targets"] = {
        "wrong_first_localization": res["first_localization_wrong"],
        "detected_by_double_check": bool(res["dense"].get("double_check_failed")),
        "reversed_to_start": bool(res["dense"].get("reverse_done")),
        "completed": bool(res["dense"].get("completed")),
    }
    log(f"twin_walls: {_short(res['dense'])}; true start node {true}, localized {loc}")
    if isinstance(r, RepeatResult) and out_dir is not None:
        write_report(ScenarioResult(sc, taught, [r]), out_dir / "twin_walls")
    return res


def harbor(out_dir: Path | None) -> dict[str, Any]:
    sc = make_scenario("harbor")
    res: dict[str, Any] = {"scenario": "harbor", "robot": sc.robot}
    cb = progress_printer()
    runs: list[RepeatResult] = []
    with Simulation(sc) as sim:
        t0 = time.perf_counter()
        taught = teach(sim, ["dense", "sparse"], progress=cb)
        res["teach"] = {"duration_s": taught.duration_s, "wall_s": time.perf_counter() - t0,
                        "nodes": {v: len(p) for v, p in taught.paths.items()}}  # fmt: skip
        ref, limit = taught.path_poses(), time_limit(sc, taught.duration_s)
        for v in ("dense", "sparse"):
            t0 = time.perf_counter()
            r = safe_repeat(sim, taught.paths[v], ref, v, repeat_start(sc), limit,
                            label=f"{v} calm", progress=cb,
                            with_localization_curve=not runs)  # fmt: skip
            res[f"{v}_calm"] = summary_of(r, time.perf_counter() - t0)
            log(f"harbor {v} calm: {_short(res[f'{v}_calm'])}")
            if isinstance(r, RepeatResult):
                runs.append(r)
    windy = sc.with_(water=Water.windy(3.0))
    res["wind"] = {"wind_mps": 3.0, "direction": "towards -y (across the path)",
                   "gust_sigma": 0.2, "wave_height_m": 0.25, "wave_period_s": 2.0}  # fmt: skip
    with Simulation(windy) as sim:
        for v in ("dense", "sparse"):
            t0 = time.perf_counter()
            r = safe_repeat(sim, taught.paths[v], ref, v, repeat_start(sc), limit,
                            label=f"{v} wind 3 m/s", progress=cb)  # fmt: skip
            res[f"{v}_wind"] = summary_of(r, time.perf_counter() - t0)
            log(f"harbor {v} wind: {_short(res[f'{v}_wind'])}")
            if isinstance(r, RepeatResult):
                runs.append(r)
    res["targets"] = {
        "calm_completes": any(bool(res[f"{v}_calm"].get("completed")) for v in ("dense", "sparse")),
        "wind_progress_fraction": {
            v: res[f"{v}_wind"].get("progress_fraction") for v in ("dense", "sparse")
        },
    }
    if out_dir is not None:
        write_report(ScenarioResult(sc, taught, runs), out_dir / "harbor")
    return res


def _le(v: Any, limit: float) -> bool:
    return v is not None and isinstance(v, float) and math.isfinite(v) and v <= limit


def _short(s: dict[str, Any]) -> str:
    if "error" in s:
        return f"ERROR {s['error']}"
    return (
        f"{'completed' if s['completed'] else 'NOT completed'} ({s['final_state'].lower()}), "
        f"lateral RMS {100 * s['lateral_rms_m']:.1f} cm, max {100 * s['lateral_max_m']:.1f} cm, "
        f"final {100 * s['final_position_error_m']:.1f} cm, progress "
        f"{100 * s['progress_fraction']:.0f} %, {s['duration_s']:.0f} s sim, "
        f"{s['wall_s']:.0f} s wall"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument(
        "--suite", action="append", choices=["render", "office", "twin_walls", "harbor"]
    )
    ap.add_argument("--quick", action="store_true", help="3 × 3 basin grid instead of 5 × 3")
    ap.add_argument("--out", type=Path, default=RESULTS)
    ap.add_argument("--reports", type=Path, default=None, help="also write HTML reports here")
    args = ap.parse_args(argv)
    suites = args.suite or ["render", "office", "twin_walls", "harbor"]
    lat = [-0.5, 0.0, 0.5] if args.quick else [-0.5, -0.25, 0.0, 0.25, 0.5]
    head = [math.radians(-20.0), 0.0, math.radians(20.0)]
    started = time.perf_counter()
    commit = git_commit()
    results: dict[str, Any] = {
        "benchmark": "closed_loop",
        "commit": commit,
        "machine": {"cpus": os.cpu_count(), "python": sys.version.split()[0],
                    "platform": platform.platform(), "gl_backend": render.BACKEND},
        "command": " ".join(["python bench/closed_loop.py", *(argv or sys.argv[1:])]),
    }  # fmt: skip
    previous: dict[str, Any] = {}
    if args.out.exists() and args.suite:
        previous = json.loads(args.out.read_text())
    for name in suites:
        log(f"suite {name}")
        t0 = time.perf_counter()
        if name == "render":
            results[name] = render_speed()
        elif name == "office":
            results[name] = office((lat, head), args.reports)
        elif name == "twin_walls":
            results[name] = twin_walls(args.reports)
        else:
            results[name] = harbor(args.reports)
        results[name]["suite_wall_s"] = time.perf_counter() - t0
        results[name]["commit"] = commit  # a suite kept from an earlier run keeps its own
    for name in ("render", "office", "twin_walls", "harbor"):
        if name not in results and name in previous:
            results[name] = previous[name]  # keep suites not re-run
    results["wall_s"] = time.perf_counter() - started
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(jsonable(results), indent=2) + "\n", encoding="utf-8")
    log(f"wrote {args.out} ({results['wall_s']:.0f} s)")
    for name in suites:
        if isinstance(results[name], dict) and "targets" in results[name]:
            log(f"{name} targets: {results[name]['targets']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
