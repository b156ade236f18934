"""Link benchmark: MAVLink parse+dispatch throughput and the GCS's CPU share (JSON).

    .venv/bin/python benchmarks/bench_link.py [--fleets 10,50,100] [--seconds S]
        [--reps R] [--json PATH|-]

1. `parse_dispatch`: a recorded-style byte stream of telemetry from 10 vehicles
   (HEARTBEAT, GLOBAL_POSITION_INT, ATTITUDE, VFR_HUD, SYS_STATUS, GPS_RAW_INT in
   ArduPlane's proportions) is fed through `MavConnection`'s receive path into
   attached `Vehicle`s (decode, route by system id, state update incl. the
   WGS84 -> local projection). Messages per CPU-second of this process = per core
   (the path is single-threaded). Median of R runs.
2. `gcs_cpu_share`: for each fleet size N a `uavplan-mock --vehicles N --airborne`
   (real time, its default telemetry rates) is started, a `LinkHub` connects to
   all N over TCP, and this process's CPU time / wall time is measured over
   windows of S seconds (the mock runs in its own process and is not counted).
   Median over R windows, with the message rate received.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import random
import re
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from link.codec import Encoder
from link.config import GcsConfig
from link.connection import MavConnection
from link.geo import GeoFrame, Origin
from link.hub import LinkHub
from link.vehicle import Vehicle
from sitl_mock.ports import free_base_port

HOME = Origin(39.9, 32.8, 900.0)
MOCK = Path(sys.executable).with_name("uavplan-mock")


def telemetry_stream(vehicles: int, seconds: int) -> tuple[bytes, int]:
    """Bytes of `seconds` of telemetry from `vehicles` vehicles, and the message count."""
    frame = GeoFrame(HOME)
    out = bytearray()
    n = 0
    encs = [Encoder(i + 1, 1) for i in range(vehicles)]
    rng = random.Random(1)
    for t10 in range(seconds * 10):  # 10 Hz ticks
        for i, enc in enumerate(encs):
            mav = enc.mav
            tb = t10 * 100
            msgs = []
            if t10 % 10 == 0:
                msgs.append(mav.heartbeat_encode(1, 3, 209, 15, 4))
                msgs.append(mav.sys_status_encode(0, 0, 0, 200, 12000, 500, 80, 0, 0, 0, 0, 0, 0))
                msgs.append(mav.gps_raw_int_encode(tb * 1000, 3, 0, 0, 0, 100, 100, 2300, 0, 10))
            if t10 % 2 == 0:
                x, y = 100.0 * i + rng.random(), 25.0 * t10 / 10
                lat, lon = frame.to_geodetic(x, y)
                msgs.append(
                    mav.global_position_int_encode(
                        tb, round(lat * 1e7), round(lon * 1e7), 1_050_000, 150_000, 2500, 0, 0, 0
                    )
                )
                msgs.append(mav.vfr_hud_encode(25.0, 25.0, 0, 50, 150.0, 0.0))
            msgs.append(mav.attitude_encode(tb, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0))
            for m in msgs:
                out += enc.encode(m)
                n += 1
    return bytes(out), n


def bench_parse_dispatch(reps: int) -> dict[str, Any]:
    data, n = telemetry_stream(10, 60)
    rates = []
    for _ in range(reps):
        conn = MavConnection("udpin:127.0.0.1:0", heartbeat_period_s=0)
        vs = [Vehicle(i + 1, conn, GeoFrame(HOME)) for i in range(10)]
        t0 = time.process_time()
        for k in range(0, len(data), 4096):  # as TCP reads would deliver it
            conn._on_bytes(("tcp", "x", 1, 1), data[k : k + 4096])
        dt = time.process_time() - t0
        assert conn.stats.messages == n and all(v.state.has_position for v in vs)
        rates.append(n / dt)
    return {
        "messages": n,
        "bytes": len(data),
        "messages_per_cpu_s": {
            "median": round(statistics.median(rates)),
            "min": round(min(rates)),
            "max": round(max(rates)),
        },
    }


def start_mock(n: int) -> tuple[subprocess.Popen[bytes], int]:
    """A `uavplan-mock --vehicles n --airborne` at real time; returns it and its base port."""
    base = free_base_port(10 * n)
    args = [str(MOCK), "--vehicles", str(n), "--airborne", "--base-port", str(base)]
    proc = subprocess.Popen(
        [*args, "--home", "39.9,32.8,900"],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    assert proc.stderr is not None
    ready = re.compile(rb"vehicle\(s\) on tcp")
    deadline = time.monotonic() + 60
    line = b""
    while not ready.search(line):
        line = proc.stderr.readline()
        if (not line and proc.poll() is not None) or time.monotonic() > deadline:
            proc.kill()
            raise RuntimeError("uavplan-mock did not start")
    return proc, base


def stop_mock(proc: subprocess.Popen[bytes]) -> None:
    proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(10)


async def measure_gcs(n: int, base: int, seconds: float, reps: int) -> dict[str, Any]:
    async with LinkHub(GcsConfig(), GeoFrame(HOME)) as hub:
        for i in range(n):
            await hub.add_vehicle(i + 1, f"tcp:127.0.0.1:{base + 10 * i}")
        await asyncio.gather(*(v.wait_heartbeat(60.0) for v in hub.vehicles.values()))
        await asyncio.sleep(2.0)  # let the streams settle
        shares, rates = [], []
        for _ in range(reps):
            m0 = sum(c.stats.messages for c in hub.connections.values())
            c0, w0 = time.process_time(), time.monotonic()
            await asyncio.sleep(seconds)
            c1, w1 = time.process_time(), time.monotonic()
            m1 = sum(c.stats.messages for c in hub.connections.values())
            shares.append((c1 - c0) / (w1 - w0))
            rates.append((m1 - m0) / (w1 - w0))
        alive = sum(v.alive for v in hub.vehicles.values())
    share, rate = statistics.median(shares), statistics.median(rates)
    return {
        "vehicles": n,
        "alive": alive,
        "cpu_share": {"median": round(share, 4), "max": round(max(shares), 4)},
        "messages_per_s": round(rate),
        "cpu_us_per_message": round(share / max(rate, 1.0) * 1e6, 1),
    }


def cpu_share(n: int, seconds: float, reps: int) -> dict[str, Any]:
    proc, base = start_mock(n)
    try:
        return asyncio.run(measure_gcs(n, base, seconds, reps))
    finally:
        stop_mock(proc)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fleets", default="10,50,100")
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--json", default="-")
    a = ap.parse_args(argv)
    result: dict[str, Any] = {
        "cpu_count": os.cpu_count(),
        "loadavg_1m": round(os.getloadavg()[0], 2),
        "parse_dispatch": bench_parse_dispatch(a.reps),
        "gcs_cpu_share": [cpu_share(int(n), a.seconds, a.reps) for n in a.fleets.split(",") if n],
    }
    text = json.dumps(result, indent=2)
    if a.json == "-":
        print(text)
    else:
        Path(a.json).write_text(text + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
