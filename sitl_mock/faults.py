"""Fault injection: kills, link outages, packet loss and latency (`uavplan-mock` options).

Times (`--kill ID@T`, `--outage ID@T1-T2`) are simulated seconds, the clock the
mission runs on. Latency is real milliseconds, a property of the link rather
than of the simulated aircraft, applied one way to every packet in each
direction. Loss drops that fraction of outgoing packets, independently per
packet, from a seeded random source.
"""

from __future__ import annotations

import random
import re
from dataclasses import dataclass, field

from sitl_mock.errors import MockError


class FaultSpecError(MockError):
    """A fault option could not be parsed; the message says what to fix."""


@dataclass(frozen=True)
class Outage:
    uav_id: int
    start_s: float
    end_s: float


@dataclass(frozen=True)
class FaultPlan:
    """Every fault of one run."""

    kills: dict[int, float] = field(default_factory=dict)
    """UAV id -> simulated time from which it is lost (silent, frozen, alive=false)."""
    outages: tuple[Outage, ...] = ()
    loss: float = 0.0
    """Fraction of outgoing packets dropped, 0..1."""
    latency_s: float = 0.0
    """One-way link delay, real seconds."""

    def killed(self, uav_id: int, t_s: float) -> bool:
        at = self.kills.get(uav_id)
        return at is not None and t_s >= at

    def link_down(self, uav_id: int, t_s: float) -> bool:
        """True while the vehicle can neither send nor receive (killed or in an outage)."""
        if self.killed(uav_id, t_s):
            return True
        return any(o.uav_id == uav_id and o.start_s <= t_s < o.end_s for o in self.outages)


_NUM = r"[0-9]+(?:\.[0-9]*)?"


def parse_kill(text: str) -> tuple[int, float]:
    """'ID@T' -> (id, t_s)."""
    m = re.fullmatch(rf"\s*([0-9]+)\s*@\s*({_NUM})\s*", text)
    if not m:
        raise FaultSpecError(f"--kill {text!r}: expected ID@T, e.g. 2@120")
    return int(m.group(1)), float(m.group(2))


def parse_outage(text: str) -> Outage:
    """'ID@T1-T2' -> Outage."""
    m = re.fullmatch(rf"\s*([0-9]+)\s*@\s*({_NUM})\s*-\s*({_NUM})\s*", text)
    if not m:
        raise FaultSpecError(f"--outage {text!r}: expected ID@T1-T2, e.g. 1@30-45")
    start, end = float(m.group(2)), float(m.group(3))
    if end <= start:
        raise FaultSpecError(f"--outage {text!r}: the end time must be after the start time")
    return Outage(int(m.group(1)), start, end)


class LossModel:
    """Decides, per outgoing packet, whether the link drops it."""

    def __init__(self, loss: float, rng: random.Random) -> None:
        self.loss = loss
        self._rng = rng
        self.dropped = 0

    def drop(self) -> bool:
        if self.loss <= 0.0:
            return False
        if self._rng.random() < self.loss:
            self.dropped += 1
            return True
        return False
