"""`LinkHub`: every connection and vehicle of a fleet, one event queue, one watchdog.

This is the object the GCS service (`link.service`) builds on:

    frame = GeoFrame(origin)
    async with LinkHub(gcs=fleet.gcs, frame=frame) as hub:
        for vc in fleet.vehicles:
            hub.add_vehicle(vc.mav_system_id, vc.connection,
                            signing_key_hex=fleet.signing_key_for(vc))
        v = hub.vehicle(1)                    # link.vehicle.Vehicle
        await v.wait_heartbeat(timeout_s=30)
        event = await hub.events.get()        # VehicleEvent: lost / rejoined / mode_changed

Vehicles that share a connection string share one `MavConnection` (so three
vehicles sending to one `udpin` port are demultiplexed by system id). The
watchdog checks every vehicle's heartbeat silence (in vehicle-clock seconds,
see `link.vehicle`) often enough to resolve a tenth of the timeout even at a
high simulator speedup, and puts LOST events on `events`; REJOINED,
FIRST_HEARTBEAT and MODE_CHANGED events are put there as they happen.
`add_vehicle` may be called while the hub runs (a vehicle added late), from
the task that entered the hub (its connection's tasks live in the hub's scope).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from collections.abc import Callable
from types import TracebackType
from typing import Self

from link.codec import SigningConfig, signing_key_from_hex
from link.config import GcsConfig
from link.connection import MavConnection
from link.errors import LinkError
from link.geo import GeoFrame
from link.tasks import TaskScope
from link.vehicle import Vehicle, VehicleEvent

log = logging.getLogger(__name__)


class LinkHub:
    """Owns the fleet's MAVLink connections and vehicles for one mission."""

    def __init__(
        self,
        gcs: GcsConfig,
        frame: GeoFrame,
        *,
        clock: Callable[[], float] = time.monotonic,
        heartbeat_period_s: float = 1.0,
    ) -> None:
        self.gcs = gcs
        self.frame = frame
        self.events: asyncio.Queue[VehicleEvent] = asyncio.Queue()
        """Every vehicle event, in order."""
        self.connections: dict[str, MavConnection] = {}
        self.vehicles: dict[int, Vehicle] = {}
        self._clock = clock
        self._heartbeat_period_s = heartbeat_period_s
        self._stack = contextlib.AsyncExitStack()
        self._scope = TaskScope()
        self._running = False

    async def __aenter__(self) -> Self:
        await self._stack.__aenter__()
        try:
            await self._stack.enter_async_context(self._scope)
            self._scope.start(self._watchdog(), name="link-watchdog")
            for conn in self.connections.values():
                await self._stack.enter_async_context(conn)
        except BaseException as exc:
            await self._stack.__aexit__(type(exc), exc, exc.__traceback__)
            raise
        self._running = True
        return self

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self._running = False
        await self._stack.__aexit__(exc_type, exc, tb)

    def vehicle(self, system_id: int) -> Vehicle:
        """The vehicle with this MAVLink system id (`KeyError` if not added)."""
        return self.vehicles[system_id]

    async def add_vehicle(
        self,
        system_id: int,
        connection: str,
        *,
        signing_key_hex: str | None = None,
        heartbeat_timeout_s: float | None = None,
    ) -> Vehicle:
        """Register a vehicle; opens its connection if it is the first on that string."""
        if system_id in self.vehicles:
            raise LinkError(f"vehicle with system id {system_id} already added")
        conn = self.connections.get(connection)
        signing = (
            None
            if signing_key_hex is None
            else SigningConfig(signing_key_from_hex(signing_key_hex), self.gcs.allow_unsigned)
        )
        if conn is None:
            conn = MavConnection(
                connection,
                system_id=self.gcs.system_id,
                component_id=self.gcs.component_id,
                signing=signing,
                heartbeat_period_s=self._heartbeat_period_s,
            )
            self.connections[connection] = conn
            if self._running:
                await self._stack.enter_async_context(conn)
        elif (conn.signing is None) != (signing is None) or (
            signing is not None and conn.signing is not None and conn.signing.key != signing.key
        ):
            raise LinkError(f"vehicles on {connection} must share one signing key")
        v = Vehicle(
            system_id,
            conn,
            self.frame,
            heartbeat_timeout_s=heartbeat_timeout_s or self.gcs.heartbeat_timeout_s,
            command_timeout_s=self.gcs.command_timeout_s,
            command_retries=self.gcs.command_retries,
            on_event=self.events.put_nowait,
            clock=self._clock,
        )
        conn.add_clock_rate(lambda: v.clock_rate)
        self.vehicles[system_id] = v
        return v

    async def _watchdog(self) -> None:
        while True:
            rate = max((v.clock_rate for v in self.vehicles.values()), default=1.0)
            timeout = min(
                (v.heartbeat_timeout_s for v in self.vehicles.values()),
                default=self.gcs.heartbeat_timeout_s,
            )
            # Resolve a tenth of the timeout on the vehicle clock; 5-200 ms of host time.
            period = min(max(timeout / max(rate, 1e-3) / 10.0, 0.005), 0.2)
            for v in self.vehicles.values():
                try:
                    v.check_liveness()  # LOST events reach `events` via on_event
                except Exception:
                    log.exception("watchdog: vehicle %d", v.system_id)
            await asyncio.sleep(period)
