"""`uavplan-gcs --fleet FLEET.yaml [--duration S] [--log-dir DIR] [--min-vehicles N] [--web ...]`.

Flies a mission; `--web` serves the live dashboard (link.web) from the same loop.

Exit status (DESIGN §5): 0 the mission ended (its duration reached, or stopped
cleanly by SIGINT/SIGTERM); 2 bad input, with one line on stderr naming what to
fix; 1 anything else (fewer than --min-vehicles vehicles ever came up, an
internal error). On every exit the vehicles the GCS put in GUIDED are handed
over first (`link.service`).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import logging
import signal
import sys
from collections.abc import AsyncIterator, Sequence
from pathlib import Path
from typing import NoReturn

from link.config import load_fleet
from link.errors import AutopilotMismatch, ConfigError, ConnectionStringError, LinkError
from link.web.options import add_web_args, checked_bind
from link.web.server import WebError
from planner.errors import PlannerError, ScenarioError
from planner.scenario import load_scenario

PROG = "uavplan-gcs"


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        print(f"{PROG}: error: {message} (see {PROG} --help)", file=sys.stderr)
        sys.exit(2)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog=PROG,
        description="Ground-control service: plans the fleet's mission and flies it over MAVLink.",
        epilog="Start-up: every vehicle is brought into GUIDED flight on its own; one that "
        "fails (no link, no heartbeat, a heartbeat under another system id, a start-up "
        "step) is logged with the reason and retried (1 s doubling to 30 s). The mission "
        "starts once --min-vehicles are up; a vehicle that comes up later joins it. "
        "End: at the mission's duration, on SIGINT/SIGTERM, and on any error, every "
        "vehicle the GCS put in GUIDED is handed over first (on_exit: a zone-clear "
        "loiter, or RTL). Exit status: 0 mission ended or stopped by a signal, 2 bad "
        "input, 1 fewer than --min-vehicles ever came up, or another error.",
    )
    p.add_argument(
        "--fleet",
        type=Path,
        required=True,
        metavar="FLEET.yaml",
        help="the fleet file (docs/fleet-format.md)",
    )
    p.add_argument(
        "--duration",
        type=float,
        metavar="S",
        help="end the mission at mission time S seconds (default: the scenario's duration_s)",
    )
    p.add_argument(
        "--log-dir",
        type=Path,
        default=Path("logs"),
        metavar="DIR",
        help="mission record, .tlogs, trace, summary and figures (default ./logs); "
        "an unfinished mission found there is resumed",
    )
    p.add_argument(
        "--progress",
        type=float,
        default=60.0,
        metavar="S",
        help="mission seconds between progress lines (default 60)",
    )
    p.add_argument(
        "--min-vehicles",
        type=int,
        default=1,
        metavar="N",
        help="vehicles in GUIDED flight before the mission clock starts (default 1); "
        "if fewer are ever up (the mission's duration passes, or SIGINT), exit 1",
    )
    p.add_argument("--no-figures", action="store_true", help="do not draw figures at the end")
    add_web_args(p)
    p.add_argument("-v", "--verbose", action="count", default=0)
    return p


def _bad(reason: str) -> int:
    print(f"{PROG}: error: {reason}", file=sys.stderr)
    return 2


async def _fly(args: argparse.Namespace) -> int:
    from link.service import GcsOptions, GcsService  # heavy imports after argument checks

    fleet = load_fleet(args.fleet)
    scenario = load_scenario(fleet.mission)
    if args.duration is not None and args.duration <= 0:
        return _bad(f"--duration must be positive, got {args.duration:g}")
    n = len(fleet.vehicles)
    if not 1 <= args.min_vehicles <= n:
        return _bad(
            f"--min-vehicles must be between 1 and the fleet's {n} vehicles "
            f"({args.fleet}), got {args.min_vehicles}"
        )
    options = GcsOptions(
        log_dir=args.log_dir,
        duration_s=args.duration,
        progress_every_s=args.progress,
        figures=not args.no_figures,
        min_vehicles=args.min_vehicles,
    )
    bind = checked_bind(args)
    async with stop_on_signals() as stop, contextlib.AsyncExitStack() as stack:
        observer = None
        if bind is not None:
            from link.web.live import live_dashboard

            observer = await stack.enter_async_context(
                live_dashboard(bind, fleet, scenario, args.web_token, sys.stdout)
            )
        async with GcsService(
            fleet, scenario, options, fleet_path=args.fleet, out=sys.stdout, observer=observer
        ) as gcs:
            await gcs.run(stop)
    return 0


@contextlib.asynccontextmanager
async def stop_on_signals() -> AsyncIterator[asyncio.Event]:
    """An event set by SIGINT or SIGTERM while inside (the service's clean stop)."""
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    try:
        yield stop
    finally:
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.remove_signal_handler(sig)


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=logging.WARNING - 10 * min(args.verbose, 2),
        format=f"{PROG}: %(levelname)s %(name)s: %(message)s",
    )
    if args.verbose == 0:
        # Command retries to a vehicle that is lost are expected; the loss itself is reported.
        logging.getLogger("link.commands").setLevel(logging.ERROR)
        # The link layer judges silence on host time; the service judges it on the mission
        # clock (immune to host stalls) and reports losses itself.
        logging.getLogger("link.vehicle").setLevel(logging.ERROR)
    try:
        return asyncio.run(_fly(args))
    except KeyboardInterrupt:
        return 130
    except Exception as exc:  # translated at the boundary: one line, never a traceback
        err = _leaf(exc)
        if isinstance(
            err, (ConfigError, ConnectionStringError, ScenarioError, WebError, AutopilotMismatch)
        ):
            return _bad(str(err))
        if isinstance(err, PlannerError):
            return _bad(f"{args.fleet}: planner settings: {err}")
        if isinstance(err, (LinkError, OSError, TimeoutError)):
            print(f"{PROG}: {err or type(err).__name__}", file=sys.stderr)
            return 1
        raise


def _leaf(exc: BaseException) -> BaseException:
    """The first non-group exception inside (nested) exception groups from TaskGroups."""
    while isinstance(exc, BaseExceptionGroup) and exc.exceptions:
        exc = exc.exceptions[0]
    return exc


if __name__ == "__main__":
    sys.exit(main())
