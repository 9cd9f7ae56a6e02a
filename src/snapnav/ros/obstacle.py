"""``/snapnav/obstacle``: the obstacle stage's view of the way ahead, published per step.

One ``std_msgs/Float32MultiArray`` per navigator step that carries an obstacle status, with the
values (and the layout's one dimension labelled) ``distance_m, in_zone, stopped``:

- ``distance_m``: free distance from the robot's front to the nearest obstacle in the corridor
  (+inf: none; the last estimate while the camera cannot see);
- ``in_zone``: 1 when the obstacle bounds the speed or stops the robot (zone slow, stop or
  blind), else 0;
- ``stopped``: 1 while the stage holds a stop (the run is paused), else 0.

Middleware-free: :class:`ObstacleTopic` takes a ``publish(values)`` callable and sits where the
node's adapter hands each step to its monitor (``adapter.monitor.publish(step, frame, …)``),
passing the call on to the monitor hub it wraps, if any. :func:`install_ros1` and
:func:`install_ros2` create the publisher with the node's message type and install it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

OBSTACLE_TOPIC = "/snapnav/obstacle"
FIELDS = ("distance_m", "in_zone", "stopped")


def obstacle_values(step: Any) -> list[float] | None:
    """``[distance_m, in_zone, stopped]`` of a navigator step (None: the step has no obstacle
    status, e.g. a rejected frame)."""
    status = getattr(getattr(step, "command", None), "obstacle", None)
    if status is None:
        return None
    distance = float(getattr(status, "distance_m", math.inf))
    if math.isnan(distance):
        distance = math.inf
    in_zone = str(getattr(status, "zone", "")) in ("slow", "stop", "blind")
    return [distance, 1.0 if in_zone else 0.0, 1.0 if getattr(status, "stopped", False) else 0.0]


class ObstacleTopic:
    """A step listener in the adapter's monitor slot: publishes :func:`obstacle_values` and
    forwards ``publish(step, frame, target_image)`` to ``inner`` (the monitor hub, or None)."""

    def __init__(self, publish: Callable[[list[float]], None], inner: Any = None) -> None:
        self._publish = publish
        self.inner = inner

    def publish(self, step: Any, frame: Any = None, target_image: Any = None) -> None:
        values = obstacle_values(step)
        if values is not None:
            self._publish(values)
        if self.inner is not None:
            self.inner.publish(step, frame, target_image)


def _message(msg_type: Any, dim_type: Any, values: list[float]) -> Any:
    msg = msg_type()
    dim = dim_type()
    dim.label, dim.size, dim.stride = ",".join(FIELDS), len(values), len(values)
    msg.layout.dim = [dim]
    msg.data = [float(v) for v in values]
    return msg


def install_ros1(rospy: Any, adapter: Any) -> ObstacleTopic:
    """Advertise :data:`OBSTACLE_TOPIC` (ROS 1) and put an :class:`ObstacleTopic` in front of the
    adapter's monitor (call after the monitor is set up)."""
    from std_msgs.msg import Float32MultiArray, MultiArrayDimension

    pub = rospy.Publisher(OBSTACLE_TOPIC, Float32MultiArray, queue_size=1)
    topic = ObstacleTopic(
        lambda v: pub.publish(_message(Float32MultiArray, MultiArrayDimension, v)),
        adapter.monitor,
    )
    adapter.monitor = topic
    return topic


def install_ros2(node: Any, adapter: Any) -> ObstacleTopic:
    """Create the :data:`OBSTACLE_TOPIC` publisher (ROS 2) and put an :class:`ObstacleTopic` in
    front of the adapter's monitor (call after the monitor is set up)."""
    from std_msgs.msg import Float32MultiArray, MultiArrayDimension

    pub = node.create_publisher(Float32MultiArray, OBSTACLE_TOPIC, 1)
    topic = ObstacleTopic(
        lambda v: pub.publish(_message(Float32MultiArray, MultiArrayDimension, v)),
        adapter.monitor,
    )
    adapter.monitor = topic
    return topic
