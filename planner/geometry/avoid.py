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
shortest Dubins word is unsafe (a cheap ellipse test clears most pairs). The
graph machinery lives in planner.geometry.tangent_graph; this module is the API.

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

Orbit starts: a start a little inside a zone's orbit (up to ORBIT_SNAP_FRACTION of
min(r_min, margin): a vehicle flying the orbit with tracking error) is planned from the
orbit point straight out from the zone's centre (`AvoidanceMap.onto_orbits`); from inside
the orbit no tangent joins it, and the shortest path was a loop the other way round.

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

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planner.geometry import _compiled
from planner.geometry.dubins import (
    WORDS,
    DubinsPath,
    Piece,
    PieceTable,
    advance,
    dubins_shortest,
    dubins_word_segments,
)
from planner.geometry.primitives import (
    F64,
    TWO_PI,
    arc_circle_clearance,
    f64,
    point_clearance,
    segment_circle_clearance,
    segment_point_distance,
    turning_centres,
)
from planner.geometry.tangent_graph import (
    ORBIT_SLACK_M,
    TOL_M,
    GoalLegs,
    GraphChoice,
    OrbitGraph,
    detour_costs,
    goal_legs,
    orbit_chain,
    rebuild_pieces,
    relaxed_margin,
)

__all__ = [
    "ORBIT_SLACK_M",
    "TOL_M",
    "AvoidanceMap",
    "SafePath",
    "pose_is_recoverable",
    "relaxed_margin",
    "safe_loiter",
    "safe_path",
    "safe_path_lengths",
]

_WORD_KAPPA = np.array([[{"L": 1.0, "R": -1.0, "S": 0.0}[c] for c in w] for w in WORDS])
"""(6, 3) curvature sign of each word's segments."""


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


class AvoidanceMap:
    """Static forbidden-zone geometry, reused across planning calls.

    `zones` is the (M, 3) table of TRUE zones (x_m, y_m, radius_m). The tangent
    graph of each (r_min, margin) and the last legs of each goal pose are built
    on first use and kept (the goal cache is bounded).
    """

    GOAL_CACHE_MAX = 50_000

    def __init__(self, zones: ArrayLike) -> None:
        self.zones = _zones_array(zones)
        self._graphs: dict[tuple[float, float], OrbitGraph] = {}
        self._goal_cache: dict[tuple[float, ...], GoalLegs] = {}
        self._kernel_graphs: dict[tuple[float, float], tuple[F64, ...]] = {}
        self._fused: tuple[bytes, NDArray[np.intp], tuple[object, ...], tuple[object, ...]] | None
        self._fused = None
        self._flat_cache: dict[
            tuple[float, float],
            tuple[bytes, tuple[NDArray[np.intp], NDArray[np.intp], F64, F64, F64, F64]],
        ] = {}

    def graph(self, r_m: float, margin_m: float) -> OrbitGraph:
        key = (float(r_m), float(margin_m))
        g = self._graphs.get(key)
        if g is None:
            g = OrbitGraph(self.zones, key[0], key[1])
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
        st = f64(starts).reshape(-1, 3)
        r = np.broadcast_to(f64(r_min), (st.shape[0],))
        m = r if margin_m is None else np.broadcast_to(f64(margin_m), (st.shape[0],))
        st = self.onto_orbits(st, r, m)
        return self._solve(st, r_min, goals_xy, goal_th, margin_m, False)[0]

    def onto_orbits(self, starts: ArrayLike, r_min: ArrayLike, margin_m: ArrayLike) -> F64:
        """Starts a little inside a zone's orbit, moved out onto it (the rest unchanged).

        A vehicle flying an orbit with the smallest tracking error is inside it half the
        time, and from inside no tangent joins its own turning circle to the orbit: the
        shortest path became a loop the other way round the zone (5.9 km instead of 2.6 km
        for a vehicle 0.6 m inside, on ArduPlane SITL, which then never reached its
        target). A start at most ORBIT_SNAP_FRACTION * min(r_min, margin) inside the
        orbit is planned from the orbit point straight out from the zone's centre; the
        vehicle still keeps (1 - ORBIT_SNAP_FRACTION) of the margin while it joins.
        """
        s = f64(starts).reshape(-1, 3).copy()
        z = self.zones
        if not z.shape[0] or not s.shape[0]:
            return s
        r = np.broadcast_to(f64(r_min), (s.shape[0],))
        m = np.broadcast_to(f64(margin_m), (s.shape[0],))
        rho = np.maximum(z[None, :, 2] + m[:, None], r[:, None]) + ORBIT_SLACK_M  # (N, M)
        dx, dy = s[:, 0, None] - z[None, :, 0], s[:, 1, None] - z[None, :, 1]
        d = np.hypot(dx, dy)
        band = ORBIT_SNAP_FRACTION * np.minimum(r, m)[:, None]
        inside = (d < rho) & (d >= rho - band) & (d > 0.0)
        for i in np.flatnonzero(inside.any(axis=1)):
            j = int(np.argmax(np.where(inside[i], rho[i] - d[i], -np.inf)))
            k = (rho[i, j] + ORBIT_SNAP_OUT_M) / d[i, j]
            x, y = z[j, 0] + dx[i, j] * k, z[j, 1] + dy[i, j] * k
            if point_clearance(np.array([x]), np.array([y]), z).min() > 0.0:
                s[i, 0], s[i, 1] = x, y
        return s

    def path(
        self,
        start: ArrayLike,
        r_min: float,
        goal_xy: ArrayLike,
        goal_th: float,
        margin_m: float | None = None,
    ) -> SafePath | None:
        """The safe path for one pair (same length as `lengths`), or None if infeasible.

        A start a little inside an orbit is planned from the orbit (`onto_orbits`): the
        path then starts there, up to ORBIT_SNAP_FRACTION * min(r_min, margin) away.
        """
        m_start = r_min if margin_m is None else margin_m
        start = self.onto_orbits(start, [r_min], [m_start])[0]
        if _compiled.ENABLED and self.zones.shape[0]:
            direct = self._direct_path(start, r_min, goal_xy, goal_th, margin_m)
            if direct is not None:
                return direct[0]
        margin = None if margin_m is None else [margin_m]
        length, found = self._solve(
            f64(start).reshape(1, 3), [r_min], f64(goal_xy).reshape(1, 2), [goal_th], margin,
            True,
        )  # fmt: skip
        return found if np.isfinite(length[0, 0]) else None

    def _direct_path(
        self,
        start: ArrayLike,
        r_min: float,
        goal_xy: ArrayLike,
        goal_th: float,
        margin_m: float | None,
    ) -> tuple[SafePath | None] | None:
        """`path` when the pair is infeasible or its shortest Dubins word is safe (most
        paths the planner asks for), from the compiled first pass; None to ask numpy.

        The numpy `_solve` reaches the same answer through ~60 array calls (0.3 ms);
        here one 1 x 1 kernel call decides, and the word's segments still come from
        numpy's `dubins_shortest`, so the path is the one `_solve` would build.
        """
        s = np.require(f64(start).reshape(1, 3), np.float64, ("C", "W"))
        g = np.require(f64(goal_xy).reshape(1, 2), np.float64, ("C", "W"))
        if not (np.isfinite(s).all() and np.isfinite(g).all() and math.isfinite(goal_th)):
            return None  # numpy raises the error
        if not r_min > 0 or (margin_m is not None and not margin_m >= 0):
            return None
        r = np.array([float(r_min)])
        m = r.copy() if margin_m is None else np.array([float(margin_m)])
        gth = np.array([[float(goal_th)]])
        length, unsafe, word = _compiled.first_pass(s, r, m, g, gth, self.zones)[:3]
        if not np.isfinite(length[0, 0]):
            return (None,)
        if unsafe[0, 0]:
            return None
        _, w_np, seg = dubins_shortest(s[:, 0:1], s[:, 1:2], s[:, 2:3], g[:, 0], g[:, 1], gth, r)
        if int(w_np[0, 0]) != int(word[0, 0]):
            return None  # a tie the two broke differently: numpy decides
        return (SafePath((_dubins(s[0], float(r[0]), int(word[0, 0]), seg[0, 0]),)),)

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
        gth = (
            gth_in
            if gth_in.shape == (n, k)  # as given: a broadcast view would be copied below
            else np.broadcast_to(gth_in if gth_in.ndim == 2 else gth_in.reshape(1, -1), (n, k))
        )
        if not (np.isfinite(s).all() and np.isfinite(g).all() and np.isfinite(gth).all()):
            raise ValueError("starts, goals and goal headings must be finite")
        if (r <= 0).any() or (m < 0).any():
            raise ValueError("r_min must be > 0 and margin_m >= 0")
        z = self.zones
        if not want_path and z.shape[0] and _compiled.ENABLED:
            # Writable C arrays: a read-only view (a broadcast) is another compiled signature.
            s, g, gth = (np.require(a, np.float64, ("C", "W")) for a in (s, g, gth))
            return self._solve_compiled(s, r, m, g, gth), None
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
        choice: GraphChoice | None = None
        # One tangent graph per (r_min, margin): group the UAVs (few rows), then the pairs.
        ukeys, uav_group = np.unique(np.stack([r, m], axis=1), axis=0, return_inverse=True)
        pair_group = uav_group.reshape(-1)[pi]
        for gi, key in enumerate(ukeys):
            sel = np.flatnonzero(pair_group == gi)
            if sel.size == 0:
                continue
            r_k, m_k = float(key[0]), float(key[1])
            gr = self.graph(r_k, m_k)

            def legs_for(
                ks: NDArray[np.intp],
                ths: F64,
                gr: OrbitGraph = gr,
                r_k: float = r_k,
                m_k: float = m_k,
            ) -> list[GoalLegs]:
                return self._goal_legs(gr, r_k, m_k, g, ks, ths, cg)

            cost, ch = detour_costs(
                gr, z, r_k, s, g, gth_p[sel], pi[sel], pk[sel], ms, legs_for, want_path
            )
            graph_cost[sel] = cost
            choice = ch if want_path else None
        direct, w_direct, segs = self._direct(
            s, r, g, gth_p, pi, pk, ds, dg, need_p, m, graph_cost, word[pi, pk]
        )
        out[pi, pk] = np.minimum(direct, graph_cost)
        found: SafePath | None = None
        if want_path and np.isfinite(out[0, 0]):
            if direct[0] <= graph_cost[0]:
                found = SafePath((_dubins(s[0], r[0], int(w_direct[0]), segs[0, w_direct[0]]),))
            elif choice is not None:
                gr = self.graph(r[0], m[0])
                pieces = rebuild_pieces(gr, s[0], float(r[0]), g[0], float(gth_p[0]), choice)
                found = SafePath(pieces)
        return out, found

    def _solve_compiled(self, s: F64, r: F64, m: F64, g: F64, gth: F64) -> F64:
        """`lengths` by the numba kernels of planner.geometry._compiled (same results as numpy)."""
        z = self.zones
        # One exit heading per target (every row alike) is the usual case: goal pose = target.
        shared = gth.shape[0] == 1 or bool((gth == gth[0]).all())
        if shared:
            return self._solve_fused(s, r, m, g, gth)
        groups = _groups(r, m)
        out, unsafe, word, ds, dg, cs, cg, lens6 = _compiled.first_pass(s, r, m, g, gth, z)
        pi, pk = np.nonzero(unsafe)
        if pi.size == 0:
            return np.asarray(out)
        uav_group = np.empty(r.size, dtype=np.intp)
        for gi, rows in enumerate(groups.values()):
            uav_group[rows] = gi
        pair_group = uav_group[pi]
        for gi, (r_k, m_k) in enumerate(groups):
            sel = np.flatnonzero(pair_group == gi) if len(groups) > 1 else None
            # np.nonzero's rows are strided views; C copies keep one compiled signature.
            si, sk = (pi, pk) if sel is None else (pi[sel], pk[sel])
            si, sk = np.ascontiguousarray(si), np.ascontiguousarray(sk)
            if si.size == 0:
                continue
            gr = self.graph(r_k, m_k)
            sth = np.ascontiguousarray(gth[si, sk])
            # Headings differ between rows here: the goal poses are the distinct (goal, heading).
            by = np.lexsort((sth, sk))
            new = np.ones(by.size, dtype=bool)
            new[1:] = (sk[by][1:] != sk[by][:-1]) | (sth[by][1:] != sth[by][:-1])
            ppose = np.empty(by.size, dtype=np.intp)
            ppose[by] = np.cumsum(new) - 1
            legs = self._flat_legs(gr, r_k, m_k, g, sk[by][new], sth[by][new], cg)
            cost = _compiled.detour_group(
                s, r_k, m_k, g, z, si, sk, sth, ppose, word[si, sk], ds, dg, cs, cg, lens6,
                self._kernel_graph(gr, r_k, m_k), legs,
            )  # fmt: skip
            out[si, sk] = cost
        return np.asarray(out)

    def _solve_fused(self, s: F64, r: F64, m: F64, g: F64, gth: F64) -> F64:
        """Shared exit headings (the planner's case): every kernel in one call.

        At a few hundred pairs the Python between kernel calls (finding the
        unsafe pairs, grouping them) costs as much as the kernels, and at many
        thousands the worker threads of the parallel kernels are woken once, not
        once per kernel; one compiled call does the first pass and every group's
        detours, with the
        groups' static graphs and leg tables passed as tuples (one compiled
        version per number of groups). They and the row groups are kept while the
        fleet's radii and margins and the goal poses stay the same, which is most
        planning cycles.
        """
        key = r.tobytes() + m.tobytes() + g.tobytes() + gth[0].tobytes()
        if self._fused is None or self._fused[0] != key:
            groups = _groups(r, m)
            graphs, legs = [], []
            row_group = np.empty(r.size, dtype=np.intp)
            every = np.arange(g.shape[0])
            for gi, ((r_k, m_k), rows) in enumerate(groups.items()):
                row_group[rows] = gi
                gr = self.graph(r_k, m_k)
                graphs.append(self._kernel_graph(gr, r_k, m_k))
                legs.append(self._flat_legs(gr, r_k, m_k, g, every, gth[0], None))
            self._fused = (key, row_group, tuple(graphs), tuple(legs))
        _, row_group, g_list, l_list = self._fused
        return np.asarray(
            _compiled.lengths_fused(s, r, m, g, gth, self.zones, row_group, g_list, l_list)
        )

    def _flat_legs(
        self,
        gr: OrbitGraph,
        r: float,
        m: float,
        g: F64,
        ks: NDArray[np.intp],
        ths: F64,
        cg: F64 | None,
    ) -> tuple[NDArray[np.intp], NDArray[np.intp], F64, F64, F64, F64]:
        """The last legs of the goal poses (g[ks], ths) as flat arrays with offsets (cached).

        The goal poses rarely change between cycles, so the last flat table of each
        (r, margin) is kept whole (keyed by the exact poses), besides each pose's legs.
        cg: the goals' clearances from the zones (computed here when None).
        """
        key = np.stack([g[ks, 0], g[ks, 1], ths]).tobytes()
        kept = self._flat_cache.get((r, m))
        if kept is not None and kept[0] == key:
            return kept[1]
        if cg is None:
            cg = point_clearance(g[:, 0], g[:, 1], self.zones)
        legs = self._goal_legs(gr, r, m, g, ks, ths, cg)
        cnt = np.array([lg.u.size for lg in legs], dtype=np.intp)
        table = (
            np.concatenate([[0], np.cumsum(cnt)]).astype(np.intp),
            np.concatenate([lg.u for lg in legs]).astype(np.intp),
            np.concatenate([lg.dep for lg in legs]),
            np.concatenate([lg.cost for lg in legs]),
            np.concatenate([lg.dep_x for lg in legs]),
            np.concatenate([lg.dep_y for lg in legs]),
        )
        self._flat_cache[(r, m)] = (key, table)
        return table

    def _kernel_graph(self, gr: OrbitGraph, r_m: float, margin_m: float) -> tuple[F64, ...]:
        """The static graph as the flat arrays `_compiled.detour_group` takes (cached)."""
        key = (r_m, margin_m)
        arrays = self._kernel_graphs.get(key)
        if arrays is None:
            ch = orbit_chain(gr)
            arrays = tuple(
                np.ascontiguousarray(a)
                for a in (
                    gr.cx, gr.cy, gr.rho, gr.dir, gr.cut, gr.block_c, gr.block_h,
                    ch.off, ch.pos, ch.ext, ch.next_node, ch.next_w, ch.tan_node, ch.tan_w,
                    ch.orbit,
                )
            )  # fmt: skip
            self._kernel_graphs[key] = arrays
        return arrays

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
        first_word: NDArray[np.intp],
    ) -> tuple[F64, NDArray[np.intp], F64]:
        """Shortest safe Dubins word per pair (P,) if shorter than `bound`, else inf.

        Words are tried shortest first; a word no shorter than the bound (the
        graph's cost) cannot win and is not checked, nor is `first_word`, the word the
        first pass already found unsafe.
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
            if q.size == 0:
                break
            w = order[q, rank]
            ln = lens[q, w]
            # Words are in length order: once one reaches the bound, none later wins.
            open_[q[ln >= bound[q]]] = False
            live = ln < bound[q]
            if rank == 0:
                live &= w != first_word[q]  # the first pass found that word unsafe
            q, w, ln = q[live], w[live], ln[live]
            if q.size == 0:
                continue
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

    def _goal_legs(
        self, gr: OrbitGraph, r: float, m: float, g: F64, ks: NDArray[np.intp], ths: F64, cg: F64
    ) -> list[GoalLegs]:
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
                todo, goal_legs(gr, self.zones, r, m, g[kt], ths[todo], cg[kt]), strict=True
            ):
                self._goal_cache[keys[i]] = legs
        return [self._goal_cache[key] for key in keys]


def _groups(r: F64, m: F64) -> dict[tuple[float, float], list[int]]:
    """Rows by (r_min, margin): one tangent graph each (a fleet has few airframe types)."""
    groups: dict[tuple[float, float], list[int]] = {}
    for i, key in enumerate(zip(r.tolist(), m.tolist(), strict=True)):
        groups.setdefault(key, []).append(i)
    return groups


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


ORBIT_SNAP_FRACTION = 0.25
"""How far inside a zone's orbit a start is moved out onto it, in min(r_min, margin)."""
ORBIT_SNAP_OUT_M = 1.0
"""A moved start lies this far outside the orbit (the same slack as the orbit's own)."""

PREFER_TURNING_M = 50.0
"""Clearance at which `safe_loiter` keeps the side a vehicle already turns to, metres."""
TURNING_DEADBAND_RPS = 0.01
"""Course rates below this (about 1 degree of bank at 25 m/s) count as level flight."""


def safe_loiter(
    start: ArrayLike, r_min: float, zones: ArrayLike | AvoidanceMap, turning: float = 0.0
) -> SafePath | None:
    """A safe way to keep flying from `start`: one full turning circle clear of every zone.

    Tries the left and the right turning circle (the one with more clearance
    first); failing both, flies straight for a while before circling (up to
    10 r_min). Returns None when none of these is clear (the pose is not
    recoverable by this manoeuvre).

    `turning` is the vehicle's course rate now, rad/s (> 0 left, < 0 right).
    The circle on that side is taken whenever it is clear by `PREFER_TURNING_M` or by
    as much as the other: a real airframe flies it at once, while the other side
    needs a roll reversal first, seconds more on the way it goes now (on the mock at
    20x over a 1 s-latency link, four; alternating sides then led one straight in).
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
                options.append((clear, d, p))
        if options:
            options.sort(key=lambda t: -t[0])
            same = [o for o in options if o[1] * turning > TURNING_DEADBAND_RPS]
            if same and same[0][0] >= min(PREFER_TURNING_M, options[0][0]):
                candidates.append(same[0][2])
            else:
                candidates.append(options[0][2])
            break
    return candidates[0] if candidates else None


def pose_is_recoverable(pose: ArrayLike, r_min: float, zones: ArrayLike | AvoidanceMap) -> bool:
    """True when the pose is outside every zone and `safe_loiter` finds a clear circle."""
    return safe_loiter(pose, r_min, zones) is not None
