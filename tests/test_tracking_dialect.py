from __future__ import annotations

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
