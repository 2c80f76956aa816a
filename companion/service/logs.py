"""Structured logs: one line per event, ``key=value`` pairs or a JSON object.

Call sites pass the event name and fields: ``log_event(log, "mode_change",
mode="LOITER", t_s=12.3)``; the formatter renders them. Configuration lives
here and is applied by the daemon only (libraries never configure logging).
"""

from __future__ import annotations

import json
import logging
import math
import sys
from typing import Any


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.6g}" if math.isfinite(v) else str(v)
    s = str(v)
    return json.dumps(s) if (" " in s or "=" in s or not s) else s


class KeyValueFormatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        fields = getattr(record, "fields", {})
        parts = [f"level={record.levelname.lower()}", f"logger={record.name}",
                 f"event={_fmt(record.getMessage())}"]
        parts += [f"{k}={_fmt(v)}" for k, v in fields.items()]
        return " ".join(parts)


class JsonFormatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        out = {"level": record.levelname.lower(), "logger": record.name,
               "event": record.getMessage()}
        for k, v in getattr(record, "fields", {}).items():
            out[k] = v if not (isinstance(v, float) and not math.isfinite(v)) else str(v)
        return json.dumps(out, default=str)


def log_event(logger: logging.Logger, event: str, level: int = logging.INFO,
              **fields: Any) -> None:
    """Log ``event`` with structured ``fields`` (rendered by the configured formatter)."""
    if logger.isEnabledFor(level):
        logger.log(level, event, extra={"fields": fields})


class _StderrHandler(logging.StreamHandler):  # type: ignore[type-arg]
    """Writes to whatever ``sys.stderr`` is at the time (it may be replaced, e.g. by a test)."""

    @property
    def stream(self) -> Any:
        return sys.stderr

    @stream.setter
    def stream(self, _value: Any) -> None:
        pass


def configure_logging(fmt: str = "kv", level: str = "info") -> None:
    """Send the ``companion`` loggers to stderr in ``kv`` or ``json`` lines."""
    handler = _StderrHandler()
    handler.setFormatter(JsonFormatter() if fmt == "json" else KeyValueFormatter())
    root = logging.getLogger("companion")
    root.handlers[:] = [handler]
    root.setLevel(level.upper())
    root.propagate = False
