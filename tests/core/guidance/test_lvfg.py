"""LVFG (Frew, Lawrence & Morris 2008): field geometry and the moving-target/wind correction."""

from __future__ import annotations

import math

import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from companion.core.guidance import (
    LvfgGains,
    OwnKinematics,
    TargetKinematics,
    lvfg,
    lvfg_field_unit,
)
from companion.core.guidance.lvfg import lvfg_heading_cmd

R = 200.0
pos = st.floats(-3000.0, 3000.0)
sign = st.sampled_from([1.0, -1.0])


@given(pos, pos, sign)
def test_field_has_unit_norm_and_points_inward_outside(n: float, e: float, s: float) -> None:
    r = math.hypot(n, e)
    assume(r > 1.0)
    fn, fe = lvfg_field_unit(n, e, R, s)
    assert math.hypot(fn, fe) == pytest.approx(1.0, rel=1e-9)
    radial = (fn * n + fe * e) / r
    # Lyapunov V = (r^2 - rd^2)^2 decreases along the field: radial speed opposes r - R.
    assert radial == pytest.approx(-(r * r - R * R) / (r * r + R * R), abs=1e-9)


def test_cw_field_on_the_circle_is_clockwise() -> None:
    fn, fe = lvfg_field_unit(R, 0.0, R, 1.0)  # north of the target
    assert (fn, fe) == pytest.approx((0.0, 1.0))  # eastward: clockwise seen from above
    fn, fe = lvfg_field_unit(R, 0.0, R, -1.0)
    assert (fn, fe) == pytest.approx((0.0, -1.0))


@given(pos, pos, st.floats(-10.0, 10.0), st.floats(-10.0, 10.0), st.floats(-8.0, 8.0),
       st.floats(-8.0, 8.0), st.floats(20.0, 30.0), sign)
def test_commanded_air_velocity_has_the_airspeed_and_ground_velocity_along_field(
        n: float, e: float, vtn: float, vte: float, wn: float, we: float, va: float,
        s: float) -> None:
    assume(math.hypot(n, e) > 1.0)
    # Progress along the field needs the aircraft faster through the air than the
    # target moves relative to the air (|v_t - w| < Va); beyond that no heading gives it.
    assume(math.hypot(vtn - wn, vte - we) < va)
    tgt = TargetKinematics(0.0, 0.0, vtn, vte)
    psi_d = lvfg_heading_cmd(n, e, tgt, (wn, we), va, R, s)
    # Ground velocity = air velocity + wind; minus the target's, it must lie along f.
    un = va * math.cos(psi_d) + wn - vtn
    ue = va * math.sin(psi_d) + we - vte
    fn, fe = lvfg_field_unit(n, e, R, s)
    assert fn * ue - fe * un == pytest.approx(0.0, abs=1e-6)
    assert fn * un + fe * ue > 0.0


def test_heading_rate_loop_is_zero_on_the_orbit() -> None:
    # Flying the circle exactly along the field, the command is the turn rate V/R.
    own = OwnKinematics(R, 0.0, 0.0, 25.0, 25.0)
    out = lvfg(own, TargetKinematics(0.0, 0.0), (0.0, 0.0), LvfgGains())
    assert out.heading_cmd_rad == pytest.approx(math.pi / 2)
    assert out.heading_rate_cmd_rad_s == pytest.approx(25.0 / R, rel=1e-4)
    assert out.lateral_accel_m_s2 == pytest.approx(25.0**2 / R, rel=1e-4)


def test_gains_are_validated() -> None:
    with pytest.raises(ValueError, match="heading_gain"):
        LvfgGains(heading_gain_1_s=0.0)
