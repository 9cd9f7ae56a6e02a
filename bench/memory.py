"""Peak memory and start-up time of a repeat run on a 10,000-node map.

A 10,000-node dense map of real BRISK features (at most 500 per node: ``bench/localize.py``'s
photo strip, a camera sliding 5 px per node) is written once to a map file (cached under
``--workdir``), with its place index stored in it as ``Navigator.stop_teach`` leaves a map
taught into a ``PathMap``. Then, in a fresh process — so that nothing of the writing counts —
the run that a robot would do: open the map read-only, read it into the place index, localize on
the first frame, and repeat for ``--frames`` frames. Reported: the time to open the map and read
it into the index, the first localization's time and node, the steps' latency, and the peak
resident memory (``VmHWM``) after each phase.

    .venv/bin/python bench/memory.py            # writes bench/results/memory.json

A benchmark, never a test: it asserts nothing and reports what it measured.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path as FilePath
from typing import Any

import numpy as np

import snapnav
from snapnav.core.features import FeatureConfig
from snapnav.core.homing import HomingConfig
from snapnav.core.localize.place_index import PlaceIndex
from snapnav.core.navigator import PLACE_INDEX_KEY, Navigator, NavigatorConfig

sys.path.insert(0, str(FilePath(__file__).resolve().parent))
from localize import STEP_PX, W, query_image, strip, strip_map
from provenance import load_average, provenance

RESULTS = FilePath(__file__).resolve().parent / "results" / "memory.json"
CAMERA = snapnav.CameraModel(fx=525.0, fy=525.0, cx=319.5, cy=239.5, width=W, height=480)
CONFIG = NavigatorConfig(
    variant="dense", homing=HomingConfig(features=FeatureConfig("brisk", max_features=500))
)

#: The load average when the benchmark started (its results record it beside the end's).
LOAD_AT_START = load_average()


def _vm_hwm_mb() -> float:
    for line in FilePath("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def repeat_run(file: FilePath, n_frames: int, seed: int) -> dict[str, Any]:
    """The measured run (called in a fresh process)."""
    out: dict[str, Any] = {"rss_mb_at_start": _vm_hwm_mb()}
    t0 = time.perf_counter()
    path = snapnav.PathMap.open(file)
    nav = Navigator(CAMERA, CONFIG)
    nav.place_index(path)
    out["open_and_index_s"] = time.perf_counter() - t0
    out["nodes"] = len(path)
    out["peak_rss_mb_after_index"] = _vm_hwm_mb()
    rng = np.random.default_rng(seed)
    start_node = int(rng.integers(100, len(path) - n_frames - 100))
    big = strip(start_node + n_frames + 10)
    nav.start_repeat(path, localize=True)
    steps: list[float] = []
    for k in range(n_frames):
        img = query_image(big, (start_node + k + 0.5) * STEP_PX, rng)
        t = time.perf_counter()
        step = nav.step(snapnav.Frame(img, 1000.0 + k / 30.0))
        steps.append(time.perf_counter() - t)
        if step.localization is not None and "first_localization" not in out:
            best = step.localization.best
            out["first_localization"] = {"seconds": steps[-1], "true_node": start_node,
                                         "best": None if best is None else best.index}  # fmt: skip
    a = np.asarray(steps[1:]) * 1e3
    out["step_median_ms"] = float(np.median(a))
    out["step_p95_ms"] = float(np.percentile(a, 95))
    out["final_state"] = nav.state.name
    out["peak_rss_mb"] = _vm_hwm_mb()
    path.close()
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--nodes", type=int, default=10000)
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workdir", type=FilePath, default=FilePath("/tmp/snapnav-bench"))
    ap.add_argument("--out", type=FilePath, default=RESULTS)
    ap.add_argument("--child", type=FilePath, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child is not None:  # the fresh measuring process
        print(json.dumps(repeat_run(args.child, args.frames, args.seed)))
        return 0
    file = strip_map(args.nodes, args.workdir, CAMERA, CONFIG.homing)
    with snapnav.PathMap.open(file) as check:
        stored = check.read_derived(PLACE_INDEX_KEY) is not None
    if not stored:  # what Navigator.stop_teach does at the end of a teach run into a PathMap
        with snapnav.PathMap.resume(file) as m:
            m.store_derived(
                PLACE_INDEX_KEY, PlaceIndex.build(m.views(), CONFIG.place_index).to_bytes()
            )
    proc = subprocess.run(
        [sys.executable, __file__, "--child", str(file), "--frames", str(args.frames),
         "--seed", str(args.seed)],
        capture_output=True, text=True, check=True,
    )  # fmt: skip
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    result["map_file_mb"] = file.stat().st_size / 2**20
    result["load_avg"] = os.getloadavg()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    result["provenance"] = provenance(LOAD_AT_START)
    args.out.write_text(json.dumps(result, indent=1))
    print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
