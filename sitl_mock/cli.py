"""`uavplan-mock`: mock ArduPlane or PX4 fixed-wing vehicles over MAVLink, many in one process.

Exit status: 0 success, 2 bad input (one line on stderr saying what to fix), 1 otherwise.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import logging
import signal
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn

from planner.errors import ScenarioError
from planner.geometry.geodesy import Origin
from sitl_mock.errors import MockError
from sitl_mock.faults import FaultPlan, FaultSpecError, Outage, parse_kill, parse_outage
from sitl_mock.server import BindError, MockConfig, MockServer
from sitl_mock.vehicle import Spawn

PROG = "uavplan-mock"
DEFAULT_HOME = Origin(-35.363261, 149.165230, 584.0)
"""ArduPilot SITL's default home (CMAC, Canberra): used without --home or a scenario origin."""

DESCRIPTION = """\
Mock ArduPlane vehicles that MAVLink clients (pymavlink, MAVSDK, QGroundControl,
uavplan-gcs) accept as ArduPilot SITL. Vehicle i (0-based) is MAVLink system i+1,
component 1, and serves TCP at BASE_PORT + 10*i, like SITL's instances.

  --vehicles N        N vehicles on the ground at home, disarmed, in MANUAL. Fly them
                      like a real ArduPlane: set mode TAKEOFF (13), arm; it climbs to
                      TKOFF_ALT and loiters; then GUIDED (15) and steer with
                      MAV_CMD_GUIDED_CHANGE_HEADING (43002) or DO_REPOSITION (192).
  --scenario FILE     the scenario's UAVs spawn airborne at their positions, headings
                      and speeds (100 m above home, armed, in CRUISE: flying straight
                      on the spawn heading until a GCS takes over with GUIDED). The
                      scenario's lose_uav events act as --kill.
  --scenario FILE --on-ground
                      the scenario's UAVs on the ground at their positions and
                      headings, disarmed in MANUAL, as SITL instances booted there:
                      a GCS takes them off (the same start as a real fleet's).

--autopilot px4 makes PX4-like vehicles instead (HEARTBEAT autopilot 12, PX4 custom
modes, PX4 parameter names), laid out as PX4 SITL's instances: vehicle i is system
i+1, its GCS link listens on UDP BASE_PORT + i (default 18570 + i) and sends to
--udp-out (default 127.0.0.1:14550) until the first peer talks to it, then answers
that peer only. --api-port P adds PX4's onboard/API link: it sends to UDP P + i and
listens on P + 40 + i (PX4: 14540 + i and 14580 + i). On the ground they start
disarmed in MANUAL: NAV_TAKEOFF (22) or DO_SET_MODE main 4 sub 2, then arm; they climb
to MIS_TAKEOFF_ALT and switch to Hold (main 4 sub 3). Steer them with DO_REPOSITION
(COMMAND_INT, MAV_FRAME_GLOBAL_INT, altitude AMSL, param2 = 1) or OFFBOARD (stream
SET_POSITION_TARGET_GLOBAL_INT, then DO_SET_MODE main 6). MAV_CMD_GUIDED_CHANGE_HEADING
is answered UNSUPPORTED, as PX4 does. Airborne spawns start in Hold.

Positions are local metres (x east, y north) around the scenario's origin or --home,
projected with planner.geometry.geodesy. Time is simulated: --speedup 10 runs ten times faster
than real time; time_boot_ms follows the simulated clock (boot = mission t 0).
"""

EPILOG = """\
examples:
  uavplan-mock --vehicles 3 --speedup 5
  uavplan-mock --scenario configs/scenarios/scenario-1.yaml --speedup 10 --trace truth.jsonl
  uavplan-mock --scenario configs/scenarios/scenario-2.yaml --on-ground --speedup 10
  uavplan-mock --vehicles 2 --airborne --kill 2@60 --outage 1@20-30 --loss 0.1 --latency 50
  uavplan-mock --vehicles 1 --signing-key $(python -c 'print("ab"*32)')
  uavplan-mock --autopilot px4 --vehicles 2 --speedup 8 --udp-out 127.0.0.1:14550
"""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        print(f"{PROG}: error: {message} (see {PROG} --help)", file=sys.stderr)
        sys.exit(2)


class BadInput(MockError):
    """Bad command-line input; exit status 2."""


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog=PROG,
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument(
        "--scenario", type=Path, metavar="FILE", help="scenario YAML (docs/scenario-format.md)"
    )
    src.add_argument("--vehicles", type=int, metavar="N", help="number of vehicles at home")
    p.add_argument(
        "--autopilot",
        choices=("ardupilot", "px4"),
        default="ardupilot",
        help="the autopilot the vehicles behave as (ardupilot)",
    )
    p.add_argument(
        "--base-port",
        type=int,
        help="port of vehicle 0: TCP 5760 (ardupilot, step 10), UDP 18570 (px4, step 1)",
    )
    p.add_argument(
        "--api-port",
        type=int,
        metavar="P",
        help="px4: onboard/API link of vehicle i sends to UDP P+i, listens on P+40+i",
    )
    p.add_argument("--bind", default="127.0.0.1", help="address to listen on (127.0.0.1)")
    p.add_argument("--speedup", type=float, default=1.0, help="simulated/real time ratio (1)")
    p.add_argument(
        "--home", metavar="LAT,LON,ALT", help="geodetic origin; overrides the scenario's origin"
    )
    p.add_argument("--trace", type=Path, metavar="PATH", help="write true states (JSON Lines)")
    p.add_argument(
        "--trace-interval",
        type=float,
        default=1.0,
        metavar="S",
        help="simulated seconds between trace lines (<= 1, default 1)",
    )
    p.add_argument(
        "--ideal-kinematics",
        action="store_true",
        help="fly the ideal Dubins vehicle (paper eqs 9-13) instead of the ArduPlane-like one",
    )
    p.add_argument(
        "--airborne",
        action="store_true",
        help="with --vehicles: spawn airborne (CRUISE, heading north, 200 m apart east)",
    )
    p.add_argument(
        "--on-ground",
        action="store_true",
        help="with --scenario: spawn on the ground at the UAVs' positions, disarmed (MANUAL)",
    )
    p.add_argument("--speed", type=float, default=22.0, help="--vehicles cruise speed, m/s")
    p.add_argument(
        "--max-bank",
        type=float,
        help="--vehicles bank limit: ROLL_LIMIT_DEG 45 (ardupilot), FW_R_LIM 50 (px4)",
    )
    p.add_argument(
        "--altitude", type=float, default=100.0, help="airborne spawn altitude above home, m"
    )
    p.add_argument("--physics-step", type=float, default=0.05, help="physics step, sim s")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S simulated seconds")
    f = p.add_argument_group("faults")
    f.add_argument(
        "--kill",
        action="append",
        default=[],
        metavar="ID@T",
        help="UAV ID (scenario id, or 1..N) is lost at simulated time T: silent, frozen",
    )
    f.add_argument(
        "--outage",
        action="append",
        default=[],
        metavar="ID@T1-T2",
        help="UAV ID's link is down from T1 to T2 (simulated s), then back",
    )
    f.add_argument(
        "--loss", type=float, default=0.0, metavar="P", help="drop this fraction of packets sent"
    )
    f.add_argument(
        "--latency", type=float, default=0.0, metavar="MS", help="one-way link delay, real ms"
    )
    f.add_argument("--seed", type=int, default=0, help="random seed of the loss model")
    p.add_argument("--signing-key", metavar="HEX", help="MAVLink 2 signing key, 64 hex digits")
    p.add_argument(
        "--udp-out",
        metavar="HOST:PORT",
        help="ardupilot: also send every vehicle's stream here (as SITL's --out); "
        "px4: where the GCS links send until a peer talks (127.0.0.1:14550)",
    )
    p.add_argument("--stats", type=Path, metavar="PATH", help="write run statistics JSON on exit")
    p.add_argument("-v", "--verbose", action="count", default=0)
    return p


def _parse_home(text: str) -> Origin:
    try:
        lat, lon, alt = (float(x) for x in text.split(","))
    except ValueError:
        raise BadInput(f"--home {text!r}: expected LAT,LON,ALT, e.g. 39.9,32.8,900") from None
    if not (-90 <= lat <= 90 and -180 <= lon <= 180):
        raise BadInput(f"--home {text!r}: latitude or longitude out of range")
    return Origin(lat, lon, alt)


def _parse_key(text: str) -> bytes:
    try:
        key = bytes.fromhex(text)
    except ValueError:
        raise BadInput("--signing-key: not hexadecimal") from None
    if len(key) != 32:
        raise BadInput("--signing-key: needs 64 hex digits (32 bytes)")
    return key


def _parse_hostport(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise BadInput(f"--udp-out {text!r}: expected HOST:PORT, e.g. 127.0.0.1:14550")
    return host, int(port)


def config_from_args(args: argparse.Namespace) -> MockConfig:
    """Validate the arguments and build the mock's configuration (BadInput on bad input)."""
    if not args.speedup > 0:
        raise BadInput("--speedup must be positive")
    if not 0.001 <= args.physics_step <= 0.2:
        raise BadInput("--physics-step must be between 0.001 and 0.2 s")
    if not 0 < args.trace_interval <= 1.0:
        raise BadInput("--trace-interval must be in (0, 1] s")
    if not 0.0 <= args.loss < 1.0:
        raise BadInput("--loss must be in [0, 1)")
    if args.latency < 0:
        raise BadInput("--latency must be >= 0 ms")
    px4 = args.autopilot == "px4"
    if args.api_port is not None and not px4:
        raise BadInput("--api-port needs --autopilot px4")
    if args.base_port is None:
        args.base_port = 18570 if px4 else 5760
    if args.max_bank is None:
        args.max_bank = 50.0 if px4 else 45.0
    origin: Origin | None = _parse_home(args.home) if args.home else None
    kills: dict[int, float] = {}
    if args.on_ground and args.scenario is None:
        raise BadInput("--on-ground needs --scenario (--vehicles N starts on the ground already)")
    if args.scenario is not None:
        from planner.scenario import load_scenario

        scenario = load_scenario(args.scenario)
        origin = origin or scenario.origin or DEFAULT_HOME
        spawns = tuple(
            Spawn(
                u.id,
                u.x_m,
                u.y_m,
                u.heading_deg,
                u.speed_mps,
                u.max_bank_deg,
                airborne=not args.on_ground,
                alt_rel_m=args.altitude,
            )
            for u in scenario.uavs
        )
        for ev in scenario.events:
            if ev.lose_uav is not None:
                kills[ev.lose_uav] = min(ev.t_s, kills.get(ev.lose_uav, ev.t_s))
    else:
        if not 1 <= args.vehicles <= 250:
            raise BadInput("--vehicles must be between 1 and 250")
        if not 0 < args.max_bank < 90:
            raise BadInput("--max-bank must be between 0 and 90 degrees")
        if not 5 <= args.speed <= 60:
            raise BadInput("--speed must be between 5 and 60 m/s")
        origin = origin or DEFAULT_HOME
        spawns = tuple(
            Spawn(
                i + 1,
                200.0 * i if args.airborne else 0.0,
                0.0,
                0.0,
                args.speed,
                args.max_bank,
                airborne=args.airborne,
                alt_rel_m=args.altitude,
            )
            for i in range(args.vehicles)
        )
    if args.trace is not None and not args.trace.parent.is_dir():
        raise BadInput(f"--trace {args.trace}: directory {args.trace.parent} does not exist")
    if args.stats is not None and not args.stats.parent.is_dir():
        raise BadInput(f"--stats {args.stats}: directory {args.stats.parent} does not exist")
    last_port = args.base_port + (1 if px4 else 10) * (len(spawns) - 1)
    if not (args.base_port >= 1 and last_port <= 65535):
        raise BadInput(f"--base-port {args.base_port}: ports up to {last_port} do not fit")
    if args.api_port is not None:
        last_api = args.api_port + 40 + len(spawns) - 1
        if not (args.api_port >= 1 and last_api <= 65535):
            raise BadInput(f"--api-port {args.api_port}: ports up to {last_api} do not fit")
    ids = {s.uav_id for s in spawns}
    outages: list[Outage] = []
    try:
        for text in args.kill:
            uav, t = parse_kill(text)
            kills[uav] = min(t, kills.get(uav, t))
        outages = [parse_outage(text) for text in args.outage]
    except FaultSpecError as exc:
        raise BadInput(str(exc)) from None
    for uav in list(kills) + [o.uav_id for o in outages]:
        if uav not in ids:
            raise BadInput(f"fault names UAV {uav}, but the UAV ids are {sorted(ids)}")
    return MockConfig(
        spawns=spawns,
        origin=origin,
        base_port=args.base_port,
        bind_host=args.bind,
        speedup=args.speedup,
        ideal_kinematics=args.ideal_kinematics,
        physics_step_s=args.physics_step,
        duration_s=args.duration,
        trace_path=args.trace,
        trace_interval_s=args.trace_interval,
        faults=FaultPlan(
            kills=kills, outages=tuple(outages), loss=args.loss, latency_s=args.latency / 1000
        ),
        signing_key=_parse_key(args.signing_key) if args.signing_key else None,
        udp_out=_parse_hostport(args.udp_out) if args.udp_out else None,
        seed=args.seed,
        autopilot=args.autopilot,
        api_port=args.api_port,
    )


async def run(config: MockConfig) -> dict[str, object]:
    """Run the mock until its duration elapses or SIGINT/SIGTERM; returns its statistics."""
    async with MockServer(config) as server:
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            with contextlib.suppress(NotImplementedError, RuntimeError):
                loop.add_signal_handler(sig, server.stop)
        n = len(config.spawns)
        if config.autopilot == "px4":
            host, port = config.udp_out or ("127.0.0.1", 14550)
            api = (
                f", API links to udp:127.0.0.1:{config.api_port}..{config.api_port + n - 1}"
                if config.api_port is not None
                else ""
            )
            print(
                f"{PROG}: {n} PX4 vehicle(s) on udp:{config.bind_host}:{config.base_port}.."
                f"{config.base_port + n - 1} (step 1), sending to udp:{host}:{port}{api}, "
                f"speedup {config.speedup:g}",
                file=sys.stderr,
                flush=True,
            )
        else:
            last = config.base_port + 10 * (n - 1)
            print(
                f"{PROG}: {n} vehicle(s) on tcp:{config.bind_host}:"
                f"{config.base_port}..{last} (step 10), speedup {config.speedup:g}",
                file=sys.stderr,
                flush=True,
            )
        await server.run()
    return server.stats()


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=[logging.WARNING, logging.INFO, logging.DEBUG][min(args.verbose, 2)],
        format=f"{PROG}: %(levelname)s %(message)s",
    )
    try:
        config = config_from_args(args)
        stats = asyncio.run(run(config))
        print(f"{PROG}: {json.dumps(stats)}", file=sys.stderr, flush=True)
        if args.stats is not None:
            args.stats.write_text(json.dumps(stats, indent=1) + "\n", encoding="utf-8")
    except (BadInput, ScenarioError, BindError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 0
    except OSError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
