"""Benchmark of the ROS 1 node on a real ``rosmaster`` (loopback): latency, output rate, depth.

A dense path is taught offline along ``bench/localize.py``'s strip of photographs (640×480); the
node (``python -m snapnav.ros.ros1_node``, a subprocess) repeats it from the first node while
this process plays an RGB-D camera at 30 Hz — per frame a ``rgb8`` image, a ``16UC1`` depth
image and a ``CameraInfo``, all with one stamp, in the order given:

- ``image_first`` / ``depth_first``: a rospy client publishing as a driver does (one stamp per
  capture, the stamp being the publish time on the shared clock);
- ``rosbag``: the same frames written by ``snapnav.io.bags.write_run_bag`` to a ROS 1 bag and
  played with the real ``rosbag play`` (header stamps from the bag, so only the time spent in
  the node — ``age`` — is a latency there).

Measured, after a warm-up: image → ``cmd_vel`` latency (receive time of the node's
``TwistStamped`` copy of ``cmd_vel`` minus the stamp of the image it was computed from: transport
both ways, synchronization and the step), the rate of commands computed from frames and of all
``cmd_vel`` messages, frames dropped (newest frame wins), and depth coverage (frames stepped with
their depth image) from ``/snapnav/diagnostics``.

    .venv/bin/python bench/ros_rate.py               # fast_brisk (default), ORB, BRISK, every order
    .venv/bin/python bench/ros_rate.py --detector orb --order image_first --frames 300

Writes ``bench/results/ros_rate.json`` (with the commit, the command line and the machine, and
each run's 1-minute load average before and after: the node, the camera client and the master
share the machine with whatever else runs, and the numbers move with it).
A benchmark, never a test: it asserts nothing and reports what it measured.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from provenance import git_commit, load_average, provenance

sys.path.insert(0, str(Path(__file__).resolve().parent))
from localize import STEP_PX, W, query_image, strip

DIST_PACKAGES = "/usr/lib/python3/dist-packages"
ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results" / "ros_rate.json"
H = 480
FX = 525.0

#: The load average when the benchmark started (its results record it beside the end's).
LOAD_AT_START = load_average()


def _machine() -> dict[str, Any]:
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    return {
        "python": sys.version.split()[0], "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(), "cpu_count": os.cpu_count(),
        "opencv": cv2.__version__, "load_average_1_5_15": [round(x, 2) for x in load],
    }  # fmt: skip


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _stats(values_s: list[float]) -> dict[str, float]:
    if not values_s:
        return {"n": 0}
    a = np.asarray(values_s) * 1e3
    return {"n": int(a.size), "median_ms": round(float(np.median(a)), 1),
            "p90_ms": round(float(np.percentile(a, 90)), 1),
            "p95_ms": round(float(np.percentile(a, 95)), 1),
            "max_ms": round(float(a.max()), 1)}  # fmt: skip


def _stop(proc: subprocess.Popen[bytes], timeout_s: float = 10.0) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=timeout_s)


# -- the scene ---------------------------------------------------------------------------------
def _config(detector: str) -> str:
    return (
        "variant: dense\n"
        f"homing: {{features: {{type: {detector}}}}}\n"
        f"camera: {{fx: {FX}, fy: {FX}, cx: 319.5, cy: 239.5, width: {W}, height: {H}}}\n"
    )


def _teach(map_path: Path, cfg_path: Path, n_nodes: int, big: Any) -> None:
    """A dense map of the strip's windows (offline: the node only repeats)."""
    import snapnav
    from snapnav.config import read_config
    from snapnav.core.navigator import Navigator
    from snapnav.io.pathmap import PathMap

    settings = read_config(cfg_path)
    assert settings.camera is not None
    nav = Navigator(settings.camera, settings.navigator)
    from snapnav.config import map_metadata

    with PathMap.create(map_path, map_metadata(settings.camera, settings.navigator)) as store:
        nav.start_teach(store)
        for i in range(n_nodes):
            x = i * STEP_PX * 3
            image = np.ascontiguousarray(big[:, x : x + W])
            nav.teach_step(snapnav.Frame(image, 1.0 + i / 10.0), (0.15, 0, 0, 0, 0, 0))
        nav.stop_teach()


def _frames(big: Any, n: int, seed: int) -> list[tuple[Any, Any]]:
    """n (rgb image, depth in mm) pairs moving along the strip."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        grey = query_image(big, 40.0 + i * STEP_PX * 0.5, rng)
        rgb = np.ascontiguousarray(np.dstack([grey, grey, grey]))
        depth = np.full((H, W), 2000, np.uint16)
        depth[:, : W // 8] = 0  # a band without depth, as real sensors have
        out.append((rgb, depth))
    return out


# -- one run -----------------------------------------------------------------------------------
def run(detector: str, order: str, n_frames: int, hz: float, work: Path, env: dict[str, str],
        rospy: Any, big: Any) -> dict[str, Any]:  # fmt: skip
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import Twist, TwistStamped
    from sensor_msgs.msg import CameraInfo, Image

    from snapnav.io.messages import camera_info_fields, to_image_fields

    tag = f"{detector}_{order}"
    load_start = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
    cfg = work / f"{detector}.yaml"
    cfg.write_text(_config(detector))
    map_path = work / f"{detector}.snapmap"
    if not map_path.exists():
        _teach(map_path, cfg, n_nodes=80, big=big)
    warm = int(2 * hz)
    frames = _frames(big, warm + n_frames, seed=3)
    log = (work / f"node_{tag}.log").open("w")
    node = subprocess.Popen(
        [sys.executable, "-m", "snapnav.ros.ros1_node", "__name:=snapnav", f"_config:={cfg}",
         f"_map:={map_path}", "_autostart:=repeat", "_rate_hz:=20.0",
         "_cmd_stamped_topic:=/snapnav/cmd_stamped", "_diagnostics_period_s:=0.5"],
        env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
    )  # fmt: skip
    received: list[tuple[float, float]] = []  # (receive time, stamp)
    cmd_times: list[float] = []
    diags: list[dict[str, str]] = []
    subs = [
        rospy.Subscriber("/snapnav/cmd_stamped", TwistStamped,
                         lambda m: received.append((time.time(), m.header.stamp.to_sec()))),
        rospy.Subscriber("/cmd_vel", Twist, lambda m: cmd_times.append(time.time())),
        rospy.Subscriber("/snapnav/diagnostics", DiagnosticArray,
                         lambda m: diags.append({kv.key: kv.value for kv in m.status[0].values})),
    ]  # fmt: skip
    pubs = {
        "image": rospy.Publisher("/camera/rgb/image_raw", Image, queue_size=2),
        "depth": rospy.Publisher("/camera/depth/image_raw", Image, queue_size=2),
        "info": rospy.Publisher("/camera/rgb/camera_info", CameraInfo, queue_size=2),
    }
    try:
        deadline = time.monotonic() + 60.0
        while not (all(p.get_num_connections() > 0 for p in pubs.values()) and cmd_times):
            if node.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"the node did not come up: see {log.name}")
            time.sleep(0.05)
        info_fields = {k.upper() if len(k) == 1 else k: v for k, v in camera_info_fields(
            _camera()).items()}  # fmt: skip
        published: list[float] = []
        if order == "rosbag":
            t_start, t_end = _play_bag(frames, warm, hz, work, tag, env)
        else:
            t_start, t_end = _publish(frames, warm, hz, order, pubs, info_fields, published,
                                      rospy, to_image_fields)  # fmt: skip
        time.sleep(1.5)  # the last commands and a diagnostics message come in
    finally:
        for s in subs:
            s.unregister()
        for p in pubs.values():
            p.unregister()
        _stop(node)
        log.close()
    frame_stamps = np.sort(np.asarray(published))

    def from_frame(stamp: float) -> bool:  # stamps cross two float conversions: ~1e-7 s apart
        if frame_stamps.size == 0:
            return False
        i = int(np.clip(np.searchsorted(frame_stamps, stamp), 1, frame_stamps.size - 1))
        return bool(min(abs(frame_stamps[i] - stamp), abs(frame_stamps[i - 1] - stamp)) < 1e-5)

    lat = [r - s for r, s in received if from_frame(s)]
    # commands computed from a measured frame (a tick's stamp is the node clock, never a frame's)
    frame_cmds = sorted(r for r, s in received if from_frame(s))
    if order == "rosbag":  # the bag's stamps start at 1 s, the node's ticks are wall time
        frame_cmds = sorted(r for r, s in received if s < 1e6 and t_start <= r <= t_end + 0.5)
    cmd_span = frame_cmds[-1] - frame_cmds[0] if len(frame_cmds) > 1 else math.nan
    span = t_end - t_start
    d = diags[-1] if diags else {}
    return {
        "detector": detector, "order": order, "input_hz": hz, "frames_measured": n_frames,
        "load_average_1m": [round(load_start, 2),
                            round(os.getloadavg()[0], 2) if hasattr(os, "getloadavg") else None],
        "latency_image_to_cmd": _stats(lat) if order != "rosbag" else None,
        "frame_cmd_hz": round((len(frame_cmds) - 1) / cmd_span, 2),
        "frames_commanded": (f"{len(frame_cmds)} of {len(published)}" if published else None),
        "cmd_vel_hz": round(len([t for t in cmd_times if t_start <= t <= t_end]) / span, 2),
        "node_diagnostics": d,
        "depth_coverage_all_frames": (round(int(d.get("frames_with_depth", 0))
                                            / max(int(d.get("frames", 1)), 1), 4)),
        "dropped_mailbox": int(d.get("frames_dropped_mailbox", -1)),
    }  # fmt: skip


def _camera() -> Any:
    import snapnav

    return snapnav.CameraModel(fx=FX, fy=FX, cx=319.5, cy=239.5, width=W, height=H)


def _publish(frames: list[Any], warm: int, hz: float, order: str, pubs: dict[str, Any],
             info_fields: dict[str, Any], published: list[float], rospy: Any,
             to_image_fields: Any) -> tuple[float, float]:  # fmt: skip
    """Publish at ``hz`` on a fixed schedule; returns the measurement window (wall clock)."""
    from sensor_msgs.msg import CameraInfo, Image

    def image_msg(array: Any) -> Any:
        f = to_image_fields(array)
        return Image(height=f.height, width=f.width, encoding=f.encoding,
                     is_bigendian=f.is_bigendian, step=f.step, data=f.data)  # fmt: skip

    msgs = [(image_msg(rgb), image_msg(depth)) for rgb, depth in frames]
    for m, _ in msgs:
        m.encoding = "rgb8"
    period = 1.0 / hz
    t0 = time.monotonic()
    t_start = t_end = 0.0
    for i, (image, depth) in enumerate(msgs):
        target = t0 + i * period
        while (left := target - time.monotonic()) > 0:
            time.sleep(min(left, 0.005))
        stamp = rospy.Time.from_sec(time.time())
        image.header.stamp = depth.header.stamp = stamp
        info = CameraInfo(**info_fields)
        info.header.stamp = stamp
        first, second = (image, depth) if order == "image_first" else (depth, image)
        pubs["image" if first is image else "depth"].publish(first)
        pubs["depth" if first is image else "image"].publish(second)
        pubs["info"].publish(info)
        if i == warm:
            t_start = time.time()
        if i >= warm:
            published.append(stamp.to_sec())
    t_end = time.time()
    return t_start, t_end


def _play_bag(frames: list[Any], warm: int, hz: float, work: Path, tag: str,
              env: dict[str, str]) -> tuple[float, float]:  # fmt: skip
    """The frames as a ROS 1 bag, played by the real ``rosbag play``."""
    import snapnav
    from snapnav.io.bags import write_run_bag

    bag = work / f"{tag}.bag"
    if not bag.exists():
        run_frames = [snapnav.Frame(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), 1.0 + i / hz,
                                    depth) for i, (rgb, depth) in enumerate(frames)]  # fmt: skip
        cam = _camera()
        write_run_bag(bag, run_frames, camera=cam, depth_encoding="16UC1")
    rosbag = shutil.which("rosbag") or "rosbag"
    t_play = time.time()
    subprocess.run([rosbag, "play", "-q", str(bag)], env=env, check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    t_end = time.time()
    return t_play + warm / hz, t_end


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--detector", action="append", choices=["fast_brisk", "orb", "brisk"])
    ap.add_argument("--order", action="append", choices=["image_first", "depth_first", "rosbag"])
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--hz", type=float, default=30.0)
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args(argv)
    detectors = args.detector or ["fast_brisk", "orb", "brisk"]
    orders = args.order or ["image_first", "depth_first", "rosbag"]
    if DIST_PACKAGES not in sys.path:
        sys.path.append(DIST_PACKAGES)
    import rospy

    work = Path(tempfile.mkdtemp(prefix="snapnav_ros_rate_"))
    port = _free_port()
    env = {
        **os.environ,
        "ROS_MASTER_URI": f"http://127.0.0.1:{port}",
        "ROS_HOSTNAME": "127.0.0.1",
        "ROS_HOME": str(work),
        "ROS_LOG_DIR": str(work / "log"),
        "PYTHONPATH": os.pathsep.join([str(ROOT / "src"), os.environ.get("PYTHONPATH", "")]),
    }
    os.environ.update({k: env[k] for k in ("ROS_MASTER_URI", "ROS_HOSTNAME", "ROS_HOME",
                                            "ROS_LOG_DIR")})  # fmt: skip
    master_log = (work / "rosmaster.log").open("w")
    master = subprocess.Popen([shutil.which("rosmaster") or "rosmaster", "--core", "-p", str(port)],
                              env=env, stdout=master_log, stderr=subprocess.STDOUT,
                              start_new_session=True)  # fmt: skip
    runs = []
    try:
        time.sleep(1.5)
        rospy.init_node("snapnav_bench", anonymous=True, disable_signals=True)
        big = strip(400)
        for detector in detectors:
            for order in orders:
                r = run(detector, order, args.frames, args.hz, work, env, rospy, big)
                print(json.dumps({k: v for k, v in r.items() if k != "node_diagnostics"}))
                runs.append(r)
    finally:
        rospy.signal_shutdown("bench done")
        _stop(master)
        master_log.close()
    result = {
        "benchmark": "ros_rate", "commit": git_commit(),
        "command": " ".join([Path(sys.executable).name, *sys.argv]), "machine": _machine(),
        "scene": f"dense repeat of an 80-node strip map, {W}x{H} rgb8 + 16UC1 depth + "
                 f"CameraInfo at {args.hz:g} Hz, node at rate_hz 20",
        "runs": runs,
    }  # fmt: skip
    args.out.parent.mkdir(parents=True, exist_ok=True)
    result["provenance"] = provenance(LOAD_AT_START)
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    print(f"wrote {args.out}")
    shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
