"""uavplan-gcs start-up and exit: no path ends with a vehicle left in GUIDED without its exit.

The service runs for real (its links, record, mission clock and loop) against fake
autopilots: small TCP servers on 127.0.0.1 that speak MAVLink (HEARTBEAT and
GLOBAL_POSITION_INT on a simulated clock at 20x, COMMAND_ACK to every command) and
record the commands they receive. A fake strategy puts its vehicle in GUIDED with a
real DO_SET_MODE over that link and hands it over with another. Each exit path is
one test: it asserts that every vehicle put in GUIDED received its exit command
before `run` (or the service's context) returned, and that `restore_settings` ran on
the clean ends (normal end, SIGINT, SIGTERM, too few vehicles) and only on those.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import re
import signal
import sqlite3
import time
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
import yaml

from link.autopilots.base import AutopilotStrategy, StartupReport
from link.cli import stop_on_signals
from link.codec import dialect
from link.config import Fleet, VehicleConfig, load_fleet
from link.geo import GeoFrame
from link.missionlog import DB_NAME, read_events, read_missions
from link.service import GcsOptions, GcsService, QuorumNotReached
from link.sysid import describe_mismatch, sysid_parameter
from link.vehicle import Vehicle
from planner.scenario import Scenario, load_scenario
from planner.world import World
from sitl_mock.ports import free_base_port

SPEEDUP = 20.0
"""Simulated seconds per host second of the fake autopilots."""
TICK_S = 0.02
"""Host seconds between telemetry frames."""
GUIDED, LOITER, RTL = 15, 12, 11
GCS_SYSID = 255
EVENT_AT_S = 8.0
"""Mission time at which a test's fault or signal happens."""
DURATION_S = 30.0


def _version(major: int, minor: int, patch: int) -> int:
    return (major << 24) | (minor << 16) | (patch << 8) | 255


# ---- a fake autopilot on a real TCP socket ---------------------------------------------


class FakeAutopilot:
    """A TCP server on 127.0.0.1 that flies east at 25 m/s on a simulated clock."""

    def __init__(
        self,
        sysid: int,
        frame: GeoFrame,
        x_m: float,
        y_m: float,
        port: int = 0,
        t0: float | None = None,
    ) -> None:
        """`t0`: the loop time its clock counts from (another's: one simulator's clock)."""
        self.sysid = sysid
        self.frame = frame
        self.x0_m, self.y0_m = x_m, y_m
        self.port = port
        self.mode = 7  # CRUISE
        self.commands: list[tuple[int, tuple[float, ...]]] = []
        """(command, params) of every COMMAND_LONG / COMMAND_INT received, in order."""
        self.version = _version(4, 7, 0)
        self.guided = asyncio.Event()
        """Set once a DO_SET_MODE to GUIDED arrived."""
        self.gcs_heartbeats: list[float] = []
        """Host time (time.monotonic) at which each GCS heartbeat was read."""
        self.silent = False
        """While set, no telemetry goes out (the vehicle is lost to the GCS)."""
        self.last_sent_ms: int | None = None
        """The time_boot_ms of the last telemetry sent."""
        self.clock_rate = 1.0
        """Its clock's rate against SPEEDUP (another simulator's, slower or faster)."""
        self._t0 = 0.0
        self._shared_t0 = t0
        self._server: asyncio.Server | None = None
        self._writers: set[asyncio.StreamWriter] = set()

    def t_s(self) -> float:
        return (asyncio.get_running_loop().time() - self._t0) * SPEEDUP * self.clock_rate

    def modes_set(self) -> list[int]:
        return [int(p[1]) for c, p in self.commands if c == dialect.MAV_CMD_DO_SET_MODE]

    async def __aenter__(self) -> FakeAutopilot:
        now = asyncio.get_running_loop().time()
        self._t0 = now if self._shared_t0 is None else self._shared_t0
        self._server = await asyncio.start_server(self._client, "127.0.0.1", self.port)
        self.port = int(self._server.sockets[0].getsockname()[1])
        return self

    async def __aexit__(self, *exc: object) -> None:
        self.drop()
        assert self._server is not None
        self._server.close()
        await self._server.wait_closed()

    def drop(self) -> None:
        """Close every client connection (the link drops)."""
        for w in list(self._writers):
            w.close()

    async def _client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        mav = dialect.MAVLink(None, srcSystem=self.sysid, srcComponent=1)
        mav.robust_parsing = True
        self._writers.add(writer)
        try:
            async with asyncio.TaskGroup() as tg:
                tg.create_task(self._telemetry(mav, writer))
                await self._commands(mav, reader, writer)
                raise _Closed
        except* (_Closed, ConnectionError):
            pass
        finally:
            self._writers.discard(writer)
            writer.close()

    async def _telemetry(self, mav: Any, writer: asyncio.StreamWriter) -> None:
        while True:
            t = self.t_s()
            x = self.x0_m + 25.0 * t
            lat, lon = self.frame.to_int_e7(x, self.y0_m)
            hb = mav.heartbeat_encode(
                dialect.MAV_TYPE_FIXED_WING,
                dialect.MAV_AUTOPILOT_ARDUPILOTMEGA,
                dialect.MAV_MODE_FLAG_SAFETY_ARMED | dialect.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                self.mode,
                dialect.MAV_STATE_ACTIVE,
            )
            pos = mav.global_position_int_encode(
                int(t * 1000), lat, lon, 1_000_000, 100_000, 0, 2500, 0, 9000
            )
            if not self.silent:
                writer.write(hb.pack(mav) + pos.pack(mav))
                self.last_sent_ms = int(t * 1000)
                await writer.drain()
            await asyncio.sleep(TICK_S)

    async def _commands(
        self, mav: Any, reader: asyncio.StreamReader, writer: asyncio.StreamWriter
    ) -> None:
        while data := await reader.read(4096):
            for msg in mav.parse_buffer(data) or []:
                mtype = msg.get_type()
                if mtype == "HEARTBEAT" and msg.get_srcSystem() == GCS_SYSID:
                    self.gcs_heartbeats.append(time.monotonic())
                if mtype not in ("COMMAND_LONG", "COMMAND_INT"):
                    continue
                if msg.target_system != self.sysid:
                    continue
                params = (msg.param1, msg.param2, msg.param3, msg.param4)
                self.commands.append((int(msg.command), params))
                if msg.command == dialect.MAV_CMD_DO_SET_MODE:
                    self.mode = int(msg.param2)
                    if self.mode == GUIDED:
                        self.guided.set()
                reply = [mav.command_ack_encode(msg.command, dialect.MAV_RESULT_ACCEPTED)]
                if (
                    msg.command == dialect.MAV_CMD_REQUEST_MESSAGE
                    and int(msg.param1) == dialect.MAVLINK_MSG_ID_AUTOPILOT_VERSION
                ):
                    reply.append(self._autopilot_version(mav))
                writer.write(b"".join(m.pack(mav) for m in reply))

    def _autopilot_version(self, mav: Any) -> Any:
        return mav.autopilot_version_encode(
            0, self.version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0, [0] * 18
        )


class _Closed(Exception):
    """The GCS closed its end."""


# ---- a fake strategy ---------------------------------------------------------------------


@dataclass
class Faults:
    """What the fake strategies do wrong, by vehicle id."""

    supervise_raises_after_s: dict[int, float] = field(default_factory=dict)
    """Vehicle seconds after its start-up at which its supervision task raises."""
    supervise_raises_on_exit: set[int] = field(default_factory=set)
    """These vehicles' supervision tasks raise as soon as any exit command is being sent."""
    exit_begun: asyncio.Event = field(default_factory=asyncio.Event)


class FakeStrategy(AutopilotStrategy):
    """GUIDED by a real DO_SET_MODE, the exit by another; records what it was asked."""

    name = "fake"

    def __init__(self, config: VehicleConfig, vehicle: Vehicle, faults: Faults) -> None:
        super().__init__(config, vehicle)
        self.faults = faults
        self.exit_calls = 0
        self.restored = 0
        self.points: list[tuple[float, float]] = []
        """Every command_point (x, y) asked for."""
        self.started = asyncio.Event()

    async def start(self) -> StartupReport:
        await self.vehicle.wait_heartbeat(5.0)
        self.guided_by_us = True
        await self.vehicle.commands.set_mode(GUIDED)
        self.started.set()
        return StartupReport(self.vehicle.system_id, (), None, 110.0, 110.0)

    async def command_course(self, course_deg: float) -> None:
        pass

    async def command_point(self, x_m: float, y_m: float) -> None:
        self.points.append((x_m, y_m))

    async def supervise(self) -> None:
        if self.config.id in self.faults.supervise_raises_on_exit:
            await self.faults.exit_begun.wait()
            raise RuntimeError(f"strategy task of vehicle {self.config.id} failed at the exit")
        after = self.faults.supervise_raises_after_s.get(self.config.id)
        if after is None:
            await asyncio.Event().wait()
            return
        await self.started.wait()
        at_ms = (self.vehicle.state.time_boot_ms or 0) + after * 1000
        await self.vehicle.wait_until(lambda s: (s.time_boot_ms or 0) >= at_ms, 30.0)
        raise RuntimeError(f"strategy task of vehicle {self.config.id} failed")

    async def shutdown(self, loiter: Any = None) -> None:
        self.exit_calls += 1
        self.faults.exit_begun.set()
        # Like ArduPlane's zone-clear loiter (GUIDED, then DO_REPOSITION), more than one
        # step: here, the next second of telemetry before the command.
        t_ms = (self.vehicle.state.time_boot_ms or 0) + 1000
        await self.vehicle.wait_until(lambda s: (s.time_boot_ms or 0) >= t_ms, 5.0)
        await self.vehicle.commands.set_mode(RTL if self.config.on_exit.value == "rtl" else LOITER)

    async def restore_settings(self) -> None:
        self.restored += 1


# ---- a fake planner ----------------------------------------------------------------------


class FakePlanner:
    """Steers every live vehicle north-east; calls `hook(t_s)` at every step."""

    def __init__(self, hook: Callable[[float], None] = lambda _t: None) -> None:
        self.hook = hook
        self.alive: list[set[int]] = []
        """The live vehicles of every step's World."""
        self.times: list[float] = []
        """Every step's mission time."""

    def step(self, world: World) -> Any:
        self.alive.append({v.id for v in world.vehicles if v.alive})
        self.times.append(world.t_s)
        self.hook(world.t_s)
        decisions = [
            SimpleNamespace(
                vehicle_id=v.id, target_id=None, mode="transit", course_rad=0.8, path=None
            )
            for v in world.vehicles
            if v.alive
        ]
        return SimpleNamespace(decisions=decisions)


def _no_follower() -> tuple[Any, Any]:
    return (lambda *_a: (0.8, 0.0)), (lambda *_a: (0.0, 0.0))


# ---- the harness ---------------------------------------------------------------------------


def _scenario(tmp: Path, n: int, duration_s: float = DURATION_S) -> Path:
    path = tmp / "scenario.yaml"
    doc = {
        "name": "lifecycle",
        "duration_s": duration_s,
        "step_s": 1.0,
        "region": {"x_min": 0, "y_min": 0, "x_max": 10000, "y_max": 6000},
        "origin": {"lat_deg": 39.9, "lon_deg": 32.8, "alt_m": 900},
        "uavs": [
            {"id": i + 1, "x": 1000, "y": 1000 + 1500 * i, "heading_deg": 90, "speed_mps": 25,
             "max_bank_deg": 30}
            for i in range(n)
        ],
        "targets": [{"id": 1, "x": 5000, "y": 3000, "radius_m": 300}],
        "forbidden": [{"id": 1, "x": 9000, "y": 5500, "radius_m": 300}],
    }  # fmt: skip
    path.write_text(yaml.safe_dump(doc), encoding="utf-8")
    return path


def _fleet(tmp: Path, scenario: Path, ports: list[int], sysids: list[int] | None = None) -> Path:
    path = tmp / "fleet.yaml"
    doc = {
        "mission": str(scenario),
        "gcs": {"heartbeat_timeout_s": 3.0, "command_timeout_s": 0.3, "command_retries": 2},
        "vehicles": [
            {"id": i + 1, "connection": f"tcp:127.0.0.1:{p}", "speed_mps": 25,
             "max_bank_deg": 30, "altitude_m": 100, "calibrate_turn": False,
             **({"system_id": sysids[i]} if sysids else {})}
            for i, p in enumerate(ports)
        ],
    }  # fmt: skip
    path.write_text(yaml.safe_dump(doc), encoding="utf-8")
    return path


@dataclass
class Rig:
    fleet: Fleet
    scenario: Scenario
    autopilots: dict[int, FakeAutopilot]
    """Vehicle id -> its fake autopilot (absent: nothing listens on its port)."""
    strategies: dict[int, FakeStrategy] = field(default_factory=dict)
    faults: Faults = field(default_factory=Faults)

    def service(self, tmp: Path, planner: FakePlanner, **options: Any) -> GcsService:
        def make(vc: VehicleConfig, v: Vehicle) -> FakeStrategy:
            s = self.strategies[vc.id] = FakeStrategy(vc, v, self.faults)
            return s

        opts = GcsOptions(
            log_dir=tmp / "log", figures=False, retry_first_s=0.2, exit_timeout_s=3.0, **options
        )
        return GcsService(
            self.fleet,
            self.scenario,
            opts,
            planner=planner,
            follower=_no_follower(),
            strategy_factory=make,
        )

    def not_handed_over(self, reachable: bool = True) -> list[str]:
        """What is wrong now: a vehicle put in GUIDED without its exit (none: [])."""
        took = [vid for vid, s in self.strategies.items() if s.guided_by_us]
        if not took:
            return ["no vehicle was put in GUIDED: the test exercised nothing"]
        calls = {v: self.strategies[v].exit_calls for v in took}
        wrong = [f"vehicle {v}: {n} exit calls" for v, n in calls.items() if n != 1]
        for vid in took if reachable else ():
            modes = self.autopilots[vid].modes_set() if vid in self.autopilots else []
            if not modes or modes[-1] != LOITER:
                wrong.append(f"vehicle {vid}: its autopilot was told modes {modes}")
        return wrong

    def assert_handed_over(self) -> None:
        """Every vehicle put in GUIDED got its exit, and its autopilot received it."""
        assert self.not_handed_over() == []

    def restored(self) -> dict[int, int]:
        return {vid: s.restored for vid, s in self.strategies.items() if s.guided_by_us}


@contextlib.asynccontextmanager
async def rig(
    tmp: Path,
    n: int,
    dead: tuple[int, ...] = (),
    sysids: list[int] | None = None,
    answer_as: dict[int, int] | None = None,
    duration_s: float = DURATION_S,
) -> AsyncIterator[Rig]:
    """n vehicles; those in `dead` point at a port nothing listens on. `sysids`: the fleet
    file's system ids (default: the vehicle ids); `answer_as`: vehicle id -> the system id
    its autopilot answers as (default: its own id)."""
    scenario_path = _scenario(tmp, n, duration_s)
    scenario = load_scenario(scenario_path)
    assert scenario.origin is not None
    frame = GeoFrame(scenario.origin)
    async with contextlib.AsyncExitStack() as stack:
        aps: dict[int, FakeAutopilot] = {}
        ports: list[int] = []
        for i in range(n):
            vid = i + 1
            if vid in dead:
                ports.append(free_base_port(1))
                continue
            u = scenario.uavs[i]
            sid = (answer_as or {}).get(vid, vid)
            aps[vid] = await stack.enter_async_context(FakeAutopilot(sid, frame, u.x_m, u.y_m))
            ports.append(aps[vid].port)
        fleet = load_fleet(_fleet(tmp, scenario_path, ports, sysids))
        yield Rig(fleet, scenario, aps)


def _status(tmp: Path) -> str:
    db = tmp / "log" / DB_NAME
    return read_missions(db)[-1].status


def _signal_at(sig: int, t_s: float) -> Callable[[float], None]:
    sent: list[int] = []

    def hook(now: float) -> None:
        if now >= t_s and not sent:
            sent.append(sig)
            os.kill(os.getpid(), sig)

    return hook


# ---- one test per exit path --------------------------------------------------------------


async def test_normal_end_hands_over_every_vehicle_and_restores_settings(tmp_path: Path) -> None:
    async with rig(tmp_path, 2) as r, r.service(tmp_path, FakePlanner(), min_vehicles=2) as gcs:
        summary = await gcs.run(asyncio.Event())
        r.assert_handed_over()
        assert r.restored() == {1: 1, 2: 1}
    assert summary["replans"] > 0
    assert _status(tmp_path) == "finished"


async def test_slow_planning_step_does_not_stop_the_gcs_heartbeats(tmp_path: Path) -> None:
    # A step that holds its thread 2 host-s (40 vehicle-s here: past any FS_LONG_TIMEOUT
    # in the fleets) on a loaded host: the autopilots must go on hearing the GCS meanwhile.
    stall_s = 2.0
    window: list[float] = []

    def slow(t_s: float) -> None:
        if t_s >= EVENT_AT_S and not window:
            window.append(time.monotonic())
            time.sleep(stall_s)
            window.append(time.monotonic())

    async with rig(tmp_path, 1) as r, r.service(tmp_path, FakePlanner(slow)) as gcs:
        await gcs.run(asyncio.Event())
        r.assert_handed_over()
    assert len(window) == 2
    start, end = window
    heard = [t for t in r.autopilots[1].gcs_heartbeats if start <= t <= end]
    gaps = np.diff([start, *heard, end])
    assert heard and gaps.max() < stall_s / 2, (len(heard), gaps.max())


async def test_loss_noticed_late_is_recorded_when_it_happened(tmp_path: Path) -> None:
    # Vehicle 2 falls silent, then a planning step holds its thread for 0.5 host-s (10
    # vehicle-s): the loss is noticed some 7 vehicle-s late, but the record dates it at
    # heartbeat_timeout_s after vehicle 2 was last heard, as its clock has it.
    silenced: list[int] = []

    def hook(t_s: float) -> None:
        ap2 = r.autopilots[2]
        if t_s >= EVENT_AT_S and not silenced:
            ap2.silent = True  # (the telemetry task reads it at its next frame)
            time.sleep(0.05)
            assert ap2.last_sent_ms is not None
            silenced.append(ap2.last_sent_ms)
            time.sleep(0.5)

    async with rig(tmp_path, 2) as r, r.service(tmp_path, FakePlanner(hook)) as gcs:
        await gcs.run(asyncio.Event())
    assert silenced
    db = tmp_path / "log" / DB_NAME
    mid = read_missions(db)[-1].id
    [lost] = [e for e in read_events(db, mid) if e.kind == "lost" and e.vehicle_id == 2]
    with contextlib.closing(sqlite3.connect(db)) as conn:
        [(offset_s,)] = conn.execute("SELECT offset_s FROM clocks WHERE vehicle_id = 2")
    due = silenced[0] / 1000.0 - offset_s + 3.0
    assert due - 0.5 <= lost.t_s <= due + 0.01, (lost.t_s, due)
    noticed = float(re.search(r"noticed at t=([\d.]+) s", lost.detail or "")[1])  # type: ignore[index]
    assert noticed >= due + 5.0, lost.detail


async def test_a_vehicle_whose_clock_runs_slower_is_not_lost_while_it_talks(
    tmp_path: Path,
) -> None:
    # Vehicle 2's clock runs at 0.92 of vehicle 1's (two simulators at a speed-up, as PX4
    # SITL at 4.72x beside ArduPlane SITL at 5.01x): by 60 s its readings are 4.8 s behind
    # the mission clock, more than the 3 s heartbeat timeout, while it sends telemetry all
    # the time. Then it falls silent: lost once it has been silent for the timeout.
    silenced: list[float] = []

    def hook(t_s: float) -> None:
        if t_s >= 60.0 and not silenced:
            r.autopilots[2].silent = True
            silenced.append(t_s)

    async with rig(tmp_path, 2, duration_s=80.0) as r:
        r.autopilots[2].clock_rate = 0.92
        planner = FakePlanner(hook)
        async with r.service(tmp_path, planner, min_vehicles=2) as gcs:
            await gcs.run(asyncio.Event())
    db = tmp_path / "log" / DB_NAME
    events = read_events(db, read_missions(db)[-1].id)
    losses = [(e.t_s, e.vehicle_id) for e in events if e.kind == "lost"]
    assert len(losses) == 1 and losses[0][1] == 2, losses
    steps = list(zip(planner.times, planner.alive, strict=True))
    first_without = next(t for t, alive in steps if 2 not in alive)
    assert first_without >= 60.0, steps  # planned with until it fell silent
    assert silenced and 60.0 + 3.0 - 1.0 <= losses[0][0] <= 60.0 + 3.0 + 1.0, (losses, silenced)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
async def test_signal_hands_over_every_vehicle_and_restores_settings(
    tmp_path: Path, sig: int
) -> None:
    planner = FakePlanner(_signal_at(sig, EVENT_AT_S))
    async with (
        rig(tmp_path, 2) as r,
        stop_on_signals() as stop,
        r.service(tmp_path, planner, min_vehicles=2) as gcs,
    ):
        await gcs.run(stop)
        r.assert_handed_over()
        assert r.restored() == {1: 1, 2: 1}
    assert stop.is_set()
    assert _status(tmp_path) == "stopped"


async def test_planner_exception_hands_over_every_vehicle_without_restoring(
    tmp_path: Path,
) -> None:
    def boom(t_s: float) -> None:
        if t_s >= EVENT_AT_S:
            raise ZeroDivisionError("planner bug")

    async with rig(tmp_path, 2) as r:
        when_run_ended: list[list[str]] = []
        with pytest.raises(ZeroDivisionError, match="planner bug"):
            async with r.service(tmp_path, FakePlanner(boom), min_vehicles=2) as gcs:
                try:
                    await gcs.run(asyncio.Event())
                finally:
                    when_run_ended.append(r.not_handed_over())
        assert when_run_ended == [[]]  # by `run` itself, before it raised
        assert r.restored() == {1: 0, 2: 0}


async def test_failing_strategy_task_hands_over_every_vehicle_without_restoring(
    tmp_path: Path,
) -> None:
    async with rig(tmp_path, 2) as r:
        r.faults.supervise_raises_after_s[2] = EVENT_AT_S
        when_run_ended: list[list[str]] = []
        with pytest.raises(BaseExceptionGroup) as info:
            async with r.service(tmp_path, FakePlanner(), min_vehicles=2) as gcs:
                try:
                    await gcs.run(asyncio.Event())
                finally:
                    when_run_ended.append(r.not_handed_over())
        assert when_run_ended == [[]]
        assert "strategy task of vehicle 2 failed" in repr(info.value.exceptions)
        assert r.restored() == {1: 0, 2: 0}


async def test_task_failing_during_the_hand_over_does_not_cut_it_short(tmp_path: Path) -> None:
    async with rig(tmp_path, 2) as r:
        r.faults.supervise_raises_on_exit.add(2)
        when_run_ended: list[list[str]] = []
        with pytest.raises(BaseExceptionGroup) as info:
            async with r.service(tmp_path, FakePlanner(), min_vehicles=2) as gcs:
                try:
                    await gcs.run(asyncio.Event())
                finally:
                    when_run_ended.append(r.not_handed_over())
        assert when_run_ended == [[]]  # both exits were sent and acknowledged
        assert "failed at the exit" in repr(info.value.exceptions)


async def test_dying_transport_hands_over_the_others_and_names_the_unreachable_one(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    caplog.set_level(logging.ERROR, logger="link.service")

    async def dead_opener() -> Any:
        raise RuntimeError("transport died")

    async with rig(tmp_path, 2) as r:
        services: list[GcsService] = []

        def kill_link(t_s: float) -> None:
            if t_s >= EVENT_AT_S and r.autopilots[2].modes_set():
                conn = services[0].hub.connections[r.fleet.vehicles[1].connection]
                conn.transport._opener = dead_opener  # type: ignore[attr-defined]
                r.autopilots[2].drop()  # the reconnect hits the failing opener

        when_run_ended: list[tuple[list[str], list[int]]] = []
        with pytest.raises(BaseExceptionGroup) as info:
            async with r.service(tmp_path, FakePlanner(kill_link), min_vehicles=2) as gcs:
                services.append(gcs)
                try:
                    await gcs.run(asyncio.Event())
                finally:
                    modes1 = r.autopilots[1].modes_set()
                    when_run_ended.append((r.not_handed_over(reachable=False), modes1))
        # Both were owed an exit and got it; vehicle 1's autopilot received it.
        assert when_run_ended == [([], [GUIDED, LOITER])]
        assert "transport died" in repr(info.value.exceptions)
        assert r.autopilots[2].modes_set() == [GUIDED]  # its link was gone
        lines = [rec.getMessage() for rec in caplog.records]
        assert any("vehicle 2: NOT handed over" in m for m in lines), lines
        assert r.restored() == {1: 0, 2: 0}


async def test_too_few_vehicles_exit_after_handing_over_the_ones_that_came_up(
    tmp_path: Path,
) -> None:
    async with rig(tmp_path, 2, dead=(2,)) as r:
        when_run_ended: list[list[str]] = []
        with pytest.raises(QuorumNotReached) as info:
            # 80 mission-s for vehicle 1 to come up (a loaded host), then too few: the exit
            async with r.service(tmp_path, FakePlanner(), min_vehicles=2, duration_s=80.0) as gcs:
                try:
                    await gcs.run(asyncio.Event())
                finally:
                    when_run_ended.append(r.not_handed_over())
    assert when_run_ended == [[]]
    msg = str(info.value)
    assert "1 of 2 vehicles" in msg and "--min-vehicles 2" in msg
    assert "vehicle 2: cannot connect to tcp:127.0.0.1:" in msg
    assert "\n" not in msg
    assert r.restored() == {1: 1}  # a clean end
    assert not r.strategies[2].guided_by_us
    # While it waited for vehicle 2, vehicle 1 circled where it was instead of flying on.
    assert len(r.strategies[1].points) == 1
    x, y = r.strategies[1].points[0]
    assert 1000.0 < x < 1000.0 + 25.0 * 80.0 and y == pytest.approx(1000.0, abs=1.0)


async def test_sigint_before_the_quorum_is_a_clean_exit(tmp_path: Path) -> None:
    async with rig(tmp_path, 2, dead=(2,)) as r, stop_on_signals() as stop:

        async def interrupt_once_guided() -> None:
            await r.autopilots[1].guided.wait()
            os.kill(os.getpid(), signal.SIGINT)

        when_run_ended: list[list[str]] = []
        async with asyncio.TaskGroup() as tg:
            tg.create_task(interrupt_once_guided())
            with pytest.raises(QuorumNotReached, match="stopped before the mission started"):
                async with r.service(tmp_path, FakePlanner(), min_vehicles=2) as gcs:
                    try:
                        await gcs.run(stop)
                    finally:
                        when_run_ended.append(r.not_handed_over())
        assert when_run_ended == [[]]
        assert r.restored() == {1: 1}


# ---- degraded start-up -------------------------------------------------------------------


async def test_vehicle_that_comes_up_late_joins_as_a_rejoin(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    caplog.set_level(logging.WARNING, logger="link.service")
    async with rig(tmp_path, 2, dead=(2,)) as r:
        port2 = int(r.fleet.vehicles[1].connection.rsplit(":", 1)[1])
        assert r.scenario.origin is not None
        late = FakeAutopilot(2, GeoFrame(r.scenario.origin), 1000.0, 2500.0, port=port2)
        up, done, stop = asyncio.Event(), asyncio.Event(), asyncio.Event()

        def hook(t_s: float) -> None:
            if t_s >= EVENT_AT_S:
                up.set()  # vehicle 2's autopilot starts now
            if sum(2 in a for a in planner.alive) >= 5:
                stop.set()  # it has been planned with for 5 steps: enough

        async def serve_late() -> None:
            await up.wait()
            async with late:
                r.autopilots[2] = late
                await done.wait()

        planner = FakePlanner(hook)
        async with asyncio.TaskGroup() as tg:
            tg.create_task(serve_late())
            try:
                async with r.service(tmp_path, planner, duration_s=600.0) as gcs:
                    await gcs.run(stop)
                    r.assert_handed_over()
            finally:
                up.set()
                done.set()
    assert planner.alive[0] == {1}
    assert stop.is_set(), "vehicle 2 never joined the mission"
    db = tmp_path / "log" / DB_NAME
    events = read_events(db, read_missions(db)[-1].id)
    joined = [e for e in events if e.kind == "rejoined" and e.vehicle_id == 2]
    assert joined and "came up late" in (joined[0].detail or "")
    assert joined[0].t_s >= EVENT_AT_S
    lines = [m.getMessage() for m in caplog.records]
    fails = [m for m in lines if m.startswith("vehicle 2: start-up attempt")]
    assert fails and all("cannot connect to tcp:127.0.0.1:" in m for m in fails), lines


async def test_vehicle_of_the_same_simulator_coming_up_during_a_slow_step_flies_alive(
    tmp_path: Path,
) -> None:
    # Vehicle 2 shares vehicle 1's clock (one simulator) and finishes its start-up while a
    # planning step holds its thread for 0.6 host-s (12 vehicle-s): it must be anchored
    # against the mission time of when it joins, not of the pass before the step, or its
    # clock reads 12 s behind for ever and it is never alive.
    async with rig(tmp_path, 2, dead=(2,)) as r:
        port2 = int(r.fleet.vehicles[1].connection.rsplit(":", 1)[1])
        assert r.scenario.origin is not None
        up, done, stop = asyncio.Event(), asyncio.Event(), asyncio.Event()
        slow_steps: list[float] = []

        def hook(t_s: float) -> None:
            if t_s >= EVENT_AT_S and not up.is_set():
                up.set()  # vehicle 2's autopilot starts now
            late = r.strategies[2]
            if up.is_set() and not slow_steps:
                # (this runs in the planner's thread: the loop runs vehicle 2's start-up)
                deadline = time.monotonic() + 10.0
                while not late.started.is_set() and time.monotonic() < deadline:
                    time.sleep(0.01)
                assert late.started.is_set(), "vehicle 2's start-up did not run meanwhile"
                slow_steps.append(t_s)
                time.sleep(0.6)
            if sum(2 in a for a in planner.alive) >= 5:
                stop.set()

        async def serve_late() -> None:
            await up.wait()
            shared = r.autopilots[1]._t0
            frame = GeoFrame(r.scenario.origin)  # type: ignore[arg-type]
            async with FakeAutopilot(2, frame, 1000.0, 2500.0, port=port2, t0=shared) as late:
                r.autopilots[2] = late
                await done.wait()

        planner = FakePlanner(hook)
        async with asyncio.TaskGroup() as tg:
            tg.create_task(serve_late())
            try:
                async with r.service(tmp_path, planner, duration_s=200.0) as gcs:
                    await gcs.run(stop)
                    r.assert_handed_over()
            finally:
                up.set()
                done.set()
    assert slow_steps
    assert stop.is_set(), "vehicle 2 came up but was never alive in the mission"
    db = tmp_path / "log" / DB_NAME
    with contextlib.closing(sqlite3.connect(db)) as conn:
        [(offset_s,)] = conn.execute("SELECT offset_s FROM clocks WHERE vehicle_id = 2")
    assert offset_s == 0.0  # one simulator's clock: kept as it is


class _StopOnLog(logging.Handler):
    """Sets `stop` when a log line containing `text` is emitted."""

    def __init__(self, text: str, stop: asyncio.Event) -> None:
        super().__init__()
        self.text, self.stop = text, stop

    def emit(self, record: logging.LogRecord) -> None:
        if self.text in record.getMessage():
            self.stop.set()


async def _mismatch_message(tmp: Path, **rig_args: Any) -> str:
    """The too-few-vehicles message once vehicle 2's sysid mismatch was logged."""
    stop = asyncio.Event()
    handler = _StopOnLog("heartbeat from system id", stop)
    logging.getLogger("link.service").addHandler(handler)
    try:
        async with rig(tmp, 2, **rig_args) as r:
            with pytest.raises(QuorumNotReached) as info:
                async with r.service(
                    tmp, FakePlanner(), min_vehicles=2, duration_s=10_000.0
                ) as gcs:
                    await gcs.run(stop)
    finally:
        logging.getLogger("link.service").removeHandler(handler)
    return str(info.value)


async def test_heartbeat_under_another_system_id_is_named(tmp_path: Path) -> None:
    msg = await _mismatch_message(tmp_path, sysids=[1, 5])
    assert "vehicle 2: heartbeat from system id 2 on tcp:127.0.0.1:" in msg
    assert "expected system id 5" in msg
    assert "set MAV_SYSID (ArduPilot 4.7.0) to 5" in msg
    assert "vehicles[1].system_id: 2" in msg  # free: the fleet file may take it instead


async def test_second_autopilot_answering_as_system_1_is_named(tmp_path: Path) -> None:
    """Issue 11's case: two instances, the second left at system id 1."""
    msg = await _mismatch_message(tmp_path, answer_as={2: 1})
    assert "vehicle 2: heartbeat from system id 1 on tcp:127.0.0.1:" in msg
    assert "expected system id 2" in msg
    assert "set MAV_SYSID (ArduPilot 4.7.0) to 2" in msg
    assert "fleet file" not in msg  # system id 1 is vehicle 1's


# ---- the message itself ------------------------------------------------------------------


def _heartbeat(autopilot: int) -> Any:
    return dialect.MAVLink_heartbeat_message(dialect.MAV_TYPE_FIXED_WING, autopilot, 0, 0, 0, 3)


@pytest.mark.parametrize(
    ("autopilot", "version", "param"),
    [
        (dialect.MAV_AUTOPILOT_ARDUPILOTMEGA, _version(4, 7, 0), "MAV_SYSID (ArduPilot 4.7.0)"),
        (dialect.MAV_AUTOPILOT_ARDUPILOTMEGA, _version(4, 8, 1), "MAV_SYSID (ArduPilot 4.8.1)"),
        (dialect.MAV_AUTOPILOT_ARDUPILOTMEGA, _version(4, 5, 7), "SYSID_THISMAV (ArduPilot 4.5.7)"),
        (dialect.MAV_AUTOPILOT_ARDUPILOTMEGA, None, "MAV_SYSID (ArduPilot 4.7+; SYSID_THISMAV"),
        (dialect.MAV_AUTOPILOT_PX4, None, "MAV_SYS_ID (PX4)"),
    ],
)
def test_sysid_message_names_seen_expected_and_parameter(
    autopilot: int, version: int | None, param: str
) -> None:
    ver = None if version is None else SimpleNamespace(flight_sw_version=version)
    msg = describe_mismatch(
        "tcp:127.0.0.1:5770", 2, 1, _heartbeat(autopilot), ver, fleet_field="vehicles[1].system_id"
    )
    assert "system id 1 on tcp:127.0.0.1:5770" in msg
    assert "expected system id 2" in msg
    assert f"set {param}" in msg and " to 2 " in msg
    assert "vehicles[1].system_id: 1" in msg


def test_unknown_ardupilot_version_names_both_parameters() -> None:
    text = sysid_parameter(dialect.MAV_AUTOPILOT_ARDUPILOTMEGA, 0)
    assert "MAV_SYSID" in text and "SYSID_THISMAV" in text
