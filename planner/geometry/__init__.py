"""planner.geometry: geometry, geodesy, Dubins paths, the tangent graph, forbidden-zone
avoidance, loiter circles and the compiled ETA kernels.

The lowest layer of the planner: it imports only itself, planner.errors and
planner.units (tests/unit/test_layering.py).
"""
