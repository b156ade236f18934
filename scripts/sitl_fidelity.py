"""Mock versus real ArduPlane SITL (and real PX4 SITL): the same mission on each, side by side.

For each scenario (objective pinned to 'gain', duration --duration) the same fleet
file drives `uavplan-gcs` twice: against `uavplan-mock --scenario --on-ground` and
against real ArduPlane SITL instances, both booted on the ground at the scenario's
positions and headings, so the GCS takes both off and starts the clock once they are
in GUIDED (`--mock-start airborne` spawns the mock's vehicles flying instead, in
CRUISE on their headings from mock t 0, as `uavplan-mock --scenario`). Both runs keep
the GCS's calibration turn, so each plans with the radius it measured. Printed per
run: mean information from the GCS's own summary and from ground truth (the mock's
trace; the SITL instances' SERIAL1 truth on the mission clock), zone seconds, and
the calibrated radii.

    ARDUPLANE_SITL=../shared/sitl/arduplane PYTHONPATH=tests/integration \\
        .venv/bin/python scripts/sitl_fidelity.py [1 2] [--duration 900] [--speedup 10]
        [--runs 1] [--mock-start ground|airborne] [--out out/sitl-fidelity]
    ... scripts/sitl_fidelity.py --turns [--runs 3]

`--sides px4` (PX4_SITL, the px4 binary) flies the mission on PX4 SITL instances too,
booted on the ground at the scenario's positions, with the PX4 test fleets' entries
(tests/integration/px4_sitl.py: 22 m/s, 45° bank limit, 110 m) at `--px4-speedup` (6,
what PX4 SITL holds here beside the GCS). The table compares every side with the first
one flown (mock, sitl, px4 in that order):

    ARDUPLANE_SITL=... PX4_SITL=/path/to/px4/bin/px4 PYTHONPATH=tests/integration \\
        .venv/bin/python scripts/sitl_fidelity.py 1 --duration 600 --sides sitl,px4

`--turns` instead times GUIDED 90° course changes (MAV_CMD_GUIDED_CHANGE_HEADING at
23.5 m/s, bank limits 20/30/45/65°, vehicle clock) on one SITL instance and on the
mock, as tests/integration/test_sitl_turning.py and test_mock_turning.py do.

Uses the test harness (tests/integration/arduplane_sitl.py, hence PYTHONPATH).
Prints one JSON object per run and a table; exit 1 if a process fails, 2 without
ARDUPLANE_SITL (side sitl, and --turns) or PX4_SITL (side px4).
"""

from __future__ import annotations

import argparse
import json
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import yaml
from arduplane_sitl import Home, SitlFleet, clock_offsets, merge_truth, sitl_binary
from conftest import MavClient, wait_listening
from ground_truth import judge
from guided_turns import hold_course, take_off_into_guided, turn_times
from px4_sitl import PX4_ENV, Px4Fleet, px4_binary, px4_fleet_entry

from link.geo import GeoFrame, Origin
from link.missionlog import DB_NAME, read_events, read_missions
from planner.scenario import Scenario, load_scenario
from planner.sim.metrics import read_trace
from sitl_mock.ports import free_base_port

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
HEARTBEAT_TIMEOUT_S = 30.0
"""Room for SITL instances' clocks to drift apart on a loaded host (test_sitl_arduplane)."""
STEADY_FROM_S = 300.0
"""Mission-s after which the 'steady' mean information is taken."""
MOCK_STARTUP_S = 400.0
"""Mission-s the mock's start-up (GUIDED, calibration turn) may take before its mission starts."""
RADIUS = re.compile(r"vehicle (\d+): guided, planning with turn radius (\d+) m")


def derived(src: Path, dst: Path, duration_s: float) -> Path:
    raw = yaml.safe_load(src.read_text(encoding="utf-8"))
    raw.update(duration_s=duration_s, planner={"objective": "gain"})
    dst.write_text(yaml.safe_dump(raw), encoding="utf-8")
    return dst


def ardupilot_entries(connections: dict[int, str]) -> list[dict[str, Any]]:
    return [
        {"id": vid, "connection": conn, "autopilot": "ardupilot-plane", "speed_mps": 25,
         "max_bank_deg": 30, "altitude_m": 120}
        for vid, conn in connections.items()
    ]  # fmt: skip


def write_fleet(path: Path, scenario: Path, vehicles: list[dict[str, Any]]) -> Path:
    fleet = {
        "mission": str(scenario),
        # command_timeout_s 3 host-s: a loaded 2-core host delays answers past 1 s
        "gcs": {"system_id": 255, "heartbeat_timeout_s": HEARTBEAT_TIMEOUT_S,
                "command_timeout_s": 3.0},
        "vehicles": vehicles,
    }  # fmt: skip
    path.write_text(yaml.safe_dump(fleet), encoding="utf-8")
    return path


def run_gcs(
    fleet: Path, log_dir: Path, out: Path, timeout_s: float, vehicles: int, duration_s: float
) -> str:
    """uavplan-gcs on `fleet` until mission t `duration_s`, its clock started once all
    `vehicles` are up; its console."""
    with out.open("wb") as f:
        rc = subprocess.run(
            [str(BIN / "uavplan-gcs"), "--fleet", str(fleet), "--log-dir", str(log_dir),
             "--progress", "300", "--no-figures", "--min-vehicles", str(vehicles),
             "--duration", str(duration_s)],
            stdout=f, stderr=subprocess.STDOUT, cwd=ROOT, timeout=timeout_s, check=False,
        ).returncode  # fmt: skip
    text = out.read_text(errors="replace")
    if rc != 0:
        raise RuntimeError(f"uavplan-gcs exited {rc}; see {out}")
    return text


def mission_window(db: Path) -> tuple[float, float, int]:
    """(mission t of the GCS's start event, of its end, number of 'lost' events)."""
    m = read_missions(db)[-1]
    events = read_events(db, m.id)
    start = next(e.t_s for e in events if e.kind == "start")
    return start, m.elapsed_s, sum(e.kind == "lost" for e in events)


def result(
    sc: Scenario, log_dir: Path, rows: list[dict[str, Any]], console: str, length_s: float
) -> dict[str, Any]:
    """Truth judged over `length_s` mission-s from the GCS's start event (times shifted so
    the window starts at 0: the mock's mission clock starts at its boot, SITL's at 0)."""
    t0, t1, lost = mission_window(log_dir / DB_NAME)
    if t1 - t0 < length_s - 1.0:
        raise RuntimeError(f"{log_dir}: mission flew {t1 - t0:.0f} s, not {length_s:.0f} s")
    window = [{**r, "t": r["t"] - t0} for r in rows if t0 <= r["t"] <= t0 + length_s]
    truth = judge(sc, window).summary
    # after the first STEADY_FROM_S: the start-up transient (where the vehicles happen to be
    # when the clock starts) left out, from the same accounting's running integral
    early = judge(sc, [r for r in window if r["t"] <= STEADY_FROM_S]).summary
    steady = (
        truth["mean_information"] * truth["duration_s"]
        - early["mean_information"] * early["duration_s"]
    ) / (truth["duration_s"] - early["duration_s"])
    gcs = json.loads((log_dir / "summary.json").read_text())
    return {
        "truth_mean_information": truth["mean_information"],
        "truth_mean_information_steady": round(steady, 6),
        "truth_fr_violation_s": truth["fr_violation_s"],
        "truth_min_clearance_m": truth["min_fr_clearance_m"],
        "truth_visits": truth["visits"],
        "gcs_mean_information": gcs["mean_information"],
        "radius_m": {int(v): int(r) for v, r in RADIUS.findall(console)},
        "lost_events": lost,
        "mission_s": [round(t0, 1), round(t1, 1)],
    }


def mock_run(sc_path: Path, sc: Scenario, speedup: float, out: Path, start: str) -> dict[str, Any]:
    out.mkdir(parents=True, exist_ok=True)
    base = free_base_port(10 * len(sc.uavs))
    truth = out / "truth.jsonl"
    ground = start == "ground"
    with (out / "mock.log").open("wb") as log:
        mock = subprocess.Popen(
            [str(BIN / "uavplan-mock"), "--scenario", str(sc_path), "--speedup", str(speedup),
             "--base-port", str(base), "--trace", str(truth), *(["--on-ground"] * ground)],
            stdout=subprocess.DEVNULL, stderr=log, cwd=ROOT,
        )  # fmt: skip
    try:
        wait_listening([base + 10 * i for i in range(len(sc.uavs))], timeout_s=60.0)
        conns = {u.id: f"tcp:127.0.0.1:{base + 10 * i}" for i, u in enumerate(sc.uavs)}
        fleet = write_fleet(out / "fleet.yaml", sc_path, ardupilot_entries(conns))
        limit_s = 6 * sc.duration_s / speedup + 600
        # Airborne, the GCS keeps the mock's clock as the mission clock, so start-up eats
        # into the mission; from the ground its clock starts in GUIDED, as with SITL.
        end_s = sc.duration_s + (0.0 if ground else MOCK_STARTUP_S)
        console = run_gcs(fleet, out / "gcs", out / "gcs.log", limit_s, len(sc.uavs), end_s)
    finally:
        mock.terminate()
        mock.wait(20)
    rows = list(read_trace(truth))
    if ground:  # each vehicle's mock-clock rows onto the mission clock, as for SITL
        per_uav = {
            u.id: [{"t": r["t"], "uavs": [x]} for r in rows for x in r["uavs"] if x["id"] == u.id]
            for u in sc.uavs
        }
        rows = merge_truth(per_uav, clock_offsets(out / "gcs" / DB_NAME))
    return result(sc, out / "gcs", rows, console, sc.duration_s)


def sitl_run(
    binary: Path, sc_path: Path, sc: Scenario, speedup: float, out: Path
) -> dict[str, Any]:
    out.mkdir(parents=True, exist_ok=True)
    assert sc.origin is not None
    frame = GeoFrame(sc.origin)
    with SitlFleet(binary, out / "sitl", frame, speedup=speedup) as fleet:
        insts = fleet.start([Home.local(frame, u.x_m, u.y_m, u.heading_deg) for u in sc.uavs])
        conns = {u.id: i.connection for u, i in zip(sc.uavs, insts, strict=True)}
        fleet_path = write_fleet(out / "fleet.yaml", sc_path, ardupilot_entries(conns))
        limit_s = 6 * sc.duration_s / speedup + 600
        console = run_gcs(
            fleet_path, out / "gcs", out / "gcs.log", limit_s, len(sc.uavs), sc.duration_s
        )
        raw = {u.id: i.truth.rows() for u, i in zip(sc.uavs, insts, strict=True)}
    rows = merge_truth(raw, clock_offsets(out / "gcs" / DB_NAME))
    return result(sc, out / "gcs", rows, console, sc.duration_s)


def px4_run(binary: Path, sc_path: Path, sc: Scenario, speedup: float, out: Path) -> dict[str, Any]:
    out.mkdir(parents=True, exist_ok=True)
    assert sc.origin is not None
    with Px4Fleet(binary, out / "px4", GeoFrame(sc.origin), speedup=speedup) as fleet:
        insts = fleet.start([(u.x_m, u.y_m) for u in sc.uavs], [u.id for u in sc.uavs])
        fleet_path = write_fleet(out / "fleet.yaml", sc_path, [px4_fleet_entry(i) for i in insts])
        limit_s = 6 * sc.duration_s / speedup + 600
        console = run_gcs(
            fleet_path, out / "gcs", out / "gcs.log", limit_s, len(sc.uavs), sc.duration_s
        )
        raw = {i.uav_id: i.truth.rows() for i in insts}
    rows = merge_truth(raw, clock_offsets(out / "gcs" / DB_NAME))
    return result(sc, out / "gcs", rows, console, sc.duration_s)


SIDES = ("mock", "sitl", "px4")
BANKS_DEG = [20.0, 30.0, 45.0, 65.0]
TURN_SPEED_MPS = 23.5


def sitl_turns(binary: Path, out: Path) -> dict[float, float]:
    frame = GeoFrame(Origin(-35.363261, 149.165230, 584.0))
    with SitlFleet(binary, out, frame, speedup=20) as fleet:
        [inst] = fleet.start([Home.local(frame, 0.0, 0.0)])
        client = MavClient(inst.spare_port)
        try:
            take_off_into_guided(client, inst, TURN_SPEED_MPS, 10.0)
            hold_course(client, 0.0, settle_s=20.0)
            return turn_times(client, BANKS_DEG, 10.0)
        finally:
            client.close()


def mock_turns(out: Path) -> dict[float, float]:
    base = free_base_port(10)
    out.mkdir(parents=True, exist_ok=True)
    with (out / "mock.log").open("wb") as log:
        mock = subprocess.Popen(
            [str(BIN / "uavplan-mock"), "--vehicles", "1", "--airborne", "--speed",
             str(TURN_SPEED_MPS), "--max-bank", "70", "--speedup", "30", "--base-port", str(base)],
            stdout=subprocess.DEVNULL, stderr=log, cwd=ROOT,
        )  # fmt: skip
    try:
        wait_listening([base], timeout_s=60.0)
        client = MavClient(base)
        try:
            client.wait_heartbeat()
            assert client.message_interval(33, 20.0).result == 0
            assert client.set_mode(15).result == 0
            return turn_times(client, BANKS_DEG, 20.0)
        finally:
            client.close()
    finally:
        mock.terminate()
        mock.wait(20)


def turns(binary: Path, runs: int, out: Path) -> int:
    got: dict[str, list[dict[float, float]]] = {"sitl": [], "mock": []}
    for k in range(runs):
        got["sitl"].append(sitl_turns(binary, out / f"turns-sitl-{k}"))
        got["mock"].append(mock_turns(out / f"turns-mock-{k}"))
        print(json.dumps({side: {str(b): t for b, t in r[-1].items()} for side, r in got.items()}))
    print(f"{'bank deg':>8} {'sitl s':>8} {'mock s':>8}   (median of {runs})")
    for b in BANKS_DEG:
        med = {side: statistics.median(r[b] for r in rs) for side, rs in got.items()}
        print(f"{b:>8.0f} {med['sitl']:>8.1f} {med['mock']:>8.1f}")
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenarios", nargs="*", default=["1", "2"], help="paper scenario numbers")
    ap.add_argument("--duration", type=float, default=900.0, help="mission seconds (900)")
    ap.add_argument("--speedup", type=float, default=10.0, help="simulated/real time (10)")
    ap.add_argument("--runs", type=int, default=1, help="runs per scenario and side (1)")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "sitl-fidelity")
    ap.add_argument("--turns", action="store_true", help="time 90° turns instead of missions")
    ap.add_argument(
        "--sides",
        default="mock,sitl",
        help="which to fly, comma-separated: mock, sitl (ArduPlane SITL), px4 (PX4 SITL)",
    )
    ap.add_argument(
        "--px4-speedup", type=float, default=6.0, help="PX4_SIM_SPEED_FACTOR of side px4 (6)"
    )
    ap.add_argument(
        "--mock-start",
        choices=("ground", "airborne"),
        default="ground",
        help="the mock's vehicles take off like SITL's (ground) or spawn flying (airborne)",
    )
    args = ap.parse_args()
    args.out = args.out.resolve()  # the fleet files name their mission from their own folder
    asked = args.sides.split(",")
    unknown = [side for side in asked if side not in SIDES]
    if unknown or not asked:
        print(f"sitl_fidelity: --sides {args.sides}: not one of {', '.join(SIDES)}",
              file=sys.stderr)  # fmt: skip
        return 2
    sides = [side for side in SIDES if side in asked]
    if not args.turns and args.duration <= STEADY_FROM_S:
        print(f"sitl_fidelity: --duration {args.duration:g}: must be over {STEADY_FROM_S:g} s "
              "(the steady mean information is taken after it)", file=sys.stderr)  # fmt: skip
        return 2
    binary = sitl_binary()
    if (args.turns or "sitl" in sides) and (binary is None or not binary.is_file()):
        print("sitl_fidelity: set ARDUPLANE_SITL to the arduplane SITL binary", file=sys.stderr)
        return 2
    px4 = px4_binary()
    if "px4" in sides and not args.turns and (px4 is None or not px4.is_file()):
        print(f"sitl_fidelity: set {PX4_ENV} to the PX4 SITL binary bin/px4", file=sys.stderr)
        return 2
    if args.turns:
        assert binary is not None
        return turns(binary, args.runs, args.out)
    table = []
    for n in args.scenarios:
        src = ROOT / "configs" / "scenarios" / f"scenario-{n}.yaml"
        if not src.is_file():
            print(f"sitl_fidelity: no scenario file {src}", file=sys.stderr)
            return 2
        out = args.out / f"scenario-{n}"
        out.mkdir(parents=True, exist_ok=True)
        sc_path = derived(src, out / f"scenario-{n}.yaml", args.duration)
        sc = load_scenario(sc_path)
        runs: dict[str, list[dict[str, Any]]] = {side: [] for side in sides}
        for k in range(args.runs):
            for side in sides:
                t = time.monotonic()
                if side == "mock":
                    r = mock_run(sc_path, sc, args.speedup, out / f"mock-{k}", args.mock_start)
                elif side == "sitl":
                    assert binary is not None
                    r = sitl_run(binary, sc_path, sc, args.speedup, out / f"sitl-{k}")
                else:
                    assert px4 is not None
                    r = px4_run(px4, sc_path, sc, args.px4_speedup, out / f"px4-{k}")
                r.update(scenario=sc.name, side=side, run=k, wall_s=round(time.monotonic() - t))
                if side == "mock":
                    r.update(mock_start=args.mock_start)
                print(json.dumps(r), flush=True)
                runs[side].append(r)
        med = {
            (side, key): statistics.median(r[key] for r in rs)
            for side, rs in runs.items()
            for key in ("truth_mean_information", "truth_mean_information_steady")
        }
        table.append((sc.name, med))
    first, others = sides[0], sides[1:]
    print(f"median truth of {args.runs} run(s); steady = after {STEADY_FROM_S:.0f} s")
    columns = {"truth_mean_information": "whole", "truth_mean_information_steady": "steady"}
    for key, label in columns.items():
        head = f"{'scenario':<12} {label:>7}" + "".join(f" {s:>8}" for s in sides)
        print(head + "".join(f" {s + '/' + first:>10}" for s in others))
        for name, med in table:
            cells = [med[(side, key)] for side in sides]
            line = f"{name:<12} {'':>7}" + "".join(f" {c:>8.3f}" for c in cells)
            print(line + "".join(f" {c / cells[0] - 1.0:>+10.1%}" for c in cells[1:]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
