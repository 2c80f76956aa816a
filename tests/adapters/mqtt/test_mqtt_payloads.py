from __future__ import annotations

import contextlib
import json
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.adapters.mqtt.payloads import (
    DetectionPayload,
    PayloadError,
    PeerState,
    TargetEstimatePayload,
    decode_detection,
    decode_state,
    decode_status,
    encode_detection,
    encode_state,
    encode_status,
)


def _state(**kw: object) -> PeerState:
    est = TargetEstimatePayload(1.7e9, 47.4, 8.5, 0.3, 8.0, tuple(float(i == j) for i in range(4)
                                                                 for j in range(4)), 0.01, 1e-4)
    base: dict[str, object] = dict(
        uav_id="uav1", sysid=1, seq=3, stamp_s=1.7e9, phase_rad=1.0, phase_rate_rad_s=0.125,
        radius_m=200.0, lat_deg=47.4,
        lon_deg=8.5, alt_m=600.0, groundspeed_m_s=25.0, airspeed_m_s=25.0, orbit_ccw=False,
        tracking=True, estimate=est)
    base.update(kw)
    return PeerState(**base)  # type: ignore[arg-type]


def test_state_round_trips() -> None:
    s = _state()
    assert decode_state(encode_state(s), "uav1") == s
    s2 = _state(estimate=None)
    assert decode_state(encode_state(s2)) == s2


def test_ground_velocity_is_optional_and_validated() -> None:
    s = _state(vel_north_m_s=3.0, vel_east_m_s=-24.5)
    assert decode_state(encode_state(s)) == s
    obj = json.loads(encode_state(_state()))
    assert "vel_north_m_s" not in obj  # NaN: left out, as an older companion sends it
    out = decode_state(json.dumps(obj).encode())
    assert math.isnan(out.vel_north_m_s) and math.isnan(out.vel_east_m_s)
    with pytest.raises(PayloadError) as err:
        decode_state(_mutate(vel_north_m_s=900.0))
    assert err.value.reason == "out_of_range"


def test_detection_and_status_round_trip() -> None:
    d = DetectionPayload("uav2", 1.7e9, 1, 300.0, -400.0, 600.0, (20.0, 5.0, 1.0))
    assert decode_detection(encode_detection(d), "uav2") == d
    assert decode_status(encode_status("uav3", False), "uav3") == ("uav3", False)


def _mutate(**changes: object) -> bytes:
    obj = json.loads(encode_state(_state()))
    obj.update(changes)
    return json.dumps(obj).encode()


@pytest.mark.parametrize(
    ("data", "reason"),
    [
        (b"\xff\xfe", "bad_json"),
        (b"[1, 2]", "bad_json"),
        (b"x" * 9000, "too_large"),
        (_mutate(version=2), "unsupported_version"),
        (_mutate(schema="other"), "wrong_schema"),
        (_mutate(phase_rad="1.0"), "bad_type"),
        (_mutate(radius_m=-5.0), "out_of_range"),
        (_mutate(lat_deg=91.0), "out_of_range"),
        (_mutate(seq=-1), "bad_type"),
        (_mutate(sysid=0), "bad_type"),
        (_mutate(phase_rate_rad_s=50.0), "out_of_range"),
        (_mutate(uav_id="uav1/state"), "bad_id"),
        (b'{"schema": "companion.peer_state", "version": 1, "uav_id": "uav1", "seq": 1,'
         b' "sysid": 1, "stamp_s": NaN}', "non_finite"),
    ],
)
def test_bad_state_payloads_are_refused_with_a_reason(data: bytes, reason: str) -> None:
    with pytest.raises(PayloadError) as err:
        decode_state(data)
    assert err.value.reason == reason


def test_a_payload_claiming_another_sender_is_refused() -> None:
    with pytest.raises(PayloadError) as err:
        decode_state(encode_state(_state(uav_id="uav1")), "uav2")
    assert err.value.reason == "id_mismatch"


def test_asymmetric_or_negative_covariance_is_refused() -> None:
    obj = json.loads(encode_state(_state()))
    obj["estimate"]["covariance"][1] = 5.0
    with pytest.raises(PayloadError, match="symmetric"):
        decode_state(json.dumps(obj).encode())
    obj["estimate"]["covariance"][1] = 0.0
    obj["estimate"]["covariance"][0] = -1.0
    with pytest.raises(PayloadError, match="negative"):
        decode_state(json.dumps(obj).encode())


def test_nan_cannot_be_encoded() -> None:
    with pytest.raises(ValueError):
        encode_state(_state(phase_rad=math.nan))


@given(st.binary(max_size=600))
def test_arbitrary_bytes_never_raise_anything_but_payload_error(data: bytes) -> None:
    for decode in (decode_state, decode_detection, decode_status):
        with contextlib.suppress(PayloadError):
            decode(data)


@given(st.dictionaries(st.sampled_from(["schema", "version", "uav_id", "seq", "stamp_s",
                                        "phase_rad", "estimate", "pos_std_m", "target_id"]),
                       st.one_of(st.none(), st.booleans(), st.integers(), st.floats(),
                                 st.text(max_size=5), st.lists(st.floats(), max_size=20))))
def test_arbitrary_json_objects_are_refused_cleanly(obj: dict[str, object]) -> None:
    obj = {"schema": "companion.peer_state", "version": 1, **obj}
    data = json.dumps(obj).encode()
    for decode in (decode_state, decode_detection):
        with contextlib.suppress(PayloadError):
            decode(data)
