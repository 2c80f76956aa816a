"""Emulator scenarios: vehicles, ground target, sensor, wind and origin, from TOML or a preset.

Frame: local NED about ``origin`` (which is also home); positions in metres,
altitude above the origin. TOML files use degrees where people write them
(``heading_deg``, ``lat_deg``); the dataclasses hold radians.

TOML layout (every table and key optional; defaults are the ``loiter`` preset's)::

    name = "my-scenario"
    duration_s = 300.0
    extra_layout = "line"             # or "alternate": how --vehicles adds vehicles
    [origin]      lat_deg = 47.397742   lon_deg = 8.545594   alt_m = 488.0
    [target]      preset = "paper-5.3"  id = 1
    [target.params]                     # keyword arguments of the target preset
    [sensor]      kind = "range_bearing"  # or "camera", "geo", "cooperative"
                  sigma_range_m = 20.0  sigma_bearing_rad = 0.01  rate_hz = 10.0
                  max_range_m = inf     dropout_probability = 0.0  sigma_down_m = 5.0
                  hfov_deg = 60.0  pixel_sigma_px = 2.0  gimbal_bias_sigma_deg = 1.0
                  latency_s = 0.05  coop_sysid = 200  coop_message = "follow_target"
                  ...                 # every SensorSpec field; any *_rad also as *_deg
    [wind]        mean_north_m_s = 0.0  mean_east_m_s = 0.0
                  gust_sigma_m_s = 0.0  gust_time_constant_s = 5.0
    [[vehicles]]  north_m = 0.0  east_m = 0.0  alt_m = 100.0  heading_deg = 0.0
                  airspeed_m_s = 25.0  mode = "LOITER"  loiter_radius_m = 80.0

Sensor kinds (``SensorSpec.kind``; every preset uses ``range_bearing``):

- ``range_bearing``: the paper's sensor, component 100 sending TARGET_RELATIVE
  (:mod:`sim_bridge.world.sensor`);
- ``camera``: a gimbal camera with an on-board tracker, components 100 (camera,
  CAMERA_TRACKING_IMAGE_STATUS) and 154 (gimbal, GIMBAL_DEVICE_ATTITUDE_STATUS)
  (:mod:`sim_bridge.world.camera`, :mod:`sim_bridge.world.camera_payload`);
- ``geo``: the same camera also geolocating (CAMERA_TRACKING_GEO_STATUS);
- ``cooperative``: no on-board sensor; the target is a MAVLink system of its
  own sending its GNSS position (:mod:`sim_bridge.world.cooperative`).

Presets: ``loiter`` (one vehicle loitering at 100 m, static target at
(600, 600) m), ``paper-5.2`` (static target at (600, 600) m; UAV from the
origin, paper section 5.2), ``paper-5.3`` (the section 5.3 weave from
(200, 200) m), ``paper-5.4`` (three UAVs at (0, 0), (0, 100), (0, -100) m,
1000 m, straight target from (200, 200) m heading east at 8 m/s, section 5.4;
more vehicles at east +-200, +-300 m ...), ``paper-5.1`` (the section 5.1
manoeuvring target). They match ``companion eval``'s scenarios (UAVs at
25 m/s heading north; the paper presets fly at 1000 m), except that the
emulated vehicles start in their own LOITER, on a circle through their start
point, until a client takes over.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from sim_bridge.autopilot.geo import GeoOrigin
from sim_bridge.world.camera import CameraErrors, GimbalAngles, GimbalLimits, PinholeCamera
from sim_bridge.world.cooperative import GnssErrors
from sim_bridge.world.target import PRESETS as TARGET_PRESETS
from sim_bridge.world.wind import WindModel


@dataclass(frozen=True, slots=True)
class VehicleSpec:
    """Initial state of one vehicle (airborne)."""

    north_m: float = 0.0
    east_m: float = 0.0
    alt_m: float = 100.0
    heading_rad: float = 0.0
    airspeed_m_s: float = 25.0
    mode: str = "LOITER"
    loiter_radius_m: float = 80.0  # the autopilot's WP_LOITER_RAD / NAV_LOITER_RAD
    loiter_ccw: bool = False

    def __post_init__(self) -> None:
        vals = (self.north_m, self.east_m, self.alt_m, self.heading_rad, self.airspeed_m_s,
                self.loiter_radius_m)
        if not all(math.isfinite(v) for v in vals):
            raise ValueError("vehicle spec values must be finite")
        if self.alt_m <= 0.0:
            raise ValueError("vehicles start airborne: alt_m must be > 0")
        if not 5.0 <= self.airspeed_m_s <= 100.0:
            raise ValueError(f"airspeed_m_s {self.airspeed_m_s} not in [5, 100]")
        if not 25.0 <= self.loiter_radius_m <= 1000.0:
            raise ValueError(f"loiter_radius_m {self.loiter_radius_m} not in [25, 1000]")


@dataclass(frozen=True, slots=True)
class TargetSpec:
    """Ground target: a preset of :mod:`sim_bridge.world.target` and its keyword arguments."""

    preset: str = "static"
    params: Mapping[str, Any] = field(default_factory=dict)
    target_id: int = 1

    def __post_init__(self) -> None:
        if self.preset not in TARGET_PRESETS:
            raise ValueError(f"unknown target preset {self.preset!r}; one of {TARGET_PRESETS}")
        if not 0 <= self.target_id <= 255:
            raise ValueError("target_id must fit in a uint8")


SENSOR_KINDS: tuple[str, ...] = ("range_bearing", "camera", "geo", "cooperative")


@dataclass(frozen=True, slots=True)
class SensorSpec:
    """What observes the target, and its error model (one spec for every vehicle).

    ``kind`` selects the sensor (see the module docstring); the fields of the
    other kinds are ignored. Units are in the names; angles in radians (TOML
    may write any ``*_rad`` field as ``*_deg``).

    range_bearing (the paper's sensor, section 5.1 values):
      ``sigma_range_m``, ``sigma_bearing_rad``, ``sigma_down_m`` (>= 0),
      ``max_range_m`` (horizontal), ``dropout_probability``, ``rate_hz``.
    camera / geo (:mod:`sim_bridge.world.camera`): ``rate_hz`` the frame
      rate; ``image_width_px`` x ``image_height_px`` (1280 x 720) and
      ``hfov_rad`` (60 deg; vfov follows from the aspect ratio, 35.98 deg);
      ``pixel_sigma_px`` (2); ``gimbal_bias_sigma_rad`` (1 deg: per axis, the
      per-run constant bias of the reported attitude); ``gimbal_noise_sigma_rad``
      (0.1 deg, white, per axis); ``latency_s`` (0.05: image time = send time -
      latency); ``gimbal_rate_hz`` (10); ``gimbal_slew_rate_rad_s`` (60 deg/s);
      ``gimbal_pitch_min_rad`` / ``gimbal_pitch_max_rad`` (-90 / 0 deg);
      ``gimbal_yaw_limit_rad`` (180 deg); ``gimbal_neutral_pitch_rad`` (-45 deg)
      and ``gimbal_neutral_yaw_rad`` (0, vehicle frame): the pose without a
      region of interest or a track; ``coast_s`` (1 s); ``max_range_m`` (slant)
      and ``dropout_probability`` as above.
    cooperative (:mod:`sim_bridge.world.cooperative`): ``coop_sysid`` (200),
      ``coop_rate_hz`` (5), ``coop_sigma_m`` (3 m per horizontal axis, total),
      ``coop_white_sigma_m`` (1 m of it white, the rest Gauss-Markov),
      ``coop_time_constant_s`` (30), ``coop_sigma_vertical_m`` (4.5),
      ``coop_sigma_velocity_m_s`` (0.3), ``coop_message``
      ("global_position_int" or "follow_target").
    """

    kind: str = "range_bearing"
    sigma_range_m: float = 20.0
    sigma_bearing_rad: float = 0.01
    rate_hz: float = 10.0
    max_range_m: float = math.inf
    dropout_probability: float = 0.0
    sigma_down_m: float = 5.0
    image_width_px: int = 1280
    image_height_px: int = 720
    hfov_rad: float = math.radians(60.0)
    pixel_sigma_px: float = 2.0
    gimbal_bias_sigma_rad: float = math.radians(1.0)
    gimbal_noise_sigma_rad: float = math.radians(0.1)
    latency_s: float = 0.05
    gimbal_rate_hz: float = 10.0
    gimbal_slew_rate_rad_s: float = math.radians(60.0)
    gimbal_pitch_min_rad: float = -math.pi / 2.0
    gimbal_pitch_max_rad: float = 0.0
    gimbal_yaw_limit_rad: float = math.pi
    gimbal_neutral_pitch_rad: float = math.radians(-45.0)
    gimbal_neutral_yaw_rad: float = 0.0
    coast_s: float = 1.0
    coop_sysid: int = 200
    coop_rate_hz: float = 5.0
    coop_sigma_m: float = 3.0
    coop_white_sigma_m: float = 1.0
    coop_time_constant_s: float = 30.0
    coop_sigma_vertical_m: float = 4.5
    coop_sigma_velocity_m_s: float = 0.3
    coop_message: str = "global_position_int"

    def __post_init__(self) -> None:
        if self.kind not in SENSOR_KINDS:
            raise ValueError(f"sensor kind {self.kind!r} not one of {SENSOR_KINDS}")
        if not (self.sigma_range_m >= 0 and self.sigma_bearing_rad >= 0
                and self.sigma_down_m >= 0):
            raise ValueError("sensor sigmas must be >= 0")
        if not 0.0 <= self.rate_hz <= 100.0:
            raise ValueError("sensor rate_hz must be in [0, 100] (0 = off)")
        if not 0.0 <= self.dropout_probability < 1.0:
            raise ValueError("dropout_probability must be in [0, 1)")
        if not 0.0 <= self.gimbal_rate_hz <= 100.0:
            raise ValueError("gimbal_rate_hz must be in [0, 100] (0 = off)")
        if not 0.0 < self.coop_rate_hz <= 100.0:
            raise ValueError("coop_rate_hz must be in (0, 100]")
        if not 1 <= self.coop_sysid <= 255:
            raise ValueError("coop_sysid must be in 1..255")
        if self.coop_message not in ("global_position_int", "follow_target"):
            raise ValueError("coop_message must be 'global_position_int' or 'follow_target'")
        # The camera and GNSS models validate the rest of their fields where they are built;
        # build them here too, so a bad scenario fails when it is loaded.
        self.camera_parts()
        self.gnss_errors()

    def camera_parts(self) -> tuple[PinholeCamera, CameraErrors, GimbalLimits, GimbalAngles]:
        """The camera model's pieces: image geometry, error model, limits, neutral pose."""
        return (PinholeCamera(self.image_width_px, self.image_height_px, self.hfov_rad),
                CameraErrors(self.pixel_sigma_px, self.gimbal_bias_sigma_rad,
                             self.gimbal_noise_sigma_rad, self.latency_s,
                             self.dropout_probability, self.max_range_m, self.coast_s),
                GimbalLimits(self.gimbal_slew_rate_rad_s, self.gimbal_pitch_min_rad,
                             self.gimbal_pitch_max_rad, self.gimbal_yaw_limit_rad),
                GimbalAngles(0.0, self.gimbal_neutral_pitch_rad, self.gimbal_neutral_yaw_rad))

    def gnss_errors(self) -> GnssErrors:
        """The cooperative target's GNSS error model."""
        return GnssErrors(self.coop_sigma_m, self.coop_white_sigma_m, self.coop_time_constant_s,
                          self.coop_sigma_vertical_m, self.coop_sigma_velocity_m_s)


@dataclass(frozen=True, slots=True)
class Scenario:
    """Everything the emulator needs to set up a run."""

    name: str = "loiter"
    origin: GeoOrigin = field(default_factory=GeoOrigin)
    vehicles: tuple[VehicleSpec, ...] = (VehicleSpec(),)
    target: TargetSpec = field(default_factory=lambda: TargetSpec("static"))
    sensor: SensorSpec = field(default_factory=SensorSpec)
    wind: WindModel = field(default_factory=WindModel)
    duration_s: float = 300.0
    # How extra vehicles (``with_vehicle_count``) are placed: "line" (150 m further east
    # and 10 m higher each) or "alternate" (east +-100 m, +-200 m, ... at the same
    # altitude, as ``companion eval coordination`` places them).
    extra_layout: str = "line"

    def __post_init__(self) -> None:
        if self.extra_layout not in ("line", "alternate"):
            raise ValueError(f"extra_layout {self.extra_layout!r} not 'line' or 'alternate'")
        if not self.vehicles:
            raise ValueError("a scenario needs at least one vehicle")
        if len(self.vehicles) > 250:
            raise ValueError("at most 250 vehicles (one sysid each)")
        if not self.duration_s > 0:
            raise ValueError("duration_s must be > 0")

    def with_vehicle_count(self, n: int) -> Scenario:
        """The first ``n`` vehicles, or more placed by ``extra_layout``.

        "line": each extra copies the last, 150 m further east and 10 m higher (so
        co-located loiters do not collide); "alternate": vehicle i (0-based) at east
        0, +100, -100, +200, -200, ... m from the first, same altitude.
        """
        if n < 1:
            raise ValueError("need at least one vehicle")
        vs = list(self.vehicles[:n])
        last, first = self.vehicles[-1], self.vehicles[0]
        for k in range(len(vs), n):
            if self.extra_layout == "alternate":
                mag = 100.0 * ((k + 1) // 2)
                vs.append(replace(first, east_m=first.east_m + (mag if k % 2 else -mag)))
            else:
                step = k - len(self.vehicles) + 1
                vs.append(replace(last, east_m=last.east_m + 150.0 * step,
                                  alt_m=last.alt_m + 10.0 * step))
        return replace(self, vehicles=tuple(vs))


def _paper_vehicle(north_m: float = 0.0, east_m: float = 0.0) -> VehicleSpec:
    return VehicleSpec(north_m=north_m, east_m=east_m, alt_m=1000.0, heading_rad=0.0,
                       airspeed_m_s=25.0)


PRESETS: dict[str, Scenario] = {
    "loiter": Scenario(),
    "paper-5.1": Scenario(name="paper-5.1", vehicles=(_paper_vehicle(),),
                          target=TargetSpec("paper-5.1"), duration_s=400.0),
    "paper-5.2": Scenario(name="paper-5.2", vehicles=(_paper_vehicle(),),
                          target=TargetSpec("static", {"north_m": 600.0, "east_m": 600.0}),
                          duration_s=200.0),
    "paper-5.3": Scenario(name="paper-5.3", vehicles=(_paper_vehicle(),),
                          target=TargetSpec("paper-5.3"), duration_s=400.0),
    "paper-5.4": Scenario(
        name="paper-5.4",
        vehicles=(_paper_vehicle(0.0, 0.0), _paper_vehicle(0.0, 100.0),
                  _paper_vehicle(0.0, -100.0)),
        target=TargetSpec("straight", {"north_m": 200.0, "east_m": 200.0,
                                       "heading_rad": math.pi / 2, "speed_m_s": 8.0}),
        duration_s=500.0, extra_layout="alternate"),
}


def _table(data: Mapping[str, Any], key: str) -> dict[str, Any]:
    value = data.get(key, {})
    if not isinstance(value, Mapping):
        raise ValueError(f"[{key}] must be a table")
    return dict(value)


def _only(keys: Mapping[str, Any], allowed: set[str], where: str) -> None:
    unknown = set(keys) - allowed
    if unknown:
        raise ValueError(f"unknown keys in {where}: {sorted(unknown)}")


def _sensor_fields(table: Mapping[str, Any]) -> dict[str, Any]:
    """The [sensor] table as SensorSpec keyword arguments: each value of its field's type,
    ``*_deg`` keys converted to the ``*_rad`` fields."""
    fields = SensorSpec.__dataclass_fields__
    out: dict[str, Any] = {}
    for key, value in table.items():
        name = key[:-4] + "_rad" if key.endswith("_deg") else key
        if name not in fields:
            raise ValueError(f"unknown keys in [sensor]: [{key!r}]")
        if name in out:
            raise ValueError(f"[sensor] sets {name} twice")
        kind = fields[name].type
        if kind == "str":
            if not isinstance(value, str):
                raise ValueError(f"[sensor] {key} must be a string")
            out[name] = value
        elif kind == "int":
            if isinstance(value, bool) or float(value) != int(value):
                raise ValueError(f"[sensor] {key} must be an integer")
            out[name] = int(value)
        else:
            out[name] = math.radians(float(value)) if key.endswith("_deg") else float(value)
    return out


def scenario_from_dict(data: Mapping[str, Any]) -> Scenario:
    """Build a scenario from parsed TOML (see the module docstring for the layout)."""
    _only(data, {"name", "duration_s", "origin", "target", "sensor", "wind", "vehicles",
                 "extra_layout"}, "scenario")
    base = Scenario()
    origin_d = _table(data, "origin")
    _only(origin_d, {"lat_deg", "lon_deg", "alt_m"}, "[origin]")
    target_d = _table(data, "target")
    _only(target_d, {"preset", "id", "params"}, "[target]")
    sensor_d = _sensor_fields(_table(data, "sensor"))
    wind_d = _table(data, "wind")
    vehicles = []
    for i, v in enumerate(data.get("vehicles", [{}])):
        v = dict(v)
        _only(v, {"north_m", "east_m", "alt_m", "heading_deg", "airspeed_m_s", "mode",
                  "loiter_radius_m", "loiter_ccw"}, f"[[vehicles]] #{i + 1}")
        heading = math.radians(float(v.pop("heading_deg", 0.0)))
        vehicles.append(VehicleSpec(heading_rad=heading, **v))
    return Scenario(
        name=str(data.get("name", "custom")),
        origin=GeoOrigin(**{k: float(x) for k, x in origin_d.items()}),
        vehicles=tuple(vehicles),
        target=TargetSpec(str(target_d.get("preset", base.target.preset)),
                          dict(target_d.get("params", {})), int(target_d.get("id", 1))),
        sensor=SensorSpec(**sensor_d),
        wind=WindModel(**{k: float(x) for k, x in wind_d.items()}),
        duration_s=float(data.get("duration_s", base.duration_s)),
        extra_layout=str(data.get("extra_layout", base.extra_layout)),
    )


def load_scenario(preset_or_path: str | Path) -> Scenario:
    """A preset by name, or a TOML file."""
    key = str(preset_or_path)
    if key in PRESETS:
        return PRESETS[key]
    path = Path(key)
    if not path.is_file():
        raise ValueError(f"{key!r} is neither a preset ({', '.join(PRESETS)}) nor a file")
    with path.open("rb") as f:
        return scenario_from_dict(tomllib.load(f))
