"""Real PX4 SITL (SIH fixed-wing) for integration tests: instances and a truth recorder each.

The binary's path comes from the environment variable PX4_SITL (`.ci/run` sets it
where the PX4 SITL binary is installed); without it the `px4_binary` fixture skips,
saying so. The API:

    with Px4Fleet(binary, tmp_path, frame, speedup=8) as fleet:
        a, b = fleet.start([(4000, 300), (6000, 300)])   # local x, y of each home
        a.connection      # "udpout:127.0.0.1:18570+i", for a fleet file
        px4_fleet_entry(a, id=1)   # its fleet.yaml `vehicles` entry
        a.sysid           # MAVLink system id (instance + 1)
        a.truth.rows()    # DESIGN §5 rows from the simulator's own state
        a.kill()          # SIGKILL, as a crashed autopilot
    # every instance stopped by its PID, also when the body raised

- PX4 instance i is system i + 1; its GCS link listens on UDP 18570 + i and latches
  on the first peer that sends to it (the GCS's `udpout` socket keeps one local port
  for its life). The API link sends to 14540 + i (the MAVSDK observer listens there);
  the SIH display link sends HIL_STATE_QUATERNION, the simulator's true state, at
  25 Hz of the vehicle's clock to 19410 + i: the truth recorder listens there.
  Instance numbers 0-9 only (from 10 on PX4 sends every API link to 14549).
- Instance numbers are reserved across processes with a lock file each under the
  temp directory plus a check that each of its UDP ports can be bound, so PX4 tests
  of other worktrees running at the same time never share an instance.
- The binary is started through a private bin/ folder in the fleet's root: a link to
  it, a `px4-<command>` link to that for every command and a copy of px4-alias.sh
  (the start-up script runs the commands as px4-<command>, and a copied install may
  have lost those links).
- The truth recorder's clock is the vehicle's (HIL_ACTUATOR_CONTROLS.time_usec on the
  same link, the hrt clock that time_boot_ms reads; HIL_STATE_QUATERNION.time_usec is 0).
- Each instance runs in its own working directory (parameters, dataman, logs), with
  `PX4_SIM_SPEED_FACTOR` and the home (`SIH_LOC_LAT0/LON0`) in its environment, and
  the parameters of `SITL_PARAMS` (`PX4_PARAM_<NAME>`): the ones docs/px4.md gives
  for flying at 20-25 m/s, and `QUIET_PARAMS`. PX4 runs in lockstep with its simulator
  at the speed factor, so its clock needs no pausing.
- What the tests do not read is left out, for CPU (a 2-core host runs three instances and
  the GCS): the ulog (`QUIET_PARAMS`), and the camera and gimbal links (`_etc`). On the
  ground, over 20 host-s: one instance at 5x took 0.099 core-s per vehicle-s with both and
  0.084 without the ulog; three at once took 0.092 each at 5x without the two links, and
  0.069 at 6x without the ulog too.

Written by hand: PX4's own test tooling (mavsdk_tests) needs the source tree and
Gazebo; the MAVLink codec is pymavlink's.
"""

from __future__ import annotations

import fcntl
import json
import math
import os
import re
import shutil
import signal
import socket
import subprocess
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import IO, Any

from pymavlink.dialects.v20 import common as mav

from link.autopilots.px4_plane import mode_name
from link.geo import GeoFrame

PX4_ENV = "PX4_SITL"
"""Environment variable holding the path of the PX4 SITL `px4` binary (its bin/ folder)."""
INSTANCES = range(10)
LOCK_DIR = Path(tempfile.gettempdir()) / "uavplan-px4-locks"
AIRFRAME = "10041"
"""sihsim_airplane in the PX4 version of the binary."""
SITL_PARAMS: dict[str, float] = {
    "SIH_T_MAX": 20.0,
    "FW_AIRSPD_MIN": 15.0,
    "FW_AIRSPD_TRIM": 22.0,
    "FW_AIRSPD_MAX": 28.0,
    "FW_THR_TRIM": 0.62,
    "MIS_TAKEOFF_ALT": 110.0,
    "NAV_LOITER_RAD": 100.0,
}
"""Set at boot through the environment: what flying at 20-25 m/s needs (docs/px4.md)."""
QUIET_PARAMS: dict[str, float] = {"SDLOG_BACKEND": 0.0}
"""Set at boot too: no ulog (the logger took a quarter of an instance's CPU; the tests
judge the truth rows and the GCS's .tlogs)."""


def px4_binary() -> Path | None:
    raw = os.environ.get(PX4_ENV)
    return Path(raw) if raw else None


def instance_ports(i: int) -> list[int]:
    """The UDP ports instance i binds or is sent to (14550 is shared by all and left out)."""
    return [18570 + i, 14580 + i, 14540 + i, 14280 + i, 14030 + i, 13030 + i, 13280 + i,
            19450 + i, 19410 + i]  # fmt: skip


def _bindable(i: int) -> bool:
    for port in instance_ports(i):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                return False
    return True


def reserve_instance(exclude: Sequence[int] = ()) -> tuple[int, IO[bytes]]:
    """A free instance number and its held lock file (closing it releases the number)."""
    LOCK_DIR.mkdir(parents=True, exist_ok=True)
    for i in INSTANCES:
        if i in exclude:
            continue
        f = (LOCK_DIR / f"{i}.lock").open("wb")
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            continue
        if _bindable(i):
            return i, f
        f.close()
    raise RuntimeError(f"no free PX4 instance number in {INSTANCES} (locks in {LOCK_DIR})")


class TruthRecorder:
    """HIL_STATE_QUATERNION (the simulator's state) from one instance, as DESIGN §5 rows.

    Rows: {"t": vehicle clock s, "uavs": [{"id", "x", "y", "alt_m", "heading_deg",
    "alive", "mode"}], "targets": []}, kept at `rate_hz` of the vehicle's clock and
    written to `path` as JSON Lines. alt_m is above the first sample (on the ground).
    """

    def __init__(
        self, port: int, uav_id: int, frame: GeoFrame, path: Path, rate_hz: float = 5.0
    ) -> None:
        self.port = port
        self.uav_id = uav_id
        self.frame = frame
        self.path = path
        self.period_s = 1.0 / rate_hz
        self._rows: list[dict[str, Any]] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._mode = "?"
        self._ground_mm: int | None = None
        self._clock_us: int | None = None
        self._last_t = -math.inf
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(0.2)
        self._thread = threading.Thread(target=self._run, name=f"px4-truth-{uav_id}", daemon=True)

    def start(self) -> TruthRecorder:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(5.0)
        self.sock.close()

    def rows(self) -> list[dict[str, Any]]:
        with self._lock:
            return list(self._rows)

    def wait_for(
        self, done: Callable[[list[dict[str, Any]]], bool], timeout_s: float, what: str = ""
    ) -> list[dict[str, Any]]:
        deadline = time.monotonic() + timeout_s
        while True:
            rows = self.rows()
            if done(rows):
                return rows
            if time.monotonic() > deadline:
                t = rows[-1]["t"] if rows else None
                raise TimeoutError(f"truth of uav {self.uav_id}: not {what or done} (t={t})")
            time.sleep(0.1)

    def _run(self) -> None:
        codec = mav.MAVLink(None)
        codec.robust_parsing = True
        with self.path.open("w", encoding="utf-8") as out:
            while not self._stop.is_set():
                try:
                    data = self.sock.recv(65536)
                except (TimeoutError, OSError):
                    continue
                for msg in codec.parse_buffer(data) or ():
                    self._on(msg, out)

    def _on(self, msg: Any, out: IO[str]) -> None:
        kind = msg.get_type()
        if kind == "HEARTBEAT" and msg.get_srcComponent() == 1:
            self._mode = mode_name(int(msg.custom_mode))
        elif kind == "HIL_ACTUATOR_CONTROLS":
            self._clock_us = int(msg.time_usec)
        elif kind == "HIL_STATE_QUATERNION" and self._clock_us is not None:
            # This build sends time_usec 0 here: the clock is the 200 Hz actuator stream's.
            t = self._clock_us / 1e6
            if t - self._last_t < self.period_s:
                return
            self._last_t = t
            if self._ground_mm is None:
                self._ground_mm = int(msg.alt)
            x, y = self.frame.to_local(msg.lat / 1e7, msg.lon / 1e7)
            row = {
                "t": round(t, 3),
                "uavs": [
                    {
                        "id": self.uav_id,
                        "x": round(x, 2),
                        "y": round(y, 2),
                        "alt_m": round((msg.alt - self._ground_mm) / 1000.0, 1),
                        "heading_deg": round(math.degrees(math.atan2(msg.vy, msg.vx)) % 360.0, 1),
                        "speed_mps": round(math.hypot(msg.vx, msg.vy) / 100.0, 1),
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


@dataclass
class Px4Instance:
    """One running PX4 SITL process."""

    instance: int
    uav_id: int
    workdir: Path
    proc: subprocess.Popen[bytes]
    truth: TruthRecorder
    lock: IO[bytes]
    log: IO[bytes] = field(repr=False)

    @property
    def sysid(self) -> int:
        return self.instance + 1

    @property
    def connection(self) -> str:
        return f"udpout:127.0.0.1:{18570 + self.instance}"

    @property
    def api_port(self) -> int:
        """Where the API link sends (a MAVSDK observer's `udpin`)."""
        return 14540 + self.instance

    def output(self) -> str:
        return (self.workdir / "px4.out").read_text(errors="replace")

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(10.0)

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(10.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10.0)
        self.truth.stop()
        self.log.close()
        self.lock.close()


def px4_fleet_entry(inst: Px4Instance, **overrides: Any) -> dict[str, Any]:
    """A fleet.yaml `vehicles` entry for an instance (system id = instance + 1)."""
    return {
        "id": inst.uav_id,
        "system_id": inst.sysid,
        "connection": inst.connection,
        "autopilot": "px4-plane",
        "speed_mps": 22,
        "max_bank_deg": 45,
        "altitude_m": 110,
        **overrides,
    }


class Px4Fleet:
    """Starts PX4 SITL instances in `root`, stops them all (by PID) on exit."""

    def __init__(self, binary: Path, root: Path, frame: GeoFrame, speedup: float = 6.0) -> None:
        self.binary = binary
        self.root = root
        self.frame = frame
        self.speedup = speedup
        self.instances: list[Px4Instance] = []

    def __enter__(self) -> Px4Fleet:
        return self

    def __exit__(
        self, et: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.stop()

    def stop(self) -> None:
        for inst in self.instances:
            inst.stop()

    def _bin(self) -> Path:
        """A private bin/ with the px4-<command> links the start-up script calls."""
        out = self.root / "bin"
        px4 = out / "px4"
        if not px4.exists():
            out.mkdir(parents=True, exist_ok=True)
            px4.symlink_to(self.binary.resolve())
            alias = self.binary.parent / "px4-alias.sh"
            (out / alias.name).write_bytes(alias.read_bytes())
            for cmd in self.binary.parent.glob("px4-*"):
                if cmd.name != alias.name:
                    (out / cmd.name).symlink_to("px4")
        return px4

    def _etc(self) -> Path:
        """A copy of the ROMFS whose GCS link leaves out the SITL's extra 50 Hz streams,
        without the camera and gimbal links.

        px4-rc.mavlink adds POSITION_TARGET_LOCAL_NED, GLOBAL_POSITION_INT, ATTITUDE and
        more at 50 Hz to the GCS link: at a speed factor of 8 that is thousands of frames
        a host second, which a loaded 2-core host cannot carry beside the simulators
        (heartbeats were lost). The SIH display link's streams drop to 10 Hz (the truth
        recorder's rate). The strategy asks for the rates it needs itself.
        """
        out = self.root / "etc"
        if not out.exists():
            shutil.copytree(self.binary.resolve().parent.parent / "etc", out, symlinks=True)
            for d in (out, *(p for p in out.rglob("*") if p.is_dir())):
                d.chmod(0o755)  # the install is read-only; the copy must be removable
            rc = out / "init.d-posix" / "px4-rc.mavlink"
            rc.chmod(0o644)
            lines = []
            for line in rc.read_text().splitlines():
                if line.startswith("mavlink stream") and "udp_gcs_port_local" in line:
                    continue
                if line.lstrip().startswith("mavlink stream") and "sihsim" in line:
                    line = re.sub(r"-r \d+", "-r 10", line)
                if line.startswith("mavlink start") and (
                    "payload_port" in line or "gimbal_port" in line
                ):
                    continue
                lines.append(line)
            rc.write_text("\n".join(lines) + "\n")
        return out

    def start(
        self, homes: Sequence[tuple[float, float]], uav_ids: Sequence[int] | None = None
    ) -> list[Px4Instance]:
        """One instance per home (local x, y); returns once each sends its true state."""
        ids = list(uav_ids) if uav_ids is not None else list(range(1, len(homes) + 1))
        started = []
        etc = self._etc()
        px4 = self._bin()
        for (x, y), uid in zip(homes, ids, strict=True):
            i, lock = reserve_instance([p.instance for p in self.instances])
            wd = self.root / f"px4-{i}"
            wd.mkdir(parents=True, exist_ok=True)
            lat, lon = self.frame.to_geodetic(x, y)
            env = {
                **os.environ,
                "PX4_SYS_AUTOSTART": AIRFRAME,
                "PX4_SIMULATOR": "sihsim",
                "HEADLESS": "1",
                "PX4_SIM_SPEED_FACTOR": f"{self.speedup:g}",
                "PX4_PARAM_SIH_LOC_LAT0": f"{lat:.7f}",
                "PX4_PARAM_SIH_LOC_LON0": f"{lon:.7f}",
                **{f"PX4_PARAM_{k}": f"{v:g}" for k, v in (SITL_PARAMS | QUIET_PARAMS).items()},
            }
            truth = TruthRecorder(19410 + i, uid, self.frame, wd / "truth.jsonl").start()
            log = (wd / "px4.out").open("wb")
            proc = subprocess.Popen(
                [str(px4), "-i", str(i), "-d", str(etc)],
                cwd=wd, env=env, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
            )  # fmt: skip
            inst = Px4Instance(i, uid, wd, proc, truth, lock, log)
            self.instances.append(inst)
            started.append(inst)
        for inst in started:
            inst.truth.wait_for(lambda rows: bool(rows), 240.0, "sending its state")
        return started
