"""link.web.replay: mission records and traces as frames; the player's seek, play and speed."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

import pytest

from link.missionlog import MissionLog
from link.web.model import DashboardModel
from link.web.replay import Player, ReplayError, load

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "configs" / "scenarios" / "scenario-2.yaml"


def _record(log_dir: Path) -> dict[float, dict[int, tuple[float, float]]]:
    """A small mission record: 2 vehicles for 60 s, vehicle 2 silent from t=30."""
    rec = MissionLog.open(log_dir, name="scenario-2", scenario_path=SCENARIO, fleet_path="f")
    truth: dict[float, dict[int, tuple[float, float]]] = {}
    rec.add_event(0.0, "start", detail="{}")
    for k in range(61):
        t = float(k)
        for vid in (1, 2):
            x, y = 1000.0 + 25.0 * t + 7 * vid, 2000.0 + 100.0 * vid
            rec.add_vehicle_state(t, vid, x, y, 90.0, 25.0, vid == 1 or t < 30.0, 1)
            truth.setdefault(t, {})[vid] = (x, y)
        rec.checkpoint(t)
    rec.add_event(60.0, "stop", detail="stopped")
    rec.checkpoint(60.0)
    rec.close()
    return truth


def _positions(model: DashboardModel) -> tuple[float, dict[int, tuple[int, int]]]:
    st = model.full()["state"]
    return st["t"], {v[0]: (v[1], v[2]) for v in st["vehicles"]}


def test_record_replays_the_recorded_positions_and_seeks_both_ways(tmp_path: Path) -> None:
    truth = _record(tmp_path)
    rec = load(tmp_path)
    assert rec.layout.name == "scenario-2" and len(rec.layout.zones) == 2
    assert (rec.t0, rec.t1, len(rec.frames)) == (0.0, 60.0, 61)
    model = DashboardModel(rec.layout)
    player = Player(rec, model, playing=False)
    for t in (45.0, 12.0, 33.0):  # forward, back, forward again
        epoch = model.epoch
        player.seek(t)
        shown_t, pos = _positions(model)
        assert shown_t == t
        assert pos == {vid: (round(x), round(y)) for vid, (x, y) in truth[t].items()}
        assert (model.epoch != epoch) == (t == 12.0)  # only a backwards seek starts over
    assert model.link_state(2, 33.0) == "lost"
    kinds = [e[2] for e in model.full()["events"]]
    assert kinds == ["start", "lost"]


async def test_player_controls_play_pause_speed_and_seek(tmp_path: Path) -> None:
    _record(tmp_path)
    rec = load(tmp_path / "mission.sqlite")
    model = DashboardModel(rec.layout)
    async with Player(rec, model, speed=10.0, playing=False) as player:
        assert await player.control({"type": "seek", "t": 20})
        assert await player.control({"type": "speed", "x": 50})
        assert not await player.control({"type": "speed", "x": -1})
        assert not await player.control({"type": "seek", "t": "soon"})
        assert not await player.control({"type": "rewind"})
        assert await player.control({"type": "play"})
        assert player.status()["replay"]["playing"]
        # played at 50x to the end in (60 - 20) / 50 s of host time, then stops by itself
        for _ in range(100):
            if not player.playing:
                break
            await asyncio.sleep(0.05)
        assert player.t_s == rec.t1 and not player.playing
        assert model.frame is not None and model.frame.t_s == 60.0


def test_trace_replays_with_or_without_its_scenario(tmp_path: Path) -> None:
    trace = tmp_path / "run.jsonl"
    rows = [
        {
            "t": float(t),
            "uavs": [{"id": 1, "x": 2000.0 + 50 * t, "y": 2000.0, "heading_deg": 90.0,
                      "alive": True, "target": 1}],
            "targets": [{"id": 1, "x": 3000.0, "y": 2000.0, "radius_m": 300.0, "active": True}],
        }
        for t in range(41)
    ]  # fmt: skip
    trace.write_text("".join(json.dumps(r) + "\n" for r in rows), encoding="utf-8")
    bare = load(trace)
    assert bare.layout.zones == () and [t.id for t in bare.layout.targets] == [1]
    with_sc = load(trace, SCENARIO)
    assert len(with_sc.layout.zones) == 2
    for rec in (bare, with_sc):
        model = DashboardModel(rec.layout)
        Player(rec, model, playing=False).seek(40.0)
        # inside the disk (x >= 2700) from t = 14: visited, last visit now
        assert model.visits == 1
        assert model.full()["state"]["targets"][0][4] == 26.0


def test_unreplayable_sources_are_one_line_errors(tmp_path: Path) -> None:
    (tmp_path / "empty.jsonl").write_text("", encoding="utf-8")
    (tmp_path / "junk.jsonl").write_text("not json\n", encoding="utf-8")
    (tmp_path / "shape.jsonl").write_text('{"t": 1}\n', encoding="utf-8")
    (tmp_path / "nolog").mkdir()
    cases = {
        tmp_path / "missing": "no such file",
        tmp_path / "nolog": "no mission.sqlite",
        tmp_path / "empty.jsonl": "empty",
        tmp_path / "junk.jsonl": "not a JSON Lines trace",
        tmp_path / "shape.jsonl": "not a DESIGN §5 trace row",
    }
    for path, what in cases.items():
        with pytest.raises(ReplayError, match=what) as err:
            load(path)
        assert "\n" not in str(err.value) and str(path) in str(err.value)
