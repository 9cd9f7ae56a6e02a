"""What ``/snapnav/diagnostics`` reports: rates, drops, latency and depth coverage of the node.

:class:`NodeMeter` counts events on the node clock over a sliding window (``window_s``, default
5 s) and :meth:`NodeMeter.report` turns them into :class:`Diagnostics`, a flat set of key/value
pairs (the ``values`` of a ``diagnostic_msgs/DiagnosticStatus``) with a level and a message.
Latency is the node clock when a command is published minus the stamp of the image it was
computed from (meaningful when drivers stamp with the node's clock); ``age`` is the same from the
moment the image arrived (always meaningful: the time spent inside the node).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

OK, WARN, ERROR = 0, 1, 2


@dataclass(frozen=True)
class Diagnostics:
    """One report: ``level`` (0 OK, 1 WARN, 2 ERROR), a one-line ``message`` and ``values``."""

    level: int
    message: str
    values: tuple[tuple[str, str], ...]

    def value(self, key: str) -> str:
        return dict(self.values)[key]


def _rate(times: deque[float], now: float, window_s: float) -> float:
    inside = [t for t in list(times) if now - t <= window_s]  # list(): one atomic copy
    if len(inside) < 2:
        return 0.0
    span = max(inside[-1] - inside[0], 1e-9)
    return (len(inside) - 1) / span


def _pcts(values: deque[tuple[float, float]], now: float, window_s: float) -> list[float]:
    a = np.array([v for t, v in list(values) if now - t <= window_s], dtype=np.float64)
    if a.size == 0:
        return [math.nan] * 3
    return [float(np.median(a)), float(np.percentile(a, 90)), float(a.max())]


class NodeMeter:
    """Sliding-window counters of one node (see the module docstring). Threads append while
    :meth:`report` reads: each deque is copied at once (``list()``) before it is iterated."""

    def __init__(self, window_s: float = 5.0) -> None:
        self.window_s = window_s
        n = 4096
        self.images: deque[float] = deque(maxlen=n)
        self.frames: deque[float] = deque(maxlen=n)
        self.cmds: deque[float] = deque(maxlen=n)
        self.latency: deque[tuple[float, float]] = deque(maxlen=n)
        self.age: deque[tuple[float, float]] = deque(maxlen=n)
        self.depth: deque[tuple[float, float]] = deque(maxlen=n)

    def image(self, now: float) -> None:
        self.images.append(now)

    def frame(self, now: float, stamp: float, arrived: float, with_depth: bool) -> None:
        """A frame was processed and its command published at ``now``."""
        self.frames.append(now)
        self.latency.append((now, now - stamp))
        self.age.append((now, now - arrived))
        self.depth.append((now, 1.0 if with_depth else 0.0))

    def cmd(self, now: float) -> None:
        self.cmds.append(now)

    def report(
        self, now: float, counters: dict[str, int], state: str, expect_depth: bool
    ) -> Diagnostics:
        w = self.window_s
        image_hz, frame_hz, cmd_hz = (_rate(q, now, w) for q in (self.images, self.frames,
                                                                 self.cmds))  # fmt: skip
        lat = _pcts(self.latency, now, w)
        age = _pcts(self.age, now, w)
        cov = [v for t, v in list(self.depth) if now - t <= w]
        coverage = float(np.mean(cov)) if cov else math.nan
        values = [
            ("state", state),
            ("image_hz", f"{image_hz:.2f}"),
            ("frame_hz", f"{frame_hz:.2f}"),
            ("cmd_hz", f"{cmd_hz:.2f}"),
            ("latency_median_ms", f"{lat[0] * 1e3:.1f}"),
            ("latency_p90_ms", f"{lat[1] * 1e3:.1f}"),
            ("latency_max_ms", f"{lat[2] * 1e3:.1f}"),
            ("age_median_ms", f"{age[0] * 1e3:.1f}"),
            ("age_p90_ms", f"{age[1] * 1e3:.1f}"),
            ("depth_coverage", f"{coverage:.3f}"),
            ("window_s", f"{w:g}"),
            *((k, str(v)) for k, v in sorted(counters.items())),
        ]
        level, message = OK, "ok"
        if expect_depth and math.isfinite(coverage) and coverage < 0.9:
            level, message = WARN, f"only {coverage:.0%} of frames had depth"
        if image_hz > 0 and frame_hz < 0.8 * image_hz:
            level, message = WARN, f"processing {frame_hz:.1f} of {image_hz:.1f} images/s"
        return Diagnostics(level, message, tuple(values))
