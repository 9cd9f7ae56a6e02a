"""Experiences: the taught path seen again under other conditions, and homing to the best one.

A path taught in the morning looks different at dusk or after the leaves came out. Instead of
hoping that one set of snapshots matches every light, a map can keep several *experiences* of
each node (VT&R3's multi-experience idea, on the snapnav map): the privileged one recorded when
the path was taught, and others recorded by later repeat runs under other conditions
(``Navigator.start_repeat(path, experience="dusk")``). Every experience is a :class:`View` of
the node's place, so homing to it is ordinary homing.

**Recording** (:meth:`Experiences.observe`). While a run records experience *E*, each frame that
homes successfully to its target node *k* (with at least ``min_inliers`` inliers) is a candidate
for *k*; of those, the one with the smallest homing magnitude — the frame taken closest to the
node — is written as *E*'s view of *k* when the target moves on (or the run ends), together with
the node's pose relative to that frame, o = (x, y, θ) = ν_R / λ of its homing (eq. 4.6, first
order: :meth:`~snapnav.core.homing.result.HomingResult.pose_error`). Only frames of the
``REPEATING`` state count, so a localization or a double check never records anything.

**Only where the map is weak** (``ExperienceConfig.record_nodes = "weak"``): node *k* is written
only if no frame of the run homed to it — to its taught view or to any experience of it, the
homing :meth:`Experiences.best` chose — with at least ``weak_inliers`` inliers. A node the map
still serves gets nothing; one whose every view has become weak, but whose homing is still good
(``min_inliers`` ≤ n_in < ``weak_inliers``), gets this run's view. **Automatically**
(``ExperienceConfig.auto``): a repeat of a writable path that names no experience records one
of its own, ``auto-1``, ``auto-2``, … (the first free name); a read-only path records nothing
(:attr:`Experiences.recording` is None). It records the weak nodes; and where at least
``whole_run_share`` (a quarter) of the last :data:`WHOLE_RUN_WINDOW` nodes it passed were weak,
that stretch is another appearance and it records every node of it, the served ones of the
window included. Under the taught appearance a few per cent of the nodes are weak and only they
are recorded; under another season whole stretches become the experience. An experience of a
few scattered nodes under another appearance misleads localization: its views look more like
the query than the taught views of the nodes around them, so a neighbour with such a view
outranks the true node (measured on the 10,000-node map: ``docs/appearance.md``), and a
repeat cannot record the nodes the season changed most (their homing has fewer than
``min_inliers`` inliers). So the automatic experiences serve **homing only**: a repeat homes to
them where the taught view is weak (:meth:`Experiences.best`), while localization — the place
index's shortlist and the verification of its candidates (:meth:`Experiences.views`) — uses
the taught views and the named experiences, which a person drives whole. The first repeat under
a new light teaches the map the nodes that light made weak, and the repeats after it home to
them strongly (VT&R3's multi-experience maps, recorded as the robot works).

**Homing** (:meth:`Experiences.best`). The frame is homed to the privileged view first. Only
when that homing is *weak* — failed, or fewer than ``weak_inliers`` inliers — is it also homed to
the node's experience views (at most ``max_per_frame`` of them, those whose past homings had the
most inliers first), and the result with the most inliers is used:

    h* = argmax_{v ∈ {privileged} ∪ experiences(k)} n_in(home(frame, v))   if h_priv is weak

so the robot homes to whichever recorded appearance the present one resembles when the taught
one no longer serves. An experience view was taken a repeat's error away from the node (about
1 cm dense, about 10 cm sparse in the simulator's office), so a homing to it is moved by the
recorded offset: with p_e = (x_e, y_e, θ_e) the experience's pose relative to the robot from its
homing, the node lies at

    p = (x_e + x cos θ_e − y sin θ_e,  y_e + x sin θ_e + y cos θ_e,  θ_e + θ)

and the homing's robot twist becomes λ·p in (vx, vy, ωz) (the other components kept), its
magnitude recomputed (:func:`shifted`). A good privileged homing is still kept: the offset is
only first order. Localization verifies its candidates against every
view of a node and keeps the best place score (:meth:`Experiences.views`,
``homing_curves(alternatives=…)``).
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from snapnav.core.homing.result import DEFAULT_MAGNITUDE_LENGTH_M, HomingResult, homing_magnitude
from snapnav.core.path import Experience, check_experience_name
from snapnav.core.view import View
from snapnav.errors import ConfigError


def shifted(
    result: HomingResult, offset: tuple[float, float, float], magnitude_length_m: float
) -> HomingResult:
    """The homing to an experience view moved to the node by the recorded ``offset`` (the
    module docstring's equation); a failed homing or a zero offset unchanged."""
    if not result.ok or offset == (0.0, 0.0, 0.0):
        return result
    xe, ye, te = result.pose_error()
    ox, oy, ot = offset
    c, s = math.cos(te), math.sin(te)
    x, y, t = xe + c * ox - s * oy, ye + s * ox + c * oy, te + ot
    g = result.gain if (result.gain > 0 and math.isfinite(result.gain)) else 1.0
    twist = np.array(result.twist_robot, dtype=np.float64, copy=True)
    twist[0], twist[1], twist[5] = g * x, g * y, g * t
    magnitude = homing_magnitude(twist, g, magnitude_length_m)
    return dataclasses.replace(result, twist_robot=twist, magnitude=magnitude)


@dataclass(frozen=True)
class ExperienceConfig:
    """``min_inliers``: a frame is recorded only from a homing with at least this many inliers;
    ``weak_inliers``: experiences are homed to only when the privileged view's homing failed or
    has fewer inliers than this; ``max_per_frame``: experience views homed to per frame then;
    ``record_nodes``: ``"all"`` (default) records every node a run can, ``"weak"`` only the
    nodes no view of which gave the run ``weak_inliers`` inliers (module docstring); ``auto``: a
    repeat of a writable path that names no experience records its weak nodes as a new one,
    ``auto-N`` (off by default: a repeat then never writes to its map), and every node it can
    of a stretch where ``whole_run_share`` of the last :data:`WHOLE_RUN_WINDOW` nodes were
    weak: that stretch is another appearance (module docstring); ``localize_auto``: localization
    uses the automatic experiences too (off: measured worse, module docstring)."""

    min_inliers: int = 20
    weak_inliers: int = 60
    max_per_frame: int = 2
    record_nodes: Literal["all", "weak"] = "all"
    auto: bool = False
    whole_run_share: float = 0.25
    localize_auto: bool = False

    def __post_init__(self) -> None:
        if self.min_inliers < 1 or self.max_per_frame < 0 or self.weak_inliers < 0:
            raise ConfigError(
                "experiences need min_inliers ≥ 1, weak_inliers ≥ 0 and max_per_frame ≥ 0"
            )
        if not 0.0 < self.whole_run_share <= 1.0:
            raise ConfigError(
                f"experiences.whole_run_share must be in (0, 1], got {self.whole_run_share}"
            )
        if self.record_nodes not in ("all", "weak"):
            raise ConfigError(
                f"experiences.record_nodes must be 'all' or 'weak', got {self.record_nodes!r}"
            )


#: Prefix of the experiences a repeat records by itself (``ExperienceConfig.auto``).
AUTO_PREFIX = "auto-"
#: An automatic experience judges the appearance over the last this many nodes the run passed.
WHOLE_RUN_WINDOW = 30


def auto_name(names: Sequence[str]) -> str:
    """The first free automatic experience name, ``auto-N`` with N = 1, 2, … not in ``names``.

    >>> auto_name(["dusk", "auto-1", "auto-3"])
    'auto-2'
    """
    taken = set(names)
    k = 1
    while f"{AUTO_PREFIX}{k}" in taken:
        k += 1
    return f"{AUTO_PREFIX}{k}"


def is_auto(name: str) -> bool:
    """Whether ``name`` is an automatic experience's (``auto-N``)."""
    return name.startswith(AUTO_PREFIX)


def _writable(path: Any) -> bool:
    return callable(getattr(path, "add_experience", None)) and getattr(path, "writable", True)


class Experiences:
    """The experiences of the path being repeated: cached views per node, the choice of the
    best one per frame, and the recording of this run as experience ``record`` (None: none)."""

    def __init__(
        self,
        path: Any,
        record: str | None = None,
        config: ExperienceConfig | None = None,
        magnitude_length_m: float = DEFAULT_MAGNITUDE_LENGTH_M,
    ) -> None:
        self.config = config or ExperienceConfig()
        self._length = magnitude_length_m
        self._path = path
        self._record = None if record is None else check_experience_name(record)
        if self._record is not None and not _writable(path):
            raise ConfigError(
                f"recording experience {record!r} needs a writable path (a TaughtPath or a "
                "PathMap opened with PathMap.resume)"
            )
        names = getattr(path, "experience_names", None)
        self.names: list[str] = list(names()) if callable(names) else []
        self._weak_only = self.config.record_nodes == "weak"
        self._whole_share: float | None = None  # auto: the share that makes it a whole run
        if self._record is None and self.config.auto and path is not None and _writable(path):
            self._record, self._weak_only = auto_name(self.names), True
            self._whole_share = self.config.whole_run_share
        self._node: int | None = None  # the target node the run is at
        self._served = False  # some frame homed to it with weak_inliers
        self._passed = 0  # nodes the run has left
        self._weak = 0  # … of which no view served
        self._recent: deque[bool] = deque(maxlen=WHOLE_RUN_WINDOW)  # weak, node by node
        #: served nodes' views of the window not written, until the stretch proves another
        #: appearance
        self._skipped: deque[tuple[int, tuple[int, float, View, tuple[float, float, float]]]] = (
            deque()
        )
        self._of: dict[int, dict[str, Experience]] = {}
        self._inliers: dict[str, float] = {}  # running mean of each experience's inliers
        #: node, magnitude, view and the node's pose relative to it
        self._pending: tuple[int, float, View, tuple[float, float, float]] | None = None
        self.recorded = 0

    @property
    def recording(self) -> str | None:
        """The name of the experience this run records (None: none)."""
        return self._record

    @property
    def active(self) -> bool:
        """Whether the path has experiences to home to."""
        return bool(self.names)

    def of(self, index: int) -> dict[str, Experience]:
        """Node ``index``'s experiences (cached; empty without experiences)."""
        if not self.names:
            return {}
        got = self._of.get(index)
        if got is None:
            got = dict(self._path.experiences(index))
            got.pop(self._record or "", None)  # never home to what this run is writing
            self._of[index] = got
        return got

    def views(self, index: int) -> list[View]:
        """Node ``index``'s experience views that localization verifies against: those of the
        named experiences, not the automatic ones (``auto-N``, module docstring)."""
        return [e.view for name, e in self.of(index).items() if self._localizes(name)]

    def _localizes(self, name: str) -> bool:
        return self.config.localize_auto or not is_auto(name)

    @property
    def localizing(self) -> bool:
        """Whether the path has experiences that localization uses (named ones)."""
        return any(self._localizes(n) for n in self.names)

    @property
    def path(self) -> Any:
        """The path these are the experiences of."""
        return self._path

    @property
    def key(self) -> tuple[tuple[str, ...], str | None] | None:
        """What :meth:`all_views` returns depends on: the names and the one being recorded
        (None without experiences)."""
        named = tuple(n for n in self.names if self._localizes(n))
        return (named, self._record) if named else None

    def all_views(self, n_nodes: int) -> tuple[list[int], list[View]]:
        """Every experience view of nodes 0..n_nodes-1 with its node (for the place index's
        shortlist: :meth:`~snapnav.core.localize.place_index.PlaceIndex.attach_experiences`)."""
        nodes: list[int] = []
        views: list[View] = []
        for i in range(n_nodes if self.localizing else 0):
            for v in self.views(i):
                nodes.append(i)
                views.append(v)
        return nodes, views

    def best(
        self, home: Callable[[View], HomingResult], index: int, first: HomingResult
    ) -> HomingResult:
        """``first`` (the homing to the privileged view) unless it is weak; then the homing
        with the most inliers among it and ``home(v)`` for at most ``max_per_frame`` of node
        ``index``'s experience views."""
        if not self.names or self.config.max_per_frame == 0:
            return first
        if first.ok and first.n_inliers >= self.config.weak_inliers:
            return first
        named = sorted(self.of(index).items(), key=lambda kv: -self._inliers.get(kv[0], 0.0))
        best = first
        for name, e in named[: self.config.max_per_frame]:
            r = shifted(home(e.view), e.offset, self._length)
            seen = float(r.n_inliers if r.ok else 0)
            self._inliers[name] = 0.8 * self._inliers.get(name, seen) + 0.2 * seen
            if r.ok and (not best.ok or r.n_inliers > best.n_inliers):
                best = r
        return best

    def observe(self, repeating: bool, index: int | None, view: View | None,
                homing: HomingResult | None) -> None:  # fmt: skip
        """One repeat frame: its target node, view and homing (see the module docstring)."""
        if self._record is None:
            return
        current = index if repeating else None
        if self._node is not None and current != self._node:
            self._finish_node()
        if current is None or view is None or homing is None:
            return
        if self._node is None:
            self._node, self._served = current, False
        self._served |= homing.ok and homing.n_inliers >= self.config.weak_inliers
        if not homing.ok or homing.n_inliers < self.config.min_inliers:
            return
        if self._pending is None or homing.magnitude < self._pending[1]:
            self._pending = (current, float(homing.magnitude), view, homing.pose_error())

    def flush(self) -> None:
        """Write the pending recorded view (the run ended or moved on)."""
        if self._node is not None and self._record is not None:
            self._finish_node()

    @property
    def weak_share(self) -> float:
        """The share of the nodes this run has passed that no view served (NaN before any)."""
        return self._weak / self._passed if self._passed else math.nan

    def _finish_node(self) -> None:
        """The run left its target node: write its view, or keep it aside when the map serves
        the node and only weak nodes are recorded; in a stretch of another appearance
        (``whole_run_share`` of the last :data:`WHOLE_RUN_WINDOW` nodes weak) write every
        node, the ones kept aside included."""
        pending, served = self._pending, self._served
        self._node, self._pending = None, None
        self._passed += 1
        self._weak += not served
        self._recent.append(not served)
        share = self._whole_share
        whole = (
            share is not None
            and len(self._recent) == WHOLE_RUN_WINDOW
            and sum(self._recent) >= share * WHOLE_RUN_WINDOW
        )
        while self._skipped and self._skipped[0][0] <= self._passed - WHOLE_RUN_WINDOW:
            self._skipped.popleft()  # left the window
        if whole:
            while self._skipped:  # the stretch is another appearance: every node of it
                self._write(self._skipped.popleft()[1])
        if pending is None:
            return
        if self._weak_only and served and not whole:
            if share is not None:  # kept until the window shows another appearance
                self._skipped.append((self._passed, pending))
        else:
            self._write(pending)

    def _write(self, pending: tuple[int, float, View, tuple[float, float, float]]) -> None:
        index, _, view, offset = pending
        assert self._record is not None
        self._path.add_experience(self._record, index, view, offset)
        self.recorded += 1
