"""Closed loop: the laws fly sim_bridge's airframe around sim_bridge's targets (seeded, 50 Hz)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from companion.core.guidance import IclglGains, L1LoiterGains, LvfgGains, McgGains
from companion.eval.closed_loop import (
    LAWS,
    ClosedLoopConfig,
    converge_time_s,
    metrics,
    run,
)
from sim_bridge.world.target import WeavingTarget, static_target
from sim_bridge.world.wind import WindModel

R = 200.0


def _static(law: str, duration_s: float = 120.0, **kw: object) -> ClosedLoopConfig:
    return ClosedLoopConfig(law=law, target=static_target(600.0, 600.0),  # type: ignore[arg-type]
                            duration_s=duration_s, **kw)  # type: ignore[arg-type]


def test_converge_time_is_the_last_exit_from_the_band() -> None:
    t = np.arange(6.0)
    r = np.array([300.0, 205.0, 215.0, 209.0, 201.0, 199.0])
    assert converge_time_s(t, r, R) == 3.0
    assert converge_time_s(t, np.full(6, 200.0), R) == 0.0
    assert converge_time_s(t, np.append(r[:-1], 250.0), R) is None


@pytest.mark.parametrize("heading_deg", np.arange(0.0, 360.0, 22.5))
def test_iclgl_static_target_any_heading(heading_deg: float) -> None:
    res = run(replace(_static("iclgl"), own_heading_rad=math.radians(heading_deg)))
    m = metrics(res)
    assert m["converged"]
    assert m["converge_time_s"] is not None and m["converge_time_s"] < 90.0
    assert float(np.max(np.abs(res.range_m[-1000:] - R))) < 1.0


@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize("direction", ["cw", "ccw"])
def test_both_orbit_directions_converge(law: str, direction: str) -> None:
    cfg = _static(law, iclgl_gains=IclglGains(direction=direction),  # type: ignore[arg-type]
                  lvfg_gains=LvfgGains(direction=direction),  # type: ignore[arg-type]
                  l1_gains=L1LoiterGains(direction=direction),  # type: ignore[arg-type]
                  mcg_gains=McgGains(direction=direction))  # type: ignore[arg-type]
    res = run(cfg)
    assert metrics(res)["converged"]
    # The sense of the orbit: the bearing of the UAV seen from the target turns
    # clockwise (increasing) for cw, counter-clockwise for ccw.
    rel = res.own_ne_m[-2000:] - res.target_ne_m[-2000:]
    lam = np.unwrap(np.arctan2(rel[:, 1], rel[:, 0]))
    rate = (lam[-1] - lam[0]) / (res.t_s[-1] - res.t_s[-2000])
    expected = (1.0 if direction == "cw" else -1.0) * 25.0 / R
    assert rate == pytest.approx(expected, rel=0.02)


@pytest.mark.parametrize("eps", [0.5, 1.0, 1.5])
def test_iclgl_converges_for_each_paper_eps(eps: float) -> None:
    res = run(_static("iclgl", iclgl_gains=IclglGains(eps=eps, k=10.0)))
    assert metrics(res)["converged"]


@pytest.mark.parametrize("law", ["mcg", "iclgl", "iclgl_sym"])
def test_weaving_target_with_truth_holds_the_radius_within_5_m_rms(law: str) -> None:
    res = run(ClosedLoopConfig(law=law, target=WeavingTarget(), duration_s=400.0))  # type: ignore[arg-type]
    m = metrics(res)
    assert m["converged"]
    assert m["radial_error_rms_m"] <= 5.0  # type: ignore[operator]


def test_start_inside_the_circle_the_symmetric_branch_recovers_fast() -> None:
    cfg = ClosedLoopConfig(law="iclgl", target=static_target(0.0, 0.0), duration_s=300.0,
                           own_north_m=100.0, own_heading_rad=math.radians(90.0))
    paper = metrics(run(cfg))
    sym = metrics(run(replace(cfg, law="iclgl_sym")))
    # eq. 21 inside: slow time constant eps k R / V = 80 s; mirrored branch: stiff.
    assert paper["converged"] and sym["converged"]
    assert sym["converge_time_s"] < 30.0 < 100.0 < paper["converge_time_s"]  # type: ignore[operator]


def test_weaving_target_defeats_the_recentred_l1_loiter() -> None:
    # The baseline a user has today: it uses ground velocity, so a moving centre
    # drags it off the radius (the paper's Fig. 12 claim for RPG).
    res = run(ClosedLoopConfig(law="l1", target=WeavingTarget(), duration_s=400.0))
    m = metrics(res)
    assert m["radial_error_rms_m"] > 10.0  # type: ignore[operator]


def test_crosswind_8_m_s() -> None:
    res = run(_static("iclgl", wind=WindModel(0.0, 8.0), duration_s=200.0))
    m = metrics(res)
    assert m["converged"]
    assert m["radial_error_rms_m"] < 5.0  # type: ignore[operator]


def test_same_seed_same_flight_with_gusts() -> None:
    cfg = _static("iclgl", wind=WindModel(2.0, 0.0, 1.5, 4.0), duration_s=30.0, seed=5)
    a, b = run(cfg), run(cfg)
    c = run(replace(cfg, seed=6))
    assert np.array_equal(a.own_ne_m, b.own_ne_m)
    assert not np.array_equal(a.own_ne_m, c.own_ne_m)


def test_commands_respect_the_limits_in_flight() -> None:
    res = run(_static("iclgl", duration_s=60.0))
    cfg = res.config
    assert np.all(np.abs(res.bank_cmd_rad) <= cfg.limits.bank_limit_rad + 1e-12)
    step = np.abs(np.diff(res.bank_cmd_rad))
    assert np.all(step <= cfg.limits.bank_rate_limit_rad_s * cfg.dt_s + 1e-12)
    assert np.all(np.abs(res.roll_rate_rad_s) <= cfg.airframe.roll_rate_limit_rad_s + 1e-9)


def test_weaving_target_with_estimator() -> None:
    """OTSCKF fed by the paper's sensor in the loop: detections flow, track and orbit hold.

    The bound on the orbit is a regression bound (twice the paper's 30 m) on one
    seed: the acceptance figures over many runs come from ``companion eval
    guidance --estimator otsckf --runs N`` and depend on the estimator's tuning.
    """
    res = run(ClosedLoopConfig(law="iclgl", target=WeavingTarget(), duration_s=400.0,
                               estimator="otsckf", seed=11))
    m = metrics(res)
    assert res.detections == 4000
    assert res.rejected < 0.01 * res.detections
    est_err = np.hypot(*(res.estimate_ne_m[100:] - res.target_ne_m[100:]).T)
    assert float(np.sqrt(np.mean(est_err**2))) < 10.0
    assert m["capture_time_s"] is not None and m["capture_time_s"] < 60.0
    assert m["radial_error_max_after_capture_m"] < 60.0  # type: ignore[operator]


_angle = st.floats(-math.pi, math.pi)


@settings(max_examples=12)
@given(st.floats(250.0, 1500.0), _angle, _angle, st.sampled_from(["cw", "ccw"]),
       st.sampled_from(["iclgl", "iclgl_sym"]))
def test_property_converges_from_any_start_outside_either_direction(
        r0: float, bearing: float, heading: float, direction: str, law: str) -> None:
    """Theorem 1 in closed loop, with the bank lag and limits the proof leaves out."""
    cfg = ClosedLoopConfig(law=law, target=static_target(0.0, 0.0),  # type: ignore[arg-type]
                           duration_s=200.0, own_north_m=r0 * math.cos(bearing),
                           own_east_m=r0 * math.sin(bearing), own_heading_rad=heading,
                           iclgl_gains=IclglGains(direction=direction))  # type: ignore[arg-type]
    res = run(cfg)
    assert metrics(res)["converged"]
    rel = res.own_ne_m[-500:] - res.target_ne_m[-500:]
    lam = np.unwrap(np.arctan2(rel[:, 1], rel[:, 0]))
    assert (lam[-1] - lam[0]) * (1.0 if direction == "cw" else -1.0) > 0.0


@settings(max_examples=25)
@given(st.floats(1.0, 199.0), _angle, _angle, st.sampled_from(["cw", "ccw"]))
@example(54.0, -2.625, 1.875, "cw")
def test_property_symmetric_branch_converges_from_inside(r0: float, bearing: float,
                                                         heading: float, direction: str) -> None:
    # The @example is the wrong-way lock-up an earlier (ungated) variant had.
    cfg = ClosedLoopConfig(law="iclgl_sym", target=static_target(0.0, 0.0), duration_s=100.0,
                           own_north_m=r0 * math.cos(bearing), own_east_m=r0 * math.sin(bearing),
                           own_heading_rad=heading,
                           iclgl_gains=IclglGains(direction=direction))  # type: ignore[arg-type]
    assert metrics(run(cfg))["converged"]


def test_weaving_target_in_gusts_1_5_m_s() -> None:
    # 3 m/s mean wind the laws know, 1.5 m/s (1 sigma) gusts they do not.
    res = run(ClosedLoopConfig(law="iclgl_sym", target=WeavingTarget(), duration_s=400.0,
                               wind=WindModel(3.0, -2.0, 1.5, 5.0), seed=2))
    m = metrics(res)
    assert m["capture_time_s"] is not None
    assert m["radial_error_rms_after_capture_m"] < 5.0  # type: ignore[operator]


def test_weaving_target_on_the_six_dof_aircraft_holds_the_circle_and_reports_its_aileron(
) -> None:
    """Paper 5.3 as flown there: the 6-DOF UAV (JSBSim) under its own inner loops."""
    cfg = ClosedLoopConfig(law="iclgl_sym", target=WeavingTarget(), duration_s=250.0,
                           dynamics="jsbsim")
    res = run(cfg)
    m = metrics(res)
    assert m["radial_error_max_after_capture_m"] < 30.0  # type: ignore[operator]  # paper
    assert m["radial_error_rms_after_capture_m"] <= 10.0  # type: ignore[operator]
    assert np.all(np.isfinite(res.aileron_rad))
    assert 0.0 < m["aileron_rms_deg"] <= m["aileron_max_deg"] <= 25.0  # type: ignore[operator]
    # The bank flown lags the command (roll dynamics), but follows it.
    lag_err = np.degrees(res.bank_cmd_rad - res.bank_rad)[len(res.t_s) // 4:]
    assert np.sqrt(np.mean(lag_err**2)) < 5.0
    kin = metrics(run(replace(cfg, dynamics="kinematic")))
    assert kin["aileron_rms_deg"] is None and kin["aileron_max_deg"] is None


def test_unknown_dynamics_is_refused() -> None:
    with pytest.raises(ValueError, match="dynamics"):
        _static("iclgl", dynamics="rigid")


def test_bank_rate_and_inside_overshoot_metrics() -> None:
    res = run(_static("l1", duration_s=90.0))
    m = metrics(res)
    bank_deg = np.degrees(res.bank_cmd_rad)
    rate = np.diff(bank_deg) / res.config.dt_s
    assert m["bank_rate_rms_deg_s"] == pytest.approx(float(np.sqrt(np.mean(rate**2))))
    cap = int(np.searchsorted(res.t_s, m["capture_time_s"]))  # type: ignore[arg-type]
    assert m["bank_rate_rms_after_capture_deg_s"] == pytest.approx(
        float(np.sqrt(np.mean(rate[cap:] ** 2))))
    # The command's bank-rate limiter bounds every step: the RMS cannot exceed it.
    assert 0.0 < m["bank_rate_rms_deg_s"] <= 60.0 + 1e-6  # type: ignore[operator]
    err = res.range_m[cap:] - R
    assert m["radial_error_min_after_capture_m"] == pytest.approx(float(np.min(err)))
    assert m["radial_error_min_after_capture_m"] <= m["radial_error_mean_after_capture_m"]  # type: ignore[operator]
