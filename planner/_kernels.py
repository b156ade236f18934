"""The numba kernels behind planner._compiled (imported only when numba is available).

Every function mirrors, scalar by scalar, a numpy function of planner.geometry,
planner.dubins, planner.avoid or planner.tangent_graph (named in its
docstring); tests/unit/test_compiled.py checks that both give the same lengths.
"""

from __future__ import annotations

import heapq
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
MEMO = 4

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
def _word_segments(
    x0: float, y0: float, th0: float, x1: float, y1: float, th1: float, r: float, out: np.ndarray
) -> None:
    """dubins.dubins_word_segments for one pair into out (6, 3); inf where absent."""
    for w in range(6):
        for j in range(3):
            out[w, j] = INF
    s0, c0, s1, c1 = math.sin(th0), math.cos(th0), math.sin(th1), math.cos(th1)
    for w in range(4):
        d0 = 1.0 if w < 2 else -1.0
        d1 = 1.0 if w % 2 == 0 else -1.0
        ax, ay = x0 - d0 * r * s0, y0 + d0 * r * c0
        bx, by = x1 - d1 * r * s1, y1 + d1 * r * c1
        psi, length, _, _ = _bitangent(ax, ay, r, d0, bx, by, r, d1)
        if math.isnan(length):
            continue
        if d0 == d1 and math.hypot(bx - ax, by - ay) <= 1e-9 * max(r, 1.0):
            psi = th0
        out[w, 0] = r * _mod2pi(d0 * (psi - th0))
        out[w, 1] = length
        out[w, 2] = r * _mod2pi(d1 * (th1 - psi))
    for w in range(4, 6):
        d = -1.0 if w == 4 else 1.0
        ax, ay = x0 - d * r * s0, y0 + d * r * c0
        bx, by = x1 - d * r * s1, y1 + d * r * c1
        vx, vy = bx - ax, by - ay
        dist = math.hypot(vx, vy)
        if not dist <= 4.0 * r:
            continue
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
def _word_clear(
    x: float,
    y: float,
    th: float,
    r: float,
    w: int,
    seg: np.ndarray,
    zx: float,
    zy: float,
    need: float,
) -> float:
    """avoid._word_clearance for one (word, zone) check."""
    worst = INF
    px, py, pth = x, y, th
    for j in range(3):
        sgn = _KAPPA[w, j]
        ln = seg[j]
        ex, ey, eth = _advance(px, py, pth, sgn / r, ln)
        if sgn == 0.0:
            worst = min(worst, _seg_dist(px, py, ex, ey, zx, zy) - need)
        else:
            cx = px - sgn * r * math.sin(pth)
            cy = py + sgn * r * math.cos(pth)
            ring = abs(math.hypot(cx - zx, cy - zy) - r) - need
            if ring >= 0.0:
                worst = min(worst, ring)
            else:
                cl = _arc_dist(cx, cy, r, pth - sgn * HALF_PI, sgn * ln / r, zx, zy) - need
                worst = min(worst, cl)
        px, py, pth = ex, ey, eth
    return worst


@njit(cache=True)
def _word_is_safe(
    x: float,
    y: float,
    th: float,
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
) -> bool:
    """The word keeps the required clearance from every zone inside its reach ellipse."""
    for z in range(zones.shape[0]):
        if not ds[z] + dg[z] <= length + 2.0 * (zones[z, 2] + m):
            continue
        need = zones[z, 2] + min(_relaxed(cs[z], m), _relaxed(cg[z], m))
        if _word_clear(x, y, th, r, w, seg, zones[z, 0], zones[z, 1], need) < -TOL_M:
            return False
    return True


@njit(cache=True)
def first_pass(
    s: np.ndarray,
    r: np.ndarray,
    m: np.ndarray,
    g: np.ndarray,
    gth: np.ndarray,
    zones: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(length (N, K) with inf where infeasible, unsafe (N, K), word, ds, dg, cs, cg).

    avoid.AvoidanceMap._solve up to the detours: shortest word, feasibility, the
    clearance check of that word.
    """
    n, k, nz = s.shape[0], g.shape[0], zones.shape[0]
    ds = np.empty((n, nz))
    cs = np.empty((n, nz))
    dg = np.empty((k, nz))
    cg = np.empty((k, nz))
    s_ok = np.ones(n, dtype=np.bool_)
    g_ok = np.ones(k, dtype=np.bool_)
    for i in range(n):
        for z in range(nz):
            ds[i, z] = math.hypot(s[i, 0] - zones[z, 0], s[i, 1] - zones[z, 1])
            cs[i, z] = ds[i, z] - zones[z, 2]
            if not cs[i, z] > TOL_M:
                s_ok[i] = False
    for j in range(k):
        for z in range(nz):
            dg[j, z] = math.hypot(g[j, 0] - zones[z, 0], g[j, 1] - zones[z, 1])
            cg[j, z] = dg[j, z] - zones[z, 2]
            if not cg[j, z] > TOL_M:
                g_ok[j] = False
    out = np.full((n, k), INF)
    unsafe = np.zeros((n, k), dtype=np.bool_)
    word = np.zeros((n, k), dtype=np.int64)
    segs = np.empty((6, 3))
    memo_r = np.empty((k, MEMO))
    memo_th = np.empty((k, MEMO))
    memo_ok = np.empty((k, MEMO), dtype=np.int64)
    memo_n = np.zeros(k, dtype=np.int64)
    for i in range(n):
        ri = r[i]
        for j in range(k):
            th1 = gth[i, j]
            if not (s_ok[i] and g_ok[j]):
                continue
            # Loiter: the left or the right goal circle clear of every zone (memoised per
            # goal for the few distinct (r, heading) it is reached with).
            loiter = -1
            for c in range(memo_n[j]):
                if memo_r[j, c] == ri and memo_th[j, c] == th1:
                    loiter = memo_ok[j, c]
                    break
            if loiter < 0:
                loiter = 0
                for d in (1.0, -1.0):
                    cx = g[j, 0] - d * ri * math.sin(th1)
                    cy = g[j, 1] + d * ri * math.cos(th1)
                    gap = INF
                    for z in range(nz):
                        gap = min(
                            gap, math.hypot(cx - zones[z, 0], cy - zones[z, 1]) - zones[z, 2] - ri
                        )
                    if gap > TOL_M:
                        loiter = 1
                c = memo_n[j] % MEMO
                memo_r[j, c], memo_th[j, c], memo_ok[j, c] = ri, th1, loiter
                memo_n[j] = min(memo_n[j] + 1, MEMO)
            if loiter == 0:
                continue
            _word_segments(s[i, 0], s[i, 1], s[i, 2], g[j, 0], g[j, 1], th1, ri, segs)
            best, w_best = INF, 0
            for w in range(6):
                t = segs[w, 0] + segs[w, 1] + segs[w, 2]
                if t < best:
                    best, w_best = t, w
            word[i, j] = w_best
            out[i, j] = best
            if not _word_is_safe(
                s[i, 0], s[i, 1], s[i, 2], ri, m[i], w_best, segs[w_best], best,
                zones, ds[i], dg[j], cs[i], cg[j],
            ):  # fmt: skip
                unsafe[i, j] = True
    return out, unsafe, word, ds, dg, cs, cg


@njit(cache=True)
def _dijkstra(dist: np.ndarray, t_off: np.ndarray, t_dst: np.ndarray, t_w: np.ndarray) -> None:
    """Multi-source shortest costs over the line graph, in place (tangent_graph.relax)."""
    heap = [(0.0, 0)]
    heap.pop()
    for e in range(dist.size):
        if dist[e] < INF:
            heap.append((dist[e], e))
    heapq.heapify(heap)
    while len(heap) > 0:
        d, e = heapq.heappop(heap)
        if d > dist[e]:
            continue
        for t in range(t_off[e], t_off[e + 1]):
            f = t_dst[t]
            nd = d + t_w[t]
            if nd < dist[f]:
                dist[f] = nd
                heapq.heappush(heap, (nd, f))


@njit(cache=True)
def detour_group(
    s: np.ndarray,
    r: float,
    m: float,
    g: np.ndarray,
    zones: np.ndarray,
    uavs: np.ndarray,
    pv: np.ndarray,
    pk: np.ndarray,
    pth: np.ndarray,
    ppose: np.ndarray,
    first_word: np.ndarray,
    ds: np.ndarray,
    dg: np.ndarray,
    cs: np.ndarray,
    cg: np.ndarray,
    cx: np.ndarray,
    cy: np.ndarray,
    rho: np.ndarray,
    odir: np.ndarray,
    cut: np.ndarray,
    cut_ext: np.ndarray,
    block_c: np.ndarray,
    block_h: np.ndarray,
    e_src: np.ndarray,
    e_dep: np.ndarray,
    e_len: np.ndarray,
    e_arr: np.ndarray,
    e_ext: np.ndarray,
    incoming: np.ndarray,
    t_off: np.ndarray,
    t_dst: np.ndarray,
    t_w: np.ndarray,
    leg_off: np.ndarray,
    l_u: np.ndarray,
    l_dep: np.ndarray,
    l_cost: np.ndarray,
    l_x: np.ndarray,
    l_y: np.ndarray,
) -> np.ndarray:
    """Safe lengths (P,) of the unsafe pairs of one (r, m) group: min(detour, direct word).

    Pair p: UAV s[uavs[pv[p]]], goal g[pk[p]] with heading pth[p], whose last legs are
    entries leg_off[ppose[p]] : leg_off[ppose[p] + 1] (tangent_graph.goal_legs).
    tangent_graph.detour_costs, then avoid.AvoidanceMap._direct.
    """
    nv, n_u, n_e, nz = uavs.size, rho.size, e_src.size, zones.shape[0]
    width_in = incoming.shape[1]
    n_a = 2 + width_in
    width = 2 * n_a
    st_cost = np.empty((nv, 2, n_u))
    st_arr = np.empty((nv, 2, n_u))
    st_ext = np.empty((nv, 2, n_u))
    need_v = np.empty(nz)
    ring = np.empty(nz)
    # Start side: start circle d -> orbit u (tangent_graph.start_side).
    for v in range(nv):
        i = uavs[v]
        x, y, th = s[i, 0], s[i, 1], s[i, 2]
        for a in range(2):
            d = 1.0 if a == 0 else -1.0
            scx, scy = x - d * r * math.sin(th), y + d * r * math.cos(th)
            phi_s = th - d * HALF_PI
            for z in range(nz):
                need_v[z] = zones[z, 2] + _relaxed(cs[i, z], m)
                ring[z] = abs(math.hypot(scx - zones[z, 0], scy - zones[z, 1]) - r) - need_v[z]
            for u in range(n_u):
                _, length, dep, arr = _bitangent(scx, scy, r, d, cx[u], cy[u], rho[u], odir[u])
                ok = not math.isnan(length)
                sweep = _mod2pi(d * (dep - phi_s)) if ok else 0.0
                if ok:
                    ax, ay = scx + r * math.cos(dep), scy + r * math.sin(dep)
                    bx, by = cx[u] + rho[u] * math.cos(arr), cy[u] + rho[u] * math.sin(arr)
                    for z in range(nz):
                        need = need_v[z]
                        line = _seg_dist(ax, ay, bx, by, zones[z, 0], zones[z, 1])
                        if not line - need >= -TOL_M:
                            ok = False
                            break
                        if ring[z] >= 0.0:
                            continue  # the whole start circle keeps its clearance
                        arc = _arc_dist(scx, scy, r, phi_s, d * sweep, zones[z, 0], zones[z, 1])
                        if not arc - need >= -TOL_M:
                            ok = False
                            break
                if ok:
                    st_cost[v, a, u] = r * sweep + length
                    st_arr[v, a, u] = _mod2pi(arr)
                else:
                    st_cost[v, a, u] = INF
                    st_arr[v, a, u] = cut[u]
                st_ext[v, a, u] = _free_sweep(st_arr[v, a, u], odir[u], block_c[u], block_h[u])
    # First zone-zone edge, then the line graph.
    dist = np.full((nv, n_e), INF)
    for v in range(nv):
        for f in range(n_e):
            uf = e_src[f]
            for a in range(2):
                sw = _mod2pi(odir[uf] * (e_dep[f] - st_arr[v, a, uf]))
                if sw <= st_ext[v, a, uf] + SWEEP_TOL_RAD:
                    c0 = st_cost[v, a, uf] + rho[uf] * sw + e_len[f]
                    if c0 < dist[v, f]:
                        dist[v, f] = c0
        _dijkstra(dist[v], t_off, t_dst, t_w)
    # Arrivals on each orbit, each also one turn earlier, in position order; eff scan.
    pos2 = np.empty((nv, n_u, width))
    ext2 = np.empty((nv, n_u, width))
    eff = np.empty((nv, n_u, width))
    row_min = np.full((nv, n_u), INF)
    a_pos = np.empty(width)
    a_cost = np.empty(width)
    a_ext = np.empty(width)
    for v in range(nv):
        for u in range(n_u):
            for a in range(n_a):
                if a < 2:
                    c, ang, ex = st_cost[v, a, u], st_arr[v, a, u], st_ext[v, a, u]
                elif incoming[u, a - 2] >= 0:
                    e = incoming[u, a - 2]
                    c, ang, ex = dist[v, e], e_arr[e], e_ext[e]
                else:
                    c, ang, ex = INF, cut[u], cut_ext[u]
                p = _mod2pi(odir[u] * (ang - cut[u]))
                a_pos[a], a_cost[a], a_ext[a] = p - TWO_PI, c, ex
                a_pos[n_a + a], a_cost[n_a + a], a_ext[n_a + a] = p, c, ex
            order = np.argsort(a_pos, kind="mergesort")
            prev = 0
            for jj in range(width):
                j = order[jj]
                pos2[v, u, jj] = a_pos[j]
                ext2[v, u, jj] = a_ext[j]
                val = a_cost[j]
                if jj > 0:
                    step = rho[u] * (a_pos[j] - a_pos[prev])
                    if not (a_pos[prev] + a_ext[prev] >= a_pos[j] - SWEEP_TOL_RAD):
                        step = INF
                    val = min(val, eff[v, u, jj - 1] + step)
                eff[v, u, jj] = val
                row_min[v, u] = min(row_min[v, u], val)
                prev = j
    # Per pair: the goal legs, pruned by their lower bounds; then the direct words.
    n_p = pv.size
    out = np.empty(n_p)
    segs = np.empty((6, 3))
    lens = np.empty(6)
    max_legs = 0
    for pose in range(leg_off.size - 1):
        max_legs = max(max_legs, leg_off[pose + 1] - leg_off[pose])
    lbs = np.empty(max_legs)
    for p in range(n_p):
        v = pv[p]
        i = uavs[v]
        sx, sy = s[i, 0], s[i, 1]
        best = INF
        pose = ppose[p]
        l0, l1 = leg_off[pose], leg_off[pose + 1]
        # Lower bounds (straight line to the departure point, cheapest arrival on the
        # orbit); the most promising leg first, then only legs whose bound beats the best.
        lead, lead_lb = -1, INF
        for leg in range(l0, l1):
            dx, dy = sx - l_x[leg], sy - l_y[leg]
            lb = max(math.sqrt(dx * dx + dy * dy), row_min[v, l_u[leg]]) + l_cost[leg]
            lbs[leg - l0] = lb
            if lb < lead_lb:
                lead, lead_lb = leg, lb
        for jj in range(l0 - 1, l1):
            if jj == l0 - 1:
                if lead < 0:
                    break
                leg = lead
            elif jj == lead:
                continue
            else:
                leg = jj
            if not lbs[leg - l0] < best:
                continue
            u = l_u[leg]
            q = _mod2pi(odir[u] * (l_dep[leg] - cut[u]))
            lo, hi = 0, width
            while lo < hi:
                mid = (lo + hi) // 2
                if pos2[v, u, mid] <= q:
                    lo = mid + 1
                else:
                    hi = mid
            j = lo - 1
            if j < 0 or not (pos2[v, u, j] + ext2[v, u, j] >= q - SWEEP_TOL_RAD):
                continue
            c = eff[v, u, j] + rho[u] * (q - pos2[v, u, j]) + l_cost[leg]
            if c < best:
                best = c
        # Direct words, shortest first, only below the graph's cost.
        k = pk[p]
        _word_segments(s[i, 0], s[i, 1], s[i, 2], g[k, 0], g[k, 1], pth[p], r, segs)
        for w in range(6):
            lens[w] = segs[w, 0] + segs[w, 1] + segs[w, 2]
        order6 = np.argsort(lens, kind="mergesort")
        for rank in range(6):
            w = order6[rank]
            if not lens[w] < best:
                break
            if rank == 0 and w == first_word[p]:
                continue
            if _word_is_safe(
                s[i, 0], s[i, 1], s[i, 2], r, m, w, segs[w], lens[w], zones,
                ds[i], dg[k], cs[i], cg[k],
            ):  # fmt: skip
                best = lens[w]
                break
        out[p] = best
    return out
