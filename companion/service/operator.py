"""What the pilot's ground station shows of the service: a STATUSTEXT for each change.

QGroundControl lists STATUSTEXT in its messages and speaks the ones at WARNING
and above; MAVProxy prints them on its console. Each supervisor transition gets
one, at a severity a pilot would give it (losing the target or the autopilot's
heartbeat is a warning, tracking is a notice), and the health windows' warnings
go out the same way (:mod:`companion.service.health`). A state that flaps
(tracking and coasting through a few missed detections) says so at most once
every ``REPEAT_S``; the log has every transition. Texts start with ``TRK:`` and
fit STATUSTEXT's 50 characters. The tables: docs/mavlink.md ("Operator messages:
`STATUSTEXT`").
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from companion.adapters.mavlink.commands import CommandSender
from companion.adapters.mavlink.modes import Personality, external_control_mode_name
from companion.service.supervisor import State
from tracking_dialect import mavlink

REPEAT_S = 5.0  # the same state's text again only after this long

WARNING, NOTICE, INFO = (mavlink.MAV_SEVERITY_WARNING, mavlink.MAV_SEVERITY_NOTICE,
                         mavlink.MAV_SEVERITY_INFO)


def transition_text(state: State, mode: str, personality: Personality,
                    radius_m: float, first: bool = False) -> tuple[int, str]:
    """(severity, text) for entering ``state``; ``mode`` is the autopilot's now.

    ``first``: the service's first state (at start no heartbeat is not a loss).
    """
    want = external_control_mode_name(personality)
    if first and state is State.WAIT_LINK:
        return INFO, "TRK: waiting for the autopilot's heartbeat"
    texts: dict[State, tuple[int, str]] = {
        State.WAIT_LINK: (WARNING, "TRK: autopilot heartbeat lost, not commanding"),
        State.WAIT_TRACK: (INFO, "TRK: waiting for the target"),
        State.STANDBY: (INFO, f"TRK: standby, select {want} to track"),
        State.ENGAGING: (NOTICE, f"TRK: engaging, asking for {want}"),
        State.TRACKING: (NOTICE, f"TRK: tracking, orbit R {radius_m:.0f} m"),
        State.COASTING: (WARNING, "TRK: no detections, orbiting the prediction"),
        State.LOST: (WARNING, "TRK: target lost, loiter at last estimate"),
        State.OVERRIDE: (NOTICE, f"TRK: pilot took over ({mode or '?'}), stopped"),
    }
    severity, text = texts[state]
    return severity, text[:50]


class OperatorFeedback:
    """Sends the STATUSTEXTs (see the module docstring) through ``send``."""

    def __init__(self, personality: Personality, radius_m: float,
                 send: Callable[[Any], bool]) -> None:
        self.personality = personality
        self.radius_m = radius_m
        self._send = send
        self._last_s: dict[State, float] = {}
        self.sent = 0
        self.suppressed = 0

    def transition(self, t_s: float, state: State, mode: str) -> None:
        if t_s - self._last_s.get(state, -math.inf) < REPEAT_S:
            self.suppressed += 1
            return
        first = not self._last_s
        self._last_s[state] = t_s
        severity, text = transition_text(state, mode, self.personality, self.radius_m, first)
        self.text(severity, text)

    def text(self, severity: int, text: str) -> None:
        if self._send(CommandSender.statustext(severity, text)):
            self.sent += 1


__all__ = ["REPEAT_S", "OperatorFeedback", "transition_text"]
