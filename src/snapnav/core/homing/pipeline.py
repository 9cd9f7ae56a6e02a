"""Visual homing: :class:`VisualHoming` runs the pipeline of thesis figure 4.1.

    describe (4.2.2) → match (4.2.2) → geometric pre-filter (optional, USAC)
      → RANSAC on the velocity (4.2.3) → ν_C = λ·J⁺·(p* − p) on the inliers (4.1, 4.2.4)
      → camera to robot frame (4.2.5) → magnitude
      (:func:`snapnav.core.homing.result.homing_magnitude`)

The free functions (:mod:`~snapnav.core.homing.control_law`, :mod:`~snapnav.core.homing.ransac`)
are the API; :class:`VisualHoming` only holds the camera and the options. Every failure of
:meth:`VisualHoming.home` is a :class:`~snapnav.core.homing.result.HomingResult` with a
:class:`~snapnav.core.homing.result.FailureReason` and magnitude +∞, never an exception and never
a zero twist posing as success; only unusable *inputs* raise :class:`~snapnav.errors.InputError`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray

from snapnav.core.camera import CameraModel
from snapnav.core.features import FeatureConfig, create_detector, describe, resolved_normalize
from snapnav.core.frame import as_heading
from snapnav.core.homing.control_law import (
    MIN_POINTS,
    MOTIONS,
    _as_depth,
    _as_uv,
    _jacobian_blocks,
    _solve_conditioned,
    camera_to_robot,
    motion_basis,
    robot_to_camera,
    translation_prior,
)
from snapnav.core.homing.derotate import composed_pose, derotated_points
from snapnav.core.homing.heading import DEFAULT_BIN_PX, centre_shifts, vote_horizontal_shift
from snapnav.core.homing.planar_pose import refine_planar_pose
from snapnav.core.homing.ransac import (
    Prefilter,
    geometric_prefilter,
    prior_rows,
    ransac_twist,
)
from snapnav.core.homing.result import (
    DEFAULT_MAGNITUDE_LENGTH_M,
    FailureReason,
    HomingResult,
    homing_magnitude,
)
from snapnav.core.homing.water import off_water
from snapnav.core.matching import DEFAULT_RATIO, Backend, MatchConfig, match_descriptors
from snapnav.core.view import View
from snapnav.errors import ConfigError, InputError

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.intp]
DepthSource = Literal["current", "current_then_target"]
Motion = Literal["free", "planar", "planar_tilt"]
FarPoints = Literal["fallback", "infinity"]
HeadingPrior = Literal["auto", "report", "seed", "check"]
Derotate = Literal["on", "off"]
RefinePose = Literal["on", "off"]
HeadingSensor = Literal["hold", "fuse", "off"]


def resolved_heading_prior(prior: HeadingPrior, robot: str) -> HeadingPrior:
    """``prior`` with ``"auto"`` resolved for a robot type: ``"report"`` for a boat (the check
    was measured on ground robots only), ``"check"`` otherwise.

    >>> resolved_heading_prior("auto", "boat"), resolved_heading_prior("auto", "diff_drive")
    ('report', 'check')
    """
    if prior != "auto":
        return prior
    return "report" if robot == "boat" else "check"


# -- configuration and the pipeline -----------------------------------------------------------


@dataclass(frozen=True)
class HomingConfig:
    """Options of visual homing (thesis 4.2).

    Attributes:
        gain: λ of the control law ν = λ·J⁺·(p* − p) (eq. 4.6), 1/s.
        min_matches: fewest matches to continue; the thesis requires more than three (4.2).
        min_inliers: fewest RANSAC inliers for a result; with 3 points per hypothesis, fewer
            than 6 leaves too little support to tell a right twist from a lucky one.
        ransac_max_iterations, ransac_confidence: RANSAC's stopping rule (4.2.3).
        ransac_threshold_px, ransac_threshold_rel: inlier threshold
            τ = max(px, rel · median displacement), see :func:`ransac_twist`.
        ransac_seed: seed of RANSAC and of the USAC pre-filter (reproducible results).
        prefilter: geometric pre-filter before RANSAC: ``"none"``, ``"homography"`` or
            ``"fundamental"`` (OpenCV USAC MAGSAC++); see docs/homing.md for the measurement
            behind the default.
        prefilter_threshold_px: USAC's inlier threshold, pixels.
        max_condition: largest condition number of the column-scaled inlier Jacobian
            (:func:`jacobian_condition`) before the geometry counts as degenerate.
        min_spread_px: smallest standard deviation of the inlier pixels along their minor axis;
            below it the points are (nearly) collinear or coincident.
        magnitude_length_m: ℓ of the magnitude
        (:func:`~snapnav.core.homing.result.homing_magnitude`). features: the detector
        (:class:`~snapnav.core.features.FeatureConfig`). match_ratio, cross_check, match_backend:
        matching options
            (:class:`~snapnav.core.matching.MatchConfig`).
        depth_source: where a match's depth Z comes from. ``"current"``: the current view's
            measurement, else the constant fallback (thesis 4.2.1). ``"current_then_target"``
            (default): where the current view has no valid depth but the snapshot measured the
            matched point, the snapshot's depth is used before falling back to the constant —
            the same 3-D point seen from a nearby pose, off by at most the pose offset along
            the optical axis, where a constant can be off by metres (thesis 7.2: depth beyond
            the sensor's range). Only the constant counts in ``fallback_fraction``.
        motion: which motions the solve estimates (:func:`~snapnav.core.homing.control_law.
            motion_basis`). ``"planar"`` (default): (vx, vy, ωz) of a robot on its ground
            plane; ``"planar_tilt"``: plus roll and pitch rates (a boat in a swell); ``"free"``:
            the thesis's 6-DOF camera twist (eq. 4.6). The robot-frame twist of a restricted
            solve has exact zeros in the motions it does not estimate.
        far_points: how a match without a measured depth (in either view) enters the solve.
            ``"fallback"``: at the camera's constant fallback depth (thesis 4.2.1).
            ``"infinity"``: as a point at infinity, 1/Z = 0 — it constrains the rotation only,
            since a range-limited sensor mostly misses points beyond its range, whose
            translation parallax a constant would invent.
        translation_prior: weight (1/m) of a ridge prior that pulls the translation to zero
            (:func:`~snapnav.core.homing.control_law.translation_prior`): where no point with
            depth constrains it, the translation is zero instead of arbitrary. 0: none (then
            ``"infinity"`` fails as degenerate when no point has depth).
        water_features: ``"keep"`` (default) or ``"drop"``: matches on the water (below the
            horizon, from the camera's height and pitch) do not vote (:mod:`.water`; a boat).
        heading_prior: the histogram vote of the matches' horizontal shifts
            (:mod:`~snapnav.core.homing.heading`) is always reported (``HomingResult.shift_px``);
            ``"seed"`` also restricts RANSAC to the matches within ``heading_window`` of the
            vote, when at least ``heading_min_support`` of the matches voted for it.
            ``"check"``: the vote checks a weak twist — where RANSAC kept fewer than
            ``heading_check_max_inliers`` and the twist's heading moves the image centre by more
            than ``heading_check_tolerance`` of the image width from the vote's shift, RANSAC
            runs again on the matches within ``heading_window`` of the vote, and that consensus
            is taken when its heading agrees with the vote (``HomingResult.heading_checked``).
            A strong homing is never second-guessed: beside the path the parallax of a
            translation moves the vote, which the twist separates from the turn. ``"auto"``
            (default): ``"check"``; the navigator resolves it per robot (``"report"`` for a
            boat, whose water and swell were not measured with it: ``docs/appearance.md``).
        heading_bin_px: the vote's bin width at 640 px image width (scaled with the image).
        heading_window: half-width of the seed window, a fraction of the image width (the
            parallax of a translation widens the spread of correct shifts).
        heading_min_support: least share of the matches in the winning bins for seeding or
            checking.
        heading_check_max_inliers: ``"check"`` only looks at homings with fewer inliers.
        heading_check_tolerance: the disagreement (a fraction of the image width; 0.034 is the
            cross-season protocol's 35 px at 1024 px) beyond which ``"check"`` solves again.
        derotate: ``"on"``: when the first solve finds a heading difference of at least
            ``derotate_min_rad``, remove that rotation from the current points exactly and solve
            again (:mod:`~snapnav.core.homing.derotate`; planar motion models only). ``"off"``
            (default): measured on the harbor it halves the errors at 17–24° of heading
            difference but not the closed loop's in wind (``docs/homing.md``).
        derotate_min_rad: the least first-pass heading difference that gets the second pass.
        refine_pose: ``"on"``: where the first solve (and the derotation) finds a heading
            difference of at least ``refine_min_rad``, the planar pose is refined by
            Gauss–Newton on the reprojection of the snapshot's inliers at their depth
            (:mod:`~snapnav.core.homing.planar_pose`; planar motion models only) and the twist
            is λ times that pose. Off by default: it is as good as the snapshot's depths (on
            the placed boat at 20–24° and 1 m: lateral error 0.65 → 0.09 m with the true
            depth, but 0.43 → 0.62 m with depths triangulated along the path).
        refine_min_rad: the least first-pass heading difference that gets the refinement.
        heading_sensor: what homing does when both views carry a compass / IMU heading
            (:attr:`snapnav.Frame.heading_rad`), with θ_s = ψ_snapshot − ψ_robot (wrapped) the
            sensors' heading difference. ``"fuse"`` (default): the current points are turned
            by θ_s exactly (:mod:`.derotate`), the image measures the heading left over,
            θ_d = θ_s + θ₂, and the two are averaged by their σ,
            θ = w·θ_s + (1 − w)·θ_d, w = σ_i²/(σ_i² + σ_s²), where the image's σ grows with
            the turn it sees first, σ_i = σ_i0 + c·|θ_img| (the first-order model's error and
            the trade of heading for offset: 4–8° at 22° in ``harbor``, ``docs/boat.md``);
            then the points are turned by θ and the image solves the translation alone,
            λ·(p* − p′) = J_v·(vx, vy). Near the snapshot the image's heading wins, across a
            boat's crab angle the sensors'. ``"hold"``: θ = θ_s. ``"off"``, or no heading in a
            view: the image alone. Planar motion models only.
        heading_sensor_sigma_rad: σ_s of the sensors' heading difference between the runs.
        heading_image_sigma_rad, heading_image_sigma_per_rad: σ_i0 and c of the image's
            heading for ``"fuse"``.
    """

    gain: float = 1.0
    min_matches: int = 4
    min_inliers: int = 6
    ransac_max_iterations: int = 256
    ransac_confidence: float = 0.999
    ransac_threshold_px: float = 30.0
    ransac_threshold_rel: float = 0.3
    ransac_seed: int = 0
    prefilter: Prefilter = "none"
    prefilter_threshold_px: float = 3.0
    max_condition: float = 1e5
    min_spread_px: float = 2.0
    magnitude_length_m: float = DEFAULT_MAGNITUDE_LENGTH_M
    features: FeatureConfig = field(default_factory=FeatureConfig)
    match_ratio: float = DEFAULT_RATIO
    cross_check: bool = False
    match_backend: Backend = "auto"
    depth_source: DepthSource = "current_then_target"
    motion: Motion = "planar"
    far_points: FarPoints = "fallback"
    translation_prior: float = 0.02
    water_features: Literal["keep", "drop"] = "keep"
    heading_prior: HeadingPrior = "auto"
    heading_bin_px: float = DEFAULT_BIN_PX
    heading_window: float = 0.1
    heading_min_support: float = 0.1
    heading_check_max_inliers: int = 30
    heading_check_tolerance: float = 0.034
    derotate: Derotate = "off"
    derotate_min_rad: float = 0.05
    refine_pose: RefinePose = "off"
    refine_min_rad: float = 0.1
    heading_sensor: HeadingSensor = "fuse"
    heading_sensor_sigma_rad: float = math.radians(2.0)
    heading_image_sigma_rad: float = math.radians(0.3)
    heading_image_sigma_per_rad: float = 0.5

    def __post_init__(self) -> None:
        def need(ok: bool, what: str) -> None:
            if not ok:
                raise ConfigError(f"HomingConfig: {what}")

        need(self.gain > 0 and math.isfinite(self.gain), f"gain must be > 0, got {self.gain}")
        need(
            self.min_matches >= 4, f"min_matches must be >= 4 (thesis: > 3), got {self.min_matches}"
        )
        need(self.min_inliers >= MIN_POINTS, f"min_inliers must be >= 3, got {self.min_inliers}")
        need(self.ransac_max_iterations >= 1, "ransac_max_iterations must be >= 1")
        need(0.0 < self.ransac_confidence < 1.0, "ransac_confidence must be in (0, 1)")
        need(self.ransac_threshold_px > 0, "ransac_threshold_px must be > 0")
        need(self.ransac_threshold_rel >= 0, "ransac_threshold_rel must be >= 0")
        need(
            self.prefilter in ("none", "homography", "fundamental"),
            f"prefilter must be 'none', 'homography' or 'fundamental', got {self.prefilter!r}",
        )
        need(self.prefilter_threshold_px > 0, "prefilter_threshold_px must be > 0")
        need(self.max_condition > 1, "max_condition must be > 1")
        need(self.min_spread_px >= 0, "min_spread_px must be >= 0")
        need(self.magnitude_length_m > 0, "magnitude_length_m must be > 0")
        need(isinstance(self.features, FeatureConfig), "features must be a FeatureConfig")
        need(
            self.depth_source in ("current", "current_then_target"),
            f"depth_source must be 'current' or 'current_then_target', got {self.depth_source!r}",
        )
        need(self.motion in MOTIONS, f"motion must be one of {MOTIONS}, got {self.motion!r}")
        need(
            self.far_points in ("fallback", "infinity"),
            f"far_points must be 'fallback' or 'infinity', got {self.far_points!r}",
        )
        need(
            self.translation_prior >= 0 and math.isfinite(self.translation_prior),
            f"translation_prior must be >= 0, got {self.translation_prior}",
        )
        need(self.water_features in ("keep", "drop"), "water_features must be 'keep' or 'drop'")
        need(
            self.derotate in ("on", "off"),
            f"derotate must be 'on' or 'off', got {self.derotate!r}",
        )
        need(
            self.derotate_min_rad >= 0 and math.isfinite(self.derotate_min_rad),
            f"derotate_min_rad must be >= 0, got {self.derotate_min_rad}",
        )
        need(
            self.refine_pose in ("on", "off"),
            f"refine_pose must be 'on' or 'off', got {self.refine_pose!r}",
        )
        need(
            self.refine_min_rad >= 0 and math.isfinite(self.refine_min_rad),
            f"refine_min_rad must be >= 0, got {self.refine_min_rad}",
        )
        need(
            self.heading_prior in ("auto", "report", "seed", "check"),
            f"heading_prior must be 'auto', 'report', 'seed' or 'check', got "
            f"{self.heading_prior!r}",
        )
        need(self.heading_check_max_inliers >= 0, "heading_check_max_inliers must be >= 0")
        need(
            0 < self.heading_check_tolerance <= 1,
            f"heading_check_tolerance must be in (0, 1], got {self.heading_check_tolerance}",
        )
        need(
            self.heading_sensor in ("hold", "fuse", "off"),
            f"heading_sensor must be 'hold', 'fuse' or 'off', got {self.heading_sensor!r}",
        )
        need(
            self.heading_sensor_sigma_rad > 0 and math.isfinite(self.heading_sensor_sigma_rad),
            f"heading_sensor_sigma_rad must be > 0, got {self.heading_sensor_sigma_rad}",
        )
        need(
            self.heading_image_sigma_rad > 0 and math.isfinite(self.heading_image_sigma_rad),
            f"heading_image_sigma_rad must be > 0, got {self.heading_image_sigma_rad}",
        )
        need(
            self.heading_image_sigma_per_rad >= 0
            and math.isfinite(self.heading_image_sigma_per_rad),
            f"heading_image_sigma_per_rad must be >= 0, got {self.heading_image_sigma_per_rad}",
        )
        need(self.heading_bin_px > 0, "heading_bin_px must be > 0")
        need(0 < self.heading_window <= 1, "heading_window must be in (0, 1]")
        need(0 <= self.heading_min_support <= 1, "heading_min_support must be in [0, 1]")
        MatchConfig(self.match_ratio, self.cross_check, None, self.match_backend)  # validates

    def for_robot(self, robot: str) -> HomingConfig:
        """This config with its per-robot ``"auto"`` options resolved for ``robot``: the
        features' normalisation (:func:`~snapnav.core.features.resolved_normalize`) and the
        heading prior (:func:`resolved_heading_prior`). What the navigator homes with.

        >>> c = HomingConfig().for_robot("boat")
        >>> c.features.normalize, c.heading_prior
        ('none', 'report')
        """
        norm = resolved_normalize(self.features.normalize, robot)
        prior = resolved_heading_prior(self.heading_prior, robot)
        if norm == self.features.normalize and prior == self.heading_prior:
            return self
        features = replace(self.features, normalize=norm)
        return replace(self, features=features, heading_prior=prior)

    @property
    def match(self) -> MatchConfig:
        """The matching options as a :class:`~snapnav.core.matching.MatchConfig`."""
        return MatchConfig(
            ratio=self.match_ratio, cross_check=self.cross_check, backend=self.match_backend
        )


def _check_views(cam: CameraModel, current: View, target: View) -> None:
    for name, v in (("current", current), ("target", target)):
        if not isinstance(v, View):
            raise InputError(f"{name} must be a View, got {type(v).__name__}")
        if (v.image_width, v.image_height) != (cam.width, cam.height):
            raise InputError(
                f"{name} view is from a {v.image_width}×{v.image_height} image but the camera "
                f"model is {cam.width}×{cam.height}"
            )
    if current.feature_type != target.feature_type:
        raise InputError(
            f"views have different feature types: current {current.feature_type!r}, target "
            f"{target.feature_type!r}; describe both with the same FeatureConfig"
        )
    dc, dt = current.descriptors, target.descriptors
    if dc.dtype != dt.dtype or dc.shape[1] != dt.shape[1]:
        raise InputError(
            f"views' descriptors are not comparable: current {dc.shape[1]}×{dc.dtype}, target "
            f"{dt.shape[1]}×{dt.dtype} (same feature type with different parameters?)"
        )


class _Consensus(NamedTuple):
    """RANSAC's inliers (indices into the matches) and eq. 4.6 solved on them."""

    inliers: IntArray
    J: FloatArray
    b: FloatArray
    q: FloatArray
    twist_camera: FloatArray
    twist_robot: FloatArray


class _Failed(NamedTuple):
    """Why a consensus could not be had (a :class:`HomingResult` failure's fields)."""

    reason: FailureReason
    detail: str
    n_inliers: int = 0


def _minor_spread(uv: FloatArray) -> float:
    """Standard deviation (px) of points (N×2) along their minor principal axis: the square
    root of the smaller eigenvalue of their 2×2 covariance [[a, b], [b, c]],
    (a + c)/2 − √(((a − c)/2)² + b²)."""
    c = uv - uv.mean(axis=0)
    a, b, d = np.einsum("ki,kj->ij", c, c).ravel()[[0, 1, 3]] / max(uv.shape[0], 1)
    minor = 0.5 * (a + d) - math.hypot(0.5 * (a - d), b)
    return math.sqrt(max(minor, 0.0))


class VisualHoming:
    """Visual homing with one camera and one configuration (thesis ch. 4).

    >>> import snapnav
    >>> cam = snapnav.CameraModel(fx=525.0, fy=525.0, cx=319.5, cy=239.5, width=640, height=480)
    >>> homing = VisualHoming(cam)
    >>> black = np.zeros((480, 640), np.uint8)
    >>> homing.home(homing.describe(black), homing.describe(black)).reason.name
    'TOO_FEW_FEATURES'
    """

    def __init__(self, camera: CameraModel, config: HomingConfig | None = None) -> None:
        if not isinstance(camera, CameraModel):
            raise InputError(f"camera must be a CameraModel, got {type(camera).__name__}")
        self.camera = camera
        self.config = config if config is not None else HomingConfig()
        self._detector = create_detector(self.config.features)
        self._match = self.config.match
        self._basis = motion_basis(camera, self.config.motion)
        prior = translation_prior(camera, self._basis, self.config.translation_prior)
        self._prior = prior if np.any(prior > 0.0) else None
        k = 6 if self._basis is None else self._basis.shape[1]
        self._prior_rows = prior_rows(self._prior, k)  # appended to every solve
        #: robot-frame components a restricted motion model does not have (exact zeros)
        self._absent = {"free": [], "planar": [2, 3, 4], "planar_tilt": [2]}[self.config.motion]

    @property
    def detector(self) -> Any:
        """The detector this homing describes frames with (built once, from ``config``)."""
        return self._detector

    def describe(
        self,
        image: NDArray[Any],
        depth: NDArray[Any] | None = None,
        stamp: float | None = None,
        heading_rad: float | None = None,
    ) -> View:
        """One frame → :class:`View` (:func:`snapnav.core.features.describe` with this camera);
        ``heading_rad``: the robot's compass / IMU heading at the capture (kept in the view)."""
        view = describe(
            image,
            depth,
            camera=self.camera,
            config=self.config.features,
            stamp=stamp,
            detector=self._detector,
        )
        return view if heading_rad is None else replace(view, heading_rad=heading_rad)

    def _solve(
        self, p: FloatArray, p_star: FloatArray, Z: FloatArray, fixed_yaw: bool = False
    ) -> tuple[FloatArray, FloatArray, FloatArray, float]:
        """(J, b, q, condition) of ν = λ·J⁺·(p* − p) in the motion model's unknowns q, with the
        ridge rows of the translation prior in the condition and the solve (eq. 4.6);
        ``fixed_yaw`` (a planar model): ωz is known to be zero and not solved for (q keeps
        its place, 0)."""
        J = _jacobian_blocks(self.camera, p, Z).reshape(-1, 6)
        if self._basis is not None:
            J = J @ self._basis  # 2N×k: the unknowns are the robot's motions q
        b = self.config.gain * (p_star - p).reshape(-1)
        rows = self._prior_rows
        if fixed_yaw and self._basis is not None:
            J = J.copy()
            J[:, 2] = 0.0  # q = (vx, vy, ωz, …): ωz is the third unknown
            yaw_row = np.zeros((1, self._basis.shape[1]))
            yaw_row[0, 2] = 1.0  # holds it at 0 and keeps the solve's condition meaningful
            rows = np.vstack((rows, yaw_row))
        q, cond = _solve_conditioned(
            np.vstack((J, rows)), np.concatenate((b, np.zeros(rows.shape[0])))
        )
        return J, b, q, cond

    def _derotated(
        self, p: FloatArray, p_star: FloatArray, Z: FloatArray, yaw: float, fixed: bool = False
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray] | None:
        """The second pass of :mod:`.derotate`: (twist_robot, twist_camera, J, q, b) of the
        solve after the rotation ``yaw`` is removed (``fixed``: no rotation left to solve, the
        translation only); None when it is not finite or well conditioned (the first pass then
        stands)."""
        cam, cfg = self.camera, self.config
        p2, Z2 = derotated_points(cam, p, Z, yaw)
        if not (np.all(np.isfinite(p2)) and np.all(Z2 > 0.0)):
            return None
        J, b, q, cond = self._solve(p2, p_star, Z2, fixed)
        if not cond <= cfg.max_condition:
            return None
        tc2 = q if self._basis is None else np.asarray(self._basis @ q)
        tr2 = camera_to_robot(cam, tc2)
        pose = composed_pose(cam, yaw, tr2[[0, 1, 5]] / cfg.gain)
        twist_robot = np.zeros(6)
        twist_robot[[0, 1, 5]] = cfg.gain * pose
        twist_robot[3:5] = tr2[3:5]  # a tilt model's roll and pitch rates, unchanged
        twist_robot[self._absent] = 0.0
        twist_camera = robot_to_camera(cam, twist_robot)
        if not (np.all(np.isfinite(twist_robot)) and np.all(np.isfinite(twist_camera))):
            return None
        return twist_robot, twist_camera, J, q, b

    def _with_sensor_yaw(
        self, p: FloatArray, p_star: FloatArray, Z: FloatArray, sensor_yaw: float, image_yaw: float
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray] | None:
        """The solve with a heading sensor's θ_s (``HomingConfig.heading_sensor``): for
        ``"fuse"``, turn by θ_s and let the image measure the heading θ_d = θ_s + θ₂, then
        θ = w·θ_s + (1 − w)·θ_d with w = σ_i²/(σ_i² + σ_s²) and the image's σ_i growing with
        the first-order heading θ_img, σ_i = σ_i0 + c·|θ_img|; for ``"hold"``, θ = θ_s. Then
        turn by θ and solve the translation alone. None when a pass is not usable."""
        cfg = self.config
        yaw = sensor_yaw
        if cfg.heading_sensor == "fuse":
            free = self._derotated(p, p_star, Z, sensor_yaw)
            if free is None:
                return None
            image = float(free[0][5]) / cfg.gain
            s_i = cfg.heading_image_sigma_rad + cfg.heading_image_sigma_per_rad * abs(image_yaw)
            w = s_i**2 / (s_i**2 + cfg.heading_sensor_sigma_rad**2)
            yaw = w * sensor_yaw + (1.0 - w) * image
        return self._derotated(p, p_star, Z, yaw, fixed=True)

    def home(self, current: View, target: View) -> HomingResult:
        """Homing twist from the current view towards the target (snapshot) view (thesis 4.2).

        Matches current → target descriptors, optionally pre-filters by USAC, runs RANSAC on
        the velocity, solves ν_C = λ·J⁺·(p* − p) on the inliers with the current view's depths
        (or the snapshot's, see ``HomingConfig.depth_source``), transforms to the robot frame
        and computes the magnitude.

        Returns:
            A :class:`HomingResult`; on failure ``ok`` is False with a :class:`FailureReason`.

        Raises:
            InputError: views that are not comparable (feature type, descriptor size, image
                size different from the camera's).
        """
        _check_views(self.camera, current, target)
        cfg = self.config
        counts = {"n_current_features": current.n, "n_target_features": target.n}
        if current.n < cfg.min_matches or target.n < cfg.min_matches:
            return HomingResult.failure(
                FailureReason.TOO_FEW_FEATURES,
                f"{current.n} current and {target.n} target features; need {cfg.min_matches}",
                **counts,
            )
        matches = match_descriptors(current.descriptors, target.descriptors, self._match)
        n_matches = len(matches)
        if n_matches < cfg.min_matches:
            return HomingResult.failure(
                FailureReason.TOO_FEW_MATCHES,
                f"{n_matches} matches; need {cfg.min_matches}",
                n_matches=n_matches,
                **counts,
            )
        p = current.uv[matches.query_idx]
        p_star = target.uv[matches.train_idx]
        Z = current.depth_m[matches.query_idx]
        valid_depth = current.depth_valid[matches.query_idx]
        if cfg.depth_source == "current_then_target":
            borrow = ~valid_depth & target.depth_valid[matches.train_idx]
            if borrow.any():
                Z = np.where(borrow, target.depth_m[matches.train_idx], Z)
                valid_depth = valid_depth | borrow
        # the snapshot's own depth of each match, for the pose refinement only: measured or
        # triangulated where it has one, else the depth the solve uses
        Z_star = None
        if cfg.refine_pose == "on":
            own = target.depth_valid[matches.train_idx]
            Z_star = np.where(own, target.depth_m[matches.train_idx], Z)
        if cfg.water_features == "drop":  # features on the water do not vote (homing/water.py)
            dry = off_water(self.camera, p, p_star, Z, valid_depth)
            p, p_star, Z, valid_depth = p[dry], p_star[dry], Z[dry], valid_depth[dry]
            Z_star = None if Z_star is None else Z_star[dry]
        ps, pc = target.heading_rad, current.heading_rad
        sensor_yaw = self._sensor_yaw(None if ps is None or pc is None else ps - pc)
        return self._solve_matches(p, p_star, Z, valid_depth, n_matches, counts, Z_star, sensor_yaw)

    def _sensor_yaw(self, yaw: float | None) -> float | None:
        """The sensors' heading difference θ_s = ψ_snapshot − ψ_robot wrapped to (−π, π], when
        this homing uses one: None for None, with ``heading_sensor="off"`` or free motion."""
        if yaw is None or self.config.heading_sensor == "off" or self.config.motion == "free":
            return None
        return math.remainder(yaw, math.tau)

    def home_matches(
        self,
        current_uv: Any,
        target_uv: Any,
        depth: Any,
        depth_valid: Any | None = None,
        target_depth: Any | None = None,
        sensor_yaw_rad: float | None = None,
    ) -> HomingResult:
        """Homing from already matched pixel pairs (N×2 each) and current depths (N,).

        The same pipeline as :meth:`home` after matching: pre-filter, RANSAC, solve, transform.
        ``depth_valid`` (N, bool) marks depths that were measured (default: all fallback).
        ``target_depth`` (N,): the snapshot's depth of each pair, for ``refine_pose`` (default:
        ``depth``). ``sensor_yaw_rad``: a heading sensor's θ_s = ψ_snapshot − ψ_robot to fuse
        (``HomingConfig.heading_sensor``; None: the image alone).
        """
        p = _as_uv(current_uv, "current_uv")
        p_star = _as_uv(target_uv, "target_uv")
        if p.shape != p_star.shape:
            raise InputError(f"current_uv {p.shape} and target_uv {p_star.shape} differ")
        Z = _as_depth(depth, p.shape[0])
        valid = (
            np.zeros(p.shape[0], dtype=bool)
            if depth_valid is None
            else np.asarray(depth_valid, dtype=bool).reshape(p.shape[0])
        )
        n = p.shape[0]
        counts = {"n_current_features": n, "n_target_features": n}
        if n < self.config.min_matches:
            return HomingResult.failure(
                FailureReason.TOO_FEW_MATCHES,
                f"{n} matches; need {self.config.min_matches}",
                n_matches=n,
                **counts,
            )
        Z_star = None if target_depth is None else _as_depth(target_depth, n)
        yaw = self._sensor_yaw(as_heading(sensor_yaw_rad, "sensor_yaw_rad"))
        return self._solve_matches(p, p_star, Z, valid, n, counts, Z_star, yaw)

    def _consensus(
        self, p: FloatArray, p_star: FloatArray, Zs: FloatArray, idx: IntArray
    ) -> _Consensus | _Failed:
        """RANSAC on the matches ``idx``, then eq. 4.6 on exactly its inliers: the inliers, the
        solve and the twist in both frames, or why there is none."""
        cam, cfg = self.camera, self.config
        ransac = ransac_twist(
            cam,
            p[idx],
            p_star[idx],
            Zs[idx],
            gain=cfg.gain,
            threshold_px=cfg.ransac_threshold_px,
            threshold_rel=cfg.ransac_threshold_rel,
            max_iterations=cfg.ransac_max_iterations,
            confidence=cfg.ransac_confidence,
            seed=cfg.ransac_seed,
            basis=self._basis,
            prior=self._prior,
        )
        if ransac.twist_camera is None:
            return _Failed(
                FailureReason.DEGENERATE_GEOMETRY,
                f"no non-degenerate 3-point sample among {idx.size} matches "
                "(coincident or collinear points)",
            )
        inl = idx[ransac.inliers]
        n_inliers = int(inl.size)
        if n_inliers < cfg.min_inliers:
            return _Failed(
                FailureReason.TOO_FEW_INLIERS,
                f"RANSAC kept {n_inliers} of {idx.size} matches; need {cfg.min_inliers}",
                n_inliers,
            )
        spread = _minor_spread(p[inl])
        if spread < cfg.min_spread_px:
            return _Failed(
                FailureReason.DEGENERATE_GEOMETRY,
                f"inlier points are collinear or coincident (minor spread {spread:.2g} px)",
                n_inliers,
            )
        J, b, q, cond = self._solve(p[inl], p_star[inl], Zs[inl])
        if not cond <= cfg.max_condition:
            return _Failed(
                FailureReason.DEGENERATE_GEOMETRY,
                f"ill-conditioned image Jacobian (condition {cond:.3g} > {cfg.max_condition:.3g})",
                n_inliers,
            )
        twist_camera = q if self._basis is None else np.asarray(self._basis @ q)
        twist_robot = camera_to_robot(cam, twist_camera)
        twist_robot[self._absent] = 0.0  # exact zeros where the motion model has none
        if not (np.all(np.isfinite(twist_camera)) and np.all(np.isfinite(twist_robot))):
            return _Failed(FailureReason.NOT_FINITE, "the solved twist is not finite", n_inliers)
        return _Consensus(inl, J, b, q, twist_camera, twist_robot)

    def _disagrees(self, twist_robot: FloatArray, shift_px: float) -> bool:
        """Whether the twist's heading θ = ω_z/λ moves the image centre, fx·tan θ, by more than
        ``heading_check_tolerance`` of the width from the vote's ``shift_px``."""
        cam, cfg = self.camera, self.config
        theta = float(np.clip(twist_robot[5] / cfg.gain, -1.5, 1.5))
        return abs(cam.fx * math.tan(theta) - shift_px) > cfg.heading_check_tolerance * cam.width

    def _solve_matches(
        self,
        p: FloatArray,
        p_star: FloatArray,
        Z: FloatArray,
        depth_valid: BoolArray,
        n_matches: int,
        counts: dict[str, int],
        Z_star: FloatArray | None = None,
        sensor_yaw: float | None = None,
    ) -> HomingResult:
        cfg, cam = self.config, self.camera
        du = centre_shifts(p[:, 0], p_star[:, 0], cam.cx, cam.fx)
        vote = vote_horizontal_shift(du, cam.width, cfg.heading_bin_px)
        shift_px = math.nan if vote is None else vote.shift_px
        shift_support = 0.0 if vote is None else vote.support

        def fail(reason: FailureReason, detail: str, n_inliers: int = 0) -> HomingResult:
            failed = HomingResult.failure(
                reason, detail, n_matches=n_matches, n_inliers=n_inliers, **counts
            )
            return replace(
                failed,
                rejected_current_uv=p,
                rejected_target_uv=p_star,
                shift_px=shift_px,
                shift_support=shift_support,
            )

        keep = geometric_prefilter(
            p,
            p_star,
            cfg.prefilter,
            threshold_px=cfg.prefilter_threshold_px,
            seed=cfg.ransac_seed,
        )
        if isinstance(keep, str):
            return fail(FailureReason.ESTIMATOR_FAILED, keep)
        seeded = (
            cfg.heading_prior == "seed"
            and vote is not None
            and vote.support >= cfg.heading_min_support
        )
        if seeded and vote is not None:
            keep = keep & (np.abs(du - vote.shift_px) <= cfg.heading_window * cam.width)
        n_kept = int(np.count_nonzero(keep))
        if n_kept < cfg.min_inliers:
            return fail(
                FailureReason.TOO_FEW_INLIERS,
                f"{'heading seed' if seeded else cfg.prefilter} pre-filter kept {n_kept} of "
                f"{n_matches}; need {cfg.min_inliers}",
                n_kept,
            )
        idx = np.flatnonzero(keep)
        Zs = np.where(depth_valid, Z, np.inf) if cfg.far_points == "infinity" else Z
        got = self._consensus(p, p_star, Zs, idx)
        if isinstance(got, _Failed):
            return fail(got.reason, got.detail, got.n_inliers)
        checked = False
        if (
            cfg.heading_prior in ("check", "auto")
            and vote is not None
            and vote.support >= cfg.heading_min_support
            and got.inliers.size < cfg.heading_check_max_inliers
            and self._disagrees(got.twist_robot, vote.shift_px)
        ):  # a weak twist the vote contradicts: the consensus among the matches near the vote
            near = idx[np.abs(du[idx] - vote.shift_px) <= cfg.heading_window * cam.width]
            if near.size >= cfg.min_inliers:
                again = self._consensus(p, p_star, Zs, near)
                if not isinstance(again, _Failed) and not self._disagrees(
                    again.twist_robot, vote.shift_px
                ):
                    got, checked = again, True
        inl, J, b, q, twist_camera, twist_robot = got
        n_inliers = int(inl.size)
        p_in, ps_in, Z_in = p[inl], p_star[inl], Z[inl]
        yaw0 = float(twist_robot[5]) / cfg.gain
        fused = None
        if sensor_yaw is not None:  # a compass / IMU heading (HomingConfig.heading_sensor)
            fused = self._with_sensor_yaw(p_in, ps_in, Zs[inl], sensor_yaw, yaw0)
        if fused is not None:
            twist_robot, twist_camera, J, q, b = fused
        elif cfg.derotate == "on" and cfg.motion != "free" and abs(yaw0) >= cfg.derotate_min_rad:
            second = self._derotated(p_in, ps_in, Zs[inl], yaw0)
            if second is not None:
                twist_robot, twist_camera, J, q, b = second
        first_yaw = float(twist_robot[5]) / cfg.gain
        if (
            fused is None
            and cfg.refine_pose == "on"
            and cfg.motion != "free"
            and abs(first_yaw) >= cfg.refine_min_rad
        ):
            depth_star = Zs[inl] if Z_star is None else Z_star[inl]
            refined = refine_planar_pose(
                cam, p_in, ps_in, depth_star, twist_robot[[0, 1, 5]] / cfg.gain,
                huber_px=cfg.ransac_threshold_px,
            )  # fmt: skip
            if refined is not None:
                twist_robot = twist_robot.copy()
                twist_robot[[0, 1, 5]] = cfg.gain * refined
                twist_robot[self._absent] = 0.0
                twist_camera = robot_to_camera(cam, twist_robot)
        r = (np.einsum("ki,i->k", J, q) - b).reshape(-1, 2)
        rejected = np.ones(p.shape[0], dtype=bool)
        rejected[inl] = False
        residual_px = float(np.sqrt(np.mean(np.sum(r * r, axis=1)))) / cfg.gain
        return HomingResult(
            ok=True,
            twist_camera=twist_camera,
            twist_robot=twist_robot,
            magnitude=homing_magnitude(twist_robot, cfg.gain, cfg.magnitude_length_m),
            n_matches=n_matches,
            n_inliers=n_inliers,
            current_uv=p_in,
            target_uv=ps_in,
            fallback_fraction=float(1.0 - np.count_nonzero(depth_valid[inl]) / n_inliers),
            n_current_features=counts["n_current_features"],
            n_target_features=counts["n_target_features"],
            residual_px=residual_px,
            inlier_depth_m=Z_in,
            rejected_current_uv=p[rejected],
            rejected_target_uv=p_star[rejected],
            gain=cfg.gain,
            inlier_shift_px=float(np.nanmedian(du[inl]))
            if np.isfinite(du[inl]).any()
            else math.nan,
            shift_px=shift_px,
            shift_support=shift_support,
            sensor_yaw_rad=math.nan if fused is None or sensor_yaw is None else sensor_yaw,
            image_yaw_rad=yaw0,
            heading_checked=checked,
        )
