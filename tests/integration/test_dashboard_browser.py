"""The dashboard in real headless Chromium (Debian's chromium + chromium-driver, selenium).

One mission flown at speedup: uavplan-mock (scenario 2, UAV 3 killed at KILL_AT_S) and
`uavplan-gcs --web` on 127.0.0.1, the page open in the browser. The checks compare what
the page draws with the mock's ground-truth trace (positions), with mission time (the
loss), and with the mission record (the replay, `uavplan-replay LOGDIR` afterwards).

Set DASHBOARD_SCREENSHOT=PATH to keep the live screenshot (docs/dashboard.png comes
from `DASHBOARD_SCREENSHOT=docs/dashboard.png pytest tests/integration/test_dashboard_browser.py`).
"""

from __future__ import annotations

import itertools
import math
import os
import re
import shutil
import socket
import sqlite3
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
import yaml
from processes import stop
from selenium import webdriver
from selenium.webdriver.chrome.service import Service

from link.missionlog import DB_NAME
from planner.sim.metrics import read_trace
from sitl_mock.ports import free_base_port

pytestmark = [pytest.mark.integration, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
SCENARIO = ROOT / "configs" / "scenarios" / "scenario-2.yaml"
CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")
SPEEDUP = 10.0
KILL_AT_S = 650.0
"""Mission time the mock kills UAV 3: after the GCS's start-up on a loaded machine."""
END_S = 720.0
HEARTBEAT_TIMEOUT_S = 3.0
STARTED = re.compile(r"starting \S+ at t=(\d+) s")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def chromium(profile: Path) -> webdriver.Chrome:
    """Headless Debian Chromium as root, with nothing that reaches beyond loopback."""
    assert CHROMIUM.exists() and CHROMEDRIVER.exists(), (
        "Debian's chromium and chromium-driver are needed (make test installs them)"
    )
    opts = webdriver.ChromeOptions()
    opts.binary_location = str(CHROMIUM)
    for arg in (
        "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync",
        f"--user-data-dir={profile}", "--window-size=1600,1000",
    ):  # fmt: skip
        opts.add_argument(arg)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(options=opts, service=Service(str(CHROMEDRIVER)))


def wait_for(what: str, probe: Callable[[], Any], timeout_s: float) -> Any:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = probe()
        if value:
            return value
        time.sleep(0.1)
    raise TimeoutError(f"{what} within {timeout_s:g} s")


def page_state(driver: webdriver.Chrome) -> dict[str, Any]:
    """What the page has drawn, read in one go: its clock, counts and marker positions."""
    return dict(
        driver.execute_script(
            "const d = window.uavplanDash; return {t: d.state ? d.state.t : null, "
            "counts: d.counts(), pos: d.positions(), lost: d.firstLostClock, "
            "frames: d.frames, maxBytes: d.maxBytes,"
            "text: document.getElementById('clock').textContent}"
        )
    )


def truth_at(rows: list[dict[str, Any]], t: float) -> dict[int, tuple[float, float]]:
    """Mock ground truth at mission time t, linearly interpolated between trace rows."""
    for a, b in itertools.pairwise(rows):
        if a["t"] <= t <= b["t"]:
            w = (t - a["t"]) / max(b["t"] - a["t"], 1e-9)
            ub = {u["id"]: u for u in b["uavs"]}
            return {
                u["id"]: (
                    u["x"] + w * (ub[u["id"]]["x"] - u["x"]),
                    u["y"] + w * (ub[u["id"]]["y"] - u["y"]),
                )
                for u in a["uavs"]
            }
    raise AssertionError(f"t={t} is outside the mock's trace")


def severe(driver: webdriver.Chrome) -> list[str]:
    return [e["message"] for e in driver.get_log("browser") if e["level"] == "SEVERE"]


@dataclass
class Live:
    """What the browser saw while the mission flew."""

    log_dir: Path
    truth: Path
    tmp: Path
    gcs_out: str = ""
    counts: dict[str, int] = field(default_factory=dict)
    clocks: list[float] = field(default_factory=list)
    snapshots: list[dict[str, Any]] = field(default_factory=list)
    lost_shown_at: float | None = None
    console_errors: list[str] = field(default_factory=list)
    screenshot: Path | None = None
    started_at: float = math.nan


@pytest.fixture(scope="module")
def live() -> Iterator[Live]:
    tmp = Path(tempfile.mkdtemp(prefix="uavplan-dash-"))
    n = 3
    base = free_base_port(10 * n)
    web = free_port()
    fleet = {
        "mission": str(SCENARIO),
        "gcs": {"system_id": 255, "heartbeat_timeout_s": HEARTBEAT_TIMEOUT_S},
        "vehicles": [
            {"id": i + 1, "connection": f"tcp:127.0.0.1:{base + 10 * i}",
             "autopilot": "ardupilot-plane", "speed_mps": 25, "max_bank_deg": 30,
             "altitude_m": 100, "calibrate_turn": False}
            for i in range(n)
        ],
    }  # fmt: skip
    (tmp / "fleet.yaml").write_text(yaml.safe_dump(fleet), encoding="utf-8")
    out = Live(tmp / "gcs", tmp / "truth.jsonl", tmp)
    procs: list[subprocess.Popen[bytes]] = []
    driver = None
    try:
        with (tmp / "mock.stderr").open("wb") as err:
            procs.append(
                subprocess.Popen(
                    [
                        str(BIN / "uavplan-mock"),
                        "--scenario",
                        str(SCENARIO),
                        "--speedup",
                        str(SPEEDUP),
                        "--base-port",
                        str(base),
                        "--trace",
                        str(out.truth),
                        "--kill",
                        f"3@{KILL_AT_S}",
                    ],
                    stdin=subprocess.DEVNULL,
                    stdout=subprocess.DEVNULL,
                    stderr=err,
                    cwd=ROOT,
                )
            )
        with (tmp / "gcs.out").open("wb") as gout:
            gcs = subprocess.Popen(
                [str(BIN / "uavplan-gcs"), "--fleet", str(tmp / "fleet.yaml"), "--duration",
                 str(END_S), "--log-dir", str(out.log_dir), "--web", f"127.0.0.1:{web}",
                 "--no-figures"],
                stdin=subprocess.DEVNULL, stdout=gout, stderr=subprocess.STDOUT, cwd=ROOT,
            )  # fmt: skip
            procs.append(gcs)

        def gcs_text() -> str:
            return (tmp / "gcs.out").read_text(encoding="utf-8", errors="replace")

        m = wait_for("the GCS starts its mission", lambda: STARTED.search(gcs_text()), 180)
        out.started_at = float(m.group(1))
        assert out.started_at < KILL_AT_S - 60, f"GCS start-up too slow: {gcs_text()}"
        driver = chromium(tmp / "profile")
        driver.get(f"http://127.0.0.1:{web}/")
        wait_for(
            "the page draws the vehicles", lambda: page_state(driver)["counts"]["vehicles"], 30
        )
        out.counts = page_state(driver)["counts"]
        for _ in range(3):
            st = page_state(driver)
            out.clocks.append(st["t"])
            out.snapshots.append(st)
            time.sleep(2.0)
        lost = wait_for(
            "the page shows UAV 3 lost",
            lambda: page_state(driver)["lost"].get("3"),
            (KILL_AT_S - out.clocks[-1]) / SPEEDUP + 60,
        )
        out.lost_shown_at = float(lost)
        time.sleep(1.0)
        out.screenshot = tmp / "dashboard.png"
        driver.save_screenshot(str(out.screenshot))
        if os.environ.get("DASHBOARD_SCREENSHOT"):
            shutil.copyfile(out.screenshot, os.environ["DASHBOARD_SCREENSHOT"])
        out.console_errors = severe(driver)
        driver.quit()
        driver = None
        gcs.wait(120)
        out.gcs_out = gcs_text()
        yield out
    finally:
        if driver is not None:
            driver.quit()
        for p in reversed(procs):
            stop(p, grace_s=20.0)


def test_page_shows_every_vehicle_target_and_zone(live: Live) -> None:
    assert live.counts == {"vehicles": 3, "targets": 4, "zones": 2}


def test_mission_clock_advances(live: Live) -> None:
    assert all(b > a for a, b in itertools.pairwise(live.clocks)), live.clocks
    # 2 s of wall time apart at 10x: the clock moved on by mission seconds, not by frames
    assert live.clocks[-1] - live.clocks[0] > 10.0


def test_drawn_positions_match_the_mocks_ground_truth(live: Live) -> None:
    rows = list(read_trace(live.truth))
    for snap in live.snapshots:
        truth = truth_at(rows, snap["t"])
        for vid, (x, y) in snap["pos"].items():
            tx, ty = truth[int(vid)]
            assert math.hypot(x - tx, y - ty) < 50.0, (snap["t"], vid, (x, y), (tx, ty))


def test_killed_vehicle_is_shown_lost_within_the_heartbeat_timeout_plus_2_s(live: Live) -> None:
    assert live.lost_shown_at is not None
    assert KILL_AT_S <= live.lost_shown_at <= KILL_AT_S + HEARTBEAT_TIMEOUT_S + 2.0


def test_browser_console_shows_no_errors(live: Live) -> None:
    assert live.console_errors == []


def test_screenshot_is_saved(live: Live) -> None:
    assert live.screenshot is not None
    data = live.screenshot.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000


def test_gcs_with_the_dashboard_finishes_its_mission(live: Live) -> None:
    assert "mission finished" in live.gcs_out, live.gcs_out


# ---- replay ----------------------------------------------------------------------------


def recorded_positions(db: Path) -> dict[float, dict[int, tuple[float, float]]]:
    with sqlite3.connect(f"file:{db}?mode=ro", uri=True) as conn:
        rows = conn.execute(
            "SELECT t_s, vehicle_id, x_m, y_m FROM vehicle_states ORDER BY t_s, vehicle_id"
        ).fetchall()
    out: dict[float, dict[int, tuple[float, float]]] = {}
    for t, vid, x, y in rows:
        out.setdefault(float(t), {})[int(vid)] = (x, y)
    return out


def test_replay_shows_the_recorded_positions_at_three_times(live: Live) -> None:
    record = recorded_positions(live.log_dir / DB_NAME)
    times = sorted(record)
    chosen = [times[len(times) // 5], times[len(times) // 2], times[-3]]
    web = free_port()
    with (live.tmp / "replay.out").open("wb") as rout:
        proc = subprocess.Popen(
            [str(BIN / "uavplan-replay"), str(live.log_dir), "--web", str(web), "--paused"],
            stdin=subprocess.DEVNULL, stdout=rout, stderr=subprocess.STDOUT, cwd=ROOT,
        )  # fmt: skip
    driver = None
    try:
        wait_for(
            "uavplan-replay prints its URL",
            lambda: "dashboard on" in (live.tmp / "replay.out").read_text(encoding="utf-8"),
            60,
        )
        driver = chromium(live.tmp / "profile-replay")
        driver.get(f"http://127.0.0.1:{web}/")
        wait_for("the replay page draws", lambda: page_state(driver)["counts"]["vehicles"], 30)
        for t in chosen:
            # the operator's way: drag the time slider and let go
            driver.execute_script(
                "const s = document.getElementById('slider'); s.value = arguments[0];"
                "s.dispatchEvent(new Event('input')); s.dispatchEvent(new Event('change'));",
                t,
            )
            st = wait_for(
                f"the page shows t={t}",
                lambda t=t: (
                    (s := page_state(driver))["t"] is not None and abs(s["t"] - t) < 0.01 and s
                ),
                20,
            )
            for vid, (x, y) in record[t].items():
                px, py = st["pos"][str(vid)]
                assert math.hypot(px - x, py - y) <= 1.0, (t, vid, (px, py), (x, y))
        assert severe(driver) == []
    finally:
        if driver is not None:
            driver.quit()
        stop(proc, grace_s=20.0)
