"""The boat in wind and waves: `harbor` at several wind speeds, against ground truth.

Teaches the harbor path once in calm water (dense and sparse from the same drive), then repeats
it with fresh navigators in water whose wind blows across the path with gusts and whose waves
scale with the wind (:func:`water`):

- wind 0, 1.5, 3 and 4.5 m/s (``--winds``), towards −y ± a random angle up to 30° per seed;
- gusts σ = 0.2 (τ = 3 s), waves H = 0.25 m × wind/3 m/s, period 2 s;
- dense and sparse from the on-path start; dense also from ±1 m beside the path and ±5° turned
  at the winds of ``--all-starts`` (default 3 m/s; ``--quick``: none); ``--seeds N`` repeats
  the on-path runs (dense and sparse) with N − 1 more gust seeds and wind directions;
- ``--mismatch``: in calm water also the on-path dense run of a boat whose dynamics differ from
  the navigator's model (mass and added mass × 2, every drag × 0.5, thrusts lagging 1 s),
  commanded through the twist only (its own steady-state inverse turns the twist into thrusts,
  as a user wiring ``cmd_vel`` to thrusters would), with the default ``response_s`` and with
  ``response_s = 2`` s, both with ``measure_response`` off (``response_s`` trusted);
  ``--mismatch-starts``: that boat also from the other four starts, and from all five with
  ``measure_response`` on (the default since it measured the same for the nominal boat; these
  runs' labels end in "measure_response").
- ``--twist-only``: the dense runs again (seed 0, the same starts) with the simulated boat
  commanded through the twist only, its own steady-state inverse turning ``twist_robot`` into
  thrusts, with ``BoatControlConfig.twist_output`` ``"thrust"`` (the default) and
  ``"setpoint"``;
- ``--drift-start uncertain``: every run with ``BoatControlConfig.drift_start = "uncertain"``
  (the drift observer, on with ``--compass``, starts as a filter with the drift unknown);
- ``--yaw-gain measured``: every run (but the twist-only ones) with
  ``BoatControlConfig.yaw_gain = "measured"`` (the yaw-rate command divided by the yaw gain
  measured online);
- ``--compass-sigma-deg``, ``--compass-bias-deg``: that compass's noise a frame and bias a
  run (σ, degrees; 1 and 1 by default; 0 and 0: an exact heading, the bound of what a better
  heading sensor could give);
- ``--measure-response``: the simulated boat's runs (not only the mismatched boat's) with
  ``BoatControlConfig.measure_response = True`` — the default since 542c635; kept so that the
  comparison that made it the default can be run again;
- ``--append``: keep the runs of an earlier invocation in ``--out`` (each invocation's command
  and commit are recorded), so that parts can run in parallel.

Per run: docked (FINISHED, final position error ≤ 0.5 m), lateral RMS and max, final error,
progress. This is a benchmark, never a test: it asserts nothing and reports what it measured.

    .venv/bin/python bench/harbor.py                          # → results/harbor.json
    .venv/bin/python bench/harbor.py --winds 3 --quick        # on-path starts only
    .venv/bin/python bench/harbor.py --half --winds 3 --quick --out /tmp/h.json   # 320×240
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
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from closed_loop import git_commit, log
from provenance import load_average, provenance
from snapnav.core.arbiter.config import BoatControlConfig
from snapnav.report.simulation import jsonable
from snapnav.sim import render
from snapnav.sim.dynamics import BoatPhysics, BoatPlant, Water
from snapnav.sim.runner import (
    NavigatorLike,
    RepeatResult,
    default_navigator,
    repeat,
    repeat_start,
    teach,
    time_limit,
)
from snapnav.sim.scenarios import half_resolution, make_scenario
from snapnav.sim.sensors import Compass
from snapnav.sim.simulation import Simulation

RESULTS = Path(__file__).parent / "results" / "harbor.json"
DOCK_RADIUS_M = 0.5
#: After FINISHED the simulation goes on this long at most, until the boat is at rest: a boat
#: coasts on after its stop command, and "docked" at the end's moment may be a boat still moving
#: (``docked_at_rest``: docked, and at rest within the dock radius too; in wind a stopped boat
#: drifts, so there it is where the wind took it after this long).
COAST_S = 30.0
STARTS = {
    "on_path": (0.0, 0.0),
    "left_1m": (1.0, 0.0),
    "right_1m": (-1.0, 0.0),
    "turned_left_5deg": (0.0, math.radians(5.0)),
    "turned_right_5deg": (0.0, math.radians(-5.0)),
}

#: The load average when the benchmark started (its results record it beside the end's).
LOAD_AT_START = load_average()


def water(wind_mps: float, seed: int) -> Water:
    """Wind ``wind_mps`` towards −y ± up to 30° (drawn from ``seed``; seed 0: exactly −y), 20 %
    gusts, waves of 0.25 m × wind/3 m/s travelling with the wind."""
    rng = np.random.default_rng(seed)
    direction = -math.pi / 2 + (0.0 if seed == 0 else float(rng.uniform(-1.0, 1.0)) * math.pi / 6)
    if wind_mps <= 0.0:
        return Water.calm()
    return Water(
        wind_mps=(wind_mps * math.cos(direction), wind_mps * math.sin(direction)),
        gust_sigma=0.2, gust_tau_s=3.0, wave_height_m=0.25 * wind_mps / 3.0,
        wave_period_s=2.0, wave_direction_rad=direction,
    )  # fmt: skip


def mismatched_physics(seed: int) -> BoatPhysics:
    """The simulated boat with its masses × 2, every drag × 0.5 and a 1 s thrust lag."""
    return replace(BoatPhysics(seed=seed).scaled(mass=2.0, drag=0.5), thrust_lag_s=1.0)


class TwistOnly:
    """A navigator whose commands reach the boat as a twist only (no thrusts)."""

    def __init__(self, nav: NavigatorLike) -> None:
        self._nav = nav

    def __getattr__(self, name: str) -> Any:
        return getattr(self._nav, name)

    def step(self, frame: Any, operator_twist: Any = None) -> Any:
        st = self._nav.step(frame, operator_twist)
        twist = st.command.twist_robot
        return SimpleNamespace(**{**vars(st), "command": SimpleNamespace(twist_robot=twist)})


def boat_navigator(**boat: Any) -> Any:
    """A factory of default navigators whose ``arbiter.boat`` has the fields ``boat``."""

    def make(camera: Any, variant: Any, robot: Any) -> NavigatorLike:
        from snapnav.core.navigator import Navigator, NavigatorConfig

        cfg = NavigatorConfig(variant=variant, robot=robot)
        changed = replace(cfg.arbiter.boat, **boat)
        return Navigator(camera, replace(cfg, arbiter=replace(cfg.arbiter, boat=changed)))

    return make


def twist_only_navigator(
    response_s: float | None,
    measure: bool = False,
    twist_output: str = "thrust",
    drift_start: str = "steady",
    yaw_gain: str = "model",
) -> Any:
    """A factory of twist-only navigators, with ``arbiter.boat.response_s`` (None: default),
    ``measure_response``, ``twist_output``, ``drift_start`` and ``yaw_gain``."""
    response = {} if response_s is None else {"response_s": response_s}
    navigator = boat_navigator(measure_response=measure, twist_output=twist_output,
                               drift_start=drift_start, yaw_gain=yaw_gain,
                               **response)  # fmt: skip

    def make(camera: Any, variant: Any, robot: Any) -> NavigatorLike:
        return TwistOnly(navigator(camera, variant, robot))

    return make


def no_taught_depth_navigator(camera: Any, variant: Any, robot: Any) -> NavigatorLike:
    """The default navigator without the triangulated snapshot depth (the boat's default)."""
    from snapnav.core.navigator import Navigator, NavigatorConfig
    from snapnav.core.taught_depth import TaughtDepthConfig

    return Navigator(
        camera,
        NavigatorConfig(variant=variant, robot=robot, taught_depth=TaughtDepthConfig(boat=False)),
    )


def mismatched_run(
    sc_w: Any, taught: Any, response_s: float | None, start: str = "on_path",
    measure: bool = False, drift_start: str = "steady", yaw_gain: str = "model",
) -> dict[str, Any]:  # fmt: skip
    """A dense run of the mismatched boat commanded through the twist only."""
    sim = Simulation(sc_w, seed=0)
    try:
        sim.dynamics = BoatPlant(mismatched_physics(0), sc_w.water)
        label = (f"dense calm {start} mismatched twist-only response_s {response_s or 'default'}"
                 + (" measure_response" if measure else ""))  # fmt: skip
        s = run_one(sim, taught, "dense", STARTS[start], label,
                    twist_only_navigator(response_s, measure, drift_start=drift_start,
                                         yaw_gain=yaw_gain))  # fmt: skip
    finally:
        sim.close()
    names = {"wind_mps": 0.0, "seed": 0, "variant": "dense", "start": start,
             "boat": "mismatched_twist_only" + ("_measured" if measure else ""),
             "response_s": response_s}  # fmt: skip
    return {**s, "start_pose": s.get("start"), **names}


def twist_only_runs(
    sim: Simulation, taught: Any, wind: float, starts: dict[str, tuple[float, float]]
) -> list[dict[str, Any]]:
    """Dense runs of the simulated boat commanded through the twist only (its own steady-state
    inverse turns ``twist_robot`` into thrusts), with the default ``twist_output = "thrust"``
    and, for comparison, ``"setpoint"``."""
    rows = []
    for output in ("thrust", "setpoint"):
        for name, st in starts.items():
            label = f"dense wind {wind:g} {name} twist-only twist_output {output}"
            s = run_one(sim, taught, "dense", st, label, twist_only_navigator(None, False, output))
            names = {"wind_mps": wind, "seed": 0, "variant": "dense", "start": name,
                     "boat": f"twist_only_{output}", "response_s": None}  # fmt: skip
            rows.append({**s, "start_pose": s.get("start"), **names})
    return rows


def _key(run: dict[str, Any]) -> tuple[Any, ...]:
    return tuple(run.get(k) for k in ("wind_mps", "seed", "variant", "start", "boat", "response_s"))


def merged(old: dict[str, Any], new: dict[str, Any]) -> dict[str, Any]:
    """``new`` with the runs of ``old`` it did not repeat; both invocations are recorded."""
    seen = {_key(r) for r in new["runs"]}
    kept = [r for r in old.get("runs", []) if _key(r) not in seen]
    parts = old.get("invocations", [{k: old.get(k) for k in ("commit", "command", "wall_s")}])
    mine = {k: new.get(k) for k in ("commit", "command", "wall_s")}
    return {**new, "runs": kept + new["runs"], "invocations": [*parts, mine]}


def summary(r: RepeatResult | dict[str, Any], wall_s: float) -> dict[str, Any]:
    if isinstance(r, dict):
        return {**r, "wall_s": wall_s, "docked": False}
    s = r.summary()
    s["wall_s"] = wall_s
    s["docked"] = bool(
        s["final_state"] == "FINISHED" and s["final_position_error_m"] <= DOCK_RADIUS_M
    )
    rest = s.get("rest")
    s["docked_at_rest"] = bool(
        s["docked"] and rest is not None and rest["rest_position_error_m"] <= DOCK_RADIUS_M
    )
    return s


def short(s: dict[str, Any]) -> str:
    if "error" in s:
        return f"ERROR {s['error']}"
    return (
        f"{'DOCKED' if s['docked'] else 'not docked'} ({s['final_state'].lower()}), lateral RMS "
        f"{100 * s['lateral_rms_m']:.1f} cm, max {100 * s['lateral_max_m']:.1f} cm, final "
        f"{100 * s['final_position_error_m']:.1f} cm, progress {100 * s['progress_fraction']:.0f} "
        f"%, {s['duration_s']:.0f} s sim, {s['wall_s']:.0f} s wall{at_rest(s)}"
    )


def at_rest(s: dict[str, Any]) -> str:
    """Where the boat came to rest after FINISHED (``repeat(coast_s=…)``), for the log line."""
    rest = s.get("rest")
    if rest is None:
        return ""
    still = "at rest" if rest["at_rest"] else f"still moving after {rest['coast_s']:.0f} s"
    return (
        f"; ended at {rest['finish_speed_mps']:.2f} m/s, coasted {100 * rest['coast_m']:.0f} cm, "
        f"{100 * rest['rest_position_error_m']:.0f} cm from the dock {still}"
    )


def run_one(sim: Simulation, taught: Any, variant: str, start: tuple[float, float], label: str,
            factory: Any = default_navigator) -> dict[str, Any]:  # fmt: skip
    sc = sim.scenario
    t0 = time.perf_counter()
    try:
        r: RepeatResult | dict[str, Any] = repeat(
            sim, taught.paths[variant], taught.path_poses(), variant,  # type: ignore[arg-type]
            repeat_start(sc, *start), time_limit(sc, taught.duration_s), factory=factory,
            label=label, coast_s=COAST_S,
        )  # fmt: skip
    except Exception as exc:  # the benchmark reports failures instead of stopping
        r = {"label": label, "error": repr(exc), "trace": traceback.format_exc()}
    s = summary(r, time.perf_counter() - t0)
    log(f"  {label}: {short(s)}")
    return s


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--winds", type=float, nargs="+", default=[0.0, 1.5, 3.0, 4.5])
    ap.add_argument("--quick", action="store_true", help="on-path starts only")
    ap.add_argument("--all-starts", type=float, nargs="*", default=[3.0],
                    help="winds at which dense runs from every start")  # fmt: skip
    ap.add_argument("--append", action="store_true", help="keep earlier runs in --out")
    ap.add_argument("--seeds", type=int, default=1, help="gust seeds / wind directions (on path)")
    ap.add_argument("--no-sparse", action="store_true")
    ap.add_argument("--mismatch", action="store_true", help="also the mismatched twist-only boat")
    ap.add_argument(
        "--mismatch-starts",
        action="store_true",
        help="with --mismatch: the mismatched boat from every start, also measuring its response",
    )
    ap.add_argument(
        "--twist-only",
        action="store_true",
        help="also the boat commanded through the twist only (twist_output thrust and setpoint)",
    )
    ap.add_argument("--half", action="store_true", help="320×240 instead of 640×480")
    ap.add_argument(
        "--no-taught-depth",
        action="store_true",
        help="without the triangulated snapshot depth (TaughtDepthConfig(boat=False))",
    )
    ap.add_argument(
        "--compass",
        action="store_true",
        help="the boat has a compass on both runs (σ 1° a frame, bias σ 1° a run), fused",
    )
    ap.add_argument(
        "--compass-sigma-deg",
        type=float,
        default=None,
        help="with --compass: its noise σ a frame in degrees (default 1; 0: exact)",
    )
    ap.add_argument(
        "--compass-bias-deg",
        type=float,
        default=None,
        help="with --compass: its bias σ a run in degrees (default 1; 0: none)",
    )
    ap.add_argument(
        "--drift-start",
        choices=("steady", "uncertain"),
        default="steady",
        help="BoatControlConfig.drift_start (with a compass: how the drift observer starts)",
    )
    ap.add_argument(
        "--yaw-gain",
        choices=("model", "measured"),
        default="model",
        help="BoatControlConfig.yaw_gain (measured: the yaw command divided by the gain measured)",
    )
    ap.add_argument(
        "--measure-response",
        action="store_true",
        help="BoatControlConfig.measure_response on for the simulated boat's runs (the default)",
    )
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args(argv)
    started = time.perf_counter()
    sc = make_scenario("harbor")
    if args.half:
        sc = sc.with_(camera=half_resolution(sc.camera))
    if args.compass:
        compass = Compass(enabled=True)
        if args.compass_sigma_deg is not None:
            compass = replace(compass, sigma_rad=math.radians(args.compass_sigma_deg))
        if args.compass_bias_deg is not None:
            compass = replace(compass, bias_sigma_rad=math.radians(args.compass_bias_deg))
        sc = sc.with_(sensor=replace(sc.sensor, compass=compass))
    results: dict[str, Any] = {
        "benchmark": "harbor",
        "commit": git_commit(),
        "machine": {"cpus": os.cpu_count(), "python": sys.version.split()[0],
                    "platform": platform.platform(), "gl_backend": render.BACKEND},
        "command": " ".join(["python bench/harbor.py", *(sys.argv[1:] if argv is None else argv)]),
        "resolution": [sc.camera.width, sc.camera.height],
        "compass": sc.sensor.compass.enabled,
        "compass_sigma_deg": math.degrees(sc.sensor.compass.sigma_rad),
        "compass_bias_deg": math.degrees(sc.sensor.compass.bias_sigma_rad),
        "dock_radius_m": DOCK_RADIUS_M,
        "water": "wind towards -y ± U(30°) per seed (seed 0: -y), gusts σ 0.2 τ 3 s, waves "
                 "0.25 m × wind/3 m/s, period 2 s",
        "runs": [],
    }  # fmt: skip
    with Simulation(sc) as sim:
        t0 = time.perf_counter()
        taught = teach(sim, ["dense", "sparse"])
        results["teach"] = {"duration_s": taught.duration_s, "wall_s": time.perf_counter() - t0,
                            "nodes": {v: len(p) for v, p in taught.paths.items()}}  # fmt: skip
    log(f"taught: {results['teach']}")
    factory = no_taught_depth_navigator if args.no_taught_depth else default_navigator
    if args.drift_start != "steady" or args.yaw_gain != "model" or args.measure_response:
        measured = {"measure_response": True} if args.measure_response else {}
        factory = boat_navigator(drift_start=args.drift_start, yaw_gain=args.yaw_gain,
                                 **measured)  # fmt: skip
    results["measure_response"] = args.measure_response or BoatControlConfig().measure_response
    results["drift_start"] = args.drift_start
    results["yaw_gain"] = args.yaw_gain
    for wind in args.winds:
        every = not args.quick and wind in args.all_starts
        starts = STARTS if every else {"on_path": STARTS["on_path"]}
        for seed in range(args.seeds):
            sc_w = sc.with_(water=water(wind, seed))
            with Simulation(sc_w, seed=seed) as sim:
                plan = [("dense", name, st) for name, st in starts.items() if seed == 0 or
                        name == "on_path"]  # fmt: skip
                if not args.no_sparse:
                    plan.append(("sparse", "on_path", STARTS["on_path"]))
                for variant, name, st in plan:
                    label = f"{variant} wind {wind:g} seed {seed} {name}"
                    s = run_one(sim, taught, variant, st, label, factory)
                    names = {"wind_mps": wind, "seed": seed, "variant": variant, "start": name}
                    results["runs"].append({**s, "start_pose": s.get("start"), **names})
            if args.twist_only and seed == 0:
                with Simulation(sc_w, seed=seed) as sim:
                    results["runs"].extend(twist_only_runs(sim, taught, wind, starts))
            if args.mismatch and seed == 0 and wind == 0.0:
                for response in (None, 2.0):
                    results["runs"].append(
                        mismatched_run(
                            sc_w,
                            taught,
                            response,
                            drift_start=args.drift_start,
                            yaw_gain=args.yaw_gain,
                        )
                    )
                for name in STARTS if args.mismatch_starts else ():
                    if name != "on_path":
                        results["runs"].append(
                            mismatched_run(
                                sc_w,
                                taught,
                                None,
                                name,
                                drift_start=args.drift_start,
                                yaw_gain=args.yaw_gain,
                            )
                        )
                    results["runs"].append(
                        mismatched_run(
                            sc_w, taught, None, name, True, args.drift_start, args.yaw_gain
                        )
                    )
    results["wall_s"] = time.perf_counter() - started
    if args.append and args.out.exists():
        results = merged(json.loads(args.out.read_text()), results)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    results["provenance"] = provenance(LOAD_AT_START)
    args.out.write_text(json.dumps(jsonable(results), indent=2) + "\n", encoding="utf-8")
    log(f"wrote {args.out} ({results['wall_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
