"""End to end: three PX4 companions fly the improved (speed) law through their thrust loop.

PX4 in OFFBOARD attitude control takes thrust from the set-point and ignores
DO_CHANGE_SPEED, so the companion holds the law's airspeed command with its own
PI on thrust (companion.core.guidance.airspeed_hold). The emulated PX4 maps thrust to
a steady-state airspeed (piecewise linear through FW_THR_TRIM) behind the
airframe's first-order airspeed lag. Bounds are the issue's acceptance figures.
"""

from __future__ import annotations

import asyncio

from companion.adapters.mqtt.broker import MosquittoBroker
from companion.demo_swarm import SwarmRunConfig, fly_swarm, metrics


def test_three_px4_companions_space_evenly_through_thrust(demo_broker: MosquittoBroker) -> None:
    cfg = SwarmRunConfig(duration_s=170.0, seed=1, personality="px4", law="improved")
    run = asyncio.run(fly_swarm(cfg, demo_broker))
    m = metrics(run)
    print(f"\nswarm px4 e2e: settle {m['settle_time_s']} s, phase RMS "
          f"{m['phase_error_rms_deg']} deg, max {m['phase_error_max_deg']} deg, radial RMS "
          f"{m['radial_error_rms_m']} m, airspeed {m['airspeed_min_m_s']}-"
          f"{m['airspeed_max_m_s']} m/s, min separation {m['min_separation_m']} m")
    for c in m["companions"]:
        assert c["non_finite"] == 0, c
    assert m["settled"] and m["settle_time_s"] is not None and m["settle_time_s"] < 120.0
    assert m["phase_error_rms_deg"] is not None and m["phase_error_rms_deg"] <= 10.0
    for j, r in enumerate(m["radial_error_rms_m"]):
        assert r is not None and r <= 10.0, (j, r)
    # The spacing was made with airspeed (the paper law would not move it), i.e. thrust.
    assert m["airspeed_max_m_s"] - m["airspeed_min_m_s"] > 6.0
    for svc in run.services:
        hold = svc.shaper.airspeed_hold
        assert hold is not None and hold.gains.thrust_min <= hold.thrust <= hold.gains.thrust_max
