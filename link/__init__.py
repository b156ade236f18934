"""uavplan.link: MAVLink I/O and the asyncio ground-control service.

`link` imports `planner`; it never imports `sitl_mock` (they meet only over MAVLink).
"""
