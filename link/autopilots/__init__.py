"""One strategy per autopilot family: ArduPlane (`ardupilot-plane`) and PX4 (`px4-plane`).

`make_strategy(config, vehicle)` picks the strategy named by
`vehicles[].autopilot`; add a family by adding a subclass of
`link.autopilots.base.AutopilotStrategy` to `STRATEGIES`.
"""

from __future__ import annotations

from link.autopilots.ardupilot_plane import ArduPlaneStrategy
from link.autopilots.base import AutopilotStrategy, Guidance, StartupReport, StartupStep
from link.autopilots.px4_plane import Px4PlaneStrategy
from link.config import VehicleConfig
from link.errors import LinkError
from link.vehicle import Vehicle

Strategy = AutopilotStrategy
"""Alias of `AutopilotStrategy`."""

STRATEGIES: dict[str, type[AutopilotStrategy]] = {
    ArduPlaneStrategy.name: ArduPlaneStrategy,
    Px4PlaneStrategy.name: Px4PlaneStrategy,
}

__all__ = [
    "STRATEGIES",
    "ArduPlaneStrategy",
    "AutopilotStrategy",
    "Guidance",
    "Px4PlaneStrategy",
    "StartupReport",
    "StartupStep",
    "Strategy",
    "make_strategy",
]


def make_strategy(config: VehicleConfig, vehicle: Vehicle) -> AutopilotStrategy:
    """The strategy for `config.autopilot`, bound to `vehicle`."""
    cls = STRATEGIES.get(config.autopilot)
    if cls is None:
        raise LinkError(f"no strategy for autopilot {config.autopilot!r}")
    return cls(config, vehicle)
