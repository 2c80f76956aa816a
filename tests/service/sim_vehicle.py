"""A sans-io simulated vehicle behind the real codec, and a lockstep clock that flies it.

``SimWorld`` is the service's injected :class:`~companion.service.clock.Clock`:
``await sleep(dt)`` advances the world (sim_bridge's fixed-wing model, the
paper-5.3 target, the seeded range-bearing sensor) on a fixed 20 ms grid and
delivers the vehicle's MAVLink frames to the service through a real
:class:`MavlinkLink` parser; what the service sends is packed by a real codec
and decoded here. Autopilot behaviour follows docs/mavlink.md in the parts the
service relies on: SET_ATTITUDE_TARGET honoured only in GUIDED (Plane custom
mode 15) / OFFBOARD (PX4 main mode 6), Plane's 3 s guided timeout back to the
guided loiter, PX4's OFFBOARD only while setpoints stream, mode requests and
DO_REPOSITION acknowledged, the roll-limit parameter answered.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from companion.adapters.mavlink.commands import roll_from_quaternion
from companion.adapters.mavlink.connection import MavlinkLink
from companion.core.geometry import GeodeticOrigin
from sim_bridge.dynamics.fixed_wing import AircraftState, AirframeParams, Controls, step
from sim_bridge.world.sensor import RangeBearingSensor
from sim_bridge.world.target import TargetScript, WeavingTarget
from tracking_dialect import mavlink

ORIGIN = GeodeticOrigin(math.radians(-35.363261), math.radians(149.165230), 584.0)
EPOCH_S = 1.7e9
PLANE_GUIDED, PLANE_LOITER = 15, 12
PX4_OFFBOARD, PX4_HOLD = 6 << 16, (4 << 16) | (3 << 24)


@dataclass
class Received:
    t_s: float
    msg: Any
    mode: int


@dataclass
class SimVehicle:
    personality: str = "ardupilot"
    target: TargetScript = field(default_factory=WeavingTarget)
    seed: int = 1
    start_guided: bool = True
    roll_limit_deg: float = 45.0
    dt_s: float = 0.02
    heartbeats: bool = True
    detections: bool = True
    t_s: float = 0.0
    telemetry_every: int = 5  # physics steps between GLOBAL_POSITION_INT/ATTITUDE (10 Hz)
    nan_roll: bool = False  # a broken AHRS: ATTITUDE.roll = NaN
    # A busy sensor pipeline: each detection sent this long after it was taken (s).
    detection_delay_s: Callable[[float], float] = lambda _t_s: 0.0

    def __post_init__(self) -> None:
        ap = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA if self.personality == "ardupilot" \
            else mavlink.MAV_AUTOPILOT_PX4
        self.autopilot = ap
        self.guided = PLANE_GUIDED if self.personality == "ardupilot" else PX4_OFFBOARD
        self.hold = PLANE_LOITER if self.personality == "ardupilot" else PX4_HOLD
        self.custom_mode = self.guided if self.start_guided else self.hold
        self.ac = AircraftState(0.0, 0.0, 0.0, 100.0, 0.0, 25.0)
        self.truth = self.target.initial()
        self.sensor = RangeBearingSensor(seed=self.seed)
        self.params = AirframeParams()
        self.tx_ap = mavlink.MAVLink(None, 1, 1)
        self.tx_cam = mavlink.MAVLink(None, 1, 100)
        self.rx = mavlink.MAVLink(None, 1, 1)
        self.rx.robust_parsing = True
        self.bank_cmd = 0.0
        self.last_setpoint_t_s = -math.inf
        self.received: list[Received] = []
        self.mode_heartbeats: list[tuple[float, int]] = []  # (t, custom_mode) sent
        self.log: list[tuple[float, float, float, float, float]] = []  # t, own n/e, truth n/e
        self.repositions: list[tuple[float, Any]] = []
        self._n = 0
        self._delayed: list[tuple[float, bytes]] = []  # (send at t_s, frame)

    # -- what the service sends ------------------------------------------
    def receive(self, frame: bytes) -> None:
        for msg in self.rx.parse_buffer(frame) or ():
            self.received.append(Received(self.t_s, msg, self.custom_mode))
            self._handle(msg)

    def _handle(self, msg: Any) -> None:
        mtype = msg.get_type()
        if mtype == "SET_ATTITUDE_TARGET":
            if self.personality == "px4":
                self.last_setpoint_t_s = self.t_s  # PX4 counts the stream in any mode
            if self.custom_mode == self.guided:
                self.bank_cmd = roll_from_quaternion(list(msg.q))
                self.last_setpoint_t_s = self.t_s
        elif mtype == "COMMAND_LONG" and msg.command == mavlink.MAV_CMD_DO_SET_MODE:
            want = int(msg.param2) if self.personality == "ardupilot" else int(msg.param2) << 16
            ok = want == self.guided and (self.personality == "ardupilot"
                                          or self.t_s - self.last_setpoint_t_s < 0.5)
            if ok:
                self.custom_mode = want
        elif mtype == "COMMAND_INT" and msg.command == mavlink.MAV_CMD_DO_REPOSITION:
            self.repositions.append((self.t_s, msg))

    def set_mode(self, custom_mode: int) -> None:
        """A pilot's mode change (takes effect at once; the next heartbeat shows it)."""
        self.custom_mode = custom_mode
        self._n = (self._n // 50) * 50 + 49  # heartbeat on the very next step

    # -- the world ---------------------------------------------------------
    def advance(self) -> list[bytes]:
        """One physics step; returns the frames the vehicle sends at its end."""
        limit = math.radians(self.roll_limit_deg)
        external = (self.custom_mode == self.guided
                    and self.t_s - self.last_setpoint_t_s < (3.0 if self.personality ==
                                                             "ardupilot" else 1.0))
        bank = max(-limit, min(limit, self.bank_cmd)) if external else math.radians(20.0)
        self.ac = step(self.ac, Controls(bank, 25.0, 100.0), (0.0, 0.0), self.dt_s, self.params)
        self.truth = self.target.advance(self.truth, self.dt_s)
        self.t_s = round(self.t_s + self.dt_s, 9)
        self._n += 1
        self.log.append((self.t_s, self.ac.north_m, self.ac.east_m, self.truth.north_m,
                         self.truth.east_m))
        out: list[bytes] = []
        n = self._n
        if n % 50 == 0 and self.heartbeats:
            base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED
            out.append(mavlink.MAVLink_heartbeat_message(
                mavlink.MAV_TYPE_FIXED_WING, self.autopilot, base, self.custom_mode,
                mavlink.MAV_STATE_ACTIVE, 3).pack(self.tx_ap))
            self.mode_heartbeats.append((self.t_s, self.custom_mode))
        if n % self.telemetry_every == 0:
            lat, lon, alt = ORIGIN.to_geodetic(self.ac.north_m, self.ac.east_m, -self.ac.alt_m)
            tb = int(self.t_s * 1000)
            out.append(mavlink.MAVLink_global_position_int_message(
                tb, round(math.degrees(lat) * 1e7), round(math.degrees(lon) * 1e7),
                round(alt * 1000), round(self.ac.alt_m * 1000),
                round(self.ac.vel_north_m_s * 100), round(self.ac.vel_east_m_s * 100), 0,
                round(math.degrees(self.ac.course_rad) % 360 * 100)).pack(self.tx_ap))
            roll = math.nan if self.nan_roll else self.ac.bank_rad
            out.append(mavlink.MAVLink_attitude_message(
                tb, roll, 0.0, self.ac.heading_rad, 0, 0, 0).pack(self.tx_ap))
        if n % 25 == 0:
            out.append(mavlink.MAVLink_vfr_hud_message(
                self.ac.airspeed_m_s, self.ac.groundspeed_m_s,
                round(math.degrees(self.ac.heading_rad)) % 360, 50, self.ac.alt_m,
                0.0).pack(self.tx_ap))
        if n % 100 == 0:
            out.append(mavlink.MAVLink_home_position_message(
                round(math.degrees(ORIGIN.lat_rad) * 1e7),
                round(math.degrees(ORIGIN.lon_rad) * 1e7), round(ORIGIN.alt_m * 1000),
                0, 0, 0, [1, 0, 0, 0], 0, 0, 0).pack(self.tx_ap))
            name = "ROLL_LIMIT_DEG" if self.personality == "ardupilot" else "FW_R_LIM"
            out.append(mavlink.MAVLink_param_value_message(
                name.encode(), self.roll_limit_deg, mavlink.MAV_PARAM_TYPE_REAL32, 1,
                0).pack(self.tx_ap))
        det = self.sensor.measure(self.t_s, self.ac.north_m, self.ac.east_m, self.truth)
        if det is not None and self.detections:
            r = det.range_m
            frame = mavlink.MAVLink_target_relative_message(
                round((EPOCH_S + det.t_s) * 1e6), 1, mavlink.TARGET_OBS_FRAME_LOCAL_OFFSET_NED,
                det.rel_north_m, det.rel_east_m, self.ac.alt_m,
                [det.sigma_range_m, det.sigma_bearing_rad * r, 5.0], 0.0, [1, 0, 0, 0],
                [0, 0, 0, 0], mavlink.LANDING_TARGET_TYPE_VISION_OTHER).pack(self.tx_cam)
            self._delayed.append((det.t_s + self.detection_delay_s(det.t_s), frame))
        due = [f for t, f in self._delayed if t <= self.t_s + 1e-9]
        self._delayed = [(t, f) for t, f in self._delayed if t > self.t_s + 1e-9]
        return out + due

    # -- counts ------------------------------------------------------------
    def attitude_targets(self) -> list[Received]:
        return [r for r in self.received if r.msg.get_type() == "SET_ATTITUDE_TARGET"]

    def radial_errors(self, radius_m: float, after_s: float) -> list[float]:
        return [math.hypot(n - tn, e - te) - radius_m for t, n, e, tn, te in self.log
                if t >= after_s]


class SimWorld:
    """The lockstep clock: sleeping advances the vehicle and delivers its frames."""

    def __init__(self, vehicle: SimVehicle) -> None:
        self.vehicle = vehicle
        self.t_s = 0.0
        self.link: MavlinkLink | None = None  # the service's parser (set by attach)
        self.service: Any = None
        self.tx = mavlink.MAVLink(None, 1, 191)
        self.events: list[tuple[float, Any]] = []  # (t, callable) one-off test actions

    def attach(self, service: Any) -> None:
        self.service = service
        self.link = MavlinkLink("udpin://127.0.0.1:0", 1, 191, service.on_message,
                                service.on_raw, on_batch_start=service.on_batch_start,
                                on_batch_end=service.on_batch_end)

        def send(msg: Any) -> bool:
            frame = bytes(msg.pack(self.tx))
            service.on_raw(frame)
            self.vehicle.receive(frame)
            return True

        service._send_fn = send

    def at(self, t_s: float, action: Any) -> None:
        self.events.append((t_s, action))
        self.events.sort(key=lambda e: e[0])

    def now_s(self) -> float:
        return self.t_s

    async def sleep(self, dt_s: float) -> None:
        end = self.t_s + max(dt_s, 0.0)
        v = self.vehicle
        while v.t_s + v.dt_s <= end + 1e-9:
            while self.events and self.events[0][0] <= v.t_s + 1e-9:
                self.events.pop(0)[1]()
            frames = v.advance()
            self.t_s = v.t_s
            assert self.link is not None and self.service is not None
            self.service.on_batch_start()  # as the link does around each read
            for frame in frames:
                self.link.feed(frame, ("127.0.0.1", 14550), datagram=True)
            self.service.on_batch_end()
        self.t_s = max(self.t_s, end)
        await asyncio.sleep(0)
