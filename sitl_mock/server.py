"""Many mock vehicles in one asyncio process: one TCP port each, one simulated clock.

`MockServer` is an async context manager (STYLE 3). On entry it binds vehicle
i's TCP server at base_port + 10*i (as ArduPilot SITL's instances do) and its
optional UDP output, and starts the simulation task in a TaskGroup; on exit it
cancels and awaits everything and closes the sockets. `run()` returns when the
simulated duration has elapsed or `stop()` is called.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import logging
import random
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from planner.geometry.geodesy import LocalFrame, Origin
from sitl_mock.clock import SimClock
from sitl_mock.errors import MockError
from sitl_mock.faults import FaultPlan, LossModel
from sitl_mock.params import ParamTable
from sitl_mock.protocol import Channel, VehicleLink, make_parser
from sitl_mock.px4 import API_LOCAL_OFFSET, GCS_PORT, Px4Link, px4_params
from sitl_mock.telemetry import GeoState
from sitl_mock.trace import TraceWriter
from sitl_mock.vehicle import (
    ARDUPLANE_SITL_AIRFRAME,
    IDEAL_AIRFRAME,
    Fleet,
    MockVehicle,
    Spawn,
)

log = logging.getLogger("sitl_mock")

MAX_STEPS_PER_TICK = 200
"""Physics steps done back-to-back before the clock slips (the process is overloaded)."""
MIN_TICK_S = 0.002
"""Shortest real sleep between ticks, so sockets get served even when behind."""
MAX_WRITE_BUFFER = 1 << 20
"""A client that stops reading loses packets beyond this many queued bytes."""


class BindError(MockError):
    """A port could not be bound; the message names it."""


@dataclass(frozen=True)
class MockConfig:
    """Everything a mock process needs (the CLI builds it)."""

    spawns: tuple[Spawn, ...]
    origin: Origin
    base_port: int = 5760
    bind_host: str = "127.0.0.1"
    speedup: float = 1.0
    ideal_kinematics: bool = False
    physics_step_s: float = 0.05
    duration_s: float | None = None
    """Simulated seconds to run; None runs until stopped."""
    trace_path: Path | None = None
    trace_interval_s: float = 1.0
    faults: FaultPlan = field(default_factory=FaultPlan)
    signing_key: bytes | None = None
    udp_out: tuple[str, int] | None = None
    """ArduPilot: also stream to this address. PX4: where each GCS link sends until latched."""
    seed: int = 0
    autopilot: str = "ardupilot"
    """"ardupilot" (TCP, `VehicleLink`) or "px4" (UDP with PX4's ports, `Px4Link`)."""
    api_port: int | None = None
    """PX4 only: vehicle i's onboard link sends to api_port + i, listens on api_port + 40 + i."""


class _Sink:
    """A channel sink for one peer: loss, batching, latency and a slow-reader guard.

    Frames are collected and written once per tick (a syscall per frame would cost
    more than everything else the mock does); UDP peers get one datagram per frame.
    """

    def __init__(
        self,
        write: Any,
        buffered: Any,
        loss: LossModel,
        latency_s: float,
        counters: Counter[str],
        datagrams: bool = False,
    ) -> None:
        self._write = write
        self._buffered = buffered
        self._loss = loss
        self._latency_s = latency_s
        self._counters = counters
        self._datagrams = datagrams
        self._pending: list[bytes] = []
        self.queue: asyncio.Queue[tuple[float, list[bytes]]] | None = (
            asyncio.Queue() if latency_s > 0 else None
        )

    def send_bytes(self, data: bytes) -> None:
        if self._loss.drop():
            self._counters["tx_dropped_loss"] += 1
            return
        self._pending.append(data)

    def flush(self) -> None:
        if not self._pending:
            return
        frames, self._pending = self._pending, []
        if self.queue is not None:
            self.queue.put_nowait((time.monotonic() + self._latency_s, frames))
            return
        self._deliver(frames)

    def _deliver(self, frames: list[bytes]) -> None:
        if self._buffered() > MAX_WRITE_BUFFER:
            self._counters["tx_dropped_slow_client"] += len(frames)
            return
        if self._datagrams:
            for frame in frames:
                self._write(frame)
        else:
            self._write(b"".join(frames))

    async def drain_delayed(self) -> None:
        """Deliver latency-delayed packets in order, each at its due time."""
        assert self.queue is not None
        while True:
            due, frames = await self.queue.get()
            delay = due - time.monotonic()
            if delay > 0:
                await asyncio.sleep(delay)
            self._deliver(frames)


class MockServer:
    """The whole mock: fleet, endpoints, simulation loop, trace."""

    def __init__(self, config: MockConfig) -> None:
        self.config = config
        self.frame = LocalFrame(config.origin)
        self._rng = random.Random(config.seed)
        self._epoch_unix_s = time.time()
        # ArduPlane SITL's airframe (ground speed over airspeed, climb rates); the ideal
        # vehicle and the PX4 personality fly the demanded speed at TECS_CLMB_MAX.
        ideal = config.ideal_kinematics or config.autopilot == "px4"
        airframe = IDEAL_AIRFRAME if ideal else ARDUPLANE_SITL_AIRFRAME
        self.vehicles = [
            MockVehicle(i, s, self._params_for(i, s), airframe) for i, s in enumerate(config.spawns)
        ]
        self.fleet = Fleet(self.vehicles, config.ideal_kinematics, config.physics_step_s)
        self.links = [self._make_link(v) for v in self.vehicles]
        self._servers: list[asyncio.Server] = []
        self._udp: list[asyncio.DatagramTransport] = []
        self._clients: set[asyncio.StreamWriter] = set()
        self._udp_peers: list[tuple[VehicleLink, Any, _Sink]] = []
        self._aux_tasks: list[asyncio.Task[None]] = []
        self._stop = asyncio.Event()
        self._tg: asyncio.TaskGroup | None = None
        self._clock_start = 0.0
        self.real_elapsed_s = 0.0
        self._trace: TraceWriter | None = None
        self._update_geo()

    def _params_for(self, index: int, spawn: Spawn) -> ParamTable:
        table = ParamTable()
        table.set("MAV_SYSID", index + 1)
        table.set("ROLL_LIMIT_DEG", spawn.max_bank_deg)
        table.set("AIRSPEED_CRUISE", spawn.speed_mps)
        # Keep the cruise speed inside [AIRSPEED_MIN, AIRSPEED_MAX], as a real setup would.
        if spawn.speed_mps > table["AIRSPEED_MAX"]:
            table.set("AIRSPEED_MAX", spawn.speed_mps + 5.0)
        if spawn.speed_mps < table["AIRSPEED_MIN"]:
            table.set("AIRSPEED_MIN", max(spawn.speed_mps - 2.0, 1.0))
        table.set("SIM_SPEEDUP", self.config.speedup)
        return table

    def _make_link(self, v: MockVehicle) -> VehicleLink:
        cfg = self.config
        geo = GeoState(0.0, 0.0, 0.0, 0.0, cfg.origin.alt_m, unix_epoch_s=self._epoch_unix_s)
        link: VehicleLink
        if cfg.autopilot == "px4":
            table = px4_params(
                v.sysid, v.params["AIRSPEED_CRUISE"], v.params["ROLL_LIMIT_DEG"], cfg.speedup
            )
            link = Px4Link(v, self.frame, geo, cfg.faults, lambda: self.fleet.t_s, table)
            link.channels.append(Channel(v.sysid, 0, cfg.signing_key))
            if cfg.api_port is not None:
                link.channels.append(Channel(v.sysid, 1, cfg.signing_key))
            return link
        link = VehicleLink(v, self.frame, geo, cfg.faults, lambda: self.fleet.t_s)
        link.channels.append(Channel(v.sysid, 0, cfg.signing_key))
        if cfg.udp_out is not None:
            link.channels.append(Channel(v.sysid, 1, cfg.signing_key))
        return link

    def tcp_port(self, index: int) -> int:
        return self.config.base_port + 10 * index

    def px4_port(self, index: int) -> int:
        """UDP port of PX4 vehicle `index`'s GCS link (PX4 SITL: 18570 + instance)."""
        return self.config.base_port + index

    # -- lifecycle ----------------------------------------------------------------------
    async def __aenter__(self) -> MockServer:
        try:
            if self.config.autopilot == "px4":
                await self._open_px4_links()
            else:
                for i, link in enumerate(self.links):
                    server = await asyncio.start_server(
                        functools.partial(self._serve_tcp, link),
                        self.config.bind_host,
                        self.tcp_port(i),
                        reuse_address=True,
                    )
                    self._servers.append(server)
            if self.config.udp_out is not None and self.config.autopilot != "px4":
                for link in self.links:
                    await self._open_udp(link)
        except OSError as exc:
            await self._close_sockets()
            raise BindError(f"cannot bind a mock port ({exc.strerror or exc})") from exc
        if self.config.trace_path is not None:
            self._trace = TraceWriter(self.config.trace_path, self.config.trace_interval_s)
            self._trace.maybe_write(0.0, self.vehicles)
        self._tg = asyncio.TaskGroup()
        await self._tg.__aenter__()
        self._tg.create_task(self._simulate(), name="sitl_mock.simulate")
        for link, proto, sink in self._udp_peers:
            if sink.queue is not None:
                self._aux_tasks.append(
                    self._tg.create_task(
                        sink.drain_delayed(), name=f"sitl_mock.udp.tx.{link.sysid}"
                    )
                )
            proto.inbound = self._inbound_queue(self._tg, link, proto.channel, self._aux_tasks)
        return self

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self._stop.set()
        await self._close_sockets()
        for task in self._aux_tasks:  # the UDP latency queues run until cancelled
            task.cancel()
        if self._tg is not None:
            await self._tg.__aexit__(exc_type, exc, tb)
        if self._trace is not None:
            self._trace.close()

    async def _close_sockets(self) -> None:
        for server in self._servers:
            server.close()
        for writer in list(self._clients):
            writer.close()
        for server in self._servers:
            with contextlib.suppress(Exception):
                await asyncio.wait_for(server.wait_closed(), 1.0)
        self._servers.clear()
        for tr in self._udp:
            tr.close()
        self._udp.clear()

    def stop(self) -> None:
        self._stop.set()

    async def run(self) -> None:
        """Wait until the duration has elapsed or `stop()` was called."""
        await self._stop.wait()

    # -- simulation -----------------------------------------------------------------------
    def _update_geo(self) -> None:
        lat, lon = self.frame.to_geodetic(
            np.array([v.x_m for v in self.vehicles] + [v.home_x_m for v in self.vehicles]),
            np.array([v.y_m for v in self.vehicles] + [v.home_y_m for v in self.vehicles]),
        )
        n = len(self.vehicles)
        for i, link in enumerate(self.links):
            link.geo.lat_deg, link.geo.lon_deg = float(lat[i]), float(lon[i])
            link.geo.home_lat_deg, link.geo.home_lon_deg = float(lat[n + i]), float(lon[n + i])

    def _apply_kills(self) -> None:
        t = self.fleet.t_s
        for v in self.vehicles:
            if v.alive and self.config.faults.killed(v.uav_id, t):
                v.alive = False
                log.info("vehicle %d (uav %d) killed at t=%.2f", v.sysid, v.uav_id, t)

    async def _simulate(self) -> None:
        cfg = self.config
        clock = SimClock(cfg.speedup)
        self._clock = clock
        dt = cfg.physics_step_s
        fleet = self.fleet
        while not self._stop.is_set():
            due = clock.due_s()
            steps = 0
            while fleet.t_s + dt <= due + 1e-9 and steps < MAX_STEPS_PER_TICK:
                self._apply_kills()
                fleet.step()
                steps += 1
                for link in self.links:
                    link.check_safety()
                if self._trace is not None:
                    self._trace.maybe_write(fleet.t_s, self.vehicles)
                # Telemetry goes out at the step it is due, stamped with that step's time, so
                # a command handled before this tick precedes every message after its ACK.
                due_links = [link for link in self.links if link.due(fleet.t_s)]
                if due_links:
                    self._update_geo()
                    for link in due_links:
                        link.pump(fleet.t_s)
                if cfg.duration_s is not None and fleet.t_s >= cfg.duration_s - 1e-9:
                    break
            if steps >= MAX_STEPS_PER_TICK:
                clock.slip_to(fleet.t_s)
            for link in self.links:
                for ch in link.channels:
                    ch.flush()
            self.real_elapsed_s = clock.real_elapsed_s()
            if cfg.duration_s is not None and fleet.t_s >= cfg.duration_s - 1e-9:
                self._stop.set()
                break
            delay = clock.real_delay_s(fleet.t_s + dt)
            await asyncio.sleep(max(delay, MIN_TICK_S))

    def achieved_speedup(self) -> float:
        return self.fleet.t_s / self.real_elapsed_s if self.real_elapsed_s > 0 else 0.0

    def stats(self) -> dict[str, Any]:
        """Counters and the achieved speedup, for the exit report and the benchmark."""
        total: Counter[str] = Counter()
        for link in self.links:
            total.update(link.counters)
        return {
            "vehicles": len(self.vehicles),
            "sim_s": round(self.fleet.t_s, 3),
            "real_s": round(self.real_elapsed_s, 3),
            "speedup_requested": self.config.speedup,
            "speedup_achieved": round(self.achieved_speedup(), 3),
            "tx_packets": sum(ch.sent for link in self.links for ch in link.channels),
            "counters": dict(sorted(total.items())),
        }

    # -- endpoints ------------------------------------------------------------------------
    def _loss_model(self) -> LossModel:
        return LossModel(self.config.faults.loss, random.Random(self._rng.random()))

    async def _serve_tcp(
        self, link: VehicleLink, reader: asyncio.StreamReader, writer: asyncio.StreamWriter
    ) -> None:
        """One TCP client of one vehicle: its own parser; sees the vehicle's TCP channel."""
        channel = link.channels[0]
        transport = writer.transport
        sink = _Sink(
            writer.write,
            transport.get_write_buffer_size,
            self._loss_model(),
            self.config.faults.latency_s,
            link.counters,
        )
        parser = make_parser(link.sysid, self.config.signing_key)
        link.counters["tcp_connects"] += 1
        self._clients.add(writer)
        channel.sinks.append(sink)
        try:
            async with asyncio.TaskGroup() as tg:
                if sink.queue is not None:
                    tg.create_task(sink.drain_delayed(), name=f"sitl_mock.tx.{link.sysid}")
                inbound = self._inbound_queue(tg, link, channel)
                while True:
                    data = await reader.read(65536)
                    if not data:
                        break
                    parser = self._feed(link, channel, parser, data, inbound)
                raise _ClientGone
        except* (_ClientGone, ConnectionError):
            pass
        finally:
            if sink in channel.sinks:
                channel.sinks.remove(sink)
            self._clients.discard(writer)
            writer.close()
            with contextlib.suppress(Exception):
                await writer.wait_closed()

    def _inbound_queue(
        self,
        tg: asyncio.TaskGroup,
        link: VehicleLink,
        channel: Channel,
        tasks: list[asyncio.Task[None]] | None = None,
    ) -> asyncio.Queue[tuple[float, list[Any]]] | None:
        """With --latency, received messages wait in a queue until their due time."""
        latency = self.config.faults.latency_s
        if latency <= 0:
            return None
        queue: asyncio.Queue[tuple[float, list[Any]]] = asyncio.Queue()

        async def deliver() -> None:
            while True:
                due, msgs = await queue.get()
                delay = due - time.monotonic()
                if delay > 0:
                    await asyncio.sleep(delay)
                for msg in msgs:
                    link.receive(msg, channel)
                link.flush()

        task = tg.create_task(deliver(), name=f"sitl_mock.rx.{link.sysid}")
        if tasks is not None:
            tasks.append(task)
        return queue

    def _feed(
        self,
        link: VehicleLink,
        channel: Channel,
        parser: Any,
        data: bytes,
        inbound: asyncio.Queue[tuple[float, list[Any]]] | None,
    ) -> Any:
        """Parse bytes from a peer and dispatch them; returns the parser to use next."""
        link.counters["rx_bytes"] += len(data)
        try:
            msgs = parser.parse_buffer(data) or []
        except Exception:
            # robust_parsing turns almost everything into BAD_DATA; anything else resets.
            link.counters["parser_resets"] += 1
            return make_parser(link.sysid, self.config.signing_key)
        if inbound is not None:
            inbound.put_nowait((time.monotonic() + self.config.faults.latency_s, msgs))
        else:
            for msg in msgs:
                link.receive(msg, channel)
            link.flush()
        return parser

    async def _open_udp(self, link: VehicleLink) -> None:
        assert self.config.udp_out is not None
        loop = asyncio.get_running_loop()
        channel = link.channels[1]
        server = self

        class _Proto(asyncio.DatagramProtocol):
            def __init__(self) -> None:
                self.parser = make_parser(link.sysid, server.config.signing_key)
                self.inbound: asyncio.Queue[tuple[float, list[Any]]] | None = None
                self.channel = channel

            def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
                self.parser = server._feed(link, channel, self.parser, data, self.inbound)

            def error_received(self, exc: Exception) -> None:
                link.counters["udp_errors"] += 1

        # Unconnected socket: ICMP "port unreachable" while the GCS is not up yet must
        # not close the transport (SITL's --out keeps sending too).
        gcs = self.config.udp_out
        transport, proto = await loop.create_datagram_endpoint(
            _Proto, local_addr=(self.config.bind_host, 0)
        )
        self._udp.append(transport)
        sink = _Sink(
            lambda data: transport.sendto(data, gcs),
            lambda: 0,
            self._loss_model(),
            self.config.faults.latency_s,
            link.counters,
            datagrams=True,
        )
        channel.sinks.append(sink)
        self._udp_peers.append((link, proto, sink))

    async def _open_px4_links(self) -> None:
        """PX4 SITL's UDP layout: each link sends to a fixed address until a peer talks to it.

        Vehicle i's GCS link listens on base_port + i and sends to the --udp-out
        address (127.0.0.1:14550 by default); with --api-port P its onboard link
        listens on P + 40 + i and sends to P + i. A link answers only the first
        address:port that sends to it, for the life of the process, as PX4's
        mavlink module does; datagrams from others are still handled.
        """
        cfg = self.config
        gcs = cfg.udp_out or ("127.0.0.1", GCS_PORT)
        for i, link in enumerate(self.links):
            await self._open_latched_udp(link, link.channels[0], self.px4_port(i), gcs)
            if cfg.api_port is not None:
                await self._open_latched_udp(
                    link,
                    link.channels[1],
                    cfg.api_port + API_LOCAL_OFFSET + i,
                    ("127.0.0.1", cfg.api_port + i),
                )

    async def _open_latched_udp(
        self, link: VehicleLink, channel: Channel, local_port: int, remote: tuple[str, int]
    ) -> None:
        loop = asyncio.get_running_loop()
        server = self
        peer: list[tuple[str, int]] = [remote]
        latched: list[bool] = [False]

        class _Proto(asyncio.DatagramProtocol):
            def __init__(self) -> None:
                self.parsers: dict[tuple[str, int], Any] = {}
                self.inbound: asyncio.Queue[tuple[float, list[Any]]] | None = None
                self.channel = channel

            def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
                if not latched[0]:
                    latched[0] = True
                    peer[0] = (addr[0], addr[1])
                    link.counters["udp_latched"] += 1
                parser = self.parsers.get(addr) or make_parser(
                    link.sysid, server.config.signing_key
                )
                self.parsers[addr] = server._feed(link, channel, parser, data, self.inbound)

            def error_received(self, exc: Exception) -> None:
                link.counters["udp_errors"] += 1

        transport, proto = await loop.create_datagram_endpoint(
            _Proto, local_addr=(self.config.bind_host, local_port)
        )
        self._udp.append(transport)
        sink = _Sink(
            lambda data: transport.sendto(data, peer[0]),
            lambda: 0,
            self._loss_model(),
            self.config.faults.latency_s,
            link.counters,
            datagrams=True,
        )
        channel.sinks.append(sink)
        self._udp_peers.append((link, proto, sink))


class _ClientGone(Exception):
    """The TCP peer closed its side."""
