"""Robot models: the last stage of the arbiter, mapping (vx, ωz) to what the robot takes.

Robot types differ only here and in their dynamics (DESIGN.md). A :class:`RobotModel` takes the
arbiter's limited command and a time step and returns a :class:`RobotCommand`: the actuator
values and the twist those actuators realise (or track), plus the reason if it had to change
the command. Models keep the little state they need (last wheel speeds, last thrusts, the boat's
estimated speed) and are reset with the arbiter.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class RobotCommand:
    """What a robot model made of a command.

    ``actuators`` (k,) are the values sent to the robot, named by the model's
    ``actuator_names``; ``vx_mps``/``wz_radps`` the twist they realise (a boat: the twist its
    thrusts track); ``reason`` is empty when the model did not change the command.
    """

    actuators: FloatArray
    vx_mps: float
    wz_radps: float
    reason: str = ""


@runtime_checkable
class RobotModel(Protocol):
    """The last stage of the arbiter: (vx, ωz) → actuators, within the robot's limits."""

    @property
    def actuator_names(self) -> tuple[str, ...]:
        """Names (with units) of the actuator values, e.g. ``("v_left_mps", "v_right_mps")``."""
        ...

    def command(self, vx_mps: float, wz_radps: float, dt_s: float) -> RobotCommand:
        """Map a command to actuators; dt_s ≥ 0 is the time since the previous call."""
        ...

    def reset(self) -> None:
        """Forget all state (as at rest)."""
        ...


class Unicycle:
    """The identity robot: actuators are (v_mps, w_radps) themselves, no limits of its own.

    Used when the arbiter has no robot model; the arbiter's own clipping still applies.

    >>> Unicycle().command(0.2, 0.1, 0.05).actuators.tolist()
    [0.2, 0.1]
    """

    @property
    def actuator_names(self) -> tuple[str, ...]:
        return ("v_mps", "w_radps")

    def command(self, vx_mps: float, wz_radps: float, dt_s: float) -> RobotCommand:
        return RobotCommand(np.array([vx_mps, wz_radps], dtype=np.float64), vx_mps, wz_radps)

    def reset(self) -> None:
        return None
