#!/usr/bin/env python3
"""Write (or check) the generated `--help` sections of docs/cli.md from the real parsers.

    scripts/cli_doc.py            rewrite docs/cli.md's generated blocks in place
    scripts/cli_doc.py --check    exit 1 (naming the command) if any block is stale

Each command's section holds a block between `<!-- cli: COMMAND -->` and
`<!-- /cli -->`: the parser's own `format_help()` at 100 columns, so the page and
the programs cannot drift apart (tests/unit/test_docs_cli.py runs the check). The
prose around the blocks is written by hand.
"""

from __future__ import annotations

import argparse
import importlib
import os
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "cli.md"
COLUMNS = "100"

PARSERS: dict[str, str] = {
    "uavplan-sim": "planner.sim.cli",
    "uavplan-bench": "planner.sim.bench",
    "uavplan-scenarios": "planner.sim.scenarios_cli",
    "uavplan-sweep": "planner.sim.sweep",
    "uavplan-sweep report": "planner.sim.sweep_report",
    "uavplan-mock": "sitl_mock.cli",
    "uavplan-gcs": "link.cli",
    "uavplan-replay": "link.web.replay_cli",
}
"""Command (as typed) -> the module whose `build_parser()` parses it."""

BLOCK = re.compile(r"(<!-- cli: (?P<cmd>[^>]+?) -->\n)(?P<body>.*?)(<!-- /cli -->)", re.S)


def parser_for(command: str) -> argparse.ArgumentParser:
    parser: argparse.ArgumentParser = importlib.import_module(PARSERS[command]).build_parser()
    return parser


def subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    """A parser's subcommands (name -> parser), in the order they were added."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def help_text(command: str) -> str:
    """The command's --help (and each subcommand's) as the programs print it."""
    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = COLUMNS
    try:
        parser = parser_for(command)
        parts = [parser.format_help()]
        parts += [sub.format_help() for sub in subparsers(parser).values()]
    finally:
        if old is None:
            del os.environ["COLUMNS"]
        else:
            os.environ["COLUMNS"] = old
    return "\n".join(p.rstrip() + "\n" for p in parts)


def render(command: str) -> str:
    return f"```text\n{help_text(command)}```\n"


def regenerate(text: str) -> tuple[str, list[str]]:
    """(the page with every block regenerated, the commands whose blocks changed)."""
    stale: list[str] = []

    def sub(m: re.Match[str]) -> str:
        cmd = m.group("cmd")
        if cmd not in PARSERS:
            raise SystemExit(f"cli_doc: docs/cli.md names an unknown command {cmd!r}")
        body = render(cmd)
        if body != m.group("body"):
            stale.append(cmd)
        return m.group(1) + body + m.group(4)

    return BLOCK.sub(sub, text), stale


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="Regenerate docs/cli.md's --help blocks.")
    p.add_argument("--check", action="store_true", help="only check; exit 1 when stale")
    args = p.parse_args(argv)
    text = DOC.read_text(encoding="utf-8")
    new, stale = regenerate(text)
    missing = [c for c in PARSERS if f"<!-- cli: {c} -->" not in text]
    if args.check:
        for c in stale:
            print(f"cli_doc: docs/cli.md: the block of {c} is stale (run scripts/cli_doc.py)")
        for c in missing:
            print(f"cli_doc: docs/cli.md: no block for {c}")
        return 1 if stale or missing else 0
    DOC.write_text(new, encoding="utf-8")
    for c in missing:
        print(f"cli_doc: docs/cli.md: no block for {c}; add '<!-- cli: {c} -->' + '<!-- /cli -->'")
    return 1 if missing else 0


if __name__ == "__main__":
    sys.exit(main())
