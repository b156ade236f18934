"""The fence upload / read-back and the failsafe parameters, against a scripted fake vehicle."""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from link.autopilots.ardupilot_safety import (
    MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
    ArduPilotSafety,
    fence_items,
)
from link.codec import Encoder
from link.commands import CommandSender
from link.config import FailsafeConfig, FenceConfig, Fleet, load_fleet
from link.errors import ConfigError, MissionRejected, MissionTimeout, StartupError
from link.geo import GeoFrame, Origin
from link.mission_protocol import MissionClient, MissionItem, MissionResult, MissionType
from link.missionlog import MissionLog
from link.safety import (
    FenceCircle,
    SafetyPlan,
    SettingChange,
    failsafe_rally_point,
    hold_point,
    segment_clearance_m,
)
from planner.world import ForbiddenZone

ARDUPLANE_47 = {
    "MAV_GCS_SYSID": 255.0,
    "FS_SHORT_ACTN": 0.0,
    "FS_SHORT_TIMEOUT": 1.5,
    "FS_LONG_ACTN": 0.0,
    "FS_LONG_TIMEOUT": 5.0,
    "FS_GCS_ENABL": 0.0,
    "FENCE_TYPE": 7.0,
    "FENCE_ACTION": 0.0,
    "FENCE_ENABLE": 0.0,
}
"""An autopilot with ArduPlane's defaults (and a user's FENCE_TYPE / GCS id)."""

FRAME = GeoFrame(Origin(39.9, 32.8, 900.0))
"""The local frame the fake vehicles' positions are in (circle 1 is at its origin)."""
CIRCLES = (
    FenceCircle(1, 399_000_000, 328_000_000, 800.0),
    FenceCircle(2, 399_100_000, 328_200_000, 450.5),
)


class FakeAutopilot:
    """Answers the mission protocol and PARAM_* like ArduPilot, inside send().

    Knobs: `lose` (sequence numbers of items lost once on the way), `refuse`
    (a MISSION_ACK result for the first item), `cancel_first` (time the first
    upload out), `radius_error_m` (added to radii read back).
    """

    system_id = 1
    component_id = 1
    gcs_system_id = 255

    def __init__(self, params: dict[str, float] | None = None) -> None:
        self._gcs = Encoder(255, 190)
        self._veh = Encoder(1, 1)
        self.params = dict(ARDUPLANE_47 if params is None else params)
        self.fence: list[Any] = []
        self.lose: set[int] = set()
        self.refuse: int | None = None
        self.cancel_first = False
        self.radius_error_m = 0.0
        self.sent: list[Any] = []
        self._pending: list[Any] | None = None
        self._count = 0
        self._listeners: dict[str, list[Callable[[Any], None]]] = {}

    @property
    def mav(self) -> Any:
        return self._gcs.mav

    def add_listener(self, msg_type: str, fn: Callable[[Any], None]) -> Callable[[], None]:
        self._listeners.setdefault(msg_type, []).append(fn)
        return lambda: self._listeners[msg_type].remove(fn)

    def _emit(self, msg: Any) -> None:
        for fn in list(self._listeners.get(msg.get_type(), [])):
            fn(msg)

    def _ack(self, result: int) -> None:
        self._emit(self._veh.mav.mission_ack_encode(255, 190, result, MissionType.FENCE))

    def _request(self, seq: int) -> None:
        self._emit(self._veh.mav.mission_request_int_encode(255, 190, seq, MissionType.FENCE))

    def send(self, msg: Any) -> None:
        self.sent.append(msg)
        handler = getattr(self, "_on_" + msg.get_type().lower(), None)
        if handler is not None:
            handler(msg)

    def _on_mission_count(self, msg: Any) -> None:
        self._count, self._pending = int(msg.count), []
        if self._count == 0:
            self.fence, self._pending = [], None
            self._ack(MissionResult.ACCEPTED)
        else:
            self._request(0)

    def _on_mission_item_int(self, msg: Any) -> None:
        if msg.seq in self.lose:
            self.lose.discard(msg.seq)
            return
        if self.cancel_first:
            self.cancel_first, self._pending = False, None
            self._ack(MissionResult.OPERATION_CANCELLED)
            return
        if self.refuse is not None:
            self._pending = None
            self._ack(self.refuse)
            return
        if self._pending is None:
            self._ack(MissionResult.ERROR)
            return
        if msg.seq != len(self._pending):
            self._ack(MissionResult.INVALID_SEQUENCE)
            return
        self._pending.append(msg)
        if len(self._pending) < self._count:
            self._request(len(self._pending))
        else:
            self.fence, self._pending = self._pending, None
            self._ack(MissionResult.ACCEPTED)

    def _on_mission_request_list(self, msg: Any) -> None:
        self._emit(self._veh.mav.mission_count_encode(255, 190, len(self.fence), msg.mission_type))

    def _on_mission_request_int(self, msg: Any) -> None:
        it = self.fence[msg.seq]
        self._emit(
            self._veh.mav.mission_item_int_encode(
                255, 190, msg.seq, 0, it.command, 0, 1, it.param1 + self.radius_error_m,
                0, 0, 0, it.x, it.y, 0, MissionType.FENCE,
            )
        )  # fmt: skip

    def _value(self, name: str) -> None:
        self._emit(
            self._veh.mav.param_value_encode(
                name.encode(), self.params[name], 9, len(self.params), 0
            )
        )

    def _on_param_request_read(self, msg: Any) -> None:
        name = msg.param_id.rstrip("\x00")
        if name in self.params:  # an unknown name gets no answer, as on ArduPilot
            self._value(name)

    def _on_param_set(self, msg: Any) -> None:
        name = msg.param_id.rstrip("\x00")
        if name in self.params:
            self.params[name] = float(msg.param_value)
            self._value(name)


class _Vehicle:
    """The two things ArduPilotSafety uses of a link.vehicle.Vehicle."""

    def __init__(self, peer: FakeAutopilot, x_m: float = -50_000.0, y_m: float = 0.0) -> None:
        self.system_id = peer.system_id
        self.commands = CommandSender(peer, timeout_s=0.05, retries=2)
        self.frame = FRAME
        self.state = SimpleNamespace(has_position=True, x_m=x_m, y_m=y_m)
        """Where the aircraft is (local metres); a test may move it."""

    async def wait_until(self, predicate: Any, timeout_s: float) -> Any:
        deadline = asyncio.get_running_loop().time() + timeout_s
        while not predicate(self.state):
            if asyncio.get_running_loop().time() > deadline:
                raise TimeoutError
            await asyncio.sleep(0.01)
        return self.state


def safety(peer: FakeAutopilot, **plan: Any) -> ArduPilotSafety:
    p = SafetyPlan(
        plan.pop("fence", FenceConfig()),
        plan.pop("failsafe", FailsafeConfig()),
        plan.pop("circles", CIRCLES),
        255,
        **plan,
    )
    return ArduPilotSafety(_Vehicle(peer), p, MissionClient(peer, timeout_s=0.05, retries=3))  # type: ignore[arg-type]


def run(coro: Any) -> Any:
    return asyncio.run(coro)


def test_fence_upload_then_read_back_equals_what_was_sent() -> None:
    peer = FakeAutopilot()
    client = MissionClient(peer, timeout_s=0.05, retries=3)
    items = fence_items(CIRCLES)
    run(client.upload(MissionType.FENCE, items))
    assert run(client.download(MissionType.FENCE)) == items
    assert [m.get_type() for m in peer.sent][-1] == "MISSION_ACK"  # the download is closed
    assert client.resends == 0


def test_a_lost_item_is_resent_and_the_upload_completes() -> None:
    peer = FakeAutopilot()
    peer.lose = {1}
    client = MissionClient(peer, timeout_s=0.05, retries=3)
    run(client.upload(MissionType.FENCE, fence_items(CIRCLES)))
    assert client.resends == 1
    assert [it.param1 for it in run(client.download(MissionType.FENCE))] == [800.0, 450.5]


def test_an_upload_the_vehicle_cancelled_starts_again_from_the_count() -> None:
    peer = FakeAutopilot()
    peer.cancel_first = True
    client = MissionClient(peer, timeout_s=0.05, retries=3)
    run(client.upload(MissionType.FENCE, fence_items(CIRCLES)))
    counts = [m for m in peer.sent if m.get_type() == "MISSION_COUNT"]
    assert len(counts) == 2 and len(peer.fence) == 2


@pytest.mark.parametrize("result", [MissionResult.NO_SPACE, MissionResult.INVALID_PARAM1])
def test_a_refused_item_is_a_typed_error_carrying_the_result(result: MissionResult) -> None:
    peer = FakeAutopilot()
    peer.refuse = result
    with pytest.raises(MissionRejected) as err:
        run(
            MissionClient(peer, timeout_s=0.05, retries=3).upload(
                MissionType.FENCE, fence_items(CIRCLES)
            )
        )
    assert err.value.result == result and result.name in str(err.value)


def test_a_silent_vehicle_times_out_after_the_retries() -> None:
    peer = FakeAutopilot()
    peer.lose = {0, 1}
    peer.send = lambda msg: peer.sent.append(msg)  # type: ignore[method-assign]
    client = MissionClient(peer, timeout_s=0.02, retries=2)
    with pytest.raises(MissionTimeout, match="MISSION_COUNT after 3 send"):
        run(client.upload(MissionType.FENCE, fence_items(CIRCLES)))
    assert len(peer.sent) == 3


def test_a_fence_that_reads_back_different_fails_start_up_naming_the_item() -> None:
    peer = FakeAutopilot()
    peer.radius_error_m = 3.0
    with pytest.raises(StartupError, match=r"fence.*item 0: radius 803 m, sent 800 m"):
        run(safety(peer).apply())
    assert peer.params["FENCE_ENABLE"] == 0  # never enabled on a wrong fence


def test_apply_sets_fence_and_failsafe_and_keeps_every_previous_value() -> None:
    peer = FakeAutopilot()
    s = safety(peer, fence=FenceConfig(action="guided"))
    run(s.apply())
    assert [(c.name, c.previous, c.value) for c in s.changes] == [
        ("FENCE_TYPE", 7.0, 4.0),
        ("FENCE_ACTION", 0.0, 6.0),
        ("FENCE_ENABLE", 0.0, 1.0),
        ("MAV_GCS_SYSID", 255.0, 255.0),
        ("FS_SHORT_ACTN", 0.0, 1.0),
        ("FS_SHORT_TIMEOUT", 1.5, 1.5),
        ("FS_LONG_ACTN", 0.0, 1.0),
        ("FS_LONG_TIMEOUT", 5.0, 5.0),
        ("FS_GCS_ENABL", 0.0, 1.0),
    ]
    assert [it.command for it in peer.fence] == [MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION] * 2
    # the failsafe is switched on last, once its actions are in place
    sets = [m.param_id for m in peer.sent if m.get_type() == "PARAM_SET"]
    assert sets[-1] == "FS_GCS_ENABL" and sets.index("FENCE_ENABLE") > sets.index("FENCE_TYPE")


def test_fence_goes_on_only_once_the_aircraft_is_out_of_every_zone() -> None:
    # Enabled inside a circle, ArduPlane breaches at once and flies its FENCE_ACTION
    # (RTL straight across the other zones): the start-up waits for it to leave.
    peer = FakeAutopilot()
    s = safety(peer)
    vehicle = s.vehicle
    vehicle.state.x_m, vehicle.state.y_m = 100.0, 0.0  # inside circle 1 (800 m at the origin)
    enabled_at: list[float] = []

    async def fly_out_then_apply() -> None:
        async def fly_out() -> None:
            await asyncio.sleep(0.2)
            assert peer.params["FENCE_ENABLE"] == 0  # not while inside
            vehicle.state.x_m = 900.0
            enabled_at.append(vehicle.state.x_m)

        await asyncio.gather(fly_out(), s.apply())

    run(fly_out_then_apply())
    assert enabled_at == [900.0] and peer.params["FENCE_ENABLE"] == 1


def test_restore_writes_every_previous_value_back() -> None:
    peer = FakeAutopilot()
    s = safety(peer)
    run(s.apply())
    assert run(s.restore()) == []
    assert peer.params == ARDUPLANE_47
    assert s.changes == []
    sets = [m.param_id for m in peer.sent if m.get_type() == "PARAM_SET"]
    assert sets[-6] == "FS_GCS_ENABL"  # the failsafe is off before its actions change back


def test_a_second_start_up_keeps_the_owners_values_not_ours() -> None:
    peer = FakeAutopilot()
    s = safety(peer)
    run(s.apply())
    run(s.apply())  # a start-up retry reads our own values back
    assert {c.name: c.previous for c in s.changes}["FS_GCS_ENABL"] == 0.0
    run(s.restore())
    assert peer.params == ARDUPLANE_47


def test_a_resumed_gcs_restores_the_values_its_predecessor_recorded() -> None:
    peer = FakeAutopilot(dict(ARDUPLANE_47, FS_GCS_ENABL=1.0, FS_LONG_ACTN=1.0))
    s = safety(peer, previous=(("FS_GCS_ENABL", 0.0), ("FS_LONG_ACTN", 0.0)))
    run(s.apply())
    run(s.restore())
    assert peer.params["FS_GCS_ENABL"] == 0.0 and peer.params["FS_LONG_ACTN"] == 0.0


def test_before_ardupilot_4_7_the_gcs_id_is_sysid_mygcs() -> None:
    params = dict(ARDUPLANE_47)
    params["SYSID_MYGCS"] = params.pop("MAV_GCS_SYSID")
    peer = FakeAutopilot(params)
    s = safety(peer, fence=FenceConfig(enabled=False))
    run(s.apply())
    assert "SYSID_MYGCS" in {c.name for c in s.changes}
    assert peer.fence == []  # fence disabled: not touched


def test_an_autopilot_without_either_gcs_id_fails_start_up_naming_both() -> None:
    params = dict(ARDUPLANE_47)
    del params["MAV_GCS_SYSID"]
    with pytest.raises(StartupError, match="MAV_GCS_SYSID nor SYSID_MYGCS"):
        run(safety(FakeAutopilot(params)).apply())


def test_no_zones_clears_the_fence_and_leaves_it_disabled() -> None:
    peer = FakeAutopilot()
    peer.fence = [MissionItem(MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, 0, 100.0)]
    s = safety(peer, circles=(), failsafe=FailsafeConfig(enabled=False))
    run(s.apply())
    assert peer.fence == [] and s.changes == []


def test_a_vehicle_that_keeps_losing_step_ends_the_upload_after_the_retries() -> None:
    peer = FakeAutopilot()
    peer.refuse = MissionResult.ERROR  # every upload ends in ERROR
    client = MissionClient(peer, timeout_s=0.05, retries=2)
    with pytest.raises(MissionRejected, match="MAV_MISSION_ERROR"):
        run(client.upload(MissionType.FENCE, fence_items(CIRCLES)))
    assert sum(m.get_type() == "MISSION_COUNT" for m in peer.sent) == 3


FLEET = """
mission: s.yaml
vehicles:
  - {id: 1, connection: "tcp:127.0.0.1:5760", speed_mps: 25, max_bank_deg: 30, altitude_m: 150}
  - {id: 2, connection: "tcp:127.0.0.1:5770", speed_mps: 25, max_bank_deg: 30, altitude_m: 150,
     failsafe: {long_timeout_s: 20}, fence: {enabled: false}}
"""


def _fleet(tmp_path: Path, text: str) -> Fleet:
    (tmp_path / "s.yaml").write_text("name: x\n")
    (tmp_path / "fleet.yaml").write_text(text)
    return load_fleet(tmp_path / "fleet.yaml")


def test_fence_and_failsafe_are_on_by_default_and_a_vehicle_may_replace_them(
    tmp_path: Path,
) -> None:
    fleet = _fleet(tmp_path, FLEET)
    v1, v2 = fleet.vehicles
    assert fleet.fence_for(v1).enabled and fleet.fence_for(v1).action == "rtl"
    assert fleet.failsafe_for(v1).enabled and fleet.failsafe_for(v1).long_action == "rtl"
    assert fleet.failsafe_for(v1).long_timeout_s == 5.0
    assert not fleet.fence_for(v2).enabled and fleet.failsafe_for(v2).long_timeout_s == 20


def test_long_action_continue_is_refused_with_the_reason(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"failsafe.long_action: continue keeps a GUIDED"):
        _fleet(tmp_path, FLEET + "failsafe: {long_action: continue}\n")


def test_plan_turns_zones_into_circles_with_the_margin(tmp_path: Path) -> None:
    fleet = _fleet(tmp_path, FLEET + "fence: {margin_m: 25}\n")
    frame = GeoFrame(Origin(39.9, 32.8, 900.0))
    plan = SafetyPlan.for_vehicle(
        fleet, fleet.vehicles[0], [ForbiddenZone(7, 0.0, 1000.0, 800.0)], frame
    )
    (c,) = plan.circles
    assert c.zone_id == 7 and c.radius_m == 825.0 and plan.gcs_system_id == 255
    assert frame.to_local(c.lat_e7 / 1e7, c.lon_e7 / 1e7) == pytest.approx((0.0, 1000.0), abs=0.02)


def test_mission_record_keeps_the_first_previous_value_and_marks_the_restore(
    tmp_path: Path,
) -> None:
    log = MissionLog.open(tmp_path, name="m", scenario_path="s", fleet_path="f")
    log.add_settings(1, [SettingChange("FS_GCS_ENABL", 0.0, 1.0)])
    log.add_settings(1, [SettingChange("FS_GCS_ENABL", 1.0, 1.0)])  # a second start-up
    (rec,) = log.settings(1)
    assert (rec.name, rec.previous, rec.value, rec.restored_wall_s) == (
        "FS_GCS_ENABL",
        0.0,
        1.0,
        None,
    )
    log.mark_restored(1)
    log.close()
    again = MissionLog.open(tmp_path, name="m", scenario_path="s", fleet_path="f")
    assert again.resumed and again.settings(1)[0].restored_wall_s is not None
    again.close()


ZONE = np.array([[0.0, 0.0, 700.0]])


def test_rally_point_far_from_the_zones_is_the_vehicle_itself() -> None:
    assert failsafe_rally_point(3000.0, 0.0, 0.0, 150.0, ZONE, drift_m=250.0) == (3000.0, 0.0)


def test_rally_point_near_a_zone_is_a_clear_loiter_centre_reached_without_crossing_it() -> None:
    r = 150.0
    # 200 m outside the zone, flying north along its east side
    point = failsafe_rally_point(900.0, 0.0, 0.0, r, ZONE, drift_m=250.0)
    assert point is not None and point != (900.0, 0.0)
    x, y = point
    assert math.hypot(x, y) - 700.0 >= r + 0.3 * r - 1e-6  # the whole loiter keeps the margin
    assert segment_clearance_m(900.0, 0.0, x, y, ZONE) >= 0.3 * r - 1e-6
    # the straight line home from there would cut the zone: what RTL would fly without it
    assert segment_clearance_m(900.0, 0.0, -1500.0, 0.0, ZONE) < 0


def test_hold_far_from_the_zones_circles_where_the_vehicle_is() -> None:
    assert hold_point(3000.0, 0.0, 0.0, 150.0, ZONE) == (3000.0, 0.0)


def test_hold_near_a_zone_is_the_rally_points_clear_loiter_centre() -> None:
    assert hold_point(900.0, 0.0, 0.0, 150.0, ZONE) == failsafe_rally_point(
        900.0, 0.0, 0.0, 150.0, ZONE, drift_m=0.0
    )


def _loiter_clearance(x: float, y: float, zones: np.ndarray) -> float:
    return float((np.hypot(zones[:, 0] - x, zones[:, 1] - y) - zones[:, 2]).min())


def test_hold_found_inside_a_zone_is_the_nearest_way_out() -> None:
    # A vehicle that flew its own mode into the zone before the GCS took it (seen in a
    # bad-link mission: about 300 m deep when GUIDED came, and the hold circled it there).
    r = 180.0
    x0, y0 = -77.0, 197.0  # 488 m inside the 700 m zone, heading south-east (deeper in)
    point = hold_point(x0, y0, 152.0, r, ZONE)
    assert point is not None
    x, y = point
    assert _loiter_clearance(x, y, ZONE) >= 2.0 * r + 0.3 * r - 1e-6  # LOITER there is clear
    # the way out, not across the zone: on the vehicle's side, about the loiter reach past the edge
    assert (x * x0 + y * y0) > 0.0
    assert math.hypot(x - x0, y - y0) <= (700.0 - math.hypot(x0, y0)) + 2.0 * r + 0.3 * r + 2.0


def test_hold_inside_a_zone_turns_away_from_a_zone_next_to_it() -> None:
    r = 150.0
    zones = np.array([[0.0, 0.0, 700.0], [0.0, 1400.0, 500.0]])
    # straight out of zone 1 (north) leads into zone 2
    point = hold_point(0.0, 600.0, 0.0, r, zones)
    assert point is not None
    x, y = point
    assert _loiter_clearance(x, y, zones) >= 2.0 * r + 0.3 * r - 1e-6
    assert segment_clearance_m(0.0, 600.0, x, y, zones[1:]) > 0.0
    assert abs(x) > 100.0  # turned off the straight-north ray


def test_hold_is_none_when_no_way_out_is_clear() -> None:
    # walled in: zone 1 inside a ring of zones closer than a loiter's reach
    ring = [[1100.0 * math.cos(a), 1100.0 * math.sin(a), 500.0] for a in np.linspace(0, 6.2, 12)]
    zones = np.array([[0.0, 0.0, 700.0], *ring])
    assert hold_point(0.0, 300.0, 0.0, 150.0, zones) is None
