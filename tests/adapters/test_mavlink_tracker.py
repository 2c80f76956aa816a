"""The vehicle state tracker and the detection decoder, driven by real-codec messages."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st
from mavlink_peer import (
    ALT0_M,
    LAT0_DEG,
    LON0_DEG,
    global_position,
    heartbeat,
    home_position,
    param_value,
    target_relative,
)

from companion.adapters.mavlink.detections import DetectionDecoder, Rejected
from companion.adapters.mavlink.modes import mode_name
from companion.adapters.mavlink.tracker import VehicleTracker
from companion.core.geometry import GeodeticOrigin
from companion.core.timesync import StampMapper
from companion.core.types import Detection
from tracking_dialect import mavlink

ORIGIN = GeodeticOrigin(math.radians(LAT0_DEG), math.radians(LON0_DEG), ALT0_M)


def test_mode_and_armed_come_from_the_autopilot_heartbeat_only() -> None:
    tr = VehicleTracker(sysid=1)
    assert not tr.link_alive(0.0)
    assert tr.handle(heartbeat(12), 0.0)  # LOITER, first mode seen
    assert (tr.mode, tr.armed, tr.personality) == ("LOITER", True, "ardupilot")
    assert not tr.in_external_control
    # A GCS heartbeat, the camera's, and another vehicle's change nothing.
    tr.handle(heartbeat(15, autopilot=mavlink.MAV_AUTOPILOT_INVALID,
                        mav_type=mavlink.MAV_TYPE_GCS, compid=190), 0.5)
    tr.handle(heartbeat(15, compid=100), 0.5)
    tr.handle(heartbeat(15, sysid=2), 0.5)
    assert tr.mode == "LOITER" and tr.last_heartbeat_t_s == 0.0
    assert tr.handle(heartbeat(15, armed=False), 1.0)
    assert tr.in_external_control and tr.mode == "GUIDED" and not tr.armed
    assert tr.link_alive(4.0) and not tr.link_alive(4.01)


def test_px4_offboard_is_main_mode_6() -> None:
    tr = VehicleTracker(sysid=1, personality="px4")
    tr.handle(heartbeat(6 << 16, autopilot=mavlink.MAV_AUTOPILOT_PX4), 0.0)
    assert tr.in_external_control and tr.mode == "OFFBOARD"
    tr.handle(heartbeat((4 << 16) | (3 << 24), autopilot=mavlink.MAV_AUTOPILOT_PX4), 1.0)
    assert not tr.in_external_control and tr.mode == "AUTO.LOITER"
    assert mode_name("px4", 7 << 16) == "STABILIZED"
    # ArduPlane's start-up mode, as MAVProxy names it; every mode named, none MODE_n.
    assert mode_name("ardupilot", 16) == "INITIALISING"
    assert all(not mode_name("ardupilot", m).startswith("MODE_") for m in range(27) if m != 9)


def test_a_configured_personality_ignores_another_autopilot() -> None:
    tr = VehicleTracker(sysid=1, personality="px4")
    tr.handle(heartbeat(15), 0.0)  # ArduPilot answers where PX4 is configured
    assert tr.wrong_personality and not tr.link_alive(0.0) and not tr.in_external_control


def test_position_waits_for_home_then_is_local_ned_about_it() -> None:
    tr = VehicleTracker(sysid=1)
    tr.handle(global_position(100.0, -50.0, 120.0, 20.0, 10.0), 0.0)
    assert tr.state(0.0) is None  # no origin yet
    tr.handle(home_position(), 0.1)
    tr.handle(global_position(100.0, -50.0, 120.0, 20.0, 10.0), 0.2)
    s = tr.state(0.7)
    assert s is not None
    # 1e-7 deg is 1.1 cm; plus the 0.5 s of dead reckoning at (20, 10) m/s.
    assert s.north_m == pytest.approx(110.0, abs=0.05)
    assert s.east_m == pytest.approx(-45.0, abs=0.05)
    assert s.alt_m == pytest.approx(120.0, abs=0.01)
    assert s.course_rad == pytest.approx(math.atan2(10.0, 20.0), abs=1e-9)
    assert s.groundspeed_m_s == pytest.approx(math.hypot(20.0, 10.0))


def test_a_configured_origin_wins_over_home() -> None:
    origin = GeodeticOrigin(math.radians(LAT0_DEG + 0.001), math.radians(LON0_DEG), ALT0_M)
    tr = VehicleTracker(sysid=1, origin=origin)
    tr.handle(home_position(), 0.0)
    tr.handle(global_position(0.0, 0.0, 100.0, 0.0, 20.0), 0.0)
    s = tr.state(0.0)
    assert s is not None and s.north_m == pytest.approx(-110.6, abs=0.5)


def test_position_at_interpolates_between_fixes() -> None:
    tr = VehicleTracker(sysid=1, origin=ORIGIN)
    tr.handle(global_position(0.0, 0.0, 100.0, 25.0, 0.0), 1.0)
    tr.handle(global_position(2.5, 0.0, 100.0, 25.0, 0.0), 1.1)
    pos = tr.position_at(1.04)
    assert pos is not None and pos[0] == pytest.approx(1.0, abs=0.02)
    late = tr.position_at(1.2)
    assert late is not None and late[0] == pytest.approx(5.0, abs=0.02)


def test_roll_limit_from_either_parameter_name() -> None:
    tr = VehicleTracker(sysid=1)
    tr.handle(heartbeat(12), 0.0)
    assert tr.roll_limit_rad() is None
    tr.handle(param_value("LIM_ROLL_CD", 4500.0), 0.1)
    assert tr.roll_limit_rad() == pytest.approx(math.radians(45.0))
    tr.handle(param_value("ROLL_LIMIT_DEG", 35.0), 0.2)
    assert tr.roll_limit_rad() == pytest.approx(math.radians(35.0))


@given(range_m=st.floats(5.0, 5000.0), bearing_rad=st.floats(-math.pi + 1e-3, math.pi),
       sigma_range_m=st.floats(0.5, 50.0), sigma_bearing_rad=st.floats(1e-3, 0.1))
def test_target_relative_round_trips_to_range_and_bearing(
        range_m: float, bearing_rad: float, sigma_range_m: float,
        sigma_bearing_rad: float) -> None:
    dec = DetectionDecoder(sysid=1, observer_at=lambda t: (10.0, 20.0))
    det = dec.decode(target_relative(range_m, bearing_rad, sigma_range_m, sigma_bearing_rad), 5.0)
    assert isinstance(det, Detection)
    # float32 on the wire: relative precision about 6e-8.
    assert det.range_m == pytest.approx(range_m, rel=1e-6)
    assert math.remainder(det.bearing_rad - bearing_rad, 2 * math.pi) == pytest.approx(
        0.0, abs=1e-6)
    assert det.sigma_range_m == pytest.approx(sigma_range_m, rel=1e-6)
    assert det.sigma_bearing_rad == pytest.approx(sigma_bearing_rad, rel=1e-5)
    assert (det.t_s, det.observer_north_m, det.observer_east_m) == (5.0, 10.0, 20.0)


def test_detections_are_stamped_on_the_service_clock_and_gated() -> None:
    dec = DetectionDecoder(sysid=1, observer_at=lambda t: (0.0, 0.0), max_age_s=1.0)
    epoch_s = 1.7e9
    # Arrival delays 80, 30, 50 ms: the least-delayed sample sets the offset.
    t = [dec.decode(target_relative(300.0, 0.5, stamp_us=round((epoch_s + k) * 1e6)),
                    10.0 + k + d) for k, d in ((0, 0.08), (1, 0.03), (2, 0.05))]
    assert all(isinstance(x, Detection) for x in t)
    assert [x.t_s for x in t if isinstance(x, Detection)] == pytest.approx(
        [10.08, 11.03, 12.03], abs=1e-6)
    # Out of order (an older stamp): passed on at its own time, for the track to slot in;
    # then the same sample again, stale (2 s late), wrong frame, another vehicle's camera.
    old = dec.decode(target_relative(300.0, 0.5, stamp_us=round((epoch_s + 1.5) * 1e6)), 12.1)
    assert isinstance(old, Detection) and old.t_s == pytest.approx(11.53, abs=1e-6)
    again = dec.decode(target_relative(300.0, 0.5, stamp_us=round((epoch_s + 1.5) * 1e6)), 12.2)
    assert again == Rejected("duplicate")
    stale = dec.decode(target_relative(300.0, 0.5, stamp_us=round((epoch_s + 3) * 1e6)), 15.1)
    assert stale == Rejected("stale")
    frame = dec.decode(target_relative(300.0, 0.5, frame=mavlink.TARGET_OBS_FRAME_BODY_FRD), 16)
    assert frame == Rejected("frame")
    assert not dec.is_detection(target_relative(300.0, 0.5, sysid=2))
    assert dec.is_detection(target_relative(300.0, 0.5))
    assert dec.rejected == {"duplicate": 1, "stale": 1, "frame": 1}
    assert dec.accepted == 4


def test_detection_without_stamp_uses_arrival_and_needs_own_position() -> None:
    dec = DetectionDecoder(sysid=1, observer_at=lambda t: None)
    assert dec.decode(target_relative(300.0, 0.1), 3.0) == Rejected("no_own_position")
    dec2 = DetectionDecoder(sysid=1, observer_at=lambda t: (1.0, 2.0))
    det = dec2.decode(target_relative(300.0, 0.1), 3.0)
    assert isinstance(det, Detection) and det.t_s == 3.0
    assert dec2.decode(target_relative(0.5, 0.1), 4.0) == Rejected("too_close")


def test_stamp_mapper_never_maps_after_arrival() -> None:
    m = StampMapper(window=4)
    assert m.map(100.0, 5.0) == 5.0
    assert m.map(101.0, 5.9) == pytest.approx(5.9)  # faster path: offset shrinks
    assert m.map(102.0, 7.5) == pytest.approx(6.9)


def _flying(tr: VehicleTracker, t0_s: float, t1_s: float, north0_m: float = 0.0) -> float:
    """Genuine 10 Hz fixes flying north at 25 m/s from ``t0_s`` to ``t1_s``."""
    t = t0_s
    while t < t1_s - 1e-9:
        tr.handle(global_position(north0_m + 25.0 * t, 0.0, 100.0, 25.0, 0.0), t)
        t = round(t + 0.1, 6)
    return t


def test_position_jump_of_10_km_refused_while_genuine_fixes_go_on() -> None:
    tr = VehicleTracker(sysid=1, origin=ORIGIN)
    t = _flying(tr, 0.0, 2.0)
    # A spoofed stream 10 km away, interleaved with the genuine one for 10 s.
    for _ in range(100):
        tr.handle(global_position(10_000.0 + 25.0 * t, 0.0, 100.0, 25.0, 0.0), t + 0.05)
        t = _flying(tr, t, t + 0.1)
    s = tr.state(t)
    assert s is not None and s.north_m == pytest.approx(25.0 * t, abs=3.0)
    assert tr.refused == {"position_jump": 100} and tr.position_resets == 0
    # A reported speed no airframe flies is refused too.
    tr.handle(global_position(25.0 * t, 0.0, 100.0, 300.0, 0.0), t)
    assert tr.refused["speed_implausible"] == 1
    assert tr.fixes[-1].vel_north_m_s == pytest.approx(25.0)


def test_a_lasting_jump_alone_is_taken_as_a_new_start_after_position_reset_s() -> None:
    # An EKF reset (or GPS back after a glitch): nothing else comes, so after 5 s
    # of refusals the new position is believed, the history before it dropped.
    tr = VehicleTracker(sysid=1, origin=ORIGIN)
    t = _flying(tr, 0.0, 2.0)
    t = _flying(tr, t, t + 4.9, north0_m=2000.0)
    assert tr.position_resets == 0 and tr.fix_age_s(t) > 4.5
    t = _flying(tr, t, t + 0.3, north0_m=2000.0)
    assert tr.position_resets == 1 and tr.fix_age_s(t) < 0.2
    assert tr.fixes[0].north_m == pytest.approx(2000.0 + 25.0 * 7.0, abs=0.1)


def test_param_value_changing_the_roll_limit_mid_flight_is_refused() -> None:
    tr = VehicleTracker(sysid=1)
    tr.handle(heartbeat(15), 0.0)
    tr.handle(param_value("ROLL_LIMIT_DEG", 45.0), 0.1)
    tr.handle(param_value("ROLL_LIMIT_DEG", 45.0), 2.0)  # asked again: the same value
    tr.handle(param_value("ROLL_LIMIT_DEG", 5.0), 30.0)  # a forged one lowering the limit
    tr.handle(param_value("FW_THR_TRIM", math.nan), 31.0)
    assert tr.roll_limit_rad() == pytest.approx(math.radians(45.0))
    assert tr.refused == {"param_changed": 1, "param_non_finite": 1}
    assert "FW_THR_TRIM" not in tr.params


def test_future_stamped_detections_do_not_make_genuine_ones_stale() -> None:
    # 10 Hz detections 50-150 ms late; five stamped 10 s in the future among them
    # (the attack: a plain minimum took their offset and 135 genuine ones went stale).
    dec = DetectionDecoder(sysid=1, observer_at=lambda t: (0.0, 0.0), max_age_s=1.0)
    epoch_s = 1.7e9
    results = []
    for k in range(200):
        results.append(dec.decode(target_relative(
            300.0, 0.5, stamp_us=round((epoch_s + 0.1 * k) * 1e6)),
            10.0 + 0.1 * k + 0.05 + 0.1 * ((k * 7) % 10) / 10))
        if k in (20, 21, 60, 61, 150):
            assert dec.decode(target_relative(300.0, 0.5, stamp_us=round(
                (epoch_s + 0.1 * k + 10.0) * 1e6)), 10.0 + 0.1 * k + 0.06) == Rejected(
                "stamp_outlier")
    assert all(isinstance(r, Detection) for r in results)
    assert dec.refused == {"stamp_outlier": 5} and dec.rejected == {"stamp_outlier": 5}
    ages = [10.0 + 0.1 * k + 0.05 + 0.1 * ((k * 7) % 10) / 10 - r.t_s
            for k, r in enumerate(results) if isinstance(r, Detection)]
    assert max(ages) < 0.15
