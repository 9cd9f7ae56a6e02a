"""Soak run: tens of thousands of frames through the Navigator, memory sampled along the way.

A camera thread renders synthetic views of the test suite's point world (``tests/synthetic_world``)
from the robot's current pose, faster than the loop can use them, into a
``snapnav.runtime.realtime.LatestFrame`` mailbox (newest frame wins; overwritten frames are counted
as drops). The loop takes the newest frame, steps the Navigator (homing, supervisor, arbiter, robot
model) and moves a unicycle robot by the command over the frame's time step. The robot repeats a
taught dense path over and over: every time a repeat ends (FINISHED, or LOST) it is put back at
the start and the repeat starts again, localizing on its first frame.

Memory: the resident set (VmRSS) and its peak (VmHWM) from ``/proc/self/status`` every
``--sample-every`` frames; the slopes are least-squares lines through the samples after the first
10 % of the run (warm-up: caches, OpenCV and NumPy buffers) and through the second half, in KB
per 1,000 frames. The run's own bookkeeping (step times, frame ages) is preallocated, so that it
does not show up as growth. ``--trace`` adds tracemalloc's count of Python heap growth over the
second half (whether any growth is Python objects or the C allocator's).

    .venv/bin/python bench/soak.py                    # 20,000 frames, bench/results/soak.json
    .venv/bin/python bench/soak.py --frames 2000      # a quick look
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import resource
import sys
import threading
import time
import tracemalloc
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

import snapnav  # noqa: E402
from provenance import load_average, provenance  # noqa: E402
from snapnav.core.navigator import Navigator, NavigatorConfig  # noqa: E402
from snapnav.core.path import MapMetadata, TaughtPath  # noqa: E402
from snapnav.core.supervisor import SupervisorState  # noqa: E402
from snapnav.core.view import View  # noqa: E402
from snapnav.runtime.realtime import LatestFrame  # noqa: E402
from synthetic_world import PointWorld, Unicycle  # noqa: E402

#: The load average when the benchmark started (its results record it beside the end's).
LOAD_AT_START = load_average()


def proc_status_kb(field: str) -> int:
    """A ``/proc/self/status`` field in kB (VmRSS, VmHWM); falls back to getrusage's peak."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(field + ":"):
                    return int(line.split()[1])
    except OSError:
        pass
    return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)


def teach(world: PointWorld, camera: snapnav.CameraModel) -> TaughtPath:
    """8 s of a gentle left curve at 0.3 m/s, every frame a node (dense)."""
    nav = Navigator(camera, NavigatorConfig(variant="dense"))
    path = TaughtPath(MapMetadata(camera=camera, variant="dense"))
    robot = Unicycle()
    nav.start_teach(path)
    for k in range(80):
        wz = 0.06 if 10 <= k < 60 else 0.0
        out = nav.teach_step(world.view(*robot.pose, stamp=0.1 * k), (0.3, 0, 0, 0, 0, wz))
        robot.move(out.command.twist_robot[0], out.command.twist_robot[5], 0.1)
    nav.stop_teach()
    return path


def slope_kb_per_1k(samples: list[tuple[int, int]]) -> float:
    """Least-squares slope of RSS (kB) against frames, per 1,000 frames."""
    if len(samples) < 2:
        return math.nan
    x = np.array([s[0] for s in samples], dtype=np.float64)
    y = np.array([s[1] for s in samples], dtype=np.float64)
    return float(np.polyfit(x, y, 1)[0] * 1000.0)


def run(frames: int, sample_every: int, camera_hz: float, trace: bool) -> dict[str, Any]:
    camera = snapnav.kinect_camera()
    world = PointWorld(camera)
    path = teach(world, camera)
    robot = Unicycle()
    box: LatestFrame[View] = LatestFrame()
    stop = threading.Event()
    t0 = time.monotonic()
    period = 1.0 / camera_hz

    def produce() -> None:
        next_t = time.monotonic()
        while not stop.is_set():
            box.put(world.view(*robot.pose, stamp=time.monotonic() - t0))
            next_t += period
            time.sleep(max(0.0, next_t - time.monotonic()))

    nav = Navigator(camera, NavigatorConfig(variant="dense"))
    nav.start_repeat(path, localize=True)
    producer = threading.Thread(target=produce, daemon=True, name="camera")
    producer.start()
    samples: list[tuple[int, int]] = [(0, proc_status_kb("VmRSS"))]  # frames / sample_every
    step_s = np.zeros(frames)  # preallocated: the run's own bookkeeping must not grow
    ages = np.zeros(frames)
    repeats = {"finished": 0, "lost": 0}
    rejected = 0
    last = math.nan
    console = Console()
    columns = (
        TextColumn("[bold]soak"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
        TextColumn("{task.fields[info]}"),
    )  # fmt: skip
    try:
        with Progress(*columns, console=console) as progress:
            task = progress.add_task("frames", total=frames, info="")
            for i in range(1, frames + 1):
                frame = box.take(timeout=5.0)
                if frame is None or frame.stamp is None:
                    raise RuntimeError("the camera thread stopped producing frames")
                ages[i - 1] = time.monotonic() - t0 - frame.stamp
                started = time.perf_counter()
                out = nav.step(frame)
                step_s[i - 1] = time.perf_counter() - started
                twist = out.command.twist_robot
                if not (np.all(np.isfinite(twist)) and np.all(np.isfinite(out.command.actuators))):
                    raise AssertionError(f"frame {i}: command not finite: {twist}")
                rejected += sum(e.trigger.name == "FRAME_REJECTED" for e in out.events)
                dt = frame.stamp - last if math.isfinite(last) else 0.0
                robot.move(float(twist[0]), float(twist[5]), dt)
                last = frame.stamp
                if out.state in (SupervisorState.FINISHED, SupervisorState.LOST):
                    repeats["finished" if out.state is SupervisorState.FINISHED else "lost"] += 1
                    robot.x, robot.y, robot.theta = 0.0, 0.0, 0.0  # back to the start
                    nav.start_repeat(path, localize=True)
                if trace and i == frames // 2:  # Python's own heap over the second half
                    tracemalloc.start(5)
                    traced_start = tracemalloc.take_snapshot()
                if i % sample_every == 0:
                    samples.append((i, proc_status_kb("VmRSS")))
                    mb = samples[-1][1] / 1024
                    progress.update(
                        task, completed=i,
                        info=f"RSS {mb:.1f} MB  drops {box.stats.dropped}  repeats {repeats}",
                    )  # fmt: skip
            progress.update(task, completed=frames)
    finally:
        stop.set()
        producer.join(timeout=5)
    wall = time.monotonic() - t0
    traced: dict[str, Any] | None = None
    if trace:
        diff = tracemalloc.take_snapshot().compare_to(traced_start, "lineno")
        tracemalloc.stop()
        traced = {
            "python_heap_growth_kb_second_half": round(sum(d.size_diff for d in diff) / 1024, 1),
            "top": [f"{d.traceback[0].filename}:{d.traceback[0].lineno} {d.size_diff} B"
                    for d in diff[:5]],
        }  # fmt: skip
    stats = box.stats
    warm = [s for s in samples if s[0] >= 0.1 * frames]
    step_sorted = np.sort(step_s)
    return {
        "frames": frames,
        "frames_produced": stats.put,
        "frames_dropped": stats.dropped,
        "frames_rejected": rejected,
        "camera_hz": camera_hz,
        "wall_s": round(wall, 2),
        "throughput_fps": round(frames / wall, 1),
        "step_ms": {
            "median": round(1e3 * float(np.median(step_s)), 3),
            "p95": round(1e3 * float(step_sorted[int(0.95 * len(step_sorted))]), 3),
            "max": round(1e3 * float(step_sorted[-1]), 3),
        },
        "frame_age_ms": {
            "median": round(1e3 * float(np.median(ages)), 3),
            "max": round(1e3 * float(ages.max()), 3),
        },
        "repeats": repeats,
        "path_nodes": len(path),
        "rss_mb": {
            "start": round(samples[0][1] / 1024, 2),
            "after_warmup": round(warm[0][1] / 1024, 2) if warm else None,
            "final": round(samples[-1][1] / 1024, 2),
            "peak_vmhwm": round(proc_status_kb("VmHWM") / 1024, 2),
        },
        "rss_slope_kb_per_1k_frames_after_warmup": round(slope_kb_per_1k(warm), 3),
        "rss_slope_kb_per_1k_frames_second_half": round(
            slope_kb_per_1k([s for s in samples if s[0] >= frames // 2]), 3
        ),
        "rss_growth_mb_second_half": round(
            (samples[-1][1] - next(kb for f, kb in samples if f >= frames // 2)) / 1024, 3
        ),
        "rss_samples": [[f, kb] for f, kb in samples],
        "tracemalloc": traced,
        "load_average_1min_after": round(os.getloadavg()[0], 2),
        "python": platform.python_version(),
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
        "snapnav": getattr(snapnav, "__version__", "?"),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=20_000, help="frames through the Navigator")
    parser.add_argument("--sample-every", type=int, default=500, help="frames between samples")
    parser.add_argument("--camera-hz", type=float, default=1000.0, help="the camera thread's rate")
    parser.add_argument(
        "--trace", action="store_true",
        help="also trace Python's heap (tracemalloc) over the second half (slower)",
    )  # fmt: skip
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "soak.json")
    args = parser.parse_args()
    result = run(args.frames, args.sample_every, args.camera_hz, args.trace)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    result["provenance"] = provenance(LOAD_AT_START)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    summary = {k: v for k, v in result.items() if k != "rss_samples"}
    Console().print_json(json.dumps(summary))
    Console().print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
