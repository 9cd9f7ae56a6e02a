"""The motion model of the homing solve: a planar robot (vx, vy, ωz), roll and pitch for a boat,
and points without depth at infinity with a prior that keeps an unobservable translation zero."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray

from snapnav import CameraModel, View
from snapnav.core.camera import forward_looking_pose
from snapnav.core.homing import HomingConfig, VisualHoming, camera_to_robot, image_jacobian
from snapnav.core.homing.control_law import motion_basis, translation_prior
from snapnav.errors import ConfigError, InputError

FloatArray = NDArray[np.float64]


def _camera(offset: tuple[float, float, float] = (0.25, 0.05, 0.3)) -> CameraModel:
    return CameraModel(
        fx=525.0, fy=525.0, cx=319.5, cy=239.5, width=640, height=480,
        T_robot_camera=forward_looking_pose(offset),
    )  # fmt: skip


def _view(uv: FloatArray, depth: FloatArray | None, valid: NDArray[np.bool_] | None = None) -> View:
    n = uv.shape[0]
    d = np.random.default_rng(0).integers(0, 256, (n, 64), dtype=np.uint8)
    if valid is None:
        valid = np.ones(n, bool) if depth is not None else np.zeros(n, bool)
    return View(
        uv=uv, size=np.full(n, 10, np.float32), angle=np.zeros(n, np.float32),
        response=np.ones(n, np.float32), octave=np.zeros(n, np.int32), descriptors=d,
        depth_m=depth if depth is not None else np.full(n, 10.0), depth_valid=valid,
        feature_type="brisk", image_width=640, image_height=480,
    )  # fmt: skip


def _linear_scene(cam: CameraModel, q: FloatArray, motion: str, Z: FloatArray, seed: int = 3):  # type: ignore[no-untyped-def]
    """Pixels p and p* = p + J·B·q (the linear model, exact for the solve) for depths Z."""
    rng = np.random.default_rng(seed)
    p = rng.uniform([20.0, 20.0], [620.0, 460.0], size=(Z.shape[0], 2))
    B = motion_basis(cam, motion)
    nu = q if B is None else B @ q
    return p, p + (image_jacobian(cam, p, Z) @ nu).reshape(-1, 2)


@settings(max_examples=40, deadline=None)
@given(
    st.tuples(*[st.floats(-0.5, 0.5)] * 3),
    st.tuples(st.floats(-0.3, 0.3), st.floats(-0.2, 0.2), st.floats(0.0, 0.5)),
    st.floats(0.0, 0.4),
)
def test_the_planar_basis_is_the_inverse_of_camera_to_robot(
    q: tuple[float, float, float], offset: tuple[float, float, float], pitch: float
) -> None:
    cam = _camera(offset).with_(T_robot_camera=forward_looking_pose(offset, pitch_down_rad=pitch))
    B = motion_basis(cam, "planar")
    assert B is not None
    nu_R = camera_to_robot(cam, B @ np.asarray(q))
    np.testing.assert_allclose(nu_R, [q[0], q[1], 0, 0, 0, q[2]], atol=1e-12)


def test_planar_homing_recovers_the_robot_motion_exactly() -> None:
    cam = _camera()
    q = np.array([0.12, -0.07, 0.09])
    Z = np.random.default_rng(1).uniform(1.0, 4.0, 60)
    p, p_star = _linear_scene(cam, q, "planar", Z)
    r = VisualHoming(cam).home(_view(p, Z), _view(p_star, None))
    assert r.ok, r.detail
    # the translation prior (one point at 50 m) shifts the answer by ~1e-5
    np.testing.assert_allclose(r.twist_robot, [q[0], q[1], 0, 0, 0, q[2]], atol=1e-4)
    exact = VisualHoming(cam, HomingConfig(translation_prior=0.0)).home(
        _view(p, Z), _view(p_star, None)
    )
    np.testing.assert_allclose(exact.twist_robot, [q[0], q[1], 0, 0, 0, q[2]], atol=1e-9)


def test_planar_tilt_separates_the_swell_from_yaw_and_sway() -> None:
    cam = _camera()
    q = np.array([0.05, 0.1, -0.04, 0.06, -0.03])  # vx, vy, ωz, roll and pitch rates
    Z = np.random.default_rng(2).uniform(1.0, 4.0, 60)
    p, p_star = _linear_scene(cam, q, "planar_tilt", Z)
    r = VisualHoming(cam, HomingConfig(motion="planar_tilt")).home(_view(p, Z), _view(p_star, None))
    assert r.ok, r.detail
    np.testing.assert_allclose(r.twist_robot, [q[0], q[1], 0, q[3], q[4], q[2]], atol=1e-4)


def test_without_any_depth_the_translation_is_zero_not_arbitrary() -> None:
    """All points far and without depth: the rotation is measured, the translation (which
    they cannot tell) comes out zero — where a least-squares answer would be metres."""
    cam = _camera((0.0, 0.0, 0.3))
    q = np.array([0.0, 0.0, 0.08])  # a pure turn
    Z_true = np.random.default_rng(4).uniform(20.0, 60.0, 80)
    p, p_star = _linear_scene(cam, q, "planar", Z_true)
    current = _view(p, np.full(80, 10.0), np.zeros(80, bool))
    r = VisualHoming(cam, HomingConfig(far_points="infinity")).home(current, _view(p_star, None))
    assert r.ok, r.detail
    assert abs(r.twist_robot[5] - 0.08) < 1e-3
    assert abs(r.twist_robot[0]) < 1e-3
    assert abs(r.twist_robot[1]) < 1e-3
    free = HomingConfig(far_points="infinity", translation_prior=0.0)
    assert not VisualHoming(cam, free).home(current, _view(p_star, None)).ok  # unobservable


def test_far_points_at_infinity_do_not_invent_sideways_translation() -> None:
    """Near points with depth and many far ones without: at the constant fallback the far points'
    rotation is read as sideways translation; at infinity they only fix the rotation (their
    true depth, 15–40 m, is nearer to infinity than to the constant)."""
    cam = _camera((0.0, 0.0, 0.3))
    q = np.array([0.0, -0.3, 0.0])  # 0.3 m beside the snapshot, same heading
    rng = np.random.default_rng(5)
    Z = np.concatenate((rng.uniform(1.0, 3.0, 15), rng.uniform(15.0, 40.0, 85)))
    valid = np.r_[np.ones(15, bool), np.zeros(85, bool)]
    p, p_star = _linear_scene(cam, q, "planar", Z)
    current = _view(p, np.where(valid, Z, 10.0), valid)
    at_inf = VisualHoming(cam, HomingConfig(far_points="infinity")).home(
        current, _view(p_star, None)
    )
    fallback = VisualHoming(cam, HomingConfig(far_points="fallback")).home(
        current, _view(p_star, None)
    )
    assert at_inf.ok
    assert fallback.ok
    err_inf = abs(at_inf.twist_robot[1] - q[1])
    err_fb = abs(fallback.twist_robot[1] - q[1])
    assert err_inf < 0.02, at_inf.twist_robot
    assert err_fb > 1.5 * err_inf


def test_the_prior_weights_only_translations() -> None:
    cam = _camera()
    assert translation_prior(cam, None, 0.02).tolist() == [10.5, 10.5, 10.5, 0, 0, 0]
    tilt = translation_prior(cam, motion_basis(cam, "planar_tilt"), 0.02)
    assert tilt.tolist() == [10.5, 10.5, 0, 0, 0]


@pytest.mark.parametrize(
    "kwargs",
    [
        {"motion": "3d"},
        {"far_points": "nowhere"},
        {"translation_prior": -1.0},
        {"translation_prior": math.nan},
    ],
)
def test_bad_motion_options_raise(kwargs: dict[str, object]) -> None:
    with pytest.raises(ConfigError):
        HomingConfig(**kwargs)  # type: ignore[arg-type]


def test_unknown_motion_basis_raises() -> None:
    with pytest.raises(InputError):
        motion_basis(_camera(), "hover")
