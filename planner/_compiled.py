"""Compiled (numba) kernels for `planner.avoid.AvoidanceMap.lengths`, the ETA hot path.

The numpy implementation in planner.avoid / planner.tangent_graph is the
reference and the fallback; these kernels compute the same lengths (the same
formulas, in the same order, one pair at a time) with two to four calls per
planning cycle instead of thousands of numpy calls:

- `first_pass`: every pair's shortest Dubins word, its feasibility (start and
  goal outside every zone, a clear loiter circle at the goal) and whether that
  word keeps the required clearance;
- `detour_group`: for the unsafe pairs of one (r_min, margin) group, the
  tangent-graph detour (start legs, a multi-source Dijkstra over the static
  line graph, the arrivals on every orbit, the cached goal legs) and the
  shortest safe direct word below it.

Paths (`AvoidanceMap.path`) always use the numpy code. Selection: the kernels
are used when numba imports, unless the environment sets UAVPLAN_NO_JIT=1.
Compiled code is cached on disk (numba cache=True); NUMBA_CACHE_DIR is pointed
at a writable temporary directory when the package directory is not writable,
so a read-only install neither warns nor recompiles every process.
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

        from planner import _kernels
    except (ImportError, RuntimeError, OSError):
        # No numba, or no usable cache location (numba raises RuntimeError): numpy.
        return None, None
    return numba, _kernels


_numba, _kernels = _load()
ENABLED = _numba is not None
"""Whether `AvoidanceMap.lengths` uses the kernels (tests may switch it off)."""
BACKEND = f"numba {_numba.__version__}" if _numba is not None else "numpy"
"""Which implementation `AvoidanceMap.lengths` uses in this process."""


def first_pass(*args: Any) -> Any:
    """planner._kernels.first_pass (only called when ENABLED)."""
    return _kernels.first_pass(*args)


def detour_group(*args: Any) -> Any:
    """planner._kernels.detour_group (only called when ENABLED)."""
    return _kernels.detour_group(*args)
