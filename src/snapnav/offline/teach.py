"""Teach a map from a recorded run (``snapnav teach --bag``): the Navigator's teach mode fed from
a ROS 1 or ROS 2 bag, exactly as on the robot; each node is committed as it is recorded."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from snapnav.config import Settings, map_metadata
from snapnav.core.camera import CameraModel
from snapnav.core.frame import Frame
from snapnav.core.navigator import Navigator
from snapnav.core.supervisor import Trigger
from snapnav.errors import SnapnavError
from snapnav.io.bags import OperatorCommand, RunReader, RunTopics
from snapnav.io.pathmap import PathMap


def run_camera(run: RunReader, settings: Settings) -> CameraModel:
    """The camera of a run: intrinsics from the bag's CameraInfo (if any) with the config's
    pose on the robot and depth model; else the config's camera."""
    base = settings.camera
    T = base.T_robot_camera if base is not None else None
    depth = base.depth if base is not None else None
    camera = run.camera(T_robot_camera=T, depth=depth)
    if camera is None:
        camera = base
    if camera is None:
        raise SnapnavError(
            "no camera model: the bag has no CameraInfo on the given topic and the config has "
            "no camera (pass --camera-info-topic or put a camera section in --config)"
        )
    return camera


def _remove_map(out: Path) -> None:
    """Delete a map this run created (and SQLite's files beside it)."""
    for suffix in ("", "-wal", "-shm", "-journal"):
        out.with_name(out.name + suffix).unlink(missing_ok=True)


def teach_from_bag(
    bag: Path,
    out: Path,
    topics: RunTopics,
    settings: Settings,
    *,
    depth_tolerance_s: float = 0.05,
) -> dict[str, Any]:
    """Teach a map from a recorded run with the Navigator; returns a summary.

    Refused up front, before a map exists: an existing ``out``, a depth topic that is the image
    topic, and images whose size differs from the camera model's (a CameraInfo of another
    camera or resolution). A run that stores no node at all (every frame rejected) leaves no
    map behind and raises :class:`SnapnavError` with the first frame's reason; a run that fails
    later keeps the nodes committed so far.
    """
    from snapnav.io.bags import RunReader

    if out.exists():
        raise SnapnavError(f"{out} exists already; a map is never overwritten")
    if topics.depth is not None and topics.depth == topics.image:
        raise SnapnavError(
            f"the depth topic is the image topic ({topics.image}); give the depth image's own "
            "topic with --depth-topic, or none"
        )
    with RunReader(bag, topics, depth_tolerance_s=depth_tolerance_s, joy=settings.joy) as run:
        camera = run_camera(run, settings)
        nav = Navigator(camera, settings.navigator)
        frames = 0
        first_failure = ""
        operator = np.zeros(6)  # the command in effect: the latest, zero once released
        store = PathMap.create(out, map_metadata(camera, settings.navigator, bag.name))
        try:
            with store:
                nav.start_teach(store)
                for event in run.events():
                    if isinstance(event, OperatorCommand):
                        operator = event.twist if event.twist is not None else np.zeros(6)
                    elif isinstance(event, Frame):
                        if frames == 0:
                            _check_frame_size(event, camera, topics)
                        step = nav.teach_step(event, operator)
                        frames += 1
                        if not first_failure:
                            first_failure = next(
                                (f"frame at {e.stamp:.3f} s: {e.reason}" for e in step.events
                                 if e.trigger in (Trigger.DESCRIBE_FAILED, Trigger.FRAME_REJECTED)),
                                "",
                            )  # fmt: skip
                nav.stop_teach()
        except BaseException:
            if len(store) == 0:  # nothing was taught: leave nothing behind
                _remove_map(out)
            raise
        nodes = len(store)
        stats = run.stats
    if nodes == 0:
        _remove_map(out)
        why = f"no frames on {topics.image}" if frames == 0 else first_failure or "no node stored"
        raise SnapnavError(f"no node taught from {bag} ({why}); no map written")
    return {"map": str(out), "frames": frames, "nodes": nodes, "commands": stats.commands,
            "frames_with_depth": stats.frames_with_depth, "notes": stats.notes}  # fmt: skip


def _check_frame_size(frame: Frame, camera: CameraModel, topics: RunTopics) -> None:
    h, w = frame.image.shape[:2]
    if (w, h) != (camera.width, camera.height):
        source = f"CameraInfo on {topics.camera_info}" if topics.camera_info else "the config"
        raise SnapnavError(
            f"images on {topics.image} are {w}×{h} but the camera model ({source}) is "
            f"{camera.width}×{camera.height}: a CameraInfo of another camera or resolution"
        )
