"""Reading a recorded run (:class:`RunReader`): a ROS 1 ``.bag`` file or a ROS 2 bag directory
(sqlite3 or mcap) as one time-ordered stream of frames, operator commands and poses."""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from snapnav.core.camera import CameraModel, DepthModel
from snapnav.core.frame import Frame
from snapnav.errors import BagError, InputError, SnapnavError, import_extra
from snapnav.io.bags.types import (
    BagEvent,
    OperatorCommand,
    PoseSample,
    ReadStats,
    RunTopics,
    as_pose_matrix,
)
from snapnav.io.files import special_kind
from snapnav.io.messages import (
    JoyMapping,
    camera_info_to_model,
    depth_to_metres,
    image_to_bgr_or_gray,
    joy_to_twist,
    stamp_to_seconds,
    twist_to_array,
)

FloatArray = NDArray[np.float64]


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
        if (kind := special_kind(self.path)) is not None:
            raise BagError(f"bag {self.path} is {kind}, not a bag file or directory")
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
