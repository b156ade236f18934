"""`uavplan-sweep`: Monte Carlo runs of the offline closed loop as Dask tasks (DESIGN §5).

    uavplan-sweep SWEEP.yaml --out RESULTS.parquet [--scheduler tcp://HOST:8786]
                  [--workers N] [--batch N]
    uavplan-sweep report RESULTS.parquet [--plot DIR]

The sweep file (YAML) names the missions and the grid over them::

    name: demo                       # optional
    families: [surveillance, dynamic]    # generated missions (planner.sim.scenarios_gen) ...
    seeds: 10                        # ... seeds 0-9 of each family (or a list: [3, 7])
    scenarios: [missions/*.yaml]     # and/or scenario files (globs, relative to this file)
    objectives: [paper, rate]        # every run is mission x objective x vehicle model
    vehicle_models: [ideal]          # default [ideal]; also arduplane
    duration_s: 600                  # default: each file's duration_s
    physics_dt_s: 0.1                # default 0.1

Each run is one task (`planner.sim.sweep_task.run_mission`, a pure function of
the scenario text and the run's parameters). Without `--scheduler` the tasks
run on a `distributed.LocalCluster` of one single-threaded worker process per
core (the planner's numba kernels hold the GIL, so threads would not help);
with it they run on that existing cluster and nothing else changes. Rows go to
the Parquet file in batches, each write atomic (a temporary file renamed over
the old one), so an interrupted sweep (Ctrl-C, a killed client) leaves a
file that a re-run of the same command resumes: runs already in it are kept
and never run again. A mission that raises is a row with its error; a task
the cluster itself lost (workers dying repeatedly) prints its reason and is
left for the next resume.

This module is the offline harness's edge, like planner.sim.cli: the planner core
never imports it.

Exit status: 0 every run has a row, 2 bad input (one line naming what to fix),
1 anything else (runs left to resume, an interrupt).
"""

from __future__ import annotations

import argparse
import asyncio
import glob
import logging
import os
import signal
import sys
import time
import warnings
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Annotated, Any, Literal, TextIO

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from planner.errors import PlannerError, ScenarioError
from planner.scenario import parse_scenario
from planner.sim.cli import EXIT_BAD_INPUT, EXIT_FAILURE, EXIT_OK, BadInput, _Parser
from planner.sim.scenarios_gen import FAMILIES, GenerationError, generate_mission
from planner.sim.sweep_task import RunSpec, estimated_cost, run_mission

PROG = "uavplan-sweep"
CONNECT_TIMEOUT_S = 10.0
FLUSH_AFTER_S = 30.0
"""A batch of rows is written at least this often (wall seconds) while runs finish."""


class _SweepModel(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str = ""
    families: list[str] = Field(default_factory=list)
    seeds: Annotated[int, Field(ge=1, strict=True)] | list[Annotated[int, Field(ge=0)]] = 10
    scenarios: list[str] = Field(default_factory=list)
    objectives: Annotated[list[str], Field(min_length=1)]
    vehicle_models: Annotated[list[Literal["ideal", "arduplane"]], Field(min_length=1)] = ["ideal"]
    duration_s: Annotated[float, Field(gt=0, allow_inf_nan=False)] | None = None
    physics_dt_s: Annotated[float, Field(gt=0, le=0.1, allow_inf_nan=False)] = 0.1


def _sweep_error(path: str, exc: ValidationError) -> BadInput:
    errors = exc.errors()
    # A misspelt key also leaves its right spelling missing: name the misspelling.
    err = next((e for e in errors if e["type"] == "extra_forbidden"), errors[0])
    where = ".".join(str(p) for p in err["loc"]) or "(top level)"
    if err["type"] == "extra_forbidden":
        return BadInput(f"{path}: {where}: unknown key")
    if err["type"] == "missing":
        return BadInput(f"{path}: {where}: required key missing")
    return BadInput(f"{path}: {where}: {err['msg']} (got {err.get('input')!r})")


def _check_objectives(path: str, objectives: Iterable[str]) -> None:
    from planner.planner import PlannerConfig

    for name in objectives:
        try:
            PlannerConfig.from_overrides({"objective": name})
        except PlannerError as exc:
            raise BadInput(f"{path}: objectives: {exc}") from None


def load_sweep(path: str) -> list[RunSpec]:
    """Read a sweep file and expand it into its runs (in a fixed order). Raises BadInput."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise BadInput(f"{path}: cannot read: {reason}") from None
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}: " if mark is not None else ""
        raise BadInput(
            f"{path}: {where}YAML syntax error: {getattr(exc, 'problem', exc)}"
        ) from None
    if not isinstance(raw, dict):
        raise BadInput(f"{path}: the file must be a YAML mapping of sweep keys (see {PROG} --help)")
    try:
        m = _SweepModel.model_validate(raw)
    except ValidationError as exc:
        raise _sweep_error(path, exc) from None
    for fam in m.families:
        if fam not in FAMILIES:
            raise BadInput(f"{path}: families: unknown family {fam!r}: use {', '.join(FAMILIES)}")
    if not m.families and not m.scenarios:
        raise BadInput(f"{path}: give families (with seeds) or scenarios (file globs), or both")
    _check_objectives(path, m.objectives)
    missions: list[tuple[str, str, int | None, str]] = []  # (text, family, seed, file)
    seeds = list(range(m.seeds)) if isinstance(m.seeds, int) else list(m.seeds)
    for fam in m.families:
        for s in seeds:
            try:
                missions.append((generate_mission(fam, s), fam, s, ""))
            except GenerationError as exc:
                raise BadInput(f"{path}: families: {exc}") from None
    base = Path(path).parent
    for pattern in m.scenarios:
        full = pattern if os.path.isabs(pattern) else str(base / pattern)
        found = sorted(glob.glob(full, recursive=True))
        if not found:
            raise BadInput(f"{path}: scenarios: {pattern!r} matches no file")
        for f in found:
            try:
                body = Path(f).read_text(encoding="utf-8")
            except (OSError, UnicodeDecodeError) as exc:
                raise BadInput(f"{path}: scenarios: {f}: cannot read: {exc}") from None
            missions.append((body, "", None, f))
    specs: list[RunSpec] = []
    for body, fam, mseed, f in missions:
        try:
            scenario = parse_scenario(body, f or f"{fam}-{mseed}")
        except ScenarioError as exc:
            raise BadInput(str(exc)) from None
        duration = m.duration_s if m.duration_s is not None else scenario.duration_s
        for objective in m.objectives:
            for model in m.vehicle_models:
                specs.append(
                    RunSpec(
                        scenario_text=body,
                        objective=objective,
                        vehicle_model=model,
                        duration_s=float(duration),
                        physics_dt_s=m.physics_dt_s,
                        family=fam,
                        mission_seed=mseed,
                        scenario_file=f,
                    )
                )
    unique = {sp.run_id: sp for sp in specs}
    return list(unique.values())


class ResultsFile:
    """The Parquet results: rows kept in memory, rewritten atomically on every flush."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.rows: list[dict[str, Any]] = []
        self.pending = 0
        if path.exists():
            import pyarrow.parquet as pq

            try:
                self.rows = pq.read_table(path).to_pylist()
            except Exception as exc:
                raise BadInput(
                    f"--out {path}: not a readable Parquet file ({type(exc).__name__}); "
                    "move it away or pick another --out"
                ) from None
            if self.rows and "run_id" not in self.rows[0]:
                raise BadInput(f"--out {path}: not a uavplan-sweep results file (no run_id)")
        self.done = {r["run_id"] for r in self.rows}

    def add(self, row: dict[str, Any]) -> bool:
        """Keep a finished run's row; False (and nothing kept) if that run already has one."""
        if row["run_id"] in self.done:
            return False
        self.done.add(row["run_id"])
        self.rows.append(row)
        self.pending += 1
        return True

    def flush(self) -> None:
        if not self.pending and self.path.exists():
            return
        import pyarrow as pa
        import pyarrow.parquet as pq

        keys: dict[str, None] = {}
        for r in self.rows:
            keys.update(dict.fromkeys(r))
        table = pa.Table.from_pylist([{k: r.get(k) for k in keys} for r in self.rows])
        tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.tmp")
        pq.write_table(table, tmp)
        os.replace(tmp, self.path)
        self.pending = 0


def _connect(scheduler: str | None, workers: int, timeout_s: float) -> Any:
    import dask
    from distributed import Client, LocalCluster

    if scheduler is None:
        # Workers sample their tasks' stacks every 10 ms for the dashboard's profile, which
        # nobody sees here; it costs the CPU-bound missions time. Spawned workers take this
        # process's dask config.
        dask.config.set({"distributed.worker.profile.enabled": False})
        with warnings.catch_warnings():
            # Without a dashboard the scheduler still serves its small HTTP API, on 8787 or
            # another free port if that is taken (a warning the user can do nothing about).
            warnings.filterwarnings("ignore", message="Port .* is already in use")
            cluster = LocalCluster(
                n_workers=workers,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                silence_logs=logging.ERROR,
            )
        return Client(cluster)
    try:
        return Client(scheduler, timeout=f"{timeout_s}s")
    except (OSError, TimeoutError, ValueError) as exc:
        reason = " ".join(str(exc).split())[:160]
        raise BadInput(
            f"--scheduler {scheduler}: cannot connect ({reason}); start `dask scheduler` "
            "there, check the address, or drop --scheduler to run locally"
        ) from None


def _default_workers() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def run_sweep(
    specs: Sequence[RunSpec], results: ResultsFile, client: Any, stderr: TextIO, batch: int
) -> int:
    """Submit the runs not yet in `results`, keep each finished row; the number still missing."""
    from distributed import as_completed
    from tqdm import tqdm

    todo = [sp for sp in specs if sp.run_id not in results.done]
    kept = len(specs) - len(todo)
    if kept:
        stderr.write(f"{PROG}: resuming: {kept} of {len(specs)} runs already in {results.path}\n")
    results.flush()
    futures = [
        client.submit(
            run_mission,
            sp,
            key=f"uavplan-run-{sp.run_id}",
            pure=False,
            priority=int(estimated_cost(sp)),  # the longest first (sweep_task.estimated_cost)
        )
        for sp in todo
    ]
    missing = len(todo)
    last = time.monotonic()
    tty = bool(getattr(stderr, "isatty", lambda: False)())
    bar = tqdm(
        total=len(todo),
        file=stderr if tty else _Lines(stderr),
        unit="run",
        desc=PROG,
        mininterval=1.0 if tty else 10.0,
        ascii=True,
        bar_format="{desc}: {n}/{total} runs {bar:20} {rate_noinv_fmt}, ETA {remaining}",
    )
    try:
        for fut in as_completed(futures):
            try:
                # result(), not status: a task can finish and then lose its result (held by
                # a worker the scheduler dropped), its future back to "lost" while Dask runs
                # it again; result() waits for that, and raises only if Dask gives up.
                row = fut.result()
            except (Exception, asyncio.CancelledError) as exc:
                name = fut.key.removeprefix("uavplan-run-")
                bar.write(
                    f"{PROG}: lost: run {name}: {type(exc).__name__}: {exc} (left for a resume)",
                    file=stderr,
                )
            else:
                if results.add(row):
                    missing -= 1
                    if row.get("status") == "error":
                        bar.write(f"{PROG}: failed: {_run_name(row)}: {row['error']}", file=stderr)
            fut.release()
            bar.update(1)
            if results.pending >= batch or time.monotonic() - last >= FLUSH_AFTER_S:
                results.flush()
                last = time.monotonic()
    finally:
        bar.close()
        results.flush()
        for fut in futures:
            fut.cancel()
    return missing


class _Lines:
    """A stream for tqdm off a terminal: each redraw becomes its own line (logs, pipes)."""

    def __init__(self, stream: TextIO) -> None:
        self.stream = stream

    def write(self, text: str) -> None:
        text = text.replace("\r", "").strip("\n")
        if text.strip():
            self.stream.write(text + "\n")

    def flush(self) -> None:
        self.stream.flush()


def _run_name(row: dict[str, Any]) -> str:
    return f"{row.get('scenario')} [{row.get('objective')}, {row.get('vehicle_model')}]"


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1: {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog=PROG,
        description="Run missions x objectives x vehicle models as Dask tasks into a Parquet file.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=(
            "sweep file (YAML):\n"
            "  families: [surveillance, dynamic]   # generated missions, and/or\n"
            "  scenarios: ['missions/*.yaml']      # scenario files (globs)\n"
            "  seeds: 10                           # seeds 0-9 of each family (or a list)\n"
            "  objectives: [paper, rate]\n"
            "  vehicle_models: [ideal]             # or arduplane\n"
            "  duration_s: 600                     # default: each file's\n\n"
            f"Re-running with the same --out resumes. Then: {PROG} report RESULTS.parquet "
            "[--plot DIR].\nOn a cluster: `dask scheduler` on one host, `dask worker "
            "tcp://HOST:8786 --nthreads 1`\non every host, then --scheduler tcp://HOST:8786."
        ),
    )
    p.add_argument("sweep", metavar="SWEEP.yaml", help="the sweep file")
    p.add_argument("--out", required=True, metavar="RESULTS.parquet", help="results (resumed)")
    p.add_argument(
        "--scheduler",
        metavar="tcp://HOST:8786",
        help="an existing Dask scheduler (default: a LocalCluster on this machine)",
    )
    p.add_argument(
        "--workers",
        type=_positive_int,
        default=None,
        help="LocalCluster worker processes (default: one per core)",
    )
    p.add_argument(
        "--batch", type=_positive_int, default=20, help="write the file every N rows (default 20)"
    )
    p.add_argument(
        "--connect-timeout",
        type=float,
        default=CONNECT_TIMEOUT_S,
        help=f"seconds to reach --scheduler (default {CONNECT_TIMEOUT_S:.0f})",
    )
    return p


def _interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


def run_cli(args: argparse.Namespace, stdout: TextIO, stderr: TextIO) -> int:
    if args.scheduler is not None and args.workers is not None:
        raise BadInput("--workers sizes the LocalCluster: drop it with --scheduler")
    specs = load_sweep(args.sweep)
    out = Path(args.out)
    if not out.parent.is_dir():
        raise BadInput(f"--out {args.out}: directory {out.parent} does not exist")
    results = ResultsFile(out)
    for name in ("distributed", "distributed.client", "distributed.worker", "tornado"):
        logging.getLogger(name).setLevel(logging.ERROR)
    start = time.monotonic()
    client = _connect(args.scheduler, args.workers or _default_workers(), args.connect_timeout)
    missing = 0
    try:
        missing = run_sweep(specs, results, client, stderr, args.batch)
    except KeyboardInterrupt:
        stderr.write(
            f"{PROG}: interrupted: {len(results.rows)} of {len(specs)} runs in {out}; "
            "run the same command again to resume\n"
        )
        return EXIT_FAILURE
    finally:
        # Shutting down mid-task makes distributed log its broken connections (and asyncio
        # its unretrieved errors): noise once our own line has said what happened.
        for name in ("distributed", "asyncio", "tornado"):
            logging.getLogger(name).setLevel(logging.CRITICAL)
        cluster = getattr(client, "cluster", None) if args.scheduler is None else None
        client.close()
        if cluster is not None:
            cluster.close()
    errors = sum(1 for r in results.rows if r.get("status") == "error")
    wall = time.monotonic() - start
    stdout.write(
        f"{PROG}: {len(results.rows)} rows in {out} ({errors} with errors) in {wall:.0f} s; "
        f"next: {PROG} report {out}\n"
    )
    if missing:
        stderr.write(f"{PROG}: {missing} runs lost by the cluster; run again to resume\n")
        return EXIT_FAILURE
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    stdout, stderr = sys.stdout, sys.stderr
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["report"]:
        from planner.sim import sweep_report

        return sweep_report.main(argv[1:])
    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        args = build_parser().parse_args(argv)
        return run_cli(args, stdout, stderr)
    except (BadInput, ScenarioError) as exc:
        stderr.write(f"{PROG}: {exc}\n")
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        stderr.write(f"{PROG}: interrupted\n")
        return EXIT_FAILURE
    finally:
        signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
