"""ArduPlane's update_loiter, re-centred: its modes and fixed points."""

from __future__ import annotations

import math

import pytest

from companion.core.guidance import L1LoiterGains, OwnKinematics, TargetKinematics, l1_loiter

R = 200.0


@pytest.mark.parametrize(("direction", "vel_east"), [("cw", 25.0), ("ccw", -25.0)])
def test_on_the_circle_it_demands_the_centripetal_acceleration(direction: str,
                                                                 vel_east: float) -> None:
    own = OwnKinematics(R, 0.0, 0.0, vel_east, 25.0)
    out = l1_loiter(own, TargetKinematics(0.0, 0.0), (0.0, 0.0),
                    L1LoiterGains(direction=direction))  # type: ignore[arg-type]
    assert out.mode == "circle"
    sign = 1.0 if direction == "cw" else -1.0
    assert out.lateral_accel_m_s2 == pytest.approx(sign * 25.0**2 / R)


def test_far_away_and_heading_at_the_centre_it_captures_straight() -> None:
    own = OwnKinematics(-2000.0, 0.0, 25.0, 0.0, 25.0)
    out = l1_loiter(own, TargetKinematics(0.0, 0.0), (0.0, 0.0), L1LoiterGains())
    assert out.mode == "capture"
    assert out.lateral_accel_m_s2 == pytest.approx(0.0, abs=1e-12)
    # L1 distance = damping * period * V / pi (0.3183099 in the C++).
    assert out.l1_distance_m == pytest.approx(0.75 * 17.0 * 25.0 / math.pi)


def test_capture_law_is_the_l1_law() -> None:
    # Far off, heading east with the centre due north: Nu = -90 deg (left turn).
    own = OwnKinematics(-3000.0, 0.0, 0.0, 25.0, 25.0)
    out = l1_loiter(own, TargetKinematics(0.0, 0.0), (0.0, 0.0), L1LoiterGains())
    k_l1 = 4.0 * 0.75**2
    l1 = 0.75 * 17.0 * 25.0 / math.pi
    assert out.mode == "capture"
    assert out.nu_rad == pytest.approx(-math.pi / 2)
    assert out.lateral_accel_m_s2 == pytest.approx(-k_l1 * 25.0**2 / l1)


def test_indecision_keeps_the_previous_turn() -> None:
    # Flying directly away from the centre: Nu is +-pi; the previous sign is kept.
    own = OwnKinematics(1000.0, 0.0, 25.0, 1e-9, 25.0)
    tgt = TargetKinematics(0.0, 0.0)
    left = l1_loiter(own, tgt, (0.0, 0.0), L1LoiterGains(), last_nu_rad=-3.1)
    right = l1_loiter(own, tgt, (0.0, 0.0), L1LoiterGains(), last_nu_rad=3.1)
    assert left.nu_rad < 0.0 < right.nu_rad


def test_parameter_ranges_follow_the_ardupilot_metadata() -> None:
    with pytest.raises(ValueError, match="period_s"):
        L1LoiterGains(period_s=0.5)
    with pytest.raises(ValueError, match="damping"):
        L1LoiterGains(damping=0.5)
