"""Recorded runs in ROS bags, without ROS (an edge: the ``rosbags`` library reads and writes files).

Reading (:class:`RunReader`): a ROS 1 ``.bag`` file or a ROS 2 bag directory (sqlite3 or mcap)
becomes one time-ordered stream of

- :class:`snapnav.Frame` — an image with the nearest depth image within a tolerance (REP 118
  units converted to float32 metres) and the image's header stamp,
- :class:`OperatorCommand` — a ``Twist``/``TwistStamped`` on the command topic or a ``Joy``
  message mapped by a :class:`snapnav.io.messages.JoyMapping`,
- :class:`PoseSample` — a ground-truth ``PoseStamped`` or ``Odometry`` pose,

plus the camera model of the first ``CameraInfo`` message. Events come in the order of the bag's
receive times; a frame waits only until its best depth match can have arrived.

Writing (:class:`RunBagWriter`, :func:`write_run_bag`): a run — frames with depth, camera info,
operator commands and ground-truth poses as ``geometry_msgs/PoseStamped`` — as a ROS 2 bag
(sqlite3, the default of ``ros2 bag record``), or a ROS 1 bag when the path ends in ``.bag``,
so a user can replay a simulated run through their own pipeline (``ros2 bag play``).

Image conversion is :mod:`snapnav.io.messages` (NumPy, shared with the ROS nodes);
``rosbags-image`` is not used (it needs an OpenCV build of its own).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from snapnav.core.camera import CameraModel, DepthModel
from snapnav.core.frame import Frame
from snapnav.core.path import as_twist
from snapnav.errors import BagError, InputError, SnapnavError, import_extra
from snapnav.io.messages import (
    JoyMapping,
    camera_info_fields,
    camera_info_to_model,
    depth_to_fields,
    depth_to_metres,
    image_to_bgr_or_gray,
    joy_to_twist,
    seconds_to_sec_nsec,
    stamp_to_seconds,
    to_image_fields,
    twist_to_array,
)

FloatArray = NDArray[np.float64]


# -- value types ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class RunTopics:
    """Topic names of a recorded run; ``None`` leaves a stream out.

    The defaults are those of an OpenNI/Kinect driver and a ``teleop_twist_joy`` setup, and the
    names :func:`write_run_bag` writes.
    """

    image: str = "/camera/rgb/image_raw"
    depth: str | None = "/camera/depth/image_raw"
    camera_info: str | None = "/camera/rgb/camera_info"
    cmd: str | None = "/cmd_vel"
    joy: str | None = None
    pose: str | None = "/ground_truth/pose"


@dataclass(frozen=True, eq=False)
class OperatorCommand:
    """An operator command at ``stamp`` (s): a robot-frame twist (6,), or ``None`` when the
    operator released the joystick's dead-man button. ``source`` is ``"cmd"`` or ``"joy"``."""

    stamp: float
    twist: FloatArray | None
    source: str = "cmd"


@dataclass(frozen=True, eq=False)
class PoseSample:
    """A ground-truth pose: ``T_world_robot`` (4×4) at ``stamp`` (s)."""

    stamp: float
    T_world_robot: FloatArray

    @property
    def xy_yaw(self) -> tuple[float, float, float]:
        """Planar pose (x, y in m, yaw in rad)."""
        T = self.T_world_robot
        return float(T[0, 3]), float(T[1, 3]), math.atan2(T[1, 0], T[0, 0])


BagEvent = Frame | OperatorCommand | PoseSample


@dataclass
class ReadStats:
    """What a :class:`RunReader` saw: counts per stream and why frames or depths were dropped."""

    images: int = 0
    frames: int = 0
    frames_with_depth: int = 0
    depth_images: int = 0
    depth_size_mismatch: int = 0
    frames_out_of_order: int = 0
    commands: int = 0
    poses: int = 0
    notes: list[str] = field(default_factory=list)


# -- pose helpers --------------------------------------------------------------------------------
def quaternion_to_matrix(qx: float, qy: float, qz: float, qw: float) -> FloatArray:
    """3×3 rotation of a unit quaternion (x, y, z, w); the quaternion is normalised first."""
    q = np.array([qw, qx, qy, qz], dtype=np.float64)
    n = float(np.linalg.norm(q))
    if not math.isfinite(n) or n == 0.0:
        raise InputError(f"quaternion must be finite and non-zero, got {(qx, qy, qz, qw)}")
    w, x, y, z = q / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quaternion(R: FloatArray) -> tuple[float, float, float, float]:
    """Unit quaternion (x, y, z, w) of a 3×3 rotation, w ≥ 0."""
    m = np.asarray(R, dtype=np.float64)
    t = float(np.trace(m))
    if t > 0.0:
        s = 2.0 * math.sqrt(t + 1.0)
        w, x = 0.25 * s, (m[2, 1] - m[1, 2]) / s
        y, z = (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        w, x = (m[2, 1] - m[1, 2]) / s, 0.25 * s
        y, z = (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        w, x = (m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s
        y, z = 0.25 * s, (m[1, 2] + m[2, 1]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        w, x = (m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s
        y, z = (m[1, 2] + m[2, 1]) / s, 0.25 * s
    sign = -1.0 if w < 0 else 1.0
    return sign * x, sign * y, sign * z, sign * w


def as_pose_matrix(pose: Any) -> FloatArray:
    """``T_world_robot`` (4×4) of a 4×4 matrix, (x, y, z, qx, qy, qz, qw) or planar (x, y, yaw)."""
    p = np.asarray(pose, dtype=np.float64)
    if p.shape == (4, 4):
        T = p.copy()
    elif p.shape == (7,):
        T = np.eye(4)
        T[:3, :3] = quaternion_to_matrix(*p[3:])
        T[:3, 3] = p[:3]
    elif p.shape == (3,):
        c, s = math.cos(p[2]), math.sin(p[2])
        T = np.eye(4)
        T[:2, :2] = [[c, -s], [s, c]]
        T[:2, 3] = p[:2]
    else:
        raise InputError(
            f"a pose must be 4×4, (x, y, z, qx, qy, qz, qw) or (x, y, yaw), got shape {p.shape}"
        )
    if not np.all(np.isfinite(T)):
        raise InputError("a pose must be finite")
    return T


# -- reading ---------------------------------------------------------------------------------------
_IMAGE_TYPES = {"sensor_msgs/msg/Image"}
_INFO_TYPES = {"sensor_msgs/msg/CameraInfo"}
_CMD_TYPES = {"geometry_msgs/msg/Twist", "geometry_msgs/msg/TwistStamped"}
_JOY_TYPES = {"sensor_msgs/msg/Joy"}
_POSE_TYPES = {"geometry_msgs/msg/PoseStamped", "nav_msgs/msg/Odometry"}


def _header_stamp(msg: Any) -> float | None:
    header = getattr(msg, "header", None)
    if header is None:
        return None
    t = stamp_to_seconds(header.stamp)
    return t if t > 0.0 else None


def _pose_of(msg: Any) -> FloatArray:
    pose = msg.pose.pose if hasattr(msg.pose, "pose") else msg.pose  # Odometry / PoseStamped
    p, q = pose.position, pose.orientation
    return as_pose_matrix((p.x, p.y, p.z, q.x, q.y, q.z, q.w))


@dataclass
class _Pending:
    bag_t: float
    event: BagEvent | None = None  # None: a frame still waiting for its depth, or dropped
    image_msg: Any = None
    stamp: float = 0.0
    done: bool = False


class RunReader:
    """Read a recorded run from a ROS 1 or ROS 2 bag (a context manager).

    >>> with RunReader("run.bag", RunTopics(image="/cam/image")) as run:   # doctest: +SKIP
    ...     camera = run.camera()
    ...     for event in run.events():
    ...         ...

    ``depth_tolerance_s``: a depth image pairs with the image whose stamp is nearest, if within
    this tolerance. Topics set in ``topics`` but absent from the bag raise :class:`BagError`,
    except ``camera_info``, ``depth`` and ``pose`` when ``strict=False`` (they are skipped
    with a note in :attr:`stats`).
    """

    def __init__(
        self,
        path: str | Path,
        topics: RunTopics | None = None,
        *,
        depth_tolerance_s: float = 0.05,
        joy: JoyMapping | None = None,
        strict: bool = False,
    ) -> None:
        self.path = Path(path)
        self.topics = topics or RunTopics()
        if not depth_tolerance_s >= 0.0:
            raise InputError(f"depth_tolerance_s must be >= 0, got {depth_tolerance_s}")
        self.depth_tolerance_s = float(depth_tolerance_s)
        self.joy = joy or JoyMapping()
        self.strict = strict
        self.stats = ReadStats()
        self._reader: Any = None
        self._conns: dict[str, Any] = {}

    # context management
    def __enter__(self) -> RunReader:
        self.open()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:  # fmt: skip
        self.close()

    def open(self) -> None:
        import_extra("rosbags", "bags")
        from rosbags.highlevel import AnyReader, AnyReaderError
        from rosbags.typesys import Stores, get_typestore

        if not self.path.exists():
            raise BagError(f"bag {self.path} does not exist")
        try:
            reader = AnyReader([self.path], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
            reader.open()
        except (AnyReaderError, OSError, ValueError) as exc:
            raise BagError(f"cannot open bag {self.path}: {exc}") from exc
        except Exception as exc:  # a damaged file: rosbags' ReaderError, struct.error, Overflow…
            raise BagError(f"cannot open bag {self.path}: {type(exc).__name__}: {exc}") from exc
        self._reader = reader
        self._conns = {}
        available = {c.topic: c.msgtype for c in reader.connections}
        wanted = {
            "image": (self.topics.image, _IMAGE_TYPES, True),
            "depth": (self.topics.depth, _IMAGE_TYPES, False),
            "camera_info": (self.topics.camera_info, _INFO_TYPES, False),
            "cmd": (self.topics.cmd, _CMD_TYPES, False),
            "joy": (self.topics.joy, _JOY_TYPES, False),
            "pose": (self.topics.pose, _POSE_TYPES, False),
        }
        for role, (topic, types, required) in wanted.items():
            if topic is None:
                continue
            if topic not in available:
                listing = ", ".join(f"{t} ({m})" for t, m in sorted(available.items())) or "none"
                if required or self.strict:
                    self.close()
                    raise BagError(
                        f"{role} topic {topic!r} is not in bag {self.path}; its topics: {listing}"
                    )
                self.stats.notes.append(f"{role} topic {topic!r} not in the bag: skipped")
                continue
            if available[topic] not in types:
                self.close()
                compressed = "Compressed" in available[topic]
                hint = " (compressed images are not supported)" if compressed else ""
                raise BagError(
                    f"{role} topic {topic!r} carries {available[topic]}, expected "
                    f"{' or '.join(sorted(types))}{hint}"
                )
            self._conns[role] = [c for c in reader.connections if c.topic == topic]

    def close(self) -> None:
        if self._reader is not None:
            self._reader.close()
            self._reader = None

    def _require_open(self) -> Any:
        if self._reader is None:
            raise BagError("the run reader is not open (use it as a context manager)")
        return self._reader

    def topics_in_bag(self) -> dict[str, str]:
        """Topic → message type of every topic in the bag."""
        return {c.topic: c.msgtype for c in self._require_open().connections}

    def camera(
        self, T_robot_camera: FloatArray | None = None, depth: DepthModel | None = None
    ) -> CameraModel | None:
        """The camera model of the first CameraInfo message (None without a camera_info topic).

        ``T_robot_camera`` and ``depth`` come from elsewhere (a configuration file): CameraInfo
        knows neither the camera's pose on the robot nor the trusted depth range.
        """
        reader = self._require_open()
        conns = self._conns.get("camera_info")
        if not conns:
            return None
        try:
            for conn, _t, raw in reader.messages(connections=conns):
                msg = reader.deserialize(raw, conn.msgtype)
                return camera_info_to_model(msg, T_robot_camera=T_robot_camera, depth=depth)
        except SnapnavError:
            raise
        except Exception as exc:  # rosbags' own errors: corrupt data
            raise BagError(f"cannot read camera info from bag {self.path}: {exc}") from exc
        return None

    def events(self) -> Iterator[BagEvent]:
        """The run as a stream of frames, operator commands and poses, in receive-time order."""
        reader = self._require_open()
        roles = {id(c): role for role, conns in self._conns.items() for c in conns}
        selected = [c for role, conns in self._conns.items() if role != "camera_info"
                    for c in conns]  # fmt: skip
        tol = self.depth_tolerance_s
        lookahead_s = max(1.0, 4.0 * tol)  # a depth image later than this will not come
        has_depth = "depth" in self._conns
        pending: deque[_Pending] = deque()
        depths: deque[tuple[float, Any]] = deque(maxlen=256)
        last_frame_stamp = -math.inf
        newest_depth = -math.inf

        def resolve(p: _Pending, final: bool, now: float) -> bool:
            nonlocal last_frame_stamp
            if p.done:
                return True
            if (
                has_depth
                and not final
                and newest_depth < p.stamp + tol
                and now < p.bag_t + (lookahead_s)
            ):
                return False
            image = image_to_bgr_or_gray(p.image_msg)
            depth = None
            best = min(depths, key=lambda d: abs(d[0] - p.stamp), default=None)
            if best is not None and abs(best[0] - p.stamp) <= tol:
                d = depth_to_metres(best[1])
                if d.shape == image.shape[:2]:
                    depth = d
                else:
                    self.stats.depth_size_mismatch += 1
            p.image_msg = None
            if p.stamp <= last_frame_stamp:
                self.stats.frames_out_of_order += 1
                p.done = True  # dropped: the core needs strictly increasing frame stamps
                return True
            last_frame_stamp = p.stamp
            self.stats.frames += 1
            self.stats.frames_with_depth += depth is not None
            p.event, p.done = Frame(image=image, stamp=p.stamp, depth=depth), True
            return True

        def drain(final: bool, now: float) -> Iterator[BagEvent]:
            while pending and resolve(pending[0], final, now):
                event = pending.popleft().event
                if event is not None:
                    yield event
            if pending:  # prune depths no pending frame can use
                oldest = min((p.stamp for p in pending if not p.done), default=newest_depth)
                while depths and depths[0][0] < oldest - tol:
                    depths.popleft()

        try:
            for conn, t_ns, raw in reader.messages(connections=selected):
                now = t_ns * 1e-9
                role = roles[id(conn)]
                msg = reader.deserialize(raw, conn.msgtype)
                stamp = _header_stamp(msg) or now
                if role == "image":
                    self.stats.images += 1
                    pending.append(_Pending(bag_t=now, image_msg=msg, stamp=stamp))
                elif role == "depth":
                    self.stats.depth_images += 1
                    depths.append((stamp, msg))
                    newest_depth = max(newest_depth, stamp)
                elif role == "cmd":
                    self.stats.commands += 1
                    command = OperatorCommand(stamp, twist_to_array(msg))
                    pending.append(_Pending(now, command, done=True))
                elif role == "joy":
                    self.stats.commands += 1
                    twist = joy_to_twist(msg, self.joy)
                    pending.append(_Pending(now, OperatorCommand(stamp, twist, "joy"), done=True))
                elif role == "pose":
                    self.stats.poses += 1
                    pending.append(_Pending(now, PoseSample(stamp, _pose_of(msg)), done=True))
                yield from drain(False, now)
            yield from drain(True, math.inf)
        except SnapnavError:
            raise
        except Exception as exc:  # rosbags' own errors: corrupt data, unknown types
            raise BagError(f"cannot read bag {self.path}: {exc}") from exc

    def frames(self) -> Iterator[Frame]:
        """Only the frames of :meth:`events`."""
        for event in self.events():
            if isinstance(event, Frame):
                yield event


# -- writing ---------------------------------------------------------------------------------------
BagFormat = Literal["ros2", "ros1"]


class RunBagWriter:
    """Write a run as a ROS 2 bag directory (sqlite3 or mcap) or a ROS 1 ``.bag`` file.

    Use as a context manager; write in any order (readers sort by time). The camera info is
    written with every frame, as camera drivers do. ``depth_encoding`` is ``"32FC1"`` (metres)
    or ``"16UC1"`` (millimetres). Raises :class:`BagError` if the path exists.
    """

    def __init__(
        self,
        path: str | Path,
        camera: CameraModel | None = None,
        topics: RunTopics | None = None,
        *,
        storage: Literal["sqlite3", "mcap"] = "sqlite3",
        depth_encoding: str = "32FC1",
        frame_id: str = "camera",
    ) -> None:
        self.path = Path(path)
        self.format: BagFormat = "ros1" if self.path.suffix == ".bag" else "ros2"
        self.camera = camera
        self.topics = topics or RunTopics()
        self.storage = storage
        self.depth_encoding = depth_encoding
        self.frame_id = frame_id
        self._writer: Any = None
        self._conns: dict[str, Any] = {}
        self._store: Any = None
        self._seq = 0
        self.counts: dict[str, int] = {}

    def __enter__(self) -> RunBagWriter:
        self.open()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:  # fmt: skip
        self.close()

    def open(self) -> None:
        import_extra("rosbags", "bags")
        from rosbags.typesys import Stores, get_typestore

        if self.path.exists():
            raise BagError(f"{self.path} exists already; a bag is never overwritten")
        try:
            if self.format == "ros1":
                from rosbags.rosbag1 import Writer as Writer1

                self._store = get_typestore(Stores.ROS1_NOETIC)
                self._writer = Writer1(self.path)
            else:
                from rosbags.rosbag2 import StoragePlugin, Writer

                self._store = get_typestore(Stores.ROS2_HUMBLE)
                plugin = StoragePlugin.MCAP if self.storage == "mcap" else StoragePlugin.SQLITE3
                self._writer = Writer(self.path, version=9, storage_plugin=plugin)
            self._writer.open()
        except OSError as exc:
            raise BagError(f"cannot write bag {self.path}: {exc}") from exc

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    # message construction ------------------------------------------------------------------
    def _type(self, name: str) -> Any:
        return self._store.types[name]

    def _header(self, stamp: float, frame_id: str) -> Any:
        sec, nsec = seconds_to_sec_nsec(stamp)
        time = self._type("builtin_interfaces/msg/Time")(sec=sec, nanosec=nsec)
        Header = self._type("std_msgs/msg/Header")
        if self.format == "ros1":
            self._seq += 1
            return Header(seq=self._seq, stamp=time, frame_id=frame_id)
        return Header(stamp=time, frame_id=frame_id)

    def _write(self, role: str, topic: str | None, msgtype: str, stamp: float, msg: Any) -> None:
        if self._writer is None:
            raise BagError("the bag writer is not open (use it as a context manager)")
        if topic is None:
            return
        if role not in self._conns:
            self._conns[role] = self._writer.add_connection(topic, msgtype, typestore=self._store)
        if self.format == "ros1":
            raw = self._store.serialize_ros1(msg, msgtype)
        else:
            raw = self._store.serialize_cdr(msg, msgtype)
        self._writer.write(self._conns[role], round(stamp * 1e9), raw)
        self.counts[role] = self.counts.get(role, 0) + 1

    def _image_msg(self, fields: Any, stamp: float) -> Any:
        return self._type("sensor_msgs/msg/Image")(
            header=self._header(stamp, self.frame_id), height=fields.height, width=fields.width,
            encoding=fields.encoding, is_bigendian=fields.is_bigendian, step=fields.step,
            data=np.frombuffer(fields.data, dtype=np.uint8),
        )  # fmt: skip

    def _camera_info_msg(self, camera: CameraModel, stamp: float) -> Any:
        f = camera_info_fields(camera)
        roi = self._type("sensor_msgs/msg/RegionOfInterest")(
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        )
        arrays = {k: np.asarray(f[k], dtype=np.float64) for k in ("d", "k", "r", "p")}
        if self.format == "ros1":
            arrays = {k.upper(): v for k, v in arrays.items()}
        return self._type("sensor_msgs/msg/CameraInfo")(
            header=self._header(stamp, self.frame_id), height=f["height"], width=f["width"],
            distortion_model=f["distortion_model"], binning_x=0, binning_y=0, roi=roi, **arrays,
        )  # fmt: skip

    # public writers -------------------------------------------------------------------------
    def write_frame(self, frame: Frame) -> None:
        """The frame's image, its depth (if any) and the camera info, all at ``frame.stamp``."""
        stamp = float(frame.stamp)
        self.write_image(stamp, frame.image)
        if frame.depth is not None:
            self.write_depth(stamp, frame.depth)
        if self.camera is not None:
            self.write_camera_info(stamp, self.camera)

    def write_image(self, stamp: float, image: NDArray[Any]) -> None:
        """A camera image (grey → mono8, BGR → bgr8) on the image topic."""
        try:
            fields = to_image_fields(image)
        except InputError as exc:
            raise BagError(f"image at {stamp}: {exc}") from exc
        msg = self._image_msg(fields, float(stamp))
        self._write("image", self.topics.image, "sensor_msgs/msg/Image", float(stamp), msg)

    def write_depth(self, stamp: float, depth: NDArray[Any]) -> None:
        """A depth image (float metres, or uint16 in the camera's depth units) on the depth
        topic, in ``depth_encoding``."""
        d = np.asarray(depth)
        if d.dtype == np.uint16:  # depth-model units → metres
            scale = self.camera.depth.scale if self.camera is not None else 0.001
            d = d.astype(np.float64) * scale
        try:
            fields = depth_to_fields(d, self.depth_encoding)
        except InputError as exc:
            raise BagError(f"depth at {stamp}: {exc}") from exc
        msg = self._image_msg(fields, float(stamp))
        self._write("depth", self.topics.depth, "sensor_msgs/msg/Image", float(stamp), msg)

    def write_camera_info(self, stamp: float, camera: CameraModel) -> None:
        """A ``CameraInfo`` of ``camera`` on the camera-info topic."""
        msg = self._camera_info_msg(camera, float(stamp))
        self._write("camera_info", self.topics.camera_info, "sensor_msgs/msg/CameraInfo",
                    float(stamp), msg)  # fmt: skip

    def write_command(self, stamp: float, twist: Any) -> None:
        """An operator (or autonomous) command as ``geometry_msgs/Twist`` at ``stamp``."""
        t = as_twist(twist, "command")
        V = self._type("geometry_msgs/msg/Vector3")
        msg = self._type("geometry_msgs/msg/Twist")(
            linear=V(x=float(t[0]), y=float(t[1]), z=float(t[2])),
            angular=V(x=float(t[3]), y=float(t[4]), z=float(t[5])),
        )
        self._write("cmd", self.topics.cmd, "geometry_msgs/msg/Twist", float(stamp), msg)

    def write_pose(self, stamp: float, pose: Any, frame_id: str = "world") -> None:
        """A ground-truth pose (4×4, 7-vector or planar (x, y, yaw)) as ``PoseStamped``."""
        T = as_pose_matrix(pose)
        qx, qy, qz, qw = matrix_to_quaternion(T[:3, :3])
        Pose = self._type("geometry_msgs/msg/Pose")
        msg = self._type("geometry_msgs/msg/PoseStamped")(
            header=self._header(float(stamp), frame_id),
            pose=Pose(
                position=self._type("geometry_msgs/msg/Point")(
                    x=float(T[0, 3]), y=float(T[1, 3]), z=float(T[2, 3])
                ),
                orientation=self._type("geometry_msgs/msg/Quaternion")(x=qx, y=qy, z=qz, w=qw),
            ),
        )
        self._write("pose", self.topics.pose, "geometry_msgs/msg/PoseStamped", float(stamp), msg)


def write_run_bag(
    path: str | Path,
    frames: Iterable[Frame],
    commands: Iterable[tuple[float, Any]] = (),
    poses: Iterable[tuple[float, Any]] = (),
    camera: CameraModel | None = None,
    *,
    topics: RunTopics | None = None,
    storage: Literal["sqlite3", "mcap"] = "sqlite3",
    depth_encoding: str = "32FC1",
) -> dict[str, int]:
    """Write a (simulated or recorded) run as a bag; returns the message count per stream.

    ``frames``: :class:`snapnav.Frame` objects (grey or BGR uint8 image, optional depth in
    metres or uint16 in ``camera.depth``'s units). ``commands``: ``(stamp, twist (6,))`` pairs.
    ``poses``: ``(stamp, pose)`` pairs, the pose a 4×4 ``T_world_robot``, (x, y, z, qx, qy, qz,
    qw) or planar (x, y, yaw). ``camera``: written as CameraInfo with every frame. A path ending
    in ``.bag`` gives a ROS 1 bag, anything else a ROS 2 bag directory. Topic names are
    :class:`RunTopics`' defaults unless given.
    """
    writer = RunBagWriter(path, camera, topics, storage=storage, depth_encoding=depth_encoding)
    with writer:
        for frame in frames:
            writer.write_frame(frame)
        for stamp, twist in commands:
            writer.write_command(stamp, twist)
        for stamp, pose in poses:
            writer.write_pose(stamp, pose)
    return dict(writer.counts)
