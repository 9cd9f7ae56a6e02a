"""When a frame becomes a node: the sparse and dense teach rules (thesis 5.1), also used to record
the way out of a double-checked repeat so that it can be driven back (5.3).

Sparse (5.1.1): node 0 is the first frame; a new node is stored when the homing magnitude from the
current frame to the last node exceeds ``new_node_magnitude``. When homing to the last node
**fails** (it lost its matches: a sharp turn, a door, an occlusion) the current frame is *not* the
best node to store, since by definition it cannot be homed to the node before it and would break
the chain of catchment areas. The rule keeps the last frame that still homed successfully ("last
good") and stores that one instead; the next frame is then homed to it. Only if there is no such
frame (the previous frame was itself just stored) is the current frame stored, with a note that
the chain is broken there. Frames with fewer than ``min_node_features`` keypoints are never
stored. At the end of teaching the last good frame is stored as the final node when it is farther
than the arrival threshold from the last node, so the path ends where the operator stopped.

Dense (5.1.2): every frame is a node, with its command and timestamp.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from snapnav.core.homing.result import HomingResult
from snapnav.core.supervisor.config import SparseConfig
from snapnav.core.view import View
from snapnav.errors import InputError

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class NodeRecord:
    """A frame chosen to become a node: its view, stamp and the command sent at that moment."""

    view: View
    stamp: float
    command_twist: FloatArray


@dataclass(frozen=True, eq=False)
class NodeDecision:
    """The rule's answer for one frame: the node to store (or None) and why."""

    store: NodeRecord | None
    reason: str = ""
    skipped: bool = False  # True when a frame that should have become a node was unusable


class NodeRule(Protocol):
    """Decides, frame by frame, which frames become nodes."""

    @property
    def reference(self) -> View | None:
        """The view the current frame must be homed to before :meth:`update` (None: no homing
        needed)."""
        ...

    @property
    def n_stored(self) -> int: ...

    def update(
        self, view: View, stamp: float, command_twist: FloatArray, homing: HomingResult | None
    ) -> NodeDecision: ...

    def finish(self) -> NodeDecision: ...


class DenseNodeRule:
    """Every frame is a node (thesis 5.1.2); no homing is needed."""

    def __init__(self) -> None:
        self._n = 0

    @property
    def reference(self) -> View | None:
        return None

    @property
    def n_stored(self) -> int:
        return self._n

    def update(
        self, view: View, stamp: float, command_twist: FloatArray, homing: HomingResult | None
    ) -> NodeDecision:
        self._n += 1
        return NodeDecision(NodeRecord(view, stamp, np.array(command_twist, dtype=np.float64)))

    def finish(self) -> NodeDecision:
        return NodeDecision(None)


class SparseNodeRule:
    """The sparse teach rule (thesis 5.1.1, with the failure rule of the module docstring)."""

    def __init__(self, config: SparseConfig) -> None:
        self.config = config
        self._reference: View | None = None
        self._last_good: NodeRecord | None = None
        self._last_good_magnitude = 0.0
        self._n = 0

    @property
    def reference(self) -> View | None:
        return self._reference

    @property
    def n_stored(self) -> int:
        return self._n

    def _store(self, record: NodeRecord, reason: str) -> NodeDecision:
        self._reference = record.view
        self._last_good = None
        self._n += 1
        return NodeDecision(record, reason)

    def update(
        self, view: View, stamp: float, command_twist: FloatArray, homing: HomingResult | None
    ) -> NodeDecision:
        record = NodeRecord(view, stamp, np.array(command_twist, dtype=np.float64))
        enough = view.n >= self.config.min_node_features
        if self._reference is None:
            if not enough:
                return NodeDecision(
                    None, f"first frame has {view.n} keypoints "
                    f"(< {self.config.min_node_features}); waiting for a usable one", True,
                )  # fmt: skip
            return self._store(record, "first frame")
        if homing is None:
            raise InputError("sparse teach needs the homing result to the last node")
        if homing.ok:
            if homing.magnitude > self.config.new_node_magnitude:
                if enough:
                    return self._store(
                        record,
                        f"magnitude {homing.magnitude:.3f} > {self.config.new_node_magnitude:.3f}",
                    )
                return NodeDecision(None, f"frame has only {view.n} keypoints", True)
            self._last_good = record
            self._last_good_magnitude = homing.magnitude
            return NodeDecision(None)
        why = homing.reason.value if homing.reason is not None else homing.detail
        if self._last_good is not None:
            return self._store(
                self._last_good, f"homing to the last node failed ({why}); stored the last frame "
                "that still homed to it",
            )  # fmt: skip
        if enough:
            return self._store(
                record, f"homing to the last node failed ({why}) right after it was stored: "
                "chain broken here",
            )  # fmt: skip
        return NodeDecision(
            None, f"homing failed ({why}) and the frame has {view.n} keypoints", True
        )

    def finish(self) -> NodeDecision:
        if self._last_good is not None and (
            self._last_good_magnitude > self.config.arrival_magnitude
        ):
            return self._store(self._last_good, "final frame of the path")
        return NodeDecision(None)
