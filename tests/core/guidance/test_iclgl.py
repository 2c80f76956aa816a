"""ICLGL (paper eq. 21) against closed forms: equilibrium, linearisation, mirror, eq. 18."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.core.guidance import (
    IclglGains,
    OwnKinematics,
    TargetKinematics,
    iclgl,
    iclgl_accel_cw,
)

V, R = 25.0, 200.0
angle = st.floats(-math.pi, math.pi)
pos = st.floats(-2000.0, 2000.0)
speed = st.floats(15.0, 35.0)
tspeed = st.floats(0.0, 10.0)


@pytest.mark.parametrize("eps", [0.5, 1.0, 1.5])
def test_equilibrium_is_the_circle_flown_tangentially(eps: float) -> None:
    # eq. 19: on the circle with chi = 0 the demand is the centripetal V^2 / R.
    assert iclgl_accel_cw(V, 0.0, R, R, eps, 10.0) == pytest.approx(V * V / R)
    # Just inside the circle (the d < 0 branch) it is continuous.
    assert iclgl_accel_cw(V, 0.0, R - 1e-9, R, eps, 10.0) == pytest.approx(V * V / R)


def _rhs(x: np.ndarray, eps: float, k: float) -> np.ndarray:
    """(d, chi)' under eqs. 16 + 21."""
    d, chi = x
    r = R + d
    a = iclgl_accel_cw(V, chi, r, R, eps, k)
    return np.array([V * math.sin(chi), V * math.cos(chi) / r - a / V])


@pytest.mark.parametrize("eps", [0.5, 1.0, 1.5])
def test_linearisation_matches_eq_31(eps: float) -> None:
    """One-sided Jacobian at (R, 0) on d >= 0 gives d'' + eps k V/R d' + 2 k (V/R)^2 d = 0."""
    k = 10.0
    h = 1e-6
    x0 = np.zeros(2)
    jac = np.column_stack([(_rhs(x0 + h * e, eps, k) - _rhs(x0, eps, k)) / h
                           for e in np.eye(2)])
    # Characteristic polynomial s^2 - tr s + det of the Jacobian.
    tr, det = np.trace(jac), np.linalg.det(jac)
    # eq. 31 in d: the velocity term is eps k V/R; the stiffness is 2k (V/R)^2 plus
    # the geometric 1/r curvature term (V/R)^2 that eq. 30 drops, so compare both.
    assert -tr == pytest.approx(eps * k * V / R, rel=1e-4)
    assert det == pytest.approx((2.0 * k + 1.0) * (V / R) ** 2, rel=1e-4)


@pytest.mark.parametrize("eps", [0.5, 1.0, 1.5])
def test_inside_branches_linearised(eps: float) -> None:
    """From inside (d < 0): eq. 21 has only the geometric stiffness (V/R)^2; the
    symmetric variant has the outside's (2k + 1) (V/R)^2; both keep eps k V/R damping."""
    k, h = 10.0, 1e-6

    def rhs(x: np.ndarray, inside: str) -> np.ndarray:
        d, chi = x
        r = R + d
        a = iclgl_accel_cw(V, chi, r, R, eps, k, inside)  # type: ignore[arg-type]
        return np.array([V * math.sin(chi), V * math.cos(chi) / r - a / V])

    for inside, stiffness in (("paper", 1.0), ("symmetric", 2.0 * k + 1.0)):
        x0 = np.zeros(2)
        jac = np.column_stack([(rhs(x0, inside) - rhs(x0 - h * e, inside)) / h
                               for e in np.eye(2)])
        assert -np.trace(jac) == pytest.approx(eps * k * V / R, rel=1e-4)
        assert np.linalg.det(jac) == pytest.approx(stiffness * (V / R) ** 2, rel=1e-4)
    # Continuous across d = 0 for any chi.
    for chi in np.linspace(-3.0, 3.0, 13):
        out = iclgl_accel_cw(V, chi, R, R, eps, k)
        assert iclgl_accel_cw(V, chi, R - 1e-9, R, eps, k, "symmetric") == pytest.approx(out)


def test_gains_are_validated() -> None:
    with pytest.raises(ValueError, match="eps \\* k"):
        IclglGains(eps=0.09, k=10.0)
    with pytest.raises(ValueError, match="radius_m"):
        IclglGains(radius_m=0.0)
    with pytest.raises(ValueError, match="direction"):
        IclglGains(direction="up")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="inside"):
        IclglGains(inside="both")  # type: ignore[arg-type]


@given(pos, pos, angle, speed, pos, pos, angle, tspeed)
def test_ccw_is_the_mirror_image_of_cw(n: float, e: float, psi: float, v: float,
                                       tn: float, te: float, psit: float, vt: float) -> None:
    own = OwnKinematics(n, e, v * math.cos(psi), v * math.sin(psi), v)
    tgt = TargetKinematics(tn, te, vt * math.cos(psit), vt * math.sin(psit))
    mirrored_own = OwnKinematics(n, -e, v * math.cos(psi), -v * math.sin(psi), v)
    mirrored_tgt = TargetKinematics(tn, -te, vt * math.cos(psit), -vt * math.sin(psit))
    cw = iclgl(own, tgt, (0.0, 0.0), IclglGains(direction="cw"))
    ccw = iclgl(mirrored_own, mirrored_tgt, (0.0, 0.0), IclglGains(direction="ccw"))
    assert ccw.lateral_accel_m_s2 == pytest.approx(-cw.lateral_accel_m_s2, rel=1e-9, abs=1e-9)
    assert ccw.side_bearing_rad == pytest.approx(cw.side_bearing_rad, abs=1e-9)


@given(pos, pos, angle, speed, pos, pos, angle, tspeed, st.floats(-0.1, 0.1), st.booleans(),
       st.floats(-2.0, 2.0))
def test_relative_velocity_turns_as_the_relative_law_demands(
        n: float, e: float, psi: float, v: float, tn: float, te: float, psit: float,
        vt: float, omega_t: float, feedforward: bool, v_dot: float) -> None:
    """eq. 18 with psi_r: the normal component of dv_r/dt equals a_r (when not floored).

    dv_r/dt = a n(psi) + V' h(psi) - a_t: lateral and along-track own acceleration
    minus the target's (fed forward only when asked).
    """
    own = OwnKinematics(n, e, v * math.cos(psi), v * math.sin(psi), v, math.nan, v_dot)
    tgt = TargetKinematics(tn, te, vt * math.cos(psit), vt * math.sin(psit), omega_t)
    out = iclgl(own, tgt, (0.0, 0.0), IclglGains(turn_feedforward=feedforward))
    if out.cos_correction <= 0.2:
        return  # floored: documented as unachievable
    a = out.lateral_accel_m_s2
    an, ae = tgt.normal_accel_ne_m_s2() if feedforward else (0.0, 0.0)
    dvr_n = -a * math.sin(psi) + v_dot * math.cos(psi) - an
    dvr_e = a * math.cos(psi) + v_dot * math.sin(psi) - ae
    psi_r = out.rel_course_rad
    normal = -dvr_n * math.sin(psi_r) + dvr_e * math.cos(psi_r)
    assert normal == pytest.approx(out.relative_accel_m_s2, rel=1e-9, abs=1e-9)


def test_static_target_is_the_plain_law() -> None:
    own = OwnKinematics(0.0, 0.0, 25.0, 0.0, 25.0)
    out = iclgl(own, TargetKinematics(600.0, 600.0), (0.0, 0.0), IclglGains())
    # lam = bearing of the UAV from the target = -135 deg; chi = lam + 90 - 0 = -45 deg.
    assert out.side_bearing_rad == pytest.approx(math.radians(-45.0))
    r = math.hypot(600.0, 600.0)
    assert out.lateral_accel_m_s2 == pytest.approx(
        iclgl_accel_cw(25.0, math.radians(-45.0), r, 200.0, 1.0, 10.0))
    assert out.cos_correction == 1.0


def test_wind_enters_through_the_air_heading() -> None:
    # Ground track north at 25 m/s in a 5 m/s east wind: the nose points left of
    # track, so the relative velocity turns by a cos(psi - psi_r) < a.
    own = OwnKinematics(0.0, 0.0, 25.0, 0.0, math.hypot(25.0, 5.0))
    out = iclgl(own, TargetKinematics(600.0, 600.0), (0.0, 5.0), IclglGains())
    assert out.cos_correction == pytest.approx(math.cos(math.atan2(-5.0, 25.0)))


def test_extrapolation_follows_the_constant_turn_arc() -> None:
    from companion.core.guidance import extrapolate_target

    # A quarter circle of radius 100 m at 10 m/s: turn rate 0.1 rad/s for 5 pi s.
    tgt = TargetKinematics(0.0, 0.0, 10.0, 0.0, 0.1)
    end = extrapolate_target(tgt, 5.0 * math.pi)
    assert (end.north_m, end.east_m) == pytest.approx((100.0, 100.0), abs=1e-9)
    assert (end.vel_north_m_s, end.vel_east_m_s) == pytest.approx((0.0, 10.0), abs=1e-9)
    straight = extrapolate_target(TargetKinematics(1.0, 2.0, 3.0, 4.0), 2.0)
    assert (straight.north_m, straight.east_m) == pytest.approx((7.0, 10.0))
