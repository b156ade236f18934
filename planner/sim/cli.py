"""`uavplan-sim`: run a scenario offline in closed loop (DESIGN §5).

    uavplan-sim SCENARIO.yaml [--duration S] [--objective fresh|paper|gain|rate|greedy]
                [--json PATH|-] [--trace PATH] [--plot DIR] [--seed N]
                [--vehicle-model ideal|arduplane] [--physics-dt S]

Exit status: 0 success, 2 bad input (one line on stderr naming what to fix),
1 anything else. Progress goes to stderr once a run has taken a few seconds.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn, TextIO

from planner.errors import PlannerError, ScenarioError
from planner.reward import OBJECTIVES
from planner.scenario import Scenario, load_scenario

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_BAD_INPUT = 2
PROGRESS_AFTER_S = 3.0
"""Wall-clock seconds after which progress lines appear on stderr."""


class BadInput(Exception):
    """Bad command-line input: exit 2 with this one-line message."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise BadInput(f"{message} (see {self.prog} --help)")


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0: {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="uavplan-sim", description="Run a uavplan scenario offline in closed loop.")
    p.add_argument("scenario", help="scenario YAML file (docs/scenario-format.md)")
    p.add_argument("--duration", type=_positive, help="mission seconds (default: the file's)")
    p.add_argument(
        "--objective",
        choices=OBJECTIVES,
        help=(
            "reward objective (default: the file's planner.objective, else 'fresh': information"
            " per second of flight, no target left unvisited, and patrol tours once a target"
            " would wait too long; 'rate' is the same without the staleness term and the"
            " tours, 'patrol' the tours alone, 'gain' and 'paper' the paper's eq 8 readings,"
            " 'greedy' uncoordinated)"
        ),
    )
    p.add_argument("--json", metavar="PATH|-", help="write the summary JSON here ('-' = stdout)")
    p.add_argument("--trace", metavar="PATH", help="write the JSON Lines trace here")
    p.add_argument("--plot", metavar="DIR", help="write figures (paths, information) here")
    p.add_argument("--seed", type=int, default=0, help="seed (the loop is deterministic)")
    p.add_argument(
        "--vehicle-model",
        choices=("ideal", "arduplane"),
        default="ideal",
        help="vehicle physics: the paper's Dubins vehicle or an ArduPlane-like one",
    )
    p.add_argument(
        "--physics-dt", type=_positive, default=0.1, help="physics step, s (<= 0.1, default 0.1)"
    )
    return p


def planner_config(scenario: Scenario, objective: str | None) -> Any:
    """PlannerConfig from the file's overrides and --objective; bad keys are bad input."""
    overrides = dict(scenario.planner)
    if objective is not None:
        overrides["objective"] = objective
    planner_mod = importlib.import_module("planner.planner")
    try:
        return planner_mod.PlannerConfig.from_overrides(overrides)
    except PlannerError as exc:
        raise ScenarioError(scenario.path, "planner", "", str(exc)) from None


def _progress_printer(stream: TextIO, clock: Callable[[], float]) -> Callable[[float, float], None]:
    start = clock()
    last = [start]

    def show(t_s: float, duration_s: float) -> None:
        now = clock()
        if now - start >= PROGRESS_AFTER_S and (now - last[0] >= 2.0 or t_s >= duration_s):
            last[0] = now
            pct = 100.0 * t_s / duration_s if duration_s else 100.0
            stream.write(f"uavplan-sim: t = {t_s:.0f} / {duration_s:.0f} s ({pct:.0f}%)\n")
            stream.flush()

    return show


def _human_summary(s: dict[str, Any]) -> str:
    plan = s["plan_time_ms"]
    return (
        f"{s['scenario']} [{s['objective']}]: mean_information {s['mean_information']:.3f}, "
        f"final {s['final_information']:.3f}, fr_violation_s {s['fr_violation_s']:.1f}, "
        f"min_fr_clearance_m {s['min_fr_clearance_m']}, coverage {s['coverage']}, "
        f"worst_idle_s {s['worst_idle_s']}, jain {s['jain']}, replans {s['replans']}, "
        f"plan_time_ms median {plan['median']} p95 {plan['p95']} max {plan['max']}"
    )


def run_cli(args: argparse.Namespace, stdout: TextIO, stderr: TextIO) -> int:
    from planner.sim import simulator as sim

    scenario = load_scenario(args.scenario)
    config = planner_config(scenario, args.objective)
    trace_file = None
    if args.trace:
        try:
            trace_file = Path(args.trace).open("w", encoding="utf-8")  # noqa: SIM115
        except OSError as exc:
            raise BadInput(f"--trace {args.trace}: cannot write: {exc.strerror}") from None
    try:
        write_row = None
        if trace_file is not None:
            f = trace_file

            def write_row(row: str) -> None:
                f.write(row + "\n")

        result = sim.run(
            scenario,
            config,
            vehicle_model=args.vehicle_model,
            physics_dt_s=args.physics_dt,
            duration_s=args.duration,
            seed=args.seed,
            progress=_progress_printer(stderr, time.monotonic),
            trace_json=write_row,
        )
    finally:
        if trace_file is not None:
            trace_file.close()
    text = json.dumps(result.summary, indent=2, allow_nan=False)
    if args.json == "-":
        stdout.write(text + "\n")
    elif args.json:
        try:
            Path(args.json).write_text(text + "\n", encoding="utf-8")
        except OSError as exc:
            raise BadInput(f"--json {args.json}: cannot write: {exc.strerror}") from None
    if args.json != "-":
        stdout.write(_human_summary(result.summary) + "\n")
    if args.plot:
        plot = importlib.import_module("planner.sim.plot")
        try:
            written = plot.write_figures(scenario, result, Path(args.plot))
        except OSError as exc:
            raise BadInput(f"--plot {args.plot}: cannot write: {exc.strerror}") from None
        for p in written:
            stderr.write(f"uavplan-sim: wrote {p}\n")
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    stdout, stderr = sys.stdout, sys.stderr
    try:
        args = build_parser().parse_args(argv)
        return run_cli(args, stdout, stderr)
    except (BadInput, ScenarioError) as exc:
        stderr.write(f"uavplan-sim: {exc}\n")
        return EXIT_BAD_INPUT
    except PlannerError as exc:
        stderr.write(f"uavplan-sim: {type(exc).__name__}: {exc}\n")
        return EXIT_FAILURE
    except KeyboardInterrupt:
        stderr.write("uavplan-sim: interrupted\n")
        return EXIT_FAILURE
    except Exception as exc:
        stderr.write(f"uavplan-sim: internal error: {type(exc).__name__}: {exc}\n")
        return EXIT_FAILURE


if __name__ == "__main__":
    sys.exit(main())
