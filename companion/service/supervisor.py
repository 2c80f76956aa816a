"""The safety supervisor: a sans-io state machine that owns every failsafe.

Each tick it is told what the vehicle tracker and the estimator know (link
alive, mode, estimate age, finiteness) and answers whether a SET_ATTITUDE_TARGET
may go out this tick, plus one-off actions (ask for the mode, move the guided
loiter point). Rules (docs/mavlink.md, "The safety supervisor"):

- commands only while the autopilot's last heartbeat shows GUIDED (ArduPlane)
  or OFFBOARD (PX4), or while PX4 setpoints are pre-streamed just before we ask
  for OFFBOARD ourselves;
- the first tick after a heartbeat shows another mode sends nothing, and once
  the pilot (or the autopilot's own failsafe) has left the mode the service
  never asks for it again, not even after a restart (the loop keeps the
  decision in ``engage.state_file``; ``pilot_left`` starts from it); the pilot
  may hand control back by selecting it, which counts once the heartbeat has
  shown it unchanged for ``handback_s`` (a lone heartbeat is not a pilot);
- mode flapping (``Inputs.mode_flapping``): nothing is sent and nothing is
  taken as the pilot's intent, neither a hand-back nor an engagement; if it
  starts while commanding, it counts as the pilot leaving;
- estimate older than ``coast_time_s``: keep orbiting the prediction;
  older than ``lost_time_s``: reposition a loiter at the last estimate, stop;
- no heartbeat for the link timeout: stop and wait;
- any non-finite input: nothing is sent.
It never reads a clock: time comes in with the inputs.
"""

from __future__ import annotations

import enum
import math
from collections import Counter
from dataclasses import dataclass


class State(enum.Enum):
    WAIT_LINK = "wait_link"  # no autopilot heartbeat within the timeout
    WAIT_TRACK = "wait_track"  # no estimate yet (or lost and not yet re-acquired)
    STANDBY = "standby"  # vehicle not in GUIDED/OFFBOARD; waiting for the pilot
    ENGAGING = "engaging"  # asked for the mode ourselves (PX4: pre-streaming)
    TRACKING = "tracking"  # commands flow on a fresh estimate
    COASTING = "coasting"  # commands flow on a predicted estimate
    LOST = "lost"  # estimate too old: loiter at it, no commands
    OVERRIDE = "override"  # the pilot left the mode: never ask for it again


STATE_CODES: dict[State, int] = {s: i for i, s in enumerate(State)}


class Action(enum.Enum):
    REQUEST_MODE = "request_mode"  # DO_SET_MODE GUIDED / OFFBOARD
    REPOSITION_ENTRY = "reposition_entry"  # guided loiter point to the estimate, on entry
    REPOSITION_LOST = "reposition_lost"  # loiter at the last estimate, commands stop
    SET_AIRSPEED = "set_airspeed"  # DO_CHANGE_SPEED on entry, when configured
    REINITIALISE = "reinitialise"  # estimate lost: the next detection starts a new track


@dataclass(frozen=True, slots=True)
class SupervisorConfig:
    personality: str = "ardupilot"
    auto_engage: bool = False
    reposition_on_entry: bool = True
    set_airspeed: bool = False
    coast_time_s: float = 2.0
    lost_time_s: float = 10.0
    prestream_s: float = 1.0
    retry_s: float = 3.0
    max_attempts: int = 3
    handback_s: float = 2.0  # the mode steady this long before a hand-back counts

    def __post_init__(self) -> None:
        if not 0.0 < self.coast_time_s < self.lost_time_s:
            raise ValueError("need 0 < coast_time_s < lost_time_s")
        if self.personality not in ("ardupilot", "px4"):
            raise ValueError(f"personality {self.personality!r} not 'ardupilot' or 'px4'")
        if not (self.prestream_s > 0.0 and self.retry_s > 0.0 and self.max_attempts >= 1):
            raise ValueError("need prestream_s > 0, retry_s > 0, max_attempts >= 1")
        if not (math.isfinite(self.handback_s) and self.handback_s >= 0.0):
            raise ValueError("need handback_s >= 0")


@dataclass(frozen=True, slots=True)
class Inputs:
    """What the supervisor is told each tick."""

    t_s: float
    link_alive: bool
    in_control_mode: bool  # last heartbeat shows GUIDED / OFFBOARD
    has_estimate: bool
    estimate_age_s: float  # now - time of the last accepted detection
    inputs_finite: bool  # own state, estimate and command finite
    mode: str = ""
    own_fresh: bool = True  # a recent own position fix exists
    mode_steady_s: float = math.inf  # since the heartbeat's mode last changed
    mode_flapping: bool = False  # more mode changes in the window than a pilot makes


@dataclass(frozen=True, slots=True)
class Decision:
    state: State
    send: bool  # a SET_ATTITUDE_TARGET may go out this tick
    actions: tuple[Action, ...] = ()
    reason: str = ""


class SafetySupervisor:
    """Plain state machine; ``step(inputs) -> Decision`` once per tick."""

    def __init__(self, config: SupervisorConfig, pilot_left: bool = False) -> None:
        """``pilot_left``: an override kept from before a restart."""
        self.config = config
        self.state = State.WAIT_LINK
        self.pilot_left = pilot_left
        self.handback_pending = False  # the mode shown again, not yet for handback_s
        self.refused: Counter[str] = Counter()  # hand-backs refused, by reason
        self.was_in_control = False
        self.lost_latched = False
        self.entry_reposition_pending = False
        self.attempts = 0
        self.last_request_t_s = -float("inf")
        self.prestream_start_t_s: float | None = None
        self.transitions: list[tuple[float, State, str]] = []

    def _go(self, t_s: float, state: State, reason: str) -> None:
        if state != self.state:
            self.transitions.append((t_s, state, reason))
            self.state = state

    def step(self, i: Inputs) -> Decision:
        d = self._step(i)
        self._go(i.t_s, d.state, d.reason)
        return d

    def _step(self, i: Inputs) -> Decision:
        c = self.config
        if not i.link_alive:
            # Keep was_in_control: a link that comes back showing LOITER means the pilot left.
            return Decision(State.WAIT_LINK, False, (), "no_heartbeat")
        actions: list[Action] = []
        if not i.in_control_mode or (i.mode_flapping and self.was_in_control):
            if self.was_in_control:
                self.pilot_left = True
                self.was_in_control = False
            if self.handback_pending:
                self.handback_pending = False
                self.refused["handback_unsteady"] += 1
            self.prestream_start_t_s = self.prestream_start_t_s if not self.pilot_left else None
            if self.pilot_left:
                reason = "mode_flapping" if i.mode_flapping else f"pilot_left_mode:{i.mode}"
                return Decision(State.OVERRIDE, False, (), reason)
            if i.mode_flapping:
                self.prestream_start_t_s = None
                return Decision(State.STANDBY, False, (), "mode_flapping")
            return self._engage(i)
        # In GUIDED / OFFBOARD.
        if not self.was_in_control and (i.mode_flapping or (
                self.pilot_left and i.mode_steady_s < c.handback_s)):
            # Not (yet) the pilot's hand-back, nor an entry we can trust.
            self.handback_pending = self.pilot_left
            state = State.OVERRIDE if self.pilot_left else State.STANDBY
            return Decision(state, False, (),
                            "mode_flapping" if i.mode_flapping else "handback_pending")
        self.handback_pending = False
        if not self.was_in_control:
            self.was_in_control = True
            self.pilot_left = False  # the pilot handed control back
            self.prestream_start_t_s = None
            self.attempts = 0
            self.entry_reposition_pending = c.reposition_on_entry
            if c.set_airspeed:
                actions.append(Action.SET_AIRSPEED)
        if self.entry_reposition_pending and i.has_estimate and i.inputs_finite:
            # On entry, or as soon as a track exists if there was none at entry.
            self.entry_reposition_pending = False
            actions.append(Action.REPOSITION_ENTRY)
        if not i.has_estimate:
            return Decision(State.WAIT_TRACK, False, tuple(actions), "no_estimate")
        if i.estimate_age_s > c.lost_time_s:
            if not self.lost_latched:
                self.lost_latched = True
                actions += [Action.REPOSITION_LOST, Action.REINITIALISE]
            return Decision(State.LOST, False, tuple(actions), "estimate_lost")
        self.lost_latched = False
        if not i.own_fresh:
            return Decision(State.WAIT_TRACK, False, tuple(actions), "no_own_position")
        if not i.inputs_finite:
            return Decision(self.state if self.state in (State.TRACKING, State.COASTING)
                            else State.TRACKING, False, tuple(actions), "non_finite_input")
        if i.estimate_age_s > c.coast_time_s:
            return Decision(State.COASTING, True, tuple(actions), "estimate_coasting")
        return Decision(State.TRACKING, True, tuple(actions), "tracking")

    def _engage(self, i: Inputs) -> Decision:
        c = self.config
        fresh = i.has_estimate and i.estimate_age_s <= c.coast_time_s
        if not c.auto_engage or not fresh:
            self.prestream_start_t_s = None
            reason = "estimate_not_fresh" if c.auto_engage else f"waiting_for_pilot:{i.mode}"
            return Decision(State.STANDBY, False, (), reason)
        if self.attempts >= c.max_attempts and i.t_s - self.last_request_t_s > c.retry_s:
            return Decision(State.STANDBY, False, (), "engage_gave_up")
        if not (i.inputs_finite and i.own_fresh):
            return Decision(State.ENGAGING, False, (), "non_finite_input")
        actions: list[Action] = []
        send = False
        if c.personality == "px4":
            # PX4 accepts OFFBOARD only while setpoints already stream (> 2 Hz).
            if self.prestream_start_t_s is None:
                self.prestream_start_t_s = i.t_s
            send = True
            ready = i.t_s - self.prestream_start_t_s >= c.prestream_s
        else:
            ready = True
        if (ready and self.attempts < c.max_attempts
                and i.t_s - self.last_request_t_s >= c.retry_s):
            self.attempts += 1
            self.last_request_t_s = i.t_s
            actions.append(Action.REQUEST_MODE)
        return Decision(State.ENGAGING, send, tuple(actions), "auto_engage")
