#!/usr/bin/env python3
"""Are scenario 1-9 summaries (and traces) bit-identical between a git revision and this tree?

    scripts/check_identical.py [--before REV] [--duration S] [--objectives LIST]
                               [--write-golden DIR] [--worktree DIR]

Runs `uavplan-sim` on every configs/scenarios/scenario-*.yaml of this tree, once per
objective (the frozen ones and the file's default), from two trees: REV checked out
into a temporary `git worktree` (or `--worktree DIR`, kept for the next run), and this
working tree. Both run with this venv's Python, one process per tree; each tree is put
first on PYTHONPATH and its own `uavplan-sim` entry point (read from that tree's
pyproject.toml) is called for every run, so a revision from before a module move runs
as it was. The summary is compared without its
host-timing key (`plan_time_ms`, wall-clock), and the trace byte for byte. Prints
one line per run with both hashes; exit 0 when every pair is identical, 1 when not,
2 on bad input.

`--write-golden DIR` also writes this tree's summaries (timing key removed) as
DIR/<scenario>__<objective>.json, the golden files of
tests/scenarios/test_frozen_summaries.py.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FROZEN = ("paper", "rate", "gain", "greedy")
DEFAULT = "default"
HOST_TIMING_KEYS = ("plan_time_ms",)


def scenario_files(root: Path) -> list[Path]:
    def key(p: Path) -> tuple[int, str]:
        return (int(p.stem.split("-")[1]), p.stem)

    return sorted((root / "configs" / "scenarios").glob("scenario-*.yaml"), key=key)


def sim_entry(tree: Path) -> tuple[str, str]:
    """(module, function) of the tree's uavplan-sim console script."""
    meta = tomllib.loads((tree / "pyproject.toml").read_text(encoding="utf-8"))
    module, func = meta["project"]["scripts"]["uavplan-sim"].split(":")
    return module, func


def _head(tree: Path) -> str:
    out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=tree, capture_output=True, text=True)
    return out.stdout.strip()


def deterministic(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if k not in HOST_TIMING_KEYS}


def digest(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()[:16]


CHILD = """
import io, json, sys
from pathlib import Path
from {module} import {func} as main
out = sys.stdout
cases, duration, work = json.loads(sys.argv[1]), sys.argv[2], Path(sys.argv[3])
for scenario, objective in cases:
    out_json, out_trace = work / "summary.json", work / "trace.jsonl"
    argv = [scenario, "--json", str(out_json), "--trace", str(out_trace)]
    if objective != "default":
        argv += ["--objective", objective]
    if duration:
        argv += ["--duration", duration]
    sys.stdout = io.StringIO()  # the one-line human summary
    code = main(argv)
    sys.stdout = out
    if code != 0:
        sys.exit(f"{{scenario}} {{objective}}: exit {{code}}")
    row = {{"summary": json.loads(out_json.read_text()), "trace": out_trace.read_bytes().hex()}}
    print(json.dumps(row), file=out, flush=True)
"""


def run_tree(tree: Path, cases: list[tuple[str, str]], duration: float | None, work: Path):
    """Yield (deterministic summary, trace bytes) of each case, flown by `tree`'s uavplan-sim.

    One process per tree, so the ETA kernels compile (or load from their cache) once.
    """
    module, func = sim_entry(tree)
    env = dict(os.environ, PYTHONPATH=str(tree))
    args = [json.dumps(cases), "" if duration is None else str(duration), str(work)]
    with subprocess.Popen(
        [sys.executable, "-c", CHILD.format(module=module, func=func), *args],
        cwd=tree,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    ) as proc:
        assert proc.stdout is not None
        for line in proc.stdout:
            row = json.loads(line)
            yield deterministic(row["summary"]), bytes.fromhex(row["trace"])
    if proc.returncode != 0:
        raise RuntimeError(f"{tree}: uavplan-sim failed (exit {proc.returncode})")


def canonical(summary: dict) -> bytes:
    return json.dumps(summary, sort_keys=True, allow_nan=False).encode()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--before", default="HEAD", help="git revision to compare with (HEAD)")
    p.add_argument("--duration", type=float, help="mission seconds (default: each file's)")
    p.add_argument(
        "--objectives",
        default=",".join((*FROZEN, DEFAULT)),
        help=f"comma list; '{DEFAULT}' = the file's own (default: %(default)s)",
    )
    p.add_argument("--write-golden", metavar="DIR", help="write this tree's summaries here")
    p.add_argument(
        "--worktree",
        metavar="DIR",
        help="check REV out here and keep it (a later run reuses it and its compiled kernels)",
    )
    args = p.parse_args(argv)
    objectives = [o for o in args.objectives.split(",") if o]
    rev = subprocess.run(
        ["git", "rev-parse", "--verify", f"{args.before}^{{commit}}"],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    if rev.returncode != 0:
        print(f"check_identical: --before {args.before}: not a git revision", file=sys.stderr)
        return 2
    sha = rev.stdout.strip()
    golden = Path(args.write_golden) if args.write_golden else None
    if golden is not None:
        golden.mkdir(parents=True, exist_ok=True)
    differ = 0
    with tempfile.TemporaryDirectory(prefix="uavplan-identical-") as tmp:
        old = Path(args.worktree) if args.worktree else Path(tmp) / "before"
        reuse = old.is_dir() and _head(old) == sha
        if not reuse:
            subprocess.run(
                ["git", "worktree", "add", "--detach", "--quiet", str(old), sha],
                cwd=ROOT,
                check=True,
            )
        try:
            scenarios = [s.relative_to(ROOT) for s in scenario_files(ROOT)]
            cases = [(str(s), o) for s in scenarios for o in objectives]
            w_old, w_new = Path(tmp) / "w_old", Path(tmp) / "w_new"
            w_old.mkdir()
            w_new.mkdir()
            before = run_tree(old, cases, args.duration, w_old)
            after = run_tree(ROOT, cases, args.duration, w_new)
            for (scenario, objective), (s_old, t_old), (s_new, t_new) in zip(
                cases, before, after, strict=True
            ):
                h = [digest(canonical(s)) for s in (s_old, s_new)]
                ht = [digest(t) for t in (t_old, t_new)]
                same = h[0] == h[1] and ht[0] == ht[1]
                differ += not same
                print(
                    f"{Path(scenario).stem:22s} {objective:8s} summary {h[0]} {h[1]}"
                    f" trace {ht[0]} {ht[1]} {'same' if same else 'DIFFERENT'}",
                    flush=True,
                )
                if golden is not None and objective != DEFAULT:
                    name = f"{Path(scenario).stem}__{objective}.json"
                    text = json.dumps(s_new, indent=2, sort_keys=True, allow_nan=False)
                    (golden / name).write_text(text + "\n", encoding="utf-8")
        finally:
            if not args.worktree:
                subprocess.run(["git", "worktree", "remove", "--force", str(old)], cwd=ROOT)
    print(f"{differ} of the runs differ (before = {sha[:10]}, after = the working tree)")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
