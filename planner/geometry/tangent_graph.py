"""The tangent graph behind planner.geometry.avoid: orbits, tangent lines, start and goal legs.

A route is: an arc of a start-pose turning circle, a tangent line, any number
of (orbit arc, tangent line) pairs, and an arc of a goal-pose turning circle
(see planner.geometry.avoid for the rules it obeys). This module holds the static part
(`OrbitGraph`, built once per (r_min, margin)), the batched per-query parts
(`start_side`, `goal_legs`, `detour_costs`) and `rebuild_pieces`, which turns
the best route of one pair back into path pieces.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from planner.geometry.dubins import Piece
from planner.geometry.primitives import (
    F64,
    TWO_PI,
    arc_circle_clearance,
    bitangent,
    circle_overlap_interval,
    f64,
    free_sweep,
    mod2pi,
    nan_to,
    segment_circle_clearance,
    turning_centres,
)

TOL_M = 1e-6
"""Numerical slack, metres: tangent lines touch orbits exactly at the margin."""
SWEEP_TOL_RAD = 1e-9
ORBIT_SLACK_M = 1.0
"""Orbits run this far outside the inflated circle, so a vehicle flying one with small
tracking errors still starts at >= the margin and its replanned paths have slack."""


def relaxed_margin(clearance_m: ArrayLike, margin_m: ArrayLike) -> F64:
    """Clearance required from a zone by the pieces next to an end at `clearance_m` from it."""
    c, m = f64(clearance_m), f64(margin_m)
    return np.asarray(np.where(c >= m, m, np.maximum(0.5 * c, 2.0 * c - m)), dtype=np.float64)


RELAX_IN_PLACE_MAX = 20_000
"""Queries x transitions up to which `relax` sweeps in numpy rather than building a graph."""


class OrbitGraph:
    """The static zone-to-zone part of the tangent graph for one (r_min, margin).

    Orbits u: zone u // 2, direction +1 (CCW) for even u, -1 (CW) for odd u.
    Edges: the usable tangent lines between orbits of different zones.
    Transitions (edge e -> edge f through a free arc of the orbit between them)
    form the line graph that each query relaxes from its start.
    """

    def __init__(self, zones: F64, r_m: float, margin_m: float) -> None:
        m_count = zones.shape[0]
        self.zx, self.zy, self.zr = zones[:, 0], zones[:, 1], zones[:, 2]
        self.inflated = self.zr + margin_m
        u = np.arange(2 * m_count)
        self.zone = u // 2
        self.dir = np.where(u % 2 == 0, 1.0, -1.0)
        self.cx, self.cy = self.zx[self.zone], self.zy[self.zone]
        self.rho = np.maximum(self.inflated[self.zone], r_m) + ORBIT_SLACK_M
        # Blocked arcs of each orbit: inside another zone's inflated circle.
        bc, bh = circle_overlap_interval(
            self.cx[:, None], self.cy[:, None], self.rho[:, None],
            self.zx[None, :], self.zy[None, :], self.inflated[None, :] - TOL_M,
        )  # fmt: skip
        bh = np.where(self.zone[:, None] == np.arange(m_count)[None, :], 0.0, bh)
        self.block_c, self.block_h = bc, bh
        # Each orbit is cut open at the entry of one blocked arc (angle 0 if none), so a
        # free stretch never wraps past the cut; positions are measured from the cut.
        active = bh > SWEEP_TOL_RAD
        first = np.argmax(active, axis=1) if m_count else np.zeros(0, dtype=np.intp)
        has = active.any(axis=1) if m_count else np.zeros(0, dtype=bool)
        rows = np.arange(u.size)
        entry = bc[rows, first] - self.dir * (bh[rows, first] - SWEEP_TOL_RAD) if u.size else u
        self.cut = np.where(has, mod2pi(entry), 0.0) if u.size else np.zeros(0)
        self.cut_ext = free_sweep(self.cut, self.dir, bc, bh)
        # Tangent edges between orbits of different zones.
        src, dst = np.meshgrid(u, u, indexing="ij")
        keep = self.zone[src] != self.zone[dst]
        src, dst = src[keep], dst[keep]
        psi, length, dep, arr = bitangent(
            self.cx[src], self.cy[src], self.rho[src], self.dir[src],
            self.cx[dst], self.cy[dst], self.rho[dst], self.dir[dst],
        )  # fmt: skip
        ok = np.isfinite(length)
        if ok.any():
            ax = self.cx[src] + self.rho[src] * np.cos(dep)
            ay = self.cy[src] + self.rho[src] * np.sin(dep)
            bx = self.cx[dst] + self.rho[dst] * np.cos(arr)
            by = self.cy[dst] + self.rho[dst] * np.sin(arr)
            cl = segment_circle_clearance(
                ax[:, None], ay[:, None], bx[:, None], by[:, None],
                self.zx[None, :], self.zy[None, :], self.inflated[None, :],
            )  # fmt: skip
            ok &= nan_to(cl, -1.0).min(axis=1) >= -TOL_M
        self.e_src, self.e_dst = src[ok], dst[ok]
        self.e_psi, self.e_len = psi[ok], length[ok]
        self.e_dep, self.e_arr = mod2pi(dep[ok]), mod2pi(arr[ok])
        n_e = self.e_src.size
        self.e_ext = free_sweep(
            self.e_arr, self.dir[self.e_dst], self.block_c[self.e_dst], self.block_h[self.e_dst]
        )
        # Transitions e -> f (f leaves the orbit e arrives on) through a free arc.
        ee, ff = np.nonzero(self.e_dst[:, None] == self.e_src[None, :])
        sweep = mod2pi(self.dir[self.e_dst[ee]] * (self.e_dep[ff] - self.e_arr[ee]))
        usable = sweep <= self.e_ext[ee] + SWEEP_TOL_RAD
        ee, ff, sweep = ee[usable], ff[usable], sweep[usable]
        order = np.argsort(ff, kind="stable")
        self.t_src, self.t_dst = ee[order], ff[order]
        self.t_w = (self.rho[self.e_dst[ee]] * sweep + self.e_len[ff])[order]
        self.t_targets, self.t_starts = np.unique(self.t_dst, return_index=True)
        # Incoming edges of each orbit, padded with -1.
        n_u = u.size
        counts = np.bincount(self.e_dst, minlength=n_u) if n_e else np.zeros(n_u, dtype=np.intp)
        width = int(counts.max()) if n_u and n_e else 0
        self.incoming = np.full((n_u, width), -1, dtype=np.intp)
        by_dst = np.argsort(self.e_dst, kind="stable")
        slot = np.arange(n_e) - np.repeat(np.cumsum(counts) - counts, counts)
        self.incoming[self.e_dst[by_dst], slot] = by_dst

    def relax(self, dist0: F64) -> F64:
        """Shortest costs over the line graph from initial edge costs (one row per query).

        Each query row becomes a source node joined to every edge f by dist0[f];
        one multi-source Dijkstra (scipy) then gives every row's costs. Small
        problems (a few zones) are relaxed in place instead: building the sparse
        matrix would cost more than the whole relaxation. Both reach the same
        fixpoint (sums accumulate in path order either way).
        """
        nv, n_e = dist0.shape
        if n_e == 0 or nv == 0:
            return dist0.copy()
        if nv * self.t_src.size <= RELAX_IN_PLACE_MAX:
            return self._relax_in_place(dist0)
        qi, fi = np.nonzero(np.isfinite(dist0))
        # csgraph drops explicit zeros; a 1e-300 floor keeps zero-length links and
        # changes no sum of lengths in metres.
        w = np.concatenate([self.t_w, dist0[qi, fi]])
        rows = np.concatenate([self.t_src, n_e + qi])
        cols = np.concatenate([self.t_dst, fi])
        graph = csr_matrix((np.maximum(w, 1e-300), (rows, cols)), shape=(n_e + nv, n_e + nv))
        out = dijkstra(graph, directed=True, indices=np.arange(n_e, n_e + nv))
        return np.asarray(out[:, :n_e], dtype=np.float64)

    def _relax_in_place(self, dist0: F64) -> F64:
        """Bellman-Ford sweeps over all transitions at once until nothing improves."""
        dist = dist0.copy()
        if self.t_src.size == 0:
            return dist
        for _ in range(self.e_src.size + 1):
            cand = dist[:, self.t_src] + self.t_w
            red = np.minimum.reduceat(cand, self.t_starts, axis=1)
            cur = dist[:, self.t_targets]
            better = red < cur
            if not better.any():
                break
            dist[:, self.t_targets] = np.where(better, red, cur)
        return dist

    def chain_to(self, dist0: F64, dist: F64, e_last: int) -> list[int]:
        """The zone-zone edges of the relaxed route ending with e_last (one query row)."""
        chain = [e_last]
        e = e_last
        for _ in range(self.e_src.size + 1):
            if dist[e] == dist0[e]:
                break
            ts = np.flatnonzero(self.t_dst == e)
            hit = ts[dist[self.t_src[ts]] + self.t_w[ts] == dist[e]]
            e = int(self.t_src[hit[0]])
            chain.append(e)
        chain.reverse()
        return chain


@dataclass(frozen=True)
class OrbitChain:
    """The zone-zone graph as points on the orbits, for planner.geometry._kernels' detours.

    The same routes as the line graph of `OrbitGraph`, with far fewer links:
    every tangent edge f gives two points, its departure on orbit e_src[f] and
    its arrival on orbit e_dst[f]. Points are sorted per orbit by position
    (angle from the orbit's cut, in its direction; an arrival before a departure
    at the same position), and each point links to at most two others: the next
    point along its orbit (when the arc between them is free; from the last to
    the first only round a free orbit) and, for a departure, its edge's arrival.
    A shortest route in this graph is a shortest route of the line graph (a
    transition e -> f is the chain of free arcs from e's arrival to f's
    departure, plus f), with about 3 E links instead of E x (edges per orbit).
    """

    off: NDArray[np.intp]
    """Points of orbit u: off[u] : off[u + 1]."""
    pos: F64
    """Position of each point on its orbit, radians in [0, 2 pi)."""
    ext: F64
    """Free sweep from each point along its orbit, radians."""
    next_node: NDArray[np.intp]
    """The next point along the orbit, or -1 when the arc to it is blocked."""
    next_w: F64
    """Length of that arc, metres."""
    tan_node: NDArray[np.intp]
    """For a departure, the arrival point of its edge; -1 for an arrival."""
    tan_w: F64
    """Length of that tangent edge, metres."""
    orbit: NDArray[np.intp]
    """The orbit each point lies on."""


def orbit_chain(gr: OrbitGraph) -> OrbitChain:
    """The point form of `gr` (see OrbitChain)."""
    n_u, n_e = gr.rho.size, gr.e_src.size
    orbit = np.concatenate([gr.e_dst, gr.e_src]).astype(np.intp)
    ang = np.concatenate([gr.e_arr, gr.e_dep])
    departs = np.concatenate([np.zeros(n_e, dtype=np.intp), np.ones(n_e, dtype=np.intp)])
    edge = np.concatenate([np.arange(n_e), np.arange(n_e)])
    pos = mod2pi(gr.dir[orbit] * (ang - gr.cut[orbit])) if orbit.size else np.zeros(0)
    order = np.lexsort((departs, pos, orbit))
    orbit, ang, departs = orbit[order], ang[order], departs[order]
    edge, pos = edge[order], pos[order]
    ext = np.where(
        departs == 1,
        free_sweep(ang, gr.dir[orbit], gr.block_c[orbit], gr.block_h[orbit]),
        gr.e_ext[edge],
    ) if orbit.size else np.zeros(0)  # fmt: skip
    off = np.searchsorted(orbit, np.arange(n_u + 1)).astype(np.intp)
    idx = np.arange(orbit.size)
    last = off[orbit + 1] - 1
    nxt = np.where(idx == last, off[orbit], idx + 1)
    sweep = pos[nxt] - pos + np.where(idx == last, TWO_PI, 0.0)
    usable = (nxt != idx) & (sweep <= ext + SWEEP_TOL_RAD)
    arrival_of = np.empty(n_e, dtype=np.intp)
    arrival_of[edge[departs == 0]] = idx[departs == 0]
    return OrbitChain(
        off=off,
        pos=np.ascontiguousarray(pos),
        ext=np.ascontiguousarray(ext),
        next_node=np.where(usable, nxt, -1).astype(np.intp),
        next_w=np.where(usable, gr.rho[orbit] * sweep, np.inf),
        tan_node=np.where(departs == 1, arrival_of[edge], -1).astype(np.intp),
        tan_w=np.where(departs == 1, gr.e_len[edge], np.inf),
        orbit=orbit,
    )


@dataclass(frozen=True)
class GraphChoice:
    """How the best graph path to one goal was formed (for rebuilding its pieces)."""

    start_circle: int
    first_orbit: int
    zz_edges: tuple[int, ...]
    goal_circle: int
    last_orbit: int


@dataclass(frozen=True)
class GoalLegs:
    """The usable last legs (orbit u -> goal circle c -> goal pose) of one goal pose."""

    u: NDArray[np.intp]
    c: NDArray[np.intp]
    dep: F64
    """Departure angle on orbit u."""
    cost: F64
    """Tangent line + goal-circle arc, metres."""
    dep_x: F64
    dep_y: F64
    """The departure point, metres (for the straight-line lower bound)."""


def start_side(gr: OrbitGraph, zones: F64, st: F64, r: float, ms: F64) -> tuple[F64, F64, F64]:
    """(cost, arrival angle, free sweep) of start circle c -> orbit u, each (nv, 2, U)."""
    z = zones
    d = np.array([1.0, -1.0])[None, :, None]
    scx, scy = turning_centres(
        st[:, 0, None, None], st[:, 1, None, None], st[:, 2, None, None], r, d
    )
    _, length, dep, arr = bitangent(scx, scy, r, d, gr.cx, gr.cy, gr.rho, gr.dir)
    phi_s = st[:, 2, None, None] - d * np.pi / 2
    sweep = mod2pi(d * (dep - phi_s))
    need = (z[:, 2] + ms)[:, None, None, :]
    arc_cl = arc_circle_clearance(
        scx[..., None], scy[..., None], r, phi_s[..., None], (d * sweep)[..., None],
        z[:, 0], z[:, 1], need,
    ).min(axis=-1)  # fmt: skip
    ax, ay = scx + r * np.cos(dep), scy + r * np.sin(dep)
    bx, by = gr.cx + gr.rho * np.cos(arr), gr.cy + gr.rho * np.sin(arr)
    line_cl = segment_circle_clearance(
        ax[..., None], ay[..., None], bx[..., None], by[..., None], z[:, 0], z[:, 1], need
    ).min(axis=-1)
    ok = np.isfinite(length) & (np.minimum(arc_cl, nan_to(line_cl, -1)) >= -TOL_M)
    cost = np.where(ok, r * sweep + nan_to(length, 0.0), np.inf)
    arr = np.where(ok, mod2pi(nan_to(arr, 0.0)), gr.cut)
    ext = free_sweep(arr, gr.dir, gr.block_c, gr.block_h)
    return cost, arr, ext


def goal_legs(
    gr: OrbitGraph, zones: F64, r: float, m: float, goals: F64, goal_th: F64, cg: F64
) -> list[GoalLegs]:
    """The usable last legs (orbit -> goal circle -> goal pose) of each goal pose."""
    z = zones
    d = np.array([1.0, -1.0])
    gcx, gcy = turning_centres(
        goals[:, None, 0], goals[:, None, 1], goal_th[:, None], r, d[None, :]
    )  # (G, 2)
    _, length, dep, arr = bitangent(
        gr.cx[None, :, None], gr.cy[None, :, None], gr.rho[None, :, None],
        gr.dir[None, :, None], gcx[:, None, :], gcy[:, None, :], r, d[None, None, :],
    )  # fmt: skip  # (G, U, 2)
    phi_g = goal_th[:, None, None] - d[None, None, :] * np.pi / 2
    g_sweep = mod2pi(d[None, None, :] * (phi_g - arr))
    need = (z[:, 2] + relaxed_margin(cg, m))[:, None, None, :]  # (G, 1, 1, M)
    ax = gr.cx[None, :, None] + gr.rho[None, :, None] * np.cos(dep)
    ay = gr.cy[None, :, None] + gr.rho[None, :, None] * np.sin(dep)
    bx = gcx[:, None, :] + r * np.cos(arr)
    by = gcy[:, None, :] + r * np.sin(arr)
    line_cl = segment_circle_clearance(
        ax[..., None], ay[..., None], bx[..., None], by[..., None], z[:, 0], z[:, 1], need
    ).min(axis=-1)
    arc_cl = arc_circle_clearance(
        gcx[:, None, :, None], gcy[:, None, :, None], r, arr[..., None],
        (d[None, None, :] * g_sweep)[..., None], z[:, 0], z[:, 1], need,
    ).min(axis=-1)  # fmt: skip
    ok = np.isfinite(length) & (np.minimum(nan_to(line_cl, -1), arc_cl) >= -TOL_M)
    cost = np.where(ok, nan_to(length, 0.0) + r * g_sweep, np.inf)
    dep = mod2pi(nan_to(dep, 0.0))
    out = []
    for i in range(goals.shape[0]):
        uu, cc = np.nonzero(ok[i])
        out.append(GoalLegs(uu, cc, dep[i, uu, cc], cost[i, uu, cc], ax[i, uu, cc], ay[i, uu, cc]))
    return out


def detour_costs(
    gr: OrbitGraph,
    zones: F64,
    r: float,
    s: F64,
    g: F64,
    gth_p: F64,
    pi: NDArray[np.intp],
    pk: NDArray[np.intp],
    ms: F64,
    legs_for: Callable[[NDArray[np.intp], F64], list[GoalLegs]],
    want_path: bool,
) -> tuple[F64, GraphChoice | None]:
    """Start -> orbits -> goal costs for pairs sharing one (r, margin), shape (P,).

    Pairs are (s[pi], goal g[pk] with heading gth_p); ms (N, M) are the starts'
    required clearances; legs_for(goal indices, headings) gives the last legs.
    With want_path, also how the best route of pair 0 was formed.
    """
    n_u = gr.rho.size
    out = np.full(pi.size, np.inf)
    n_e = gr.e_src.size
    if n_u == 0:
        return out, None
    uavs, iv = np.unique(pi, return_inverse=True)
    nv = uavs.size
    st_cost, st_arr, st_ext = start_side(gr, zones, s[uavs], r, ms[uavs])
    # First zone-zone edge f from the orbit it leaves, via either start circle.
    dist0 = np.full((nv, n_e), np.inf)
    first_from = np.zeros((nv, n_e), dtype=np.intp)
    if n_e:
        uf = gr.e_src
        sw = mod2pi(gr.dir[uf] * (gr.e_dep - st_arr[:, :, uf]))  # (nv, 2, E)
        c0 = np.where(
            sw <= st_ext[:, :, uf] + SWEEP_TOL_RAD,
            st_cost[:, :, uf] + gr.rho[uf] * sw + gr.e_len,
            np.inf,
        )
        first_from = np.argmin(c0, axis=1)
        dist0 = np.take_along_axis(c0, first_from[:, None, :], axis=1)[:, 0, :]
    dist = gr.relax(dist0)
    # Arrivals on each orbit: [start circle 0, start circle 1, incoming edges...].
    inc = gr.incoming
    inc_ok = inc >= 0
    inc0 = np.maximum(inc, 0)
    shape = (nv, *inc.shape)
    a_cost = np.concatenate(
        [st_cost.transpose(0, 2, 1), np.where(inc_ok, dist[:, inc0], np.inf)], axis=2
    )  # (nv, U, A)
    in_ang = np.broadcast_to(np.where(inc_ok, gr.e_arr[inc0], gr.cut[:, None]), shape)
    in_ext = np.broadcast_to(np.where(inc_ok, gr.e_ext[inc0], gr.cut_ext[:, None]), shape)
    a_ang = np.concatenate([st_arr.transpose(0, 2, 1), in_ang], axis=2)
    a_ext = np.concatenate([st_ext.transpose(0, 2, 1), in_ext], axis=2)
    n_a = a_cost.shape[2]
    pos = mod2pi(gr.dir[:, None] * (a_ang - gr.cut[:, None]))
    # Each arrival also appears one turn earlier, so a free orbit wraps round.
    order = np.argsort(np.concatenate([pos - TWO_PI, pos], axis=2), axis=2, kind="stable")
    pos2 = np.take_along_axis(np.concatenate([pos - TWO_PI, pos], axis=2), order, axis=2)
    cost2 = np.take_along_axis(np.concatenate([a_cost, a_cost], axis=2), order, axis=2)
    ext2 = np.take_along_axis(np.concatenate([a_ext, a_ext], axis=2), order, axis=2)
    # eff_j: the cheapest way to be at arrival point j (arriving there or upstream).
    # Step j-1 -> j costs rho * (pos_j - pos_{j-1}), or inf where a blocked arc lies between.
    free = pos2[:, :, :-1] + ext2[:, :, :-1] >= pos2[:, :, 1:] - SWEEP_TOL_RAD
    steps = gr.rho[None, :, None] * np.diff(pos2, axis=2) + np.where(free, 0.0, np.inf)
    eff_t = np.moveaxis(cost2, 2, 0).copy()  # (2A, nv, U): contiguous slices for the scan
    steps_t = np.moveaxis(steps, 2, 0).copy()
    for j in range(1, 2 * n_a):
        np.minimum(eff_t[j], eff_t[j - 1] + steps_t[j - 1], out=eff_t[j])
    eff = np.ascontiguousarray(np.moveaxis(eff_t, 0, 2))
    # Last legs of every goal pose among these pairs (cached across calls).
    # Unique (goal, heading) poses, by a two-key sort (np.unique(axis=0) is slow).
    by = np.lexsort((gth_p, pk))
    new = np.ones(by.size, dtype=bool)
    new[1:] = (pk[by][1:] != pk[by][:-1]) | (gth_p[by][1:] != gth_p[by][:-1])
    inv = np.empty(by.size, dtype=np.intp)
    inv[by] = np.cumsum(new) - 1
    legs = legs_for(pk[by][new], gth_p[by][new])
    cnt = np.array([lg.u.size for lg in legs], dtype=np.intp)
    off = np.cumsum(cnt) - cnt
    if cnt.sum() == 0:
        return out, None
    l_u = np.concatenate([lg.u for lg in legs])
    l_c = np.concatenate([lg.c for lg in legs])
    l_dep = np.concatenate([lg.dep for lg in legs])
    l_cost = np.concatenate([lg.cost for lg in legs])
    l_x = np.concatenate([lg.dep_x for lg in legs])
    l_y = np.concatenate([lg.dep_y for lg in legs])
    rep = cnt[inv]
    pe_pair = np.repeat(np.arange(pi.size), rep)
    pe_leg = np.repeat(off[inv], rep) + (
        np.arange(int(rep.sum())) - np.repeat(np.cumsum(rep) - rep, rep)
    )
    width = 2 * n_a
    flat_key = (np.arange(nv * n_u)[:, None] * 16.0 + pos2.reshape(nv * n_u, width)).ravel()
    flat_pos, flat_ext, flat_eff = pos2.reshape(-1), ext2.reshape(-1), eff.reshape(-1)

    def evaluate(sel: NDArray[np.intp]) -> tuple[F64, NDArray[np.intp]]:
        """Exact costs of the (pair, leg) entries sel, and their arrival-slot indices."""
        leg = pe_leg[sel]
        u = l_u[leg]
        row = iv[pe_pair[sel]] * n_u + u
        q = mod2pi(gr.dir[u] * (l_dep[leg] - gr.cut[u]))
        # The nearest arrival upstream of each departure, by one search over all rows.
        idx = np.searchsorted(flat_key, row * 16.0 + q, side="right") - 1
        hit = (idx >= 0) & (idx // width == row)
        idx = np.maximum(idx, 0)
        p_pos = flat_pos[idx]
        ok = hit & (p_pos + flat_ext[idx] >= q - SWEEP_TOL_RAD)
        cost = np.where(ok, flat_eff[idx] + gr.rho[u] * (q - p_pos) + l_cost[leg], np.inf)
        return cost, idx

    # A leg costs at least the straight distance to its departure point plus its own
    # cost. Evaluate each pair's most promising leg first, then only legs whose lower
    # bound beats that: the minimum is unchanged, the work much smaller.
    # It also costs at least the cheapest arrival on its orbit (inf: orbit unreachable).
    s_xy = s[pi]
    row_min = eff.min(axis=2).reshape(-1)
    straight = np.hypot(s_xy[pe_pair, 0] - l_x[pe_leg], s_xy[pe_pair, 1] - l_y[pe_leg])
    lb = np.maximum(straight, row_min[iv[pe_pair] * n_u + l_u[pe_leg]]) + l_cost[pe_leg]
    has = rep > 0
    seg_start = (np.cumsum(rep) - rep)[has]
    lb_min = np.full(pi.size, np.inf)
    lb_min[has] = np.minimum.reduceat(lb, seg_start)
    pe_cost = np.full(pe_pair.size, np.inf)
    pe_idx = np.zeros(pe_pair.size, dtype=np.intp)
    lead = np.flatnonzero((lb <= lb_min[pe_pair]) & np.isfinite(lb))
    pe_cost[lead], pe_idx[lead] = evaluate(lead)
    np.minimum.at(out, pe_pair[lead], pe_cost[lead])
    rest = np.flatnonzero((lb > lb_min[pe_pair]) & (lb < out[pe_pair]))
    if rest.size:
        pe_cost[rest], pe_idx[rest] = evaluate(rest)
        np.minimum.at(out, pe_pair[rest], pe_cost[rest])
    if not (want_path and np.isfinite(out[0])):
        return out, None
    # Rebuild the choice for the single pair (row 0).
    best = int(np.argmin(pe_cost))
    u_last, c_goal = int(l_u[pe_leg[best]]), int(l_c[pe_leg[best]])
    j = int(pe_idx[best]) % width
    cr, er = cost2[0, u_last], eff[0, u_last]
    while er[j] != cr[j]:
        j -= 1
    a = int(order[0, u_last, j]) % n_a
    if a < 2:
        return out, GraphChoice(a, u_last, (), c_goal, u_last)
    chain = gr.chain_to(dist0[0], dist[0], int(inc[u_last, a - 2]))
    first = chain[0]
    return out, GraphChoice(
        int(first_from[0, first]), int(gr.e_src[first]), tuple(chain), c_goal, u_last
    )


def rebuild_pieces(
    gr: OrbitGraph, start: F64, r: float, goal: F64, goal_th: float, ch: GraphChoice
) -> tuple[Piece, ...]:
    """The pieces of a graph route (the same geometry and lengths as `detour_costs`)."""
    pieces: list[Piece] = []
    d0 = 1.0 if ch.start_circle == 0 else -1.0
    scx, scy = (float(v) for v in turning_centres(start[0], start[1], start[2], r, d0))
    u0 = ch.first_orbit
    psi, ln, dep, arr = (
        float(v) for v in bitangent(scx, scy, r, d0, gr.cx[u0], gr.cy[u0], gr.rho[u0], gr.dir[u0])
    )
    sweep = float(mod2pi(d0 * (dep - (start[2] - d0 * np.pi / 2))))
    pieces.append(Piece(float(start[0]), float(start[1]), float(start[2]), d0 / r, r * sweep))
    pieces.append(Piece(scx + r * np.cos(dep), scy + r * np.sin(dep), psi, 0.0, ln))
    u, a_ang = u0, float(mod2pi(arr))
    for e in ch.zz_edges:
        dep_e = float(gr.e_dep[e])
        pieces.append(_orbit_arc(gr, u, a_ang, dep_e))
        pieces.append(
            Piece(
                float(gr.cx[u] + gr.rho[u] * np.cos(dep_e)),
                float(gr.cy[u] + gr.rho[u] * np.sin(dep_e)),
                float(gr.e_psi[e]),
                0.0,
                float(gr.e_len[e]),
            )
        )
        u, a_ang = int(gr.e_dst[e]), float(gr.e_arr[e])
    dg = 1.0 if ch.goal_circle == 0 else -1.0
    gcx, gcy = (float(v) for v in turning_centres(goal[0], goal[1], goal_th, r, dg))
    psi, ln, dep, arr = (
        float(v) for v in bitangent(gr.cx[u], gr.cy[u], gr.rho[u], gr.dir[u], gcx, gcy, r, dg)
    )
    pieces.append(_orbit_arc(gr, u, a_ang, float(mod2pi(dep))))
    pieces.append(
        Piece(
            float(gr.cx[u] + gr.rho[u] * np.cos(dep)),
            float(gr.cy[u] + gr.rho[u] * np.sin(dep)),
            psi,
            0.0,
            ln,
        )
    )
    g_sweep = float(mod2pi(dg * (goal_th - dg * np.pi / 2 - arr)))
    pieces.append(Piece(gcx + r * np.cos(arr), gcy + r * np.sin(arr), psi, dg / r, r * g_sweep))
    return tuple(p for p in pieces if p.length_m > 0.0) or (pieces[0],)


def _orbit_arc(gr: OrbitGraph, u: int, from_ang: float, to_ang: float) -> Piece:
    d = float(gr.dir[u])
    rho = float(gr.rho[u])
    sweep = float(mod2pi(d * (to_ang - from_ang)))
    return Piece(
        float(gr.cx[u] + rho * np.cos(from_ang)),
        float(gr.cy[u] + rho * np.sin(from_ang)),
        from_ang + d * np.pi / 2,
        d / rho,
        rho * sweep,
    )
