"""Dense control loop across frame rates, motor lags and latencies, on ground truth.

The kinematic closed loop of ``tests/lagged_world.py`` (real matcher, homing, supervisor and
arbiter; a unicycle whose speeds follow the command through a latency and a first-order lag, with
3 % slip): teach the 8.4 m S-shaped path at 0.35 m/s at each frame rate, repeat it from 0.3 m to
the right turned 10°, and report after 10 s the lateral RMS and max and the commanded speed's
spread, for the default law (``control.law = "time_constant"``, rate playback) and the thesis's
(``"thesis"``, hold-and-resume playback), all defaults otherwise: the robot's real lag and latency
are not given to the navigator (its guesses are 0.2 s and 0.1 s).

    .venv/bin/python bench/control_margin.py          # 3 × 3 × 3 → results/control_margin.json
    .venv/bin/python bench/control_margin.py --quick  # 10 Hz only

A benchmark: it asserts nothing.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

from lagged_world import TAUGHT_SPEED_MPS, make_world, repeat, settled_metrics, teach  # noqa: E402
from provenance import load_average, provenance  # noqa: E402
from snapnav.core.arbiter import ArbiterConfig  # noqa: E402
from snapnav.core.arbiter.config import DenseControlConfig  # noqa: E402
from snapnav.core.navigator import NavigatorConfig  # noqa: E402
from snapnav.core.supervisor import DenseConfig, SupervisorConfig  # noqa: E402

RESULTS = Path(__file__).parent / "results" / "control_margin.json"
RATES_HZ = (10.0, 15.0, 30.0)
LAGS_S = (0.05, 0.15, 0.3)
LATENCIES_S = (0.0, 0.05, 0.1)
START = (0.3, math.radians(10.0))

#: The load average when the benchmark started (its results record it beside the end's).
LOAD_AT_START = load_average()


def config(law: str) -> NavigatorConfig:
    playback = "rate" if law == "time_constant" else "pause"
    return NavigatorConfig(
        variant="dense",
        arbiter=ArbiterConfig(control=DenseControlConfig(law=law)),  # type: ignore[arg-type]
        supervisor=SupervisorConfig(dense=DenseConfig(playback=playback)),  # type: ignore[arg-type]
    )


def passes(m: dict[str, float]) -> bool:
    """The test's condition: lateral RMS ≤ 3 cm, max ≤ 8 cm, speed within ±15 %, std ≤ 3 %."""
    return (
        m["lateral_rms_m"] <= 0.03
        and m["lateral_max_m"] <= 0.08
        and m["speed_max_rel_error"] <= 0.15
        and m["speed_std_mps"] <= 0.03 * TAUGHT_SPEED_MPS
    )


def commit() -> str:
    def git(*args: str) -> str:
        return subprocess.run(
            ["git", *args], cwd=ROOT, capture_output=True, text=True, check=False
        ).stdout.strip()

    dirty = " (dirty)" if git("status", "--porcelain", "--untracked-files=no") else ""
    return git("rev-parse", "HEAD") + dirty


def write(out: dict[str, Any], path: Path) -> None:
    out["machine"]["load_avg_end"] = os.getloadavg()
    for law in ("time_constant", "thesis"):
        runs = [r for r in out["runs"] if r["law"] == law]
        out[f"passing_{law}"] = f"{sum(r['passes'] for r in runs)}/{len(runs)}"
    out["provenance"] = provenance(LOAD_AT_START)
    path.write_text(json.dumps(out, indent=1) + "\n", encoding="utf-8")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="10 Hz only")
    laws = ["time_constant", "thesis"]
    ap.add_argument("--laws", nargs="+", default=laws, choices=laws)
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args(argv)
    rates = RATES_HZ[:1] if args.quick else RATES_HZ
    out: dict[str, Any] = {
        "commit": commit(),
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
        "machine": {
            "cpus": os.cpu_count(),
            "python": sys.version.split()[0],
            "platform": platform.platform(),
            "load_avg_start": os.getloadavg(),
        },
        "start": {"lateral_m": START[0], "heading_rad": START[1]},
        "taught_speed_mps": TAUGHT_SPEED_MPS,
        "slip": 0.03,
        "settled_after_s": 10.0,
        "runs": [],
    }
    world = make_world()
    taught = {hz: teach(world, hz=hz) for hz in rates}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    print(f"{'Hz':>4} {'lag':>5} {'lat':>5} | {'law':>13} {'state':>9} {'RMS cm':>7} "
          f"{'max cm':>7} {'v min':>6} {'v max':>6} {'v std':>6} ok")  # fmt: skip
    for law in args.laws:  # one law's whole grid first: the file is rewritten after every run
        for hz in rates:
            for lag in LAGS_S:
                for latency in LATENCIES_S:
                    t0 = time.perf_counter()
                    trace = repeat(
                        taught[hz], START, hz=hz, lag_s=lag, latency_s=latency, config=config(law)
                    )
                    m = settled_metrics(trace, after_s=10.0)
                    ok = passes(m) and trace.state.name == "FINISHED"
                    out["runs"].append({
                        "hz": hz, "lag_s": lag, "latency_s": latency, "law": law,
                        "state": trace.state.name, "passes": ok, **m,
                        "wall_s": time.perf_counter() - t0,
                    })  # fmt: skip
                    print(f"{hz:4.0f} {lag:5.2f} {latency:5.2f} | {law:>13} "
                          f"{trace.state.name:>9} {100 * m['lateral_rms_m']:7.2f} "
                          f"{100 * m['lateral_max_m']:7.2f} {m['speed_min_mps']:6.3f} "
                          f"{m['speed_max_mps']:6.3f} {m['speed_std_mps']:6.3f} "
                          f"{'yes' if ok else 'NO'}", flush=True)  # fmt: skip
                    write(out, args.out)
    for law in args.laws:
        print(f"{law}: {out[f'passing_{law}']} conditions pass")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
