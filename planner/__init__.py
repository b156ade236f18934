"""uavplan's planner: the pure, deterministic core (no I/O, no asyncio, no MAVLink).

Everything here is plain functions over frozen dataclasses and numpy arrays, so a
rule or a reward term can be called in a test with three numbers.

The public API (docs/api.md): build a `World` (or load a `Scenario` and take its
`initial_world()`), call `Planner(config).step(world)` once per planning period and
read the `Decision` of each vehicle from the `PlanResult`.

Layout (docs/architecture.md): the decision modules at this level (world, scenario,
reward, assign, rules, exits, patrol, tracks, planner, guidance, kinematics),
`planner.geometry` under them (geometry, Dubins paths, the tangent graph, forbidden-zone
avoidance, the compiled kernels) and `planner.sim`, the offline harness (simulator,
metrics, plots, benchmark, sweeps and the CLIs), which may import the rest and is
never imported by it.

The names below are loaded on first use, so `import planner.units` (or any other
submodule) does not pay for scipy and the planner.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from planner.errors import MatrixError, PlannerError, ScenarioError
    from planner.planner import Decision, Planner, PlannerConfig, PlanResult
    from planner.reward import OBJECTIVES
    from planner.scenario import Scenario, load_scenario, parse_scenario
    from planner.units import compass_deg_to_theta, theta_to_compass_deg
    from planner.world import ForbiddenZone, Region, Target, Vehicle, World

_EXPORTS = {
    "Planner": "planner.planner",
    "PlannerConfig": "planner.planner",
    "PlanResult": "planner.planner",
    "Decision": "planner.planner",
    "World": "planner.world",
    "Vehicle": "planner.world",
    "Target": "planner.world",
    "ForbiddenZone": "planner.world",
    "Region": "planner.world",
    "Scenario": "planner.scenario",
    "load_scenario": "planner.scenario",
    "parse_scenario": "planner.scenario",
    "OBJECTIVES": "planner.reward",
    "PlannerError": "planner.errors",
    "ScenarioError": "planner.errors",
    "MatrixError": "planner.errors",
    "compass_deg_to_theta": "planner.units",
    "theta_to_compass_deg": "planner.units",
}

__all__ = [
    "OBJECTIVES",
    "Decision",
    "ForbiddenZone",
    "MatrixError",
    "PlanResult",
    "Planner",
    "PlannerConfig",
    "PlannerError",
    "Region",
    "Scenario",
    "ScenarioError",
    "Target",
    "Vehicle",
    "World",
    "compass_deg_to_theta",
    "load_scenario",
    "parse_scenario",
    "theta_to_compass_deg",
]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'planner' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
