"""Compiled (numba) kernels for `planner.geometry.avoid.AvoidanceMap.lengths`, the ETA hot path.

numpy alone cannot reach the planner's speed goals (issue 4, docs/performance.md):
a small cycle makes thousands of numpy calls of a few pairs each. The numpy
implementation in planner.geometry.avoid / planner.geometry.tangent_graph stays the reference and
the fallback; these kernels compute the same lengths (the same formulas, one
pair at a time) in one call per (r_min, margin) group plus one:

- `first_pass`: every pair's shortest Dubins word, its feasibility (start and
  goal outside every zone, a clear loiter circle at the goal) and whether that
  word keeps the required clearance;
- `detour_group`: for the unsafe pairs of one (r_min, margin) group, the
  tangent-graph detour (start legs, shortest costs over the static graph in
  its OrbitChain form, the cached goal legs) and the shortest safe direct word
  below it.

- `lengths_fused`: both in one call, the planner's case (exit headings shared
  by every UAV).

A path (`AvoidanceMap.path`) is built by the numpy code; the first pass only
decides, for one pair, whether it is infeasible or its shortest word is safe.
Selection: the kernels are used when numba imports, unless the environment
sets UAVPLAN_NO_JIT=1.

Threads: a call of at least PARALLEL_MIN_PAIRS pairs (DETOUR_PARALLEL_MIN_PAIRS
unsafe pairs for a detour call) runs the `*_parallel` kernels, split over all
cores (numba's `workqueue` threading layer, unless NUMBA_THREADING_LAYER says
otherwise; NUMBA_NUM_THREADS=1 keeps one thread).
Smaller calls run the serial kernels: a parallel kernel costs more to start
than such a call takes (an 8x20x6 cycle's kernels: 0.18 ms serial, 0.61 ms
parallel). `workqueue` rather than OpenMP because it does not spin: with
OpenMP, on this 2-core machine at load average 4, an 8x20x6 cycle went from
1.1 ms to 88 ms while its threads waited for each other. `workqueue` does not
support calls from several Python threads at once; the planner makes them
from one.

Compiled code is cached on disk (numba cache=True), so only the first process
after an install compiles (30 s on the 2-core machine); `python -m
planner.geometry.warmup` does that ahead of time (the Makefile's venv target and the
Dockerfile run it), and a later process loads the cache in about 0.4 s.

Importing this module configures numba before numba is imported (it reads its
configuration then), the one import-time effect in planner/: NUMBA_CACHE_DIR
is pointed at a writable temporary directory when the package directory is
not writable, so a read-only install neither warns nor fails, and the
threading layer is set as above unless the environment chose one.
"""

from __future__ import annotations

import os
import tempfile
from typing import Any


def _prepare_cache_dir() -> None:
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    here = os.path.dirname(os.path.abspath(__file__))
    if not os.access(os.path.join(here, "__pycache__"), os.W_OK) and not os.access(here, os.W_OK):
        os.environ["NUMBA_CACHE_DIR"] = os.path.join(tempfile.gettempdir(), "uavplan-numba-cache")


def _load() -> tuple[Any, Any]:
    """(numba module, kernels module), or (None, None) for the numpy path."""
    if os.environ.get("UAVPLAN_NO_JIT", "") not in ("", "0"):
        return None, None
    try:
        _prepare_cache_dir()
        import numba

        if not os.environ.get("NUMBA_THREADING_LAYER"):
            config: Any = numba.config  # THREADING_LAYER is read at the first launch
            config.THREADING_LAYER = "workqueue"

        from planner.geometry import _kernels
    except (ImportError, RuntimeError, OSError):
        # No numba, or no usable cache location (numba raises RuntimeError): numpy.
        return None, None
    return numba, _kernels


_numba, _kernels = _load()
ENABLED = _numba is not None
"""Whether `AvoidanceMap.lengths` uses the kernels (tests may switch it off)."""
BACKEND = f"numba {_numba.__version__}" if _numba is not None else "numpy"
"""Which implementation `AvoidanceMap.lengths` uses in this process."""


PARALLEL_MIN_PAIRS = 20000
"""Pairs per first-pass call from which the work is split over all cores."""
DETOUR_PARALLEL_MIN_PAIRS = 3000
"""Unsafe pairs per detour call from which it is split (a detour pair costs ~3x more)."""


_THREADS = int(_numba.config.NUMBA_NUM_THREADS) if _numba is not None else 1


def threads() -> dict[str, Any]:
    """How the kernels use threads: count, layer, and the batch size that splits work."""
    if _numba is None:
        return {"threads": 1}
    config: Any = _numba.config
    return {
        "threads": _THREADS,
        "threading_layer": str(config.THREADING_LAYER),
        "parallel_min_pairs": PARALLEL_MIN_PAIRS,
        "detour_parallel_min_pairs": DETOUR_PARALLEL_MIN_PAIRS,
    }


def parallel_for(pairs: int, minimum: int | None = None) -> bool:
    """Whether a call of this many pairs runs the parallel kernels (from `minimum` pairs,
    PARALLEL_MIN_PAIRS when None)."""
    return pairs >= (PARALLEL_MIN_PAIRS if minimum is None else minimum) and _THREADS > 1


def first_pass(*args: Any) -> Any:
    """planner.geometry._kernels.first_pass (only called when ENABLED); args[0] are the starts."""
    if parallel_for(args[0].shape[0] * args[3].shape[0]):
        return _kernels.first_pass_parallel(*args, _THREADS)
    return _kernels.first_pass(*args)


def detour_group(*args: Any) -> Any:
    """`_kernels.detour_group` (only called when ENABLED); args[5] indexes the pairs."""
    if parallel_for(args[5].size, DETOUR_PARALLEL_MIN_PAIRS):
        return _kernels.detour_group_parallel(*args, _THREADS)
    return _kernels.detour_group(*args)


def lengths_fused(*args: Any) -> Any:
    """`_kernels.lengths_fused[_parallel]` (only called when ENABLED) by batch size."""
    if parallel_for(args[0].shape[0] * args[3].shape[0]):
        return _kernels.lengths_fused_parallel(*args, _THREADS)
    return _kernels.lengths_fused(*args)
