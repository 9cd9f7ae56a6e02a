"""Localization accuracy on real photographs: the homing magnitude against the place score.

**What the data is** (honestly): a *planar* route. Real photographs that ship with scikit-image
and, if installed, OpenCV's samples, each resized to 480 px high and cut to a 640 × 480 panel,
are laid side by side like posters papering a corridor; **some panels repeat** along it, as the
photographs in the corridor of the problem report did (route order below: panels 0,1 and 2,3
appear twice). A camera slides along the wall ``STEP_PX`` px per node; each node is the
640 × 480 window there, described with the default BRISK features. There is no parallax (one
plane) and no depth (the homing uses its constant fallback).

Queries: a window at a random non-integer offset, re-photographed with a small random homography
(corner jitter up to 3 % of the image: a viewpoint change), rotation up to 3°, scale up to 5 %,
grey-level gain 0.7–1.3, offset ±20, gamma 0.7–1.4, Gaussian blur σ ≤ 1.2 and noise σ 4. Where a
real second photograph of the same scene exists in OpenCV's samples (``leuvenA/B``: lighting;
``aloeL/R``: a stereo pair with real parallax; ``rubberwhale1/2``, ``basketball1/2``: real
motion), the query is cut from the **second** photograph instead, so those queries carry real
appearance change.

Measured, per query, which node each method picks, counting a pick *next to the true node*
when it is within ± 1 node (the true node is the nearest one to the query's offset):

- ``magnitude``: the minimum of the median-filtered homing magnitude (thesis 5.3, 8.1; the
  previous ``Navigator.localize``),
- ``place_score``: the maximum of the median-filtered fraction of verified inliers, aligned by
  the magnitude (``localize_places``; the new ``Navigator.localize``), with its confidence,
- ``ratio_matches``: the number of BRISK ratio-test matches (a plain reference),
- ``sequence``: the belief after ``SEQ`` frames that advance ``SEQ_STEP`` nodes each (the
  discrete Bayes filter of ``core/localize/belief.py``), read at the last frame; the single
  frame methods are also reported at that last frame.

Queries are split into *unique* places and *aliased* ones (the true window also appears elsewhere
on the route: a single frame can only guess between the repetitions).

    .venv/bin/python bench/localize_real.py              # → bench/results/localize_real.json
    .venv/bin/python bench/localize_real.py --queries 20 # quicker

A benchmark, never a test: it asserts nothing and reports what it measured.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray
from skimage import color, data

from provenance import load_average, provenance
from snapnav import CameraModel
from snapnav.core.homing import VisualHoming
from snapnav.core.localize import (
    BeliefConfig,
    LocalizationConfig,
    NodeBelief,
    filtered_scores,
    localize_magnitudes,
    localize_places,
)
from snapnav.core.localize.search import homing_curves
from snapnav.core.matching import MatchConfig, match_descriptors
from snapnav.core.view import View

W, H, STEP_PX = 640, 480, 80
SEQ, SEQ_STEP = 4, 2
RESULTS = Path(__file__).resolve().parent / "results" / "localize_real.json"
OPENCV = Path("/usr/share/doc/opencv-doc/examples/data")
#: (first photograph, its real second view or None); real photographs only
SKIMAGE = ("astronaut", "coffee", "chelsea", "rocket", "brick", "gravel", "motorcycle_left",
           "immunohistochemistry", "camera", "cat", "coins", "grass")  # fmt: skip
PAIRS = (
    ("leuvenA.jpg", "leuvenB.jpg"),
    ("aloeL.jpg", "aloeR.jpg"),
    ("rubberwhale1.png", "rubberwhale2.png"),
    ("basketball1.png", "basketball2.png"),
)
#: the route: panel indices in order; 0,1 and 2,3 appear twice
ROUTE = (0, 1, 2, 3, 4, 5, 0, 1, 6, 7, 2, 3, 8, 9, 10, 11)

#: The load average when the benchmark started (its results record it beside the end's).
LOAD_AT_START = load_average()


def _normalise(img: NDArray[Any]) -> NDArray[np.uint8]:
    if img.ndim == 3:
        img = color.rgb2gray(img[..., :3])
    f = np.asarray(img, dtype=np.float64)
    f = (f - f.min()) / max(float(np.ptp(f)), 1e-9)
    return np.asarray(f * 255, dtype=np.uint8)


def _panel(img: NDArray[np.uint8]) -> NDArray[np.uint8]:
    scale = H / img.shape[0]
    r = cv2.resize(img, (max(W, round(img.shape[1] * scale)), H), interpolation=cv2.INTER_AREA)
    x0 = (r.shape[1] - W) // 2
    return np.ascontiguousarray(r[:, x0 : x0 + W])


def panels() -> tuple[list[NDArray[np.uint8]], list[NDArray[np.uint8] | None], list[str]]:
    """The panels, their real second views (or None) and their names: the OpenCV pairs first
    (when installed), then scikit-image's photographs."""
    first: list[NDArray[np.uint8]] = []
    second: list[NDArray[np.uint8] | None] = []
    names: list[str] = []
    for a, b in PAIRS:
        ia, ib = cv2.imread(str(OPENCV / a), 0), cv2.imread(str(OPENCV / b), 0)
        if ia is None or ib is None:
            continue
        ib = cv2.resize(ib, (ia.shape[1], ia.shape[0]))
        first.append(_panel(ia))
        second.append(_panel(ib))
        names.append(f"{a}→{b}")
    for name in SKIMAGE:
        try:
            img = getattr(data, name)()
        except Exception:  # not in this scikit-image version
            continue
        first.append(_panel(_normalise(img)))
        second.append(None)
        names.append(name)
    return first, second, names


def route_images(
    first: list[NDArray[np.uint8]], second: list[NDArray[np.uint8] | None]
) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
    """The taught wall and the wall as re-photographed (second views where they exist)."""
    order = [k % len(first) for k in ROUTE]
    taught = np.hstack([first[k] for k in order])
    later = np.hstack([second[k] if second[k] is not None else first[k] for k in order])
    return taught, later


def query(wall: NDArray[np.uint8], offset: float, rng: np.random.Generator) -> NDArray[np.uint8]:
    """The window at ``offset`` re-photographed (module docstring)."""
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
    f = img.astype(np.float64) / 255.0
    f = np.clip(f, 0, 1) ** rng.uniform(0.7, 1.4)
    f = f * 255 * rng.uniform(0.7, 1.3) + rng.uniform(-20, 20)
    sigma = rng.uniform(0.0, 1.2)
    if sigma > 0.3:
        f = cv2.GaussianBlur(f, (0, 0), sigma)
    f += rng.normal(0, 4.0, f.shape)
    return np.asarray(np.clip(f, 0, 255), dtype=np.uint8)


def aliased_nodes(wall: NDArray[np.uint8], n: int) -> set[int]:
    """Nodes whose window is pixel-identical to another node's on the taught wall."""
    seen: dict[bytes, list[int]] = {}
    for i in range(n):
        key = np.ascontiguousarray(wall[:, i * STEP_PX : i * STEP_PX + W]).tobytes()
        seen.setdefault(key, []).append(i)
    return {i for group in seen.values() if len(group) > 1 for i in group}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--queries", type=int, default=40, help="query sequences")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)
    here = Path(__file__).parent
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True, cwd=here).stdout.strip()  # fmt: skip
    dirty = subprocess.run(["git", "status", "--porcelain", "src", "bench"], capture_output=True,
                           text=True, cwd=here).stdout.strip()  # fmt: skip
    commit += " (uncommitted changes)" if dirty else ""
    first, second, names = panels()
    taught_wall, later_wall = route_images(first, second)
    n = (taught_wall.shape[1] - W) // STEP_PX + 1
    cam = CameraModel(fx=float(W), fy=float(W), cx=(W - 1) / 2, cy=(H - 1) / 2, width=W, height=H)
    homing = VisualHoming(cam)
    views: list[View] = [
        homing.describe(np.ascontiguousarray(taught_wall[:, i * STEP_PX : i * STEP_PX + W]))
        for i in range(n)
    ]
    cfg = LocalizationConfig(median_window=3, min_separation_nodes=4, ridge_ratio=1.25)
    bcfg = BeliefConfig(confidence_radius=1)
    alias = aliased_nodes(taught_wall, n)
    rng = np.random.default_rng(args.seed)
    match_cfg = MatchConfig()
    rows: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    for q in range(args.queries):
        start = rng.uniform(0, (n - 1 - SEQ_STEP * (SEQ - 1)) * STEP_PX)
        belief = NodeBelief.uniform(n, bcfg)
        frame: dict[str, Any] = {}
        for k in range(SEQ):
            offset = start + k * SEQ_STEP * STEP_PX
            true = round(offset / STEP_PX)
            wall = later_wall if rng.uniform() < 0.5 else taught_wall
            view = homing.describe(query(wall, offset, rng))
            mags, scores = homing_curves(homing, view, views.__getitem__, 0, n, cfg)
            mag = localize_magnitudes(mags, cfg)
            place = localize_places(mags, scores, cfg)
            ratio = [len(match_descriptors(view.descriptors, v.descriptors, match_cfg))
                     for v in views]  # fmt: skip
            if k:
                belief.predict(SEQ_STEP)
            belief.update(np.arange(n), filtered_scores(place, cfg), magnitudes=place.filtered)
            single = NodeBelief.uniform(n, bcfg)
            single.update(np.arange(n), filtered_scores(place, cfg), magnitudes=place.filtered)
            frame = {
                "query": q, "frame": k, "offset_px": offset, "true_node": true,
                "aliased": true in alias,
                "second_photo": wall is later_wall and second[ROUTE[true * STEP_PX // W]
                                                              % len(first)] is not None,
                "magnitude": mag.index, "place_score": place.index,
                "ratio_matches": int(np.argmax(ratio)), "sequence": belief.map_index,
                "confidence": single.confidence, "sequence_confidence": belief.confidence,
            }  # fmt: skip
            rows.append(frame)
        print(f"query {q + 1}/{args.queries}: true {frame['true_node']}, magnitude "
              f"{frame['magnitude']}, place {frame['place_score']}, ratio "
              f"{frame['ratio_matches']}, sequence {frame['sequence']}", flush=True)  # fmt: skip

    def rate(sel: list[dict[str, Any]], key: str) -> float | None:
        ok = [r[key] is not None and abs(int(r[key]) - r["true_node"]) <= 1 for r in sel]
        return float(np.mean(ok)) if ok else None

    methods = ("magnitude", "place_score", "ratio_matches", "sequence")
    single_frames = rows
    last = [r for r in rows if r["frame"] == SEQ - 1]
    summary: dict[str, Any] = {}
    for label, sel in (
        ("all_frames", single_frames),
        ("all_frames_unique", [r for r in single_frames if not r["aliased"]]),
        ("all_frames_aliased", [r for r in single_frames if r["aliased"]]),
        ("all_frames_second_photo", [r for r in single_frames if r["second_photo"]]),
        ("last_frame_of_sequence", last),
    ):
        summary[label] = {"n": len(sel)} | {
            m: rate(sel, m) for m in methods if m != "sequence" or label.startswith("last")
        }
    for label, sel in (("unique", [r for r in single_frames if not r["aliased"]]),
                       ("aliased", [r for r in single_frames if r["aliased"]])):  # fmt: skip
        c = [r["confidence"] for r in sel]
        summary[f"confidence_median_{label}"] = float(np.median(c)) if c else None
    out = {
        "benchmark": "bench/localize_real.py",
        "command": " ".join(["python", *sys.argv]),
        "commit": commit,
        "machine": {
            "platform": platform.platform(),
            "python": platform.python_version(),
            "cpus": os.cpu_count(),
        },
        "data": {
            "panels": names,
            "route": list(ROUTE),
            "nodes": n,
            "step_px": STEP_PX,
            "aliased_nodes": len(alias),
            "sequence_frames": SEQ,
            "sequence_step_nodes": SEQ_STEP,
            "note": "planar wall of real photographs, some repeated; queries re-photographed "
            "with synthetic homography/photometric change, or cut from a real second photograph "
            "of the same scene (OpenCV sample pairs) for half the frames where one exists",
        },
        "next_to_true_node_rate": summary,
        "wall_s": time.perf_counter() - t0,
        "rows": rows,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    out["provenance"] = provenance(LOAD_AT_START)
    args.out.write_text(json.dumps(out, indent=1) + "\n", encoding="utf-8")
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
