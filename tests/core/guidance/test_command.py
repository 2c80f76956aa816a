"""Commands: finite and within limits for any finite input; conversions against closed forms."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.core.geometry import GRAVITY_M_S2
from companion.core.guidance import (
    CommandLimits,
    IclglGains,
    L1LoiterGains,
    LvfgGains,
    OwnKinematics,
    TargetKinematics,
    accel_to_bank_rad,
    bank_to_turn_rate_rad_s,
    iclgl,
    l1_loiter,
    limit_bank_rate,
    lvfg,
    make_command,
)

anything = st.floats(allow_nan=False, allow_infinity=False)
nonneg = st.floats(min_value=0.0, allow_nan=False, allow_infinity=False)
direction = st.sampled_from(["cw", "ccw"])
LIMITS = CommandLimits()


def _within(limits: CommandLimits, bank: float, prev: float, dt: float) -> None:
    assert abs(bank) <= limits.bank_limit_rad
    if math.isfinite(prev) and abs(prev) <= limits.bank_limit_rad and dt > 0.0:
        assert abs(bank - prev) <= limits.bank_rate_limit_rad_s * dt * (1 + 1e-12) + 1e-15


@given(own=st.tuples(anything, anything, anything, anything, nonneg, anything),
       tgt=st.tuples(anything, anything, anything, anything, anything),
       wind=st.tuples(anything, anything), law=st.sampled_from(["iclgl", "lvfg", "l1"]),
       direction=direction, feedforward=st.booleans(), last_nu=anything,
       inside=st.sampled_from(["paper", "symmetric"]),
       prev=st.floats(-0.785, 0.785), dt=st.floats(0.0, 1.0), t=anything)
def test_any_finite_input_gives_a_finite_command_within_limits(
        own: tuple[float, ...], tgt: tuple[float, ...], wind: tuple[float, float], law: str,
        direction: str, feedforward: bool, last_nu: float, inside: str, prev: float,
        dt: float, t: float) -> None:
    o = OwnKinematics(*own)
    g = TargetKinematics(*tgt)
    if law == "iclgl":
        a = iclgl(o, g, wind, IclglGains(direction=direction,  # type: ignore[arg-type]
                                         turn_feedforward=feedforward,
                                         inside=inside)).lateral_accel_m_s2  # type: ignore[arg-type]
    elif law == "lvfg":
        a = lvfg(o, g, wind, LvfgGains(direction=direction)).lateral_accel_m_s2  # type: ignore[arg-type]
    else:
        a = l1_loiter(o, g, wind, L1LoiterGains(direction=direction),  # type: ignore[arg-type]
                      last_nu).lateral_accel_m_s2
    cmd = make_command(t, a, o.airspeed_m_s, LIMITS, prev, dt)
    assert cmd.is_finite()
    _within(LIMITS, cmd.bank_rad, prev, dt)
    assert abs(cmd.lateral_accel_m_s2) <= LIMITS.lateral_accel_limit_m_s2 * (1 + 1e-12)
    assert abs(cmd.turn_rate_rad_s) <= (LIMITS.lateral_accel_limit_m_s2
                                        / LIMITS.min_airspeed_m_s) * (1 + 1e-12)


@given(a=st.floats(allow_nan=True), prev=st.floats(allow_nan=True), dt=st.floats(allow_nan=True),
       va=st.floats(allow_nan=True))
def test_even_non_finite_demands_give_finite_commands(a: float, prev: float, dt: float,
                                                      va: float) -> None:
    cmd = make_command(0.0, a, va, LIMITS, prev, dt)
    assert cmd.is_finite()
    assert abs(cmd.bank_rad) <= LIMITS.bank_limit_rad


@pytest.mark.parametrize("bank_deg", [-30.0, 0.0, 10.0, 44.0])
def test_bank_and_turn_rate_of_a_coordinated_turn(bank_deg: float) -> None:
    a = GRAVITY_M_S2 * math.tan(math.radians(bank_deg))
    assert accel_to_bank_rad(a, LIMITS) == pytest.approx(math.radians(bank_deg))
    assert bank_to_turn_rate_rad_s(accel_to_bank_rad(a, LIMITS), 25.0, LIMITS) \
        == pytest.approx(a / 25.0)


def test_bank_is_clamped_and_rate_limited() -> None:
    assert accel_to_bank_rad(1e6, LIMITS) == LIMITS.bank_limit_rad
    assert accel_to_bank_rad(-math.inf, LIMITS) == -LIMITS.bank_limit_rad
    step = LIMITS.bank_rate_limit_rad_s * 0.02
    assert limit_bank_rate(0.7, 0.0, 0.02, LIMITS) == pytest.approx(step)
    assert limit_bank_rate(-0.7, 0.1, 0.02, LIMITS) == pytest.approx(0.1 - step)
    assert limit_bank_rate(0.01, 0.0, 0.02, LIMITS) == 0.01
    assert limit_bank_rate(0.5, 0.2, 0.0, LIMITS) == 0.2  # no time, no change
    assert limit_bank_rate(0.5, math.nan, 0.02, LIMITS) == 0.5  # no previous command


def test_command_is_self_consistent() -> None:
    cmd = make_command(3.0, 4.0, 25.0, LIMITS)
    assert cmd.lateral_accel_m_s2 == pytest.approx(GRAVITY_M_S2 * math.tan(cmd.bank_rad))
    assert cmd.turn_rate_rad_s == pytest.approx(cmd.lateral_accel_m_s2 / 25.0)
    assert cmd.t_s == 3.0


def test_limits_are_validated() -> None:
    with pytest.raises(ValueError, match="bank_limit_rad"):
        CommandLimits(bank_limit_rad=math.radians(85.0))
    with pytest.raises(ValueError, match="bank_rate"):
        CommandLimits(bank_rate_limit_rad_s=0.0)
