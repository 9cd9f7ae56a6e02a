"""ROS message ↔ NumPy conversion, shared by the ROS 1 node, the ROS 2 node and the bag tools.

Pure NumPy (no ROS import, no cv_bridge): every function works on *duck-typed* messages, so the
same code serves ``rospy`` messages (``data`` is ``bytes``, ``K``/``D`` upper case, time in
``secs``/``nsecs``), ``rclpy`` messages (``data`` is an ``array.array``, ``k``/``d`` lower case,
``sec``/``nanosec``) and ``rosbags`` messages (``data`` is a NumPy ``uint8`` array).

Encodings (REP 118 for depth):

========== ======= ======== ===========================================================
encoding   dtype   channels meaning
========== ======= ======== ===========================================================
mono8      uint8   1        grey; also ``8UC1``
bgr8       uint8   3        also ``8UC3`` (OpenCV's order, what snapnav's core takes)
rgb8       uint8   3        converted to BGR for the core
bgra8      uint8   4        alpha dropped; also ``8UC4``
rgba8      uint8   4        alpha dropped, converted to BGR
mono16     uint16  1        grey (camera image: top 8 bits kept) or depth in mm
16UC1      uint16  1        depth in millimetres, 0 = no measurement
32FC1      float32 1        depth in metres, NaN/±inf = no measurement
========== ======= ======== ===========================================================

Errors are :class:`snapnav.errors.ImageError` / :class:`~snapnav.errors.DepthError` (both
:class:`~snapnav.errors.InputError`) with what was found and what was expected.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from snapnav.core.camera import CameraModel, DepthModel
from snapnav.core.path import as_twist
from snapnav.errors import CameraModelError, ConfigError, DepthError, ImageError, InputError

FloatArray = NDArray[np.float64]

#: encoding → (NumPy base dtype, channels).
IMAGE_ENCODINGS: dict[str, tuple[str, int]] = {
    "mono8": ("u1", 1),
    "8UC1": ("u1", 1),
    "bgr8": ("u1", 3),
    "8UC3": ("u1", 3),
    "rgb8": ("u1", 3),
    "bgra8": ("u1", 4),
    "8UC4": ("u1", 4),
    "rgba8": ("u1", 4),
    "mono16": ("u2", 1),
    "16UC1": ("u2", 1),
    "32FC1": ("f4", 1),
}

#: Depth encodings and the factor from their unit to metres (REP 118).
DEPTH_ENCODINGS: dict[str, float] = {"16UC1": 0.001, "mono16": 0.001, "32FC1": 1.0}

_LITTLE = sys.byteorder == "little"


# -- images ------------------------------------------------------------------------------------
def _data_bytes(data: Any) -> NDArray[np.uint8]:
    """The message's ``data`` as a flat uint8 array (no copy where the buffer allows)."""
    if isinstance(data, np.ndarray):
        return np.ascontiguousarray(data).reshape(-1).view(np.uint8)
    if isinstance(data, bytes | bytearray | memoryview):
        return np.frombuffer(data, dtype=np.uint8)
    try:
        return np.frombuffer(memoryview(data), dtype=np.uint8)  # array.array('B'), …
    except TypeError:
        return np.asarray(list(data), dtype=np.uint8)  # a plain list of ints


def image_to_array(msg: Any) -> NDArray[Any]:
    """The pixels of a ``sensor_msgs/Image`` as a native-endian array that owns its memory.

    Returns H×W for one channel, H×W×C otherwise, in the message's own channel order and dtype
    (uint8, uint16 or float32). Row padding (``step`` > width × bytes per pixel) is removed and
    ``is_bigendian`` honoured. Raises :class:`ImageError` for an unknown encoding, an empty
    image, a ``step`` too small for the width, or ``data`` shorter than ``step × height``.
    """
    encoding = str(msg.encoding)
    if encoding not in IMAGE_ENCODINGS:
        raise ImageError(
            f"unsupported image encoding {encoding!r}; supported: {', '.join(IMAGE_ENCODINGS)}"
        )
    base, channels = IMAGE_ENCODINGS[encoding]
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    if height <= 0 or width <= 0:
        raise ImageError(f"image is empty: {width}×{height} pixels")
    dtype = np.dtype(base).newbyteorder(">" if bool(msg.is_bigendian) else "<")
    row_bytes = width * channels * dtype.itemsize
    if step < row_bytes:
        raise ImageError(
            f"image step {step} is smaller than width × bytes per pixel = {width} × "
            f"{channels * dtype.itemsize} = {row_bytes} ({encoding})"
        )
    buf = _data_bytes(msg.data)
    needed = step * (height - 1) + row_bytes  # the last row need not be padded
    if buf.size < needed:
        raise ImageError(
            f"image data has {buf.size} bytes, expected step × height = {step} × {height} = "
            f"{step * height} ({width}×{height} {encoding})"
        )
    if buf.size < step * height:
        buf = np.concatenate((buf, np.zeros(step * height - buf.size, np.uint8)))
    rows = buf[: step * height].reshape(height, step)[:, :row_bytes]
    pixels = np.ascontiguousarray(rows).view(dtype).astype(dtype.newbyteorder("="), copy=True)
    shape = (height, width) if channels == 1 else (height, width, channels)
    return pixels.reshape(shape)


def image_to_bgr_or_gray(msg: Any) -> NDArray[np.uint8]:
    """A camera image message as the core takes it: H×W uint8 grey or H×W×3 uint8 BGR.

    rgb8/rgba8 are reordered to BGR, alpha is dropped, mono16 keeps its top 8 bits. Depth
    encodings (16UC1, 32FC1) are refused with :class:`ImageError`: they belong on the depth topic.
    """
    encoding = str(msg.encoding)
    if encoding in ("16UC1", "32FC1"):
        raise ImageError(
            f"image encoding {encoding!r} is a depth encoding; the camera image must be one of "
            "mono8, bgr8, rgb8, bgra8, rgba8, mono16 (publish depth on the depth topic)"
        )
    arr = image_to_array(msg)
    if encoding in ("mono8", "8UC1", "bgr8", "8UC3"):
        return arr
    if encoding == "rgb8":
        return np.ascontiguousarray(arr[..., ::-1])
    if encoding in ("bgra8", "8UC4"):
        return np.ascontiguousarray(arr[..., :3])
    if encoding == "rgba8":
        return np.ascontiguousarray(arr[..., 2::-1])
    # mono16
    high: NDArray[np.uint8] = (arr >> 8).astype(np.uint8)
    return high


def depth_to_metres(msg: Any, invalid: float = 0.0) -> NDArray[np.float32]:
    """A depth image message as H×W float32 metres (REP 118: 16UC1 in mm, 32FC1 in m).

    Pixels without a measurement (0 in 16UC1, NaN/±inf or ≤ 0 in 32FC1) become ``invalid``
    (default 0.0, which every :class:`snapnav.DepthModel` treats as missing: its range starts
    above 0). Feed the result with a depth model whose ``scale`` is 1.0.
    """
    encoding = str(msg.encoding)
    if encoding not in DEPTH_ENCODINGS:
        raise DepthError(
            f"unsupported depth encoding {encoding!r}; expected one of "
            f"{', '.join(DEPTH_ENCODINGS)} (16UC1/mono16 in mm, 32FC1 in m)"
        )
    try:
        raw = image_to_array(msg)
    except ImageError as exc:
        raise DepthError(f"depth image: {exc}") from exc
    depth = raw.astype(np.float32) * np.float32(DEPTH_ENCODINGS[encoding])
    with np.errstate(invalid="ignore"):
        bad = ~np.isfinite(depth) | (depth <= 0.0)
    depth[bad] = np.float32(invalid)
    return depth


@dataclass(frozen=True)
class ImageFields:
    """The fields of a ``sensor_msgs/Image`` (without the header), ready to fill any message type.

    ``data`` is raw bytes; rosbags messages want ``np.frombuffer(fields.data, np.uint8)``.
    """

    height: int
    width: int
    encoding: str
    is_bigendian: int
    step: int
    data: bytes

    def as_kwargs(self) -> dict[str, Any]:
        return {
            "height": self.height, "width": self.width, "encoding": self.encoding,
            "is_bigendian": self.is_bigendian, "step": self.step, "data": self.data,
        }  # fmt: skip


def _default_encoding(arr: NDArray[Any]) -> str:
    channels = 1 if arr.ndim == 2 else arr.shape[2]
    table = {("u1", 1): "mono8", ("u1", 3): "bgr8", ("u1", 4): "bgra8", ("u2", 1): "16UC1",
             ("f4", 1): "32FC1"}  # fmt: skip
    key = (arr.dtype.str[1:], channels)
    if key not in table:
        raise ImageError(
            f"no image encoding for a {arr.dtype} array with {channels} channel(s); expected "
            "uint8 with 1, 3 or 4 channels, uint16 or float32 with 1"
        )
    return table[key]


def to_image_fields(image: NDArray[Any], encoding: str | None = None) -> ImageFields:
    """``sensor_msgs/Image`` fields of an H×W or H×W×C array (unpadded, native byte order).

    Without ``encoding`` it is inferred: uint8 grey → mono8, uint8 ×3 → bgr8, ×4 → bgra8,
    uint16 → 16UC1, float32 → 32FC1. With ``encoding`` the array must already be in that layout
    (for rgb8, pass RGB). Raises :class:`ImageError` when the array does not fit the encoding.
    """
    arr = np.asarray(image)
    if arr.ndim not in (2, 3) or arr.size == 0:
        raise ImageError(f"image must be a non-empty H×W or H×W×C array, got shape {arr.shape}")
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[:, :, 0]
    enc = encoding if encoding is not None else _default_encoding(arr)
    if enc not in IMAGE_ENCODINGS:
        raise ImageError(
            f"unsupported image encoding {enc!r}; supported: {', '.join(IMAGE_ENCODINGS)}"
        )
    base, channels = IMAGE_ENCODINGS[enc]
    got_channels = 1 if arr.ndim == 2 else arr.shape[2]
    if got_channels != channels or arr.dtype.str[1:] != base:
        raise ImageError(
            f"encoding {enc!r} needs {np.dtype(base)} with {channels} channel(s), got "
            f"{arr.dtype} with {got_channels}"
        )
    native = np.ascontiguousarray(arr, dtype=np.dtype(base).newbyteorder("="))
    height, width = native.shape[:2]
    return ImageFields(
        height=int(height), width=int(width), encoding=enc,
        is_bigendian=0 if _LITTLE or native.dtype.itemsize == 1 else 1,
        step=int(width * channels * native.dtype.itemsize), data=native.tobytes(),
    )  # fmt: skip


def depth_to_fields(depth_m: NDArray[Any], encoding: str = "32FC1") -> ImageFields:
    """Image fields of an H×W depth array in metres: 32FC1 (missing → NaN) or 16UC1 (mm, 0).

    Non-finite or non-positive depths are written as "no measurement" (REP 118).
    """
    d = np.asarray(depth_m, dtype=np.float64)
    if d.ndim != 2 or d.size == 0:
        raise DepthError(f"depth must be a non-empty H×W array, got shape {d.shape}")
    with np.errstate(invalid="ignore"):
        bad = ~np.isfinite(d) | (d <= 0.0)
    if encoding == "32FC1":
        out32 = d.astype(np.float32)
        out32[bad] = np.nan
        return to_image_fields(out32, "32FC1")
    if encoding in ("16UC1", "mono16"):
        mm = np.where(bad, 0.0, np.rint(d * 1000.0))
        return to_image_fields(np.clip(mm, 0, 65535).astype(np.uint16), encoding)
    raise DepthError(f"depth can be written as 32FC1 or 16UC1, not {encoding!r}")


# -- camera info -------------------------------------------------------------------------------
def _field(msg: Any, *names: str) -> Any:
    for name in names:
        if hasattr(msg, name):
            return getattr(msg, name)
    raise CameraModelError(f"CameraInfo message has no field {' or '.join(names)}")


def camera_info_to_model(
    msg: Any,
    T_robot_camera: FloatArray | None = None,
    depth: DepthModel | None = None,
    use_projection: bool = False,
) -> CameraModel:
    """A :class:`snapnav.CameraModel` from a ``sensor_msgs/CameraInfo`` message.

    By default the intrinsics ``K`` and distortion ``D`` are used (right for ``image_raw``
    topics: snapnav undistorts keypoints, not images). With ``use_projection=True`` the
    rectified intrinsics from ``P`` are used with no distortion (right for ``image_rect``).
    Raises :class:`CameraModelError` for an uncalibrated camera (K all zeros).
    """
    width, height = int(_field(msg, "width")), int(_field(msg, "height"))
    if use_projection:
        P = np.asarray(_field(msg, "P", "p"), dtype=np.float64).reshape(-1)
        if P.size != 12:
            raise CameraModelError(f"CameraInfo P must have 12 numbers, got {P.size}")
        K = [P[0], P[1], P[2], P[4], P[5], P[6], P[8], P[9], P[10]]
        D: Sequence[float] = ()
    else:
        K = np.asarray(_field(msg, "K", "k"), dtype=np.float64).reshape(-1).tolist()
        D = np.asarray(_field(msg, "D", "d"), dtype=np.float64).reshape(-1).tolist()
        if len(K) != 9:
            raise CameraModelError(f"CameraInfo K must have 9 numbers, got {len(K)}")
    if not any(K):
        raise CameraModelError("CameraInfo K is all zeros: the camera is not calibrated")
    if D and not any(D):
        D = ()
    return CameraModel.from_camera_info(
        {"width": width, "height": height, "K": list(K), "D": list(D)},
        T_robot_camera=T_robot_camera,
        depth=depth,
    )


def camera_info_fields(camera: CameraModel) -> dict[str, Any]:
    """``sensor_msgs/CameraInfo`` fields (lower-case ROS 2 names, no header) of a camera model."""
    d = list(camera.distortion)
    if len(d) == 4:
        d.append(0.0)
    model = "rational_polynomial" if len(d) == 8 else "plumb_bob"
    fx, fy, cx, cy = camera.fx, camera.fy, camera.cx, camera.cy
    return {
        "height": camera.height, "width": camera.width, "distortion_model": model, "d": d,
        "k": [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
        "r": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        "p": [fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
    }  # fmt: skip


# -- time --------------------------------------------------------------------------------------
def stamp_to_seconds(stamp: Any) -> float:
    """Seconds of a ROS time: ``sec``/``nanosec`` (ROS 2, rosbags), ``secs``/``nsecs`` (rospy),
    anything with ``to_sec()``, or a plain number."""
    if hasattr(stamp, "sec") and hasattr(stamp, "nanosec"):
        return float(stamp.sec) + 1e-9 * float(stamp.nanosec)
    if hasattr(stamp, "secs") and hasattr(stamp, "nsecs"):
        return float(stamp.secs) + 1e-9 * float(stamp.nsecs)
    if hasattr(stamp, "to_sec"):
        return float(stamp.to_sec())
    if isinstance(stamp, int | float):
        return float(stamp)
    raise InputError(f"not a ROS time: {stamp!r}")


def seconds_to_sec_nsec(t: float) -> tuple[int, int]:
    """(sec, nanosec) of a time in seconds (non-negative, finite)."""
    if not math.isfinite(t) or t < 0:
        raise InputError(f"a ROS time must be finite and non-negative, got {t}")
    total_ns = round(t * 1e9)
    return total_ns // 1_000_000_000, total_ns % 1_000_000_000


# -- twist -------------------------------------------------------------------------------------
def twist_to_array(msg: Any) -> FloatArray:
    """(vx, vy, vz, wx, wy, wz) of a ``geometry_msgs/Twist`` (or ``TwistStamped``)."""
    twist = msg.twist if hasattr(msg, "twist") else msg
    lin, ang = twist.linear, twist.angular
    return as_twist((lin.x, lin.y, lin.z, ang.x, ang.y, ang.z), "Twist message")


def fill_twist(msg: Any, twist: Any) -> Any:
    """Write a (6,) twist into a ``Twist`` message's ``linear``/``angular`` in place; returns it."""
    t = as_twist(twist)
    msg.linear.x, msg.linear.y, msg.linear.z = float(t[0]), float(t[1]), float(t[2])
    msg.angular.x, msg.angular.y, msg.angular.z = float(t[3]), float(t[4]), float(t[5])
    return msg


# -- joystick ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class JoyMapping:
    """How a ``sensor_msgs/Joy`` message becomes an operator twist (robot frame).

    Attributes:
        axis_linear: index of the axis for forward speed (left stick up/down on most pads).
        axis_angular: index of the axis for turn rate (left stick left/right).
        scale_linear_mps: forward speed at full stick deflection, m/s.
        scale_angular_radps: turn rate at full deflection, rad/s (stick left = turn left).
        deadman_button: index of the button that must be held for the operator to command;
            -1 for none (then the operator commands whenever a stick is outside the deadband).
        deadband: stick deflections below this fraction (0..1) count as zero; the rest is
            rescaled so full deflection still gives full speed.
    """

    axis_linear: int = 1
    axis_angular: int = 0
    scale_linear_mps: float = 0.5
    scale_angular_radps: float = 1.0
    deadman_button: int = 4
    deadband: float = 0.05

    def __post_init__(self) -> None:
        if self.axis_linear < 0 or self.axis_angular < 0:
            raise ConfigError("joystick axis indices must be >= 0")
        if self.deadman_button < -1:
            raise ConfigError("deadman_button must be a button index >= 0, or -1 for none")
        if not (math.isfinite(self.scale_linear_mps) and math.isfinite(self.scale_angular_radps)):
            raise ConfigError("joystick scales must be finite")
        if not 0.0 <= self.deadband < 1.0:
            raise ConfigError(f"deadband must be in [0, 1), got {self.deadband}")


def _shape_axis(value: float, deadband: float) -> float:
    a = max(-1.0, min(1.0, value))
    if abs(a) <= deadband:
        return 0.0
    return math.copysign((abs(a) - deadband) / (1.0 - deadband), a)


def joy_to_twist(msg: Any, mapping: JoyMapping | None = None) -> FloatArray | None:
    """The operator's twist from a ``sensor_msgs/Joy`` message, or None if the operator is not
    commanding (dead-man button released; without a dead-man button, sticks in the deadband).

    While the dead-man button is held the result is a twist even when it is zero: a held button
    with centred sticks means "stop", and the operator keeps priority over autonomy.
    Raises :class:`InputError` when the message has fewer axes or buttons than the mapping uses.
    """
    m = mapping or JoyMapping()
    axes = [float(a) for a in msg.axes]
    buttons = [int(b) for b in msg.buttons]
    for name, index in (("axis_linear", m.axis_linear), ("axis_angular", m.axis_angular)):
        if index >= len(axes):
            raise InputError(f"Joy message has {len(axes)} axes; {name}={index} is out of range")
    if m.deadman_button >= len(buttons):
        raise InputError(
            f"Joy message has {len(buttons)} buttons; deadman_button={m.deadman_button} is out "
            "of range"
        )
    lin = _shape_axis(axes[m.axis_linear], m.deadband)
    ang = _shape_axis(axes[m.axis_angular], m.deadband)
    if m.deadman_button >= 0:
        if not buttons[m.deadman_button]:
            return None
    elif lin == 0.0 and ang == 0.0:
        return None
    return np.array([m.scale_linear_mps * lin, 0.0, 0.0, 0.0, 0.0, m.scale_angular_radps * ang])


def imu_to_yaw_rate(msg: Any) -> float | None:
    """The yaw rate r (rad/s, about z, counter-clockwise) of a ``sensor_msgs/Imu`` message: its
    ``angular_velocity.z`` (the IMU mounted z up, REP 103). None when the message says it has
    no angular velocity (``angular_velocity_covariance[0] = −1``, REP 145), lacks the field, or
    the value is not finite.

    >>> from types import SimpleNamespace as N
    >>> imu_to_yaw_rate(N(angular_velocity=N(x=0.0, y=0.0, z=0.25)))
    0.25
    >>> imu_to_yaw_rate(N(angular_velocity=N(x=0.0, y=0.0, z=0.25),
    ...                   angular_velocity_covariance=[-1.0] + [0.0] * 8)) is None
    True
    """
    cov = getattr(msg, "angular_velocity_covariance", None)
    if cov is not None and len(cov) > 0 and float(cov[0]) == -1.0:
        return None
    w = getattr(msg, "angular_velocity", None)
    z = getattr(w, "z", None)
    if z is None:
        return None
    try:
        r = float(z)
    except (TypeError, ValueError):
        return None
    return r if math.isfinite(r) else None


def imu_to_heading(msg: Any) -> float | None:
    """The heading ψ (radians, about z, counter-clockwise) of a ``sensor_msgs/Imu`` message's
    orientation quaternion (x, y, z, w):

        ψ = atan2(2·(w·z + x·y), 1 − 2·(y² + z²))

    None when the message says it has no orientation (``orientation_covariance[0] = −1``, REP
    145), or the quaternion is not finite or not of unit length (±10 %): an IMU that has no
    heading gives none, never a made-up one.

    >>> from types import SimpleNamespace as N
    >>> q = N(x=0.0, y=0.0, z=math.sin(0.25), w=math.cos(0.25))
    >>> round(imu_to_heading(N(orientation=q, orientation_covariance=[0.0] * 9)), 6)
    0.5
    >>> imu_to_heading(N(orientation=q, orientation_covariance=[-1.0] + [0.0] * 8)) is None
    True
    """
    cov = getattr(msg, "orientation_covariance", None)
    if cov is not None and len(cov) > 0 and float(cov[0]) == -1.0:
        return None
    o = msg.orientation
    x, y, z, w = (float(getattr(o, k)) for k in ("x", "y", "z", "w"))
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if not math.isfinite(norm) or abs(norm - 1.0) > 0.1:
        return None
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
