"""Experiences a repeat records by itself, over repeats under another light, against ground truth.

A path is taught once in its own light (dense, 640×480, ``office`` and a procedural hall nobody
tuned to) and repeated under an appearance preset (``season``, ``bright``: the two under which
the taught views are weakest) from the taught start:

1. ``plain``: the default navigator, taught views only (what a repeat without experiences gets);
2. ``auto 1``, ``auto 2``: navigators with ``ExperienceConfig(auto=True)`` on the same (writable)
   path: each records the nodes no view of which gave it ``weak_inliers`` (60) inliers as a new
   experience ``auto-N`` and homes to those the runs before it recorded;
3. ``offset plain`` / ``offset auto``: from 0.3 m left of the start and turned 10° (the start is
   localized), once on a copy of the path without experiences, once with them;
4. ``same``: one more auto repeat in the taught light (it should record next to nothing).

Per run: FINISHED, lateral RMS and max after 1 m of progress, the share of homings weaker than
60 inliers and their median, the nodes its experience recorded, the localized start node and
its distance from the true start. A benchmark, never a test: it asserts nothing.

    PYTHONPATH=src MUJOCO_GL=egl .venv/bin/python bench/auto_experience.py
    PYTHONPATH=src MUJOCO_GL=egl .venv/bin/python bench/auto_experience.py \
        --worlds office --presets season

Writes ``bench/results/auto_experience.json``.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from provenance import load_average, provenance
from snapnav.sim.appearance import PRESETS
from snapnav.sim.metrics import lateral_after
from snapnav.sim.procedural.scenario import procedural_scenario
from snapnav.sim.procedural.variation import Variation
from snapnav.sim.runner import (
    RepeatResult,
    auto_experience_navigator,
    repeat,
    repeat_start,
    teach,
    time_limit,
)
from snapnav.sim.scenarios import make_scenario
from snapnav.sim.simulation import Simulation

RESULTS = Path(__file__).resolve().parent / "results" / "auto_experience.json"
LOAD_AT_START = load_average()
OFFSET = (0.3, math.radians(10.0))


def scenario(name: str) -> Any:
    if name.startswith("proc:"):
        _, kind, seed = name.split(":")
        return procedural_scenario(kind, int(seed), Variation.fixed())
    return make_scenario(name)


def row(
    r: RepeatResult, ref: Any, path: Any, names_before: list[str], wall: float
) -> dict[str, Any]:
    """The figures of one run (the module docstring)."""
    s = r.summary()
    after = lateral_after(r.log.pose_array(), ref, 1.0)
    counts = np.asarray([k for k in r.log.inliers if k])
    new = [n for n in path.experience_names() if n not in names_before]
    recorded = sum(sum(n in path.experiences(i) for i in range(len(path))) for n in new)
    start = np.asarray(s["start"][:2])
    true_start = int(np.argmin(np.hypot(*(np.asarray(ref)[:, :2] - start).T)))
    loc = s.get("localized_node")
    return {
        "label": r.label, "final_state": s["final_state"], "completed": s["completed"],
        "lateral_rms_after_1m_m": after.rms_m, "lateral_max_after_1m_m": after.max_m,
        "lateral_rms_m": s["lateral_rms_m"], "final_position_error_m": s["final_position_error_m"],
        "weak_share": float(np.mean(counts < 60)) if counts.size else math.nan,
        "median_inliers": float(np.median(counts)) if counts.size else 0.0,
        "experience_recorded": new, "nodes_recorded": recorded, "path_nodes": len(path),
        "localized_node": loc, "true_start_pose_index": true_start, "wall_s": wall,
    }  # fmt: skip


def run_world(name: str, presets: list[str]) -> list[dict[str, Any]]:
    sc = scenario(name)
    rows: list[dict[str, Any]] = []
    with Simulation(sc) as sim:
        t0 = time.perf_counter()
        taught = teach(sim, ["dense"])
        ref = taught.path_poses()
        limit = time_limit(sc, taught.duration_s)
        print(f"{sc.name}: taught {len(taught.paths['dense'])} nodes "
              f"({time.perf_counter() - t0:.0f} s)", flush=True)  # fmt: skip
        for preset in presets:
            path = copy.deepcopy(taught.paths["dense"])  # each preset on a path of its own
            bare = copy.deepcopy(taught.paths["dense"])  # never given an experience
            sim.scenario = sc.with_(repeat_appearance=PRESETS[preset])
            plan = [
                ("plain", path, None, (0.0, 0.0)),
                ("auto 1", path, auto_experience_navigator, (0.0, 0.0)),
                ("auto 2", path, auto_experience_navigator, (0.0, 0.0)),
                ("offset plain", bare, None, OFFSET),
                ("offset auto", path, auto_experience_navigator, OFFSET),
            ]
            for label, p, factory, (lat, head) in plan:
                before = list(p.experience_names())
                t1 = time.perf_counter()
                kw = {} if factory is None else {"factory": factory}
                r = repeat(sim, p, ref, "dense", repeat_start(sc, lat, head), limit,
                           label=label, **kw)  # fmt: skip
                out = row(r, ref, p, before, time.perf_counter() - t1)
                out.update(world=sc.name, preset=preset)
                rows.append(out)
                print(f"  {preset:7s} {label:13s} {out['final_state']:9s} RMS after 1 m "
                      f"{100 * out['lateral_rms_after_1m_m']:.1f} cm, weak "
                      f"{100 * out['weak_share']:.0f} %, median inliers "
                      f"{out['median_inliers']:.0f}, recorded {out['nodes_recorded']} of "
                      f"{out['path_nodes']}, localized {out['localized_node']} "
                      f"({out['wall_s']:.0f} s)", flush=True)  # fmt: skip
            if preset == presets[0]:
                sim.scenario = sc  # the taught light again, on the path with the experiences
                before = list(path.experience_names())
                t1 = time.perf_counter()
                r = repeat(sim, path, ref, "dense", repeat_start(sc), limit,
                           auto_experience_navigator, label="same")  # fmt: skip
                out = row(r, ref, path, before, time.perf_counter() - t1)
                out.update(world=sc.name, preset="same")
                rows.append(out)
                print(f"  same    same          {out['final_state']:9s} recorded "
                      f"{out['nodes_recorded']} of {out['path_nodes']}", flush=True)  # fmt: skip
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--worlds", nargs="+", default=["office", "proc:hall:300"])
    ap.add_argument("--presets", nargs="+", default=["season", "bright"])
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = []
    for w in args.worlds:
        rows.extend(run_world(w, args.presets))
    out = {
        "benchmark": "auto_experience",
        "worlds": args.worlds, "presets": args.presets,
        "offset_start": {"lateral_m": OFFSET[0], "heading_rad": OFFSET[1]},
        "runs": rows, "wall_s": time.perf_counter() - t0,
        "provenance": provenance(LOAD_AT_START),
    }  # fmt: skip
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {args.out} ({out['wall_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
