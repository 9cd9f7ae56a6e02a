"""The arbiter (thesis ch. 6): a chain of small safety stages after visual homing.

See ``docs/arbiter.md`` for the chain, its equations, constants and defaults.
"""

from snapnav.arbiter.arbiter import (
    Arbiter,
    ArbiterInput,
    ArbiterMode,
    ArbiterOutput,
    StampClock,
)
from snapnav.arbiter.config import (
    ArbiterConfig,
    DenseCorrectionConfig,
    LimitsConfig,
    SafetyConfig,
    SparseCorrectionConfig,
    ThetaFirstConfig,
)
from snapnav.arbiter.robots import Boat, BoatModel, DiffDrive, RobotCommand, RobotModel, Unicycle
from snapnav.arbiter.stages import (
    Planar,
    SparseCorrection,
    clip,
    clip_limits,
    dense_correction,
    fuse,
    planar_reduction,
    ramp_down,
    rate_limit,
    stop_envelope,
    theta_first,
    theta_first_coefficient,
)

__all__ = [
    "Arbiter",
    "ArbiterConfig",
    "ArbiterInput",
    "ArbiterMode",
    "ArbiterOutput",
    "Boat",
    "BoatModel",
    "DenseCorrectionConfig",
    "DiffDrive",
    "LimitsConfig",
    "Planar",
    "RobotCommand",
    "RobotModel",
    "SafetyConfig",
    "SparseCorrection",
    "SparseCorrectionConfig",
    "StampClock",
    "ThetaFirstConfig",
    "Unicycle",
    "clip",
    "clip_limits",
    "dense_correction",
    "fuse",
    "planar_reduction",
    "ramp_down",
    "rate_limit",
    "stop_envelope",
    "theta_first",
    "theta_first_coefficient",
]
