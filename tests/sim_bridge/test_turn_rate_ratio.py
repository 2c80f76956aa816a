"""The kinematic aircraft's ``turn_rate_ratio`` end to end through the emulator.

An ArduPlane was measured to turn at about 0.7 of the g tan(bank)/V its bank
implies; the emulator reproduces that from ``sim-bridge --turn-ratio`` through
:class:`EmulatorConfig` to each vehicle's :class:`AirframeParams`, reports the
turn flown (not the ideal one) in ATTITUDE and to the camera, and refuses the
ratio on the 6-DOF aircraft, whose turn is physical.
"""

from __future__ import annotations

import math

import pytest

from sim_bridge.autopilot.vehicle import SimVehicle
from sim_bridge.cli import build_parser, config_from_args, main
from sim_bridge.config import EmulatorConfig
from sim_bridge.dynamics.backend import KinematicDynamics, make_dynamics
from sim_bridge.dynamics.fixed_wing import GRAVITY_M_S2, AircraftState, AirframeParams
from sim_bridge.endpoint import Emulator
from sim_bridge.fleet import vehicle_pose

START = AircraftState(0.0, 0.0, 0.0, 100.0, 0.0, 25.0, bank_rad=math.radians(30.0))


def test_jsbsim_with_a_turn_rate_ratio_is_refused() -> None:
    with pytest.raises(ValueError, match="kinematic aircraft only"):
        make_dynamics("jsbsim", START, AirframeParams(turn_rate_ratio=0.7), 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="kinematic aircraft only"):
        EmulatorConfig(dynamics="jsbsim", turn_rate_ratio=0.7)
    assert EmulatorConfig(dynamics="jsbsim").turn_rate_ratio == 1.0


def test_the_emulator_config_checks_the_ratio() -> None:
    for bad in (0.2, 1.6, math.nan):
        with pytest.raises(ValueError, match="turn_rate_ratio"):
            EmulatorConfig(turn_rate_ratio=bad)


def test_sim_bridge_turn_ratio_reaches_every_vehicles_airframe() -> None:
    args = build_parser().parse_args(["--turn-ratio", "0.7", "--vehicles", "2",
                                      "--listen", "udpin://127.0.0.1:0"])
    config = config_from_args(args)
    assert config.turn_rate_ratio == 0.7
    emu = Emulator(config)  # vehicles are built here; sockets open only on start()
    spec = emu.scenario.vehicles[0]
    for handle in emu.vehicles.values():
        sim = handle.sim
        assert sim.airframe.turn_rate_ratio == 0.7
        assert sim.airframe.bank_limit_rad == pytest.approx(math.radians(65.0))
        assert isinstance(sim.dynamics, KinematicDynamics)
        assert sim.dynamics.airframe.turn_rate_ratio == 0.7
    # Starting on its loiter circle, the aircraft banks for the turn it really flies.
    s = emu.vehicles[1].state
    assert s.turn_rate_ratio == 0.7
    assert s.heading_rate_rad_s == pytest.approx(spec.airspeed_m_s / spec.loiter_radius_m,
                                                 rel=1e-12)


def test_sim_bridge_defaults_to_the_coordinated_turn() -> None:
    emu = Emulator(config_from_args(build_parser().parse_args(["--listen",
                                                               "udpin://127.0.0.1:0"])))
    assert emu.vehicles[1].sim.airframe.turn_rate_ratio == 1.0


@pytest.mark.parametrize("value", ["0.2", "1.6", "nan", "fast"])
def test_bad_turn_ratios_are_argparse_errors(value: str,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--turn-ratio", value, "--duration", "1"])
    assert exc.value.code == 2
    assert "--turn-ratio" in capsys.readouterr().err


def test_sim_bridge_refuses_the_ratio_on_the_six_dof_aircraft(
        capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--dynamics", "jsbsim", "--turn-ratio", "0.7", "--duration", "1"]) == 2
    assert "kinematic aircraft only" in capsys.readouterr().err


def test_attitude_and_the_camera_pose_report_the_turn_flown() -> None:
    airframe = AirframeParams(bank_limit_rad=math.radians(65.0), turn_rate_ratio=0.7)
    v = SimVehicle(1, "ardupilot", START, airframe=airframe)
    v.step(0.0, 0.02, (0.0, 0.0))
    s = v.state
    flown = 0.7 * GRAVITY_M_S2 * math.tan(s.bank_rad) / s.airspeed_m_s
    assert s.heading_rate_rad_s == pytest.approx(flown, rel=1e-12)
    att = v.telemetry.attitude(s, 0.02)
    assert att.yawspeed == pytest.approx(flown, rel=1e-12)
    assert vehicle_pose(v, 0.02).yaw_rate_rad_s == pytest.approx(flown, rel=1e-12)
