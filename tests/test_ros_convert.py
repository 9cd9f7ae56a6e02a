"""Message ↔ NumPy conversion on duck-typed messages (rospy-, rclpy- and rosbags-shaped)."""

from __future__ import annotations

import array
import math
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from snapnav.core.camera import DepthModel, kinect_camera
from snapnav.errors import CameraModelError, ConfigError, DepthError, ImageError, InputError
from snapnav.io.messages import (
    IMAGE_ENCODINGS,
    JoyMapping,
    camera_info_fields,
    camera_info_to_model,
    depth_to_fields,
    depth_to_metres,
    fill_twist,
    image_to_array,
    image_to_bgr_or_gray,
    imu_to_heading,
    joy_to_twist,
    seconds_to_sec_nsec,
    stamp_to_seconds,
    to_image_fields,
    twist_to_array,
)


def msg_from(fields: Any, **overrides: Any) -> SimpleNamespace:
    kw = fields.as_kwargs()
    kw.update(overrides)
    return SimpleNamespace(**kw)


def sample(encoding: str, h: int = 5, w: int = 7) -> np.ndarray:
    base, channels = IMAGE_ENCODINGS[encoding]
    rng = np.random.default_rng(0)
    shape = (h, w) if channels == 1 else (h, w, channels)
    if base == "f4":
        return rng.uniform(0.1, 10.0, shape).astype(np.float32)
    return rng.integers(0, np.iinfo(np.dtype(base)).max, shape, endpoint=True).astype(base)


@pytest.mark.parametrize("encoding", sorted(IMAGE_ENCODINGS))
def test_round_trip_every_encoding(encoding: str) -> None:
    img = sample(encoding)
    fields = to_image_fields(img, encoding)
    assert fields.encoding == encoding
    assert fields.step == img.shape[1] * img.itemsize * (1 if img.ndim == 2 else img.shape[2])
    back = image_to_array(msg_from(fields))
    assert back.dtype == img.dtype
    np.testing.assert_array_equal(back, img)


@pytest.mark.parametrize(
    "wrap",
    [bytes, bytearray, lambda b: array.array("B", b), lambda b: np.frombuffer(b, np.uint8), list],
    ids=["bytes", "bytearray", "array.array (rclpy)", "numpy (rosbags)", "list"],
)
def test_data_container_types(wrap: Any) -> None:
    img = sample("bgr8")
    fields = to_image_fields(img)
    np.testing.assert_array_equal(image_to_array(msg_from(fields, data=wrap(fields.data))), img)


@pytest.mark.parametrize("encoding", ["mono8", "rgb8", "mono16", "16UC1", "32FC1"])
def test_step_padding_is_removed(encoding: str) -> None:
    img = sample(encoding)
    fields = to_image_fields(img, encoding)
    pad = 5
    rows = np.frombuffer(fields.data, np.uint8).reshape(img.shape[0], fields.step)
    padded = np.concatenate((rows, np.full((img.shape[0], pad), 0xAB, np.uint8)), axis=1)
    msg = msg_from(fields, step=fields.step + pad, data=padded.tobytes())
    np.testing.assert_array_equal(image_to_array(msg), img)
    # the last row need not carry its padding
    short = msg_from(fields, step=fields.step + pad, data=padded.tobytes()[:-pad])
    np.testing.assert_array_equal(image_to_array(short), img)


@pytest.mark.parametrize("encoding", ["mono16", "16UC1", "32FC1"])
def test_big_endian_data(encoding: str) -> None:
    img = sample(encoding)
    big = img.astype(img.dtype.newbyteorder(">"))
    fields = to_image_fields(img, encoding)
    msg = msg_from(fields, is_bigendian=1, data=big.tobytes())
    back = image_to_array(msg)
    assert back.dtype.isnative
    np.testing.assert_array_equal(back, img)


def test_colour_orders_become_bgr() -> None:
    bgr = sample("bgr8")
    rgb = np.ascontiguousarray(bgr[..., ::-1])
    alpha = np.full((*bgr.shape[:2], 1), 200, np.uint8)
    cases = {
        "bgr8": bgr,
        "rgb8": rgb,
        "bgra8": np.concatenate((bgr, alpha), axis=2),
        "rgba8": np.concatenate((rgb, alpha), axis=2),
    }
    for encoding, arr in cases.items():
        out = image_to_bgr_or_gray(msg_from(to_image_fields(arr, encoding)))
        assert out.dtype == np.uint8
        assert out.flags.c_contiguous
        np.testing.assert_array_equal(out, bgr, err_msg=encoding)
    mono16 = np.array([[0, 256, 65535]], np.uint16)
    out16 = image_to_bgr_or_gray(msg_from(to_image_fields(mono16, "mono16")))
    np.testing.assert_array_equal(out16, [[0, 1, 255]])


def test_depth_encoding_refused_as_camera_image() -> None:
    with pytest.raises(ImageError, match="depth encoding"):
        image_to_bgr_or_gray(msg_from(to_image_fields(sample("16UC1"))))


def test_unknown_encoding_short_data_and_wrong_step() -> None:
    fields = to_image_fields(sample("mono8"))
    with pytest.raises(ImageError, match="unsupported image encoding 'yuv422'"):
        image_to_array(msg_from(fields, encoding="yuv422"))
    with pytest.raises(ImageError, match="expected step × height"):
        image_to_array(msg_from(fields, data=fields.data[:-3]))
    with pytest.raises(ImageError, match="smaller than width × bytes per pixel"):
        image_to_array(msg_from(fields, step=fields.width - 1))
    with pytest.raises(ImageError, match="empty"):
        image_to_array(msg_from(fields, height=0))
    with pytest.raises(ImageError, match="needs uint8 with 3"):
        to_image_fields(sample("mono8"), "bgr8")
    with pytest.raises(ImageError, match="no image encoding"):
        to_image_fields(np.zeros((4, 4), np.int64))
    assert issubclass(ImageError, InputError)


def test_depth_to_metres_units_and_missing_values() -> None:
    mm = np.array([[0, 500, 1234]], np.uint16)
    np.testing.assert_allclose(
        depth_to_metres(msg_from(to_image_fields(mm, "16UC1"))), [[0.0, 0.5, 1.234]], rtol=1e-6
    )
    m = np.array([[np.nan, 2.5, np.inf, -1.0]], np.float32)
    out = depth_to_metres(msg_from(to_image_fields(m, "32FC1")), invalid=np.nan)
    assert out.dtype == np.float32
    assert np.isnan(out[0, [0, 2, 3]]).all()
    assert out[0, 1] == 2.5
    assert DepthModel().valid(depth_to_metres(msg_from(to_image_fields(m)))).tolist() == [
        [False, True, False, False]
    ]
    with pytest.raises(DepthError, match="unsupported depth encoding 'bgr8'"):
        depth_to_metres(msg_from(to_image_fields(sample("bgr8"))))
    f = to_image_fields(m)
    with pytest.raises(DepthError, match="depth image: image data has"):
        depth_to_metres(msg_from(f, data=f.data[:4]))


@pytest.mark.parametrize("encoding", ["32FC1", "16UC1"])
def test_depth_fields_round_trip(encoding: str) -> None:
    d = np.array([[0.5, 1.0, np.nan], [3.999, 0.0, 2.0]])
    back = depth_to_metres(msg_from(depth_to_fields(d, encoding)), invalid=np.nan)
    expected = np.where(d > 0, d, np.nan)  # 0 m is "no measurement" in both encodings
    np.testing.assert_allclose(back, expected, atol=5e-4)  # mm rounding for 16UC1
    with pytest.raises(DepthError, match="32FC1 or 16UC1"):
        depth_to_fields(d, "8UC1")


@settings(max_examples=30, deadline=None)
@given(
    h=st.integers(1, 9),
    w=st.integers(1, 9),
    pad=st.integers(0, 7),
    encoding=st.sampled_from(sorted(IMAGE_ENCODINGS)),
    big=st.booleans(),
)
def test_round_trip_property(h: int, w: int, pad: int, encoding: str, big: bool) -> None:
    img = sample(encoding, h, w)
    stored = img.astype(img.dtype.newbyteorder(">" if big else "<"))
    row = stored.reshape(h, -1).view(np.uint8).reshape(h, -1)
    data = np.concatenate((row, np.zeros((h, pad), np.uint8)), axis=1).tobytes()
    msg = SimpleNamespace(
        height=h, width=w, encoding=encoding, is_bigendian=int(big), step=row.shape[1] + pad,
        data=data,
    )  # fmt: skip
    np.testing.assert_array_equal(image_to_array(msg), img)


def test_camera_info_both_spellings_and_projection() -> None:
    cam = kinect_camera()
    f = camera_info_fields(cam)
    ros2 = SimpleNamespace(**f)
    ros1 = SimpleNamespace(width=f["width"], height=f["height"], K=tuple(f["k"]), D=(),
                           P=tuple(f["p"]))  # fmt: skip
    for msg in (ros2, ros1):
        got = camera_info_to_model(msg, T_robot_camera=cam.T_robot_camera, depth=cam.depth)
        assert (got.fx, got.fy, got.cx, got.cy, got.width, got.height) == (
            cam.fx, cam.fy, cam.cx, cam.cy, cam.width, cam.height,
        )  # fmt: skip
        assert got.distortion == ()  # all-zero D means no distortion
    distorted = SimpleNamespace(**{**f, "d": [0.1, -0.2, 0.0, 0.0, 0.01]})
    assert camera_info_to_model(distorted).distortion == (0.1, -0.2, 0.0, 0.0, 0.01)
    rect = camera_info_to_model(SimpleNamespace(**{**f, "d": [0.1] * 5}), use_projection=True)
    assert rect.distortion == ()
    assert rect.fx == cam.fx
    with pytest.raises(CameraModelError, match="not calibrated"):
        camera_info_to_model(SimpleNamespace(**{**f, "k": [0.0] * 9}))
    with pytest.raises(CameraModelError, match="no field K or k"):
        camera_info_to_model(SimpleNamespace(width=640, height=480))


def vec(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> SimpleNamespace:
    return SimpleNamespace(x=x, y=y, z=z)


def test_twist_round_trip_and_stamped() -> None:
    t = np.array([0.1, -0.2, 0.3, 0.4, -0.5, 0.6])
    msg = fill_twist(SimpleNamespace(linear=vec(), angular=vec()), t)
    np.testing.assert_array_equal(twist_to_array(msg), t)
    np.testing.assert_array_equal(twist_to_array(SimpleNamespace(twist=msg)), t)
    with pytest.raises(InputError, match="finite"):
        twist_to_array(SimpleNamespace(linear=vec(math.nan), angular=vec()))


def joy(axes: list[float], buttons: list[int]) -> SimpleNamespace:
    return SimpleNamespace(axes=axes, buttons=buttons)


def test_joy_deadman_deadband_and_scales() -> None:
    m = JoyMapping(scale_linear_mps=0.4, scale_angular_radps=2.0, deadman_button=1, deadband=0.1)
    assert joy_to_twist(joy([0.5, 1.0], [0, 0]), m) is None  # button released: no command
    held_centred = joy_to_twist(joy([0.05, -0.05], [0, 1]), m)
    assert held_centred is not None
    np.testing.assert_array_equal(held_centred, np.zeros(6))  # held + centred means stop
    full = joy_to_twist(joy([1.0, 1.0], [0, 1]), m)
    assert full is not None
    np.testing.assert_allclose(full, [0.4, 0, 0, 0, 0, 2.0])
    half = joy_to_twist(joy([-0.55, 0.55], [0, 1]), m)  # (0.55 - 0.1) / 0.9 = 0.5
    assert half is not None
    np.testing.assert_allclose(half[[0, 5]], [0.2, -1.0])
    no_deadman = JoyMapping(deadman_button=-1)
    assert joy_to_twist(joy([0.01, 0.0], []), no_deadman) is None
    moved = joy_to_twist(joy([0.0, 1.0], []), no_deadman)
    assert moved is not None
    assert moved[0] == pytest.approx(0.5)


def test_joy_errors() -> None:
    with pytest.raises(InputError, match="has 1 axes; axis_linear=1"):
        joy_to_twist(joy([0.0], [1] * 5))
    with pytest.raises(InputError, match="deadman_button=4 is out of range"):
        joy_to_twist(joy([0.0, 0.0], [1]))
    with pytest.raises(ConfigError, match="deadband"):
        JoyMapping(deadband=1.0)
    with pytest.raises(ConfigError, match="deadman_button"):
        JoyMapping(deadman_button=-2)


def test_stamps() -> None:
    assert stamp_to_seconds(SimpleNamespace(sec=3, nanosec=500_000_000)) == 3.5
    assert stamp_to_seconds(SimpleNamespace(secs=2, nsecs=250_000_000)) == 2.25
    assert stamp_to_seconds(SimpleNamespace(to_sec=lambda: 1.5)) == 1.5
    assert stamp_to_seconds(4) == 4.0
    assert seconds_to_sec_nsec(3.000000001) == (3, 1)
    with pytest.raises(InputError):
        stamp_to_seconds("noon")
    with pytest.raises(InputError):
        seconds_to_sec_nsec(-1.0)


def _imu(x: float, y: float, z: float, w: float, cov0: float = 0.0) -> SimpleNamespace:
    q = SimpleNamespace(x=x, y=y, z=z, w=w)
    return SimpleNamespace(orientation=q, orientation_covariance=[cov0] + [0.0] * 8)


@settings(max_examples=200, deadline=None)
@given(
    yaw=st.floats(-math.pi + 1e-6, math.pi - 1e-6),
    roll=st.floats(-0.5, 0.5),
    pitch=st.floats(-0.5, 0.5),
)
def test_imu_heading_is_the_yaw_of_the_orientation(yaw: float, roll: float, pitch: float) -> None:
    """ZYX (yaw, pitch, roll) → quaternion → heading: the yaw back, whatever the swell's roll
    and pitch."""
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    q = (
        sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy,
    )  # fmt: skip
    heading = imu_to_heading(_imu(*q))
    assert heading is not None
    assert math.remainder(heading - yaw, math.tau) == pytest.approx(0.0, abs=1e-9)


def test_an_imu_without_a_usable_orientation_gives_no_heading() -> None:
    assert imu_to_heading(_imu(0.0, 0.0, 0.0, 1.0, cov0=-1.0)) is None  # REP 145: none
    assert imu_to_heading(_imu(0.0, 0.0, 0.0, 0.0)) is None  # a zero quaternion
    assert imu_to_heading(_imu(0.0, 0.0, 2.0, 2.0)) is None  # far from unit length
    assert imu_to_heading(_imu(math.nan, 0.0, 0.0, 1.0)) is None
    assert imu_to_heading(_imu(0.0, 0.0, 0.0, 1.02)) == pytest.approx(0.0)  # renormalised
