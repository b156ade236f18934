"""The mock's fence and rally lists: ArduPilot's mission protocol for their mission types.

One `FenceStore` per list: `FenceStore(clock)` holds the fence
(MAV_MISSION_TYPE_FENCE, the MAV_CMD_NAV_FENCE_* items), `FenceStore(clock,
MissionType.RALLY)` the rally points (MAV_CMD_NAV_RALLY_POINT, where RTL goes).

The transfer follows ArduPilot's MissionItemProtocol (GCS_MAVLink) as seen from
the wire:

- MISSION_COUNT(n): n = 0 clears the fence and ACKs ACCEPTED; more than
  `MAX_ITEMS` is NO_SPACE; otherwise the vehicle asks for item 0 with
  MISSION_REQUEST_INT. A COUNT during an upload from the same GCS restarts it;
  from another GCS it is DENIED.
- MISSION_ITEM_INT(seq): not the item asked for (a duplicate too) ->
  INVALID_SEQUENCE, the upload goes on; no upload under way -> ERROR; not a fence
  command -> UNSUPPORTED; a circle whose radius is not positive -> INVALID_PARAM1;
  latitude / longitude out of range -> INVALID_PARAM5_X / 6_Y. Each good item
  is followed by the request for the next, the last by MISSION_ACK ACCEPTED; the
  new list replaces the old one only then.
- Silence from the uploader: the request is repeated every `REREQUEST_S`, and
  after `UPLOAD_TIMEOUT_S` the upload is dropped with OPERATION_CANCELLED
  (seconds of the vehicle's clock, as ArduPilot's millis() in SITL).
- MISSION_REQUEST_LIST -> MISSION_COUNT; MISSION_REQUEST_INT(seq) -> the item
  (frame GLOBAL) or INVALID_SEQUENCE.

`exclusion_circles` gives the stored circles in local metres for the breach
check (`Plane::fence_check`: a breach is being inside an exclusion circle while
FENCE_ENABLE = 1 and FENCE_TYPE has the polygon bit).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mav

from sitl_mock.enums import FenceCmd, MavFrame, MissionResult, MissionType

RALLY_POINT = 5100
"""MAV_CMD_NAV_RALLY_POINT."""

MAX_ITEMS = 84
"""Fence items the mock stores (ArduPilot's limit depends on its storage)."""
REREQUEST_S = 1.0
"""Vehicle seconds without the requested item before it is asked for again."""
UPLOAD_TIMEOUT_S = 8.0
"""Vehicle seconds without any item before the upload is abandoned."""
_FRAMES = frozenset(
    {
        MavFrame.GLOBAL,
        MavFrame.GLOBAL_RELATIVE_ALT,
        MavFrame.GLOBAL_INT,
        MavFrame.GLOBAL_RELATIVE_ALT_INT,
    }
)


@dataclass(frozen=True)
class FenceItem:
    """One stored fence item."""

    command: int
    """A FenceCmd, or RALLY_POINT."""
    lat_e7: int
    lon_e7: int
    param1: float
    """Radius (circles, metres) or vertex count (polygons)."""
    alt_m: float = 0.0
    """Rally points: altitude above home, metres."""


@dataclass
class _Upload:
    peer: tuple[int, int]
    """(system, component) of the uploader."""
    count: int
    items: list[FenceItem]
    last_rx_s: float
    last_request_s: float


Reply = Callable[[Any], None]


class FenceStore:
    """The fence list of one vehicle and the state of an upload into it."""

    def __init__(
        self, clock: Callable[[], float], mission_type: MissionType = MissionType.FENCE
    ) -> None:
        self._now_s = clock
        self.mission_type = mission_type
        self.items: list[FenceItem] = []
        self.uploads = 0
        """Completed uploads."""
        self._upload: _Upload | None = None
        self._reply_to: Reply | None = None

    # -- messages from a GCS -------------------------------------------------------
    def on_count(self, msg: Any, reply: Reply) -> None:
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        if self._upload is not None and self._upload.peer != peer:
            reply(self._ack(peer, MissionResult.DENIED))
            return
        n = int(msg.count)
        self._upload = None
        if n == 0:
            self.items = []
            self.uploads += 1
            reply(self._ack(peer, MissionResult.ACCEPTED))
            return
        if n > MAX_ITEMS:
            reply(self._ack(peer, MissionResult.NO_SPACE))
            return
        now = self._now_s()
        self._upload = _Upload(peer, n, [], now, now)
        self._reply_to = reply
        reply(self._request(peer, 0))

    def on_item(self, msg: Any, reply: Reply) -> None:
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        up = self._upload
        if up is None or up.peer != peer:
            reply(self._ack(peer, MissionResult.ERROR))
            return
        if int(msg.seq) != len(up.items):
            reply(self._ack(peer, MissionResult.INVALID_SEQUENCE))  # duplicates too
            return
        item, result = self._parse(msg)
        if item is None:
            self._upload = None
            reply(self._ack(peer, result))
            return
        up.items.append(item)
        up.last_rx_s = up.last_request_s = self._now_s()
        if len(up.items) < up.count:
            reply(self._request(peer, len(up.items)))
            return
        self.items = up.items
        self.uploads += 1
        self._upload = None
        reply(self._ack(peer, MissionResult.ACCEPTED))

    def on_request_list(self, msg: Any, reply: Reply) -> None:
        reply(
            mav.MAVLink_mission_count_message(
                msg.get_srcSystem(), msg.get_srcComponent(), len(self.items), self.mission_type
            )
        )

    def on_request(self, msg: Any, reply: Reply) -> None:
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        seq = int(msg.seq)
        if not 0 <= seq < len(self.items):
            reply(self._ack(peer, MissionResult.INVALID_SEQUENCE))
            return
        it = self.items[seq]
        reply(
            mav.MAVLink_mission_item_int_message(
                peer[0],
                peer[1],
                seq,
                int(MavFrame.GLOBAL if it.command != RALLY_POINT else MavFrame.GLOBAL_RELATIVE_ALT),
                int(it.command),
                0,
                1,
                it.param1,
                0.0,
                0.0,
                0.0,
                it.lat_e7,
                it.lon_e7,
                it.alt_m,
                int(self.mission_type),
            )
        )

    # -- time --------------------------------------------------------------------------
    def update(self) -> None:
        """Re-request a late item; abandon an upload that fell silent."""
        up, reply = self._upload, self._reply_to
        if up is None or reply is None:
            return
        now = self._now_s()
        if now - up.last_rx_s > UPLOAD_TIMEOUT_S:
            self._upload = None
            reply(self._ack(up.peer, MissionResult.OPERATION_CANCELLED))
        elif now - up.last_request_s > REREQUEST_S:
            up.last_request_s = now
            reply(self._request(up.peer, len(up.items)))

    # -- geometry ---------------------------------------------------------------------
    def exclusion_circles(
        self, to_local: Callable[[float, float], tuple[float, float]]
    ) -> list[tuple[float, float, float]]:
        """The stored exclusion circles as (x_m, y_m, radius_m) in the local frame."""
        out = []
        for it in self.items:
            if it.command == FenceCmd.CIRCLE_EXCLUSION:
                x, y = to_local(it.lat_e7 / 1e7, it.lon_e7 / 1e7)
                out.append((x, y, it.param1))
        return out

    # -- helpers ------------------------------------------------------------------------
    def rally_points(
        self, to_local: Callable[[float, float], tuple[float, float]]
    ) -> list[tuple[float, float, float]]:
        """The stored rally points as (x_m, y_m, alt_m) in the local frame."""
        out = []
        for it in self.items:
            if it.command == RALLY_POINT:
                x, y = to_local(it.lat_e7 / 1e7, it.lon_e7 / 1e7)
                out.append((x, y, it.alt_m))
        return out

    def _parse(self, msg: Any) -> tuple[FenceItem | None, MissionResult]:
        cmd: int
        if self.mission_type == MissionType.RALLY:
            if int(msg.command) != RALLY_POINT:
                return None, MissionResult.UNSUPPORTED
            cmd = RALLY_POINT
        else:
            try:
                cmd = FenceCmd(int(msg.command))
            except ValueError:
                return None, MissionResult.UNSUPPORTED
        if int(msg.frame) not in _FRAMES:
            return None, MissionResult.UNSUPPORTED_FRAME
        if msg.get_type() == "MISSION_ITEM_INT":
            lat_e7, lon_e7 = int(msg.x), int(msg.y)
        else:
            lat_e7, lon_e7 = round(float(msg.x) * 1e7), round(float(msg.y) * 1e7)
        if not -900_000_000 <= lat_e7 <= 900_000_000:
            return None, MissionResult.INVALID_PARAM5_X
        if not -1_800_000_000 <= lon_e7 <= 1_800_000_000:
            return None, MissionResult.INVALID_PARAM6_Y
        p1 = float(msg.param1)
        circle = cmd in (FenceCmd.CIRCLE_EXCLUSION, FenceCmd.CIRCLE_INCLUSION)
        if not math.isfinite(p1) or (circle and p1 <= 0):
            return None, MissionResult.INVALID_PARAM1
        # Stored as a float32, as ArduPilot's AC_PolyFence_loader keeps circle radii.
        radius = float(struct.unpack("<f", struct.pack("<f", p1))[0])
        return FenceItem(cmd, lat_e7, lon_e7, radius, float(msg.z)), MissionResult.ACCEPTED

    def _ack(self, peer: tuple[int, int], result: MissionResult) -> Any:
        return mav.MAVLink_mission_ack_message(peer[0], peer[1], int(result), self.mission_type)

    def _request(self, peer: tuple[int, int], seq: int) -> Any:
        return mav.MAVLink_mission_request_int_message(peer[0], peer[1], seq, self.mission_type)
