"""The one simulated clock of a mock process.

Simulated time advances only in physics steps (`Fleet.step`); this clock says
how much simulated time *should* have elapsed by now at the requested speedup,
and slips (re-anchors) when the process cannot keep up, so a slow machine runs
slower than asked instead of bursting. `achieved_speedup` is what really
happened.
"""

from __future__ import annotations

import time
from collections.abc import Callable


class SimClock:
    """Maps real (monotonic) time to the simulated time that is due."""

    def __init__(self, speedup: float, monotonic: Callable[[], float] = time.monotonic) -> None:
        if not speedup > 0:
            raise ValueError("speedup must be positive")
        self.speedup = speedup
        self._now = monotonic
        self._real0 = monotonic()
        self._sim0 = 0.0
        self._start_real = self._real0

    def due_s(self) -> float:
        """Simulated time that should have been reached by now."""
        return self._sim0 + (self._now() - self._real0) * self.speedup

    def real_delay_s(self, sim_t_s: float) -> float:
        """Real seconds from now until simulated time `sim_t_s` is due (<= 0 if overdue)."""
        return (sim_t_s - self.due_s()) / self.speedup

    def slip_to(self, sim_t_s: float) -> None:
        """Re-anchor so that `sim_t_s` is due now (after falling behind)."""
        self._real0 = self._now()
        self._sim0 = sim_t_s

    def real_elapsed_s(self) -> float:
        return self._now() - self._start_real

    def achieved_speedup(self, sim_t_s: float) -> float:
        real = self.real_elapsed_s()
        return sim_t_s / real if real > 0 else 0.0
