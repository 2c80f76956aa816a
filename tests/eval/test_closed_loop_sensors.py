"""Closed loop with the sensors aircraft carry: camera, geolocation, a cooperative target's GNSS.

Seeded and short (120 s of paper-5.3 with the OTSCKF and MCG; the in-view figure
over the whole 400 s); the 3-run figures of ``companion eval guidance --sensor``
are in README.md, "Guidance evaluation".
"""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from companion.eval.closed_loop import ClosedLoopConfig, metrics, run
from companion.eval.estimation import SensorKind
from companion.eval.guidance import Options, scenario_cases
from sim_bridge.world.target import WeavingTarget


def _weave(sensor: str, duration_s: float | None = 120.0) -> ClosedLoopConfig:
    (case,) = scenario_cases("paper-5.3", Options(estimator="otsckf", sensor=sensor,
                                                  duration_s=duration_s))
    return replace(case.config, law="mcg", seed=1)


@pytest.mark.parametrize("kind", ["camera", "geo", "cooperative"])
def test_weaving_target_with_each_sensor_is_orbited_within_30_m(kind: SensorKind) -> None:
    res = run(_weave(kind))
    m = metrics(res)
    rms, worst = m["radial_error_rms_after_capture_m"], m["radial_error_max_after_capture_m"]
    print(f"{kind}: capture {m['capture_time_s']} s, rms {rms:.2f} m, max {worst:.2f} m "
          f"after capture, {res.detections} measurements, {res.rejected} rejected, "
          f"in view {m['target_in_view_fraction']}")
    assert m["converged"] and m["capture_time_s"] is not None
    assert isinstance(rms, float) and math.isfinite(rms) and rms < 30.0
    assert res.detections > 0 and res.rejected < 0.01 * res.detections
    assert (m["target_in_view_fraction"] is None) == (kind == "cooperative")


def test_camera_keeps_the_weaving_target_in_view_at_100_m() -> None:
    cfg = _weave("camera", duration_s=None)
    assert cfg.alt_m == 100.0 and cfg.duration_s == 400.0
    res = run(cfg)
    fraction = metrics(res)["target_in_view_fraction"]
    print(f"camera at 100 m, 400 s: target in view {fraction}")
    assert isinstance(fraction, float) and fraction >= 0.95


def test_camera_beyond_its_range_measures_nothing() -> None:
    cfg = _weave("camera", duration_s=10.0)
    res = run(replace(cfg, sensor=replace(cfg.sensor, max_range_m=100.0)))
    assert res.detections == 0
    assert math.isnan(res.estimate_ne_m[-1, 0])  # no track: guidance saw nothing


def test_range_bearing_is_the_default_sensor_bit_for_bit() -> None:
    kw = {"law": "mcg", "target": WeavingTarget(), "duration_s": 60.0, "estimator": "otsckf",
          "seed": 1}
    default = run(ClosedLoopConfig(**kw))  # type: ignore[arg-type]
    explicit = run(ClosedLoopConfig(**kw, sensor_kind="range_bearing"))  # type: ignore[arg-type]
    assert metrics(default) == metrics(explicit)
    assert (default.range_m == explicit.range_m).all()
    assert default.detections == explicit.detections == 600
    assert metrics(default)["target_in_view_fraction"] is None


def test_sensor_kind_is_checked() -> None:
    cfg = _weave("range_bearing", duration_s=10.0)
    with pytest.raises(ValueError, match="sensor_kind 'radar'"):
        replace(cfg, sensor_kind="radar")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="needs an estimator"):
        replace(cfg, estimator="truth", sensor_kind="camera")
    with pytest.raises(ValueError, match="gimbal"):
        replace(cfg, sensor_kind="camera", gimbal_bias_sigma_rad=-0.1)
    with pytest.raises(ValueError, match="alt_m > 0"):
        replace(cfg, sensor_kind="geo", alt_m=0.0)
    with pytest.raises(ValueError, match="gnss_rate_hz"):
        replace(cfg, sensor_kind="cooperative", gnss_rate_hz=0.0)
