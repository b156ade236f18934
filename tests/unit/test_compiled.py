"""Backend selection of the ETA kernels (planner._compiled) and its reporting."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from planner import _compiled
from planner.bench import environment

PROBE = (
    "from planner import _compiled\n"
    "from planner.avoid import AvoidanceMap\n"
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
