"""snapnav: visual teach-and-repeat navigation for ground robots and boats.

The public names (DESIGN.md) are re-exported here; see the README for a tour.
"""

from snapnav import errors, homing
from snapnav.arbiter import (
    Arbiter,
    ArbiterConfig,
    ArbiterInput,
    ArbiterMode,
    ArbiterOutput,
    Boat,
    BoatModel,
    DiffDrive,
    RobotModel,
)
from snapnav.camera import CameraModel, DepthModel, forward_looking_pose, kinect_camera
from snapnav.errors import SnapnavError
from snapnav.features import FeatureConfig, describe, detector_names, register_detector
from snapnav.frame import Frame
from snapnav.homing import HomingConfig, VisualHoming
from snapnav.homing_result import FailureReason, HomingResult, homing_magnitude
from snapnav.matching import MatchConfig, Matches, match_descriptors
from snapnav.navigator import Navigator, NavigatorConfig, NavigatorStep
from snapnav.path import MapMetadata, Node, Path, PathLike
from snapnav.pathmap import PathMap
from snapnav.place_index import PlaceIndex, PlaceIndexConfig
from snapnav.supervisor import (
    LocalizationResult,
    Supervisor,
    SupervisorConfig,
    SupervisorState,
)
from snapnav.view import View

__version__ = "0.1.0"

__all__ = [
    "Arbiter",
    "ArbiterConfig",
    "ArbiterInput",
    "ArbiterMode",
    "ArbiterOutput",
    "Boat",
    "BoatModel",
    "CameraModel",
    "DepthModel",
    "DiffDrive",
    "FailureReason",
    "FeatureConfig",
    "Frame",
    "HomingConfig",
    "HomingResult",
    "LocalizationResult",
    "MapMetadata",
    "MatchConfig",
    "Matches",
    "Navigator",
    "NavigatorConfig",
    "NavigatorStep",
    "Node",
    "Path",
    "PathLike",
    "PathMap",
    "PlaceIndex",
    "PlaceIndexConfig",
    "RobotModel",
    "SnapnavError",
    "Supervisor",
    "SupervisorConfig",
    "SupervisorState",
    "View",
    "VisualHoming",
    "__version__",
    "describe",
    "detector_names",
    "errors",
    "forward_looking_pose",
    "homing",
    "homing_magnitude",
    "kinect_camera",
    "match_descriptors",
    "register_detector",
]
