"""Vectorised circle geometry: points, segments and arcs against circular zones.

Every function broadcasts its arguments with numpy (STYLE 6), so one call checks
all vehicle/target pairs against all zones. Circles are given as centre and
radius arrays; an (M, 3) zone table is `(x_m, y_m, radius_m)` per row.

Arcs are described by their centre, radius `rho`, the polar angle `phi0` of the
arc's first point around the centre, and a signed `sweep` (radians, positive =
counter-clockwise). Directed circles carry `d = +1` for a counter-clockwise
(left-turn) circle and `d = -1` for a clockwise (right-turn) one.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

F64 = NDArray[np.float64]
TWO_PI = 2.0 * np.pi
ANGLE_EPS = 1e-9
"""Angles within this of a full turn are snapped to 0 (a full turn is the same pose)."""


def f64(a: ArrayLike) -> F64:
    return np.asarray(a, dtype=np.float64)


def nan_to(a: ArrayLike, value: float) -> F64:
    """NaNs replaced by value (a fast np.nan_to_num for the one case we need)."""
    x = f64(a)
    return np.asarray(np.where(np.isnan(x), value, x), dtype=np.float64)


def mod2pi(angle_rad: ArrayLike) -> F64:
    """Wrap to [0, 2 pi), snapping values within ANGLE_EPS of 2 pi to 0."""
    a = f64(angle_rad)
    m = a - TWO_PI * np.floor(a / TWO_PI)
    # Rounding can land exactly on 2 pi (or a hair below 0); both mean no turn.
    return np.asarray(np.where((m > TWO_PI - ANGLE_EPS) | (m < 0.0), 0.0, m), dtype=np.float64)


def point_clearance(px: ArrayLike, py: ArrayLike, zones: ArrayLike) -> F64:
    """Distance from points to each zone's edge (negative inside), shape (..., M)."""
    z = f64(zones).reshape(-1, 3)
    x = f64(px)[..., None]
    y = f64(py)[..., None]
    return np.asarray(np.hypot(x - z[:, 0], y - z[:, 1]) - z[:, 2], dtype=np.float64)


def points_in_circles(px: ArrayLike, py: ArrayLike, zones: ArrayLike) -> NDArray[np.bool_]:
    """True where a point lies strictly inside a zone, shape (..., M)."""
    return np.asarray(point_clearance(px, py, zones) < 0.0)


def segment_point_distance(
    ax: ArrayLike, ay: ArrayLike, bx: ArrayLike, by: ArrayLike, px: ArrayLike, py: ArrayLike
) -> F64:
    """Shortest distance from points P to segments AB (broadcast)."""
    ax_, ay_ = f64(ax), f64(ay)
    ux, uy = f64(bx) - ax_, f64(by) - ay_
    wx, wy = f64(px) - ax_, f64(py) - ay_
    den = ux * ux + uy * uy
    t = np.clip((wx * ux + wy * uy) / np.where(den > 0.0, den, 1.0), 0.0, 1.0)
    return np.asarray(np.hypot(wx - t * ux, wy - t * uy), dtype=np.float64)


def segment_circle_clearance(
    ax: ArrayLike,
    ay: ArrayLike,
    bx: ArrayLike,
    by: ArrayLike,
    cx: ArrayLike,
    cy: ArrayLike,
    cr: ArrayLike,
) -> F64:
    """Minimum over segment AB of (distance to circle centre - radius); < 0 means it enters."""
    return segment_point_distance(ax, ay, bx, by, cx, cy) - f64(cr)


def segment_intersects_circle(
    ax: ArrayLike,
    ay: ArrayLike,
    bx: ArrayLike,
    by: ArrayLike,
    cx: ArrayLike,
    cy: ArrayLike,
    cr: ArrayLike,
) -> NDArray[np.bool_]:
    """True where segment AB passes strictly inside the circle."""
    return np.asarray(segment_circle_clearance(ax, ay, bx, by, cx, cy, cr) < 0.0)


def arc_point_distance(
    ox: ArrayLike,
    oy: ArrayLike,
    rho: ArrayLike,
    phi0: ArrayLike,
    sweep: ArrayLike,
    px: ArrayLike,
    py: ArrayLike,
) -> F64:
    """Shortest distance from points P to arcs (centre O, radius rho, from phi0 by sweep).

    If P's polar angle around O falls within the swept range, the nearest arc point
    is radial (distance |OP - rho|); otherwise it is one of the two end points.
    """
    ox_, oy_, rho_, phi0_, sw = f64(ox), f64(oy), f64(rho), f64(phi0), f64(sweep)
    dx, dy = f64(px) - ox_, f64(py) - oy_
    dist_o = np.hypot(dx, dy)
    ang = np.arctan2(dy, dx)
    # Angle of P measured from the arc's start, in the sweep's direction.
    rel = np.mod(np.where(sw >= 0.0, ang - phi0_, phi0_ - ang), TWO_PI)
    inside = (rel <= np.abs(sw)) | (np.abs(sw) >= TWO_PI) | (dist_o == 0.0)
    radial = np.abs(dist_o - rho_)
    phi1 = phi0_ + sw
    d0 = np.hypot(dx - rho_ * np.cos(phi0_), dy - rho_ * np.sin(phi0_))
    d1 = np.hypot(dx - rho_ * np.cos(phi1), dy - rho_ * np.sin(phi1))
    return np.asarray(np.where(inside, radial, np.minimum(d0, d1)), dtype=np.float64)


def arc_circle_clearance(
    ox: ArrayLike,
    oy: ArrayLike,
    rho: ArrayLike,
    phi0: ArrayLike,
    sweep: ArrayLike,
    cx: ArrayLike,
    cy: ArrayLike,
    cr: ArrayLike,
) -> F64:
    """Minimum over the arc of (distance to circle centre - radius); < 0 means it enters."""
    return arc_point_distance(ox, oy, rho, phi0, sweep, cx, cy) - f64(cr)


def arc_intersects_circle(
    ox: ArrayLike,
    oy: ArrayLike,
    rho: ArrayLike,
    phi0: ArrayLike,
    sweep: ArrayLike,
    cx: ArrayLike,
    cy: ArrayLike,
    cr: ArrayLike,
) -> NDArray[np.bool_]:
    """True where the arc passes strictly inside the circle."""
    return np.asarray(arc_circle_clearance(ox, oy, rho, phi0, sweep, cx, cy, cr) < 0.0)


def turning_centres(
    x: ArrayLike, y: ArrayLike, theta: ArrayLike, r: ArrayLike, d: ArrayLike
) -> tuple[F64, F64]:
    """Centre of the turning circle of radius r on side d (+1 left, -1 right) of a pose."""
    th, rr, dd = f64(theta), f64(r), f64(d)
    return f64(x) - dd * rr * np.sin(th), f64(y) + dd * rr * np.cos(th)


def bitangent(
    c1x: ArrayLike,
    c1y: ArrayLike,
    r1: ArrayLike,
    d1: ArrayLike,
    c2x: ArrayLike,
    c2y: ArrayLike,
    r2: ArrayLike,
    d2: ArrayLike,
) -> tuple[F64, F64, F64, F64]:
    """The tangent line leaving directed circle 1 and joining directed circle 2.

    A vehicle turning on circle 1 (direction d1) leaves it along a straight line
    with heading `psi` and arrives tangentially on circle 2 turning in direction d2.
    With k = d1 r1 - d2 r2 and D the centre distance, the line's length is
    sqrt(D^2 - k^2) and psi = atan2(v) + atan2(k, L). Returns (psi, length,
    phi1, phi2): heading, length (NaN when no such tangent exists, D < |k|) and
    the polar angles of the tangent points on circles 1 and 2.
    """
    vx, vy = f64(c2x) - f64(c1x), f64(c2y) - f64(c1y)
    k = f64(d1) * f64(r1) - f64(d2) * f64(r2)
    dist2 = vx * vx + vy * vy
    l2 = dist2 - k * k
    # Internally tangent circles (l2 ~ 0 but slightly negative) still have a tangent.
    tol = 1e-12 * np.maximum(dist2, 1.0)
    length = np.where(l2 >= -tol, np.sqrt(np.maximum(l2, 0.0)), np.nan)
    psi = np.arctan2(vy, vx) + np.arctan2(k, nan_to(length, 1.0))
    phi1 = psi - f64(d1) * (np.pi / 2.0)
    phi2 = psi - f64(d2) * (np.pi / 2.0)
    return np.asarray(psi), np.asarray(length), np.asarray(phi1), np.asarray(phi2)


def circle_overlap_interval(
    ox: ArrayLike, oy: ArrayLike, rho: ArrayLike, cx: ArrayLike, cy: ArrayLike, cr: ArrayLike
) -> tuple[F64, F64]:
    """The part of circle (O, rho) strictly inside circle (C, cr), as (centre angle, half width).

    Half width is 0 when the circles do not overlap (nothing blocked) and pi when
    circle O lies wholly inside circle C.
    """
    dx, dy = f64(cx) - f64(ox), f64(cy) - f64(oy)
    dist = np.hypot(dx, dy)
    rho_, cr_ = f64(rho), f64(cr)
    centre = np.arctan2(dy, dx)
    # Coincident or nearly coincident centres (dist 0 or subnormal) give inf or nan here;
    # both are mapped below, so none of the three floating-point warnings applies.
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        cos_h = (dist * dist + rho_ * rho_ - cr_ * cr_) / (2.0 * dist * rho_)
    half = np.arccos(np.clip(np.nan_to_num(cos_h, nan=1.0, posinf=1.0, neginf=-1.0), -1.0, 1.0))
    inside = dist + rho_ <= cr_
    half = np.where(inside, np.pi, np.where(dist >= rho_ + cr_, 0.0, half))
    return np.asarray(centre), np.asarray(half)


def free_sweep(
    phi: ArrayLike, d: ArrayLike, centre: ArrayLike, half: ArrayLike, margin_rad: float = 1e-9
) -> F64:
    """How far (radians) one can sweep from angle phi in direction d before a blocked interval.

    `centre` and `half` are blocked intervals along the last axis (from
    circle_overlap_interval); returns 2 pi when nothing blocks, 0 when phi is inside one.
    """
    ph = f64(phi)[..., None]
    dd = f64(d)[..., None]
    c, h = f64(centre), f64(half)
    active = h > margin_rad
    hs = np.maximum(h - margin_rad, 0.0)
    entry = c - dd * hs
    to_entry = np.mod(dd * (entry - ph), TWO_PI)
    inside = np.mod(dd * (ph - entry), TWO_PI) < 2.0 * hs
    ext = np.where(active, np.where(inside | (h >= np.pi), 0.0, to_entry), TWO_PI)
    if ext.shape[-1] == 0:
        return np.full(ext.shape[:-1], TWO_PI)
    return np.asarray(ext.min(axis=-1), dtype=np.float64)
