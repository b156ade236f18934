"""uavplan-mock's fence store and GCS failsafe, driven message by message on a fake clock."""

from __future__ import annotations

from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from sitl_mock.enums import LongAction, MissionResult, MissionType, PlaneMode
from sitl_mock.failsafe import Safety, long_action_mode
from sitl_mock.fence import REREQUEST_S, UPLOAD_TIMEOUT_S, FenceStore
from sitl_mock.params import ParamTable
from sitl_mock.vehicle import MockVehicle, Spawn

GCS = mav.MAVLink(None, srcSystem=255, srcComponent=190)


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def _msg(m: Any) -> Any:
    """A message as the mock receives it: packed by the GCS, parsed back."""
    return mav.MAVLink(None).decode(bytearray(m.pack(GCS)))


def item(seq: int, command: int = 5004, radius: float = 500.0, lat: int = 399_000_000) -> Any:
    return _msg(
        GCS.mission_item_int_encode(
            1, 1, seq, 0, command, 0, 1, radius, 0, 0, 0, lat, 328_000_000, 0, MissionType.FENCE
        )
    )


def count(n: int) -> Any:
    return _msg(GCS.mission_count_encode(1, 1, n, MissionType.FENCE))


def acks(out: list[Any]) -> list[int]:
    return [int(m.type) for m in out if m.get_type() == "MISSION_ACK"]


def test_fence_upload_stores_the_items_only_once_complete() -> None:
    store, out = FenceStore(Clock()), []
    store.on_count(count(2), out.append)
    store.on_item(item(0), out.append)
    assert store.items == [] and out[-1].get_type() == "MISSION_REQUEST_INT" and out[-1].seq == 1
    store.on_item(item(1, radius=700.25), out.append)
    assert acks(out) == [MissionResult.ACCEPTED]
    assert [it.param1 for it in store.items] == [500.0, 700.25]


@pytest.mark.parametrize(
    ("bad", "result"),
    [
        (item(0, command=16), MissionResult.UNSUPPORTED),
        (item(0, radius=0.0), MissionResult.INVALID_PARAM1),
        (item(0, lat=950_000_000), MissionResult.INVALID_PARAM5_X),
        (item(1), MissionResult.INVALID_SEQUENCE),
    ],
)
def test_bad_fence_items_get_ardupilots_mission_results(bad: Any, result: int) -> None:
    store, out = FenceStore(Clock()), []
    store.on_count(count(2), out.append)
    store.on_item(bad, out.append)
    assert acks(out) == [result] and store.items == []


def test_a_silent_uploader_is_asked_again_then_cancelled_on_the_vehicle_clock() -> None:
    clock = Clock()
    store, out = FenceStore(clock), []
    store.on_count(count(1), out.append)
    clock.t = REREQUEST_S + 0.1
    store.update()
    assert [m.get_type() for m in out] == ["MISSION_REQUEST_INT"] * 2
    clock.t = UPLOAD_TIMEOUT_S + 0.2
    store.update()
    assert acks(out) == [MissionResult.OPERATION_CANCELLED]
    store.on_item(item(0), out.append)  # too late: no upload under way
    assert acks(out)[-1] == MissionResult.ERROR


def _flying(mode: PlaneMode = PlaneMode.GUIDED, **params: float) -> tuple[Safety, Clock]:
    clock = Clock()
    v = MockVehicle(0, Spawn(1, 0.0, 0.0, 0.0, 22.0, 45.0, airborne=True), ParamTable(params))
    v.set_mode(mode)
    return Safety(v, FenceStore(clock), lambda lat, lon: (0.0, 0.0), clock), clock


def test_silent_gcs_means_the_long_action_after_fs_long_timeout_with_no_circle_before() -> None:
    safety, clock = _flying(FS_GCS_ENABL=1, FS_LONG_ACTN=1, FS_LONG_TIMEOUT=5, FS_SHORT_ACTN=1)
    safety.heard(255)
    modes = []
    for i in range(1, 121):  # 6 s at the 0.05 s physics step
        clock.t = i * 0.05
        safety.check()
        modes.append((clock.t, safety.vehicle.mode))
    changed = [(t, m) for t, m in modes if m != PlaneMode.GUIDED]
    assert changed[0][1] == PlaneMode.RTL and 5.0 < changed[0][0] <= 5.1
    assert PlaneMode.CIRCLE not in {m for _, m in modes}
    assert safety.events[0][1] == "GCS Failsafe On: switched to RTL"


def test_failsafe_needs_the_gcs_heard_once_from_mav_gcs_sysid_and_enabled() -> None:
    safety, clock = _flying(FS_GCS_ENABL=1, FS_LONG_ACTN=1, MAV_GCS_SYSID=200)
    safety.heard(255)  # not our GCS
    clock.t = 60.0
    safety.check()
    assert safety.vehicle.mode == PlaneMode.GUIDED
    off, clock = _flying(FS_GCS_ENABL=0, FS_LONG_ACTN=1)
    off.heard(255)
    clock.t = 60.0
    off.check()
    assert off.vehicle.mode == PlaneMode.GUIDED


def test_gcs_back_clears_the_failsafe_and_leaves_the_mode() -> None:
    safety, clock = _flying(FS_GCS_ENABL=1, FS_LONG_ACTN=1)
    safety.heard(255)
    clock.t = 6.0
    safety.check()
    clock.t = 6.5
    safety.heard(255)
    safety.check()
    assert not safety.in_gcs_failsafe and safety.vehicle.mode == PlaneMode.RTL


@pytest.mark.parametrize(
    ("mode", "action", "expected"),
    [
        (PlaneMode.GUIDED, LongAction.CONTINUE, None),  # the fly-away
        (PlaneMode.GUIDED, LongAction.RTL, PlaneMode.RTL),
        (PlaneMode.GUIDED, LongAction.GLIDE, PlaneMode.FBWA),
        (PlaneMode.CRUISE, LongAction.CONTINUE, PlaneMode.RTL),
        (PlaneMode.CIRCLE, LongAction.AUTO, PlaneMode.AUTO),
        (PlaneMode.RTL, LongAction.RTL, None),
    ],
)
def test_long_action_follows_failsafe_long_on_event(
    mode: PlaneMode, action: LongAction, expected: PlaneMode | None
) -> None:
    assert long_action_mode(mode, action) == expected


def test_entering_an_exclusion_circle_with_the_fence_on_is_a_breach_acted_on_once() -> None:
    clock = Clock()
    v = MockVehicle(0, Spawn(1, 0.0, 0.0, 90.0, 22.0, 45.0, airborne=True), ParamTable())
    v.set_mode(PlaneMode.GUIDED)
    store = FenceStore(clock)
    store.on_count(count(1), lambda m: None)
    store.on_item(item(0, radius=100.0), lambda m: None)
    safety = Safety(v, store, lambda lat, lon: (150.0, 0.0), clock)
    assert safety.check() == []  # fence off (FENCE_ENABLE 0)
    v.params.set("FENCE_ENABLE", 1)
    assert safety.check() == [] and v.mode == PlaneMode.GUIDED  # 150 m from the centre
    v.x_m = 90.0
    assert safety.check() == ["Polygon fence breached, now RTL"]
    v.set_mode(PlaneMode.GUIDED)
    assert safety.check() == [] and v.mode == PlaneMode.GUIDED  # the same breach
