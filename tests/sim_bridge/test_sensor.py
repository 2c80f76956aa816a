"""Range-bearing sensor: geometry, noise statistics, schedule, dropouts, range limit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_bridge.world.sensor import RangeBearingSensor, SensorDetection
from sim_bridge.world.target import TargetTruth


def _truth(t: float, n: float, e: float) -> TargetTruth:
    return TargetTruth(t, n, e, 0.0, 0.0, 0.0)


def test_noise_free_geometry_is_horizontal_range_and_ned_bearing() -> None:
    s = RangeBearingSensor(sigma_range_m=0.0, sigma_bearing_rad=0.0)
    d = s.measure(0.0, 100.0, 100.0, _truth(0.0, 100.0 - 30.0, 100.0 - 40.0))
    assert isinstance(d, SensorDetection)
    assert d.range_m == pytest.approx(50.0)
    assert d.bearing_rad == pytest.approx(math.atan2(-40.0, -30.0))
    assert d.rel_north_m == pytest.approx(-30.0) and d.rel_east_m == pytest.approx(-40.0)
    assert (d.observer_north_m, d.observer_east_m) == (100.0, 100.0)
    east = RangeBearingSensor(sigma_range_m=0.0, sigma_bearing_rad=0.0).measure(
        0.0, 0.0, 0.0, _truth(0.0, 0.0, 10.0))
    assert east is not None and east.bearing_rad == pytest.approx(math.pi / 2)


def test_noise_has_the_stated_sigmas_and_is_seeded() -> None:
    def draw(seed: int) -> np.ndarray:
        s = RangeBearingSensor(rate_hz=10.0, seed=seed)
        out = []
        for k in range(4000):
            d = s.measure(k * 0.1, 0.0, 0.0, _truth(k * 0.1, 600.0, 0.0))
            assert d is not None
            out.append((d.range_m - 600.0, d.bearing_rad))
        return np.array(out)

    a = draw(7)
    assert np.array_equal(a, draw(7))
    assert not np.array_equal(a, draw(8))
    # 4000 samples: the sample std is within ~5 % of sigma with overwhelming probability.
    assert a[:, 0].std() == pytest.approx(20.0, rel=0.06)
    assert a[:, 1].std() == pytest.approx(0.01, rel=0.06)
    assert abs(a[:, 0].mean()) < 4 * 20.0 / math.sqrt(4000)


def test_schedule_follows_the_rate_for_any_caller_step() -> None:
    s = RangeBearingSensor(rate_hz=10.0)
    times = [k * 0.01 for k in range(1001)]  # 100 Hz caller over 10 s
    hits = [t for t in times if s.measure(t, 0.0, 0.0, _truth(t, 500.0, 0.0)) is not None]
    assert len(hits) == 101
    assert np.allclose(np.diff(hits), 0.1)
    slow = RangeBearingSensor(rate_hz=10.0)
    slow_hits = [t for t in np.arange(0.0, 10.0, 0.25)
                 if slow.measure(float(t), 0.0, 0.0, _truth(float(t), 500.0, 0.0)) is not None]
    assert len(slow_hits) == 40  # slower caller: one per call, no bursts
    assert slow.next_due_s() == pytest.approx(9.8)


def test_dropouts_and_range_limit() -> None:
    s = RangeBearingSensor(dropout_probability=0.3, seed=1)
    got = sum(s.measure(k * 0.1, 0.0, 0.0, _truth(k * 0.1, 100.0, 0.0)) is not None
              for k in range(5000))
    assert got / 5000 == pytest.approx(0.7, abs=0.03)
    far = RangeBearingSensor(max_range_m=1000.0)
    assert far.measure(0.0, 0.0, 0.0, _truth(0.0, 1500.0, 0.0)) is None
    assert far.measure(0.1, 0.0, 0.0, _truth(0.1, 900.0, 0.0)) is not None


def test_dropout_does_not_change_the_noise_sequence() -> None:
    a = RangeBearingSensor(seed=5)
    b = RangeBearingSensor(seed=5, dropout_probability=0.5)
    for k in range(200):
        t = k * 0.1
        da = a.measure(t, 0.0, 0.0, _truth(t, 400.0, 300.0))
        db = b.measure(t, 0.0, 0.0, _truth(t, 400.0, 300.0))
        if db is not None:
            assert da == db


@pytest.mark.parametrize("kw", [{"sigma_range_m": -1.0}, {"sigma_bearing_rad": math.nan},
                                {"rate_hz": 0.0}, {"dropout_probability": 1.0},
                                {"max_range_m": 0.0}])
def test_invalid_parameters_are_refused(kw: dict[str, float]) -> None:
    with pytest.raises(ValueError):
        RangeBearingSensor(**kw)  # type: ignore[arg-type]
