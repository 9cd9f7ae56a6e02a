"""The publishing step shared by the ROS 1 and ROS 2 nodes (middleware-free)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from snapnav.ros.adapter import Mode, Publishers, TickOutput, TickPublisher


def _recorder() -> tuple[Publishers, dict[str, list[Any]]]:
    sent: dict[str, list[Any]] = {k: [] for k in ("cmd", "state", "index", "magnitude", "warn")}
    pubs = Publishers(
        cmd=lambda twist, stamp: sent["cmd"].append((twist, stamp)), state=sent["state"].append,
        node_index=sent["index"].append, magnitude=sent["magnitude"].append,
        warn=sent["warn"].append,
    )  # fmt: skip
    return pubs, sent


def _out(publish: bool, state: str, source: str = "navigator", log: tuple[str, ...] = ()
         ) -> TickOutput:  # fmt: skip
    return TickOutput(np.array([0.2, 0, 0, 0, 0, 0.1]), publish, Mode.REPEAT, state, 7,
                      math.inf, source, stamp=12.5, log=log)  # fmt: skip


def test_state_is_sent_only_when_it_changes_and_cmd_only_when_asked() -> None:
    pubs, sent = _recorder()
    publish = TickPublisher(pubs)
    publish(_out(True, "REPEATING", log=("slow frame",)))
    publish(_out(False, "REPEATING"))
    publish(_out(True, "FINISHED"))
    publish(_out(True, "FINISHED", source="hold"))  # a tick between frames: the command only
    assert publish.last_state == "repeat:FINISHED"
    assert sent["state"] == ["repeat:REPEATING", "repeat:FINISHED"]
    assert len(sent["cmd"]) == 3
    np.testing.assert_allclose(sent["cmd"][0][0], [0.2, 0, 0, 0, 0, 0.1])
    assert sent["cmd"][0][1] == 12.5  # with the stamp of the command's image
    assert sent["index"] == [7, 7, 7]
    assert all(m == math.inf for m in sent["magnitude"])
    assert sent["warn"] == ["snapnav: slow frame"]
