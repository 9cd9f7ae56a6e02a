"""Keeping up with the camera: newest frame wins, and describing overlaps homing.

Two pieces for the loop that feeds a :class:`snapnav.Navigator` from a live camera:

- :class:`LatestFrame` — a one-slot mailbox. A camera callback ``put``\\ s each frame; the control
  loop ``take``\\ s the newest. A frame that is overwritten before it was taken is a *drop* and is
  counted: when frames come faster than they can be handled, the robot acts on the freshest image
  instead of falling behind a queue.
- :class:`DescribePipeline` — describes frame t+1 on a worker thread while the caller homes frame
  t, so feature extraction (the thesis's bottleneck, 5.1.2 footnote) and homing use both cores.
  OpenCV and NumPy release the GIL in their heavy calls, so threads suffice.

This is an edge module (threads, blocking waits); the core stays single-threaded and pure.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import Generic, TypeVar

T = TypeVar("T")
R = TypeVar("R")


@dataclass(frozen=True)
class MailboxStats:
    """Counts of a :class:`LatestFrame` mailbox: frames put, taken and dropped (overwritten)."""

    put: int
    taken: int
    dropped: int


class LatestFrame(Generic[T]):
    """A thread-safe one-slot mailbox where the newest item wins.

    >>> box: LatestFrame[int] = LatestFrame()
    >>> box.put(1); box.put(2)          # 1 is overwritten before anyone took it: a drop
    >>> box.take(timeout=0.0), box.stats.dropped
    (2, 1)
    """

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._item: T | None = None
        self._has = False
        self._closed = False
        self._put = self._taken = self._dropped = 0

    def put(self, item: T) -> None:
        """Store ``item``, replacing (and counting as dropped) any item not yet taken."""
        with self._cond:
            if self._has:
                self._dropped += 1
            self._item, self._has = item, True
            self._put += 1
            self._cond.notify()

    def take(self, timeout: float | None = None) -> T | None:
        """The newest item, waiting up to ``timeout`` seconds; None on timeout or when closed."""
        with self._cond:
            if not self._has and not self._closed:
                self._cond.wait_for(lambda: self._has or self._closed, timeout)
            if not self._has:
                return None
            item, self._item, self._has = self._item, None, False
            self._taken += 1
            return item

    def close(self) -> None:
        """Wake every waiter; later ``take`` calls return what is left, then None."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()

    @property
    def stats(self) -> MailboxStats:
        with self._cond:
            return MailboxStats(self._put, self._taken, self._dropped)


class DescribePipeline(Generic[T, R]):
    """Run ``describe(frame)`` for the next frame while the caller works on the current one.

    ``submit(frame)`` starts describing in the background and returns at once; ``result()``
    waits for the oldest submitted description. With one frame in flight, describe of frame t+1
    overlaps the caller's homing of frame t::

        pipe = DescribePipeline(homing.describe_frame)
        pipe.submit(first)
        for frame in frames:
            view = pipe.result()
            pipe.submit(frame)        # describe the next while we home this one
            nav.step_view(view)
    """

    def __init__(self, describe: Callable[[T], R], workers: int = 1) -> None:
        self._describe = describe
        self._pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="snapnav-describe")
        self._pending: list[Future[R]] = []

    def submit(self, frame: T) -> None:
        self._pending.append(self._pool.submit(self._describe, frame))

    def result(self) -> R:
        """The oldest pending description (re-raises the describe call's exception)."""
        if not self._pending:
            raise RuntimeError("DescribePipeline.result() called with nothing submitted")
        return self._pending.pop(0).result()

    @property
    def in_flight(self) -> int:
        return len(self._pending)

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)
        self._pending.clear()

    def __enter__(self) -> DescribePipeline[T, R]:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
