"""The `--web [HOST:]PORT` and `--web-token T` options shared by uavplan-gcs and uavplan-replay."""

from __future__ import annotations

import argparse
import contextlib
from collections.abc import AsyncIterator
from typing import Any, TextIO

from link.web.server import DashboardServer, check_bind, parse_bind


def add_web_args(p: argparse.ArgumentParser, *, default: str | None = None) -> None:
    p.add_argument(
        "--web",
        metavar="[HOST:]PORT",
        default=default,
        help="serve the live dashboard on http://HOST:PORT/ (HOST defaults to 127.0.0.1; "
        "a non-loopback HOST needs --web-token)" + (f" (default {default})" if default else ""),
    )
    p.add_argument(
        "--web-token",
        metavar="T",
        help="require ?token=T on every dashboard request (HTTP 401 without it)",
    )


def checked_bind(args: argparse.Namespace) -> tuple[str, int] | None:
    """(host, port) from --web, checked before anything starts; None without --web.

    Raises `link.web.server.WebError` (exit status 2) for a bad address or a
    non-loopback address without a token.
    """
    if args.web is None:
        return None
    host, port = parse_bind(args.web)
    check_bind(host, args.web_token)
    return host, port


@contextlib.asynccontextmanager
async def serving(
    bind: tuple[str, int], out: TextIO | None, prog: str, **kw: Any
) -> AsyncIterator[DashboardServer]:
    """A DashboardServer on `bind`; its URL is printed first thing."""
    async with DashboardServer(host=bind[0], port=bind[1], **kw) as server:
        if out is not None:
            print(f"{prog}: dashboard on {server.url}", file=out, flush=True)
        yield server
