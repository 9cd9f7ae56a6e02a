"""Record a simulated run as a bag: what a robot's drivers would have recorded, plus the truth.

:class:`RecordingSimulation` is a :class:`~snapnav.sim.runner.Simulation` that writes every frame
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
from typing import Any

import numpy as np

from snapnav.core.frame import Frame
from snapnav.io.bags import RunBagWriter
from snapnav.sim.runner import Simulation


class RecordingSimulation(Simulation):
    """A simulation that records what it renders and does (see the module docstring).

    ``record`` is the bag to create (it must not exist). Close the simulation to finish the bag.
    """

    def __init__(self, *args: Any, record: str | os.PathLike[str], **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.writer = RunBagWriter(os.fspath(record), camera=self.camera)
        self.writer.open()
        self._offset = 0.0
        self._last_raw = -np.inf
        self._last_stamp = -np.inf

    def _stamp(self, raw: float) -> float:
        if raw <= self._last_raw:  # a new run restarted its clock: continue after the last one
            self._offset = self._last_stamp + self.dt_s - raw
        self._last_raw = raw
        self._last_stamp = raw + self._offset
        return self._last_stamp

    def capture(self, stamp: float) -> Frame:
        frame = super().capture(stamp)
        t = self._stamp(stamp)
        self.writer.write_frame(Frame(frame.image, t, frame.depth))
        self.writer.write_pose(t, self.dynamics.T_world_robot())
        return frame

    def actuate(self, command: Any, fallback_twist: Any | None = None) -> None:
        twist = getattr(command, "twist_robot", None) if command is not None else None
        if twist is None:
            twist = fallback_twist if fallback_twist is not None else np.zeros(6)
        self.writer.write_command(self._last_stamp, np.asarray(twist, dtype=np.float64))
        super().actuate(command, fallback_twist)

    def close(self) -> None:
        try:
            self.writer.close()
        finally:
            super().close()
