"""uavplan.sitl_mock: mock ArduPlane-like MAVLink vehicles (asyncio).

`sitl_mock` imports `planner` (for the shared kinematics); it never imports `link`.
"""
