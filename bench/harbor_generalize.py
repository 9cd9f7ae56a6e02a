"""The boat in harbours nobody tuned it to: procedural harbours, each with its own boat.

``harbor`` is one lake, one boathouse and one boat; the boat controller was built beside it.
Here every seed is another harbour (``snapnav.sim.procedural.harbors``): another S-shaped
approach of 14–25 m, another boathouse and far shore, a camera of 10, 15 or 30 Hz, and another
boat — masses × 0.8–2.5, drag × 0.5–1.5, thrust limit × 0.8–1.5, thrust lag 0–1 s — that the
arbiter's ``BoatModel`` was not made for. Each harbour is taught once (dense, the default
navigator, calm water), then repeated with the defaults:

- calm water from the taught start and from 1 m left and right of it (thrust commands,
  ``command.actuators``);
- calm water from the taught start commanded through the twist only (``twist_robot``, which
  the boat's own steady-state inverse turns into thrusts) on the path taught through the
  thrusts: a map taught with one wiring, repeated with the other;
- 1.5 and 3 m/s of gusting cross wind with their waves (``bench/harbor.py``'s ``water``, the
  direction drawn from the seed) from the taught start.

``--twist`` (a separate results file, ``harbor_generalize_twist.json``): each harbour's
``cmd_vel`` version (``harbor:SEED:twist``, ``Scenario.twist_only``): the boat taught and
repeated through the twist only, as a user wiring ``cmd_vel`` to the thrusters does — calm water
from the taught start and from 1 m left, and 1.5 and 3 m/s of wind from the taught start.
``--twist --starts`` (``harbor_generalize_starts.json``): the same harbours in calm water from
the other starts of ``bench/harbor.py`` — 1 m right, and turned 5° left and right on the path.

Per run, as ``bench/harbor.py``: docked (FINISHED, final position error ≤ 0.5 m), lateral RMS
and max, final error, progress, and where the boat came to rest after FINISHED (the simulation
goes on with the navigator's commands: its speed at the end, how far it coasted, its error at
rest; docked at rest: docked, and at rest within 0.5 m too); per harbour its plan (the boat's
factors, the camera rate, the approach's length). A benchmark, never a test: it asserts nothing.

    .venv/bin/python bench/harbor_generalize.py --seeds 8 --jobs 2  # results/harbor_generalize.json
    .venv/bin/python bench/harbor_generalize.py --seeds 8 --jobs 2 --twist    # …_twist.json
    .venv/bin/python bench/harbor_generalize.py --seeds 8 --jobs 2 --twist --starts  # …_starts
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import sys
import time
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from closed_loop import log
from harbor import STARTS, TwistOnly, run_one, twist_only_navigator, water
from provenance import load_average, provenance
from snapnav.report.simulation import jsonable
from snapnav.sim.procedural.harbors import harbor_plan, harbor_scenario
from snapnav.sim.runner import default_navigator, teach
from snapnav.sim.sensors import Gyro
from snapnav.sim.simulation import Simulation

RESULTS = Path(__file__).resolve().parent / "results" / "harbor_generalize.json"
TWIST_RESULTS = RESULTS.with_name("harbor_generalize_twist.json")
STARTS_RESULTS = RESULTS.with_name("harbor_generalize_starts.json")
LOAD_AT_START = load_average()
#: (name, wind m/s, start, twist only)
RUNS = (
    ("calm on_path", 0.0, "on_path", False),
    ("calm left_1m", 0.0, "left_1m", False),
    ("calm right_1m", 0.0, "right_1m", False),
    ("calm on_path twist-only", 0.0, "on_path", True),
    ("wind 1.5 on_path", 1.5, "on_path", False),
    ("wind 3 on_path", 3.0, "on_path", False),
)
#: ``--twist``: the runs in the ``cmd_vel`` harbours (taught and repeated through the twist)
TWIST_RUNS = (
    ("cmd_vel calm on_path", 0.0, "on_path", False),
    ("cmd_vel calm left_1m", 0.0, "left_1m", False),
    ("cmd_vel wind 1.5 on_path", 1.5, "on_path", False),
    ("cmd_vel wind 3 on_path", 3.0, "on_path", False),
)
#: ``--twist --starts``: the other starts of ``bench/harbor.py`` in the ``cmd_vel`` harbours, calm
START_RUNS = (
    ("cmd_vel calm right_1m", 0.0, "right_1m", False),
    ("cmd_vel calm turned_left_5deg", 0.0, "turned_left_5deg", False),
    ("cmd_vel calm turned_right_5deg", 0.0, "turned_right_5deg", False),
)


def motion_navigator(motion: str | None, twist_only: bool, gyro: bool = False) -> Any:
    """A factory of default navigators whose homing solves for ``motion``
    (``HomingConfig.motion``; None: the default) and whose boat law closes the gyro's
    yaw-rate loop if ``gyro`` (``BoatControlConfig.gyro``), wrapped to command through the
    twist only if ``twist_only``."""

    def make(camera: Any, variant: Any, robot: Any) -> Any:
        from snapnav.core.navigator import Navigator, NavigatorConfig

        cfg = NavigatorConfig(variant=variant, robot=robot)
        if motion is not None:
            cfg = replace(cfg, homing=replace(cfg.homing, motion=motion))
        if gyro:
            boat = replace(cfg.arbiter.boat, gyro=True)
            cfg = replace(cfg, arbiter=replace(cfg.arbiter, boat=boat))
        nav = Navigator(camera, cfg)
        return TwistOnly(nav) if twist_only else nav

    return make


def one_harbour(
    seed: int,
    half: bool,
    twist: bool = False,
    starts: bool = False,
    motion: str | None = None,
    gyro: bool = False,
) -> dict[str, Any]:
    """Teach harbour ``seed`` and run :data:`RUNS` in it (``twist``: its ``cmd_vel`` version,
    ``harbor:SEED:twist``, and :data:`TWIST_RUNS`; with ``starts`` :data:`START_RUNS`
    instead; ``motion``: the homing's unknowns, None for the default; ``gyro``: the boat
    has a gyro, ``sim.sensors.Gyro``, whose yaw rate every frame carries)."""
    plan = harbor_plan(seed, twist)
    sc = harbor_scenario(seed, half_resolution=half, twist_only=twist)
    if gyro:
        sc = sc.with_(sensor=replace(sc.sensor, gyro=Gyro(enabled=True)))
    t0 = time.perf_counter()
    with Simulation(sc, seed=seed) as sim:  # a boat with the gyro's loop is taught with it
        taught = teach(sim, ["dense"], factory=motion_navigator(None, False, True) if gyro
                       else default_navigator)  # fmt: skip
    poses = np.asarray(taught.path_poses())
    length = float(np.sum(np.hypot(*np.diff(poses[:, :2], axis=0).T)))
    log(f"{plan.name}: taught {len(taught.paths['dense'])} nodes, {length:.1f} m, camera "
        f"{plan.camera_hz:g} Hz, boat ×{plan.mass_factor:.2f} mass ×{plan.drag_factor:.2f} drag, "
        f"lag {plan.thrust_lag_s:.2f} s ({time.perf_counter() - t0:.0f} s)")  # fmt: skip
    runs = []
    for name, wind, start, twist_only in (START_RUNS if starts else TWIST_RUNS) if twist else RUNS:
        sc_w = sc.with_(water=water(wind, seed + 1))
        factory = twist_only_navigator(None) if twist_only else default_navigator
        if motion is not None or gyro:
            factory = motion_navigator(motion, twist_only, gyro)
        with Simulation(sc_w, seed=seed) as sim:
            s = run_one(sim, taught, "dense", STARTS[start], f"{plan.name} {name}", factory)
        runs.append({**s, "start_pose": s.get("start"), "run": name, "wind_mps": wind,
                     "start": start, "twist_only": twist_only})  # fmt: skip
    keep = ("camera_hz", "mass_factor", "drag_factor", "thrust_factor", "thrust_lag_s")
    return {"seed": seed, "path_m": length, "nodes": len(taught.paths["dense"]),
            "teach_s": taught.duration_s, **{k: asdict(plan)[k] for k in keep},
            "runs": runs}  # fmt: skip


def table(results: dict[str, Any]) -> list[str]:
    """Per run kind: docked, final error median / worst, lateral RMS median / worst; where the
    runs measured it, docked at rest too, and over the FINISHED runs the speed at the end and
    the error at rest."""
    rest = any("rest" in r for h in results["harbours"] for r in h["runs"])
    extra = " docked at rest | speed at the end median / max | error at rest median / worst |"
    lines = ["| run | docked | final error median / worst | lateral RMS median / worst |"
             + (extra if rest else ""),
             "| --- | --- | --- | --- |" + (" --- | --- | --- |" if rest else "")]  # fmt: skip
    for name, *_ in (*RUNS, *TWIST_RUNS, *START_RUNS):
        rs = [r for h in results["harbours"] for r in h["runs"] if r["run"] == name]
        if not rs:
            continue
        fin = [r.get("final_position_error_m", math.inf) for r in rs]
        rms = [r.get("lateral_rms_m", math.inf) for r in rs]
        line = (
            f"| {name} | {sum(r.get('docked', False) for r in rs)} of {len(rs)} | "
            f"{np.median(fin):.2f} / {max(fin):.2f} m | "
            f"{100 * np.median(rms):.0f} / {100 * max(rms):.0f} cm |"
        )
        if rest:
            ended = [r["rest"] for r in rs if "rest" in r]  # FINISHED runs only
            line += f" {sum(r.get('docked_at_rest', False) for r in rs)} of {len(rs)} |"
            if ended:
                speed = [e["finish_speed_mps"] for e in ended]
                err = [e["rest_position_error_m"] for e in ended]
                still = sum(not e["at_rest"] for e in ended)
                line += (
                    f" {np.median(speed):.2f} / {max(speed):.2f} m/s |"
                    f" {np.median(err):.2f} / {max(err):.2f} m"
                    f"{f' ({still} still moving after 30 s)' if still else ''}"
                    f"{f', {len(rs) - len(ended)} not finished' if len(ended) < len(rs) else ''} |"
                )
            else:
                line += " — | — (none finished) |"
        lines.append(line)
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=8, help="harbours 0 … N−1 (with --first)")
    ap.add_argument("--first", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=1, help="worker processes (one harbour each)")
    ap.add_argument("--half", action="store_true", help="320×240 instead of 640×480")
    ap.add_argument(
        "--twist",
        action="store_true",
        help="the cmd_vel harbours instead (writes harbor_generalize_twist.json)",
    )
    ap.add_argument(
        "--starts",
        action="store_true",
        help="with --twist: the other starts instead, calm (writes harbor_generalize_starts.json)",
    )
    ap.add_argument(
        "--motion",
        choices=("planar", "planar_tilt"),
        default=None,
        help="HomingConfig.motion of the repeats (default: the navigator's)",
    )
    ap.add_argument(
        "--gyro",
        action="store_true",
        help="a gyro (σ 0.5°/s a frame, bias σ 0.2°/s a run) and BoatControlConfig.gyro on",
    )
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--markdown", type=Path, help="only print the table of a results file")
    args = ap.parse_args(argv)
    if args.markdown is not None:
        print("\n".join(table(json.loads(args.markdown.read_text()))))
        return 0
    seeds = list(range(args.first, args.first + args.seeds))
    t0 = time.perf_counter()
    if args.starts and not args.twist:
        ap.error("--starts is for the cmd_vel harbours: add --twist")
    tasks = [(s, args.half, args.twist, args.starts, args.motion, args.gyro) for s in seeds]
    if args.jobs > 1:
        ctx = multiprocessing.get_context("spawn")
        with ctx.Pool(args.jobs, maxtasksperchild=1) as pool:
            harbours = pool.starmap(one_harbour, tasks)
    else:
        harbours = [one_harbour(*t) for t in tasks]
    results = {
        "benchmark": "harbor_generalize",
        "command": " ".join(["python bench/harbor_generalize.py", *(argv or sys.argv[1:])]),
        "size": "320x240" if args.half else "640x480",
        "harbours": harbours,
        "wall_s": time.perf_counter() - t0,
        "provenance": provenance(LOAD_AT_START),
    }
    out = args.out or (STARTS_RESULTS if args.starts else TWIST_RESULTS if args.twist else RESULTS)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(jsonable(results), indent=1) + "\n")
    print("\n".join(table(results)))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
