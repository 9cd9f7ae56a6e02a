"""Benchmark of the SQLite path map: bytes per node, append time, open + read of a 10,000-node map.

Nodes carry 500 real BRISK features (``cv2.BRISK_create()`` on scikit-image photographs, the 500
strongest), per-keypoint depth with about a third on the fallback, and a recorded command. The
10,000-node map is read with a warm page cache (it was just written): the figure is SQLite plus
decoding, not the disk.

    .venv/bin/python bench/pathmap.py            # writes bench/results/pathmap.json
    .venv/bin/python bench/pathmap.py --nodes 2000 --appends 300   # a quicker run
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sqlite3
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path as FilePath
from typing import Any

import cv2
import numpy as np
from skimage import color, data

from provenance import load_average, provenance
from snapnav import View, kinect_camera
from snapnav.core.path import MapMetadata, TaughtPath
from snapnav.io.pathmap import PathMap

N_FEATURES = 500
PHOTOS = ("camera", "astronaut", "coffee", "chelsea", "rocket", "brick")

#: The load average when the benchmark started (its results record it beside the end's).
LOAD_AT_START = load_average()


def brisk_views(rng: np.random.Generator) -> list[View]:
    """One View of the 500 strongest BRISK features for each photograph with enough of them."""
    brisk = cv2.BRISK_create()  # type: ignore[attr-defined]
    views = []
    for name in PHOTOS:
        img = getattr(data, name)()
        if img.ndim == 3:
            img = (color.rgb2gray(img) * 255).astype(np.uint8)
        keypoints, desc = brisk.detectAndCompute(img, None)
        if desc is None or len(keypoints) < N_FEATURES:
            continue
        order = np.argsort([-k.response for k in keypoints])[:N_FEATURES]
        kps = [keypoints[i] for i in order]
        depth = rng.uniform(0.3, 6.0, N_FEATURES)
        valid = (depth >= 0.5) & (depth <= 4.0)
        views.append(
            View(
                uv=np.array([k.pt for k in kps], dtype=np.float64),
                size=np.array([k.size for k in kps], np.float32),
                angle=np.array([k.angle for k in kps], np.float32),
                response=np.array([k.response for k in kps], np.float32),
                octave=np.array([k.octave for k in kps], np.int32),
                descriptors=desc[order],
                depth_m=np.where(valid, depth, 3.0),
                depth_valid=valid,
                feature_type="brisk",
                image_width=int(img.shape[1]),
                image_height=int(img.shape[0]),
            )
        )
    if not views:
        raise SystemExit("no photograph gave 500 BRISK features")
    return views


def thumbnail_bytes() -> int:
    """PNG size of an 80×60 grey thumbnail of a photograph."""
    photo = data.camera()  # type: ignore[no-untyped-call]
    thumb = cv2.resize(photo, (80, 60), interpolation=cv2.INTER_AREA)
    ok, buf = cv2.imencode(".png", thumb)
    return int(buf.size) if ok else 0


def bench_appends(views: list[View], n: int, workdir: FilePath) -> dict[str, Any]:
    """Append n nodes one commit each (fsync per node); time each call, then measure the file."""
    file = workdir / "appends.snapmap"
    times = []
    with PathMap.create(file, MapMetadata(camera=kinect_camera(), name="bench")) as m:
        for i in range(n):
            v = views[i % len(views)]
            t0 = time.perf_counter()
            m.append(v, 0.1 * i, (0.3, 0.0, 0.0, 0.0, 0.0, 0.05))
            times.append(time.perf_counter() - t0)
    size = file.stat().st_size
    ms = np.array(times) * 1e3
    return {
        "nodes": n,
        "append_ms_median": round(float(np.median(ms)), 3),
        "append_ms_p95": round(float(np.percentile(ms, 95)), 3),
        "append_ms_max": round(float(ms.max()), 3),
        "file_bytes": size,
        "bytes_per_node": round(size / n, 1),
    }


_READ_CHILD = """
import json, sys, time
from snapnav.io.pathmap import PathMap
t0 = time.perf_counter()
with PathMap.open(sys.argv[1]) as m:
    t1 = time.perf_counter()
    views = m.views()
    t2 = time.perf_counter()
print(json.dumps({"n": len(views), "open_s": t1 - t0, "views_s": t2 - t1, "total_s": t2 - t0}))
"""


def bench_read(views: list[View], n: int, workdir: FilePath, repeats: int) -> dict[str, Any]:
    """Write an n-node map in one transaction, then time open + views() in fresh processes.

    Each repeat runs in a new interpreter (timed inside, after imports), as a tool that opens a
    map would: memory for the decoded views is fresh, which is most of the cost.
    """
    file = workdir / "big.snapmap"
    path = TaughtPath(MapMetadata(camera=kinect_camera(), name="big"))
    for i in range(n):
        path.append(views[i % len(views)], 0.1 * i, (0.3, 0.0, 0.0, 0.0, 0.0, 0.05))
    t0 = time.perf_counter()
    PathMap.save(path, file)
    save_s = time.perf_counter() - t0
    runs = []
    for _ in range(repeats):
        out = subprocess.run(
            [sys.executable, "-c", _READ_CHILD, str(file)], capture_output=True, text=True
        )
        if out.returncode:
            raise SystemExit(out.stderr)
        runs.append(json.loads(out.stdout))
        assert runs[-1]["n"] == n
    conn = sqlite3.connect(f"file:{file}?mode=ro", uri=True)
    t0 = time.perf_counter()
    conn.execute("PRAGMA quick_check").fetchall()
    check_s = time.perf_counter() - t0
    conn.close()
    total = [r["total_s"] for r in runs]
    return {
        "nodes": n,
        "file_bytes": file.stat().st_size,
        "save_s": round(save_s, 3),
        "open_s_median": round(statistics.median(r["open_s"] for r in runs), 3),
        "views_s_median": round(statistics.median(r["views_s"] for r in runs), 3),
        "open_and_read_all_views_s_median": round(statistics.median(total), 3),
        "open_and_read_all_views_s_max": round(max(total), 3),
        "quick_check_s": round(check_s, 3),
        "repeats": repeats,
        "page_cache": "warm (the map was just written); each repeat a fresh process",
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--nodes", type=int, default=10_000, help="nodes of the read benchmark")
    parser.add_argument("--appends", type=int, default=1000, help="nodes of the append benchmark")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--out", type=FilePath, default=FilePath(__file__).parent / "results")
    parser.add_argument("--workdir", type=FilePath, default=None, help="where maps are written")
    args = parser.parse_args()

    load_before = os.getloadavg()[0]  # other work on the machine slows fsync and decoding
    rng = np.random.default_rng(0)
    views = brisk_views(rng)
    desc_bytes = views[0].descriptors.nbytes
    with tempfile.TemporaryDirectory(dir=args.workdir) as tmp:
        workdir = FilePath(tmp)
        appends = bench_appends(views, args.appends, workdir)
        read = bench_read(views, args.nodes, workdir, args.repeats)
    result = {
        "features_per_node": N_FEATURES,
        "photographs": len(views),
        "descriptor_bytes_per_node": desc_bytes,
        "other_bytes_per_node": round(appends["bytes_per_node"] - desc_bytes, 1),
        "thumbnail_png_bytes_80x60": thumbnail_bytes(),
        "append": appends,
        "read": read,
        "load_average_1min_before_after": [round(load_before, 2), round(os.getloadavg()[0], 2)],
        "cpus": os.cpu_count(),
        "sqlite": sqlite3.sqlite_version,
        "python": platform.python_version(),
        "machine": platform.machine(),
    }
    result["provenance"] = provenance(LOAD_AT_START)
    text = json.dumps(result, indent=2)
    print(text)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "pathmap.json").write_text(text + "\n")


if __name__ == "__main__":
    main()
