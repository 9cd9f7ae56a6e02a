"""The taught path as the core sees it: nodes in order, each a snapshot and a recorded command.

A node (thesis ch. 3, 5) is one snapshot ``View`` with its timestamp and the operator's command at
that moment (the dense variant's feed-forward, thesis 5.1.2; sparse maps store it too, it costs
little and helps evaluation). :class:`TaughtPath` is the in-memory form;
:class:`snapnav.io.pathmap.PathMap` stores the same on disk and satisfies the same
:class:`PathLike` protocol, so the supervisor and the navigator never care which one they hold.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol, get_args, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from snapnav.core.camera import CameraModel
from snapnav.core.features import DEFAULT_FEATURE_TYPE
from snapnav.core.view import View
from snapnav.errors import InputError

#: How a path is taught and repeated: few nodes homed to one by one, or every frame.
Variant = Literal["sparse", "dense"]
#: Which robot drives it (the arbiter's last stage).
RobotType = Literal["diff_drive", "boat"]
#: The values of :data:`Variant` and :data:`RobotType`, for checks and choices.
VARIANTS: tuple[Variant, ...] = get_args(Variant)
ROBOT_TYPES: tuple[RobotType, ...] = get_args(RobotType)


def as_twist(value: Any, name: str = "twist") -> NDArray[np.float64]:
    """A (6,) float64 twist from any 6-sequence; raises :class:`InputError` on shape or NaN."""
    t = np.asarray(value, dtype=np.float64)
    if t.shape != (6,):
        raise InputError(f"{name} must have 6 components (vx, vy, vz, wx, wy, wz), got {t.shape}")
    if not np.all(np.isfinite(t)):
        raise InputError(f"{name} must be finite, got {t.tolist()}")
    return t


@dataclass(frozen=True)
class MapMetadata:
    """What a path map says about itself (stored once per map)."""

    camera: CameraModel
    feature_type: str = DEFAULT_FEATURE_TYPE
    feature_params: dict[str, Any] = field(default_factory=dict)
    variant: Variant = "dense"
    robot: RobotType = "diff_drive"
    created: str = ""  # ISO 8601, set by the storage edge (the core reads no clock)
    name: str = ""
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class Node:
    """One node of a taught path.

    ``command_twist`` (6,) is the robot-frame command given when the node was recorded.
    ``thumbnail`` is an optional small grey image (uint8, e.g. 80×60) for plots.
    """

    index: int
    stamp: float
    view: View
    command_twist: NDArray[np.float64]
    thumbnail: NDArray[np.uint8] | None = None


#: Longest experience name a map keeps.
MAX_EXPERIENCE_NAME = 64


def check_experience_name(name: Any) -> str:
    """``name`` if it can name an experience (1–64 printable characters), else InputError."""
    if (
        not isinstance(name, str)
        or not 0 < len(name) <= MAX_EXPERIENCE_NAME
        or not name.isprintable()
    ):
        raise InputError(
            f"an experience name must be 1–{MAX_EXPERIENCE_NAME} printable characters, got {name!r}"
        )
    return name


@dataclass(frozen=True, eq=False)
class Experience:
    """One node's view in an experience, and ``offset`` (x, y, θ): the node's pose relative to
    the frame the view was taken from (metres ahead, metres to the left, radians to the left;
    to first order, from the homing to the node when it was recorded)."""

    view: View
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)


def check_offset(offset: Any) -> tuple[float, float, float]:
    """``offset`` as three finite floats (x, y, θ), else InputError."""
    try:
        x, y, th = (float(v) for v in offset)
    except (TypeError, ValueError):
        raise InputError(f"an experience offset is (x, y, θ), got {offset!r}") from None
    if not all(math.isfinite(v) for v in (x, y, th)):
        raise InputError(f"an experience offset must be finite, got {offset!r}")
    return (x, y, th)


@runtime_checkable
class PathLike(Protocol):
    """Read access to a taught path: what the supervisor and navigator need."""

    @property
    def metadata(self) -> MapMetadata: ...

    def __len__(self) -> int: ...

    def node(self, index: int) -> Node: ...

    def view(self, index: int) -> View: ...

    def command(self, index: int) -> NDArray[np.float64]: ...

    def stamp(self, index: int) -> float: ...


class TaughtPath:
    """An in-memory taught path (also the buffer a teach run or a recovery records into).

    >>> from snapnav import kinect_camera
    >>> p = TaughtPath(MapMetadata(camera=kinect_camera()))
    >>> len(p)
    0
    """

    def __init__(self, metadata: MapMetadata, nodes: Sequence[Node] = ()) -> None:
        self._metadata = metadata
        self._nodes: list[Node] = []
        self._experiences: dict[int, dict[str, Experience]] = {}
        for n in nodes:
            self.append(n.view, n.stamp, n.command_twist, n.thumbnail)

    # -- experiences (the same path seen under other conditions) -------------------------------
    def add_experience(
        self, name: str, index: int, view: View, offset: Any = (0.0, 0.0, 0.0)
    ) -> None:
        """Keep ``view`` as how node ``index`` looked in experience ``name`` (another light or
        season, recorded by a repeat run: ``Navigator.start_repeat(experience=…)``), taken
        ``offset`` (:class:`Experience`) away from the node; one view per node and
        experience, a later one replaces it."""
        check_experience_name(name)
        i = self._check(index)
        if not isinstance(view, View):
            raise InputError(f"an experience needs a View, got {type(view).__name__}")
        self._experiences.setdefault(i, {})[name] = Experience(view, check_offset(offset))

    def experiences(self, index: int) -> dict[str, Experience]:
        """Node ``index``'s experiences by name (empty when it has none)."""
        return dict(self._experiences.get(self._check(index), {}))

    def experience_names(self) -> list[str]:
        """The names of the experiences any node has, sorted."""
        return sorted({n for views in self._experiences.values() for n in views})

    @property
    def metadata(self) -> MapMetadata:
        return self._metadata

    def __len__(self) -> int:
        return len(self._nodes)

    def __iter__(self) -> Iterator[Node]:
        return iter(self._nodes)

    def _check(self, index: int) -> int:
        if not -len(self._nodes) <= index < len(self._nodes):
            raise IndexError(f"node {index} out of range for a path of {len(self._nodes)} nodes")
        return index % len(self._nodes)

    def node(self, index: int) -> Node:
        return self._nodes[self._check(index)]

    def view(self, index: int) -> View:
        return self.node(index).view

    def command(self, index: int) -> NDArray[np.float64]:
        return self.node(index).command_twist

    def stamp(self, index: int) -> float:
        return self.node(index).stamp

    def append(
        self,
        view: View,
        stamp: float,
        command_twist: Any = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        thumbnail: NDArray[np.uint8] | None = None,
    ) -> int:
        """Append a node and return its index; stamps must increase strictly."""
        if not np.isfinite(stamp):
            raise InputError(f"node stamp must be finite, got {stamp}")
        if self._nodes and stamp <= self._nodes[-1].stamp:
            raise InputError(f"node stamps must increase: {stamp} after {self._nodes[-1].stamp}")
        node = Node(
            len(self._nodes), float(stamp), view, as_twist(command_twist, "command"), thumbnail
        )
        self._nodes.append(node)
        return node.index
