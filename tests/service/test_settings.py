"""Settings: defaults, units, and errors that name the setting and say why."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import pytest

from companion.service.settings import (
    Settings,
    SettingsError,
    describe,
    load_settings,
    settings_from_dict,
    with_overrides,
)

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "companion.toml"


def test_the_example_config_loads_and_documents_every_setting() -> None:
    s = load_settings(EXAMPLE)
    assert s.vehicle == Settings().vehicle and s.tracking == Settings().tracking
    text = EXAMPLE.read_text()
    data = tomllib.loads(text)
    for dotted, _default, _unit, doc in describe():
        section, key = dotted.split(".")
        assert f"[{section}]" in text
        assert key in data.get(section, {}) or f"# {key} =" in text, dotted
        assert doc, f"{dotted} has no description"


def test_defaults() -> None:
    s = settings_from_dict({})
    assert (s.tracking.rate_hz, s.tracking.estimator, s.tracking.guidance) == (
        20.0, "otsckf_imm", "auto")
    assert s.vehicle.compid == 191 and s.vehicle.heartbeat_timeout_s == 3.0
    assert s.tracking.iclgl_inside == "symmetric"


@pytest.mark.parametrize(("data", "message"), [
    ({"tracking": {"rate_hz": 0}}, r"tracking\.rate_hz = 0\.0: must be in \(0, 200\] Hz"),
    ({"tracking": {"rate_hz": "fast"}}, r"tracking\.rate_hz = 'fast': expected a number \(Hz\)"),
    ({"tracking": {"rte_hz": 5}}, r"tracking\.rte_hz: unknown setting"),
    ({"trackng": {}}, r"\[trackng\]: unknown section"),
    ({"vehicle": {"connection": "udp://x:1"}}, r"vehicle\.connection = 'udp://x:1': not a conn"),
    ({"vehicle": {"sysid": 0}}, r"vehicle\.sysid = 0: must be in 1\.\.255"),
    ({"vehicle": {"sysid": 1.5}}, r"vehicle\.sysid = 1\.5: expected an integer"),
    ({"tracking": {"estimator": "kalman"}}, r"tracking\.estimator = 'kalman': must be one of"),
    ({"tracking": {"coast_time_s": 20.0}}, r"lost_time_s = 10\.0: must be greater than"),
    ({"command": {"mode": "body_rate"}}, r"command\.mode = 'body_rate': refused for personality "
                                         r"'ardupilot' because ArduPlane ignores"),
    ({"origin": {"source": "fixed"}}, r"origin\.lat_deg/lon_deg: required"),
    ({"engage": {"auto_engage": "yes"}}, r"engage\.auto_engage = 'yes': expected true or false"),
    ({"tracking": {"iclgl_inside": "mirror"}},
     r"tracking\.iclgl_inside = 'mirror': must be one of 'paper', 'symmetric'"),
    ({"limits": {"bank_limit_deg": 90}}, r"limits\.bank_limit_deg = 90\.0: must be in \(5, 80\]"),
    # Words: refused at load with the setting's name and the allowed words, never
    # narrowed to a default later (an unknown law must not become L1).
    ({"tracking": {"guidance": "npfg"}},
     r"tracking\.guidance = 'npfg': must be one of 'auto', 'mcg', 'iclgl', 'lvfg', 'l1'$"),
    ({"tracking": {"direction": "left"}}, r"tracking\.direction = 'left': must be one of 'cw'"),
    ({"swarm": {"law": "consensus"}},
     r"swarm\.law = 'consensus': must be one of 'none', 'paper', 'improved'$"),
    ({"vehicle": {"personality": "inav"}},
     r"vehicle\.personality = 'inav': must be one of 'ardupilot', 'px4'$"),
    ({"log": {"level": "trace"}}, r"log\.level = 'trace': must be one of 'debug', 'info'"),
])
def test_bad_settings_fail_with_name_and_reason(data: dict[str, dict[str, object]],
                                                message: str) -> None:
    with pytest.raises(SettingsError, match=message):
        settings_from_dict(data)


def test_body_rate_is_accepted_for_px4() -> None:
    s = settings_from_dict({"vehicle": {"personality": "px4"}, "command": {"mode": "body_rate"}})
    assert s.command.mode == "body_rate"


def test_files_errors_and_overrides(tmp_path: Path) -> None:
    with pytest.raises(SettingsError, match="cannot read"):
        load_settings(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[tracking\nrate_hz = 3\n")
    with pytest.raises(SettingsError, match="not valid TOML"):
        load_settings(bad)
    good = tmp_path / "good.toml"
    good.write_text('[origin]\nsource = "fixed"\nlat_deg = 47.4\nlon_deg = 8.5\nalt_m = 400\n')
    s = load_settings(good)
    assert s.origin.lat_deg == 47.4 and s.origin.alt_m == 400.0
    s2 = with_overrides(s, tracking={"rate_hz": 50.0})
    assert s2.tracking.rate_hz == 50.0 and s2.origin == s.origin
    assert math.isnan(Settings().origin.lat_deg)


def test_the_signing_passphrase_from_a_file(tmp_path: Path) -> None:
    from companion.service.settings import signing_passphrase

    key = tmp_path / "signing"
    key.write_text("correct horse battery staple\nignored\n")
    s = settings_from_dict({"vehicle": {"signing_passphrase_file": str(key)}})
    assert signing_passphrase(s.vehicle) == "correct horse battery staple"
    assert signing_passphrase(settings_from_dict({}).vehicle) == ""  # off
    key.write_text("\n")
    with pytest.raises(SettingsError, match="first line is empty"):
        signing_passphrase(s.vehicle)
    with pytest.raises(SettingsError, match="set one, not both"):
        settings_from_dict({"vehicle": {"signing_passphrase": "x",
                                        "signing_passphrase_file": str(key)}})


def test_the_signed_example_turns_signing_on_with_the_key_out_of_the_file() -> None:
    s = load_settings(Path(__file__).resolve().parents[2] / "examples" / "companion-signed.toml")
    v = s.vehicle
    assert v.signing_passphrase_file and v.signing_timestamp_file and not v.signing_passphrase
    assert v.autopilot_address and s.engage.state_file


def test_auto_guidance_is_mcg_alone_and_iclgl_in_a_swarm() -> None:
    assert settings_from_dict({}).guidance == "mcg"
    assert settings_from_dict({"swarm": {"enabled": True}}).guidance == "iclgl"
    # A law named is flown, swarm or not.
    assert settings_from_dict({"tracking": {"guidance": "mcg"},
                               "swarm": {"enabled": True}}).guidance == "mcg"
    assert settings_from_dict({"tracking": {"guidance": "lvfg"}}).guidance == "lvfg"


def test_a_camera_track_estimates_the_gimbal_bias_unless_told_not_to() -> None:
    from companion.service.loop import estimator_config

    cam = settings_from_dict({"sensor": {"kind": "camera"}})
    assert estimator_config(cam).los_bias_sigma_rad == pytest.approx(math.radians(1.0))
    assert not estimator_config(settings_from_dict(
        {"sensor": {"kind": "camera", "gimbal_bias_sigma_deg": 0.0}})).los_bias
    for kind in ("range_bearing", "geo", "cooperative"):
        assert not estimator_config(settings_from_dict({"sensor": {"kind": kind}})).los_bias
    with pytest.raises(SettingsError, match="gimbal_bias_sigma_deg"):
        settings_from_dict({"sensor": {"kind": "camera", "gimbal_bias_sigma_deg": -1.0}})


def test_a_cooperative_track_estimates_the_receivers_correlated_error() -> None:
    from companion.adapters.mavlink.sensors import CooperativeDecoder
    from companion.adapters.mavlink.tracker import VehicleTracker
    from companion.service.loop import estimator_config, sensor_decoder

    coop = settings_from_dict({"sensor": {"kind": "cooperative"}})
    cfg = estimator_config(coop)
    assert cfg.gnss_error_sigma_m == pytest.approx(math.sqrt(3.0**2 - 1.0**2))
    assert cfg.gnss_error_tau_s == 60.0 and not cfg.los_bias
    tracker = VehicleTracker(1, "ardupilot")
    dec = sensor_decoder(coop, tracker)
    assert isinstance(dec, CooperativeDecoder) and dec.sigma_m == 1.0  # the white part
    white = settings_from_dict({"sensor": {"kind": "cooperative", "gnss_error_tau_s": 0.0}})
    assert not estimator_config(white).error_states
    dec = sensor_decoder(white, tracker)
    assert isinstance(dec, CooperativeDecoder) and dec.sigma_m == 3.0
    # A fix stating no noise at all would be refused by every filter: not a setting.
    with pytest.raises(SettingsError, match="gnss_white_sigma_m"):
        settings_from_dict({"sensor": {"kind": "cooperative", "gnss_white_sigma_m": 0.0}})
