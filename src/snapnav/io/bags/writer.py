"""Writing a run as a bag (:class:`RunBagWriter`, :func:`write_run_bag`): ROS 2 (sqlite3, mcap)
or ROS 1 when the path ends in ``.bag``."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from types import TracebackType
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from snapnav.core.camera import CameraModel
from snapnav.core.frame import Frame
from snapnav.core.path import as_twist
from snapnav.errors import BagError, InputError, import_extra
from snapnav.io.bags.types import RunTopics, as_pose_matrix, matrix_to_quaternion
from snapnav.io.messages import (
    camera_info_fields,
    depth_to_fields,
    seconds_to_sec_nsec,
    to_image_fields,
)

FloatArray = NDArray[np.float64]


# -- writing ---------------------------------------------------------------------------------------
BagFormat = Literal["ros2", "ros1"]

#: The earliest stamp written without a shift (s); see :class:`RunBagWriter`.
MIN_STAMP_S = 1.0


class RunBagWriter:
    """Write a run as a ROS 2 bag directory (sqlite3 or mcap) or a ROS 1 ``.bag`` file.

    Use as a context manager; write in any order (readers sort by time). The camera info is
    written with every frame, as camera drivers do. ``depth_encoding`` is ``"32FC1"`` (metres)
    or ``"16UC1"`` (millimetres). Raises :class:`BagError` if the path exists.

    **Valid stamps from the first message.** ROS time zero means "no time": ``rosbag play``
    warns and drops such a message, and nodes read a zero header stamp as "unstamped". A clock
    that starts at zero (a simulation) is therefore shifted: ``time_offset_s`` is added to every
    stamp (header and bag time alike); ``None`` (the default) chooses it at the first message —
    0 when that stamp is at least :data:`MIN_STAMP_S` (1 s), else the shift that puts it there.
    A later stamp that still lands at or before zero raises :class:`BagError`.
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
        time_offset_s: float | None = None,
    ) -> None:
        self.path = Path(path)
        self.time_offset_s = time_offset_s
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

    def _shift(self, stamp: float) -> float:
        """``stamp`` on the bag's clock (see the class docstring); raises BagError at or before
        zero."""
        if self.time_offset_s is None:
            self.time_offset_s = 0.0 if stamp >= MIN_STAMP_S else MIN_STAMP_S - stamp
        t = stamp + self.time_offset_s
        if not (t > 0.0):
            raise BagError(
                f"stamp {stamp} is {t:.9g} s on the bag's clock (offset {self.time_offset_s:g} s):"
                " ROS time must be after zero; pass a larger time_offset_s"
            )
        return t

    def _header(self, stamp: float, frame_id: str) -> Any:
        sec, nsec = seconds_to_sec_nsec(self._shift(stamp))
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
        self._writer.write(self._conns[role], round(self._shift(stamp) * 1e9), raw)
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
    time_offset_s: float | None = None,
) -> dict[str, int]:
    """Write a (simulated or recorded) run as a bag; returns the message count per stream.

    ``frames``: :class:`snapnav.Frame` objects (grey or BGR uint8 image, optional depth in
    metres or uint16 in ``camera.depth``'s units). ``commands``: ``(stamp, twist (6,))`` pairs.
    ``poses``: ``(stamp, pose)`` pairs, the pose a 4×4 ``T_world_robot``, (x, y, z, qx, qy, qz,
    qw) or planar (x, y, yaw). ``camera``: written as CameraInfo with every frame. A path ending
    in ``.bag`` gives a ROS 1 bag, anything else a ROS 2 bag directory. Topic names are
    :class:`RunTopics`' defaults unless given. Stamps before 1 s are shifted so that the first is
    valid ROS time (``time_offset_s``, see :class:`RunBagWriter`).
    """
    writer = RunBagWriter(path, camera, topics, storage=storage, depth_encoding=depth_encoding,
                          time_offset_s=time_offset_s)  # fmt: skip
    with writer:
        for frame in frames:
            writer.write_frame(frame)
        for stamp, twist in commands:
            writer.write_command(stamp, twist)
        for stamp, pose in poses:
            writer.write_pose(stamp, pose)
    return dict(writer.counts)
