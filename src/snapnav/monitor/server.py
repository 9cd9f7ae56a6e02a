"""The monitor's web server: one page, one WebSocket, one control endpoint (aiohttp, own thread).

Routes (nothing else exists; there is no file serving and no code path that evaluates input):

- ``GET /``: the page (one HTML file shipped with the package, held in memory);
- ``GET /ws``: the WebSocket: server → page JSON updates and JPEG pictures (binary: one kind
  byte, then the JPEG); page → server only ``{"type": "control", "command": C}``;
- ``POST /api/control``: ``{"command": C}`` as ``application/json``, C one of
  :data:`~snapnav.monitor.hub.COMMANDS`;
- ``GET /api/status``: whether a stop is latched, the mode, what the session can do.

Security (``docs/monitor.md``): binds 127.0.0.1 unless told otherwise; on any other interface a
token is required (generated when none is given). With a token set every request, the page and
the WebSocket included, must carry it (``?token=``, ``X-Snapnav-Token`` or ``Authorization:
Bearer``), else 401/403. On loopback without a token the Host header must name the loopback
(DNS rebinding) and a browser's Origin must be the page's own (cross-site requests). Bodies and
WebSocket messages over :data:`MAX_MESSAGE_BYTES` are refused (413, close 1009); anything that is
not exactly a known command is refused with a reason and changes nothing.
"""

from __future__ import annotations

import asyncio
import contextlib
import hmac
import ipaddress
import json
import math
import secrets
import threading
import time
from importlib import resources
from typing import Any
from urllib.parse import quote, urlsplit

from aiohttp import ClientError, WSCloseCode, WSMsgType, web

from snapnav.errors import SnapnavError
from snapnav.monitor.hub import COMMANDS, MonitorHub
from snapnav.monitor.render import KIND_CAMERA, KIND_TARGET, camera_jpeg, target_jpeg, update_json

#: The largest request body or WebSocket message accepted, bytes.
MAX_MESSAGE_BYTES = 1024

PAGE = resources.files("snapnav.monitor").joinpath("page.html").read_bytes()

_HEADERS = {
    "Content-Security-Policy": (
        "default-src 'none'; script-src 'unsafe-inline'; style-src 'unsafe-inline'; "
        "img-src blob: data:; connect-src 'self'; base-uri 'none'; form-action 'none'; "
        "frame-ancestors 'none'"
    ),
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "no-referrer",
    "Cache-Control": "no-store",
    "X-Frame-Options": "DENY",
}


class MonitorError(SnapnavError):
    """The monitor could not start (address in use, a public address without a token …)."""


def is_loopback(host: str) -> bool:
    """True for ``localhost`` and loopback addresses (127.0.0.0/8, ::1)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def _error(status: int, message: str) -> web.Response:
    return web.json_response({"ok": False, "error": message}, status=status, headers=_HEADERS)


def parse_control(raw: bytes | str, *, ws: bool = False) -> str:
    """The command of one control message, or ValueError saying what is wrong with it."""
    if len(raw) > MAX_MESSAGE_BYTES:
        raise ValueError(f"message too large ({len(raw)} > {MAX_MESSAGE_BYTES} bytes)")
    try:
        msg = json.loads(raw)
    except (ValueError, UnicodeDecodeError):
        raise ValueError("not JSON") from None
    if not isinstance(msg, dict):
        raise ValueError("expected a JSON object")
    allowed = {"type", "command"} if ws else {"command"}
    if ws and msg.get("type") != "control":
        raise ValueError('expected {"type": "control", "command": ...}')
    extra = sorted(set(msg) - allowed)
    if extra:
        raise ValueError(f"unexpected fields {extra}")
    command = msg.get("command")
    if not isinstance(command, str) or command not in COMMANDS:
        raise ValueError(f"command must be one of {list(COMMANDS)}, got {command!r:.60}")
    return command


class MonitorServer:
    """Serve the page for ``hub`` on ``host:port`` from a thread of its own.

    ``port`` 0 picks a free port (see :attr:`port` after :meth:`start`). ``token`` None on
    loopback means none; on any other interface one is generated (:attr:`token`).
    ``update_hz`` is how often each page gets new data and pictures.
    """

    def __init__(
        self,
        hub: MonitorHub,
        host: str = "127.0.0.1",
        port: int = 8090,
        token: str | None = None,
        update_hz: float = 10.0,
    ) -> None:
        if token is not None and (len(token) < 8 or len(token) > 128 or not token.isprintable()):
            raise MonitorError("--token must be 8 to 128 printable characters")
        if token is None and not is_loopback(host):
            token = secrets.token_urlsafe(18)
        self.hub = hub
        self.host = host
        self.port = port
        self.token = token
        self.update_period = 1.0 / update_hz
        self._thread: threading.Thread | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._closing: asyncio.Event | None = None
        self._ready = threading.Event()
        self._failure: BaseException | None = None
        self._sockets: set[web.WebSocketResponse] = set()
        self._encoded: tuple[int, bytes, bytes | None, int] = (-1, b"", None, -99)
        self.pictures_encoded = 0
        self.encode_seconds = 0.0

    # -- life cycle ------------------------------------------------------------------------------
    @property
    def url(self) -> str:
        """The page's address (with the token when one is set)."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        if host in ("0.0.0.0", "[::]"):
            host = "127.0.0.1"
        q = f"/?token={quote(self.token)}" if self.token else "/"
        return f"http://{host}:{self.port}{q}"

    def start(self, timeout_s: float = 10.0) -> MonitorServer:
        """Bind and serve in a daemon thread; returns once the socket is bound."""
        self._thread = threading.Thread(target=self._run, name="snapnav-monitor", daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout_s):
            raise MonitorError(f"the monitor did not start within {timeout_s} s")
        if self._failure is not None:
            raise MonitorError(f"cannot serve on {self.host}:{self.port}: {self._failure}")
        return self

    def close(self) -> None:
        """Close every page's connection and stop serving."""
        loop, closing = self._loop, self._closing
        if loop is not None and closing is not None and not loop.is_closed():
            with contextlib.suppress(RuntimeError):
                loop.call_soon_threadsafe(closing.set)
        if self._thread is not None:
            self._thread.join(10.0)
            self._thread = None

    def __enter__(self) -> MonitorServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _run(self) -> None:
        loop = asyncio.new_event_loop()
        self._loop = loop
        try:
            loop.run_until_complete(self._serve())
        except BaseException as exc:  # reported by start()
            self._failure = exc
            self._ready.set()
        finally:
            loop.close()

    async def _serve(self) -> None:
        self._closing = asyncio.Event()
        app = web.Application(middlewares=[self._guard], client_max_size=MAX_MESSAGE_BYTES)
        app.router.add_get("/", self._page)
        app.router.add_get("/ws", self._websocket)
        app.router.add_post("/api/control", self._control)
        app.router.add_get("/api/status", self._status)
        runner = web.AppRunner(app, access_log=None, handle_signals=False)
        await runner.setup()
        try:
            site = web.TCPSite(runner, self.host, self.port, reuse_address=True)
            await site.start()
            server = site._server
            if self.port == 0 and server is not None:
                socks = getattr(server, "sockets", None) or []
                self.port = int(socks[0].getsockname()[1])
            self._ready.set()
            await self._closing.wait()
        finally:
            for ws in list(self._sockets):
                with contextlib.suppress(Exception):
                    await ws.close(code=WSCloseCode.GOING_AWAY, message=b"monitor closed")
            await runner.cleanup()

    # -- security --------------------------------------------------------------------------------
    def _token_ok(self, request: web.Request) -> str:
        """ "" when the request may pass, else why not."""
        if self.token is None:
            return ""
        given = request.query.get("token") or request.headers.get("X-Snapnav-Token", "")
        auth = request.headers.get("Authorization", "")
        if not given and auth.startswith("Bearer "):
            given = auth[7:]
        if not given:
            return "missing"
        ok = hmac.compare_digest(given.encode("utf-8", "replace"), self.token.encode())
        return "" if ok else "wrong"

    @web.middleware
    async def _guard(self, request: web.Request, handler: Any) -> web.StreamResponse:
        host = request.host.rsplit(":", 1)[0] if request.host else ""
        if self.token is None and not is_loopback(host):
            return _error(403, f"Host {request.host!r} is not this loopback monitor")
        origin = request.headers.get("Origin")
        if origin is not None and origin != "null" and urlsplit(origin).netloc != request.host:
            return _error(403, f"cross-origin request from {origin!r:.80} refused")
        why = self._token_ok(request)
        if why == "missing":
            return _error(401, "this monitor needs its token (?token=… or X-Snapnav-Token)")
        if why == "wrong":
            return _error(403, "wrong token")
        response: web.StreamResponse = await handler(request)
        if not isinstance(response, web.WebSocketResponse):
            response.headers.update(_HEADERS)
        return response

    # -- handlers --------------------------------------------------------------------------------
    async def _page(self, request: web.Request) -> web.Response:
        return web.Response(body=PAGE, content_type="text/html", charset="utf-8")

    async def _status(self, request: web.Request) -> web.Response:
        return web.json_response({"ok": True, **self.hub.status(), "clients": self.hub.clients})

    async def _control(self, request: web.Request) -> web.Response:
        if request.content_type != "application/json":
            return _error(415, "send the command as application/json")
        if request.content_length is not None and request.content_length > MAX_MESSAGE_BYTES:
            return _error(413, f"body over {MAX_MESSAGE_BYTES} bytes")
        try:
            body = await request.read()
        except web.HTTPRequestEntityTooLarge:
            return _error(413, f"body over {MAX_MESSAGE_BYTES} bytes")
        try:
            command = parse_control(body)
        except ValueError as exc:
            return _error(400, str(exc))
        refused = self._refused(command)
        if refused:
            return _error(409, refused)
        self.hub.request(command)
        return web.json_response({"ok": True, "command": command})

    def _refused(self, command: str) -> str:
        if command != "stop" and command not in self.hub.capabilities:
            return f"{command} is not available in this session"
        return ""

    async def _websocket(self, request: web.Request) -> web.WebSocketResponse:
        ws = web.WebSocketResponse(heartbeat=10.0, max_msg_size=MAX_MESSAGE_BYTES)
        await ws.prepare(request)
        self._sockets.add(ws)
        self.hub.client_connected(+1)
        sender = asyncio.ensure_future(self._feed(ws))
        try:
            async for msg in ws:
                if msg.type == WSMsgType.TEXT:
                    await self._ws_control(ws, msg.data)
                elif msg.type == WSMsgType.BINARY:
                    await ws.send_str(
                        json.dumps({"type": "error", "error": "binary messages are not accepted"})
                    )
                elif msg.type == WSMsgType.ERROR:
                    break
        finally:
            sender.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await sender
            self._sockets.discard(ws)
            self.hub.client_connected(-1)
        return ws

    async def _ws_control(self, ws: web.WebSocketResponse, data: str) -> None:
        try:
            command = parse_control(data, ws=True)
        except ValueError as exc:
            await ws.send_str(json.dumps({"type": "error", "error": str(exc)}))
            return
        refused = self._refused(command)
        if refused:
            await ws.send_str(json.dumps({"type": "error", "error": refused}))
            return
        self.hub.request(command)
        await ws.send_str(json.dumps({"type": "ack", "command": command}))

    def _pictures(self) -> tuple[int, bytes, bytes | None, int]:
        """The newest picture, encoded once for every page."""
        pic = self.hub.picture()
        if pic is None or pic.seq == self._encoded[0]:
            return self._encoded
        t0 = time.perf_counter()
        cam = camera_jpeg(pic)
        h, w = pic.image.shape[:2]
        same_node = pic.node_index == self._encoded[3]
        target = self._encoded[2] if same_node else target_jpeg(pic, (w, h))
        self._encoded = (pic.seq, cam, target, pic.node_index)
        self.pictures_encoded += 1
        self.encode_seconds += time.perf_counter() - t0
        return self._encoded

    async def _feed(self, ws: web.WebSocketResponse) -> None:
        """Send one page what is new, every update period; a slow page only falls behind
        (it gets the newest picture, never a queue of old ones)."""
        try:
            await self._feed_loop(ws)
        except (TimeoutError, ConnectionError, ClientError):
            with contextlib.suppress(Exception):
                await ws.close(code=WSCloseCode.GOING_AWAY, message=b"too slow or gone")

    async def _feed_loop(self, ws: web.WebSocketResponse) -> None:
        seq = event_seq = 0
        path_version = -1
        sent_picture, sent_target = -1, -99
        last_text = -math.inf
        while not ws.closed:
            samples, events = self.hub.since(seq, event_seq)
            path = self.hub.path()
            now = time.monotonic()
            changed = bool(samples or events) or path.version != path_version
            if (changed and now - last_text >= self.update_period) or now - last_text >= 1.0:
                text = update_json(
                    samples, events, self.hub.status(),
                    path if path.version != path_version else None, self.hub.clients,
                )  # fmt: skip
                await asyncio.wait_for(ws.send_str(text), timeout=5.0)
                last_text = now
                if samples:
                    seq = samples[-1].seq
                if events:
                    event_seq = events[-1].seq
                path_version = path.version
            pseq, cam, target, node = self._pictures()
            if pseq > sent_picture:
                await asyncio.wait_for(ws.send_bytes(bytes([KIND_CAMERA]) + cam), 5.0)
                sent_picture = pseq
                if node != sent_target:
                    payload = bytes([KIND_TARGET]) + (target or b"")
                    await asyncio.wait_for(ws.send_bytes(payload), 5.0)
                    sent_target = node
            await asyncio.sleep(0.025)  # pictures go out as soon as they are kept
