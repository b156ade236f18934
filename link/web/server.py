"""The dashboard's HTTP + WebSocket server (aiohttp), in the caller's own asyncio loop.

`DashboardServer` is an async context manager (STYLE 3): entering binds the
socket (a port in use is a `WebError`, which the CLIs turn into exit status 2)
and starts the push task in a TaskGroup; leaving closes every client and the
site, then cancels and awaits the task.

- `GET /` the page, `GET /static/...` its assets (Leaflet vendored, no CDN);
- `GET /ws` a WebSocket: the server sends a full message first, then a delta at
  `push_hz` whenever the model has a new frame (at once when a vehicle is lost or
  rejoins) and a small tick when it has none for `TICK_EVERY_S`; JSON text frames.
  A client sends only small JSON controls (`{"type": "seek", "t": 120}` for a
  replay); anything else — not JSON, not an object, an unknown type, a binary
  frame — closes that client alone (1003 / 1007).
- A `token` (required off loopback, see `check_bind`) must come as `?token=` or
  as the cookie the first authorised request sets; without it: 401.

Read-only towards the vehicles: the server knows only the model and, for a
replay, the player's controls.
"""

from __future__ import annotations

import asyncio
import contextlib
import errno
import hmac
import ipaddress
import json
import logging
from collections.abc import Awaitable, Callable
from importlib import resources
from pathlib import Path
from types import TracebackType
from typing import Any, Self

from aiohttp import WSCloseCode, WSMsgType, web

from link.errors import LinkError
from link.web.model import DashboardModel

log = logging.getLogger(__name__)

COOKIE = "uavplan_token"
PUSH_HZ = 4.0
"""Updates per second pushed to every client."""
TICK_EVERY_S = 0.5
"""With no new period, a tick message this often (host s): pushes never fall below 2 Hz."""
URGENT_MIN_S = 0.05
"""Shortest host time between two pushes when a loss/rejoin is pushed at once."""
SEND_TIMEOUT_S = 10.0
"""A client that cannot take a message within this (host seconds) is dropped."""
MAX_CLIENT_MSG = 4096
"""Largest control message a client may send, bytes."""


class WebError(LinkError):
    """A dashboard option that cannot be used (bad address, port in use, missing token)."""


Controls = Callable[[dict[str, Any]], Awaitable[bool]]
"""A replay's control handler: True if the message was understood."""


def parse_bind(text: str) -> tuple[str, int]:
    """'[HOST:]PORT' -> (host, port); host defaults to 127.0.0.1."""
    host, sep, port_s = text.rpartition(":")
    host = host.strip("[]") if sep else "127.0.0.1"
    try:
        port = int(port_s)
    except ValueError:
        raise WebError(f"--web {text}: want [HOST:]PORT, e.g. 8080 or 127.0.0.1:8080") from None
    if not 0 <= port <= 65535:
        raise WebError(f"--web {text}: port {port} is not in 0..65535")
    return host or "127.0.0.1", port


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def check_bind(host: str, token: str | None) -> None:
    """A non-loopback address serves the fleet's positions to a network: it needs a token."""
    if not is_loopback(host) and not token:
        raise WebError(
            f"--web {host}: binding a non-loopback address needs --web-token TOKEN "
            "(or bind 127.0.0.1)"
        )


def static_dir() -> Path:
    return Path(str(resources.files("link.web") / "static"))


class DashboardServer:
    """Serves one model to any number of browsers (see the module docstring)."""

    def __init__(
        self,
        model: DashboardModel,
        host: str = "127.0.0.1",
        port: int = 8080,
        *,
        token: str | None = None,
        push_hz: float = PUSH_HZ,
        controls: Controls | None = None,
        extra: Callable[[], dict[str, Any]] | None = None,
    ) -> None:
        check_bind(host, token)
        self.model = model
        self.host = host
        self.port = port
        self._token = token
        self._period_s = 1.0 / push_hz
        self._controls = controls
        self._extra = extra or dict
        self._clients: set[web.WebSocketResponse] = set()
        self._wake = asyncio.Event()
        self._runner: web.AppRunner | None = None
        self._tg: asyncio.TaskGroup | None = None
        self._push_task: asyncio.Task[None] | None = None
        self.sent_bytes_max = 0
        """Size of the largest message sent so far, bytes (for the load figures)."""
        self.messages_sent = 0

    # -- lifecycle ---------------------------------------------------------------------

    async def __aenter__(self) -> Self:
        app = web.Application(middlewares=[self._auth])
        app.add_routes(
            [
                web.get("/", self._index),
                web.get("/ws", self._ws),
                web.static("/static", static_dir(), append_version=False),
            ]
        )
        runner = web.AppRunner(app, access_log=None, handle_signals=False)
        await runner.setup()
        # SO_REUSEADDR (asyncio's default): a port left in TIME_WAIT by a previous run is
        # free again at once, while a port another program listens on still fails here.
        site = web.TCPSite(runner, self.host, self.port)
        try:
            await site.start()
        except OSError as exc:
            await runner.cleanup()
            why = (
                "the port is in use (another program listens there); pick another PORT"
                if exc.errno == errno.EADDRINUSE
                else f"cannot listen: {exc.strerror or exc}"
            )
            raise WebError(f"--web {self.host}:{self.port}: {why}") from None
        self._runner = runner
        if self.port == 0:
            server = site._server  # the port the OS picked
            assert isinstance(server, asyncio.Server)
            self.port = int(server.sockets[0].getsockname()[1])
        self._tg = asyncio.TaskGroup()
        await self._tg.__aenter__()
        self._push_task = self._tg.create_task(self._push_loop(), name="dashboard-push")
        return self

    async def __aexit__(
        self, et: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None
    ) -> None:
        if self._push_task is not None:
            self._push_task.cancel()
        for ws in list(self._clients):
            with contextlib.suppress(Exception):
                await ws.close(code=WSCloseCode.GOING_AWAY, message=b"server stopping")
        if self._tg is not None:
            await self._tg.__aexit__(None, None, None)
        if self._runner is not None:
            await self._runner.cleanup()

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        tail = f"/?token={self._token}" if self._token else "/"
        return f"http://{host}:{self.port}{tail}"

    def notify(self) -> None:
        """A new frame is in the model (wakes the push task early for a loss or rejoin)."""
        if self.model.urgent:
            self._wake.set()

    def push_now(self) -> None:
        """Push at once (a replay seek or play/pause)."""
        self._wake.set()

    # -- HTTP --------------------------------------------------------------------------

    @web.middleware
    async def _auth(
        self, request: web.Request, handler: Callable[[web.Request], Awaitable[web.StreamResponse]]
    ) -> web.StreamResponse:
        if self._token is None:
            return await handler(request)
        given = request.query.get("token") or request.cookies.get(COOKIE) or ""
        if not hmac.compare_digest(given.encode(), self._token.encode()):
            return web.Response(status=401, text="401: give ?token=... (uavplan-gcs --web-token)\n")
        resp = await handler(request)
        if request.query.get("token") and not resp.prepared:
            resp.set_cookie(COOKIE, self._token, httponly=True, samesite="Strict")
        return resp

    async def _index(self, request: web.Request) -> web.StreamResponse:
        return web.FileResponse(static_dir() / "index.html", headers={"Cache-Control": "no-store"})

    # -- WebSocket ---------------------------------------------------------------------

    async def _ws(self, request: web.Request) -> web.StreamResponse:
        ws = web.WebSocketResponse(heartbeat=20.0, max_msg_size=MAX_CLIENT_MSG)
        try:
            await ws.prepare(request)
            await self._send(ws, self._message(full=True))
        except (ConnectionError, TimeoutError) as exc:
            log.info("dashboard client left during the handshake: %r", exc)
            return ws
        self._clients.add(ws)
        try:
            async for msg in ws:
                if msg.type is WSMsgType.TEXT:
                    if not await self._control(msg.data):
                        await ws.close(code=WSCloseCode.INVALID_TEXT, message=b"bad control")
                        break
                elif msg.type is WSMsgType.BINARY:
                    await ws.close(code=WSCloseCode.UNSUPPORTED_DATA, message=b"text only")
                    break
                elif msg.type is WSMsgType.ERROR:
                    log.info("dashboard client dropped: %s", ws.exception())
                    break
        finally:
            self._clients.discard(ws)
        return ws

    async def _control(self, text: str) -> bool:
        try:
            msg = json.loads(text)
        except ValueError:
            return False
        if not isinstance(msg, dict) or not isinstance(msg.get("type"), str):
            return False
        if msg["type"] == "hello":
            return True
        if self._controls is None:
            return False
        ok = await self._controls(msg)
        if ok:
            self._wake.set()
        return ok

    def _message(self, full: bool) -> str:
        extra = self._extra()
        msg = self.model.full(extra) if full else self.model.delta(extra)
        return json.dumps(msg, separators=(",", ":"), allow_nan=False)

    async def _send(self, ws: web.WebSocketResponse, data: str) -> None:
        async with asyncio.timeout(SEND_TIMEOUT_S):
            await ws.send_str(data)
        self.sent_bytes_max = max(self.sent_bytes_max, len(data.encode()))
        self.messages_sent += 1

    async def _push_loop(self) -> None:
        loop = asyncio.get_running_loop()
        last = last_data = -1e9
        epoch = self.model.epoch
        while True:
            wait = max(0.0, last + self._period_s - loop.time())
            with contextlib.suppress(TimeoutError):
                async with asyncio.timeout(wait):
                    await self._wake.wait()
            self._wake.clear()
            now = loop.time()
            if now - last < URGENT_MIN_S:
                await asyncio.sleep(URGENT_MIN_S - (now - last))
            last = loop.time()
            if not self._clients:
                if self.model.changed:
                    self.model.mark_sent()  # nobody to tell
                epoch = self.model.epoch
                continue
            reset = self.model.epoch != epoch
            epoch = self.model.epoch
            if self.model.changed or reset or self._controls is not None:
                data = self._message(full=reset)
                last_data = last
            elif last - last_data >= TICK_EVERY_S:
                # Nothing new (the GCS plans once per period: at 1x, once a second), but
                # the page hears at least every TICK_EVERY_S that the feed is alive.
                f = self.model.frame
                data = json.dumps({"type": "tick", "t": None if f is None else f.t_s})
                last_data = last
            else:
                continue
            for ws in list(self._clients):
                try:
                    await self._send(ws, data)
                except (ConnectionError, TimeoutError, RuntimeError) as exc:
                    log.info("dashboard client dropped: %r", exc)
                    self._clients.discard(ws)
                    with contextlib.suppress(Exception):
                        await ws.close(code=WSCloseCode.GOING_AWAY, message=b"too slow")
