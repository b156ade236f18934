"""The compiled ETA kernels (planner.geometry._compiled) give the numpy reference's lengths.

On hypothesis-drawn worlds (zone fields with overlapping clusters, starts and
goals near zone edges, mixed turn radii, one heading per target or per pair,
explicit margins): `AvoidanceMap.lengths` by the numba kernels equals the numpy
implementation to 1e-9 relative, and is inf exactly where it is inf. One map is
reused across calls, as the planner does, so the kernels' graph and goal-leg
caches are exercised too.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.geometry import _compiled
from planner.geometry.avoid import AvoidanceMap
from planner.sim.bench import random_world

coord = st.floats(0.0, 3000.0, allow_nan=False)
angle = st.floats(-math.pi, math.pi, allow_nan=False)


@st.composite
def worlds(draw: st.DrawFn) -> tuple[np.ndarray, ...]:
    zones = []
    for _ in range(draw(st.integers(1, 5))):
        x, y, rad = draw(coord), draw(coord), draw(st.floats(40.0, 400.0))
        zones.append((x, y, rad))
        if draw(st.booleans()):  # an overlapping neighbour
            a, frac = draw(angle), draw(st.floats(0.3, 1.1))
            rad2 = draw(st.floats(40.0, 300.0))
            zones.append(
                (x + frac * (rad + rad2) * math.cos(a), y + frac * (rad + rad2) * math.sin(a), rad2)
            )
    z = np.array(zones)
    n, k = draw(st.integers(1, 4)), draw(st.integers(1, 6))

    def near_edge() -> tuple[float, float]:
        if draw(st.booleans()):
            return draw(coord), draw(coord)
        zi = draw(st.integers(0, z.shape[0] - 1))
        a, gap = draw(angle), draw(st.floats(-20.0, 300.0))
        return (
            z[zi, 0] + (z[zi, 2] + gap) * math.cos(a),
            z[zi, 1] + (z[zi, 2] + gap) * math.sin(a),
        )

    starts = np.array([(*near_edge(), draw(angle)) for _ in range(n)])
    goals = np.array([near_edge() for _ in range(k)])
    r = np.array([draw(st.sampled_from([60.0, 90.0, 150.0])) for _ in range(n)])
    if draw(st.booleans()):
        gth = np.array([[draw(angle) for _ in range(k)] for _ in range(n)])
    else:
        gth = np.array([draw(angle) for _ in range(k)])
    margin = r * draw(st.sampled_from([1.0, 0.5, 1.5]))
    return z, starts, r, goals, gth, margin


def _both(am: AvoidanceMap, *args: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """(numpy reference, compiled) lengths of the same call on the same map."""
    saved = _compiled.ENABLED
    try:
        _compiled.ENABLED = False
        reference = am.lengths(*args)  # type: ignore[arg-type]
    finally:
        _compiled.ENABLED = saved
    return reference, am.lengths(*args)  # type: ignore[arg-type]


def _assert_same(reference: np.ndarray, compiled: np.ndarray) -> None:
    fin = np.isfinite(reference)
    np.testing.assert_array_equal(np.isfinite(compiled), fin)
    np.testing.assert_allclose(compiled[fin], reference[fin], rtol=1e-9, atol=0.0)


def test_the_kernels_are_in_use_unless_switched_off() -> None:
    # numba is a dependency; UAVPLAN_NO_JIT=1 (for benchmarking) selects the numpy path,
    # and then the comparisons below are numpy against numpy.
    if os.environ.get("UAVPLAN_NO_JIT", "") not in ("", "0"):
        assert not _compiled.ENABLED and _compiled.BACKEND == "numpy"
    else:
        assert _compiled.ENABLED, "numba did not import"
        assert _compiled.BACKEND.startswith("numba")


@settings(max_examples=150)
@given(world=worlds())
def test_compiled_lengths_equal_the_numpy_reference(world: tuple[np.ndarray, ...]) -> None:
    z, starts, r, goals, gth, margin = world
    am = AvoidanceMap(z)
    for margin_m in (None, margin):
        reference, compiled = _both(am, starts, r, goals, gth, margin_m)
        _assert_same(reference, compiled)
    # Again on the same map, the starts moved on: the cached graph and legs are reused.
    moved = starts + np.array([35.0, -20.0, 0.3])
    reference, compiled = _both(am, moved, r, goals, gth, None)
    _assert_same(reference, compiled)


def test_compiled_lengths_equal_the_numpy_reference_on_a_bench_mission() -> None:
    # A realistic mission with many detours: three airframes (three graphs), 20 zones.
    w = random_world(12, 40, 20, seed=3)
    vs = w.alive_vehicles()
    starts = np.array([(v.x_m, v.y_m, v.theta_rad) for v in vs])
    r = np.array([v.r_min_m for v in vs])
    goals = np.array([(t.x_m, t.y_m) for t in w.targets])
    gth = np.random.default_rng(3).uniform(-math.pi, math.pi, (len(vs), goals.shape[0]))
    am = AvoidanceMap(w.zone_array)
    reference, compiled = _both(am, starts, r, goals, gth)
    assert np.isfinite(reference).sum() > 0.9 * reference.size
    _assert_same(reference, compiled)


def test_parallel_kernels_equal_the_numpy_reference(monkeypatch: pytest.MonkeyPatch) -> None:
    # The parallel kernels run from PARALLEL_MIN_PAIRS (DETOUR_PARALLEL_MIN_PAIRS) pairs
    # on; with the thresholds at 0 they run on this small mission too, and give the
    # reference's lengths (and so the serial kernels' ones).
    monkeypatch.setattr(_compiled, "PARALLEL_MIN_PAIRS", 0)
    monkeypatch.setattr(_compiled, "DETOUR_PARALLEL_MIN_PAIRS", 0)
    w = random_world(10, 30, 12, seed=5)
    vs = w.alive_vehicles()
    starts = np.array([(v.x_m, v.y_m, v.theta_rad) for v in vs])
    r = np.array([v.r_min_m for v in vs])
    goals = np.array([(t.x_m, t.y_m) for t in w.targets])
    shared = np.random.default_rng(5).uniform(-math.pi, math.pi, goals.shape[0])
    am = AvoidanceMap(w.zone_array)
    for gth in (shared, np.tile(shared, (len(vs), 1)) + np.arange(len(vs))[:, None] * 0.1):
        reference, compiled = _both(am, starts, r, goals, gth)
        assert np.isfinite(reference).sum() > 0.9 * reference.size
        _assert_same(reference, compiled)


@settings(max_examples=100)
@given(world=worlds())
def test_paths_with_the_kernels_equal_the_numpy_paths(world: tuple[np.ndarray, ...]) -> None:
    # `path` takes the compiled first pass for infeasible pairs and safe direct words:
    # the same SafePath as the numpy code, or None where it gives None.
    z, starts, r, goals, gth, _ = world
    am = AvoidanceMap(z)
    for i in range(starts.shape[0]):
        for j in range(goals.shape[0]):
            th = float(gth[i, j] if gth.ndim == 2 else gth[j])
            args = (starts[i], float(r[i]), goals[j], th)
            saved = _compiled.ENABLED
            try:
                _compiled.ENABLED = False
                reference = am.path(*args)
            finally:
                _compiled.ENABLED = saved
            fast = am.path(*args)
            assert (fast is None) == (reference is None)
            if fast is not None and reference is not None:
                assert fast.primitives == reference.primitives
