"""Approximate-time synchronization of a camera image with its depth image and camera info.

RGB-D drivers publish the colour image, the depth image and the camera info of one capture with
(nearly) the same header stamp, on separate topics, in no guaranteed order. :class:`ApproximateSync`
pairs them by stamp with the rule of ``message_filters.ApproximateTimeSynchronizer`` (ROS 1's
Python implementation, ``tests/test_ros_sync.py`` checks the two agree message for message):

- every message is queued per role (``image``, ``depth``, ``info``), at most ``queue_size`` each;
- when one arrives, the others' queued stamps within ``slop_s`` of it are candidates, nearest
  first; the first combination whose stamps spread less than ``slop_s`` is a set: it is emitted
  and its messages leave the queues.

Unlike ``message_filters``, an image never waits forever for partners that do not come:

- a role is awaited while it delivers: from the start, and until it has sent nothing for
  ``absent_s`` (1 s) of node clock — a depth topic nobody publishes, or a depth camera that
  died, delays frames by at most ``wait_s`` for one second, then not at all until it is back;
- an image is released with the partners it has (possibly none) as soon as a partner can no
  longer arrive — that role's newest stamp is more than ``slop_s`` after the image's, and
  messages of one topic arrive in order — or at the latest ``wait_s`` of node clock after the
  image arrived. These frames are counted (:attr:`SyncStats.without_depth`);
- an image older than one just emitted is dropped (newest frame wins; counted as superseded).

Stamps are integer nanoseconds internally, as ``rospy.Time`` compares them, so boundary cases
agree with ``message_filters`` exactly. Pure and single-threaded: the caller holds a lock.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any

from snapnav.errors import SnapnavError

ROLES = ("image", "depth", "info")
PARTNERS = ("depth", "info")


@dataclass(frozen=True, eq=False)
class SyncedFrame:
    """An image with the depth and camera info taken with it (None where none matched).

    ``stamp`` is the image's stamp (s), ``arrived`` the node clock when the image arrived and
    ``complete`` whether every awaited partner was found within the slop.
    """

    image: Any
    depth: Any | None
    info: Any | None
    stamp: float
    arrived: float
    complete: bool


@dataclass
class SyncStats:
    """Counts of an :class:`ApproximateSync`: sets emitted complete, images released without
    depth (the depth never came within the slop) or without camera info, images superseded by a
    newer set, and messages pushed out of a full queue."""

    complete: int = 0
    without_depth: int = 0
    without_info: int = 0
    superseded: int = 0
    overflow: int = 0


@dataclass
class _Entry:
    msg: Any
    arrived: float


class ApproximateSync:
    """Pairs images with depth and camera info by stamp (see the module docstring).

    ``roles`` are the partner roles in use (``"depth"``, ``"info"``; an empty topic leaves one
    out). ``slop_s`` > 0 is the largest stamp difference within a set; ``wait_s`` ≥ 0 is the
    longest an image waits (node clock) for partners that may still come.
    """

    def __init__(
        self,
        slop_s: float = 0.02,
        wait_s: float = 0.1,
        roles: tuple[str, ...] = PARTNERS,
        queue_size: int = 10,
        absent_s: float = 1.0,
    ) -> None:
        if not (math.isfinite(slop_s) and slop_s > 0):
            raise SnapnavError(f"sync slop must be a positive number of seconds, got {slop_s!r}")
        if not (math.isfinite(wait_s) and wait_s >= 0):
            raise SnapnavError(f"sync wait must be >= 0 seconds, got {wait_s!r}")
        unknown = set(roles) - set(PARTNERS)
        if unknown:
            raise SnapnavError(f"unknown sync roles {sorted(unknown)}; use {PARTNERS}")
        self.slop_ns = round(slop_s * 1e9)
        self.wait_s = wait_s
        self.queue_size = queue_size
        self.roles = ("image", *[r for r in PARTNERS if r in roles])
        self._queues: dict[str, dict[int, _Entry]] = {r: {} for r in self.roles}
        self.absent_s = absent_s
        self._newest: dict[str, int] = {}  # role -> newest stamp seen (ns)
        self._arrival: dict[str, float] = {}  # role -> node clock of its last message
        self._start: float | None = None  # node clock of the first message
        self._emitted_ns = -1  # stamp of the newest image emitted
        self.stats = SyncStats()

    # -- inputs ----------------------------------------------------------------------------------
    def add(self, role: str, stamp: float, msg: Any, now: float) -> list[SyncedFrame]:
        """Queue ``msg`` of ``role`` stamped ``stamp`` (s) that arrived at ``now``; returns the
        frames this completes or releases, oldest first."""
        if role not in self._queues:
            return []
        t = round(stamp * 1e9)
        queue = self._queues[role]
        queue[t] = _Entry(msg, now)
        while len(queue) > self.queue_size:
            oldest = min(queue)
            if role == "image":
                self.stats.superseded += 1
            else:
                self.stats.overflow += 1
            del queue[oldest]
        self._newest[role] = max(self._newest.get(role, t), t)
        self._arrival[role] = now
        if self._start is None:
            self._start = now
        out: list[SyncedFrame] = []
        found = self._match(role, t, now)
        if found is not None:
            out.extend(self._emit(found, complete=True))
        out.extend(self.expire(now))
        return out

    def expire(self, now: float) -> list[SyncedFrame]:
        """Release the images whose partners can no longer come, or waited ``wait_s``."""
        out: list[SyncedFrame] = []
        for t in sorted(self._queues["image"]):
            entry = self._queues["image"].get(t)
            if entry is None:
                continue
            awaited = self._awaited(now)
            hopeless = any(
                self._newest.get(r, -1) > t + self.slop_ns and not self._near(r, t) for r in awaited
            )
            if not awaited or hopeless or now - entry.arrived >= self.wait_s:
                out.extend(self._emit(self._partial(t), complete=not awaited))
        return out

    def next_deadline(self) -> float | None:
        """The node-clock time the oldest waiting image is released at the latest (None: none)."""
        q = self._queues["image"]
        if not q:
            return None
        return min(e.arrived for e in q.values()) + self.wait_s

    # -- matching --------------------------------------------------------------------------------
    def _awaited(self, now: float) -> list[str]:
        """The partner roles an image waits for: those that delivered within ``absent_s``
        (counted from the first message for a role that never delivered)."""
        start = self._start if self._start is not None else now
        return [r for r in self.roles[1:] if now - self._arrival.get(r, start) < self.absent_s]

    def _near(self, role: str, t: int) -> list[int]:
        """Queued stamps of ``role`` within the slop of ``t``, nearest first."""
        cands = [s for s in self._queues[role] if abs(s - t) <= self.slop_ns]
        return sorted(cands, key=lambda s: abs(s - t))

    def _match(self, role: str, t: int, now: float) -> dict[str, int] | None:
        """message_filters' rule: the first combination around the new message with a spread
        below the slop, over the image and the awaited roles."""
        roles = ["image", *self._awaited(now)]
        if role not in roles:
            return None
        others = [r for r in roles if r != role]
        cands = []
        for r in others:
            near = self._near(r, t)
            if not near:
                return None
            cands.append(near)
        for combo in itertools.product(*cands):
            stamps = {role: t, **dict(zip(others, combo, strict=True))}
            if max(stamps.values()) - min(stamps.values()) < self.slop_ns:
                return stamps
        return None

    def _partial(self, t: int) -> dict[str, int]:
        """The image at ``t`` with whichever partners lie within the slop of it (nearest)."""
        stamps = {"image": t}
        for r in self.roles[1:]:
            near = self._near(r, t)
            if near:
                stamps[r] = near[0]
        return stamps

    def _emit(self, stamps: dict[str, int], complete: bool) -> list[SyncedFrame]:
        t = stamps["image"]
        entries = {r: self._queues[r].pop(s) for r, s in stamps.items()}
        image = entries["image"]
        out: list[SyncedFrame] = []
        if t <= self._emitted_ns:  # older than a frame already out: newest frame wins
            self.stats.superseded += 1
            return out
        for older in [s for s in self._queues["image"] if s < t]:
            del self._queues["image"][older]
            self.stats.superseded += 1
        self._emitted_ns = t
        depth, info = entries.get("depth"), entries.get("info")
        if complete:
            self.stats.complete += 1
        if "depth" in self.roles and depth is None:
            self.stats.without_depth += 1
        if "info" in self.roles and info is None:
            self.stats.without_info += 1
        out.append(
            SyncedFrame(
                image=image.msg,
                depth=depth.msg if depth is not None else None,
                info=info.msg if info is not None else None,
                stamp=t * 1e-9,
                arrived=image.arrived,
                complete=complete,
            )
        )
        return out
