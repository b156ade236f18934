"""The real-SITL harness itself (arduplane_sitl.py): instances, ports, truth, merging."""

from __future__ import annotations

import math
from collections.abc import Callable

import pytest
from arduplane_sitl import (
    TRUTH_RATE_HZ,
    Home,
    SitlFleet,
    merge_truth,
    ports_of,
    reserve_instance,
)

from link.geo import GeoFrame, Origin

FRAME = GeoFrame(Origin(39.9, 32.8, 900.0))


def _row(uid: int, t: float, x: float, y: float) -> dict[str, object]:
    return {"t": t, "uavs": [{"id": uid, "x": x, "y": y, "alive": True, "mode": "GUIDED"}]}


def test_merge_truth_puts_each_instance_on_the_mission_clock() -> None:
    # uav 1 booted 100 s before the mission started, uav 2 40 s; uav 2 dies at mission t 5
    one = [_row(1, 100.0 + t, 25.0 * t, 0.0) for t in range(11)]
    two = [_row(2, 40.0 + t, 0.0, -10.0 * t) for t in range(6)]
    rows = merge_truth({1: one, 2: two}, {1: 100.0, 2: 40.0}, step_s=0.5)
    assert [r["t"] for r in rows] == [0.5 * k for k in range(21)]
    at = {r["t"]: {u["id"]: u for u in r["uavs"]} for r in rows}
    assert at[2.5][1]["x"] == pytest.approx(62.5)  # interpolated between samples
    assert at[2.5][2]["y"] == pytest.approx(-25.0)
    assert at[6.0][2]["alive"] and at[6.0][2]["y"] == pytest.approx(-50.0)  # held 1 s
    assert not at[6.5][2]["alive"] and not at[10.0][2]["alive"]
    assert all(at[t][1]["alive"] for t in at)


def test_merge_truth_leaves_out_vehicles_the_mission_never_clocked() -> None:
    rows = merge_truth({1: [_row(1, 5.0, 0.0, 0.0)], 3: [_row(3, 5.0, 1.0, 1.0)]}, {1: 5.0})
    assert {u["id"] for r in rows for u in r["uavs"]} == {1}


def test_reserved_instance_numbers_are_exclusive_and_their_ports_free() -> None:
    a, lock_a = reserve_instance()
    b, lock_b = reserve_instance()
    try:
        assert a != b
        assert set(ports_of(a)[0]).isdisjoint(ports_of(b)[0])
    finally:
        lock_a.close()
        lock_b.close()
    # released: the same number can be taken again
    c, lock_c = reserve_instance(first=a)
    lock_c.close()
    assert c == a


@pytest.mark.integration
def test_sitl_instances_boot_at_their_homes_with_their_system_ids(
    arduplane_sitl: Callable[..., SitlFleet],
) -> None:
    fleet = arduplane_sitl(FRAME, speedup=20)
    homes = [Home.local(FRAME, 1000.0, 2000.0, 45.0), Home.local(FRAME, -500.0, 300.0, 270.0)]
    a, b = fleet.start(homes)
    assert (a.sysid, b.sysid) == (1, 2)
    assert a.truth.target_system == 1 and b.truth.target_system == 2
    assert a.instance != b.instance and len({a.port, a.truth_port, b.port, b.truth_port}) == 4
    for inst, (x, y) in ((a, (1000.0, 2000.0)), (b, (-500.0, 300.0))):
        # truth at the rate asked for (a booting autopilot drops the first requests), on the
        # ground at home, disarmed
        rows = inst.truth.wait_for(
            lambda r: len(r) > 9 and r[-1]["t"] - r[-9]["t"] <= 2.4, 60.0, "at 4 Hz"
        )
        u = rows[-1]["uavs"][0]
        assert math.hypot(u["x"] - x, u["y"] - y) < 3.0, u
        assert abs(u["alt_m"]) < 3.0 and u["mode"] == "MANUAL"
        span = rows[-1]["t"] - rows[-9]["t"]
        assert span == pytest.approx(8 / TRUTH_RATE_HZ, rel=0.2)
    b.kill()
    assert b.proc.returncode == -9
    n, m = len(b.truth.rows()), len(a.truth.rows())
    a.truth.wait_for(lambda r: len(r) > m + 8, 30.0, "still recording")
    assert len(b.truth.rows()) == n  # nothing after the kill
    assert a.proc.poll() is None
