"""planner.sim: the offline harness (simulator, target motion, metrics, plots, benchmark,
scenario generator, sweeps) and the uavplan-sim, uavplan-bench, uavplan-scenarios and
uavplan-sweep command lines.

It may import the rest of planner; nothing outside planner.sim imports it
(tests/unit/test_layering.py).
"""
