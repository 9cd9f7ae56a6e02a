"""The publishing step shared by the ROS 1 and ROS 2 nodes (middleware-free)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from snapnav.ros.adapter import Mode, Publishers, TickOutput, publish_tick


def _recorder() -> tuple[Publishers, dict[str, list[Any]]]:
    sent: dict[str, list[Any]] = {k: [] for k in ("cmd", "state", "index", "magnitude", "warn")}
    pubs = Publishers(
        cmd=sent["cmd"].append, state=sent["state"].append, node_index=sent["index"].append,
        magnitude=sent["magnitude"].append, warn=sent["warn"].append,
    )  # fmt: skip
    return pubs, sent


def _out(publish: bool, state: str, log: tuple[str, ...] = ()) -> TickOutput:
    return TickOutput(np.array([0.2, 0, 0, 0, 0, 0.1]), publish, Mode.REPEAT, state, 7,
                      math.inf, "navigator", log)  # fmt: skip


def test_state_is_sent_only_when_it_changes_and_cmd_only_when_asked() -> None:
    pubs, sent = _recorder()
    last = publish_tick(_out(True, "REPEATING", ("slow frame",)), pubs, None)
    last = publish_tick(_out(False, "REPEATING"), pubs, last)
    last = publish_tick(_out(True, "FINISHED"), pubs, last)
    assert last == "repeat:FINISHED"
    assert sent["state"] == ["repeat:REPEATING", "repeat:FINISHED"]
    assert len(sent["cmd"]) == 2
    np.testing.assert_allclose(sent["cmd"][0], [0.2, 0, 0, 0, 0, 0.1])
    assert sent["index"] == [7, 7, 7]
    assert all(m == math.inf for m in sent["magnitude"])
    assert sent["warn"] == ["snapnav: slow frame"]
