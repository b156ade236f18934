"""The simulator's fast paths give the same numbers, bit for bit, as the plain code they replace.

- `kinematics.step_arrays` (one sine/cosine per angle, the clip ufunc, the straight
  branch only when needed, plain floats for small batches) against the textbook
  formulas of eqs 9-13 written out with plain numpy, for both vehicle models;
- `MissionMetrics.update_arrays` (what `planner.sim.simulator` feeds every physics step)
  against `MissionMetrics.update` with the equivalent samples;
- `guidance.project` / `course_command` (per-table constants cached, min/max
  spelled out) against the plain min/max code they replace, and on fresh and
  cached tables;
- `sim.run(trace_json=...)` (what `uavplan-sim --trace` writes) against
  `json.dumps` of the dict rows.
"""

from __future__ import annotations

import json
import math
from bisect import bisect_right
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest

from planner import guidance
from planner.geometry.dubins import Piece, PieceTable
from planner.kinematics import ArduPlaneLike, Batch, IdealDubins, make_model
from planner.scenario import parse_scenario
from planner.sim import simulator as sim
from planner.sim.metrics import MissionMetrics, TargetSample, UavSample
from planner.units import G_MPS2, wrap_pi
from planner.world import ForbiddenZone, World

F64 = np.ndarray


def _arc(x: F64, y: F64, th: F64, v: F64, w: F64, dt: float) -> tuple[F64, F64, F64]:
    th1 = th + w * dt
    small = np.abs(w) < 1e-9
    safe = np.where(small, 1.0, w)
    dx = np.where(small, v * np.cos(th) * dt, v / safe * (np.sin(th1) - np.sin(th)))
    dy = np.where(small, v * np.sin(th) * dt, -v / safe * (np.cos(th1) - np.cos(th)))
    return x + dx, y + dy, wrap_pi(th1)


def _reference_ideal(m: IdealDubins, b: Batch, cmd: F64, spd: F64, dt: float) -> Batch:
    speed = b.speed_mps + np.clip(spd - b.speed_mps, -m.accel_mps2 * dt, m.accel_mps2 * dt)
    w_max = G_MPS2 * np.tan(m.max_bank_rad) / np.maximum(speed, 1e-6)
    w = np.clip(wrap_pi(cmd - b.theta_rad) / dt, -w_max, w_max)
    x, y, th = _arc(b.x_m, b.y_m, b.theta_rad, speed, w, dt)
    return Batch(x, y, th, speed, np.arctan(w * speed / G_MPS2))


def _reference_ardu(m: ArduPlaneLike, b: Batch, cmd: F64, spd: F64, dt: float) -> Batch:
    n_sub = max(1, int(np.ceil(dt / m.substep_s - 1e-9)))
    h = dt / n_sub
    x, y, th, bank, speed = b.x_m, b.y_m, b.theta_rad, b.bank_rad, b.speed_mps
    lim = m.max_bank_rad
    for _ in range(n_sub):
        speed = speed + np.clip(spd - speed, -m.accel_mps2 * h, m.accel_mps2 * h)
        v = np.maximum(speed, 1e-6)
        bank_cmd = np.clip(m.course_gain * wrap_pi(cmd - th), -lim, lim)
        rate = np.clip(
            (bank_cmd - bank) / m.roll_tau_s, -m.roll_rate_max_rad_s, m.roll_rate_max_rad_s
        )
        bank = np.clip(bank + rate * h, -lim, lim)
        x, y, th = _arc(x, y, th, speed, m.turn_efficiency * G_MPS2 * np.tan(bank) / v, h)
    return Batch(x, y, th, speed, bank)


@pytest.mark.parametrize("model_name", ["ideal", "arduplane"])
def test_step_arrays_equals_the_plain_formulas_bit_for_bit(model_name: str) -> None:
    rng = np.random.default_rng(7)
    offsets = [0.0, 1e-12, -1e-10, 0.3, -2.0, 3.0]
    for trial in range(300):
        # Both sides of kinematics.SMALL_BATCH (plain floats below it, numpy above).
        n = int(rng.choice([1, 2, 5, 8, 9, 30]))
        th = rng.uniform(-4.0, 4.0, n)
        # Straight flight (zero error), tiny errors and large turns, mixed in one batch.
        cmd = th + rng.choice(offsets, n) * rng.uniform(0.5, 1.5, n)
        # Some vehicles near the origin, where the last bit of a step is not rounded away.
        near = rng.choice([1.0, 1e-6, 0.0], n)
        batch = Batch(
            rng.uniform(-5e3, 5e3, n) * near,
            rng.uniform(-5e3, 5e3, n) * near,
            th,
            rng.choice([20.0, 25.0, 30.5], n),
            rng.uniform(-0.5, 0.5, n),
        )
        spd = np.where(rng.random(n) < 0.5, batch.speed_mps, batch.speed_mps + 2.0)
        bank = float(rng.choice([math.radians(30.0), math.radians(45.0)]))
        dt = float(rng.choice([0.1, 1.0 / 34.0, 0.02]))
        model = make_model(model_name, bank)
        if trial % 7 == 0:  # one command for the whole batch (broadcast)
            cmd, spd = np.asarray(float(cmd[0])), np.asarray(float(spd[0]))
        got = model.step_arrays(batch, cmd, spd, dt)
        if isinstance(model, IdealDubins):
            want = _reference_ideal(model, batch, cmd, spd, dt)
        else:
            want = _reference_ardu(model, batch, cmd, spd, dt)
        for name in ("x_m", "y_m", "theta_rad", "speed_mps", "bank_rad"):
            a, b = getattr(got, name), getattr(want, name)
            assert a.tobytes() == b.tobytes(), (trial, name, a, b)


def test_update_arrays_accounts_exactly_like_update() -> None:
    """A random mission: dead UAVs, a pop-up, zones entered and left, targets re-entered."""
    rng = np.random.default_rng(3)
    zones = [ForbiddenZone(1, 500.0, 500.0, 150.0), ForbiddenZone(2, -300.0, 200.0, 80.0)]
    params = {1: (1.0, 100.0), 2: (2.0, 55.0), 3: (0.5, 70.0)}
    a, b = MissionMetrics(zones, params), MissionMetrics(zones, params)
    # c: the simulator's way, disk test skipped by a motion bound, zones at the end.
    c = MissionMetrics(zones, params)
    times: list[float] = []
    hist: list[tuple[F64, F64, F64]] = []
    clear_a: list[float] = []
    ids, tids = (1, 2, 3, 4), (1, 2, 3)
    tx, ty = np.array([0.0, 400.0, -200.0]), np.array([0.0, 300.0, 100.0])
    tr = np.array([120.0, 90.0, 60.0])
    appears = np.array([0.0, 0.0, 40.0])
    # Circles about (150, 200) that cross the targets' disks and zone 1, with some jitter.
    radius, phase = np.array([250.0, 300.0, 350.0, 400.0]), rng.uniform(0.0, 6.0, 4)
    alive = np.ones(4, dtype=bool)
    integral, t0, prev_active = 0.0, 0.0, [False] * 3
    for k in range(1200):
        t = round(k * 0.1, 9)
        ang = phase + 0.05 * k
        x = 150.0 + radius * np.cos(ang) + rng.normal(0.0, 0.5, 4)
        y = 200.0 + radius * np.sin(ang) + rng.normal(0.0, 0.5, 4)
        if k == 500:
            alive[2] = False
        active = t >= appears
        uavs = [
            UavSample(i, float(px), float(py), bool(al))
            for i, px, py, al in zip(ids, x, y, alive, strict=True)
        ]
        targets = [
            TargetSample(j, float(px), float(py), float(r), bool(ac))
            for j, px, py, r, ac in zip(tids, tx, ty, tr, active, strict=True)
        ]
        va = a.update(t, uavs, targets)
        before = (b.last_visit_s, dict(zip(tids, prev_active, strict=True)))
        vb = b.update_arrays(t, ids, x, y, alive, tids, tx, ty, tr, active)
        # A step moves a UAV about 20 m (radius x 0.05 rad, plus jitter): bound it by 30 m.
        if hist:
            assert float(np.hypot(x - hist[-1][0], y - hist[-1][1]).max()) < 30.0
        vc = c.update_arrays(
            t, ids, x, y, alive, tids, tx, ty, tr, active, max_move_m=30.0, account_zones=False
        )
        times.append(t)
        hist.append((x.copy(), y.copy(), alive.copy()))
        clear_a.append(a.last_clearance_m)
        assert vc == va and c.information == a.information and c.last_visit_s == a.last_visit_s
        # The memoised exponentials against eq 7 and its integral written out plainly.
        if k:
            step = 0.0
            for j, tv in before[0].items():
                if before[1][j]:
                    info, tau = params[j]
                    step += info * tau * (math.exp(-(t0 - tv) / tau) - math.exp(-(t - tv) / tau))
            integral += step
        plain = 0.0
        for j, tv in b.last_visit_s.items():
            if active[tids.index(j)]:
                plain += params[j][0] * math.exp(-(t - tv) / params[j][1])
        assert b.information == plain
        t0, prev_active = t, active.tolist()
        assert va == vb
        assert a.information == b.information
        assert a.last_visit_s == b.last_visit_s
        assert a.last_clearance_m == b.last_clearance_m
    assert a.summary("s", "o") == b.summary("s", "o")
    hx, hy, ha = (np.array([h[q] for h in hist]) for q in range(3))
    assert c.add_zone_samples(times, hx, hy, ha).tolist() == clear_a
    assert c.summary("s", "o") == a.summary("s", "o")
    assert c.fr_violation_s == a.fr_violation_s and c.min_fr_clearance_m == a.min_fr_clearance_m
    assert a.mean_information == b.mean_information == integral / b.duration_s
    assert a.fr_violation_s > 0.0
    assert len(a.summary("s", "o")["visits"]) == 3  # every target entered, the pop-up too


def test_course_command_is_the_same_on_a_fresh_and_a_cached_table() -> None:
    class _Path:
        def __init__(self, table: PieceTable) -> None:
            self.table = table

    def table() -> PieceTable:
        pieces, x, y, th = [], 0.0, 0.0, 0.4
        for k, ln in [(0.0, 120.0), (1 / 80.0, 200.0), (-1 / 60.0, 90.0), (0.0, 50.0)]:
            pieces.append(Piece(x, y, th, k, ln))
            x, y, th = pieces[-1].end_pose()
        return PieceTable(tuple(pieces))

    cached = _Path(table())
    prog_a = prog_b = 0.0
    for px, py in [(5.0, 3.0), (60.0, 40.0), (110.0, 60.0), (180.0, 150.0), (230.0, 260.0)]:
        ca, prog_a = guidance.course_command(cached, px, py, 0.0, 25.0, 0.1, prog_a)
        cb, prog_b = guidance.course_command(_Path(table()), px, py, 0.0, 25.0, 0.1, prog_b)
        assert (ca, prog_a) == (cb, prog_b)
        assert -math.pi <= ca < math.pi


def _ref_pose(t: PieceTable, s: float) -> tuple[float, float, float]:
    """PieceTable pose in plain floats, written with min/max (the reference for the fast path)."""
    s0, lengths, rows = t.float_rows
    s = min(max(s, 0.0), t.length_m)
    i = min(max(bisect_right(s0, s) - 1, 0), len(s0) - 1)
    ds = min(max(s - s0[i], 0.0), lengths[i])
    x, y, th, k = rows[i]
    th1 = th + k * ds
    wrapped = (th1 + math.pi) % (2.0 * math.pi) - math.pi
    if abs(k) < 1e-15:
        return x + ds * math.cos(th), y + ds * math.sin(th), wrapped
    return x + (math.sin(th1) - math.sin(th)) / k, y - (math.cos(th1) - math.cos(th)) / k, wrapped


def _ref_project(
    t: PieceTable, x: float, y: float, hint: float, search: float
) -> tuple[float, float]:
    s0, lengths, rows = t.float_rows
    two_pi = 2.0 * math.pi
    lo, hi = max(0.0, hint - guidance.BACK_SEARCH_M), min(t.length_m, hint + search)
    i0 = min(max(bisect_right(s0, lo) - 1, 0), len(s0) - 1)
    i1 = min(max(bisect_right(s0, hi) - 1, 0), len(s0) - 1)
    best_d2, s_best, bx, by = math.inf, 0.0, 0.0, 0.0
    for i in range(i0, i1 + 1):
        x0, y0, th0, k = rows[i]
        ln = lengths[i]
        if abs(k) < 1e-15:
            s_loc = min(max((x - x0) * math.cos(th0) + (y - y0) * math.sin(th0), 0.0), ln)
        else:
            sgn = 1.0 if k > 0.0 else -1.0
            rho = 1.0 / abs(k)
            cx, cy = x0 - math.sin(th0) / k, y0 + math.cos(th0) / k
            rel = (sgn * (math.atan2(y - cy, x - cx) - (th0 - sgn * math.pi / 2))) % two_pi
            a_s, b_s = max(lo - s0[i], 0.0), min(hi - s0[i], ln)  # the window on this arc
            if a_s / rho <= rel <= b_s / rho:
                s_loc = rel * rho
            elif (rel - b_s / rho) % two_pi < (a_s / rho - rel) % two_pi:
                s_loc = b_s
            else:
                s_loc = a_s
        s_loc = min(max(min(max(s_loc, lo - s0[i]), hi - s0[i]), 0.0), ln)
        px, py, _ = _ref_pose(t, s0[i] + s_loc)
        d2 = (px - x) ** 2 + (py - y) ** 2
        if d2 < best_d2:
            best_d2, s_best, bx, by = d2, s0[i] + s_loc, px, py
    _, _, th = _ref_pose(t, s_best)
    return s_best, -(x - bx) * math.sin(th) + (y - by) * math.cos(th)


def test_projection_and_course_equal_the_plain_min_max_code() -> None:
    class _Path:
        def __init__(self, table: PieceTable) -> None:
            self.table = table

    rng = np.random.default_rng(11)
    for _ in range(60):
        pieces, x, y, th = [], float(rng.uniform(-500, 500)), float(rng.uniform(-500, 500)), 0.3
        for _ in range(int(rng.integers(1, 6))):
            k = float(rng.choice([0.0, 1 / 80.0, -1 / 120.0, 1 / 300.0]))
            pieces.append(Piece(x, y, th, k, float(rng.choice([0.0, 40.0, 150.0, 420.0]))))
            x, y, th = pieces[-1].end_pose()
        t = PieceTable(tuple(pieces))
        path = _Path(t)
        for _ in range(40):
            s_on = float(rng.uniform(-20.0, t.length_m + 20.0))
            px, py, _ = _ref_pose(t, s_on)
            qx, qy = px + float(rng.normal(0.0, 30.0)), py + float(rng.normal(0.0, 30.0))
            hint = float(rng.choice([0.0, max(s_on - 3.0, 0.0), s_on + 50.0]))
            for s in [s_on, *t.float_rows[0], t.length_m]:  # piece boundaries included
                assert guidance._track(path).pose(s) == _ref_pose(t, s)
            assert guidance.project(path, qx, qy, hint, 300.0) == _ref_project(
                t, qx, qy, hint, 300.0
            )
            s_ref, e_ref = _ref_project(t, qx, qy, hint, 500.0)
            ahead = _ref_pose(t, min(s_ref + 25.0 * 0.1, t.length_m))[2]
            want = (ahead - math.atan(e_ref / 25.0) + math.pi) % (2.0 * math.pi) - math.pi
            assert guidance.course_command(path, qx, qy, 0.0, 25.0, 0.1, hint) == (want, s_ref)


_LOOP = """\
name: trace-text
duration_s: 30
step_s: 1.0
region: {x_min: 0, y_min: 0, x_max: 3000, y_max: 3000}
uavs:
  - {id: 1, x: 100, y: 100, heading_deg: 90, speed_mps: 25, max_bank_deg: 30}
  - {id: 2, x: 100, y: 2900, heading_deg: 90, speed_mps: 25, max_bank_deg: 30}
targets:
  - {id: 1, x: 600, y: 100, radius_m: 100}
  - {id: 2, x: 2500, y: 1500, radius_m: 100, appears_s: 10.55}
  - {id: 3, x: 1500, y: 1500, radius_m: 100, speed_mps: 5, heading_deg: 0}
forbidden:
  - {id: 1, x: 1500, y: 2500, radius_m: 200}
events:
  - {t_s: 20.05, lose_uav: 2}
"""


@dataclass(frozen=True)
class _Decision:
    vehicle_id: int
    target_id: int | None
    path: Any
    course_rad: float


@dataclass(frozen=True)
class _Plan:
    decisions: tuple[_Decision, ...]


class _EastThenNone:
    """UAV 1 flies east for target 1; UAV 2 holds its course with no target."""

    def step(self, world: World) -> _Plan:
        out = []
        for v in world.alive_vehicles():
            out.append(_Decision(v.id, 1 if v.id == 1 else None, None, 0.0 if v.id == 1 else 1.0))
        return _Plan(tuple(out))


def test_serialised_trace_rows_are_json_dumps_of_the_dict_rows() -> None:
    rows: list[dict[str, Any]] = []
    texts: list[str] = []
    sim.run(
        parse_scenario(_LOOP),
        planner=_EastThenNone(),
        objective="x",
        trace=rows.append,
        trace_json=texts.append,
    )
    assert len(rows) == len(texts) == 301
    assert texts == [json.dumps(r, separators=(",", ":")) for r in rows]
    # The rows cover what the text must get right: a pop-up, a loss, a moving target.
    assert not rows[0]["targets"][1]["active"] and rows[-1]["targets"][1]["active"]
    assert rows[-1]["uavs"][1]["alive"] is False and rows[-1]["uavs"][1]["target"] is None
    assert rows[0]["targets"][2]["y"] != rows[-1]["targets"][2]["y"]
