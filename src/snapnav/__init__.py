"""snapnav: visual teach-and-repeat navigation for ground robots and boats.

The public names (DESIGN.md) are re-exported here; see the README for a tour.
"""

from snapnav import errors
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
from snapnav.frame import Frame
from snapnav.homing import HomingConfig, VisualHoming
from snapnav.homing_result import FailureReason, HomingResult, homing_magnitude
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
    "Frame",
    "HomingConfig",
    "HomingResult",
    "LocalizationResult",
    "MapMetadata",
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
    "Supervisor",
    "SupervisorConfig",
    "SupervisorState",
    "View",
    "VisualHoming",
    "__version__",
    "errors",
    "forward_looking_pose",
    "homing_magnitude",
    "kinect_camera",
]
