"""The image Jacobian (thesis eq. 4.1): known values, stacking, and the numerical derivative."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray

from snapnav import CameraModel
from snapnav.core.homing import image_jacobian, jacobian_condition
from snapnav.errors import InputError

FloatArray = NDArray[np.float64]


def _camera(fx: float = 800.0, fy: float = 800.0) -> CameraModel:
    return CameraModel(fx=fx, fy=fy, cx=320.0, cy=240.0, width=640, height=480)


def _move_points(P_camera: FloatArray, twist: FloatArray, t: float) -> FloatArray:
    """Points (N×3) seen from the camera after it moved for time t with body twist (6,).

    T_world_camera(t) = T(0)·exp(t·ξ̂); in the moved camera P(t) = exp(−t·ξ̂)·P(0). The exact
    SE(3) exponential (Rodrigues plus the left Jacobian for the translation).
    """
    v, w = twist[:3] * t, twist[3:] * t
    R, _ = cv2.Rodrigues(w.reshape(3, 1))
    theta = float(np.linalg.norm(w))
    W = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    if theta < 1e-12:
        V = np.eye(3) + 0.5 * W
    else:
        V = (
            np.eye(3)
            + (1 - np.cos(theta)) / theta**2 * W
            + (theta - np.sin(theta)) / theta**3 * (W @ W)
        )
    trans = V @ v
    # exp(-ξ̂) = T⁻¹: P' = Rᵀ (P − trans)
    return np.asarray((P_camera - trans) @ R, dtype=np.float64)


def test_known_values_from_design() -> None:
    cam = _camera()
    J = image_jacobian(cam, np.array([[400.0, 300.0]]), np.array([2.0]))
    expected = np.array([[-400, 0, 40, 6, -808, 60], [0, -400, 30, 804.5, -6, -80]], float)
    np.testing.assert_allclose(J, expected, rtol=0, atol=1e-12)


def test_rows_are_stacked_u1_v1_u2_v2() -> None:
    cam = _camera(fx=700.0, fy=650.0)
    uv = np.array([[100.0, 50.0], [500.0, 400.0], [320.0, 240.0]])
    Z = np.array([1.0, 2.5, 4.0])
    J = image_jacobian(cam, uv, Z)
    assert J.shape == (6, 6)
    for i in range(3):
        single = image_jacobian(cam, uv[i : i + 1], Z[i])
        np.testing.assert_array_equal(J[2 * i : 2 * i + 2], single)


def test_scalar_depth_broadcasts() -> None:
    cam = _camera()
    uv = np.array([[10.0, 20.0], [30.0, 40.0]])
    np.testing.assert_array_equal(image_jacobian(cam, uv, 3.0), image_jacobian(cam, uv, [3.0, 3.0]))


@settings(max_examples=200, deadline=None)
@given(
    u=st.floats(0.0, 639.0),
    v=st.floats(0.0, 479.0),
    Z=st.floats(0.3, 30.0),
    fx=st.floats(200.0, 1500.0),
    aspect=st.floats(0.8, 1.25),
    axis=st.integers(0, 5),
)
def test_jacobian_is_derivative_of_projection(
    u: float, v: float, Z: float, fx: float, aspect: float, axis: int
) -> None:
    """Column k of J is d(u, v)/dt of the projected point as the camera moves along twist e_k."""
    cam = CameraModel(fx=fx, fy=fx * aspect, cx=321.0, cy=237.0, width=640, height=480)
    uv = np.array([[u, v]])
    P = cam.back_project(uv, np.array([Z]))
    twist = np.zeros(6)
    # scale the step: translations in m/s relative to depth, rotations in rad/s
    twist[axis] = 1.0
    h = 1e-5 * (Z if axis < 3 else 1.0)
    p_plus = cam.project(_move_points(P, twist, h))
    p_minus = cam.project(_move_points(P, twist, -h))
    numeric = ((p_plus - p_minus) / (2 * h)).reshape(2)
    analytic = image_jacobian(cam, uv, np.array([Z]))[:, axis]
    scale = max(1.0, float(np.abs(analytic).max()))
    np.testing.assert_allclose(numeric, analytic, atol=1e-5 * scale, rtol=1e-6)


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_jacobian_predicts_motion_of_many_points(seed: int) -> None:
    """Stacked over N points, J·ν is the first-order pixel motion of all points at once."""
    rng = np.random.default_rng(seed)
    cam = _camera(fx=600.0, fy=620.0)
    uv = rng.uniform([0, 0], [639, 479], size=(20, 2))
    Z = rng.uniform(0.5, 10.0, size=20)
    twist = rng.normal(size=6) * np.array([0.3, 0.3, 0.3, 0.2, 0.2, 0.2])
    h = 1e-6
    P = cam.back_project(uv, Z)
    numeric = (cam.project(_move_points(P, twist, h)) - cam.project(_move_points(P, twist, -h))) / (
        2 * h
    )
    predicted = image_jacobian(cam, uv, Z) @ twist
    np.testing.assert_allclose(predicted, numeric.reshape(-1), atol=1e-4, rtol=1e-6)


def test_collinear_points_are_ill_conditioned() -> None:
    cam = _camera()
    t = np.linspace(0.0, 1.0, 8)[:, None]
    line = np.array([100.0, 100.0]) + t * np.array([400.0, 250.0])
    spread = np.array([[100.0, 100.0], [500.0, 120.0], [320.0, 400.0], [150.0, 380.0]])
    bad = jacobian_condition(image_jacobian(cam, line, 2.0))
    good = jacobian_condition(image_jacobian(cam, spread, np.array([2.0, 3.0, 4.0, 5.0])))
    assert good < 1e4
    assert bad > 1e3 * good


@pytest.mark.parametrize(
    ("uv", "depth"),
    [
        (np.zeros((3, 3)), np.ones(3)),  # not N×2
        (np.zeros((3, 2)), np.ones(2)),  # depth count differs
        (np.zeros((3, 2)), np.array([1.0, 0.0, 1.0])),  # zero depth
        (np.zeros((3, 2)), np.array([1.0, np.nan, 1.0])),  # NaN depth
        (np.array([[0.0, np.inf]]), np.ones(1)),  # non-finite pixel
    ],
)
def test_bad_inputs_raise(uv: FloatArray, depth: FloatArray) -> None:
    with pytest.raises(InputError):
        image_jacobian(_camera(), uv, depth)
