"""The parts every setting is made of: a default, a unit, a check and its reason, a doc.

``setting(...)`` is a dataclass field carrying them in its metadata; the loader
(:mod:`companion.service.settings`) runs the check on every value read and
fails with the setting's dotted name and the reason.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import field
from typing import Any


class SettingsError(ValueError):
    """A setting that cannot be used; the message starts with its dotted name."""


Check = Callable[[Any], bool]


def setting(default: Any, unit: str, check: Check | None = None, why: str = "",
            doc: str = "") -> Any:
    """A settings field: its default, unit, check, why the check failed, and its doc."""
    return field(default=default, metadata={"unit": unit, "check": check, "why": why,
                                            "doc": doc})


def positive(v: float) -> bool:
    return math.isfinite(v) and v > 0.0


def in_range(lo: float, hi: float, lo_open: bool = True) -> Check:
    return lambda v: math.isfinite(v) and (lo < v if lo_open else lo <= v) and v <= hi


def parses(parse: Callable[[str], object], error: type[Exception]) -> Check:
    """A check that ``parse`` accepts the value (raises nothing of ``error``)."""

    def check(v: str) -> bool:
        try:
            parse(v)
        except error:
            return False
        return True

    return check
