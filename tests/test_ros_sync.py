"""The node's image/depth/camera-info synchronizer (snapnav.ros.sync): the sets it forms are
those of message_filters' ApproximateTimeSynchronizer (Debian's python3-message-filters, the
real one), message for message, and it releases an image whose depth never comes."""

from __future__ import annotations

import random
import sys
from types import SimpleNamespace
from typing import Any

import pytest

from snapnav.io.messages import seconds_to_sec_nsec
from snapnav.ros.sync import ApproximateSync

DIST_PACKAGES = "/usr/lib/python3/dist-packages"
SLOP_S = 0.02


def _msg(role: str, t: float) -> SimpleNamespace:
    sec, nsec = seconds_to_sec_nsec(t)
    return SimpleNamespace(role=role, t=t, header=SimpleNamespace(stamp=(sec, nsec)))


def driver_stream(seed: int, n: int = 150, hz: float = 30.0) -> list[SimpleNamespace]:
    """What an RGB-D driver delivers: per capture an image, a depth image a few ms off and a
    camera info with the image's stamp, each topic in order, the topics interleaved at random
    (up to a frame late); some depth images and infos are lost."""
    rng = random.Random(seed)
    arrivals: list[tuple[float, SimpleNamespace]] = []
    last: dict[str, float] = {}
    for k in range(n):
        t = 100.0 + k / hz + rng.uniform(-0.002, 0.002)
        parts = [("image", t), ("depth", t + rng.uniform(-0.006, 0.006)), ("info", t)]
        for role, stamp in parts:
            if role != "image" and rng.random() < 0.1:
                continue  # lost
            # each topic in order (TCPROS), the topics interleaved: up to a frame late
            arrival = max(t + rng.uniform(0.0, 1.2 / hz), last.get(role, -1.0) + 1e-6)
            last[role] = arrival
            arrivals.append((arrival, _msg(role, stamp)))
    arrivals.sort(key=lambda a: a[0])
    return [m for _, m in arrivals]


def snapnav_sets(stream: list[SimpleNamespace]) -> tuple[list[tuple[float, ...]], Any]:
    sync = ApproximateSync(SLOP_S, wait_s=10.0)  # never time out here: compare the matching
    sets = []
    for i, m in enumerate(stream):
        for f in sync.add(m.role, m.t, m, now=0.01 * i):
            if f.depth is not None and f.info is not None:
                sets.append((f.image.t, f.depth.t, f.info.t))
    return sets, sync.stats


def message_filters_sets(stream: list[SimpleNamespace]) -> list[tuple[float, ...]]:
    if DIST_PACKAGES not in sys.path:
        sys.path.append(DIST_PACKAGES)
    message_filters = pytest.importorskip("message_filters")
    rospy = pytest.importorskip("rospy")
    if not rospy.rostime._rostime_initialized:
        rospy.rostime.set_rostime_initialized(True)  # wall clock, no master needed
    inputs = {r: message_filters.SimpleFilter() for r in ("image", "depth", "info")}
    sync = message_filters.ApproximateTimeSynchronizer(list(inputs.values()), 10, SLOP_S)
    sets: list[tuple[float, ...]] = []
    sync.registerCallback(lambda i, d, c: sets.append((i.t, d.t, c.t)))
    for m in stream:
        real = SimpleNamespace(t=m.t, header=SimpleNamespace(stamp=rospy.Time(*m.header.stamp)))
        inputs[m.role].signalMessage(real)
    return sets


@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_the_sets_are_message_filters_sets(seed: int) -> None:
    stream = driver_stream(seed)
    expected = message_filters_sets(stream)
    got, stats = snapnav_sets(stream)
    assert len(expected) > 100
    assert got == expected
    assert stats.complete >= len(expected)


def test_an_image_whose_depth_never_comes_is_released() -> None:
    sync = ApproximateSync(SLOP_S, wait_s=0.1, roles=("depth",))
    assert sync.add("depth", 0.9, "d0", now=0.9) == []
    assert sync.add("image", 1.0, "i1", now=1.0) == []  # waits for its depth
    assert sync.add("depth", 1.001, "d1", now=1.01)[0].depth == "d1"
    assert sync.add("image", 1.033, "i2", now=1.04) == []  # its depth is lost
    (late,) = sync.add("depth", 1.066, "d3", now=1.07)  # cannot come any more: released now
    assert (late.image, late.depth, late.complete) == ("i2", None, False)
    assert sync.add("image", 1.1, "i4", now=1.1) == []
    assert sync.expire(now=1.15) == []
    (timed_out,) = sync.expire(now=1.25)  # waited wait_s
    assert timed_out.image == "i4"
    assert timed_out.depth is None
    assert sync.stats.without_depth == 2
    assert sync.stats.complete == 1


def test_a_partner_that_never_delivers_stops_delaying_frames() -> None:
    sync = ApproximateSync(SLOP_S, wait_s=0.1, absent_s=1.0)
    assert sync.add("image", 1.0, "i0", now=1.0) == []  # the depth camera may be starting
    (first,) = sync.expire(now=1.11)
    assert (first.image, first.depth, first.info) == ("i0", None, None)
    (frame,) = sync.add("image", 2.1, "i1", now=2.1)  # no depth nor info for 1 s: no wait
    assert (frame.image, frame.depth, frame.complete) == ("i1", None, True)
    assert sync.add("depth", 2.2, "d2", now=2.2) == []  # the depth camera is back
    assert sync.add("image", 2.3, "i3", now=2.3) == []  # so images wait for depth again
    assert sync.stats.without_depth == 2
    no_partners = ApproximateSync(SLOP_S, roles=())
    assert no_partners.add("image", 1.0, "i", now=1.0)[0].image == "i"


def test_bad_parameters_are_refused() -> None:
    from snapnav.errors import SnapnavError

    with pytest.raises(SnapnavError, match="slop"):
        ApproximateSync(0.0)
    with pytest.raises(SnapnavError, match="roles"):
        ApproximateSync(0.02, roles=("thermal",))
