"""The mission record: one SQLite database per log directory, plus one .tlog per vehicle.

The database (schema in docs/missionlog.md) holds the mission, the planner's
decision for every vehicle at every planning period, visits, events and the
vehicles' states. It is what makes a restart lose nothing: the GCS commits at
least once per planning period in WAL mode, so after a SIGKILL the record still
holds the elapsed mission time, every target's last-visit time and position, and
the mapping from each vehicle's clock to mission time; `MissionLog.open` on the
same directory resumes the unfinished mission instead of starting a new one.

The .tlog files are the standard MAVLink telemetry log: each raw frame preceded
by its host receive/send time as an 8-byte big-endian count of microseconds
since the Unix epoch, the format pymavlink's `mavlogdump.py` and every ground
station read.

Times in the database are mission seconds (`t_s`) unless named `*_wall_s`
(Unix seconds) or `boot_s` (a vehicle's own clock, time_boot_ms / 1000).
"""

from __future__ import annotations

import json
import sqlite3
import struct
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, BinaryIO, Self

DB_NAME = "mission.sqlite"
"""File name of the mission record inside the log directory."""

SCHEMA_VERSION = 1

RESUMABLE = ("running", "stopped")
"""Statuses of a mission that a GCS started on the same log directory continues."""

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (
    key TEXT PRIMARY KEY,
    value TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS missions (
    id INTEGER PRIMARY KEY,
    name TEXT NOT NULL,
    scenario_path TEXT NOT NULL,
    fleet_path TEXT NOT NULL,
    started_wall_s REAL NOT NULL,
    updated_wall_s REAL NOT NULL,
    elapsed_s REAL NOT NULL DEFAULT 0,
    status TEXT NOT NULL DEFAULT 'running',
    starts INTEGER NOT NULL DEFAULT 1,
    summary_json TEXT
);
CREATE TABLE IF NOT EXISTS clocks (
    mission_id INTEGER NOT NULL REFERENCES missions(id),
    vehicle_id INTEGER NOT NULL,
    offset_s REAL NOT NULL,
    last_boot_s REAL NOT NULL,
    PRIMARY KEY (mission_id, vehicle_id)
);
CREATE TABLE IF NOT EXISTS targets (
    mission_id INTEGER NOT NULL REFERENCES missions(id),
    target_id INTEGER NOT NULL,
    x_m REAL NOT NULL,
    y_m REAL NOT NULL,
    theta_rad REAL NOT NULL,
    last_visit_s REAL,
    PRIMARY KEY (mission_id, target_id)
);
CREATE TABLE IF NOT EXISTS decisions (
    mission_id INTEGER NOT NULL REFERENCES missions(id),
    t_s REAL NOT NULL,
    vehicle_id INTEGER NOT NULL,
    target_id INTEGER,
    mode TEXT NOT NULL,
    course_deg REAL NOT NULL,
    plan_ms REAL NOT NULL
);
CREATE INDEX IF NOT EXISTS decisions_t ON decisions (mission_id, t_s);
CREATE TABLE IF NOT EXISTS visits (
    mission_id INTEGER NOT NULL REFERENCES missions(id),
    t_s REAL NOT NULL,
    target_id INTEGER NOT NULL,
    vehicle_id INTEGER NOT NULL
);
CREATE TABLE IF NOT EXISTS events (
    mission_id INTEGER NOT NULL REFERENCES missions(id),
    t_s REAL NOT NULL,
    wall_s REAL NOT NULL,
    kind TEXT NOT NULL,
    vehicle_id INTEGER,
    target_id INTEGER,
    detail TEXT NOT NULL DEFAULT ''
);
CREATE TABLE IF NOT EXISTS vehicle_states (
    mission_id INTEGER NOT NULL REFERENCES missions(id),
    t_s REAL NOT NULL,
    vehicle_id INTEGER NOT NULL,
    x_m REAL NOT NULL,
    y_m REAL NOT NULL,
    heading_deg REAL NOT NULL,
    speed_mps REAL NOT NULL,
    alive INTEGER NOT NULL,
    target_id INTEGER
);
CREATE INDEX IF NOT EXISTS vehicle_states_t ON vehicle_states (mission_id, t_s);
CREATE TABLE IF NOT EXISTS settings (
    mission_id INTEGER NOT NULL REFERENCES missions(id),
    vehicle_id INTEGER NOT NULL,
    name TEXT NOT NULL,
    previous REAL NOT NULL,
    value REAL NOT NULL,
    set_wall_s REAL NOT NULL,
    restored_wall_s REAL,
    PRIMARY KEY (mission_id, vehicle_id, name)
);
"""


@dataclass(frozen=True)
class TargetRecord:
    """A target's dynamic state as last committed."""

    target_id: int
    x_m: float
    y_m: float
    theta_rad: float
    """Direction of motion, radians CCW from east."""
    last_visit_s: float | None
    """Mission time of the last visit; None = never visited."""


@dataclass(frozen=True)
class ClockRecord:
    """How one vehicle's clock maps to mission time: t_s = boot_s - offset_s."""

    offset_s: float
    last_boot_s: float
    """The vehicle clock at the last checkpoint; a smaller value later means a reboot."""


@dataclass(frozen=True)
class VisitRecord:
    t_s: float
    target_id: int
    vehicle_id: int


@dataclass(frozen=True)
class EventRecord:
    t_s: float
    kind: str
    vehicle_id: int | None
    target_id: int | None
    detail: str


@dataclass(frozen=True)
class MissionRecord:
    id: int
    name: str
    scenario_path: str
    fleet_path: str
    elapsed_s: float
    status: str
    """'running' until the mission ends, then 'finished' or 'stopped'."""
    starts: int
    """How many times a GCS started (1) or resumed (>1) this mission."""
    summary: dict[str, Any] | None


@dataclass(frozen=True)
class SettingRecord:
    """One autopilot parameter the GCS changed on a vehicle."""

    vehicle_id: int
    name: str
    previous: float
    """The value before the GCS set it (what a clean end restores)."""
    value: float
    """The value the GCS set."""
    set_wall_s: float
    restored_wall_s: float | None
    """When the previous value was written back; None while not (yet) restored."""


class MissionLog:
    """The SQLite mission record of one log directory. Use `MissionLog.open`.

    Writes are buffered in one transaction and made durable by `checkpoint`,
    which the service calls every planning period (and `close` calls last).
    """

    def __init__(
        self, conn: sqlite3.Connection, mission_id: int, resumed: bool, wall: Callable[[], float]
    ) -> None:
        self._conn = conn
        self.mission_id = mission_id
        """Row id of the mission in `missions`."""
        self.resumed = resumed
        """True when this log continues a mission a previous GCS left unfinished."""
        self._wall = wall

    # -- opening -------------------------------------------------------------------------

    @classmethod
    def open(
        cls,
        log_dir: Path,
        *,
        name: str,
        scenario_path: Path | str,
        fleet_path: Path | str,
        wall: Callable[[], float] = time.time,
    ) -> MissionLog:
        """Open (creating if needed) `log_dir/mission.sqlite`.

        Resumes the newest mission if it has the same name and did not reach its end
        (status 'running' after a crash, 'stopped' after a signal); otherwise starts
        a new mission row.
        """
        log_dir.mkdir(parents=True, exist_ok=True)
        conn = sqlite3.connect(log_dir / DB_NAME, isolation_level=None)
        conn.execute("PRAGMA journal_mode=WAL")
        conn.execute("PRAGMA synchronous=NORMAL")
        conn.executescript(_SCHEMA)
        conn.execute(
            "INSERT OR IGNORE INTO meta(key, value) VALUES ('schema_version', ?)",
            (str(SCHEMA_VERSION),),
        )
        row = conn.execute(
            "SELECT id, name, status FROM missions ORDER BY id DESC LIMIT 1"
        ).fetchone()
        now = wall()
        conn.execute("BEGIN")
        if row is not None and row[2] in RESUMABLE and row[1] == name:
            mission_id = int(row[0])
            conn.execute(
                "UPDATE missions SET starts = starts + 1, status = 'running', updated_wall_s = ?"
                " WHERE id = ?",
                (now, mission_id),
            )
            resumed = True
        else:
            cur = conn.execute(
                "INSERT INTO missions(name, scenario_path, fleet_path, started_wall_s,"
                " updated_wall_s) VALUES (?, ?, ?, ?, ?)",
                (name, str(scenario_path), str(fleet_path), now, now),
            )
            assert cur.lastrowid is not None
            mission_id = cur.lastrowid
            resumed = False
        conn.execute("COMMIT")
        conn.execute("BEGIN")
        return cls(conn, mission_id, resumed, wall)

    # -- what a resumed GCS reads --------------------------------------------------------

    def mission(self) -> MissionRecord:
        return _mission_row(self._conn, self.mission_id)

    @property
    def elapsed_s(self) -> float:
        """Mission time at the last checkpoint (0 for a new mission)."""
        return self.mission().elapsed_s

    def targets(self) -> dict[int, TargetRecord]:
        rows = self._conn.execute(
            "SELECT target_id, x_m, y_m, theta_rad, last_visit_s FROM targets WHERE mission_id = ?",
            (self.mission_id,),
        )
        return {int(r[0]): TargetRecord(int(r[0]), r[1], r[2], r[3], r[4]) for r in rows}

    def clocks(self) -> dict[int, ClockRecord]:
        rows = self._conn.execute(
            "SELECT vehicle_id, offset_s, last_boot_s FROM clocks WHERE mission_id = ?",
            (self.mission_id,),
        )
        return {int(r[0]): ClockRecord(r[1], r[2]) for r in rows}

    def visits(self) -> list[VisitRecord]:
        return _visits(self._conn, self.mission_id)

    def events(self) -> list[EventRecord]:
        return _events(self._conn, self.mission_id)

    def trace_rows(self) -> Iterator[dict[str, Any]]:
        """The recorded vehicle states as DESIGN §5 trace rows (targets left empty)."""
        return _trace_rows(self._conn, self.mission_id)

    def plan_times_ms(self) -> list[float]:
        """One planning time per planning period (the recorded per-step plan_ms)."""
        rows = self._conn.execute(
            "SELECT MAX(plan_ms) FROM decisions WHERE mission_id = ? GROUP BY t_s ORDER BY t_s",
            (self.mission_id,),
        )
        return [float(r[0]) for r in rows]

    # -- what the running GCS writes -----------------------------------------------------

    def set_clock(self, vehicle_id: int, offset_s: float, boot_s: float) -> None:
        self._conn.execute(
            "INSERT INTO clocks(mission_id, vehicle_id, offset_s, last_boot_s) VALUES (?, ?, ?, ?)"
            " ON CONFLICT(mission_id, vehicle_id) DO UPDATE SET offset_s = excluded.offset_s,"
            " last_boot_s = excluded.last_boot_s",
            (self.mission_id, vehicle_id, offset_s, boot_s),
        )

    def set_target(self, rec: TargetRecord) -> None:
        self._conn.execute(
            "INSERT INTO targets(mission_id, target_id, x_m, y_m, theta_rad, last_visit_s)"
            " VALUES (?, ?, ?, ?, ?, ?) ON CONFLICT(mission_id, target_id) DO UPDATE SET"
            " x_m = excluded.x_m, y_m = excluded.y_m, theta_rad = excluded.theta_rad,"
            " last_visit_s = excluded.last_visit_s",
            (self.mission_id, rec.target_id, rec.x_m, rec.y_m, rec.theta_rad, rec.last_visit_s),
        )

    def add_decision(
        self,
        t_s: float,
        vehicle_id: int,
        target_id: int | None,
        mode: str,
        course_deg: float,
        plan_ms: float,
    ) -> None:
        self._conn.execute(
            "INSERT INTO decisions VALUES (?, ?, ?, ?, ?, ?, ?)",
            (self.mission_id, t_s, vehicle_id, target_id, mode, course_deg, plan_ms),
        )

    def add_visit(self, t_s: float, target_id: int, vehicle_id: int) -> None:
        """A vehicle entered a target's disk (a visit starts)."""
        self._conn.execute(
            "INSERT INTO visits VALUES (?, ?, ?, ?)", (self.mission_id, t_s, target_id, vehicle_id)
        )

    def add_event(
        self,
        t_s: float,
        kind: str,
        vehicle_id: int | None = None,
        target_id: int | None = None,
        detail: str = "",
    ) -> None:
        """kinds used by the GCS: start, resume, lost, rejoined, popup, stop, finish, error."""
        self._conn.execute(
            "INSERT INTO events VALUES (?, ?, ?, ?, ?, ?, ?)",
            (self.mission_id, t_s, self._wall(), kind, vehicle_id, target_id, detail),
        )

    def add_settings(self, vehicle_id: int, changes: Iterable[Any]) -> None:
        """Autopilot parameters the GCS set on a vehicle (`link.safety.SettingChange`s).

        The first previous value of a name is kept: a resumed GCS that reads our own
        value back must not take it for the owner's.
        """
        now = self._wall()
        for c in changes:
            self._conn.execute(
                "INSERT INTO settings VALUES (?, ?, ?, ?, ?, ?, NULL)"
                " ON CONFLICT (mission_id, vehicle_id, name)"
                " DO UPDATE SET value = excluded.value, set_wall_s = excluded.set_wall_s,"
                " restored_wall_s = NULL",
                (self.mission_id, vehicle_id, c.name, float(c.previous), float(c.value), now),
            )

    def mark_restored(self, vehicle_id: int) -> None:
        """The vehicle's parameters got their previous values back."""
        self._conn.execute(
            "UPDATE settings SET restored_wall_s = ? WHERE mission_id = ? AND vehicle_id = ?",
            (self._wall(), self.mission_id, vehicle_id),
        )

    def settings(self, vehicle_id: int | None = None) -> list[SettingRecord]:
        """The recorded parameter changes (of one vehicle, or all), in name order."""
        rows = self._conn.execute(
            "SELECT vehicle_id, name, previous, value, set_wall_s, restored_wall_s FROM settings"
            " WHERE mission_id = ? AND (? IS NULL OR vehicle_id = ?) ORDER BY vehicle_id, name",
            (self.mission_id, vehicle_id, vehicle_id),
        ).fetchall()
        return [SettingRecord(*r) for r in rows]

    def add_vehicle_state(
        self,
        t_s: float,
        vehicle_id: int,
        x_m: float,
        y_m: float,
        heading_deg: float,
        speed_mps: float,
        alive: bool,
        target_id: int | None,
    ) -> None:
        self._conn.execute(
            "INSERT INTO vehicle_states VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (
                self.mission_id,
                t_s,
                vehicle_id,
                x_m,
                y_m,
                heading_deg,
                speed_mps,
                int(alive),
                target_id,
            ),
        )

    def checkpoint(self, elapsed_s: float) -> None:
        """Record the elapsed mission time and commit everything written since the last one."""
        self._conn.execute(
            "UPDATE missions SET elapsed_s = MAX(elapsed_s, ?), updated_wall_s = ? WHERE id = ?",
            (elapsed_s, self._wall(), self.mission_id),
        )
        self._conn.execute("COMMIT")
        self._conn.execute("BEGIN")

    def finish(self, status: str, summary: dict[str, Any]) -> None:
        """End the mission ('finished' at its duration, 'stopped' on a signal) with its summary."""
        self._conn.execute(
            "UPDATE missions SET status = ?, summary_json = ?, updated_wall_s = ? WHERE id = ?",
            (status, json.dumps(summary), self._wall(), self.mission_id),
        )
        self._conn.execute("COMMIT")
        self._conn.execute("BEGIN")

    def close(self) -> None:
        """Commit what is pending and close the database (idempotent)."""
        if self._conn is None:
            return
        if self._conn.in_transaction:
            self._conn.execute("COMMIT")
        self._conn.close()
        self._conn = None  # type: ignore[assignment]

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self, et: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


# -- read-only access (tests, tools) ------------------------------------------------------


def read_missions(db_path: Path) -> list[MissionRecord]:
    """Every mission in a record, oldest first (opens read-only)."""
    with _ro(db_path) as conn:
        ids = [int(r[0]) for r in conn.execute("SELECT id FROM missions ORDER BY id")]
        return [_mission_row(conn, i) for i in ids]


def read_visits(db_path: Path, mission_id: int) -> list[VisitRecord]:
    with _ro(db_path) as conn:
        return _visits(conn, mission_id)


def read_events(db_path: Path, mission_id: int) -> list[EventRecord]:
    with _ro(db_path) as conn:
        return _events(conn, mission_id)


def read_targets(db_path: Path, mission_id: int) -> dict[int, TargetRecord]:
    with _ro(db_path) as conn:
        rows = conn.execute(
            "SELECT target_id, x_m, y_m, theta_rad, last_visit_s FROM targets WHERE mission_id = ?",
            (mission_id,),
        )
        return {int(r[0]): TargetRecord(int(r[0]), r[1], r[2], r[3], r[4]) for r in rows}


class _ro:
    def __init__(self, db_path: Path) -> None:
        self._conn = sqlite3.connect(f"file:{db_path}?mode=ro", uri=True)

    def __enter__(self) -> sqlite3.Connection:
        return self._conn

    def __exit__(self, *exc: object) -> None:
        self._conn.close()


def _mission_row(conn: sqlite3.Connection, mission_id: int) -> MissionRecord:
    r = conn.execute(
        "SELECT id, name, scenario_path, fleet_path, elapsed_s, status, starts, summary_json"
        " FROM missions WHERE id = ?",
        (mission_id,),
    ).fetchone()
    summary = json.loads(r[7]) if r[7] else None
    return MissionRecord(int(r[0]), r[1], r[2], r[3], float(r[4]), r[5], int(r[6]), summary)


def _visits(conn: sqlite3.Connection, mission_id: int) -> list[VisitRecord]:
    rows = conn.execute(
        "SELECT t_s, target_id, vehicle_id FROM visits WHERE mission_id = ? ORDER BY t_s, rowid",
        (mission_id,),
    )
    return [VisitRecord(float(r[0]), int(r[1]), int(r[2])) for r in rows]


def _events(conn: sqlite3.Connection, mission_id: int) -> list[EventRecord]:
    rows = conn.execute(
        "SELECT t_s, kind, vehicle_id, target_id, detail FROM events WHERE mission_id = ?"
        " ORDER BY rowid",
        (mission_id,),
    )
    return [EventRecord(float(r[0]), r[1], r[2], r[3], r[4]) for r in rows]


def _trace_rows(conn: sqlite3.Connection, mission_id: int) -> Iterator[dict[str, Any]]:
    rows = conn.execute(
        "SELECT t_s, vehicle_id, x_m, y_m, heading_deg, alive, target_id FROM vehicle_states"
        " WHERE mission_id = ? ORDER BY t_s, vehicle_id",
        (mission_id,),
    )
    current_t: float | None = None
    uavs: list[dict[str, Any]] = []
    for t_s, vid, x, y, hdg, alive, tgt in rows:
        if current_t is not None and t_s != current_t:
            yield {"t": current_t, "uavs": uavs, "targets": []}
            uavs = []
        current_t = t_s
        uavs.append(
            {"id": vid, "x": x, "y": y, "heading_deg": hdg, "alive": bool(alive), "target": tgt}
        )
    if current_t is not None:
        yield {"t": current_t, "uavs": uavs, "targets": []}


# -- telemetry logs -----------------------------------------------------------------------

_TLOG_STAMP = struct.Struct(">Q")


class TlogWriter:
    """Appends raw MAVLink frames to a standard .tlog file, one per vehicle.

    Each record is the 8-byte big-endian microsecond Unix timestamp followed by the
    frame exactly as it crossed the link (both directions go in one file, as ground
    stations do). Appending lets a restarted GCS continue the same file.
    """

    def __init__(self, path: Path, wall: Callable[[], float] = time.time) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self._wall = wall
        self._fh: BinaryIO | None = path.open("ab")

    def write(self, frame: bytes, wall_s: float | None = None) -> None:
        """Log one raw frame, stamped `wall_s` (default: now)."""
        if self._fh is None or not frame:
            return
        stamp_us = int((self._wall() if wall_s is None else wall_s) * 1e6)
        self._fh.write(_TLOG_STAMP.pack(stamp_us) + bytes(frame))

    def flush(self) -> None:
        if self._fh is not None:
            self._fh.flush()

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
