"""The cooperative target's GNSS without sockets: error statistics, correlation, encoding."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_bridge.autopilot.geo import GeoOrigin
from sim_bridge.transport import Signing
from sim_bridge.world.cooperative import CooperativeTarget, GnssErrors, GnssReceiver
from sim_bridge.world.target import TargetTruth
from tracking_dialect import mavlink


def _errors(receiver: GnssReceiver, seconds: float,
            truth: TargetTruth | None = None) -> np.ndarray:
    """(north, east, alt, vn, ve, vd) errors of every fix over ``seconds`` at 50 Hz ticks."""
    tgt = truth or TargetTruth(0.0, 100.0, -50.0, 0.5, 4.0, 0.0)
    rows = []
    for k in range(1, round(seconds * 50) + 1):
        fix = receiver.fix(k * 0.02, tgt)
        if fix is not None:
            rows.append((fix.north_m - tgt.north_m, fix.east_m - tgt.east_m, fix.alt_m,
                         fix.vel_north_m_s - tgt.vel_north_m_s,
                         fix.vel_east_m_s - tgt.vel_east_m_s, fix.vel_down_m_s))
    return np.array(rows)


def test_default_gnss_is_3_m_per_axis_slowly_varying_with_0_3_m_s_velocity_noise() -> None:
    rx = GnssReceiver(seed=11)
    err = _errors(rx, 20_000.0)  # 100 000 fixes, ~330 time constants
    assert len(err) == 100_001  # grid point 0 is taken at the first tick
    sd = err.std(axis=0)
    assert sd[0] == pytest.approx(3.0, rel=0.1) and sd[1] == pytest.approx(3.0, rel=0.1)
    assert sd[2] == pytest.approx(4.5, rel=0.12)
    assert sd[3:] == pytest.approx([0.3, 0.3, 0.3], rel=0.03)
    # Correlation at one time constant (150 fixes at 5 Hz): the Gauss-Markov share e^-1.
    n = err[:, 0] - err[:, 0].mean()
    share = GnssErrors().markov_sigma_m ** 2 / 9.0
    rho = float(np.mean(n[:-150] * n[150:]) / np.var(n))
    assert rho == pytest.approx(share * math.exp(-1.0), abs=0.08)
    # Next fix: the white part alone decorrelates.
    rho1 = float(np.mean(n[:-1] * n[1:]) / np.var(n))
    assert rho1 == pytest.approx(share * math.exp(-0.2 / 30.0), abs=0.03)


def test_the_errors_follow_the_seed() -> None:
    a = _errors(GnssReceiver(seed=1), 20.0)
    assert np.array_equal(a, _errors(GnssReceiver(seed=1), 20.0))
    assert not np.array_equal(a, _errors(GnssReceiver(seed=2), 20.0))
    with pytest.raises(ValueError):
        GnssErrors(sigma_m=1.0, white_sigma_m=2.0)


def _decode(frames: list[bytes]) -> list:
    mav = mavlink.MAVLink(None, 255, 190)
    mav.robust_parsing = True
    out = []
    for f in frames:
        out.extend(mav.parse_buffer(f) or ())
    return out


def test_global_position_int_and_follow_target_from_the_targets_own_system() -> None:
    origin = GeoOrigin()
    truth = TargetTruth(0.0, 300.0, 400.0, math.pi / 2, 8.0, 0.0)
    for message in ("global_position_int", "follow_target"):
        coop = CooperativeTarget(200, GnssReceiver(GnssErrors(white_sigma_m=0.0,
                                                              sigma_m=1e-9,
                                                              sigma_vertical_m=0.0,
                                                              sigma_velocity_m_s=0.0),
                                                   seed=1),
                                 origin, message)  # type: ignore[arg-type]
        frames, fixes = coop.tick(0.2, truth)
        msgs = _decode(frames)
        assert [m.get_type() for m in msgs] == ["HEARTBEAT", msgs[1].get_type()]
        assert len(fixes) == 1
        hb = msgs[0]
        assert hb.type == mavlink.MAV_TYPE_GROUND_ROVER
        assert all((m.get_srcSystem(), m.get_srcComponent()) == (200, 1) for m in msgs)
        pos = msgs[1]
        lat, lon, alt = origin.to_geodetic(300.0, 400.0, 0.0)
        assert pos.lat == round(lat * 1e7) and pos.lon == round(lon * 1e7)
        if message == "global_position_int":
            assert pos.get_type() == "GLOBAL_POSITION_INT" and pos.time_boot_ms == 200
            assert (pos.vx, pos.vy, pos.vz, pos.hdg) == (0, 800, 0, 9000)
            assert pos.alt == round(alt * 1000.0) and pos.relative_alt == 0
        else:
            assert pos.get_type() == "FOLLOW_TARGET" and pos.est_capabilities == 3
            assert pos.vel == pytest.approx([0.0, 8.0, 0.0], abs=1e-6)
            assert pos.alt == pytest.approx(alt, abs=1e-3)


def test_signed_when_the_run_signs() -> None:
    key = bytes(range(32))
    coop = CooperativeTarget(200, GnssReceiver(seed=1), GeoOrigin(), signing=Signing(key))
    frames, _ = coop.tick(0.2, TargetTruth(0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    assert all(f[0] == 0xFD and f[2] & 0x01 for f in frames)  # MAVLink 2, signed
    rx = mavlink.MAVLink(None, 255, 190)
    rx.signing.secret_key = key
    rx.robust_parsing = True
    msgs = [m for f in frames for m in rx.parse_buffer(f) or ()]
    assert [m.get_type() for m in msgs] == ["HEARTBEAT", "GLOBAL_POSITION_INT"]
