"""Visual homing (thesis ch. 4): the control law, RANSAC on the velocity, the pipeline.

``snapnav.homing`` is this package: the free functions of the control law are its API::

    J = snapnav.homing.image_jacobian(cam, uv, depth)           # (2N×6)
    twist_camera = snapnav.homing.ibvs_twist(cam, current_uv, target_uv, depth, gain=1.0)
    twist_robot = snapnav.homing.camera_to_robot(cam, twist_camera)
"""

from snapnav.core.homing.control_law import (
    MIN_POINTS,
    camera_to_robot,
    ibvs_twist,
    image_jacobian,
    jacobian_condition,
)
from snapnav.core.homing.pipeline import (
    DepthSource,
    HomingConfig,
    VisualHoming,
    resolved_heading_prior,
)
from snapnav.core.homing.ransac import (
    Prefilter,
    RansacResult,
    geometric_prefilter,
    ransac_twist,
)
from snapnav.core.homing.result import (
    DEFAULT_MAGNITUDE_LENGTH_M,
    FailureReason,
    HomingResult,
    homing_magnitude,
)

__all__ = [
    "DEFAULT_MAGNITUDE_LENGTH_M",
    "MIN_POINTS",
    "DepthSource",
    "FailureReason",
    "HomingConfig",
    "HomingResult",
    "Prefilter",
    "RansacResult",
    "VisualHoming",
    "camera_to_robot",
    "geometric_prefilter",
    "homing_magnitude",
    "ibvs_twist",
    "image_jacobian",
    "jacobian_condition",
    "ransac_twist",
    "resolved_heading_prior",
]
