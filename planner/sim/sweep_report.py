"""`uavplan-sweep report RESULTS.parquet [--plot DIR]`: Markdown tables and figures of a sweep.

Per family (scenario files count as family "files"), one table with a row per
objective (and vehicle model, when there are several): the number of runs
and the mean with its 95 % bootstrap confidence interval of each run's mean
information, coverage, worst idle time and Jain index, and how many runs
spent any time inside a forbidden zone (`fr_violation_s` > 0; the planner's
first priority is that this is 0). Then the paired
differences between objectives on the same missions (same scenario text,
vehicle model, duration and physics step): the mean of B - A over the missions
both flew, with its 95 % bootstrap interval (a difference whose interval
excludes 0 is marked with *).

Bootstrap: scipy.stats.bootstrap, percentile method, 9999 resamples, seeded
(`BOOTSTRAP_SEED`), so the same file always gives the same report. A metric
the rows lack (summaries written before the fairness keys) shows "n/a".
Error rows are counted, never averaged.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from planner.sim.cli import EXIT_BAD_INPUT, EXIT_FAILURE, EXIT_OK, BadInput, _Parser

PROG = "uavplan-sweep report"
METRICS: tuple[tuple[str, str], ...] = (
    ("mean_information", "mean information"),
    ("coverage", "coverage"),
    ("worst_idle_s", "worst idle (s)"),
    ("jain", "Jain"),
)
BOOTSTRAP_SEED = 0
N_RESAMPLES = 9999


def mean_ci(values: Sequence[float], seed: int = BOOTSTRAP_SEED) -> tuple[float, float, float]:
    """(mean, low, high): the 95 % percentile-bootstrap interval of the mean (seeded)."""
    from scipy.stats import bootstrap

    x = np.asarray(values, dtype=np.float64)
    if x.size == 0:
        return (math.nan, math.nan, math.nan)
    m = float(x.mean())
    if x.size == 1 or float(x.min()) == float(x.max()):
        return (m, m, m)  # no spread to resample
    res = bootstrap(
        (x,),
        np.mean,
        confidence_level=0.95,
        n_resamples=N_RESAMPLES,
        method="percentile",
        rng=np.random.default_rng(seed),
    )
    return (m, float(res.confidence_interval.low), float(res.confidence_interval.high))


def _fmt(ci: tuple[float, float, float], digits: int, star: bool = False) -> str:
    m, lo, hi = ci
    if math.isnan(m):
        return "n/a"
    mark = "*" if star and (lo > 0 or hi < 0) else ""
    return f"{m:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]{mark}"


def _digits(key: str) -> int:
    return 1 if key.endswith("_s") else 3


def read_rows(path: str) -> list[dict[str, Any]]:
    import pyarrow.parquet as pq

    if not Path(path).is_file():
        raise BadInput(
            f"{path}: no such file (write it with uavplan-sweep SWEEP.yaml --out {path})"
        )
    try:
        rows = pq.read_table(path).to_pylist()
    except Exception as exc:
        raise BadInput(f"{path}: not a readable Parquet file ({type(exc).__name__})") from None
    if rows and "run_id" not in rows[0]:
        raise BadInput(f"{path}: not a uavplan-sweep results file (no run_id column)")
    return rows


def _family(row: dict[str, Any]) -> str:
    return str(row.get("family") or "files")


def _values(rows: Sequence[dict[str, Any]], key: str) -> list[float]:
    return [float(r[key]) for r in rows if r.get(key) is not None]


def report_markdown(rows: Sequence[dict[str, Any]]) -> str:
    """The whole report as Markdown text."""
    ok = [r for r in rows if r.get("status") == "ok"]
    failed = len(rows) - len(ok)
    models = sorted({str(r.get("vehicle_model")) for r in ok})
    lines = [f"{len(rows)} runs, {failed} with errors. Means with 95 % bootstrap intervals.", ""]
    families: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for r in ok:
        families[_family(r)].append(r)
    for fam in sorted(families):
        frows = families[fam]
        lines += [f"## {fam}", ""]
        head = ["objective", *(["vehicle model"] if len(models) > 1 else []), "runs"]
        head += [label for _, label in METRICS] + ["runs entering a zone"]
        lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        groups: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
        for r in frows:
            groups[(str(r["objective"]), str(r["vehicle_model"]))].append(r)
        for (obj, model), g in sorted(groups.items()):
            cells = [obj, *([model] if len(models) > 1 else []), str(len(g))]
            cells += [_fmt(mean_ci(_values(g, k)), _digits(k)) for k, _ in METRICS]
            cells.append(str(sum(1 for r in g if (r.get("fr_violation_s") or 0.0) > 0.0)))
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
        lines += _paired(fam, frows, len(models) > 1)
    return "\n".join(lines).rstrip() + "\n"


def _paired(fam: str, rows: Sequence[dict[str, Any]], show_model: bool) -> list[str]:
    by: dict[tuple[Any, ...], dict[str, dict[str, Any]]] = defaultdict(dict)
    for r in rows:
        mission = (
            r["mission_id"],
            r["vehicle_model"],
            r["duration_s"],
            r["physics_dt_s"],
            r["seed"],
        )
        by[mission][str(r["objective"])] = r
    objectives = sorted({str(r["objective"]) for r in rows})
    if len(objectives) < 2:
        return []
    head = ["B - A", *(["vehicle model"] if show_model else []), "missions"]
    head += [label for _, label in METRICS]
    out = [
        f"Paired differences on the same {fam} missions (* = interval excludes 0):",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    models = sorted({str(r["vehicle_model"]) for r in rows})
    for i, a in enumerate(objectives):
        for b in objectives[i + 1 :]:
            for model in models:
                pairs = [(g[a], g[b]) for k, g in by.items() if k[1] == model and a in g and b in g]
                if not pairs:
                    continue
                cells = [f"{b} - {a}", *([model] if show_model else []), str(len(pairs))]
                for key, _ in METRICS:
                    d = [
                        float(rb[key]) - float(ra[key])
                        for ra, rb in pairs
                        if ra.get(key) is not None and rb.get(key) is not None
                    ]
                    cells.append(_fmt(mean_ci(d), _digits(key), star=True))
                out.append("| " + " | ".join(cells) + " |")
    return [*out, ""]


def write_figures(rows: Sequence[dict[str, Any]], out_dir: Path) -> list[Path]:
    """mean information vs worst idle (every run), and per-family box plots per objective."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    ok = [r for r in rows if r.get("status") == "ok"]
    objectives = sorted({str(r["objective"]) for r in ok})
    families = sorted({_family(r) for r in ok})
    markers = "osD^vP*X"
    written = []
    fig, ax = plt.subplots(figsize=(7, 5))
    for oi, obj in enumerate(objectives):
        for fi, fam in enumerate(families):
            pts = [
                (float(r["worst_idle_s"]), float(r["mean_information"]))
                for r in ok
                if r["objective"] == obj
                and _family(r) == fam
                and r.get("worst_idle_s") is not None
                and r.get("mean_information") is not None
            ]
            if pts:
                xs, ys = zip(*pts, strict=True)
                ax.scatter(
                    xs,
                    ys,
                    s=18,
                    color=f"C{oi}",
                    marker=markers[fi % len(markers)],
                    label=f"{obj} / {fam}",
                    alpha=0.75,
                )
    ax.set_xlabel("worst idle time (s)")
    ax.set_ylabel("mean information")
    ax.set_title("each run: mean information against worst idle time")
    ax.grid(alpha=0.3)
    if ax.has_data():
        ax.legend(fontsize=8)
    path = out_dir / "information_vs_worst_idle.png"
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    written.append(path)
    for key, label in METRICS:
        if not any(r.get(key) is not None for r in ok):
            continue
        fig, axes = plt.subplots(
            1, max(1, len(families)), figsize=(4 * max(1, len(families)), 4), squeeze=False
        )
        for ax, fam in zip(axes[0], families, strict=False):
            data = [
                _values([r for r in ok if r["objective"] == obj and _family(r) == fam], key)
                for obj in objectives
            ]
            ax.boxplot(data, tick_labels=objectives)
            ax.set_title(fam)
            ax.set_ylabel(label)
            ax.grid(alpha=0.3, axis="y")
        path = out_dir / f"box_{key}.png"
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog=PROG,
        description="Markdown tables (mean and 95 % bootstrap interval per family and "
        "objective, paired differences) and figures from a uavplan-sweep results file.",
    )
    p.add_argument("results", metavar="RESULTS.parquet", help="a uavplan-sweep --out file")
    p.add_argument("--plot", metavar="DIR", help="also write PNG figures here")
    return p


def run_cli(args: argparse.Namespace, stdout: TextIO, stderr: TextIO) -> int:
    rows = read_rows(args.results)
    stdout.write(report_markdown(rows))
    if args.plot:
        try:
            written = write_figures(rows, Path(args.plot))
        except OSError as exc:
            raise BadInput(f"--plot {args.plot}: cannot write: {exc.strerror}") from None
        for p in written:
            stderr.write(f"{PROG}: wrote {p}\n")
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    stdout, stderr = sys.stdout, sys.stderr
    try:
        return run_cli(build_parser().parse_args(argv), stdout, stderr)
    except BadInput as exc:
        stderr.write(f"{PROG}: {exc}\n")
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        stderr.write(f"{PROG}: interrupted\n")
        return EXIT_FAILURE
