"""The GCS's mission bookkeeping, free of MAVLink and asyncio.

`MissionState` turns telemetry samples (local metres, mission time) into the
`planner.world.World` the planner steps on: it moves the targets with the
mission file's motion model (`planner.sim.motion`), lets pop-up targets appear at
`appears_s`, tracks each target's last-visit time from the vehicles' positions
(DESIGN §3: visited while a UAV is inside its disk) and reports the visits that
start, so the service can record them. It also writes the telemetry trace (DESIGN
§5 shape) from which the end-of-mission summary is recomputed.

`MissionClock` maps each vehicle's own clock (time_boot_ms) to mission time;
`ClockLag` says how far one vehicle's clock persistently runs behind it.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import IO, Any

from link.missionlog import ClockRecord, TargetRecord
from planner.scenario import Scenario
from planner.sim.motion import advance_targets
from planner.units import theta_to_compass_deg
from planner.world import Target, Vehicle, World


@dataclass(frozen=True)
class Freshness:
    """Coverage and worst idle time so far, for the live status line (DESIGN §5 keys)."""

    visited: int
    """Targets visited at least once."""
    appeared: int
    """Targets that have appeared."""
    worst_idle_s: float
    """Largest idle time of any target so far (its current one included), seconds."""
    worst_target: int | None
    """The target with that idle time (None: no target has appeared)."""


@dataclass(frozen=True)
class VehicleSample:
    """One vehicle as the GCS last heard it, in the mission frame."""

    id: int
    x_m: float
    """East, metres."""
    y_m: float
    """North, metres."""
    course_rad: float
    """Course over ground, radians CCW from east."""
    speed_mps: float
    """Ground speed, m/s."""
    t_s: float
    """Mission time of the sample (the vehicle's clock mapped to mission time)."""
    alive: bool = True
    """False while the vehicle is lost (heartbeat silence)."""
    turn_rate_rps: float = 0.0
    """Course rate, rad/s CCW (from the bank: -g tan(roll) / V, roll positive right)."""

    def extrapolated(self, t_s: float, max_dt_s: float = 2.0) -> VehicleSample:
        """Dead-reckoned along its course to mission time t_s (at most max_dt_s ahead).

        Compensates the age of the last telemetry sample, so the planner and the
        path follower see where the vehicle is now, not where it was.
        """
        dt = min(max(t_s - self.t_s, 0.0), max_dt_s)
        if dt == 0.0:
            return self
        return replace(
            self,
            x_m=self.x_m + self.speed_mps * math.cos(self.course_rad) * dt,
            y_m=self.y_m + self.speed_mps * math.sin(self.course_rad) * dt,
            t_s=self.t_s + dt,
        )


class MissionClock:
    """Mission time from the vehicles' own clocks: t_s = boot_s - offset_s, per vehicle.

    With `anchor_at_zero` (the mock, whose sim clock starts at mission t 0) a new
    vehicle's offset is 0; otherwise (a real SITL or aircraft) the offset is chosen
    when the vehicle is first heard so that it joins at the current mission time.
    A vehicle whose clock goes backwards (it rebooted) is re-anchored to the
    mission time it had reached. Offsets come from and go to the mission record.
    """

    def __init__(
        self,
        anchor_at_zero: bool,
        start_s: float = 0.0,
        records: Mapping[int, ClockRecord] | None = None,
    ) -> None:
        self.anchor_at_zero = anchor_at_zero
        self._now_s = start_s
        self._offset: dict[int, float] = {}
        self._last_boot: dict[int, float] = {}
        for vid, rec in (records or {}).items():
            self._offset[vid] = rec.offset_s
            self._last_boot[vid] = rec.last_boot_s

    @property
    def now_s(self) -> float:
        """The latest mission time any vehicle has reported (never decreases)."""
        return self._now_s

    def mission_time(self, vehicle_id: int, boot_s: float) -> float:
        """Map a vehicle clock reading to mission time, anchoring the vehicle if new."""
        if vehicle_id not in self._offset:
            self._offset[vehicle_id] = 0.0 if self.anchor_at_zero else boot_s - self._now_s
        elif boot_s + 1e-9 < self._last_boot.get(vehicle_id, -math.inf) - 1.0:
            # The vehicle rebooted: continue from the mission time we had reached.
            self._offset[vehicle_id] = boot_s - self._now_s
        self._last_boot[vehicle_id] = boot_s
        t = boot_s - self._offset[vehicle_id]
        self._now_s = max(self._now_s, t)
        return t

    def earlier_time(self, vehicle_id: int, boot_s: float) -> float | None:
        """Mission time of a reading older than the vehicle's latest, changing nothing.

        None for a vehicle not anchored yet, and for a reading from before its reboot
        (that would map beyond the mission time reached).
        """
        off = self._offset.get(vehicle_id)
        if off is None:
            return None
        t = boot_s - off
        return t if t <= self._now_s + 1e-6 else None

    def join(self, vehicle_id: int, boot_s: float, tolerance_s: float) -> None:
        """Anchor a vehicle that comes up after the mission started, at the current time.

        With `anchor_at_zero` its own clock is kept when it agrees with mission time
        within `tolerance_s` (another vehicle of the same simulator); a clock that does
        not (a simulator started later, an aircraft booted earlier) is offset so the
        vehicle joins now. An already anchored vehicle keeps its offset.
        """
        if vehicle_id in self._offset:
            return
        keep = self.anchor_at_zero and abs(boot_s - self._now_s) <= tolerance_s
        self._offset[vehicle_id] = 0.0 if keep else boot_s - self._now_s
        self._last_boot[vehicle_id] = boot_s

    def records(self) -> dict[int, ClockRecord]:
        return {
            vid: ClockRecord(off, self._last_boot.get(vid, 0.0))
            for vid, off in self._offset.items()
        }


class ClockLag:
    """How far one vehicle's clock runs behind the mission clock, persistently.

    The mission clock is the furthest any vehicle's clock has got. Vehicles of one
    simulator, or real aircraft, keep the same rate, but two simulators at a speed-up
    do not: PX4 SITL beside ArduPlane SITL, both at 5x, ran at 4.72x against 5.01x
    here, so the PX4 vehicle's readings fell behind the mission clock by 6 % of the
    mission although it was heard all the time (a 5 s heartbeat timeout called it lost
    after 88 s, for good).

    `update` takes each reading that advanced the vehicle's clock. Its lag is that
    drift plus the reading's own age, and the age can be long: a vehicle that fell
    silent while the GCS was busy planning is read last with all the others' clocks
    gone on. So the estimate may grow by at most `max_drift` per second of the
    vehicle's own clock between two readings (a clock up to that much slower is
    followed); anything beyond is silence, not drift. It falls at once.
    """

    def __init__(self, max_drift: float = 0.25) -> None:
        self.max_drift = max_drift
        self._t_s: float | None = None
        self._lag_s = 0.0

    def update(self, now_s: float, vehicle_t_s: float) -> float:
        """A reading that maps to `vehicle_t_s`, seen at mission time `now_s`; the lag."""
        lag = max(0.0, now_s - vehicle_t_s)
        if self._t_s is not None:
            grown = self._lag_s + self.max_drift * max(0.0, vehicle_t_s - self._t_s)
            lag = min(lag, grown)
        self._t_s, self._lag_s = vehicle_t_s, lag
        return lag

    @property
    def lag_s(self) -> float:
        return self._lag_s


class MissionState:
    """Targets, visits and the planner's World for one mission."""

    def __init__(
        self,
        scenario: Scenario,
        turn_radius_m: Mapping[int, float],
        max_bank_deg: Mapping[int, float],
        start_s: float = 0.0,
        targets: Mapping[int, TargetRecord] | None = None,
    ) -> None:
        self.scenario = scenario
        self._turn_radius_m = dict(turn_radius_m)
        self._max_bank_deg = dict(max_bank_deg)
        self._t_s = start_s
        base = [t.to_target() for t in scenario.targets]
        if targets:
            base = [_restore(t, targets.get(t.id)) for t in base]
        self._targets: tuple[Target, ...] = tuple(base)
        self._inside: set[tuple[int, int]] = set()
        """(vehicle id, target id) pairs inside a target disk at the last observation."""
        self._appeared = {t.id for t in self._targets if t.active(start_s)}
        self._watch_from_s: float | None = None
        """Mission time of this run's first observation: a never-visited target idles from
        the later of it and its appearance (as the summary counts from the trace's start)."""
        self._worst_gap: dict[int, float] = {}
        """Target id -> the largest idle time a visit ended so far in this run, seconds."""

    @property
    def t_s(self) -> float:
        return self._t_s

    @property
    def targets(self) -> tuple[Target, ...]:
        return self._targets

    def set_turn_radius(self, vehicle_id: int, radius_m: float) -> None:
        """The R_min to plan `vehicle_id` with (a vehicle that came up late, calibrated)."""
        self._turn_radius_m[vehicle_id] = radius_m

    def advance_to(self, t_s: float) -> list[int]:
        """Move targets to mission time t_s; returns ids of targets that popped up."""
        if t_s <= self._t_s:
            return []
        self._targets = advance_targets(
            self._targets, self.scenario.region, t_s - self._t_s, t_s=self._t_s
        )
        self._t_s = t_s
        popped = [t.id for t in self._targets if t.active(t_s) and t.id not in self._appeared]
        self._appeared.update(popped)
        return popped

    def observe(self, samples: Iterable[VehicleSample]) -> list[tuple[int, int]]:
        """`observe_tracks` with one position per vehicle, at the current time.

        Returns the (target id, vehicle id) visits that start now; vehicles absent from
        `samples` or not alive leave every disk.
        """
        given = list(samples)
        tracks = {s.id: [(self._t_s, s.x_m, s.y_m)] for s in given}
        return [
            (tid, vid)
            for _, tid, vid in self.observe_tracks(tracks, {s.id: s.alive for s in given})
        ]

    def observe_tracks(
        self,
        tracks: Mapping[int, Sequence[tuple[float, float, float]]],
        alive: Mapping[int, bool],
    ) -> list[tuple[float, int, int]]:
        """Visits and last-visit times from every position report since the last call.

        `tracks` maps vehicle id -> its (mission t_s, x_m, y_m) reports, each tested at
        its own time against the targets moved on to that time (reports older than the
        state's time see them where they are now). Testing every report, not only the
        latest when the GCS gets round to it, makes the record independent of how late a
        loaded host or a long planning cycle leaves the loop. Vehicles not in `alive` (or
        not alive) visit nothing and leave every disk. Returns (t_s, target id, vehicle
        id) of the visits that start, in time order.
        """
        reports = sorted(
            (t, vid, x, y)
            for vid, pts in tracks.items()
            if alive.get(vid, False)
            for t, x, y in pts
        )
        inside = {(v, j) for v, j in self._inside if alive.get(v, False)}
        if reports and self._watch_from_s is None:
            self._watch_from_s = min(reports[0][0], self._t_s)
        last = {tg.id: tg.last_visit_s for tg in self._targets}
        work, t_work = self._targets, self._t_s
        started: list[tuple[float, int, int]] = []
        for t, vid, x, y in reports:
            if t > t_work:
                work = advance_targets(work, self.scenario.region, t - t_work, t_s=t_work)
                t_work = t
            for tgt in work:
                key = (vid, tgt.id)
                if not (tgt.active(t) and math.hypot(x - tgt.x_m, y - tgt.y_m) <= tgt.radius_m):
                    inside.discard(key)
                    continue
                if key not in inside:
                    if all(j != tgt.id for _, j in inside):  # nobody was on it: a gap ends
                        gap = t - self._idle_since(tgt, last[tgt.id])
                        self._worst_gap[tgt.id] = max(self._worst_gap.get(tgt.id, 0.0), gap)
                    inside.add(key)
                    started.append((t, tgt.id, vid))
                prev = last[tgt.id]
                last[tgt.id] = t if prev is None else max(prev, t)
        self._inside = inside
        self._targets = tuple(
            tg if last[tg.id] == tg.last_visit_s else replace(tg, last_visit_s=last[tg.id])
            for tg in self._targets
        )
        return started

    def world(self, samples: Sequence[VehicleSample]) -> World:
        """The planner's World at the current time from the vehicles' samples."""
        vehicles = tuple(
            Vehicle(
                id=s.id,
                x_m=s.x_m,
                y_m=s.y_m,
                theta_rad=s.course_rad,
                speed_mps=s.speed_mps,
                max_bank_deg=self._max_bank_deg[s.id],
                alive=s.alive,
                turn_radius_m=self._turn_radius_m.get(s.id),
                turn_rate_rps=s.turn_rate_rps,
            )
            for s in samples
        )
        return World(
            t_s=self._t_s,
            region=self.scenario.region,
            vehicles=vehicles,
            targets=self._targets,
            zones=self.scenario.forbidden,
        )

    def _idle_since(self, target: Target, last_visit_s: float | None) -> float:
        """When the target's idle time started: the later of its appearance and last visit
        (for a target never visited: of its appearance and this run's first look)."""
        if last_visit_s is None:
            watch = self._t_s if self._watch_from_s is None else self._watch_from_s
            return max(target.appears_s, watch)
        return max(last_visit_s, target.appears_s)

    def freshness(self) -> Freshness:
        """Coverage and worst idle so far, from this run's observations (`observe`)."""
        t = self._t_s
        now = {tid for _, tid in self._inside}
        worst, worst_id, visited, appeared = 0.0, None, 0, 0
        for tgt in self._targets:
            if not tgt.active(t):
                continue
            appeared += 1
            visited += tgt.last_visit_s is not None
            idle = self._worst_gap.get(tgt.id, 0.0)
            if tgt.id not in now:
                idle = max(idle, t - self._idle_since(tgt, tgt.last_visit_s))
            if worst_id is None or idle > worst:
                worst, worst_id = idle, tgt.id
        return Freshness(visited, appeared, worst, worst_id)

    def total_information(self) -> float:
        return float(sum(t.collected_info(self._t_s) for t in self._targets))

    def target_records(self) -> list[TargetRecord]:
        return [
            TargetRecord(t.id, t.x_m, t.y_m, t.theta_rad, t.last_visit_s) for t in self._targets
        ]


def _repair(path: Path) -> float:
    """Drop a partial last line (a GCS killed mid-write); return the last row's time."""
    if not path.exists():
        return -math.inf
    data = path.read_bytes()
    end = data.rfind(b"\n") + 1
    if end < len(data):
        with path.open("r+b") as fh:
            fh.truncate(end)
    last = data[:end].rstrip(b"\n").rsplit(b"\n", 1)[-1]
    if not last:
        return -math.inf
    try:
        return float(json.loads(last)["t"])
    except (ValueError, KeyError):
        return -math.inf


def _restore(target: Target, rec: TargetRecord | None) -> Target:
    if rec is None:
        return target
    return replace(
        target, x_m=rec.x_m, y_m=rec.y_m, theta_rad=rec.theta_rad, last_visit_s=rec.last_visit_s
    )


class TraceWriter:
    """Appends DESIGN §5 trace rows (the GCS's telemetry view) to a JSON Lines file."""

    def __init__(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self.last_t_s = _repair(path)
        """Time of the last complete row already in the file (-inf for a new file)."""
        self._fh: IO[str] | None = path.open("a", encoding="utf-8")

    def write(
        self,
        t_s: float,
        samples: Sequence[VehicleSample],
        assigned: Mapping[int, int | None],
        targets: Sequence[Target],
    ) -> None:
        if self._fh is None or t_s <= self.last_t_s:
            return  # rows stay in time order across a restart
        self.last_t_s = t_s
        row: dict[str, Any] = {
            "t": round(t_s, 3),
            "uavs": [
                {
                    "id": s.id,
                    "x": round(s.x_m, 2),
                    "y": round(s.y_m, 2),
                    "heading_deg": round(float(theta_to_compass_deg(s.course_rad)), 2),
                    "alive": s.alive,
                    "target": assigned.get(s.id),
                }
                for s in samples
            ],
            "targets": [
                {
                    "id": t.id,
                    "x": round(t.x_m, 2),
                    "y": round(t.y_m, 2),
                    "radius_m": t.radius_m,
                    "active": t.active(t_s),
                }
                for t in targets
            ],
        }
        self._fh.write(json.dumps(row) + "\n")

    def flush(self) -> None:
        if self._fh is not None:
            self._fh.flush()

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None
