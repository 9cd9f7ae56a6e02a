"""A teach run killed with SIGKILL at a random moment keeps every node it reported as committed.

The child process appends nodes as fast as it can and prints each index once ``append`` has
returned; the test kills it at a random moment, then opens the map read-only and checks every
reported node is there with the right content (nodes committed after the last print may be there
too, and must be right as well).
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path as FilePath
from typing import Any

import numpy as np
import pytest

from snapnav.io.pathmap import PathMap

# Shared by the child (run with -c) and this test (exec'd below): node i is fully determined by i.
NODE_SOURCE = '''
import numpy as np
from snapnav.core.view import View

def node_content(i):
    """(view, stamp, command) of node i: a small synthetic view seeded by its index."""
    rng = np.random.default_rng(i)
    n = int(rng.integers(0, 500))  # up to 20 KB: the log is checkpointed within a run
    view = View(
        uv=rng.random((n, 2)) * [639.0, 479.0], size=np.full(n, 12.0, np.float32),
        angle=np.zeros(n, np.float32), response=np.ones(n, np.float32),
        octave=np.zeros(n, np.int32), descriptors=rng.integers(0, 256, (n, 64), dtype=np.uint8),
        depth_m=np.full(n, 2.0), depth_valid=np.ones(n, bool), feature_type="brisk",
        image_width=640, image_height=480,
    )
    return view, 0.01 * i, [0.001 * i, 0.0, 0.0, 0.0, 0.0, -0.002 * i]
'''

CHILD_SOURCE = (
    NODE_SOURCE
    + """
import sys
from snapnav import kinect_camera
from snapnav.core.path import MapMetadata
from snapnav.io.pathmap import PathMap

m = PathMap.create(sys.argv[1], MapMetadata(camera=kinect_camera(), name="killed"))
print("ready", flush=True)
i = 0
while True:
    view, stamp, command = node_content(i)
    m.append(view, stamp, command)
    print(i, flush=True)
    i += 1
"""
)

_namespace: dict[str, Any] = {}
exec(NODE_SOURCE, _namespace)
node_content = _namespace["node_content"]

RUNS = 20


def _teach_and_kill(file: FilePath, delay_s: float, after_ready: bool) -> list[int]:
    """Run a teach child, SIGKILL it ``delay_s`` after it is ready (or after its start)."""
    proc = subprocess.Popen(
        [sys.executable, "-c", CHILD_SOURCE, str(file)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None
    try:
        if after_ready:
            first = proc.stdout.readline()
            assert first == "ready\n", f"child failed to start: {first!r} {proc.stderr.read()!r}"  # type: ignore[union-attr]
        time.sleep(delay_s)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
        # read through the text streams: readline() above may have buffered the first
        # commits, which communicate() (reading the pipes directly) would never return
        out = proc.stdout.read()
        err = proc.stderr.read()  # type: ignore[union-attr]
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL, f"child ended by itself: {err}"
    lines = out.split("\n")[:-1]  # the last piece is empty or an unfinished line
    return [int(s) for s in lines if s != "ready"]


def _check_node(m: PathMap, i: int) -> None:
    view, stamp, command = node_content(i)
    node = m.node(i)
    assert node.stamp == stamp
    np.testing.assert_array_equal(node.command_twist, command)
    assert node.view.n == view.n
    np.testing.assert_array_equal(node.view.descriptors, view.descriptors)
    np.testing.assert_allclose(node.view.uv, view.uv, atol=2.0**-7, rtol=0)


@pytest.mark.slow
def test_sigkill_keeps_every_reported_node(tmp_path: FilePath) -> None:
    rng = np.random.default_rng(2024)
    total_reported = 0
    for run in range(RUNS):
        file = tmp_path / f"teach{run}.snapmap"
        early = run < 2  # two runs die before or while the map is being created
        delay = rng.uniform(0.0, 0.15) if early else rng.uniform(0.0, 0.4)
        reported = _teach_and_kill(file, delay, after_ready=not early)
        assert reported == list(range(len(reported)))
        total_reported += len(reported)
        if not file.exists():
            assert not reported, f"run {run}: map vanished after {len(reported)} commits"
            continue  # killed before the map appeared (it is created atomically)
        with PathMap.open(file) as m:  # read-only, straight after the kill (log still beside it)
            assert len(m) >= len(reported), f"run {run}: lost nodes"
            assert m.metadata.name == "killed"
            for i in range(len(m)):
                _check_node(m, i)
            n_nodes = len(m)
        with PathMap.resume(file):  # the next writer folds the log back into the map
            pass
        assert not file.with_name(file.name + "-wal").exists()
        with PathMap.open(file) as m:
            assert len(m) == n_nodes
            if n_nodes:
                _check_node(m, n_nodes - 1)
    assert total_reported > 10 * RUNS  # the kills really landed in the middle of teach runs
