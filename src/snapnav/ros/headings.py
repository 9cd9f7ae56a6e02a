"""The headings of an IMU / compass topic, looked up by a frame's stamp (ROS-agnostic).

An IMU publishes at 50–400 Hz, a camera at 10–30 Hz, each stamped by its own driver: a frame
gets the heading whose stamp is nearest its own, if that is within ``max_age_s`` (else none:
homing then uses the image alone, ``docs/boat.md``). Messages arriving out of order are kept in
stamp order.
"""

from __future__ import annotations

import bisect
import math
import threading


class HeadingBuffer:
    """The last ``capacity`` (stamp, heading) pairs, thread-safe.

    >>> b = HeadingBuffer(max_age_s=0.05)
    >>> b.add(1.00, 0.10); b.add(1.01, 0.11)
    >>> b.at(1.012), b.at(1.2)
    (0.11, None)
    """

    def __init__(self, max_age_s: float = 0.05, capacity: int = 512) -> None:
        self.max_age_s = max_age_s
        self.capacity = capacity
        self._stamps: list[float] = []
        self._values: list[float] = []
        self._lock = threading.Lock()

    def add(self, stamp: float, heading_rad: float | None) -> None:
        """Keep one reading (a None or non-finite heading or stamp is not kept)."""
        if heading_rad is None or not (math.isfinite(stamp) and math.isfinite(heading_rad)):
            return
        with self._lock:
            i = bisect.bisect_right(self._stamps, stamp)
            self._stamps.insert(i, stamp)
            self._values.insert(i, heading_rad)
            if len(self._stamps) > self.capacity:
                del self._stamps[0], self._values[0]

    def at(self, stamp: float) -> float | None:
        """The heading stamped nearest ``stamp``, None when none is within ``max_age_s``."""
        with self._lock:
            if not self._stamps or not math.isfinite(stamp):
                return None
            i = bisect.bisect_left(self._stamps, stamp)
            best = min(
                (k for k in (i - 1, i) if 0 <= k < len(self._stamps)),
                key=lambda k: abs(self._stamps[k] - stamp),
            )
            if abs(self._stamps[best] - stamp) > self.max_age_s:
                return None
            return self._values[best]

    def clear(self) -> None:
        with self._lock:
            self._stamps.clear()
            self._values.clear()
