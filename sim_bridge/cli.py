"""``sim-bridge``: run the MAVLink fixed-wing emulator from the command line.

Examples::

    sim-bridge                                        # one ArduPlane loitering, udpin :14550
    sim-bridge --scenario paper-5.4 --personality px4 --listen udpin://0.0.0.0:14540
    sim-bridge --scenario my.toml --vehicles 3 --connect udpout://127.0.0.1:14550 \\
        --speedup 10 --duration 600 --truth out/truth.jsonl
    sim-bridge --listen tcpout://127.0.0.1:5760       # reach a client listening (tcpin://)
    sim-bridge --listen serial:///dev/ttyUSB0:57600   # one vehicle on a serial port
    sim-bridge --sensor camera                        # a gimbal camera instead (comps 100, 154)
    sim-bridge --sensor cooperative                   # the target is MAVLink system 200
    sim-bridge --turn-ratio 0.7                       # turns at 0.7 g tan(bank)/V, as measured

Vehicle i (1-based) is MAVLink system i, on PORT + i - 1 (listen, and connect
unless --connect-same-port). On start, one line per vehicle is printed:
``vehicle 1 sysid 1 udpin://127.0.0.1:14550`` (the bound address).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import logging
import signal
import sys
from collections.abc import Sequence
from pathlib import Path

from sim_bridge.autopilot.telemetry import DEFAULT_EPOCH_S
from sim_bridge.dynamics.fixed_wing import turn_ratio_arg
from sim_bridge.endpoint import Emulator, EmulatorConfig
from sim_bridge.scenario import PRESETS, SENSOR_KINDS, load_scenario
from sim_bridge.transport import Signing


def _param(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    try:
        return name.strip().upper(), float(value)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"{name}: {value!r} is not a number") from exc


def _version_text() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        v = version("companion")  # sim_bridge ships in the companion distribution
    except PackageNotFoundError:
        v = "not installed"
    return f"%(prog)s {v} (pymavlink {version('pymavlink')}, Python {sys.version.split()[0]})"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="sim-bridge",
        description="A pure-Python MAVLink fixed-wing emulator (ArduPlane or PX4 personality) "
                    "with a ground target, a target sensor (range-bearing, gimbal camera, "
                    "geolocating camera, or the target's own GNSS) and wind.",
        epilog="Vehicle i is MAVLink system i: autopilot component 1, target sensor component "
               "100 (TARGET_RELATIVE detections; with --sensor camera/geo the camera's "
               "tracking status, and the gimbal as component 154). Stamps come from "
               "simulated time.")
    p.add_argument("--version", action="version", version=_version_text())
    p.add_argument("--scenario", default="loiter", metavar="PRESET_OR_FILE",
                   help=f"a preset ({', '.join(PRESETS)}) or a TOML scenario file "
                        "(default: loiter)")
    p.add_argument("--personality", choices=("ardupilot", "px4"), default="ardupilot",
                   help="autopilot to mimic: ArduPlane or PX4 (default: ardupilot)")
    p.add_argument("--dynamics", choices=("kinematic", "jsbsim"), default="kinematic",
                   help="the aircraft: kinematic (a point mass with first-order lags, "
                        "fast) or jsbsim (the paper's UAV as a JSBSim 6-DOF airframe flown "
                        "by roll, energy and yaw loops) (default: kinematic)")
    p.add_argument("--turn-ratio", type=turn_ratio_arg, default=1.0, metavar="X",
                   help="heading rate flown per g tan(bank)/V (kinematic aircraft; default "
                        "1.0); an ArduPlane was measured at 0.7, in [0.3, 1.5]")
    p.add_argument("--sensor", choices=SENSOR_KINDS, default=None,
                   help="the target sensor, replacing the scenario's kind (its other [sensor] "
                        "fields stay): range_bearing (TARGET_RELATIVE from component 100), "
                        "camera (a gimbal camera with a tracker: CAMERA_TRACKING_IMAGE_STATUS "
                        "from 100, GIMBAL_DEVICE_ATTITUDE_STATUS from 154; point it with "
                        "MAV_CMD_DO_SET_ROI_LOCATION), geo (the camera also sends "
                        "CAMERA_TRACKING_GEO_STATUS), cooperative (the target is MAVLink system "
                        "200 sending GLOBAL_POSITION_INT, relayed on every vehicle link) "
                        "(default: the scenario's, range_bearing in every preset)")
    p.add_argument("--vehicles", type=int, default=None, metavar="N",
                   help="number of vehicles (default: the scenario's); extra ones copy the "
                        "last, 150 m east and 10 m higher each")
    p.add_argument("--listen", default=None, metavar="CONNECTION",
                   help="a MAVSDK 2 connection string: udpin://HOST:PORT, tcpin://HOST:PORT "
                        "(listen), udpout://HOST:PORT, tcpout://HOST:PORT (reach a listening "
                        "client) or serial:///dev/ttyX[:BAUD] (one vehicle); vehicle i on "
                        "PORT + i - 1 (default udpin://0.0.0.0:14550 when --connect is not "
                        "given)")
    p.add_argument("--connect", default=None, metavar="udpout://HOST:PORT",
                   help="send to a client listening there; vehicle i to PORT + i - 1")
    p.add_argument("--gcs", default=None, metavar="URL",
                   help="a second link per vehicle for a ground station (any --listen or "
                        "--connect form; vehicle i on PORT + i - 1), e.g. tcpin://0.0.0.0:5760 "
                        "as SITL's: the autopilot routes between its links, so the station "
                        "sees the companion's STATUSTEXT and heartbeats")
    p.add_argument("--connect-same-port", action="store_true",
                   help="with --connect, send every vehicle to PORT (one GCS for all)")
    p.add_argument("--speedup", type=float, default=1.0, metavar="X",
                   help="simulated seconds per wall second (default 1: real time)")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="stop after S simulated seconds (default: run until interrupted)")
    p.add_argument("--truth", default=None, metavar="PATH",
                   help="write the JSONL truth log of vehicles, target, detections and events")
    p.add_argument("--truth-rate", type=float, default=10.0, metavar="HZ",
                   help="state records per simulated second in the truth log (default 10)")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the sensor noise and wind gusts (default 0)")
    p.add_argument("--param", action="append", type=_param, default=[], metavar="NAME=VALUE",
                   help="set an autopilot parameter at start (repeatable), e.g. "
                        "GUIDED_TIMEOUT=2 or COM_OBL_RC_ACT=3")
    p.add_argument("--legacy-params", action="store_true",
                   help="ArduPlane before 4.5: LIM_ROLL_CD, TRIM_ARSPD_CM, ARSPD_FBW_*, and the "
                        "3 s GUIDED timeout hard-coded (no GUIDED_TIMEOUT)")
    p.add_argument("--epoch", type=float, default=DEFAULT_EPOCH_S, metavar="UNIX_S",
                   help="UNIX time of simulated t = 0, for time_usec and detection timestamps "
                        f"(default {DEFAULT_EPOCH_S:.0f}, 2026-01-01T00:00:00Z)")
    p.add_argument("--signing-passphrase", default=None, metavar="TEXT",
                   help="sign MAVLink 2 traffic with SHA-256(TEXT) as the key (as MAVProxy's "
                        "'signing setup' does) and refuse unsigned frames except RADIO_STATUS")
    p.add_argument("--signing-passphrase-file", default=None, metavar="PATH",
                   help="as --signing-passphrase, the passphrase being the file's first line "
                        "(kept off the command line)")
    p.add_argument("--physics-rate", type=float, default=50.0, metavar="HZ",
                   help="simulation steps per simulated second (default 50)")
    p.add_argument("--log-level", default="WARNING",
                   choices=("DEBUG", "INFO", "WARNING", "ERROR"), help="logging level")
    return p


async def _serve(emulator: Emulator, duration_s: float | None) -> int:
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(NotImplementedError, RuntimeError):
            loop.add_signal_handler(sig, stop.set)
    async with emulator as emu:
        for sysid, handle in emu.vehicles.items():
            for link in handle.links:
                host, port = link.local_address
                where = (link.spec.url() if link.spec.kind == "serial"
                         else f"{link.spec.kind}://{host}:{port}")
                print(f"vehicle {sysid} sysid {sysid} {where}"
                      + (f" -> {link.spec.host}:{link.spec.port}"
                         if link.spec.kind in ("udpout", "tcpout") else ""), flush=True)
        runner = asyncio.create_task(
            emu.run_for(duration_s) if duration_s is not None else stop.wait())
        stopper = asyncio.create_task(stop.wait())
        await asyncio.wait({runner, stopper}, return_when=asyncio.FIRST_COMPLETED)
        for task in (runner, stopper):
            task.cancel()
        s = emu.stats
        print(f"stopped at t={s.sim_time_s:.1f} s: {s.messages_in} messages in, "
              f"{s.bad_frames} bad frames, {s.messages_out} out", flush=True)
    return 0


def config_from_args(args: argparse.Namespace) -> EmulatorConfig:
    """The emulator's configuration from the parsed command line (ValueError, OSError)."""
    listen = args.listen
    if listen is None and args.connect is None:
        listen = "udpin://0.0.0.0:14550"
    scenario = load_scenario(args.scenario)
    passphrase = args.signing_passphrase
    if args.signing_passphrase_file:
        if passphrase:
            raise ValueError("--signing-passphrase and --signing-passphrase-file: one")
        lines = Path(args.signing_passphrase_file).read_text().splitlines()
        passphrase = lines[0].strip() if lines else ""
        if not passphrase:
            raise ValueError(f"{args.signing_passphrase_file}: the first line is empty")
    return EmulatorConfig(
        scenario=scenario, personality=args.personality, vehicles=args.vehicles,
        speedup=args.speedup, listen=listen, connect=args.connect,
        connect_same_port=args.connect_same_port, gcs=args.gcs, seed=args.seed,
        params=dict(args.param),
        truth_path=args.truth, truth_rate_hz=args.truth_rate,
        physics_rate_hz=args.physics_rate, legacy_params=args.legacy_params,
        epoch_s=args.epoch, dynamics=args.dynamics, turn_rate_ratio=args.turn_ratio,
        sensor_kind=args.sensor,
        signing_key=(Signing.from_passphrase(passphrase).secret_key
                     if passphrase else None))


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=args.log_level, format="%(levelname)s %(name)s: %(message)s")
    try:
        config = config_from_args(args)
        if args.duration is not None and not args.duration > 0:
            raise ValueError("--duration must be > 0")
        emulator = Emulator(config)
    except (ValueError, OSError) as exc:
        print(f"sim-bridge: {exc}", file=sys.stderr)
        return 2
    try:
        return asyncio.run(_serve(emulator, args.duration))
    except OSError as exc:
        print(f"sim-bridge: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    raise SystemExit(main())
