"""Shortest Dubins paths (Dubins 1957), batched over many start/goal pairs.

A Dubins path joins two poses with at most three pieces of curvature 0 or
1/r: one of the six words LSL, LSR, RSL, RSR, RLR, LRL (L = left/CCW turn,
R = right/CW turn, S = straight). `dubins_lengths` is the fast, length-only
path used for every UAV/target pair each planning period (ETAs, eq 8); it never
samples. `DubinsPath` is one chosen path, which can be evaluated and sampled.

The words are built from the turning circles (centres offset r to the left or
right of each pose): CSC words use the common tangent of the two directed
circles (planner.geometry.primitives.bitangent); CCC words use a third circle of radius r
tangent to both, which exists when the centres are at most 4r apart. Of the two
possible middle circles, the shorter path is kept.

Angles are radians CCW from east (planner.units); lengths in metres.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planner.geometry.primitives import (
    ANGLE_EPS,
    F64,
    TWO_PI,
    bitangent,
    f64,
    mod2pi,
    turning_centres,
)
from planner.units import wrap_pi

WORDS = ("LSL", "LSR", "RSL", "RSR", "RLR", "LRL")
"""The six Dubins words, in the order of the last axis of `dubins_word_lengths`."""

_TURN = {"L": 1.0, "R": -1.0, "S": 0.0}


def _csc(
    x0: F64, y0: F64, th0: F64, x1: F64, y1: F64, th1: F64, r: F64, d0: float, d1: float
) -> F64:
    """Segment lengths (..., 3) of the CSC word turning d0, straight, turning d1."""
    c0x, c0y = turning_centres(x0, y0, th0, r, d0)
    c1x, c1y = turning_centres(x1, y1, th1, r, d1)
    psi, length, _, _ = bitangent(c0x, c0y, r, d0, c1x, c1y, r, d1)
    if d0 == d1:
        # Coincident circles: any tangent heading works; take the start heading.
        same = np.hypot(c1x - c0x, c1y - c0y) <= 1e-9 * np.maximum(r, 1.0)
        psi = np.where(same, th0, psi)
    t = r * mod2pi(d0 * (psi - th0))
    q = r * mod2pi(d1 * (th1 - psi))
    out = np.stack([t, length, q], axis=-1)
    return np.where(np.isnan(length)[..., None], np.inf, out)


def _ccc(x0: F64, y0: F64, th0: F64, x1: F64, y1: F64, th1: F64, r: F64, d: float) -> F64:
    """Segment lengths (..., 3) of the CCC word turning d, -d, d (d=+1: LRL, d=-1: RLR)."""
    c0x, c0y = turning_centres(x0, y0, th0, r, d)
    c2x, c2y = turning_centres(x1, y1, th1, r, d)
    vx, vy = c2x - c0x, c2y - c0y
    dist = np.hypot(vx, vy)
    gamma = np.arctan2(vy, vx)
    ok = dist <= 4.0 * r
    delta = np.arccos(np.clip(dist / (4.0 * r), -1.0, 1.0))
    best = np.full((*dist.shape, 3), np.inf)
    for sign in (1.0, -1.0):
        a01 = gamma + sign * delta
        c1x = c0x + 2.0 * r * np.cos(a01)
        c1y = c0y + 2.0 * r * np.sin(a01)
        a12 = np.arctan2(c2y - c1y, c2x - c1x)
        # Heading at a point of polar angle a on a circle turning d is a + d pi/2.
        h1 = a01 + d * np.pi / 2.0
        h2 = a12 - d * np.pi / 2.0
        seg = np.stack(
            [
                r * mod2pi(d * (h1 - th0)),
                r * mod2pi(-d * (h2 - h1)),
                r * mod2pi(d * (th1 - h2)),
            ],
            axis=-1,
        )
        seg = np.where(ok[..., None], seg, np.inf)
        better = seg.sum(axis=-1) < best.sum(axis=-1)
        best = np.where(better[..., None], seg, best)
    return best


def dubins_word_segments(
    x0: ArrayLike,
    y0: ArrayLike,
    th0: ArrayLike,
    x1: ArrayLike,
    y1: ArrayLike,
    th1: ArrayLike,
    r: ArrayLike,
) -> F64:
    """Segment lengths (metres) of every word, shape (..., 6, 3), inf where a word is absent."""
    a = np.broadcast_arrays(f64(x0), f64(y0), f64(th0), f64(x1), f64(y1), f64(th1), f64(r))
    x0_, y0_, th0_, x1_, y1_, th1_, r_ = (np.asarray(v, dtype=np.float64) for v in a)
    args = (x0_, y0_, th0_, x1_, y1_, th1_, r_)
    out = np.full((*x0_.shape, 6, 3), np.inf)
    for w, (d0, d1) in enumerate(((1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0))):
        out[..., w, :] = _csc(*args, d0, d1)
    # CCC words exist only where the same-side turning circles are within 4r.
    for w, d in ((4, -1.0), (5, 1.0)):
        ax, ay = turning_centres(x0_, y0_, th0_, r_, d)
        bx, by = turning_centres(x1_, y1_, th1_, r_, d)
        near = np.hypot(bx - ax, by - ay) <= 4.0 * r_
        if near.any():
            sub = [v[near] for v in args]
            out[near, w, :] = _ccc(sub[0], sub[1], sub[2], sub[3], sub[4], sub[5], sub[6], d)
    return out


def dubins_word_lengths(
    x0: ArrayLike,
    y0: ArrayLike,
    th0: ArrayLike,
    x1: ArrayLike,
    y1: ArrayLike,
    th1: ArrayLike,
    r: ArrayLike,
) -> F64:
    """Total length (metres) of every word, shape (..., 6) in WORDS order, inf when absent."""
    return np.asarray(dubins_word_segments(x0, y0, th0, x1, y1, th1, r).sum(axis=-1))


def _mod2pi_fast(a: F64) -> F64:
    m = a - TWO_PI * np.floor(a / TWO_PI)
    m[m > TWO_PI - ANGLE_EPS] = 0.0
    return m


def dubins_shortest(
    x0: ArrayLike,
    y0: ArrayLike,
    th0: ArrayLike,
    x1: ArrayLike,
    y1: ArrayLike,
    th1: ArrayLike,
    r: ArrayLike,
) -> tuple[F64, NDArray[np.intp], F64]:
    """Shortest word per pair: (length (...), word index into WORDS (...), segments (..., 3)).

    The batched hot path: the CSC words are computed for every pair from shared
    sines and cosines; the CCC words only for the pairs whose same-side turning
    circles are within 4r (the only ones where a CCC word exists).
    """
    a = np.broadcast_arrays(f64(x0), f64(y0), f64(th0), f64(x1), f64(y1), f64(th1), f64(r))
    x0_, y0_, th0_, x1_, y1_, th1_, r_ = (np.asarray(v, dtype=np.float64) for v in a)
    shape = x0_.shape
    s0, c0, s1, c1 = np.sin(th0_), np.cos(th0_), np.sin(th1_), np.cos(th1_)
    rs0, rc0, rs1, rc1 = r_ * s0, r_ * c0, r_ * s1, r_ * c1
    # Turning-circle centres: left = pose + r (-sin, cos), right = pose - r (-sin, cos).
    centres = {
        (0, 1.0): (x0_ - rs0, y0_ + rc0),
        (0, -1.0): (x0_ + rs0, y0_ - rc0),
        (1, 1.0): (x1_ - rs1, y1_ + rc1),
        (1, -1.0): (x1_ + rs1, y1_ - rc1),
    }
    best = np.full(shape, np.inf)
    word = np.zeros(shape, dtype=np.intp)
    seg = np.zeros((*shape, 3))
    same_dist = {}
    for w, (d0, d1) in enumerate(((1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0))):
        ax, ay = centres[(0, d0)]
        bx, by = centres[(1, d1)]
        vx, vy = bx - ax, by - ay
        dist2 = vx * vx + vy * vy
        if d0 == d1:
            length = np.sqrt(dist2)
            same_dist[d0] = length
            psi = np.arctan2(vy, vx)
            psi = np.where(length <= 1e-9 * np.maximum(r_, 1.0), th0_, psi)
        else:
            k = (d0 - d1) * r_
            l2 = dist2 - k * k
            length = np.sqrt(np.maximum(l2, 0.0))
            psi = np.arctan2(vy, vx) + np.arctan2(k, length)
            length = np.where(l2 >= -1e-12 * np.maximum(dist2, 1.0), length, np.inf)
        t = r_ * _mod2pi_fast(d0 * (psi - th0_))
        q = r_ * _mod2pi_fast(d1 * (th1_ - psi))
        total = t + length + q
        better = total < best
        best = np.where(better, total, best)
        word[better] = w
        seg[better] = np.stack([t[better], length[better], q[better]], axis=-1)
    for w, d in ((4, -1.0), (5, 1.0)):
        near = same_dist[d] <= 4.0 * r_
        if not near.any():
            continue
        sub = _ccc(x0_[near], y0_[near], th0_[near], x1_[near], y1_[near], th1_[near], r_[near], d)
        tot = sub.sum(axis=-1)
        better = tot < best[near]
        idx = tuple(i[better] for i in np.nonzero(near))
        best[idx] = tot[better]
        word[idx] = w
        seg[idx] = sub[better]
    return best, word, seg


def dubins_lengths(
    x0: ArrayLike,
    y0: ArrayLike,
    th0: ArrayLike,
    x1: ArrayLike,
    y1: ArrayLike,
    th1: ArrayLike,
    r: ArrayLike,
) -> F64:
    """Shortest Dubins length (metres) over all six words, broadcast over the inputs."""
    return dubins_shortest(x0, y0, th0, x1, y1, th1, r)[0]


def advance(
    x: ArrayLike, y: ArrayLike, th: ArrayLike, kappa: ArrayLike, ds: ArrayLike
) -> tuple[F64, F64, F64]:
    """Pose after flying ds metres at constant curvature kappa (1/m, positive = left)."""
    x_, y_, th_, k_, s_ = f64(x), f64(y), f64(th), f64(kappa), f64(ds)
    straight = np.abs(k_) < 1e-15
    ks = np.where(straight, 1.0, k_)
    th1 = th_ + k_ * s_
    xa = x_ + (np.sin(th1) - np.sin(th_)) / ks
    ya = y_ - (np.cos(th1) - np.cos(th_)) / ks
    xs = x_ + s_ * np.cos(th_)
    ys = y_ + s_ * np.sin(th_)
    return (
        np.asarray(np.where(straight, xs, xa)),
        np.asarray(np.where(straight, ys, ya)),
        wrap_pi(th1),
    )


@dataclass(frozen=True)
class Piece:
    """A piece of constant curvature: a straight line (kappa = 0) or a circular arc."""

    x_m: float
    """Start east position, metres."""
    y_m: float
    """Start north position, metres."""
    theta_rad: float
    """Start course, radians CCW from east."""
    kappa_per_m: float
    """Curvature, 1/m; positive turns left (CCW), 0 is straight."""
    length_m: float
    """Arc length, metres (>= 0)."""

    def end_pose(self) -> tuple[float, float, float]:
        x, y, th = advance(self.x_m, self.y_m, self.theta_rad, self.kappa_per_m, self.length_m)
        return float(x), float(y), float(th)


class PieceTable:
    """Evaluation of a chain of constant-curvature pieces: pose, curvature, sampling.

    Shared by DubinsPath and avoid.SafePath; built once per path (cached).
    """

    def __init__(self, pieces: tuple[Piece, ...]) -> None:
        if not pieces:
            raise ValueError("a path needs at least one piece")
        self.pieces = pieces
        lengths = f64([p.length_m for p in pieces])
        self.s0_m = np.concatenate([[0.0], np.cumsum(lengths)[:-1]])
        self.length_m = float(lengths.sum())
        self.x0 = f64([p.x_m for p in pieces])
        self.y0 = f64([p.y_m for p in pieces])
        self.th0 = f64([p.theta_rad for p in pieces])
        self.kappa = f64([p.kappa_per_m for p in pieces])
        self.lengths = lengths

    @cached_property
    def float_rows(
        self,
    ) -> tuple[list[float], list[float], list[tuple[float, float, float, float]]]:
        """(piece starts, lengths, (x0, y0, th0, kappa) per piece) as plain floats, built once.

        For scalar callers at every physics step (planner.guidance), where numpy's
        per-call cost would dominate.
        """
        rows = list(
            zip(
                self.x0.tolist(),
                self.y0.tolist(),
                self.th0.tolist(),
                self.kappa.tolist(),
                strict=True,
            )
        )
        return self.s0_m.tolist(), self.lengths.tolist(), rows

    def piece_index(self, s_m: ArrayLike) -> NDArray[np.intp]:
        """Index of the piece that contains arc length s (clamped to the path)."""
        idx = np.searchsorted(self.s0_m, f64(s_m), side="right") - 1
        return np.asarray(np.clip(idx, 0, len(self.pieces) - 1))

    def pose_at(self, s_m: ArrayLike) -> tuple[F64, F64, F64]:
        """Pose (x, y, theta) at arc length s (scalar or array), clamped to [0, length]."""
        s = np.clip(f64(s_m), 0.0, self.length_m)
        i = self.piece_index(s)
        ds = np.clip(s - self.s0_m[i], 0.0, self.lengths[i])
        return advance(self.x0[i], self.y0[i], self.th0[i], self.kappa[i], ds)

    def curvature_at(self, s_m: ArrayLike) -> F64:
        """Curvature (1/m, positive = left) at arc length s."""
        return np.asarray(self.kappa[self.piece_index(np.clip(f64(s_m), 0.0, self.length_m))])

    def sample(self, step_m: float) -> tuple[F64, F64, F64]:
        """Poses every step_m metres from the start, the end pose included."""
        if step_m <= 0.0:
            raise ValueError("step_m must be positive")
        s = np.append(np.arange(0.0, self.length_m, step_m), self.length_m)
        return self.pose_at(s)

    def end_pose(self) -> tuple[float, float, float]:
        return self.pieces[-1].end_pose()


@dataclass(frozen=True)
class DubinsPath:
    """One Dubins path: a word and its three segment lengths from a start pose."""

    start: tuple[float, float, float]
    """Start pose (x_m, y_m, theta_rad)."""
    r_m: float
    """Turn radius, metres."""
    word: str
    """One of WORDS."""
    seg_lengths_m: tuple[float, float, float]
    """Arc lengths of the three segments, metres."""

    @cached_property
    def pieces(self) -> tuple[Piece, ...]:
        """The three constant-curvature pieces (zero-length ones included)."""
        x, y, th = self.start
        out = []
        for letter, ln in zip(self.word, self.seg_lengths_m, strict=True):
            piece = Piece(x, y, th, _TURN[letter] / self.r_m, float(ln))
            out.append(piece)
            x, y, th = piece.end_pose()
        return tuple(out)

    @cached_property
    def table(self) -> PieceTable:
        return PieceTable(self.pieces)

    @property
    def length_m(self) -> float:
        return float(sum(self.seg_lengths_m))

    @property
    def end_pose(self) -> tuple[float, float, float]:
        return self.table.end_pose()

    def pose_at(self, s_m: ArrayLike) -> tuple[F64, F64, F64]:
        """Pose (x, y, theta) at arc length s metres (scalar or array)."""
        return self.table.pose_at(s_m)

    def curvature_at(self, s_m: ArrayLike) -> F64:
        return self.table.curvature_at(s_m)

    def sample(self, step_m: float) -> tuple[F64, F64, F64]:
        """Poses every step_m metres, the end pose included."""
        return self.table.sample(step_m)


def shortest_path(
    start: tuple[float, float, float] | ArrayLike,
    goal: tuple[float, float, float] | ArrayLike,
    r: float,
) -> DubinsPath:
    """The shortest Dubins path from start pose to goal pose (x, y, theta) with turn radius r."""
    sx, sy, sth = (float(v) for v in f64(start))
    gx, gy, gth = (float(v) for v in f64(goal))
    segs = dubins_word_segments(sx, sy, sth, gx, gy, gth, r)
    k = int(np.argmin(segs.sum(axis=-1)))
    seg = segs[k]
    return DubinsPath(
        start=(sx, sy, sth),
        r_m=float(r),
        word=WORDS[k],
        seg_lengths_m=(float(seg[0]), float(seg[1]), float(seg[2])),
    )
