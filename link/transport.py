"""asyncio byte transports from pymavlink-style connection strings.

| string              | what it does                                                      |
|---------------------|-------------------------------------------------------------------|
| `tcp:HOST:PORT`     | TCP client; reconnects with exponential backoff when dropped      |
| `udpin:HOST:PORT`   | binds and listens; any number of peers (vehicles) may send to it  |
| `udpout:HOST:PORT`  | sends to one remote address, receives its replies                 |
| `DEVICE,BAUD`       | serial port via pyserial-asyncio (also `serial:DEVICE:BAUD`)      |

A transport moves bytes only; it knows nothing of MAVLink. It delivers
`(peer, data)` to the `on_bytes` callback given at construction, where `peer`
identifies the byte stream (a UDP source address, or one TCP/serial connection
— a reconnect is a new peer, so a fresh parser is used). `send(data, peer)`
never blocks: bytes go into the OS buffer or are dropped and counted when the
link is down (a real radio link loses packets too; the command layer retries).
`send(data)` without a peer goes to every peer currently known.

Transports are async context managers: entering binds/starts the connect loop,
leaving closes sockets and cancels and awaits their tasks.
"""

from __future__ import annotations

import asyncio
import logging
import re
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from types import TracebackType
from typing import Any, Protocol, Self

from link.errors import ConnectionStringError, TransportError
from link.tasks import TaskScope

log = logging.getLogger(__name__)

Peer = tuple[Any, ...]
"""Identifies one byte stream: ("udp", host, port), ("tcp", host, port, n), ("serial", dev, n)."""

OnBytes = Callable[[Peer, bytes], None]
OnPeerGone = Callable[[Peer], None]


@dataclass(frozen=True)
class TcpSpec:
    host: str
    port: int


@dataclass(frozen=True)
class UdpInSpec:
    host: str
    port: int


@dataclass(frozen=True)
class UdpOutSpec:
    host: str
    port: int


@dataclass(frozen=True)
class SerialSpec:
    device: str
    baud: int


EndpointSpec = TcpSpec | UdpInSpec | UdpOutSpec | SerialSpec

_HOST_PORT = re.compile(r"^(?P<host>[^:]*):(?P<port>\d+)$")


def _host_port(conn: str, rest: str) -> tuple[str, int]:
    m = _HOST_PORT.match(rest)
    if m is None:
        raise ConnectionStringError(conn, "expected HOST:PORT after the scheme")
    port = int(m["port"])
    if not 0 <= port < 65536:
        raise ConnectionStringError(conn, f"port {port} out of range 0-65535")
    return m["host"] or "0.0.0.0", port


def parse_connection(conn: str) -> EndpointSpec:
    """Parse a connection string; `ConnectionStringError` if it is not a supported form."""
    text = conn.strip()
    scheme, sep, rest = text.partition(":")
    if sep and scheme in ("tcp", "udpin", "udpout", "udp"):
        host, port = _host_port(conn, rest)
        if port == 0 and scheme not in ("udpin", "udp"):
            raise ConnectionStringError(conn, "port 0 (any free port) only makes sense for udpin")
        if scheme == "tcp":
            if host == "0.0.0.0":
                raise ConnectionStringError(conn, "tcp needs a host to connect to")
            return TcpSpec(host, port)
        if scheme in ("udpin", "udp"):
            return UdpInSpec(host, port)
        return UdpOutSpec(host, port)
    if sep and scheme == "serial":
        dev, _, baud = rest.rpartition(":")
        return _serial(conn, dev, baud)
    if "," in text:
        dev, _, baud = text.rpartition(",")
        return _serial(conn, dev, baud)
    raise ConnectionStringError(
        conn, "use tcp:HOST:PORT, udpin:HOST:PORT, udpout:HOST:PORT or DEVICE,BAUD"
    )


def _serial(conn: str, dev: str, baud: str) -> SerialSpec:
    if not dev or not baud.isdigit() or int(baud) <= 0:
        raise ConnectionStringError(conn, "serial form is DEVICE,BAUD with a positive baud rate")
    return SerialSpec(dev, int(baud))


@dataclass
class TransportStats:
    """Byte-level counters of one transport."""

    bytes_in: int = 0
    bytes_out: int = 0
    sends_dropped: int = 0
    """send() calls dropped because the link was down or its buffer full."""
    connects: int = 0
    """Successful (re)connections (stream transports)."""


class Transport(Protocol):
    """What the MAVLink connection needs from a transport."""

    stats: TransportStats

    async def __aenter__(self) -> Self: ...

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None: ...

    def send(self, data: bytes, peer: Peer | None = None) -> None: ...

    def peers(self) -> list[Peer]: ...


class _Datagram(asyncio.DatagramProtocol):
    def __init__(self, owner: _UdpBase) -> None:
        self._owner = owner

    def datagram_received(self, data: bytes, addr: tuple[Any, ...]) -> None:
        self._owner._received(data, addr)

    def error_received(self, exc: Exception) -> None:
        # ICMP port unreachable etc.: the peer may come back; never fatal.
        log.debug("udp error on %s: %s", self._owner.name, exc)


class _UdpBase:
    def __init__(self, host: str, port: int, on_bytes: OnBytes) -> None:
        self.host, self.port = host, port
        self.name = f"{type(self).__name__}({host}:{port})"
        self.stats = TransportStats()
        self._on_bytes = on_bytes
        self._udp: asyncio.DatagramTransport | None = None
        self._peers: dict[Peer, tuple[str, int]] = {}

    def _received(self, data: bytes, addr: tuple[Any, ...]) -> None:
        peer: Peer = ("udp", addr[0], addr[1])
        self._peers.setdefault(peer, (addr[0], addr[1]))
        self.stats.bytes_in += len(data)
        try:
            self._on_bytes(peer, data)
        except Exception:  # a consumer bug must not kill the socket
            log.exception("%s: on_bytes handler failed", self.name)

    def peers(self) -> list[Peer]:
        return list(self._peers)

    def send(self, data: bytes, peer: Peer | None = None) -> None:
        if self._udp is None or self._udp.is_closing():
            self.stats.sends_dropped += 1
            return
        targets = [self._peers[peer]] if peer is not None and peer in self._peers else []
        if peer is None:
            targets = list(self._peers.values())
        if not targets:
            self.stats.sends_dropped += 1
            return
        for addr in targets:
            self._udp.sendto(data, addr)
            self.stats.bytes_out += len(data)

    async def __aexit__(self, *exc: object) -> None:
        if self._udp is not None:
            self._udp.close()
            self._udp = None


class UdpInTransport(_UdpBase):
    """Listens on HOST:PORT; every source address that sends to it is a peer."""

    async def __aenter__(self) -> Self:
        loop = asyncio.get_running_loop()
        try:
            udp, _ = await loop.create_datagram_endpoint(
                lambda: _Datagram(self), local_addr=(self.host, self.port)
            )
        except OSError as exc:
            raise TransportError(f"cannot listen on udp {self.host}:{self.port}: {exc}") from exc
        self._udp = udp
        self.port = int(udp.get_extra_info("sockname")[1])
        return self


class UdpOutTransport(_UdpBase):
    """Sends to HOST:PORT from an ephemeral local port; replies come back to it."""

    async def __aenter__(self) -> Self:
        loop = asyncio.get_running_loop()
        try:
            udp, _ = await loop.create_datagram_endpoint(
                lambda: _Datagram(self), remote_addr=(self.host, self.port)
            )
        except OSError as exc:
            raise TransportError(f"cannot open udp to {self.host}:{self.port}: {exc}") from exc
        self._udp = udp
        remote = ("udp", self.host, self.port)
        self._peers[remote] = (self.host, self.port)
        return self

    def _received(self, data: bytes, addr: tuple[Any, ...]) -> None:
        # Connected socket: everything is from the one remote, whatever address form.
        self.stats.bytes_in += len(data)
        try:
            self._on_bytes(("udp", self.host, self.port), data)
        except Exception:
            log.exception("%s: on_bytes handler failed", self.name)

    def send(self, data: bytes, peer: Peer | None = None) -> None:
        if self._udp is None or self._udp.is_closing():
            self.stats.sends_dropped += 1
            return
        self._udp.sendto(data)
        self.stats.bytes_out += len(data)


StreamOpener = Callable[[], Awaitable[tuple[asyncio.StreamReader, asyncio.StreamWriter]]]

_MAX_WRITE_BUFFER = 1 << 20
"""Bytes queued in a stream's write buffer beyond which send() drops (a stalled peer)."""


class StreamTransport:
    """A byte stream (TCP client, serial port) that reconnects with exponential backoff."""

    def __init__(
        self,
        name: str,
        opener: StreamOpener,
        on_bytes: OnBytes,
        *,
        on_peer_gone: OnPeerGone | None = None,
        backoff_min_s: float = 0.1,
        backoff_max_s: float = 5.0,
        peer_tag: tuple[Any, ...] = (),
    ) -> None:
        self.name = name
        self.stats = TransportStats()
        self._opener = opener
        self._on_bytes = on_bytes
        self._on_peer_gone = on_peer_gone
        self._backoff = (backoff_min_s, backoff_max_s)
        self._tag = peer_tag
        self._writer: asyncio.StreamWriter | None = None
        self._peer: Peer | None = None
        self._scope = TaskScope()
        self.connected = asyncio.Event()
        """Set while a connection is up."""
        self.last_error: str | None = None
        """Why the latest connection attempt failed (None once connected)."""

    async def __aenter__(self) -> Self:
        await self._scope.__aenter__()
        self._scope.start(self._run(), name=f"{self.name}-connect")
        return self

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        await self._scope.__aexit__(exc_type, exc, tb)
        self._close_writer()

    def peers(self) -> list[Peer]:
        return [] if self._peer is None else [self._peer]

    def send(self, data: bytes, peer: Peer | None = None) -> None:
        w = self._writer
        if w is None or w.is_closing():
            self.stats.sends_dropped += 1
            return
        if w.transport.get_write_buffer_size() > _MAX_WRITE_BUFFER:
            self.stats.sends_dropped += 1
            return
        w.write(data)
        self.stats.bytes_out += len(data)

    def _close_writer(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    async def _run(self) -> None:
        delay = self._backoff[0]
        generation = 0
        while True:
            try:
                reader, writer = await self._opener()
            except (TimeoutError, OSError) as exc:
                self.last_error = str(exc) or type(exc).__name__
                log.debug("%s: connect failed (%s); retrying in %.1f s", self.name, exc, delay)
                await asyncio.sleep(delay)
                delay = min(delay * 2.0, self._backoff[1])
                continue
            generation += 1
            delay = self._backoff[0]
            self.last_error = None
            self.stats.connects += 1
            peer: Peer = (*self._tag, generation)
            self._writer, self._peer = writer, peer
            self.connected.set()
            log.info("%s: connected (connection %d)", self.name, generation)
            try:
                while True:
                    data = await reader.read(65536)
                    if not data:
                        break
                    self.stats.bytes_in += len(data)
                    try:
                        self._on_bytes(peer, data)
                    except Exception:
                        log.exception("%s: on_bytes handler failed", self.name)
            except OSError as exc:
                log.info("%s: connection lost: %s", self.name, exc)
            finally:
                self.connected.clear()
                self._peer = None
                self._close_writer()
                if self._on_peer_gone is not None:
                    self._on_peer_gone(peer)
            log.info("%s: disconnected; reconnecting in %.1f s", self.name, delay)
            await asyncio.sleep(delay)


def open_transport(
    conn: str | EndpointSpec,
    on_bytes: OnBytes,
    *,
    on_peer_gone: OnPeerGone | None = None,
    backoff_min_s: float = 0.1,
    backoff_max_s: float = 5.0,
) -> Transport:
    """Build the transport for a connection string (enter it with `async with`)."""
    spec = parse_connection(conn) if isinstance(conn, str) else conn
    if isinstance(spec, TcpSpec):
        host, port = spec.host, spec.port

        async def open_tcp() -> tuple[asyncio.StreamReader, asyncio.StreamWriter]:
            async with asyncio.timeout(5.0):
                return await asyncio.open_connection(host, port)

        return StreamTransport(
            f"tcp:{host}:{port}",
            open_tcp,
            on_bytes,
            on_peer_gone=on_peer_gone,
            backoff_min_s=backoff_min_s,
            backoff_max_s=backoff_max_s,
            peer_tag=("tcp", host, port),
        )
    if isinstance(spec, UdpInSpec):
        return UdpInTransport(spec.host, spec.port, on_bytes)
    if isinstance(spec, UdpOutSpec):
        return UdpOutTransport(spec.host, spec.port, on_bytes)
    device, baud = spec.device, spec.baud

    async def open_serial() -> tuple[asyncio.StreamReader, asyncio.StreamWriter]:
        import serial_asyncio  # lazy: only serial users need pyserial

        try:
            reader, writer = await serial_asyncio.open_serial_connection(url=device, baudrate=baud)
        except Exception as exc:  # serial.SerialException is not an OSError subclass
            raise OSError(str(exc)) from exc
        return reader, writer

    return StreamTransport(
        f"serial:{device}@{baud}",
        open_serial,
        on_bytes,
        on_peer_gone=on_peer_gone,
        backoff_min_s=max(backoff_min_s, 0.5),
        backoff_max_s=backoff_max_s,
        peer_tag=("serial", device),
    )
