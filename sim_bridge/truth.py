"""The truth log: JSON Lines of vehicle and target states, detections and events.

One JSON object per line, each with ``kind`` and simulated ``t_s``:

- ``header`` (first line): ``scenario``, ``personality``, ``origin``
  (``lat_deg``, ``lon_deg``, ``alt_m``), ``epoch_s`` (UNIX time of t_s = 0),
  ``format`` (1);
- ``state`` (at the truth rate): ``target`` {north_m, east_m, heading_rad,
  speed_m_s, turn_rate_rad_s} and ``vehicles`` [{sysid, north_m, east_m, alt_m,
  lat_deg, lon_deg, alt_amsl_m, heading_rad, course_rad, airspeed_m_s,
  groundspeed_m_s, roll_rad, pitch_rad, climb_rate_m_s, mode, armed}];
- ``detection``: sysid, range_m, bearing_rad, sigma_range_m, sigma_bearing_rad,
  observer_north_m, observer_east_m (what went out as TARGET_RELATIVE);
- ``event``: sysid, event (mode | failsafe | guided_timeout | ...), detail.

Frame: local NED about the origin (= home); radians; altitude above the origin.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import IO, Any


def _clean(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None  # JSON has no inf/nan
    return value


class TruthLog:
    """Writes the JSONL truth log (or nothing, with ``path=None``)."""

    def __init__(self, path: str | Path | None) -> None:
        self._f: IO[str] | None = None
        if path is not None:
            p = Path(path)
            p.parent.mkdir(parents=True, exist_ok=True)
            self._f = p.open("w", encoding="utf-8")
        self.records = 0

    @property
    def enabled(self) -> bool:
        return self._f is not None

    def write(self, record: dict[str, Any]) -> None:
        if self._f is None:
            return
        self._f.write(json.dumps({k: _clean(v) for k, v in record.items()},
                                 separators=(",", ":")) + "\n")
        self.records += 1

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None


def read_truth(path: str | Path) -> list[dict[str, Any]]:
    """All records of a truth log (for tests and evaluation)."""
    with Path(path).open(encoding="utf-8") as f:
        return [json.loads(line) for line in f if line.strip()]
