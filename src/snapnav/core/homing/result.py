"""``HomingResult`` and the one definition of the homing-vector magnitude.

The magnitude drives node creation (thesis 5.1.1), arrival detection (5.2.1), the lag test of
dense playback (5.2.2) and localization (5.3). The thesis never defines it; snapnav does, here,
once:

    m = ‖(v_x, v_y, ℓ·ω_z)‖₂ / λ

over the robot-frame twist ν_R = λ·(…) of eq. 4.6, with λ the homing gain and ℓ a length scale
(default 0.5 m) that weighs heading error against position error. Dividing by λ makes m a pose
error in metres-equivalent, independent of the gain, so thresholds keep their meaning when the gain
is tuned. Only the planar, controllable components count: a boat's camera rolling and pitching in
waves (ω_x, ω_y, v_z) does not look like distance from a snapshot.

A failed homing has ``ok = False``, a zero twist that must not be driven on, and magnitude +∞
(a failed homing counts as infinitely far: thesis 5.3) — never a magnitude of zero.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: Default ℓ of the magnitude, metres per radian.
DEFAULT_MAGNITUDE_LENGTH_M = 0.5


def homing_magnitude(
    twist_robot: FloatArray, gain: float = 1.0, length_m: float = DEFAULT_MAGNITUDE_LENGTH_M
) -> float:
    """m = ‖(v_x, v_y, ℓ·ω_z)‖₂ / λ of a robot-frame twist (6,); +∞ if it is not finite.

    >>> homing_magnitude(np.array([0.3, 0.4, 0.0, 0.0, 0.0, 0.0]))
    0.5
    >>> homing_magnitude(np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]), gain=2.0, length_m=0.5)
    0.25
    """
    t = np.asarray(twist_robot, dtype=np.float64).reshape(6)
    if not np.all(np.isfinite(t)) or not (gain > 0 and math.isfinite(gain)):
        return math.inf
    return float(math.hypot(t[0], t[1], length_m * t[5]) / gain)


class FailureReason(Enum):
    """Why a homing attempt produced no usable twist."""

    TOO_FEW_FEATURES = "too few features"  # one of the views has fewer keypoints than needed
    TOO_FEW_MATCHES = "too few matches"  # matching left fewer than the minimum (thesis: > 3)
    TOO_FEW_INLIERS = "too few inliers"  # RANSAC / the geometric filter rejected too many
    DEGENERATE_GEOMETRY = "degenerate geometry"  # collinear/coincident points, singular Jacobian
    ESTIMATOR_FAILED = "estimator failed"  # an OpenCV estimator raised or returned no model
    NOT_FINITE = "not finite"  # the solved twist had NaN or inf components


@dataclass(frozen=True, eq=False)
class HomingResult:
    """The outcome of homing one current view to one target (snapshot) view (thesis 4.2).

    ``twist_camera`` and ``twist_robot`` are (vx, vy, vz, ωx, ωy, ωz) in m/s and rad/s, in the
    camera and robot frames. ``current_uv``/``target_uv`` (K×2) are the inlier pixel pairs,
    ``n_matches`` the matches before and ``n_inliers`` after outlier rejection.
    ``fallback_fraction`` is the share of inliers whose depth was the constant fallback.
    ``rejected_current_uv``/``rejected_target_uv`` (L×2) are the matched pairs that outlier
    rejection dropped (all matches when homing failed after matching): for display only.
    ``gain`` is the homing gain λ the twist was computed with (eq. 4.6): ``twist_robot / gain``
    is the pose of the snapshot relative to the robot, to first order (:meth:`pose_error`).
    ``shift_px`` is the heading prior: the histogram vote of all matches' horizontal shifts
    u* − u (pixels, :func:`~snapnav.core.homing.heading.vote_horizontal_shift`; NaN without
    matches, reported on failures too) and ``shift_support`` the share of matches that voted
    for it; ``inlier_shift_px`` is the median u* − u over the inliers (NaN on failure). A turn
    to the left homes a positive shift; where the vote and the inliers disagree by much more
    than the parallax of a translation, the twist rests on a minority of the matches.
    ``sensor_yaw_rad`` is the heading sensors' θ_s = ψ_snapshot − ψ_robot that the solve
    fused (``HomingConfig.heading_sensor``); NaN when the image alone was used.
    ``image_yaw_rad`` is the image's own first-order heading of the snapshot (the first solve,
    before any heading sensor or derotation; NaN on failure). ``heading_checked``: the vote
    contradicted a weak twist and the twist was solved again on the matches near the vote
    (``HomingConfig.heading_prior = "check"``).
    """

    ok: bool
    twist_camera: FloatArray
    twist_robot: FloatArray
    magnitude: float
    n_matches: int
    n_inliers: int
    current_uv: FloatArray
    target_uv: FloatArray
    fallback_fraction: float
    reason: FailureReason | None = None
    detail: str = ""
    n_current_features: int = 0
    n_target_features: int = 0
    residual_px: float = math.nan
    inlier_depth_m: FloatArray = field(default_factory=lambda: np.zeros(0))
    rejected_current_uv: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    rejected_target_uv: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    gain: float = 1.0
    shift_px: float = math.nan
    shift_support: float = 0.0
    inlier_shift_px: float = math.nan
    sensor_yaw_rad: float = math.nan
    image_yaw_rad: float = math.nan
    heading_checked: bool = False

    @classmethod
    def failure(
        cls,
        reason: FailureReason,
        detail: str = "",
        *,
        n_matches: int = 0,
        n_inliers: int = 0,
        n_current_features: int = 0,
        n_target_features: int = 0,
    ) -> HomingResult:
        """A failed result: ok False, zero twist (not to be driven on), magnitude +∞."""
        return cls(
            ok=False, twist_camera=np.zeros(6), twist_robot=np.zeros(6), magnitude=math.inf,
            n_matches=n_matches, n_inliers=n_inliers, current_uv=np.zeros((0, 2)),
            target_uv=np.zeros((0, 2)), fallback_fraction=math.nan, reason=reason,
            detail=detail or reason.value, n_current_features=n_current_features,
            n_target_features=n_target_features,
        )  # fmt: skip

    def pose_error(self) -> tuple[float, float, float]:
        """(x, y, θ) of the snapshot in the robot frame, to first order: ν_R / λ (eq. 4.6).

        IBVS drives the pose error to zero at the rate λ, so the robot-frame twist divided by
        the gain is the error itself: x ahead (m), y to the left (m), θ to the left (rad).

        >>> HomingResult.failure(FailureReason.NOT_FINITE).pose_error()
        (0.0, 0.0, 0.0)
        """
        g = self.gain if (self.gain > 0 and math.isfinite(self.gain)) else 1.0
        t = self.twist_robot
        return (float(t[0]) / g, float(t[1]) / g, float(t[5]) / g)

    def __bool__(self) -> bool:
        return self.ok
