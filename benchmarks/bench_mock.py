"""Benchmark `uavplan-mock`: real speedup achieved, and how many vehicles one process sustains.

Each run starts `uavplan-mock --vehicles N --airborne --speedup X --duration D` as a
subprocess with default telemetry rates, connects one TCP client per vehicle that
drains (reads and discards) everything, and reads the achieved speedup from the
mock's --stats file. Prints JSON:

    {"speedup_requested": 10, "achieved": {"1": {...median...}, "10": ..., "50": ...},
     "max_speedup_achieved": {"1": ..., "10": ..., "50": ...},
     "sustained_vehicles_at_speedup": 100, ...}

"Sustained" = the largest N tried whose median achieved speedup is >= 95 % of the
requested one. Usage: python benchmarks/bench_mock.py [--repeats 3] [--duration 40]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from sitl_mock.ports import free_base_port

MOCK = Path(sys.executable).with_name("uavplan-mock")


async def _drain(port: int, stop: asyncio.Event, counts: list[int]) -> None:
    for _ in range(200):
        try:
            reader, writer = await asyncio.open_connection("127.0.0.1", port)
            break
        except OSError:
            await asyncio.sleep(0.05)
    else:
        raise RuntimeError(f"cannot connect to {port}")
    try:
        while not stop.is_set():
            data = await reader.read(65536)
            if not data:
                break
            counts[0] += len(data)
    finally:
        writer.close()


async def _run_once(n: int, speedup: float, duration_s: float) -> dict[str, float]:
    base = free_base_port(10 * n)
    with tempfile.TemporaryDirectory() as tmp:
        stats_path = Path(tmp) / "stats.json"
        cmd = [str(MOCK), "--vehicles", str(n), "--airborne", "--speedup", str(speedup)]
        cmd += ["--duration", str(duration_s), "--base-port", str(base)]
        cmd += ["--stats", str(stats_path)]
        proc = subprocess.Popen(  # noqa: ASYNC220 - started once, then awaited in a thread
            cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
        )
        stop = asyncio.Event()
        counts = [0]
        t0 = time.monotonic()
        tasks = [asyncio.create_task(_drain(base + 10 * i, stop, counts)) for i in range(n)]
        rc = await asyncio.to_thread(proc.wait, duration_s / speedup * 20 + 60)
        stop.set()
        await asyncio.gather(*tasks, return_exceptions=True)
        wall = time.monotonic() - t0
        if rc != 0:
            raise RuntimeError(f"uavplan-mock exited {rc}")
        stats = json.loads(stats_path.read_text())
    return {
        "speedup_achieved": float(stats["speedup_achieved"]),
        "packets_per_real_s": stats["tx_packets"] / max(stats["real_s"], 1e-9),
        "client_bytes_per_real_s": counts[0] / wall,
    }


def _median_of(runs: list[dict[str, float]]) -> dict[str, float]:
    return {k: round(statistics.median(r[k] for r in runs), 2) for k in runs[0]}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--speedup", type=float, default=10.0)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--duration", type=float, default=40.0, help="simulated seconds per run")
    p.add_argument("--sizes", default="1,10,50", help="vehicle counts for the speedup table")
    p.add_argument("--ceiling", type=float, default=1000.0, help="speedup asked for the max run")
    p.add_argument("--ceiling-duration", type=float, default=200.0, help="sim s of a max run")
    p.add_argument("--sustain", default="50,100,150,200,250", help="counts tried for capacity")
    args = p.parse_args()

    achieved: dict[str, dict[str, float]] = {}
    for n in (int(x) for x in args.sizes.split(",")):
        runs = [asyncio.run(_run_once(n, args.speedup, args.duration)) for _ in range(args.repeats)]
        achieved[str(n)] = _median_of(runs)

    ceiling: dict[str, float] = {}
    if args.ceiling > 0:
        # As fast as it can: request a speedup it cannot reach and see what it gets.
        for n in (int(x) for x in args.sizes.split(",")):
            runs = [
                asyncio.run(_run_once(n, args.ceiling, args.ceiling_duration))
                for _ in range(args.repeats)
            ]
            ceiling[str(n)] = _median_of(runs)["speedup_achieved"]

    sustained, tried = 0, {}
    for n in (int(x) for x in args.sustain.split(",")):
        runs = [
            asyncio.run(_run_once(n, args.speedup, args.duration))
            for _ in range(max(1, args.repeats - 1))
        ]
        med = _median_of(runs)["speedup_achieved"]
        tried[str(n)] = med
        if med >= 0.95 * args.speedup:
            sustained = n
        else:
            break

    print(
        json.dumps(
            {
                "benchmark": "uavplan-mock",
                "speedup_requested": args.speedup,
                "sim_s_per_run": args.duration,
                "repeats": args.repeats,
                "telemetry": "default rates (HEARTBEAT 1 Hz, GPI/ATTITUDE/VFR_HUD 4 Hz, ...)",
                "achieved": achieved,
                "max_speedup_achieved": ceiling,
                "sustain_tried": tried,
                "sustained_vehicles_at_speedup": sustained,
                "cpu_count": os.cpu_count(),
                "loadavg_1min": round(os.getloadavg()[0], 2),
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()
