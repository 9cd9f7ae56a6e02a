"""Can homing see the boat's lateral offset? `harbor`, the boat placed at known offsets.

Teaches the harbor path once in calm water (dense), then, for taught nodes at several
distances along the path, places the boat at known offsets from the node (beside it, turned)
and homes the frame rendered there to the node's snapshot. Per homing configuration it reports
the measured cross-track offset d and heading ψ of the node in the boat's frame against the
simulator's truth, as the median absolute error and the share of wrong-signed lateral
estimates (a wrong sign steers away from the path).

Configurations (``--configs``, all by default):

- ``fallback``: every point without a measured depth at the camera's fallback depth (the
  thesis's constant);
- ``infinity``: such points at infinity (they measure rotation only);
- ``taught_before``: snapshot depths triangulated between taught nodes from the recorded
  commands, the rest at the fallback depth (``TaughtDepthConfig(boat=True)`` before far
  points, the neighbour fill and the command scale);
- ``taught``: the boat's default: triangulated, far points at their lower bound, the rest
  filled from their neighbours, the commands' distances rescaled where the snapshots measured
  depth;
- ``taught_true``: as ``taught`` with the true motion between nodes (what perfect odometry
  would give);
- ``true_depth``: every snapshot keypoint at the simulator's true depth (the upper bound);
- ``compass``: as ``taught``, then the pose solved again with the snapshot's yaw known
  (:func:`~snapnav.core.homing.derotate.pose_with_known_yaw`, the true relative yaw: what a
  compass on both runs would give); ``compass_2deg``: that yaw with 2° of noise (σ, seeded).

``--waves M``: the boat placed in the waves of M m/s of wind (``Water.windy``: 0.25 m, 2 s;
the camera rolls, pitches and heaves), ``--draws`` random wave states per placement;
``--motion``: the homing's unknowns (``HomingConfig.motion``), e.g. ``planar_tilt``.

This is a benchmark, never a test: it asserts nothing and reports what it measured.

    .venv/bin/python bench/boat_observability.py                 # → results/boat_observability.json
    .venv/bin/python bench/boat_observability.py --half --out /tmp/o.json
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from provenance import provenance
from snapnav.core.camera import CameraModel
from snapnav.core.homing.derotate import pose_with_known_yaw
from snapnav.core.homing.pipeline import VisualHoming
from snapnav.core.navigator import Navigator, NavigatorConfig
from snapnav.core.taught_depth import (
    PathOdometry,
    PlanarMotion,
    TaughtDepthConfig,
    command_scale,
    triangulate_view,
)
from snapnav.core.view import View
from snapnav.sim.dynamics import BoatPlant, Water
from snapnav.sim.poses import Pose2D
from snapnav.sim.runner import teach
from snapnav.sim.scenarios import half_resolution, make_scenario
from snapnav.sim.simulation import Simulation

RESULTS = Path(__file__).parent / "results" / "boat_observability.json"
CONFIGS = (
    "fallback", "infinity", "taught_before", "taught", "taught_true", "true_depth", "compass",
    "compass_2deg",
)  # fmt: skip
COMPASS_NOISE_RAD = math.radians(2.0)
#: lateral offsets (m) and turns (rad) of the boat from a taught node (every combination)
LATERAL_M = (-2.0, -1.0, 0.0, 1.0, 2.0)
TURNS_RAD = (-0.17, 0.0, 0.17)


def true_motion(poses: np.ndarray, i: int, j: int, length_m: float) -> PlanarMotion:
    """Node ``j``'s true pose in node ``i``'s frame (the simulator's robot poses)."""
    x0, y0, t0 = poses[i]
    x1, y1, t1 = poses[j]
    c, s = math.cos(t0), math.sin(t0)
    dx, dy = x1 - x0, y1 - y0
    yaw = math.atan2(math.sin(t1 - t0), math.cos(t1 - t0))
    return PlanarMotion(c * dx + s * dy, -s * dx + c * dy, float(yaw), length_m)


def true_depth_view(sim: Simulation, view: View, pose: Pose2D) -> View:
    """``view`` with every keypoint's depth from the simulator's unlimited-range render."""
    sim.place(pose)
    z = sim.renderer.render(sim.T_world_camera()).depth_m
    h, w = z.shape
    u = np.clip(np.round(view.uv[:, 0]).astype(int), 0, w - 1)
    v = np.clip(np.round(view.uv[:, 1]).astype(int), 0, h - 1)
    zt = np.asarray(z[v, u], dtype=np.float64)
    ok = np.isfinite(zt) & (zt > 0)
    return replace(view, depth_m=np.where(ok, zt, view.depth_m), depth_valid=view.depth_valid | ok)


def target_view(
    config: str,
    cam: CameraModel,
    path: Any,
    i: int,
    poses: np.ndarray,
    odometry: PathOdometry,
    scale: float,
    sim: Simulation,
) -> View:
    """Node ``i``'s snapshot with the depths of ``config`` (``scale``: the path's command
    scale, :func:`~snapnav.core.taught_depth.command_scale`)."""
    view: View = path.view(i)
    if config == "true_depth":
        return true_depth_view(sim, view, Pose2D(*poses[i]))
    if config.startswith("compass"):
        config = "taught"
    if not config.startswith("taught"):
        return view
    if config == "taught_before":
        td = TaughtDepthConfig(far_points=False, fill_radius_px=0.0, calibrate_scale=False)
    else:
        td = TaughtDepthConfig().resolved("boat", cam.width)
    scaled = odometry.scaled(scale if td.calibrate_scale else 1.0)
    j = scaled.partner(i, td)
    if j is None:
        return view
    motion = scaled.motion(i, j)
    if config == "taught_true":
        motion = true_motion(poses, i, j, motion.length_m)
    return triangulate_view(cam, view, path.view(j), motion, td).view


def relative(node: tuple[float, float, float], boat: Pose2D) -> tuple[float, float, float]:
    """The node's pose in the boat's frame: forward, left (m), yaw (rad)."""
    c, s = math.cos(boat.yaw), math.sin(boat.yaw)
    dx, dy = node[0] - boat.x, node[1] - boat.y
    yaw = math.atan2(math.sin(node[2] - boat.yaw), math.cos(node[2] - boat.yaw))
    return c * dx + s * dy, -s * dx + c * dy, yaw


def wrong_sign(config: str, rows: list[dict[str, Any]]) -> int:
    """How many of ``rows`` have a lateral estimate of the wrong sign (it steers away)."""
    return sum(int(np.sign(r[config]["y"]) != np.sign(r["true"][1])) for r in rows)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--half", action="store_true", help="320×240 instead of 640×480")
    ap.add_argument("--nodes", type=float, nargs="+", default=[1.5, 4.0, 6.5, 9.0, 11.0],
                    help="distances along the taught path (m) of the probed nodes")  # fmt: skip
    ap.add_argument("--configs", nargs="+", default=list(CONFIGS), choices=CONFIGS)
    ap.add_argument("--lateral", type=float, nargs="+", default=list(LATERAL_M),
                    help="lateral offsets of the boat from the node (m)")  # fmt: skip
    ap.add_argument("--turns", type=float, nargs="+", default=list(TURNS_RAD),
                    help="turns of the boat from the node's heading (rad)")  # fmt: skip
    ap.add_argument("--derotate", choices=("on", "off"), default="off",
                    help="HomingConfig.derotate (default off, as the navigator's)")  # fmt: skip
    ap.add_argument("--motion", choices=("planar", "planar_tilt"), default=None,
                    help="HomingConfig.motion (default: the navigator's)")  # fmt: skip
    ap.add_argument("--waves", type=float, default=0.0,
                    help="place the boat in the waves of this wind (m/s; 0: level)")  # fmt: skip
    ap.add_argument("--draws", type=int, default=1, help="wave states per placement")
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args(argv)
    os.environ.setdefault("MUJOCO_GL", "egl")
    t0 = time.time()
    sc = make_scenario("harbor")
    if args.half:
        sc = replace(sc, camera=half_resolution(sc.camera))
    nav_cfg = NavigatorConfig(variant="dense", robot="boat")
    base = replace(Navigator(sc.camera, nav_cfg).homing.config, derotate=args.derotate)
    if args.motion is not None:
        base = replace(base, motion=args.motion)
    with Simulation(sc) as sim:
        taught = teach(sim, ["dense"])
        path = taught.paths["dense"]
        poses = np.asarray(taught.node_poses["dense"], dtype=np.float64)
        n = len(path)
        odometry = PathOdometry.of(
            [path.stamp(k) for k in range(n)], np.array([path.command(k) for k in range(n)])
        )
        boat_td = TaughtDepthConfig().resolved("boat", sc.camera.width)
        scale = command_scale(sc.camera, odometry, path.view, boat_td)
        true_scale = float(np.hypot(*(poses[-1, :2] - poses[0, :2])) / odometry.arc[-1])
        print(f"command scale {scale:.3f} (true metres per commanded metre, end to end: "
              f"{true_scale:.3f})")  # fmt: skip
        arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(poses[:, :2], axis=0).T))])
        nodes = sorted({int(np.searchsorted(arc, d)) for d in args.nodes if d < arc[-1]})
        homings: dict[str, VisualHoming] = {}
        for c in args.configs:
            far = "infinity" if c == "infinity" else "fallback"
            homings[c] = VisualHoming(sc.camera, replace(base, far_points=far))
        rows: list[dict[str, Any]] = []
        rng = np.random.default_rng(0)  # the compass noise
        if args.waves > 0:  # the taught snapshots are level; the placed boat rolls in waves
            sim.dynamics = BoatPlant(sim.dynamics.physics, Water.windy(args.waves),
                                     sim.dynamics.robot)  # fmt: skip
            sim.dynamics.reseed(0)
        for i in nodes:
            node = tuple(float(v) for v in poses[i])
            targets = {
                c: target_view(c, sc.camera, path, i, poses, odometry, scale, sim)
                for c in args.configs
            }
            placements = ((dy, dth) for dy in args.lateral for dth in args.turns
                          for _ in range(max(args.draws, 1)))  # fmt: skip
            for dy, dth in placements:
                here = Pose2D(*node).offset(lateral_m=dy, heading_rad=dth)
                sim.place(here)  # a new random wave state
                frame = sim.capture(0.0)
                truth = relative(node, here)
                row: dict[str, Any] = {
                    "node": i, "along_m": round(float(arc[i]), 2), "offset_m": dy,
                    "turn_rad": dth, "true": [round(v, 4) for v in truth],
                }  # fmt: skip
                for c in args.configs:
                    h = homings[c]
                    view = h.describe(frame.image, frame.depth)
                    res = h.home(view, targets[c])
                    if res.ok:
                        q = np.asarray(res.twist_robot, dtype=np.float64) / res.gain
                        if c.startswith("compass"):
                            yaw = truth[2] + (
                                COMPASS_NOISE_RAD * rng.normal() if c == "compass_2deg" else 0.0
                            )
                            known = pose_with_known_yaw(
                                sc.camera, res.current_uv, res.target_uv, res.inlier_depth_m,
                                yaw, res.gain,
                            )  # fmt: skip
                            if known is not None:
                                q[[0, 1, 5]] = known
                        row[c] = {"x": float(q[0]), "y": float(q[1]), "yaw": float(q[5]),
                                  "inliers": int(res.n_inliers)}  # fmt: skip
                    else:
                        row[c] = None
                rows.append(row)
                print(f"node {i:4d} ({arc[i]:5.1f} m) offset {dy:+.1f} m {dth:+.2f} rad  "
                      f"true y {truth[1]:+.2f} yaw {truth[2]:+.3f}  " + "  ".join(
                          f"{c} " + ("--" if row[c] is None else
                                     f"y {row[c]['y']:+.2f} yaw {row[c]['yaw']:+.3f}")
                          for c in args.configs), flush=True)  # fmt: skip
    summary: dict[str, Any] = {}
    for c in args.configs:
        ok = [r for r in rows if r[c] is not None]
        off = [r for r in ok if abs(r["true"][1]) > 0.5]
        summary[c] = {
            "homed": f"{len(ok)}/{len(rows)}",
            "lateral_abs_err_median_m": (
                float(np.median([abs(r[c]["y"] - r["true"][1]) for r in ok])) if ok else None),
            "yaw_abs_err_median_deg": float(np.degrees(np.median(
                [abs(r[c]["yaw"] - r["true"][2]) for r in ok]))) if ok else None,
            "lateral_wrong_sign": f"{wrong_sign(c, off)}/{len(off)}",
        }  # fmt: skip
    for c, s in summary.items():
        print(c, s)
    out = {
        "benchmark": "boat_observability",
        **provenance(),
        "resolution": [sc.camera.width, sc.camera.height],
        "motion": base.motion,
        "waves_wind_mps": args.waves,
        "draws": args.draws,
        "nodes": nodes,
        "command_scale": scale,
        "true_scale_end_to_end": true_scale,
        "summary": summary,
        "rows": rows,
        "wall_s": round(time.time() - t0, 1),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
