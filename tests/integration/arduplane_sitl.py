"""Real ArduPlane SITL for integration tests: instances, and a truth recorder per instance.

The binary's path comes from the environment variable ARDUPLANE_SITL (`.ci/run`
sets it to ../shared/sitl/arduplane where that file exists); without it the
fixtures in conftest.py skip, saying so. The API, all of it:

    frame = GeoFrame(scenario.origin)      # the mission's local frame
    with SitlFleet(binary, tmp_path, frame, speedup=10) as fleet:
        a, b = fleet.start([Home.local(frame, 4000, 300), Home.local(frame, 6000, 300)])
        a.connection            # "tcp:127.0.0.1:P" (SERIAL0), for a fleet file
        fleet_entry(a, altitude_m=150)   # its fleet.yaml `vehicles` entry
        a.sysid                 # MAVLink system id (MAV_SYSID), 1-based order of start
        a.truth.rows()          # DESIGN §5 rows recorded so far from SERIAL1
        a.truth.wait_for(lambda rows: ...)   # block until the rows say so
        b.kill()                # SIGKILL, as a crashed autopilot
    # every instance stopped by its PID, also when the body raised

- Each instance runs in its own working directory with `-I i` (ports 5760 + 10 i:
  SERIAL0 +0, SERIAL1 +2, SERIAL2 +3; the RC input is UDP 5501 + 10 i), `--sysid`,
  `-w` (parameters wiped to `plane.parm`, the defaults beside the binary), `--home`.
- `-I` blocks are reserved across processes with a lock file each under the temp
  directory and a check that every port of the block can be bound, so test runs
  in parallel (other worktrees, other sessions) never share an instance's ports.
- The truth recorder (`TruthRecorder`) is an independent MAVLink client on SERIAL1:
  it asks for GLOBAL_POSITION_INT and HEARTBEAT at a fixed vehicle-clock rate and,
  from the first HOME_POSITION on (before it the autopilot has no GPS position),
  writes one JSON line per position, `t` = the instance's own clock (time_boot_ms,
  s), x/y in the mission frame via `link.geo`, `alive`, and the flight `mode`. It
  uses system id `TRUTH_SYSID`, never the GCS's 255, so ArduPlane's GCS failsafe
  (which watches MAV_GCS_SYSID's heartbeats) is not fed by it.
- `merge_truth` puts several instances' traces on the GCS's mission clock (the
  offsets in its mission record, `clock_offsets`), so `planner.sim.metrics` can judge
  the fleet as one trace (see `ground_truth.py`).
- `Lockstep` (on by default, `lockstep_s=1.0`) keeps a fleet's instance clocks
  within a vehicle-second of each other by pausing the one ahead: free-running
  instances on a loaded host drift apart without bound, and the GCS then takes
  the laggards for lost. A killed instance drops out of it.
- Each instance's SERIAL2 (`spare_port`) is free for a test's own MAVLink client.

Written by hand: nothing in pymavlink or ArduPilot's autotest starts SITL instances
from Python without MAVProxy and the source tree; the MAVLink codec is pymavlink's.
"""

from __future__ import annotations

import bisect
import contextlib
import fcntl
import json
import math
import os
import signal
import socket
import sqlite3
import subprocess
import tempfile
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import IO, Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav

from link.autopilots.ardupilot_plane import mode_name
from link.geo import GeoFrame, Origin

SITL_ENV = "ARDUPLANE_SITL"
"""Environment variable holding the path of the `arduplane` SITL binary."""
TRUTH_SYSID = 246
"""MAVLink system id of the truth recorder (not a GCS id the autopilot listens for)."""
TRUTH_RATE_HZ = 4.0
"""GLOBAL_POSITION_INT rate the recorder asks for, per second of vehicle clock."""
BASE_PORT = 5760
INSTANCE_MAX = 2000
"""-I stays below this, so ports stay below the kernel's ephemeral range (32768)."""
LOCK_DIR = Path(tempfile.gettempdir()) / "uavplan-sitl-locks"


def sitl_binary() -> Path | None:
    """The SITL binary named by ARDUPLANE_SITL, or None when the variable is unset."""
    value = os.environ.get(SITL_ENV, "").strip()
    return Path(value) if value else None


@dataclass(frozen=True)
class Home:
    """Where an instance boots: on the ground, disarmed, in MANUAL."""

    lat_deg: float
    lon_deg: float
    alt_m: float
    """Ground altitude above mean sea level, metres."""
    heading_deg: float = 0.0

    def arg(self) -> str:
        return f"{self.lat_deg:.7f},{self.lon_deg:.7f},{self.alt_m:.1f},{self.heading_deg:.1f}"

    @staticmethod
    def local(frame: GeoFrame, x_m: float, y_m: float, heading_deg: float = 0.0) -> Home:
        """A home at (x_m east, y_m north) of the mission frame, at the origin's altitude."""
        lat, lon = frame.to_geodetic(x_m, y_m)
        return Home(lat, lon, frame.origin.alt_m, heading_deg)


def ports_of(instance: int) -> tuple[list[int], int]:
    """(TCP ports SERIAL0..SERIAL3, UDP RC-input port) of instance `instance`."""
    base = BASE_PORT + 10 * instance
    return [base, base + 1, base + 2, base + 3], 5501 + 10 * instance


def _bindable(instance: int) -> bool:
    tcp, udp = ports_of(instance)
    try:
        for port in tcp:
            with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
                s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                s.bind(("0.0.0.0", port))  # SITL listens on every interface
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("0.0.0.0", udp))
    except OSError:
        return False
    return True


def reserve_instance(first: int | None = None) -> tuple[int, IO[bytes]]:
    """A free `-I` number and the lock file holding it (close the file to release it).

    The scan starts at `first`, or at a number drawn from the process id so that
    parallel sessions rarely race for the same one, and wraps below INSTANCE_MAX.
    """
    LOCK_DIR.mkdir(parents=True, exist_ok=True)
    start = 1 + os.getpid() % 97 if first is None else first
    for k in range(INSTANCE_MAX - 1):
        i = 1 + (start - 1 + k) % (INSTANCE_MAX - 1)
        lock = (LOCK_DIR / f"I{i}.lock").open("wb")
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            lock.close()
            continue
        if _bindable(i):
            return i, lock
        lock.close()
    raise RuntimeError("no free SITL instance number (-I) with free ports")


# ---- truth ------------------------------------------------------------------------------


class TruthRecorder:
    """GLOBAL_POSITION_INT + HEARTBEAT from one instance's SERIAL1, as DESIGN §5 rows.

    Runs in a thread with a blocking socket; `rows()` may be called at any time.
    Rows: {"t": boot_s, "uavs": [{"id", "x", "y", "alt_m", "heading_deg", "alive",
    "mode"}], "targets": [], "wall_s": host monotonic seconds at receipt}, also
    written to `path` as JSON Lines, one per sample.
    """

    def __init__(
        self, port: int, uav_id: int, frame: GeoFrame, path: Path, rate_hz: float = TRUTH_RATE_HZ
    ) -> None:
        self.port = port
        self.uav_id = uav_id
        self.frame = frame
        self.path = path
        self.rate_hz = rate_hz
        self._rows: list[dict[str, Any]] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._mode = "?"
        self._has_home = False
        self._last_t: float | None = None
        self._at_rate = 0
        """Consecutive positions that came at the rate asked for."""
        self._heartbeat = threading.Event()
        self.target_system: int | None = None
        """The system id the instance's heartbeats carry."""
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name=f"truth-{uav_id}", daemon=True)

    def start(self) -> TruthRecorder:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(10.0)

    def rows(self) -> list[dict[str, Any]]:
        with self._lock:
            return list(self._rows)

    @property
    def clock_s(self) -> float | None:
        """The instance's clock (time_boot_ms, s) at its latest position, GPS or not."""
        return self._last_t

    def wait_heartbeat(self, timeout_s: float) -> int:
        """Block until the instance's first heartbeat (host seconds); its system id."""
        if not self._heartbeat.wait(timeout_s):
            raise TimeoutError(f"no heartbeat on SERIAL1 (port {self.port}) in {timeout_s:g} s")
        assert self.target_system is not None
        return self.target_system

    def wait_for(
        self, done: Callable[[list[dict[str, Any]]], bool], timeout_s: float, what: str = ""
    ) -> list[dict[str, Any]]:
        """Poll the rows until `done(rows)`; TimeoutError after `timeout_s` host seconds."""
        deadline = time.monotonic() + timeout_s
        while True:
            rows = self.rows()
            if done(rows):
                return rows
            if time.monotonic() > deadline:
                t = rows[-1]["t"] if rows else None
                raise TimeoutError(f"truth of uav {self.uav_id}: not {what or done} (t={t})")
            time.sleep(0.1)

    def _connect(self) -> socket.socket:
        deadline = time.monotonic() + 30.0
        while True:
            try:
                return socket.create_connection(("127.0.0.1", self.port), timeout=1.0)
            except OSError:
                if self._stop.is_set() or time.monotonic() > deadline:
                    raise
                time.sleep(0.1)

    def _request(self, sock: socket.socket, codec: Any) -> None:
        target = self.target_system or 0
        for msg_id, hz in (
            (mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, self.rate_hz),
            (mav.MAVLINK_MSG_ID_HEARTBEAT, 1.0),
            (mav.MAVLINK_MSG_ID_HOME_POSITION, 1.0),
        ):
            msg = codec.command_long_encode(
                target, 1, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id, 1e6 / hz, 0, 0, 0, 0, 0
            )
            sock.sendall(msg.pack(codec))

    def _run(self) -> None:
        try:
            self._record()
        except BaseException as exc:  # a dead instance closes the socket: that ends it
            self.error = exc

    def _record(self) -> None:
        codec = mav.MAVLink(None, srcSystem=TRUTH_SYSID, srcComponent=1)
        codec.robust_parsing = True
        with self._connect() as sock, self.path.open("w", encoding="utf-8") as out:
            sock.settimeout(0.2)
            next_request = 0.0
            while not self._stop.is_set():
                # Ask again every 0.5 host-s until positions come at the rate asked for: a
                # booting autopilot drops early requests.
                if self._at_rate < 3 and time.monotonic() >= next_request:
                    self._request(sock, codec)
                    next_request = time.monotonic() + 0.5
                try:
                    data = sock.recv(65536)
                except TimeoutError:
                    continue
                if not data:
                    return
                for msg in codec.parse_buffer(data) or ():
                    self._on(msg, out)

    def _on(self, msg: Any, out: IO[str]) -> None:
        kind = msg.get_type()
        if kind == "HEARTBEAT" and msg.get_srcComponent() == 1:
            self._mode = mode_name(int(msg.custom_mode))
            if self.target_system is None:
                self.target_system = int(msg.get_srcSystem())
            self._heartbeat.set()
        elif kind == "HOME_POSITION":
            # Until the autopilot has a home (its GPS is up), its positions are meaningless.
            self._has_home = True
        elif kind == "GLOBAL_POSITION_INT":
            t = msg.time_boot_ms / 1000.0
            if self._last_t is not None and 0.0 < t - self._last_t <= 1.5 / self.rate_hz:
                self._at_rate += 1
            else:
                self._at_rate = 0
            self._last_t = t
            if not self._has_home:
                return
            x, y = self.frame.to_local(msg.lat / 1e7, msg.lon / 1e7)
            heading = (
                msg.hdg / 100.0
                if msg.hdg != 65535
                else math.degrees(math.atan2(msg.vy, msg.vx)) % 360.0
            )
            row = {
                "t": t,
                "uavs": [
                    {
                        "id": self.uav_id,
                        "x": round(x, 2),
                        "y": round(y, 2),
                        "alt_m": round(msg.relative_alt / 1000.0, 1),
                        "heading_deg": round(heading, 1),
                        "alive": True,
                        "mode": self._mode,
                    }
                ],
                "targets": [],
                "wall_s": round(time.monotonic(), 3),
            }
            out.write(json.dumps(row) + "\n")
            out.flush()
            with self._lock:
                self._rows.append(row)


def clock_offsets(db: Path) -> dict[int, float]:
    """vehicle id -> offset_s of the GCS's last mission (mission t = boot_s - offset_s)."""
    with contextlib.closing(sqlite3.connect(f"file:{db}?mode=ro", uri=True)) as conn:
        rows = conn.execute(
            "SELECT vehicle_id, offset_s FROM clocks"
            " WHERE mission_id = (SELECT MAX(id) FROM missions)"
        ).fetchall()
    return {int(v): float(o) for v, o in rows}


def mission_clock_at(
    traces: Mapping[int, Sequence[Mapping[str, Any]]], offsets: Mapping[int, float], wall_s: float
) -> float:
    """The GCS's mission clock at host time `wall_s`, from per-instance truth rows with
    "wall_s" (host monotonic at receipt): the furthest any instance's clock had got. Each
    instance keeps its own rate on a loaded host, and the GCS's clock is the fastest's."""
    latest = []
    for uid, rows in traces.items():
        k = bisect.bisect_right([r["wall_s"] for r in rows], wall_s)
        if k and uid in offsets:
            latest.append(rows[k - 1]["t"] - offsets[uid])
    return max(latest)


def merge_truth(
    traces: Mapping[int, Sequence[Mapping[str, Any]]],
    offsets: Mapping[int, float],
    step_s: float = 0.5,
    t_from_s: float = 0.0,
    t_to_s: float = math.inf,
    hold_s: float = 1.0,
) -> list[dict[str, Any]]:
    """Per-instance truth (own clocks) -> one DESIGN §5 trace on the mission clock.

    Rows every `step_s` from `t_from_s` to the latest sample (at most `t_to_s`). Each UAV's x/y is
    interpolated between its samples; past its last sample (killed, or link gone)
    it stays there with `alive: false` once `hold_s` has passed.
    """
    series = {}
    for uid, rows in traces.items():
        if uid not in offsets or not rows:
            continue
        t = np.array([r["t"] for r in rows]) - offsets[uid]
        xs = np.array([r["uavs"][0]["x"] for r in rows])
        ys = np.array([r["uavs"][0]["y"] for r in rows])
        modes = [r["uavs"][0].get("mode", "?") for r in rows]
        series[uid] = (t, xs, ys, modes)
    if not series:
        return []
    t_end = min(max(float(s[0][-1]) for s in series.values()), t_to_s)
    out = []
    for t in np.arange(t_from_s, t_end + 1e-9, step_s):
        uavs = []
        for uid, (ts, xs, ys, modes) in sorted(series.items()):
            if t < ts[0]:
                continue
            k = min(int(np.searchsorted(ts, t, side="right")) - 1, len(ts) - 1)
            uavs.append(
                {
                    "id": uid,
                    "x": float(np.interp(t, ts, xs)),
                    "y": float(np.interp(t, ts, ys)),
                    "alive": bool(t <= ts[-1] + hold_s),
                    "mode": modes[k],
                }
            )
        out.append({"t": round(float(t), 3), "uavs": uavs, "targets": []})
    return out


def fleet_entry(inst: SitlInstance, **overrides: Any) -> dict[str, Any]:
    """A fleet.yaml `vehicles` entry for an instance (id = system id), taking off as DESIGN §7."""
    return {
        "id": inst.sysid,
        "connection": inst.connection,
        "autopilot": "ardupilot-plane",
        "speed_mps": 25,
        "max_bank_deg": 30,
        "altitude_m": 120,
        **overrides,
    }


# ---- instances --------------------------------------------------------------------------


@dataclass
class SitlInstance:
    """One running `arduplane` process."""

    instance: int
    """The -I number: its ports are 5760 + 10 * instance + (0, 2, 3)."""
    sysid: int
    """MAVLink system id (MAV_SYSID)."""
    home: Home
    workdir: Path
    proc: subprocess.Popen[bytes]
    truth: TruthRecorder
    _lock: IO[bytes] = field(repr=False)

    @property
    def port(self) -> int:
        """SERIAL0's TCP port: the GCS's link."""
        return ports_of(self.instance)[0][0]

    @property
    def truth_port(self) -> int:
        """SERIAL1's TCP port: the truth recorder's link."""
        return ports_of(self.instance)[0][2]

    @property
    def spare_port(self) -> int:
        """SERIAL2's TCP port, free for a test's own client."""
        return ports_of(self.instance)[0][3]

    @property
    def connection(self) -> str:
        """Connection string of SERIAL0 for a fleet file."""
        return f"tcp:127.0.0.1:{self.port}"

    def output(self) -> str:
        """What the instance printed so far."""
        return (self.workdir / "arduplane.out").read_text(encoding="utf-8", errors="replace")

    def kill(self) -> None:
        """SIGKILL, as an autopilot that dies; waits for the process."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGKILL)
        self.proc.wait(10.0)

    def stop(self) -> None:
        """Stop the process by its PID (SIGTERM, then SIGKILL) and the recorder; release -I."""
        try:
            if self.proc.poll() is None:
                self.proc.send_signal(signal.SIGCONT)  # in case the lockstep paused it
                self.proc.terminate()
                try:
                    self.proc.wait(5.0)
                except subprocess.TimeoutExpired:
                    self.proc.kill()
                    self.proc.wait(5.0)
        finally:
            self.truth.stop()
            self._lock.close()


class Lockstep:
    """Keeps running instances' clocks within `tolerance_s` of each other.

    SITL paces each process against the host clock on its own. When the host cannot
    give every instance its --speedup, they fall behind by different amounts and
    their clocks drift apart without bound (36 vehicle-s in 100 host-s was seen with
    two instances at 10x on a loaded 2-core host), which the GCS, judging silence
    against the fleet's newest clock, takes for lost vehicles. This thread pauses
    (SIGSTOP) an instance that runs ahead of the slowest live one by more than
    `tolerance_s` of vehicle time and resumes it (SIGCONT) once the others caught
    up, as if all flew on one clock. An instance joins aligned with the slowest.
    Dead instances (killed, exited) drop out.
    """

    def __init__(self, instances: list[SitlInstance], tolerance_s: float = 1.0) -> None:
        self.instances = instances
        self.tolerance_s = tolerance_s
        self.pauses = 0
        """How many times an instance was paused (for the curious)."""
        self._base: dict[int, float] = {}
        self._paused: set[int] = set()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="sitl-lockstep", daemon=True)

    def start(self) -> None:
        if not self._thread.is_alive():
            self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(5.0)
        for inst in self.instances:
            self._signal(inst, signal.SIGCONT)
        self._paused.clear()

    @staticmethod
    def _signal(inst: SitlInstance, sig: int) -> None:
        if inst.proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                inst.proc.send_signal(sig)

    def _progress(self) -> dict[int, float]:
        """Live instance -> vehicle seconds since it joined (aligned at joining)."""
        now: dict[int, float] = {}
        for inst in self.instances:
            t = inst.truth.clock_s
            if t is None or inst.proc.poll() is not None:
                self._paused.discard(inst.instance)
                continue
            if inst.instance not in self._base:
                floor = min(
                    (c - self._base[i.instance] for i in self.instances
                     if i.instance in self._base and (c := i.truth.clock_s) is not None
                     and i.proc.poll() is None),
                    default=0.0,
                )  # fmt: skip
                self._base[inst.instance] = t - floor
            now[inst.instance] = t - self._base[inst.instance]
        return now

    def _run(self) -> None:
        by_id = {inst.instance: inst for inst in self.instances}
        while not self._stop.wait(0.02):
            by_id.update({inst.instance: inst for inst in self.instances})
            progress = self._progress()
            if not progress:
                continue
            slowest = min(progress.values())
            for i, p in progress.items():
                if i not in self._paused and p > slowest + self.tolerance_s:
                    self._signal(by_id[i], signal.SIGSTOP)
                    self._paused.add(i)
                    self.pauses += 1
                elif i in self._paused and p <= slowest + 0.5 * self.tolerance_s:
                    self._signal(by_id[i], signal.SIGCONT)
                    self._paused.discard(i)


class SitlFleet:
    """Starts SITL instances and stops every one of them on exit (see the module doc).

    With `lockstep_s` (default 1 vehicle-s) a `Lockstep` keeps the instances' clocks
    that close together; None lets each run free.
    """

    def __init__(
        self,
        binary: Path,
        workroot: Path,
        frame: GeoFrame,
        speedup: float = 10.0,
        defaults: Path | None = None,
        extra_args: Sequence[str] = (),
        lockstep_s: float | None = 1.0,
    ) -> None:
        self.binary = binary.resolve()
        self.workroot = workroot
        self.frame = frame
        self.speedup = speedup
        self.defaults = (defaults or self.binary.with_name("plane.parm")).resolve()
        self.extra_args = list(extra_args)
        self.instances: list[SitlInstance] = []
        self.lockstep = None if lockstep_s is None else Lockstep(self.instances, lockstep_s)

    def __enter__(self) -> SitlFleet:
        return self

    def __exit__(
        self, et: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.stop()

    def stop(self) -> None:
        if self.lockstep is not None:
            self.lockstep.stop()
        for inst in reversed(self.instances):
            inst.stop()

    def start(
        self,
        homes: Sequence[Home],
        ready_timeout_s: float = 60.0,
        sysids: Sequence[int] | None = None,
    ) -> list[SitlInstance]:
        """One instance per home, system ids `sysids` or continuing from those already started.

        Returns once each has sent a heartbeat (on SERIAL1, to its truth recorder)
        carrying the system id asked for.
        """
        new = []
        for k, home in enumerate(homes):
            sysid = sysids[k] if sysids is not None else len(self.instances) + 1
            i, lock = reserve_instance()
            workdir = self.workroot / f"sitl-{sysid}"
            workdir.mkdir(parents=True, exist_ok=True)
            args = [
                str(self.binary), "--model", "plane", "--speedup", f"{self.speedup:g}",
                "--defaults", str(self.defaults), "-I", str(i), "--sysid", str(sysid), "-w",
                "--home", home.arg(), "--serial0", "tcp:0", *self.extra_args,
            ]  # fmt: skip
            with (workdir / "arduplane.out").open("wb") as out:
                proc = subprocess.Popen(
                    args, cwd=workdir, stdin=subprocess.DEVNULL, stdout=out,
                    stderr=subprocess.STDOUT,
                )  # fmt: skip
            truth = TruthRecorder(ports_of(i)[0][2], sysid, self.frame, workdir / "truth.jsonl")
            inst = SitlInstance(i, sysid, home, workdir, proc, truth, lock)
            self.instances.append(inst)
            new.append(inst)
            truth.start()
        for inst in new:
            try:
                seen = inst.truth.wait_heartbeat(ready_timeout_s)
            except TimeoutError:
                raise RuntimeError(
                    f"SITL instance -I {inst.instance} gave no heartbeat: {inst.output()[-800:]}"
                ) from None
            if seen != inst.sysid:
                raise RuntimeError(f"SITL instance answered as system {seen}, not {inst.sysid}")
        if self.lockstep is not None:
            self.lockstep.start()
        return new


__all__ = [
    "SITL_ENV",
    "TRUTH_SYSID",
    "Home",
    "Lockstep",
    "Origin",
    "SitlFleet",
    "SitlInstance",
    "TruthRecorder",
    "clock_offsets",
    "fleet_entry",
    "merge_truth",
    "ports_of",
    "reserve_instance",
    "sitl_binary",
]
