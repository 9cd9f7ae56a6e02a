"""Heading under another light, on rendered pairs with ground truth.

The cross-season heading protocol (an estimate is an error when its horizontal image shift is
more than 35 px off at 1024 px width: 21.9 px at 640) on frames the simulator renders, so the
truth is exact and the scenes have parallax and depth. Worlds: procedural ground-robot worlds
(corridor, hall, open; seeds 100 and up, none of them in another benchmark), each taught once
(dense, its own light) for the node poses. A pair: the snapshot rendered at a taught node in the
teach light; the current view rendered at that node moved by lateral and forward
U(−0.03, 0.03) m and turned U(−15°, 15°) (the protocol's "same place, another time"), under one
appearance preset (:data:`snapnav.sim.appearance.PRESETS`: exposure, gamma, hunting exposure,
dusk, moving shadows, season) or one of the combinations of presets
(:data:`snapnav.sim.appearance.COMBINATIONS`, ``--combinations``: a season at dusk, a sunny
hour with moving shadows, a hunting exposure in another season; rates per combination and
``combinations`` over them, ``all`` stays the single presets) at a random time. The true
shift is fx·tan(ψ* − ψ), the shift of a distant point at the image centre (the convention of
``HomingResult.shift_px``: a snapshot turned to the left gives a positive shift); a scene point
1 m away adds at most about 16 px of parallax to it, less than the tolerance.
``true_shift_px`` is kept too: the median over the snapshot's pixels with depth of u* − u (u
where the same 3-D point falls in the current view), which the floor's parallax pulls away
from the heading.

``--beside`` (on by default; ``--no-beside``) renders every pair a second time beside the
path: the current view moved by lateral U(−0.3, 0.3) m and forward U(−0.2, 0.2) m and turned
U(−15°, 15°), from generators of its own. There the parallax of the translation moves the vote
and only the twist separates the turn from the sideways step; its rates are ``rates_beside``.

Estimates, with the navigator's default homing for a ground robot: ``vote``
(``HomingResult.shift_px``, the histogram vote of all matches), ``inliers``
(``inlier_shift_px``, a failed homing counts as an error) and ``twist`` (the heading of the
homing's twist, θ of ``HomingResult.pose_error()``, against the true relative yaw; an error
when more than atan(tolerance / fx) off, 2.1° at 640 px with fx 589 px; failed = error), and
``twist_unchecked``, the same with ``heading_prior = "report"`` (the vote does not check a
weak twist; ``HomingConfig.heading_prior``). ``checked``: the share of homings whose twist the
vote made solve again.

    PYTHONPATH=src MUJOCO_GL=egl .venv/bin/python bench/appearance_heading.py
    PYTHONPATH=src MUJOCO_GL=egl .venv/bin/python bench/appearance_heading.py --worlds 2 --nodes 3

Writes ``bench/results/appearance_heading_rendered.json``. A benchmark, never a test.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import zlib
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

sys.path.insert(0, str(Path(__file__).resolve().parent))
from provenance import load_average, provenance
from snapnav.core.camera import CameraModel
from snapnav.core.homing import HomingResult, VisualHoming
from snapnav.core.navigator import Navigator, NavigatorConfig
from snapnav.sim import runner
from snapnav.sim.appearance import COMBINATIONS, PRESETS, appearance_preset
from snapnav.sim.poses import Pose2D, wrap_angle
from snapnav.sim.procedural.scenario import procedural_scenario
from snapnav.sim.procedural.variation import Variation
from snapnav.sim.simulation import Simulation

RESULTS = Path(__file__).resolve().parent / "results" / "appearance_heading_rendered.json"
KINDS = ("corridor", "hall", "open")
LOAD_AT_START = load_average()


def tolerance_px(width: int) -> float:
    """35 px at 1024 px width, scaled to ``width``."""
    return 35.0 * width / 1024.0


def true_shift_px(
    cam: CameraModel, target: Pose2D, current: Pose2D, depth: NDArray[Any], step: int = 8
) -> float:
    """Median of u* − u over the target's pixels with valid depth (every ``step``-th) that the
    current camera sees: u* in the target view, u where the same point projects now."""
    h, w = depth.shape
    vs, us = np.mgrid[step // 2 : h : step, step // 2 : w : step]
    uv = np.stack([us.ravel(), vs.ravel()], axis=1).astype(np.float64)
    z = np.asarray(depth, np.float64)[vs.ravel(), us.ravel()]
    ok = np.isfinite(z) & (z > 0.05)
    uv, z = uv[ok], z[ok]
    p_c = cam.back_project(uv, z)
    p_r = p_c @ cam.A_RC.T + cam.r_RC

    def rot(yaw: float) -> NDArray[np.float64]:
        c, s = math.cos(yaw), math.sin(yaw)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    p_w = p_r @ rot(target.yaw).T + np.array([target.x, target.y, 0.0])
    q_r = (p_w - np.array([current.x, current.y, 0.0])) @ rot(current.yaw)
    q_c = (q_r - cam.r_RC) @ cam.A_RC
    front = q_c[:, 2] > 0.05
    uv_now = cam.project(q_c[front])
    seen = cam.in_image(uv_now)
    if not seen.any():
        return math.nan
    return float(np.median(uv[front][seen, 0] - uv_now[seen, 0]))


def render_pairs(
    kind: str, seed: int, n_nodes: int, rng: np.random.Generator,
    combinations: tuple[str, ...] = COMBINATIONS, beside: bool = False,
) -> tuple[CameraModel, list[dict[str, Any]]]:  # fmt: skip
    """Teach one world, then render ``n_nodes`` snapshot / current pairs under every preset and
    every combination of presets in ``combinations`` (``"set": "spot"``) and, with ``beside``,
    the same again beside the path (``"set": "beside"``). The combinations and the pairs beside
    the path draw their poses from generators of their own (seeded by the world and the light),
    so the presets' pairs on the spot are the same with or without them."""
    sc = procedural_scenario(kind, seed, Variation.fixed())
    pairs: list[dict[str, Any]] = []
    with Simulation(sc) as sim:
        taught = runner.teach(sim, ["dense"])
        poses = taught.node_poses["dense"]
        picks = rng.choice(np.arange(5, len(poses) - 5), n_nodes, replace=False)
        targets = []
        sim.set_appearance(None)
        for k in picks:
            pose = Pose2D(*poses[int(k)])
            sim.place(pose)
            frame = sim.capture(0.0)
            targets.append((int(k), pose, frame))
        lights = [(name, rng, "spot") for name in PRESETS if name != "same"]
        lights += [(name, _own_rng(sc.name, name), "spot") for name in combinations]
        if beside:
            lights += [
                (name, _own_rng(sc.name, "beside:" + name), "beside")
                for name in (*PRESETS, *combinations)
            ]
        for light, gen, where in lights:
            sim.set_appearance(appearance_preset(light))
            side, ahead = (0.3, 0.2) if where == "beside" else (0.03, 0.03)
            for k, pose, target in targets:
                turn = math.radians(float(gen.uniform(-15, 15)))
                now = pose.offset(
                    lateral_m=float(gen.uniform(-side, side)),
                    forward_m=float(gen.uniform(-ahead, ahead)),
                    heading_rad=turn,
                )
                sim.place(now)
                frame = sim.capture(float(gen.uniform(0.0, 10.0)))
                pairs.append(
                    {
                        "world": sc.name,
                        "node": k,
                        "light": light,
                        "set": where,
                        "target": target,
                        "current": frame,
                        "pixels_shift_px": true_shift_px(sc.camera, pose, now, target.depth),
                        "true_yaw_deg": math.degrees(wrap_angle(pose.yaw - now.yaw)),
                    }
                )
        sim.set_appearance(None)
    return sc.camera, pairs


def _own_rng(world: str, light: str) -> np.random.Generator:
    """A generator for one world and one combination of presets (stable across runs)."""
    return np.random.default_rng(zlib.crc32(f"{world}:{light}".encode()))


def evaluate(cam: CameraModel, pairs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Home every pair with the navigator's default homing, and with the vote's check off
    (``heading_prior = "report"``) for comparison; one row per pair."""
    nav = Navigator(cam, NavigatorConfig(variant="dense"))
    homing = nav.homing
    unchecked = VisualHoming(cam, replace(homing.config, heading_prior="report"))
    tol = tolerance_px(cam.width)
    yaw_tol = math.degrees(math.atan(tol / cam.fx))

    def yaw_error(r: HomingResult, true_deg: float) -> bool:
        yaw = math.degrees(r.pose_error()[2]) if r.ok else math.nan
        return not (abs(yaw - true_deg) <= yaw_tol)

    rows = []
    for p in pairs:
        t, c = p["target"], p["current"]
        tv = homing.describe(t.image, t.depth)
        cv = homing.describe(c.image, c.depth)
        r = homing.home(current=cv, target=tv)
        r0 = unchecked.home(current=cv, target=tv)
        true = cam.fx * math.tan(math.radians(p["true_yaw_deg"]))
        yaw = math.degrees(r.pose_error()[2]) if r.ok else math.nan

        def err(v: float, ok: bool = True, true: float = true) -> bool:
            return not ok or not math.isfinite(v) or abs(v - true) > tol

        rows.append({"world": p["world"], "node": p["node"], "light": p["light"],
                     "set": p.get("set", "spot"),
                     "true_shift_px": true, "pixels_shift_px": p["pixels_shift_px"],
                     "true_yaw_deg": p["true_yaw_deg"],
                     "vote_px": r.shift_px, "inliers_px": r.inlier_shift_px,
                     "twist_yaw_deg": yaw, "ok": r.ok, "n_inliers": r.n_inliers,
                     "checked": r.heading_checked,
                     "vote_error": err(r.shift_px), "inliers_error": err(r.inlier_shift_px, r.ok),
                     "twist_error": yaw_error(r, p["true_yaw_deg"]),
                     "twist_unchecked_error": yaw_error(r0, p["true_yaw_deg"])})  # fmt: skip
    return rows


def rates(rows: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    lights = {r["light"] for r in rows}
    presets = [k for k in PRESETS if k in lights]
    singles = [k for k in presets if k != "same"]
    combos = sorted(lights - set(presets))
    groups = {k: [k] for k in presets} | {"all": singles}
    groups |= {k: [k] for k in combos} | ({"combinations": combos} if combos else {})
    for light, members in groups.items():
        sel = [r for r in rows if r["light"] in members]
        if sel:
            out[light] = {"n": len(sel)} | {
                est: float(np.mean([r[f"{est}_error"] for r in sel]))
                for est in ("vote", "inliers", "twist", "twist_unchecked")
            }
            out[light]["checked"] = float(np.mean([r["checked"] for r in sel]))
            out[light]["median_inliers"] = float(np.median([r["n_inliers"] for r in sel]))
    return out


def _print_rates(title: str, table: dict[str, Any]) -> None:
    print(title)
    for light, r in table.items():
        print(f"{light:>14}: n {r['n']:3d}  vote {100 * r['vote']:5.1f} %  inliers "
              f"{100 * r['inliers']:5.1f} %  twist {100 * r['twist']:5.1f} % (unchecked "
              f"{100 * r['twist_unchecked']:5.1f} %, checked {100 * r['checked']:4.1f} %)  "
              f"median inliers {r['median_inliers']:.0f}")  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--worlds", type=int, default=12, help="procedural worlds (kinds in turn)")
    ap.add_argument("--nodes", type=int, default=12, help="snapshots per world")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--combinations", default=",".join(COMBINATIONS),
                    help="presets joined by '+' to measure too ('' for none)")  # fmt: skip
    ap.add_argument("--beside", action=argparse.BooleanOptionalAction, default=True,
                    help="also pairs 0.3 m beside the path (rates_beside)")  # fmt: skip
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    combinations = tuple(c for c in args.combinations.split(",") if c)
    for c in combinations:
        appearance_preset(c)  # an unknown name fails before anything is rendered
    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = []
    cam = None
    for w in range(args.worlds):
        kind, seed = KINDS[w % len(KINDS)], 100 + w // len(KINDS)
        cam, pairs = render_pairs(kind, seed, args.nodes, rng, combinations, args.beside)
        rows += evaluate(cam, pairs)
        print(f"  proc:{kind}:{seed}: {len(pairs)} pairs ({time.perf_counter() - t0:.0f} s)",
              flush=True)  # fmt: skip
    assert cam is not None
    out = {
        "benchmark": "appearance_heading",
        "tolerance_px": tolerance_px(cam.width),
        "size": [cam.width, cam.height],
        "pairs": len(rows),
        "rates": rates([r for r in rows if r["set"] == "spot"]),
        "rates_beside": rates([r for r in rows if r["set"] == "beside"]),
        "rows": rows,
        "wall_s": time.perf_counter() - t0,
        "provenance": provenance(LOAD_AT_START),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1, default=float) + "\n", encoding="utf-8")
    _print_rates("on the spot (±3 cm):", out["rates"])
    if args.beside:
        _print_rates("beside the path (±0.3 m):", out["rates_beside"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
