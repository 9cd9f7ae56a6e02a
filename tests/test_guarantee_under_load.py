"""Guarantee 6 — under load: with frames arriving faster than they can be processed, the loop
stays real-time: the newest frame wins (``snapnav.runtime.realtime.LatestFrame``), drops are
counted, and the age of the frame being acted on stays bounded instead of growing like a queue's
backlog.

A producer thread renders synthetic views of the point world from the robot's current pose as
fast as it can (stamped with the wall clock); the consumer takes the newest, steps the Navigator
and moves the robot by what it commanded. The long run (20,000+ frames, memory) is
``bench/soak.py``.
"""

from __future__ import annotations

import itertools
import math
import threading
import time

import numpy as np

import snapnav
from snapnav.core.navigator import Navigator, NavigatorConfig
from snapnav.core.path import MapMetadata, TaughtPath
from snapnav.core.supervisor import SupervisorState, Trigger
from snapnav.core.view import View
from snapnav.runtime.realtime import LatestFrame
from synthetic_world import PointWorld, Unicycle

CAM = snapnav.kinect_camera()
RUN_S = 2.5


def taught(world: PointWorld) -> TaughtPath:
    nav = Navigator(CAM, NavigatorConfig(variant="dense"))
    path = TaughtPath(MapMetadata(camera=CAM, variant="dense"))
    robot = Unicycle()
    nav.start_teach(path)
    for k in range(80):
        out = nav.teach_step(world.view(*robot.pose, stamp=0.1 * k), (0.3, 0, 0, 0, 0, 0.05))
        robot.move(out.command.twist_robot[0], out.command.twist_robot[5], 0.1)
    nav.stop_teach()
    return path


def test_newest_frame_wins_and_the_loop_stays_real_time() -> None:
    world = PointWorld(CAM)
    path = taught(world)
    robot = Unicycle(0.0, 0.05, 0.0)
    box: LatestFrame[View] = LatestFrame()
    stop = threading.Event()
    t0 = time.monotonic()

    def produce() -> None:  # a camera far faster than the loop
        while not stop.is_set():
            box.put(world.view(*robot.pose, stamp=time.monotonic() - t0))
            time.sleep(0.0002)

    nav = Navigator(CAM, NavigatorConfig(variant="dense"))
    nav.start_repeat(path, localize=False)
    producer = threading.Thread(target=produce, daemon=True)
    producer.start()
    ages, stamps, step_s, states = [], [], [], []
    last = math.nan
    try:
        while time.monotonic() - t0 < RUN_S:
            frame = box.take(timeout=1.0)
            assert frame is not None
            assert frame.stamp is not None
            ages.append(time.monotonic() - t0 - frame.stamp)  # how old the acted-on frame is
            started = time.perf_counter()
            out = nav.step(frame)
            step_s.append(time.perf_counter() - started)
            assert not any(e.trigger is Trigger.FRAME_REJECTED for e in out.events)
            assert np.all(np.isfinite(out.command.twist_robot))
            dt = frame.stamp - last if math.isfinite(last) else 0.0
            robot.move(float(out.command.twist_robot[0]), float(out.command.twist_robot[5]), dt)
            stamps.append(frame.stamp)
            states.append(out.state)
            last = frame.stamp
    finally:
        stop.set()
        producer.join(timeout=5)
    stats = box.stats
    left = 1 if box.take(timeout=0.0) is not None else 0
    assert stats.put == stats.taken + stats.dropped + left  # every frame accounted for
    assert stats.taken == len(stamps)
    assert stats.dropped > stats.taken  # the camera really was faster than the loop
    assert all(b > a for a, b in itertools.pairwise(stamps))  # always newer
    # real-time: the frame acted on is never older than about one step (plus the time to render
    # one view), and it does not grow over the run — a queue would have fallen seconds behind
    slowest = max(step_s)
    assert max(ages) < slowest + 0.1, (max(ages), slowest)
    quarter = len(ages) // 4
    assert np.median(ages[-quarter:]) < np.median(ages[:quarter]) + 0.02
    # a FIFO consumed at the same rate would end holding put − taken frames, i.e. that many
    # camera periods (RUN_S / put) of latency
    fifo_latency_s = (stats.put - stats.taken) * RUN_S / stats.put
    assert fifo_latency_s > 5 * max(ages)
    assert SupervisorState.LOST not in states
    assert robot.x > 0.2  # and it drove along the path meanwhile
