"""Compile (or load from numba's disk cache) every ETA kernel ahead of time.

    python -m planner.geometry.warmup

The Makefile's venv target and the Dockerfile run it once per install, so that no
planning cycle pays for a compilation. It lives apart from planner.geometry._compiled
because it drives the kernels through `AvoidanceMap`, which imports _compiled: kept
in _compiled, the two modules would import each other.
"""

from __future__ import annotations

import numpy as np

from planner.geometry import _compiled
from planner.geometry.avoid import AvoidanceMap


def warm() -> str:
    """Compile (or load from the cache) every kernel, serial and parallel; returns the backend.

    Runs `AvoidanceMap.lengths` on batches shaped like the planner's: goal headings
    shared by every row (the fused kernel, one version per count of airframe radii,
    1 to 3 here) and per pair (the grouped kernels), small (serial) and large enough
    for the parallel kernels (a wall of zones between starts and goals makes every
    pair a detour).
    """
    if not _compiled.ENABLED:
        return _compiled.BACKEND
    amap = AvoidanceMap([[0.0, 400.0 * i, 190.0] for i in range(-12, 13)])
    big = _compiled.DETOUR_PARALLEL_MIN_PAIRS // 20 + _compiled.PARALLEL_MIN_PAIRS // 60
    for n, k in ((3, 4), (60, big)):
        starts = np.array([[-3000.0, 80.0 * (i - n / 2), 0.0] for i in range(n)])
        goals = np.array([[3000.0, 80.0 * (j - k / 2)] for j in range(k)])
        for radii in ([100.0] * 3, [100.0, 120.0, 100.0], [100.0, 120.0, 140.0]):
            r = np.resize(np.array(radii), n)
            amap.lengths(starts, r, goals, np.zeros((n, k)))
        # Headings per pair (two poses per goal, rows alternating): the grouped kernels.
        per_pair = np.add.outer(np.arange(n) % 2 * 0.01, np.zeros(k))
        amap.lengths(starts, np.full(n, 100.0), goals, per_pair)
    return _compiled.BACKEND


if __name__ == "__main__":
    print(f"uavplan ETA kernels ready: {warm()}")
