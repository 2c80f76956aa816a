"""Every estimator on every measurement kind: the paper-5.1 target (straight, then the F1
turn at 100 s, then straight) seen from an observer orbiting it at 200 m radius and
25 m/s, seeded, open loop; and the kinds interleaved in one track.

Bounds were measured first, on seeds 1-10 with the scenario below (t = 85-175 s,
position RMSE from 95 s; the worst estimator of each kind), and set with a margin
of about 30 %; the test runs seed 1. Measured (seeds 1-10, the worst estimator,
ckf_cv in every case): camera at 100 m 3.06 m, at 1000 m 5.51 m, geolocating camera
3.84 m, GNSS 0.64 m. NIS means over the same runs: 1.75-2.10 for the 2-dof kinds,
3.52-3.99 for GNSS (4 dof), except ckf_cv's GNSS 2.83-3.04: its heading random walk
(0.14 rad^2/s, the stand-in for the turns it does not model) makes its predicted
velocity conservative. The IMM's NIS is its smaller mode NIS, so below the dof.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pytest

from companion.core.estimation import ESTIMATOR_NAMES, make_estimator
from companion.core.estimation.measurements import measurement_model
from companion.core.estimation.track_init import velocity_prior
from companion.core.types import Measurement
from sim_bridge.world.target import TargetTruth
from tests.core.estimation._kinds import KINDS, camera_lines_of_sight, gnss_fixes
from tests.core.estimation._scenario import orbit_detections

T_START_S = 85.0
DURATION_S = 90.0
SETTLED_S = 95.0
RMSE_BOUND_M = {"camera_100m": 4.0, "camera_1000m": 7.0, "geolocated_10m": 5.0, "gnss_3m": 1.0}
NIS_BAND = (0.8, 1.2)  # times the dof
CKF_CV_GNSS_NIS_BAND = (0.65, 1.2)


def _run(name: str, data: Sequence[tuple[TargetTruth, Measurement]], prior: dict[str, float]
         ) -> tuple[float, float, float, int]:
    """Position RMSE after SETTLED_S, mean NIS and mean dof of the settled accepted updates,
    rejections."""
    est = make_estimator(name)
    state = est.initialise(data[0][1], **prior)
    sq, nis, dof, rejected = [], [], [], 0
    for truth, m in data[1:]:
        res = est.update(state, m)
        state = res.state if res.accepted else est.predict(state, m.t_s)
        rejected += not res.accepted
        e = est.estimate(state)
        assert e.is_finite()
        if truth.t_s >= SETTLED_S:
            sq.append((e.north_m - truth.north_m) ** 2 + (e.east_m - truth.east_m) ** 2)
            if res.accepted:
                nis.append(res.nis)
                dof.append(measurement_model(m).dof)
    return math.sqrt(float(np.mean(sq))), float(np.mean(nis)), float(np.mean(dof)), rejected


def _truth_prior(truth: TargetTruth) -> dict[str, float]:
    """The prior of test_otsckf_scenario: 1 m/s and 0.15 rad off the truth."""
    return {"speed_m_s": truth.speed_m_s + 1.0, "heading_rad": truth.heading_rad - 0.15,
            "speed_sigma_m_s": 2.0, "heading_sigma_rad": 0.2}


@pytest.mark.parametrize("name", ESTIMATOR_NAMES)
@pytest.mark.parametrize("kind", sorted(KINDS))
def test_every_kind_tracks_the_turning_target(kind: str, name: str) -> None:
    data = KINDS[kind](1, DURATION_S, T_START_S)
    rmse, nis, dof, rejected = _run(name, data, _truth_prior(data[0][0]))
    print(f"{kind} {name}: position RMSE {rmse:.2f} m, NIS mean {nis:.2f} ({dof} dof), "
          f"{rejected} rejected of {len(data) - 1}")
    assert rmse < RMSE_BOUND_M[kind]
    lo, hi = CKF_CV_GNSS_NIS_BAND if (kind, name) == ("gnss_3m", "ckf_cv") else NIS_BAND
    assert lo * dof < nis < hi * dof
    assert rejected <= 0.01 * len(data)  # the 0.999 gate: about 1 in 1000 by chance


def mixed_kinds(seed: int) -> list[tuple[TargetTruth, Measurement]]:
    """Range-bearing at 10 Hz, a camera 300 m up at 10 Hz half-way between, GNSS at 1 Hz."""
    rb = orbit_detections(seed, DURATION_S, T_START_S)
    cam = camera_lines_of_sight(seed + 100, 300.0, DURATION_S, T_START_S, rate_hz=20.0)[1::2]
    gnss = gnss_fixes(seed + 200, DURATION_S, T_START_S, rate_hz=1.0)
    pairs: list[tuple[TargetTruth, Measurement]] = [*rb, *cam, *gnss]
    return sorted(pairs, key=lambda p: p[1].t_s)


def _service_start(data: Sequence[tuple[TargetTruth, Measurement]]) -> dict[str, float]:
    """The service's track start: a velocity prior fitted to the first 2 s (track_init)."""
    vp = velocity_prior([m for _, m in data if m.t_s - data[0][1].t_s <= 2.0])
    assert vp is not None
    return {"speed_m_s": vp.speed_m_s, "heading_rad": vp.heading_rad,
            "speed_sigma_m_s": vp.speed_sigma_m_s, "heading_sigma_rad": vp.heading_sigma_rad}


# Measured on seeds 1-10: mixed RMSE at most 1.27 m (ckf_cv; 0.91-0.92 m for the others),
# at most 0.51 of the same estimator's on the range-bearing detections alone.
MIXED_RMSE_BOUND_M = 1.7
MIXED_TO_RANGE_BEARING_ONLY = 0.7


@pytest.mark.parametrize("name", ESTIMATOR_NAMES)
def test_mixed_kinds_fuse_in_one_track(name: str) -> None:
    """Range-bearing, camera and GNSS interleaved in one track, started as the service
    starts one; better than the range-bearing detections alone."""
    data = mixed_kinds(seed=3)
    rmse, nis, dof, rejected = _run(name, data, _service_start(data))
    rb = orbit_detections(3, DURATION_S, T_START_S)
    rmse_rb = _run(name, rb, _service_start(rb))[0]
    print(f"mixed {name}: position RMSE {rmse:.2f} m (range-bearing alone {rmse_rb:.2f} m), "
          f"NIS mean {nis:.2f} (mean dof {dof:.2f}), {rejected} rejected of {len(data) - 1}")
    assert rmse < MIXED_RMSE_BOUND_M
    assert rmse < MIXED_TO_RANGE_BEARING_ONLY * rmse_rb
    assert NIS_BAND[0] * dof < nis < NIS_BAND[1] * dof
    assert rejected <= 0.01 * len(data)
