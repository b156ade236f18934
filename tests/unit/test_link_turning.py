"""link.turning: the effective turn radius the planner should use for a live vehicle."""

from __future__ import annotations

import math

import numpy as np
import pytest

from link.turning import TrackPoint, predicted_turn_radius_m, turn_radius_from_track
from planner.kinematics import Batch, IdealDubins
from planner.units import compass_deg_to_theta, min_turn_radius_m


def fly(model: IdealDubins, speed: float, start_deg: float, target_deg: float) -> list[TrackPoint]:
    b = Batch(
        np.zeros(1),
        np.zeros(1),
        np.array([float(compass_deg_to_theta(start_deg))]),
        np.array([speed]),
        np.zeros(1),
    )
    cmd = np.array([float(compass_deg_to_theta(target_deg))])
    track = [TrackPoint(0.0, 0.0, 0.0, start_deg)]
    for i in range(1, 400):
        b = model.step_arrays(b, cmd, np.array([speed]), 0.1)
        course = (90.0 - math.degrees(float(b.theta_rad[0]))) % 360.0
        track.append(TrackPoint(i * 0.1, float(b.x_m[0]), float(b.y_m[0]), course))
    return track


@pytest.mark.parametrize(("start", "target"), [(0.0, 90.0), (200.0, 110.0), (350.0, 80.0)])
def test_an_ideal_dubins_turn_measures_r_min(start: float, target: float) -> None:
    r_min = float(min_turn_radius_m(25.0, 30.0))
    m = turn_radius_from_track(
        fly(IdealDubins(math.radians(30.0)), 25.0, start, target), start, target
    )
    assert m is not None
    assert m.effective_radius_m == pytest.approx(r_min, rel=0.03)
    assert m.duration_s == pytest.approx(math.pi / 2 * r_min / 25.0, rel=0.1)


def test_a_turn_that_never_completes_measures_nothing() -> None:
    track = [TrackPoint(float(i), 0.0, 25.0 * i, 0.0) for i in range(20)]
    assert turn_radius_from_track(track, 0.0, 90.0) is None


@pytest.mark.parametrize("bank", [20.0, 30.0, 45.0])
def test_the_arduplane_model_flies_wider_than_ideal_dubins(bank: float) -> None:
    ideal = float(min_turn_radius_m(23.5, bank))
    assert predicted_turn_radius_m(23.5, bank) > 1.2 * ideal
