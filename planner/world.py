"""The planner's view of a mission at one instant: frozen dataclasses.

Lengths in metres, times in seconds, angles in radians (maths convention,
planner.units) inside; compass degrees only at the file/CLI edges.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from planner.units import min_turn_radius_m


@dataclass(frozen=True)
class Region:
    """The rectangular region of interest, local metres."""

    x_min_m: float
    y_min_m: float
    x_max_m: float
    y_max_m: float

    @property
    def width_m(self) -> float:
        return self.x_max_m - self.x_min_m

    @property
    def height_m(self) -> float:
        return self.y_max_m - self.y_min_m

    def contains(self, x_m: float, y_m: float) -> bool:
        return self.x_min_m <= x_m <= self.x_max_m and self.y_min_m <= y_m <= self.y_max_m


@dataclass(frozen=True)
class Vehicle:
    """One UAV as the planner sees it."""

    id: int
    """Positive integer, unique among vehicles."""
    x_m: float
    y_m: float
    theta_rad: float
    """Course, radians CCW from east."""
    speed_mps: float
    max_bank_deg: float
    """Bank limit used for planning; sets R_min (eq 13)."""
    alive: bool = True
    """False once the vehicle is lost; the planner ignores dead vehicles."""
    turn_radius_m: float | None = None
    """Effective turn radius to plan with; None means R_min from speed and bank."""

    @property
    def r_min_m(self) -> float:
        if self.turn_radius_m is not None:
            return self.turn_radius_m
        return float(min_turn_radius_m(self.speed_mps, self.max_bank_deg))


@dataclass(frozen=True)
class Target:
    """A circular desired region (eqs 4-5) whose information decays (eq 7)."""

    id: int
    x_m: float
    y_m: float
    radius_m: float
    info: float = 1.0
    """I_j: information gained by a visit."""
    tau_s: float = 100.0
    """tau_j: time constant of the information's decay, seconds."""
    speed_mps: float = 0.0
    """Ground speed of a moving target, m/s (0 = stationary)."""
    theta_rad: float = float(np.pi / 2)
    """Direction of motion of a moving target, radians CCW from east."""
    appears_s: float = 0.0
    """Mission time at which the target pops up."""
    last_visit_s: float | None = None
    """Mission time of the last visit (None = never visited: collected information 0)."""

    def active(self, t_s: float) -> bool:
        return t_s >= self.appears_s

    def collected_info(self, t_s: float) -> float:
        """CI_j(t) = I_j exp(-(t - t_last_visit) / tau_j) (eq 7); 0 before the first visit."""
        if self.last_visit_s is None or not self.active(t_s):
            return 0.0
        return float(self.info * np.exp(-(t_s - self.last_visit_s) / self.tau_s))


@dataclass(frozen=True)
class ForbiddenZone:
    """A circular forbidden region (eqs 1-2)."""

    id: int
    x_m: float
    y_m: float
    radius_m: float


@dataclass(frozen=True)
class World:
    """Everything the planner needs at mission time t_s."""

    t_s: float
    region: Region
    vehicles: tuple[Vehicle, ...]
    targets: tuple[Target, ...]
    zones: tuple[ForbiddenZone, ...]
    _zone_array: NDArray[np.float64] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        arr = np.array([(z.x_m, z.y_m, z.radius_m) for z in self.zones], dtype=np.float64)
        object.__setattr__(self, "_zone_array", arr.reshape(-1, 3))

    @property
    def zone_array(self) -> NDArray[np.float64]:
        """(M, 3) float64 array of (x_m, y_m, radius_m) of the true forbidden zones."""
        return self._zone_array

    def alive_vehicles(self) -> tuple[Vehicle, ...]:
        return tuple(v for v in self.vehicles if v.alive)

    def active_targets(self) -> tuple[Target, ...]:
        return tuple(t for t in self.targets if t.active(self.t_s))

    def total_information(self) -> float:
        """Sum of CI_j(t) over active targets (eq 7, DESIGN §3)."""
        return float(sum(t.collected_info(self.t_s) for t in self.targets))

    def with_time(self, t_s: float) -> World:
        return replace(self, t_s=t_s)
