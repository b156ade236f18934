"""A new path's zone check (defence in depth) may skip the exact test only when it is clear.

The planner samples a new path every step metres for tracking; when every
sample is farther than step / 2 + 1 m from every zone the path cannot touch
one (each point is within step / 2 of a sample), otherwise the exact
`min_clearance_m` decides. Here: on real safe paths, and on the same paths with
a small zone dropped anywhere on them (between samples too), the quick
answer is never "clear" for a path that touches a zone.
"""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.geometry.avoid import AvoidanceMap
from planner.tracks import _clear_track, _samples_clear, _Track


def zones_for(rng: np.random.Generator) -> np.ndarray:
    m = int(rng.integers(1, 5))
    return np.column_stack(
        [rng.uniform(1500, 4500, m), rng.uniform(1500, 4500, m), rng.uniform(150, 500, m)]
    )


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(0.0, 1.0))
def test_quick_clear_never_accepts_a_path_through_a_zone(seed, where) -> None:
    rng = np.random.default_rng(seed)
    zones = zones_for(rng)
    amap = AvoidanceMap(zones)
    start = (float(rng.uniform(0, 300)), float(rng.uniform(0, 300)), float(rng.uniform(-3, 3)))
    goal = (float(rng.uniform(5500, 6000)), float(rng.uniform(5500, 6000)))
    path = amap.path(start, 80.0, goal, float(rng.uniform(-3, 3)), None)
    if path is None:
        return
    speed = 25.0
    step = _Track.step_for(speed)
    x, y, _ = (np.asarray(a) for a in path.sample(step))
    if _samples_clear(x, y, step, zones):
        assert float(path.min_clearance_m(zones)) >= 0.0
    assert _clear_track(path, zones, 0.0, speed) is not None  # a safe path stays usable
    # A 3 m zone on the path, anywhere (also half-way between two samples): refused.
    s = where * float(path.length_m)
    px, py, _ = (float(np.asarray(a).ravel()[0]) for a in path.pose_at([s]))
    blocked = np.vstack([zones, [px, py, 3.0]])
    assert not _samples_clear(x, y, step, blocked)
    assert float(path.min_clearance_m(blocked)) < 0.0
    assert _clear_track(path, blocked, 0.0, speed) is None
