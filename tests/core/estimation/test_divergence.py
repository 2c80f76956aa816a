"""A diverged track is told from an outlier burst, and restarted on the run that showed it."""

from __future__ import annotations

import math

import pytest

from companion.core.estimation import make_estimator
from companion.core.estimation.base import RejectionReason
from companion.core.estimation.divergence import DivergenceLimits, DivergenceMonitor, restart
from companion.core.types import GnssFix


def _fix(t: float, north: float, east: float, vn: float = 8.0, ve: float = 0.0) -> GnssFix:
    return GnssFix(t, north, east, vn, ve, 3.0, 0.3)


def test_only_a_long_unbroken_run_of_gated_measurements_is_a_divergence() -> None:
    mon = DivergenceMonitor(DivergenceLimits(window_s=3.0, min_gated=10))
    # A burst of 20 outliers in 1 s, then an acceptance: never a divergence.
    assert not any(mon.gated(_fix(0.05 * k, 0.0, 0.0)) for k in range(20))
    mon.accepted()
    assert not mon.run
    # 3 s of gated measurements at 10 Hz: the 31st (t = 3.0 s after the first) is one.
    flags = [mon.gated(_fix(10.0 + 0.1 * k, 0.0, 0.0)) for k in range(31)]
    assert flags[:30] == [False] * 30 and flags[30]
    with pytest.raises(ValueError):
        DivergenceLimits(window_s=0.0)


def test_a_track_left_behind_by_a_turn_is_restarted_on_the_measurements() -> None:
    """A filter started 400 m off and heading the wrong way gates every fix of a target
    driving north; the restart puts it on the newest fix with the run's velocity."""
    est = make_estimator("otsckf")
    state = est.initialise(_fix(0.0, 400.0, 400.0, vn=-8.0), speed_m_s=8.0,
                           heading_rad=math.pi)
    mon = DivergenceMonitor()
    restarted = None
    for k in range(1, 60):
        t = 0.1 * k
        m = _fix(t, 8.0 * t, 0.0)
        res = est.update(state, m)
        if res.accepted:
            state = res.state
            mon.accepted()
            continue
        assert res.rejection is not None and res.rejection.reason is RejectionReason.GATED
        state = est.predict(state, t)
        if mon.gated(m):
            restarted = restart(est, list(mon.run))
            break
    assert restarted is not None
    e = est.estimate(restarted)
    assert e.t_s == pytest.approx(3.1)
    assert math.hypot(e.north_m - 8.0 * 3.1, e.east_m) < 1.0
    assert abs(e.speed_m_s - 8.0) < 1.0 and abs(e.heading_rad) < 0.2
    # The restarted track takes the next fix.
    assert est.update(restarted, _fix(3.2, 8.0 * 3.2, 0.0)).accepted
