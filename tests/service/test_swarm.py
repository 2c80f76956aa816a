"""SwarmLink without a broker: frames, clocks, fusion, coordination inputs and outputs."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pymap3d
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from swarm_step import coordinate_link

from companion.adapters.mqtt.payloads import DetectionPayload, PeerState, decode_state, encode_state
from companion.core.fusion import fuse_all, predict_estimate
from companion.core.geometry import GeodeticOrigin
from companion.core.types import Detection, TargetEstimate, VehicleState
from companion.service.settings import SettingsError, settings_from_dict
from companion.service.swarm import (
    FUSE_PERIOD_S,
    SwarmLink,
    estimate_from_payload,
    mqtt_settings,
    payload_from_estimate,
    read_password,
)

ORIGIN_A = GeodeticOrigin(math.radians(47.397742), math.radians(8.545594), 488.0)
# A second aircraft's home 300 m north and 150 m west of the first one's.
_lat_b, _lon_b, _ = pymap3d.ned2geodetic(300.0, -150.0, 0.0, 47.397742, 8.545594, 488.0)
ORIGIN_B = GeodeticOrigin(math.radians(_lat_b), math.radians(_lon_b), 488.0)


def _link(sysid: int, origin: GeodeticOrigin | None, law: str = "improved",
          dets: list[Detection] | None = None, **swarm: object) -> SwarmLink:
    s = settings_from_dict({"vehicle": {"sysid": sysid},
                            "swarm": {"enabled": True, "law": law, **swarm}})
    own_pos = (0.0, 0.0)
    return SwarmLink(s, lambda: 0.0, lambda: origin, lambda _t: own_pos,
                     (lambda d, _t: dets.append(d)) if dets is not None else None)


def _vs(t: float, n: float, e: float, course: float = 0.0, v: float = 25.0) -> VehicleState:
    return VehicleState(t, n, e, 1000.0, course, v, v, 0.0, course, v * math.cos(course),
                        v * math.sin(course), "GUIDED", True)


def _est(t: float, n: float, e: float, sigma_m: float = 5.0) -> TargetEstimate:
    cov = np.diag([sigma_m**2, sigma_m**2, 0.05, 0.5])
    return TargetEstimate(t, np.array([n, e, math.pi / 2, 8.0]), cov, 0.0, 1e-6)


def test_settings_to_mqtt_connection_and_password_file(tmp_path: Path) -> None:
    pw = tmp_path / "pw"
    pw.write_text("s3cret\nignored\n")
    s = settings_from_dict({"vehicle": {"sysid": 7},
                            "swarm": {"enabled": True, "password_file": str(pw),
                                      "port": 8883, "tls_ca_file": "/etc/ca.pem"}})
    m = mqtt_settings(s)
    assert (m.uav_id, m.username, m.password, m.port, m.tls_ca_file) == (
        "uav7", "uav7", "s3cret", 8883, "/etc/ca.pem")
    missing = settings_from_dict({"swarm": {"password_file": str(tmp_path / "none")}})
    with pytest.raises(SettingsError, match=r"swarm\.password_file"):
        read_password(missing)
    with pytest.raises(SettingsError, match="set one, not both"):
        settings_from_dict({"swarm": {"password": "a", "password_file": str(pw)}})


def test_peer_position_and_clock_land_in_our_frame_and_on_our_clock() -> None:
    """Peer B (other home, clock 1000.25 s ahead) seen by A: positions and times mapped."""
    a, b = _link(1, ORIGIN_A), _link(2, ORIGIN_B)
    offset_b = 1000.25  # B's clock minus A's
    latency = 0.04
    for k in range(20):
        t_a = 10.0 + 0.2 * k  # A's clock when B sends
        # B at (0, 0) of its own frame, i.e. (300, -150) m in A's.
        state = b.own_state(t_a + offset_b, _vs(t_a + offset_b, 0.0, 0.0),
                            _est(t_a + offset_b, 100.0, 0.0), _est(t_a + offset_b, 100.0, 0.0),
                            tracking=True)
        assert state is not None
        a.peers.on_state(decode_state(encode_state(state), "uav2"), t_a + latency)
    now = 10.0 + 0.2 * 19 + latency
    reports = a.reports(now)
    assert len(reports) == 1
    r = reports[0]
    assert r.uav_id == 2
    # Oracle: B's (0, 0, 1000 m up) in its frame, through geodetic, into A's (pymap3d);
    # about (300, -150) m, plus 5 cm of the Earth's curvature at 1000 m.
    geo = pymap3d.ned2geodetic(0.0, 0.0, -1000.0, _lat_b, _lon_b, 488.0)
    n_exp, e_exp, _ = pymap3d.geodetic2ned(*geo, 47.397742, 8.545594, 488.0)
    assert r.north_m == pytest.approx(n_exp, abs=1e-6) and r.east_m == pytest.approx(e_exp,
                                                                                     abs=1e-6)
    assert abs(n_exp - 300.0) < 0.1 and abs(e_exp + 150.0) < 0.1
    # stamp + estimated offset = the send time on our clock, plus the latency bound.
    assert r.t_s == pytest.approx(10.0 + 0.2 * 19 + latency, abs=1e-9)
    assert a.peers.offset_s("uav2") == pytest.approx(latency - offset_b, abs=1e-9)
    # Its estimate (100 m north of B) is 400 m north, 150 m west in our frame, on our clock.
    (pe,) = a.peer_estimates(now)
    assert pe.north_m == pytest.approx(400.0, abs=0.01)
    assert pe.east_m == pytest.approx(-150.0, abs=0.01)
    assert pe.t_s == pytest.approx(now, abs=1e-9)
    assert r.phase_rad == pytest.approx(math.pi, abs=1e-9)  # B due south of its estimate
    # Its ground velocity travels too (for the look-ahead separation): 25 m/s north.
    assert (r.vel_north_m_s, r.vel_east_m_s) == pytest.approx((25.0, 0.0))


def test_estimate_payload_round_trip() -> None:
    est = _est(5.0, 123.0, -456.0)
    back = estimate_from_payload(payload_from_estimate(est, ORIGIN_A), ORIGIN_A, 2.0, 100.0)
    assert back.t_s == 7.0
    np.testing.assert_allclose(back.mean, est.mean, atol=1e-6)
    np.testing.assert_allclose(back.covariance, est.covariance)
    # A stamp mapped into our future (offset estimate error) is clamped to now.
    assert estimate_from_payload(payload_from_estimate(est, ORIGIN_A), ORIGIN_A, 200.0,
                                 100.0).t_s == 100.0


def _feed(link: SwarmLink, sysid: int, t_s: float, n: float, e: float, phase: float,
          est: TargetEstimate | None = None, seq: int = 1) -> None:
    lat, lon, alt = ORIGIN_A.to_geodetic(n, e, -1000.0)
    payload = payload_from_estimate(est, ORIGIN_A) if est is not None else None
    link.peers.on_state(PeerState(f"uav{sysid}", sysid, seq, t_s, phase, 0.125, 200.0,
                                  math.degrees(lat), math.degrees(lon), alt, 25.0, 25.0, False,
                                  True, payload, vel_north_m_s=0.0, vel_east_m_s=25.0), t_s)


def test_fused_estimate_is_covariance_intersection_of_aligned_estimates() -> None:
    link = _link(1, ORIGIN_A)
    own = _est(20.0, 200.0, 300.0, sigma_m=6.0)
    peer = _est(19.5, 204.0, 301.0, sigma_m=3.0)
    _feed(link, 2, 19.6, 0.0, 0.0, 0.0, peer)
    fused = link.guidance_estimate(20.0, own)
    expect_x, expect_p = fuse_all([(own.mean, own.covariance),
                                   (predict_estimate(peer, 20.0).mean,
                                    predict_estimate(peer, 20.0).covariance)])
    np.testing.assert_allclose(fused.mean, expect_x, atol=1e-6)
    np.testing.assert_allclose(fused.covariance, expect_p, atol=1e-6)
    assert np.trace(fused.covariance[:2, :2]) < np.trace(own.covariance[:2, :2])
    # Between fusions (5 Hz) the fused mean is carried along (8 m/s east), not fused
    # again, even with a newer own estimate; the next fusion is a period later.
    later = link.guidance_estimate(20.1, _est(20.1, 200.0, 300.8, sigma_m=6.0))
    assert later.east_m == pytest.approx(fused.east_m + 0.8, abs=1e-6)
    assert link.stats.fusions == 1
    link.guidance_estimate(20.0 + FUSE_PERIOD_S, _est(20.2, 200.0, 301.6, sigma_m=6.0))
    assert link.stats.fusions == 2
    # No peer estimate: own alone; fusion off: own alone.
    lone = _link(1, ORIGIN_A)
    assert lone.guidance_estimate(20.0, own) is own
    off = _link(1, ORIGIN_A, fuse_estimates=False)
    _feed(off, 2, 19.6, 0.0, 0.0, 0.0, peer)
    assert off.guidance_estimate(20.0, own) is own


def test_stale_and_offline_peers_drop_out_of_coordination() -> None:
    link = _link(1, ORIGIN_A, peer_timeout_s=3.0)
    _feed(link, 2, 10.0, 0.0, 400.0, 2.0)
    _feed(link, 3, 10.0, 400.0, 0.0, -2.0)
    vs, est = _vs(10.0, 0.0, 200.0), _est(10.0, 200.0, 200.0)
    assert coordinate_link(link, 10.5, vs, est, 10.0).alive == 3
    link.peers.on_status("uav3", False, 11.0)  # its last will
    out = coordinate_link(link, 11.0, vs, est, 10.0)
    assert out.alive == 2 and out.peers == (2,)
    lone = coordinate_link(link, 13.1, vs, est, 10.0)  # uav2 silent past the timeout
    assert lone.alive == 1 and lone.peers == () and lone.avoid_weight == 0.0


def test_lone_companion_flies_its_own_orbit() -> None:
    """No peers (broker down): no extra acceleration, paper law silent, speed law nominal."""
    vs, est = _vs(0.0, 0.0, 200.0), _est(0.0, 200.0, 200.0)
    for law in ("paper", "improved", "none"):
        out = coordinate_link(_link(1, ORIGIN_A, law=law), 0.0, vs, est, 10.0)
        assert out.extra_accel_m_s2 == 0.0 and out.avoid_weight == 0.0 and out.alive == 1
        if law == "improved":
            assert out.airspeed_m_s is not None and 16.0 <= out.airspeed_m_s <= 34.0
        else:
            assert out.airspeed_m_s is None


@settings(max_examples=150, deadline=None)
@given(law=st.sampled_from(["paper", "improved"]),
       peers=st.lists(st.tuples(st.integers(2, 8), st.floats(-1e4, 1e4), st.floats(-1e4, 1e4),
                                st.floats(-4.0, 7.0), st.floats(-5.0, 5.0)), max_size=6),
       own_n=st.floats(-1e4, 1e4), own_e=st.floats(-1e4, 1e4),
       guidance=st.one_of(st.just(math.nan), st.floats(-50.0, 50.0)))
def test_commands_finite_and_bounded_for_any_peer_input(
        law: str, peers: list[tuple[int, float, float, float, float]], own_n: float,
        own_e: float, guidance: float) -> None:
    link = _link(1, ORIGIN_A, law=law)
    for i, (sysid, n, e, ph, dt) in enumerate(peers):
        _feed(link, sysid, 10.0 + dt, n, e, ph, _est(10.0 + dt, n, e), seq=i + 1)
    out = coordinate_link(link, 10.0, _vs(10.0, own_n, own_e), _est(10.0, 0.0, 0.0), 10.0, guidance)
    assert math.isfinite(out.extra_accel_m_s2) and math.isfinite(out.avoid_accel_m_s2)
    assert abs(out.avoid_accel_m_s2) <= 10.0 + 1e-9 and 0.0 <= out.avoid_weight <= 1.0
    if out.airspeed_m_s is not None:
        assert 16.0 <= out.airspeed_m_s <= 34.0
    fused = link.guidance_estimate(10.0, _est(10.0, 0.0, 0.0))
    assert fused.is_finite()


def test_own_state_is_published_at_the_configured_rate() -> None:
    link = _link(1, ORIGIN_A, publish_rate_hz=5.0)
    sent = [link.after_tick(0.05 * k, _vs(0.05 * k, 0.0, 0.0), _est(0.0, 200.0, 0.0), None,
                            True) for k in range(200)]  # 10 s at 20 Hz
    assert sum(sent) == 50
    assert link.stats.states_published == 50
    assert link.bus.stats.superseded == 49  # no broker: only the newest is kept
    no_origin = _link(1, None)
    assert not no_origin.after_tick(0.0, _vs(0.0, 0.0, 0.0), None, None, True)


def test_airspeed_commands_are_rate_limited() -> None:
    link = _link(1, ORIGIN_A)  # 2 Hz, resend every 2 s, steps below 0.2 m/s wait
    assert link.airspeed_due(0.0, 25.0)
    assert not link.airspeed_due(0.3, 30.0)  # too soon
    assert link.airspeed_due(0.5, 30.0)
    assert not link.airspeed_due(1.0, 30.1)  # too small a change
    assert link.airspeed_due(2.5, 30.1)  # periodic resend
    assert link.airspeed_rate_m_s2(_vs(2.5, 0, 0, v=27.1)) == pytest.approx(1.0)
    link.forget_airspeed()
    assert link.airspeed_due(2.6, 30.1)  # commands resumed: at once


def test_mqtt_detections_become_estimator_detections() -> None:
    dets: list[Detection] = []
    link = _link(1, ORIGIN_A, dets=dets)

    def det(stamp: float, x: float, y: float, uav: str = "uav1") -> DetectionPayload:
        return DetectionPayload(uav, stamp, 1, x, y, 1000.0, (5.0, 20.0, 1.0))

    link._detection(det(500.0, 120.0, 160.0), 10.0)  # perception clock 490 s ahead
    assert len(dets) == 1
    d = dets[0]
    assert d.range_m == pytest.approx(200.0) and d.bearing_rad == pytest.approx(
        math.atan2(160.0, 120.0))
    assert d.sigma_bearing_rad == pytest.approx(0.1) and d.t_s == 10.0
    link._detection(det(500.5, 100.0, 0.0), 10.4)  # 0.1 s faster: the offset bound tightens
    assert dets[-1].t_s == pytest.approx(10.4)
    link._detection(det(500.2, 100.0, 0.0), 10.6)  # older than the last: the track slots it in
    assert dets[-1].t_s == pytest.approx(10.1)
    link._detection(det(500.2, 100.0, 0.0), 10.7)  # the same sample again
    link._detection(det(400.0, 100.0, 0.0), 10.6)  # 100 s old
    link._detection(det(501.0, 0.1, 0.1), 11.0)  # overflight
    link._detection(det(501.0, 100.0, 0.0, uav="uav2"), 11.0)  # another aircraft's sensor
    assert len(dets) == 3
    assert link.stats.detections_rejected == {"duplicate": 1, "stale": 1, "too_close": 1}


def test_daemon_refuses_an_unreadable_password_file_and_masks_the_password(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from companion.cli import main

    bad = tmp_path / "bad.toml"
    bad.write_text(f'[swarm]\nenabled = true\npassword_file = "{tmp_path / "missing"}"\n')
    assert main(["run", "--config", str(bad)]) == 2
    assert "swarm.password_file" in capsys.readouterr().err
    ok = tmp_path / "ok.toml"
    ok.write_text('[swarm]\nenabled = true\npassword = "hunter2"\n')
    assert main(["run", "--config", str(ok), "--check"]) == 0
    out = capsys.readouterr().out
    assert "swarm.password = '***'" in out and "hunter2" not in out


def test_speed_law_on_px4_needs_the_companions_thrust_loop() -> None:
    """PX4 OFFBOARD attitude set-points carry thrust and PX4 ignores DO_CHANGE_SPEED there:
    the speed law flies through the companion's airspeed hold, so a fixed thrust is refused."""
    with pytest.raises(SettingsError, match=r"command\.thrust = 0\.5: refused with swarm\.law"):
        settings_from_dict({"vehicle": {"personality": "px4"}, "command": {"thrust": 0.5},
                            "swarm": {"enabled": True, "law": "improved"}})
    s = settings_from_dict({"vehicle": {"personality": "px4"},
                            "swarm": {"enabled": True, "law": "improved"}})
    assert s.swarm.law == "improved" and s.command.thrust == -1.0


def test_mqtt_and_mavlink_detections_are_decoded_and_refused_alike() -> None:
    """One decoding of TARGET_RELATIVE's geometry for both sources: same detection, same
    refusals (the MAVLink decoder adds only the frame check)."""
    from companion.adapters.mavlink.detections import DetectionDecoder
    from tracking_dialect import mavlink

    link = _link(1, ORIGIN_A)
    dec = DetectionDecoder(1, lambda _t: (0.0, 0.0))

    def via_mavlink(x: float, y: float, sr: float, sx: float, stamp_s: float,
                    arrival_s: float) -> object:
        msg = mavlink.MAVLink_target_relative_message(
            round(stamp_s * 1e6), 7, mavlink.TARGET_OBS_FRAME_LOCAL_OFFSET_NED, x, y, 0.0,
            [sr, sx, 1.0], 0.0, [1.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], 0)
        out = dec.decode(msg, arrival_s)
        return getattr(out, "reason", out)

    def via_mqtt(x: float, y: float, sr: float, sx: float, stamp_s: float,
                 arrival_s: float) -> object:
        return link.detection_from_payload(
            DetectionPayload("uav1", stamp_s, 7, x, y, 0.0, (sr, sx, 1.0)), arrival_s)

    cases = [(150.0, 120.0, 20.0, 1.9, 100.0, 100.05),  # accepted
             (0.3, 0.2, 20.0, 1.9, 100.1, 100.15),  # too close
             (150.0, 120.0, 20.0, 1.9, 100.0, 100.2),  # out of order (same stamp)
             (150.0, 120.0, 20.0, 1.9, 98.0, 100.3),  # stale
             (150.0, 121.0, 20.0, 1.9, 100.3, 100.35)]  # accepted
    for case in cases:
        a, b = via_mavlink(*case), via_mqtt(*case)
        assert a == b, (case, a, b)
    assert link.detection_from_payload(
        DetectionPayload("uav2", 101.0, 7, 150.0, 120.0, 0.0, (20.0, 1.9, 1.0)), 101.0) \
        == "not_own"
