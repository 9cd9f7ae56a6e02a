"""Visual homing (thesis ch. 4): frames, closed-loop IBVS, RANSAC, failures, the pipeline."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray

from snapnav import CameraModel, FailureReason, View
from snapnav.core.camera import forward_looking_pose
from snapnav.core.features import FeatureConfig
from snapnav.core.homing import (
    HomingConfig,
    VisualHoming,
    camera_to_robot,
    geometric_prefilter,
    ibvs_twist,
    image_jacobian,
    ransac_twist,
)
from snapnav.core.homing.result import homing_magnitude
from snapnav.errors import ConfigError, InputError

FloatArray = NDArray[np.float64]

R_RC = (0.25, 0.05, 0.3)  # camera ahead, left of and above the robot origin


def _camera(offset: tuple[float, float, float] = R_RC) -> CameraModel:
    return CameraModel(
        fx=525.0, fy=525.0, cx=319.5, cy=239.5, width=640, height=480,
        T_robot_camera=forward_looking_pose(offset),
    )  # fmt: skip


def _rot(axis: FloatArray, angle: float) -> FloatArray:
    R, _ = cv2.Rodrigues((np.asarray(axis, float) / np.linalg.norm(axis) * angle).reshape(3, 1))
    return np.asarray(R, dtype=np.float64)


def _scene(seed: int = 0, n: int = 80) -> FloatArray:
    """World points (N×3) in front of a camera at the origin looking along +z."""
    rng = np.random.default_rng(seed)
    return rng.uniform([-2.0, -1.5, 3.0], [2.0, 1.5, 7.0], size=(n, 3))


def _observe(
    cam: CameraModel, R_wc: FloatArray, t_wc: FloatArray, P_w: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Pixels (N×2) and depths (N,) of world points seen by a camera at pose (R_wc, t_wc)."""
    P_c = (P_w - t_wc) @ R_wc
    return cam.project(P_c), P_c[:, 2]


# -- camera to robot (4.2.5, corrected sign) --------------------------------------------------


def _plus_sign_camera_to_robot(cam: CameraModel, nu_C: FloatArray) -> FloatArray:
    """Eq. 4.10 as printed in the thesis (v_R = A·v_C + ω × r): the version that is wrong."""
    w_R = cam.A_RC @ nu_C[3:]
    return np.concatenate((cam.A_RC @ nu_C[:3] + np.cross(w_R, cam.r_RC), w_R))


def _turn_in_place_views(
    cam: CameraModel, dyaw: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Current and target pixels, and depths, for a snapshot taken after turning in place."""
    T_rc = cam.T_robot_camera
    P_w = _scene(3)
    # Put the scene in front of the camera at the current pose (robot at the world origin).
    P_w = P_w @ T_rc[:3, :3].T + T_rc[:3, 3]
    p, Z = _observe(cam, T_rc[:3, :3], T_rc[:3, 3], P_w)
    R_wr = _rot(np.array([0.0, 0.0, 1.0]), dyaw)  # robot yawed about its own origin
    p_star, _ = _observe(cam, R_wr @ T_rc[:3, :3], R_wr @ T_rc[:3, 3], P_w)
    return p, p_star, Z


def test_turning_in_place_gives_no_robot_translation() -> None:
    """Snapshot taken after the robot turned about its own origin: the answer is a pure turn.

    The IBVS law is linear in pixel space, so for a finite turn δ its twist carries an error of
    order δ²; the spurious translation of the thesis's sign is 2·δ·|r_RC|, linear in δ.
    """
    cam = _camera()
    dyaw = 0.001
    p, p_star, Z = _turn_in_place_views(cam, dyaw)
    nu_R = camera_to_robot(cam, ibvs_twist(cam, p, p_star, Z, gain=1.0))
    assert nu_R[5] == pytest.approx(dyaw, rel=0.01)
    spurious = 2.0 * dyaw * float(np.linalg.norm(cam.r_RC[:2]))  # what eq. 4.10 would add
    assert np.linalg.norm(nu_R[:3]) < 0.02 * spurious
    assert np.linalg.norm(nu_R[3:5]) < 0.02 * dyaw


def test_turning_in_place_exact_in_the_linear_model() -> None:
    """With pixel motion exactly J·ν_C of a turn in place, ν_R has no translation at all."""
    cam = _camera()
    w_R = np.array([0.0, 0.0, 0.3])
    A = cam.A_RC
    nu_C = np.concatenate((A.T @ np.cross(w_R, cam.r_RC), A.T @ w_R))  # camera swings on an arc
    p, _, Z = _turn_in_place_views(cam, 0.0)
    p_star = p + (image_jacobian(cam, p, Z) @ nu_C).reshape(-1, 2)
    nu_R = camera_to_robot(cam, ibvs_twist(cam, p, p_star, Z))
    np.testing.assert_allclose(nu_R, [0, 0, 0, 0, 0, 0.3], atol=1e-9)
    assert np.linalg.norm(_plus_sign_camera_to_robot(cam, nu_C)[:3]) > 0.1


def test_thesis_plus_sign_would_translate_while_turning() -> None:
    """The same motion through eq. 4.10 as printed: a spurious translation of 2·ω × r_RC."""
    cam = _camera()
    dyaw = 0.001
    p, p_star, Z = _turn_in_place_views(cam, dyaw)
    nu_C = ibvs_twist(cam, p, p_star, Z)
    wrong = _plus_sign_camera_to_robot(cam, nu_C)
    expected_error = 2.0 * np.cross(wrong[3:], cam.r_RC)
    np.testing.assert_allclose(wrong[:3], expected_error, atol=1e-5)
    assert np.linalg.norm(wrong[:3]) > 0.9 * 2.0 * dyaw * float(np.linalg.norm(cam.r_RC[:2]))


@settings(max_examples=50, deadline=None)
@given(
    v_R=st.lists(st.floats(-1, 1), min_size=3, max_size=3),
    w_R=st.lists(st.floats(-1, 1), min_size=3, max_size=3),
    offset=st.lists(st.floats(-0.5, 0.5), min_size=3, max_size=3),
)
def test_camera_to_robot_inverts_rigid_body_motion(
    v_R: list[float], w_R: list[float], offset: list[float]
) -> None:
    """A robot twist seen at the camera (v_C = v_R + ω × r_RC, rotated to C) maps back to itself."""
    cam = _camera((offset[0], offset[1], offset[2]))
    v, w = np.array(v_R), np.array(w_R)
    A = cam.A_RC
    nu_C = np.concatenate((A.T @ (v + np.cross(w, cam.r_RC)), A.T @ w))
    np.testing.assert_allclose(camera_to_robot(cam, nu_C), np.concatenate((v, w)), atol=1e-12)


# -- closed loop IBVS ------------------------------------------------------------------------


def _closed_loop(
    cam: CameraModel,
    offset_m: FloatArray,
    axis: FloatArray,
    angle: float,
    depth_mode: str,
    steps: int | None = None,
    dt: float = 0.1,
    gain: float = 2.0,
) -> tuple[float, float, float]:
    """Servo a camera from an offset pose to the identity; returns (pos err m, rot err rad, px).

    Euler integration of the commanded body twist; ``depth_mode`` "exact" uses each point's
    true depth, "fallback" the camera's constant fallback depth for every point (thesis 4.2.1).
    """
    P_w = _scene(1)
    p_star, _ = _observe(cam, np.eye(3), np.zeros(3), P_w)
    R, t = _rot(axis, angle), np.asarray(offset_m, float)
    px_err = math.inf
    # With a constant depth the slowest mode (forward motion against the depth spread) converges
    # about ten times slower than with true depths, so it gets more steps.
    n_steps = steps if steps is not None else (150 if depth_mode == "exact" else 600)
    for _ in range(n_steps):
        p, Z = _observe(cam, R, t, P_w)
        assert np.all(Z > 0.1), "points went behind the camera"
        depth = Z if depth_mode == "exact" else np.full_like(Z, cam.depth.fallback_m)
        nu = ibvs_twist(cam, p, p_star, depth, gain=gain)
        # integrate the body twist: ṫ = R·v, Ṙ = R·[ω]×
        t = t + R @ nu[:3] * dt
        R = R @ _rot(nu[3:], float(np.linalg.norm(nu[3:])) * dt) if np.any(nu[3:]) else R
        px_err = float(np.abs(p - p_star).max())
    angle_err = float(np.linalg.norm(cv2.Rodrigues(R)[0]))
    return float(np.linalg.norm(t)), angle_err, px_err


@pytest.mark.parametrize("depth_mode", ["exact", "fallback"])
@pytest.mark.parametrize(
    ("offset", "axis", "angle_deg"),
    [
        ((0.3, 0.0, 0.0), (0.0, 1.0, 0.0), 20.0),  # sideways and yawed (camera y is down)
        ((-0.2, 0.1, -0.2), (0.0, -1.0, 0.0), 20.0),
        ((0.0, 0.0, 0.3), (0.0, 0.0, 1.0), 20.0),  # along and about the optical axis
        ((0.17, -0.17, 0.17), (1.0, 1.0, 0.5), 20.0),
    ],
)
def test_closed_loop_ibvs_converges(
    depth_mode: str, offset: tuple[float, float, float], axis: tuple[float, ...], angle_deg: float
) -> None:
    cam = _camera()
    pos, rot, px = _closed_loop(cam, np.array(offset), np.array(axis), math.radians(angle_deg),
                                depth_mode)  # fmt: skip
    assert px < 0.5
    assert pos < 5e-3
    assert rot < math.radians(0.2)


@settings(max_examples=10, deadline=None)
@given(
    direction=st.lists(st.floats(-1, 1), min_size=3, max_size=3).filter(
        lambda d: float(np.linalg.norm(d)) > 0.1
    ),
    distance=st.floats(0.0, 0.3),
    yaw_deg=st.floats(-20.0, 20.0),
)
def test_closed_loop_converges_from_random_offsets(
    direction: list[float], distance: float, yaw_deg: float
) -> None:
    cam = _camera()
    offset = np.array(direction) / np.linalg.norm(direction) * distance
    pos, rot, px = _closed_loop(cam, offset, np.array([0.0, 1.0, 0.0]), math.radians(yaw_deg),
                                "fallback")  # fmt: skip
    assert px < 0.5
    assert pos < 5e-3
    assert rot < math.radians(0.2)


# -- RANSAC (4.2.3) ---------------------------------------------------------------------------


def _matches_with_outliers(
    seed: int, n: int = 100, outlier_share: float = 0.4
) -> tuple[CameraModel, FloatArray, FloatArray, FloatArray, NDArray[np.bool_]]:
    cam = _camera()
    rng = np.random.default_rng(seed)
    P_w = _scene(seed, n)
    p_star, _ = _observe(cam, np.eye(3), np.zeros(3), P_w)
    p, Z = _observe(cam, _rot(np.array([0.2, 1.0, 0.1]), math.radians(3.0)),
                    np.array([0.08, -0.03, 0.05]), P_w)  # fmt: skip
    outlier = np.zeros(n, dtype=bool)
    outlier[rng.choice(n, round(outlier_share * n), replace=False)] = True
    k = int(outlier.sum())
    angle = rng.uniform(0, 2 * np.pi, k)
    shift = rng.uniform(40.0, 150.0, k)[:, None] * np.column_stack((np.cos(angle), np.sin(angle)))
    p_star = p_star.copy()
    p_star[outlier] += shift
    return cam, p, p_star, Z, outlier


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_ransac_recovers_outlier_free_twist(seed: int) -> None:
    cam, p, p_star, Z, outlier = _matches_with_outliers(seed)
    clean = ibvs_twist(cam, p[~outlier], p_star[~outlier], Z[~outlier])
    naive = ibvs_twist(cam, p, p_star, Z)
    result = ransac_twist(cam, p, p_star, Z, seed=seed)
    assert result.twist_camera is not None
    np.testing.assert_array_equal(result.inliers, ~outlier)
    rel = np.linalg.norm(result.twist_camera - clean) / np.linalg.norm(clean)
    assert rel < 0.01
    assert np.linalg.norm(naive - clean) / np.linalg.norm(clean) > 0.05  # outliers do matter


def test_ransac_is_reproducible_for_a_seed() -> None:
    cam, p, p_star, Z, _ = _matches_with_outliers(5, outlier_share=0.5)
    a = ransac_twist(cam, p, p_star, Z, seed=7)
    b = ransac_twist(cam, p, p_star, Z, seed=7)
    assert a.twist_camera is not None
    assert b.twist_camera is not None
    np.testing.assert_array_equal(a.twist_camera, b.twist_camera)
    np.testing.assert_array_equal(a.inliers, b.inliers)


def test_ransac_with_only_collinear_points_finds_no_hypothesis() -> None:
    cam = _camera()
    t = np.linspace(0, 1, 12)[:, None]
    p = np.array([100.0, 100.0]) + t * np.array([400.0, 200.0])
    result = ransac_twist(cam, p, p + 5.0, np.full(12, 2.0))
    assert result.twist_camera is None
    assert not result.inliers.any()


# -- the pipeline on synthetic views -----------------------------------------------------------


def _view(
    uv: FloatArray,
    descriptors: NDArray[np.uint8],
    depth: FloatArray | None = None,
    feature_type: str = "brisk",
    cam: CameraModel | None = None,
) -> View:
    n = uv.shape[0]
    cam = cam or _camera()
    valid = np.ones(n, bool) if depth is not None else np.zeros(n, bool)
    return View(
        uv=np.asarray(uv, float), size=np.full(n, 10, np.float32), angle=np.zeros(n, np.float32),
        response=np.ones(n, np.float32), octave=np.zeros(n, np.int32), descriptors=descriptors,
        depth_m=np.asarray(depth, float) if depth is not None else np.full(n, 3.0),
        depth_valid=valid, feature_type=feature_type, image_width=cam.width,
        image_height=cam.height,
    )  # fmt: skip


def _descriptors(n: int, seed: int = 0, width: int = 64) -> NDArray[np.uint8]:
    return np.random.default_rng(seed).integers(0, 256, (n, width), dtype=np.uint8)


def test_home_on_synthetic_views_matches_the_control_law() -> None:
    cam, p, p_star, Z, outlier = _matches_with_outliers(11, n=120, outlier_share=0.3)
    d = _descriptors(120)
    perm = np.random.default_rng(1).permutation(120)  # the target lists its points in another order
    current = _view(p, d, Z)
    target = _view(p_star[perm], d[perm])
    thesis = HomingConfig(motion="free", far_points="fallback", translation_prior=0.0)
    result = VisualHoming(cam, thesis).home(current, target)
    assert result.ok
    assert result.reason is None
    assert result.n_matches == 120
    assert result.n_inliers == int((~outlier).sum())
    clean = ibvs_twist(cam, p[~outlier], p_star[~outlier], Z[~outlier])
    np.testing.assert_allclose(result.twist_camera, clean, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(result.twist_robot, camera_to_robot(cam, clean), atol=1e-12)
    assert result.magnitude == pytest.approx(homing_magnitude(result.twist_robot))
    assert result.current_uv.shape == result.target_uv.shape == (result.n_inliers, 2)
    assert result.inlier_depth_m.shape == (result.n_inliers,)
    assert result.fallback_fraction == 0.0
    assert result.n_current_features == result.n_target_features == 120
    assert 0.0 <= result.residual_px < 1.0


def test_home_at_the_snapshot_is_a_true_zero() -> None:
    cam = _camera()
    p, _ = _observe(cam, np.eye(3), np.zeros(3), _scene(2))
    d = _descriptors(p.shape[0])
    result = VisualHoming(cam).home(_view(p, d), _view(p, d))
    assert result.ok
    assert result.magnitude == pytest.approx(0.0, abs=1e-9)
    assert result.fallback_fraction == 1.0


def test_gain_scales_twist_not_magnitude() -> None:
    cam, p, p_star, Z, _ = _matches_with_outliers(4, outlier_share=0.0)
    d = _descriptors(p.shape[0])
    r1 = VisualHoming(cam, HomingConfig(gain=1.0)).home(_view(p, d, Z), _view(p_star, d))
    r2 = VisualHoming(cam, HomingConfig(gain=2.5)).home(_view(p, d, Z), _view(p_star, d))
    np.testing.assert_allclose(r2.twist_robot, 2.5 * r1.twist_robot, rtol=1e-9)
    assert r2.magnitude == pytest.approx(r1.magnitude)


def test_too_few_features() -> None:
    cam = _camera()
    d = _descriptors(3)
    result = VisualHoming(cam).home(_view(np.zeros((3, 2)) + 50, d), _view(np.zeros((3, 2)), d))
    assert not result.ok
    assert result.reason is FailureReason.TOO_FEW_FEATURES
    assert result.magnitude == math.inf
    assert result.n_current_features == 3


def test_too_few_matches_when_descriptors_differ() -> None:
    cam = _camera()
    p, _ = _observe(cam, np.eye(3), np.zeros(3), _scene(2, 30))
    result = VisualHoming(cam).home(_view(p, _descriptors(30, 1)), _view(p, _descriptors(30, 2)))
    assert not result.ok
    assert result.reason is FailureReason.TOO_FEW_MATCHES
    assert result.magnitude == math.inf


def test_too_few_inliers_when_matches_are_random() -> None:
    cam = _camera()
    rng = np.random.default_rng(3)
    p = rng.uniform([0, 0], [639, 479], (40, 2))
    q = rng.uniform([0, 0], [639, 479], (40, 2))
    d = _descriptors(40)
    cfg = HomingConfig(min_inliers=12)
    result = VisualHoming(cam, cfg).home(_view(p, d), _view(q, d))
    assert not result.ok
    assert result.reason is FailureReason.TOO_FEW_INLIERS
    assert result.n_matches == 40
    assert result.n_inliers < 12


def test_collinear_matches_are_degenerate_geometry() -> None:
    cam = _camera()
    t = np.linspace(0, 1, 20)[:, None]
    p = np.array([100.0, 100.0]) + t * np.array([400.0, 250.0])
    d = _descriptors(20)
    result = VisualHoming(cam).home(_view(p, d), _view(p + np.array([3.0, 1.0]), d))
    assert not result.ok
    assert result.reason is FailureReason.DEGENERATE_GEOMETRY


def test_nearly_collinear_inliers_are_degenerate_geometry() -> None:
    """Points 0.1 px off a line pass the sampler but not the spread / conditioning checks."""
    cam = _camera()
    t = np.linspace(0, 1, 30)[:, None]
    p = np.array([100.0, 100.0]) + t * np.array([400.0, 0.0])
    p[::3, 1] += 0.5
    d = _descriptors(30)
    cfg = HomingConfig(ransac_threshold_px=4.0)
    result = VisualHoming(cam, cfg).home(_view(p, d), _view(p + np.array([3.0, 1.0]), d))
    assert not result.ok
    assert result.reason is FailureReason.DEGENERATE_GEOMETRY


#: A 9-match set on which OpenCV 4.x's USAC MAGSAC++ fundamental-matrix estimator raises
#: ``(-215:Assertion failed) !model.empty() in function 'setModelParameters'``
#: (found by a random search over small integer point sets).
DEGENERATE_F_SET = np.array(
    [[6, 30, 4, 28], [47, 7, 49, 8], [10, 8, 12, 7], [44, 22, 44, 23], [9, 21, 9, 21],
     [8, 27, 9, 28], [20, 6, 21, 8], [39, 17, 40, 16], [11, 28, 12, 27]], dtype=np.float64,
)  # fmt: skip


def test_degenerate_usac_set_is_a_failure_not_an_exception() -> None:
    cam = _camera()
    p, q = DEGENERATE_F_SET[:, :2], DEGENERATE_F_SET[:, 2:]
    d = _descriptors(9)
    cfg = HomingConfig(prefilter="fundamental")
    result = VisualHoming(cam, cfg).home(_view(p, d), _view(q, d))
    assert not result.ok
    assert result.reason in (FailureReason.ESTIMATOR_FAILED, FailureReason.DEGENERATE_GEOMETRY)
    assert result.magnitude == math.inf
    assert result.n_matches == 9


def test_usac_exception_is_guarded(monkeypatch: pytest.MonkeyPatch) -> None:
    """Whatever the OpenCV version does on that set, an estimator error becomes a failure."""

    def boom(*args: object, **kwargs: object) -> None:
        raise cv2.error("(-215:Assertion failed) !model.empty() in function 'setModelParameters'")

    monkeypatch.setattr(cv2, "findHomography", boom)
    cam, p, p_star, Z, _ = _matches_with_outliers(0, outlier_share=0.0)
    out = geometric_prefilter(p, p_star, "homography")
    assert isinstance(out, str)
    assert "!model.empty()" in out
    d = _descriptors(p.shape[0])
    result = VisualHoming(cam, HomingConfig(prefilter="homography")).home(
        _view(p, d, Z), _view(p_star, d)
    )
    assert result.reason is FailureReason.ESTIMATOR_FAILED
    assert "!model.empty()" in result.detail


def test_estimator_without_model_is_estimator_failed() -> None:
    cam = _camera()
    p = np.repeat([[100.0, 200.0]], 12, axis=0)  # all matches at one pixel
    out = geometric_prefilter(p, p + 1.0, "fundamental")
    assert isinstance(out, str)
    d = _descriptors(12)
    result = VisualHoming(cam, HomingConfig(prefilter="fundamental")).home(
        _view(p, d), _view(p + 1.0, d)
    )
    assert not result.ok
    assert result.reason in (FailureReason.ESTIMATOR_FAILED, FailureReason.DEGENERATE_GEOMETRY)


def test_prefilters_on_a_3d_scene_with_outliers() -> None:
    """Fundamental matrix: keeps every true match of a 3-D scene; "none" keeps everything."""
    _, p, p_star, _, outlier = _matches_with_outliers(8, outlier_share=0.3)
    none = geometric_prefilter(p, p_star, "none")
    assert not isinstance(none, str)
    assert none.all()
    f_mask = geometric_prefilter(p, p_star, "fundamental", threshold_px=3.0)
    assert not isinstance(f_mask, str)
    assert f_mask[~outlier].all()
    assert f_mask[outlier].mean() < 0.2
    h_mask = geometric_prefilter(p, p_star, "homography", threshold_px=3.0)
    assert not isinstance(h_mask, str)
    assert h_mask[outlier].mean() < 0.2  # no plane explains the outliers either
    assert h_mask.sum() >= 4


def test_not_finite_twist_is_a_failure(monkeypatch: pytest.MonkeyPatch) -> None:
    import snapnav.core.homing.pipeline as homing_module

    cam, p, p_star, Z, _ = _matches_with_outliers(0, outlier_share=0.0)
    monkeypatch.setattr(homing_module, "camera_to_robot", lambda cam, t: np.full(6, np.nan))
    d = _descriptors(p.shape[0])
    result = VisualHoming(cam).home(_view(p, d, Z), _view(p_star, d))
    assert result.reason is FailureReason.NOT_FINITE


def test_views_from_different_feature_types_raise() -> None:
    cam = _camera()
    p = np.random.default_rng(0).uniform(0, 400, (10, 2))
    homing = VisualHoming(cam)
    with pytest.raises(InputError, match="feature types"):
        homing.home(_view(p, _descriptors(10)), _view(p, _descriptors(10), feature_type="orb"))
    with pytest.raises(InputError, match="not comparable"):
        homing.home(_view(p, _descriptors(10)), _view(p, _descriptors(10, width=32)))


def test_view_from_another_camera_size_raises() -> None:
    cam = _camera()
    small = CameraModel(fx=300.0, fy=300.0, cx=159.5, cy=119.5, width=320, height=240)
    p = np.random.default_rng(0).uniform(0, 200, (10, 2))
    with pytest.raises(InputError, match="camera model"):
        VisualHoming(cam).home(_view(p, _descriptors(10)), _view(p, _descriptors(10), cam=small))


def test_home_matches_runs_the_same_pipeline() -> None:
    cam, p, p_star, Z, outlier = _matches_with_outliers(6, outlier_share=0.25)
    result = VisualHoming(cam).home_matches(p, p_star, Z, np.ones(p.shape[0], bool))
    assert result.ok
    assert result.n_inliers == int((~outlier).sum())
    assert result.fallback_fraction == 0.0


@pytest.mark.parametrize(
    "kwargs",
    [
        {"gain": 0.0},
        {"min_matches": 3},
        {"min_inliers": 2},
        {"prefilter": "affine"},
        {"match_ratio": 1.5},
        {"ransac_confidence": 1.0},
    ],
)
def test_bad_config_raises(kwargs: dict[str, object]) -> None:
    with pytest.raises(ConfigError):
        HomingConfig(**kwargs)  # type: ignore[arg-type]


def test_unknown_feature_type_raises_at_construction() -> None:
    with pytest.raises(ConfigError, match="unknown feature type"):
        VisualHoming(_camera(), HomingConfig(features=FeatureConfig(type="surf")))


@settings(max_examples=100, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(3, 400), spread=st.floats(5.0, 300.0))
def test_ibvs_twist_is_the_svd_least_squares_solution(seed: int, n: int, spread: float) -> None:
    """The einsum-based solver equals LAPACK's SVD least squares (thesis 4.2.4: jacobiSvd)."""
    rng = np.random.default_rng(seed)
    cam = _camera()
    p = rng.normal([320, 240], spread, (n, 2))
    q = p + rng.normal(0, 20, (n, 2))
    Z = rng.uniform(0.5, 10.0, n)
    J = image_jacobian(cam, p, Z)
    reference, *_ = np.linalg.lstsq(J, 0.7 * (q - p).reshape(-1), rcond=None)
    np.testing.assert_allclose(ibvs_twist(cam, p, q, Z, gain=0.7), reference, rtol=1e-8,
                               atol=1e-10 * float(np.abs(reference).max()))  # fmt: skip
