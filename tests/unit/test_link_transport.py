"""link.transport + link.connection over real loopback sockets (no mock needed)."""

from __future__ import annotations

import asyncio
import os
import socket
from typing import Any

import pytest

from link.codec import CodecStats, Decoder, Encoder, dialect
from link.connection import MavConnection
from link.errors import ConnectionStringError
from link.transport import SerialSpec, TcpSpec, UdpInSpec, UdpOutSpec, parse_connection


@pytest.mark.parametrize(
    ("text", "spec"),
    [
        ("tcp:127.0.0.1:5760", TcpSpec("127.0.0.1", 5760)),
        ("udpin:0.0.0.0:14550", UdpInSpec("0.0.0.0", 14550)),
        ("udpin::14550", UdpInSpec("0.0.0.0", 14550)),
        ("udpout:10.0.0.2:14550", UdpOutSpec("10.0.0.2", 14550)),
        ("/dev/ttyUSB0,57600", SerialSpec("/dev/ttyUSB0", 57600)),
        ("serial:/dev/ttyACM0:115200", SerialSpec("/dev/ttyACM0", 115200)),
    ],
)
def test_pymavlink_connection_strings_parse(text: str, spec: object) -> None:
    assert parse_connection(text) == spec


@pytest.mark.parametrize(
    "text", ["tcp:localhost", "udpin:0.0.0.0:99999", "ws://x", "/dev/tty,fast"]
)
def test_bad_connection_strings_name_the_problem(text: str) -> None:
    with pytest.raises(ConnectionStringError, match="bad connection string"):
        parse_connection(text)


def hb(enc: Encoder, mode: int) -> bytes:
    return enc.encode(
        enc.mav.heartbeat_encode(
            dialect.MAV_TYPE_FIXED_WING, dialect.MAV_AUTOPILOT_ARDUPILOTMEGA, 1, mode, 4
        )
    )


class Flag:
    """Set by receive callbacks; awaited by the test (no polling)."""

    def __init__(self, cond: Any) -> None:
        self.cond = cond
        self.event = asyncio.Event()

    def recorder(self, into: list[int], field: Any) -> Any:
        """A message sink that appends `field(msg)` to `into`, then re-checks the condition."""

        def sink(msg: Any) -> None:
            into.append(field(msg))
            self.poke()

        return sink

    def poke(self) -> None:
        if self.cond():
            self.event.set()

    async def wait(self, timeout_s: float = 5.0) -> None:
        self.poke()
        async with asyncio.timeout(timeout_s):
            await self.event.wait()


async def test_udpin_demultiplexes_vehicles_by_system_id_and_replies_to_the_right_one() -> None:
    conn = MavConnection("udpin:127.0.0.1:0", heartbeat_period_s=0)
    got: dict[int, list[int]] = {1: [], 2: []}
    async with conn:
        port = conn.transport.port  # type: ignore[attr-defined]
        flag = Flag(lambda: got[1] and got[2])
        conn.attach(1, flag.recorder(got[1], lambda m: m.custom_mode))
        conn.attach(2, flag.recorder(got[2], lambda m: m.custom_mode))
        socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(3)]
        try:
            for s in socks:
                s.bind(("127.0.0.1", 0))
                s.setblocking(False)
            encs = [Encoder(1, 1), Encoder(2, 1), Encoder(9, 1)]
            for s, e, mode in zip(socks, encs, (11, 12, 13), strict=True):
                s.sendto(hb(e, mode), ("127.0.0.1", port))
            await flag.wait()
            await asyncio.sleep(0.05)  # let the third (unrouted) datagram arrive too
            assert got == {1: [11], 2: [12]} and conn.unrouted == 1
            assert conn.seen_system_ids == {1, 2, 9}
            # A command for vehicle 2 reaches only vehicle 2's socket.
            conn.send(conn.mav.command_long_encode(2, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0), 2)
            await asyncio.sleep(0.1)
            received = []
            for s in socks:
                try:
                    received.append(s.recv(4096))
                except BlockingIOError:
                    received.append(b"")
            assert received[0] == b"" and received[2] == b""
            (cmd,) = Decoder(CodecStats()).decode(received[1])
            assert cmd.get_type() == "COMMAND_LONG" and cmd.target_system == 2
        finally:
            for s in socks:
                s.close()


async def test_tcp_client_reconnects_after_the_server_drops_it_and_garbage_is_only_counted() -> (
    None
):
    veh = Encoder(1, 1)
    accepted = 0

    async def serve(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        nonlocal accepted
        accepted += 1
        bad_crc = bytearray(hb(veh, 99))
        bad_crc[-1] ^= 0xFF
        writer.write(b"\x00\x01noise" * 20 + bytes(bad_crc) + hb(veh, 10 + accepted))
        await writer.drain()
        if accepted == 1:
            writer.close()  # drop the first connection
            return
        await reader.read()  # keep the second one open until the client leaves
        writer.close()

    server = await asyncio.start_server(serve, "127.0.0.1", 0)
    port = server.sockets[0].getsockname()[1]
    modes: list[int] = []
    try:
        conn = MavConnection(f"tcp:127.0.0.1:{port}", heartbeat_period_s=0.05)
        async with conn:
            flag = Flag(lambda: len(modes) >= 2)
            conn.attach(1, flag.recorder(modes, lambda m: m.custom_mode))
            await flag.wait()
            assert modes[:2] == [11, 12]
            assert conn.transport.stats.connects >= 2
            assert conn.stats.bad_crc >= 2 and conn.stats.bad_prefix >= 2
    finally:
        server.close()
        await server.wait_closed()


async def test_udpout_sends_gcs_heartbeats_and_hears_replies() -> None:
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.setblocking(False)
    port = rx.getsockname()[1]
    loop = asyncio.get_running_loop()
    heard: list[int] = []
    try:
        conn = MavConnection(f"udpout:127.0.0.1:{port}", heartbeat_period_s=0.05)
        async with conn:
            flag = Flag(lambda: heard == [5])
            conn.attach(5, flag.recorder(heard, lambda m: m.get_srcSystem()))
            data, addr = await asyncio.wait_for(loop.sock_recvfrom(rx, 4096), 5.0)
            (gcs_hb,) = Decoder(CodecStats()).decode(data)
            assert gcs_hb.get_type() == "HEARTBEAT" and gcs_hb.type == dialect.MAV_TYPE_GCS
            rx.sendto(hb(Encoder(5, 1), 15), addr)
            await flag.wait()
    finally:
        rx.close()


async def test_serial_device_baud_reads_and_writes_through_a_pty() -> None:
    master, slave = os.openpty()
    path = os.ttyname(slave)
    loop = asyncio.get_running_loop()
    heard: list[int] = []
    flag = Flag(lambda: heard == [15])
    try:
        conn = MavConnection(f"{path},57600", heartbeat_period_s=0.05)
        async with conn:
            conn.attach(3, flag.recorder(heard, lambda m: m.custom_mode))
            # pyserial flushes input when it opens the port: write after it has.
            await asyncio.wait_for(conn.transport.connected.wait(), 5.0)  # type: ignore[attr-defined]
            os.write(master, hb(Encoder(3, 1), 15))
            await flag.wait()
            # Our GCS heartbeat came out of the serial port.
            got = await asyncio.wait_for(loop.run_in_executor(None, os.read, master, 4096), 5.0)
            msgs = Decoder(CodecStats()).decode(got)
            assert msgs and msgs[0].get_type() == "HEARTBEAT" and msgs[0].get_srcSystem() == 255
    finally:
        os.close(master)
        os.close(slave)
