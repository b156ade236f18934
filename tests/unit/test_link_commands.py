"""link.commands: the MAVLink command protocol against a scripted fake vehicle."""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable
from typing import Any

import pytest

from link.codec import Encoder
from link.commands import CommandSender, MavCmd, MavResult
from link.errors import (
    CommandDenied,
    CommandFailed,
    CommandRejected,
    CommandTimeout,
    CommandUnsupported,
    ParamError,
)


class FakeVehicle:
    """Records what is sent; answers with a script of ACK results (None = stay silent)."""

    system_id = 1
    component_id = 1
    gcs_system_id = 255

    def __init__(self, script: list[list[int] | None]) -> None:
        self._gcs = Encoder(255, 190)
        self._veh = Encoder(1, 1)
        self.sent: list[Any] = []
        self.script = script
        self.params: dict[str, float] = {"TKOFF_ALT": 50.0}
        self.ignore_param_sends = 0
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

    def send(self, msg: Any) -> None:
        self.sent.append(msg)
        kind = msg.get_type()
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            answers = self.script.pop(0) if self.script else None
            # Answer synchronously, inside send(): only a sender that registered its
            # listener before sending can see this ACK.
            for result in answers or []:
                self._emit(self._veh.mav.command_ack_encode(msg.command, result, 0, 0, 255, 190))
        elif kind in ("PARAM_REQUEST_READ", "PARAM_SET"):
            if self.ignore_param_sends > 0:
                self.ignore_param_sends -= 1
                return
            name = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode()
            if kind == "PARAM_SET":
                self.params[name] = msg.param_value
            if name in self.params:
                self._emit(
                    self._veh.mav.param_value_encode(name.encode(), self.params[name], 9, 1, 0)
                )


def sender(peer: FakeVehicle, retries: int = 3) -> CommandSender:
    return CommandSender(peer, timeout_s=0.05, retries=retries, in_progress_s=0.2)


async def test_an_immediate_ack_is_not_missed_because_the_listener_precedes_the_send() -> None:
    peer = FakeVehicle([[MavResult.ACCEPTED]])
    await sender(peer).command_long(MavCmd.COMPONENT_ARM_DISARM, (1.0,))
    assert len(peer.sent) == 1 and peer.sent[0].param1 == 1.0


async def test_lost_acks_cause_resends_with_rising_confirmation_and_are_logged(
    caplog: pytest.LogCaptureFixture,
) -> None:
    peer = FakeVehicle([None, None, [MavResult.ACCEPTED]])
    s = sender(peer)
    with caplog.at_level(logging.INFO, logger="link.commands"):
        await s.command_long(MavCmd.DO_SET_MODE, (1.0, 15.0))
    assert [m.confirmation for m in peer.sent] == [0, 1, 2]
    assert s.stats.resends == 2 and s.stats.accepted == 1
    assert "accepted after 3 sends" in caplog.text
    assert caplog.text.count("resending") == 2


async def test_in_progress_extends_the_wait_without_resending() -> None:
    peer = FakeVehicle([[MavResult.IN_PROGRESS]])
    s = sender(peer)

    async def finish_later() -> None:
        await asyncio.sleep(0.12)  # longer than one attempt's 0.05 s timeout
        peer._emit(peer._veh.mav.command_ack_encode(400, MavResult.ACCEPTED, 0, 0, 255, 190))

    async with asyncio.TaskGroup() as tg:
        tg.create_task(finish_later())
        await s.command_long(MavCmd.COMPONENT_ARM_DISARM, (1.0,))
    assert len(peer.sent) == 1 and s.stats.in_progress == 1


@pytest.mark.parametrize(
    ("result", "exc"),
    [
        (MavResult.DENIED, CommandDenied),
        (MavResult.FAILED, CommandFailed),
        (MavResult.UNSUPPORTED, CommandUnsupported),
        (MavResult.CANCELLED, CommandRejected),
    ],
)
async def test_final_results_map_to_typed_errors(result: int, exc: type[Exception]) -> None:
    peer = FakeVehicle([[result]])
    with pytest.raises(exc) as info:
        await sender(peer).command_int(MavCmd.GUIDED_CHANGE_HEADING, (0.0, 90.0, 5.0, 0.0))
    assert info.value.result == result  # type: ignore[attr-defined]
    assert len(peer.sent) == 1


async def test_a_silent_vehicle_times_out_after_a_bounded_number_of_sends() -> None:
    peer = FakeVehicle([])
    s = sender(peer, retries=2)
    with pytest.raises(CommandTimeout) as info:
        await s.command_int(MavCmd.GUIDED_CHANGE_SPEED, (0.0, 25.0, 0.0, 0.0))
    assert info.value.attempts == 3 and len(peer.sent) == 3


async def test_endless_in_progress_is_still_bounded() -> None:
    peer = FakeVehicle([[MavResult.IN_PROGRESS]] * 50)
    with pytest.raises(CommandTimeout):
        await sender(peer, retries=1).command_long(MavCmd.COMPONENT_ARM_DISARM, (1.0,))


async def test_acks_for_other_commands_or_other_gcses_are_ignored() -> None:
    peer = FakeVehicle([])
    s = sender(peer, retries=0)
    peer.script = [[]]
    ack_other_cmd = peer._veh.mav.command_ack_encode(176, 0, 0, 0, 255, 190)
    ack_other_gcs = peer._veh.mav.command_ack_encode(400, 0, 0, 0, 42, 190)
    orig = peer.send

    def send(msg: Any) -> None:
        orig(msg)
        peer._emit(ack_other_cmd)
        peer._emit(ack_other_gcs)

    peer.send = send  # type: ignore[method-assign]
    with pytest.raises(CommandTimeout):
        await s.command_long(MavCmd.COMPONENT_ARM_DISARM, (1.0,))


async def test_set_message_interval_sends_microseconds() -> None:
    peer = FakeVehicle([[0]])
    await sender(peer).set_message_interval(33, 5.0)
    msg = peer.sent[0]
    assert msg.command == MavCmd.SET_MESSAGE_INTERVAL and msg.param1 == 33
    assert msg.param2 == pytest.approx(200_000.0)


async def test_param_read_and_set_round_trip_with_retries() -> None:
    peer = FakeVehicle([])
    s = sender(peer)
    peer.ignore_param_sends = 1
    assert await s.param_read("TKOFF_ALT") == 50.0
    assert s.stats.resends == 1
    assert await s.param_set("TKOFF_ALT", 80.0) == 80.0
    assert peer.params["TKOFF_ALT"] == 80.0
    with pytest.raises(ParamError, match="no PARAM_VALUE"):
        await s.param_read("NO_SUCH")
