"""The MAVLink command protocol, parameters and message intervals, for one vehicle.

Command protocol (https://mavlink.io/en/services/command.html), as implemented by
`CommandSender.command_long` / `command_int`:

1. A listener for COMMAND_ACK is registered *before* the first send, so an ACK
   that arrives immediately is never missed (STYLE item 4).
2. No final ACK within `timeout_s` (host seconds): resend, with COMMAND_LONG's
   `confirmation` raised by one on each resend (COMMAND_INT has no such field
   and is resent as is). At most `retries` resends.
3. MAV_RESULT_IN_PROGRESS means "wait longer": the attempt timer restarts
   without a resend.
4. ACCEPTED returns; DENIED, FAILED, UNSUPPORTED raise `CommandDenied`,
   `CommandFailed`, `CommandUnsupported`; other final results raise
   `CommandRejected`; TEMPORARILY_REJECTED is retried like a timeout.
5. Bounded: an overall deadline of `(retries + 1) * timeout_s + in_progress_s`
   host seconds caps even an endless IN_PROGRESS, then `CommandTimeout`.

Commands with the same id to one vehicle are serialised (an ACK names only the
command id, so two in flight could not be told apart). Every resend is logged at
WARNING with its attempt number; success after resends at INFO — the retry
counts are in the logs and in `stats`.

Parameters: `param_read(name)` (PARAM_REQUEST_READ -> PARAM_VALUE) and
`param_set(name, value)` (PARAM_SET -> the echoed PARAM_VALUE), each with
retries. Intervals: `set_message_interval(msg_id, rate_hz)` sends
MAV_CMD_SET_MESSAGE_INTERVAL (511) with the interval in microseconds.
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass
from enum import IntEnum
from typing import Any, Protocol

from link.codec import dialect
from link.errors import (
    CommandDenied,
    CommandFailed,
    CommandRejected,
    CommandTimeout,
    CommandUnsupported,
    ParamError,
)

log = logging.getLogger(__name__)


class MavResult(IntEnum):
    """MAV_RESULT values in COMMAND_ACK."""

    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4
    IN_PROGRESS = 5
    CANCELLED = 6
    COMMAND_LONG_ONLY = 7
    COMMAND_INT_ONLY = 8


class MavCmd(IntEnum):
    """The MAV_CMD numbers this layer sends."""

    DO_SET_MODE = 176
    DO_CHANGE_SPEED = 178
    DO_CHANGE_ALTITUDE = 186
    DO_REPOSITION = 192
    COMPONENT_ARM_DISARM = 400
    SET_MESSAGE_INTERVAL = 511
    REQUEST_MESSAGE = 512
    GUIDED_CHANGE_SPEED = 43000
    GUIDED_CHANGE_ALTITUDE = 43001
    GUIDED_CHANGE_HEADING = 43002


_FORCE_ARM_MAGIC = 21196
"""param2 of COMPONENT_ARM_DISARM that skips pre-arm checks (ArduPilot, PX4)."""


class CommandPeer(Protocol):
    """What the sender needs from a vehicle (a `link.vehicle.Vehicle` or a test fake)."""

    system_id: int
    component_id: int

    @property
    def mav(self) -> Any: ...

    @property
    def gcs_system_id(self) -> int: ...

    def send(self, msg: Any) -> None: ...

    def add_listener(
        self, msg_type: str, listener: Callable[[Any], None]
    ) -> Callable[[], None]: ...


@dataclass
class CommandStats:
    """Counters over the life of one sender."""

    commands: int = 0
    """Commands started."""
    sends: int = 0
    """Frames sent (first sends + resends)."""
    resends: int = 0
    accepted: int = 0
    rejected: int = 0
    timeouts: int = 0
    in_progress: int = 0


class CommandSender:
    """Sends commands and parameter requests to one vehicle and waits for the answers."""

    def __init__(
        self,
        peer: CommandPeer,
        *,
        timeout_s: float = 1.0,
        retries: int = 5,
        in_progress_s: float = 10.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._peer = peer
        self.timeout_s = timeout_s
        self.retries = retries
        self.in_progress_s = in_progress_s
        self.stats = CommandStats()
        self._locks: defaultdict[int | str, asyncio.Lock] = defaultdict(asyncio.Lock)
        self._clock = clock

    async def command_long(
        self,
        command: int,
        params: tuple[float, ...] = (),
        *,
        timeout_s: float | None = None,
        retries: int | None = None,
    ) -> None:
        """Send COMMAND_LONG with up to 7 params; return on ACCEPTED, else raise."""
        p = (*params, *([0.0] * (7 - len(params))))
        if len(p) != 7:
            raise ValueError("COMMAND_LONG takes at most 7 params")

        def build(attempt: int) -> Any:
            return self._peer.mav.command_long_encode(
                self._peer.system_id, self._peer.component_id, command, min(attempt, 255), *p
            )

        await self._run(command, build, timeout_s, retries)

    async def command_int(
        self,
        command: int,
        params: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0),
        *,
        frame: int = 0,
        x: int = 0,
        y: int = 0,
        z: float = 0.0,
        timeout_s: float | None = None,
        retries: int | None = None,
    ) -> None:
        """Send COMMAND_INT (x, y = lat, lon * 1e7; z = altitude in `frame`)."""

        def build(_attempt: int) -> Any:
            return self._peer.mav.command_int_encode(
                self._peer.system_id,
                self._peer.component_id,
                frame,
                command,
                0,
                0,
                *params,
                x,
                y,
                z,
            )

        await self._run(command, build, timeout_s, retries)

    async def _run(
        self,
        command: int,
        build: Callable[[int], Any],
        timeout_s: float | None,
        retries: int | None,
    ) -> None:
        per_try = self.timeout_s if timeout_s is None else timeout_s
        max_resends = self.retries if retries is None else retries
        deadline_s = (max_resends + 1) * per_try + self.in_progress_s
        sid = self._peer.system_id
        async with self._locks[command]:
            self.stats.commands += 1
            acks: asyncio.Queue[Any] = asyncio.Queue()
            me = self._peer.gcs_system_id

            def on_ack(msg: Any) -> None:
                if msg.command == command and msg.target_system in (0, me):
                    acks.put_nowait(msg)

            remove = self._peer.add_listener("COMMAND_ACK", on_ack)  # before the first send
            loop = asyncio.get_running_loop()
            hard_deadline = loop.time() + deadline_s
            attempts = 0
            try:
                while attempts <= max_resends and loop.time() < hard_deadline:
                    if attempts:
                        self.stats.resends += 1
                        log.warning(
                            "vehicle %d: command %d: no final ACK, resending "
                            "(attempt %d of %d, confirmation=%d)",
                            sid,
                            command,
                            attempts + 1,
                            max_resends + 1,
                            attempts,
                        )
                    self._peer.send(build(attempts))
                    self.stats.sends += 1
                    attempts += 1
                    result = await self._await_final(acks, per_try, hard_deadline)
                    if result is None or result == MavResult.TEMPORARILY_REJECTED:
                        continue
                    self._finish(command, attempts, result)
                    return
                self.stats.timeouts += 1
                log.warning(
                    "vehicle %d: command %d timed out after %d send(s)", sid, command, attempts
                )
                raise CommandTimeout(sid, command, attempts, deadline_s)
            finally:
                remove()

    async def _await_final(
        self, acks: asyncio.Queue[Any], per_try_s: float, hard_deadline: float
    ) -> int | None:
        """The next final MAV_RESULT, or None when this attempt's wait expires."""
        loop = asyncio.get_running_loop()
        attempt_deadline = min(loop.time() + per_try_s, hard_deadline)
        while True:
            remaining = attempt_deadline - loop.time()
            if remaining <= 0:
                return None
            try:
                async with asyncio.timeout(remaining):
                    ack = await acks.get()
            except TimeoutError:
                return None
            if ack.result == MavResult.IN_PROGRESS:
                self.stats.in_progress += 1
                attempt_deadline = min(loop.time() + self.in_progress_s, hard_deadline)
                continue
            return int(ack.result)

    def _finish(self, command: int, attempts: int, result: int) -> None:
        sid = self._peer.system_id
        if result == MavResult.ACCEPTED:
            self.stats.accepted += 1
            if attempts > 1:
                log.info("vehicle %d: command %d accepted after %d sends", sid, command, attempts)
            return
        self.stats.rejected += 1
        log.warning("vehicle %d: command %d rejected: MAV_RESULT %d", sid, command, result)
        cls: type[CommandRejected] = CommandRejected
        if result == MavResult.DENIED:
            cls = CommandDenied
        elif result == MavResult.FAILED:
            cls = CommandFailed
        elif result == MavResult.UNSUPPORTED:
            cls = CommandUnsupported
        raise cls(sid, command, attempts, result)

    # ---- conveniences -----------------------------------------------------------

    async def set_mode(self, custom_mode: int) -> None:
        """MAV_CMD_DO_SET_MODE with MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and `custom_mode`."""
        await self.command_long(
            MavCmd.DO_SET_MODE,
            (float(dialect.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(custom_mode)),
        )

    async def arm(self, *, force: bool = False) -> None:
        """Arm (MAV_CMD_COMPONENT_ARM_DISARM param1 = 1)."""
        await self.command_long(
            MavCmd.COMPONENT_ARM_DISARM, (1.0, float(_FORCE_ARM_MAGIC) if force else 0.0)
        )

    async def disarm(self, *, force: bool = False) -> None:
        await self.command_long(
            MavCmd.COMPONENT_ARM_DISARM, (0.0, float(_FORCE_ARM_MAGIC) if force else 0.0)
        )

    async def set_message_interval(
        self, message_id: int, rate_hz: float, *, retries: int | None = None
    ) -> None:
        """Ask for `message_id` at `rate_hz` (vehicle clock); 0 = stop, negative = default."""
        if rate_hz > 0:
            interval_us = 1e6 / rate_hz
        elif rate_hz == 0:
            interval_us = -1.0
        else:
            interval_us = 0.0
        await self.command_long(
            MavCmd.SET_MESSAGE_INTERVAL, (float(message_id), interval_us), retries=retries
        )

    async def request_message(self, message_id: int) -> None:
        """MAV_CMD_REQUEST_MESSAGE: ask for one `message_id` now."""
        await self.command_long(MavCmd.REQUEST_MESSAGE, (float(message_id),))

    async def param_read(
        self, name: str, *, timeout_s: float | None = None, retries: int | None = None
    ) -> float:
        """Read a parameter by name (PARAM_REQUEST_READ); its value as a float."""

        def build(_attempt: int) -> Any:
            return self._peer.mav.param_request_read_encode(
                self._peer.system_id, self._peer.component_id, name.encode("ascii"), -1
            )

        return await self._param_exchange(name, build, None, timeout_s, retries)

    async def param_set(
        self,
        name: str,
        value: float,
        *,
        param_type: int = dialect.MAV_PARAM_TYPE_REAL32,
        timeout_s: float | None = None,
        retries: int | None = None,
    ) -> float:
        """Set a parameter and wait for the vehicle to echo the new value; returns it."""

        def build(_attempt: int) -> Any:
            return self._peer.mav.param_set_encode(
                self._peer.system_id,
                self._peer.component_id,
                name.encode("ascii"),
                float(value),
                param_type,
            )

        return await self._param_exchange(name, build, float(value), timeout_s, retries)

    async def _param_exchange(
        self,
        name: str,
        build: Callable[[int], Any],
        expect: float | None,
        timeout_s: float | None,
        retries: int | None,
    ) -> float:
        if len(name.encode("ascii", "replace")) > 16:
            raise ParamError(self._peer.system_id, name, "names are at most 16 characters")
        per_try = self.timeout_s if timeout_s is None else timeout_s
        max_resends = self.retries if retries is None else retries
        async with self._locks["param:" + name]:
            values: asyncio.Queue[float] = asyncio.Queue()

            def on_value(msg: Any) -> None:
                pid = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode()
                if pid.rstrip("\x00") == name:
                    values.put_nowait(float(msg.param_value))

            remove = self._peer.add_listener("PARAM_VALUE", on_value)
            last: float | None = None
            try:
                for attempt in range(max_resends + 1):
                    if attempt:
                        self.stats.resends += 1
                        log.warning(
                            "vehicle %d: parameter %s: no answer, resending (attempt %d of %d)",
                            self._peer.system_id,
                            name,
                            attempt + 1,
                            max_resends + 1,
                        )
                    self._peer.send(build(attempt))
                    self.stats.sends += 1
                    loop = asyncio.get_running_loop()
                    until = loop.time() + per_try
                    while (remaining := until - loop.time()) > 0:
                        try:
                            async with asyncio.timeout(remaining):
                                got = await values.get()
                        except TimeoutError:
                            break
                        last = got
                        if expect is None or math.isclose(got, expect, rel_tol=1e-6, abs_tol=1e-6):
                            return got
            finally:
                remove()
        reason = (
            f"no PARAM_VALUE after {max_resends + 1} request(s)"
            if last is None
            else f"vehicle kept value {last:g} instead of {expect:g}"
        )
        raise ParamError(self._peer.system_id, name, reason)
