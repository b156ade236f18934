"""link.web.server over real loopback sockets: page, push rate, reconnects, token, bad input."""

from __future__ import annotations

import asyncio
import base64
import contextlib
import json
import os
import socket
from collections.abc import AsyncIterator

import aiohttp
import pytest

from link.web.model import DashboardModel, Frame, Layout, TargetSpec, TargetView, VehicleView
from link.web.server import DashboardServer, WebError, check_bind, parse_bind


def _model() -> DashboardModel:
    lay = Layout("unit", (0, 0, 1000, 1000), (), (TargetSpec(1, 50.0, 1.0, 100.0, 0.0),), 100.0)
    return DashboardModel(lay)


def _frame(t: float) -> Frame:
    return Frame(t, [VehicleView(1, t, 2 * t, 45.0)], [TargetView(1, 500, 500, True, None)])


@contextlib.asynccontextmanager
async def _fed(server: DashboardServer, step_s: float = 0.02) -> AsyncIterator[None]:
    """Feed the server's model a new frame every step_s, as the GCS does every period."""

    async def feed() -> None:
        t = 0.0
        while True:
            t += 1.0
            server.model.apply(_frame(t))
            server.notify()
            await asyncio.sleep(step_s)

    task = asyncio.create_task(feed())
    try:
        yield
    finally:
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task


async def test_page_and_vendored_leaflet_are_served_from_the_package() -> None:
    async with DashboardServer(_model(), port=0) as srv, aiohttp.ClientSession() as s:
        async with s.get(f"http://127.0.0.1:{srv.port}/") as r:
            page = await r.text()
            assert r.status == 200
        assert "static/vendor/leaflet/leaflet.js" in page and "http" not in page.split("<body>")[1]
        for asset in ("vendor/leaflet/leaflet.js", "vendor/leaflet/leaflet.css", "dashboard.js"):
            async with s.get(f"http://127.0.0.1:{srv.port}/static/{asset}") as r:
                assert r.status == 200 and len(await r.read()) > 1000


async def test_client_gets_the_full_state_first_then_deltas_at_2_hz_or_more() -> None:
    loop = asyncio.get_running_loop()
    async with DashboardServer(_model(), port=0) as srv, _fed(srv), aiohttp.ClientSession() as s:
        for _ in range(2):  # the second connection is a reconnecting client
            async with s.ws_connect(f"http://127.0.0.1:{srv.port}/ws") as ws:
                first = json.loads((await ws.receive(timeout=5)).data)
                assert first["type"] == "full" and first["layout"]["name"] == "unit"
                t0 = loop.time()
                deltas = []
                while loop.time() - t0 < 2.0:
                    deltas.append(json.loads((await ws.receive(timeout=5)).data))
                assert all(d["type"] == "delta" for d in deltas)
                assert len(deltas) >= 4  # >= 2 Hz over 2 s
                clocks = [d["state"]["t"] for d in deltas]
                assert clocks == sorted(clocks) and clocks[-1] > first["state"]["t"]


def test_non_loopback_address_needs_a_token() -> None:
    with pytest.raises(WebError, match="--web-token"):
        check_bind("0.0.0.0", None)
    check_bind("0.0.0.0", "s3cret")
    check_bind("127.0.0.1", None)
    check_bind("::1", None)
    assert parse_bind("8080") == ("127.0.0.1", 8080)
    assert parse_bind("0.0.0.0:81") == ("0.0.0.0", 81)
    with pytest.raises(WebError, match="PORT"):
        parse_bind("localhost:http")


async def test_requests_without_the_token_get_401() -> None:
    async with DashboardServer(_model(), port=0, token="s3cret") as srv:
        base = f"http://127.0.0.1:{srv.port}"
        # unsafe=True: keep cookies from an IP-address host, as a browser does
        async with aiohttp.ClientSession(cookie_jar=aiohttp.CookieJar(unsafe=True)) as s:
            for path in ("/", "/static/dashboard.js", "/ws", "/?token=wrong"):
                async with s.get(base + path) as r:
                    assert r.status == 401, path
            async with s.get(base + "/?token=s3cret") as r:
                assert r.status == 200
            # the cookie set by the authorised page load lets its assets and socket through
            async with s.get(base + "/static/dashboard.js") as r:
                assert r.status == 200
            async with s.ws_connect(base + "/ws") as ws:
                assert json.loads((await ws.receive(timeout=5)).data)["type"] == "full"


async def test_port_in_use_is_a_one_line_web_error() -> None:
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        with pytest.raises(WebError, match=f"127.0.0.1:{port}: the port is in use") as err:
            async with DashboardServer(_model(), port=port):
                pass
        assert "\n" not in str(err.value)


async def _raw_ws(port: int) -> tuple[asyncio.StreamReader, asyncio.StreamWriter]:
    """A hand-made WebSocket handshake, so the client can send frames no library would."""
    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    key = base64.b64encode(os.urandom(16)).decode()
    writer.write(
        (
            f"GET /ws HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
            f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n"
        ).encode()
    )
    head = await reader.readuntil(b"\r\n\r\n")
    assert head.startswith(b"HTTP/1.1 101")
    return reader, writer


async def _closed(reader: asyncio.StreamReader) -> bool:
    """True once the server closed the connection (reads until EOF)."""
    async with asyncio.timeout(10):
        while await reader.read(65536):
            pass
    return True


async def test_malformed_frames_close_that_client_only() -> None:
    async with DashboardServer(_model(), port=0) as srv, _fed(srv), aiohttp.ClientSession() as s:
        url = f"http://127.0.0.1:{srv.port}/ws"
        async with s.ws_connect(url) as good:
            assert json.loads((await good.receive(timeout=5)).data)["type"] == "full"
            # not JSON, a JSON non-object, an unknown control (no replay here), binary
            for bad in ("{nope", "[1, 2]", '{"type": "seek", "t": 5}'):
                async with s.ws_connect(url) as ws:
                    await ws.receive(timeout=5)
                    await ws.send_str(bad)
                    while (await ws.receive(timeout=5)).type is not aiohttp.WSMsgType.CLOSE:
                        pass
                    assert ws.close_code == 1007, bad
            async with s.ws_connect(url) as ws:
                await ws.receive(timeout=5)
                await ws.send_bytes(b"\x00\x01")
                while (await ws.receive(timeout=5)).type is not aiohttp.WSMsgType.CLOSE:
                    pass
                assert ws.close_code == 1003
            # a frame that breaks the protocol itself: unmasked, reserved bits set
            reader, writer = await _raw_ws(srv.port)
            writer.write(b"\xf1\x05hello")
            await writer.drain()
            assert await _closed(reader)
            writer.close()
            # the well-behaved client is still served
            t_before = None
            for _ in range(6):
                msg = json.loads((await good.receive(timeout=5)).data)
                t_before = t_before if t_before is not None else msg["state"]["t"]
            assert msg["type"] == "delta" and msg["state"]["t"] > t_before


async def test_with_no_new_period_ticks_still_come_at_2_hz() -> None:
    model = _model()
    model.apply(_frame(7.0))
    loop = asyncio.get_running_loop()
    got = []
    async with (
        DashboardServer(model, port=0) as srv,
        aiohttp.ClientSession() as s,
        s.ws_connect(f"http://127.0.0.1:{srv.port}/ws") as ws,
    ):
        assert json.loads((await ws.receive(timeout=5)).data)["type"] == "full"
        t0 = loop.time()
        while loop.time() - t0 < 2.0:
            got.append(json.loads((await ws.receive(timeout=5)).data))
    assert len(got) >= 4
    assert {m["type"] for m in got[1:]} == {"tick"} and got[-1]["t"] == 7.0
