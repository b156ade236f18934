"""The paths the planner issues: the safe-path oracle over planner.geometry.avoid and the tracks.

`AvoidOracle` is the planner's one door to planner.geometry.avoid (ETAs, safe paths, safe
loiter circles), behind the `PathOracle` protocol so tests can substitute it.
`_Track` is a path issued to a vehicle, sampled once, so the planner's later
checks (is the vehicle still on it, which course does it give) are O(1)
scalar maths; `_clear_track` accepts a new path only when it is clear of the
zones (defence in depth behind planner.geometry.avoid).
"""

from __future__ import annotations

import importlib
import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]


class PathOracle(Protocol):
    """The safe-path services of planner.geometry.avoid the planner needs (a seam for tests)."""

    def lengths(self, starts: F64, r_min: F64, goals_xy: F64, goal_th: F64, zones: F64) -> F64: ...
    def path(
        self,
        start: tuple[float, float, float],
        r_min: float,
        goal_xy: tuple[float, float],
        goal_th: float,
        zones: F64,
    ) -> Any: ...
    def loiter(
        self, pose: tuple[float, float, float], r_min: float, zones: F64, turning: float = 0.0
    ) -> Any: ...


class AvoidOracle:
    """PathOracle backed by planner.geometry.avoid, with one cached AvoidanceMap per zone layout."""

    def __init__(self, margin_m: float | None = None, min_margin_m: float = 0.0) -> None:
        """`margin_m` None: avoid's default margin (R_min), but at least `min_margin_m`."""
        self._avoid = importlib.import_module("planner.geometry.avoid")
        self._margin = margin_m
        self._floor = float(min_margin_m)
        self._map_key: bytes | None = None
        self._map: Any = None

    def _zones(self, zones: F64) -> Any:
        key = np.ascontiguousarray(zones, dtype=np.float64).tobytes()
        if key != self._map_key:
            self._map = self._avoid.AvoidanceMap(zones)
            self._map_key = key
        return self._map

    def _margin_for(self, r_min: float) -> float | None:
        """The margin for one vehicle (None: avoid's default, R_min, which is enough)."""
        if self._margin is not None:
            return self._margin
        return None if r_min >= self._floor else self._floor

    def lengths(self, starts: F64, r_min: F64, goals_xy: F64, goal_th: F64, zones: F64) -> F64:
        if self._margin is not None:
            margin = np.full(r_min.shape, self._margin)
        elif self._floor > 0.0 and bool(np.any(r_min < self._floor)):
            margin = np.maximum(r_min, self._floor)
        else:
            margin = None
        out = self._avoid.safe_path_lengths(
            starts, r_min, goals_xy, goal_th, self._zones(zones), margin_m=margin
        )
        return np.asarray(out, dtype=np.float64)

    def path(
        self,
        start: tuple[float, float, float],
        r_min: float,
        goal_xy: tuple[float, float],
        goal_th: float,
        zones: F64,
    ) -> Any:
        return self._avoid.safe_path(
            start, r_min, goal_xy, goal_th, self._zones(zones), margin_m=self._margin_for(r_min)
        )

    def loiter(
        self, pose: tuple[float, float, float], r_min: float, zones: F64, turning: float = 0.0
    ) -> Any:
        return self._avoid.safe_loiter(pose, r_min, self._zones(zones), turning)


@dataclass(frozen=True)
class _Track:
    """A path issued to a vehicle, sampled once so later checks are O(1) scalar maths."""

    path: Any
    t_s: float
    """When it was issued (the vehicle was at its start)."""
    step_m: float
    xs: list[float]
    ys: list[float]
    ths: list[float]
    length_m: float
    """The path's length (read once)."""

    @staticmethod
    def step_for(speed_mps: float) -> float:
        """Sampling step, metres: half a second of flight, at least 1 m."""
        return max(0.5 * speed_mps, 1.0)

    @staticmethod
    def of(path: Any, t_s: float, speed_mps: float) -> _Track:
        step = _Track.step_for(speed_mps)
        x, y, th = path.sample(step)
        return _Track(path, t_s, step, np.asarray(x).tolist(), np.asarray(y).tolist(),
                      np.asarray(th).tolist(), float(path.length_m))  # fmt: skip

    def index(self, s_m: float) -> int:
        return min(max(round(s_m / self.step_m), 0), len(self.xs) - 1)

    def expected_s(self, t_s: float, speed_mps: float) -> float:
        return speed_mps * (t_s - self.t_s)

    def remaining(self, t_s: float, speed_mps: float) -> bool:
        return self.expected_s(t_s, speed_mps) < self.length_m

    def on_track(self, t_s: float, x: float, y: float, speed_mps: float, tol_m: float) -> bool:
        """Still where the path expects the vehicle now (within tol_m), and not at its end."""
        s = self.expected_s(t_s, speed_mps)
        if s >= self.length_m:
            return False
        i = self.index(s)
        return math.hypot(self.xs[i] - x, self.ys[i] - y) <= tol_m

    def follow(
        self, t_s: float, x: float, y: float, speed_mps: float, tol_m: float
    ) -> float | None:
        """`course(t_s, speed_mps)` if `on_track(...)`, else None: both from one arc length."""
        s = speed_mps * (t_s - self.t_s)
        if s >= self.length_m:
            return None
        last, step = len(self.xs) - 1, self.step_m  # index(), inlined: once per vehicle
        i = min(max(round(s / step), 0), last)
        if not math.hypot(self.xs[i] - x, self.ys[i] - y) <= tol_m:
            return None
        return self.ths[min(max(round((s + speed_mps * 2.0) / step), 0), last)]

    def course_near(self, x: float, y: float, speed_mps: float, tol_m: float) -> float | None:
        """The heading 2 s of flight past the path's nearest sample, if within tol_m.

        For a loiter circle, which is a place to be rather than a schedule: a vehicle
        that lags behind it (a slow course loop, a late link) is still on its way there.
        """
        d = np.hypot(np.asarray(self.xs) - x, np.asarray(self.ys) - y)
        i = int(np.argmin(d))
        if not float(d[i]) <= tol_m:
            return None
        return self.ths[self.index(i * self.step_m + speed_mps * 2.0)]

    def course(self, t_s: float, speed_mps: float, lookahead_s: float = 2.0) -> float:
        """The path's heading lookahead_s of flight ahead of where the vehicle should be.

        Informational: a follower steers along `path` with planner.guidance.
        """
        return self.ths[self.index(self.expected_s(t_s, speed_mps) + speed_mps * lookahead_s)]


def _clear_track(path: Any, zones: F64, t_s: float, speed_mps: float) -> _Track | None:
    """A new path sampled for tracking, or None if it touches a zone (defence in depth).

    Every point of the path lies within step / 2 of a sample (samples every step
    metres of arc, the end included), so samples all farther than step / 2 + 1 m
    from every zone clear the path; otherwise the exact `min_clearance_m` decides.
    """
    step = _Track.step_for(speed_mps)
    x, y, th = (np.asarray(a, dtype=np.float64) for a in path.sample(step))
    touches = (
        zones.shape[0] > 0
        and not _samples_clear(x, y, step, zones)
        and not float(path.min_clearance_m(zones)) >= 0.0
    )
    if touches:
        return None
    return _Track(path, t_s, step, x.tolist(), y.tolist(), th.tolist(), float(path.length_m))


def _samples_clear(x: F64, y: F64, step_m: float, zones: F64) -> bool:
    """True when every sample is farther than step_m / 2 + 1 m from every zone's disk."""
    gap = (
        np.hypot(x[:, None] - zones[None, :, 0], y[:, None] - zones[None, :, 1]) - zones[None, :, 2]
    )
    return bool(float(gap.min()) > 0.5 * step_m + 1.0)


def _escape_course(pose: tuple[float, float, float], zones: F64) -> float:
    """Straight away from the nearest zone's centre (or keep the course without zones)."""
    x, y, th = pose
    if zones.shape[0] == 0:
        return th
    d = np.hypot(zones[:, 0] - x, zones[:, 1] - y) - zones[:, 2]
    j = int(np.argmin(d))
    return float(math.atan2(y - zones[j, 1], x - zones[j, 0]))
