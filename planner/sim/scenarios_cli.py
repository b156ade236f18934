"""`uavplan-scenarios`: generate seeded scenario files and check scenario files (DESIGN §5).

    uavplan-scenarios generate --family NAME --count N --seed S --out DIR [--duration S]
    uavplan-scenarios check FILE...

`generate` writes missions S, S+1, ..., S+N-1 of the family as
DIR/FAMILY-SEED.yaml (`planner.sim.scenarios_gen`); the same arguments always
write the same bytes. `check` loads each file as `uavplan-sim` does and tests
the generator's feasibility rules (UAVs start with room to turn, every target
has a loiter circle clear of the zones): one line per file, "ok FILE" on
stdout or the problem on stderr.

Exit status: 0 success, 2 bad input or a file that fails `check` (one line
each naming what to fix), 1 anything else.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TextIO

from planner.errors import PlannerError, ScenarioError
from planner.scenario import load_scenario
from planner.sim.cli import EXIT_BAD_INPUT, EXIT_FAILURE, EXIT_OK, BadInput, _Parser
from planner.sim.scenarios_gen import (
    DEFAULT_DURATION_S,
    FAMILIES,
    GenerationError,
    feasibility_problems,
    generate_mission,
    mission_file_name,
)

PROG = "uavplan-scenarios"


def _int_at_least(low: int):  # type: ignore[no-untyped-def]
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be >= {low}: {text!r}")
        return value

    return parse


def _family(text: str) -> str:
    if text not in FAMILIES:
        raise argparse.ArgumentTypeError(
            f"unknown family {text!r}: use one of {', '.join(FAMILIES)}"
        )
    return text


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog=PROG,
        description=(
            "Generate seeded, feasible scenario files (docs/scenario-format.md), or check files."
        ),
        epilog=f"Families: {', '.join(FAMILIES)}. Example: {PROG} generate --family dynamic "
        "--count 20 --seed 0 --out missions/ && uavplan-sim missions/dynamic-000003.yaml",
    )
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    g = sub.add_parser("generate", help="write N missions of a family, seeds S..S+N-1")
    g.add_argument("--family", required=True, type=_family, help=" | ".join(FAMILIES))
    g.add_argument("--count", required=True, type=_int_at_least(1), help="number of missions")
    g.add_argument("--seed", required=True, type=_int_at_least(0), help="first mission's seed")
    g.add_argument("--out", required=True, metavar="DIR", help="directory (created if missing)")
    g.add_argument(
        "--duration",
        type=float,
        default=DEFAULT_DURATION_S,
        help=f"each file's duration_s (default {DEFAULT_DURATION_S:.0f})",
    )
    c = sub.add_parser("check", help="validate scenario files and their feasibility")
    c.add_argument("files", nargs="+", metavar="FILE")
    return p


def _generate(args: argparse.Namespace, stdout: TextIO, stderr: TextIO) -> int:
    if not args.duration > 0:
        raise BadInput(f"--duration must be > 0 (got {args.duration})")
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise BadInput(f"--out {args.out}: cannot create: {exc.strerror}") from None
    start = last = time.monotonic()
    for i in range(args.count):
        seed = args.seed + i
        text = generate_mission(args.family, seed, args.duration)
        path = out / mission_file_name(args.family, seed)
        try:
            path.write_text(text, encoding="utf-8")
        except OSError as exc:
            raise BadInput(f"--out {args.out}: cannot write {path.name}: {exc.strerror}") from None
        now = time.monotonic()
        if now - last >= 2.0 and now - start >= 2.0:
            last = now
            stderr.write(f"{PROG}: {i + 1} / {args.count} written\n")
            stderr.flush()
    stdout.write(f"{PROG}: wrote {args.count} {args.family} missions to {out}\n")
    return EXIT_OK


def _check(args: argparse.Namespace, stdout: TextIO, stderr: TextIO) -> int:
    bad = 0
    for name in args.files:
        try:
            scenario = load_scenario(name)
        except ScenarioError as exc:
            stderr.write(f"{exc}\n")
            bad += 1
            continue
        problems = feasibility_problems(scenario)
        if problems:
            p = problems[0]
            more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
            stderr.write(f"{name}: {p.entry}: infeasible: {p.reason}{more}\n")
            bad += 1
        else:
            stdout.write(f"ok {name}\n")
    return EXIT_BAD_INPUT if bad else EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    stdout, stderr = sys.stdout, sys.stderr
    try:
        args = build_parser().parse_args(argv)
        if args.command == "generate":
            return _generate(args, stdout, stderr)
        return _check(args, stdout, stderr)
    except (BadInput, GenerationError, ScenarioError) as exc:
        stderr.write(f"{PROG}: {exc}\n")
        return EXIT_BAD_INPUT
    except PlannerError as exc:
        stderr.write(f"{PROG}: {type(exc).__name__}: {exc}\n")
        return EXIT_FAILURE
    except KeyboardInterrupt:
        stderr.write(f"{PROG}: interrupted\n")
        return EXIT_FAILURE


if __name__ == "__main__":
    sys.exit(main())
