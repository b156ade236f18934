"""ArduPlane's GCS failsafe and fence breach reaction, on the mock's clock.

From ArduPlane's source:

- GCS tracking (GCS_Common `handle_heartbeat`): a HEARTBEAT whose system id is
  MAV_GCS_SYSID stamps "GCS last seen"; nothing else does.
- `Plane::check_long_failsafe` (run at 3 Hz; here every physics step): with
  FS_GCS_ENABL = 1 (or 2; 3 only in AUTO), the GCS seen at least once, and more
  than FS_LONG_TIMEOUT seconds since it was, `failsafe_long_on_event` runs once.
  Once the GCS is heard again within the timeout (FS_SHORT_TIMEOUT when a short
  action is set) the failsafe clears and the mode stays as it is.
- There is no short GCS failsafe: `check_short_failsafe` acts on RC loss only,
  and the mock has no RC. So a vehicle in GUIDED goes straight to the long
  action, with no CIRCLE before it — what real ArduPlane 4.7 SITL showed with
  FS_LONG_TIMEOUT = 5 (GUIDED -> RTL; its "about 4 s" is counted from a GCS
  heartbeat stop that came up to one heartbeat period after the last one heard).
- `failsafe_long_on_event`: from MANUAL, STABILIZE, FBWA/B, CRUISE, TRAINING,
  ACRO, AUTOTUNE, CIRCLE, LOITER and TAKEOFF (not during its first climb):
  glide (2) -> FBWA here (no GLIDE mode in the mock), parachute (3) -> nothing,
  auto (4) -> AUTO, autoland (5) and everything else -> RTL. From GUIDED and
  AUTO: 1 and 5 -> RTL, 2 -> FBWA, 4 -> AUTO, 0 (continue) and 3 -> no change.
  From RTL: 4 -> AUTO, else no change.
- `Plane::fence_check`: armed and flying, FENCE_ENABLE = 1 and FENCE_TYPE with
  the polygon bit; being inside an exclusion circle is a breach, acted on when
  it starts: FENCE_ACTION 1 -> RTL, 6 / 7 -> GUIDED to home (the return point
  when there is no inclusion fence), 0 -> report only.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from sitl_mock.enums import (
    FENCE_TYPE_POLYGON,
    FS_GCS_DISABLED,
    FS_GCS_HB_AUTO,
    FenceAction,
    LongAction,
    PlaneMode,
)
from sitl_mock.fence import FenceStore
from sitl_mock.vehicle import MockVehicle

_FROM_PILOT_MODES = frozenset(
    {
        PlaneMode.MANUAL,
        PlaneMode.STABILIZE,
        PlaneMode.ACRO,
        PlaneMode.FBWA,
        PlaneMode.AUTOTUNE,
        PlaneMode.FBWB,
        PlaneMode.CRUISE,
        PlaneMode.TRAINING,
        PlaneMode.CIRCLE,
        PlaneMode.LOITER,
        PlaneMode.TAKEOFF,
    }
)
_SHORT_ACTION_DISABLED = 3


def long_action_mode(mode: PlaneMode, action: int) -> PlaneMode | None:
    """The mode `failsafe_long_on_event` switches to from `mode` (None: no change)."""
    if mode in _FROM_PILOT_MODES:
        if action == LongAction.GLIDE:
            return PlaneMode.FBWA
        if action == LongAction.PARACHUTE:
            return None
        if action == LongAction.AUTO:
            return PlaneMode.AUTO
        return PlaneMode.RTL
    if mode in (PlaneMode.GUIDED, PlaneMode.AUTO):
        if action in (LongAction.RTL, LongAction.AUTOLAND):
            return PlaneMode.RTL
        if action == LongAction.GLIDE:
            return PlaneMode.FBWA
        if action == LongAction.AUTO:
            return None if mode == PlaneMode.AUTO else PlaneMode.AUTO
        return None
    if mode == PlaneMode.RTL and action == LongAction.AUTO:
        return PlaneMode.AUTO
    return None


class Safety:
    """GCS failsafe and fence breaches of one vehicle; `check` once per physics step."""

    def __init__(
        self,
        vehicle: MockVehicle,
        fence: FenceStore,
        to_local: Callable[[float, float], tuple[float, float]],
        clock: Callable[[], float],
    ) -> None:
        self.vehicle = vehicle
        self.fence = fence
        self._to_local = to_local
        self._now_s = clock
        self.gcs_last_seen_s: float | None = None
        self.in_gcs_failsafe = False
        self.breached = False
        self.events: list[tuple[float, str]] = []
        """(time, text) of every failsafe and breach, as the vehicle announced them."""
        self._circles_key: tuple[int, int] = (-1, -1)
        self._circles: list[tuple[float, float, float]] = []

    def heard(self, system_id: int) -> None:
        """A HEARTBEAT from `system_id` arrived."""
        if system_id == int(self.vehicle.params["MAV_GCS_SYSID"]):
            self.gcs_last_seen_s = self._now_s()

    def check(self) -> list[str]:
        """Run both checks; the STATUSTEXTs the vehicle sends about what happened."""
        if not self.vehicle.alive:
            return []
        return self._gcs_failsafe() + self._fence()

    def _gcs_failsafe(self) -> list[str]:
        v, p = self.vehicle, self.vehicle.params
        enabled = int(p["FS_GCS_ENABL"])
        if self.gcs_last_seen_s is None or enabled == FS_GCS_DISABLED:
            return []
        silence = self._now_s() - self.gcs_last_seen_s
        if self.in_gcs_failsafe:
            short_set = int(p["FS_SHORT_ACTN"]) != _SHORT_ACTION_DISABLED
            clear_s = float(p["FS_SHORT_TIMEOUT"] if short_set else p["FS_LONG_TIMEOUT"])
            if silence < clear_s:
                self.in_gcs_failsafe = False
                return self._say("GCS Failsafe Cleared")
            return []
        if v.on_ground or silence <= float(p["FS_LONG_TIMEOUT"]):
            return []
        if enabled == FS_GCS_HB_AUTO and v.mode != PlaneMode.AUTO:
            return []
        if v.mode == PlaneMode.TAKEOFF and v.takeoff_start is not None:
            return []  # not during the initial climb; checked again afterwards
        self.in_gcs_failsafe = True
        new = long_action_mode(v.mode, int(p["FS_LONG_ACTN"]))
        if new is not None:
            v.set_mode(new)
        return self._say(f"GCS Failsafe On: switched to {v.mode.name}")

    def _fence(self) -> list[str]:
        v, p = self.vehicle, self.vehicle.params
        on = int(p["FENCE_ENABLE"]) == 1 and int(p["FENCE_TYPE"]) & FENCE_TYPE_POLYGON
        if not on or not v.armed or v.on_ground:
            self.breached = False
            return []
        inside = any(math.hypot(v.x_m - x, v.y_m - y) < r for x, y, r in self._local_circles())
        if not inside:
            self.breached = False
            return []
        if self.breached:
            return []
        self.breached = True
        action = int(p["FENCE_ACTION"])
        if action == FenceAction.RTL:
            v.set_mode(PlaneMode.RTL)
        elif action in (FenceAction.GUIDED, FenceAction.GUIDED_THROTTLE_PASS):
            v.set_mode(PlaneMode.GUIDED)
            v.guided_point(v.home_x_m, v.home_y_m, float(p["RTL_ALTITUDE"]), None, None)
        return self._say(f"Polygon fence breached, now {v.mode.name}")

    def _local_circles(self) -> list[tuple[float, float, float]]:
        key = (self.fence.uploads, len(self.fence.items))
        if key != self._circles_key:
            self._circles = self.fence.exclusion_circles(self._to_local)
            self._circles_key = key
        return self._circles

    def _say(self, text: str) -> list[str]:
        self.events.append((self._now_s(), text))
        return [text]
