"""Backend selection of the ETA kernels (planner.geometry._compiled) and its reporting."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from planner.geometry import _compiled, warmup
from planner.planner import Planner
from planner.sim.bench import Mission, environment, random_world

PROBE = (
    "from planner.geometry import _compiled\n"
    "from planner.geometry.avoid import AvoidanceMap\n"
    "am = AvoidanceMap([[0.0, 0.0, 300.0], [900.0, 100.0, 200.0]])\n"
    "print(_compiled.BACKEND, float(am.lengths([[-2000.0, 0.0, 0.0]], [100.0],"
    " [[2000.0, 0.0]], [0.0])[0, 0]))\n"
)


def _probe(repo_root: Path, **env: str) -> tuple[str, float]:
    full = {k: v for k, v in os.environ.items() if k != "UAVPLAN_NO_JIT"} | env
    out = subprocess.run(
        [sys.executable, "-W", "error", "-c", PROBE],
        cwd=repo_root,
        env=full,
        capture_output=True,
        text=True,
        timeout=300,
        check=True,
    )
    assert out.stderr == "", out.stderr  # no warning from numba or its cache
    backend, length = out.stdout.rsplit(" ", 1)
    return backend, float(length)


def test_no_jit_environment_variable_forces_the_numpy_path(repo_root: Path) -> None:
    numpy_backend, numpy_len = _probe(repo_root, UAVPLAN_NO_JIT="1")
    jit_backend, jit_len = _probe(repo_root)
    assert numpy_backend == "numpy"
    assert jit_backend.startswith("numba ")
    # The detour around both zones, the same from either backend.
    assert abs(jit_len - numpy_len) <= 1e-9 * numpy_len
    assert numpy_len > 4000.0


def test_the_bench_reports_which_eta_backend_ran() -> None:
    assert environment()["eta_backend"] == _compiled.BACKEND


def test_planning_after_warm_compiles_nothing_new() -> None:
    # `python -m planner.geometry.warmup` (run at install) must compile every signature the
    # planner uses; one it missed would compile for ~10 s in a live first planning cycle.
    if not _compiled.ENABLED:
        return  # UAVPLAN_NO_JIT=1: the numpy path, nothing to compile
    warmup.warm()
    kernels = _compiled._kernels
    names = ("first_pass", "first_pass_parallel", "detour_group", "detour_group_parallel",
             "lengths_fused")  # fmt: skip
    before = {n: len(getattr(kernels, n).signatures) for n in names}
    for uavs, targets, zones in ((8, 20, 6), (40, 150, 12)):  # fused, then parallel
        mission = Mission(random_world(uavs, targets, zones, seed=2))
        planner = Planner()
        world = mission.world
        for _ in range(3):
            world = mission.advance(planner.step(world).decisions)
    after = {n: len(getattr(kernels, n).signatures) for n in names}
    assert after == before
