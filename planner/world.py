"""The planner's view of a mission at one instant: frozen dataclasses.

Lengths in metres, times in seconds, angles in radians (maths convention,
planner.units) inside; compass degrees only at the file/CLI edges.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from itertools import compress, count
from operator import is_not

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
    turn_rate_rps: float = 0.0
    """Course rate now, rad/s CCW (positive = turning left): which way the vehicle is
    already turning, which a real airframe takes a roll reversal to undo."""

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


# --- the arrays of one planning step -------------------------------------------------------


@dataclass(frozen=True)
class Snapshot:
    """A World as arrays: alive vehicles (rows) x active targets (columns)."""

    vids: tuple[int, ...]
    """Alive vehicle ids, in the world's order."""
    vid: NDArray[np.int64]
    starts: NDArray[np.float64]
    """(N, 3) poses (x_m, y_m, theta_rad); `x`, `y`, `th` are its columns."""
    x: NDArray[np.float64]
    y: NDArray[np.float64]
    th: NDArray[np.float64]
    v: NDArray[np.float64]
    """Speeds, m/s."""
    rmin: NDArray[np.float64]
    """Planning turn radii, metres."""
    w: NDArray[np.float64]
    """Course rates now, rad/s CCW (`Vehicle.turn_rate_rps`)."""
    tids: tuple[int, ...]
    """Active target ids, in the world's order."""
    tid: NDArray[np.int64]
    txy: NDArray[np.float64]
    """(K, 2) target centres."""
    trad: NDArray[np.float64]
    info: NDArray[np.float64]
    tau: NDArray[np.float64]
    t_last: NDArray[np.float64]
    """Last visit times, NaN = never (a fresh copy: the planner updates it)."""
    appears: NDArray[np.float64]
    tvx: NDArray[np.float64]
    tvy: NDArray[np.float64]
    zones: NDArray[np.float64]
    targets_version: int
    """Changes whenever the active targets, or any of their fields but last_visit_s, change:
    what is derived from the target columns alone can be cached on it."""


_TargetRow = tuple[int, float, float, float, float, float, float, float, float]


def _target_row(x: Target) -> _TargetRow:
    return (x.id, x.x_m, x.y_m, x.radius_m, x.info, x.tau_s, x.appears_s, x.speed_mps,
            x.theta_rad)  # fmt: skip


class WorldArrays:
    """Turns successive Worlds into Snapshots, re-reading only the objects that changed.

    From one planning period to the next most Target objects are the very same
    objects (only a visited one is replaced), and the planning turn radius of a
    vehicle depends only on its speed and bank limit; the target columns are
    therefore rebuilt only when a target's static fields change or one pops up,
    and R_min is recomputed only when a speed, bank limit or turn radius changes.
    The arrays it hands out are shared from one snapshot to the next (read them,
    do not write them) except `t_last`, a fresh copy.
    """

    def __init__(self) -> None:
        self._objs: tuple[Target, ...] = ()
        self._rows: list[_TargetRow] = []
        self._all_t_last = np.zeros(0)
        self._all: dict[str, NDArray[np.float64]] = {}
        self._max_appears = -math.inf
        self._active_key: bytes | None = None
        self._active: dict[str, NDArray[np.float64]] = {}
        self._active_idx: NDArray[np.int64] | None = None
        self._tids: tuple[int, ...] = ()
        self._tid = np.zeros(0, dtype=np.int64)
        self._version = 0
        self._vids: tuple[int, ...] | None = None
        self._vid = np.zeros(0, dtype=np.int64)
        self._rmin_key: tuple[bytes, tuple[float | None, ...]] | None = None
        self._rmin = np.zeros(0)
        self._rebuild(())

    def snapshot(self, world: World) -> Snapshot:
        vs = [v for v in world.vehicles if v.alive]
        va = np.array(
            [(v.x_m, v.y_m, v.theta_rad, v.speed_mps, v.max_bank_deg, v.turn_rate_rps)
             for v in vs],
            dtype=np.float64,
        ).reshape(-1, 6)  # fmt: skip
        starts = va[:, :3].copy()  # C-contiguous (N, 3)
        vids = tuple([v.id for v in vs])
        if vids != self._vids:
            self._vids, self._vid = vids, np.array(vids, dtype=np.int64)
        self._update_targets(world.targets)
        cols = self._active_columns(float(world.t_s))
        idx = self._active_idx
        t_last = self._all_t_last.copy() if idx is None else self._all_t_last[idx]
        return Snapshot(
            vids=vids,
            vid=self._vid,
            starts=starts,
            x=starts[:, 0],
            y=starts[:, 1],
            th=starts[:, 2],
            v=va[:, 3],
            rmin=self._r_min(va, [v.turn_radius_m for v in vs]),
            w=va[:, 5],
            tids=self._tids,
            tid=self._tid,
            txy=cols["txy"],
            trad=cols["trad"],
            info=cols["info"],
            tau=cols["tau"],
            t_last=t_last,
            appears=cols["appears"],
            tvx=cols["tvx"],
            tvy=cols["tvy"],
            zones=world.zone_array,
            targets_version=self._version,
        )

    def _r_min(
        self, va: NDArray[np.float64], turn_radii: list[float | None]
    ) -> NDArray[np.float64]:
        """R_min per vehicle (eq 13, or its turn_radius_m), kept while speeds and banks hold."""
        key = (va[:, 3:5].tobytes(), tuple(turn_radii))
        if key != self._rmin_key:
            rmin = min_turn_radius_m(va[:, 3], va[:, 4])
            if any(r is not None for r in turn_radii):
                rmin = np.array(
                    [rm if r is None else r for r, rm in zip(turn_radii, rmin, strict=True)],
                    dtype=np.float64,
                )
            self._rmin_key, self._rmin = key, np.asarray(rmin, dtype=np.float64)
        return self._rmin

    def _update_targets(self, targets: tuple[Target, ...]) -> None:
        """Refresh the all-target columns from the objects that are not the cached ones."""
        old = self._objs
        if len(targets) != len(old):
            self._rebuild(targets)
            return
        t_last = self._all_t_last
        # The indices of the replaced objects, found without a Python-level loop over K.
        for j in compress(count(), map(is_not, targets, old)):
            a = targets[j]
            if _target_row(a) != self._rows[j]:
                self._rebuild(targets)
                return
            t_last[j] = math.nan if a.last_visit_s is None else a.last_visit_s
        self._objs = targets

    def _rebuild(self, targets: tuple[Target, ...]) -> None:
        self._objs = targets
        self._rows = [_target_row(x) for x in targets]
        a = np.array(self._rows, dtype=np.float64).reshape(-1, 9)
        self._all_t_last = np.array(
            [math.nan if x.last_visit_s is None else x.last_visit_s for x in targets],
            dtype=np.float64,
        )
        self._all = {
            "tid": a[:, 0].copy(),
            "txy": a[:, 1:3].copy(),
            "trad": a[:, 3].copy(),
            "info": a[:, 4].copy(),
            "tau": a[:, 5].copy(),
            "appears": a[:, 6].copy(),
            "tvx": a[:, 7] * np.cos(a[:, 8]),
            "tvy": a[:, 7] * np.sin(a[:, 8]),
        }
        self._max_appears = float(a[:, 6].max()) if len(targets) else -math.inf
        self._active_key = None
        self._version += 1

    def _active_columns(self, t_s: float) -> dict[str, NDArray[np.float64]]:
        """The columns of the targets active at t_s (Target.active), cached per active set."""
        if t_s >= self._max_appears:
            key = b"all"
        else:
            key = np.asarray(t_s >= self._all["appears"]).tobytes()
        if key != self._active_key:
            self._active_key = key
            self._version += 1
            if key == b"all":
                self._active_idx = None
                self._active = self._all
            else:
                idx = np.flatnonzero(np.frombuffer(key, dtype=bool))
                self._active_idx = idx
                self._active = {name: col[idx] for name, col in self._all.items()}
            self._tid = self._active["tid"].astype(np.int64)
            self._tids = tuple(self._tid.tolist())
        return self._active
