"""Benchmark of the whole repeat step per camera frame: describe, home, supervisor, arbiter.

The frames are rendered (``bench/sequences.py``): a dense path taught in the simulator
(``office`` at a Kinect's 30 Hz: 1,300 nodes 1 cm apart; a procedural hall at 10 Hz), and the
frames of a closed-loop repeat of it started 0.15 m and 5° beside the path — parallax, measured
depth, the inlier ratios of a real repeat. For each detector the path is taught again from the
recorded teach frames with that detector, then the recorded repeat frames are fed to a fresh
``Navigator`` (``NavigatorConfig(variant="dense")``, every other option at its default) with
their recorded stamps: the step does all it does in a repeat — the localization on the first
frame, homing to the target node (with the snapshot's far-point depths triangulated the first
time it homes to a node), the belief's tracking homings, supervisor and arbiter. The frames
are not re-rendered from the navigator's own commands (open loop), so every configuration gets
the same frames.

Three ways of running the loop:

- ``serial``: ``nav.step(Frame)`` — describe and everything else on one thread, one frame at a
  time: the latency of one step. Figures over every frame but the first (the localization,
  reported on its own).
- ``pipelined``: ``snapnav.runtime.realtime.DescribePipeline`` describes frame t+1 on a worker
  thread while the caller homes frame t (``nav.step(View)``): the sustained rate on both cores.
- ``camera``: a producer thread delivers frames at 30 Hz into
  ``snapnav.runtime.realtime.LatestFrame``; the control loop takes the newest frame each time it is
  free: frames handled, frames dropped, and the age of each frame when its command was ready.

    .venv/bin/python bench/frame_rate.py          # writes bench/results/frame_rate.json

A benchmark, never a test: it asserts nothing and reports what it measured.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from pathlib import Path as FilePath
from typing import Any

import numpy as np

import snapnav
from snapnav.core.features import FeatureConfig
from snapnav.core.homing import HomingConfig
from snapnav.core.navigator import Navigator, NavigatorConfig
from snapnav.core.path import TaughtPath
from snapnav.core.view import View
from snapnav.runtime.realtime import DescribePipeline, LatestFrame

sys.path.insert(0, str(FilePath(__file__).resolve().parent))
import sequences
from provenance import load_average, provenance

RESULTS = FilePath(__file__).resolve().parent / "results" / "frame_rate.json"
DETECTORS = ("fast_brisk", "orb", "brisk")


def _stats(seconds: list[float]) -> dict[str, float]:
    a = np.asarray(seconds) * 1e3
    return {"frames": int(a.size), "median_ms": float(np.median(a)),
            "p95_ms": float(np.percentile(a, 95)), "p99_ms": float(np.percentile(a, 99)),
            "max_ms": float(a.max()), "hz_at_median": float(1e3 / np.median(a))}  # fmt: skip


def config(detector: str) -> NavigatorConfig:
    """The navigator's defaults with ``detector``; no thumbnails (teach only)."""
    feats = FeatureConfig(detector)
    return NavigatorConfig(variant="dense", homing=HomingConfig(features=feats), thumbnail_px=None)


def serial(seq: sequences.Sequence, path: TaughtPath, cfg: NavigatorConfig) -> dict[str, Any]:
    """Every recorded repeat frame through ``nav.step(Frame)``, timed one by one."""
    nav = Navigator(seq.camera, cfg)
    nav.start_repeat(path)
    times: list[float] = []
    states: dict[str, int] = {}
    localizations, homed = 0, 0
    for k in range(len(seq.repeat)):
        frame = seq.repeat.frame(k)
        t0 = time.perf_counter()
        step = nav.step(frame)
        times.append(time.perf_counter() - t0)
        states[step.state.name] = states.get(step.state.name, 0) + 1
        localizations += step.localization is not None
        homed += step.homing is not None and step.homing.ok
        if step.state in (snapnav.SupervisorState.FINISHED, snapnav.SupervisorState.LOST):
            break
    return {
        "first_step_ms": times[0] * 1e3,
        "steps": _stats(times[1:]),
        "frames_fed": len(times),
        "frames_with_localization": localizations,
        "frames_homed_ok": homed,
        "states": states,
        "final_state": nav.state.name,
    }


def pipelined(seq: sequences.Sequence, path: TaughtPath, cfg: NavigatorConfig) -> dict[str, Any]:
    """Describe frame t+1 on a worker thread while frame t is homed."""
    nav = Navigator(seq.camera, cfg)
    nav.start_repeat(path)
    n = len(seq.repeat)

    def describe(k: int) -> View:
        return nav.homing.describe(seq.repeat.images[k], seq.repeat.depths[k], seq.repeat.stamps[k])

    times: list[float] = []
    t_start = time.perf_counter()
    with DescribePipeline(describe) as pipe:
        pipe.submit(0)
        for k in range(n):
            t0 = time.perf_counter()
            view = pipe.result()
            if k + 1 < n:
                pipe.submit(k + 1)
            nav.step(view)
            times.append(time.perf_counter() - t0)
    wall = time.perf_counter() - t_start
    return {**_stats(times[1:]), "sustained_hz": (n - 1) / (wall - times[0])}


def camera(seq: sequences.Sequence, path: TaughtPath, cfg: NavigatorConfig) -> dict[str, Any]:
    """Frames put into a newest-wins mailbox at 30 Hz; the loop takes the newest when free."""
    nav = Navigator(seq.camera, cfg)
    nav.start_repeat(path)
    box: LatestFrame[tuple[int, float]] = LatestFrame()
    n = len(seq.repeat)

    def producer() -> None:
        period = 1.0 / 30.0
        t_next = time.perf_counter()
        for k in range(n):
            t_next += period
            box.put((k, time.perf_counter()))
            time.sleep(max(0.0, t_next - time.perf_counter()))
        box.close()

    thread = threading.Thread(target=producer)
    ages: list[float] = []
    handled = 0
    thread.start()
    while True:
        item = box.take(timeout=2.0)
        if item is None:
            break
        k, t_put = item
        nav.step(seq.repeat.frame(k))
        ages.append(time.perf_counter() - t_put)
        handled += 1
    thread.join()
    return {"frames": n, "handled": handled, "dropped": box.stats.dropped,
            "frame_age_at_command": _stats(ages[1:])}  # fmt: skip


def run(seq: sequences.Sequence, detector: str, modes: tuple[str, ...]) -> dict[str, Any]:
    cfg = config(detector)
    t0 = time.perf_counter()
    path = sequences.teach_path(seq, lambda: Navigator(seq.camera, cfg))
    out: dict[str, Any] = {"detector": detector, "nodes": len(path),
                           "teach_s": time.perf_counter() - t0}  # fmt: skip
    for mode in modes:
        out[mode] = {"serial": serial, "pipelined": pipelined, "camera_30hz": camera}[mode](
            seq, path, cfg
        )
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fresh", action="store_true", help="render the sequences again")
    ap.add_argument("--serial-only", action="store_true", help="only the serial loop")
    ap.add_argument("--out", type=FilePath, default=RESULTS)
    args = ap.parse_args(argv)
    load0 = load_average()
    modes = ("serial",) if args.serial_only else ("serial", "pipelined", "camera_30hz")
    out: dict[str, Any] = {"benchmark": "frame_rate", "sequences": {}, "runs": []}
    for name in sequences.scenarios():
        seq = sequences.get(name, args.fresh)
        out["sequences"][name] = sequences.describe_sequence(seq)
        for det in DETECTORS:
            r = {"sequence": name, **run(seq, det, modes)}
            out["runs"].append(r)
            sr = r["serial"]
            s = sr["steps"]
            line = (
                f"{name:12s} {det:>5}: serial median {s['median_ms']:.1f} ms, p95 "
                f"{s['p95_ms']:.1f}, max {s['max_ms']:.1f} (first step "
                f"{sr['first_step_ms']:.0f} ms, {sr['final_state']})"
            )
            if "pipelined" in r:
                p, c = r["pipelined"], r["camera_30hz"]
                line += (
                    f"; pipelined {p['sustained_hz']:.0f} Hz (p95 {p['p95_ms']:.1f} ms); "
                    f"30 Hz camera: {c['handled']} handled, {c['dropped']} dropped"
                )
            print(line)
    # over both sequences: the figure for the README
    for det in DETECTORS:
        runs = [r for r in out["runs"] if r["detector"] == det]
        out.setdefault("summary", {})[det] = {
            "serial_p95_ms_worst": max(r["serial"]["steps"]["p95_ms"] for r in runs),
            "serial_median_ms_worst": max(r["serial"]["steps"]["median_ms"] for r in runs),
        }
    out["provenance"] = provenance(load0)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
