"""Flight record: a MAVLink ``.tlog`` of all traffic and a JSONL of per-tick internals.

The tlog is the format pymavlink's tools read (``mavutil.mavlink_connection``,
``mavlogdump.py``): each frame preceded by its time as a big-endian uint64 of
microseconds since the UNIX epoch. The service clock is monotonic (wall or
simulated), so stamps are ``epoch_at_open + (t_s - t_s_at_open)``. The JSONL
has one object per tick (``"kind": "tick"``) and per detection
(``"kind": "detection"``), floats as numbers and non-finite values as null;
each carries ``unix_s`` beside its ``t_s``, on the tlog's clock, and the first
line (``"kind": "start"``) says where the two clocks meet, so a tick and the
frames around it line up in any tool.
"""

from __future__ import annotations

import json
import math
import struct
import time
from pathlib import Path
from typing import IO, Any

TLOG_NAME = "flight.tlog"
JSONL_NAME = "ticks.jsonl"


def _clean(v: Any) -> Any:
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_clean(x) for x in v]
    return v


class FlightRecorder:
    """Writes ``flight.tlog`` and ``ticks.jsonl`` into a folder; a context manager."""

    def __init__(self, directory: Path | str, t0_s: float, tlog: bool = True,
                 jsonl: bool = True, epoch_s: float | None = None) -> None:
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.t0_s = t0_s
        self.epoch_s = time.time() if epoch_s is None else epoch_s
        self._tlog: IO[bytes] | None = (self.directory / TLOG_NAME).open("wb") if tlog else None
        self._jsonl: IO[str] | None = ((self.directory / JSONL_NAME).open("w") if jsonl
                                       else None)
        self.now_s = t0_s
        self.frames = 0
        self.records = 0
        self.record({"kind": "start", "t_s": t0_s, "tlog": TLOG_NAME if tlog else None})

    def __enter__(self) -> FlightRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def frame(self, data: bytes, t_s: float | None = None) -> None:
        """Append one raw MAVLink frame (in or out) to the tlog."""
        if self._tlog is None:
            return
        t = self.now_s if t_s is None else t_s
        usec = round(self.unix_s(t) * 1e6)
        self._tlog.write(struct.pack(">Q", usec) + data)
        self.frames += 1

    def record(self, obj: dict[str, Any]) -> None:
        """Append one JSON object (a tick or a detection) to the JSONL."""
        if self._jsonl is None:
            return
        t_s = obj.get("t_s")
        if isinstance(t_s, float | int):
            obj = {**obj, "unix_s": self.unix_s(float(t_s))}
        self._jsonl.write(json.dumps(_clean(obj), separators=(",", ":")) + "\n")
        self.records += 1

    def unix_s(self, t_s: float) -> float:
        """A service-clock time on the tlog's clock (UNIX seconds)."""
        return self.epoch_s + (t_s - self.t0_s)

    def flush(self) -> None:
        for f in (self._tlog, self._jsonl):
            if f is not None:
                f.flush()

    def close(self) -> None:
        for f in (self._tlog, self._jsonl):
            if f is not None and not f.closed:
                f.close()


def read_jsonl(path: Path | str) -> list[dict[str, Any]]:
    """All records of a ``ticks.jsonl`` (a folder holding one is accepted too)."""
    p = Path(path)
    if p.is_dir():
        p = p / JSONL_NAME
    with p.open() as f:
        return [json.loads(line) for line in f if line.strip()]
