"""MQTT detections as the only detection source: the service tracks on them (lockstep).

The simulated vehicle sends no TARGET_RELATIVE; a perception pipeline (the same
seeded range-bearing sensor) hands its detections to the companion's swarm
link as the MQTT bus would (``DetectionPayload``, stamped on the pipeline's own
clock, 5000 s ahead of the service's). They must reach the estimator through
``TrackingService.use_detection`` and the orbit must be flown on them.
"""

from __future__ import annotations

import numpy as np
from sim_vehicle import SimVehicle, SimWorld

from companion.adapters.mqtt.payloads import DetectionPayload
from companion.eval.closed_loop import capture_time_s
from companion.service.loop import TrackingService
from companion.service.settings import settings_from_dict
from sim_bridge.world.sensor import RangeBearingSensor

RADIUS_M = 200.0
PIPELINE_CLOCK_AHEAD_S = 5000.0


def _after_capture(v: SimVehicle) -> tuple[float, float]:
    log = np.array(v.log)
    t, rng = log[:, 0], np.hypot(log[:, 1] - log[:, 3], log[:, 2] - log[:, 4])
    start = capture_time_s(t, rng, RADIUS_M)
    assert start is not None, "never reached the standoff circle"
    err = rng[t >= start] - RADIUS_M
    return float(np.sqrt(np.mean(err**2))), float(np.max(np.abs(err)))


async def _fly(over_mqtt: bool, seed: int) -> tuple[SimVehicle, TrackingService, list[float]]:
    v = SimVehicle("ardupilot", seed=seed, detections=not over_mqtt)
    world = SimWorld(v)
    settings = settings_from_dict({"swarm": {"enabled": True, "law": "none"}})
    svc = TrackingService(settings, world)
    world.attach(svc)
    # The vehicle's own sensor has this seed too: the same noise on the same 10 Hz grid.
    sensor = RangeBearingSensor(seed=seed)
    published: list[float] = []

    def perceive() -> None:
        det = sensor.measure(v.t_s, v.ac.north_m, v.ac.east_m, v.truth)
        if det is None or svc.swarm is None:
            return
        published.append(det.t_s)
        payload = DetectionPayload("uav1", det.t_s + PIPELINE_CLOCK_AHEAD_S, 1, det.rel_north_m,
                                   det.rel_east_m, 100.0, (det.sigma_range_m,
                                                           det.sigma_bearing_rad * det.range_m,
                                                           5.0))
        svc.swarm._detection(payload, world.now_s())  # what the bus's callback does

    if over_mqtt:
        for k in range(1, 1500):
            world.at(0.1 * k, perceive)
    await svc.serve(150.0)
    return v, svc, published


async def test_service_tracks_a_weaving_target_on_mqtt_detections_alone() -> None:
    """Same flight, same sensor noise: over MQTT as well as over MAVLink (the oracle)."""
    v, svc, published = await _fly(True, seed=4)
    assert svc.swarm is not None
    assert svc.decoder.accepted == 0  # nothing came over MAVLink
    # Before the first HOME_POSITION (2 s) there is no own position to anchor them.
    early = sum(1 for t in published if t < 2.0 + 1e-9)
    assert svc.swarm.stats.detections_rejected == {"no_own_position": early}
    assert svc.swarm.stats.detections_in == len(published) - early > 1000
    assert svc.stats.detections_used >= 0.95 * len(published)
    assert svc.stats.non_finite == 0
    rms, worst = _after_capture(v)
    v_ref, svc_ref, _ = await _fly(False, seed=4)
    rms_ref, worst_ref = _after_capture(v_ref)
    print(f"weave after capture: MQTT detections RMS {rms:.2f} m, max {worst:.2f} m; "
          f"MAVLink detections RMS {rms_ref:.2f} m, max {worst_ref:.2f} m")
    assert svc_ref.decoder.accepted > 1000
    assert abs(rms - rms_ref) <= 1.0 + 0.1 * rms_ref and worst < 30.0
