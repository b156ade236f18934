"""Load of the live dashboard with 100 mock vehicles: GCS CPU, update size, page frame time.

Two GCS runs on the same generated mission (100 UAVs, 60 targets, 6 zones; fresh
mock each), each measured over the same wall window after start-up:

- A: `uavplan-gcs` without --web;
- B: `uavplan-gcs --web` with the page open in headless Chromium.

Prints JSON: GCS CPU seconds per wall second and per mission second in each run and their
ratios (per mission second is the fair one on a loaded machine), the largest
WebSocket message the page received (bytes), and the page's frame time (the interval
between requestAnimationFrame callbacks: median, p95) over the window.

    .venv/bin/python benchmarks/bench_dashboard.py [--speedup 1] [--window 40] [--json PATH]
    .venv/bin/python benchmarks/bench_dashboard.py --model-only   # the model's CPU, seconds

Runs once (about 3 minutes); never loop it on a shared machine.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import re
import socket
import sqlite3
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import yaml
from selenium import webdriver
from selenium.webdriver.chrome.service import Service

from sitl_mock.ports import free_base_port

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
STARTED = re.compile(r"starting \S+ at t=(\d+) s")
N_UAV, N_TARGET, N_ZONE = 100, 60, 6
TICK = os.sysconf("SC_CLK_TCK")


def scenario(path: Path) -> Path:
    rng = random.Random(13)
    zones = [
        {"id": i + 1, "x": 4000 + 6000 * (i % 3), "y": 9000 + 7000 * (i // 3), "radius_m": 900}
        for i in range(N_ZONE)
    ]
    uavs = [
        {"id": i + 1, "x": 1000 + 180 * i, "y": 1500 + 300 * (i % 5), "heading_deg": 0,
         "speed_mps": 25, "max_bank_deg": 30}
        for i in range(N_UAV)
    ]  # fmt: skip
    targets = []
    while len(targets) < N_TARGET:
        x, y = rng.uniform(1000, 19000), rng.uniform(4000, 23000)
        if all((x - z["x"]) ** 2 + (y - z["y"]) ** 2 > (z["radius_m"] + 600) ** 2 for z in zones):
            targets.append({"id": len(targets) + 1, "x": round(x), "y": round(y), "radius_m": 300})
    doc = {
        "name": "dashboard-load",
        "duration_s": 100000,
        "region": {"x_min": 0, "y_min": 0, "x_max": 20000, "y_max": 24000},
        "origin": {"lat_deg": 39.9, "lon_deg": 32.8, "alt_m": 900},
        "uavs": uavs,
        "targets": targets,
        "forbidden": zones,
    }
    path.write_text(yaml.safe_dump(doc), encoding="utf-8")
    return path


def fleet(path: Path, sc: Path, base: int) -> Path:
    doc = {
        "mission": str(sc),
        # patient commands: 100 vehicles start up at once on a shared 2-core machine
        "gcs": {"system_id": 255, "heartbeat_timeout_s": 3.0, "command_timeout_s": 5.0,
                "command_retries": 20},
        "vehicles": [
            {"id": i + 1, "connection": f"tcp:127.0.0.1:{base + 10 * i}",
             "autopilot": "ardupilot-plane", "speed_mps": 25, "max_bank_deg": 30,
             "altitude_m": 100, "calibrate_turn": False}
            for i in range(N_UAV)
        ],
    }  # fmt: skip
    path.write_text(yaml.safe_dump(doc), encoding="utf-8")
    return path


def cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICK


def mission_s(db: Path) -> float:
    """Mission time the GCS has reached (its record's last checkpoint)."""
    with sqlite3.connect(f"file:{db}?mode=ro", uri=True) as conn:
        row = conn.execute("SELECT elapsed_s FROM missions ORDER BY id DESC LIMIT 1").fetchone()
    return float(row[0])


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def browser(profile: Path) -> webdriver.Chrome:
    opts = webdriver.ChromeOptions()
    opts.binary_location = "/usr/bin/chromium"
    for arg in (
        "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync",
        f"--user-data-dir={profile}", "--window-size=1600,1000",
    ):  # fmt: skip
        opts.add_argument(arg)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(options=opts, service=Service("/usr/bin/chromedriver"))


RAF = """
window.__ft = []; let last = performance.now();
function f(t) { window.__ft.push(t - last); last = t; requestAnimationFrame(f); }
requestAnimationFrame(f);
"""


def run(tmp: Path, sc: Path, speedup: float, window_s: float, web: bool) -> dict[str, Any]:
    base = free_base_port(10 * N_UAV)
    fl = fleet(tmp / f"fleet-{web}.yaml", sc, base)
    port = free_port()
    procs = []
    driver = None
    try:
        procs.append(
            subprocess.Popen(
                [
                    str(BIN / "uavplan-mock"),
                    "--scenario",
                    str(sc),
                    "--speedup",
                    str(speedup),
                    "--base-port",
                    str(base),
                    "--physics-step",
                    "0.1",
                ],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                cwd=ROOT,
            )
        )
        out = tmp / f"gcs-{web}.out"
        cmd = [str(BIN / "uavplan-gcs"), "--fleet", str(fl), "--log-dir", str(tmp / f"log-{web}"),
               "--no-figures", "--progress", "100000"]  # fmt: skip
        if web:
            cmd += ["--web", f"127.0.0.1:{port}"]
        with out.open("wb") as fh:
            gcs = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, cwd=ROOT)
        procs.append(gcs)
        deadline = time.monotonic() + 300
        while not STARTED.search(out.read_text(errors="replace")):
            if gcs.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"GCS did not start: {out.read_text(errors='replace')}")
            time.sleep(0.5)
        print(f"bench_dashboard: GCS up (web={web})", file=sys.stderr, flush=True)
        if web:
            driver = browser(tmp / "profile")
            driver.get(f"http://127.0.0.1:{port}/")
        time.sleep(10.0)  # warm-up: the page's first full message, the planner's caches
        if driver is not None:
            driver.execute_script(RAF)
        db = tmp / f"log-{web}" / "mission.sqlite"
        c0, w0, m0 = cpu_s(gcs.pid), time.monotonic(), mission_s(db)
        time.sleep(window_s)
        c1, w1, m1 = cpu_s(gcs.pid), time.monotonic(), mission_s(db)
        res: dict[str, Any] = {
            "gcs_cpu_per_wall_s": round((c1 - c0) / (w1 - w0), 3),
            # per mission second: the same work whatever share of the CPU the GCS got
            "gcs_cpu_per_mission_s": round((c1 - c0) / max(m1 - m0, 1e-9), 4),
            "mission_s": round(m1 - m0, 1),
        }
        if driver is not None:
            ft = [float(x) for x in driver.execute_script("return window.__ft")]
            st = driver.execute_script(
                "const d = window.uavplanDash;return [d.maxBytes, d.frames, d.counts(), d.connects]"
            )
            res.update(
                max_update_bytes=int(st[0]),
                updates=int(st[1]),
                drawn=st[2],
                frame_ms_median=round(statistics.median(ft), 1),
                frame_ms_p95=round(sorted(ft)[int(0.95 * (len(ft) - 1))], 1),
                frames_measured=len(ft),
                websocket_connects=int(st[3]),
                console=[e["message"] for e in driver.get_log("browser")][:5],
            )
        return res
    finally:
        if driver is not None:
            driver.quit()
        for p in reversed(procs):
            p.terminate()
            try:
                p.wait(20)
            except subprocess.TimeoutExpired:
                p.kill()


class _Line:
    """A straight planned path with SafePath's interface, for the model-only figures."""

    def __init__(self, x: float, y: float) -> None:
        self.x, self.y, self.length_m = x, y, 8000.0

    def pose_at(self, s: Any) -> tuple[Any, Any, Any]:
        import numpy as np

        arr = np.asarray(s, dtype=float)
        return self.x + arr, np.full_like(arr, self.y), np.zeros_like(arr)


def live_feed_cost(periods: int) -> float:
    """CPU of LiveFeed.period (the GCS's hook: view -> frame -> model), ms per period."""
    from types import SimpleNamespace

    from link.gcs_mission import VehicleSample
    from link.missionlog import MissionLog
    from link.observer import PeriodView
    from link.web.live import LiveFeed
    from link.web.model import DashboardModel, Layout, TargetSpec
    from planner.world import Target

    lay = Layout(
        "load", (0.0, 0.0, 20000.0, 24000.0), (),
        tuple(TargetSpec(i, 300.0, 1.0, 100.0, 0.0) for i in range(1, N_TARGET + 1)), 3600.0,
    )  # fmt: skip
    feed = LiveFeed(DashboardModel(lay))
    state = SimpleNamespace(mode=15, alt_m=100.0)
    vehicles = {
        v: SimpleNamespace(state=state, add_listener=lambda *_a: None) for v in range(1, N_UAV + 1)
    }
    targets = [Target(i, 500.0 * i, 9000.0, 300.0) for i in range(1, N_TARGET + 1)]
    with tempfile.TemporaryDirectory() as d:
        rec = MissionLog.open(Path(d), name="load", scenario_path="s", fleet_path="f")
        used = 0.0
        for k in range(periods):
            t = float(k)
            samples = {
                v: VehicleSample(v, 1000.0 + 25 * t, 2000.0 + 10 * v, 1.0, 25.0, t)
                for v in range(1, N_UAV + 1)
            }
            dec = SimpleNamespace(target_id=1, mode="target", path=_Line(t, 0.0))
            view = PeriodView(
                t,
                samples,
                dict.fromkeys(samples, (dec, 10.0)),
                vehicles,
                targets,
                rec,  # type: ignore[arg-type]
            )
            c0 = time.process_time()
            feed.period(view)
            used += time.process_time() - c0
        rec.close()
    return round(1000 * used / periods, 3)


def model_cost(periods: int = 300) -> dict[str, Any]:
    """CPU of the dashboard's own work with 100 vehicles and 60 targets, no processes.

    One frame per planning period (every vehicle's path new every 5th), one delta per
    two periods: what the GCS pays per period and per push, and the message sizes.
    """
    from link.web.model import DashboardModel, Frame, Layout, TargetSpec, TargetView, VehicleView

    lay = Layout(
        "load", (0.0, 0.0, 20000.0, 24000.0), (),
        tuple(TargetSpec(i, 300.0, 1.0, 100.0, 0.0) for i in range(1, N_TARGET + 1)), 3600.0,
    )  # fmt: skip
    model = DashboardModel(lay)
    paths = [_Line(100.0 * v, 200.0 * v) for v in range(N_UAV + 1)]
    apply_s = push_s = 0.0
    sizes = []
    for k in range(periods):
        t = float(k)
        vs = [
            VehicleView(
                v, 1000.0 + 25 * t + v, 2000.0 + 10 * v, 123.0, 25.0, 100.0, "GUIDED", "target",
                True, v % N_TARGET + 1, 60.0, paths[v] if k % 5 else _Line(t, v), 10.0,
            )
            for v in range(1, N_UAV + 1)
        ]  # fmt: skip
        ts = [TargetView(i, 500.0 * i, 9000.0, True, t - i % 50) for i in range(1, N_TARGET + 1)]
        c0 = time.process_time()
        model.apply(Frame(t, vs, ts))
        apply_s += time.process_time() - c0
        if k % 2:
            c0 = time.process_time()
            sizes.append(len(json.dumps(model.delta(), separators=(",", ":"))))
            push_s += time.process_time() - c0
    full = len(json.dumps(model.full(), separators=(",", ":")))
    return {
        "live_feed_ms_per_period": live_feed_cost(periods),
        "apply_ms_per_period": round(1000 * apply_s / periods, 3),
        "delta_ms_per_push": round(1000 * push_s / len(sizes), 3),
        "delta_bytes_max": max(sizes),
        "full_bytes_after_300_s": full,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--speedup", type=float, default=1.0)
    ap.add_argument("--window", type=float, default=40.0, help="wall seconds measured")
    ap.add_argument("--json", default="-")
    ap.add_argument("--model-only", action="store_true", help="only the model's own CPU")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench-dash-"))
    cost = model_cost()
    if args.model_only:
        print(json.dumps({"model": cost}, indent=2))
        return 0
    sc = scenario(tmp / "scenario.yaml")
    without = run(tmp, sc, args.speedup, args.window, web=False)
    with_page = run(tmp, sc, args.speedup, args.window, web=True)
    out = {
        "model": cost,
        "vehicles": N_UAV,
        "targets": N_TARGET,
        "speedup": args.speedup,
        "window_s": args.window,
        "without_web": without,
        "with_page_open": with_page,
        "cpu_ratio_per_wall_s": round(
            with_page["gcs_cpu_per_wall_s"] / without["gcs_cpu_per_wall_s"], 3
        ),
        "cpu_ratio_per_mission_s": round(
            with_page["gcs_cpu_per_mission_s"] / without["gcs_cpu_per_mission_s"], 3
        ),
    }
    text = json.dumps(out, indent=2)
    if args.json == "-":
        print(text)
    else:
        Path(args.json).write_text(text + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
