"""``companion eval estimation --sensor``: every measurement kind, its bound, and the default.

Seeded and short (3 runs of 120 s per kind); the figures of the 400 s campaign are in
docs/sensors.md.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from companion.core.estimation.ckf import TurnRateStateModel
from companion.core.estimation.measurements import measurement_model
from companion.core.geometry import wrap_angle
from companion.core.types import Detection, GnssFix, LineOfSight, PositionFix
from companion.eval import estimation
from companion.eval.metrics import state_errors
from companion.eval.pcrlb import (
    measurement_information,
    measurement_jacobian,
    numerical_jacobian,
    pcrlb_position,
    pcrlb_position_from_information,
)

FILTERS = ["otsckf", "ckf_aug", "ckf_cv", "imm"]
BASE = replace(estimation.scenario("paper-5.1"), duration_s=120.0)
KIND_TYPES = {"range_bearing": Detection, "camera": LineOfSight, "geo": PositionFix,
              "cooperative": GnssFix}


@pytest.mark.parametrize("kind", estimation.SENSORS)
def test_every_kind_runs_with_finite_figures_and_bound(kind: estimation.SensorKind) -> None:
    sc = replace(BASE, sensor=kind)
    summary, series = estimation.evaluate(sc, FILTERS, runs=3, seed=2, progress=False)
    assert summary["sensor"]["kind"] == kind
    assert summary["sensor"]["missed_frames"] == 0  # perfect pointing sees every frame
    assert summary["sensor"]["measurements"] == 3 * 1201
    first = series["first"]
    assert all(isinstance(m, KIND_TYPES[kind]) for m in first.detections)
    assert 0.0 < summary["pcrlb_position_m"] < 10.0
    assert np.all(np.isfinite(series["pcrlb_m"]))
    for name in FILTERS:
        m = summary["filters"][name]
        for key in ("position_rmse_m", "speed_rmse_m_s", "heading_rmse_rad", "anees"):
            assert math.isfinite(m[key]) and m[key] > 0.0, (name, key)
        assert m["position_rmse_m"] < 30.0 and m["lost_runs"] == 0
    report = estimation.markdown_report(summary)
    assert f"sensor `{kind}" in report


def test_runs_draw_their_own_sensor_errors_and_gimbal_bias() -> None:
    sc = replace(BASE, sensor="camera", duration_s=2.0)
    truth = estimation.simulate_truth(sc)
    a = estimation.run_measurements(sc, truth, 1)
    assert a == estimation.run_measurements(sc, truth, 1)
    assert a != estimation.run_measurements(sc, truth, 2)
    assert estimation.camera_of(sc, 1, 0.0).bias != estimation.camera_of(sc, 2, 0.0).bias


def test_a_perfect_camera_sees_the_true_line_of_sight() -> None:
    """No errors at all: the frame's point and reported attitude, through
    companion.core.camera, give the true azimuth and depression (the conventions agree)."""
    for altitude in (100.0, 1000.0):
        sc = replace(BASE, sensor="camera", duration_s=5.0, altitude_m=altitude,
                     pixel_sigma_px=0.0, gimbal_bias_sigma_rad=0.0, gimbal_noise_sigma_rad=0.0)
        truth = estimation.simulate_truth(sc)
        los = estimation.run_measurements(sc, truth, 7)
        for k, m in enumerate(los):
            assert isinstance(m, LineOfSight)
            dn = truth.state[k, 0] - truth.observer_ne_m[k, 0]
            de = truth.state[k, 1] - truth.observer_ne_m[k, 1]
            assert wrap_angle(m.azimuth_rad - math.atan2(de, dn)) == pytest.approx(0.0,
                                                                                  abs=1e-9)
            assert m.depression_rad == pytest.approx(math.atan2(altitude, math.hypot(dn, de)),
                                                     abs=1e-9)
            assert m.camera_height_m == altitude


def test_each_kind_states_the_configured_sigmas() -> None:
    # No bias: the geolocated slant distance (which h_acc scales with) is nearly the true one.
    sc = replace(BASE, sensor="geo", duration_s=1.0, gimbal_bias_sigma_rad=0.0)
    truth = estimation.simulate_truth(sc)
    cam = estimation.camera_of(sc, 3, 0.0)
    fix = estimation.run_measurements(sc, truth, 3)[0]
    assert isinstance(fix, PositionFix)
    dist = math.sqrt(200.0**2 + 100.0**2)
    assert fix.sigma_north_m == pytest.approx(2.0 * cam.claimed_h_acc_m(dist, 100.0), rel=0.02)
    assert fix.sigma_east_m == fix.sigma_north_m
    los = estimation.run_measurements(replace(sc, sensor="camera"), truth, 3)[0]
    assert isinstance(los, LineOfSight)  # the adapter's sigmas: gimbal and pixel angle
    pixel = 2.0 / 1280 * math.radians(60.0)
    assert los.sigma_depression_rad == pytest.approx(math.hypot(math.radians(0.2), pixel))
    # the image part of the azimuth over cos(depression) = ground range / slant distance
    assert los.sigma_azimuth_rad == pytest.approx(
        math.hypot(math.radians(0.2), pixel * dist / 200.0), rel=0.02)
    gnss = estimation.run_measurements(replace(sc, sensor="cooperative"), truth, 3)[0]
    assert isinstance(gnss, GnssFix)
    # its white part beside the filters' GNSS error states; all of it without them
    assert (gnss.sigma_position_m, gnss.sigma_velocity_m_s) == (1.0, 0.3)
    white = estimation.run_measurements(replace(sc, sensor="cooperative", gnss_error_tau_s=0.0),
                                        truth, 3)[0]
    assert isinstance(white, GnssFix) and white.sigma_position_m == 3.0
    cfg = estimation.filter_config(replace(sc, sensor="cooperative"), None)
    assert cfg is not None and cfg.gnss_error_sigma_m == pytest.approx(math.sqrt(8.0))
    assert estimation.filter_config(replace(sc, sensor="cooperative", gnss_error_tau_s=0.0),
                                    None) is None


def test_missing_frames_are_predicted_through() -> None:
    sc = replace(BASE, sensor="camera", duration_s=10.0)
    res = estimation.run_once(sc, ["otsckf"], seed=1)
    dets = list(res.detections)
    dets[20:40] = [None] * 20
    track = estimation.run_filter("otsckf", dets, estimation.draw_prior(
        sc, res.truth, np.random.default_rng(0)), t_s=res.truth.t_s)
    assert np.all(np.isfinite(track.mean)) and not track.rejected
    assert estimation.RunResult(res.truth, dets, {}).missed == 20
    with pytest.raises(ValueError, match="grid times"):
        estimation.run_filter("otsckf", dets, {})
    with pytest.raises(ValueError, match="first grid time"):
        estimation.run_filter("otsckf", [None, *dets[1:]], {}, t_s=res.truth.t_s)


def test_the_bound_holds_for_a_white_camera_on_a_target_the_model_describes() -> None:
    """A straight target (the model with zero turn rate) and a white-noise camera (no bias):
    the bound of the truth's own model (near-zero process noise) is below every filter's
    RMSE (the filters assume the default process noise, so they forget information).

    With the filters' own process noise the bound is NOT below them on the scripted
    targets: those are smoother than the random walk the bound assumes (the report says
    so); the white camera on paper-5.1 measured bound 2.28 m, otsckf 2.16 m, imm 1.71 m.
    """
    sc = replace(BASE, sensor="camera", target="straight", duration_s=60.0,
                 target_kwargs={"north_m": 500.0, "east_m": 500.0, "heading_rad": 0.8},
                 gimbal_bias_sigma_rad=0.0, gimbal_noise_sigma_rad=math.radians(1.0),
                 gimbal_sigma_rad=math.radians(1.0), gimbal_bias_prior_rad=0.0)
    truth = estimation.simulate_truth(sc)
    keep = truth.t_s > sc.skip_s
    sq = {f: 0.0 for f in FILTERS}
    runs = [estimation.run_once(sc, FILTERS, seed=5, run=i, truth=truth) for i in range(4)]
    for res in runs:
        for f in FILTERS:
            err = state_errors(res.tracks[f].mean, truth.state[:, :4])
            sq[f] += float(np.sum(err[keep, 0] ** 2 + err[keep, 1] ** 2))
    rmse = {f: math.sqrt(sq[f] / (len(runs) * int(keep.sum()))) for f in FILTERS}
    info = np.zeros((len(truth.t_s), 5, 5))
    for k, m in enumerate(runs[0].detections):
        if k and m is not None:
            info[k] = measurement_information(m, truth.state[k])
    prior = np.zeros((5, 5))
    prior[:4, :4] = runs[0].tracks["otsckf"].cov[0]
    prior[4, 4] = sc.prior_turn_rate_sigma_rad_s**2
    bound = pcrlb_position_from_information([truth.state], [info], truth.t_s,
                                            TurnRateStateModel(1e-9, 1e-9, 1e-12), prior)
    bound_rms = math.sqrt(float(np.mean(bound[keep] ** 2)))
    print(f"bound {bound_rms:.3f} m, RMSE {rmse}")
    assert np.all(np.isfinite(bound)) and bound_rms > 0.0
    for f in FILTERS:
        assert bound_rms < rmse[f], f
    # And with the filters' own process noise (what evaluate reports) it is finite too.
    own = estimation._bound(sc, truth, runs[0].tracks["otsckf"], None, runs[0].detections)
    assert np.all(np.isfinite(own)) and np.all(own[keep] >= bound[keep] - 1e-9)


def test_the_bound_with_the_bias_states_is_the_white_one_plus_the_bias() -> None:
    # The same sights: with the two bias states (1 deg prior) the bound must be above the
    # white-noise one; with a prior of 1e-6 rad the bias is known and the two agree.
    sc = replace(BASE, sensor="camera", duration_s=60.0)
    truth = estimation.simulate_truth(sc)
    res = estimation.run_once(sc, ("otsckf",), seed=2, truth=truth)
    track0 = res.tracks["otsckf"]
    keep = truth.t_s > sc.skip_s

    def bound(prior_rad: float) -> float:
        b = estimation._bound(replace(sc, gimbal_bias_prior_rad=prior_rad), truth, track0,
                              None, res.detections)
        return math.sqrt(float(np.mean(b[keep] ** 2)))

    white, known, learnt = bound(0.0), bound(1e-6), bound(math.radians(1.0))
    assert known == pytest.approx(white, rel=1e-3)
    assert learnt > 1.5 * white


def test_finite_difference_information_matches_the_analytic_range_bearing_bound() -> None:
    x = np.array([300.0, -120.0, 0.7, 8.0, 0.03])
    d = Detection(0.0, 250.0, 1.0, 20.0, 0.01, 10.0, 20.0)
    H = numerical_jacobian(measurement_model(d).h, x, (1,))
    assert np.allclose(H, measurement_jacobian(x, 10.0, 20.0), rtol=1e-6, atol=1e-10)
    # An azimuth across +-pi: the wrapped difference, not 2 pi / step.
    los = LineOfSight(0.0, math.pi, 0.4, 0.01, 0.01, 400.0, 0.0, 100.0)
    Hl = numerical_jacobian(measurement_model(los).h, np.array([300.0, 0.0, 0.0, 8.0, 0.0]),
                            (0,))
    assert np.allclose(Hl[0, :2], [0.0, -1.0 / 100.0], atol=1e-8)
    # The generic recursion on Detections' information is the analytic bound.
    truth = estimation.simulate_truth(replace(BASE, duration_s=20.0))
    dets = estimation.run_detections(BASE, truth, 4)
    info = np.zeros((len(truth.t_s), 5, 5))
    for k, m in enumerate(dets):
        if k:
            info[k] = measurement_information(m, truth.state[k])
    model = TurnRateStateModel(0.5, 0.1, 1e-4)
    prior = np.diag([400.0, 400.0, 0.04, 4.0, 0.0025])
    a = pcrlb_position([truth.state], [truth.observer_ne_m], truth.t_s, model, prior, 20.0, 0.01)
    b = pcrlb_position_from_information([truth.state], [info], truth.t_s, model, prior)
    assert np.allclose(a, b, rtol=1e-6)


def test_the_range_bearing_default_is_unchanged() -> None:
    """Figures of 3 runs of 120 s, seed 1, as the code before --sensor gave them."""
    summary, _ = estimation.evaluate(BASE, FILTERS, runs=3, seed=1, progress=False)
    assert summary["sensor"]["kind"] == "range_bearing"
    assert summary["pcrlb_position_m"] == pytest.approx(3.532248646033734, rel=1e-9)
    before = {"otsckf": (3.32444944489063, 2.1717730372625628),
              "ckf_aug": (3.2951869770343287, 2.2302724485798673)}
    for f, (rmse, anees) in before.items():
        assert summary["filters"][f]["position_rmse_m"] == pytest.approx(rmse, rel=1e-9)
        assert summary["filters"][f]["anees"] == pytest.approx(anees, rel=1e-9)


def test_cli_sensor_and_altitude(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(estimation.SCENARIOS, "paper-5.1", replace(BASE, duration_s=30.0))
    parser = argparse.ArgumentParser()
    estimation.add_arguments(parser)
    assert parser.parse_args([]).sensor == "range_bearing"
    args = parser.parse_args(["--sensor", "camera", "--altitude", "1000", "--runs", "1",
                              "--filters", "otsckf", "--no-progress",
                              "--json", str(tmp_path / "c.json"),
                              "--report", str(tmp_path / "c.md")])
    assert estimation.main(args) == 0
    summary = json.loads((tmp_path / "c.json").read_text())
    assert summary["sensor"]["kind"] == "camera" and summary["sensor"]["altitude_m"] == 1000.0
    assert summary["sensor"]["gimbal_bias_sigma_deg"] == pytest.approx(1.0)
    assert "sensor `camera at 1000 m`" in (tmp_path / "c.md").read_text()
    with pytest.raises(SystemExit):
        parser.parse_args(["--sensor", "sonar"])
    assert estimation.main(parser.parse_args(["--sensor", "camera", "--altitude", "-5"])) == 2
    assert estimation.main(parser.parse_args(["--gimbal-bias-deg", "nan"])) == 2


def test_a_geolocation_as_sights_meets_the_ground_at_its_point_and_learns_the_bias() -> None:
    from companion.core.estimation.measurements import ground_position

    sc = replace(BASE, sensor="geo", duration_s=60.0)
    sight_sc = replace(sc, geo_as_sight=True)
    truth = estimation.simulate_truth(sc)
    fixes = estimation.run_measurements(sc, truth, 3)
    sights = estimation.run_measurements(sight_sc, truth, 3)
    for fix, los in zip(fixes[:50], sights[:50], strict=True):
        assert isinstance(fix, PositionFix) and isinstance(los, LineOfSight)
        pos = ground_position(los, min_range_m=1.0)
        assert pos is not None
        assert (pos[0], pos[1]) == (pytest.approx(fix.north_m, abs=1e-6),
                                    pytest.approx(fix.east_m, abs=1e-6))
    cfg = estimation.filter_config(sight_sc, None)
    assert cfg is not None and cfg.los_bias
    assert estimation.filter_config(sc, None) is None
    keep = truth.t_s > sc.skip_s
    rmse = {}
    for name, s, ms in (("fixes", sc, fixes), ("sights", sight_sc, sights)):
        prior = estimation.draw_prior(s, truth, np.random.default_rng(0))
        track = estimation.run_filter("otsckf", ms, prior, estimation.filter_config(s, None),
                                      truth.t_s)
        err = state_errors(track.mean, truth.state[:, :4])
        rmse[name] = math.sqrt(float(np.mean(err[keep, 0] ** 2 + err[keep, 1] ** 2)))
    assert rmse["sights"] < 0.6 * rmse["fixes"], rmse


def test_the_stop_and_go_scenario_stops_its_target_and_every_filter_follows_it() -> None:
    sc = replace(estimation.scenario("stop-and-go"), duration_s=130.0)
    truth = estimation.simulate_truth(sc)
    at = {round(float(t), 1): row for t, row in zip(truth.t_s, truth.state, strict=True)}
    assert at[50.0][3] == 8.0 and at[80.0][3] == 0.0 and at[120.0][3] == 8.0
    assert at[120.0][2] == pytest.approx(math.pi / 4 + math.pi / 2)  # left turned at the stop
    summary, _ = estimation.evaluate(sc, FILTERS, runs=2, seed=3, progress=False)
    for name in FILTERS:
        m = summary["filters"][name]
        assert math.isfinite(m["position_rmse_m"]) and m["position_rmse_m"] < 20.0, name
        assert m["lost_runs"] == 0, name


def test_a_track_starts_cued_fitted_or_cold_and_the_other_draws_do_not_move() -> None:
    sc = replace(BASE, duration_s=20.0)
    truth = estimation.simulate_truth(sc)
    dets = estimation.run_measurements(sc, truth, 5)
    cued = estimation.draw_prior(sc, truth, np.random.default_rng(9), dets)
    assert cued["speed_sigma_m_s"] == sc.prior_speed_sigma_m_s
    assert estimation.draw_prior(replace(sc, init="cold"), truth, np.random.default_rng(9),
                                 dets) == {}
    fit = estimation.draw_prior(replace(sc, init="fit"), truth, np.random.default_rng(9), dets)
    # 3 s of 20 m / 0.01 rad detections of an 8 m/s target: the fit is a few m/s off at most
    assert abs(fit["speed_m_s"] - 8.0) < 3.0 * fit["speed_sigma_m_s"]
    # Whatever the start, the generator is drawn the same (the runs' sensor noise is not).
    rngs = [np.random.default_rng(9) for _ in range(3)]
    for init, rng in zip(("cued", "fit", "cold"), rngs, strict=True):
        estimation.draw_prior(replace(sc, init=init), truth, rng, dets)
    assert len({float(r.standard_normal()) for r in rngs}) == 1
