"""The IBVS control law (thesis 4.1, 4.2.4, 4.2.5): image Jacobian, stacked least squares, camera
to robot frame.

Conventions: camera frame x right, y down, z forward; robot frame x forward, y left, z up; twists
are (vx, vy, vz, ωx, ωy, ωz), float64 (6,), in m/s and rad/s. Pixel pairs are N×2; stacked
Jacobians are 2N×6 with rows u₁, v₁, u₂, v₂, …
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from snapnav.core.camera import CameraModel
from snapnav.errors import InputError

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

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


def _as_depth(depth: Any, n: int, *, allow_infinity: bool = False) -> FloatArray:
    d = np.asarray(depth, dtype=np.float64)
    if d.ndim == 0:
        d = np.full(n, float(d))
    if d.shape != (n,):
        raise InputError(f"depth must have shape ({n},) (one Z per point), got {d.shape}")
    ok = (np.isfinite(d) | (allow_infinity & (d == np.inf))) & (d > 0.0)
    if not np.all(ok):
        what = "positive (+inf: a point at infinity)" if allow_infinity else "finite and positive"
        raise InputError(f"depth must be {what} (metres along the optical axis)")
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

    >>> from snapnav.core.camera import CameraModel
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
    return _solve_conditioned(J, b)[0]


def _solve_conditioned(J: FloatArray, b: FloatArray) -> tuple[FloatArray, float]:
    """:func:`_solve` and :func:`jacobian_condition` of J from one eigen-decomposition
    (the condition is +∞ for a J that is not finite; its solution is then meaningless)."""
    if not np.isfinite(J).all():
        return np.full(J.shape[1], math.nan), math.inf
    norms, w, V = _gram_eig(J)
    degenerate = bool(np.any(norms == 1.0)) and not np.all(np.einsum("ki,ki->i", J, J) > 0.0)
    keep = w > w[-1] * 1e-24  # σ² > (1e-12·σ_max)²
    w_inv = np.where(keep, 1.0 / np.where(keep, w, 1.0), 0.0)

    def apply(rhs: FloatArray) -> FloatArray:
        g = np.einsum("ki,k->i", J, rhs) / norms
        return np.asarray(V @ (w_inv * (V.T @ g)) / norms, dtype=np.float64)

    nu = apply(b)
    nu = nu + apply(b - np.einsum("ki,i->k", J, nu))
    cond = math.inf if degenerate or w[0] <= w[-1] * 1e-30 else float(math.sqrt(w[-1] / w[0]))
    return nu, cond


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

    >>> from snapnav.core.camera import CameraModel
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

    >>> from snapnav.core.camera import CameraModel, forward_looking_pose
    >>> cam = CameraModel(fx=500.0, fy=500.0, cx=320.0, cy=240.0, width=640, height=480,
    ...                   T_robot_camera=forward_looking_pose((0.2, 0.0, 0.3)))
    >>> nu_C = np.array([-0.2, 0.0, 0.0, 0.0, -1.0, 0.0])   # camera swinging as the robot turns
    >>> camera_to_robot(cam, nu_C).round(9).tolist()        # turning in place: no translation
    [0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
    """
    t = _as_twist(twist_camera, "twist_camera")
    A_RC = cam.A_RC
    w_R = A_RC @ t[3:]
    r = cam.r_RC
    cross = np.array([w_R[1] * r[2] - w_R[2] * r[1], w_R[2] * r[0] - w_R[0] * r[2],
                      w_R[0] * r[1] - w_R[1] * r[0]])  # fmt: skip  # ω_R × r_RC
    return np.concatenate((A_RC @ t[:3] - cross, w_R))


def robot_to_camera(cam: CameraModel, twist_robot: Any) -> FloatArray:
    """The inverse of :func:`camera_to_robot`: ω_C = A_RCᵀ·ω_R, v_C = A_RCᵀ·(v_R + ω_R × r_RC).

    >>> from snapnav.core.camera import kinect_camera
    >>> cam = kinect_camera((0.2, 0.0, 0.3))
    >>> nu = np.array([0.1, -0.05, 0.0, 0.0, 0.0, 0.3])
    >>> bool(np.allclose(camera_to_robot(cam, robot_to_camera(cam, nu)), nu))
    True
    """
    t = _as_twist(twist_robot, "twist_robot")
    A_RC = cam.A_RC
    w = t[3:]
    r = cam.r_RC
    cross = np.array([w[1] * r[2] - w[2] * r[1], w[2] * r[0] - w[0] * r[2],
                      w[0] * r[1] - w[1] * r[0]])  # fmt: skip  # ω_R × r_RC
    return np.concatenate((A_RC.T @ (t[:3] + cross), A_RC.T @ w))


#: Which robot motions the homing solve estimates (:func:`motion_basis`).
MOTIONS = ("free", "planar", "planar_tilt")


def motion_basis(cam: CameraModel, motion: str) -> FloatArray | None:
    """ν_C = B·q: the camera twist of a robot-frame motion q with k degrees of freedom (6×k).

    ``"free"``: None, the thesis's 6-DOF camera twist (eq. 4.6), q = ν_C. ``"planar"``: a robot
    moving on its ground plane, q = (vx, vy, ωz) of the robot origin (k = 3). ``"planar_tilt"``:
    the same plus roll and pitch rates (ωx, ωy), q = (vx, vy, ωz, ωx, ωy) (k = 5; a boat in a
    swell). With the inverse of :func:`camera_to_robot`, v_C = A_CR·(v_R + ω_R × r_RC),
    ω_C = A_CR·ω_R (A_CR = A_RCᵀ), each column of B is the camera twist of one unit motion:

        vx: (A_CR·e_x, 0)   vy: (A_CR·e_y, 0)   ωz: (A_CR·(e_z × r_RC), A_CR·e_z)   …

    Solving J·B·q = λ(p* − p) for q instead of ν_C removes the unknowns a ground robot cannot
    have (heave, roll, pitch); with far features (small 1/Z) those soak up the image motion and
    turn into metres of false translation.

    >>> from snapnav.core.camera import kinect_camera
    >>> B = motion_basis(kinect_camera((0.2, 0.0, 0.3)), "planar")
    >>> camera_to_robot(kinect_camera((0.2, 0.0, 0.3)), B @ [0.1, 0.0, 0.5]).round(9).tolist()
    [0.1, 0.0, 0.0, 0.0, 0.0, 0.5]
    """
    if motion == "free":
        return None
    if motion not in MOTIONS:
        raise InputError(f"motion must be one of {MOTIONS}, got {motion!r}")
    A_CR = cam.A_RC.T
    r = cam.r_RC
    e = np.eye(3)
    cols = [np.concatenate((A_CR @ e[0], np.zeros(3))), np.concatenate((A_CR @ e[1], np.zeros(3)))]
    axes = (2,) if motion == "planar" else (2, 0, 1)
    for a in axes:
        cols.append(np.concatenate((A_CR @ np.cross(e[a], r), A_CR @ e[a])))
    return np.asarray(np.stack(cols, axis=1), dtype=np.float64)


def translation_prior(cam: CameraModel, basis: FloatArray | None, weight: float) -> FloatArray:
    """Ridge weights (k,) that pull the translation unknowns to zero: rows w·q_t = 0.

    w = fx · ``weight`` (1/m): the pull of one image row of a point at 1/``weight`` metres. A
    translation that the points constrain (points with measured depth) is unaffected by such a
    prior; one that they do not (every point at infinity, or too few with depth) comes out as
    zero instead of as an arbitrarily large least-squares answer. Rotations get no prior.

    >>> from snapnav.core.camera import kinect_camera
    >>> cam = kinect_camera()
    >>> translation_prior(cam, motion_basis(cam, "planar"), 0.02).round(2).tolist()
    [11.79, 11.79, 0.0]
    """
    w = cam.fx * weight
    if basis is None:
        return np.array([w, w, w, 0.0, 0.0, 0.0])
    out = np.zeros(basis.shape[1])
    out[:2] = w  # vx, vy of every restricted motion (motion_basis's column order)
    return out


def jacobian_condition(J: FloatArray) -> float:
    """Condition number of a stacked Jacobian (2N×6) after scaling its columns to unit norm.

    The columns carry different units (pixels per m/s and per rad/s); equilibrating them first
    makes the number measure geometry (collinear or coincident points → ∞), not units.
    """
    if not np.all(np.isfinite(J)) or not np.all(np.einsum("ki,ki->i", J, J) > 0.0):
        return math.inf
    _, w, _ = _gram_eig(J)
    return math.inf if w[0] <= w[-1] * 1e-30 else float(math.sqrt(w[-1] / w[0]))
