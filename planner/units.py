"""Angle conventions and the turn-radius formula (DESIGN §3).

Interfaces speak compass headings in degrees (0 = north, 90 = east, clockwise).
Inside the maths we use the paper's convention (eqs 9-11): a course angle `theta`
in radians, counter-clockwise from the +x (east) axis, so that
x' = V cos(theta), y' = V sin(theta).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

G_MPS2 = 9.80665
"""Standard gravity, m/s^2."""

TWO_PI = 2.0 * np.pi


def wrap_pi(angle_rad: ArrayLike) -> NDArray[np.float64]:
    """Wrap angles to [-pi, pi)."""
    a = np.asarray(angle_rad, dtype=np.float64)
    return np.asarray((a + np.pi) % TWO_PI - np.pi, dtype=np.float64)


def wrap_2pi(angle_rad: ArrayLike) -> NDArray[np.float64]:
    """Wrap angles to [0, 2 pi)."""
    return np.asarray(np.asarray(angle_rad, dtype=np.float64) % TWO_PI, dtype=np.float64)


def compass_deg_to_theta(heading_deg: ArrayLike) -> NDArray[np.float64]:
    """Compass heading (deg, 0 = north, clockwise) -> math course angle (rad, CCW from east)."""
    return wrap_pi(np.pi / 2.0 - np.radians(np.asarray(heading_deg, dtype=np.float64)))


def theta_to_compass_deg(theta_rad: ArrayLike) -> NDArray[np.float64]:
    """Math course angle (rad, CCW from east) -> compass heading in [0, 360) degrees."""
    deg = (90.0 - np.degrees(np.asarray(theta_rad, dtype=np.float64))) % 360.0
    # Guard the float edge where -tiny % 360 rounds to exactly 360.0.
    return np.asarray(np.where(deg >= 360.0, 0.0, deg), dtype=np.float64)


def min_turn_radius_m(speed_mps: ArrayLike, max_bank_deg: ArrayLike) -> NDArray[np.float64]:
    """R_min = V^2 / (g tan(max_bank)) (eq 13), in metres."""
    v = np.asarray(speed_mps, dtype=np.float64)
    bank = np.radians(np.asarray(max_bank_deg, dtype=np.float64))
    return np.asarray(v * v / (G_MPS2 * np.tan(bank)), dtype=np.float64)
