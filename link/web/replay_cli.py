"""`uavplan-replay LOGDIR|TRACE.jsonl [--web [HOST:]PORT]`: replay a mission in the browser.

Serves the live dashboard's page driven from a mission record (a uavplan-gcs
--log-dir) or a DESIGN §5 trace, with play/pause, speed and a time slider, until
Ctrl-C. Exit status: 0 after Ctrl-C/SIGTERM, 2 bad input (one line naming what to
fix), 1 anything else.
"""

from __future__ import annotations

import argparse
import asyncio
import signal
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn

from link.web.options import add_web_args, checked_bind, serving
from link.web.server import WebError
from planner.errors import ScenarioError

PROG = "uavplan-replay"
DEFAULT_WEB = "127.0.0.1:8765"


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        print(f"{PROG}: error: {message} (see {PROG} --help)", file=sys.stderr)
        sys.exit(2)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog=PROG,
        description="Replay a mission in the browser: the uavplan-gcs dashboard driven from "
        "a mission record (LOGDIR with mission.sqlite) or a trace (uavplan-sim/uavplan-mock "
        "--trace), with play/pause, speed and a time slider. Open the printed URL.",
        epilog="examples: uavplan-replay out/demo   |   "
        "uavplan-replay run.jsonl --scenario configs/scenarios/scenario-1.yaml --web 8080",
    )
    p.add_argument("source", type=Path, metavar="LOGDIR|TRACE.jsonl")
    add_web_args(p, default=DEFAULT_WEB)
    p.add_argument(
        "--scenario",
        type=Path,
        metavar="SCENARIO.yaml",
        help="region, zones and targets (default: the record's own scenario; a trace "
        "without it is drawn with no zones, on the area its rows span)",
    )
    p.add_argument("--mission", type=int, metavar="ID", help="which mission of the record")
    p.add_argument(
        "--speed", type=float, default=10.0, metavar="X", help="mission s per real s (10)"
    )
    p.add_argument("--start", type=float, metavar="S", help="start at mission time S")
    p.add_argument("--paused", action="store_true", help="start paused")
    return p


async def _serve(args: argparse.Namespace) -> int:
    from link.web.model import DashboardModel
    from link.web.replay import Player, load

    bind = checked_bind(args)
    assert bind is not None
    if not 0 < args.speed <= 1000:
        raise WebError(f"--speed {args.speed:g}: want a value in (0, 1000]")
    rec = load(args.source, args.scenario, args.mission)
    model = DashboardModel(rec.layout)
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    async with Player(rec, model, speed=args.speed, playing=not args.paused) as player:
        if args.start is not None:
            player.seek(args.start)
        async with serving(
            bind, sys.stdout, PROG, model=model, token=args.web_token,
            controls=player.control, extra=player.status,
        ):  # fmt: skip
            print(
                f"{PROG}: {rec.layout.name}, t={rec.t0:.0f}..{rec.t1:.0f} s, "
                f"{len(rec.frames)} frames; Ctrl-C to stop",
                flush=True,
            )
            await stop.wait()
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return asyncio.run(_serve(args))
    except KeyboardInterrupt:
        return 130
    except (WebError, ScenarioError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
