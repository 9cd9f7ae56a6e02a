"""The boat law on boats that respond slower than its model, over seeds: does measuring the
response (``BoatControlConfig.measure_response``) or the yaw gain (``yaw_gain="measured"``)
help, and does it hurt the nominal boat?

The camera-free closed loop of ``tests/boat_world.py`` (homing = the true pose of the node,
with noise; the simulated catamaran's true dynamics): a straight path at 0.3 m/s for 150 s,
starts on the path and 1 m either side, calm water and cross winds of 1.5 and 3 m/s (gusts
σ 0.2, τ 3 s, direction −y ± U(30°) per seed), for

- ``nominal``: the simulated catamaran driven by the arbiter's thrusts;
- ``heavy``: masses × 2, drag × 0.5, thrusts lagging 1 s, commanded through the twist only
  (its own steady-state inverse, as a user wiring ``cmd_vel`` to thrusters would).

Per configuration and case: lateral RMS and max after 100 s (settled), the largest |y| and
|heading| over the run; "holds" = settled max ≤ 0.3 m; and, for the starts beside the path, the
approach: the lateral RMS over the first 50 s (as long as a `harbor` run) and how far the boat
overshoots to the path's other side — what a start 1 m off costs with measurements nearly
exact (σ 1 cm and 0.01 rad a frame). This is a benchmark: it asserts nothing.

    .venv/bin/python bench/boat_response.py                 # → results/boat_response.json
    .venv/bin/python bench/boat_response.py --seeds 2 --out /tmp/b.json
    .venv/bin/python bench/boat_response.py --configs configured yaw_gain \
        --out bench/results/boat_response_yaw_gain.json
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

from boat_world import heavy_boat, run  # noqa: E402
from provenance import load_average, provenance  # noqa: E402
from snapnav.core.arbiter.config import BoatControlConfig  # noqa: E402
from snapnav.sim.dynamics import BoatPhysics, Water  # noqa: E402

RESULTS = Path(__file__).parent / "results" / "boat_response.json"
LOAD_AT_START = load_average()
WINDS = (0.0, 1.5, 3.0)
STARTS = (0.0, 1.0, -1.0)
SECONDS = 150.0
APPROACH_S = 50.0  # the approach's window: about as long as a `harbor` repeat run
NOISE = 0.01  # σ of the homing's x, y (m) and heading (rad) per frame

CONFIGS: dict[str, BoatControlConfig] = {
    "configured": BoatControlConfig(measure_response=False),  # response_s alone
    "measured": BoatControlConfig(measure_response=True),  # the default: the response measured
    "yaw_gain": BoatControlConfig(yaw_gain="measured"),  # the default and the yaw gain measured
}


def water(wind: float, seed: int) -> Water:
    if wind <= 0.0:
        return Water.calm()
    rng = np.random.default_rng(1000 + seed)
    d = -math.pi / 2 + float(rng.uniform(-1.0, 1.0)) * math.pi / 6
    return Water(wind_mps=(wind * math.cos(d), wind * math.sin(d)), gust_sigma=0.2,
                 gust_tau_s=3.0)  # fmt: skip


def one(config: BoatControlConfig, boat: str, wind: float, start: float, seed: int) -> dict:
    physics = heavy_boat(seed=10 + seed) if boat == "heavy" else BoatPhysics(seed=10 + seed)
    rows, arb, _ = run(
        water(wind, seed), start, SECONDS, physics, thrusts=boat == "nominal", config=config,
        noise=NOISE, seed=seed,
    )  # fmt: skip
    t, y, yaw = rows[:, 0], rows[:, 2], rows[:, 3]
    late = t > 100.0
    first = t < APPROACH_S
    overshoot = float(max(0.0, (-math.copysign(1.0, start) * y).max())) if start else 0.0
    return {
        "boat": boat, "wind_mps": wind, "start_y_m": start, "seed": seed,
        "settled_rms_m": float(np.sqrt(np.mean(y[late] ** 2))),
        "settled_max_m": float(np.abs(y[late]).max()),
        "max_m": float(np.abs(y).max()),
        "max_heading_deg": float(np.degrees(np.abs(yaw).max())),
        "holds": bool(np.abs(y[late]).max() <= 0.3),
        "approach_rms_m": float(np.sqrt(np.mean(y[first] ** 2))),
        "overshoot_m": overshoot,
        "measured_response_s": [None if not math.isfinite(v) else v for v in arb.response_s],
    }  # fmt: skip


def summary(runs: list[dict]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for boat in ("nominal", "heavy"):
        for wind in WINDS:
            rs = [r for r in runs if r["boat"] == boat and r["wind_mps"] == wind]
            if not rs:
                continue
            rms = np.array([r["settled_rms_m"] for r in rs])
            beside = [r for r in rs if r["start_y_m"] != 0.0]
            approach = np.array([r["approach_rms_m"] for r in beside]) if beside else None
            out[f"{boat} wind {wind:g}"] = {
                "runs": len(rs),
                "holds": sum(r["holds"] for r in rs),
                "settled_rms_median_m": round(float(np.median(rms)), 3),
                "settled_rms_worst_m": round(float(rms.max()), 3),
                "max_worst_m": round(max(r["max_m"] for r in rs), 3),
            }
            if approach is not None:
                out[f"{boat} wind {wind:g}"].update(
                    approach_rms_median_m=round(float(np.median(approach)), 3),
                    approach_rms_best_m=round(float(approach.min()), 3),
                    overshoot_median_m=round(
                        float(np.median([r["overshoot_m"] for r in beside])), 3
                    ),
                )
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--configs", nargs="+", default=list(CONFIGS), choices=list(CONFIGS))
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args(argv)
    configs = dict(CONFIGS)
    started = time.perf_counter()
    results: dict[str, Any] = {"benchmark": "boat_response", "seconds": SECONDS,
                               "noise": NOISE, "configs": {}}  # fmt: skip
    cases = [(b, w, s, k) for b in ("nominal", "heavy") for w in WINDS for s in STARTS
             for k in range(args.seeds)]  # fmt: skip
    for name in args.configs:
        cfg = configs[name]
        runs = []
        for i, (b, w, s, k) in enumerate(cases):
            runs.append(one(cfg, b, w, s, k))
            print(f"\r{name}: {i + 1}/{len(cases)}", end="", file=sys.stderr, flush=True)
        print(file=sys.stderr)
        results["configs"][name] = {"config": cfg.__dict__, "summary": summary(runs), "runs": runs}
        for key, row in results["configs"][name]["summary"].items():
            rms, worst = row["settled_rms_median_m"], row["settled_rms_worst_m"]
            print(
                f"{name:10s} {key:18s} holds {row['holds']}/{row['runs']}, settled RMS median "
                f"{100 * rms:.1f} cm, worst {100 * worst:.1f} cm, max {row['max_worst_m']:.2f} m; "
                f"from ±1 m: RMS over {APPROACH_S:g} s median "
                f"{100 * row.get('approach_rms_median_m', math.nan):.1f} cm, overshoot median "
                f"{100 * row.get('overshoot_median_m', math.nan):.1f} cm"
            )
    results["wall_s"] = time.perf_counter() - started
    results["provenance"] = provenance(LOAD_AT_START)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
    print(f"wrote {args.out} ({results['wall_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
