"""Plan one period for a hand-built world with uavplan's public API and print the decisions.

    python examples/embed_planner.py

What an embedding (a ROS 2 node, another ground station) does every planning period:
build a `World` from its own vehicle and target states, call `Planner.step`, and fly
each `Decision`'s course. Keep one `Planner` for the whole mission: it remembers
assignments, visits and rule state between periods.
"""

from planner import (
    ForbiddenZone,
    Planner,
    PlannerConfig,
    Region,
    Target,
    Vehicle,
    World,
    compass_deg_to_theta,
    theta_to_compass_deg,
)


def uav(vehicle_id: int, x_m: float, y_m: float, heading_deg: float) -> Vehicle:
    """A 25 m/s UAV with a 30 degree bank limit; the planner's angles are radians CCW from east."""
    theta = float(compass_deg_to_theta(heading_deg))
    return Vehicle(vehicle_id, x_m, y_m, theta, speed_mps=25.0, max_bank_deg=30.0)


world = World(
    t_s=0.0,
    region=Region(0.0, 0.0, 12000.0, 8000.0),
    vehicles=(
        uav(1, 500.0, 500.0, heading_deg=45.0),
        uav(2, 900.0, 600.0, heading_deg=90.0),
    ),
    targets=(
        Target(1, 3000.0, 2000.0, radius_m=300.0, tau_s=100.0),
        Target(2, 9000.0, 6000.0, radius_m=300.0, tau_s=100.0),
        Target(3, 4000.0, 7000.0, radius_m=300.0, tau_s=100.0),
    ),
    zones=(ForbiddenZone(1, 6000.0, 4000.0, radius_m=800.0),),
)

planner = Planner(PlannerConfig(objective="paper"))
result = planner.step(world)
for d in result.decisions:
    course = float(theta_to_compass_deg(d.course_rad))
    print(f"UAV {d.vehicle_id}: target {d.target_id}, mode {d.mode}, course {course:.1f} deg")
print("events:", ", ".join(result.events) or "none")
