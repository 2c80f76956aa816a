"""The track: detections out of sequence are slotted in at their own time."""

from __future__ import annotations

import numpy as np

from companion.core.types import Detection
from companion.service.settings import TrackingSettings
from companion.service.track import REPLAY_MAX, Track
from sim_bridge.world.sensor import RangeBearingSensor
from sim_bridge.world.target import WeavingTarget


def _detections(n: int, seed: int = 4) -> list[Detection]:
    """Paper 5.3's weaving target seen at 10 Hz from a fixed observer 300 m south."""
    target, sensor = WeavingTarget(), RangeBearingSensor(seed=seed)
    truth, out, t_s = target.initial(), [], 0.0
    while len(out) < n:
        d = sensor.measure(t_s, -300.0, 0.0, truth)
        if d is not None:
            out.append(Detection(t_s=d.t_s, range_m=d.range_m, bearing_rad=d.bearing_rad,
                                 sigma_range_m=d.sigma_range_m,
                                 sigma_bearing_rad=d.sigma_bearing_rad,
                                 observer_north_m=-300.0, observer_east_m=0.0))
        truth = target.advance(truth, 0.02)
        t_s = round(t_s + 0.02, 9)
    return out


def _fed(dets: list[Detection]) -> Track:
    track = Track(TrackingSettings())
    for d in dets:
        track.use(d)
    return track


def _mean(track: Track) -> np.ndarray:
    assert track.filter_state is not None
    e = track.estimator.estimate(track.filter_state)
    return np.append(e.mean, e.turn_rate_rad_s)


def test_late_detections_give_the_estimate_of_the_same_detections_in_order() -> None:
    dets = _detections(300)
    shuffled = list(dets)
    for k in range(60, 290, 7):  # each one arrives after the next two (0.2 s late)
        shuffled[k:k + 3] = [shuffled[k + 1], shuffled[k + 2], shuffled[k]]
    in_order, late = _fed(dets), _fed(shuffled)
    assert late.stats.slotted_in >= 30 and late.stats.replayed >= 60
    assert late.stats.rejected == in_order.stats.rejected
    assert late.stats.used == in_order.stats.used
    np.testing.assert_allclose(_mean(late), _mean(in_order), rtol=0, atol=1e-9)
    assert late.filter_state is not None and in_order.filter_state is not None
    assert late.filter_state.t_s == in_order.filter_state.t_s


def test_a_detection_older_than_every_update_kept_is_refused() -> None:
    dets = _detections(REPLAY_MAX + 100)
    track = _fed(dets[1:])
    before = _mean(track)
    assert track.use(dets[0]) is False
    assert track.stats.rejected.get("older_than_estimate") == 1
    np.testing.assert_array_equal(_mean(track), before)


def test_a_diverged_track_restarts_from_the_detections_it_gates() -> None:
    """A filter left 150 m behind (as after a turn it missed) gates every detection: after
    3 s of that it restarts on them, instead of coasting blind until lost_time_s."""
    dets = _detections(400)
    track = _fed(dets[:100])
    assert track.stats.restarts == 0 and track.posterior is not None
    est = track.estimator
    wrong = Detection(dets[99].t_s, dets[99].range_m + 150.0, dets[99].bearing_rad + 0.3,
                      20.0, 0.01, -300.0, 0.0)
    track._set_filter_state(est.initialise(wrong, speed_m_s=8.0, heading_rad=3.0,
                                           speed_sigma_m_s=0.5, heading_sigma_rad=0.05))
    for d in dets[100:]:
        track.use(d)
    assert track.stats.restarts == 1
    assert 30 <= track.stats.rejected["gated"] <= 45  # the 3 s run, and no more
    truth_n = -300.0 + dets[-1].range_m * np.cos(dets[-1].bearing_rad)
    truth_e = dets[-1].range_m * np.sin(dets[-1].bearing_rad)
    assert track.posterior is not None
    assert np.hypot(track.posterior.north_m - truth_n, track.posterior.east_m - truth_e) < 30.0
