"""The arbiter (thesis ch. 6): a chain of small safety stages after visual homing.

See ``docs/arbiter.md`` for the chain, its equations, constants and defaults.
"""

from snapnav.core.arbiter.arbiter import (
    Arbiter,
    ArbiterInput,
    ArbiterMode,
    ArbiterOutput,
    StampClock,
)
from snapnav.core.arbiter.config import (
    ArbiterConfig,
    BoatControlConfig,
    DenseCorrectionConfig,
    LimitsConfig,
    SafetyConfig,
    SparseCorrectionConfig,
    ThetaFirstConfig,
)
from snapnav.core.arbiter.robots import (
    BoatModel,
    BoatParams,
    BoatStage,
    DiffDriveParams,
    DiffDriveStage,
    RobotCommand,
    RobotModel,
    Unicycle,
)
from snapnav.core.arbiter.stages import (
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
    "BoatControlConfig",
    "BoatModel",
    "BoatParams",
    "BoatStage",
    "DenseCorrectionConfig",
    "DiffDriveParams",
    "DiffDriveStage",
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
