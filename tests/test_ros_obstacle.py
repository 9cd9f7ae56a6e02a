"""/snapnav/obstacle: the values published per step, and the listener in the monitor's slot
(middleware-free; the message is built with stand-in types)."""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Any

from snapnav.core.arbiter import ObstacleStatus
from snapnav.ros.obstacle import FIELDS, ObstacleTopic, _message, obstacle_values


def step(zone: str, distance: float, stopped: bool) -> Any:
    status = ObstacleStatus(distance, zone, stopped, 0.4, 0.8, 0.0)
    return SimpleNamespace(command=SimpleNamespace(obstacle=status))


def test_values_per_zone() -> None:
    assert obstacle_values(step("clear", math.inf, False)) == [math.inf, 0.0, 0.0]
    assert obstacle_values(step("slow", 0.7, False)) == [0.7, 1.0, 0.0]
    assert obstacle_values(step("blind", math.nan, True)) == [math.inf, 1.0, 1.0]
    assert obstacle_values(SimpleNamespace(command=SimpleNamespace())) is None


def test_topic_publishes_and_passes_the_step_on() -> None:
    sent: list[list[float]] = []
    seen: list[Any] = []
    inner = SimpleNamespace(publish=lambda s, f, t: seen.append((s, f, t)))
    topic = ObstacleTopic(sent.append, inner)
    s = step("stop", 0.41, True)
    topic.publish(s, "frame", None)
    topic.publish(SimpleNamespace(command=None), None, None)  # a rejected frame: nothing sent
    assert sent == [[0.41, 1.0, 1.0]]
    assert [x[0] for x in seen] == [s, seen[1][0]]
    ObstacleTopic(sent.append).publish(s)  # without a monitor
    assert len(sent) == 2


def test_message_layout() -> None:
    class Msg:
        def __init__(self) -> None:
            self.layout = SimpleNamespace(dim=[])
            self.data: list[float] = []

    msg = _message(Msg, SimpleNamespace, [0.5, 1.0, 0.0])
    assert msg.data == [0.5, 1.0, 0.0]
    assert msg.layout.dim[0].label == ",".join(FIELDS)
    assert msg.layout.dim[0].size == 3
