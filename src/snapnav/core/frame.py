"""``Frame``: one camera frame as it arrives — image, optional depth, timestamp."""

from __future__ import annotations

import numbers
from dataclasses import dataclass
from typing import Any

from numpy.typing import NDArray

from snapnav.errors import InputError, describe


def as_stamp(value: Any, what: str = "stamp") -> float:
    """A timestamp as a float: any real number (int, float, NumPy scalar), not a string, a bool
    or another object (:class:`~snapnav.errors.InputError`). NaN and ±inf pass: whether a stamp
    is usable (finite, increasing) is the Navigator's call, which answers with a stop command.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise InputError(f"{what} must be a real number of seconds, got {describe(value)}")
    try:
        return float(value)
    except (TypeError, ValueError, OverflowError) as exc:
        raise InputError(f"{what} must be a real number of seconds, got {describe(value)}") from exc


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

    def __post_init__(self) -> None:
        object.__setattr__(self, "stamp", as_stamp(self.stamp, "Frame.stamp"))
