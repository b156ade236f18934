"""GUIDED 90° course changes on real ArduPlane SITL: the reference the mock is tuned to.

test_mock_turning.py holds the mock to MEASURED_S; here the same client-side timing
(guided_turns.py, vehicle clock) is taken on the real binary, so a new ArduPlane that
turns differently fails here before the mock silently drifts from it.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from typing import Any

import pytest
from arduplane_sitl import Home, SitlFleet
from guided_turns import hold_course, take_off_into_guided, turn_times

from link.geo import GeoFrame, Origin

pytestmark = [pytest.mark.integration, pytest.mark.slow]

MEASURED_S = {20.0: 17.0, 30.0: 13.1, 45.0: 11.1, 65.0: 9.1}
"""90° turn times at 23.5 m/s demanded by bank limit (docs/sitl.md; test_mock_turning): three
runs on this binary agreed within 0.2 s."""
SPEED_MPS = 23.5
FRAME = GeoFrame(Origin(-35.363261, 149.165230, 584.0))
STREAM_HZ = 10.0


def test_sitl_90_degree_turn_times_match_the_reference(
    arduplane_sitl: Callable[..., SitlFleet], mav_client: Callable[..., Any]
) -> None:
    fleet = arduplane_sitl(FRAME, speedup=20)
    [inst] = fleet.start([Home.local(FRAME, 0.0, 0.0, 0.0)])
    c = mav_client(inst.spare_port)
    take_off_into_guided(c, inst, SPEED_MPS, STREAM_HZ)
    hold_course(c, 0.0, settle_s=20.0)  # level, at speed, before the first turn
    times = turn_times(c, list(MEASURED_S), STREAM_HZ)
    for bank, t in times.items():
        assert t == pytest.approx(MEASURED_S[bank], rel=0.10), (bank, times)
    banks = sorted(times)
    assert all(times[a] > times[b] for a, b in itertools.pairwise(banks)), times
    # and far slower than the ideal Dubins turn the paper assumes
    ideal_30 = math.radians(85.0) / (9.80665 * math.tan(math.radians(30.0)) / SPEED_MPS)
    assert times[30.0] > 1.5 * ideal_30
