"""Plausibility on what steers: implausible detections and mode flapping are refused.

Unit and property tests of the bounds, then lockstep flights (``sim_vehicle``)
with a spoofer on the vehicle's own path: false TARGET_RELATIVE detections
and fake HEARTBEATs packed as the vehicle's sensor and autopilot. Every
refusal is counted by reason, warned of once per few health windows
(STATUSTEXT and a log line) and written to the flight record's health lines.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from sim_vehicle import EPOCH_S, PLANE_GUIDED, PLANE_LOITER, SimVehicle, SimWorld

from companion.core.types import Detection
from companion.service.engage_state import STATE_NAME, OverrideStore
from companion.service.health import HealthLimits, InputHealth
from companion.service.loop import TrackingService
from companion.service.plausibility import (
    PLAUSIBLE_SIGMAS,
    ModeWatch,
    detection_position_ne_m,
    implied_speed_m_s,
)
from companion.service.recorder import FlightRecorder, read_jsonl
from companion.service.settings import TrackingSettings, settings_from_dict
from companion.service.track import Track
from tracking_dialect import mavlink

PLANE_FBWA = 5
VEHICLE_ADDRESS = ("127.0.0.1", 14550)  # where SimWorld's vehicle frames come from


def _det(t_s: float, north_m: float, east_m: float, obs: tuple[float, float] = (0.0, 0.0),
         sigma_range_m: float = 20.0, sigma_bearing_rad: float = 0.01) -> Detection:
    dn, de = north_m - obs[0], east_m - obs[1]
    return Detection(t_s, math.hypot(dn, de), math.atan2(de, dn), sigma_range_m,
                     sigma_bearing_rad, obs[0], obs[1])


# -- the bounds ----------------------------------------------------------------
def test_implied_speed_of_a_detection_one_kilometre_off_in_a_second() -> None:
    ref = _det(0.0, 300.0, 0.0)
    assert implied_speed_m_s(_det(0.1, 301.0, 2.0), ref) == 0.0  # within the noise
    far = implied_speed_m_s(_det(1.0, 1300.0, 0.0), ref)
    sigma = math.hypot(math.hypot(20.0, 3.0), math.hypot(20.0, 13.0))
    assert far == (1000.0 - PLAUSIBLE_SIGMAS * sigma) / 1.0 > 800.0
    assert implied_speed_m_s(_det(1.0, math.nan, 0.0), ref) == math.inf


@settings(max_examples=200, deadline=None)
@given(speed=st.floats(0.0, 40.0), heading=st.floats(-math.pi, math.pi),
       turn=st.floats(-2.0, 2.0), dt=st.floats(0.02, 20.0),
       noise=st.lists(st.tuples(st.floats(-3.0, 3.0), st.floats(-3.0, 3.0)),
                      min_size=2, max_size=2),
       obs=st.tuples(st.floats(-400.0, 400.0), st.floats(-400.0, 400.0)))
def test_a_target_within_the_speed_limit_is_never_refused_within_3_sigma_of_noise(
        speed: float, heading: float, turn: float, dt: float,
        noise: list[tuple[float, float]], obs: tuple[float, float]) -> None:
    # Any path at <= 40 m/s (a turn of any rate only shortens the chord) and range and
    # cross-range errors of up to 3 sigma each on both detections.
    chord = speed * dt if abs(turn * dt) < 1e-9 else abs(
        2.0 * speed / turn * math.sin(turn * dt / 2.0))
    a = (600.0, 100.0)
    b = (a[0] + chord * math.cos(heading), a[1] + chord * math.sin(heading))

    def noisy(t_s: float, p: tuple[float, float], n: tuple[float, float]) -> Detection:
        d = _det(t_s, *p, obs=obs)
        return Detection(t_s, max(d.range_m + n[0] * d.sigma_range_m, 1.0),
                         d.bearing_rad + n[1] * d.sigma_bearing_rad, d.sigma_range_m,
                         d.sigma_bearing_rad, obs[0], obs[1])

    assert implied_speed_m_s(noisy(dt, b, noise[1]), noisy(0.0, a, noise[0])) <= 40.0


def _u_turn_detections(seed: int, speed_m_s: float = 38.0, radius_m: float = 25.0,
                       rate_hz: float = 10.0, duration_s: float = 60.0) -> list[Detection]:
    """A target at 38 m/s with a reversal every 15 s (about 58 m/s^2 in the turn) seen from
    a UAV orbiting it at 200 m; the sensor's noise (20 m, 0.01 rad) drawn seeded."""
    rng = np.random.default_rng(seed)
    out: list[Detection] = []
    n = e = 0.0
    heading = 0.0
    dt = 1.0 / rate_hz
    for k in range(int(duration_s * rate_hz)):
        t = k * dt
        if 7.0 < t % 15.0 < 7.0 + math.pi * radius_m / speed_m_s:
            heading += speed_m_s / radius_m * dt
        n += speed_m_s * math.cos(heading) * dt
        e += speed_m_s * math.sin(heading) * dt
        obs = (n + 200.0 * math.cos(t / 8.0), e + 200.0 * math.sin(t / 8.0))
        d = _det(t, n, e, obs)
        out.append(Detection(t, d.range_m + 20.0 * rng.standard_normal(),
                             d.bearing_rad + 0.01 * rng.standard_normal(), 20.0, 0.01,
                             obs[0], obs[1]))
    return out


def test_manoeuvring_target_is_never_refused_and_false_detections_are() -> None:
    for seed in (1, 2, 3):
        track = Track(TrackingSettings(init_window_s=1.0))
        genuine = _u_turn_detections(seed)
        for d in genuine:
            track.use(d)
        assert track.refused == {}, seed
    # A false detection 600 m off after every genuine one from 20 s, on a target the
    # filter keeps up with (20 m/s, 100 m turns): each is held against a detection
    # 0.1 s old. (After a long gap anything within 40 m/s times the gap is plausible.)
    track = Track(TrackingSettings(init_window_s=1.0))
    fakes = 0
    for d in _u_turn_detections(3, speed_m_s=20.0, radius_m=100.0):
        track.use(d)
        if d.t_s >= 20.0:
            where = detection_position_ne_m(d)
            assert where is not None
            n, e, _ = where
            track.use(_det(d.t_s + 0.01, n + 600.0, e, (d.observer_north_m,
                                                        d.observer_east_m)))
            fakes += 1
    assert track.refused == {"target_speed": fakes}
    assert track.stats.rejected["target_speed"] == fakes
    assert track.posterior is not None


def test_the_speed_bound_can_be_turned_off() -> None:
    track = Track(TrackingSettings(init_window_s=1.0, max_target_speed_m_s=0.0))
    for d in _u_turn_detections(1, duration_s=10.0):
        track.use(d)
    track.use(_det(10.05, 5000.0, 5000.0))
    assert track.refused == {}


def test_mode_watch_refuses_changes_beyond_the_bound_until_the_window_is_quiet() -> None:
    w = ModeWatch(max_changes=4, window_s=10.0)
    assert w.steady_s(0.0) == math.inf
    assert all(w.changed(t) for t in (0.0, 1.0, 2.0, 3.0))
    assert not w.flapping(3.5)
    assert not w.changed(4.0) and w.flapping(4.0) and w.refused == {"mode_flapping": 1}
    assert w.steady_s(6.0) == 2.0
    assert w.flapping(9.9) and not w.flapping(10.1)  # the change at 0 s has left


def test_refusals_warn_once_per_reason_every_three_windows() -> None:
    h = InputHealth(HealthLimits(), 0.0)
    first = h.close_window(10.0, {"target_speed": 3, "foreign_address": 1})
    assert [w.kind for w in first] == ["inputs_refused"]
    assert first[0].text == "TRK: refused 3 target_speed, 1 foreign_address"
    assert first[0].fields == {"foreign_address": 1, "target_speed": 3}
    assert h.close_window(20.0, {"target_speed": 9, "foreign_address": 1}) == []  # repeat
    w = h.close_window(30.0, {"target_speed": 9, "foreign_address": 1, "replay": 2})
    assert [x.text for x in w] == ["TRK: refused 2 replay"]  # a new reason is not held back
    w = h.close_window(40.0, {"target_speed": 12, "foreign_address": 1, "replay": 2})
    assert [x.text for x in w] == ["TRK: refused 3 target_speed"]
    assert h.counters.refused == {"foreign_address": 1, "replay": 2, "target_speed": 12}
    assert len(h.close_window(50.0, {"x" * 60: 1})[0].text) <= 50


# -- lockstep flights with a spoofer on the vehicle's path -----------------------
class Spoofer:
    """Extra frames packed as the vehicle's autopilot (1/1) or sensor (1/100)."""

    def __init__(self, vehicle: SimVehicle) -> None:
        self.vehicle = vehicle
        self.ap = mavlink.MAVLink(None, 1, 1)
        self.cam = mavlink.MAVLink(None, 1, 100)
        self.sent = 0
        self.plan: list[tuple[float, float, str, Any]] = []  # (from, to, kind, arg)
        real = vehicle.advance

        def advance() -> list[bytes]:
            return real() + self._frames(vehicle.t_s)

        vehicle.advance = advance  # type: ignore[method-assign]

    def heartbeat(self, custom_mode: int) -> bytes:
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        return bytes(mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, base,
            custom_mode, mavlink.MAV_STATE_ACTIVE, 3).pack(self.ap))

    def detection(self, t_s: float, offset_north_m: float) -> bytes:
        v = self.vehicle
        rel_n = v.truth.north_m - v.ac.north_m + offset_north_m
        rel_e = v.truth.east_m - v.ac.east_m
        r = math.hypot(rel_n, rel_e)
        return bytes(mavlink.MAVLink_target_relative_message(
            round((EPOCH_S + t_s - 0.01) * 1e6), 1,  # not the genuine one's stamp
            mavlink.TARGET_OBS_FRAME_LOCAL_OFFSET_NED,
            rel_n, rel_e, v.ac.alt_m, [20.0, 0.01 * r, 5.0], 0.0, [1, 0, 0, 0],
            [0, 0, 0, 0], mavlink.LANDING_TARGET_TYPE_VISION_OTHER).pack(self.cam))

    def _frames(self, t_s: float) -> list[bytes]:
        out: list[bytes] = []
        step = round(t_s / self.vehicle.dt_s)
        for t0, t1, kind, arg in self.plan:
            if not t0 <= t_s < t1:
                continue
            if kind == "flap":  # every physics step (50 Hz), FBWA and GUIDED in turn
                out.append(self.heartbeat(PLANE_FBWA if step % 2 else PLANE_GUIDED))
            elif kind == "heartbeat" and t_s - t0 < self.vehicle.dt_s / 2:
                out.append(self.heartbeat(arg))
            elif kind == "detection" and step % 5 == 0:  # 10 Hz
                out.append(self.detection(t_s, arg))
        self.sent += len(out)
        return out


@contextmanager
def _log_lines() -> Iterator[list[str]]:
    lines: list[str] = []

    class Keep(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            lines.append(f"{record.levelname} {record.getMessage()} "
                         f"{getattr(record, 'fields', {})}")

    log = logging.getLogger("companion.service")
    handler, old = Keep(), log.level
    log.addHandler(handler)
    log.setLevel(logging.INFO)
    try:
        yield lines
    finally:
        log.removeHandler(handler)
        log.setLevel(old)


async def _fly(vehicle: SimVehicle, duration_s: float, tmp: Path | None = None,
               **sections: dict[str, Any]) -> tuple[TrackingService, FlightRecorder | None]:
    world = SimWorld(vehicle)
    recorder = FlightRecorder(tmp / "rec", 0.0, tlog=False) if tmp is not None else None
    store = OverrideStore(tmp / STATE_NAME) if tmp is not None else None
    service = TrackingService(settings_from_dict({"status": {"rate_hz": 0.0}, **sections}),
                              world, recorder=recorder, override_store=store)
    world.attach(service)
    await service.serve(duration_s)
    if recorder is not None:
        recorder.close()
    return service, recorder


def _statustexts(v: SimVehicle, word: str) -> list[tuple[float, str]]:
    return [(r.t_s, r.msg.text) for r in v.received
            if r.msg.get_type() == "STATUSTEXT" and word in r.msg.text]


async def test_false_detections_are_refused_counted_warned_once_and_recorded(
        tmp_path: Path) -> None:
    v = SimVehicle("ardupilot", seed=11)
    spoof = Spoofer(v)
    spoof.plan.append((40.5, 60.5, "detection", 600.0))
    with _log_lines() as lines:
        service, _ = await _fly(v, 75.0, tmp_path)
    refused = service.track.refused["target_speed"]
    assert refused == spoof.sent == 200  # every false one, and no genuine one
    assert service.refusals()["target_speed"] == refused
    att = np.array([r.t_s for r in v.attitude_targets()])
    assert np.max(np.diff(att[(att > 35.0) & (att < 65.0)])) < 0.2  # tracking throughout
    assert [t for t, _ in _statustexts(v, "refused")] == [50.0]  # windows at 50 and 60: one
    warned = [x for x in lines if x.startswith("WARNING inputs_refused")]
    assert len(warned) == 1 and "'target_speed': 96" in warned[0]  # 40.5 to 50 s
    health = [r for r in read_jsonl(tmp_path / "rec") if r["kind"] == "health"]
    assert health[-1]["refused"] == {"target_speed": 200}
    assert sum(1 for x in lines if "detection_refused" in x) == 3  # then the window's line


async def test_mode_flapping_is_refused_logged_once_per_window_and_never_engages(
        tmp_path: Path) -> None:
    v = SimVehicle("ardupilot", seed=12)  # in GUIDED; the real heartbeats stay GUIDED
    spoof = Spoofer(v)
    spoof.plan.append((40.0, 50.0, "flap", None))
    with _log_lines() as lines:
        service, _ = await _fly(v, 80.0, tmp_path, engage={"auto_engage": True})
    mode_lines = [x for x in lines if x.startswith("INFO mode ")]
    flapping = [x for x in lines if x.startswith("WARNING mode_flapping")]
    assert spoof.sent == 500
    assert len(mode_lines) <= 1 + 4  # the first heartbeat's, and four of the storm
    assert len(flapping) == 1
    assert service.modes.refused["mode_flapping"] >= 490
    att = np.array([r.t_s for r in v.attitude_targets()])
    assert not np.any((att > 40.03) & (att < 59.0))  # stopped at the first FBWA
    resumed = att[att > 40.03].min()
    # Back after the window has gone quiet (10 s after the storm) and handback_s of GUIDED.
    assert 59.0 < resumed < 62.0
    assert service.stats.mode_requests == 0  # no engagement on a flapping mode
    assert [t for t, _ in _statustexts(v, "refused")] == [50.0]
    assert not (tmp_path / STATE_NAME).exists()  # handed back: the override file is gone


async def test_one_fake_guided_heartbeat_does_not_hand_control_back(tmp_path: Path) -> None:
    v = SimVehicle("ardupilot", seed=13)
    spoof = Spoofer(v)
    spoof.plan.append((40.0, 41.0, "heartbeat", PLANE_GUIDED))
    world_events = [(30.0, lambda: v.set_mode(PLANE_LOITER))]
    world = SimWorld(v)
    store = OverrideStore(tmp_path / STATE_NAME)
    service = TrackingService(settings_from_dict({}), world, override_store=store)
    world.attach(service)
    for t, a in world_events:
        world.at(t, a)
    await service.serve(60.0)
    last_loiter_hb = min(t for t, m in v.mode_heartbeats if m == PLANE_LOITER)
    assert not [r for r in v.attitude_targets() if r.t_s > last_loiter_hb]
    assert not [t for t, _ in v.repositions if t > 30.0]  # no guided loiter point moved
    assert service.supervisor.state.value == "override"
    assert service.refusals()["handback_unsteady"] == 1
    assert store.load().override and store.load().mode == "LOITER"


async def test_one_fake_fbwa_heartbeat_stops_commands_until_guided_is_steady() -> None:
    v = SimVehicle("ardupilot", seed=14)
    spoof = Spoofer(v)
    spoof.plan.append((40.0, 41.0, "heartbeat", PLANE_FBWA))
    service, _ = await _fly(v, 60.0)
    att = np.array([r.t_s for r in v.attitude_targets()])
    gap = att[att > 40.0]
    next_real_hb = min(t for t, _ in v.mode_heartbeats if t > 40.0)
    assert gap.min() >= next_real_hb + 2.0  # handback_s of the real GUIDED heartbeats
    assert gap.min() < next_real_hb + 2.2
    assert service.stats.mode_requests == 0
