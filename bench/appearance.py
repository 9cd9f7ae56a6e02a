"""Appearance change: heading, localization and closed loop under another light or season.

Three parts, each a list of detector configurations ``TYPE[+clahe]`` (``--features``):

``heading`` — real photographs (scikit-image's and, if installed, OpenCV's samples; no synthetic
test pattern), each cut to a 960 × 480 strip. The snapshot is the 640 × 480 window at x = 160;
the current view the window shifted by s ~ U(−150, 150) px, re-photographed with a small
homography (corners ±2 %, ±2°) and noise, and changed in appearance (``HEADING_CHANGES``:
exposure ±1.5 EV, gamma 0.6 / 1.6, sun gradient and moving shadows, colour shift (hue +30°,
saturation ×0.6, warm tint), season (hue +40°, saturation ×0.6, 25 % wash, 30 % of the view
covered by foliage), dusk). The true shift is the horizontal displacement of the image centre.
Error: the estimate is more than 35 px off at 1024 px width (21.9 px at 640, the cross-season
protocol), or missing. Three estimates per homing: ``vote`` (``HomingResult.shift_px``, the
histogram vote), ``inliers`` (``inlier_shift_px``, the RANSAC inliers' median; a failed homing
counts as an error) and ``seeded`` (the inliers' median with ``heading_prior="seed"``).

``localize`` — the planar route of real photographs of ``bench/localize_real.py`` (16 panels, some
repeated), nodes every 80 px; each query a window at a random offset re-photographed
(``localize_real.query``'s geometry without its photometric change) and then changed by one
simulator preset (:data:`snapnav.sim.appearance.PRESETS`, on the grey image). Correct: the place
score's pick (``localize_places``, as ``Navigator.localize``) within ±1 node of the true node.

``closed_loop`` — the simulated ``office``: taught (dense and sparse) in its own light, repeated
from the taught start in every preset; completion and lateral RMS from the simulator's metrics,
over the whole run, after the first metre, and after 3 m of progress (``lateral_rms_after3_m``,
the tracking error once a start's approach is over, as ``bench/generalize.py`` reports it).

    PYTHONPATH=src MUJOCO_GL=egl .venv/bin/python bench/appearance.py          # all three
    PYTHONPATH=src .venv/bin/python bench/appearance.py --parts heading --pairs 6   # quick

Writes ``bench/results/appearance.json`` (``--out``). A benchmark, never a test.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from provenance import git_commit, load_average, provenance

sys.path.insert(0, str(Path(__file__).resolve().parent))

import localize_real
from snapnav import CameraModel
from snapnav.core.features import FeatureConfig, detector_names
from snapnav.core.homing import HomingConfig, VisualHoming
from snapnav.core.localize import LocalizationConfig, localize_places
from snapnav.core.localize.search import homing_curves
from snapnav.sim.appearance import (
    PRESETS,
    Appearance,
    Season,
    appearance_preset,
    apply_appearance,
    recolour,
)

RESULTS = Path(__file__).resolve().parent / "results" / "appearance.json"
W, H = 640, 480
STRIP_W, X_TARGET, MAX_SHIFT = 960, 160, 150
TOLERANCE_PX = 35.0 * W / 1024.0
SETTLE_AFTER_M = 3.0  # closed loop: tracking error after this much progress (as generalize.py)
OPENCV = Path("/usr/share/doc/opencv-doc/examples/data")
SKIMAGE_COLOUR = ("astronaut", "coffee", "chelsea", "rocket", "motorcycle_left", "cat",
                  "immunohistochemistry")  # fmt: skip
OPENCV_COLOUR = ("fruits.jpg", "baboon.jpg", "building.jpg", "home.jpg", "messi5.jpg",
                 "butterfly.jpg", "orange.jpg", "board.jpg", "aero1.jpg", "graf1.png",
                 "HappyFish.jpg", "apple.jpg")  # fmt: skip
DEFAULT_FEATURES = "brisk,brisk+clahe,orb_upright,orb_upright+clahe,akaze_upright"
CONTRIB_FEATURES = "brisk_teblid,brisk_teblid+clahe,star_brief"
#: ORB's own default budget (500) is far below BRISK's ~1500 keypoints on these images
PARAMS: dict[str, dict[str, Any]] = {"orb_upright": {"nfeatures": 1500},
                                     "orb_teblid": {"nfeatures": 1500}}  # fmt: skip

#: The load average when the benchmark started (its results record it beside the end's).
LOAD_AT_START = load_average()


def log(msg: str) -> None:
    print(msg, flush=True)


def feature_config(spec: str) -> FeatureConfig:
    name, _, norm = spec.partition("+")
    return FeatureConfig(
        type=name, params=PARAMS.get(name, {}), normalize="clahe" if norm == "clahe" else "none"
    )


def camera(w: int = W, h: int = H) -> CameraModel:
    return CameraModel(fx=float(w), fy=float(w), cx=(w - 1) / 2, cy=(h - 1) / 2, width=w, height=h)


# -- heading ----------------------------------------------------------------------------------


def _strip(bgr: NDArray[np.uint8]) -> NDArray[np.uint8]:
    h, w = bgr.shape[:2]
    s = max(H / h, STRIP_W / w)
    r = cv2.resize(bgr, (math.ceil(w * s), math.ceil(h * s)), interpolation=cv2.INTER_AREA)
    y0, x0 = (r.shape[0] - H) // 2, (r.shape[1] - STRIP_W) // 2
    return np.ascontiguousarray(r[y0 : y0 + H, x0 : x0 + STRIP_W])


def colour_photos() -> list[tuple[str, NDArray[np.uint8]]]:
    """(name, BGR strip 960×480) of the real colour photographs available here."""
    from skimage import data

    out = []
    for name in SKIMAGE_COLOUR:
        try:
            rgb = np.asarray(getattr(data, name)())
        except Exception:  # not in this scikit-image version
            continue
        if rgb.ndim == 3:
            out.append((name, _strip(np.ascontiguousarray(rgb[:, :, 2::-1]))))
    for name in OPENCV_COLOUR:
        img = cv2.imread(str(OPENCV / name), cv2.IMREAD_COLOR)
        if img is not None:
            out.append((name, _strip(img)))
    return out


#: the appearance changes of the heading pairs (applied to the BGR current view)
HEADING_CHANGES: dict[str, Appearance | Season | None] = {
    "same": None,
    "bright": PRESETS["bright"],
    "dark": PRESETS["dark"],
    "gamma_0.6": Appearance("g06", gamma=0.6),
    "gamma_1.6": Appearance("g16", gamma=1.6),
    "shadows": PRESETS["shadows"],
    "colour": Season(hue_deg=30.0, saturation=0.6),
    "season": Season(hue_deg=40.0, saturation=0.6, wash=0.25, replaced=0.3, seed=3),
    "dusk": PRESETS["dusk"],
}


def change(bgr: NDArray[np.uint8], how: Appearance | Season | None, t: float) -> NDArray[np.uint8]:
    if how is None:
        return bgr
    rgb = np.ascontiguousarray(bgr[:, :, ::-1])
    if isinstance(how, Season):
        warm = Appearance("warm", tint=(1.1, 1.0, 0.8))
        out = apply_appearance(recolour(rgb, how, seed=int(10 * t)), warm, t)
    else:
        out = apply_appearance(rgb, how, t)
    return np.ascontiguousarray(out[:, :, ::-1])


def current_view(
    strip: NDArray[np.uint8], shift: float, rng: np.random.Generator
) -> tuple[NDArray[np.uint8], float]:
    """The current view (BGR W×H) of ``strip`` for a true shift ``shift``, and the true shift
    of the image centre after the small viewpoint change."""
    x0 = X_TARGET + shift
    A = cv2.getRotationMatrix2D((W / 2, H / 2), rng.uniform(-2, 2), 1.0)
    src = np.float32([[0, 0], [W, 0], [W, H], [0, H]])
    dst = src + rng.uniform(-0.02, 0.02, (4, 2)).astype(np.float32) * np.float32([W, H])
    P = cv2.getPerspectiveTransform(src, dst) @ np.vstack((A, [0, 0, 1]))
    T = np.array([[1.0, 0.0, -x0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])  # strip → window
    M = P @ T
    img = cv2.warpPerspective(strip, M, (W, H), flags=cv2.INTER_LINEAR,
                              borderMode=cv2.BORDER_REFLECT)  # fmt: skip
    c = np.array([[[(W - 1) / 2 + X_TARGET, (H - 1) / 2]]])  # the target's centre in the strip
    u = float(cv2.perspectiveTransform(c, M)[0, 0, 0])
    noisy = img.astype(np.float32) + rng.normal(0, 3.0, img.shape).astype(np.float32)
    return np.asarray(np.clip(noisy, 0, 255), np.uint8), (W - 1) / 2 - u


def heading_part(features: list[str], n_pairs: int, seed: int) -> dict[str, Any]:
    photos = colour_photos()
    rng = np.random.default_rng(seed)
    cam = camera()
    pairs: list[dict[str, Any]] = []
    for k in range(n_pairs):  # the same pairs for every detector
        name, strip = photos[k % len(photos)]
        for label, how in HEADING_CHANGES.items():
            shift = float(rng.uniform(-MAX_SHIFT, MAX_SHIFT))
            img, true = current_view(strip, shift, rng)
            pairs.append({"photo": name, "change": label, "target": strip[:, X_TARGET:X_TARGET + W],
                          "current": change(img, how, float(rng.uniform(0, 10))),
                          "true_shift_px": true})  # fmt: skip
    out: dict[str, Any] = {"tolerance_px_at_640": TOLERANCE_PX, "pairs": len(pairs), "rates": {}}
    rows = []
    for spec in features:
        fc = feature_config(spec)
        plain = VisualHoming(cam, HomingConfig(features=fc))
        seeded = VisualHoming(cam, HomingConfig(features=fc, heading_prior="seed"))
        t0 = time.perf_counter()
        for p in pairs:
            tv, cv = plain.describe(p["target"]), plain.describe(p["current"])
            r, rs = plain.home(current=cv, target=tv), seeded.home(current=cv, target=tv)
            true = p["true_shift_px"]

            def err(value: float, ok: bool = True, true: float = true) -> bool:
                return not ok or not math.isfinite(value) or abs(value - true) > TOLERANCE_PX

            rows.append({"features": spec, "photo": p["photo"], "change": p["change"],
                         "true_shift_px": true, "vote_px": r.shift_px,
                         "inliers_px": r.inlier_shift_px, "seeded_px": rs.inlier_shift_px,
                         "ok": r.ok, "n_inliers": r.n_inliers,
                         "vote_error": err(r.shift_px),
                         "inliers_error": err(r.inlier_shift_px, r.ok),
                         "seeded_error": err(rs.inlier_shift_px, rs.ok)})  # fmt: skip
        log(f"heading {spec}: {len(pairs)} pairs in {time.perf_counter() - t0:.0f} s")
    for spec in features:
        mine = [r for r in rows if r["features"] == spec]
        per: dict[str, Any] = {}
        for change_name in [*HEADING_CHANGES, "all"]:
            sel = [r for r in mine if change_name in ("all", r["change"])]
            if sel:
                per[change_name] = {"n": len(sel)} | {
                    est: float(np.mean([r[f"{est}_error"] for r in sel]))
                    for est in ("vote", "inliers", "seeded")
                }
        out["rates"][spec] = per
    out["rows"] = rows
    return out


# -- localization on the real route -------------------------------------------------------------


def query_geometry(
    wall: NDArray[np.uint8], offset: float, rng: np.random.Generator
) -> NDArray[np.uint8]:
    """The window at ``offset`` re-photographed as in ``localize_real.query`` (rotation ±3°,
    scale ±5 %, corners ±3 %) without its photometric change: the preset replaces it."""
    m = 96
    x0 = max(0, int(offset) - m)
    part = np.ascontiguousarray(wall[:, x0 : x0 + W + 2 * m])
    A = cv2.getRotationMatrix2D((W / 2, H / 2), rng.uniform(-3, 3), 1 + rng.uniform(-0.05, 0.05))
    A[0, 2] -= offset - x0
    src = np.float32([[0, 0], [W, 0], [W, H], [0, H]])
    dst = src + rng.uniform(-0.03, 0.03, (4, 2)).astype(np.float32) * np.float32([W, H])
    P = cv2.getPerspectiveTransform(src, dst) @ np.vstack((A, [0, 0, 1]))
    img = cv2.warpPerspective(part, P, (W, H), flags=cv2.INTER_LINEAR,
                              borderMode=cv2.BORDER_REFLECT)  # fmt: skip
    return np.asarray(img, np.uint8)


def localize_part(features: list[str], n_queries: int, seed: int) -> dict[str, Any]:
    first, second, names = localize_real.panels()
    taught, _ = localize_real.route_images(first, second)
    n = (taught.shape[1] - W) // localize_real.STEP_PX + 1
    step = localize_real.STEP_PX
    cam = camera()
    cfg = LocalizationConfig(median_window=3, min_separation_nodes=4, ridge_ratio=1.25)
    presets = [p for p in PRESETS.values() if p.season is None]
    rng = np.random.default_rng(seed)
    queries = []
    for q in range(n_queries):
        for a in presets:
            offset = float(rng.uniform(0, (n - 1) * step))
            grey = query_geometry(taught, offset, rng)
            bgr = np.repeat(grey[:, :, None], 3, axis=2)
            img = apply_appearance(bgr, a, float(rng.uniform(0, 10)))
            noisy = img.astype(np.float32) + rng.normal(0, 3.0, img.shape).astype(np.float32)
            queries.append({"query": q, "appearance": a.name, "true_node": round(offset / step),
                            "image": np.asarray(np.clip(noisy, 0, 255), np.uint8)})  # fmt: skip
    out: dict[str, Any] = {"nodes": n, "panels": names, "queries": len(queries), "rates": {}}
    rows = []
    for spec in features:
        homing = VisualHoming(cam, HomingConfig(features=feature_config(spec)))
        t0 = time.perf_counter()
        views = [homing.describe(np.ascontiguousarray(taught[:, i * step : i * step + W]))
                 for i in range(n)]  # fmt: skip
        for qd in queries:
            view = homing.describe(qd["image"])
            mags, scores = homing_curves(homing, view, views.__getitem__, 0, n, cfg)
            place = localize_places(mags, scores, cfg)
            rows.append({"features": spec, "query": qd["query"], "appearance": qd["appearance"],
                         "true_node": qd["true_node"], "picked": place.index,
                         "correct": place.index is not None
                         and abs(int(place.index) - qd["true_node"]) <= 1})  # fmt: skip
        log(f"localize {spec}: {len(queries)} queries in {time.perf_counter() - t0:.0f} s")
        mine = [r for r in rows if r["features"] == spec]
        out["rates"][spec] = {
            a: float(np.mean([r["correct"] for r in mine if a in ("all", r["appearance"])]))
            for a in [*(p.name for p in presets), "all"]
        }
    out["rows"] = rows
    return out


# -- closed loop in the simulator ---------------------------------------------------------------


def closed_loop_part(
    scenario: str,
    features: list[str],
    variants: list[str],
    presets: list[str],
    save: Any = None,
    starts: tuple[tuple[float, float], ...] = ((0.0, 0.0),),
) -> Any:
    """Teach ``scenario`` per detector, repeat it in every preset from every start offset
    (lateral m, heading °; (0, 0) is the taught start); ``save(out)`` after each run (a run
    takes minutes: an interrupted benchmark keeps what it measured)."""
    import dataclasses

    from snapnav.core.navigator import Navigator, NavigatorConfig
    from snapnav.sim.metrics import lateral_after
    from snapnav.sim.runner import repeat, repeat_start, teach, time_limit
    from snapnav.sim.scenarios import make_scenario
    from snapnav.sim.simulation import Simulation

    out: dict[str, Any] = {"scenario": scenario, "starts": [list(s) for s in starts], "runs": []}
    for spec in features:
        homing = dataclasses.replace(HomingConfig(), features=feature_config(spec))

        def make(cam: Any, variant: Any, robot: Any, homing: HomingConfig = homing) -> Any:
            return Navigator(cam, NavigatorConfig(variant=variant, robot=robot, homing=homing))

        sc = make_scenario(scenario)
        with Simulation(sc) as sim:
            t0 = time.perf_counter()
            taught = teach(sim, variants, factory=make)  # type: ignore[arg-type]
            reference = taught.path_poses()
            limit = time_limit(sc, taught.duration_s)
            for name in presets:
                sim.scenario = sc.with_(repeat_appearance=appearance_preset(name))
                for v, (lat, deg) in ((v, st) for v in variants for st in starts):
                    start = repeat_start(sc, lat, math.radians(deg))
                    r = repeat(sim, taught.paths[v], reference, v, start, limit, factory=make,
                               label=f"{v} {name}")  # type: ignore[arg-type]  # fmt: skip
                    s = r.summary()
                    after = lateral_after(r.log.pose_array(), reference, SETTLE_AFTER_M)
                    row = {"features": spec, "appearance": name, "variant": v,
                           "start_lateral_m": lat, "start_heading_deg": deg,
                           "completed": bool(s["completed"]), "final_state": s["final_state"],
                           "lateral_rms_m": s["lateral_rms_m"], "lateral_max_m": s["lateral_max_m"],
                           "lateral_rms_settled_m": s.get("lateral_rms_settled_m", math.nan),
                           "lateral_rms_after3_m": after.rms_m,
                           "lateral_max_after3_m": after.max_m,
                           "progress_fraction": s["progress_fraction"],
                           "localized_node": s["localized_node"]}  # fmt: skip
                    out["runs"].append(row)
                    if save is not None:
                        save(out)
                    log(f"closed loop {spec} {name} {v} {lat:+.2f} m {deg:+.0f}°: completed "
                        f"{row['completed']}, lateral RMS {100 * row['lateral_rms_m']:.1f} cm, "
                        f"{row['final_state']} ({time.perf_counter() - t0:.0f} s)")  # fmt: skip
    return out


def markdown(paths: list[Path]) -> str:
    """The tables of docs/appearance.md from result files of this benchmark."""
    lines: list[str] = []
    for path in paths:
        d = json.loads(path.read_text(encoding="utf-8"))
        lines.append(f"`{path.name}` (commit {d['commit'][:10]}): `{d['command']}`\n")
        if "heading" in d:
            rates = d["heading"]["rates"]
            changes = list(next(iter(rates.values())))
            lines.append("| detector | " + " | ".join(changes) + " |")
            lines.append("| --- " * (len(changes) + 1) + "|")
            for spec, per in rates.items():
                cells = [f"{100 * per[c]['vote']:.0f} / {100 * per[c]['inliers']:.0f}"
                         f" / {100 * per[c]['seeded']:.0f}" for c in changes]  # fmt: skip
                lines.append(f"| `{spec}` | " + " | ".join(cells) + " |")
            lines.append("")
        if "localize" in d:
            rates = d["localize"]["rates"]
            names = list(next(iter(rates.values())))
            lines.append("| detector | " + " | ".join(names) + " |")
            lines.append("| --- " * (len(names) + 1) + "|")
            for spec, per in rates.items():
                lines.append(f"| `{spec}` | " + " | ".join(f"{100 * per[a]:.0f}" for a in names)
                             + " |")  # fmt: skip
            lines.append("")
        if "closed_loop" in d:
            lines.append("| detector | preset | variant | start | completed | lateral RMS cm | "
                         "after 1 m cm | max cm |")  # fmt: skip
            lines.append("| --- | --- | --- | --- | --- | --- | --- | --- |")
            for r in d["closed_loop"]["runs"]:
                done = "yes" if r["completed"] else f"no ({r['final_state']})"
                rms, worst = 100 * r["lateral_rms_m"], 100 * r["lateral_max_m"]
                settled = 100 * float(r.get("lateral_rms_settled_m", math.nan))
                start = (
                    f"{r.get('start_lateral_m', 0.0):+.2f} m {r.get('start_heading_deg', 0):+.0f}°"
                )
                lines.append(f"| `{r['features']}` | {r['appearance']} | {r['variant']} | {start} "
                             f"| {done} | {rms:.1f} | {settled:.1f} | {worst:.1f} |")  # fmt: skip
            lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--parts", default="heading,localize,closed_loop")
    contrib = all(s.split("+")[0] in detector_names() for s in CONTRIB_FEATURES.split(","))
    ap.add_argument("--features", default=DEFAULT_FEATURES + ("," + CONTRIB_FEATURES
                                                              if contrib else ""))  # fmt: skip
    ap.add_argument("--loop-features", default="brisk,orb_upright+clahe",
                    help="detector configurations of the closed loop")  # fmt: skip
    ap.add_argument("--variants", default="dense,sparse")
    ap.add_argument("--scenario", default="office", help="closed loop: the simulated scenario")
    ap.add_argument("--presets", default=",".join(PRESETS))
    ap.add_argument(
        "--starts",
        default="0:0",
        help="closed loop: start offsets LATERAL_M:HEADING_DEG, comma-separated",
    )
    ap.add_argument("--pairs", type=int, default=20, help="heading: photographs × changes")
    ap.add_argument("--queries", type=int, default=12, help="localize: queries per preset")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=RESULTS)
    ap.add_argument("--markdown", type=Path, nargs="+", metavar="JSON",
                    help="only print the Markdown tables of existing result files")  # fmt: skip
    args = ap.parse_args(argv)
    if args.markdown:
        print(markdown(args.markdown))
        return 0
    cv2.setNumThreads(1)
    parts = args.parts.split(",")
    features = args.features.split(",")
    started = time.perf_counter()
    results: dict[str, Any] = {
        "benchmark": "appearance",
        "commit": git_commit(),
        "command": " ".join(["python bench/appearance.py", *(argv or sys.argv[1:])]),
        "machine": {
            "cpus": os.cpu_count(),
            "python": sys.version.split()[0],
            "platform": platform.platform(),
            "opencv": cv2.__version__,
            "opencv_contrib": hasattr(cv2, "xfeatures2d"),
            "loadavg_at_start": os.getloadavg(),
        },
        "features": features,
        "feature_params": PARAMS,
    }
    if args.out.exists():  # keep the parts not run this time
        old = json.loads(args.out.read_text(encoding="utf-8"))
        results.update({k: old[k] for k in ("heading", "localize", "closed_loop") if k in old})
    if "heading" in parts:
        results["heading"] = heading_part(features, args.pairs, args.seed)
        results["heading"]["command"] = results["command"]
    if "localize" in parts:
        results["localize"] = localize_part(features, args.queries, args.seed)
        results["localize"]["command"] = results["command"]

    def save(loop: Any = None) -> None:
        if loop is not None:
            results["closed_loop"] = loop | {"command": results["command"]}
        results["wall_s"] = time.perf_counter() - started
        args.out.parent.mkdir(parents=True, exist_ok=True)
        results["provenance"] = provenance(LOAD_AT_START)
        args.out.write_text(json.dumps(results, indent=1, default=float) + "\n", encoding="utf-8")

    if "closed_loop" in parts:
        loop = closed_loop_part(
            args.scenario,
            args.loop_features.split(","),
            args.variants.split(","),
            args.presets.split(","),
            save,
            tuple((float(a), float(b)) for a, b in (x.split(":") for x in args.starts.split(","))),
        )
        save(loop)
    save()
    for part in ("heading", "localize"):
        if part in results:
            log(f"{part}: " + json.dumps(results[part]["rates"], indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
