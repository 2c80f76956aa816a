"""What the ground station sees: a STATUSTEXT on each supervisor transition."""

from __future__ import annotations

from sim_vehicle import PLANE_LOITER, SimVehicle, SimWorld

from companion.service.loop import TrackingService
from companion.service.operator import REPEAT_S, OperatorFeedback, transition_text
from companion.service.settings import settings_from_dict
from companion.service.supervisor import State
from tracking_dialect import mavlink


def test_every_state_has_a_text_that_fits_statustext() -> None:
    for state in State:
        for personality in ("ardupilot", "px4"):
            for first in (False, True):
                severity, text = transition_text(state, "AUTO.LOITER", personality, 5000.0,
                                                 first)
                assert text.startswith("TRK: ") and len(text.encode()) <= 50, text
                assert mavlink.MAV_SEVERITY_WARNING <= severity <= mavlink.MAV_SEVERITY_INFO


def test_a_flapping_state_is_said_once_per_repeat_interval() -> None:
    sent: list[object] = []
    op = OperatorFeedback("ardupilot", 200.0, lambda m: sent.append(m) or True)
    for k, state in enumerate([State.TRACKING, State.COASTING] * 4):
        op.transition(0.5 * k, state, "GUIDED")
    assert [m.text for m in sent] == ["TRK: tracking, orbit R 200 m",  # type: ignore[attr-defined]
                                      "TRK: no detections, orbiting the prediction"]
    op.transition(REPEAT_S + 1.0, State.TRACKING, "GUIDED")
    assert len(sent) == 3 and op.suppressed == 6


async def test_the_pilot_sees_waiting_tracking_and_the_takeover_in_order() -> None:
    vehicle = SimVehicle()
    world = SimWorld(vehicle)
    world.at(40.0, lambda: vehicle.set_mode(PLANE_LOITER))
    service = TrackingService(settings_from_dict({}), world)
    world.attach(service)
    await service.serve(50.0)
    texts = [(r.msg.severity, r.msg.text) for r in vehicle.received
             if r.msg.get_type() == "STATUSTEXT"]
    assert [t for _, t in texts] == ["TRK: waiting for the autopilot's heartbeat",
                                     "TRK: waiting for the target",
                                     "TRK: tracking, orbit R 200 m",
                                     "TRK: pilot took over (LOITER), stopped"], texts
    assert texts[-1][0] == mavlink.MAV_SEVERITY_NOTICE
