"""snapnav: visual teach-and-repeat navigation for ground robots and boats.

The names a user needs are here; everything else lives in its module (``docs/architecture.md``
maps them). A tour is in the README.
"""

# NumPy 2 imports numpy.ma on the first np.median and numpy.random on first use (about 45 ms
# together); imported with the package, a robot's first localization does not pay for them
import numpy.ma
import numpy.random  # noqa: F401

from snapnav import errors
from snapnav.core import homing
from snapnav.core.arbiter.robots import BoatParams, DiffDriveParams
from snapnav.core.camera import CameraModel, DepthModel, kinect_camera
from snapnav.core.frame import Frame
from snapnav.core.homing import (
    FailureReason,
    HomingConfig,
    HomingResult,
    VisualHoming,
    homing_magnitude,
)
from snapnav.core.navigator import Navigator, NavigatorConfig, NavigatorStep
from snapnav.core.path import MapMetadata, TaughtPath
from snapnav.core.supervisor import SupervisorState
from snapnav.core.view import View
from snapnav.errors import SnapnavError
from snapnav.io.pathmap import PathMap

__version__ = "0.1.0"

__all__ = [
    "BoatParams",
    "CameraModel",
    "DepthModel",
    "DiffDriveParams",
    "FailureReason",
    "Frame",
    "HomingConfig",
    "HomingResult",
    "MapMetadata",
    "Navigator",
    "NavigatorConfig",
    "NavigatorStep",
    "PathMap",
    "SnapnavError",
    "SupervisorState",
    "TaughtPath",
    "View",
    "VisualHoming",
    "__version__",
    "errors",
    "homing",
    "homing_magnitude",
    "kinect_camera",
]
