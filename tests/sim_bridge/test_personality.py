"""The personality policy objects: their tables agree, and the set-point semantics they carry."""

from __future__ import annotations

import math

import pytest

from sim_bridge.autopilot.attitude import AttitudeLimits, AttitudeTarget
from sim_bridge.autopilot.core import euler_to_quaternion
from sim_bridge.autopilot.l1 import LoiterSpec
from sim_bridge.autopilot.modes import ControlLaw
from sim_bridge.autopilot.offboard import OffboardSetpoint, OffboardSetpoints
from sim_bridge.autopilot.params import FlightParams, ParamTable
from sim_bridge.autopilot.personality import (
    ARDUPLANE,
    PERSONALITIES,
    PX4,
    AutopilotPersonality,
    personality_policy,
)
from tracking_dialect import mavlink

ENC = mavlink.MAVLink(None, 255, 190)
LIMITS = AttitudeLimits(math.radians(50.0), math.radians(-30.0), math.radians(30.0))


def table(policy: AutopilotPersonality, legacy: bool = False,
          **overrides: float) -> ParamTable:
    return ParamTable(policy.generation(legacy).defs(1, 25.0, 20.0, 0.01, 10.0), overrides)


@pytest.mark.parametrize("policy", [ARDUPLANE, PX4], ids=lambda p: p.name)
def test_mode_table_is_consistent(policy: AutopilotPersonality) -> None:
    modes = policy.modes
    assert set(modes.laws) <= modes.known and modes.unavailable <= set(modes.laws)
    assert modes.attitude_target_mode in modes.laws
    assert modes.reposition_mode in modes.laws
    assert modes.laws[modes.attitude_target_mode] in (ControlLaw.GUIDED, ControlLaw.OFFBOARD)
    assert personality_policy(policy.name) is policy and set(PERSONALITIES) == {"ardupilot", "px4"}
    with pytest.raises(ValueError, match="unknown personality"):
        personality_policy("inav")


def test_each_table_fits_only_its_own_names() -> None:
    for policy in (ARDUPLANE, PX4):
        for legacy in (False, True):
            params = table(policy, legacy)
            assert policy.names_in(params) is policy.generation(legacy).names
    with pytest.raises(ValueError, match="not a px4 one"):
        PX4.names_in(table(ARDUPLANE))
    assert PX4.bytewise_params and not ARDUPLANE.bytewise_params


def test_flight_params_read_the_units_of_their_generation() -> None:
    legacy = table(ARDUPLANE, legacy=True, LIM_ROLL_CD=3000, TRIM_ARSPD_CM=2200)
    flight = FlightParams(legacy, ARDUPLANE.names_in(legacy))
    assert flight.roll_limit_rad == pytest.approx(math.radians(30.0))
    assert flight.cruise_airspeed_m_s == pytest.approx(22.0)
    assert flight.pitch_limits_rad() == pytest.approx((math.radians(-25.0), math.radians(20.0)))
    for policy, direction in ((ARDUPLANE, -1), (PX4, 1)):  # PX4's radius has no sign
        names = policy.params.names
        params = table(policy, **{names.loiter_radius_m: names.loiter_radius_value(120.0, True)})
        assert FlightParams(params, names).loiter_circle() == (120.0, direction)


def test_return_circles() -> None:
    home = LoiterSpec(0.0, 0.0, 80.0, 1, 300.0)
    plane = table(ARDUPLANE, RTL_RADIUS=-150, ALT_HOLD_RTL=12_000)
    assert ARDUPLANE.return_circle(plane, home) == LoiterSpec(0.0, 0.0, 150.0, -1, 120.0)
    assert ARDUPLANE.return_circle(table(ARDUPLANE), home) == home
    # PX4 climbs to RTL_RETURN_ALT (60 m) but never descends to it.
    assert PX4.return_circle(table(PX4), home) == home
    low = LoiterSpec(0.0, 0.0, 80.0, 1, 40.0)
    assert PX4.return_circle(table(PX4), low).alt_m == 60.0


def _target(type_mask: int, roll_deg: float, thrust: float = 0.6,
            q: list[float] | None = None) -> AttitudeTarget:
    q = q if q is not None else euler_to_quaternion(math.radians(roll_deg), 0.0, 0.0)
    return AttitudeTarget.from_message(
        ENC.set_attitude_target_encode(0, 1, 1, type_mask, q, 0.1, -0.2, 0.3, thrust))


def test_offboard_setpoint_is_an_attitude_or_body_rates() -> None:
    att = OffboardSetpoint.of(_target(7, 20.0))
    assert att is not None and att.roll_rad == pytest.approx(math.radians(20.0))
    assert att.roll_rate_rad_s is None and att.thrust == 0.6
    # Attitude and throttle ignored: the body rates, at the trim airspeed.
    assert OffboardSetpoint.of(_target(128 | 64, 0.0)) == OffboardSetpoint(None, None, 0.1, -0.2,
                                                                           None)
    assert OffboardSetpoint.of(_target(7, 0.0, q=[0.0, 0.0, 0.0, 0.0])) is None  # no attitude
    assert OffboardSetpoint.of(_target(128 | 3, 0.0)) is None  # rates, all ignored
    assert OffboardSetpoint.of(_target(7, 0.0, thrust=math.nan)) is None


def test_offboard_stream_rule_and_rate_integration() -> None:
    sps = OffboardSetpoints(table(PX4))
    sps.reset(0.0)
    assert sps.refusal(0.0) is not None and sps.setpoint is None
    for k in range(3):  # 10 Hz, before the switch
        assert not sps.take(_target(128, 0.0), False, LIMITS, 0.1 * k)
    assert sps.refusal(0.25) is None and sps.loss(0.25) is None
    for _ in range(100):  # 0.1 rad/s for 10 s, within the 50 deg roll limit
        sps.advance(0.1, LIMITS)
    assert sps.demand(0.3).bank_rad == pytest.approx(math.radians(50.0))
    loss = sps.loss(0.2 + 1.01)  # COM_OF_LOSS_T 1 s, COM_OBL_RC_ACT 0: Position
    assert loss is not None and (loss.kind, loss.mode) == ("failsafe", "POSCTL")
