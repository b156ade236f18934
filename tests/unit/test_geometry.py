"""Circle primitives, checked against dense sampling (an independent brute force)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.geometry.primitives import (
    TWO_PI,
    arc_point_distance,
    bitangent,
    circle_overlap_interval,
    free_sweep,
    mod2pi,
    point_clearance,
    points_in_circles,
    segment_intersects_circle,
    segment_point_distance,
)

ZONES = np.array([[0.0, 0.0, 100.0], [500.0, 0.0, 50.0]])


def test_point_clearance_and_inside_are_batched() -> None:
    px = np.array([[0.0, 150.0, 500.0]])
    cl = point_clearance(px, np.zeros_like(px), ZONES)
    assert cl.shape == (1, 3, 2)
    assert cl[0, 0, 0] == -100.0
    assert cl[0, 1, 0] == pytest.approx(50.0)
    assert cl[0, 2, 1] == -50.0
    assert points_in_circles(px, np.zeros_like(px), ZONES)[0, :, 0].tolist() == [True, False, False]


def test_segment_distance_matches_sampling() -> None:
    rng = np.random.default_rng(0)
    a, b, p = rng.uniform(-100, 100, (3, 200, 2))
    d = segment_point_distance(a[:, 0], a[:, 1], b[:, 0], b[:, 1], p[:, 0], p[:, 1])
    t = np.linspace(0, 1, 20001)[:, None]
    pts = a[None] + t[..., None] * (b - a)[None]
    brute = np.hypot(pts[..., 0] - p[:, 0], pts[..., 1] - p[:, 1]).min(axis=0)
    np.testing.assert_allclose(d, brute, atol=1e-2)
    assert (d <= brute + 1e-9).all()


def test_segment_tangent_to_circle_does_not_intersect_but_secant_does() -> None:
    assert not segment_intersects_circle(-200, 100, 200, 100, 0, 0, 100)
    assert segment_intersects_circle(-200, 99, 200, 99, 0, 0, 100)
    assert not segment_intersects_circle(-200, 99, -150, 99, 0, 0, 100)  # stops short


def test_arc_distance_matches_sampling_both_directions() -> None:
    rng = np.random.default_rng(1)
    n = 300
    o = rng.uniform(-50, 50, (n, 2))
    rho = rng.uniform(5, 80, n)
    phi0 = rng.uniform(-math.pi, math.pi, n)
    sweep = rng.uniform(-TWO_PI, TWO_PI, n)
    p = rng.uniform(-150, 150, (n, 2))
    d = arc_point_distance(o[:, 0], o[:, 1], rho, phi0, sweep, p[:, 0], p[:, 1])
    u = np.linspace(0, 1, 20001)[:, None]
    ang = phi0 + u * sweep
    xs, ys = o[:, 0] + rho * np.cos(ang), o[:, 1] + rho * np.sin(ang)
    brute = np.hypot(xs - p[:, 0], ys - p[:, 1]).min(axis=0)
    np.testing.assert_allclose(d, brute, atol=2e-2)
    assert (d <= brute + 1e-9).all()


@pytest.mark.parametrize("d1", [1.0, -1.0])
@pytest.mark.parametrize("d2", [1.0, -1.0])
def test_bitangent_leaves_and_joins_the_directed_circles(d1: float, d2: float) -> None:
    c1, r1, c2, r2 = (0.0, 0.0), 30.0, (200.0, 80.0), 50.0
    psi, length, phi1, phi2 = bitangent(*c1, r1, d1, *c2, r2, d2)
    p1 = np.array(c1) + r1 * np.array([math.cos(phi1), math.sin(phi1)])
    p2 = np.array(c2) + r2 * np.array([math.cos(phi2), math.sin(phi2)])
    u = np.array([math.cos(psi), math.sin(psi)])
    np.testing.assert_allclose(p1 + float(length) * u, p2, atol=1e-9)
    # Heading at polar angle phi on a circle turning d is phi + d pi/2.
    assert math.remainder(float(phi1) + d1 * math.pi / 2 - float(psi), TWO_PI) == pytest.approx(0)
    assert math.remainder(float(phi2) + d2 * math.pi / 2 - float(psi), TWO_PI) == pytest.approx(0)


def test_bitangent_absent_for_nested_circles() -> None:
    _, length, _, _ = bitangent(0, 0, 100, 1.0, 10, 0, 20, -1.0)
    assert np.isnan(length)


def test_free_sweep_matches_sampled_blocking() -> None:
    rng = np.random.default_rng(2)
    ox, oy, rho = 0.0, 0.0, 100.0
    zones = np.array([[120.0, 0.0, 40.0], [-60.0, 90.0, 30.0], [0.0, -100.0, 10.0]])
    c, h = circle_overlap_interval(ox, oy, rho, zones[:, 0], zones[:, 1], zones[:, 2])
    for _ in range(20):
        phi = rng.uniform(-math.pi, math.pi)
        for d in (1.0, -1.0):
            ext = float(free_sweep(phi, d, c, h))
            ang = phi + d * np.linspace(0, TWO_PI, 50001)
            cl = point_clearance(rho * np.cos(ang), rho * np.sin(ang), zones).min(axis=-1)
            blocked = np.nonzero(cl < -1e-6)[0]
            brute = TWO_PI if blocked.size == 0 else TWO_PI * blocked[0] / 50000
            assert ext == pytest.approx(brute, abs=1e-3)


def test_mod2pi_snaps_full_turns() -> None:
    assert mod2pi(-1e-12) == 0.0
    assert mod2pi(TWO_PI) == 0.0
    assert mod2pi(-math.pi / 2) == pytest.approx(1.5 * math.pi)


def test_overlap_of_circles_with_nearly_coincident_centres_is_total_without_warnings() -> None:
    # A subnormal centre distance overflows the cosine rule; the interval must still come
    # out (concentric, the smaller circle wholly inside: half width pi) and the run warns
    # nothing (warnings are errors in this suite).
    c, h = circle_overlap_interval(0.0, 0.0, 40.0, 0.0, 5e-324, 41.0)
    assert np.isfinite(c) and h == pytest.approx(np.pi)
    c, h = circle_overlap_interval(0.0, 0.0, 40.0, 0.0, 5e-324, 40.0)
    assert np.isfinite(c) and 0.0 <= h <= np.pi
