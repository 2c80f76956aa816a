"""The PX4 airspeed hold: PI on thrust against a first-order airspeed plant."""

from __future__ import annotations

import itertools
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.core.guidance.airspeed_hold import AirspeedHold, AirspeedHoldGains

V_MIN, V_TRIM, V_MAX, TRIM = 15.0, 25.0, 35.0, 0.6


def _plant_v_ss(thrust: float, trim: float = TRIM) -> float:
    """The emulator's PX4 map (sim_bridge autopilot core): piecewise linear through trim."""
    if thrust <= trim:
        return V_MIN + (V_TRIM - V_MIN) * thrust / trim
    return V_TRIM + (V_MAX - V_TRIM) * (thrust - trim) / (1.0 - trim)


def _fly(hold: AirspeedHold, cmd_m_s: float, seconds: float, v0_m_s: float = V_TRIM,
         plant_trim: float = TRIM, tau_s: float = 3.0, dt_s: float = 0.05
         ) -> tuple[float, list[float]]:
    v, thrusts = v0_m_s, []
    for i in range(round(seconds / dt_s)):
        thr = hold.update(i * dt_s, cmd_m_s, v)
        thrusts.append(thr)
        v += (_plant_v_ss(thr, plant_trim) - v) * (1.0 - math.exp(-dt_s / tau_s))
    return v, thrusts


@pytest.mark.parametrize("cmd", [18.0, 22.0, 30.0, 33.0])
def test_reaches_the_commanded_airspeed_with_a_wrong_trim(cmd: float) -> None:
    # The companion believes trim is 0.6, the airframe's true trim is 0.5: the
    # integrator takes up the difference (no steady error), the slew limit holds.
    hold = AirspeedHold(AirspeedHoldGains(trim_thrust=0.6))
    v, thrusts = _fly(hold, cmd, 60.0, plant_trim=0.5)
    assert v == pytest.approx(cmd, abs=0.1)
    assert max(abs(b - a) for a, b in itertools.pairwise(thrusts)) <= 0.5 * 0.05 + 1e-12


def test_no_windup_against_the_limit() -> None:
    # Asked for 45 m/s the aircraft cannot reach: thrust sits at max, and once asked
    # for 25 m/s again it comes off the limit at once rather than after unwinding.
    hold = AirspeedHold(AirspeedHoldGains())
    v, thrusts = _fly(hold, 45.0, 60.0)
    assert thrusts[-1] == 1.0 and v == pytest.approx(V_MAX, abs=0.1)
    assert hold.integral <= 1.0
    v2 = v
    t0 = 60.0
    out = []
    for i in range(100):
        thr = hold.update(t0 + i * 0.05, 25.0, v2)
        out.append(thr)
        v2 += (_plant_v_ss(thr) - v2) * (1.0 - math.exp(-0.05 / 3.0))
    assert out[10] < 1.0  # within half a second


def test_first_update_and_gaps_do_not_step() -> None:
    hold = AirspeedHold(AirspeedHoldGains(trim_thrust=0.6))
    assert hold.update(0.0, 35.0, 20.0) == 0.6  # no time has passed yet
    assert hold.update(0.1, 35.0, 20.0) == pytest.approx(0.65)  # slewed
    assert hold.update(10.0, 35.0, 20.0) == pytest.approx(0.65)  # a gap: restart there
    assert hold.update(10.1, math.nan, 20.0) == pytest.approx(0.65)
    hold.reset()
    assert hold.thrust == 0.6 and hold.integral == 0.0


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(st.floats(0.0, 1.0), st.floats(-100.0, 100.0),
                          st.floats(-100.0, 100.0)), min_size=1, max_size=50))
def test_thrust_stays_within_limits_and_finite(steps: list[tuple[float, float, float]]) -> None:
    g = AirspeedHoldGains(thrust_min=0.1, thrust_max=0.9)
    hold = AirspeedHold(g)
    t = 0.0
    for dt, cmd, v in steps:
        t += dt
        thr = hold.update(t, cmd, v)
        assert math.isfinite(thr) and g.thrust_min <= thr <= g.thrust_max


def test_gains_are_validated() -> None:
    with pytest.raises(ValueError, match="thrust_min < thrust_max"):
        AirspeedHoldGains(thrust_min=0.5, thrust_max=0.5)
    with pytest.raises(ValueError, match="trim_thrust"):
        AirspeedHoldGains(trim_thrust=0.01)
