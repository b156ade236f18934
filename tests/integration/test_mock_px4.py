"""`uavplan-mock --autopilot px4` on the wire: PX4's ports, modes, commands and failsafes.

Each test starts a real `uavplan-mock` subprocess and talks to it the way a GCS
talks to PX4 SITL: one UDP socket (the 14550 role, here a free port given as
--udp-out) hears every vehicle, and sends to vehicle i at its port base + i.
pymavlink is the codec. Every duration asserted is vehicle time (time_boot_ms),
so a loaded machine only makes the tests slower, not different.
"""

from __future__ import annotations

import functools
import math
import re
import socket
import struct
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import pytest
from processes import stop
from pymavlink.dialects.v20 import ardupilotmega as mav

from planner.geometry.geodesy import LocalFrame, Origin
from sitl_mock.ports import free_base_port

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]
MOCK_EXE = Path(sys.executable).with_name("uavplan-mock")
READY = re.compile(r"(\d+) PX4 vehicle\(s\) on udp:")
HOME = Origin(47.397742, 8.545594, 489.0)


@functools.cache
def _frame() -> LocalFrame:
    """The mock's local frame around HOME (built once: a projection is costly)."""
    return LocalFrame(HOME)


NAN = float("nan")

MANUAL = 1 << 16
TAKEOFF = (4 << 16) | (2 << 24)
HOLD = (4 << 16) | (3 << 24)
RTL = (4 << 16) | (5 << 24)
OFFBOARD = 6 << 16
UNSUPPORTED_MAV_FRAME = 9
"""MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME (newer than this pymavlink's dialect)."""
POSITION_ONLY = 0b110111111000
"""SET_POSITION_TARGET type_mask: use lat/lon/alt, ignore velocity, acceleration, yaw."""


def _int_bits(value: float) -> int:
    """PX4's bytewise INT32: the float field carries the integer's four bytes."""
    return int(struct.unpack("<i", struct.pack("<f", value))[0])


def _float_of_int(value: int) -> float:
    return float(struct.unpack("<f", struct.pack("<i", value))[0])


class Gcs:
    """A GCS on one UDP socket; tracks each vehicle's clock from time_boot_ms."""

    def __init__(self, sock: socket.socket, base: int, system: int = 255) -> None:
        self.sock = sock
        self.sock.settimeout(0.05)
        self.base = base
        self.mav = mav.MAVLink(None, srcSystem=system, srcComponent=190)
        self.mav.robust_parsing = True
        self.clock_s: dict[int, float] = {}
        self.sources: dict[int, tuple[str, int]] = {}
        self.latest: dict[str, Any] = {}
        """The newest message of each type received (from any system)."""

    def send(self, sysid: int, msg: Any) -> None:
        self.sock.sendto(msg.pack(self.mav), ("127.0.0.1", self.base + sysid - 1))

    def poll(self) -> list[Any]:
        try:
            data, addr = self.sock.recvfrom(65536)
        except (TimeoutError, BlockingIOError):
            return []
        msgs = [m for m in self.mav.parse_buffer(data) or [] if m.get_type() != "BAD_DATA"]
        for m in msgs:
            self.sources[m.get_srcSystem()] = addr
            self.latest[m.get_type()] = m
            t = getattr(m, "time_boot_ms", None)
            if t is not None:
                self.clock_s[m.get_srcSystem()] = t / 1000.0
        return msgs

    def wait(
        self,
        mtype: str,
        pred: Callable[[Any], bool] = lambda m: True,
        sysid: int = 1,
        timeout_s: float = 60.0,
        each: Callable[[], None] | None = None,
    ) -> Any:
        """The first `mtype` from `sysid` that satisfies `pred` (wall timeout for a hung mock)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for m in self.poll():
                if m.get_type() == mtype and m.get_srcSystem() == sysid and pred(m):
                    return m
            if each is not None:
                each()
        raise TimeoutError(f"no {mtype} from system {sysid}")

    def until(self, sysid: int, sim_s: float, each: Callable[[], None] | None = None) -> None:
        """Receive (calling `each` between datagrams) until the vehicle's clock reaches sim_s."""
        self.wait("GLOBAL_POSITION_INT", lambda m: m.time_boot_ms / 1000 >= sim_s, sysid, each=each)

    def now(self, sysid: int = 1) -> float:
        if sysid not in self.clock_s:
            self.wait("GLOBAL_POSITION_INT", sysid=sysid)
        return self.clock_s[sysid]

    def command_long(self, sysid: int, cmd: int, *params: float) -> int:
        p = list(params) + [0.0] * (7 - len(params))
        self.send(sysid, mav.MAVLink_command_long_message(sysid, 1, cmd, 0, *p))
        return int(self.wait("COMMAND_ACK", lambda a: a.command == cmd, sysid, 20.0).result)

    def command_int(
        self, sysid: int, cmd: int, frame: int, p: Sequence[float], x: int, y: int, z: float
    ) -> int:
        self.send(sysid, mav.MAVLink_command_int_message(sysid, 1, frame, cmd, 0, 0, *p, x, y, z))
        return int(self.wait("COMMAND_ACK", lambda a: a.command == cmd, sysid, 20.0).result)

    def set_param(self, sysid: int, name: str, value: float, *, integer: bool = False) -> float:
        wire = _float_of_int(int(value)) if integer else value
        ptype = mav.MAV_PARAM_TYPE_INT32 if integer else mav.MAV_PARAM_TYPE_REAL32
        self.send(sysid, mav.MAVLink_param_set_message(sysid, 1, name.encode(), wire, ptype))
        echo = self.wait("PARAM_VALUE", lambda m: m.param_id == name, sysid, 20.0)
        return float(_int_bits(echo.param_value)) if integer else float(echo.param_value)

    def mode(self, sysid: int = 1) -> int:
        return int(self.wait("HEARTBEAT", sysid=sysid).custom_mode)

    def wait_mode(self, custom_mode: int, sysid: int = 1, **kw: Any) -> Any:
        return self.wait("HEARTBEAT", lambda h: h.custom_mode == custom_mode, sysid, **kw)


class Px4Mock:
    """A running `uavplan-mock --autopilot px4` and the GCS socket it sends to."""

    def __init__(self, proc: subprocess.Popen[bytes], gcs: Gcs, stderr: Path) -> None:
        self.proc, self.gcs, self.stderr = proc, gcs, stderr


@pytest.fixture
def px4_mock(tmp_path: Path) -> Iterator[Callable[..., Px4Mock]]:
    """Factory: start a PX4 mock with these args; its GCS socket is bound before it starts."""
    started: list[Px4Mock] = []

    def start(args: Sequence[str], vehicles: int = 1) -> Px4Mock:
        gcs_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        gcs_sock.bind(("127.0.0.1", 0))
        base = free_base_port(vehicles, stride=1, udp=True)
        err = tmp_path / f"px4mock{len(started)}.stderr"
        cmd = [
            str(MOCK_EXE),
            "--autopilot",
            "px4",
            *([] if "--scenario" in args else ["--vehicles", str(vehicles)]),
            "--base-port",
            str(base),
            "--udp-out",
            f"127.0.0.1:{gcs_sock.getsockname()[1]}",
            "--home",
            f"{HOME.lat_deg},{HOME.lon_deg},{HOME.alt_m}",
            *args,
        ]
        with err.open("wb") as f:
            proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=f, stderr=f, cwd=ROOT)
        m = Px4Mock(proc, Gcs(gcs_sock, base), err)
        started.append(m)
        deadline = time.monotonic() + 30.0
        while not READY.search(err.read_text(errors="replace")):
            if proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"uavplan-mock not ready: {err.read_text(errors='replace')}")
            time.sleep(0.05)
        return m

    try:
        yield start
    finally:
        for m in started:
            stop(m.proc, grace_s=5.0)
            m.gcs.sock.close()


def _local(pos: Any) -> tuple[float, float]:
    x, y = _frame().to_local(pos.lat / 1e7, pos.lon / 1e7)
    return float(x), float(y)


def _geo(x_m: float, y_m: float) -> tuple[int, int]:
    lat, lon = _frame().to_geodetic(x_m, y_m)
    return round(float(lat) * 1e7), round(float(lon) * 1e7)


def test_px4_mock_streams_px4_heartbeats_to_the_gcs_port_before_anyone_talks(px4_mock) -> None:
    m = px4_mock(["--speedup", "4"], vehicles=2)
    g = m.gcs
    for sysid in (1, 2):
        hb = g.wait("HEARTBEAT", sysid=sysid)
        assert (hb.autopilot, hb.type) == (mav.MAV_AUTOPILOT_PX4, mav.MAV_TYPE_FIXED_WING)
        assert hb.custom_mode == MANUAL  # main mode 1 in bits 16-23
        assert hb.base_mode & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        assert hb.base_mode & mav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        assert not hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
        # Instance i's GCS link is UDP base + i.
        assert g.sources[sysid] == ("127.0.0.1", g.base + sysid - 1)
    text = g.wait("STATUSTEXT", lambda s: "Ready for takeoff" in s.text)
    assert text.get_srcSystem() == 1


def test_px4_mock_scenario_uavs_fly_armed_in_hold_at_their_spawn_points(px4_mock) -> None:
    scenario = ROOT / "configs" / "scenarios" / "scenario-1.yaml"
    m = px4_mock(["--scenario", str(scenario), "--speedup", "4"], vehicles=2)
    g = m.gcs
    # --home overrides the scenario's origin, so positions are local to HOME.
    for sysid, spawn in ((1, (4000.0, 300.0)), (2, (6000.0, 300.0))):
        hb = g.wait_mode(HOLD, sysid=sysid)
        assert hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
        pos = g.wait("GLOBAL_POSITION_INT", sysid=sysid)
        assert math.dist(_local(pos), spawn) < 250.0  # loitering over the spawn point
        assert pos.relative_alt / 1000 == pytest.approx(100.0, abs=1.0)
    # The scenario's max_bank_deg (30) is FW_R_LIM.
    g.send(1, mav.MAVLink_param_request_read_message(1, 1, b"FW_R_LIM", -1))
    assert g.wait("PARAM_VALUE", lambda p: p.param_id == "FW_R_LIM").param_value == 30.0


def test_px4_mock_link_latches_on_the_first_peer_for_good(px4_mock) -> None:
    m = px4_mock(["--speedup", "4"])
    g = m.gcs
    g.wait("HEARTBEAT")
    other_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    other_sock.bind(("127.0.0.1", 0))
    other = Gcs(other_sock, g.base, system=254)
    try:
        other.send(1, mav.MAVLink_param_request_read_message(1, 1, b"MAV_SYS_ID", -1))
        value = other.wait("PARAM_VALUE", lambda p: p.param_id == "MAV_SYS_ID", timeout_s=20)
        assert _int_bits(value.param_value) == 1
        # The first peer owns the link: what the 14550 socket sends is still handled
        # (the mode changes), but every answer and every stream goes to the first peer.
        g.send(1, mav.MAVLink_command_long_message(1, 1, 176, 0, 1, 4, 3, 0, 0, 0, 0))
        assert other.wait("COMMAND_ACK", lambda a: a.command == 176).result == 0
        other.wait_mode(HOLD)
        t_latched = other.now()
        other.until(1, t_latched + 3.0)
        late = [msg for msg in _drain(g) if msg.get_srcSystem() == 1]
        assert not [msg for msg in late if msg.get_type() == "COMMAND_ACK"]
        assert not [msg for msg in late if getattr(msg, "time_boot_ms", 0) / 1000 > t_latched]
    finally:
        other_sock.close()


def _drain(g: Gcs) -> list[Any]:
    out: list[Any] = []
    deadline = time.monotonic() + 0.5
    while time.monotonic() < deadline:
        out += g.poll()
    return out


def test_px4_mock_answers_guidance_commands_as_px4_does(px4_mock) -> None:
    m = px4_mock(["--speedup", "4"])
    g = m.gcs
    g.wait("HEARTBEAT")
    x, y = _geo(0.0, 500.0)
    amsl = HOME.alt_m + 100.0
    assert g.command_long(1, 43002, 0, 90.0, 0) == mav.MAV_RESULT_UNSUPPORTED
    assert g.command_long(1, 43000, 0, 20.0) == mav.MAV_RESULT_UNSUPPORTED
    reposition = 192
    for frame in (mav.MAV_FRAME_GLOBAL, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
        result = g.command_int(1, reposition, frame, (-1, 1, 0, NAN), x, y, amsl)
        assert result == UNSUPPORTED_MAV_FRAME
    # Commander: no CHANGE_MODE flag in param2 -> unsupported.
    no_flag = g.command_int(1, reposition, mav.MAV_FRAME_GLOBAL_INT, (-1, 0, 0, NAN), x, y, amsl)
    assert no_flag == mav.MAV_RESULT_UNSUPPORTED
    # Disarmed: accepted (Hold), but the navigator ignores the point.
    start = _local(g.wait("GLOBAL_POSITION_INT"))
    ok = g.command_int(1, reposition, mav.MAV_FRAME_GLOBAL_INT, (-1, 1, 0, NAN), x, y, amsl)
    assert ok == mav.MAV_RESULT_ACCEPTED
    g.wait_mode(HOLD)
    g.until(1, g.now() + 3.0)
    assert math.dist(_local(g.wait("GLOBAL_POSITION_INT")), start) < 0.01
    # OFFBOARD without setpoints, and a mission without a mission: temporarily rejected.
    assert g.command_long(1, 176, 1, 6, 0) == mav.MAV_RESULT_TEMPORARILY_REJECTED
    assert g.command_long(1, 176, 1, 4, 4) == mav.MAV_RESULT_TEMPORARILY_REJECTED
    # The SET_MODE message is acknowledged as DO_SET_MODE (176).
    g.send(1, mav.MAVLink_set_mode_message(1, 1, MANUAL))
    assert g.wait("COMMAND_ACK", lambda a: a.command == 176).result == 0
    g.wait_mode(MANUAL)


def test_px4_mock_takes_off_to_mis_takeoff_alt_holds_and_flies_to_a_reposition_point(
    px4_mock,
) -> None:
    m = px4_mock(["--speedup", "20"])
    g = m.gcs
    g.wait("STATUSTEXT", lambda s: "Ready for takeoff" in s.text)
    assert g.set_param(1, "MIS_TAKEOFF_ALT", 110.0) == pytest.approx(110.0)
    assert g.set_param(1, "NAV_LOITER_RAD", 100.0) == pytest.approx(100.0)
    assert g.command_long(1, 22, *([NAN] * 7)) == mav.MAV_RESULT_ACCEPTED
    g.wait_mode(TAKEOFF)
    assert g.command_long(1, 400, 1) == mav.MAV_RESULT_ACCEPTED
    t_arm = g.now()
    hold = g.wait_mode(HOLD)
    assert hold.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
    assert hold.base_mode & mav.MAV_MODE_FLAG_AUTO_ENABLED
    assert g.now() - t_arm < 60.0
    g.until(1, g.now() + 20.0)
    assert g.wait("GLOBAL_POSITION_INT").relative_alt / 1000 == pytest.approx(110.0, abs=3.0)
    assert g.command_long(1, 43002, 0, 90.0, 0) == mav.MAV_RESULT_UNSUPPORTED

    centre = (0.0, 900.0)
    x, y = _geo(*centre)
    amsl = HOME.alt_m + 120.0
    ok = g.command_int(1, 192, mav.MAV_FRAME_GLOBAL_INT, (-1, 1, 0, NAN), x, y, amsl)
    assert ok == mav.MAV_RESULT_ACCEPTED
    g.until(1, g.now() + 70.0)
    samples: list[Any] = []
    t_end = g.now() + 40.0
    while not samples or samples[-1].time_boot_ms / 1000 < t_end:
        samples.append(g.wait("GLOBAL_POSITION_INT"))
    radii = [math.dist(_local(p), centre) for p in samples]
    assert min(radii) > 85.0 and max(radii) < 115.0  # NAV_LOITER_RAD 100
    assert samples[-1].relative_alt / 1000 == pytest.approx(120.0, abs=3.0)
    assert g.mode() == HOLD


def _stream_setpoints(
    g: Gcs, target: tuple[float, float] | Callable[[], tuple[float, float]], alt_rel_m: float
) -> Callable[[], None]:
    """A callback that sends a position setpoint every 0.1 s of the vehicle's clock: at
    `target` (local x, y), or where `target()` says at each send (a moving point)."""
    last = [-1.0]

    def each() -> None:
        now = g.clock_s.get(1, 0.0)
        if now - last[0] >= 0.1:
            last[0] = now
            lat, lon = _geo(*(target() if callable(target) else target))
            g.send(
                1,
                mav.MAVLink_set_position_target_global_int_message(
                    int(now * 1000),
                    1,
                    1,
                    mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                    POSITION_ONLY,
                    lat,
                    lon,
                    alt_rel_m,
                    0,
                    0,
                    0,
                    0,
                    0,
                    0,
                    0,
                    0,
                ),
            )

    each.last = last  # type: ignore[attr-defined]
    return each


def test_px4_mock_offboard_needs_streamed_setpoints_and_falls_back_when_they_stop(
    px4_mock,
) -> None:
    m = px4_mock(["--speedup", "2", "--airborne"])
    g = m.gcs
    g.wait_mode(HOLD)
    # 20 Hz position reports, so the setpoints can follow the vehicle clock at 10 Hz.
    assert g.command_long(1, 511, 33, 50_000) == 0
    # 4 vehicle seconds: this process may stall for 2 s on a busy machine without a
    # spurious loss (tests/unit/test_mock_px4.py pins PX4's 1 s default exactly).
    assert g.set_param(1, "COM_OF_LOSS_T", 4.0) == 4.0
    assert g.command_long(1, 176, 1, 6, 0) == mav.MAV_RESULT_TEMPORARILY_REJECTED
    target = (2000.0, 2000.0)
    each = _stream_setpoints(g, target, 100.0)
    g.until(1, g.now() + 2.0, each)
    ok = [-1]

    def switch_and_stream() -> None:
        each()
        if ok[0] < 0:
            g.send(1, mav.MAVLink_command_long_message(1, 1, 176, 0, 1, 6, 0, 0, 0, 0, 0))
            ok[0] = 0

    ack = g.wait("COMMAND_ACK", lambda a: a.command == 176, each=switch_and_stream)
    assert ack.result == mav.MAV_RESULT_ACCEPTED
    hb = g.wait_mode(OFFBOARD, each=each)
    assert hb.base_mode & mav.MAV_MODE_FLAG_AUTO_ENABLED
    d0 = math.dist(_local(g.wait("GLOBAL_POSITION_INT", each=each)), target)
    g.until(1, g.now() + 20.0, each)
    d1 = math.dist(_local(g.wait("GLOBAL_POSITION_INT", each=each)), target)
    assert d0 - d1 > 300.0  # flying to the setpoint at about 22 m/s

    # Setpoints stop: COM_OF_LOSS_T later, COM_OBL_RC_ACT 0 ends in Hold.
    t_last = each.last[0]  # type: ignore[attr-defined]
    text = g.wait("STATUSTEXT", lambda s: "offboard" in s.text)
    # Never early; late only by how far this process fell behind the vehicle's clock.
    assert 3.9 <= g.now() - t_last <= 7.0
    assert "AUTO_LOITER" in text.text
    hb = g.wait_mode(HOLD)
    assert hb.system_status == mav.MAV_STATE_CRITICAL

    # COM_OBL_RC_ACT 3: Return.
    assert g.set_param(1, "COM_OBL_RC_ACT", 3, integer=True) == 3
    each = _stream_setpoints(g, target, 100.0)
    g.until(1, g.now() + 1.0, each)
    ok[0] = -1
    ack = g.wait("COMMAND_ACK", lambda a: a.command == 176, each=switch_and_stream)
    assert ack.result == mav.MAV_RESULT_ACCEPTED
    g.wait_mode(OFFBOARD, each=each)
    g.wait_mode(RTL)


def test_px4_mock_offboard_follows_a_setpoint_kept_ahead_inside_the_loiter_radius(
    px4_mock,
) -> None:
    # PX4 SITL follows a setpoint kept 66 m ahead on a path to 3 m (scripts/px4_tracking.py)
    # although NAV_LOITER_RAD is larger: the mock must fly at such a point, not circle it.
    m = px4_mock(["--speedup", "2", "--airborne"])
    g = m.gcs
    g.wait_mode(HOLD)
    assert g.command_long(1, 511, 33, 50_000) == 0
    assert g.set_param(1, "COM_OF_LOSS_T", 4.0) == 4.0
    x0, y0 = _local(g.wait("GLOBAL_POSITION_INT"))
    ahead_m = 70.0
    assert ahead_m < 80.0  # inside the default NAV_LOITER_RAD

    def ahead() -> tuple[float, float]:  # 70 m east of the vehicle, on the line y = y0
        pos = g.latest.get("GLOBAL_POSITION_INT")
        return (_local(pos)[0] if pos is not None else x0) + ahead_m, y0

    carrot = _stream_setpoints(g, ahead, 100.0)
    g.until(1, g.now() + 2.0, carrot)
    g.send(1, mav.MAVLink_command_long_message(1, 1, 176, 0, 1, 6, 0, 0, 0, 0, 0))
    g.wait_mode(OFFBOARD, each=carrot)
    g.until(1, g.now() + 20.0, carrot)  # turn onto the line
    xa, ya = _local(g.wait("GLOBAL_POSITION_INT", each=carrot))
    g.until(1, g.now() + 20.0, carrot)
    xb, yb = _local(g.wait("GLOBAL_POSITION_INT", each=carrot))
    assert xb - xa > 300.0, (xa, xb)  # 20 s east along the line at about 22 m/s
    assert abs(yb - y0) < 30.0 and abs(ya - y0) < 60.0, (ya, yb, y0)


def test_px4_mock_parameters_have_px4_names_and_bytewise_int32(px4_mock) -> None:
    m = px4_mock(["--speedup", "4", "--speed", "22"], vehicles=2)
    g = m.gcs
    g.wait("HEARTBEAT", sysid=2)
    g.send(2, mav.MAVLink_param_request_list_message(2, 1))
    values: dict[str, Any] = {}
    while True:
        pv = g.wait("PARAM_VALUE", sysid=2, timeout_s=20)
        values[pv.param_id] = pv
        if len(values) == pv.param_count:
            break
    names = [n for n, _ in sorted(values.items(), key=lambda kv: kv[1].param_index)]
    assert names == sorted(names)
    for name in ("NAV_DLL_ACT", "COM_DL_LOSS_T", "GF_ACTION", "COM_OF_LOSS_T", "MIS_TAKEOFF_ALT"):
        assert name in values
    assert not {"ROLL_LIMIT_DEG", "WP_LOITER_RAD", "SYSID_THISMAV"} & set(values)
    assert values["MAV_SYS_ID"].param_type == mav.MAV_PARAM_TYPE_INT32
    assert _int_bits(values["MAV_SYS_ID"].param_value) == 2
    assert values["NAV_LOITER_RAD"].param_type == mav.MAV_PARAM_TYPE_REAL32
    assert values["NAV_LOITER_RAD"].param_value == pytest.approx(80.0)
    assert values["FW_AIRSPD_TRIM"].param_value == pytest.approx(22.0)
    assert values["FW_R_LIM"].param_value == pytest.approx(50.0)
    assert g.set_param(2, "NAV_DLL_ACT", 2, integer=True) == 2
    assert g.set_param(2, "COM_OF_LOSS_T", 3.5) == pytest.approx(3.5)


def test_px4_mock_data_link_loss_takes_nav_dll_act_after_com_dl_loss_t(px4_mock) -> None:
    m = px4_mock(["--speedup", "2", "--airborne"])
    g = m.gcs
    g.wait_mode(HOLD)
    assert g.command_long(1, 511, 33, 50_000) == 0
    assert g.set_param(1, "NAV_DLL_ACT", 2, integer=True) == 2
    assert g.set_param(1, "COM_DL_LOSS_T", 5, integer=True) == 5
    last = [-1.0]

    def heartbeat() -> None:
        now = g.clock_s.get(1, 0.0)
        if now - last[0] >= 0.5:
            last[0] = now
            g.send(1, mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, 8, 0, 0, 0, 3))

    g.until(1, g.now() + 8.0, heartbeat)
    t_last = last[0]
    text = g.wait("STATUSTEXT", lambda s: "ground station lost" in s.text)
    assert 4.9 <= g.now() - t_last <= 8.0  # never early; late by this process's lag only
    g.wait_mode(RTL)
    g.wait("STATUSTEXT", lambda s: "regained" in s.text, each=heartbeat)
    assert g.mode() == RTL  # regaining the link does not undo the action
    assert text.severity == mav.MAV_SEVERITY_CRITICAL


def test_px4_mock_geofence_from_the_mission_protocol_takes_gf_action(px4_mock) -> None:
    m = px4_mock(["--speedup", "5", "--airborne"])
    g = m.gcs
    g.wait_mode(HOLD)
    assert g.set_param(1, "GF_ACTION", 3, integer=True) == 3
    # Hold loiters around the spawn point at NAV_LOITER_RAD 80: put a zone on the circle.
    centre = (80.0, 0.0)
    lat, lon = _geo(*centre)
    g.send(1, mav.MAVLink_mission_count_message(1, 1, 1, mav.MAV_MISSION_TYPE_FENCE))
    req = g.wait("MISSION_REQUEST_INT", timeout_s=20)
    assert (req.seq, req.mission_type) == (0, mav.MAV_MISSION_TYPE_FENCE)
    g.send(
        1,
        mav.MAVLink_mission_item_int_message(
            1,
            1,
            0,
            mav.MAV_FRAME_GLOBAL_INT,
            5004,
            0,
            1,
            30.0,
            0,
            0,
            0,
            lat,
            lon,
            0,
            mav.MAV_MISSION_TYPE_FENCE,
        ),
    )
    assert g.wait("MISSION_ACK", timeout_s=20).type == mav.MAV_MISSION_ACCEPTED
    g.wait("STATUSTEXT", lambda s: "Geofence" in s.text)
    pos = g.wait("GLOBAL_POSITION_INT")
    assert math.dist(_local(pos), centre) < 35.0  # reported at the breach
    g.wait_mode(RTL)


async def test_px4_mock_mavsdk_on_the_api_link_observes_what_the_gcs_link_commands(
    px4_mock,
) -> None:
    """MAVSDK (PX4's own SDK) on the onboard/API link, the GCS on the GCS link."""
    import asyncio

    from mavsdk.asyncio import Autopilot, ComponentType, Configuration, Mavsdk, Vehicle
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
    from mavsdk.plugins.telemetry import FlightMode

    api = free_base_port(41, stride=1, udp=True)
    m = px4_mock(["--speedup", "4", "--api-port", str(api)])
    g = m.gcs
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    await sdk.add_any_connection(f"udpin://127.0.0.1:{api}")
    system = await sdk.first_autopilot(timeout_s=30.0)
    assert system is not None, "MAVSDK found no autopilot on the API link"

    async def next_of(gen: Any, pred: Callable[[Any], bool], timeout_s: float = 60.0) -> Any:
        async def first() -> Any:
            async for item in gen:
                if pred(item):
                    return item
            raise AssertionError("subscription ended")

        try:
            return await asyncio.wait_for(first(), timeout_s)
        finally:
            await gen.aclose()

    async with sdk:
        assert await system.autopilot_type() == Autopilot.PX4
        assert await system.vehicle_type() == Vehicle.FIXED_WING
        assert await system.get_system_id() == 1
        tel = TelemetryAsync(system)
        assert await next_of(tel.subscribe_flight_mode(), lambda _: True) == FlightMode.MANUAL
        assert await next_of(tel.subscribe_armed(), lambda _: True) is False

        def take_off() -> float:
            g.wait("HEARTBEAT")
            assert g.command_long(1, 22, *([NAN] * 7)) == mav.MAV_RESULT_ACCEPTED
            assert g.command_long(1, 400, 1) == mav.MAV_RESULT_ACCEPTED
            g.wait_mode(HOLD)
            g.until(1, g.now() + 10.0)
            return float(g.wait("GLOBAL_POSITION_INT").relative_alt / 1000)

        gcs_alt_m = await asyncio.to_thread(take_off)
        assert await next_of(tel.subscribe_armed(), lambda a: a) is True
        await next_of(tel.subscribe_flight_mode(), lambda fm: fm == FlightMode.HOLD)
        pos = await next_of(tel.subscribe_position(), lambda _: True)
        assert pos.relative_altitude_m == pytest.approx(25.0, abs=3.0)  # MIS_TAKEOFF_ALT
        assert pos.relative_altitude_m == pytest.approx(gcs_alt_m, abs=1.0)
