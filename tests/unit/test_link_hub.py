"""link.hub: connections shared by system id, clean failure when an endpoint cannot open."""

from __future__ import annotations

import asyncio
import socket

import pytest

from link.codec import Encoder, dialect
from link.config import GcsConfig
from link.errors import LinkError, TransportError
from link.geo import GeoFrame, Origin
from link.hub import LinkHub
from link.vehicle import EventKind

FRAME = GeoFrame(Origin(39.9, 32.8, 900.0))


async def test_vehicles_on_one_connection_string_share_one_connection() -> None:
    async with LinkHub(GcsConfig(), FRAME) as hub:
        a = await hub.add_vehicle(1, "udpin:127.0.0.1:0")
        b = await hub.add_vehicle(2, "udpin:127.0.0.1:0")
        assert len(hub.connections) == 1 and a.connection is b.connection
        with pytest.raises(LinkError, match="already added"):
            await hub.add_vehicle(1, "udpin:127.0.0.1:0")
        with pytest.raises(LinkError, match="share one signing key"):
            await hub.add_vehicle(3, "udpin:127.0.0.1:0", signing_key_hex="ab" * 32)


async def test_a_port_in_use_is_a_transport_error_and_nothing_is_left_running() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as busy:
        busy.bind(("127.0.0.1", 0))
        port = busy.getsockname()[1]
        before = len(asyncio.all_tasks())
        hub = LinkHub(GcsConfig(), FRAME)
        await hub.add_vehicle(1, f"udpin:127.0.0.1:{port}")
        with pytest.raises(TransportError, match="cannot listen"):
            async with hub:
                pass
        await asyncio.sleep(0)
        assert len(asyncio.all_tasks()) == before


async def test_first_heartbeat_and_loss_arrive_on_the_event_queue() -> None:
    async with LinkHub(GcsConfig(heartbeat_timeout_s=0.3), FRAME) as hub:
        v = await hub.add_vehicle(4, "udpin:127.0.0.1:0")
        port = v.connection.transport.port
        enc = Encoder(4, 1)
        hb = enc.encode(
            enc.mav.heartbeat_encode(
                dialect.MAV_TYPE_FIXED_WING, dialect.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 4
            )
        )
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.sendto(hb, ("127.0.0.1", port))
            async with asyncio.timeout(5.0):
                first = await hub.events.get()
                lost = await hub.events.get()
    assert (first.kind, lost.kind) == (EventKind.FIRST_HEARTBEAT, EventKind.LOST)
    assert first.system_id == lost.system_id == 4
    assert lost.silence_s >= 0.3
