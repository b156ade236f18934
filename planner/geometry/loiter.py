"""End-of-mission loiter circles that stay clear of the forbidden zones.

An autopilot's own LOITER mode circles the point where it was entered: the
vehicle flies out from that point to the loiter radius and around, sweeping a
disk of about twice its turn radius. Far from the zones that is fine
(`loiter_mode_is_clear`). Next to a zone the ground station instead hands the
vehicle a circle tangent to its current path, chosen by
`planner.geometry.avoid.safe_loiter`, that keeps a margin from every zone.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from planner.geometry.avoid import safe_loiter
from planner.geometry.dubins import Piece


@dataclass(frozen=True)
class LoiterCircle:
    """A circle a vehicle can hold: centre, radius and direction (local metres)."""

    x_m: float
    y_m: float
    radius_m: float
    ccw: bool
    """True = counter-clockwise (a left turn)."""


def exit_loiter_circle(
    pose: ArrayLike, r_min: float, zones: ArrayLike, margin_m: float
) -> LoiterCircle | None:
    """A loiter circle tangent to `pose` (x, y, theta) keeping `margin_m` from every zone.

    `zones` is the (M, 3) array of true zones; they are grown by the margin, and
    failing that the plain zones are tried. None when no clear circle exists
    within `safe_loiter`'s reach.
    """
    z = np.asarray(zones, dtype=np.float64).reshape(-1, 3)
    for grow in (margin_m, 0.0):
        inflated = z.copy()
        inflated[:, 2] += grow
        path = safe_loiter(pose, r_min, inflated)
        if path is None:
            continue
        circle = path.pieces[-1]  # safe_loiter always ends on a full turning circle
        if not isinstance(circle, Piece) or circle.kappa_per_m == 0.0:
            continue
        d = 1.0 if circle.kappa_per_m > 0 else -1.0
        r = 1.0 / abs(circle.kappa_per_m)
        cx = circle.x_m - d * r * np.sin(circle.theta_rad)
        cy = circle.y_m + d * r * np.cos(circle.theta_rad)
        return LoiterCircle(float(cx), float(cy), r, d > 0)
    return None


def loiter_mode_is_clear(
    x_m: float, y_m: float, r_turn_m: float, zones: ArrayLike, margin_m: float
) -> bool:
    """True when loitering around (x, y) itself keeps `margin_m` from every zone.

    Entering LOITER at (x, y), a vehicle that turns no tighter than `r_turn_m`
    stays within 2 r_turn_m of that point (it rolls out onto the circle from its
    centre), so the point needs a clearance of 2 r_turn_m + margin.
    """
    z = np.asarray(zones, dtype=np.float64).reshape(-1, 3)
    if not z.shape[0]:
        return True
    clearance = np.hypot(z[:, 0] - x_m, z[:, 1] - y_m) - z[:, 2]
    return bool(clearance.min() > 2.0 * r_turn_m + margin_m)
