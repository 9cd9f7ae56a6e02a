"""``Frame``: one camera frame as it arrives — image, optional depth, timestamp."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from numpy.typing import NDArray


@dataclass(frozen=True, eq=False)
class Frame:
    """One camera frame.

    ``image``: H×W uint8 grey, or H×W×3 uint8 BGR (converted to grey by ``describe``).
    ``depth``: optional H×W depth image, float metres or uint16 in the depth model's units.
    ``stamp``: capture time in seconds (the core never reads a clock).
    """

    image: NDArray[Any]
    stamp: float
    depth: NDArray[Any] | None = None
