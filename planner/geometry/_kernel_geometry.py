"""Scalar geometry of the ETA kernels (planner.geometry._kernels): Dubins words and clearances.

Written by hand for numba (no library computes these per pair in compiled code); each
function mirrors, scalar by scalar, the numpy function of planner.geometry.primitives,
planner.geometry.dubins, planner.geometry.avoid or planner.geometry.tangent_graph named
in its docstring, except
the pre-checks of `_word_is_safe`, which only skip work the exact check would clear.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

TWO_PI = 2.0 * math.pi
HALF_PI = math.pi / 2.0
ANGLE_EPS = 1e-9
TOL_M = 1e-6
SWEEP_TOL_RAD = 1e-9
FREE_MARGIN_RAD = 1e-9
INF = np.inf

_KAPPA = np.array(
    [[1.0, 0.0, 1.0], [1.0, 0.0, -1.0], [-1.0, 0.0, 1.0], [-1.0, 0.0, -1.0],
     [-1.0, 1.0, -1.0], [1.0, -1.0, 1.0]]
)  # fmt: skip
"""Curvature sign of each word's segments (WORDS order: LSL LSR RSL RSR RLR LRL)."""


@njit(cache=True)
def _mod2pi(a: float) -> float:
    """geometry.mod2pi."""
    m = a - TWO_PI * math.floor(a / TWO_PI)
    if m > TWO_PI - ANGLE_EPS or m < 0.0:
        return 0.0
    return m


@njit(cache=True)
def _relaxed(c: float, m: float) -> float:
    """tangent_graph.relaxed_margin."""
    if c >= m:
        return m
    return max(0.5 * c, 2.0 * c - m)


@njit(cache=True)
def _seg_dist(ax: float, ay: float, bx: float, by: float, px: float, py: float) -> float:
    """geometry.segment_point_distance."""
    ux, uy = bx - ax, by - ay
    wx, wy = px - ax, py - ay
    den = ux * ux + uy * uy
    t = (wx * ux + wy * uy) / (den if den > 0.0 else 1.0)
    t = min(max(t, 0.0), 1.0)
    return math.hypot(wx - t * ux, wy - t * uy)


@njit(cache=True)
def _arc_dist(
    ox: float, oy: float, rho: float, phi0: float, sw: float, px: float, py: float
) -> float:
    """geometry.arc_point_distance."""
    dx, dy = px - ox, py - oy
    dist_o = math.hypot(dx, dy)
    ang = math.atan2(dy, dx)
    rel = (ang - phi0) % TWO_PI if sw >= 0.0 else (phi0 - ang) % TWO_PI
    if rel <= abs(sw) or abs(sw) >= TWO_PI or dist_o == 0.0:
        return abs(dist_o - rho)
    phi1 = phi0 + sw
    d0 = math.hypot(dx - rho * math.cos(phi0), dy - rho * math.sin(phi0))
    d1 = math.hypot(dx - rho * math.cos(phi1), dy - rho * math.sin(phi1))
    return min(d0, d1)


@njit(cache=True)
def _bitangent(
    c1x: float, c1y: float, r1: float, d1: float, c2x: float, c2y: float, r2: float, d2: float
) -> tuple[float, float, float, float]:
    """geometry.bitangent: (psi, length or NaN, phi1, phi2)."""
    vx, vy = c2x - c1x, c2y - c1y
    k = d1 * r1 - d2 * r2
    dist2 = vx * vx + vy * vy
    l2 = dist2 - k * k
    tol = 1e-12 * max(dist2, 1.0)
    length = math.sqrt(max(l2, 0.0)) if l2 >= -tol else np.nan
    psi = math.atan2(vy, vx) + math.atan2(k, 1.0 if math.isnan(length) else length)
    return psi, length, psi - d1 * HALF_PI, psi - d2 * HALF_PI


@njit(cache=True)
def _free_sweep(phi: float, d: float, bc: np.ndarray, bh: np.ndarray) -> float:
    """geometry.free_sweep over one row of blocked intervals."""
    ext = TWO_PI
    for i in range(bc.size):
        h = bh[i]
        if not h > FREE_MARGIN_RAD:
            continue
        hs = max(h - FREE_MARGIN_RAD, 0.0)
        entry = bc[i] - d * hs
        to_entry = (d * (entry - phi)) % TWO_PI
        inside = (d * (phi - entry)) % TWO_PI < 2.0 * hs
        v = 0.0 if (inside or h >= math.pi) else to_entry
        ext = min(ext, v)
    return ext


@njit(cache=True)
def _csc(
    w: int,
    x0: float,
    y0: float,
    th0: float,
    s0: float,
    c0: float,
    x1: float,
    y1: float,
    th1: float,
    s1: float,
    c1: float,
    r: float,
    out: np.ndarray,
) -> None:
    """Segments of CSC word w (0-3: LSL LSR RSL RSR) into out[w]; inf where absent."""
    d0 = 1.0 if w < 2 else -1.0
    d1 = 1.0 if w % 2 == 0 else -1.0
    ax, ay = x0 - d0 * r * s0, y0 + d0 * r * c0
    bx, by = x1 - d1 * r * s1, y1 + d1 * r * c1
    psi, length, _, _ = _bitangent(ax, ay, r, d0, bx, by, r, d1)
    if math.isnan(length):
        out[w, 0] = out[w, 1] = out[w, 2] = INF
        return
    if d0 == d1 and math.hypot(bx - ax, by - ay) <= 1e-9 * max(r, 1.0):
        psi = th0
    out[w, 0] = r * _mod2pi(d0 * (psi - th0))
    out[w, 1] = length
    out[w, 2] = r * _mod2pi(d1 * (th1 - psi))


@njit(cache=True)
def _ccc(
    w: int,
    x0: float,
    y0: float,
    th0: float,
    s0: float,
    c0: float,
    x1: float,
    y1: float,
    th1: float,
    s1: float,
    c1: float,
    r: float,
    out: np.ndarray,
) -> None:
    """Segments of CCC word w (4: RLR, 5: LRL) into out[w]; inf where absent."""
    out[w, 0] = out[w, 1] = out[w, 2] = INF
    d = -1.0 if w == 4 else 1.0
    ax, ay = x0 - d * r * s0, y0 + d * r * c0
    bx, by = x1 - d * r * s1, y1 + d * r * c1
    vx, vy = bx - ax, by - ay
    dist = math.hypot(vx, vy)
    if not dist <= 4.0 * r:
        return
    gamma = math.atan2(vy, vx)
    delta = math.acos(min(max(dist / (4.0 * r), -1.0), 1.0))
    best = INF
    for sign in (1.0, -1.0):
        a01 = gamma + sign * delta
        mx = ax + 2.0 * r * math.cos(a01)
        my = ay + 2.0 * r * math.sin(a01)
        a12 = math.atan2(by - my, bx - mx)
        h1 = a01 + d * HALF_PI
        h2 = a12 - d * HALF_PI
        t = r * _mod2pi(d * (h1 - th0))
        u = r * _mod2pi(-d * (h2 - h1))
        q = r * _mod2pi(d * (th1 - h2))
        if t + u + q < best:
            best = t + u + q
            out[w, 0], out[w, 1], out[w, 2] = t, u, q


@njit(cache=True)
def _one_word(
    w: int, x0: float, y0: float, th0: float, x1: float, y1: float, th1: float, r: float,
    out: np.ndarray,
) -> None:  # fmt: skip
    """Segments of word w alone into out[w] (the same values `_word_segments` gives)."""
    s0, c0, s1, c1 = math.sin(th0), math.cos(th0), math.sin(th1), math.cos(th1)
    if w < 4:
        _csc(w, x0, y0, th0, s0, c0, x1, y1, th1, s1, c1, r, out)
    else:
        _ccc(w, x0, y0, th0, s0, c0, x1, y1, th1, s1, c1, r, out)


@njit(cache=True)
def _word_segments(
    x0: float, y0: float, th0: float, x1: float, y1: float, th1: float, r: float, out: np.ndarray
) -> None:
    """dubins.dubins_word_segments for one pair into out (6, 3); inf where absent."""
    s0, c0, s1, c1 = math.sin(th0), math.cos(th0), math.sin(th1), math.cos(th1)
    for w in range(4):
        _csc(w, x0, y0, th0, s0, c0, x1, y1, th1, s1, c1, r, out)
    for w in range(4, 6):
        _ccc(w, x0, y0, th0, s0, c0, x1, y1, th1, s1, c1, r, out)


@njit(cache=True)
def _advance(x: float, y: float, th: float, k: float, s: float) -> tuple[float, float, float]:
    """dubins.advance."""
    th1 = th + k * s
    if abs(k) < 1e-15:
        ex, ey = x + s * math.cos(th), y + s * math.sin(th)
    else:
        ex = x + (math.sin(th1) - math.sin(th)) / k
        ey = y - (math.cos(th1) - math.cos(th)) / k
    return ex, ey, (th1 + math.pi) % TWO_PI - math.pi


@njit(cache=True)
def _word_pieces(
    x: float, y: float, th: float, r: float, w: int, seg: np.ndarray, geo: np.ndarray
) -> None:
    """The three pieces of a word into geo (3, 7): start x, y, theta, end x, y, and for an
    arc its centre x, y (computed once per word, then checked against each zone)."""
    px, py, pth = x, y, th
    for j in range(3):
        sgn = _KAPPA[w, j]
        ex, ey, eth = _advance(px, py, pth, sgn / r, seg[j])
        geo[j, 0], geo[j, 1], geo[j, 2], geo[j, 3], geo[j, 4] = px, py, pth, ex, ey
        if sgn != 0.0:
            geo[j, 5] = px - sgn * r * math.sin(pth)
            geo[j, 6] = py + sgn * r * math.cos(pth)
        px, py, pth = ex, ey, eth


@njit(cache=True)
def _word_clear(
    geo: np.ndarray, r: float, w: int, seg: np.ndarray, zx: float, zy: float, need: float
) -> float:
    """avoid._word_clearance for one (word, zone) check, on the word's pieces geo."""
    worst = INF
    for j in range(3):
        sgn = _KAPPA[w, j]
        if sgn == 0.0:
            worst = min(worst, _seg_dist(geo[j, 0], geo[j, 1], geo[j, 3], geo[j, 4], zx, zy) - need)
        else:
            cx, cy = geo[j, 5], geo[j, 6]
            ring = abs(math.hypot(cx - zx, cy - zy) - r) - need
            if ring >= 0.0:
                worst = min(worst, ring)
            else:
                phi0 = geo[j, 2] - sgn * HALF_PI
                cl = _arc_dist(cx, cy, r, phi0, sgn * seg[j] / r, zx, zy) - need
                worst = min(worst, cl)
    return worst


@njit(cache=True)
def _word_is_safe(
    x: float,
    y: float,
    th: float,
    gx: float,
    gy: float,
    gth: float,
    r: float,
    m: float,
    w: int,
    seg: np.ndarray,
    length: float,
    zones: np.ndarray,
    ds: np.ndarray,
    dg: np.ndarray,
    cs: np.ndarray,
    cg: np.ndarray,
    geo: np.ndarray,
) -> bool:
    """The word keeps the required clearance from every zone inside its reach ellipse.

    Before the exact check, a zone is passed over when the word's capsule keeps
    the clearance: a CSC word lies within r of the segment joining its first and
    last turning centres, a CCC word within 3 r (its middle centre is 2 r from
    both). That only skips zones the exact check would clear, so the verdict is
    the numpy reference's, for far fewer exact checks on long paths.
    """
    d0, d1 = _KAPPA[w, 0], _KAPPA[w, 2]
    ax, ay = x - d0 * r * math.sin(th), y + d0 * r * math.cos(th)
    bx, by = gx - d1 * r * math.sin(gth), gy + d1 * r * math.cos(gth)
    width = r if w < 4 else 3.0 * r
    # A CSC word's tangent points without trigonometry: the tangent direction is
    # (B - A) turned by atan2(k, l), the bitangent's angle (see _bitangent).
    vx, vy = bx - ax, by - ay
    d2 = vx * vx + vy * vy
    k = d0 * r - d1 * r
    fast = w < 4 and d2 > (1e-6 * r) ** 2 and d2 >= k * k
    if fast:
        ln = math.sqrt(d2 - k * k)
        ux, uy = (vx * ln - vy * k) / d2, (vy * ln + vx * k) / d2
        t1x, t1y = ax + d0 * r * uy, ay - d0 * r * ux
        t2x, t2y = bx + d1 * r * uy, by - d1 * r * ux
    pieces = False
    for z in range(zones.shape[0]):
        if not ds[z] + dg[z] <= length + 2.0 * (zones[z, 2] + m):
            continue
        need = zones[z, 2] + min(_relaxed(cs[z], m), _relaxed(cg[z], m))
        zx, zy = zones[z, 0], zones[z, 1]
        if _seg_dist(ax, ay, bx, by, zx, zy) - width - need >= 0.0:
            continue
        if fast:
            # The straight piece exactly; the arcs cleared at once when the zone keeps
            # the clearance from both whole turning circles (the exact check's own test).
            if _seg_dist(t1x, t1y, t2x, t2y, zx, zy) - need < -TOL_M:
                return False
            if (
                abs(math.hypot(ax - zx, ay - zy) - r) - need >= 0.0
                and abs(math.hypot(bx - zx, by - zy) - r) - need >= 0.0
            ):
                continue
        if not pieces:
            _word_pieces(x, y, th, r, w, seg, geo)  # scratch (3, 7), filled on first need
            pieces = True
        if _word_clear(geo, r, w, seg, zx, zy, need) < -TOL_M:
            return False
    return True


@njit(cache=True)
def _loiter_clear(gx: float, gy: float, th: float, r: float, zones: np.ndarray) -> bool:
    """avoid._loiter_rows for one goal pose: the left or the right circle clear of all zones."""
    for d in (1.0, -1.0):
        cx = gx - d * r * math.sin(th)
        cy = gy + d * r * math.cos(th)
        gap = INF
        for z in range(zones.shape[0]):
            gap = min(gap, math.hypot(cx - zones[z, 0], cy - zones[z, 1]) - zones[z, 2] - r)
        if gap > TOL_M:
            return True
    return False
