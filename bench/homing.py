"""Benchmark of visual homing: describe + home per 640×480 frame, and the pre-filter study.

Speed. Photographs from scikit-image (astronaut, camera, coffee, chelsea, rocket) are resized
to 640×480 and used as snapshots; each gets a sequence of current frames made by warping it with
known small homographies (a few degrees of rotation, 5–25 px of shift, a little perspective).
The snapshot's View is computed once, as in repeat mode; the timed work per frame is one
``describe`` of the current frame and one ``home`` against the snapshot. Reported per
configuration (BRISK defaults, ORB): median and 95th percentile in ms, and Hz = 1000 / median.

Pre-filter study. The same pipeline with ``prefilter`` = none, homography and fundamental on
(a) synthetic 3-D scenes (points 1.5–8 m away, camera offsets up to 0.3 m and 20°, 30 % planted
outliers, 0.5 px noise), where the twist error against the outlier-free IBVS twist, the inlier
precision and recall, failures and time are measured; and (b) the photograph pairs above
(planar, ground truth known), where the share of inliers within 3 px of the true homography is
measured. A third study localizes along a synthetic corridor for several RANSAC thresholds.

    .venv/bin/python bench/homing.py                 # writes bench/results/homing.json
    .venv/bin/python bench/homing.py --frames 20 --no-study      # speed only, quicker
    .venv/bin/python bench/homing.py --profile       # also print a cProfile of the BRISK loop

This is a benchmark, never a test: it asserts nothing and only reports what it measured.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import math
import os
import platform
import pstats
import sys
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray
from skimage import color, data

from snapnav import CameraModel
from snapnav.core.camera import forward_looking_pose
from snapnav.core.features import FeatureConfig
from snapnav.core.homing import HomingConfig, VisualHoming, ibvs_twist

PHOTOS = ("astronaut", "camera", "coffee", "chelsea", "rocket")
W, H = 640, 480
RESULTS = Path(__file__).resolve().parent / "results" / "homing.json"

FloatArray = NDArray[np.float64]


def _camera() -> CameraModel:
    return CameraModel(fx=525.0, fy=525.0, cx=319.5, cy=239.5, width=W, height=H,
                       T_robot_camera=forward_looking_pose((0.2, 0.0, 0.3)))  # fmt: skip


def _photo(name: str) -> NDArray[np.uint8]:
    img = getattr(data, name)()
    if img.ndim == 3:
        img = (color.rgb2gray(img[..., :3]) * 255).astype(np.uint8)
    return np.asarray(cv2.resize(img, (W, H), interpolation=cv2.INTER_AREA), np.uint8)


def _homography(rng: np.random.Generator) -> FloatArray:
    """A small random homography about the image centre: rotation, scale, shift, perspective."""
    a = math.radians(rng.uniform(-4, 4))
    s = rng.uniform(0.95, 1.05)
    tx, ty = rng.uniform(-25, 25), rng.uniform(-15, 15)
    C = np.array([[1, 0, W / 2], [0, 1, H / 2], [0, 0, 1.0]])
    A = np.array([[s * math.cos(a), -s * math.sin(a), tx], [s * math.sin(a), s * math.cos(a), ty],
                  [rng.uniform(-4e-5, 4e-5), rng.uniform(-4e-5, 4e-5), 1.0]])  # fmt: skip
    return np.asarray(C @ A @ np.linalg.inv(C), dtype=np.float64)


def _pairs(frames: int, seed: int) -> list[tuple[NDArray[np.uint8], NDArray[np.uint8], FloatArray]]:
    """(snapshot, current, H) with current = snapshot warped by H (H maps snapshot → current)."""
    rng = np.random.default_rng(seed)
    out = []
    for name in PHOTOS:
        snap = _photo(name)
        for _ in range(frames):
            Hm = _homography(rng)
            cur = cv2.warpPerspective(snap, Hm, (W, H), borderMode=cv2.BORDER_REFLECT)
            out.append((snap, np.asarray(cur, np.uint8), Hm))
    return out


def _stats(ms: list[float]) -> dict[str, float]:
    a = np.asarray(ms)
    med = float(np.median(a))
    return {"median_ms": round(med, 2), "p95_ms": round(float(np.percentile(a, 95)), 2),
            "mean_ms": round(float(a.mean()), 2), "hz": round(1000.0 / med, 1)}  # fmt: skip


def bench_speed(config: HomingConfig, frames: int, seed: int, warmup: int = 3) -> dict[str, Any]:
    """Time describe + home per frame for one configuration."""
    cam = _camera()
    homing = VisualHoming(cam, config)
    pairs = _pairs(frames, seed)
    snapshots: dict[int, Any] = {}
    total, t_describe, t_home = [], [], []
    n_feat, n_match, n_inl, ok = [], [], [], 0
    for i, (snap, cur, _) in enumerate(pairs):
        key = id(snap)
        if key not in snapshots:
            snapshots.clear()
            snapshots[key] = homing.describe(snap)  # once per snapshot, not timed
            for _ in range(warmup):
                homing.home(homing.describe(cur), snapshots[key])
        target = snapshots[key]
        t0 = time.perf_counter()
        view = homing.describe(cur)
        t1 = time.perf_counter()
        result = homing.home(view, target)
        t2 = time.perf_counter()
        del i
        total.append((t2 - t0) * 1e3)
        t_describe.append((t1 - t0) * 1e3)
        t_home.append((t2 - t1) * 1e3)
        n_feat.append(view.n)
        n_match.append(result.n_matches)
        n_inl.append(result.n_inliers)
        ok += int(result.ok)
    return {
        "frames": len(total),
        "describe_plus_home": _stats(total),
        "describe": _stats(t_describe),
        "home": _stats(t_home),
        "features_median": float(np.median(n_feat)),
        "matches_median": float(np.median(n_match)),
        "inliers_median": float(np.median(n_inl)),
        "success_rate": round(ok / len(total), 3),
    }


def profile_brisk(frames: int, seed: int) -> str:
    """cProfile of the BRISK describe + home loop: the 15 functions with the most own time."""
    homing = VisualHoming(_camera())
    pairs = _pairs(frames, seed)
    target = homing.describe(pairs[0][0])
    prof = cProfile.Profile()
    prof.enable()
    for snap, cur, _ in pairs[:frames]:
        del snap
        homing.home(homing.describe(cur), target)
    prof.disable()
    import io

    buf = io.StringIO()
    pstats.Stats(prof, stream=buf).sort_stats("tottime").print_stats(15)
    return buf.getvalue()


# -- pre-filter study --------------------------------------------------------------------------


def _rot(v: FloatArray) -> FloatArray:
    R, _ = cv2.Rodrigues(np.asarray(v, float).reshape(3, 1))
    return np.asarray(R, dtype=np.float64)


def _synthetic_case(cam: CameraModel, rng: np.random.Generator, n: int = 200,
                    outliers: float = 0.3) -> dict[str, Any]:  # fmt: skip
    """Matches between a snapshot at the origin and a current camera offset by ≤ 0.3 m, ≤ 20°."""
    P = rng.uniform([-4.0, -2.0, 1.5], [4.0, 2.0, 8.0], (n * 2, 3))
    t = rng.normal(size=3)
    t *= rng.uniform(0, 0.3) / np.linalg.norm(t)
    yaw = math.radians(rng.uniform(-20, 20))
    R = _rot(np.array([rng.normal(0, 0.02), yaw, rng.normal(0, 0.02)]))
    p_star = cam.project(P)
    Pc = (P - t) @ R
    p = cam.project(Pc)
    keep = cam.in_image(p) & cam.in_image(p_star) & (Pc[:, 2] > 0.3)
    idx = np.flatnonzero(keep)[:n]
    p, p_star, Z = p[idx], p_star[idx], Pc[idx, 2]
    p = p + rng.normal(0, 0.5, p.shape)
    m = idx.size
    bad = np.zeros(m, bool)
    bad[rng.choice(m, round(outliers * m), replace=False)] = True
    p_star = p_star.copy()
    p_star[bad] = rng.uniform([0, 0], [W - 1, H - 1], (int(bad.sum()), 2))
    return {"p": p, "p_star": p_star, "Z": Z, "outlier": bad}


def study_synthetic(trials: int, seed: int) -> dict[str, Any]:
    cam = _camera()
    rng = np.random.default_rng(seed)
    cases = [_synthetic_case(cam, rng) for _ in range(trials)]
    out: dict[str, Any] = {}
    for prefilter in ("none", "homography", "fundamental"):
        homing = VisualHoming(cam, HomingConfig(prefilter=prefilter))
        errs, prec, rec, times, fails = [], [], [], [], 0
        for c in cases:
            good = ~c["outlier"]
            clean = ibvs_twist(cam, c["p"][good], c["p_star"][good], c["Z"][good])
            t0 = time.perf_counter()
            r = homing.home_matches(c["p"], c["p_star"], c["Z"], np.ones(len(c["Z"]), bool))
            times.append((time.perf_counter() - t0) * 1e3)
            if not r.ok:
                fails += 1
                continue
            errs.append(float(np.linalg.norm(r.twist_camera - clean) / np.linalg.norm(clean)))
            # which matches were kept: find them by their current pixel
            kept = np.isin(c["p"][:, 0], r.current_uv[:, 0])
            prec.append(float((kept & good).sum() / max(kept.sum(), 1)))
            rec.append(float((kept & good).sum() / good.sum()))
        out[prefilter] = {
            "failures": fails,
            "twist_rel_error_median": round(float(np.median(errs)), 4) if errs else None,
            "twist_rel_error_p95": round(float(np.percentile(errs, 95)), 4) if errs else None,
            "inlier_precision_median": round(float(np.median(prec)), 4) if prec else None,
            "inlier_recall_median": round(float(np.median(rec)), 4) if rec else None,
            "home_ms_median": round(float(np.median(times)), 2),
        }
    return {"trials": trials, "outlier_share": 0.3, "results": out}


def study_photos(frames: int, seed: int) -> dict[str, Any]:
    cam = _camera()
    pairs = _pairs(frames, seed + 1)
    out: dict[str, Any] = {}
    for prefilter in ("none", "homography", "fundamental"):
        homing = VisualHoming(cam, HomingConfig(prefilter=prefilter))
        within, times, fails, inliers = [], [], 0, []
        snap_views: dict[int, Any] = {}
        for snap, cur, Hm in pairs:
            if id(snap) not in snap_views:
                snap_views.clear()
                snap_views[id(snap)] = homing.describe(snap)
            view = homing.describe(cur)
            t0 = time.perf_counter()
            r = homing.home(view, snap_views[id(snap)])
            times.append((time.perf_counter() - t0) * 1e3)
            if not r.ok:
                fails += 1
                continue
            # H maps snapshot → current, so snapshot pixels p* map onto current pixels p
            mapped = cv2.perspectiveTransform(r.target_uv.reshape(-1, 1, 2), Hm).reshape(-1, 2)
            err = np.linalg.norm(mapped - r.current_uv, axis=1)
            within.append(float(np.mean(err < 3.0)))
            inliers.append(r.n_inliers)
        out[prefilter] = {
            "failures": fails,
            "inliers_within_3px_median": round(float(np.median(within)), 4),
            "inliers_within_3px_min": round(float(np.min(within)), 4),
            "inliers_median": float(np.median(inliers)),
            "home_ms_median": round(float(np.median(times)), 2),
        }
    return {"pairs": len(pairs), "results": out}


def study_threshold(seed: int) -> dict[str, Any]:
    """Localization along a 30 m corridor of 3-D points (``tests/synthetic_world.py``, 85 % of
    keypoints on the fallback depth) for several RANSAC thresholds: for 12 queries offset by
    ≤ 0.1 m sideways and ≤ 0.05 rad, how far (in 10 cm nodes) the magnitude minimum lies from
    the true node."""
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
    from synthetic_world import PointWorld

    world = PointWorld(length_m=32.0, half_width_m=1.0, points_per_m2=12.0, noise_px=0.2, seed=3)
    nodes = {i: world.view(-2.0 + 0.1 * i, 0.0, 0.0) for i in range(300)}
    rng = np.random.default_rng(seed)
    queries = []
    for node in rng.choice(np.arange(50, 250), 12, replace=False):
        y, th = rng.uniform(-0.1, 0.1), rng.uniform(-0.05, 0.05)
        queries.append((int(node), world.view(-2.0 + 0.1 * node + 0.03, y, th)))
    out: dict[str, Any] = {}
    for px, rel in ((4.0, 0.2), (10.0, 0.3), (20.0, 0.3), (30.0, 0.3), (40.0, 0.3)):
        cfg = HomingConfig(ransac_threshold_px=px, ransac_threshold_rel=rel)
        homing = VisualHoming(world.camera, cfg)
        errors = []
        for node, q in queries:
            mags = [homing.home(q, nodes[i]).magnitude for i in range(node - 40, node + 40)]
            errors.append(abs(int(np.argmin(mags)) - 40))
        out[f"{px:g}px_{rel:g}rel"] = {"max_node_error": max(errors), "sum_node_error": sum(errors)}
    return {"queries": len(queries), "results": out}


def _machine() -> dict[str, Any]:
    load = os.getloadavg() if hasattr(os, "getloadavg") else (math.nan,) * 3
    return {
        "python": sys.version.split()[0], "platform": platform.platform(),
        "cpu_count": os.cpu_count(), "opencv": cv2.__version__, "numpy": np.__version__,
        "opencv_threads": cv2.getNumThreads(), "load_average_1_5_15": [round(x, 2) for x in load],
    }  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--frames", type=int, default=40, help="current frames per photograph")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--trials", type=int, default=100, help="synthetic scenes in the study")
    ap.add_argument("--no-study", action="store_true", help="skip the pre-filter study")
    ap.add_argument("--profile", action="store_true", help="print a cProfile of the BRISK loop")
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args()

    report: dict[str, Any] = {"machine_before": _machine(), "frame_size": [W, H],
                              "photos": list(PHOTOS)}  # fmt: skip
    configs = {
        "brisk_defaults": HomingConfig(),
        "orb": HomingConfig(features=FeatureConfig(type="orb")),
    }
    report["speed"] = {}
    for name, cfg in configs.items():
        r = bench_speed(cfg, args.frames, args.seed)
        report["speed"][name] = r
        s = r["describe_plus_home"]
        print(f"{name:15s} describe+home median {s['median_ms']:6.2f} ms  p95 {s['p95_ms']:6.2f}"
              f" ms  {s['hz']:6.1f} Hz   (describe {r['describe']['median_ms']:.2f}, home "
              f"{r['home']['median_ms']:.2f} ms; {r['features_median']:.0f} features, "
              f"{r['inliers_median']:.0f} inliers, success {r['success_rate']:.0%})")  # fmt: skip
    if not args.no_study:
        report["prefilter_synthetic"] = study_synthetic(args.trials, args.seed)
        report["prefilter_photos"] = study_photos(max(4, args.frames // 4), args.seed)
        report["ransac_threshold_corridor"] = study_threshold(args.seed)
        for study in ("prefilter_synthetic", "prefilter_photos", "ransac_threshold_corridor"):
            print(study)
            for k, v in report[study]["results"].items():
                print(f"  {k:12s} {v}")
    if args.profile:
        print(profile_brisk(min(args.frames, 40), args.seed))
    report["machine_after"] = _machine()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
