"""snapnav: visual teach-and-repeat navigation for ground robots and boats.

The public names (DESIGN.md) are re-exported here; see the README for a tour.
"""

from snapnav import errors
from snapnav.camera import CameraModel, DepthModel, forward_looking_pose, kinect_camera
from snapnav.frame import Frame
from snapnav.homing_result import FailureReason, HomingResult, homing_magnitude
from snapnav.view import View

__version__ = "0.1.0"

__all__ = [
    "CameraModel",
    "DepthModel",
    "FailureReason",
    "Frame",
    "HomingResult",
    "View",
    "__version__",
    "errors",
    "forward_looking_pose",
    "homing_magnitude",
    "kinect_camera",
]
