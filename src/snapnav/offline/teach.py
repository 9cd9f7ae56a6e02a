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


def teach_from_bag(
    bag: Path,
    out: Path,
    topics: RunTopics,
    settings: Settings,
    *,
    depth_tolerance_s: float = 0.05,
) -> dict[str, Any]:
    """Teach a map from a recorded run with the Navigator; returns a summary."""
    from snapnav.io.bags import RunReader

    if out.exists():
        raise SnapnavError(f"{out} exists already; a map is never overwritten")
    with RunReader(bag, topics, depth_tolerance_s=depth_tolerance_s, joy=settings.joy) as run:
        camera = run_camera(run, settings)
        nav = Navigator(camera, settings.navigator)
        frames = 0
        operator = np.zeros(6)  # the command in effect: the latest, zero once released
        with PathMap.create(out, map_metadata(camera, settings.navigator, bag.name)) as store:
            nav.start_teach(store)
            for event in run.events():
                if isinstance(event, OperatorCommand):
                    operator = event.twist if event.twist is not None else np.zeros(6)
                elif isinstance(event, Frame):
                    nav.teach_step(event, operator)
                    frames += 1
            nav.stop_teach()
            nodes = len(store)
        stats = run.stats
    return {"map": str(out), "frames": frames, "nodes": nodes, "commands": stats.commands,
            "frames_with_depth": stats.frames_with_depth, "notes": stats.notes}  # fmt: skip
