"""MAVLink adapter: codec per peer, asyncio transports, vehicle state, command sender."""

from companion.adapters.mavlink.commands import CommandSender, quaternion_from_euler
from companion.adapters.mavlink.connection import (
    ConnectionSpec,
    ConnectionStringError,
    MavlinkLink,
    parse_connection_string,
)
from companion.adapters.mavlink.detections import DetectionDecoder, Rejected
from companion.adapters.mavlink.modes import Personality, mode_name
from companion.adapters.mavlink.tracker import VehicleTracker
from companion.core.timesync import StampMapper

__all__ = [
    "CommandSender",
    "ConnectionSpec",
    "ConnectionStringError",
    "DetectionDecoder",
    "MavlinkLink",
    "Personality",
    "Rejected",
    "StampMapper",
    "VehicleTracker",
    "mode_name",
    "parse_connection_string",
    "quaternion_from_euler",
]
