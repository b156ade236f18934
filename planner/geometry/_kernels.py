"""The numba kernels behind planner.geometry._compiled (imported only when numba is available).

Written by hand because no library computes Dubins paths round circular zones
through a tangent graph. The scalar geometry (Dubins words, clearances) is in
planner.geometry._kernel_geometry; here are the batch kernels: the first pass over every
pair, the detours of the unsafe ones, and the fused call. Two parts compute the same
results another way, for speed: the zone-to-zone graph is searched in its
OrbitChain form (points on the orbits) instead of as the line graph of
tangent edges, and a word's clearance is pre-checked with cheaper exact-or-
conservative tests before the full check. tests/property/test_compiled_props.py
checks that every kernel gives the numpy reference's lengths.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from planner.geometry._kernel_geometry import (
    HALF_PI,
    INF,
    SWEEP_TOL_RAD,
    TOL_M,
    TWO_PI,
    _arc_dist,
    _bitangent,
    _free_sweep,
    _loiter_clear,
    _mod2pi,
    _one_word,
    _relaxed,
    _seg_dist,
    _word_is_safe,
    _word_segments,
)

MEMO = 4
"""Distinct (turn radius, heading) pairs remembered per goal for its loiter check."""


@njit(cache=True)
def _zone_distances(p: np.ndarray, zones: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(distance to each zone centre, clearance, clear of every zone) of the points p."""
    n, nz = p.shape[0], zones.shape[0]
    d = np.empty((n, nz))
    c = np.empty((n, nz))
    ok = np.ones(n, dtype=np.bool_)
    for i in range(n):
        for z in range(nz):
            d[i, z] = math.hypot(p[i, 0] - zones[z, 0], p[i, 1] - zones[z, 1])
            c[i, z] = d[i, z] - zones[z, 2]
            if not c[i, z] > TOL_M:
                ok[i] = False
    return d, c, ok


@njit(cache=True)
def _loiter_column(
    j: int, r: np.ndarray, g: np.ndarray, gth: np.ndarray, zones: np.ndarray, loiter: np.ndarray
) -> None:
    """Loiter feasibility of goal j for every UAV, memoised over the few distinct
    (r, heading) it is reached with."""
    memo_r = np.empty(MEMO)
    memo_th = np.empty(MEMO)
    memo_ok = np.zeros(MEMO, dtype=np.bool_)
    used = 0
    for i in range(r.size):
        th1 = gth[i, j]
        hit = -1
        for c in range(min(used, MEMO)):
            if memo_r[c] == r[i] and memo_th[c] == th1:
                hit = c
                break
        if hit >= 0:
            loiter[i, j] = memo_ok[hit]
            continue
        ok = _loiter_clear(g[j, 0], g[j, 1], th1, r[i], zones)
        c = used % MEMO
        memo_r[c], memo_th[c], memo_ok[c] = r[i], th1, ok
        used += 1
        loiter[i, j] = ok


@njit(cache=True)
def _first_row(
    i: int,
    s: np.ndarray,
    r: np.ndarray,
    m: np.ndarray,
    g: np.ndarray,
    gth: np.ndarray,
    zones: np.ndarray,
    ds: np.ndarray,
    dg: np.ndarray,
    cs: np.ndarray,
    cg: np.ndarray,
    loiter: np.ndarray,
    out: np.ndarray,
    unsafe: np.ndarray,
    word: np.ndarray,
    lens6: np.ndarray,
) -> None:
    """Row i of first_pass: every goal's shortest word and whether it is safe; an unsafe
    pair's six word lengths go to lens6[i, j] (its detour re-checks the longer words)."""
    segs = np.empty((6, 3))
    geo = np.empty((3, 7))
    ri = r[i]
    for j in range(g.shape[0]):
        if not loiter[i, j]:
            continue
        _word_segments(s[i, 0], s[i, 1], s[i, 2], g[j, 0], g[j, 1], gth[i, j], ri, segs)
        best, w_best = INF, 0
        for w in range(6):
            t = segs[w, 0] + segs[w, 1] + segs[w, 2]
            if t < best:
                best, w_best = t, w
        word[i, j] = w_best
        out[i, j] = best
        if not _word_is_safe(
            s[i, 0], s[i, 1], s[i, 2], g[j, 0], g[j, 1], gth[i, j], ri, m[i], w_best,
            segs[w_best], best, zones, ds[i], dg[j], cs[i], cg[j], geo,
        ):  # fmt: skip
            unsafe[i, j] = True
            for w in range(6):
                lens6[i, j, w] = segs[w, 0] + segs[w, 1] + segs[w, 2]


@njit(cache=True)
def _first_setup(s: np.ndarray, g: np.ndarray, zones: np.ndarray) -> tuple[np.ndarray, ...]:
    n, k = s.shape[0], g.shape[0]
    ds, cs, s_ok = _zone_distances(s, zones)
    dg, cg, g_ok = _zone_distances(g, zones)
    loiter = np.zeros((n, k), dtype=np.bool_)
    out = np.full((n, k), INF)
    unsafe = np.zeros((n, k), dtype=np.bool_)
    word = np.zeros((n, k), dtype=np.int64)
    lens6 = np.empty((n, k, 6))  # written for the unsafe pairs only
    return ds, cs, s_ok, dg, cg, g_ok, loiter, out, unsafe, word, lens6


@njit(cache=True)
def first_pass(
    s: np.ndarray,
    r: np.ndarray,
    m: np.ndarray,
    g: np.ndarray,
    gth: np.ndarray,
    zones: np.ndarray,
) -> tuple[np.ndarray, ...]:
    """(length (N, K) with inf where infeasible, unsafe (N, K), word, ds, dg, cs, cg, lens6).

    avoid.AvoidanceMap._solve up to the detours: shortest word, feasibility, the
    clearance check of that word. One thread; `first_pass_parallel` splits it.
    """
    ds, cs, s_ok, dg, cg, g_ok, loiter, out, unsafe, word, lens6 = _first_setup(s, g, zones)
    for j in range(g.shape[0]):
        if g_ok[j]:
            _loiter_column(j, r, g, gth, zones, loiter)
    for i in range(s.shape[0]):
        if s_ok[i]:
            _first_row(i, s, r, m, g, gth, zones, ds, dg, cs, cg, loiter, out, unsafe, word, lens6)
    return out, unsafe, word, ds, dg, cs, cg, lens6


@njit(cache=True, parallel=True)
def first_pass_parallel(
    s: np.ndarray,
    r: np.ndarray,
    m: np.ndarray,
    g: np.ndarray,
    gth: np.ndarray,
    zones: np.ndarray,
    n_t: int,
) -> tuple[np.ndarray, ...]:
    """first_pass with goals, then UAV rows, spread over n_t threads (the same results).

    n_t is passed in: numba.get_num_threads() inside a kernel would stop it being cached."""
    ds, cs, s_ok, dg, cg, g_ok, loiter, out, unsafe, word, lens6 = _first_setup(s, g, zones)
    # Thread t takes every T-th goal, then every T-th row: rows differ in cost (how many
    # of their words need exact checks), so interleaving balances the threads better
    # than contiguous blocks.
    for t in prange(n_t):
        for j in range(t, g.shape[0], n_t):
            if g_ok[j]:
                _loiter_column(j, r, g, gth, zones, loiter)
    for t in prange(n_t):
        for i in range(t, s.shape[0], n_t):
            if s_ok[i]:
                _first_row(
                    i, s, r, m, g, gth, zones, ds, dg, cs, cg, loiter, out, unsafe, word, lens6
                )
    return out, unsafe, word, ds, dg, cs, cg, lens6


@njit(cache=True)
def _chain_relax(
    dist: np.ndarray,
    off: np.ndarray,
    next_node: np.ndarray,
    next_w: np.ndarray,
    tan_node: np.ndarray,
    tan_w: np.ndarray,
    orbit_of: np.ndarray,
) -> None:
    """Shortest costs over the orbit chain from the seeded dist, in place.

    Label-correcting at the level of orbits, cheapest first: take the orbit with
    the cheapest cost improved since it was last taken, sweep its chain in its
    direction (on round past the wrap of a free orbit, while that still
    improves), then cross each tangent edge leaving it, marking the orbit an
    improved arrival lies on. Taking the cheapest first, as Dijkstra would,
    means most orbits are swept once or twice; each cost is still the sum of
    one route's links in flight order.
    """
    n_u = off.size - 1
    key = np.full(n_u, INF)  # per orbit: its cheapest cost improved since last taken
    for u in range(n_u):
        for j in range(off[u], off[u + 1]):
            key[u] = min(key[u], dist[j])
    while True:
        u, best = -1, INF
        for v in range(n_u):
            if key[v] < best:
                u, best = v, key[v]
        if u < 0:
            return
        key[u] = INF
        lo, hi = off[u], off[u + 1]
        for j in range(lo, hi):
            f = next_node[j]
            if f >= 0 and dist[j] + next_w[j] < dist[f]:
                dist[f] = dist[j] + next_w[j]
        if hi > lo and next_node[hi - 1] == lo:  # a free orbit: carry on past the wrap
            for j in range(lo, hi - 1):
                if not dist[j] + next_w[j] < dist[j + 1]:
                    break
                dist[j + 1] = dist[j] + next_w[j]
        for j in range(lo, hi):
            f = tan_node[j]
            if f >= 0 and dist[j] + tan_w[j] < dist[f]:
                dist[f] = dist[j] + tan_w[j]
                v = orbit_of[f]
                key[v] = min(key[v], dist[f])


@njit(cache=True)
def _start_legs(
    x: float,
    y: float,
    th: float,
    r: float,
    m: float,
    zones: np.ndarray,
    cs: np.ndarray,
    cx: np.ndarray,
    cy: np.ndarray,
    rho: np.ndarray,
    odir: np.ndarray,
    cut: np.ndarray,
    block_c: np.ndarray,
    block_h: np.ndarray,
    st_cost: np.ndarray,
    st_pos: np.ndarray,
    st_ext: np.ndarray,
) -> None:
    """tangent_graph.start_side for one start: start circle a -> orbit u, into (2, U)."""
    nz, n_u = zones.shape[0], rho.size
    need_v = np.empty(nz)
    ring = np.empty(nz)
    for a in range(2):
        d = 1.0 if a == 0 else -1.0
        scx, scy = x - d * r * math.sin(th), y + d * r * math.cos(th)
        phi_s = th - d * HALF_PI
        for z in range(nz):
            need_v[z] = zones[z, 2] + _relaxed(cs[z], m)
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
                ang = _mod2pi(arr)
                st_cost[a, u] = r * sweep + length
                st_pos[a, u] = _mod2pi(odir[u] * (ang - cut[u]))
                st_ext[a, u] = _free_sweep(ang, odir[u], block_c[u], block_h[u])
            else:
                st_cost[a, u] = INF
                st_pos[a, u] = 0.0
                st_ext[a, u] = 0.0


@njit(cache=True)
def _upstream(pos: np.ndarray, lo: int, hi: int, q: float) -> int:
    """The last point of pos[lo:hi] (sorted) at or before q, cyclically (hi - 1 if none)."""
    a, b = lo, hi
    while a < b:
        mid = (a + b) // 2
        if pos[mid] <= q:
            a = mid + 1
        else:
            b = mid
    return a - 1 if a > lo else hi - 1


@njit(cache=True)
def _first_from(pos: np.ndarray, lo: int, hi: int, q: float) -> int:
    """The first point of pos[lo:hi] (sorted) at or after q, cyclically (lo if none)."""
    a, b = lo, hi
    while a < b:
        mid = (a + b) // 2
        if pos[mid] < q:
            a = mid + 1
        else:
            b = mid
    return a if a < hi else lo


@njit(cache=True)
def _reach(
    v: int,
    u: int,
    q: float,
    rho_u: float,
    dist: np.ndarray,
    off: np.ndarray,
    pos: np.ndarray,
    ext: np.ndarray,
    st_cost: np.ndarray,
    st_pos: np.ndarray,
    st_ext: np.ndarray,
) -> float:
    """Cheapest cost of UAV v to be at position q of orbit u (inf if unreachable)."""
    best = INF
    lo, hi = off[u], off[u + 1]
    if hi > lo:
        j = _upstream(pos, lo, hi, q)
        sw = q - pos[j]
        if sw < 0.0:
            sw += TWO_PI
        if sw <= ext[j] + SWEEP_TOL_RAD and dist[v, j] < INF:
            best = dist[v, j] + rho_u * sw
    for a in range(2):
        c = st_cost[v, a, u]
        if c < INF:
            sw = q - st_pos[v, a, u]
            if sw < 0.0:
                sw += TWO_PI
            if sw <= st_ext[v, a, u] + SWEEP_TOL_RAD:
                best = min(best, c + rho_u * sw)
    return best


PAIR_CHUNK = 32
"""Pairs per work item of detour_group_parallel."""


@njit(cache=True)
def _uav_side(
    v: int,
    i: int,
    s: np.ndarray,
    r: float,
    m: float,
    zones: np.ndarray,
    cs: np.ndarray,
    graph: tuple[np.ndarray, ...],
    st_cost: np.ndarray,
    st_pos: np.ndarray,
    st_ext: np.ndarray,
    dist: np.ndarray,
    row_min: np.ndarray,
) -> None:
    """UAV i (s[i]): start legs to every orbit, then its costs over the whole chain, into
    row v of the per-UAV arrays (one row per UAV of the call, not per UAV of the fleet)."""
    cx, cy, rho, odir, cut, block_c, block_h, off, pos, _, nxt, nxt_w, tan, tan_w, orb = graph
    _start_legs(
        s[i, 0], s[i, 1], s[i, 2], r, m, zones, cs[i], cx, cy, rho, odir, cut,
        block_c, block_h, st_cost[v], st_pos[v], st_ext[v],
    )  # fmt: skip
    # Seed the first chain point downstream of each start arrival.
    for u in range(rho.size):
        lo, hi = off[u], off[u + 1]
        for a in range(2):
            c = st_cost[v, a, u]
            row_min[v, u] = min(row_min[v, u], c)
            if c == INF or hi == lo:
                continue
            p0 = st_pos[v, a, u]
            j = _first_from(pos, lo, hi, p0)
            sw = pos[j] - p0
            if sw < 0.0:
                sw += TWO_PI
            if sw <= st_ext[v, a, u] + SWEEP_TOL_RAD:
                dist[v, j] = min(dist[v, j], c + rho[u] * sw)
    _chain_relax(dist[v], off, nxt, nxt_w, tan, tan_w, orb)
    for u in range(rho.size):
        for j in range(off[u], off[u + 1]):
            row_min[v, u] = min(row_min[v, u], dist[v, j])


@njit(cache=True)
def _pair_range(
    p0: int,
    p1: int,
    s: np.ndarray,
    r: float,
    m: float,
    g: np.ndarray,
    zones: np.ndarray,
    pv: np.ndarray,
    lv: np.ndarray,
    pk: np.ndarray,
    pth: np.ndarray,
    ppose: np.ndarray,
    first_word: np.ndarray,
    ds: np.ndarray,
    dg: np.ndarray,
    cs: np.ndarray,
    cg: np.ndarray,
    lens6: np.ndarray,
    graph: tuple[np.ndarray, ...],
    legs: tuple[np.ndarray, ...],
    st_cost: np.ndarray,
    st_pos: np.ndarray,
    st_ext: np.ndarray,
    dist: np.ndarray,
    row_min: np.ndarray,
    out: np.ndarray,
) -> None:
    """Pairs p0 : p1: the goal legs, pruned by their lower bounds; then the direct words."""
    rho, odir, cut = graph[2], graph[3], graph[4]
    off, pos, ext = graph[7], graph[8], graph[9]
    leg_off, l_u, l_dep, l_cost, l_x, l_y = legs
    segs = np.empty((6, 3))
    geo = np.empty((3, 7))
    lens = np.empty(6)
    order6 = np.empty(6, dtype=np.int64)
    max_legs = 0
    for p in range(p0, p1):
        pose = ppose[p]
        max_legs = max(max_legs, leg_off[pose + 1] - leg_off[pose])
    lbs = np.empty(max_legs)
    for p in range(p0, p1):
        v, i = lv[p], pv[p]  # this call's UAV row, the fleet row
        sx, sy = s[i, 0], s[i, 1]
        best = INF
        pose = ppose[p]
        l0, l1 = leg_off[pose], leg_off[pose + 1]
        # Lower bounds (straight line to the departure point, cheapest arrival on the
        # orbit); the most promising leg first, then only legs that beat the best.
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
            c = _reach(v, u, q, rho[u], dist, off, pos, ext, st_cost, st_pos, st_ext)
            c += l_cost[leg]
            if c < best:
                best = c
        # Direct words, shortest first, only below the graph's cost; their lengths are the
        # first pass's, each checked word's segments computed alone.
        k = pk[p]
        for w in range(6):  # stable insertion sort of the six words by length
            lens[w] = lens6[i, k, w]
            q = w
            while q > 0 and lens[order6[q - 1]] > lens[w]:
                order6[q] = order6[q - 1]
                q -= 1
            order6[q] = w
        for rank in range(6):
            w = order6[rank]
            if not lens[w] < best:
                break
            if rank == 0 and w == first_word[p]:
                continue
            _one_word(w, s[i, 0], s[i, 1], s[i, 2], g[k, 0], g[k, 1], pth[p], r, segs)
            if _word_is_safe(
                s[i, 0], s[i, 1], s[i, 2], g[k, 0], g[k, 1], pth[p], r, m, w, segs[w],
                lens[w], zones, ds[i], dg[k], cs[i], cg[k], geo,
            ):  # fmt: skip
                best = lens[w]
                break
        out[p] = best


@njit(cache=True)
def _call_rows(pv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(the distinct UAV rows of sorted pv, each pair's index among them): per-UAV work
    arrays get one row per UAV of the call, not per UAV of the fleet."""
    lv = np.empty(pv.size, dtype=np.int64)
    nv = 0
    for p in range(pv.size):
        if p == 0 or pv[p] != pv[p - 1]:
            nv += 1
        lv[p] = nv - 1
    uavs = np.empty(nv, dtype=np.int64)
    for p in range(pv.size):
        uavs[lv[p]] = pv[p]
    return uavs, lv


@njit(cache=True)
def _detour_arrays(
    nv: int, n_u: int, n_pts: int, n_p: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    return (
        np.empty((nv, 2, n_u)),
        np.empty((nv, 2, n_u)),
        np.empty((nv, 2, n_u)),
        np.full((nv, n_pts), INF),
        np.full((nv, n_u), INF),
        np.empty(n_p),
    )


@njit(cache=True)
def detour_group(
    s: np.ndarray,
    r: float,
    m: float,
    g: np.ndarray,
    zones: np.ndarray,
    pv: np.ndarray,
    pk: np.ndarray,
    pth: np.ndarray,
    ppose: np.ndarray,
    first_word: np.ndarray,
    ds: np.ndarray,
    dg: np.ndarray,
    cs: np.ndarray,
    cg: np.ndarray,
    lens6: np.ndarray,
    graph: tuple[np.ndarray, ...],
    legs: tuple[np.ndarray, ...],
) -> np.ndarray:
    """Safe lengths (P,) of the unsafe pairs of one (r, m) group: min(detour, direct word).

    Pair p: UAV s[pv[p]] (pv sorted), goal g[pk[p]] with heading pth[p], whose last legs are
    entries leg_off[ppose[p]] : leg_off[ppose[p] + 1] of `legs` (tangent_graph.goal_legs:
    leg_off, orbit, departure angle, cost, departure x, y). `graph` is the orbits
    (cx, cy, rho, dir, cut, block_c, block_h) then the OrbitChain (off, pos, ext,
    next_node, next_w, tan_node, tan_w, orbit). tangent_graph.detour_costs over the chain,
    then avoid.AvoidanceMap._direct. One thread; `detour_group_parallel` splits it.
    """
    n_u, n_pts, n_p = graph[2].size, graph[8].size, pv.size
    uavs, lv = _call_rows(pv)
    st_cost, st_pos, st_ext, dist, row_min, out = _detour_arrays(uavs.size, n_u, n_pts, n_p)
    for v in range(uavs.size):
        _uav_side(v, uavs[v], s, r, m, zones, cs, graph, st_cost, st_pos, st_ext, dist, row_min)
    _pair_range(
        0, n_p, s, r, m, g, zones, pv, lv, pk, pth, ppose, first_word, ds, dg, cs, cg, lens6,
        graph, legs, st_cost, st_pos, st_ext, dist, row_min, out,
    )  # fmt: skip
    return out


@njit(cache=True, parallel=True)
def detour_group_parallel(
    s: np.ndarray,
    r: float,
    m: float,
    g: np.ndarray,
    zones: np.ndarray,
    pv: np.ndarray,
    pk: np.ndarray,
    pth: np.ndarray,
    ppose: np.ndarray,
    first_word: np.ndarray,
    ds: np.ndarray,
    dg: np.ndarray,
    cs: np.ndarray,
    cg: np.ndarray,
    lens6: np.ndarray,
    graph: tuple[np.ndarray, ...],
    legs: tuple[np.ndarray, ...],
    n_t: int,
) -> np.ndarray:
    """detour_group with UAVs, then chunks of pairs, spread over n_t threads (same results)."""
    n_u, n_pts, n_p = graph[2].size, graph[8].size, pv.size
    uavs, lv = _call_rows(pv)
    st_cost, st_pos, st_ext, dist, row_min, out = _detour_arrays(uavs.size, n_u, n_pts, n_p)
    for t in prange(n_t):  # thread t takes every n_t-th UAV, then every n_t-th chunk
        for v in range(t, uavs.size, n_t):
            _uav_side(v, uavs[v], s, r, m, zones, cs, graph, st_cost, st_pos, st_ext, dist, row_min)
    n_chunks = (n_p + PAIR_CHUNK - 1) // PAIR_CHUNK
    for t in prange(n_t):
        for c in range(t, n_chunks, n_t):
            _pair_range(
                c * PAIR_CHUNK, min(n_p, (c + 1) * PAIR_CHUNK), s, r, m, g, zones, pv, lv, pk,
                pth, ppose, first_word, ds, dg, cs, cg, lens6, graph, legs, st_cost, st_pos,
                st_ext, dist, row_min, out,
            )  # fmt: skip
    return out


@njit(cache=True)
def _group_pairs(
    gi: int, row_group: np.ndarray, unsafe: np.ndarray, word: np.ndarray, gth: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(rows, targets, headings, first words) of the unsafe pairs of row group gi, row-major."""
    n, k = unsafe.shape
    count = 0
    for i in range(n):
        if row_group[i] == gi:
            for j in range(k):
                count += unsafe[i, j]
    pv = np.empty(count, dtype=np.int64)
    pk = np.empty(count, dtype=np.int64)
    pth = np.empty(count)
    fw = np.empty(count, dtype=np.int64)
    p = 0
    for i in range(n):
        if row_group[i] == gi:
            for j in range(k):
                if unsafe[i, j]:
                    pv[p], pk[p], pth[p], fw[p] = i, j, gth[i, j], word[i, j]
                    p += 1
    return pv, pk, pth, fw


@njit(cache=True)
def lengths_fused(
    s: np.ndarray,
    r: np.ndarray,
    m: np.ndarray,
    g: np.ndarray,
    gth: np.ndarray,
    zones: np.ndarray,
    row_group: np.ndarray,
    graphs: tuple[tuple[np.ndarray, ...], ...],
    legs: tuple[tuple[np.ndarray, ...], ...],
) -> np.ndarray:
    """avoid.AvoidanceMap.lengths whole, for goal headings shared by every row (gth rows
    alike): first_pass, then detour_group for each (r, margin) group of rows (group
    row_group[i] of row i uses graphs[gi] and, pose = target, legs[gi])."""
    out, unsafe, word, ds, dg, cs, cg, lens6 = first_pass(s, r, m, g, gth, zones)
    for gi in range(len(graphs)):
        pv, pk, pth, fw = _group_pairs(gi, row_group, unsafe, word, gth)
        if pv.size:
            cost = detour_group(
                s, r[pv[0]], m[pv[0]], g, zones, pv, pk, pth, pk, fw, ds, dg, cs, cg, lens6,
                graphs[gi], legs[gi],
            )  # fmt: skip
            for p in range(pv.size):
                out[pv[p], pk[p]] = cost[p]
    return out


@njit(cache=True)
def lengths_fused_parallel(
    s: np.ndarray,
    r: np.ndarray,
    m: np.ndarray,
    g: np.ndarray,
    gth: np.ndarray,
    zones: np.ndarray,
    row_group: np.ndarray,
    graphs: tuple[tuple[np.ndarray, ...], ...],
    legs: tuple[tuple[np.ndarray, ...], ...],
    n_t: int,
) -> np.ndarray:
    """lengths_fused with the parallel kernels, in one call: the worker threads wake once
    per planning cycle, not once per kernel (waking them can cost a millisecond here)."""
    out, unsafe, word, ds, dg, cs, cg, lens6 = first_pass_parallel(s, r, m, g, gth, zones, n_t)
    for gi in range(len(graphs)):
        pv, pk, pth, fw = _group_pairs(gi, row_group, unsafe, word, gth)
        if pv.size:
            cost = detour_group_parallel(
                s, r[pv[0]], m[pv[0]], g, zones, pv, pk, pth, pk, fw, ds, dg, cs, cg, lens6,
                graphs[gi], legs[gi], n_t,
            )  # fmt: skip
            for p in range(pv.size):
                out[pv[p], pk[p]] = cost[p]
    return out
