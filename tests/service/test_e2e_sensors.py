"""The service end to end with the sensors aircraft carry (docs/sensors.md), over UDP.

The emulator's gimbal camera, geolocating camera and cooperative target send
their real MAVLink messages; the service decodes them, tracks, flies the orbit
and, with a camera, points it at its estimate (DO_SET_ROI_LOCATION) and hands
the mount back (DO_SET_ROI_NONE) when the pilot takes over. Bounds are the
figures measured on seed 1 with a margin (this 160 s flight: camera 3.4 m RMS /
10.0 m max after capture, the filter estimating the gimbal's bias as two
line-of-sight bias states, 13.9 / 20.4 before it did; geolocation 9.3 / 13.2,
its error mostly that bias, which its position fixes do not let a filter
estimate, and 5.6 / 11.7 with its points taken as sights (sensor.geo_as_sight),
whose bias it does; cooperative 2.0 / 9.9 with the receiver's correlated error
as two filter states, 3.5 / 9.9 without).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import pytest
from test_e2e_emulator import Flight

from companion.service.loop import TrackingService
from sim_bridge.autopilot.vehicle import RegionOfInterest

FLIGHT_S = 160.0


def _designate(emu: Any) -> None:
    """The operator points the camera at the target at the start (its tracker locks on)."""
    truth = emu.target_truth
    emu.vehicles[1].sim.roi = RegionOfInterest(truth.north_m, truth.east_m, 0.0)


@pytest.mark.parametrize(("kind", "rms_m", "max_m"), [
    ("camera", 8.0, 20.0), ("geo", 16.0, 32.0), ("geo_as_sight", 8.0, 20.0),
    ("cooperative", 3.0, 20.0)])
async def test_each_sensor_kind_tracks_and_holds_the_orbit(kind: str, rms_m: float,
                                                           max_m: float) -> None:
    as_sight = kind == "geo_as_sight"
    kind = "geo" if as_sight else kind
    flight = Flight("ardupilot", sensor={"kind": kind, "geo_as_sight": as_sight})
    flight.cfg = replace(flight.cfg, sensor_kind=kind)

    async def script(emu: Any, svc: TrackingService) -> None:
        if kind != "cooperative":
            _designate(emu)

    svc, emu = await flight.fly(FLIGHT_S, script)
    # Only sights carry the line-of-sight bias states (sensor.gimbal_bias_sigma_deg): a
    # camera's, or a geolocation's taken as sights (sensor.geo_as_sight).
    assert svc.track.estimator.config.los_bias == (kind == "camera" or as_sight)
    assert svc.track.estimator.config.gnss_error == (kind == "cooperative")
    assert svc.supervisor.state.value == "tracking"
    assert svc.stats.detections_used > 0.8 * FLIGHT_S * (5.0 if kind == "cooperative" else 10.0)
    rms, worst = flight.radial()
    assert rms <= rms_m and worst < max_m, (rms, worst)
    est, truth = svc.last_estimate, emu.target_truth
    assert est is not None
    assert math.hypot(est.north_m - truth.north_m, est.east_m - truth.east_m) < 3.0 * rms_m
    if kind == "cooperative":
        assert svc.stats.roi_commands == 0  # nothing to point
    else:
        # The camera is pointed at the estimate about once a second while tracking.
        assert svc.stats.roi_commands >= 0.8 * (FLIGHT_S - 20.0)
        roi = emu.vehicles[1].sim.roi
        assert roi is not None
        assert math.hypot(roi.north_m - truth.north_m, roi.east_m - truth.east_m) < 3.0 * rms_m


async def test_the_mount_is_handed_back_when_the_pilot_takes_over() -> None:
    flight = Flight("ardupilot", sensor={"kind": "camera"})
    flight.cfg = replace(flight.cfg, sensor_kind="camera")

    async def script(emu: Any, svc: TrackingService) -> None:
        _designate(emu)
        while svc.stats.roi_commands < 20:
            await emu.clock.sleep(0.5)
        emu.vehicles[1].set_mode("LOITER")  # the pilot's switch

    svc, emu = await flight.fly(60.0, script)
    assert svc.supervisor.state.value != "tracking"
    assert svc.stats.roi_commands >= 20
    assert emu.vehicles[1].sim.roi is None  # DO_SET_ROI_NONE reached the autopilot


def test_a_range_bearing_detection_with_a_camera_configured_is_counted_not_used() -> None:
    """A sensor set up wrong shows in the refusals, instead of vanishing or steering."""
    from companion.service.settings import settings_from_dict
    from tracking_dialect import mavlink

    class _Clock:
        def now_s(self) -> float:
            return 10.0

    svc = TrackingService(settings_from_dict({"sensor": {"kind": "camera"}}), _Clock())
    enc = mavlink.MAVLink(None, 1, mavlink.MAV_COMP_ID_CAMERA)
    dec = mavlink.MAVLink(None, 255, 190)
    msg = dec.parse_buffer(enc.target_relative_encode(
        0, 1, mavlink.TARGET_OBS_FRAME_LOCAL_OFFSET_NED, 150.0, 20.0, 100.0,
        [20.0, 3.0, 5.0], math.nan, [1.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], 0).pack(enc))[0]
    svc.handle_message(msg, 10.0)
    assert svc.track.stats.rejected == {"other_sensor_kind": 1}
    assert svc.track.filter_state is None
