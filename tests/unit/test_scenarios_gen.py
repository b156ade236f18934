"""uavplan-scenarios: seeded, byte-identical, feasible missions; `check` of bad files."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.scenario import Scenario, parse_scenario
from planner.sim import scenarios_cli
from planner.sim.scenarios_gen import FAMILIES, generate_mission, turn_radius_m
from planner.units import compass_deg_to_theta


def _turning_circles(x: float, y: float, theta: float, r: float) -> list[tuple[float, float]]:
    """Centres of the left and right turning circles of a pose (independent of geometry.avoid)."""
    return [(x - d * r * math.sin(theta), y + d * r * math.cos(theta)) for d in (1.0, -1.0)]


def _circle_clearance(cx: float, cy: float, r: float, zones: np.ndarray) -> float:
    if not zones.shape[0]:
        return math.inf
    return float((np.hypot(zones[:, 0] - cx, zones[:, 1] - cy) - zones[:, 2] - r).min())


def assert_feasible(s: Scenario) -> None:
    zones = np.array([[z.x_m, z.y_m, z.radius_m] for z in s.forbidden]).reshape(-1, 3)
    r = max(turn_radius_m(u.speed_mps, u.max_bank_deg) for u in s.uavs)
    assert r >= max(
        u.speed_mps**2 / (9.80665 * math.tan(math.radians(u.max_bank_deg))) for u in s.uavs
    )
    for u in s.uavs:
        th = float(compass_deg_to_theta(u.heading_deg))
        best = max(
            _circle_clearance(cx, cy, r, zones) for cx, cy in _turning_circles(u.x_m, u.y_m, th, r)
        )
        # room to turn: one turning circle keeps the planner's margin (r) from every zone
        assert best > r, f"UAV {u.id} has no room to turn ({best:.1f} m)"
    for t in s.targets:
        for k in range(24):
            th = 2 * math.pi * k / 24
            best = max(
                _circle_clearance(cx, cy, r, zones)
                for cx, cy in _turning_circles(t.x_m, t.y_m, th, r)
            )
            assert best > 0.0, f"target {t.id} heading {k * 15} deg: no clear loiter circle"


@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 10**6), family=st.sampled_from(FAMILIES))
def test_every_generated_mission_is_valid_and_feasible(seed: int, family: str) -> None:
    text = generate_mission(family, seed, 900.0)
    s = parse_scenario(text, "gen")
    assert s.name == f"{family}-{seed}"
    assert s.duration_s == 900.0
    assert_feasible(s)
    n, k, m = len(s.uavs), len(s.targets), len(s.forbidden)
    assert {u.id for u in s.uavs} == set(range(1, n + 1))
    if family == "surveillance":
        assert 2 <= n <= 8 and 4 <= k <= 20 and 0 <= m <= 8
        assert not s.events and all(t.speed_mps == 0 and t.appears_s == 0 for t in s.targets)
    elif family == "dynamic":
        assert any(t.speed_mps > 0 for t in s.targets)
        assert any(t.appears_s > 0 for t in s.targets)
        assert all(t.appears_s < s.duration_s for t in s.targets)
        lost = [e.lose_uav for e in s.events]
        assert len(lost) <= 2 and len(set(lost)) == len(lost) and len(lost) < n
        assert any(t.appears_s == 0 for t in s.targets)
    else:
        assert 8 <= m <= 16


def test_cluttered_zones_overlap_and_targets_sit_near_them() -> None:
    overlaps = near = total = 0
    for seed in range(3):
        s = parse_scenario(generate_mission("cluttered", seed), "c")
        z = s.forbidden
        overlaps += sum(
            math.hypot(a.x_m - b.x_m, a.y_m - b.y_m) < a.radius_m + b.radius_m
            for i, a in enumerate(z)
            for b in z[i + 1 :]
        )
        for t in s.targets:
            total += 1
            near += min(math.hypot(t.x_m - q.x_m, t.y_m - q.y_m) - q.radius_m for q in z) < 1000.0
    assert overlaps >= 3
    assert near >= total // 2


def test_same_seed_gives_the_same_files_byte_for_byte(tmp_path: Path) -> None:
    for out in ("a", "b"):
        args = ["generate", "--family", "dynamic", "--count", "3", "--seed", "5"]
        assert scenarios_cli.main([*args, "--out", str(tmp_path / out)]) == 0
    names = sorted(p.name for p in (tmp_path / "a").iterdir())
    assert names == ["dynamic-000005.yaml", "dynamic-000006.yaml", "dynamic-000007.yaml"]
    for name in names:
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    # mission i of a run is the mission of seed S+i alone, and seeds differ
    assert (tmp_path / "a" / names[1]).read_text() == generate_mission("dynamic", 6)
    assert generate_mission("dynamic", 6) != generate_mission("dynamic", 7)
    assert generate_mission("surveillance", 6) != generate_mission("cluttered", 6)


GOOD = """\
name: ok
duration_s: 100
region: {x_min: 0, y_min: 0, x_max: 5000, y_max: 5000}
uavs:
  - {id: 1, x: 500, y: 500, heading_deg: 0, speed_mps: 20, max_bank_deg: 30}
targets:
  - {id: 1, x: 4000, y: 4000, radius_m: 200}
forbidden:
  - {id: 1, x: 2500, y: 2500, radius_m: 300}
"""


def test_check_names_each_bad_file_on_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    good = tmp_path / "good.yaml"
    good.write_text(GOOD)
    unknown = tmp_path / "unknown.yaml"
    unknown.write_text(GOOD.replace("duration_s: 100", "duration_s: 100\nspeed: 3"))
    inside = tmp_path / "inside.yaml"
    inside.write_text(GOOD.replace("x: 500, y: 500", "x: 2500, y: 2600"))
    # target 60 m from a zone's edge: at some headings both loiter circles cut the zone
    tight = tmp_path / "tight.yaml"
    tight.write_text(GOOD.replace("x: 4000, y: 4000", "x: 2860, y: 2500"))
    cramped = tmp_path / "cramped.yaml"
    cramped.write_text(
        GOOD.replace("x: 500, y: 500, heading_deg: 0", "x: 2500, y: 2850, heading_deg: 90")
    )
    files = [good, unknown, inside, tight, cramped, tmp_path / "missing.yaml"]
    assert scenarios_cli.main(["check", *map(str, files)]) == 2
    out, err = capsys.readouterr()
    assert out == f"ok {good}\n"
    lines = err.splitlines()
    assert len(lines) == 5
    assert lines[0].startswith(f"{unknown}: ") and "speed" in lines[0] and "unknown key" in lines[0]
    assert (
        lines[1].startswith(f"{inside}: uavs[0] (id 1)") and "inside forbidden zone 1" in lines[1]
    )
    assert lines[2].startswith(f"{tight}: targets[0] (id 1): infeasible: no loiter circle")
    assert lines[3].startswith(f"{cramped}: uavs[0] (id 1): infeasible: no turning circle")
    assert lines[4].startswith(f"{tmp_path / 'missing.yaml'}: cannot read")
    assert "Traceback" not in err


def test_generated_files_pass_check(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert (
        scenarios_cli.main(
            [
                "generate",
                "--family",
                "cluttered",
                "--count",
                "2",
                "--seed",
                "0",
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    files = sorted(map(str, tmp_path.glob("*.yaml")))
    capsys.readouterr()
    assert scenarios_cli.main(["check", *files]) == 0
    assert capsys.readouterr().out.splitlines() == [f"ok {f}" for f in files]


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["generate", "--family", "swarm", "--count", "1", "--seed", "0", "--out", "x"], "swarm"),
        (
            ["generate", "--family", "dynamic", "--count", "0", "--seed", "0", "--out", "x"],
            "--count",
        ),
        (["generate", "--family", "dynamic", "--count", "1", "--seed", "0"], "--out"),
        (["check"], "FILE"),
    ],
)
def test_bad_generate_arguments_exit_2_with_one_line(
    args: list[str], needle: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert scenarios_cli.main(args) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and needle in err
