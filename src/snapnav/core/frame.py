"""``Frame``: one camera frame as it arrives — image, optional depth, timestamp."""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any

from numpy.typing import NDArray

from snapnav.errors import InputError, describe


def _optional_real(value: Any, what: str, unit: str) -> float | None:
    """``value`` as a float, None for None or a non-finite number; anything but a real number
    (a string, a bool, another object) is an :class:`~snapnav.errors.InputError`."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise InputError(f"{what} must be a real number of {unit} or None, got {describe(value)}")
    out = float(value)
    return out if math.isfinite(out) else None


def as_heading(value: Any, what: str = "heading_rad") -> float | None:
    """A heading from a compass or IMU as a float in radians, or None (no heading): a real
    number, not a string, a bool or another object (:class:`~snapnav.errors.InputError`). A
    non-finite heading (an IMU that has not settled) is None: homing then uses the image alone.
    """
    return _optional_real(value, what, "radians")


def as_rate(value: Any, what: str = "yaw_rate_radps") -> float | None:
    """A gyro's yaw rate as a float in rad/s, or None (no rate): a real number, not a string, a
    bool or another object (:class:`~snapnav.errors.InputError`). A non-finite rate is None.

    >>> as_rate(0.1), as_rate(float("nan")), as_rate(None)
    (0.1, None, None)
    """
    return _optional_real(value, what, "rad/s")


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
    ``heading_rad``: optional heading ψ of the robot from a compass or an IMU at the capture,
    radians, counter-clockwise about the robot's z axis in any fixed frame (the same on the
    teach and the repeat run); homing fuses it with the image's (``HomingConfig.heading_sensor``).
    None (or not finite): no heading.
    ``yaw_rate_radps``: optional yaw rate r of the robot from a gyro (an IMU's angular velocity
    about the robot's z axis, counter-clockwise positive) at the capture, rad/s. A boat's
    thrust allocation closes a yaw-rate loop on it (:class:`~snapnav.core.arbiter.robots.
    BoatStage`); a ground robot ignores it. None (or not finite): no yaw rate.
    """

    image: NDArray[Any]
    stamp: float
    depth: NDArray[Any] | None = None
    heading_rad: float | None = None
    yaw_rate_radps: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "stamp", as_stamp(self.stamp, "Frame.stamp"))
        object.__setattr__(self, "heading_rad", as_heading(self.heading_rad, "Frame.heading_rad"))
        rate = as_rate(self.yaw_rate_radps, "Frame.yaw_rate_radps")
        object.__setattr__(self, "yaw_rate_radps", rate)
