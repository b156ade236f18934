"""Moving targets: straight-line motion that reflects off the region's edges (DESIGN §4).

Pure functions over `world.Target`; the offline simulator and the GCS both use
them, so a moving target is where both expect it to be. Optionally targets also
bounce off forbidden zones (the paper's scenario 6 assumes "targets must not fly
over the FRs"): a target whose disk would move further into a zone's circle has
its velocity mirrored about that zone's radial direction.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

from planner.world import ForbiddenZone, Region, Target


def _fold(pos: float, vel: float, lo: float, hi: float) -> tuple[float, float]:
    """Reflect a 1-D coordinate into [lo, hi] (mirror images), flipping vel on odd bounces."""
    span = hi - lo
    if span <= 0.0:
        return lo, vel
    u = (pos - lo) % (2.0 * span)
    if u > span:
        return hi - (u - span), -vel
    return lo + u, vel


def _bounce_off_zones(
    target: Target, vx: float, vy: float, zones: Sequence[ForbiddenZone]
) -> tuple[float, float]:
    """Mirror (vx, vy) off every zone the target's disk touches while moving into it."""
    for z in zones:
        dx, dy = target.x_m - z.x_m, target.y_m - z.y_m
        dist = math.hypot(dx, dy)
        if dist == 0.0 or dist >= z.radius_m + target.radius_m:
            continue
        nx, ny = dx / dist, dy / dist
        inward = vx * nx + vy * ny
        if inward < 0.0:
            vx, vy = vx - 2.0 * inward * nx, vy - 2.0 * inward * ny
    return vx, vy


def advance_target(
    target: Target, region: Region, dt_s: float, zones: Sequence[ForbiddenZone] = ()
) -> Target:
    """Move one target for dt_s along its course, bouncing off the region edges (and zones)."""
    if target.speed_mps == 0.0 or dt_s == 0.0:
        return target
    vx = target.speed_mps * math.cos(target.theta_rad)
    vy = target.speed_mps * math.sin(target.theta_rad)
    if zones:
        vx, vy = _bounce_off_zones(target, vx, vy, zones)
    x, vx = _fold(target.x_m + vx * dt_s, vx, region.x_min_m, region.x_max_m)
    y, vy = _fold(target.y_m + vy * dt_s, vy, region.y_min_m, region.y_max_m)
    return replace(target, x_m=x, y_m=y, theta_rad=math.atan2(vy, vx))


def advance_targets(
    targets: Sequence[Target],
    region: Region,
    dt_s: float,
    t_s: float | None = None,
    zones: Sequence[ForbiddenZone] = (),
) -> tuple[Target, ...]:
    """Advance every target by dt_s (pure).

    With `t_s` (the time at the start of the step) a target that has not popped
    up yet stays where the scenario puts it, so it appears at its file position.
    With `zones`, targets bounce off them too (keep dt_s small: the bounce is
    decided at the start of the step).
    """
    return tuple(
        t if (t_s is not None and not t.active(t_s)) else advance_target(t, region, dt_s, zones)
        for t in targets
    )
