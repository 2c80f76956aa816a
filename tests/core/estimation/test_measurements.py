"""The measurement models of every kind: validation, h, R, dof, the position one measurement
implies (ground_position), the initial prior, the velocity prior from mixed kinds, the gate."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import chi2

from companion.core.estimation.base import RejectionReason, detection_prior, gate_threshold
from companion.core.estimation.measurements import (
    MAX_PRIOR_HEADING_SIGMA_RAD,
    MIN_DEPRESSION_RAD,
    check_measurement,
    ground_position,
    initial_prior,
    line_of_sight,
    measurement_model,
)
from companion.core.estimation.track_init import velocity_prior
from companion.core.types import Detection, GnssFix, LineOfSight, Measurement, PositionFix

DET = Detection(10.0, 600.0, 0.7, 20.0, 0.01, 0.0, 0.0)
LOS = LineOfSight(10.0, math.atan2(400.0, 300.0), math.atan2(300.0, 500.0), 0.01, 0.02,
                  100.0, -50.0, 300.0)  # camera (100, -50) 300 m up, looking at (400, 350)
FIX = PositionFix(10.0, 400.0, 350.0, 10.0, 5.0, 0.4)
GNSS = GnssFix(10.0, 400.0, 350.0, 3.0, -4.0, 3.0, 0.3)
GNSS_NO_VEL = replace(GNSS, vel_north_m_s=math.nan, vel_east_m_s=math.nan)
PRIOR = {"speed_m_s": 5.0, "heading_rad": 0.3, "speed_sigma_m_s": 4.0, "heading_sigma_rad": 0.5,
         "turn_rate_rad_s": 0.0, "turn_rate_sigma_rad_s": 0.05}


@pytest.mark.parametrize("dof", [2, 4, 6])
@pytest.mark.parametrize("p", [0.5, 0.9, 0.99, 0.999, 0.999999])
def test_gate_threshold_is_the_chi_square_quantile(dof: int, p: float) -> None:
    assert gate_threshold(p, dof) == pytest.approx(float(chi2.ppf(p, dof)), rel=1e-12)


def test_gate_threshold_refuses_odd_dof_and_bad_probability() -> None:
    with pytest.raises(ValueError):
        gate_threshold(0.99, 3)
    with pytest.raises(ValueError):
        gate_threshold(1.0, 2)


@pytest.mark.parametrize(("m", "dim", "angles"), [
    (DET, 2, (1,)), (LOS, 2, (0,)), (FIX, 2, ()), (GNSS, 4, ()), (GNSS_NO_VEL, 2, ()),
    (replace(GNSS, sigma_velocity_m_s=math.nan), 2, ()),
    (replace(GNSS, vel_east_m_s=math.nan), 2, ()),
], ids=["range_bearing", "line_of_sight", "position_fix", "gnss", "gnss_no_velocity",
        "gnss_nan_velocity_sigma", "gnss_one_nan_component"])
def test_model_dimensions_dof_and_noise(m: Measurement, dim: int, angles: tuple[int, ...]
                                        ) -> None:
    model = measurement_model(m)
    assert model.dim == model.dof == dim
    assert model.angles == angles
    assert model.R.shape == (dim, dim)
    assert np.allclose(model.R_factor @ model.R_factor.T, model.R, rtol=1e-14, atol=0.0)
    assert np.allclose(np.triu(model.R_factor, 1), 0.0)
    X = np.array([[400.0, 350.0, -0.927295218, 5.0], [390.0, 360.0, 0.0, 2.0]])
    assert model.h(X).shape == (2, dim)


def test_models_are_the_stated_functions() -> None:
    X = np.array([[400.0, 350.0, -0.927295218001612, 5.0, 0.01]])  # heading of (3, -4)
    assert np.allclose(measurement_model(LOS).h(X), [[LOS.azimuth_rad, LOS.depression_rad]])
    assert np.allclose(measurement_model(FIX).h(X), [[400.0, 350.0]])
    assert np.allclose(measurement_model(GNSS).h(X), [[400.0, 350.0, 3.0, -4.0]])
    assert np.allclose(measurement_model(DET).h(np.array([[0.0, 600.0, 0.0, 0.0]])),
                       [[600.0, math.pi / 2]])
    R = measurement_model(FIX).R
    assert np.allclose(R, [[100.0, 0.4 * 50.0], [0.4 * 50.0, 25.0]])
    assert np.allclose(np.diag(measurement_model(GNSS).R), [9.0, 9.0, 0.09, 0.09])


def test_line_of_sight_ground_position_is_the_ray_meeting_the_terrain() -> None:
    pos = ground_position(LOS)
    assert pos is not None
    n, e, P = pos
    assert (n, e) == pytest.approx((400.0, 350.0), abs=1e-9)
    # Along the ray's azimuth: dR/dtheta = H / sin^2(theta); across: R sigma_az.
    rho, theta = 500.0, LOS.depression_rad
    along = np.array([math.cos(LOS.azimuth_rad), math.sin(LOS.azimuth_rad)])
    across = np.array([-along[1], along[0]])
    assert along @ P @ along == pytest.approx((300.0 / math.sin(theta) ** 2 * 0.02) ** 2)
    assert across @ P @ across == pytest.approx((rho * 0.01) ** 2)
    assert along @ P @ across == pytest.approx(0.0, abs=1e-9)


def test_line_of_sight_ground_covariance_matches_monte_carlo() -> None:
    """Sampled angles, each ray intersected with the terrain: the first-order covariance
    holds for small angle errors (0.2 deg here)."""
    m = replace(LOS, sigma_azimuth_rad=math.radians(0.2), sigma_depression_rad=math.radians(0.2))
    rng = np.random.default_rng(11)
    az = m.azimuth_rad + m.sigma_azimuth_rad * rng.standard_normal(40000)
    dep = m.depression_rad + m.sigma_depression_rad * rng.standard_normal(40000)
    rho = m.camera_height_m / np.tan(dep)
    pts = np.column_stack((m.camera_north_m + rho * np.cos(az), m.camera_east_m + rho * np.sin(az)))
    pos = ground_position(m)
    assert pos is not None
    assert np.allclose(np.cov(pts.T), pos[2], rtol=0.04, atol=0.04 * float(pos[2].max()))


@settings(max_examples=100, deadline=None)
@given(st.floats(-1000.0, 1000.0), st.floats(-1000.0, 1000.0), st.floats(5.0, 3000.0),
       st.floats(20.0, 3000.0), st.floats(-math.pi, math.pi))
def test_line_of_sight_round_trip(cn: float, ce: float, height: float, rho: float,
                                  az: float) -> None:
    """h of the ground point of a noise-free line of sight gives its angles back."""
    n, e = cn + rho * math.cos(az), ce + rho * math.sin(az)
    z = line_of_sight(np.array([[n, e, 0.0, 0.0]]), cn, ce, height)[0]
    m = LineOfSight(0.0, float(z[0]), float(z[1]), 0.01, 0.01, cn, ce, height)
    if not m.depression_rad > MIN_DEPRESSION_RAD:
        assert ground_position(m) is None
        return
    pos = ground_position(m)
    assert pos is not None
    assert pos[0] == pytest.approx(n, abs=1e-6 * rho)
    assert pos[1] == pytest.approx(e, abs=1e-6 * rho)
    assert math.remainder(float(z[0]) - az, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)


def test_ground_position_of_the_other_kinds() -> None:
    x, P = detection_prior(DET, speed_m_s=0.0, heading_rad=0.0, speed_sigma_m_s=1.0,
                           heading_sigma_rad=1.0)
    pos = ground_position(DET)
    assert pos is not None
    assert (pos[0], pos[1]) == (x[0], x[1])
    assert np.array_equal(pos[2], P[:2, :2])
    fix = ground_position(FIX)
    assert fix is not None
    assert fix[:2] == (400.0, 350.0)
    assert np.allclose(fix[2], measurement_model(FIX).R)
    for g in (GNSS, GNSS_NO_VEL):
        gp = ground_position(g)
        assert gp is not None
        assert gp[:2] == (400.0, 350.0)
        assert np.allclose(gp[2], 9.0 * np.eye(2))


BAD: list[tuple[str, Measurement, RejectionReason]] = [
    ("det_nan_range", replace(DET, range_m=math.nan), RejectionReason.NON_FINITE),
    ("det_overflight", replace(DET, range_m=0.5), RejectionReason.SINGULAR),
    ("los_zero_sigma", replace(LOS, sigma_azimuth_rad=0.0), RejectionReason.BAD_SIGMA),
    ("los_inf_sigma", replace(LOS, sigma_depression_rad=math.inf), RejectionReason.BAD_SIGMA),
    ("los_nan_azimuth", replace(LOS, azimuth_rad=math.nan), RejectionReason.NON_FINITE),
    ("los_inf_camera", replace(LOS, camera_east_m=math.inf), RejectionReason.NON_FINITE),
    ("los_nan_height", replace(LOS, camera_height_m=math.nan), RejectionReason.NON_FINITE),
    ("los_horizon", replace(LOS, depression_rad=math.radians(0.9)), RejectionReason.SINGULAR),
    ("los_looking_up", replace(LOS, depression_rad=-0.1), RejectionReason.SINGULAR),
    ("los_nadir", replace(LOS, depression_rad=math.pi / 2), RejectionReason.SINGULAR),
    ("los_beyond_nadir", replace(LOS, depression_rad=1.7), RejectionReason.SINGULAR),
    ("los_near_nadir", replace(LOS, depression_rad=math.pi / 2 - 1e-4), RejectionReason.SINGULAR),
    ("los_camera_on_terrain", replace(LOS, camera_height_m=0.0), RejectionReason.SINGULAR),
    ("los_camera_below", replace(LOS, camera_height_m=-20.0), RejectionReason.SINGULAR),
    ("fix_negative_sigma", replace(FIX, sigma_east_m=-1.0), RejectionReason.BAD_SIGMA),
    ("fix_correlation_one", replace(FIX, correlation=1.0), RejectionReason.BAD_SIGMA),
    ("fix_correlation_nan", replace(FIX, correlation=math.nan), RejectionReason.BAD_SIGMA),
    ("fix_nan_north", replace(FIX, north_m=math.nan), RejectionReason.NON_FINITE),
    ("fix_nan_time", replace(FIX, t_s=math.nan), RejectionReason.NON_FINITE),
    ("gnss_zero_sigma", replace(GNSS, sigma_position_m=0.0), RejectionReason.BAD_SIGMA),
    ("gnss_zero_velocity_sigma", replace(GNSS, sigma_velocity_m_s=0.0),
     RejectionReason.BAD_SIGMA),
    ("gnss_inf_velocity_sigma", replace(GNSS, sigma_velocity_m_s=math.inf),
     RejectionReason.BAD_SIGMA),
    ("gnss_inf_velocity", replace(GNSS, vel_east_m_s=math.inf), RejectionReason.NON_FINITE),
    ("gnss_nan_east", replace(GNSS, east_m=math.nan), RejectionReason.NON_FINITE),
]


@pytest.mark.parametrize(("case", "m", "reason"), BAD, ids=[b[0] for b in BAD])
def test_bad_measurements_have_their_typed_rejection(case: str, m: Measurement,
                                                     reason: RejectionReason) -> None:
    rej = check_measurement(m, -math.inf, 1.0)
    assert rej is not None and rej.reason is reason, rej
    assert rej.message
    assert ground_position(m) is None
    with pytest.raises(ValueError, match="cannot initialise"):
        initial_prior(m, 1.0, **PRIOR)


@pytest.mark.parametrize("m", [DET, LOS, FIX, GNSS, GNSS_NO_VEL,
                               replace(GNSS_NO_VEL, sigma_velocity_m_s=-1.0)],
                         ids=["det", "los", "fix", "gnss", "gnss_no_vel",
                              "gnss_no_vel_bad_sigma_ignored"])
def test_good_measurements_pass_and_older_ones_are_out_of_order(m: Measurement) -> None:
    assert check_measurement(m, m.t_s, 1.0) is None
    rej = check_measurement(m, m.t_s + 0.1, 1.0)
    assert rej is not None and rej.reason is RejectionReason.OUT_OF_ORDER


def test_initial_prior_from_each_kind() -> None:
    for m in (LOS, FIX, GNSS_NO_VEL):
        x, P = initial_prior(m, 1.0, **PRIOR)
        pos = ground_position(m)
        assert pos is not None
        assert np.allclose(x, [pos[0], pos[1], 0.3, 5.0])
        assert np.allclose(P[:2, :2], pos[2])
        assert P[2, 2] == 0.25 and P[3, 3] == 16.0
        assert np.all(P[:2, 2:] == 0.0)
    # A GNSS velocity replaces the prior: v = 5, psi = atan2(-4, 3), sigma_psi = 0.3 / 5.
    x, P = initial_prior(GNSS, 1.0, **PRIOR)
    assert np.allclose(x, [400.0, 350.0, math.atan2(-4.0, 3.0), 5.0])
    assert np.allclose(np.diag(P), [9.0, 9.0, (0.3 / 5.0) ** 2, 0.09])
    # Nearly at rest: the heading sigma is capped.
    _, P = initial_prior(replace(GNSS, vel_north_m_s=0.01, vel_east_m_s=0.0), 1.0, **PRIOR)
    assert P[2, 2] == MAX_PRIOR_HEADING_SIGMA_RAD**2
    with pytest.raises(ValueError):
        initial_prior(FIX, 1.0, **{**PRIOR, "speed_sigma_m_s": 0.0})


def _noise_free(t: float, n: float, e: float) -> list[Measurement]:
    """Noise-free measurements of each kind of a target at (n, e) at ``t``."""
    on, oe = n - 300.0 * math.cos(0.2 * t), e - 300.0 * math.sin(0.2 * t)
    dn, de = n - on, e - oe
    return [Detection(t, math.hypot(dn, de), math.atan2(de, dn), 20.0, 0.01, on, oe),
            LineOfSight(t, math.atan2(de, dn), math.atan2(250.0, math.hypot(dn, de)), 0.02,
                        0.02, on, oe, 250.0),
            PositionFix(t, n, e, 10.0, 10.0),
            GnssFix(t, n, e, math.nan, math.nan, 3.0, math.nan)]


def test_velocity_prior_from_mixed_kinds() -> None:
    """Noise-free measurements of a target on a straight line, the kinds in turn: the fit
    is the target's velocity."""
    vn, ve = 6.0, -3.0
    ms = [_noise_free(0.1 * k, 100.0 + vn * 0.1 * k, 50.0 + ve * 0.1 * k)[k % 4]
          for k in range(20)]
    vp = velocity_prior(ms)
    assert vp is not None
    assert vp.speed_m_s == pytest.approx(math.hypot(vn, ve), rel=1e-9)
    assert vp.heading_rad == pytest.approx(math.atan2(ve, vn), abs=1e-9)
    # Invalid measurements are left out; fewer than 3 valid ones give no prior.
    fix, los = ms[2], ms[1]
    assert isinstance(fix, PositionFix) and isinstance(los, LineOfSight)
    bad: list[Measurement] = [replace(fix, sigma_north_m=0.0), replace(los, depression_rad=0.0)]
    with_bad = velocity_prior([*ms, *bad])
    assert with_bad is not None and with_bad.speed_m_s == pytest.approx(vp.speed_m_s)
    assert velocity_prior([ms[0], ms[1], *bad]) is None


def test_velocity_prior_of_detections_unchanged() -> None:
    """Detections alone: the formula this module always used (standard error included)."""
    dets = [Detection(0.5 * k, 500.0 + 3.0 * k, 0.1 * k, 20.0, 0.01, 10.0 * k, 0.0)
            for k in range(6)]
    vp = velocity_prior(dets)
    assert vp is not None
    ts = np.array([d.t_s for d in dets])
    var = np.mean([0.5 * (400.0 + (d.range_m * 0.01) ** 2) for d in dets])
    assert vp.speed_sigma_m_s == pytest.approx(
        max(math.sqrt(var / float(((ts - ts.mean()) ** 2).sum())), 1.0), rel=1e-15)
