"""Forbidden-zone-safe paths: a Dubins-consistent tangent graph over inflated circles.

The paper (its FR-avoidance section) inflates every forbidden zone to radius
R_i + R_min and, when the direct Dubins path enters one, detours along that
circle through four waypoints. We keep the inflation and replace the four-
waypoint detour with the exact shortest path in a tangent graph, which is never
longer and handles several and overlapping zones:

- every inflated zone i carries an *orbit*: the circle of radius
  rho_i = max(R_i + margin, r_min) + ORBIT_SLACK_M about its centre, flown either way
  (counter-clockwise or clockwise), so its curvature is flyable;
- a path is: an arc on a turning circle of the start pose, a tangent line,
  then any number of (orbit arc, tangent line) pairs, and finally an arc on a
  turning circle of the goal pose -- every junction is tangent, so the whole
  path is C1 with curvature <= 1/r_min, like a Dubins path;
- a tangent line or an arc is usable only if it keeps at least the required
  clearance from every TRUE zone (see below). Arcs of an orbit lying inside a
  neighbouring inflated zone are never used, so overlapping zones are passed
  round the outside of their union (along the outer common tangents).

The direct Dubins words (CCC included) are candidates too. `AvoidanceMap`
builds the zone-to-zone part once per (r_min, margin) and reuses it; each
planning call only adds the start and goal ends, and only for pairs whose
shortest Dubins word is unsafe (a cheap ellipse test clears most pairs).

Required clearance (metres beyond a TRUE zone's radius). Everywhere: the
margin (default r_min, the paper's R_i + R_min). Near the ends (documented
near-start / near-target rule): if the start (or the goal point) is already
closer than the margin to zone i, with clearance c < margin, the pieces
attached to it (the first arc and line, or the last line and arc) need only
`relaxed_margin(c, margin) = max(c / 2, 2c - margin)` from zone i, which is
continuous at c = margin and always > 0. So every returned path stays strictly
outside every true zone, and at least `margin` from it except next to an end
that itself lies inside the margin. A goal inside a true zone, a start inside
a true zone, or a goal pose with no clear loiter circle makes the pair
infeasible (length inf, the reward's "never").

Loiter invariant: a goal pose is accepted only if its left or right turning
circle of radius r_min is clear of every true zone, so a vehicle that arrives
can keep circling safely; `safe_loiter` gives that circle (or a short escape)
from any pose.

Optimality: within paths made of turning-circle arcs, orbit arcs and tangent
lines the result is the shortest (exact Dijkstra over the tangent graph, exact
arc sweeps); it is never longer than the direct Dubins words that are safe, nor
than a paper-style Dubins -> orbit -> Dubins detour (tests/unit/test_avoid.py).
Lengths from `lengths` and the path from `path` come from the same
computation, so they agree to rounding.

Note the Dubins metric is discontinuous: a vehicle a few centimetres inside
the final turning circle of its goal pose needs a loop, so an ETA can jump up
just before arrival. A visit counts inside the target disk, which a vehicle
enters well before the centre, so this rarely matters to the planner.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from planner.dubins import (
    WORDS,
    DubinsPath,
    Piece,
    PieceTable,
    advance,
    dubins_shortest,
    dubins_word_segments,
)
from planner.geometry import (
    F64,
    TWO_PI,
    arc_circle_clearance,
    bitangent,
    circle_overlap_interval,
    f64,
    free_sweep,
    mod2pi,
    point_clearance,
    segment_circle_clearance,
    segment_point_distance,
    turning_centres,
)

TOL_M = 1e-6
"""Numerical slack, metres: tangent lines touch orbits exactly at the margin."""
SWEEP_TOL_RAD = 1e-9
ORBIT_SLACK_M = 1.0
"""Orbits run this far outside the inflated circle, so a vehicle flying one with small
tracking errors still starts at >= the margin and its replanned paths have slack."""

_WORD_KAPPA = np.array([[{"L": 1.0, "R": -1.0, "S": 0.0}[c] for c in w] for w in WORDS])
"""(6, 3) curvature sign of each word's segments."""


def relaxed_margin(clearance_m: ArrayLike, margin_m: ArrayLike) -> F64:
    """Clearance required from a zone by the pieces next to an end at `clearance_m` from it."""
    c, m = f64(clearance_m), f64(margin_m)
    return np.asarray(np.where(c >= m, m, np.maximum(0.5 * c, 2.0 * c - m)), dtype=np.float64)


def _zones_array(zones: ArrayLike) -> F64:
    z = f64(zones)
    if z.size == 0:
        return np.zeros((0, 3))
    z = z.reshape(-1, 3)
    if not np.isfinite(z).all() or (z[:, 2] < 0).any():
        raise ValueError("zones must be finite (x_m, y_m, radius_m) rows with radius >= 0")
    return z


def _piece_clearance(
    x: F64, y: F64, th: F64, kappa: F64, length: F64, zx: F64, zy: F64, zr: F64
) -> F64:
    """Min clearance of constant-curvature pieces from circles (broadcast), exact."""
    straight = np.abs(kappa) < 1e-15
    ks = np.where(straight, 1.0, kappa)
    ex, ey, _ = advance(x, y, th, kappa, length)
    line = segment_circle_clearance(x, y, ex, ey, zx, zy, zr)
    sgn = np.sign(ks)
    cx, cy = x - np.sin(th) / ks, y + np.cos(th) / ks
    arc = arc_circle_clearance(
        cx, cy, 1.0 / np.abs(ks), th - sgn * np.pi / 2, ks * length, zx, zy, zr
    )
    return np.asarray(np.where(straight, line, arc))


@dataclass(frozen=True)
class SafePath:
    """A path that keeps clear of the forbidden zones: a chain of Dubins paths and pieces."""

    pieces: tuple[DubinsPath | Piece, ...]
    """In flight order; consecutive pieces join tangentially."""

    @cached_property
    def primitives(self) -> tuple[Piece, ...]:
        out: list[Piece] = []
        for p in self.pieces:
            out.extend(p.pieces if isinstance(p, DubinsPath) else (p,))
        return tuple(out)

    @cached_property
    def table(self) -> PieceTable:
        return PieceTable(self.primitives)

    @property
    def length_m(self) -> float:
        return self.table.length_m

    @property
    def end_pose(self) -> tuple[float, float, float]:
        return self.table.end_pose()

    @property
    def start_pose(self) -> tuple[float, float, float]:
        p = self.primitives[0]
        return p.x_m, p.y_m, p.theta_rad

    def pose_at(self, s_m: ArrayLike) -> tuple[F64, F64, F64]:
        """Pose (x, y, theta) at arc length s metres (scalar or array), clamped."""
        return self.table.pose_at(s_m)

    def curvature_at(self, s_m: ArrayLike) -> F64:
        return self.table.curvature_at(s_m)

    def sample(self, step_m: float) -> tuple[F64, F64, F64]:
        """Poses every step_m metres, the end pose included."""
        return self.table.sample(step_m)

    def min_clearance_m(self, zones: ArrayLike) -> float:
        """Smallest (distance to a zone centre - its radius) over the whole path (exact)."""
        z = _zones_array(zones)
        if z.shape[0] == 0:
            return float("inf")
        t = self.table
        ps = t.pieces
        col = lambda name: f64([getattr(p, name) for p in ps])[:, None]  # noqa: E731
        cl = _piece_clearance(
            col("x_m"), col("y_m"), col("theta_rad"), col("kappa_per_m"), col("length_m"),
            z[:, 0], z[:, 1], z[:, 2],
        )  # fmt: skip
        return float(cl.min())


class _OrbitGraph:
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
            ok &= np.nan_to_num(cl, nan=-1.0).min(axis=1) >= -TOL_M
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
        one multi-source Dijkstra (scipy) then gives every row's costs.
        """
        nv, n_e = dist0.shape
        if n_e == 0 or nv == 0:
            return dist0.copy()
        qi, fi = np.nonzero(np.isfinite(dist0))
        # csgraph drops explicit zeros; a 1e-300 floor keeps zero-length links and
        # changes no sum of lengths in metres.
        w = np.concatenate([self.t_w, dist0[qi, fi]])
        rows = np.concatenate([self.t_src, n_e + qi])
        cols = np.concatenate([self.t_dst, fi])
        graph = csr_matrix((np.maximum(w, 1e-300), (rows, cols)), shape=(n_e + nv, n_e + nv))
        out = dijkstra(graph, directed=True, indices=np.arange(n_e, n_e + nv))
        return np.asarray(out[:, :n_e], dtype=np.float64)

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
class _GraphChoice:
    """How the best graph path to one goal was formed (for rebuilding its pieces)."""

    start_circle: int
    first_orbit: int
    zz_edges: tuple[int, ...]
    goal_circle: int
    last_orbit: int


@dataclass(frozen=True)
class _GoalEdges:
    """The usable last legs (orbit u -> goal circle c -> goal pose) of one goal pose."""

    u: NDArray[np.intp]
    c: NDArray[np.intp]
    dep: F64
    """Departure angle on orbit u."""
    cost: F64
    """Tangent line + goal-circle arc, metres."""


class AvoidanceMap:
    """Static forbidden-zone geometry, reused across planning calls.

    `zones` is the (M, 3) table of TRUE zones (x_m, y_m, radius_m). The tangent
    graph of each (r_min, margin) and the last legs of each goal pose are built
    on first use and kept (the goal cache is bounded).
    """

    GOAL_CACHE_MAX = 50_000

    def __init__(self, zones: ArrayLike) -> None:
        self.zones = _zones_array(zones)
        self._graphs: dict[tuple[float, float], _OrbitGraph] = {}
        self._goal_cache: dict[tuple[float, ...], _GoalEdges] = {}

    def graph(self, r_m: float, margin_m: float) -> _OrbitGraph:
        key = (float(r_m), float(margin_m))
        g = self._graphs.get(key)
        if g is None:
            g = _OrbitGraph(self.zones, key[0], key[1])
            self._graphs[key] = g
        return g

    def lengths(
        self,
        starts: ArrayLike,
        r_min: ArrayLike,
        goals_xy: ArrayLike,
        goal_th: ArrayLike,
        margin_m: ArrayLike | None = None,
    ) -> F64:
        """(N, K) safe path lengths in metres, inf where no safe path exists."""
        return self._solve(starts, r_min, goals_xy, goal_th, margin_m, False)[0]

    def path(
        self,
        start: ArrayLike,
        r_min: float,
        goal_xy: ArrayLike,
        goal_th: float,
        margin_m: float | None = None,
    ) -> SafePath | None:
        """The safe path for one pair (same length as `lengths`), or None if infeasible."""
        margin = None if margin_m is None else [margin_m]
        length, found = self._solve(
            f64(start).reshape(1, 3), [r_min], f64(goal_xy).reshape(1, 2), [goal_th], margin,
            True,
        )  # fmt: skip
        return found if np.isfinite(length[0, 0]) else None

    # ------------------------------------------------------------------ the batch
    def _solve(
        self,
        starts: ArrayLike,
        r_min: ArrayLike,
        goals_xy: ArrayLike,
        goal_th: ArrayLike,
        margin_m: ArrayLike | None,
        want_path: bool,
    ) -> tuple[F64, SafePath | None]:
        s = f64(starts).reshape(-1, 3)
        n = s.shape[0]
        g = f64(goals_xy).reshape(-1, 2)
        k = g.shape[0]
        r = np.broadcast_to(f64(r_min), (n,)).astype(np.float64)
        m = r.copy() if margin_m is None else np.broadcast_to(f64(margin_m), (n,)).astype(float)
        gth_in = f64(goal_th)
        gth = np.broadcast_to(gth_in if gth_in.ndim == 2 else gth_in.reshape(1, -1), (n, k))
        if not (np.isfinite(s).all() and np.isfinite(g).all() and np.isfinite(gth).all()):
            raise ValueError("starts, goals and goal headings must be finite")
        if (r <= 0).any() or (m < 0).any():
            raise ValueError("r_min must be > 0 and margin_m >= 0")
        z = self.zones
        gx, gy = g[None, :, 0], g[None, :, 1]
        length, word, seg = dubins_shortest(
            s[:, 0:1], s[:, 1:2], s[:, 2:3], gx, gy, gth, r[:, None]
        )
        if z.shape[0] == 0:
            path = (
                SafePath((_dubins(s[0], r[0], int(word[0, 0]), seg[0, 0]),)) if want_path else None
            )
            return length, path
        cs = point_clearance(s[:, 0], s[:, 1], z)  # (N, M)
        cg = point_clearance(g[:, 0], g[:, 1], z)  # (K, M)
        feasible = (cs.min(axis=1) > TOL_M)[:, None] & (cg.min(axis=1) > TOL_M)[None, :]
        feasible &= _loiter_clear(gx, gy, gth, r[:, None], z)
        ds = np.hypot(s[:, None, 0] - z[:, 0], s[:, None, 1] - z[:, 1])  # (N, M)
        dg = np.hypot(g[:, None, 0] - z[:, 0], g[:, None, 1] - z[:, 1])  # (K, M)
        # Ellipse test: a path of length L from s to g stays in {p : |p-s| + |p-g| <= L}.
        reach = length[..., None] + 2.0 * (z[:, 2] + m[:, None, None])
        cand = (ds[:, None, :] + dg[None, :, :] <= reach) & feasible[..., None]
        ii, kk, zz = np.nonzero(cand)
        unsafe = np.zeros((n, k), dtype=bool)
        if ii.size:
            need = z[zz, 2] + np.minimum(
                relaxed_margin(cs[ii, zz], m[ii]), relaxed_margin(cg[kk, zz], m[ii])
            )
            pairs, rows = np.unique(ii * k + kk, return_inverse=True)
            pn, pkk = pairs // k, pairs % k
            cl = _word_clearance(
                s[pn], r[pn], word[pn, pkk], seg[pn, pkk], rows.reshape(-1), z[zz], need
            )
            bad = cl < -TOL_M
            unsafe[ii[bad], kk[bad]] = True
        out = np.where(feasible, length, np.inf)
        if want_path and feasible[0, 0] and not unsafe[0, 0]:
            return out, SafePath((_dubins(s[0], r[0], int(word[0, 0]), seg[0, 0]),))
        pi, pk = np.nonzero(unsafe)
        if pi.size == 0:
            return out, None
        gth_p = np.ascontiguousarray(gth[pi, pk])
        ms = relaxed_margin(cs, m[:, None])  # (N, M)
        need_p = z[:, 2] + np.minimum(ms[pi], relaxed_margin(cg[pk], m[pi, None]))  # (P, M)
        graph_cost = np.full(pi.size, np.inf)
        choice: _GraphChoice | None = None
        keys = np.stack([r[pi], m[pi]], axis=1)
        for key in np.unique(keys, axis=0):
            sel = np.flatnonzero((keys == key).all(axis=1))
            cost, ch = self._graph(
                float(key[0]), float(key[1]), s, g, gth_p[sel], pi[sel], pk[sel], ms, cg, want_path
            )
            graph_cost[sel] = cost
            choice = ch if want_path else None
        direct, w_direct, segs = self._direct(s, r, g, gth_p, pi, pk, ds, dg, need_p, m, graph_cost)
        out[pi, pk] = np.minimum(direct, graph_cost)
        found: SafePath | None = None
        if want_path and np.isfinite(out[0, 0]):
            if direct[0] <= graph_cost[0]:
                found = SafePath((_dubins(s[0], r[0], int(w_direct[0]), segs[0, w_direct[0]]),))
            elif choice is not None:
                gr = self.graph(r[0], m[0])
                found = _rebuild(gr, s[0], float(r[0]), g[0], float(gth_p[0]), choice)
        return out, found

    def _direct(
        self,
        s: F64,
        r: F64,
        g: F64,
        gth_p: F64,
        pi: NDArray[np.intp],
        pk: NDArray[np.intp],
        ds: F64,
        dg: F64,
        need_p: F64,
        m: F64,
        bound: F64,
    ) -> tuple[F64, NDArray[np.intp], F64]:
        """Shortest safe Dubins word per pair (P,) if shorter than `bound`, else inf.

        Words are tried shortest first; a word no shorter than the bound (the
        graph's cost) cannot win and is not checked.
        """
        z = self.zones
        segs = dubins_word_segments(
            s[pi, 0], s[pi, 1], s[pi, 2], g[pk, 0], g[pk, 1], gth_p, r[pi]
        )  # (P, 6, 3)
        lens = segs.sum(axis=-1)
        order = np.argsort(lens, axis=1, kind="stable")
        best = np.full(pi.size, np.inf)
        w_best = np.zeros(pi.size, dtype=np.intp)
        open_ = np.ones(pi.size, dtype=bool)
        for rank in range(len(WORDS)):
            q = np.flatnonzero(open_)
            w = order[q, rank]
            ln = lens[q, w]
            live = ln < bound[q]
            q, w, ln = q[live], w[live], ln[live]
            if q.size == 0:
                break
            reach = ln[:, None] + 2.0 * (z[:, 2] + m[pi[q], None])
            qq, zz = np.nonzero(ds[pi[q]] + dg[pk[q]] <= reach)
            ok = np.ones(q.size, dtype=bool)
            if qq.size:
                cl = _word_clearance(
                    s[pi[q]], r[pi[q]], w, segs[q, w], qq, z[zz], need_p[q[qq], zz]
                )
                ok[qq[cl < -TOL_M]] = False
            best[q[ok]] = ln[ok]
            w_best[q[ok]] = w[ok]
            open_[q[ok]] = False
        return best, w_best, segs

    # ------------------------------------------------------------------ detours
    def _graph(
        self,
        r: float,
        m: float,
        s: F64,
        g: F64,
        gth_p: F64,
        pi: NDArray[np.intp],
        pk: NDArray[np.intp],
        ms: F64,
        cg: F64,
        want_path: bool,
    ) -> tuple[F64, _GraphChoice | None]:
        """Start -> orbits -> goal costs for pairs sharing one (r, margin), shape (P,)."""
        gr = self.graph(r, m)
        n_u = gr.rho.size
        out = np.full(pi.size, np.inf)
        n_e = gr.e_src.size
        if n_u == 0:
            return out, None
        uavs, iv = np.unique(pi, return_inverse=True)
        nv = uavs.size
        st_cost, st_arr, st_ext = self._start_side(gr, s[uavs], r, ms[uavs])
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
        eff = cost2.copy()
        rho = gr.rho[None, :]
        for j in range(1, 2 * n_a):
            reach = pos2[:, :, j - 1] + ext2[:, :, j - 1] >= pos2[:, :, j] - SWEEP_TOL_RAD
            via = eff[:, :, j - 1] + rho * (pos2[:, :, j] - pos2[:, :, j - 1])
            eff[:, :, j] = np.where(reach & (via < eff[:, :, j]), via, eff[:, :, j])
        # Last legs of every goal pose among these pairs (cached across calls).
        pose_keys = np.stack([pk.astype(np.float64), gth_p], axis=1)
        uniq, inv = np.unique(pose_keys, axis=0, return_inverse=True)
        inv = inv.reshape(-1)
        legs = self._goal_legs(gr, r, m, g, uniq[:, 0].astype(np.intp), uniq[:, 1], cg)
        cnt = np.array([lg.u.size for lg in legs], dtype=np.intp)
        off = np.cumsum(cnt) - cnt
        if cnt.sum() == 0:
            return out, None
        l_u = np.concatenate([lg.u for lg in legs])
        l_c = np.concatenate([lg.c for lg in legs])
        l_dep = np.concatenate([lg.dep for lg in legs])
        l_cost = np.concatenate([lg.cost for lg in legs])
        rep = cnt[inv]
        pe_pair = np.repeat(np.arange(pi.size), rep)
        pe_leg = np.repeat(off[inv], rep) + (
            np.arange(int(rep.sum())) - np.repeat(np.cumsum(rep) - rep, rep)
        )
        u = l_u[pe_leg]
        row = iv[pe_pair] * n_u + u
        q = mod2pi(gr.dir[u] * (l_dep[pe_leg] - gr.cut[u]))
        # Nearest arrival upstream of each departure, by one search over all rows.
        width = 2 * n_a
        flat_key = (np.arange(nv * n_u)[:, None] * 16.0 + pos2.reshape(nv * n_u, width)).ravel()
        idx = np.searchsorted(flat_key, row * 16.0 + q, side="right") - 1
        hit = (idx >= 0) & (idx // width == row)
        idx = np.maximum(idx, 0)
        p_pos = pos2.reshape(-1)[idx]
        ok = hit & (p_pos + ext2.reshape(-1)[idx] >= q - SWEEP_TOL_RAD)
        pe_cost = np.where(
            ok, eff.reshape(-1)[idx] + gr.rho[u] * (q - p_pos) + l_cost[pe_leg], np.inf
        )
        has = rep > 0
        starts = np.cumsum(rep) - rep
        out[has] = np.minimum.reduceat(pe_cost, starts[has])
        if not (want_path and np.isfinite(out[0])):
            return out, None
        # Rebuild the choice for the single pair (row 0).
        best = int(np.argmin(pe_cost))
        u_last, c_goal = int(u[best]), int(l_c[pe_leg[best]])
        j = int(idx[best]) % width
        cr, er = cost2[0, u_last], eff[0, u_last]
        while er[j] != cr[j]:
            j -= 1
        a = int(order[0, u_last, j]) % n_a
        if a < 2:
            return out, _GraphChoice(a, u_last, (), c_goal, u_last)
        chain = gr.chain_to(dist0[0], dist[0], int(inc[u_last, a - 2]))
        first = chain[0]
        return out, _GraphChoice(
            int(first_from[0, first]), int(gr.e_src[first]), tuple(chain), c_goal, u_last
        )

    def _start_side(self, gr: _OrbitGraph, st: F64, r: float, ms: F64) -> tuple[F64, F64, F64]:
        """(cost, arrival angle, free sweep) of start circle c -> orbit u, each (nv, 2, U)."""
        z = self.zones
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
        ok = np.isfinite(length) & (np.minimum(arc_cl, np.nan_to_num(line_cl, nan=-1)) >= -TOL_M)
        cost = np.where(ok, r * sweep + np.nan_to_num(length, nan=0.0), np.inf)
        arr = np.where(ok, mod2pi(np.nan_to_num(arr)), gr.cut)
        ext = free_sweep(arr, gr.dir, gr.block_c, gr.block_h)
        return cost, arr, ext

    def _goal_legs(
        self, gr: _OrbitGraph, r: float, m: float, g: F64, ks: NDArray[np.intp], ths: F64, cg: F64
    ) -> list[_GoalEdges]:
        """Usable last legs of each goal pose (g[ks], ths), from the cache where possible."""
        keys = [
            (r, m, float(g[k, 0]), float(g[k, 1]), float(t)) for k, t in zip(ks, ths, strict=True)
        ]
        todo = [i for i, key in enumerate(keys) if key not in self._goal_cache]
        if todo:
            if len(self._goal_cache) + len(todo) > self.GOAL_CACHE_MAX:
                self._goal_cache.clear()
            kt = ks[todo]
            for i, legs in zip(
                todo, self._compute_legs(gr, r, m, g[kt], ths[todo], cg[kt]), strict=True
            ):
                self._goal_cache[keys[i]] = legs
        return [self._goal_cache[key] for key in keys]

    def _compute_legs(
        self, gr: _OrbitGraph, r: float, m: float, goals: F64, goal_th: F64, cg: F64
    ) -> list[_GoalEdges]:
        z = self.zones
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
        ok = np.isfinite(length) & (np.minimum(np.nan_to_num(line_cl, nan=-1), arc_cl) >= -TOL_M)
        cost = np.where(ok, np.nan_to_num(length, nan=0.0) + r * g_sweep, np.inf)
        dep = mod2pi(np.nan_to_num(dep))
        out = []
        for i in range(goals.shape[0]):
            uu, cc = np.nonzero(ok[i])
            out.append(_GoalEdges(uu, cc, dep[i, uu, cc], cost[i, uu, cc]))
        return out


def _word_clearance(
    s: F64, r: F64, word: NDArray[np.intp], seg: F64, rows: NDArray[np.intp], zone: F64, need: F64
) -> F64:
    """Min clearance of Dubins words from zones, one (word, zone) check per triple.

    The words are given per pair (start s (Q, 3), radius r, word, segments seg
    (Q, 3)); triple t checks pair rows[t] against zone[t] (x, y, radius) with the
    required radius need[t]. Piece geometry is computed once per pair; an arc is
    measured exactly only when its whole turning circle comes near the zone.
    """
    px, py, pth = s[:, 0], s[:, 1], s[:, 2]
    zx, zy = zone[:, 0], zone[:, 1]
    worst = np.full(rows.shape, np.inf)
    for j in range(3):
        sgn = _WORD_KAPPA[word, j]
        ln = seg[:, j]
        kap = sgn / r
        ex, ey, eth = advance(px, py, pth, kap, ln)
        line = sgn[rows] == 0.0
        tl = np.flatnonzero(line)
        if tl.size:
            q = rows[tl]
            cl = segment_point_distance(px[q], py[q], ex[q], ey[q], zx[tl], zy[tl]) - need[tl]
            worst[tl] = np.minimum(worst[tl], cl)
        ta = np.flatnonzero(~line)
        if ta.size:
            q = rows[ta]
            cx = px[q] - sgn[q] * r[q] * np.sin(pth[q])
            cy = py[q] + sgn[q] * r[q] * np.cos(pth[q])
            ring = np.abs(np.hypot(cx - zx[ta], cy - zy[ta]) - r[q]) - need[ta]
            worst[ta] = np.minimum(worst[ta], np.where(ring >= 0.0, ring, np.inf))
            close = ta[ring < 0.0]
            if close.size:
                qc = rows[close]
                cl = arc_circle_clearance(
                    px[qc] - sgn[qc] * r[qc] * np.sin(pth[qc]),
                    py[qc] + sgn[qc] * r[qc] * np.cos(pth[qc]),
                    r[qc], pth[qc] - sgn[qc] * np.pi / 2, sgn[qc] * ln[qc] / r[qc],
                    zx[close], zy[close], need[close],
                )  # fmt: skip
                worst[close] = np.minimum(worst[close], cl)
        px, py, pth = ex, ey, eth
    return worst


def _rebuild(
    gr: _OrbitGraph, start: F64, r: float, goal: F64, goal_th: float, ch: _GraphChoice
) -> SafePath:
    """The pieces of a graph path (the same geometry and lengths as `_graph`)."""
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
    kept = tuple(p for p in pieces if p.length_m > 0.0) or (pieces[0],)
    return SafePath(kept)


def _orbit_arc(gr: _OrbitGraph, u: int, from_ang: float, to_ang: float) -> Piece:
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


def _dubins(start: F64, r: float, word: int, seg: F64) -> DubinsPath:
    return DubinsPath(
        (float(start[0]), float(start[1]), float(start[2])),
        float(r),
        WORDS[word],
        (float(seg[0]), float(seg[1]), float(seg[2])),
    )


def _loiter_clear(gx: F64, gy: F64, gth: F64, r: F64, zones: F64) -> NDArray[np.bool_]:
    """True where the left or the right turning circle at the goal pose avoids every zone.

    gx, gy (1, K); gth (N, K); r (N, 1). Rows sharing r and goal headings (the
    usual case: one exit heading per target) are computed once.
    """
    if gth.shape[0] > 1 and (gth == gth[:1]).all():
        rs, inv = np.unique(r[:, 0], return_inverse=True)
        per = _loiter_rows(gx, gy, gth[:1].repeat(rs.size, axis=0), rs[:, None], zones)
        return np.asarray(per[inv.reshape(-1)])
    return _loiter_rows(gx, gy, gth, r, zones)


def _loiter_rows(gx: F64, gy: F64, gth: F64, r: F64, zones: F64) -> NDArray[np.bool_]:
    ok = np.zeros(np.broadcast_shapes(gx.shape, gth.shape, r.shape), dtype=bool)
    for d in (1.0, -1.0):
        cx, cy = turning_centres(gx, gy, gth, r, d)
        gap = np.hypot(cx[..., None] - zones[:, 0], cy[..., None] - zones[:, 1])
        ok |= (gap - zones[:, 2] - r[..., None]).min(axis=-1) > TOL_M
    return ok


def _as_map(zones: ArrayLike | AvoidanceMap) -> AvoidanceMap:
    return zones if isinstance(zones, AvoidanceMap) else AvoidanceMap(zones)


def safe_path_lengths(
    starts: ArrayLike,
    r_min: ArrayLike,
    goals_xy: ArrayLike,
    goal_th: ArrayLike,
    zones: ArrayLike | AvoidanceMap,
    margin_m: ArrayLike | None = None,
) -> F64:
    """(N, K) safe path lengths (metres), inf where none exists.

    starts (N, 3) [x, y, theta]; r_min (N,); goals_xy (K, 2); goal_th (N, K) or
    (K,); zones the (M, 3) TRUE zones or a prebuilt AvoidanceMap (pass the map
    to reuse the static graph across planning calls); margin_m (N,) or None
    (= r_min, the paper's R_i + R_min).
    """
    return _as_map(zones).lengths(starts, r_min, goals_xy, goal_th, margin_m)


def safe_path(
    start: ArrayLike,
    r_min: float,
    goal_xy: ArrayLike,
    goal_th: float,
    zones: ArrayLike | AvoidanceMap,
    margin_m: float | None = None,
) -> SafePath | None:
    """The safe path for one pair, consistent with `safe_path_lengths`; None if infeasible."""
    return _as_map(zones).path(start, r_min, goal_xy, goal_th, margin_m)


def safe_loiter(start: ArrayLike, r_min: float, zones: ArrayLike | AvoidanceMap) -> SafePath | None:
    """A safe way to keep flying from `start`: one full turning circle clear of every zone.

    Tries the left and the right turning circle (the one with more clearance
    first); failing both, flies straight for a while before circling (up to
    10 r_min). Returns None when none of these is clear (the pose is not
    recoverable by this manoeuvre).
    """
    z = _as_map(zones).zones
    x, y, th = (float(v) for v in f64(start))
    r = float(r_min)
    if z.shape[0] and point_clearance(x, y, z).min() <= 0.0:
        return None
    candidates: list[SafePath] = []
    for lead in (0.0, 0.25, 0.5, 1.0, 2.0, 4.0, 7.0, 10.0):
        options = []
        for d in (1.0, -1.0):
            circle = Piece(
                x + lead * r * np.cos(th), y + lead * r * np.sin(th), th, d / r, TWO_PI * r
            )
            pieces = (circle,) if lead == 0.0 else (Piece(x, y, th, 0.0, lead * r), circle)
            p = SafePath(pieces)
            clear = p.min_clearance_m(z) if z.shape[0] else np.inf
            if clear > TOL_M:
                options.append((clear, p))
        if options:
            options.sort(key=lambda t: -t[0])
            candidates.append(options[0][1])
            break
    return candidates[0] if candidates else None


def pose_is_recoverable(pose: ArrayLike, r_min: float, zones: ArrayLike | AvoidanceMap) -> bool:
    """True when the pose is outside every zone and `safe_loiter` finds a clear circle."""
    return safe_loiter(pose, r_min, zones) is not None
