"""Forbidden-zone-safe paths: a Dubins-consistent tangent graph over inflated circles.

The paper (its FR-avoidance section) inflates every forbidden zone to radius
R_i + R_min and, when the direct Dubins path enters one, detours along that
circle through four waypoints. We keep the inflation and replace the four-
waypoint detour with the exact shortest path in a tangent graph, which is never
longer and handles several and overlapping zones:

- every inflated zone i carries an *orbit*: the circle of radius
  rho_i = max(R_i + margin, r_min) about its centre, flown either way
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
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import shortest_path as csgraph_shortest_path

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
    turning_centres,
)

TOL_M = 1e-6
"""Numerical slack, metres: tangent lines touch orbits exactly at the margin."""
SWEEP_TOL_RAD = 1e-9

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

    Nodes are directed orbits u (zone u // 2, direction +1 for even u, -1 for odd);
    edges are the usable tangent lines between orbits of different zones. The
    line graph (edge -> edge through an orbit arc) is solved all-pairs once.
    """

    def __init__(self, zones: F64, r_m: float, margin_m: float) -> None:
        m_count = zones.shape[0]
        self.r_m = r_m
        self.margin_m = margin_m
        self.zx, self.zy, self.zr = zones[:, 0], zones[:, 1], zones[:, 2]
        self.inflated = self.zr + margin_m
        u = np.arange(2 * m_count)
        self.zone = u // 2
        self.dir = np.where(u % 2 == 0, 1.0, -1.0)
        self.cx, self.cy = self.zx[self.zone], self.zy[self.zone]
        self.rho = np.maximum(self.inflated[self.zone], r_m)
        # Blocked arcs of each orbit: inside another zone's inflated circle.
        bc, bh = circle_overlap_interval(
            self.cx[:, None], self.cy[:, None], self.rho[:, None],
            self.zx[None, :], self.zy[None, :], self.inflated[None, :] - TOL_M,
        )  # fmt: skip
        bh = np.where(self.zone[:, None] == np.arange(m_count)[None, :], 0.0, bh)
        self.block_c, self.block_h = bc, bh
        # Tangent edges between orbits of different zones.
        src, dst = np.meshgrid(u, u, indexing="ij")
        keep = self.zone[src] != self.zone[dst]
        src, dst = src[keep], dst[keep]
        psi, length, dep, arr = bitangent(
            self.cx[src], self.cy[src], self.rho[src], self.dir[src],
            self.cx[dst], self.cy[dst], self.rho[dst], self.dir[dst],
        )  # fmt: skip
        ok = np.isfinite(length)
        if m_count and ok.any():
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
        # Free sweep along the arrival orbit from each edge's arrival point.
        self.e_ext = free_sweep(
            self.e_arr, self.dir[self.e_dst], self.block_c[self.e_dst], self.block_h[self.e_dst]
        )
        # Line graph: e -> f when f leaves the orbit e arrives on, through a free arc.
        ee, ff = np.nonzero(self.e_dst[:, None] == self.e_src[None, :])
        sweep = mod2pi(self.dir[self.e_dst[ee]] * (self.e_dep[ff] - self.e_arr[ee]))
        usable = sweep <= self.e_ext[ee] + SWEEP_TOL_RAD
        ee, ff, sweep = ee[usable], ff[usable], sweep[usable]
        w = self.rho[self.e_dst[ee]] * sweep + self.e_len[ff]
        # csgraph treats explicit zeros as absent edges; lengths are > 0 between zones.
        graph = csr_matrix((np.maximum(w, 1e-12), (ee, ff)), shape=(n_e, n_e))
        if n_e:
            dist, pred = csgraph_shortest_path(
                graph, method="D", directed=True, return_predecessors=True
            )
        else:
            dist, pred = np.zeros((0, 0)), np.zeros((0, 0), dtype=np.int32)
        self.apsp, self.pred = np.asarray(dist), np.asarray(pred)
        # Incoming edges of each orbit, padded with -1, for the goal-side lookup.
        n_u = 2 * m_count
        counts = np.bincount(self.e_dst, minlength=n_u) if n_e else np.zeros(n_u, dtype=int)
        width = int(counts.max()) if n_u and n_e else 0
        self.incoming = np.full((n_u, width), -1, dtype=np.intp)
        order = np.argsort(self.e_dst, kind="stable")
        slot = np.arange(n_e) - np.repeat(np.cumsum(counts) - counts, counts)
        self.incoming[self.e_dst[order], slot] = order


@dataclass(frozen=True)
class _GraphChoice:
    """How the best graph path to one goal was formed (for rebuilding its pieces)."""

    start_circle: int
    first_orbit: int
    zz_edges: tuple[int, ...]
    goal_circle: int
    last_orbit: int


@dataclass
class _StartSide:
    cost: F64  # (2, U) start circle c -> orbit u: arc + line
    arr: F64  # (2, U) arrival angle on u
    ext: F64  # (2, U) free sweep from the arrival
    dep: F64  # (2, U) departure angle on the start circle
    psi: F64
    length: F64
    sweep: F64
    dist: F64  # (E,) best cost arriving via each zone-zone edge
    via_first: NDArray[np.intp]  # (E,) first zone-zone edge of that best route (-1: none)
    first_from: NDArray[np.intp]  # (E,) start circle used before each first edge


class AvoidanceMap:
    """Static forbidden-zone geometry, reused across planning calls.

    `zones` is the (M, 3) table of TRUE zones (x_m, y_m, radius_m). The tangent
    graph for each (r_min, margin) pair is built on first use and kept.
    """

    def __init__(self, zones: ArrayLike) -> None:
        self.zones = _zones_array(zones)
        self._graphs: dict[tuple[float, float], _OrbitGraph] = {}

    def graph(self, r_m: float, margin_m: float) -> _OrbitGraph:
        key = (float(r_m), float(margin_m))
        g = self._graphs.get(key)
        if g is None:
            g = _OrbitGraph(self.zones, key[0], key[1])
            self._graphs[key] = g
        return g

    # ---------------------------------------------------------------- lengths
    def lengths(
        self,
        starts: ArrayLike,
        r_min: ArrayLike,
        goals_xy: ArrayLike,
        goal_th: ArrayLike,
        margin_m: ArrayLike | None = None,
    ) -> F64:
        """(N, K) safe path lengths in metres, inf where no safe path exists."""
        return self._solve(starts, r_min, goals_xy, goal_th, margin_m, None)[0]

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
            (0, 0),
        )  # fmt: skip
        if not np.isfinite(length[0, 0]) or found is None:
            return None
        return found

    def _solve(
        self,
        starts: ArrayLike,
        r_min: ArrayLike,
        goals_xy: ArrayLike,
        goal_th: ArrayLike,
        margin_m: ArrayLike | None,
        want: tuple[int, int] | None,
    ) -> tuple[F64, SafePath | None]:
        s = f64(starts).reshape(-1, 3)
        n = s.shape[0]
        g = f64(goals_xy).reshape(-1, 2)
        k = g.shape[0]
        r = np.broadcast_to(f64(r_min), (n,)).astype(np.float64)
        m = r.copy() if margin_m is None else np.broadcast_to(f64(margin_m), (n,)).astype(float)
        gth = f64(goal_th)
        gth = np.broadcast_to(gth if gth.ndim == 2 else gth.reshape(1, -1), (n, k))
        if (r <= 0).any() or (m < 0).any():
            raise ValueError("r_min must be > 0 and margin_m >= 0")
        z = self.zones
        sx, sy, sth = s[:, 0:1], s[:, 1:2], s[:, 2:3]
        gx, gy = g[None, :, 0], g[None, :, 1]
        length, word, seg = dubins_shortest(sx, sy, sth, gx, gy, gth, r[:, None])
        if z.shape[0] == 0:
            path = None
            if want is not None:
                path = SafePath((_dubins(s[0], r[0], int(word[0, 0]), seg[0, 0]),))
            return length, path
        cs = point_clearance(s[:, 0], s[:, 1], z)  # (N, M)
        cg = point_clearance(g[:, 0], g[:, 1], z)  # (K, M)
        feasible = (cs.min(axis=1) > TOL_M)[:, None] & (cg.min(axis=1) > TOL_M)[None, :]
        feasible &= _loiter_clear(gx, gy, gth, r[:, None], z)
        # Ellipse test: a path of length L from s to g stays in {p : |p-s| + |p-g| <= L}.
        ds = np.hypot(s[:, None, 0] - z[:, 0], s[:, None, 1] - z[:, 1])  # (N, M)
        dg = np.hypot(g[:, None, 0] - z[:, 0], g[:, None, 1] - z[:, 1])  # (K, M)
        reach = length[..., None] + 2.0 * (z[:, 2] + m[:, None, None])
        cand = (ds[:, None, :] + dg[None, :, :] <= reach) & feasible[..., None]
        ii, kk, zz = np.nonzero(cand)
        unsafe = np.zeros((n, k), dtype=bool)
        if ii.size:
            ms = relaxed_margin(cs[ii, zz], m[ii])
            mg = relaxed_margin(cg[kk, zz], m[ii])
            need = z[zz, 2] + np.minimum(ms, mg)
            w = word[ii, kk]
            px, py, pth = s[ii, 0], s[ii, 1], s[ii, 2]
            worst = np.full(ii.shape, np.inf)
            for j in range(3):
                kap = _WORD_KAPPA[w, j] / r[ii]
                ln = seg[ii, kk, j]
                cl = _piece_clearance(px, py, pth, kap, ln, z[zz, 0], z[zz, 1], need)
                worst = np.minimum(worst, cl)
                px, py, pth = advance(px, py, pth, kap, ln)
            bad = worst < -TOL_M
            unsafe[ii[bad], kk[bad]] = True
        out = np.where(feasible, length, np.inf)
        found: SafePath | None = None
        if want is not None and feasible[want] and not unsafe[want]:
            found = SafePath((_dubins(s[0], r[0], int(word[0, 0]), seg[0, 0]),))
        for i in np.flatnonzero(unsafe.any(axis=1)):
            ks = np.flatnonzero(unsafe[i])
            best, path = self._detour(
                s[i], float(r[i]), float(m[i]), g[ks], gth[i, ks], cs[i], cg[ks], want is not None
            )
            out[i, ks] = best
            if want is not None:
                found = path
        return out, found

    # ---------------------------------------------------------------- detours
    def _detour(
        self,
        start: F64,
        r: float,
        m: float,
        goals: F64,
        goal_th: F64,
        cs: F64,
        cg: F64,
        want_path: bool,
    ) -> tuple[F64, SafePath | None]:
        """Best safe length to each goal (K',) from one start: safe words or the graph."""
        z = self.zones
        ms = relaxed_margin(cs, m)  # (M,)
        mg = relaxed_margin(cg, m)  # (K', M)
        # All six words, each checked against every zone.
        segs = dubins_word_segments(
            start[0], start[1], start[2], goals[:, 0], goals[:, 1], goal_th, r
        )  # (K', 6, 3)
        need = z[:, 2] + np.minimum(ms[None, :], mg)  # (K', M)
        px = np.full(segs.shape[:2], start[0])
        py = np.full(segs.shape[:2], start[1])
        pth = np.full(segs.shape[:2], start[2])
        worst = np.full(segs.shape[:2], np.inf)
        for j in range(3):
            kap = _WORD_KAPPA[None, :, j] / r
            ln = np.where(np.isfinite(segs[..., j]), segs[..., j], 0.0)
            cl = _piece_clearance(
                px[..., None], py[..., None], pth[..., None], kap[..., None], ln[..., None],
                z[:, 0], z[:, 1], need[:, None, :],
            )  # fmt: skip
            worst = np.minimum(worst, cl.min(axis=-1))
            px, py, pth = advance(px, py, pth, kap, ln)
        total = segs.sum(axis=-1)
        total = np.where(worst >= -TOL_M, total, np.inf)
        w_best = np.argmin(total, axis=1)
        direct = total[np.arange(goals.shape[0]), w_best]
        graph_cost, choice = self._graph_costs(start, r, m, ms, goals, goal_th, mg, want_path)
        best = np.minimum(direct, graph_cost)
        path: SafePath | None = None
        if want_path and np.isfinite(best[0]):
            if direct[0] <= graph_cost[0]:
                path = SafePath((_dubins(start, r, int(w_best[0]), segs[0, w_best[0]]),))
            elif choice is not None:
                path = self._rebuild(start, r, m, goals[0], float(goal_th[0]), choice)
        return best, path

    def _start_side(self, gr: _OrbitGraph, start: F64, r: float, ms: F64) -> _StartSide:
        z = self.zones
        d = np.array([1.0, -1.0])[:, None]  # start circle c = 0 (left), 1 (right)
        scx, scy = turning_centres(start[0], start[1], start[2], r, d)
        psi, length, dep, arr = bitangent(scx, scy, r, d, gr.cx, gr.cy, gr.rho, gr.dir)
        phi_s = start[2] - d * np.pi / 2
        sweep = mod2pi(d * (dep - phi_s))
        need = z[:, 2] + ms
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
        arr = mod2pi(arr)
        dir_u = np.broadcast_to(gr.dir, arr.shape)
        ext = free_sweep(arr, dir_u, gr.block_c[None, :, :], gr.block_h[None, :, :])
        # First zone-zone edge f from the orbit it leaves: via either start circle.
        n_e = gr.e_src.size
        via_first = np.full(n_e, -1, dtype=np.intp)
        first_from = np.zeros(n_e, dtype=np.intp)
        dist = np.full(n_e, np.inf)
        if n_e:
            u = gr.e_src
            sw = mod2pi(gr.dir[u][None, :] * (gr.e_dep[None, :] - arr[:, u]))
            c0 = np.where(
                sw <= ext[:, u] + SWEEP_TOL_RAD, cost[:, u] + gr.rho[u] * sw + gr.e_len, np.inf
            )  # (2, E)
            first_from = np.argmin(c0, axis=0)
            dist0 = c0[first_from, np.arange(n_e)]
            live = np.flatnonzero(np.isfinite(dist0))
            if live.size:
                tot = dist0[live, None] + gr.apsp[live]
                pick = np.argmin(tot, axis=0)
                dist = tot[pick, np.arange(n_e)]
                via_first = np.where(np.isfinite(dist), live[pick], -1)
        return _StartSide(cost, arr, ext, dep, psi, length, sweep, dist, via_first, first_from)

    def _graph_costs(
        self,
        start: F64,
        r: float,
        m: float,
        ms: F64,
        goals: F64,
        goal_th: F64,
        mg: F64,
        want_path: bool,
    ) -> tuple[F64, _GraphChoice | None]:
        """Shortest start -> orbits -> goal cost per goal (K',), inf when none."""
        gr = self.graph(r, m)
        z = self.zones
        kq = goals.shape[0]
        n_u = gr.rho.size
        if n_u == 0:
            return np.full(kq, np.inf), None
        st = self._start_side(gr, start, r, ms)
        # Arrival table per orbit: [start circle 0, start circle 1, incoming edges...].
        inc = gr.incoming
        inc_ok = inc >= 0
        zz_cost = np.where(inc_ok, st.dist[np.maximum(inc, 0)], np.inf) if inc.size else inc
        a_cost = np.concatenate([st.cost.T, zz_cost.reshape(n_u, -1)], axis=1)  # (U, A)
        a_ang = np.concatenate(
            [st.arr.T, np.where(inc_ok, gr.e_arr[np.maximum(inc, 0)], 0.0).reshape(n_u, -1)],
            axis=1,
        )
        a_ext = np.concatenate(
            [st.ext.T, np.where(inc_ok, gr.e_ext[np.maximum(inc, 0)], 0.0).reshape(n_u, -1)],
            axis=1,
        )
        # Goal edges: orbit u -> goal circle c' (0 left, 1 right), then the arc to the goal.
        d = np.array([1.0, -1.0])  # goal circle directions
        gcx, gcy = turning_centres(
            goals[:, None, 0], goals[:, None, 1], goal_th[:, None], r, d[None, :]
        )  # (K', 2)
        _, length, dep, arr = bitangent(
            gr.cx[None, :, None], gr.cy[None, :, None], gr.rho[None, :, None],
            gr.dir[None, :, None], gcx[:, None, :], gcy[:, None, :], r, d[None, None, :],
        )  # fmt: skip  # (K', U, 2)
        phi_g = goal_th[:, None, None] - d[None, None, :] * np.pi / 2
        g_sweep = mod2pi(d[None, None, :] * (phi_g - arr))
        need = z[:, 2] + mg  # (K', M)
        ax = gr.cx[None, :, None] + gr.rho[None, :, None] * np.cos(dep)
        ay = gr.cy[None, :, None] + gr.rho[None, :, None] * np.sin(dep)
        bx = gcx[:, None, :] + r * np.cos(arr)
        by = gcy[:, None, :] + r * np.sin(arr)
        nz = need[:, None, None, :]
        line_cl = segment_circle_clearance(
            ax[..., None], ay[..., None], bx[..., None], by[..., None], z[:, 0], z[:, 1], nz
        ).min(axis=-1)
        arc_cl = arc_circle_clearance(
            gcx[:, None, :, None], gcy[:, None, :, None], r, arr[..., None],
            (d[None, None, :] * g_sweep)[..., None], z[:, 0], z[:, 1], nz,
        ).min(axis=-1)  # fmt: skip
        ok = np.isfinite(length) & (np.minimum(np.nan_to_num(line_cl, nan=-1), arc_cl) >= -TOL_M)
        g_cost = np.where(ok, np.nan_to_num(length, nan=0.0) + r * g_sweep, np.inf)
        # Orbit arc from each arrival to each goal edge's departure point.
        dep_w = mod2pi(dep)  # (K', U, 2)
        sw = mod2pi(gr.dir[None, :, None, None] * (dep_w[..., None] - a_ang[None, :, None, :]))
        via = np.where(
            sw <= a_ext[None, :, None, :] + SWEEP_TOL_RAD,
            a_cost[None, :, None, :] + gr.rho[None, :, None, None] * sw,
            np.inf,
        )  # (K', U, 2, A)
        a_best = np.argmin(via, axis=-1)
        total = np.take_along_axis(via, a_best[..., None], axis=-1)[..., 0] + g_cost
        flat = total.reshape(kq, -1)
        pick = np.argmin(flat, axis=1)
        best = flat[np.arange(kq), pick]
        choice: _GraphChoice | None = None
        if want_path and np.isfinite(best[0]):
            u, c = divmod(int(pick[0]), 2)
            a = int(a_best[0, u, c])
            if a < 2:
                choice = _GraphChoice(a, u, (), c, u)
            else:
                e_last = int(inc[u, a - 2])
                first = int(st.via_first[e_last])
                chain = [e_last]
                while chain[-1] != first:
                    chain.append(int(gr.pred[first, chain[-1]]))
                chain.reverse()
                sc = int(st.first_from[first])
                choice = _GraphChoice(sc, int(gr.e_src[first]), tuple(chain), c, u)
        return best, choice

    def _rebuild(
        self, start: F64, r: float, m: float, goal: F64, goal_th: float, ch: _GraphChoice
    ) -> SafePath:
        """The pieces of a graph path (same geometry and lengths as `_graph_costs`)."""
        gr = self.graph(r, m)
        pieces: list[Piece] = []
        d0 = 1.0 if ch.start_circle == 0 else -1.0
        scx, scy = turning_centres(start[0], start[1], start[2], r, d0)
        u0 = ch.first_orbit
        psi, ln, dep, arr = (
            float(v)
            for v in bitangent(scx, scy, r, d0, gr.cx[u0], gr.cy[u0], gr.rho[u0], gr.dir[u0])
        )
        sweep = float(mod2pi(d0 * (dep - (start[2] - d0 * np.pi / 2))))
        pieces.append(Piece(float(start[0]), float(start[1]), float(start[2]), d0 / r, r * sweep))
        pieces.append(
            Piece(float(scx + r * np.cos(dep)), float(scy + r * np.sin(dep)), psi, 0.0, ln)
        )
        u, a_ang = u0, float(mod2pi(arr))
        for e in ch.zz_edges:
            pieces.append(_orbit_arc(gr, u, a_ang, float(gr.e_dep[e])))
            dep_e = float(gr.e_dep[e])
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
        gcx, gcy = turning_centres(goal[0], goal[1], goal_th, r, dg)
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
        pieces.append(
            Piece(
                float(gcx + r * np.cos(arr)), float(gcy + r * np.sin(arr)), psi, dg / r, r * g_sweep
            )
        )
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
    """True where the left or the right turning circle at the goal pose avoids every zone."""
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
