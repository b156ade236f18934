"""Ground-truth trace writer (DESIGN §5): JSON Lines of the vehicles' true states."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TextIO

from sitl_mock.vehicle import MockVehicle


class TraceWriter:
    """Writes one line every `interval_s` of simulated time (at most 1 s), flushed each line."""

    def __init__(self, path: Path, interval_s: float) -> None:
        self.interval_s = min(interval_s, 1.0)
        self._file: TextIO = path.open("w", encoding="utf-8")
        self._next_s = 0.0

    def maybe_write(self, t_s: float, vehicles: list[MockVehicle]) -> None:
        if t_s + 1e-9 < self._next_s:
            return
        self._next_s = t_s + self.interval_s
        line = {
            "t": round(t_s, 4),
            "uavs": [
                {
                    "id": v.uav_id,
                    "x": round(v.x_m, 3),
                    "y": round(v.y_m, 3),
                    "heading_deg": round(v.heading_deg, 3),
                    "alive": v.alive,
                    "target": None,
                    "alt_m": round(v.alt_rel_m, 2),
                    "speed_mps": round(v.speed_mps, 3),
                    "mode": int(v.mode),
                    "armed": v.armed,
                }
                for v in vehicles
            ],
            "targets": [],
        }
        self._file.write(json.dumps(line, separators=(",", ":")) + "\n")
        self._file.flush()

    def close(self) -> None:
        self._file.close()
