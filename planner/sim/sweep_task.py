"""One sweep run as a pure task: what `uavplan-sweep` hands a Dask worker, and its row.

A run is (scenario text, objective, vehicle model, duration, physics step,
seed) -> the `uavplan-sim` summary of that mission, its wall time and the
versions that computed it. `run_mission` never raises: a mission that fails
becomes a row with `status = "error"` and the one-line reason in `error`.

Row layout (one Parquet row per run, `planner.sim.sweep` writes them):

- the run's parameters: `run_id`, `mission_id`, `family`, `mission_seed`,
  `scenario_file`, `scenario`, `objective`, `vehicle_model`, `duration_s`,
  `physics_dt_s`, `seed`;
- `status`, `error`, `wall_s` (wall-clock seconds of the run on its worker),
  `cpu_s` (CPU seconds of its worker process meanwhile: the steadier figure on
  a shared machine),
  `worker` (host:pid), `version.uavplan`, `version.numpy`, ... ;
- every summary key: scalars as columns of the same name; a mapping of
  fixed keys is flattened with dots (`plan_time_ms.median`); a mapping keyed
  by UAV or target id (`visits`, `visit_sequence`, `per_target`) is
  JSON-encoded text in a column of its name; and `summary_json`, the whole
  summary exactly as `uavplan-sim --json` writes it.

Identity: `run_id` hashes every parameter that changes the result (the
scenario's text, not its file name), so a resumed sweep recognises finished
runs wherever the file lives; `mission_id` hashes the scenario text alone and
pairs runs of different objectives on the same mission.
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import socket
import time
from dataclasses import asdict, dataclass
from importlib import metadata
from typing import Any

VERSIONED = ("uavplan", "numpy", "scipy", "numba")


@dataclass(frozen=True)
class RunSpec:
    """One mission to fly: everything a worker needs, nothing it must read from disk."""

    scenario_text: str
    objective: str
    vehicle_model: str = "ideal"
    duration_s: float | None = None
    """Mission seconds; None = the file's duration_s (the sweep always sets it)."""
    physics_dt_s: float = 0.1
    seed: int = 0
    """Recorded only (the closed loop is deterministic), as `uavplan-sim --seed`."""
    family: str = ""
    """Generator family, "" for a scenario file."""
    mission_seed: int | None = None
    """Generator seed of the mission, None for a scenario file."""
    scenario_file: str = ""
    """Where the text came from ("" when generated)."""

    @property
    def mission_id(self) -> str:
        return hashlib.sha256(self.scenario_text.encode()).hexdigest()[:16]

    @property
    def run_id(self) -> str:
        key = {
            "scenario_text": self.scenario_text,
            "objective": self.objective,
            "vehicle_model": self.vehicle_model,
            "duration_s": self.duration_s,
            "physics_dt_s": self.physics_dt_s,
            "seed": self.seed,
        }
        return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:24]


def estimated_cost(spec: RunSpec) -> float:
    """A run's relative cost (UAVs x targets x seconds), to start the longest runs first.

    Planning work per step grows with the UAV-target pairs; with the longest
    runs first, the last runs of a sweep are short ones and no worker idles
    long at the end (longest-processing-time-first order).
    """
    from planner.scenario import parse_scenario

    try:
        s = parse_scenario(spec.scenario_text)
    except Exception:
        return 0.0
    duration = spec.duration_s if spec.duration_s is not None else s.duration_s
    return float(len(s.uavs) * max(1, len(s.targets)) * duration)


def versions() -> dict[str, str]:
    """Versions of the code that computes a run (this process's)."""
    out = {"python": platform.python_version()}
    for name in VERSIONED:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "unknown"
    return out


def _is_id_map(value: dict[str, Any]) -> bool:
    return all(str(k).lstrip("-").isdigit() for k in value)  # an empty map too


def flatten_summary(summary: dict[str, Any]) -> dict[str, Any]:
    """Summary JSON -> Parquet columns (module doc: dotted, JSON-encoded or as is)."""
    out: dict[str, Any] = {}
    for key, value in summary.items():
        if isinstance(value, dict) and not _is_id_map(value):
            for sub, v in value.items():
                if isinstance(v, dict | list):
                    out[f"{key}.{sub}"] = json.dumps(v, sort_keys=True)
                else:
                    out[f"{key}.{sub}"] = v
        elif isinstance(value, dict | list):
            out[key] = json.dumps(value, sort_keys=True)
        else:
            out[key] = value
    out["summary_json"] = json.dumps(summary, allow_nan=False)
    return out


def base_row(spec: RunSpec) -> dict[str, Any]:
    """The parameter columns of a run's row."""
    d = asdict(spec)
    del d["scenario_text"]
    scenario = ""
    for line in spec.scenario_text.splitlines():
        if line.startswith("name:"):
            scenario = line.split(":", 1)[1].strip().strip("'\"")
            break
    return {
        "run_id": spec.run_id,
        "mission_id": spec.mission_id,
        **d,
        "scenario": scenario,
    }


def run_mission(spec: RunSpec) -> dict[str, Any]:
    """Fly one mission as `uavplan-sim` would and return its row; never raises."""
    from planner.scenario import parse_scenario
    from planner.sim import simulator as sim
    from planner.sim.cli import planner_config

    row = base_row(spec)
    row["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    for name, v in versions().items():
        row[f"version.{name}"] = v
    start, cpu = time.perf_counter(), time.process_time()
    try:
        scenario = parse_scenario(spec.scenario_text, spec.scenario_file or row["scenario"])
        config = planner_config(scenario, spec.objective)
        result = sim.run(
            scenario,
            config,
            vehicle_model=spec.vehicle_model,
            physics_dt_s=spec.physics_dt_s,
            duration_s=spec.duration_s,
            seed=spec.seed,
        )
    except Exception as exc:  # the row carries it: one failed mission never stops a sweep
        reason = " ".join(str(exc).split()) or type(exc).__name__
        row.update(status="error", error=f"{type(exc).__name__}: {reason}")
        row["wall_s"] = time.perf_counter() - start
        row["cpu_s"] = time.process_time() - cpu
        return row
    row["wall_s"] = time.perf_counter() - start
    row["cpu_s"] = time.process_time() - cpu
    row.update(status="ok", error=None)
    row.update(flatten_summary(result.summary))
    return row
