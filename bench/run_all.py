"""Regenerate every benchmark figure in one run, then the README's performance table.

Each job below is one benchmark command and the results file it writes under
``bench/results/``; the jobs run one after another in fresh processes (so that no benchmark
times another's leftovers), and every results file records its commit, command line and
machine (``bench/provenance.py``). ``run_all.json`` records what ran, how long it took, the
load average before each job and the exit codes. Files listed in ``HISTORICAL`` are records of
earlier code (a figure *before* a change, kept for the comparison the docs make) and are not
regenerated; ``tests/test_readme_numbers.py`` checks that every results file is one or the
other.

Groups: ``performance`` (the README's table: rendered sequences, homing against the plain
OpenCV loop, the repeat step, localization on the 10,000-node map, map files), ``checks``
(fuzzing, soak, memory, the monitor and the ROS node's rate), ``appearance`` and ``obstacle``
(simulated repeat runs, an hour and more), ``long`` (``closed_loop``, ``generalize``, ``harbor``:
hours; ``--skip-long`` leaves them out).

    .venv/bin/python bench/run_all.py                         # everything
    .venv/bin/python bench/run_all.py --skip-long --wait-quiet 1.5      # all but the long ones
    .venv/bin/python bench/run_all.py --groups performance --fresh      # the README's table,
                                                                        # rendering afresh
    .venv/bin/python bench/run_all.py --list
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from snapnav.sim.appearance import COMBINATIONS

BENCH = Path(__file__).resolve().parent
ROOT = BENCH.parent
sys.path.insert(0, str(BENCH))
import readme_table  # noqa: E402
from provenance import load_average, provenance  # noqa: E402


@dataclass(frozen=True)
class Job:
    name: str
    group: str
    argv: tuple[str, ...]
    outputs: tuple[str, ...]
    #: timings: waits for a quiet machine with ``--wait-quiet``
    timed: bool = False
    #: takes ``--fresh`` (render or build its cached inputs again)
    fresh: bool = False


def _appearance_loop(label: str, features: str, variant: str, presets: str = "") -> Job:
    """A closed-loop part of ``appearance.py``: one detector, one variant (and presets)."""
    out = f"appearance_closed_loop_{label}.json"
    argv = ("appearance.py", "--parts", "closed_loop", "--loop-features", features,
            "--variants", variant, *(("--presets", presets) if presets else ()),
            "--out", f"bench/results/{out}")  # fmt: skip
    return Job(f"appearance_closed_loop_{label}", "appearance", argv, (out,))


def _default_loop(name: str, variants: str, presets: str, *more: str) -> Job:
    """``appearance.py``'s closed loop with the default detector (``fast_brisk`` + CLAHE) into
    ``bench/results/NAME.json``: ``variants``, ``presets`` ("": every preset) and ``more``."""
    argv = ("appearance.py", "--parts", "closed_loop", "--loop-features", "fast_brisk+clahe",
            "--variants", variants, *(("--presets", presets) if presets else ()), *more,
            "--out", f"bench/results/{name}.json")  # fmt: skip
    return Job(name, "appearance", argv, (f"{name}.json",))


#: The office basin's corners and sides (the taught start is ``appearance_closed_loop_default``)
BASIN_STARTS = "-0.5:-20,-0.5:0,-0.5:20,0:-20,0:20,0.5:-20,0.5:0,0.5:20"


TWIST_ONLY = "harbor_twist_only.json"


def _harbor_calm(*more: str) -> tuple[str, ...]:
    """``harbor.py`` in calm water from every start and at 1.5 m/s on the path, with ``more``."""
    return ("harbor.py", "--winds", "0", "1.5", "--all-starts", "0", *more)


SEEDS_UNCERTAIN = "harbor_compass_seeds_uncertain.json"
COMPASS_UNCERTAIN = "harbor_compass_uncertain.json"
COMPASS_YAW_GAIN = "harbor_compass_yaw_gain.json"
SEEDS_YAW_GAIN = "harbor_compass_seeds_yaw_gain.json"
COMPASS_EXACT = "harbor_compass_exact.json"
COMPASS_MEASURED = "harbor_compass_measured.json"
MEASURED = "harbor_measured.json"
SEEDS_MEASURED = "harbor_compass_seeds_measured.json"
#: ``harbor.py`` dense, calm and 3 m/s, every start, the default against measure_response
DENSE_0_3 = ("--winds", "0", "3", "--all-starts", "0", "3", "--no-sparse")
#: ``harbor.py`` with an exact compass (no noise, no bias), dense, calm and 3 m/s, every start
EXACT_ARGV = (
    "harbor.py", "--compass", "--compass-sigma-deg", "0", "--compass-bias-deg", "0", *DENSE_0_3,
    "--out", f"bench/results/{COMPASS_EXACT}",
)  # fmt: skip


def _harbor_compass(out: str, *more: str) -> tuple[str, ...]:
    """``harbor.py`` with a compass, every start in calm water and at 3 m/s, the mismatched
    boat from every start, with ``more``, into ``bench/results/`` ``out``."""
    return ("harbor.py", "--compass", *more, "--all-starts", "0", "3", "--mismatch",
            "--mismatch-starts", "--out", f"bench/results/{out}")  # fmt: skip


def _harbor_seeds(*winds: str, compass: bool = False, out: str = "") -> tuple[str, ...]:
    """``harbor.py`` on the path only, three gust seeds, at ``winds`` (with ``--compass``),
    into ``bench/results/`` ``out`` (default: by ``compass``)."""
    out = out or ("harbor_compass_seeds.json" if compass else "harbor_seeds.json")
    flag = ("--compass",) if compass else ()
    return ("harbor.py", *flag, "--winds", *winds, "--quick", "--seeds", "3", "--out",
            f"bench/results/{out}")  # fmt: skip


JOBS: tuple[Job, ...] = (
    Job("sequences", "performance", ("sequences.py",), (), fresh=True),
    Job("homing", "performance", ("homing.py", "--floor", "--profile"), ("homing.json",), True),
    Job("frame_rate", "performance", ("frame_rate.py",), ("frame_rate.json",), True),
    Job("localize_map", "performance", ("localize_map.py",), ("localize_map.json",), True, True),
    Job("localize", "performance", ("localize.py",), ("localize.json", "localize.png"), True),
    Job("pathmap", "performance", ("pathmap.py",), ("pathmap.json",), True),
    Job("memory", "checks", ("memory.py",), ("memory.json",), True),
    Job("fuzz", "checks", ("fuzz.py",), ("fuzz.json",)),
    Job(
        "fuzz_cli",
        "checks",
        (
            "fuzz.py",
            "--targets",
            "cli",
            "--cli-cases",
            "2000",
            "--out",
            "bench/results/fuzz_cli.json",
        ),
        ("fuzz_cli.json",),
    ),
    Job("soak", "checks", ("soak.py",), ("soak.json",), True),
    Job(
        "soak_trace",
        "checks",
        ("soak.py", "--trace", "--out", "bench/results/soak_trace.json"),
        ("soak_trace.json",),
    ),
    Job("sheet_memory", "checks", ("sheet_memory.py",), ("sheet_memory.json",)),
    Job("monitor", "checks", ("monitor.py", "--rounds", "3"), ("monitor.json",), True),
    Job("ros_rate", "checks", ("ros_rate.py",), ("ros_rate.json",), True),
    Job("control_margin", "checks", ("control_margin.py",), ("control_margin.json",)),
    Job("boat_response", "checks", ("boat_response.py",), ("boat_response.json",)),
    Job(
        "harbor_generalize",
        "checks",
        ("harbor_generalize.py", "--seeds", "8", "--jobs", "2"),
        ("harbor_generalize.json",),
    ),
    Job(
        "harbor_generalize_twist",
        "checks",
        ("harbor_generalize.py", "--seeds", "8", "--jobs", "2", "--twist"),
        ("harbor_generalize_twist.json",),
    ),
    Job(
        "harbor_generalize_starts",
        "checks",
        ("harbor_generalize.py", "--seeds", "8", "--jobs", "2", "--twist", "--starts"),
        ("harbor_generalize_starts.json",),
    ),
    Job(
        "harbor_generalize_twist_gyro",
        "long",
        (
            *("harbor_generalize.py", "--seeds", "1", "--twist", "--gyro"),
            *("--out", "bench/results/harbor_generalize_twist_gyro.json"),
        ),
        ("harbor_generalize_twist_gyro.json",),
    ),
    Job(
        "harbor_generalize_twist_tilt",
        "long",
        (
            *("harbor_generalize.py", "--seeds", "4", "--jobs", "2", "--twist", "--motion"),
            *("planar_tilt", "--out", "bench/results/harbor_generalize_twist_tilt.json"),
        ),
        ("harbor_generalize_twist_tilt.json",),
    ),
    Job(
        "boat_response_yaw_gain",
        "checks",
        (
            "boat_response.py",
            "--configs",
            "measured",
            "yaw_gain",
            "--out",
            "bench/results/boat_response_yaw_gain.json",
        ),
        ("boat_response_yaw_gain.json",),
    ),
    Job(
        "localize_real",
        "appearance",
        ("localize_real.py", "--queries", "12"),
        ("localize_real.json",),
    ),
    Job(
        "appearance_heading",
        "appearance",
        (
            "appearance.py",
            "--parts",
            "heading",
            "--pairs",
            "12",
            "--features",
            "fast_brisk+clahe,brisk,brisk+clahe,orb_upright,orb_upright+clahe,brisk_teblid,"
            "star_brief",
            "--out",
            "bench/results/appearance_heading.json",
        ),
        ("appearance_heading.json",),
    ),
    Job(
        "appearance_localize",
        "appearance",
        (
            "appearance.py",
            "--parts",
            "localize",
            "--queries",
            "3",
            "--features",
            "brisk,brisk+clahe,orb_upright+clahe",
            "--out",
            "bench/results/appearance_localize.json",
        ),
        ("appearance_localize.json",),
    ),
    Job(
        "appearance_localize_default",
        "appearance",
        (
            "appearance.py",
            "--parts",
            "localize",
            "--queries",
            "30",
            "--features",
            "fast_brisk+clahe,fast_brisk,orb_upright+clahe",
            "--out",
            "bench/results/appearance_localize_default.json",
        ),
        ("appearance_localize_default.json",),
    ),
    Job(
        "appearance_heading_rendered",
        "appearance",
        ("appearance_heading.py",),
        ("appearance_heading_rendered.json",),
    ),
    _appearance_loop("default", "fast_brisk+clahe", "dense"),
    _appearance_loop("sparse_default", "fast_brisk+clahe", "sparse"),
    Job(
        "localize_map_experience",
        "appearance",
        ("localize_map.py", "--experience", "season"),
        ("localize_map_experience.json",),
        True,
        True,
    ),
    Job("auto_experience", "appearance", ("auto_experience.py",), ("auto_experience.json",)),
    Job(
        "localize_map_experience_auto",
        "appearance",
        ("localize_map.py", "--experience", "season", "--auto"),
        ("localize_map_experience_auto.json",),
        True,
        True,
    ),
    _default_loop("appearance_basin_default", "dense", "", "--starts=" + BASIN_STARTS),
    _default_loop("appearance_closed_loop_combinations", "dense,sparse", ",".join(COMBINATIONS)),
    _default_loop(
        "appearance_basin_combinations", "dense", ",".join(COMBINATIONS), "--starts=" + BASIN_STARTS
    ),
    Job(
        "localize_map_combinations",
        "appearance",
        ("localize_map.py", "--combinations"),
        ("localize_map_combinations.json",),
        True,
        True,
    ),
    _appearance_loop("brisk", "brisk", "dense"),
    _appearance_loop("upright", "orb_upright+clahe", "dense"),
    _appearance_loop("sparse_brisk", "brisk", "sparse", "same,dusk,season"),
    _appearance_loop("sparse_upright", "orb_upright+clahe", "sparse", "same,dusk,season"),
    Job("obstacle", "obstacle", ("obstacle.py",), ("obstacle.json",)),
    Job("closed_loop", "long", ("closed_loop.py",), ("closed_loop.json",)),
    Job(
        "generalize",
        "long",
        ("generalize.py", "--fixed", "--seeds", "20", "--jobs", "2"),
        ("generalize.json", "generalize.png"),
    ),
    Job(
        "generalize_sampled",
        "long",
        (
            "generalize.py",
            "--seeds",
            "10",
            "--jobs",
            "1",
            "--out",
            "bench/results/generalize_sampled.json",
        ),
        ("generalize_sampled.json", "generalize_sampled.png"),
    ),
    Job(
        "harbor",
        "long",
        ("harbor.py", "--winds", "3", "4.5", "--all-starts", "3"),
        ("harbor.json",),
    ),
    Job(
        "harbor_calm",
        "long",
        _harbor_calm("--mismatch", "--mismatch-starts", "--append"),
        ("harbor.json",),
    ),
    Job("harbor_seeds", "long", _harbor_seeds("1.5", "3"), ("harbor_seeds.json",)),
    Job(
        "harbor_twist_only",
        "long",
        _harbor_calm("--no-sparse", "--twist-only", "--out", f"bench/results/{TWIST_ONLY}"),
        (TWIST_ONLY,),
    ),
    Job("harbor_compass", "long", _harbor_compass("harbor_compass.json"), ("harbor_compass.json",)),
    Job(
        "harbor_compass_uncertain",
        "long",
        _harbor_compass(COMPASS_UNCERTAIN, "--drift-start", "uncertain"),
        (COMPASS_UNCERTAIN,),
    ),
    Job(
        "harbor_compass_seeds_uncertain",
        "long",
        (
            *_harbor_seeds("0", "1.5", "3", compass=True, out=SEEDS_UNCERTAIN),
            "--drift-start",
            "uncertain",
        ),
        (SEEDS_UNCERTAIN,),
    ),
    Job(
        "harbor_compass_yaw_gain",
        "long",
        _harbor_compass(COMPASS_YAW_GAIN, "--yaw-gain", "measured"),
        (COMPASS_YAW_GAIN,),
    ),
    Job(
        "harbor_compass_seeds_yaw_gain",
        "long",
        (
            *_harbor_seeds("0", "1.5", "3", compass=True, out=SEEDS_YAW_GAIN),
            "--yaw-gain",
            "measured",
        ),
        (SEEDS_YAW_GAIN,),
    ),
    Job(
        "harbor_compass_seeds",
        "long",
        _harbor_seeds("0", "1.5", "3", compass=True),
        ("harbor_compass_seeds.json",),
    ),
    Job(
        "harbor_compass_exact",
        "long",
        EXACT_ARGV,
        (COMPASS_EXACT,),
    ),
    Job(
        "harbor_compass_measured",
        "long",
        _harbor_compass(COMPASS_MEASURED, "--measure-response"),
        (COMPASS_MEASURED,),
    ),
    Job(
        "harbor_compass_seeds_measured",
        "long",
        (*_harbor_seeds("0", "1.5", "3", compass=True, out=SEEDS_MEASURED), "--measure-response"),
        (SEEDS_MEASURED,),
    ),
    Job(
        "harbor_dense",
        "long",
        ("harbor.py", *DENSE_0_3, "--out", "bench/results/harbor_dense.json"),
        ("harbor_dense.json",),
    ),
    Job(
        "harbor_measured",
        "long",
        ("harbor.py", *DENSE_0_3, "--measure-response", "--out", f"bench/results/{MEASURED}"),
        (MEASURED,),
    ),
    Job("boat_observability", "long", ("boat_observability.py",), ("boat_observability.json",)),
    Job(
        "boat_observability_crab",
        "long",
        (
            "boat_observability.py",
            "--configs",
            "taught",
            "compass",
            "compass_2deg",
            "true_depth",
            "--lateral",
            "-1",
            "1",
            "--turns",
            "-0.42",
            "-0.35",
            "0.35",
            "0.42",
            "--nodes",
            "4.0",
            "6.5",
            "9.0",
            "11.0",
            "--out",
            "bench/results/boat_observability_crab.json",
        ),
        ("boat_observability_crab.json",),
    ),
    *(
        Job(
            f"boat_observability_waves_{motion}",
            "long",
            (
                *("boat_observability.py", "--configs", "taught", "--lateral", "-1", "0", "1"),
                *("--turns", "0", "0.35", "--draws", "4", "--waves", "3", "--motion", motion),
                *("--out", f"bench/results/boat_observability_waves_{motion}.json"),
            ),
            (f"boat_observability_waves_{motion}.json",),
        )
        for motion in ("planar", "planar_tilt")
    ),
)

#: Results of earlier code, kept as the "before" of a comparison the docs make; not regenerated.
HISTORICAL = {
    "harbor_generalize_starts_before.json": "cmd_vel harbours' other starts before the braking fix",
    "closed_loop_before_layout.json": "closed loop before the dense-repeat layout change",
    "closed_loop_after_layout.json": "closed loop right after that change",
    "closed_loop_belief.json": "closed loop before the planar homing solve",
    "closed_loop_localize.json": "localization curves before and after the place ranking",
    "generalize_baseline.json": "evaluation worlds before the belief",
    "generalize_baseline.png": "its plot",
    "generalize_belief.json": "evaluation worlds before the planar homing solve",
    "generalize_belief.png": "its plot",
    "generalize_fallback3m.json": "evaluation worlds with the 3 m fallback depth",
    "generalize_fallback3m.png": "its plot",
    "generalize_planar.json": "evaluation worlds before the triangulated snapshot depth",
    "generalize_planar.png": "its plot",
    "generalize_brisk.json": "evaluation worlds with OpenCV's BRISK detector, before fast_brisk",
    "generalize_brisk.png": "its plot",
    "generalize_fast_brisk.json": "evaluation worlds with fast_brisk, before the glance and CLAHE",
    "generalize_fast_brisk.png": "its plot",
    "generalize_fullres_check.json": "a 640×480 check of the 320×240 evaluation",
    "generalize_fullres_check.png": "its plot",
    "generalize_sampled_belief.json": "sampled variations before the planar homing solve",
    "generalize_sampled_belief.png": "its plot",
    "harbor_before.json": "the first version of bench/harbor.py (before the boat law)",
    "harbor_boat_law.json": "the boat law before the snapshot depth on the water",
}


def _wait_quiet(limit: float, timeout_s: float) -> list[float]:
    """Wait until the 1-minute load average is below ``limit`` (at most ``timeout_s``)."""
    t0 = time.monotonic()
    while load_average()[0] >= limit and time.monotonic() - t0 < timeout_s:
        time.sleep(15)
    return load_average()


def _select(args: argparse.Namespace) -> list[Job]:
    jobs = [j for j in JOBS if j.group in args.groups]
    if args.skip_long:
        jobs = [j for j in jobs if j.group != "long"]
    if args.only:
        jobs = [j for j in JOBS if j.name in args.only]
    return [j for j in jobs if j.name not in (args.skip or [])]


def main(argv: list[str] | None = None) -> int:
    groups = sorted({j.group for j in JOBS})
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--groups", nargs="+", default=groups, choices=groups)
    ap.add_argument("--skip-long", action="store_true", help="not closed_loop, generalize, harbor")
    ap.add_argument("--only", nargs="+", choices=[j.name for j in JOBS])
    ap.add_argument("--skip", nargs="+", choices=[j.name for j in JOBS])
    ap.add_argument("--fresh", action="store_true", help="render sequences and maps again")
    ap.add_argument(
        "--wait-quiet",
        type=float,
        metavar="LOAD",
        help="before each timed job, wait until the 1-minute load is below LOAD",
    )
    ap.add_argument("--wait-timeout", type=float, default=3600.0, help="seconds, per job")
    ap.add_argument("--list", action="store_true", help="print the jobs and exit")
    args = ap.parse_args(argv)
    jobs = _select(args)
    if args.list:
        for j in jobs:
            print(f"{j.group:12s} {j.name:40s} python bench/{' '.join(j.argv)}")
        return 0
    load0 = load_average()
    record: dict[str, Any] = {"benchmark": "run_all", "jobs": []}
    failed = 0
    env = {
        **os.environ,
        "PYTHONPATH": str(ROOT / "src"),
        "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
    }
    for j in jobs:
        load = (
            _wait_quiet(args.wait_quiet, args.wait_timeout)
            if (args.wait_quiet and j.timed)
            else load_average()
        )
        cmd = [sys.executable, str(BENCH / j.argv[0]), *j.argv[1:]]
        if args.fresh and j.fresh:
            cmd.append("--fresh")
        shown = " ".join([f"bench/{j.argv[0]}", *cmd[2:]])
        print(f"[run_all] {j.name}: python {shown} (load {load[0]})", flush=True)
        t0 = time.perf_counter()
        rc = subprocess.run(cmd, cwd=ROOT, env=env).returncode
        wall = time.perf_counter() - t0
        failed += rc != 0
        record["jobs"].append(
            {
                "name": j.name,
                "group": j.group,
                "command": f"python {shown}",
                "outputs": list(j.outputs),
                "returncode": rc,
                "wall_s": wall,
                "load_average_before": load,
            }
        )
        print(f"[run_all] {j.name}: exit {rc} after {wall:.0f} s", flush=True)
    try:
        before = readme_table.readme_block(readme_table.README.read_text())
        changed = readme_table.write()
        record["readme_table_changed"] = changed
        if changed:
            print("[run_all] README.md performance table rewritten; the old one was:\n" + before)
    except (OSError, KeyError, ValueError) as exc:  # a results file missing or incomplete
        record["readme_table_error"] = f"{type(exc).__name__}: {exc}"
        print(f"[run_all] README table not rewritten: {exc}")
        failed += 1
    record["provenance"] = provenance(load0)
    out = BENCH / "results" / "run_all.json"
    out.write_text(json.dumps(record, indent=1) + "\n")
    print(f"[run_all] wrote {out}; {failed} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
