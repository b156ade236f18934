"""The MAVLink mission protocol (https://mavlink.io/en/services/mission.html), GCS side.

Used for the fence (MAV_MISSION_TYPE_FENCE); the same exchange carries rally
points and missions. Written by hand because pymavlink offers only `mavutil`'s
blocking helpers (STYLE 2); the messages are pymavlink's.

Upload (`MissionClient.upload`):

    GCS  MISSION_COUNT(n) ->
         <- MISSION_REQUEST_INT(seq)     (or the older MISSION_REQUEST)
    GCS  MISSION_ITEM_INT(seq) ->         ... once per request, duplicates re-answered
         <- MISSION_ACK(result)          ACCEPTED after the last item

Download (`MissionClient.download`):

    GCS  MISSION_REQUEST_LIST ->
         <- MISSION_COUNT(n)
    GCS  MISSION_REQUEST_INT(seq) ->     for seq in 0..n-1
         <- MISSION_ITEM_INT(seq)
    GCS  MISSION_ACK(ACCEPTED) ->

Every wait is registered before its request is sent (STYLE 4). A wait that
expires (host seconds) resends what was sent last — the count before any
request came, else the latest item; the request list or the item request when
downloading — at most `retries` times in a row, then `MissionTimeout`. A
MISSION_ACK that refuses the items (NO_SPACE, UNSUPPORTED, INVALID_PARAMn,
DENIED, ...) ends the transfer with `MissionRejected`. The ACKs that mean the
two sides lost step do not: INVALID_SEQUENCE, which ArduPilot sends for a
duplicate item (asked for twice, sent twice), is ignored; OPERATION_CANCELLED
(ArduPilot timed the upload out after 8 s of its clock, little host time at a
speedup) and ERROR (an item arriving after that) restart the upload from the
count, within the same retry budget, and the answers to the old upload are
ignored until the vehicle asks for an item again. ACKs before the
MISSION_COUNT of a download are left over from the upload before it.
Transfers of one mission type to one vehicle are serialised.
"""

from __future__ import annotations

import asyncio
import logging
from collections import defaultdict
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import IntEnum
from typing import Any

from link.commands import CommandPeer
from link.errors import MissionError, MissionRejected, MissionTimeout

log = logging.getLogger(__name__)


class MissionType(IntEnum):
    """MAV_MISSION_TYPE."""

    MISSION = 0
    FENCE = 1
    RALLY = 2


class MissionResult(IntEnum):
    """MAV_MISSION_RESULT (MISSION_ACK.type)."""

    ACCEPTED = 0
    ERROR = 1
    UNSUPPORTED_FRAME = 2
    UNSUPPORTED = 3
    NO_SPACE = 4
    INVALID = 5
    INVALID_PARAM1 = 6
    INVALID_PARAM2 = 7
    INVALID_PARAM3 = 8
    INVALID_PARAM4 = 9
    INVALID_PARAM5_X = 10
    INVALID_PARAM6_Y = 11
    INVALID_PARAM7 = 12
    INVALID_SEQUENCE = 13
    DENIED = 14
    OPERATION_CANCELLED = 15


def result_name(result: int) -> str:
    try:
        return "MAV_MISSION_" + MissionResult(result).name
    except ValueError:
        return f"MAV_MISSION_RESULT {result}"


@dataclass(frozen=True)
class MissionItem:
    """One MISSION_ITEM_INT's content (the sequence number is its place in the list)."""

    command: int
    """MAV_CMD."""
    frame: int
    """MAV_FRAME of x, y, z."""
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    """Latitude, degrees * 1e7."""
    y: int = 0
    """Longitude, degrees * 1e7."""
    z: float = 0.0

    @classmethod
    def from_message(cls, msg: Any) -> MissionItem:
        return cls(
            int(msg.command),
            int(msg.frame),
            float(msg.param1),
            float(msg.param2),
            float(msg.param3),
            float(msg.param4),
            int(msg.x),
            int(msg.y),
            float(msg.z),
        )


_REQUESTS = ("MISSION_REQUEST_INT", "MISSION_REQUEST")
_DESYNC = frozenset(
    {MissionResult.ERROR, MissionResult.INVALID_SEQUENCE, MissionResult.OPERATION_CANCELLED}
)
"""ACK results that mean the two sides lost step, not that the items are refused."""


class MissionClient:
    """Uploads and downloads item lists of one vehicle (a `CommandPeer`)."""

    def __init__(self, peer: CommandPeer, *, timeout_s: float = 1.0, retries: int = 5) -> None:
        self._peer = peer
        self.timeout_s = timeout_s
        """Host seconds to wait for each answer before resending."""
        self.retries = retries
        """Resends in a row without an answer before giving up."""
        self.resends = 0
        """Resends over the client's life (a lossy link shows here)."""
        self._locks: defaultdict[int, asyncio.Lock] = defaultdict(asyncio.Lock)

    def _listen(
        self, mission_type: int, types: Sequence[str]
    ) -> tuple[asyncio.Queue[Any], Callable[[], None]]:
        """A queue of this mission type's `types` addressed to us; returns it and a remover."""
        inbox: asyncio.Queue[Any] = asyncio.Queue()
        me = self._peer.gcs_system_id

        def on_msg(msg: Any) -> None:
            if int(getattr(msg, "mission_type", 0)) != mission_type:
                return
            if getattr(msg, "target_system", 0) not in (0, me):
                return
            inbox.put_nowait(msg)

        removers = [self._peer.add_listener(t, on_msg) for t in types]

        def remove() -> None:
            for r in removers:
                r()

        return inbox, remove

    async def _next(self, inbox: asyncio.Queue[Any]) -> Any | None:
        try:
            async with asyncio.timeout(self.timeout_s):
                return await inbox.get()
        except TimeoutError:
            return None

    def _resend(self, mission_type: int, stale: int, what: str, msg: Any) -> None:
        if stale > self.retries:
            raise MissionTimeout(
                self._peer.system_id,
                mission_type,
                f"no answer to {what} after {self.retries + 1} send(s)",
            )
        self.resends += 1
        log.warning(
            "vehicle %d: mission type %d: no answer to %s, resending (attempt %d of %d)",
            self._peer.system_id,
            mission_type,
            what,
            stale + 1,
            self.retries + 1,
        )
        self._peer.send(msg)

    async def upload(self, mission_type: int, items: Sequence[MissionItem]) -> None:
        """Replace the vehicle's list of `mission_type` with `items`; returns on ACCEPTED."""
        p, n = self._peer, len(items)
        async with self._locks[mission_type]:
            inbox, remove = self._listen(mission_type, (*_REQUESTS, "MISSION_ACK"))
            try:
                last = p.mav.mission_count_encode(p.system_id, p.component_id, n, mission_type)
                what = "MISSION_COUNT"
                p.send(last)
                stale = 0
                sent_last_item = n == 0
                restarting = False  # after a restart, answers to the old upload are stale
                restarts = 0
                while True:
                    msg = await self._next(inbox)
                    if msg is None:
                        stale += 1
                        self._resend(mission_type, stale, what, last)
                        continue
                    if msg.get_type() == "MISSION_ACK":
                        result = int(msg.type)
                        if result == MissionResult.ACCEPTED:
                            if sent_last_item:
                                return
                            continue  # an ACCEPTED left over from an earlier transfer
                        if result not in _DESYNC:
                            raise MissionRejected(
                                p.system_id, mission_type, result, result_name(result)
                            )
                        if restarting or result == MissionResult.INVALID_SEQUENCE:
                            continue  # a duplicate item (ArduPilot says so); requests go on
                        # The vehicle gave up on us (ArduPilot: 8 s of its clock, little
                        # host time at a speedup) or lost the upload: start again.
                        restarts += 1
                        if restarts > self.retries:
                            raise MissionRejected(
                                p.system_id, mission_type, result, result_name(result)
                            )
                        stale += 1
                        restarting, sent_last_item = True, n == 0
                        last = p.mav.mission_count_encode(
                            p.system_id, p.component_id, n, mission_type
                        )
                        what = f"MISSION_COUNT (restarted after {result_name(result)})"
                        self._resend(mission_type, stale, what, last)
                        continue
                    restarting = False
                    seq = int(msg.seq)
                    if not 0 <= seq < n:
                        raise MissionError(
                            p.system_id, mission_type, f"vehicle asked for item {seq} of {n}"
                        )
                    it = items[seq]
                    last = p.mav.mission_item_int_encode(
                        p.system_id,
                        p.component_id,
                        seq,
                        it.frame,
                        it.command,
                        0,
                        1,
                        it.param1,
                        it.param2,
                        it.param3,
                        it.param4,
                        it.x,
                        it.y,
                        it.z,
                        mission_type,
                    )
                    what = f"item {seq}"
                    p.send(last)
                    stale = 0
                    sent_last_item = sent_last_item or seq == n - 1
            finally:
                remove()

    async def download(self, mission_type: int) -> list[MissionItem]:
        """The vehicle's list of `mission_type`, item by item."""
        p = self._peer
        async with self._locks[mission_type]:
            inbox, remove = self._listen(
                mission_type, ("MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ACK")
            )
            try:
                ask = p.mav.mission_request_list_encode(p.system_id, p.component_id, mission_type)
                p.send(ask)
                count = await self._await(inbox, "MISSION_COUNT", None, ask, mission_type)
                n = int(count.count)
                items: list[MissionItem] = []
                for seq in range(n):
                    ask = p.mav.mission_request_int_encode(
                        p.system_id, p.component_id, seq, mission_type
                    )
                    p.send(ask)
                    item = await self._await(inbox, "MISSION_ITEM_INT", seq, ask, mission_type)
                    items.append(MissionItem.from_message(item))
                p.send(
                    p.mav.mission_ack_encode(
                        p.system_id, p.component_id, int(MissionResult.ACCEPTED), mission_type
                    )
                )
                return items
            finally:
                remove()

    async def _await(
        self, inbox: asyncio.Queue[Any], want: str, seq: int | None, ask: Any, mission_type: int
    ) -> Any:
        """The next `want` (with sequence `seq`), resending `ask` when a wait expires."""
        p = self._peer
        stale = 0
        what = "MISSION_REQUEST_LIST" if seq is None else f"request for item {seq}"
        while True:
            msg = await self._next(inbox)
            if msg is None:
                stale += 1
                self._resend(mission_type, stale, what, ask)
                continue
            mtype = msg.get_type()
            if mtype == "MISSION_ACK":
                if seq is None:
                    continue  # left over from an upload just before; not about this transfer
                result = int(msg.type)
                if result == MissionResult.INVALID_SEQUENCE:
                    stale += 1
                    self._resend(mission_type, stale, what, ask)
                    continue
                if result != MissionResult.ACCEPTED:
                    raise MissionRejected(p.system_id, mission_type, result, result_name(result))
                continue
            if mtype != want or (seq is not None and int(msg.seq) != seq):
                continue  # a duplicate answer to an earlier request
            return msg
