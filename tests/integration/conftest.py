"""Fixtures for integration tests: `uavplan-mock` subprocesses and a small MAVLink client.

Reusable by every integration test (mock, link, gcs):

    def test_x(mock, mav_client):
        proc = mock(["--vehicles", "2", "--speedup", "10"])   # started, listening
        with mav_client(proc.port(1)) as c:                    # vehicle 1 = system 2
            c.wait_heartbeat()
            ack = c.command_long(176, 1, 15)                   # DO_SET_MODE GUIDED

Real ArduPlane SITL (`arduplane_sitl.py`): `arduplane_binary` is the binary named by
ARDUPLANE_SITL (the test skips, saying so, when it is unset); `arduplane_sitl(frame)`
starts a `SitlFleet` in tmp_path that is stopped at teardown:

    def test_y(arduplane_sitl):
        fleet = arduplane_sitl(GeoFrame(Origin(39.9, 32.8, 900)), speedup=10)
        [inst] = fleet.start([Home(39.9, 32.8, 900)])

`mock(args)` picks a free block of loopback ports (adds --base-port unless given),
writes --trace and --stats into tmp_path, waits until every vehicle's port listens,
and terminates the process (SIGTERM, then SIGKILL) at teardown. Clients speak
MAVLink through pymavlink's dialect used as a codec over a blocking socket.
"""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
from arduplane_sitl import SITL_ENV, SitlFleet, sitl_binary
from processes import wait_listening
from pymavlink.dialects.v20 import ardupilotmega as mav

from link.geo import GeoFrame

ROOT = Path(__file__).resolve().parents[2]
MOCK_EXE = Path(sys.executable).with_name("uavplan-mock")
READY = re.compile(r"(\d+) vehicle\(s\) on tcp:([^:]+):(\d+)")


@dataclass
class MockProcess:
    """A running `uavplan-mock`."""

    proc: subprocess.Popen[bytes]
    base_port: int
    vehicles: int
    host: str
    stderr_path: Path
    stats_path: Path
    trace_path: Path | None
    args: list[str] = field(default_factory=list)

    def port(self, index: int) -> int:
        """TCP port of vehicle `index` (0-based; MAVLink system index + 1)."""
        return self.base_port + 10 * index

    def connection(self, index: int) -> str:
        """pymavlink/fleet.yaml connection string of vehicle `index`."""
        return f"tcp:{self.host}:{self.port(index)}"

    def stderr(self) -> str:
        return self.stderr_path.read_text(encoding="utf-8", errors="replace")

    def trace(self) -> list[dict[str, Any]]:
        """The trace lines written so far (a partial last line is skipped)."""
        if self.trace_path is None or not self.trace_path.exists():
            return []
        out = []
        for line in self.trace_path.read_text(encoding="utf-8").splitlines():
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError:
                break
        return out

    def trace_until(self, t_s: float, timeout_s: float = 60.0) -> list[dict[str, Any]]:
        """The trace once its simulated time reaches t_s (TimeoutError after timeout_s)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            lines = self.trace()
            if lines and lines[-1]["t"] >= t_s:
                return lines
            time.sleep(0.1)
        raise TimeoutError(f"simulation never reached t={t_s}")

    def stop(self, timeout_s: float = 10.0) -> int:
        """SIGTERM, wait, SIGKILL if needed; returns the exit status."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout_s)
        return int(self.proc.returncode)

    def stats(self) -> dict[str, Any]:
        """The statistics JSON the mock writes on a clean exit (call after stop())."""
        return dict(json.loads(self.stats_path.read_text(encoding="utf-8")))


def _count_vehicles(args: Sequence[str]) -> int:
    if "--vehicles" in args:
        return int(args[list(args).index("--vehicles") + 1])
    if "--scenario" in args:
        from planner.scenario import load_scenario

        return len(load_scenario(args[list(args).index("--scenario") + 1]).uavs)
    return 1


@pytest.fixture
def mock(
    tmp_path: Path, free_port_block: Callable[[int], int]
) -> Iterator[Callable[..., MockProcess]]:
    """Factory: start a `uavplan-mock` with these args; killed at teardown."""
    started: list[MockProcess] = []

    def start(
        args: Sequence[str], *, trace: bool = True, ready_timeout_s: float = 30.0
    ) -> MockProcess:
        args = list(args)
        n = _count_vehicles(args)
        if "--base-port" not in args:
            args += ["--base-port", str(free_port_block(10 * n))]
        base = int(args[args.index("--base-port") + 1])
        k = len(started)
        trace_path = None
        if trace and "--trace" not in args:
            trace_path = tmp_path / f"mock{k}.trace.jsonl"
            args += ["--trace", str(trace_path)]
        elif "--trace" in args:
            trace_path = Path(args[args.index("--trace") + 1])
        stats_path = tmp_path / f"mock{k}.stats.json"
        args += ["--stats", str(stats_path)]
        stderr_path = tmp_path / f"mock{k}.stderr"
        host = args[args.index("--bind") + 1] if "--bind" in args else "127.0.0.1"
        with stderr_path.open("wb") as err:
            proc = subprocess.Popen(
                [str(MOCK_EXE), *args],
                stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL,
                stderr=err,
                cwd=ROOT,
                env={**os.environ, "PYTHONUNBUFFERED": "1"},
            )
        mp = MockProcess(proc, base, n, host, stderr_path, stats_path, trace_path, args)
        started.append(mp)
        deadline = time.monotonic() + ready_timeout_s
        while not READY.search(mp.stderr()):
            if proc.poll() is not None:
                raise RuntimeError(f"uavplan-mock exited {proc.returncode}: {mp.stderr()}")
            if time.monotonic() > deadline:
                raise TimeoutError(f"uavplan-mock not ready: {mp.stderr()}")
            time.sleep(0.05)
        wait_listening([mp.port(i) for i in range(n)], host, ready_timeout_s)
        return mp

    try:
        yield start
    finally:
        for mp in started:
            try:
                mp.stop(5.0)
            finally:
                if mp.proc.poll() is None:
                    mp.proc.kill()


class MavClient:
    """A blocking MAVLink 2 client over TCP (GCS system 255, component 190 by default)."""

    def __init__(
        self,
        port: int,
        host: str = "127.0.0.1",
        *,
        system: int = 255,
        component: int = 190,
        signing_key: bytes | None = None,
    ) -> None:
        self.sock = socket.create_connection((host, port), timeout=5.0)
        self.sock.settimeout(0.2)
        self.mav = mav.MAVLink(None, srcSystem=system, srcComponent=component)
        self.mav.robust_parsing = True
        if signing_key is not None:
            self.mav.signing.secret_key = signing_key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.link_id = 7
            self.mav.signing.timestamp = int((time.time() - 1420070400) * 100_000)
        self.target_system = 0
        self.inbox: deque[Any] = deque(maxlen=20000)
        """Received, not yet read messages, oldest first."""
        self.bad = 0

    def __enter__(self) -> MavClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self.sock.close()

    # -- sending --------------------------------------------------------------------
    def send(self, msg: Any) -> None:
        data = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        self.sock.sendall(data)

    def send_raw(self, data: bytes) -> None:
        self.sock.sendall(data)

    # -- receiving ------------------------------------------------------------------
    def _pump(self) -> list[Any]:
        try:
            data = self.sock.recv(65536)
        except TimeoutError:
            return []
        if not data:
            raise ConnectionError("peer closed")
        msgs = self.mav.parse_buffer(data) or []
        good = [m for m in msgs if m.get_type() != "BAD_DATA"]
        self.bad += len(msgs) - len(good)
        self.inbox.extend(good)
        return good

    def drain(self) -> None:
        """Forget every unread message, including bytes already queued in the socket."""
        self.sock.settimeout(0.0)
        try:
            for _ in range(10_000):
                data = self.sock.recv(65536)
                if not data:
                    break
                self.mav.parse_buffer(data)
        except BlockingIOError:
            pass
        finally:
            self.sock.settimeout(0.2)
        self.inbox.clear()

    def recv(
        self,
        mtype: str | Sequence[str],
        pred: Callable[[Any], bool] | None = None,
        timeout_s: float = 10.0,
    ) -> Any:
        """The oldest unread message of `mtype` satisfying `pred`; TimeoutError if none comes.

        Unread messages of `mtype` that fail `pred` are dropped; other types stay unread.
        """
        types = {mtype} if isinstance(mtype, str) else set(mtype)
        deadline = time.monotonic() + timeout_s
        while True:
            keep: deque[Any] = deque(maxlen=self.inbox.maxlen)
            found = None
            while self.inbox:
                m = self.inbox.popleft()
                if found is None and m.get_type() in types:
                    if pred is None or pred(m):
                        found = m
                    continue
                keep.append(m)
            self.inbox = keep
            if found is not None:
                return found
            if time.monotonic() > deadline:
                raise TimeoutError(f"no {sorted(types)} within {timeout_s} s")
            self._pump()

    def messages(self, timeout_s: float = 30.0) -> Iterator[Any]:
        """Every message in arrival order (unread ones first), consumed as it is yielded.

        Stops with TimeoutError after `timeout_s` of real time; break out when done.
        """
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            while self.inbox:
                yield self.inbox.popleft()
            self._pump()
        raise TimeoutError(f"stream still running after {timeout_s} s")

    def collect(self, seconds: float) -> list[Any]:
        """Every unread message plus those arriving in the next `seconds` (marks all read)."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self._pump()
        out = list(self.inbox)
        self.inbox.clear()
        return out

    def wait_heartbeat(self, timeout_s: float = 10.0) -> Any:
        hb = self.recv("HEARTBEAT", timeout_s=timeout_s)
        self.target_system = hb.get_srcSystem()
        return hb

    # -- commands -------------------------------------------------------------------
    def command_long(self, command: int, *params: float, timeout_s: float = 10.0) -> Any:
        """Send COMMAND_LONG to the heartbeat's system; return its COMMAND_ACK."""
        p = [*params, *([0.0] * (7 - len(params)))]
        self.send(mav.MAVLink_command_long_message(self.target_system, 1, command, 0, *p))
        return self.recv("COMMAND_ACK", lambda a: a.command == command, timeout_s)

    def command_int(
        self,
        command: int,
        *params: float,
        frame: int = 6,
        x: int = 0,
        y: int = 0,
        z: float = 0.0,
        timeout_s: float = 10.0,
    ) -> Any:
        """Send COMMAND_INT (params 1-4, frame, x, y, z); return its COMMAND_ACK."""
        p = [*params, *([0.0] * (4 - len(params)))]
        self.send(
            mav.MAVLink_command_int_message(
                self.target_system, 1, frame, command, 0, 0, *p, x, y, z
            )
        )
        return self.recv("COMMAND_ACK", lambda a: a.command == command, timeout_s)

    def set_mode(self, mode: int, timeout_s: float = 10.0) -> Any:
        """DO_SET_MODE with the custom-mode flag; returns the ACK."""
        return self.command_long(176, 1, mode, timeout_s=timeout_s)

    def message_interval(self, msg_id: int, hz: float) -> Any:
        return self.command_long(511, msg_id, 1e6 / hz)


@pytest.fixture
def mav_client() -> Iterator[Callable[..., MavClient]]:
    """Factory: MavClient(port, ...) connected to a mock vehicle; closed at teardown."""
    clients: list[MavClient] = []

    def connect(port: int, host: str = "127.0.0.1", **kw: Any) -> MavClient:
        c = MavClient(port, host, **kw)
        clients.append(c)
        return c

    try:
        yield connect
    finally:
        for c in clients:
            c.close()


@pytest.fixture(scope="session")
def arduplane_binary() -> Path:
    """The real ArduPlane SITL binary from ARDUPLANE_SITL; skips the test when it is unset."""
    path = sitl_binary()
    if path is None:
        pytest.skip(
            f"{SITL_ENV} is not set: the path of ArduPilot's `arduplane` SITL binary "
            "(.ci/run sets it to ../shared/sitl/arduplane)"
        )
    if not path.is_file():
        pytest.fail(f"{SITL_ENV}={path}: no such file")
    return path


@pytest.fixture
def arduplane_sitl(arduplane_binary: Path, tmp_path: Path) -> Iterator[Callable[..., SitlFleet]]:
    """Factory: a `SitlFleet` (frame, speedup=10, ...) in tmp_path; every instance stopped
    by its PID at teardown, also when the test fails."""
    fleets: list[SitlFleet] = []

    def make(frame: GeoFrame, **kw: Any) -> SitlFleet:
        fleet = SitlFleet(arduplane_binary, tmp_path / f"sitl{len(fleets)}", frame, **kw)
        fleets.append(fleet)
        return fleet

    try:
        yield make
    finally:
        for fleet in fleets:
            fleet.stop()
