"""Benchmark: the control loop's frame rate with the monitor page open, against without it.

The ``mini`` scenario is taught once; then its dense repeat runs (the simulator's closed loop,
:func:`snapnav.sim.runner.repeat`, as fast as the machine allows) in these configurations, each
``--rounds`` times in alternating order:

- ``off``: no monitor at all;
- ``0 clients``: the hub and the server running, no page connected;
- ``1 client`` / ``5 clients``: WebSocket clients in another process (as browsers are) that
  read every update and decode every JPEG;
- ``1 stalled client``: a client that connects and then never reads (a vanished browser).

Frame rate = repeat ticks / wall seconds of the loop (rendering, sensor, navigator, dynamics
and the hook). Also: the hub's ``publish`` cost per step on the loop's thread, and the pictures
the server encoded and sent.

    .venv/bin/python bench/monitor.py          # writes bench/results/monitor.json

A benchmark, never a test: it asserts nothing and reports what it measured.
"""

from __future__ import annotations

import argparse
import asyncio
import base64
import json
import os
import platform
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from provenance import git_commit, load_average, provenance

RESULTS = Path(__file__).resolve().parent / "results" / "monitor.json"


# -- the clients (run in a process of their own) ---------------------------------------------------
async def _clients(url: str, n: int) -> None:
    import aiohttp
    import cv2

    async def one(session: aiohttp.ClientSession) -> None:
        async with session.ws_connect(url) as ws:
            async for msg in ws:
                if msg.type == aiohttp.WSMsgType.BINARY and len(msg.data) > 1:
                    buf = np.frombuffer(msg.data, np.uint8, offset=1)
                    cv2.imdecode(buf, cv2.IMREAD_COLOR)
                elif msg.type == aiohttp.WSMsgType.TEXT:
                    json.loads(msg.data)

    async with aiohttp.ClientSession() as session:
        await asyncio.gather(*(one(session) for _ in range(n)))


#: The load average when the benchmark started (its results record it beside the end's).
LOAD_AT_START = load_average()


def _stalled(host: str, port: int) -> None:
    """Connect, finish the WebSocket handshake, then never read again."""
    s = socket.socket()
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    s.connect((host, port))
    key = base64.b64encode(os.urandom(16)).decode()
    s.sendall(
        f"GET /ws HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket\r\n"
        f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n"
        .encode()
    )  # fmt: skip
    s.recv(256)
    time.sleep(3600)


def _client_main(kind: str, url: str, n: int) -> None:
    if kind == "stalled":
        host, port = url.split("//")[1].split("/")[0].split(":")
        _stalled(host, int(port))
    else:
        asyncio.run(_clients(url, n))


# -- the loop --------------------------------------------------------------------------------------


def _machine() -> dict[str, Any]:
    import cv2

    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    return {
        "python": sys.version.split()[0], "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(), "cpu_count": os.cpu_count(),
        "opencv": cv2.__version__, "load_average_1_5_15": [round(x, 2) for x in load],
    }  # fmt: skip


def run(rounds: int) -> dict[str, Any]:
    from snapnav.monitor import MonitorHub
    from snapnav.monitor.loop import RunnerMonitor
    from snapnav.monitor.server import MonitorServer
    from snapnav.sim.runner import repeat, repeat_start, teach, time_limit
    from snapnav.sim.scenarios import make_scenario
    from snapnav.sim.simulation import Simulation

    sc = make_scenario("mini")
    configs = ["off", "0 clients", "1 client", "5 clients", "1 stalled client"]
    out: dict[str, list[dict[str, Any]]] = {c: [] for c in configs}
    with Simulation(sc) as sim:
        taught = teach(sim, ["dense"])
        path, ref = taught.paths["dense"], taught.path_poses()
        limit = time_limit(sc, taught.duration_s)
        for r in range(rounds):
            for config in configs if r % 2 == 0 else configs[::-1]:
                hub = server = proc = None
                hook = None
                if config != "off":
                    hub = MonitorHub(image_hz=10.0)
                    server = MonitorServer(hub, port=0).start()
                    hook = RunnerMonitor(hub)
                    url = f"ws://127.0.0.1:{server.port}/ws"
                    n = {"1 client": 1, "5 clients": 5, "1 stalled client": 1}.get(config, 0)
                    if n:
                        kind = "stalled" if "stalled" in config else "read"
                        proc = subprocess.Popen(
                            [sys.executable, __file__, "--client", kind, url, str(n)]
                        )
                        end = time.monotonic() + 10
                        while hub.clients < n and time.monotonic() < end:
                            time.sleep(0.05)
                t0 = time.perf_counter()
                res = repeat(sim, path, ref, "dense", repeat_start(sc), limit, monitor=hook)
                wall = time.perf_counter() - t0
                ticks = len(res.log.stamps)
                row: dict[str, Any] = {
                    "ticks": ticks,
                    "wall_s": round(wall, 3),
                    "hz": round(ticks / wall, 2),
                    "final_state": res.log.states[-1],
                }
                if hub is not None and server is not None:
                    row.update(
                        clients=hub.clients,
                        publish_us_per_step=round(
                            1e6 * hub.publish_seconds / max(1, hub.published), 1
                        ),
                        pictures_encoded=server.pictures_encoded,
                        encode_ms_per_picture=round(
                            1e3 * server.encode_seconds / max(1, server.pictures_encoded), 2
                        ),
                    )  # fmt: skip
                out[config].append(row)
                print(config, row, flush=True)
                if proc is not None:
                    proc.kill()
                    proc.wait()
                if server is not None:
                    server.close()
    summary = {
        c: {"hz_median": float(np.median([r["hz"] for r in rows])),
            "hz_all": [r["hz"] for r in rows]}
        for c, rows in out.items()
    }  # fmt: skip
    base = summary["off"]["hz_median"]
    for c in summary:
        summary[c]["relative_to_off"] = round(summary[c]["hz_median"] / base, 3)
    return {"summary": summary, "runs": out}


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--client":
        _client_main(sys.argv[2], sys.argv[3], int(sys.argv[4]))
        return
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--rounds", type=int, default=3, help="runs of every configuration")
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args()
    os.environ.setdefault("MUJOCO_GL", "egl")
    from snapnav.sim.simulation import limit_matcher_threads

    limit_matcher_threads(1)
    result = {
        "benchmark": "monitor", "commit": git_commit(),
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
        "machine": _machine(), "scenario": "mini (dense repeat, 320x240, 10 Hz camera)",
        **run(args.rounds),
    }  # fmt: skip
    args.out.parent.mkdir(parents=True, exist_ok=True)
    result["provenance"] = provenance(LOAD_AT_START)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result["summary"], indent=2))


if __name__ == "__main__":
    main()
