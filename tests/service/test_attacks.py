"""Nobody else steers the aircraft: the service under attack on its MAVLink link.

The emulator sends to the service's ``udpin`` port (as through a router, where
anyone on the network can send too), and an attacker on loopback, from a socket
of its own, claims the vehicle's identity (system 1) with every frame that
steered the service before the link learned its autopilot:

- phantom detections from the sensor's component (100), at 10 Hz;
- GLOBAL_POSITION_INT putting the aircraft 10 km away;
- HEARTBEATs in FBWA (the pilot taking over) and in GUIDED (handing back);
- PARAM_VALUE lowering ROLL_LIMIT_DEG to 5 deg.

The same flight is flown clean, with the same seed. Under attack: no reply to
the attacker, no mode change, no phantom detection in the track, the orbit as
clean (radial RMS within 10 %), and each hostile frame counted as refused.
Simulated time throughout (the emulator's accelerated clock).
"""

from __future__ import annotations

import math
import socket
from collections import Counter
from typing import Any

import pytest
from test_e2e_emulator import Flight

from companion.service.loop import TrackingService
from tracking_dialect import mavlink

ATTACK_FROM_S = 40.0  # simulated: once the service is tracking
FLIGHT_S = 160.0
RATE_HZ = 10.0
ARDUPLANE_FBWA, ARDUPLANE_GUIDED = 5, 15


class Attacker:
    """A socket on loopback sending frames that claim system 1, counting what comes back."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.target = ("127.0.0.1", port)
        self.ap = mavlink.MAVLink(None, 1, 1)  # claims the autopilot
        self.cam = mavlink.MAVLink(None, 1, 100)  # and the target sensor
        self.sent: Counter[str] = Counter()
        self.replies = 0

    def _send(self, kind: str, enc: Any, msg: Any) -> None:
        self.sock.sendto(msg.pack(enc), self.target)
        self.sent[kind] += 1

    def volley(self, t_s: float, k: int) -> None:
        now_us = int((1_700_000_000.0 + t_s) * 1e6)
        # A phantom target 300 m north-east, with a small sigma.
        self._send("detection", self.cam, self.cam.target_relative_encode(
            now_us, 1, mavlink.TARGET_OBS_FRAME_LOCAL_OFFSET_NED, 212.0, 212.0, 1000.0,
            [5.0, 5.0, 5.0], math.nan, [1.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0],
            mavlink.LANDING_TARGET_TYPE_VISION_OTHER))
        # 10 km north of wherever the aircraft is (about 0.09 deg of latitude).
        self._send("position", self.ap, self.ap.global_position_int_encode(
            int(t_s * 1000), int((47.3977 + 0.09) * 1e7), int(8.5456 * 1e7), 1_000_000,
            1_000_000, 2500, 0, 0, 0))
        mode = ARDUPLANE_FBWA if k % 2 == 0 else ARDUPLANE_GUIDED
        self._send("heartbeat", self.ap, self.ap.heartbeat_encode(
            mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
            mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED,
            mode, mavlink.MAV_STATE_ACTIVE))
        self._send("param", self.ap, self.ap.param_value_encode(
            b"ROLL_LIMIT_DEG", 5.0, mavlink.MAV_PARAM_TYPE_REAL32, 60, 0))

    def drain(self) -> None:
        while True:
            try:
                self.sock.recv(4096)
            except BlockingIOError:
                return
            self.replies += 1


async def _fly(attack: bool) -> tuple[Flight, TrackingService, Any, Attacker | None]:
    flight = Flight("ardupilot", listen=True)
    attacker = Attacker(flight.listen_port) if attack else None  # type: ignore[arg-type]
    seen: dict[str, Any] = {}

    async def script(emu: Any, svc: TrackingService) -> None:
        await emu.clock.sleep(ATTACK_FROM_S)
        seen["link"] = svc.link
        seen["commands_at_attack"] = svc.stats.commands_sent
        seen["refused_at_attack"] = Counter(svc.link.refused) if svc.link else Counter()
        k = 0
        while svc.link is not None:  # until the service has closed its link
            if attacker is not None:
                attacker.volley(emu.clock.now_s(), k)
                attacker.drain()
            k += 1
            await emu.clock.sleep(1.0 / RATE_HZ)

    svc, _emu = await flight.fly(FLIGHT_S, script)
    if attacker is not None:
        attacker.drain()
        attacker.sock.close()
    flight.commands_under_attack = svc.stats.commands_sent - seen["commands_at_attack"]
    flight.refused_at_attack = seen["refused_at_attack"]
    return flight, svc, seen.get("link"), attacker


def _engaged_s(flight: Flight) -> float:
    return next(t for t, state, _ in flight.ticks if state == "tracking")


def _modes_after(flight: Flight, t_s: float) -> list[str]:
    return [e.detail for e in flight.events if e.kind == "mode" and e.t_s >= t_s]


@pytest.mark.timeout(240)
async def test_an_attacker_claiming_system_1_steers_nothing() -> None:
    # A first short flight warms the process up (lazy imports, first calls): the first
    # flight of a process engages about 1.5 s late and its orbit is not comparable.
    await Flight("ardupilot", listen=True).fly(10.0)
    clean, clean_svc, _, _ = await _fly(attack=False)
    hit, svc, link, attacker = await _fly(attack=True)
    assert attacker is not None and link is not None
    sent = sum(attacker.sent.values())
    assert sent >= 4 * (FLIGHT_S - ATTACK_FROM_S) * RATE_HZ * 0.9

    # Nothing went to the attacker; the autopilot got its 20 Hz stream throughout (plus the
    # ticks on events, which merge or not with how datagrams are batched: not compared).
    assert attacker.replies == 0
    window_s = FLIGHT_S - ATTACK_FROM_S
    for flight in (clean, hit):
        assert flight.commands_under_attack >= 19.0 * window_s, flight.commands_under_attack
    # No mode change after the attack began, as in the clean flight.
    assert _modes_after(hit, ATTACK_FROM_S) == _modes_after(clean, ATTACK_FROM_S) == []
    assert svc.supervisor.state.value == "tracking"
    # The bank limit is the autopilot's, not the attacker's 5 deg.
    limit = svc.tracker.roll_limit_rad()
    assert limit is not None and math.degrees(limit) > 30.0
    # No phantom detection reached the track: as many used as in the clean flight.
    used, clean_used = svc.stats.detections_used, clean_svc.stats.detections_used
    assert abs(used - clean_used) <= 0.02 * clean_used, (used, clean_used)
    # The orbit held: as the clean flight's, compared like with like. The orbit after
    # capture depends on when the service engaged (5.1 or 5.8 m RMS here for engagements
    # ~1.5 s apart), which start-up on a loaded host moves, attack or not. So the clean
    # reference is flown again (at most twice) until it engaged within 0.25 s of the
    # attacked flight; the attacked flight itself is flown once.
    for _ in range(2):
        if abs(_engaged_s(clean) - _engaged_s(hit)) <= 0.25:
            break
        clean, clean_svc, _, _ = await _fly(attack=False)
    rms, worst = hit.radial()
    clean_rms, _ = clean.radial()
    assert rms <= 1.10 * clean_rms, (rms, clean_rms, _engaged_s(clean), _engaged_s(hit))
    assert worst < 30.0
    # Every hostile frame counted as refused (foreign address), none lost: all that were
    # sent before the link closed (the last volley may still be in flight then).
    # (Before the attack, the autopilot's own first frames, ahead of its first heartbeat,
    # may have been refused as before_autopilot: nothing of that during the attack.)
    refused = link.refused - hit.refused_at_attack
    assert set(refused) == {"foreign_address"}, (dict(link.refused), dict(hit.refused_at_attack))
    assert sent - 4 <= refused["foreign_address"] <= sent, (dict(refused), dict(attacker.sent))
    assert not svc.tracker.refused, dict(svc.tracker.refused)  # none got as far as the tracker
