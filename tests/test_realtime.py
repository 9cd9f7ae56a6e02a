"""Newest-frame-wins mailbox and the describe pipeline."""

from __future__ import annotations

import threading
import time

import pytest

from snapnav.runtime.realtime import DescribePipeline, LatestFrame


def test_newest_wins_and_drops_are_counted() -> None:
    box: LatestFrame[int] = LatestFrame()
    for i in range(5):
        box.put(i)
    assert box.take(timeout=0) == 4
    assert box.take(timeout=0) is None
    s = box.stats
    assert (s.put, s.taken, s.dropped) == (5, 1, 4)


def test_fast_producer_slow_consumer_stays_fresh() -> None:
    box: LatestFrame[float] = LatestFrame()
    stop = threading.Event()

    def camera() -> None:
        while not stop.is_set():
            box.put(time.perf_counter())
            time.sleep(0.001)

    t = threading.Thread(target=camera)
    t.start()
    ages = []
    try:
        for _ in range(20):
            stamp = box.take(timeout=1.0)
            assert stamp is not None
            ages.append(time.perf_counter() - stamp)
            time.sleep(0.01)  # a consumer ten times slower than the camera
    finally:
        stop.set()
        t.join()
    assert max(ages) < 0.05  # it always got a frame at most a few camera periods old
    assert box.stats.dropped > box.stats.taken  # and the backlog was dropped, not queued


def test_take_times_out_and_close_wakes_waiters() -> None:
    box: LatestFrame[int] = LatestFrame()
    t0 = time.perf_counter()
    assert box.take(timeout=0.05) is None
    assert time.perf_counter() - t0 >= 0.04
    threading.Timer(0.05, box.close).start()
    assert box.take(timeout=5.0) is None


def test_pipeline_preserves_order_and_overlaps() -> None:
    def slow_square(x: int) -> int:
        time.sleep(0.02)
        return x * x

    with DescribePipeline(slow_square) as pipe:
        pipe.submit(0)
        out = []
        t0 = time.perf_counter()
        for i in range(1, 11):
            v = pipe.result()
            pipe.submit(i)
            time.sleep(0.02)  # the caller's own work overlaps the next describe
            out.append(v)
        out.append(pipe.result())
        elapsed = time.perf_counter() - t0
    assert out == [i * i for i in range(11)]
    assert elapsed < 0.38  # serial would be 11·0.02 + 10·0.02 = 0.42 s


def test_pipeline_reraises_and_refuses_empty_result() -> None:
    def boom(_: int) -> int:
        raise ValueError("bad frame")

    with DescribePipeline(boom) as pipe:
        with pytest.raises(RuntimeError):
            pipe.result()
        pipe.submit(1)
        with pytest.raises(ValueError, match="bad frame"):
            pipe.result()
