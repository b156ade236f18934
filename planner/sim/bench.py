"""`uavplan-bench`: how long one full planning cycle takes, per stage, at fleet scale.

    uavplan-bench [--uavs N --targets K --forbidden M | --sweep] [--json PATH|-]
                  [--reps R] [--budget S] [--seed N] [--objective NAME]

A case is a seeded random world drawn as a realistic mission (`random_world`):
forbidden zones that do not cover the targets, UAVs spread out over the region
outside the zones, some targets recently visited, some long ago, some never.
The planner then flies that mission for `reps` planning periods of 1 s: every
period the vehicles advance exactly along the paths the planner issued (the
world update a simulator or the GCS would make), and `Planner.step` is timed
as a whole (wall clock around the call) and per stage (its own `timings_ms`:
world, etas, reward, assign, rules, headings). The first, cold cycle (static
zone graph and target ordering built) is reported apart and not in the stats.

Peak memory is measured twice and reported under both names:
`tracemalloc_peak_mb` is the peak of Python-heap allocations (numpy arrays
included) during a separate short run of the case (world build, cold cycle and
a few warm ones) with tracemalloc on; `ru_maxrss_mb` is the process's resident
high-water mark (getrusage) after the case, interpreter and libraries
included, and never decreasing over a sweep.

`--sweep` runs N = 1..50 UAVs with 20 targets and 6 zones (the paper's
Figure 32), then the target cases 8x20x6, 50x200x20 and 100x500x20, and fits
the scaling exponent b of cycle_ms ~ a (N K)^b by least squares in log-log.

Exit status: 0 success, 2 bad input (one line on stderr), 1 anything else.
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import platform
import resource
import sys
import time
import tracemalloc
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, NoReturn

import numpy as np
from numpy.typing import NDArray

from planner.errors import PlannerError
from planner.reward import OBJECTIVES
from planner.world import ForbiddenZone, Region, Target, Vehicle, World

F64 = NDArray[np.float64]

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_BAD_INPUT = 2

STAGES = ("world", "etas", "reward", "assign", "rules", "headings")
PERIOD_S = 1.0
"""Planning period of the timed mission (the paper's 1 s)."""
T0_S = 1000.0
"""Mission time of the first timed cycle (targets have a visit history by then)."""
BASE_REGION_M = (12000.0, 8000.0)
"""Region for up to 20 targets (the paper's scale); larger K scales its area with K."""
BASE_TARGETS = 20
MAX_BANK_DEG = 30.0
SPEED_TYPES_MPS = (22.0, 25.0, 28.0)
"""A fleet of three airframe types (each R_min builds one static zone graph)."""
ZONE_RADIUS_M = (400.0, 900.0)
TARGET_RADIUS_M = (150.0, 300.0)
TAU_S = (60.0, 200.0)

SWEEP_TARGETS = 20
SWEEP_ZONES = 6
SWEEP_UAVS = tuple(range(1, 51))
TARGET_CASES: tuple[tuple[int, int, int, float], ...] = (
    (8, 20, 6, 0.25),
    (50, 200, 20, 10.0),
    (100, 500, 20, 50.0),
)
"""(N, K, M, target median cycle ms) from issue 4."""
MEMORY_TARGET_MB = 300.0
"""Peak memory target of the 100x500x20 case."""
MAX_UAVS, MAX_TARGETS, MAX_ZONES = 2000, 5000, 200
"""Command-line limits (the world generator and the planner's memory grow with them)."""


@dataclass(frozen=True)
class Case:
    """One benchmark world size."""

    uavs: int
    targets: int
    forbidden: int

    @property
    def label(self) -> str:
        return f"{self.uavs}x{self.targets}x{self.forbidden}"


# --- the random mission ------------------------------------------------------------------


def _region_for(targets: int) -> Region:
    scale = math.sqrt(max(targets, BASE_TARGETS) / BASE_TARGETS)
    return Region(0.0, 0.0, BASE_REGION_M[0] * scale, BASE_REGION_M[1] * scale)


def _place(
    rng: np.random.Generator,
    count: int,
    region: Region,
    edge_m: float,
    ok: Callable[[F64, F64], NDArray[np.bool_]],
    spacing_m: Callable[[int], float],
    what: str,
) -> F64:
    """`count` points in the region, each passing `ok` and `spacing_m(i)` from the others.

    Rejection sampling in batches; the spacing is relaxed when the region is
    crowded, and PlannerError is raised if `ok` leaves no room at all.
    """
    out = np.zeros((0, 2))
    spacing = spacing_m(count)
    for _ in range(200):
        if out.shape[0] >= count:
            break
        cand = np.column_stack(
            [
                rng.uniform(region.x_min_m + edge_m, region.x_max_m - edge_m, 4 * count + 16),
                rng.uniform(region.y_min_m + edge_m, region.y_max_m - edge_m, 4 * count + 16),
            ]
        )
        cand = cand[ok(cand[:, 0], cand[:, 1])]
        for p in cand:  # generation only, not timed
            if out.shape[0] >= count:
                break
            if out.shape[0] == 0 or np.hypot(*(out - p).T).min() >= spacing:
                out = np.vstack([out, p])
        spacing *= 0.9
    if out.shape[0] < count:
        raise PlannerError(f"cannot place {count} {what} in the region: use fewer zones")
    return out


def random_world(
    uavs: int, targets: int, forbidden: int, seed: int = 0, t_s: float = T0_S
) -> World:
    """A seeded random mission of N UAVs, K targets and M zones at mission time t_s.

    Realistic by construction: targets lie outside every zone inflated by the
    largest R_min plus room for a loiter circle; UAVs start spread out (a
    minimum spacing of half the mean spacing) outside the inflated zones with
    random headings and one of three airframe speeds; a third of the targets
    were visited less than tau ago, a third long ago, a third never. The
    region is the paper's 12 x 8 km for up to 20 targets and grows in area
    with K, so target density stays the same.
    """
    if uavs < 1 or targets < 1 or forbidden < 0:
        raise PlannerError("need at least 1 UAV, 1 target and 0 zones")
    rng = np.random.default_rng(seed)
    region = _region_for(targets)
    area = region.width_m * region.height_m
    speeds = rng.choice(np.array(SPEED_TYPES_MPS), uavs)
    bank = math.radians(MAX_BANK_DEG)
    r_big = max(SPEED_TYPES_MPS) ** 2 / (9.80665 * math.tan(bank))

    zr = rng.uniform(*ZONE_RADIUS_M, forbidden)
    zxy = _place(
        rng,
        forbidden,
        region,
        ZONE_RADIUS_M[1],
        lambda x, y: np.ones(x.shape, dtype=bool),
        lambda n: 0.5 * math.sqrt(area / max(n, 1)),
        "forbidden zones",
    )

    def clear_of_zones(extra_m: float) -> Callable[[F64, F64], NDArray[np.bool_]]:
        def ok(x: F64, y: F64) -> NDArray[np.bool_]:
            if forbidden == 0:
                return np.ones(x.shape, dtype=bool)
            d = np.hypot(x[:, None] - zxy[None, :, 0], y[:, None] - zxy[None, :, 1])
            return np.asarray((d - zr[None, :]).min(axis=1) > extra_m)

        return ok

    txy = _place(
        rng,
        targets,
        region,
        TARGET_RADIUS_M[1],
        clear_of_zones(TARGET_RADIUS_M[1] + 3.0 * r_big),
        lambda n: max(2.0 * TARGET_RADIUS_M[1], 0.5 * math.sqrt(area / n)),
        "targets",
    )
    uxy = _place(
        rng,
        uavs,
        region,
        2.0 * r_big,
        clear_of_zones(3.0 * r_big),
        lambda n: 0.5 * math.sqrt(area / n),
        "UAVs",
    )
    tau = rng.uniform(*TAU_S, targets)
    kind = rng.integers(0, 3, targets)  # 0 recent, 1 long ago, 2 never
    ago = np.where(kind == 0, rng.uniform(0.0, 1.0, targets), rng.uniform(2.0, 6.0, targets))
    heading = rng.uniform(-math.pi, math.pi, uavs)
    vehicles = tuple(
        Vehicle(i + 1, float(x), float(y), float(h), float(v), MAX_BANK_DEG)
        for i, (x, y, h, v) in enumerate(zip(uxy[:, 0], uxy[:, 1], heading, speeds, strict=True))
    )
    tgts = tuple(
        Target(
            j + 1,
            float(txy[j, 0]),
            float(txy[j, 1]),
            float(rng.uniform(*TARGET_RADIUS_M)),
            tau_s=float(tau[j]),
            last_visit_s=None if kind[j] == 2 else float(t_s - ago[j] * tau[j]),
        )
        for j in range(targets)
    )
    zones = tuple(
        ForbiddenZone(i + 1, float(zxy[i, 0]), float(zxy[i, 1]), float(zr[i]))
        for i in range(forbidden)
    )
    return World(t_s, region, vehicles, tgts, zones)


class Mission:
    """Advances a World along the planner's decisions, one planning period at a time.

    Each vehicle flies exactly along the path it was given (the arc length flown
    since the path was issued), or straight along the held course; a visited
    target's last_visit_s becomes now. This is the bench's "simulator"; it is
    not part of the timed cycle.
    """

    def __init__(self, world: World) -> None:
        self.world = world
        self._issued: dict[int, tuple[Any, float]] = {}
        self._txy = np.array([(t.x_m, t.y_m) for t in world.targets]).reshape(-1, 2)
        self._trad = np.array([t.radius_m for t in world.targets])

    def advance(self, decisions: Sequence[Any], dt_s: float = PERIOD_S) -> World:
        w = self.world
        t_new = w.t_s + dt_s
        by_id = {d.vehicle_id: d for d in decisions}
        moved = []
        for v in w.vehicles:
            d = by_id.get(v.id)
            if d is None or not v.alive:
                moved.append(v)
                continue
            if d.path is None:
                self._issued.pop(v.id, None)
                th = float(d.course_rad)
                x = v.x_m + v.speed_mps * dt_s * math.cos(th)
                y = v.y_m + v.speed_mps * dt_s * math.sin(th)
            else:
                prev = self._issued.get(v.id)
                t_issue = prev[1] if prev is not None and prev[0] is d.path else w.t_s
                self._issued[v.id] = (d.path, t_issue)
                s = v.speed_mps * (t_new - t_issue)
                length = float(d.path.length_m)
                px, py, pth = (float(np.asarray(a).ravel()[0]) for a in d.path.pose_at([s]))
                over = max(s - length, 0.0)
                x, y, th = px + over * math.cos(pth), py + over * math.sin(pth), pth
            moved.append(replace(v, x_m=x, y_m=y, theta_rad=th))
        xy = np.array([(v.x_m, v.y_m) for v in moved if v.alive]).reshape(-1, 2)
        inside = np.zeros(len(w.targets), dtype=bool)
        if xy.size and self._txy.size:
            d = np.hypot(
                xy[:, None, 0] - self._txy[None, :, 0], xy[:, None, 1] - self._txy[None, :, 1]
            )
            inside = (d <= self._trad[None, :]).any(axis=0)
        targets = tuple(
            replace(t, last_visit_s=t_new) if inside[j] else t for j, t in enumerate(w.targets)
        )
        self.world = World(t_new, w.region, tuple(moved), targets, w.zones)
        return self.world


# --- timing ------------------------------------------------------------------------------


def stats_ms(values: Sequence[float]) -> dict[str, float]:
    """Median, p95 and max of a sample of milliseconds."""
    a = np.asarray(values, dtype=np.float64)
    if a.size == 0:
        return {"median": math.nan, "p95": math.nan, "max": math.nan}
    return {
        "median": round(float(np.median(a)), 4),
        "p95": round(float(np.percentile(a, 95)), 4),
        "max": round(float(a.max()), 4),
    }


def _make_planner(objective: str | None = None) -> Any:
    from planner.planner import Planner, PlannerConfig  # the heavy module, imported at use

    return Planner() if objective is None else Planner(PlannerConfig(objective=objective))


def peak_memory_mb(
    case: Case, seed: int = 0, cycles: int = 4, objective: str | None = None
) -> float:
    """tracemalloc peak (MB) over building the world and planning `cycles` periods."""
    gc.collect()
    was = tracemalloc.is_tracing()
    if not was:
        tracemalloc.start()
    tracemalloc.reset_peak()
    try:
        mission = Mission(random_world(case.uavs, case.targets, case.forbidden, seed))
        planner = _make_planner(objective)
        world = mission.world
        for _ in range(cycles):
            world = mission.advance(planner.step(world).decisions)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        if not was:
            tracemalloc.stop()
    return peak / 2**20


def ru_maxrss_mb() -> float:
    """Process resident-set high-water mark, MB (Linux reports KiB, macOS bytes)."""
    raw = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return raw / (2**20 if sys.platform == "darwin" else 2**10)


def run_case(
    case: Case,
    *,
    reps: int | None = None,
    budget_s: float = 2.0,
    seed: int = 0,
    memory: bool = True,
    clock: Callable[[], float] = time.perf_counter,
    cpu_clock: Callable[[], float] = time.process_time,
    objective: str | None = None,
) -> dict[str, Any]:
    """Time `reps` warm planning cycles of one case (adaptive to `budget_s` when None).

    `cycle_ms` is wall time (the contract); `cycle_cpu_ms` is the process's CPU
    time over the same calls (every thread: the parallel ETA kernels' workers too),
    less sensitive to other processes on a busy machine.
    """
    mission = Mission(random_world(case.uavs, case.targets, case.forbidden, seed))
    planner = _make_planner(objective)
    world = mission.world
    gc.collect()
    c0 = clock()
    res = planner.step(world)
    cold_ms = (clock() - c0) * 1000.0
    world = mission.advance(res.decisions)
    cycles: list[float] = []
    cpu: list[float] = []
    stages: dict[str, list[float]] = {s: [] for s in STAGES}
    modes: dict[str, int] = {}
    infeasible = 0
    target_reps = reps

    def one() -> None:
        nonlocal world, res
        c, c_cpu = clock(), cpu_clock()
        res = planner.step(world)
        cycles.append((clock() - c) * 1000.0)
        cpu.append((cpu_clock() - c_cpu) * 1000.0)
        for s in STAGES:
            stages[s].append(float(res.timings_ms.get(s, math.nan)))
        for d in res.decisions:
            modes[d.mode] = modes.get(d.mode, 0) + 1
        world = mission.advance(res.decisions)

    if target_reps is None:
        for _ in range(3):
            one()
        est_s = float(np.median(cycles)) / 1000.0
        target_reps = int(min(max(budget_s / max(est_s, 1e-6), 10), 500))
    while len(cycles) < target_reps:
        one()
    infeasible = sum(1 for d in res.decisions if d.target_id is None)
    out: dict[str, Any] = {
        "case": case.label,
        "objective": planner.config.objective,
        "uavs": case.uavs,
        "targets": case.targets,
        "forbidden": case.forbidden,
        "seed": seed,
        "repetitions": len(cycles),
        "mission_s": [T0_S, round(world.t_s, 3)],
        "cold_cycle_ms": round(cold_ms, 4),
        "cycle_ms": stats_ms(cycles),
        "cycle_cpu_ms": stats_ms(cpu),
        "stages_ms": {s: stats_ms(v) for s, v in stages.items()},
        "decision_modes": dict(sorted(modes.items())),
        "unassigned_last_cycle": infeasible,
    }
    if memory:
        out["memory"] = {
            "tracemalloc_peak_mb": round(peak_memory_mb(case, seed, objective=objective), 2),
            "ru_maxrss_mb": round(ru_maxrss_mb(), 1),
        }
    return out


def environment() -> dict[str, Any]:
    """Python / numpy / scipy versions, the ETA backend (numba or numpy) and the machine."""
    import scipy

    from planner.geometry import _compiled

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        import os

        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = None
    return {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "eta_backend": _compiled.BACKEND,
        "eta_threads": _compiled.threads(),
        "cpu": cpu,
        "cores": cores,
        "platform": platform.platform(),
        "load_avg_1m": round(_load_avg(), 2),
    }


def _load_avg() -> float:
    try:
        import os

        return os.getloadavg()[0]
    except (AttributeError, OSError):
        return math.nan


def fit_exponent(rows: Sequence[dict[str, Any]], key: str = "cycle_ms") -> dict[str, float]:
    """Least-squares fit of log(median cycle ms) = log a + b log(N K) (`key`: wall or CPU)."""
    nk = np.array([r["uavs"] * r["targets"] for r in rows], dtype=np.float64)
    ms = np.array([r[key]["median"] for r in rows], dtype=np.float64)
    good = (nk > 0) & (ms > 0) & np.isfinite(ms)
    if good.sum() < 2 or np.unique(nk[good]).size < 2:
        return {"exponent": math.nan, "coefficient_ms": math.nan, "r2": math.nan, "points": 0}
    x, y = np.log(nk[good]), np.log(ms[good])
    b, loga = np.polyfit(x, y, 1)
    resid = y - (loga + b * x)
    ss = float(((y - y.mean()) ** 2).sum())
    r2 = 1.0 - float((resid**2).sum()) / ss if ss > 0 else 1.0
    return {
        "exponent": round(float(b), 3),
        "coefficient_ms": round(float(math.exp(loga)), 6),
        "r2": round(r2, 3),
        "points": int(good.sum()),
    }


def sweep(
    *,
    reps: int | None = None,
    budget_s: float = 1.0,
    seed: int = 0,
    progress: Callable[[str], None] | None = None,
    objective: str | None = None,
) -> dict[str, Any]:
    """The paper's Figure 32 sweep plus the issue-4 target cases, with the fitted exponents."""
    rows: list[dict[str, Any]] = []
    for n in SWEEP_UAVS:
        rows.append(
            run_case(
                Case(n, SWEEP_TARGETS, SWEEP_ZONES),
                reps=reps,
                budget_s=budget_s,
                seed=seed,
                objective=objective,
            )
        )
        if progress:
            progress(f"{rows[-1]['case']}: {rows[-1]['cycle_ms']['median']} ms")
    big: list[dict[str, Any]] = []
    checks = []
    for n, k, m, goal_ms in TARGET_CASES:
        r = run_case(
            Case(n, k, m), reps=reps, budget_s=max(budget_s, 2.0), seed=seed, objective=objective
        )
        big.append(r)
        if progress:
            progress(f"{r['case']}: {r['cycle_ms']['median']} ms")
        check: dict[str, Any] = {
            "case": r["case"],
            "median_ms": r["cycle_ms"]["median"],
            "cpu_median_ms": r["cycle_cpu_ms"]["median"],
            "target_ms": goal_ms,
            "met": bool(r["cycle_ms"]["median"] <= goal_ms),
        }
        if (n, k) == (100, 500):
            peak = r["memory"]["tracemalloc_peak_mb"]
            check["tracemalloc_peak_mb"] = peak
            check["memory_target_mb"] = MEMORY_TARGET_MB
            check["memory_met"] = bool(peak <= MEMORY_TARGET_MB)
        checks.append(check)
    return {
        "sweep": rows,
        "cases": big,
        "targets": checks,
        "scaling": {
            "sweep_n_1_50_k_20": fit_exponent(rows),
            "all_cases": fit_exponent(rows + big),
            "sweep_n_1_50_k_20_cpu": fit_exponent(rows, "cycle_cpu_ms"),
            "all_cases_cpu": fit_exponent(rows + big, "cycle_cpu_ms"),
            "large_cases_cpu": fit_exponent(big[1:], "cycle_cpu_ms"),
        },
    }


# --- command line ------------------------------------------------------------------------


class BadInput(Exception):
    """Bad command-line input: exit 2 with this one-line message."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise BadInput(f"{message} (see {self.prog} --help)")


def _count(minimum: int, maximum: int = 1_000_000) -> Callable[[str], int]:
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
        if not minimum <= value <= maximum:
            raise argparse.ArgumentTypeError(f"must be {minimum}..{maximum}: {text!r}")
        return value

    return parse


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be > 0: {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="uavplan-bench",
        description="Time the full planning cycle (per stage) on seeded random missions.",
    )
    p.add_argument("--uavs", type=_count(1, MAX_UAVS), metavar="N", help="UAVs (default 8)")
    p.add_argument(
        "--targets", type=_count(1, MAX_TARGETS), metavar="K", help="targets (default 20)"
    )
    p.add_argument(
        "--forbidden", type=_count(0, MAX_ZONES), metavar="M", help="forbidden zones (default 6)"
    )
    p.add_argument(
        "--sweep",
        action="store_true",
        help="N = 1..50 UAVs x 20 targets x 6 zones (paper Figure 32), then 8x20x6, "
        "50x200x20, 100x500x20, and the fitted scaling exponent",
    )
    p.add_argument(
        "--json", metavar="PATH|-", help="write the JSON report here ('-' = stdout, the default)"
    )
    p.add_argument("--reps", type=_count(1), metavar="R", help="timed cycles per case")
    p.add_argument(
        "--budget",
        type=_seconds,
        metavar="S",
        help="wall seconds per case when --reps is not given (default 2, sweep 1)",
    )
    p.add_argument("--seed", type=_count(0), default=0, help="world seed (default 0)")
    p.add_argument(
        "--objective",
        choices=OBJECTIVES,
        help="planner objective to time (default: the planner's default)",
    )
    p.add_argument("--no-memory", action="store_true", help="skip the tracemalloc run")
    return p


def _summary_lines(report: dict[str, Any]) -> list[str]:
    rows = report.get("sweep", []) + report.get("cases", [])
    lines = [f"{'case':>12} {'reps':>5} {'median ms':>10} {'p95 ms':>9} {'max ms':>9}"]
    for r in rows:
        c = r["cycle_ms"]
        lines.append(
            f"{r['case']:>12} {r['repetitions']:>5} {c['median']:>10.4f} {c['p95']:>9.4f} "
            f"{c['max']:>9.4f}"
        )
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
        if args.sweep and any(v is not None for v in (args.uavs, args.targets, args.forbidden)):
            raise BadInput("--sweep runs fixed cases: drop --uavs/--targets/--forbidden")
        out_path = None if args.json in (None, "-") else Path(args.json)
        if out_path is not None and not out_path.parent.is_dir():
            raise BadInput(f"--json {args.json}: directory {out_path.parent} does not exist")
        report: dict[str, Any] = {
            "command": ["uavplan-bench", *(sys.argv[1:] if argv is None else argv)],
            "environment": environment(),
            "memory_note": (
                "tracemalloc_peak_mb: peak Python-heap allocations (numpy included) over a "
                "separate short run of the case; ru_maxrss_mb: process resident high-water "
                "mark after the case (interpreter and libraries included, monotone in a sweep)"
            ),
        }
        if args.sweep:
            report.update(
                sweep(
                    reps=args.reps,
                    budget_s=args.budget or 1.0,
                    seed=args.seed,
                    objective=args.objective,
                    progress=lambda s: print(s, file=sys.stderr, flush=True),
                )
            )
        else:
            case = Case(
                8 if args.uavs is None else args.uavs,
                20 if args.targets is None else args.targets,
                6 if args.forbidden is None else args.forbidden,
            )
            report["cases"] = [
                run_case(
                    case,
                    reps=args.reps,
                    budget_s=args.budget or 2.0,
                    seed=args.seed,
                    memory=not args.no_memory,
                    objective=args.objective,
                )
            ]
        text = json.dumps(report, indent=1)
        if out_path is None:
            sys.stdout.write(text + "\n")
        else:
            out_path.write_text(text + "\n")
            print("\n".join(_summary_lines(report)))
        return EXIT_OK
    except BadInput as exc:
        print(f"uavplan-bench: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except PlannerError as exc:
        print(f"uavplan-bench: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("uavplan-bench: interrupted", file=sys.stderr)
        return EXIT_FAILURE
    except Exception as exc:
        print(f"uavplan-bench: internal error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return EXIT_FAILURE


if __name__ == "__main__":
    sys.exit(main())
