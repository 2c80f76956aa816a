from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from companion.service.recorder import FlightRecorder
from tracking_dialect import mavlink


def test_target_relative_round_trips_through_the_codec() -> None:
    tx = mavlink.MAVLink(None, srcSystem=1, srcComponent=100)
    rx = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    rx.robust_parsing = True
    msg = mavlink.MAVLink_target_relative_message(
        123_456_789, 1, mavlink.TARGET_OBS_FRAME_LOCAL_OFFSET_NED, 300.0, -400.0, 1000.0,
        [20.0, 0.01, 0.0], 0.0, [1, 0, 0, 0], [0, 0, 0, 0],
        mavlink.LANDING_TARGET_TYPE_VISION_OTHER,
    )
    frame = msg.pack(tx)
    assert frame[0] == 0xFD  # MAVLink 2
    (out,) = rx.parse_buffer(frame) or ()
    assert out.get_msgId() == 511
    assert out.get_srcComponent() == 100
    assert (out.timestamp, out.x, out.y, out.z) == (123_456_789, 300.0, -400.0, 1000.0)
    assert out.pos_std[0] == 20.0


def test_common_messages_are_present() -> None:
    assert mavlink.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET == 82
    assert mavlink.MAVLINK_MSG_ID_HEARTBEAT == 0


def test_pymavlink_tools_read_a_flight_record_with_the_installed_dialect(tmp_path: Path) -> None:
    # What a user runs on a record (README "Records and status"), after `make`
    # installed the dialect where pymavlink looks for dialects.
    from tracking_dialect.__main__ import install

    installed = install()
    assert installed.read_bytes() == (Path(mavlink.__file__)).read_bytes()
    tx = mavlink.MAVLink(None, srcSystem=1, srcComponent=100)
    with FlightRecorder(tmp_path, 0.0, epoch_s=1.7e9, jsonl=False) as rec:
        for k in range(20):
            rec.frame(bytes(mavlink.MAVLink_target_relative_message(
                k, 1, mavlink.TARGET_OBS_FRAME_LOCAL_OFFSET_NED, 100.0 + k, 50.0, 0.0,
                [20.0, 3.0, 5.0], 0.0, [1, 0, 0, 0], [0, 0, 0, 0], 0).pack(tx)), 0.1 * k)
            rec.frame(bytes(mavlink.MAVLink_statustext_message(
                mavlink.MAV_SEVERITY_NOTICE, b"TRK: tracking").pack(tx)), 0.1 * k + 0.05)
    bindir = Path(sys.executable).parent
    tlog = str(tmp_path / "flight.tlog")
    dump = subprocess.run([str(bindir / "mavlogdump.py"), "--dialect", "tracking", tlog],
                          capture_output=True, text=True, timeout=60, check=True).stdout
    assert dump.count("TARGET_RELATIVE {") == 20 and "UNKNOWN_" not in dump
    env = {**os.environ, "MAVLINK20": "1", "MPLBACKEND": "Agg"}
    subprocess.run([str(bindir / "mavgraph.py"), "--dialect", "tracking", "--output",
                    str(tmp_path / "g.png"), tlog, "TARGET_RELATIVE.x"], env=env,
                   capture_output=True, timeout=120, check=True, cwd=tmp_path)
    assert (tmp_path / "g.png").stat().st_size > 10_000
