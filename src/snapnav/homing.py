"""Visual homing: the image Jacobian, the IBVS control law, RANSAC and :class:`VisualHoming`.

Thesis chapter 4. The free functions are the API; :class:`VisualHoming` only holds the camera and
the options and runs the pipeline of figure 4.1:

    describe (4.2.2) → match (4.2.2) → geometric pre-filter (optional, USAC)
      → RANSAC on the velocity (4.2.3) → ν_C = λ·J⁺·(p* − p) on the inliers (4.1, 4.2.4)
      → camera to robot frame (4.2.5) → magnitude (:func:`snapnav.homing_result.homing_magnitude`)

Conventions (DESIGN.md): camera frame x right, y down, z forward; robot frame x forward, y left,
z up; twists are (vx, vy, vz, ωx, ωy, ωz), float64 (6,), in m/s and rad/s. Pixel pairs are N×2;
stacked Jacobians are 2N×6 with rows u₁, v₁, u₂, v₂, …

Every failure of :meth:`VisualHoming.home` is a :class:`~snapnav.homing_result.HomingResult` with
a :class:`~snapnav.homing_result.FailureReason` and magnitude +∞, never an exception and never a
zero twist posing as success; only unusable *inputs* raise :class:`~snapnav.errors.InputError`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal

import cv2
import numpy as np
from numpy.typing import NDArray

from snapnav.camera import CameraModel
from snapnav.errors import ConfigError, InputError
from snapnav.features import FeatureConfig, create_detector, describe
from snapnav.homing_result import (
    DEFAULT_MAGNITUDE_LENGTH_M,
    FailureReason,
    HomingResult,
    homing_magnitude,
)
from snapnav.matching import DEFAULT_RATIO, Backend, MatchConfig, match_descriptors
from snapnav.view import View

__all__ = [
    "HomingConfig",
    "Prefilter",
    "RansacResult",
    "VisualHoming",
    "camera_to_robot",
    "geometric_prefilter",
    "ibvs_twist",
    "image_jacobian",
    "jacobian_condition",
    "ransac_twist",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
Prefilter = Literal["none", "homography", "fundamental"]
DepthSource = Literal["current", "current_then_target"]

#: Fewest points of a well-posed 6-DOF solve (2 equations each).
MIN_POINTS = 3


# -- boundary checks ---------------------------------------------------------------------------


def _as_uv(uv: Any, name: str) -> FloatArray:
    a = np.asarray(uv, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 2:
        raise InputError(f"{name} must be N×2 pixel positions, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name} must be finite")
    return a


def _as_depth(depth: Any, n: int) -> FloatArray:
    d = np.asarray(depth, dtype=np.float64)
    if d.ndim == 0:
        d = np.full(n, float(d))
    if d.shape != (n,):
        raise InputError(f"depth must have shape ({n},) (one Z per point), got {d.shape}")
    if not np.all(np.isfinite(d)) or np.any(d <= 0.0):
        raise InputError("depth must be finite and positive (metres along the optical axis)")
    return d


def _as_twist(twist: Any, name: str) -> FloatArray:
    t = np.asarray(twist, dtype=np.float64)
    if t.shape != (6,):
        raise InputError(f"{name} must have shape (6,) (vx, vy, vz, ωx, ωy, ωz), got {t.shape}")
    return t


# -- the control law (thesis 4.1, 4.2.4, 4.2.5) -------------------------------------------------


def _jacobian_blocks(cam: CameraModel, uv: FloatArray, Z: FloatArray) -> FloatArray:
    """Per-point image Jacobians, N×2×6 (unchecked inputs; see :func:`image_jacobian`)."""
    fx, fy = cam.fx, cam.fy
    u = uv[:, 0] - cam.cx
    v = uv[:, 1] - cam.cy
    n = uv.shape[0]
    J = np.zeros((n, 2, 6))
    J[:, 0, 0] = -fx / Z
    J[:, 0, 2] = u / Z
    J[:, 0, 3] = u * v / fy
    J[:, 0, 4] = -(fx * fx + u * u) / fx
    J[:, 0, 5] = fx * v / fy
    J[:, 1, 1] = -fy / Z
    J[:, 1, 2] = v / Z
    J[:, 1, 3] = (fy * fy + v * v) / fy
    J[:, 1, 4] = -u * v / fx
    J[:, 1, 5] = -fy * u / fx
    return J


def image_jacobian(cam: CameraModel, uv: Any, depth: Any) -> FloatArray:
    """Stacked image Jacobian of N point features (thesis eq. 4.1, 4.2; Corke 2011, §15.2.1).

    With ū = u − cx, v̄ = v − cy and Z the point's depth in the current view, each point gives
    two rows of ṗ = J·ν_C (the pixel velocity when the camera moves with twist ν_C)::

        [ -fx/Z    0      ū/Z   ū·v̄/fy        -(fx² + ū²)/fx   fx·v̄/fy ]
        [   0    -fy/Z    v̄/Z   (fy² + v̄²)/fy  -ū·v̄/fx         -fy·ū/fx ]

    Args:
        cam: intrinsics fx, fy, cx, cy.
        uv: N×2 pixel positions (u, v) of the points in the current image.
        depth: (N,) depths Z in metres (or one scalar for all points), positive.

    Returns:
        (2N×6) float64, rows u₁, v₁, u₂, v₂, …; columns vx, vy, vz, ωx, ωy, ωz (camera frame).

    >>> from snapnav.camera import CameraModel
    >>> cam = CameraModel(fx=800.0, fy=800.0, cx=320.0, cy=240.0, width=640, height=480)
    >>> image_jacobian(cam, [[400.0, 300.0]], [2.0]).tolist()
    [[-400.0, 0.0, 40.0, 6.0, -808.0, 60.0], [0.0, -400.0, 30.0, 804.5, -6.0, -80.0]]
    """
    p = _as_uv(uv, "uv")
    Z = _as_depth(depth, p.shape[0])
    return _jacobian_blocks(cam, p, Z).reshape(-1, 6)


def _gram_eig(J: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Column norms (6,), eigenvalues (6,) and eigenvectors (6×6) of the column-scaled Gram matrix.

    With D = diag(column norms) and J_s = J·D⁻¹, the eigenvectors of J_sᵀ·J_s are the right
    singular vectors of J_s and its eigenvalues the squared singular values. Computed with einsum,
    not BLAS: OpenBLAS multi-threads the level-2 calls inside LAPACK's least squares for a
    2N×6 matrix, and on a two-core robot computer its spinning threads then compete with OpenCV's
    (measured: RANSAC 1.8 → 28 ms per frame under load).
    """
    norms = np.sqrt(np.einsum("ki,ki->i", J, J))
    safe = np.where(norms > 0.0, norms, 1.0)
    Js = J / safe
    w, V = np.linalg.eigh(np.einsum("ki,kj->ij", Js, Js))
    return safe, np.asarray(w, dtype=np.float64), np.asarray(V, dtype=np.float64)


def _solve(J: FloatArray, b: FloatArray) -> FloatArray:
    """Least-squares ν = J⁺·b of J·ν = b (J 2N×6, b 2N), like ``jacobiSvd().solve()`` (4.2.4).

    J⁺ = D⁻¹·V·Σ⁻²·Vᵀ·J_sᵀ from the eigen-decomposition of the column-scaled Gram matrix
    (:func:`_gram_eig`), singular values below 1e-12 of the largest treated as zero, followed by
    one step of iterative refinement on the residual, which recovers the accuracy that forming
    the Gram matrix costs (agrees with ``np.linalg.lstsq`` to ~1e-12 at condition numbers ≤ 1e5).
    """
    norms, w, V = _gram_eig(J)
    keep = w > w[-1] * 1e-24  # σ² > (1e-12·σ_max)²
    w_inv = np.where(keep, 1.0 / np.where(keep, w, 1.0), 0.0)

    def apply(rhs: FloatArray) -> FloatArray:
        g = np.einsum("ki,k->i", J, rhs) / norms
        return np.asarray(V @ (w_inv * (V.T @ g)) / norms, dtype=np.float64)

    nu = apply(b)
    nu = nu + apply(b - np.einsum("ki,i->k", J, nu))
    return nu


def ibvs_twist(
    cam: CameraModel, current_uv: Any, target_uv: Any, depth: Any, gain: float = 1.0
) -> FloatArray:
    """Camera twist that moves the features towards their targets (thesis eq. 4.4–4.6).

    ν_C = λ·J⁺·(p* − p), with J the stacked Jacobian (:func:`image_jacobian`) at the current
    positions p and depths Z, p* the target (snapshot) positions and λ the gain; J⁺·x is the
    least-squares solution (SVD), which minimises ‖J·ν_C − λ(p* − p)‖.

    Args:
        cam: the camera model (intrinsics).
        current_uv: N×2 positions p in the current image, N ≥ 3.
        target_uv: N×2 positions p* of the same points in the snapshot image.
        depth: (N,) depths Z of the points in the current view, metres (or one scalar).
        gain: λ > 0, in 1/s.

    Returns:
        ν_C (6,): (vx, vy, vz, ωx, ωy, ωz) in the camera frame, m/s and rad/s.

    >>> from snapnav.camera import CameraModel
    >>> cam = CameraModel(fx=500.0, fy=500.0, cx=320.0, cy=240.0, width=640, height=480)
    >>> p = np.array([[100.0, 100.0], [500.0, 120.0], [300.0, 400.0], [200.0, 300.0]])
    >>> nu = np.array([0.0, 0.0, 0.1, 0.0, 0.0, 0.0])   # forward at 0.1 m/s, points at Z = 2 m
    >>> p_star = p + (image_jacobian(cam, p, 2.0) @ nu).reshape(-1, 2)
    >>> (ibvs_twist(cam, p, p_star, 2.0).round(9) + 0.0).tolist()
    [0.0, 0.0, 0.1, 0.0, 0.0, 0.0]
    """
    p = _as_uv(current_uv, "current_uv")
    p_star = _as_uv(target_uv, "target_uv")
    if p.shape != p_star.shape:
        raise InputError(f"current_uv {p.shape} and target_uv {p_star.shape} differ in shape")
    if p.shape[0] < MIN_POINTS:
        raise InputError(f"ibvs_twist needs at least {MIN_POINTS} points, got {p.shape[0]}")
    if not (gain > 0 and math.isfinite(gain)):
        raise InputError(f"gain must be positive and finite, got {gain}")
    Z = _as_depth(depth, p.shape[0])
    J = _jacobian_blocks(cam, p, Z).reshape(-1, 6)
    return _solve(J, gain * (p_star - p).reshape(-1))


def camera_to_robot(cam: CameraModel, twist_camera: Any) -> FloatArray:
    """Camera-frame twist → robot-frame twist of the robot origin (thesis 4.2.5, sign corrected).

    ω_R = A_RC·ω_C (eq. 4.8, 4.9) and **v_R = A_RC·v_C − ω_R × r_RC**, with A_RC the rotation
    from camera to robot frame and r_RC the camera origin in the robot frame (``cam.r_RC``).
    The rigid-body relation is v_C = v_R + ω × r_RC, so the thesis's eq. 4.10 (printed with a
    plus sign) would tell a robot that should turn in place to translate by 2·ω × r_RC.

    Args:
        cam: supplies ``A_RC`` (3×3) and ``r_RC`` (3,) from ``T_robot_camera``.
        twist_camera: ν_C (6,), (vx, vy, vz, ωx, ωy, ωz) in the camera frame.

    Returns:
        ν_R (6,) in the robot frame (x forward, y left, z up).

    >>> from snapnav.camera import CameraModel, forward_looking_pose
    >>> cam = CameraModel(fx=500.0, fy=500.0, cx=320.0, cy=240.0, width=640, height=480,
    ...                   T_robot_camera=forward_looking_pose((0.2, 0.0, 0.3)))
    >>> nu_C = np.array([-0.2, 0.0, 0.0, 0.0, -1.0, 0.0])   # camera swinging as the robot turns
    >>> camera_to_robot(cam, nu_C).round(9).tolist()        # turning in place: no translation
    [0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
    """
    t = _as_twist(twist_camera, "twist_camera")
    A_RC = cam.A_RC
    w_R = A_RC @ t[3:]
    v_R = A_RC @ t[:3] - np.cross(w_R, cam.r_RC)
    return np.concatenate((v_R, w_R))


def jacobian_condition(J: FloatArray) -> float:
    """Condition number of a stacked Jacobian (2N×6) after scaling its columns to unit norm.

    The columns carry different units (pixels per m/s and per rad/s); equilibrating them first
    makes the number measure geometry (collinear or coincident points → ∞), not units.
    """
    if not np.all(np.isfinite(J)) or not np.all(np.einsum("ki,ki->i", J, J) > 0.0):
        return math.inf
    _, w, _ = _gram_eig(J)
    return math.inf if w[0] <= w[-1] * 1e-30 else float(math.sqrt(w[-1] / w[0]))


# -- RANSAC on the velocity (thesis 4.2.3) -------------------------------------------------------


@dataclass(frozen=True, eq=False)
class RansacResult:
    """Outcome of :func:`ransac_twist`.

    ``twist_camera`` (6,) is the least-squares twist on ``inliers`` (N, bool), or None when no
    non-degenerate 3-point sample was found; ``threshold_px`` the inlier threshold used;
    ``n_hypotheses`` the hypotheses scored.
    """

    twist_camera: FloatArray | None
    inliers: BoolArray
    threshold_px: float
    n_hypotheses: int


def _triangle_area(uv: FloatArray, samples: NDArray[np.intp]) -> FloatArray:
    """Areas (H,) in px² of the pixel triangles of H samples of 3 point indices (H×3)."""
    a, b, c = uv[samples[:, 0]], uv[samples[:, 1]], uv[samples[:, 2]]
    ab, ac = b - a, c - a
    return 0.5 * np.abs(ab[:, 0] * ac[:, 1] - ab[:, 1] * ac[:, 0])


def _hypotheses(
    J: FloatArray, b: FloatArray, samples: NDArray[np.intp], valid: BoolArray
) -> tuple[FloatArray, BoolArray]:
    """Solve the 6×6 systems of H samples in one batch: twists (H×6) and which are usable."""
    A = J[samples].reshape(-1, 6, 6)  # H×(3 points·2 rows)×6
    rhs = b[samples].reshape(-1, 6, 1)
    A[~valid] = np.eye(6)  # degenerate samples get a harmless system; their twist is discarded
    try:
        nu = np.linalg.solve(A, rhs)[:, :, 0]
    except np.linalg.LinAlgError:  # an exactly singular sample slipped through: go one by one
        nu = np.stack(
            [np.linalg.lstsq(a, r[:, 0], rcond=None)[0] for a, r in zip(A, rhs, strict=True)]
        )
    ok: BoolArray = valid & np.all(np.isfinite(nu), axis=1)
    return np.asarray(nu, dtype=np.float64), ok


#: Largest M·N·K of one matrix product in the hot path. OpenBLAS multi-threads bigger products,
#: and its worker threads then spin and take the two cores from OpenCV's detector threads, which
#: more than doubled describe + home times in the benchmark; smaller products stay on one thread.
_SINGLE_THREAD_MNK = 1 << 17


def _matmul_rows(A: FloatArray, B: FloatArray) -> FloatArray:
    """A (M×K) @ B (K×N) computed in row blocks small enough for a single-threaded BLAS call."""
    m, k = A.shape
    rows = max(1, _SINGLE_THREAD_MNK // max(k * B.shape[1], 1))
    if m <= rows:
        return np.asarray(A @ B, dtype=np.float64)
    out = np.empty((m, B.shape[1]))
    for start in range(0, m, rows):
        np.matmul(A[start : start + rows], B, out=out[start : start + rows])
    return out


def _scores(J2: FloatArray, b: FloatArray, nu: FloatArray, thr2: float) -> FloatArray:
    """MSAC costs (H,) of H twists (H×6): Σᵢ min(‖Jᵢν − bᵢ‖², thr²) over N points."""
    n = b.shape[0]
    pred = _matmul_rows(J2, np.ascontiguousarray(nu.T))  # 2N×H, rows u₁, v₁, …
    pred -= b.reshape(-1, 1)
    pred *= pred
    r2 = pred.reshape(n, 2, -1).sum(axis=1)  # N×H
    np.minimum(r2, thr2, out=r2)
    return np.asarray(r2.sum(axis=0), dtype=np.float64)


def _residual2(J: FloatArray, b: FloatArray, nu: FloatArray) -> FloatArray:
    """Squared residuals (N,) ‖Jᵢν − bᵢ‖² of one twist (6,)."""
    r = np.einsum("nij,j->ni", J, nu) - b
    return np.asarray((r * r).sum(axis=1), dtype=np.float64)


def ransac_twist(
    cam: CameraModel,
    current_uv: Any,
    target_uv: Any,
    depth: Any,
    *,
    gain: float = 1.0,
    threshold_px: float = 30.0,
    threshold_rel: float = 0.3,
    max_iterations: int = 256,
    confidence: float = 0.999,
    seed: int = 0,
    min_sample_area_px2: float = 10.0,
    batch: int = 64,
) -> RansacResult:
    """Robust ν_C: RANSAC whose model is the velocity itself (thesis 4.2.3), scored by MSAC.

    Each hypothesis solves the 6×6 system of 3 random matches, J_s·ν = λ(p*_s − p_s) (eq. 4.5);
    every match i is scored by its residual rᵢ = ‖Jᵢ·ν − λ(p*ᵢ − pᵢ)‖ / λ in pixels and is an
    inlier if rᵢ ≤ τ, with τ = max(threshold_px, threshold_rel · median‖p* − p‖). τ is generous
    on purpose: eq. 4.1 is exact only for small motions and most depths are usually the constant
    fallback, so correct matches have residuals of tens of pixels; a tight τ makes RANSAC prefer
    a wrong twist that a subset agrees on (measured in docs/homing.md). RANSAC is here to remove
    gross mismatches. Hypotheses are solved and scored ``batch`` at a time (one batched solve, one
    matrix product), stopping when the usual bound log(1 − confidence)/log(1 − w³) for the best
    inlier ratio w so far is reached. The best hypothesis is refitted by least squares on its
    inliers until the inlier set stops changing (at most 5 times). Samples whose pixel triangle
    is smaller than ``min_sample_area_px2`` (coincident or collinear points, eq. 4.2) are skipped.

    Args:
        cam: intrinsics.
        current_uv, target_uv: N×2 matched positions p (current) and p* (snapshot), N ≥ 3.
        depth: (N,) depths Z in the current view, metres.
        gain: λ.
        threshold_px, threshold_rel: the inlier threshold τ (see above).
        max_iterations: at most this many hypotheses.
        confidence: probability of drawing at least one all-inlier sample (stopping rule).
        seed: seed of the sampler (results are reproducible).
        min_sample_area_px2: smallest pixel triangle of a usable sample.
        batch: hypotheses solved and scored together.

    Returns:
        :class:`RansacResult`: the refitted twist (6,) and the inlier mask (N,).
    """
    p = _as_uv(current_uv, "current_uv")
    p_star = _as_uv(target_uv, "target_uv")
    n = p.shape[0]
    if p_star.shape != p.shape:
        raise InputError(f"current_uv {p.shape} and target_uv {p_star.shape} differ in shape")
    Z = _as_depth(depth, n)
    if n < MIN_POINTS:
        return RansacResult(None, np.zeros(n, dtype=bool), threshold_px, 0)
    e = p_star - p
    tau = max(threshold_px, threshold_rel * float(np.median(np.hypot(e[:, 0], e[:, 1]))))
    J = _jacobian_blocks(cam, p, Z)  # N×2×6
    J2 = J.reshape(-1, 6)
    b = gain * e  # N×2
    thr2 = (gain * tau) ** 2
    rng = np.random.default_rng(seed)

    best_cost, best_nu, done, needed = math.inf, None, 0, max_iterations
    while done < min(needed, max_iterations):
        h = min(batch, max_iterations - done)
        samples = rng.integers(0, n, size=(h, 3)).astype(np.intp)
        valid = _triangle_area(p, samples) >= min_sample_area_px2
        done += h
        if not valid.any():
            continue
        nu, ok = _hypotheses(J, b, samples, valid)
        nu = nu[ok]
        if nu.shape[0] == 0:
            continue
        cost = _scores(J2, b, nu, thr2)
        k = int(np.argmin(cost))
        if cost[k] < best_cost:
            best_cost, best_nu = float(cost[k]), nu[k]
            w = float(np.count_nonzero(_residual2(J, b, best_nu) <= thr2)) / n
            needed = _iterations_needed(w, confidence, max_iterations)
    if best_nu is None:
        return RansacResult(None, np.zeros(n, dtype=bool), tau, done)

    inliers = _residual2(J, b, best_nu) <= thr2
    nu_fit: FloatArray | None = best_nu
    for _ in range(5):
        if np.count_nonzero(inliers) < MIN_POINTS:
            break
        nu_fit = _solve(J[inliers].reshape(-1, 6), b[inliers].reshape(-1))
        refit = _residual2(J, b, nu_fit) <= thr2
        if np.array_equal(refit, inliers):
            break
        inliers = refit
    return RansacResult(nu_fit, inliers, tau, done)


def _iterations_needed(w: float, confidence: float, cap: int) -> int:
    """Hypotheses needed to draw one all-inlier 3-sample with the given confidence."""
    w3 = w**3
    if w3 >= 1.0:
        return 1
    if w3 <= 0.0:
        return cap
    return min(cap, math.ceil(math.log(1.0 - confidence) / math.log(1.0 - w3)))


# -- geometric pre-filter (OpenCV USAC) -------------------------------------------------------

#: Fewest matches each pre-filter model can be estimated from (USAC's F sampler needs 7; one
#: spare point keeps MAGSAC's sigma-consensus from running on a minimal set).
_PREFILTER_MIN = {"homography": 4, "fundamental": 8}


def geometric_prefilter(
    current_uv: FloatArray,
    target_uv: FloatArray,
    kind: Prefilter,
    *,
    threshold_px: float = 3.0,
    max_iterations: int = 1000,
    confidence: float = 0.999,
    seed: int = 0,
) -> BoolArray | str:
    """Inlier mask (N,) of a homography or fundamental matrix fitted by USAC MAGSAC++.

    Guarded: every OpenCV estimator error (e.g. ``!model.empty()`` on degenerate sets) or missing
    model becomes a string describing the failure instead of an exception. ``kind="none"``, or
    fewer matches than the model needs (4 for a homography, 8 for a fundamental matrix), gives
    an all-true mask.

    Args:
        current_uv, target_uv: N×2 matched pixel positions.
        kind: ``"none"``, ``"homography"`` or ``"fundamental"``.
        threshold_px: USAC inlier threshold (reprojection / Sampson distance), pixels.
        max_iterations, confidence, seed: USAC's stopping rule and random state.

    Returns:
        Boolean mask (N,), or an error description (str).
    """
    n = current_uv.shape[0]
    if kind == "none" or n < _PREFILTER_MIN[kind]:
        return np.ones(n, dtype=bool)
    params = cv2.UsacParams()
    params.threshold = float(threshold_px)
    params.confidence = float(confidence)
    params.maxIterations = int(max_iterations)
    params.randomGeneratorState = int(seed)
    params.sampler = cv2.SAMPLING_UNIFORM
    params.score = cv2.SCORE_METHOD_MAGSAC
    params.loMethod = cv2.LOCAL_OPTIM_SIGMA
    params.final_polisher = cv2.MAGSAC
    params.loIterations = 10
    params.loSampleSize = 14 if kind == "fundamental" else 12
    src = np.ascontiguousarray(current_uv, dtype=np.float64)
    dst = np.ascontiguousarray(target_uv, dtype=np.float64)
    try:
        if kind == "homography":
            model, mask = cv2.findHomography(src, dst, params)
        else:
            model, mask = cv2.findFundamentalMat(src, dst, params)
    except cv2.error as exc:
        lines = [line.strip(" \"'") for line in str(exc).strip().splitlines()]
        return f"USAC {kind} estimator raised: {lines[-1] if lines else exc!r}"
    if model is None or mask is None or np.size(model) == 0:
        return f"USAC {kind} estimator found no model"
    return np.asarray(mask, dtype=bool).reshape(-1)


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
        magnitude_length_m: ℓ of the magnitude (:func:`~snapnav.homing_result.homing_magnitude`).
        features: the detector (:class:`~snapnav.features.FeatureConfig`).
        match_ratio, cross_check, match_backend: matching options
            (:class:`~snapnav.matching.MatchConfig`).
        depth_source: where a match's depth Z comes from. ``"current"``: the current view's
            measurement, else the constant fallback (thesis 4.2.1). ``"current_then_target"``
            (default): where the current view has no valid depth but the snapshot measured the
            matched point, the snapshot's depth is used before falling back to the constant —
            the same 3-D point seen from a nearby pose, off by at most the pose offset along
            the optical axis, where a constant can be off by metres (thesis 7.2: depth beyond
            the sensor's range). Only the constant counts in ``fallback_fraction``.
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
        MatchConfig(self.match_ratio, self.cross_check, None, self.match_backend)  # validates

    @property
    def match(self) -> MatchConfig:
        """The matching options as a :class:`~snapnav.matching.MatchConfig`."""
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


def _minor_spread(uv: FloatArray) -> float:
    """Standard deviation (px) of points (N×2) along their minor principal axis."""
    c = uv - uv.mean(axis=0)
    cov = np.einsum("ki,kj->ij", c, c) / max(uv.shape[0], 1)
    return float(math.sqrt(max(float(np.linalg.eigvalsh(cov)[0]), 0.0)))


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

    def describe(
        self, image: NDArray[Any], depth: NDArray[Any] | None = None, stamp: float | None = None
    ) -> View:
        """One frame → :class:`View` (:func:`snapnav.features.describe` with this camera)."""
        return describe(
            image,
            depth,
            camera=self.camera,
            config=self.config.features,
            stamp=stamp,
            detector=self._detector,
        )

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
        return self._solve_matches(p, p_star, Z, valid_depth, n_matches, counts)

    def home_matches(
        self,
        current_uv: Any,
        target_uv: Any,
        depth: Any,
        depth_valid: Any | None = None,
    ) -> HomingResult:
        """Homing from already matched pixel pairs (N×2 each) and current depths (N,).

        The same pipeline as :meth:`home` after matching: pre-filter, RANSAC, solve, transform.
        ``depth_valid`` (N, bool) marks depths that were measured (default: all fallback).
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
        return self._solve_matches(p, p_star, Z, valid, n, counts)

    def _solve_matches(
        self,
        p: FloatArray,
        p_star: FloatArray,
        Z: FloatArray,
        depth_valid: BoolArray,
        n_matches: int,
        counts: dict[str, int],
    ) -> HomingResult:
        cfg, cam = self.config, self.camera

        def fail(reason: FailureReason, detail: str, n_inliers: int = 0) -> HomingResult:
            return HomingResult.failure(
                reason, detail, n_matches=n_matches, n_inliers=n_inliers, **counts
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
        n_kept = int(np.count_nonzero(keep))
        if n_kept < cfg.min_inliers:
            return fail(
                FailureReason.TOO_FEW_INLIERS,
                f"{cfg.prefilter} pre-filter kept {n_kept} of {n_matches}; need {cfg.min_inliers}",
                n_kept,
            )
        idx = np.flatnonzero(keep)
        ransac = ransac_twist(
            cam,
            p[idx],
            p_star[idx],
            Z[idx],
            gain=cfg.gain,
            threshold_px=cfg.ransac_threshold_px,
            threshold_rel=cfg.ransac_threshold_rel,
            max_iterations=cfg.ransac_max_iterations,
            confidence=cfg.ransac_confidence,
            seed=cfg.ransac_seed,
        )
        if ransac.twist_camera is None:
            return fail(
                FailureReason.DEGENERATE_GEOMETRY,
                f"no non-degenerate 3-point sample among {idx.size} matches "
                "(coincident or collinear points)",
            )
        inl = idx[ransac.inliers]
        n_inliers = int(inl.size)
        if n_inliers < cfg.min_inliers:
            return fail(
                FailureReason.TOO_FEW_INLIERS,
                f"RANSAC kept {n_inliers} of {idx.size} matches; need {cfg.min_inliers}",
                n_inliers,
            )
        p_in, ps_in, Z_in = p[inl], p_star[inl], Z[inl]
        spread = _minor_spread(p_in)
        if spread < cfg.min_spread_px:
            return fail(
                FailureReason.DEGENERATE_GEOMETRY,
                f"inlier points are collinear or coincident (minor spread {spread:.2g} px)",
                n_inliers,
            )
        J = _jacobian_blocks(cam, p_in, Z_in).reshape(-1, 6)
        cond = jacobian_condition(J)
        if not cond <= cfg.max_condition:
            return fail(
                FailureReason.DEGENERATE_GEOMETRY,
                f"ill-conditioned image Jacobian (condition {cond:.3g} > {cfg.max_condition:.3g})",
                n_inliers,
            )
        b = cfg.gain * (ps_in - p_in).reshape(-1)
        twist_camera = _solve(J, b)  # eq. 4.6 on exactly the reported inliers
        twist_robot = camera_to_robot(cam, twist_camera)
        if not (np.all(np.isfinite(twist_camera)) and np.all(np.isfinite(twist_robot))):
            return fail(FailureReason.NOT_FINITE, "the solved twist is not finite", n_inliers)
        r = (np.einsum("ki,i->k", J, twist_camera) - b).reshape(-1, 2)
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
        )
