"""Record a simulated run as a bag: what a robot's drivers would have recorded, plus the truth.

:class:`BagRecorder`, handed to a :class:`~snapnav.sim.runner.Simulation`, writes every frame
it captures (image, depth, camera info), every command it applies (``geometry_msgs/Twist``) and
the robot's ground-truth pose (``geometry_msgs/PoseStamped``, world frame) to a ROS 2 bag (or
ROS 1 if the path ends in ``.bag``) through :class:`snapnav.io.bags.RunBagWriter`. The teach run and
every repeat follow one another on one clock: each run's stamps are shifted to start one frame
period after the previous run's last, so the bag's time only moves forward. Use it to test a
whole pipeline (``snapnav teach --bag``, ``snapnav evaluate``, your own nodes) before touching a
robot::

    snapnav sim mini --record run_bag
"""

from __future__ import annotations

import os

import numpy as np
from numpy.typing import NDArray

from snapnav.core.camera import CameraModel
from snapnav.core.frame import Frame
from snapnav.io.bags import RunBagWriter


class BagRecorder:
    """Writes what a :class:`~snapnav.sim.runner.Simulation` captures and commands to a bag (see
    the module docstring); pass it as ``Simulation(..., recorder=...)``.

    ``path`` is the bag to create (it must not exist); ``frame_period_s`` spaces one run's end from
    the next run's start. The simulation closes the recorder, which finishes the bag.
    """

    def __init__(
        self, path: str | os.PathLike[str], camera: CameraModel, frame_period_s: float
    ) -> None:
        self.writer = RunBagWriter(os.fspath(path), camera=camera)
        self.writer.open()
        self.frame_period_s = frame_period_s
        self._offset = 0.0
        self._last_raw = -np.inf
        self._last_stamp = -np.inf

    def _stamp(self, raw: float) -> float:
        if raw <= self._last_raw:  # a new run restarted its clock: continue after the last one
            self._offset = self._last_stamp + self.frame_period_s - raw
        self._last_raw = raw
        self._last_stamp = raw + self._offset
        return self._last_stamp

    def captured(self, frame: Frame, T_world_robot: NDArray[np.float64]) -> None:
        t = self._stamp(float(frame.stamp))
        self.writer.write_frame(Frame(frame.image, t, frame.depth))
        self.writer.write_pose(t, T_world_robot)

    def commanded(self, twist_robot: NDArray[np.float64]) -> None:
        self.writer.write_command(self._last_stamp, twist_robot)

    def close(self) -> None:
        self.writer.close()
