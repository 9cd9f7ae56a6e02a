"""Benchmark of localization on large maps: place-index shortlist against exhaustive homing.

The map. A long strip is tiled from scikit-image's photographs (each at several crops, flips and
rotations, so that tiles do not repeat), and a camera slides along it 5 px per node, as a robot
would record a dense path. Each node is one 640×480 window described with BRISK (at most 500
features, as ``bench/pathmap.py`` sizes nodes). Maps of 100, 1,000 and 10,000 nodes are the
first N nodes of the strip.

The queries. A window at a random, non-integer offset between nodes, warped a little (rotation
up to 2°, scale up to 3 %), with grey-level gain, offset and noise: the robot back on the path.

This is a synthetic map (no parallax, no depth, no change of appearance: every query is a
warped window of the strip that made the map); ``bench/localize_map.py`` measures localization
on a 10,000-node map of rendered worlds against ground truth. Here, a localization that returns
no node counts as a disagreement.

Measured per map size: the time of one localization (describe excluded: the frame is described
once either way) with the index (``NavigatorConfig(localization="index")``: bag-of-words
shortlist, full homing on the widened shortlist) and exhaustively (homing against every node,
thesis 5.3, the reference); whether both pick the same best node; the time to build the index.
Exhaustive localization on 10,000 nodes takes about a minute a query here, so that size runs
fewer queries (``--queries-10k``).

    .venv/bin/python bench/localize.py                       # writes bench/results/localize.json
    .venv/bin/python bench/localize.py --sizes 100 1000 --queries 30      # quicker

A benchmark, never a test: it asserts nothing and reports what it measured.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import sys
import time
from pathlib import Path as FilePath
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray
from rich.progress import Progress
from skimage import color, data

import snapnav
from snapnav.core.features import FeatureConfig
from snapnav.core.homing import HomingConfig
from snapnav.core.navigator import Navigator, NavigatorConfig
from snapnav.core.path import MapMetadata, TaughtPath

sys.path.insert(0, str(FilePath(__file__).resolve().parent))
from provenance import load_average, provenance

W, H, STEP_PX = 640, 480, 5
PHOTOS = ("astronaut", "camera", "coffee", "chelsea", "rocket", "brick", "grass", "gravel",
          "immunohistochemistry", "hubble_deep_field", "retina", "cat", "colorwheel",
          "logo", "page", "text", "moon", "horse", "coins", "motorcycle_left")  # fmt: skip
RESULTS = FilePath(__file__).resolve().parent / "results"


def _grey(name: str) -> NDArray[np.uint8] | None:
    try:
        img = getattr(data, name)()
    except Exception:  # a photo missing from this scikit-image version (some need pooch)
        return None
    if img.ndim == 3:
        img = color.rgb2gray(img[..., :3])
    img = np.asarray(img, dtype=np.float64)
    img = (img - img.min()) / max(float(np.ptp(img)), 1e-9)
    return np.asarray(img * 255, dtype=np.uint8)


def strip(n_nodes: int) -> NDArray[np.uint8]:
    """A H × (W + STEP_PX·(n_nodes − 1)) strip of distinct photo tiles."""
    need = W + STEP_PX * (n_nodes - 1) + W
    tiles: list[NDArray[np.uint8]] = []
    photos = [g for g in (_grey(p) for p in PHOTOS) if g is not None]
    k, width = 0, 0
    while width < need:
        img = photos[k % len(photos)]
        variant = k // len(photos)
        if variant % 2:
            img = img[:, ::-1]
        if variant % 4 >= 2:
            img = img[::-1, :]
        scale = 1.0 + 0.35 * ((variant * 7) % 5) / 4
        img = cv2.resize(img, None, fx=scale * H / img.shape[0], fy=scale * H / img.shape[0])
        x0 = (variant * 97) % max(img.shape[1] - W, 1)
        y0 = (img.shape[0] - H) // 2
        tile = img[y0 : y0 + H, x0 : x0 + W]
        if tile.shape[1] < W:
            tile = cv2.resize(tile, (W, H))
        tiles.append(np.ascontiguousarray(tile))
        width += W
        k += 1
    return np.hstack(tiles)


def query_image(
    strip_img: NDArray[np.uint8], offset_px: float, rng: np.random.Generator
) -> NDArray[np.uint8]:
    """The 640×480 window at ``offset_px`` along the strip, slightly rotated, scaled and noisy."""
    margin = 64
    x0 = max(0, int(offset_px) - margin)
    part = np.ascontiguousarray(strip_img[:, x0 : x0 + W + 2 * margin])  # warpAffine: < 32767 px
    angle = rng.uniform(-2.0, 2.0)
    scale = 1.0 + rng.uniform(-0.03, 0.03)
    M = cv2.getRotationMatrix2D((W / 2, H / 2), angle, scale)
    M[0, 2] -= offset_px - x0
    img = cv2.warpAffine(part, M, (W, H), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    noisy = img.astype(np.float64) * rng.uniform(0.8, 1.2) + rng.uniform(-15, 15)
    noisy += rng.normal(0.0, 3.0, img.shape)
    return np.asarray(np.clip(noisy, 0, 255), dtype=np.uint8)


def strip_map(
    n_nodes: int, workdir: FilePath, camera: snapnav.CameraModel, homing_cfg: HomingConfig
) -> FilePath:
    """A map file of the first ``n_nodes`` windows of the strip (built once, then cached)."""
    workdir.mkdir(parents=True, exist_ok=True)
    file = workdir / f"strip{n_nodes}.snapmap"
    if file.exists():
        return file
    big = strip(n_nodes)
    nav = Navigator(camera, NavigatorConfig(homing=homing_cfg))
    meta = MapMetadata(camera=camera, feature_type=homing_cfg.features.type, variant="dense")
    tmp = file.with_suffix(".partial")
    tmp.unlink(missing_ok=True)
    with snapnav.PathMap.create(tmp, meta) as store, Progress() as progress:
        task = progress.add_task(f"describing {n_nodes} nodes", total=n_nodes)
        for i in range(n_nodes):
            x = i * STEP_PX
            view = nav.homing.describe(np.ascontiguousarray(big[:, x : x + W]), None, i / 30.0)
            store.append(view, i / 30.0, (0.15, 0, 0, 0, 0, 0))
            progress.advance(task)
    tmp.rename(file)
    return file


def _within(rows: list[dict[str, Any]], key: str, nodes: float = 2.0) -> float:
    """Share of the queries whose ``key`` node is within ``nodes`` of the truth (a localization
    that returned nothing is a miss)."""
    return float(np.mean([r[key] is not None and abs(r[key] - r["truth"]) <= nodes for r in rows]))


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[100, 1000, 10000])
    ap.add_argument("--queries", type=int, default=100, help="queries per size below 10,000")
    ap.add_argument("--queries-10k", type=int, default=15, help="queries at 10,000 nodes")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=FilePath, default=RESULTS / "localize.json")
    ap.add_argument("--workdir", type=FilePath, default=FilePath("/tmp/snapnav-bench"),
                    help="where the described map is cached between runs")  # fmt: skip
    args = ap.parse_args(argv)
    load0 = load_average()

    camera = snapnav.CameraModel(fx=525.0, fy=525.0, cx=319.5, cy=239.5, width=W, height=H)
    homing_cfg = HomingConfig(features=FeatureConfig("brisk", max_features=500))
    n_max = max(args.sizes)
    big = strip(n_max)
    rng = np.random.default_rng(args.seed)
    nav_desc = Navigator(camera, NavigatorConfig(homing=homing_cfg))
    file = strip_map(n_max, args.workdir, camera, homing_cfg)
    with snapnav.PathMap.open(file) as stored:
        path = stored.to_path()
    results: dict[str, Any] = {
        "machine": {"cpus": os.cpu_count(), "python": sys.version.split()[0],
                    "platform": platform.platform(), "opencv": cv2.__version__,
                    "load_avg_start": os.getloadavg()},
        "map": {"step_px": STEP_PX, "features": "brisk, max 500", "file": str(file)},
        "sizes": {},
    }  # fmt: skip
    with Progress() as progress:
        for n in sorted(args.sizes):
            sub = TaughtPath(path.metadata, [path.node(i) for i in range(n)])
            exhaustive = Navigator(camera, NavigatorConfig(homing=homing_cfg,
                                                           localization="exhaustive"))  # fmt: skip
            indexed = Navigator(camera, NavigatorConfig(homing=homing_cfg, localization="index"))
            t0 = time.perf_counter()
            indexed.place_index(sub)
            build_s = time.perf_counter() - t0
            n_q = args.queries if n < 10000 else args.queries_10k
            rows: list[dict[str, Any]] = []
            qtask = progress.add_task(f"{n} nodes: {n_q} queries", total=n_q)
            for q in range(n_q):
                offset = rng.uniform(2, n - 3) * STEP_PX
                qview = nav_desc.homing.describe(query_image(big, offset, rng), None, 1e6 + q)
                t0 = time.perf_counter()
                fast = indexed.localize(qview, sub)
                t_index = time.perf_counter() - t0
                t0 = time.perf_counter()
                ref = exhaustive.localize(qview, sub)
                t_exh = time.perf_counter() - t0
                best_ref = ref.best.index if ref.best is not None else None
                best_fast = fast.best.index if fast.best is not None else None
                same = best_fast is not None and best_ref == best_fast  # nothing is no agreement
                rows.append({"truth": offset / STEP_PX, "exhaustive": best_ref, "index": best_fast,
                             "same": same, "t_index_s": t_index,
                             "t_exhaustive_s": t_exh,
                             "homed_index": int(np.isfinite(fast.raw).sum())})  # fmt: skip
                progress.advance(qtask)
            ti = np.array([r["t_index_s"] for r in rows])
            te = np.array([r["t_exhaustive_s"] for r in rows])

            results["sizes"][str(n)] = {
                "queries": n_q,
                "agreement": float(np.mean([r["same"] for r in rows])),
                "index_build_s": build_s,
                "index_median_s": float(np.median(ti)), "index_p95_s": float(np.percentile(ti, 95)),
                "exhaustive_median_s": float(np.median(te)),
                "exhaustive_p95_s": float(np.percentile(te, 95)),
                "homed_per_index_query": float(np.median([r["homed_index"] for r in rows])),
                "exhaustive_within_2_nodes_of_truth": _within(rows, "exhaustive"),
                "index_within_2_nodes_of_truth": _within(rows, "index"),
                "index_returned_nothing": sum(r["index"] is None for r in rows),
                "rows": rows,
            }  # fmt: skip
            s = results["sizes"][str(n)]
            progress.console.print(
                f"{n:>6} nodes: agreement {s['agreement']:.1%}, "
                f"index {s['index_median_s'] * 1e3:.0f} ms "
                f"(p95 {s['index_p95_s'] * 1e3:.0f}), exhaustive {s['exhaustive_median_s']:.2f} s, "
                f"index build {build_s:.2f} s"
            )
    results["peak_rss_mb"] = _rss_mb()
    results["machine"]["load_avg_end"] = os.getloadavg()
    results["provenance"] = provenance(load0)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=1))
    _plot(results, args.out.with_suffix(".png"))
    print(f"wrote {args.out} and {args.out.with_suffix('.png')}")
    return 0


def _plot(results: dict[str, Any], out: FilePath) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sizes = sorted(int(k) for k in results["sizes"])
    idx = [results["sizes"][str(n)]["index_median_s"] for n in sizes]
    exh = [results["sizes"][str(n)]["exhaustive_median_s"] for n in sizes]
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.loglog(sizes, exh, "o-", label="exhaustive homing (thesis 5.3)")
    ax.loglog(sizes, idx, "s-", label="place index shortlist + homing")
    ax.axhline(0.5, color="grey", ls=":", label="0.5 s target")
    ax.set_xlabel("map size [nodes]")
    ax.set_ylabel("localization time, median [s]")
    ax.set_title("Localization time against map size")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
