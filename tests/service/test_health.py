"""Input and timing health: late, stale and dropped input and late ticks, windowed warnings."""

from __future__ import annotations

import logging
from pathlib import Path

import pytest
from sim_vehicle import SimVehicle, SimWorld

from companion.service.health import STALL_S, HealthLimits, InputHealth
from companion.service.loop import TrackingService
from companion.service.recorder import FlightRecorder, read_jsonl
from companion.service.settings import Settings, settings_from_dict

LIM = HealthLimits(late_detection_s=0.3, tick_late_s=0.1, warn_fraction=0.2, window_s=10.0)


def _window(h: InputHealth, t0_s: float, ages_s: list[float], refusals: list[str] = (),
            tick_lates_s: list[float] = ()) -> list[str]:
    for a in ages_s:
        h.arrived(a)
    for r in refusals:
        h.refused(r)
    for i, late in enumerate(tick_lates_s):
        h.ticked(t0_s + 0.05 * i, late)
    assert h.window_due(t0_s + 10.0)
    return [w.kind for w in h.close_window(t0_s + 10.0)]


def test_a_healthy_window_warns_of_nothing_and_counts_everything() -> None:
    h = InputHealth(LIM, 0.0)
    assert not h.window_due(9.99)
    kinds = _window(h, 0.0, [0.05] * 90 + [0.5] * 10, ["stale"] * 5 + ["out_of_order"] * 5,
                    [0.01] * 190 + [0.2] * 10)
    assert kinds == []  # 15 of 110 late or stale, 5 dropped, 10 of 200 ticks late: all < 20 %
    c = h.counters
    assert (c.detections, c.late, c.stale, c.dropped) == (100, 10, 5, 5)
    assert (c.ticks, c.ticks_late, c.max_tick_late_s) == (200, 10, 0.2)
    assert c.max_detection_age_s == 0.5 and c.warnings == 0


def test_late_stale_dropped_and_late_ticks_each_warn_with_a_statustext_sized_text() -> None:
    h = InputHealth(LIM, 0.0)
    kinds = _window(h, 0.0, [0.4] * 30 + [0.05] * 50, ["stale"] * 20 + ["non_finite"] * 30,
                    [0.15] * 50 + [0.0] * 150)
    assert kinds == ["detections_late", "detections_dropped", "ticks_late"]
    h2 = InputHealth(LIM, 0.0)
    for a in [0.4] * 30 + [0.05] * 50:
        h2.arrived(a)
    for r in ["stale"] * 20 + ["non_finite"] * 30:
        h2.refused(r)
    for w in h2.close_window(10.0):
        assert len(w.text.encode()) <= 50, w.text
    assert h2.counters.warnings == 2


def test_one_stalled_tick_warns_on_its_own() -> None:
    h = InputHealth(LIM, 0.0)
    assert _window(h, 0.0, [], [], [0.0] * 199 + [STALL_S + 0.1]) == ["ticks_late"]


def test_the_same_warning_repeats_only_every_third_window_while_counting_goes_on() -> None:
    h = InputHealth(LIM, 0.0)
    seen = [bool(_window(h, 10.0 * k, [1.0] * 10)) for k in range(7)]
    assert seen == [True, False, False, True, False, False, True]
    assert h.counters.late == 70 and h.counters.warnings == 3


def test_the_longest_gap_between_ticks_counts_event_ticks_too() -> None:
    h = InputHealth(LIM, 0.0)
    h.ticked(0.0, 0.0)
    h.ticked(0.01, None)  # an event tick: not periodic, so never late
    h.ticked(0.9, 0.85)
    c = h.counters
    assert c.ticks == 2 and c.ticks_late == 1
    assert abs(c.max_tick_gap_s - 0.89) < 1e-12 and c.max_tick_late_s == 0.85


# -- the service in closed loop (lockstep, tests/service/sim_vehicle) -----------------

def _service_settings(tmp: Path) -> Settings:
    return settings_from_dict({"status": {"rate_hz": 1.0}, "record": {"directory": str(tmp)}})


def _statustexts(vehicle: SimVehicle) -> list[tuple[float, str]]:
    """The health warnings among the STATUSTEXTs (the others are state changes)."""
    return [(r.t_s, r.msg.text) for r in vehicle.received if r.msg.get_type() == "STATUSTEXT"
            and ("late" in r.msg.text or "dropped" in r.msg.text)]


async def test_detections_arriving_half_a_second_late_warn_the_pilot_and_are_recorded(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    # From 60 s the sensor pipeline falls 0.5 s behind. Its clock is not ours, so the
    # delay shows against the least-delayed detection of the mapper's window, until
    # the window holds only late ones and the delay reads as clock offset again.
    vehicle = SimVehicle(detection_delay_s=lambda t_s: 0.5 if t_s >= 60.0 else 0.0)
    world = SimWorld(vehicle)
    with FlightRecorder(tmp_path, 0.0) as rec, caplog.at_level(logging.WARNING):
        service = TrackingService(_service_settings(tmp_path), world, recorder=rec)
        world.attach(service)
        await service.serve(100.0)
    texts = _statustexts(vehicle)
    assert [t for t, _ in texts] == [70.0], texts  # the 60-70 s window, once
    assert texts[0][1].startswith("TRK: ") and "detections late" in texts[0][1]
    h = service.stats.health
    assert 30 <= h.late <= 70 and h.dropped == 0 and h.warnings == 1
    assert 0.45 <= h.max_detection_age_s <= 0.55
    (warned,) = [r for r in caplog.records if r.getMessage() == "detections_late"]
    assert warned.levelno == logging.WARNING and warned.fields["of"] > 50  # type: ignore[attr-defined]
    health = [r for r in read_jsonl(tmp_path) if r["kind"] == "health"]
    assert [round(r["t_s"]) for r in health] == [*range(10, 101, 10), 100]
    assert health[-1]["late"] == h.late and health[-1]["detections"] == h.detections
    assert service.supervisor.state.value == "tracking"  # the track was kept throughout


async def test_a_stalled_loop_is_counted_and_warned_with_the_gap_it_left(
        tmp_path: Path) -> None:
    vehicle = SimVehicle()
    world = SimWorld(vehicle)

    def stall() -> None:  # the process descheduled for 0.8 s: the vehicle flies on
        frames: list[bytes] = []
        for _ in range(40):
            frames += vehicle.advance()
        world.t_s = vehicle.t_s
        assert world.link is not None
        service.on_batch_start()  # then everything buffered is read at once
        for f in frames:
            world.link.feed(f, ("127.0.0.1", 14550), datagram=True)
        service.on_batch_end()

    world.at(45.0, stall)
    service = TrackingService(_service_settings(tmp_path), world)
    world.attach(service)
    await service.serve(60.0)
    h = service.stats.health
    assert h.ticks_late >= 1 and 0.75 <= h.max_tick_late_s <= 0.85
    assert 0.75 <= h.max_tick_gap_s <= 0.85
    texts = _statustexts(vehicle)
    assert len(texts) == 1 and texts[0][0] == 50.0 and "loop late" in texts[0][1], texts
