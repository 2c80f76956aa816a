"""The MAVLink mission protocol of both personalities: mission, fence and rally lists (sans-io).

Messages and the simulated time ``t_s`` in, replies out (pymavlink messages,
encoded with the vehicle's autopilot encoder); :meth:`MissionProtocol.tick`
runs the resends and timeouts. What differs between ArduPlane and PX4 is in
a :class:`MissionRules` (see ``ARDUPILOT_MISSION_RULES`` and
``PX4_MISSION_RULES``, and docs/mavlink.md, "The emulator (sim_bridge)"):

- upload: ``MISSION_COUNT`` -> one request per item -> ``MISSION_ITEM_INT``
  (or the legacy ``MISSION_ITEM``) -> ``MISSION_ACK``. ArduPlane requests with
  the legacy ``MISSION_REQUEST`` (as the firmware does; clients answer with
  ``MISSION_ITEM_INT``), re-requests after 1 s, gives up after 8 s with
  ``MAV_MISSION_OPERATION_CANCELLED``, writes each item as it comes (a broken
  upload leaves a mix of old and new items) and acks an out-of-order item with
  ``MAV_MISSION_INVALID_SEQUENCE``. PX4 requests with ``MISSION_REQUEST_INT``
  (``MISSION_REQUEST`` once the client sends legacy items), re-requests every
  0.25 s, gives up after 5 s with a STATUSTEXT and no ack, ignores an
  out-of-order item and switches to the new list only when it is complete;
- download: ``MISSION_REQUEST_LIST`` -> ``MISSION_COUNT`` -> a request per
  item -> the item (``MISSION_ITEM_INT``, or ``MISSION_ITEM`` for the legacy
  request) -> the client's ``MISSION_ACK``. ArduPlane's item 0 is home
  (always readable, even with no mission); PX4 has no home item and resends
  the count or the last item every 0.25 s until the client asks on;
- ``MISSION_CLEAR_ALL``, ``MISSION_COUNT 0``: the list is emptied, acked
  ACCEPTED (ArduPlane: ERROR while the mission runs in AUTO or an upload is
  in progress);
- fence and rally lists are stored on both (empty at start): fence items must
  be ``MAV_CMD_NAV_FENCE_*`` (polygons of at least 3 vertices), rally items
  ``MAV_CMD_NAV_RALLY_POINT``; other commands are acked ``MAV_MISSION_UNSUPPORTED``.

Item 0 of an ArduPlane upload is the home slot: it is stored but never flown,
and reading it back gives the vehicle's home, as ArduPilot does.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

from tracking_dialect import mavlink

M = mavlink
MISSION = M.MAV_MISSION_TYPE_MISSION
FENCE = M.MAV_MISSION_TYPE_FENCE
RALLY = M.MAV_MISSION_TYPE_RALLY
MISSION_TYPES = (MISSION, FENCE, RALLY)

GLOBAL_FRAMES = frozenset({
    M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_INT,
    M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_FRAME_GLOBAL_TERRAIN_ALT,
    M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT})
ABSOLUTE_FRAMES = frozenset({M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT})
FENCE_COMMANDS = frozenset({
    M.MAV_CMD_NAV_FENCE_RETURN_POINT, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION, M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
    M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION})
POLYGON_COMMANDS = frozenset({M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                              M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION})
RALLY_COMMANDS = frozenset({M.MAV_CMD_NAV_RALLY_POINT})
_NAN_PARAM4_OK = frozenset({M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LAND, M.MAV_CMD_NAV_TAKEOFF})
_INVALID_PARAM = (M.MAV_MISSION_INVALID_PARAM1, M.MAV_MISSION_INVALID_PARAM2,
                  M.MAV_MISSION_INVALID_PARAM3, M.MAV_MISSION_INVALID_PARAM4)


@dataclass(frozen=True, slots=True)
class MissionItem:
    """One stored item, as MISSION_ITEM_INT carries it (``x``/``y`` degE7 in global frames)."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int = MISSION

    @classmethod
    def from_message(cls, msg: Any) -> MissionItem:
        """From MISSION_ITEM_INT, or the legacy MISSION_ITEM (float lat/lon in degrees)."""
        legacy = msg.get_type() == "MISSION_ITEM"
        frame = int(msg.frame)
        if legacy and frame in GLOBAL_FRAMES:
            x, y = _deg_e7(float(msg.x)), _deg_e7(float(msg.y))
        elif legacy:
            x, y = _deg_e7(float(msg.x) * 1e-7), _deg_e7(float(msg.y) * 1e-7)
        else:
            x, y = int(msg.x), int(msg.y)
        return cls(int(msg.seq), frame, int(msg.command), int(msg.current),
                   int(msg.autocontinue), float(msg.param1), float(msg.param2),
                   float(msg.param3), float(msg.param4), x, y, float(msg.z),
                   int(getattr(msg, "mission_type", MISSION)))

    @property
    def is_global(self) -> bool:
        return self.frame in GLOBAL_FRAMES

    @property
    def lat_deg(self) -> float:
        return self.x * 1e-7

    @property
    def lon_deg(self) -> float:
        return self.y * 1e-7

    def encode(self, enc: Any, target_system: int, target_component: int, current: int,
               legacy: bool) -> Any:
        """MISSION_ITEM_INT (or MISSION_ITEM, degrees as floats) for a download."""
        if legacy:
            scale = 1e-7 if self.is_global else 1.0
            return enc.mission_item_encode(
                target_system, target_component, self.seq, self.frame, self.command, current,
                self.autocontinue, self.param1, self.param2, self.param3, self.param4,
                self.x * scale, self.y * scale, self.z, self.mission_type)
        return enc.mission_item_int_encode(
            target_system, target_component, self.seq, self.frame, self.command, current,
            self.autocontinue, self.param1, self.param2, self.param3, self.param4,
            self.x, self.y, self.z, self.mission_type)


def _deg_e7(value_deg: float) -> int:
    if not math.isfinite(value_deg):
        return 0
    return max(-(2**31), min(2**31 - 1, round(value_deg * 1e7)))


@dataclass(frozen=True, slots=True)
class MissionRules:
    """One firmware's mission protocol (see the module doc)."""

    home_at_seq0: bool  # ArduPlane: item 0 is home
    write_through: bool  # items stored as they arrive (ArduPlane) or the list swapped at the end
    requests_int: bool  # first request MISSION_REQUEST_INT (PX4) or MISSION_REQUEST (ArduPlane)
    resend_s: float  # re-request an item the client has not sent
    timeout_s: float  # give the transfer up
    timeout_ack: int | None  # MISSION_ACK sent on giving up (None: a STATUSTEXT only)
    timeout_text: str
    out_of_order_ack: int | None  # an item other than the one asked for (None: ignored)
    busy_result: int  # a second client's MISSION_COUNT mid-upload
    idle_item_result: int  # an item while no upload runs
    legacy_item_text: str | None  # STATUSTEXT on a legacy MISSION_ITEM (once per upload)
    legacy_request_text: str | None  # STATUSTEXT on a legacy MISSION_REQUEST (once)
    clears_all_types: bool  # MISSION_CLEAR_ALL of MAV_MISSION_TYPE_ALL clears the three lists
    checks_items: bool  # NaN parameters and lat/lon ranges refused (MAV_MISSION_INVALID_*)
    resends_downloads: bool  # a download resends the count / last item until asked on
    capacity: Mapping[int, int]  # most items per mission type
    commands: frozenset[int]  # the MAV_CMDs a mission may hold


_COMMON_COMMANDS = frozenset({
    M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_UNLIM, M.MAV_CMD_NAV_LOITER_TIME,
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH, M.MAV_CMD_NAV_LAND, M.MAV_CMD_NAV_TAKEOFF,
    M.MAV_CMD_NAV_LOITER_TO_ALT, M.MAV_CMD_NAV_DELAY, M.MAV_CMD_NAV_VTOL_TAKEOFF,
    M.MAV_CMD_NAV_VTOL_LAND, M.MAV_CMD_DO_JUMP, M.MAV_CMD_DO_CHANGE_SPEED,
    M.MAV_CMD_DO_SET_HOME, M.MAV_CMD_DO_LAND_START, M.MAV_CMD_DO_SET_ROI,
    M.MAV_CMD_DO_SET_ROI_LOCATION, M.MAV_CMD_DO_SET_ROI_NONE, M.MAV_CMD_DO_DIGICAM_CONTROL,
    M.MAV_CMD_DO_MOUNT_CONTROL, M.MAV_CMD_DO_SET_CAM_TRIGG_DIST,
    M.MAV_CMD_DO_VTOL_TRANSITION, M.MAV_CMD_CONDITION_DELAY, M.MAV_CMD_CONDITION_DISTANCE,
    M.MAV_CMD_IMAGE_START_CAPTURE, M.MAV_CMD_IMAGE_STOP_CAPTURE,
    M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, M.MAV_CMD_DO_SET_SERVO, M.MAV_CMD_DO_SET_RELAY,
})

ARDUPILOT_MISSION_RULES = MissionRules(
    home_at_seq0=True, write_through=True, requests_int=False, resend_s=1.0, timeout_s=8.0,
    timeout_ack=M.MAV_MISSION_OPERATION_CANCELLED, timeout_text="Mission upload timeout",
    out_of_order_ack=M.MAV_MISSION_INVALID_SEQUENCE, busy_result=M.MAV_MISSION_DENIED,
    idle_item_result=M.MAV_MISSION_ERROR,
    legacy_item_text="got MISSION_ITEM; GCS should send MISSION_ITEM_INT",
    legacy_request_text="got MISSION_REQUEST; use MISSION_REQUEST_INT!",
    clears_all_types=False, checks_items=True, resends_downloads=False,
    capacity={MISSION: 724, FENCE: 84, RALLY: 10},
    commands=_COMMON_COMMANDS | {M.MAV_CMD_NAV_LOITER_TURNS, M.MAV_CMD_CONDITION_YAW,
                                 M.MAV_CMD_DO_AUTOTUNE_ENABLE})
PX4_MISSION_RULES = MissionRules(
    home_at_seq0=False, write_through=False, requests_int=True, resend_s=0.25, timeout_s=5.0,
    timeout_ack=None, timeout_text="Operation timeout", out_of_order_ack=None,
    busy_result=M.MAV_MISSION_ERROR, idle_item_result=M.MAV_MISSION_ERROR,
    legacy_item_text=None, legacy_request_text=None, clears_all_types=True,
    checks_items=False, resends_downloads=True,
    capacity={MISSION: 2000, FENCE: 64, RALLY: 8}, commands=_COMMON_COMMANDS)


@dataclass(slots=True)
class _Upload:
    mission_type: int
    count: int
    partner: tuple[int, int]
    items: list[MissionItem]
    next_seq: int
    legacy: bool
    t_last_rx_s: float
    t_last_request_s: float
    warned_legacy: bool = False


@dataclass(slots=True)
class _Download:
    mission_type: int
    count: int
    partner: tuple[int, int]
    next_seq: int  # the next item the client should ask for
    legacy: bool
    t_last_rx_s: float
    t_last_sent_s: float


Outgoing = list[Any]


@dataclass(slots=True)
class MissionProtocol:
    """The three stored lists and the transfer state machine of one vehicle."""

    rules: MissionRules
    enc: Any  # the autopilot's pymavlink encoder (messages are built, not sent, here)
    home_item: Callable[[], MissionItem]  # ArduPlane's item 0
    on_change: Callable[[int], None]  # a list changed (mission type)
    mission_running: Callable[[], bool] = lambda: False  # ArduPlane refuses a clear in AUTO
    current_seq: Callable[[], int] = lambda: -1  # the item flown (marked current on download)
    texts: list[tuple[int, str]] = field(default_factory=list)  # STATUSTEXTs (severity, text)
    lists: dict[int, list[MissionItem]] = field(default_factory=dict)
    _upload: _Upload | None = None
    _download: _Download | None = None
    _last_upload: tuple[int, int, tuple[int, int]] | None = None  # (type, count, partner)
    _warned_request: bool = False

    def __post_init__(self) -> None:
        for t in MISSION_TYPES:
            self.lists.setdefault(t, [])

    # --- queries ------------------------------------------------------------------------------

    def items(self, mission_type: int) -> list[MissionItem]:
        return self.lists[mission_type]

    def count(self, mission_type: int) -> int:
        """What MISSION_COUNT says: ArduPlane's count includes home once there is a mission."""
        return len(self.lists[mission_type])

    @property
    def uploading(self) -> bool:
        return self._upload is not None

    # --- helpers ------------------------------------------------------------------------------

    def _ack(self, partner: tuple[int, int], result: int, mission_type: int) -> Any:
        return self.enc.mission_ack_encode(partner[0], partner[1], result, mission_type)

    def _request(self, up: _Upload) -> Any:
        if up.legacy or not self.rules.requests_int:
            return self.enc.mission_request_encode(up.partner[0], up.partner[1], up.next_seq,
                                                   up.mission_type)
        return self.enc.mission_request_int_encode(up.partner[0], up.partner[1], up.next_seq,
                                                   up.mission_type)

    def _text(self, severity: int, text: str) -> None:
        self.texts.append((severity, text))

    @staticmethod
    def _partner(msg: Any) -> tuple[int, int]:
        return int(msg.get_srcSystem()), int(msg.get_srcComponent())

    @staticmethod
    def _type(msg: Any) -> int:
        return int(getattr(msg, "mission_type", MISSION))

    # --- upload -------------------------------------------------------------------------------

    def handle_count(self, msg: Any, t_s: float) -> Outgoing:
        partner, mtype, count = self._partner(msg), self._type(msg), int(msg.count)
        if mtype not in MISSION_TYPES:
            return [self._ack(partner, M.MAV_MISSION_UNSUPPORTED if self.rules.home_at_seq0
                              else M.MAV_MISSION_INVALID, mtype)]
        up = self._upload
        if up is not None:
            if up.partner != partner:
                return [self._ack(partner, self.rules.busy_result, mtype)]
            if not self.rules.write_through:
                if up.next_seq == 0 and up.mission_type == mtype:
                    up.t_last_rx_s = up.t_last_request_s = t_s  # our first request was lost
                    return [self._request(up)]
                self._text(M.MAV_SEVERITY_CRITICAL, "WPM: REJ. CMD: Busy")
                return [self._ack(partner, M.MAV_MISSION_ERROR, mtype)]
            self._upload = None  # ArduPlane lets the same client start again
        if self._download is not None and not self.rules.write_through:
            self._text(M.MAV_SEVERITY_CRITICAL, "WPM: IGN MISSION_COUNT: Busy")
            return [self._ack(partner, M.MAV_MISSION_ERROR, mtype)]
        if count > self.rules.capacity[mtype]:
            if self.rules.home_at_seq0:
                self._text(M.MAV_SEVERITY_WARNING,
                           f"Only {self.rules.capacity[mtype]} items are supported")
            return [self._ack(partner, M.MAV_MISSION_NO_SPACE, mtype)]
        if count == 0:
            self._set_list(mtype, [])
            self._last_upload = (mtype, 0, partner)
            return [self._ack(partner, M.MAV_MISSION_ACCEPTED, mtype)]
        if self.rules.write_through:
            self._set_list(mtype, self.lists[mtype][:count])  # ArduPilot truncates at once
        self._upload = _Upload(mtype, count, partner, [], 0, False, t_s, t_s)
        return [self._request(self._upload)]

    def handle_item(self, msg: Any, t_s: float) -> Outgoing:
        legacy = msg.get_type() == "MISSION_ITEM"
        partner, mtype, seq = self._partner(msg), self._type(msg), int(msg.seq)
        up = self._upload
        if up is None or up.partner != partner:
            last = self._last_upload
            if (up is None and not self.rules.write_through and last is not None
                    and last[2] == partner and last[0] == mtype and seq + 1 == last[1]):
                return [self._ack(partner, M.MAV_MISSION_ACCEPTED, mtype)]  # our ack was lost
            if up is None and not self.rules.write_through:
                self._text(M.MAV_SEVERITY_CRITICAL, "IGN MISSION_ITEM: No transfer")
            result = self.rules.idle_item_result if up is None else M.MAV_MISSION_DENIED
            return [self._ack(partner, result, mtype)]
        if mtype != up.mission_type:
            return [self._ack(partner, M.MAV_MISSION_ERROR, mtype)]
        if legacy and not up.legacy:
            up.legacy = not self.rules.write_through  # PX4 answers in the client's kind
            if self.rules.legacy_item_text and not up.warned_legacy:
                up.warned_legacy = True
                self._text(M.MAV_SEVERITY_WARNING, self.rules.legacy_item_text)
        elif not legacy and self.rules.requests_int:
            up.legacy = False
        if seq != up.next_seq:
            up.t_last_rx_s = t_s
            if self.rules.out_of_order_ack is None:
                return []
            return [self._ack(partner, self.rules.out_of_order_ack, mtype)]
        item = MissionItem.from_message(msg)
        result = self._check(item, up)
        if result != M.MAV_MISSION_ACCEPTED:
            self._upload = None
            if not self.rules.write_through:
                self._text(M.MAV_SEVERITY_CRITICAL, "IGN MISSION_ITEM: Invalid item")
            return [self._ack(partner, result, mtype)]
        up.items.append(item)
        if self.rules.write_through:
            current = list(self.lists[mtype])
            if seq < len(current):
                current[seq] = item
            else:
                current.append(item)
            self._set_list(mtype, current)
        up.next_seq += 1
        up.t_last_rx_s = up.t_last_request_s = t_s
        if up.next_seq < up.count:
            return [self._request(up)]
        self._upload = None
        self._last_upload = (mtype, up.count, partner)
        if not self.rules.write_through:
            self._set_list(mtype, up.items)
        if mtype == MISSION and self.rules.home_at_seq0:
            self._text(M.MAV_SEVERITY_INFO, "Flight plan received")
        return [self._ack(partner, M.MAV_MISSION_ACCEPTED, mtype)]

    def _check(self, item: MissionItem, up: _Upload) -> int:
        """MAV_MISSION_RESULT of one uploaded item."""
        mtype = up.mission_type
        if item.frame not in GLOBAL_FRAMES and item.frame != M.MAV_FRAME_MISSION:
            return M.MAV_MISSION_UNSUPPORTED_FRAME
        if mtype == FENCE:
            if item.command not in FENCE_COMMANDS:
                return M.MAV_MISSION_UNSUPPORTED
            if item.command in POLYGON_COMMANDS and not item.param1 >= 3:
                return M.MAV_MISSION_ERROR  # a polygon needs 3 vertices
        elif mtype == RALLY:
            if item.command not in RALLY_COMMANDS:
                return M.MAV_MISSION_UNSUPPORTED
        elif item.command not in self.rules.commands and not (
                self.rules.home_at_seq0 and item.seq == 0):
            return M.MAV_MISSION_UNSUPPORTED
        if self.rules.checks_items and mtype == MISSION:  # AP_Mission's sanity checks
            params = (item.param1, item.param2, item.param3, item.param4)
            for i, value in enumerate(params):
                nan_ok = i == 3 and item.command in _NAN_PARAM4_OK
                if math.isinf(value) or (math.isnan(value) and not nan_ok):
                    return _INVALID_PARAM[i]
            if item.is_global and abs(item.x) > 900_000_000:
                return M.MAV_MISSION_INVALID_PARAM5_X
            if item.is_global and abs(item.y) > 1_800_000_000:
                return M.MAV_MISSION_INVALID_PARAM6_Y
        return M.MAV_MISSION_ACCEPTED

    def _set_list(self, mission_type: int, items: list[MissionItem]) -> None:
        self.lists[mission_type] = [replace(it, seq=i) for i, it in enumerate(items)]
        self.on_change(mission_type)

    # --- download -----------------------------------------------------------------------------

    def handle_request_list(self, msg: Any, t_s: float) -> Outgoing:
        partner, mtype = self._partner(msg), self._type(msg)
        if mtype not in MISSION_TYPES:
            return [self._ack(partner, M.MAV_MISSION_UNSUPPORTED, mtype)]
        if self._upload is not None:
            if self.rules.write_through:
                return [self._ack(partner, M.MAV_MISSION_DENIED, mtype)]
            self._text(M.MAV_SEVERITY_INFO, "Mission download request ignored, already active")
            return []
        count = self.count(mtype)
        if self.rules.resends_downloads:
            self._download = _Download(mtype, count, partner, 0, False, t_s, t_s)
            if count == 0:
                self._download = None
        return [self.enc.mission_count_encode(partner[0], partner[1], count, mtype)]

    def handle_request(self, msg: Any, t_s: float) -> Outgoing:
        legacy = msg.get_type() == "MISSION_REQUEST"
        partner, mtype, seq = self._partner(msg), self._type(msg), int(msg.seq)
        if mtype not in MISSION_TYPES:
            return []
        if legacy and self.rules.legacy_request_text and not self._warned_request:
            self._warned_request = True
            self._text(M.MAV_SEVERITY_WARNING, self.rules.legacy_request_text)
        if self.rules.resends_downloads:
            return self._px4_request(partner, mtype, seq, legacy, t_s)
        if self._upload is not None:
            return [self._ack(partner, M.MAV_MISSION_DENIED, mtype)]
        count = self.count(mtype)
        home = mtype == MISSION and seq == 0 and self.rules.home_at_seq0
        if not home and seq >= count:
            out: Outgoing = []
            if mtype == MISSION:  # "educate the GCS on the actual size of the mission"
                out.append(self.enc.mission_count_encode(partner[0], partner[1], count, mtype))
            return [*out, self._ack(partner, M.MAV_MISSION_ERROR, mtype)]
        item = self.home_item() if home else self.lists[mtype][seq]
        current = int(mtype == MISSION and seq == self.current_seq())
        return [item.encode(self.enc, partner[0], partner[1], current, legacy)]

    def _px4_request(self, partner: tuple[int, int], mtype: int, seq: int, legacy: bool,
                     t_s: float) -> Outgoing:
        dl = self._download
        if dl is None or dl.partner != partner:
            return []  # PX4 ignores requests outside a download
        if mtype != dl.mission_type:
            return []
        dl.t_last_rx_s = t_s
        dl.legacy = legacy
        if seq == dl.next_seq and seq < dl.count:
            dl.next_seq += 1
        elif seq != dl.next_seq - 1 or seq >= self.count(mtype):
            self._download = None
            self._text(M.MAV_SEVERITY_CRITICAL, "WPM: REJ. CMD: Req. WP was unexpected")
            return [self._ack(partner, M.MAV_MISSION_ERROR, mtype)]
        dl.t_last_sent_s = t_s
        item = self.lists[mtype][seq]
        current = int(mtype == MISSION and seq == self.current_seq())
        return [item.encode(self.enc, partner[0], partner[1], current, legacy)]

    def handle_ack(self, msg: Any, t_s: float) -> Outgoing:
        """The client's MISSION_ACK: ends a download (PX4); ArduPlane needs none."""
        dl = self._download
        if dl is not None and dl.partner == self._partner(msg):
            self._download = None
        up = self._upload
        if (up is not None and up.partner == self._partner(msg)
                and int(msg.type) == M.MAV_MISSION_OPERATION_CANCELLED):
            self._upload = None  # the client gave up
        return []

    # --- clear --------------------------------------------------------------------------------

    def handle_clear_all(self, msg: Any, t_s: float) -> Outgoing:
        partner, mtype = self._partner(msg), self._type(msg)
        if mtype == M.MAV_MISSION_TYPE_ALL and self.rules.clears_all_types:
            types: tuple[int, ...] = MISSION_TYPES
        elif mtype in MISSION_TYPES:
            types = (mtype,)
        else:
            return [self._ack(partner, M.MAV_MISSION_UNSUPPORTED, mtype)]
        if self._upload is not None or (self._download is not None
                                        and not self.rules.write_through):
            if not self.rules.write_through:
                self._text(M.MAV_SEVERITY_CRITICAL, "WPM: IGN CLEAR CMD: Busy")
                return []
            return [self._ack(partner, M.MAV_MISSION_ERROR, mtype)]
        if self.rules.home_at_seq0 and MISSION in types and self.mission_running():
            return [self._ack(partner, M.MAV_MISSION_ERROR, mtype)]  # AP_Mission::clear
        for t in types:
            self._set_list(t, [])
        return [self._ack(partner, M.MAV_MISSION_ACCEPTED, mtype)]

    # --- time ---------------------------------------------------------------------------------

    def tick(self, t_s: float) -> Outgoing:
        """Resends and timeouts due at ``t_s``."""
        out: Outgoing = []
        up = self._upload
        if up is not None:
            if t_s - up.t_last_rx_s > self.rules.timeout_s:
                self._upload = None
                self._text(M.MAV_SEVERITY_WARNING if self.rules.timeout_ack is not None
                           else M.MAV_SEVERITY_CRITICAL, self.rules.timeout_text)
                if self.rules.timeout_ack is not None:
                    out.append(self._ack(up.partner, self.rules.timeout_ack, up.mission_type))
            elif t_s - up.t_last_request_s > self.rules.resend_s:
                up.t_last_request_s = t_s
                out.append(self._request(up))
        dl = self._download
        if dl is not None:
            if t_s - dl.t_last_rx_s > self.rules.timeout_s:
                self._download = None
                self._text(M.MAV_SEVERITY_CRITICAL, self.rules.timeout_text)
            elif t_s - dl.t_last_sent_s > self.rules.resend_s:
                dl.t_last_sent_s = t_s
                if dl.next_seq == 0:
                    out.append(self.enc.mission_count_encode(dl.partner[0], dl.partner[1],
                                                             dl.count, dl.mission_type))
                elif dl.next_seq - 1 < self.count(dl.mission_type):
                    item = self.lists[dl.mission_type][dl.next_seq - 1]
                    out.append(item.encode(self.enc, dl.partner[0], dl.partner[1], 0,
                                           dl.legacy))
        return out
