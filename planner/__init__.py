"""uavplan.planner: the pure, deterministic core (no I/O, no asyncio, no MAVLink).

Everything here is plain functions over frozen dataclasses and numpy arrays, so a
rule or a reward term can be called in a test with three numbers.
"""
