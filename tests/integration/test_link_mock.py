"""link against real `uavplan-mock` subprocesses over 127.0.0.1 (real sockets, real MAVLink).

Every test runs the mock at a speedup and judges outcomes by the mock's ground
truth (its --trace) or by MAVLink events, with generous wall-clock bounds.
"""

from __future__ import annotations

import asyncio
import logging
import math
import os
import socket
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager
from typing import Any

import pytest

from link.autopilots import ArduPlaneStrategy, AutopilotStrategy, Guidance, make_strategy
from link.autopilots.ardupilot_plane import PlaneMode
from link.config import FailsafeConfig, FenceConfig, GcsConfig, VehicleConfig
from link.errors import CommandTimeout
from link.geo import GeoFrame, Origin
from link.hub import LinkHub
from link.safety import FenceCircle, SafetyPlan
from link.vehicle import EventKind, Vehicle, VehicleEvent, VehicleState

pytestmark = pytest.mark.integration

HOME = Origin(39.9, 32.8, 900.0)
HOME_ARG = "39.9,32.8,900"
KEY = "5a" * 32


def vcfg(sysid: int, connection: str, **kw: Any) -> VehicleConfig:
    base: dict[str, Any] = {
        "id": sysid,
        "connection": connection,
        "speed_mps": 22.0,
        "max_bank_deg": 30.0,
        "altitude_m": 130.0,
        "calibrate_turn": False,
    }
    base.update(kw)
    return VehicleConfig(**base)


@asynccontextmanager
async def hub_with(
    vehicles: list[tuple[int, str]], *, key: str | None = None, **gcs: Any
) -> AsyncIterator[LinkHub]:
    async with LinkHub(GcsConfig(**gcs), GeoFrame(HOME)) as hub:
        for sysid, conn in vehicles:
            await hub.add_vehicle(sysid, conn, signing_key_hex=key)
        yield hub


def angle_err(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


def on_course(course_deg: float) -> Callable[[VehicleState], bool]:
    return lambda s: angle_err(s.course_deg, course_deg) < 3.0


def truth(mock_proc: Any, uav_id: int) -> list[dict[str, Any]]:
    return [
        u | {"t": line["t"]}
        for line in mock_proc.trace()
        for u in line["uavs"]
        if u["id"] == uav_id
    ]


async def next_event(
    hub: LinkHub, pred: Callable[[VehicleEvent], bool], timeout_s: float
) -> VehicleEvent:
    async with asyncio.timeout(timeout_s):
        while True:
            ev = await hub.events.get()
            if pred(ev):
                return ev


# ---- startup ----------------------------------------------------------------------


async def test_startup_from_the_ground_reaches_guided_at_commanded_speed_and_altitude(
    mock: Any,
) -> None:
    m = mock(["--vehicles", "1", "--speedup", "20", "--home", HOME_ARG])
    conn = m.connection(0)
    cfg = vcfg(1, conn, altitude_m=120.0, speed_mps=21.0)
    async with hub_with([(1, conn)]) as hub:
        v = hub.vehicle(1)
        async with make_strategy(cfg, v) as ap:
            report = await asyncio.wait_for(ap.start(), 60.0)
            await asyncio.sleep(0.5)  # 10 s of simulated flight: does it hold there?
    steps = [s.step for s in report.steps]
    assert steps.index("takeoff-mode") < steps.index("armed") < steps.index("guided")
    # The mock's ground truth, not just what telemetry claimed:
    last = truth(m, 1)[-1]
    assert last["mode"] == PlaneMode.GUIDED and last["armed"]
    assert abs(last["alt_m"] - 120.0) <= 6.0
    assert abs(last["speed_mps"] - 21.0) <= 1.5


async def test_startup_from_airborne_in_another_mode_takes_over_without_takeoff(
    mock: Any,
) -> None:
    m = mock(["--vehicles", "1", "--airborne", "--speedup", "20", "--home", HOME_ARG])
    conn = m.connection(0)
    cfg = vcfg(1, conn, altitude_m=160.0, speed_mps=19.0)
    async with hub_with([(1, conn)]) as hub:
        v = hub.vehicle(1)
        await v.wait_heartbeat(10.0)
        first_mode = v.state.mode
        async with make_strategy(cfg, v) as ap:
            report = await asyncio.wait_for(ap.start(), 60.0)
            await asyncio.sleep(0.5)
    assert first_mode != PlaneMode.GUIDED
    steps = [s.step for s in report.steps]
    assert "airborne" in steps and "arm" not in steps and "takeoff-mode" not in steps
    last = truth(m, 1)[-1]
    assert last["mode"] == PlaneMode.GUIDED
    assert abs(last["alt_m"] - 160.0) <= 6.0 and abs(last["speed_mps"] - 19.0) <= 1.5


async def test_a_vehicle_found_flying_is_held_clear_before_the_slow_fence_upload(
    mock: Any,
) -> None:
    # Over a bad link the fence and the parameters take minutes of flight; a vehicle found
    # in CRUISE must not fly on meanwhile (into a zone, as one did in a bad-link mission).
    m = mock(["--vehicles", "1", "--airborne", "--speedup", "20", "--home", HOME_ARG])
    conn = m.connection(0)
    cfg = vcfg(1, conn)
    async with hub_with([(1, conn)]) as hub:
        v = hub.vehicle(1)
        await v.wait_until(lambda s: s.has_position, 10.0)
        x0, y0 = v.state.x_m, v.state.y_m
        zone = (x0, y0 + 2500.0, 500.0)  # dead ahead of the spawn course (north)
        lat_e7, lon_e7 = v.frame.to_int_e7(zone[0], zone[1])
        plan = SafetyPlan(
            FenceConfig(), FailsafeConfig(), (FenceCircle(1, lat_e7, lon_e7, zone[2]),), 255,
            (zone,),
        )  # fmt: skip
        hold = (x0 - 800.0, y0)
        async with make_strategy(cfg, v) as ap:
            ap.configure_safety(plan)
            ap.hold_point = lambda: hold
            report = await asyncio.wait_for(ap.start(), 60.0)
            await asyncio.sleep(5.0)  # 100 s of flight after start-up
    steps = [s.step for s in report.steps]
    assert steps.index("airborne") < steps.index("hold") < steps.index("safety")
    assert report.steps[steps.index("hold")].mode == PlaneMode.GUIDED
    assert "circling" in report.steps[steps.index("hold")].detail
    rows = [r for r in truth(m, 1) if r["mode"] == PlaneMode.GUIDED]
    assert rows
    # from the hold on it circles the point given, far from the zone it was heading for
    late = [r for r in rows if r["t"] >= rows[-1]["t"] - 30.0]
    assert max(math.hypot(r["x"] - hold[0], r["y"] - hold[1]) for r in late) < 300.0
    assert min(math.hypot(r["x"] - zone[0], r["y"] - zone[1]) for r in rows) > zone[2] + 500.0


async def test_calibration_turn_measures_a_radius_wider_than_ideal_and_a_course_is_reached(
    mock: Any,
) -> None:
    m = mock(["--vehicles", "1", "--airborne", "--speedup", "20", "--home", HOME_ARG])
    conn = m.connection(0)
    cfg = vcfg(1, conn, calibrate_turn=True)
    async with hub_with([(1, conn)]) as hub:
        v = hub.vehicle(1)
        async with make_strategy(cfg, v) as ap:
            await asyncio.wait_for(ap.start(), 60.0)
            measured = ap.measured_turn_radius_m
            assert measured is not None
            assert ap.planner_turn_radius_m == measured
            assert measured > 1.2 * cfg.ideal_turn_radius_m()
            target = (v.state.course_deg + 150.0) % 360.0
            await ap.command_course(target)
            await v.wait_until(lambda s: angle_err(s.course_deg, target) < 3.0, 30.0)
            await asyncio.sleep(0.3)  # a few more truth lines on the new course
    last = truth(m, 1)[-1]
    assert angle_err(last["heading_deg"], target) < 5.0


async def test_leaving_guided_is_undone_unless_configured_to_yield(mock: Any) -> None:
    m = mock(["--vehicles", "2", "--airborne", "--speedup", "20", "--home", HOME_ARG])
    c1, c2 = m.connection(0), m.connection(1)
    async with hub_with([(1, c1), (2, c2)]) as hub:
        v1, v2 = hub.vehicle(1), hub.vehicle(2)
        keep = make_strategy(vcfg(1, c1), v1)
        give = make_strategy(vcfg(2, c2, yield_on_mode_change=True), v2)
        async with keep, give:
            await asyncio.gather(keep.start(), give.start())
            # An "operator" switches both to LOITER.
            await v1.commands.set_mode(int(PlaneMode.LOITER))
            await v2.commands.set_mode(int(PlaneMode.LOITER))
            await v1.wait_until(lambda s: s.mode == PlaneMode.LOITER, 10.0)
            await v1.wait_until(lambda s: s.mode == PlaneMode.GUIDED, 20.0)
            await asyncio.sleep(0.5)
            assert isinstance(keep, ArduPlaneStrategy) and keep.reentries == 1
            assert v2.state.mode == PlaneMode.LOITER and not give.in_control


async def test_reposition_guidance_flies_toward_the_lookahead_point(mock: Any) -> None:
    m = mock(["--vehicles", "1", "--airborne", "--speedup", "20", "--home", HOME_ARG])
    conn = m.connection(0)
    cfg = vcfg(1, conn, guidance="reposition")
    async with hub_with([(1, conn)]) as hub:
        v = hub.vehicle(1)
        async with make_strategy(cfg, v) as ap:
            await asyncio.wait_for(ap.start(), 60.0)
            s = v.state
            point = (s.x_m + 3000.0, s.y_m - 3000.0)  # south-east of it: bearing 135
            await ap.guide(Guidance(course_deg=0.0, lookahead_xy_m=point))
            await v.wait_until(on_course(135.0), 30.0)
            await asyncio.sleep(0.3)
    last = truth(m, 1)[-1]
    bearing = math.degrees(math.atan2(point[0] - last["x"], point[1] - last["y"])) % 360.0
    assert angle_err(last["heading_deg"], bearing) < 5.0


# ---- demultiplexing -----------------------------------------------------------------


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


async def test_three_vehicles_on_one_udpin_port_are_commanded_independently(mock: Any) -> None:
    port = free_udp_port()
    m = mock(
        [
            "--vehicles",
            "3",
            "--airborne",
            "--speedup",
            "20",
            "--home",
            HOME_ARG,
            "--udp-out",
            f"127.0.0.1:{port}",
        ]
    )
    conn = f"udpin:127.0.0.1:{port}"
    courses = {1: 45.0, 2: 180.0, 3: 300.0}
    async with hub_with([(i, conn) for i in courses]) as hub:
        assert len(hub.connections) == 1
        aps = {
            i: make_strategy(vcfg(i, conn, altitude_m=100.0 + 20 * i), hub.vehicle(i))
            for i in courses
        }
        async with aps[1], aps[2], aps[3]:
            await asyncio.wait_for(asyncio.gather(*(ap.start() for ap in aps.values())), 60.0)
            for i, c in courses.items():
                await aps[i].command_course(c)
            for i, c in courses.items():
                await hub.vehicle(i).wait_until(on_course(c), 30.0)
            await asyncio.sleep(0.3)
            gcs_view = {i: hub.vehicle(i).state for i in courses}
        stats = hub.connections[conn].stats
    for i, c in courses.items():
        t = truth(m, i)[-1]
        assert angle_err(t["heading_deg"], c) < 5.0, f"vehicle {i} flies its own course"
        assert abs(t["alt_m"] - (100.0 + 20 * i)) < 6.0, f"vehicle {i} at its own altitude"
        s = gcs_view[i]
        assert math.hypot(s.x_m - t["x"], s.y_m - t["y"]) < 200.0  # same vehicle, ~0.3 s apart
    assert stats.bad_crc == 0 and stats.bad_signature == 0


# ---- loss and rejoin ----------------------------------------------------------------


async def test_a_kill_is_lost_within_timeout_plus_1_s_and_an_outage_is_lost_then_rejoined(
    mock: Any,
) -> None:
    kill_t, t1, t2 = 25.0, 20.0, 30.0
    args = ["--vehicles", "3", "--airborne", "--speedup", "10", "--home", HOME_ARG]
    m = mock([*args, "--kill", f"2@{kill_t}", "--outage", f"3@{t1}-{t2}"])
    links = [(i + 1, m.connection(i)) for i in range(3)]
    seen: dict[tuple[int, EventKind], VehicleEvent] = {}
    clock_at_loss: dict[int, float] = {}
    async with hub_with(links, heartbeat_timeout_s=3.0) as hub:
        async with asyncio.timeout(40.0):
            while len(seen) < 3:
                ev = await hub.events.get()
                if ev.kind in (EventKind.LOST, EventKind.REJOINED):
                    assert ev.system_id != 1, "the healthy vehicle is never lost"
                    seen[(ev.system_id, ev.kind)] = ev
                    if ev.kind is EventKind.LOST:
                        clock_at_loss[ev.system_id] = hub.vehicle(1).vehicle_time_s()
        assert hub.vehicle(1).alive and not hub.vehicle(2).alive and hub.vehicle(3).alive
    assert set(seen) == {(2, EventKind.LOST), (3, EventKind.LOST), (3, EventKind.REJOINED)}
    # Vehicle clock = mission clock (boot at t 0). Silence counts from the last
    # heartbeat (up to 1 s before the kill), so each loss lands within
    # [kill + timeout - 1, kill + timeout + 1], here read on the healthy vehicle's clock.
    for sid, t_off in ((2, kill_t), (3, t1)):
        lost = seen[(sid, EventKind.LOST)]
        assert t_off + 3.0 - 1.0 <= clock_at_loss[sid] <= t_off + 3.0 + 1.0
        assert t_off + 3.0 - 1.0 <= lost.vehicle_time_s <= t_off + 3.0 + 1.0
        assert 3.0 <= lost.silence_s < 3.0 + 1.0
    back = seen[(3, EventKind.REJOINED)]
    # The first heartbeat back carries no time_boot_ms: its stamp is the clock
    # extrapolated across the silence, good to a fraction of a second.
    assert t2 - 0.5 <= back.vehicle_time_s <= t2 + 2.0
    assert back.silence_s == pytest.approx(t2 - t1, abs=2.0)


# ---- bad links ----------------------------------------------------------------------


async def test_commands_complete_through_retries_on_a_lossy_slow_link(
    mock: Any, caplog: pytest.LogCaptureFixture
) -> None:
    args = ["--vehicles", "3", "--airborne", "--speedup", "10", "--home", HOME_ARG]
    m = mock([*args, "--loss", "0.2", "--latency", "100", "--seed", "7"])
    links = [(i + 1, m.connection(i)) for i in range(3)]

    async def exercise(ap: AutopilotStrategy, v: Vehicle) -> None:
        # Each vehicle: GUIDED, a parameter read, then a run of course commands.
        await v.commands.set_mode(int(PlaneMode.GUIDED))
        assert await v.commands.param_read("TKOFF_ALT") > 0
        for k in range(8):
            await ap.command_course((45.0 * k) % 360.0)

    with caplog.at_level(logging.INFO, logger="link.commands"):
        async with hub_with(
            links, heartbeat_timeout_s=8.0, command_timeout_s=0.6, command_retries=10
        ) as hub:
            vs = [hub.vehicle(i) for i, _ in links]
            await asyncio.gather(*(v.wait_heartbeat(20.0) for v in vs))
            aps = [
                make_strategy(vcfg(v.system_id, c), v) for v, (_, c) in zip(vs, links, strict=True)
            ]
            await asyncio.wait_for(
                asyncio.gather(*(exercise(ap, v) for ap, v in zip(aps, vs, strict=True))),
                60.0,
            )
            stats = [v.commands.stats for v in vs]
    # 30 exchanges over a link losing 20% each way: resends are all but certain
    # (P(none) ~ 0.64^30), and every command still completed.
    assert sum(s.resends for s in stats) >= 1
    assert all(s.timeouts == 0 and s.rejected == 0 for s in stats)
    assert sum(s.accepted for s in stats) == 3 * 9
    assert "resending (attempt 2 of 11" in caplog.text
    assert "accepted after" in caplog.text


class GarbageProxy:
    """TCP proxy GCS <-> mock that sprinkles random bytes into the vehicle's stream."""

    def __init__(self, upstream_port: int) -> None:
        self.upstream_port = upstream_port
        self.injected = 0
        self.server: asyncio.Server | None = None
        self.sessions: set[asyncio.Task[Any]] = set()

    async def start(self) -> int:
        self.server = await asyncio.start_server(self._client, "127.0.0.1", 0)
        return int(self.server.sockets[0].getsockname()[1])

    async def _pipe(self, r: asyncio.StreamReader, w: asyncio.StreamWriter, dirty: bool) -> None:
        try:
            while data := await r.read(4096):
                if dirty:
                    junk = os.urandom(64)
                    self.injected += len(junk)
                    data = junk + data
                w.write(data)
                await w.drain()
        except OSError:
            pass
        finally:
            w.close()

    async def _client(self, r: asyncio.StreamReader, w: asyncio.StreamWriter) -> None:
        me = asyncio.current_task()
        assert me is not None
        self.sessions.add(me)
        ur, uw = await asyncio.open_connection("127.0.0.1", self.upstream_port)
        async with asyncio.TaskGroup() as tg:
            tg.create_task(self._pipe(r, uw, False))
            tg.create_task(self._pipe(ur, w, True))

    async def close(self) -> None:
        if self.server is not None:
            self.server.close()
        for task in self.sessions:
            task.cancel()
        await asyncio.gather(*self.sessions, return_exceptions=True)


async def test_garbage_in_the_stream_is_counted_and_never_fatal(mock: Any) -> None:
    m = mock(["--vehicles", "1", "--airborne", "--speedup", "10", "--home", HOME_ARG])
    proxy = GarbageProxy(m.port(0))
    port = await proxy.start()
    conn = f"tcp:127.0.0.1:{port}"
    try:
        async with hub_with([(1, conn)], heartbeat_timeout_s=5.0) as hub:
            v = hub.vehicle(1)
            async with make_strategy(vcfg(1, conn), v) as ap:
                await asyncio.wait_for(ap.start(), 60.0)
                await ap.command_course(200.0)
                await v.wait_until(lambda s: angle_err(s.course_deg, 200.0) < 3.0, 30.0)
            stats = hub.connections[conn].stats
            assert v.alive and v.handler_errors == 0
            assert not [e for e in v.events if e.kind is EventKind.LOST]
    finally:
        await proxy.close()
    assert proxy.injected > 2_000
    assert stats.bad_prefix > 0 and stats.dropped > 0 and stats.messages > 100


# ---- signing ------------------------------------------------------------------------


async def test_a_signed_fleet_flies_a_signed_mock_that_rejects_an_unsigned_gcs(
    mock: Any,
) -> None:
    args = ["--vehicles", "2", "--airborne", "--speedup", "20", "--home", HOME_ARG]
    m = mock([*args, "--signing-key", KEY])
    signed, unsigned = m.connection(0), m.connection(1)
    async with hub_with([(2, unsigned)], command_timeout_s=0.3, command_retries=2) as hub:
        v2 = hub.vehicle(2)
        await v2.wait_heartbeat(10.0)  # we hear the signed vehicle...
        with pytest.raises(CommandTimeout):  # ...but it ignores our unsigned commands
            await v2.commands.set_mode(int(PlaneMode.GUIDED))
    async with hub_with([(1, signed)], key=KEY) as hub:
        v = hub.vehicle(1)
        async with make_strategy(vcfg(1, signed), v) as ap:
            await asyncio.wait_for(ap.start(), 60.0)
        stats = hub.connections[signed].stats
    last = {u["id"]: u for u in m.trace()[-1]["uavs"]}
    assert last[1]["mode"] == PlaneMode.GUIDED
    assert last[2]["mode"] != PlaneMode.GUIDED
    assert stats.bad_signature == 0 and stats.messages > 50


# ---- the event loop -----------------------------------------------------------------


async def test_the_loop_stays_responsive_while_ten_vehicles_stream(mock: Any) -> None:
    m = mock(["--vehicles", "10", "--airborne", "--speedup", "10", "--home", HOME_ARG])
    async with hub_with([(i + 1, m.connection(i)) for i in range(10)]) as hub:
        vehicles: list[Vehicle] = list(hub.vehicles.values())
        await asyncio.gather(*(v.wait_heartbeat(20.0) for v in vehicles))
        await asyncio.gather(*(v.commands.set_message_interval(33, 10.0) for v in vehicles))
        lags: list[float] = []
        loop = asyncio.get_running_loop()
        end = loop.time() + 3.0
        while loop.time() < end:
            t = loop.time()
            await asyncio.sleep(0.01)
            lags.append(loop.time() - t - 0.01)
        counts = {v.system_id: v.state.time_boot_ms for v in vehicles}
        msgs = sum(c.stats.messages for c in hub.connections.values())
    assert max(lags) < 0.5
    assert all(tb is not None for tb in counts.values())
    assert msgs > 10 * 3 * 10  # ten vehicles really streamed during the measurement
