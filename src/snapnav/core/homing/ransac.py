"""RANSAC with the velocity as the model (thesis 4.2.3) and the optional USAC pre-filter.

Sample 3 matches, solve the 6×6 system, score every match by ‖J_i·ν − λ(p*_i − p_i)‖, refit on the
inliers. The pre-filter (homography or fundamental matrix, OpenCV's USAC) is off by default.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import cv2
import numpy as np
from numpy.typing import NDArray

from snapnav.core.camera import CameraModel
from snapnav.core.homing.control_law import (
    MIN_POINTS,
    _as_depth,
    _as_uv,
    _jacobian_blocks,
    _solve,
)
from snapnav.errors import InputError

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
Prefilter = Literal["none", "homography", "fundamental"]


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
    J: FloatArray,
    b: FloatArray,
    samples: NDArray[np.intp],
    valid: BoolArray,
    prior: FloatArray | None = None,
) -> tuple[FloatArray, BoolArray]:
    """Solve the systems of H samples in one batch: twists (H×k) and which are usable.

    J is N×2×k. With k = 6 and 3 points per sample the 6×6 systems are square (eq. 4.5); with
    fewer unknowns (a planar motion, k = 3 from 2 points) the 4×k systems are solved by their
    normal equations, to which a ridge ``prior`` (k,) adds diag(prior²).
    """
    k = J.shape[2]
    m = samples.shape[1] * 2
    A = J[samples].reshape(-1, m, k)  # H×(points·2 rows)×k
    rhs = b[samples].reshape(-1, m, 1)
    if m != k or prior is not None:
        rhs = np.einsum("hmi,hmj->hij", A, rhs)
        A = np.einsum("hmi,hmj->hij", A, A)
        if prior is not None:
            A = A + np.diag(prior * prior)
    A[~valid] = np.eye(k)  # degenerate samples get a harmless system; their twist is discarded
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
    basis: FloatArray | None = None,
    prior: FloatArray | None = None,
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
        min_sample_area_px2: smallest pixel triangle of a usable sample (with fewer than 6
            unknowns, 2-point samples whose points are closer than its square root are skipped).
        batch: hypotheses solved and scored together.
        basis: B (6×k) of a restricted motion ν_C = B·q (:func:`~snapnav.core.homing.
            control_law.motion_basis`); the samples then have ⌈k/2⌉ points and the returned
            twist is still the camera twist B·q. None: the 6-DOF twist.
        prior: ridge weights (k,) on the unknowns (:func:`~snapnav.core.homing.control_law.
            translation_prior`), in every hypothesis and the refit. ``depth`` may hold +inf:
            points at infinity, which have no translation columns.

    Returns:
        :class:`RansacResult`: the refitted twist (6,) and the inlier mask (N,).
    """
    p = _as_uv(current_uv, "current_uv")
    p_star = _as_uv(target_uv, "target_uv")
    n = p.shape[0]
    if p_star.shape != p.shape:
        raise InputError(f"current_uv {p.shape} and target_uv {p_star.shape} differ in shape")
    Z = _as_depth(depth, n, allow_infinity=True)
    if n < MIN_POINTS:
        return RansacResult(None, np.zeros(n, dtype=bool), threshold_px, 0)
    e = p_star - p
    tau = max(threshold_px, threshold_rel * float(np.median(np.hypot(e[:, 0], e[:, 1]))))
    J = _jacobian_blocks(cam, p, Z)  # N×2×6
    if basis is not None:
        J = np.einsum("nij,jk->nik", J, basis)  # N×2×k
    k = J.shape[2]
    per_sample = max((k + 1) // 2, 2) if k < 6 else 3
    J2 = J.reshape(-1, k)
    rows = prior_rows(prior, k)
    b = gain * e  # N×2
    thr2 = (gain * tau) ** 2
    rng = np.random.default_rng(seed)

    best_cost, best_nu, done, needed = math.inf, None, 0, max_iterations
    while done < min(needed, max_iterations):
        h = min(batch, max_iterations - done)
        samples = rng.integers(0, n, size=(h, per_sample)).astype(np.intp)
        valid = _sample_spread(p, samples) >= min_sample_area_px2
        done += h
        if not valid.any():
            continue
        nu, ok = _hypotheses(J, b, samples, valid, prior)
        nu = nu[ok]
        if nu.shape[0] == 0:
            continue
        cost = _scores(J2, b, nu, thr2)
        j = int(np.argmin(cost))
        if cost[j] < best_cost:
            best_cost, best_nu = float(cost[j]), nu[j]
            w = float(np.count_nonzero(_residual2(J, b, best_nu) <= thr2)) / n
            needed = _iterations_needed(w, confidence, max_iterations)
    if best_nu is None:
        return RansacResult(None, np.zeros(n, dtype=bool), tau, done)

    inliers = _residual2(J, b, best_nu) <= thr2
    nu_fit: FloatArray = best_nu
    for _ in range(5):
        if np.count_nonzero(inliers) < MIN_POINTS:
            break
        nu_fit = _solve_with_prior(J[inliers].reshape(-1, k), b[inliers].reshape(-1), rows)
        refit = _residual2(J, b, nu_fit) <= thr2
        if np.array_equal(refit, inliers):
            break
        inliers = refit
    twist = nu_fit if basis is None else np.asarray(basis @ nu_fit, dtype=np.float64)
    return RansacResult(twist, inliers, tau, done)


def prior_rows(prior: FloatArray | None, k: int) -> FloatArray:
    """The ridge rows diag(prior)·q = 0 (r×k) of the non-zero weights of ``prior`` (k,); none
    (0×k) without a prior."""
    if prior is None:
        return np.zeros((0, k))
    return np.asarray(np.diag(prior)[prior > 0.0], dtype=np.float64)


def _solve_with_prior(J: FloatArray, b: FloatArray, rows: FloatArray) -> FloatArray:
    """Least squares of J·q = b with the ridge ``rows``·q = 0 appended (:func:`prior_rows`)."""
    if rows.shape[0] == 0:
        return _solve(J, b)
    return _solve(np.vstack((J, rows)), np.concatenate((b, np.zeros(rows.shape[0]))))


def _sample_spread(uv: FloatArray, samples: NDArray[np.intp]) -> FloatArray:
    """How far apart the points of each sample are: the triangle area (px²) of 3-point
    samples, the squared distance (px²) of 2-point ones."""
    if samples.shape[1] >= 3:
        return _triangle_area(uv, samples)
    d = uv[samples[:, 0]] - uv[samples[:, 1]]
    return np.asarray(np.einsum("hi,hi->h", d, d), dtype=np.float64)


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
