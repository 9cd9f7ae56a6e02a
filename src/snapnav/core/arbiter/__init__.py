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
    DenseCorrectionConfig,
    LimitsConfig,
    ObstacleConfig,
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
from snapnav.core.arbiter.safety import (
    DepthScan,
    DepthScanner,
    ObstacleStage,
    ObstacleStatus,
    allowed_speed,
    stopping_distance,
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
    "BoatModel",
    "BoatParams",
    "BoatStage",
    "DenseCorrectionConfig",
    "DepthScan",
    "DepthScanner",
    "DiffDriveParams",
    "DiffDriveStage",
    "LimitsConfig",
    "ObstacleConfig",
    "ObstacleStage",
    "ObstacleStatus",
    "Planar",
    "RobotCommand",
    "RobotModel",
    "SafetyConfig",
    "SparseCorrection",
    "SparseCorrectionConfig",
    "StampClock",
    "ThetaFirstConfig",
    "Unicycle",
    "allowed_speed",
    "clip",
    "clip_limits",
    "dense_correction",
    "fuse",
    "planar_reduction",
    "ramp_down",
    "rate_limit",
    "stop_envelope",
    "stopping_distance",
    "theta_first",
    "theta_first_coefficient",
]
