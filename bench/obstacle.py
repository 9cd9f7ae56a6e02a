"""Obstacle benchmark in simulation against ground truth: a person on the path, and phantom stops.

Suites (poses and the person's footprint are the simulator's truth):

- ``people`` — ``office`` taught at 0.3 and at 0.5 m/s (straight legs; the arcs at 0.3 m/s), then
  one dense repeat per obstacle: a person who walks slowly (0.4 m/s) across the path
  (``crossing``) and one who steps onto it, stands there for 10 s and leaves (``standing``),
  each stepping into the robot's corridor 0.1 m beyond its stopping distance at the taught
  speed (``snapnav.sim.scenarios.person_trigger_m``), and one repeat without anybody. Per
  run: the minimum true clearance between the robot's and the person's footprints (target
  ≥ 0.3 m), stops and resumes, time paused and slowed, completion, lateral RMS/max and the
  final position error.
- ``false_stops`` — repeats without any obstacle, as in ``bench/closed_loop.py`` and
  ``bench/generalize.py``: office dense and sparse, twin_walls dense, mini dense, harbor dense
  (calm) and ``--seeds`` evaluation worlds (320×240, the fixed variation, from the taught start).
  Per run: stops (target 0), time slowed, and the frames on which the stage could have changed
  the command at all (zone slow, stop or blind; 0 means the run is bit-identical to one with the
  stage switched off).

    .venv/bin/python bench/obstacle.py                       # both → results/obstacle.json
    .venv/bin/python bench/obstacle.py --suite people --speed 0.3
    .venv/bin/python bench/obstacle.py --suite false_stops --seeds 6

A benchmark, never a test: it asserts nothing and reports what it measured.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

from provenance import git_commit, load_average, provenance
from snapnav.report.simulation import jsonable
from snapnav.sim import render
from snapnav.sim.procedural import Variation, procedural_scenario
from snapnav.sim.runner import RepeatResult, repeat, repeat_start, teach, time_limit
from snapnav.sim.scenarios import (
    WALK_MPS,
    Scenario,
    make_scenario,
    office,
    person_trigger_m,
    with_obstacle,
)
from snapnav.sim.simulation import Simulation

RESULTS = Path(__file__).parent / "results" / "obstacle.json"
KINDS = ("crossing", "standing")
KEEP = ("people", "false_stops")  # the suites; each records its own commit, command, machine

#: The load average when the benchmark started (its results record it beside the end's).
LOAD_AT_START = load_average()


def log(msg: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", flush=True)


def row(r: RepeatResult, wall_s: float) -> dict[str, Any]:
    """One run's figures."""
    m, o = r.metrics, r.obstacle
    assert o is not None
    zones = r.log.obstacle_zone
    return {
        "label": r.label,
        "completed": m.completed,
        "final_state": r.log.states[-1] if r.log.states else "",
        "lateral_rms_m": m.lateral_rms_m,
        "lateral_max_m": m.lateral_max_m,
        "final_position_error_m": m.final_position_error_m,
        "duration_s": m.duration_s,
        "min_clearance_m": o.min_clearance_m,
        "stops": o.stops,
        "resumes": o.resumes,
        "paused_s": o.paused_s,
        "slowed_s": o.slowed_s,
        "frames": len(zones),
        "frames_bounded": sum(z in ("slow", "stop", "blind") for z in zones),
        "triggers": [e.trigger for e in r.log.events if e.trigger.startswith("obstacle")],
        "wall_s": wall_s,
    }


def people(speeds: list[float]) -> list[dict[str, Any]]:
    """Teach office at each speed, then repeat with each person and without one."""
    out = []
    for speed in speeds:
        base = office(speed)
        with Simulation(with_obstacle(base, KINDS[0])) as sim:
            t0 = time.perf_counter()
            taught = teach(sim, ["dense"])
            log(f"office @ {speed} m/s taught: {len(taught.paths['dense'])} nodes, "
                f"{time.perf_counter() - t0:.0f} s")  # fmt: skip
            limit = time_limit(base, taught.duration_s)
            for kind in (*KINDS, "none"):
                sim.scenario = base
                if kind != "none":
                    trig = person_trigger_m(kind, speed, WALK_MPS[kind])
                    sim.scenario = with_obstacle(base, kind, trigger_m=trig)
                t0 = time.perf_counter()
                r = repeat(
                    sim, taught.paths["dense"], taught.path_poses(), "dense",
                    repeat_start(base), limit, label=f"{kind} @ {speed} m/s",
                )  # fmt: skip
                res = row(r, time.perf_counter() - t0)
                res.update(kind=kind, speed_mps=speed)
                log(_short(res))
                out.append(res)
    return out


def _runs_without_obstacle(sc: Scenario, variants: tuple[str, ...]) -> list[dict[str, Any]]:
    out = []
    with Simulation(sc) as sim:
        taught = teach(sim, list(variants))  # type: ignore[arg-type]
        for v in variants:
            t0 = time.perf_counter()
            r = repeat(
                sim, taught.paths[v], taught.path_poses(), v, repeat_start(sc),  # type: ignore[arg-type]
                time_limit(sc, taught.duration_s), label=f"{sc.name} {v}",
            )  # fmt: skip
            res = row(r, time.perf_counter() - t0)
            log(_short(res))
            out.append(res)
    return out


def false_stops(seeds: int) -> list[dict[str, Any]]:
    """Obstacle-free repeats of the named scenarios and of ``seeds`` evaluation worlds."""
    out: list[dict[str, Any]] = []
    named = [("office", ("dense", "sparse")), ("twin_walls", ("dense",)), ("mini", ("dense",)),
             ("harbor", ("dense",))]  # fmt: skip
    for name, variants in named:
        out += _runs_without_obstacle(make_scenario(name), variants)
    kinds = ("corridor", "hall", "open")
    for i in range(seeds):
        sc = procedural_scenario(kinds[i % 3], i, Variation.fixed(), half_resolution=True)
        out += _runs_without_obstacle(sc, ("dense",))
    return out


def _short(r: dict[str, Any]) -> str:
    clear = r["min_clearance_m"]
    clear_s = f"clearance {100 * clear:.0f} cm, " if clear == clear else ""
    return (
        f"{r['label']}: {'completed' if r['completed'] else r['final_state']}, {clear_s}"
        f"stops {r['stops']} resumes {r['resumes']}, paused {r['paused_s']:.1f} s, slowed "
        f"{r['slowed_s']:.1f} s, lateral RMS {100 * r['lateral_rms_m']:.1f} cm max "
        f"{100 * r['lateral_max_m']:.1f} cm, final {100 * r['final_position_error_m']:.1f} cm "
        f"({r['wall_s']:.0f} s)"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--suite", action="append", choices=["people", "false_stops"])
    ap.add_argument("--speed", action="append", type=float, help="taught speed (m/s), repeatable")
    ap.add_argument("--seeds", type=int, default=6, help="evaluation worlds in false_stops")
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args(argv)
    suites = args.suite or ["people", "false_stops"]
    meta = {
        "commit": git_commit(),
        "machine": {"cpus": os.cpu_count(), "python": sys.version.split()[0],
                    "platform": platform.platform(), "gl_backend": render.BACKEND},
        "command": " ".join(["python bench/obstacle.py", *(argv or sys.argv[1:])]),
    }  # fmt: skip
    results: dict[str, Any] = {}
    for name in suites:
        t0 = time.perf_counter()
        if name == "people":
            runs = people(args.speed or [0.3, 0.5])
            met = [r for r in runs if r["kind"] != "none"]
            summary = {
                "min_clearance_m": min(r["min_clearance_m"] for r in met),
                "all_stopped_and_resumed": all(
                    r["stops"] >= 1 and r["resumes"] == r["stops"] for r in met
                ),
                "all_completed": all(r["completed"] for r in runs),
                "stops_without_a_person": sum(r["stops"] for r in runs if r["kind"] == "none"),
            }
        else:
            runs = false_stops(args.seeds)
            summary = {
                "runs": len(runs),
                "runs_with_a_stop": sum(r["stops"] > 0 for r in runs),
                "stops": sum(r["stops"] for r in runs),
                "frames": sum(r["frames"] for r in runs),
                "frames_bounded": sum(r["frames_bounded"] for r in runs),
                "completed": sum(bool(r["completed"]) for r in runs),
            }
        results[name] = {**meta, "summary": summary, "runs": runs,
                         "wall_s": time.perf_counter() - t0}  # fmt: skip
        log(f"{name}: {summary}")
    # read the file only now: another invocation may have written its suite meanwhile
    previous: dict[str, Any] = json.loads(args.out.read_text()) if args.out.exists() else {}
    merged = {"benchmark": "obstacle", **{k: v for k, v in previous.items() if k in KEEP},
              **results}  # fmt: skip
    args.out.parent.mkdir(parents=True, exist_ok=True)
    merged["provenance"] = provenance(LOAD_AT_START)
    args.out.write_text(json.dumps(jsonable(merged), indent=2) + "\n", encoding="utf-8")
    log(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
