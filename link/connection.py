"""One MAVLink link: a transport, one decoder per peer, one encoder, routing by system id.

`MavConnection` is what several vehicles share when they sit behind one
endpoint (three vehicles sending to one `udpin` port, a telemetry radio
carrying a whole fleet). Incoming frames are parsed by the decoder of the peer
that sent them and delivered to the sink registered for the frame's *source
system id*; a reply to a vehicle goes back to the peer that vehicle was last
heard from. Frames from system ids nobody registered are counted in
`unrouted` (and their ids kept in `seen_system_ids`), never an error; the
latest HEARTBEAT and AUTOPILOT_VERSION of each such id are kept in `foreign`,
so a vehicle that answers under the wrong id can be named (`link.sysid`).

The connection also sends the GCS HEARTBEAT (MAV_TYPE_GCS) once a second to
every peer, as ground stations do: ArduPilot uses it for its GCS failsafe and,
over UDP, it is how a vehicle learns our address.

Usage:

    async with MavConnection("udpin:0.0.0.0:14550", system_id=255) as conn:
        conn.attach(1, vehicle.handle_message)
        conn.send(conn.mav.command_long_encode(...), system_id=1)
"""

from __future__ import annotations

import asyncio
import logging
import math
from collections.abc import Callable
from types import TracebackType
from typing import Any, Self

from link.codec import CodecStats, Decoder, Encoder, SigningConfig, dialect
from link.tasks import TaskScope
from link.transport import Peer, Transport, open_transport

log = logging.getLogger(__name__)

MessageSink = Callable[[Any], None]

MIN_HEARTBEAT_INTERVAL_S = 0.02
"""Shortest host interval between GCS heartbeats (50 Hz), whatever the vehicles' speedup."""
_FOREIGN_KEPT = frozenset({"HEARTBEAT", "AUTOPILOT_VERSION"})


class MavConnection:
    """A MAVLink endpoint shared by the vehicles behind one connection string."""

    def __init__(
        self,
        connection: str,
        *,
        system_id: int = 255,
        component_id: int = 190,
        signing: SigningConfig | None = None,
        heartbeat_period_s: float = 1.0,
        backoff_max_s: float = 5.0,
    ) -> None:
        self.connection = connection
        self.stats = CodecStats()
        """Receive counters over all peers of this connection."""
        self.encoder = Encoder(system_id, component_id, signing)
        self.signing = signing
        self.unrouted = 0
        """Valid frames from system ids with no registered sink."""
        self.seen_system_ids: set[int] = set()
        """Every source system id heard on this connection."""
        self.foreign: dict[int, dict[str, Any]] = {}
        """System id -> message type -> latest HEARTBEAT / AUTOPILOT_VERSION, for ids
        with no registered sink."""
        self._foreign_waiters: list[tuple[int, str, asyncio.Future[Any]]] = []
        self._decoders: dict[Peer, Decoder] = {}
        self._sinks: dict[int, MessageSink] = {}
        self._route: dict[int, Peer] = {}
        self._heartbeat_period_s = heartbeat_period_s
        self._clock_rates: list[Callable[[], float]] = []
        self._scope = TaskScope()
        self.transport: Transport = open_transport(
            connection, self._on_bytes, on_peer_gone=self._on_peer_gone, backoff_max_s=backoff_max_s
        )

    @property
    def mav(self) -> Any:
        """The pymavlink MAVLink object, for its `*_encode` message builders."""
        return self.encoder.mav

    @property
    def system_id(self) -> int:
        return self.encoder.system_id

    async def __aenter__(self) -> Self:
        await self.transport.__aenter__()
        try:
            await self._scope.__aenter__()
            if self._heartbeat_period_s > 0:
                self._scope.start(self._heartbeats(), name=f"gcs-heartbeat {self.connection}")
        except BaseException:
            await self.transport.__aexit__(None, None, None)
            raise
        return self

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        try:
            await self._scope.__aexit__(exc_type, exc, tb)
        finally:
            await self.transport.__aexit__(exc_type, exc, tb)

    def attach(self, system_id: int, sink: MessageSink) -> None:
        """Deliver every valid frame from `system_id` to `sink` (runs on the loop: keep it fast)."""
        self._sinks[system_id] = sink

    def detach(self, system_id: int) -> None:
        self._sinks.pop(system_id, None)

    def send(self, msg: Any, system_id: int | None = None) -> None:
        """Encode `msg` and send it toward `system_id` (or to every peer). Never blocks."""
        data = self.encoder.encode(msg)
        peer = self._route.get(system_id) if system_id is not None else None
        if peer is not None and peer not in self._decoders:
            peer = None  # that stream is gone; fall back to whoever is connected
        self.transport.send(data, peer)

    def send_bytes(self, data: bytes) -> None:
        """Raw bytes to every peer (tests use it to inject garbage)."""
        self.transport.send(data)

    def _on_peer_gone(self, peer: Peer) -> None:
        self._decoders.pop(peer, None)

    def _on_bytes(self, peer: Peer, data: bytes) -> None:
        decoder = self._decoders.get(peer)
        if decoder is None:
            decoder = self._decoders[peer] = Decoder(self.stats, self.signing)
        for msg in decoder.decode(data):
            src = msg.get_srcSystem()
            self.seen_system_ids.add(src)
            self._route[src] = peer
            sink = self._sinks.get(src)
            if sink is None:
                self.unrouted += 1
                self._keep_foreign(src, msg)
                continue
            try:
                sink(msg)
            except Exception:  # contain a handler's failure to this one message
                log.exception("%s: sink for system %d failed on %s", self.connection, src, msg)

    def _keep_foreign(self, src: int, msg: Any) -> None:
        mtype = msg.get_type()
        if mtype not in _FOREIGN_KEPT or msg.get_srcComponent() != 1:
            return
        self.foreign.setdefault(src, {})[mtype] = msg
        for entry in tuple(self._foreign_waiters):
            sid, want, fut = entry
            if sid == src and want == mtype and not fut.done():
                fut.set_result(msg)

    async def request_foreign(
        self, system_id: int, msg_type: str, request: Any, timeout_s: float
    ) -> Any:
        """Send `request` to an unregistered system id; its next `msg_type` in reply.

        `msg_type` is HEARTBEAT or AUTOPILOT_VERSION. The reply is awaited from before
        the request goes out (STYLE 4). Raises `TimeoutError` after `timeout_s` host s.
        """
        fut: asyncio.Future[Any] = asyncio.get_running_loop().create_future()
        entry = (system_id, msg_type, fut)
        self._foreign_waiters.append(entry)
        try:
            self.send(request, system_id)
            async with asyncio.timeout(timeout_s):
                return await fut
        finally:
            self._foreign_waiters.remove(entry)

    async def _heartbeats(self) -> None:
        loop = asyncio.get_running_loop()
        sent_s = -math.inf
        while True:
            # Short naps, so a clock rate measured meanwhile shortens the current wait too.
            interval = self.heartbeat_interval_s()
            if loop.time() >= sent_s + interval:
                sent_s = loop.time()
                self._send_heartbeat()
            await asyncio.sleep(min(interval, MIN_HEARTBEAT_INTERVAL_S * 2.5))

    def _send_heartbeat(self) -> None:
        try:
            hb = self.mav.heartbeat_encode(
                dialect.MAV_TYPE_GCS,
                dialect.MAV_AUTOPILOT_INVALID,
                0,
                0,
                dialect.MAV_STATE_ACTIVE,
            )
            self.send(hb)
        except Exception:
            log.exception("%s: GCS heartbeat failed", self.connection)

    def add_clock_rate(self, rate: Callable[[], float]) -> None:
        """A vehicle's clock rate (vehicle seconds per host second) for the heartbeat period."""
        self._clock_rates.append(rate)

    def heartbeat_interval_s(self) -> float:
        """Host seconds between GCS heartbeats: `heartbeat_period_s` on the vehicles' clock.

        An autopilot times GCS silence on its own clock (ArduPlane's FS_LONG_TIMEOUT),
        so a simulator at speedup N must hear us N times as often in host time; the
        fastest vehicle on this connection sets the pace, floored at
        MIN_HEARTBEAT_INTERVAL_S.
        """
        rate = max((r() for r in self._clock_rates), default=1.0)
        return max(self._heartbeat_period_s / max(rate, 1.0), MIN_HEARTBEAT_INTERVAL_S)
