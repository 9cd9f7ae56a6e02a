"""Benchmark of the whole repeat step per camera frame: describe, home, supervisor, arbiter.

A dense path is taught along a strip of photographs (``bench/localize.py``'s strip: a camera
sliding 5 px per frame), then repeated by feeding ``Navigator.step`` frames taken between the
taught ones (small rotation, scale, gain and noise changes). Three ways of running the loop:

- ``serial``: ``nav.step(Frame)`` — describe and everything else on one thread, one frame at a
  time: the latency of one step.
- ``pipelined``: ``snapnav.runtime.realtime.DescribePipeline`` describes frame t+1 on a worker
  thread while the caller homes frame t (``nav.step(View)``): the sustained rate on both cores.
- ``camera``: a producer thread delivers frames at the camera's rate (30 Hz, the Kinect's) into
  ``snapnav.runtime.realtime.LatestFrame``; the control loop takes the newest frame each time it is
  free: frames handled, frames dropped, and the age of each frame when its command was ready.

Figures per detector (BRISK defaults, ORB): median and p95 latency, Hz, drops.

    .venv/bin/python bench/frame_rate.py          # writes bench/results/frame_rate.json

A benchmark, never a test: it asserts nothing and reports what it measured.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import threading
import time
from pathlib import Path as FilePath
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

import snapnav
from snapnav.core.features import FeatureConfig
from snapnav.core.homing import HomingConfig
from snapnav.core.navigator import Navigator, NavigatorConfig
from snapnav.core.path import MapMetadata, TaughtPath
from snapnav.core.view import View
from snapnav.runtime.realtime import DescribePipeline, LatestFrame

sys.path.insert(0, str(FilePath(__file__).resolve().parent))
from localize import STEP_PX, W, query_image, strip

RESULTS = FilePath(__file__).resolve().parent / "results" / "frame_rate.json"


def _stats(seconds: list[float]) -> dict[str, float]:
    a = np.asarray(seconds) * 1e3
    return {"median_ms": float(np.median(a)), "p95_ms": float(np.percentile(a, 95)),
            "max_ms": float(a.max()), "hz_at_median": float(1e3 / np.median(a))}  # fmt: skip


def _teach(camera: snapnav.CameraModel, cfg: NavigatorConfig, big: NDArray[np.uint8],
           n_nodes: int) -> TaughtPath:  # fmt: skip
    nav = Navigator(camera, cfg)
    path = TaughtPath(MapMetadata(camera=camera, feature_type=cfg.homing.features.type))
    nav.start_teach(path)
    for i in range(n_nodes):
        x = i * STEP_PX
        nav.teach_step(snapnav.Frame(np.ascontiguousarray(big[:, x : x + W]), i / 30.0),
                       (0.15, 0, 0, 0, 0, 0))  # fmt: skip
    nav.stop_teach()
    return path


def run(detector: str, n_frames: int, seed: int) -> dict[str, Any]:
    camera = snapnav.CameraModel(
        fx=525.0, fy=525.0, cx=319.5, cy=239.5, width=W, height=640 * 3 // 4
    )
    feats = FeatureConfig(detector)
    cfg = NavigatorConfig(variant="dense", homing=HomingConfig(features=feats), thumbnail_px=None)
    n_nodes = n_frames + 20
    big = strip(n_nodes)
    path = _teach(camera, cfg, big, n_nodes)
    rng = np.random.default_rng(seed)
    frames = [query_image(big, (i + rng.uniform(0.2, 0.8)) * STEP_PX, rng) for i in range(n_frames)]

    # serial: one frame at a time, describe inside the step
    nav = Navigator(camera, cfg)
    nav.start_repeat(path, localize=False)
    serial: list[float] = []
    for i, img in enumerate(frames):
        t0 = time.perf_counter()
        nav.step(snapnav.Frame(img, 100.0 + i / 30.0))
        serial.append(time.perf_counter() - t0)

    # pipelined: describe t+1 while homing t
    nav = Navigator(camera, cfg)
    nav.start_repeat(path, localize=False)

    def describe(k: int) -> View:
        return nav.homing.describe(frames[k], None, 200.0 + k / 30.0)

    pipelined: list[float] = []
    t_start = time.perf_counter()
    with DescribePipeline(describe) as pipe:
        pipe.submit(0)
        for k in range(n_frames):
            t0 = time.perf_counter()
            view = pipe.result()
            if k + 1 < n_frames:
                pipe.submit(k + 1)
            nav.step(view)
            pipelined.append(time.perf_counter() - t0)
    pipelined_hz = n_frames / (time.perf_counter() - t_start)

    # camera at 30 Hz into a newest-frame-wins mailbox
    nav = Navigator(camera, cfg)
    nav.start_repeat(path, localize=False)
    box: LatestFrame[tuple[int, float]] = LatestFrame()

    def camera_thread() -> None:
        period = 1.0 / 30.0
        t_next = time.perf_counter()
        for k in range(n_frames):
            t_next += period
            box.put((k, time.perf_counter()))
            time.sleep(max(0.0, t_next - time.perf_counter()))
        box.close()

    producer = threading.Thread(target=camera_thread)
    ages: list[float] = []
    handled = 0
    producer.start()
    while True:
        item = box.take(timeout=1.0)
        if item is None:
            break
        k, t_put = item
        nav.step(snapnav.Frame(frames[k], 300.0 + k / 30.0))
        ages.append(time.perf_counter() - t_put)
        handled += 1
    producer.join()
    stats = box.stats
    return {
        "detector": detector,
        "frames": n_frames,
        "serial": _stats(serial),
        "pipelined": {**_stats(pipelined), "sustained_hz": pipelined_hz},
        "camera_30hz": {
            "handled": handled,
            "dropped": stats.dropped,
            "frame_age_at_command": _stats(ages),
        },
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=FilePath, default=RESULTS)
    args = ap.parse_args(argv)
    out: dict[str, Any] = {
        "machine": {"cpus": os.cpu_count(), "python": sys.version.split()[0],
                    "platform": platform.platform(), "opencv": cv2.__version__,
                    "load_avg_start": os.getloadavg()},
        "runs": [],
    }  # fmt: skip
    for det in ("brisk", "orb"):
        r = run(det, args.frames, args.seed)
        out["runs"].append(r)
        s, p, c = r["serial"], r["pipelined"], r["camera_30hz"]
        print(f"{det:>5}: serial {s['median_ms']:.1f} ms (p95 {s['p95_ms']:.1f}, "
              f"{s['hz_at_median']:.0f} Hz); pipelined {p['sustained_hz']:.0f} Hz sustained "
              f"(p95 {p['p95_ms']:.1f} ms); camera 30 Hz: {c['handled']} handled, "
              f"{c['dropped']} dropped")  # fmt: skip
    out["machine"]["load_avg_end"] = os.getloadavg()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
