"""The safety supervisor as a plain state machine: inputs and time in, decisions out."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.service.supervisor import (
    Action,
    Inputs,
    SafetySupervisor,
    State,
    SupervisorConfig,
)

GOOD = Inputs(t_s=0.0, link_alive=True, in_control_mode=True, has_estimate=True,
              estimate_age_s=0.1, inputs_finite=True, mode="GUIDED")


def test_commands_flow_only_in_guided_and_stop_on_the_first_other_heartbeat() -> None:
    sup = SafetySupervisor(SupervisorConfig())
    d = sup.step(GOOD)
    assert d.send and d.state is State.TRACKING
    assert Action.REPOSITION_ENTRY in d.actions  # guided loiter point moved on entry
    assert sup.step(replace(GOOD, t_s=0.05)).actions == ()
    d = sup.step(replace(GOOD, t_s=0.1, in_control_mode=False, mode="LOITER"))
    assert not d.send and d.state is State.OVERRIDE


def test_never_asks_for_the_mode_again_after_the_pilot_left() -> None:
    sup = SafetySupervisor(SupervisorConfig(auto_engage=True))
    loiter = replace(GOOD, in_control_mode=False, mode="LOITER")
    d = sup.step(loiter)
    assert d.state is State.ENGAGING and Action.REQUEST_MODE in d.actions
    assert sup.step(replace(GOOD, t_s=1.0)).send
    for k in range(200):
        d = sup.step(replace(loiter, t_s=2.0 + k))
        assert not d.send and Action.REQUEST_MODE not in d.actions
    # The pilot selects GUIDED again: that is their hand-over, commands resume.
    d = sup.step(replace(GOOD, t_s=300.0))
    assert d.send and d.state is State.TRACKING


def test_no_heartbeat_stops_and_a_return_in_another_mode_counts_as_pilot_left() -> None:
    sup = SafetySupervisor(SupervisorConfig(auto_engage=True))
    sup.step(GOOD)
    d = sup.step(replace(GOOD, t_s=1.0, link_alive=False))
    assert not d.send and d.state is State.WAIT_LINK
    d = sup.step(replace(GOOD, t_s=5.0, in_control_mode=False, mode="RTL"))
    assert d.state is State.OVERRIDE and not d.actions
    assert sup.step(replace(GOOD, t_s=6.0)).send  # back in GUIDED by someone: allowed


def test_coast_then_lost_with_one_reposition() -> None:
    sup = SafetySupervisor(SupervisorConfig(coast_time_s=2.0, lost_time_s=10.0))
    sup.step(GOOD)
    d = sup.step(replace(GOOD, t_s=3.0, estimate_age_s=3.0))
    assert d.send and d.state is State.COASTING
    d = sup.step(replace(GOOD, t_s=10.5, estimate_age_s=10.5))
    assert not d.send and d.state is State.LOST
    assert d.actions == (Action.REPOSITION_LOST, Action.REINITIALISE)
    d = sup.step(replace(GOOD, t_s=11.0, estimate_age_s=11.0))
    assert not d.send and d.actions == ()
    d = sup.step(replace(GOOD, t_s=12.0, has_estimate=False))
    assert d.state is State.WAIT_TRACK and not d.send
    assert sup.step(replace(GOOD, t_s=13.0, estimate_age_s=0.2)).send  # re-acquired


def test_non_finite_inputs_send_nothing() -> None:
    sup = SafetySupervisor(SupervisorConfig())
    assert not sup.step(replace(GOOD, inputs_finite=False)).send
    assert sup.step(replace(GOOD, t_s=0.05)).send


def test_px4_prestreams_setpoints_before_asking_for_offboard() -> None:
    sup = SafetySupervisor(SupervisorConfig(personality="px4", auto_engage=True,
                                            prestream_s=1.0, retry_s=3.0, max_attempts=2))
    hold = replace(GOOD, in_control_mode=False, mode="AUTO.LOITER")
    sends, requests = [], []
    for k in range(200):  # 10 s at 20 Hz, never entering OFFBOARD
        d = sup.step(replace(hold, t_s=k * 0.05))
        sends.append(d.send)
        if Action.REQUEST_MODE in d.actions:
            requests.append(k * 0.05)
    assert sends[0] and requests[0] == pytest.approx(1.0)
    assert requests == pytest.approx([1.0, 4.0])  # retried once, then it gives up
    assert not sends[-1] and sup.state is State.STANDBY


def test_ardupilot_auto_engage_waits_for_a_fresh_estimate() -> None:
    sup = SafetySupervisor(SupervisorConfig(auto_engage=True))
    loiter = replace(GOOD, in_control_mode=False, mode="LOITER")
    d = sup.step(replace(loiter, has_estimate=False))
    assert d.state is State.STANDBY and not d.actions
    d = sup.step(replace(loiter, t_s=1.0))
    assert not d.send and d.actions == (Action.REQUEST_MODE,)


def test_without_auto_engage_it_waits_for_the_pilot() -> None:
    sup = SafetySupervisor(SupervisorConfig(auto_engage=False))
    d = sup.step(replace(GOOD, in_control_mode=False, mode="LOITER"))
    assert d.state is State.STANDBY and not d.send and not d.actions


@given(st.lists(st.tuples(st.booleans(), st.booleans(), st.booleans(), st.floats(0, 30),
                          st.booleans()), min_size=1, max_size=60))
def test_never_sends_outside_guided_except_px4_prestream(
        steps: list[tuple[bool, bool, bool, float, bool]]) -> None:
    for personality in ("ardupilot", "px4"):
        sup = SafetySupervisor(SupervisorConfig(personality=personality, auto_engage=True))
        left = False
        was_in = False
        for k, (alive, in_mode, has_est, age, finite) in enumerate(steps):
            i = Inputs(k * 0.05, alive, in_mode, has_est, age, finite)
            d = sup.step(i)
            if alive:
                left = left or (was_in and not in_mode)
                was_in = in_mode
            if d.send:
                assert alive and finite and has_est
                assert in_mode or (personality == "px4" and not left)
                assert age <= (10.0 if in_mode else 2.0)
            assert not (left and not in_mode and Action.REQUEST_MODE in d.actions)


def test_config_is_validated() -> None:
    with pytest.raises(ValueError, match="coast_time_s < lost_time_s"):
        SupervisorConfig(coast_time_s=5.0, lost_time_s=5.0)
    with pytest.raises(ValueError, match="personality"):
        SupervisorConfig(personality="inav")
    assert math.isfinite(SupervisorConfig().retry_s)
