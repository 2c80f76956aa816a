"""The tracking service in closed loop against a simulated vehicle, lockstep, no sockets.

The vehicle (``sim_vehicle``) is sim_bridge's fixed-wing model with the paper's
5.3 weaving target and seeded sensor, talking through the real codec; time is
the lockstep clock, so each test flies minutes in about a second. The same
service code runs over UDP against the emulator in ``test_e2e_emulator``.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink import mavutil
from sim_vehicle import PLANE_LOITER, PX4_HOLD, SimVehicle, SimWorld

from companion.eval.closed_loop import capture_time_s, run
from companion.eval.guidance import Options, scenario_cases
from companion.service.loop import TrackingService
from companion.service.recorder import FlightRecorder, read_jsonl
from companion.service.settings import Settings, settings_from_dict

RADIUS_M = 200.0


def _settings(**sections: dict[str, Any]) -> Settings:
    base: dict[str, dict[str, Any]] = {"status": {"rate_hz": 1.0}}
    for k, v in sections.items():
        base.setdefault(k, {}).update(v)
    return settings_from_dict(base)


async def _fly(vehicle: SimVehicle, settings: Settings, duration_s: float,
               recorder: FlightRecorder | None = None, world_events: Any = None,
               **kw: Any) -> tuple[TrackingService, SimWorld]:
    world = SimWorld(vehicle)
    service = TrackingService(settings, world, recorder=recorder, **kw)
    world.attach(service)
    if world_events:
        for t, action in world_events(vehicle, service):
            world.at(t, action)
    await service.serve(duration_s)
    return service, world


SEEDS = (1, 2, 3)  # the first three, fixed before any run was looked at
DURATION_S = 200.0


def _after_capture(t_s: np.ndarray, range_m: np.ndarray) -> tuple[float, float]:
    """Radial RMS and max from the first entry into the +-5 % band (the paper's "< 30 m")."""
    start = capture_time_s(t_s, range_m, RADIUS_M)
    assert start is not None, "never reached the standoff circle"
    err = range_m[t_s >= start] - RADIUS_M
    return float(np.sqrt(np.mean(err**2))), float(np.max(np.abs(err)))


def _vehicle_metrics(v: SimVehicle) -> tuple[float, float]:
    log = np.array(v.log)
    return _after_capture(log[:, 0], np.hypot(log[:, 1] - log[:, 3], log[:, 2] - log[:, 4]))


@pytest.fixture(scope="module")
def offline() -> tuple[float, float]:
    """Mean after-capture (RMS, max) of the offline evaluation (companion.eval, no
    MAVLink, the same core) on the same scenario and seeds: the oracle the service
    must match. The absolute acceptance figures are measured end to end against
    the emulator and reported, since they move with the estimator's tuning."""
    case = scenario_cases("paper-5.3", Options(estimator="otsckf"))[0].config
    res = [_after_capture(r.t_s, r.range_m) for r in
           (run(replace(case, seed=s, duration_s=DURATION_S, law="mcg"))
            for s in SEEDS)]
    return float(np.mean([r[0] for r in res])), float(np.mean([r[1] for r in res]))


async def test_weaving_target_ardupilot_close_to_the_offline_evaluation(
        offline: tuple[float, float]) -> None:
    results = []
    for seed in SEEDS:
        v = SimVehicle("ardupilot", seed=seed)
        service, _ = await _fly(v, _settings(), DURATION_S)
        results.append(_vehicle_metrics(v))
        assert service.stats.non_finite == 0
        # About 20 Hz plus the event-driven ticks (fixes and detections at 10 Hz each).
        assert 20 * (DURATION_S - 10) <= service.stats.commands_sent <= 40 * DURATION_S
        assert service.stats.detections_used >= 0.95 * 10 * (DURATION_S - 5)
    rms = float(np.mean([r[0] for r in results]))
    worst = float(np.mean([r[1] for r in results]))
    print(f"lockstep ardupilot after capture: {results}; mean RMS {rms:.2f} m, max "
          f"{worst:.2f} m (offline {offline[0]:.2f} m, {offline[1]:.2f} m)")
    assert rms <= 1.2 * offline[0] + 1.0
    assert worst <= 1.2 * offline[1] + 5.0


async def test_weaving_target_px4_auto_engages_after_prestreaming(
        offline: tuple[float, float]) -> None:
    v = SimVehicle("px4", seed=SEEDS[0], start_guided=False)
    s = _settings(vehicle={"personality": "px4"}, engage={"auto_engage": True})
    service, _ = await _fly(v, s, DURATION_S)
    att = v.attitude_targets()
    entered = next(t for t, mode in v.mode_heartbeats if mode == v.guided)
    # Setpoints flowed (> 2 Hz) for the prestream second before OFFBOARD was asked for.
    assert entered - att[0].t_s >= 1.0
    assert att[0].msg.type_mask == 7 and att[0].msg.thrust == pytest.approx(0.6)
    rms, worst = _vehicle_metrics(v)
    print(f"lockstep px4 after capture: RMS {rms:.2f} m, max {worst:.2f} m")
    # One seed against the three-seed mean: a wider band.
    assert rms <= 1.5 * offline[0] + 1.0 and worst <= 1.5 * offline[1] + 5.0
    assert service.stats.mode_requests == 1
    assert service.track.refused == {}  # a weaving target is never implausible


async def test_pilot_switches_to_loiter_no_command_after_the_first_heartbeat_showing_it(
        ) -> None:
    v = SimVehicle("ardupilot", seed=5)
    s = _settings(engage={"auto_engage": True})
    service, _ = await _fly(v, s, 120.0,
                            world_events=lambda veh, svc: [(60.0, lambda: veh.set_mode(
                                PLANE_LOITER))])
    first_loiter_hb = next(t for t, mode in v.mode_heartbeats if mode == PLANE_LOITER)
    att = v.attitude_targets()
    before = [r for r in att if r.t_s < first_loiter_hb]
    after = [r for r in att if r.t_s >= first_loiter_hb]
    assert len(before) > 1000 and after == []
    assert service.stats.mode_requests == 0  # it started in GUIDED and never asked back
    modes = [r.msg for r in v.received if r.msg.get_type() == "COMMAND_LONG"
             and r.msg.command == 176]
    assert modes == []
    assert service.supervisor.state.value == "override"


async def test_detections_stop_coast_then_reposition_and_stop_commanding() -> None:
    v = SimVehicle("ardupilot", seed=6)
    s = _settings(tracking={"coast_time_s": 2.0, "lost_time_s": 8.0})
    states: list[tuple[float, str]] = []

    def events(veh: SimVehicle, svc: TrackingService) -> list[tuple[float, Any]]:
        svc.on_tick = lambda t, rec: states.append((t, rec["state"]))

        def stop() -> None:
            veh.detections = False
        return [(100.0, stop)]

    service, _ = await _fly(v, s, 130.0, world_events=events)
    last_det = 100.0
    coast = [t for t, st in states if st == "coasting"]
    lost = [t for t, st in states if st == "lost"]
    assert coast and coast[0] == pytest.approx(last_det + 2.0, abs=0.15)
    assert lost and lost[0] == pytest.approx(last_det + 8.0, abs=0.15)
    att_t = [r.t_s for r in v.attitude_targets()]
    assert max(att_t) == pytest.approx(lost[0], abs=0.1)  # commands flowed while coasting
    assert any(t > last_det + 5.0 for t in att_t)
    lost_rep = [(t, m) for t, m in v.repositions if t > 50.0]
    assert len(lost_rep) == 1 and lost_rep[0][0] == pytest.approx(lost[0], abs=0.06)
    assert lost_rep[0][1].param3 == pytest.approx(200.0)
    assert service.stats.repositions == 2  # on entry and when lost


async def test_heartbeats_stop_commands_stop_and_resume() -> None:
    v = SimVehicle("ardupilot", seed=7)

    def events(veh: SimVehicle, svc: TrackingService) -> list[tuple[float, Any]]:
        def off() -> None:
            veh.heartbeats = False

        def on() -> None:
            veh.heartbeats = True
        return [(80.0, off), (100.0, on)]

    await _fly(v, _settings(), 120.0, world_events=events)
    last_hb = max(t for t, _ in v.mode_heartbeats if t < 90.0)
    att_t = np.array([r.t_s for r in v.attitude_targets()])
    gap = att_t[(att_t > last_hb)]
    # Nothing from heartbeat timeout (3 s) until heartbeats return at 100 s.
    assert not np.any((gap > last_hb + 3.0 + 0.06) & (gap < 100.0))
    assert np.any(gap > 100.0)  # GUIDED heartbeat again: commands resume


async def test_non_finite_guidance_output_sends_nothing() -> None:
    v = SimVehicle("ardupilot", seed=8)
    calls = [0]

    def law(own: Any, tgt: Any, wind: Any) -> float:
        calls[0] += 1
        return math.nan if 400 <= calls[0] < 600 else 0.0

    service, _ = await _fly(v, _settings(), 40.0, guidance_law=law)
    assert service.stats.non_finite == 200
    assert service.stats.commands_sent == service.stats.ticks - 200 - _no_estimate_ticks(service)


async def test_non_finite_telemetry_sends_nothing_until_it_is_finite_again() -> None:
    v = SimVehicle("ardupilot", seed=8)

    def events(veh: SimVehicle, svc: TrackingService) -> list[tuple[float, Any]]:
        def bad() -> None:
            veh.nan_roll = True

        def good() -> None:
            veh.nan_roll = False
        return [(30.0, bad), (33.0, good)]

    service, _ = await _fly(v, _settings(), 40.0, world_events=events)
    att_t = np.array([r.t_s for r in v.attitude_targets()])
    assert not np.any((att_t > 30.1) & (att_t < 32.9))  # nothing while roll was NaN
    assert np.any(att_t > 33.2)  # and again once it was finite
    assert service.stats.non_finite >= 20 * 2.5


def _no_estimate_ticks(service: TrackingService) -> int:
    return service.stats.ticks - service.stats.commands_sent - service.stats.non_finite


async def test_roll_limit_of_the_autopilot_clamps_the_bank(tmp_path: Path) -> None:
    v = SimVehicle("ardupilot", seed=9, roll_limit_deg=20.0)
    with FlightRecorder(tmp_path, 0.0, epoch_s=1.7e9) as rec:
        await _fly(v, _settings(), 60.0, recorder=rec)
    # It asked for its telemetry at 10 Hz (SET_MESSAGE_INTERVAL, microseconds).
    intervals = {(int(r.msg.param1), r.msg.param2) for r in v.received
                 if r.msg.get_type() == "COMMAND_LONG" and r.msg.command == 511}
    assert {(33, 100000.0), (30, 100000.0)} <= intervals
    banks = [roll(r.msg) for r in v.attitude_targets() if r.t_s > 5.0]
    assert max(abs(b) for b in banks) <= math.radians(20.0) + 1e-6
    assert max(abs(b) for b in banks) == pytest.approx(math.radians(20.0), abs=1e-3)
    # The flight record: a tlog that pymavlink reads, and the per-tick JSONL.
    log = mavutil.mavlink_connection(str(tmp_path / "flight.tlog"))
    types: dict[str, int] = {}
    command_stamps_s: list[float] = []
    while (m := log.recv_match()) is not None:
        types[m.get_type()] = types.get(m.get_type(), 0) + 1
        if m.get_type() == "SET_ATTITUDE_TARGET":
            command_stamps_s.append(m._timestamp)
    log.close()
    assert types["SET_ATTITUDE_TARGET"] == len(v.attitude_targets())
    assert types["HEARTBEAT"] >= 2 * 59 and types["GLOBAL_POSITION_INT"] >= 590
    assert types["NAMED_VALUE_FLOAT"] >= 50
    recs = read_jsonl(tmp_path)
    ticks = [r for r in recs if r["kind"] == "tick"]
    dets = [r for r in recs if r["kind"] == "detection"]
    assert len(ticks) > 1000 and len(dets) >= 590
    assert {"state", "own", "est", "radial_error_m", "bank_cmd_rad"} <= set(ticks[-1])
    # One clock: each tick that sent a command is stamped as its frame in the tlog.
    assert recs[0]["kind"] == "start" and recs[0]["unix_s"] == 1.7e9
    sent_unix_s = [r["unix_s"] for r in ticks if r["sent"]]
    assert sent_unix_s == pytest.approx(command_stamps_s, abs=2e-6)


def roll(msg: Any) -> float:
    from companion.adapters.mavlink.commands import roll_from_quaternion
    return roll_from_quaternion(list(msg.q))


def test_hold_mode_constant_is_px4_auto_loiter() -> None:
    from companion.adapters.mavlink.modes import mode_name
    assert mode_name("px4", PX4_HOLD) == "AUTO.LOITER"


async def test_airspeed_is_requested_once_on_entry() -> None:
    v = SimVehicle("ardupilot", seed=10, start_guided=False)
    s = _settings(engage={"auto_engage": True}, command={"airspeed_m_s": 22.0})
    await _fly(v, s, 20.0)
    speed = [r.msg for r in v.received if r.msg.get_type() == "COMMAND_LONG"
             and r.msg.command == 178]
    assert len(speed) == 1 and speed[0].param2 == pytest.approx(22.0)
    assert speed[0].param1 == 0.0  # airspeed, not groundspeed


@given(north=st.floats(-3000, 3000), east=st.floats(-3000, 3000), course=st.floats(-4, 4),
       speed=st.floats(0.0, 60.0), t_north=st.floats(-3000, 3000), t_east=st.floats(-3000, 3000),
       t_speed=st.floats(-30.0, 30.0), t_heading=st.floats(-4, 4), turn=st.floats(-1, 1),
       roll=st.floats(-1.5, 1.5))
@settings(max_examples=300, deadline=None)
def test_commands_are_finite_and_within_the_limits(
        north: float, east: float, course: float, speed: float, t_north: float, t_east: float,
        t_speed: float, t_heading: float, turn: float, roll: float) -> None:
    from companion.core.types import TargetEstimate, VehicleState

    world = SimWorld(SimVehicle("ardupilot"))
    svc = TrackingService(_settings(), world)
    svc.tracker.params["ROLL_LIMIT_DEG"] = 35.0
    svc.tracker.personality = "ardupilot"
    vs = VehicleState(0.0, north, east, 100.0, course, speed, 25.0, roll,
                      vel_north_m_s=speed * math.cos(course),
                      vel_east_m_s=speed * math.sin(course))
    est = TargetEstimate(0.0, np.array([t_north, t_east, t_heading, t_speed]), np.eye(4), turn)
    cmd, _ = svc.shaper.command(0.0, vs, est)
    assert cmd is not None and cmd.is_finite()
    assert abs(cmd.bank_rad) <= math.radians(35.0) + 1e-12
    # Rate-limited from the current roll (clamped to the limit) over one period.
    start = max(-math.radians(35.0), min(math.radians(35.0), roll))
    assert abs(cmd.bank_rad - start) <= math.radians(45.0) * 0.05 + 1e-9


@pytest.mark.parametrize("inside", ["symmetric", "paper"])
def test_iclgl_inside_setting_selects_the_law_of_that_name(inside: str) -> None:
    # Oracle: the core law with the gains the setting names. 30 m inside the circle,
    # flying the orbit's way (south, clockwise), where the branches differ.
    from companion.core import guidance as gd
    from companion.core.step import StepMemory, guidance_accel
    from companion.service.shaper import step_config

    cfg = step_config(_settings(tracking={"guidance": "iclgl", "iclgl_inside": inside}),
                      gd.CommandLimits())
    own = gd.OwnKinematics(0.0, 170.0, -25.0, 0.0, 25.0, math.pi)
    tgt = gd.TargetKinematics(0.0, 0.0)
    want = {b: gd.iclgl(own, tgt, (0.0, 0.0), gd.IclglGains(radius_m=RADIUS_M, inside=b))
            .lateral_accel_m_s2 for b in ("symmetric", "paper")}
    got, _ = guidance_accel(cfg, own, tgt, (0.0, 0.0), StepMemory())
    assert got == pytest.approx(want[inside], rel=1e-12)
    assert abs(want["symmetric"] - want["paper"]) > 0.1


async def test_a_circle_beyond_the_bank_limit_is_told_to_the_pilot_once_and_counted() -> None:
    # 50 m at 25 m/s needs V^2 / R = 12.5 m/s^2, more than 0.9 g tan(45 deg) = 8.8: MCG
    # flies the limit and says so; a 200 m circle (3.1 m/s^2) never does.
    texts = {}
    for radius in (50.0, RADIUS_M):
        v = SimVehicle("ardupilot", seed=1)
        service, _ = await _fly(v, _settings(tracking={"standoff_radius_m": radius}), 60.0)
        texts[radius] = [r.msg.text for r in v.received if r.msg.get_type() == "STATUSTEXT"
                         and "more bank" in r.msg.text]
        if radius == 50.0:
            assert service.stats.bank_limited_ticks > 0.5 * service.stats.commands_sent
        else:
            assert service.stats.bank_limited_ticks == 0
    assert texts[50.0] == ["TRK: orbit needs more bank than the limit"]
    assert texts[RADIUS_M] == []
