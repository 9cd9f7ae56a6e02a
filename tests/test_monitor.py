"""The live monitor without a browser: the hub's hand-over, the stop latch, the step hook, and
the server's security — loopback, token, malformed and oversized requests, no file access."""

from __future__ import annotations

import asyncio
import json
import math
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

pytest.importorskip("aiohttp")

import aiohttp

from snapnav.core.supervisor import SupervisorState
from snapnav.monitor.hub import MonitorHub
from snapnav.monitor.loop import RunnerMonitor
from snapnav.monitor.server import MAX_MESSAGE_BYTES, MonitorServer, parse_control


def fake_step(stamp: float, vx: float = 0.2, state: Any = SupervisorState.REPEATING) -> Any:
    homing = SimpleNamespace(
        magnitude=0.1, n_inliers=30, n_matches=40,
        current_uv=np.ones((30, 2)), target_uv=np.ones((30, 2)) * 2,
        rejected_current_uv=np.zeros((10, 2)), rejected_target_uv=np.zeros((10, 2)),
    )  # fmt: skip
    command = SimpleNamespace(twist_robot=np.array([vx, 0, 0, 0, 0, 0.1]), actuators=np.zeros(2))
    return SimpleNamespace(
        stamp=stamp, state=state, node_index=3, homing=homing, command=command, events=()
    )


def frame(stamp: float) -> Any:
    return SimpleNamespace(image=np.zeros((48, 64, 3), np.uint8), stamp=stamp)


# -- the hub ---------------------------------------------------------------------------------------
def test_hub_keeps_no_picture_without_a_page_and_bounds_the_rate() -> None:
    now = [0.0]
    hub = MonitorHub(image_hz=5.0, clock=lambda: now[0], history=10)
    for k in range(20):
        hub.publish(fake_step(k * 0.1), frame(k * 0.1))
    assert hub.picture() is None  # nobody watching: nothing kept
    samples, _ = hub.since(0, 0)
    assert len(samples) == 10
    assert samples[-1].stamp == pytest.approx(1.9)
    hub.client_connected(+1)
    kept = []
    for k in range(20, 40):
        now[0] = k * 0.05  # 20 Hz of steps
        hub.publish(fake_step(k * 0.1), frame(k * 0.1))
        pic = hub.picture()
        assert pic is not None
        kept.append(pic.seq)
    assert len(set(kept)) == 5  # 1 s at 5 Hz
    pic = hub.picture()
    assert pic is not None
    assert pic.inlier_uv.shape == (30, 4)
    assert pic.rejected_uv.shape == (10, 4)


def test_stop_is_latched_until_cleared_and_unknown_commands_are_refused() -> None:
    hub = MonitorHub()
    hub.publish(fake_step(1.0), None)
    hub.request("stop")
    hub.request("stop")  # the page sends it twice (WebSocket and POST)
    assert hub.stopped
    assert hub.stop_requested_at == 1.0
    assert hub.commands() == ["stop"]
    assert hub.commands() == []
    assert hub.stopped
    with pytest.raises(ValueError, match="unknown command"):
        hub.request("rm -rf /")
    hub.clear_stop()
    assert not hub.stopped


class FakeNav:
    def __init__(self) -> None:
        self.state = SupervisorState.REPEATING
        self.path = [0] * 5
        self.variant = "dense"
        self.calls: list[str] = []

    def stop(self, reason: str = "") -> tuple[()]:
        self.calls.append("stop")
        self.state = SupervisorState.IDLE
        return ()

    def start_repeat(self, path: Any, localize: bool = True) -> tuple[()]:
        self.calls.append("start_repeat")
        self.state = SupervisorState.LOCALIZING
        return ()


def test_runner_hook_zeroes_the_command_on_the_step_the_stop_is_seen() -> None:
    hub = MonitorHub()
    hook = RunnerMonitor(hub)
    nav = FakeNav()
    pose = SimpleNamespace(x=0.0, y=0.0, yaw=0.0)
    out = hook(nav, fake_step(0.1), frame(0.1), pose)
    assert out.command.twist_robot[0] == pytest.approx(0.2)
    hub.request("stop")
    for k in range(2, 6):  # the stop and every step after it, whatever the page does
        out = hook(nav, fake_step(k * 0.1), frame(k * 0.1), pose)
        assert np.all(out.command.twist_robot == 0)
        assert np.all(out.command.actuators == 0)
        assert out.state is SupervisorState.IDLE
    assert nav.calls == ["stop"]
    assert hook.stop_stamps == [pytest.approx(0.2)]
    hub.request("start_repeat")
    out = hook(nav, fake_step(0.6), frame(0.6), pose)
    assert nav.calls == ["stop", "start_repeat"]
    assert not hub.stopped
    assert out.command.twist_robot[0] == pytest.approx(0.2)


def test_homing_reports_the_rejected_matches() -> None:
    import cv2
    from skimage import data

    import snapnav

    cam = snapnav.CameraModel(fx=525.0, fy=525.0, cx=319.5, cy=239.5, width=640, height=480)
    homing = snapnav.VisualHoming(cam)
    snap = cv2.resize(data.camera(), (640, 480))
    cur = np.ascontiguousarray(np.roll(snap, 12, axis=1))
    r = homing.home(homing.describe(cur), homing.describe(snap))
    assert r.ok
    assert r.rejected_current_uv.shape[0] == r.n_matches - r.n_inliers
    assert r.rejected_target_uv.shape == r.rejected_current_uv.shape


# -- control messages ------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("raw", "why"),
    [
        (b"stop", "not JSON"),
        (b"[1, 2]", "JSON object"),
        (b'{"command": "exec", "args": "ls"}', "unexpected fields"),
        (b'{"command": "__import__(\'os\')"}', "command must be one of"),
        (b'{"command": 1}', "command must be one of"),
        (b'{"command": "stop"' + b" " * MAX_MESSAGE_BYTES + b"}", "too large"),
        (b"\xff\xfe", "not JSON"),
    ],
)
def test_malformed_control_messages_are_refused(raw: bytes, why: str) -> None:
    with pytest.raises(ValueError, match=why):
        parse_control(raw)


def test_a_public_interface_gets_a_generated_token() -> None:
    server = MonitorServer(MonitorHub(), host="0.0.0.0", port=0)  # not started
    assert server.token is not None
    assert len(server.token) >= 16
    assert "token=" in server.url
    assert MonitorServer(MonitorHub(), port=0).token is None  # loopback: none unless asked


# -- the server ------------------------------------------------------------------------------------
@pytest.fixture
def served() -> Any:
    hub = MonitorHub()
    server = MonitorServer(hub, port=0).start()
    yield hub, f"http://127.0.0.1:{server.port}"
    server.close()


@pytest.fixture
def served_token() -> Any:
    hub = MonitorHub()
    server = MonitorServer(hub, port=0, token="s3cret-token").start()
    yield hub, f"http://127.0.0.1:{server.port}"
    server.close()


def run(coro: Any) -> Any:
    return asyncio.run(coro)


async def fetch(
    method: str, url: str, *, headers: dict[str, str] | None = None, body: bytes | None = None
) -> tuple[int, str, Any]:
    async with (
        aiohttp.ClientSession() as s,
        s.request(method, url, headers=headers, data=body) as r,
    ):
        return r.status, await r.text(), r.headers


JSON = {"Content-Type": "application/json"}


def test_page_and_routes_and_no_files(served: Any) -> None:
    hub, base = served
    status, text, headers = run(fetch("GET", base + "/"))
    assert status == 200
    assert "snapnav monitor" in text
    assert "default-src 'none'" in headers["Content-Security-Policy"]
    for path in ("/../../etc/passwd", "/static/..%2f..%2fetc%2fpasswd", "/page.html",
                 "/src/snapnav/monitor/server.py", "/api/control/../../etc/passwd",
                 "/%2e%2e/%2e%2e/etc/passwd"):  # fmt: skip
        status, text, _ = run(fetch("GET", base + path))
        assert status in (404, 405), path
        assert "root:" not in text, path
    status, _, _ = run(fetch("PUT", base + "/api/control", headers=JSON, body=b"{}"))
    assert status == 405
    assert hub.commands() == []
    assert not hub.stopped


def test_control_requests_accepted_and_refused(served: Any) -> None:
    hub, base = served
    url = base + "/api/control"
    cases = [
        ({}, b'{"command": "stop"}', 415),  # not JSON content: no form posts from other sites
        (JSON, b"{not json", 400),
        (JSON, b'{"command": "shutdown"}', 400),
        (JSON, b'{"command": "stop", "x": 1}', 400),
        (JSON, b'{"command": "stop"}' + b" " * 2000, 413),
        ({**JSON, "Host": "evil.example:80"}, b'{"command": "stop"}', 403),  # DNS rebinding
        ({**JSON, "Origin": "http://evil.example"}, b'{"command": "stop"}', 403),  # cross-site
    ]
    for headers, body, expected in cases:
        status, text, _ = run(fetch("POST", url, headers=headers, body=body))
        assert status == expected, (headers, body[:40], text)
        assert json.loads(text)["ok"] is False
        assert json.loads(text)["error"]
    assert hub.commands() == []
    assert not hub.stopped
    status, text, _ = run(fetch("POST", url, headers=JSON, body=b'{"command": "stop"}'))
    assert status == 200
    assert json.loads(text) == {"ok": True, "command": "stop"}
    assert hub.stopped
    assert hub.commands() == ["stop"]


def test_token_needed_everywhere_when_set(served_token: Any) -> None:
    hub, base = served_token
    stop = b'{"command": "stop"}'
    assert run(fetch("GET", base + "/"))[0] == 401
    assert run(fetch("GET", base + "/?token=wrong-token"))[0] == 403
    assert run(fetch("GET", base + "/api/status"))[0] == 401
    assert run(fetch("POST", base + "/api/control", headers=JSON, body=stop))[0] == 401
    bad = {**JSON, "X-Snapnav-Token": "wrong-token"}
    assert run(fetch("POST", base + "/api/control", headers=bad, body=stop))[0] == 403
    assert not hub.stopped
    assert hub.commands() == []

    async def ws_without() -> int:
        async with aiohttp.ClientSession() as s:
            try:
                await s.ws_connect(base + "/ws")
            except aiohttp.WSServerHandshakeError as exc:
                return exc.status
        return 101

    assert run(ws_without()) == 401
    assert run(fetch("GET", base + "/?token=s3cret-token"))[0] == 200
    good = {**JSON, "Authorization": "Bearer s3cret-token"}
    assert run(fetch("POST", base + "/api/control", headers=good, body=stop))[0] == 200
    assert hub.stopped


def test_websocket_updates_controls_and_limits(served_token: Any) -> None:
    hub, base = served_token
    hub.publish(fake_step(0.5), None)

    async def session() -> tuple[dict[str, Any], list[Any], Any]:
        async with (
            aiohttp.ClientSession() as s,
            s.ws_connect(base + "/ws?token=s3cret-token") as ws,
        ):
            first = json.loads((await ws.receive(timeout=5)).data)
            replies = []
            for text in ("nonsense", '{"type": "control", "command": "format_disk"}',
                         '{"type": "control", "command": "stop"}'):  # fmt: skip
                await ws.send_str(text)
                while True:
                    m = json.loads((await ws.receive(timeout=5)).data)
                    if m["type"] != "update":
                        replies.append(m)
                        break
            await ws.send_str("x" * (MAX_MESSAGE_BYTES + 1))
            while True:  # the server closes: message too big
                m = await ws.receive(timeout=5)
                if m.type in (aiohttp.WSMsgType.CLOSE, aiohttp.WSMsgType.CLOSED):
                    break
            return first, replies, ws.close_code

    first, replies, code = run(session())
    assert first["type"] == "update"
    assert first["samples"]["t"] == [0.5]
    assert first["samples"]["state"] == ["repeating"]
    assert replies[0] == {"type": "error", "error": "not JSON"}
    assert replies[1]["type"] == "error"
    assert "command must be one of" in replies[1]["error"]
    assert replies[2] == {"type": "ack", "command": "stop"}
    assert code == 1009
    assert hub.commands() == ["stop"]
    assert not math.isnan(hub.stop_requested_at)


def test_the_obstacle_stage_reaches_the_page() -> None:
    from snapnav.core.arbiter import ObstacleStatus
    from snapnav.monitor.render import update_json

    hub = MonitorHub()
    step = fake_step(1.0)
    step.command.obstacle = ObstacleStatus(0.42, "stop", True, 0.4, 0.8, 0.0, "obstacle")
    hub.publish(step, None)
    hub.publish(fake_step(1.1), None)  # no obstacle stage (an older step): nothing shown
    samples, events = hub.since(0, 0)
    cols = json.loads(update_json(samples, events, hub.status(), None, 0))["samples"]
    assert cols["obs"] == [0.42, None]
    assert cols["zone"] == ["stop", ""]
