"""link.vehicle: telemetry -> state, and liveness judged on the vehicle's (scaled) clock."""

from __future__ import annotations

import asyncio
import logging
import math
from typing import Any

import pytest

from link.codec import CodecStats, Decoder, Encoder, dialect
from link.geo import GeoFrame, Origin
from link.vehicle import EventKind, Vehicle, VehicleEvent

ORIGIN = Origin(39.9, 32.8, 900.0)


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


class FakeConn:
    system_id = 255

    def __init__(self) -> None:
        self.enc = Encoder(255, 190)
        self.sink: Any = None
        self.sent: list[Any] = []

    @property
    def mav(self) -> Any:
        return self.enc.mav

    def attach(self, system_id: int, sink: Any) -> None:
        self.sink = sink

    def send(self, msg: Any, system_id: int | None = None) -> None:
        self.enc.encode(msg)  # as MavConnection does: packs the wire bytes into msg
        self.sent.append(msg)


class Sim:
    """A scripted vehicle whose clock runs `rate` times faster than the fake host clock."""

    def __init__(self, rate: float = 1.0) -> None:
        self.clock = FakeClock()
        self.conn = FakeConn()
        self.events: list[VehicleEvent] = []
        self.v = Vehicle(
            1,
            self.conn,
            GeoFrame(ORIGIN),
            heartbeat_timeout_s=3.0,
            on_event=self.events.append,
            clock=self.clock,
        )
        self.rate = rate
        self.boot_ms = 0
        self.enc = Encoder(1, 1)
        self.dec = Decoder(CodecStats())
        self.frame = GeoFrame(ORIGIN)

    def feed(self, msg: Any) -> None:
        for m in self.dec.decode(self.enc.encode(msg)):
            self.conn.sink(m)

    def heartbeat(self, mode: int = 15, armed: bool = True) -> None:
        base = dialect.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (
            dialect.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0
        )
        self.feed(
            self.enc.mav.heartbeat_encode(
                dialect.MAV_TYPE_FIXED_WING, dialect.MAV_AUTOPILOT_ARDUPILOTMEGA, base, mode, 4
            )
        )

    def position(self, x: float, y: float, alt: float, vn: float, ve: float) -> None:
        lat, lon = self.frame.to_geodetic(x, y)
        self.feed(
            self.enc.mav.global_position_int_encode(
                self.boot_ms,
                round(lat * 1e7),
                round(lon * 1e7),
                round((alt + 900) * 1000),
                round(alt * 1000),
                round(vn * 100),
                round(ve * 100),
                0,
                65535,
            )
        )

    def advance(self, host_s: float, *, talk: bool = True) -> None:
        """Move host time on; the vehicle sends a heartbeat every vehicle second if talking."""
        step_s = 0.1 / self.rate  # 0.1 s of vehicle time per step
        n = round(host_s / step_s)
        for _ in range(n):
            self.clock.t += step_s
            before = self.boot_ms
            self.boot_ms += round(step_s * self.rate * 1000)
            if talk:
                self.position(0, 0, 100, 20, 0)
                if self.boot_ms // 1000 != before // 1000:
                    self.heartbeat()
            self.v.check_liveness()


def test_telemetry_becomes_local_state_with_course_from_velocity() -> None:
    s = Sim()
    s.heartbeat(mode=12, armed=True)
    s.boot_ms = 4242
    s.position(1500.0, -800.0, 120.0, vn=-10.0, ve=10.0)
    st = s.v.state
    assert st.x_m == pytest.approx(1500.0, abs=0.05) and st.y_m == pytest.approx(-800.0, abs=0.05)
    assert st.alt_m == pytest.approx(120.0)
    assert st.course_deg == pytest.approx(135.0, abs=0.01)
    assert st.groundspeed_mps == pytest.approx(math.hypot(10, 10), abs=0.01)
    assert (st.mode, st.armed, st.time_boot_ms) == (12, True, 4242)


def test_every_position_report_is_kept_until_taken_with_its_vehicle_time() -> None:
    s = Sim()
    s.heartbeat()
    for k in range(5):
        s.boot_ms = 1000 + 200 * k
        s.position(100.0 * k, 50.0, 100.0, vn=0.0, ve=20.0)
    got = s.v.take_positions()
    assert [t for t, _, _ in got] == [1.0, 1.2, 1.4, 1.6, 1.8]
    assert [x for _, x, _ in got] == pytest.approx([0.0, 100.0, 200.0, 300.0, 400.0], abs=0.05)
    assert s.v.state.x_m == pytest.approx(400.0, abs=0.05)  # the state has only the latest
    assert s.v.take_positions() == []


@pytest.mark.parametrize("rate", [1.0, 10.0, 50.0])
def test_silence_is_judged_on_the_vehicle_clock_at_any_speedup(rate: float) -> None:
    s = Sim(rate)
    s.heartbeat()
    s.advance(3.0 / rate * 4 + 2.0)  # long enough to measure the clock rate
    assert s.v.alive and s.v.clock_rate == pytest.approx(rate, rel=0.05)
    s.advance(2.5 / rate, talk=False)
    assert s.v.alive, "2.5 vehicle-seconds of silence is within the 3 s timeout"
    s.advance(1.0 / rate, talk=False)
    assert not s.v.alive and not s.v.state.alive
    lost = [e for e in s.events if e.kind is EventKind.LOST]
    assert len(lost) == 1 and 3.0 <= lost[0].silence_s <= 3.2


def test_a_vehicle_that_speaks_again_rejoins_once() -> None:
    s = Sim(10.0)
    s.heartbeat()
    s.advance(3.0)
    s.advance(1.0, talk=False)
    s.advance(1.0)
    kinds = [e.kind for e in s.events]
    assert kinds == [EventKind.FIRST_HEARTBEAT, EventKind.LOST, EventKind.REJOINED]
    rejoin = s.events[-1]
    assert rejoin.silence_s == pytest.approx(10.0, abs=1.5)
    assert s.v.alive


def test_mode_changes_are_events() -> None:
    s = Sim()
    s.heartbeat(mode=13)
    s.heartbeat(mode=15)
    ev = s.events[-1]
    assert ev.kind is EventKind.MODE_CHANGED and (ev.previous_mode, ev.mode) == (13, 15)


def test_heartbeats_from_other_components_do_not_keep_a_vehicle_alive() -> None:
    s = Sim()
    cam = Encoder(1, 100)
    hb = cam.mav.heartbeat_encode(dialect.MAV_TYPE_CAMERA, dialect.MAV_AUTOPILOT_INVALID, 0, 0, 4)
    for m in s.dec.decode(cam.encode(hb)):
        s.conn.sink(m)
    assert not s.v.alive and s.v.state.mode is None


async def test_wait_until_resolves_on_a_later_message() -> None:
    s = Sim()
    s.heartbeat(mode=13)
    task = asyncio.create_task(s.v.wait_until(lambda st: st.mode == 15, 5.0))
    await asyncio.sleep(0)
    s.heartbeat(mode=15)
    assert (await task).mode == 15


def test_a_failing_listener_is_contained_and_logged(caplog: pytest.LogCaptureFixture) -> None:
    s = Sim()

    def boom(_msg: Any) -> None:
        raise RuntimeError("listener bug")

    s.v.add_listener("HEARTBEAT", boom)
    with caplog.at_level(logging.ERROR, logger="link.vehicle"):
        s.heartbeat(mode=15)
    assert s.v.state.mode == 15 and s.v.handler_errors == 1
    assert "listener bug" in caplog.text


def test_taps_see_every_frame_in_and_out_with_its_wire_bytes() -> None:
    s = Sim()
    seen: list[tuple[bool, str, int]] = []
    s.v.add_tap(lambda out, m: seen.append((out, m.get_type(), len(m.get_msgbuf()))))
    s.heartbeat()
    s.v.send(s.v.mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    assert [(o, t) for o, t, _ in seen] == [(False, "HEARTBEAT"), (True, "COMMAND_LONG")]
    assert all(n > 10 for _, _, n in seen)
