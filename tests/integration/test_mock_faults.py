"""Each fault of `uavplan-mock`, seen from a MAVLink client (and the ground-truth trace)."""

from __future__ import annotations

import itertools
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

pytestmark = pytest.mark.integration

GPI = "GLOBAL_POSITION_INT"


def _times_ms(msgs: list) -> list[int]:
    return [m.time_boot_ms for m in msgs if m.get_type() == GPI]


def test_kill_lose_uav_event_and_outage_silence_exactly_their_vehicles(
    mock, mav_client, tmp_path: Path
) -> None:
    scenario = tmp_path / "four.yaml"
    uav = "  - {{id: {i}, x: {x}, y: 1000, heading_deg: 0, speed_mps: 22, max_bank_deg: 30}}\n"
    uavs = "".join(uav.format(i=i, x=1000 * i) for i in (1, 2, 3, 4))
    scenario.write_text(
        "name: four\nduration_s: 600\nregion: {x_min: 0, y_min: 0, x_max: 9000, y_max: 9000}\n"
        f"uavs:\n{uavs}events:\n  - {{t_s: 10, lose_uav: 2}}\n",
        encoding="utf-8",
    )
    faults = ["--trace-interval", "0.5", "--outage", "3@10-30", "--kill", "4@20"]
    proc = mock(
        ["--scenario", str(scenario), "--speedup", "20", "--trace-interval", "0.5", *faults]
    )
    clients = [mav_client(proc.port(i)) for i in range(4)]
    for c in clients:
        c.wait_heartbeat()
    lines = proc.trace_until(42.0)
    got = [_times_ms(c.collect(1.0)) for c in clients]

    assert max(got[0]) >= 40_000  # the healthy vehicle keeps talking
    assert max(got[1]) <= 10_050  # lose_uav at 10 s: silent from then on
    assert max(got[3]) <= 20_050  # --kill 4@20
    # --outage 3@10-30: silent inside the window, back afterwards
    assert not [t for t in got[2] if 10_050 < t < 29_950]
    assert min(got[2]) < 10_000 and max(got[2]) >= 40_000
    hb = clients[2].recv("HEARTBEAT")
    assert hb.get_srcSystem() == 3

    alive = {u["id"]: u["alive"] for u in lines[-1]["uavs"]}
    assert alive == {1: True, 2: False, 3: True, 4: False}
    first_dead = min(ln["t"] for ln in lines if not ln["uavs"][1]["alive"])
    assert first_dead == pytest.approx(10.0, abs=0.51)


def test_loss_drops_about_that_fraction_of_outgoing_packets(mock, mav_client) -> None:
    proc = mock(["--vehicles", "1", "--airborne", "--speedup", "20", "--loss", "0.3"])
    c = mav_client(proc.port(0))
    c.wait_heartbeat()
    msgs = c.collect(2.0)
    seqs = [m.get_seq() for m in msgs]
    sent = sum((b - a) % 256 for a, b in itertools.pairwise(seqs))
    received = len(seqs) - 1
    assert sent > 500
    assert 1 - received / sent == pytest.approx(0.3, abs=0.06)


def test_latency_delays_every_answer_by_twice_the_one_way_delay(mock, mav_client) -> None:
    proc = mock(["--vehicles", "1", "--speedup", "5", "--latency", "300"])
    c = mav_client(proc.port(0))
    c.wait_heartbeat()
    rtts = []
    for _ in range(3):
        start = time.monotonic()
        ack = c.command_long(512, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        rtts.append(time.monotonic() - start)
        assert ack.result == 0
    assert min(rtts) >= 0.55  # 2 x 300 ms, less timer slack
    assert c.recv("AUTOPILOT_VERSION").capabilities & mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
