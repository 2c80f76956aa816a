"""MAVLink adapter: codec per peer, asyncio transports, vehicle state, command sender.

What it refuses from a hostile link: docs/mavlink.md, "Links under attack".
"""

from companion.adapters.mavlink.commands import CommandSender, quaternion_from_euler
from companion.adapters.mavlink.connection import (
    ConnectionSpec,
    ConnectionStringError,
    LinkSigning,
    MavlinkLink,
    parse_address,
    parse_connection_string,
)
from companion.adapters.mavlink.detections import DetectionDecoder, Rejected
from companion.adapters.mavlink.modes import Personality, mode_name
from companion.adapters.mavlink.tracker import Plausibility, VehicleTracker
from companion.core.timesync import StampMapper

__all__ = [
    "CommandSender",
    "ConnectionSpec",
    "ConnectionStringError",
    "DetectionDecoder",
    "LinkSigning",
    "MavlinkLink",
    "Personality",
    "Plausibility",
    "Rejected",
    "StampMapper",
    "VehicleTracker",
    "mode_name",
    "parse_address",
    "parse_connection_string",
    "quaternion_from_euler",
]
