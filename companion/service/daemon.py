"""``companion run --config companion.toml``: the onboard tracking daemon.

Loads and validates the settings (a bad one stops the daemon before it opens
any link, naming the setting and why; so does one this host cannot honour, a
record folder it cannot write or a CPU it does not have, each on its own line:
:mod:`companion.service.preflight`), configures structured logging, opens
the MAVLink link and runs the tracking service on the monotonic wall clock
until SIGINT or SIGTERM, holding the ``[realtime]`` host aids while it runs
(an aid the host refuses is logged and the daemon flies on). SIGINT or
SIGTERM stops it within ``SHUTDOWN_BOUND_S`` in every state, with the flight
record flushed and closed. The pilot's override is kept in ``engage.state_file``
(default ``engage.state`` in ``record.directory``) and read back at start, so a
restarted daemon never asks again for a mode the pilot left. Under systemd
(``Type=notify``) it reports READY and pings the watchdog from its loop
(:mod:`companion.service.watchdog`); in a container the loop renews
``status.alive_file`` for the image's healthcheck.
With ``--live HOST:PORT`` (or ``[live]``) it also serves the live view, a web
page of the aircraft, the estimate and the status (docs/live.md).
Exit codes: 0 stopped cleanly, 2 bad settings (or a record folder that could not be
made), 1 the link could not be opened.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import logging
import math
import signal
import sys
import time
from pathlib import Path
from typing import Any

from companion.adapters.aio import run_bounded, stop_tasks
from companion.service.clock import MonotonicClock
from companion.service.engage_state import OverrideStore, state_path
from companion.service.logs import configure_logging, log_event
from companion.service.preflight import host_problems
from companion.service.realtime import (
    RealtimeHold,
    RealtimeRequest,
    RealtimeStatus,
    parse_cpu_list,
)
from companion.service.settings import Settings, SettingsError, load_settings, with_overrides
from companion.service.watchdog import AliveFile, SystemdNotifier

LOG = logging.getLogger("companion.daemon")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", type=Path, default=None,
                        help="TOML settings file (see examples/companion.toml); "
                             "without it every setting takes its default")
    parser.add_argument("--connection", default=None,
                        help="override vehicle.connection (MAVSDK 2's forms), e.g. "
                             "udpin://0.0.0.0:14550, tcpout://127.0.0.1:5760, "
                             "serial:///dev/ttyAMA0:921600")
    parser.add_argument("--record", type=Path, default=None,
                        help="override record.directory (flight.tlog + ticks.jsonl)")
    parser.add_argument("--duration", type=float, default=None,
                        help="stop after this many seconds (default: run until signalled)")
    parser.add_argument("--wait-for-link", action="store_true",
                        help="keep retrying when the link cannot be opened at start "
                             "(e.g. a TCP autopilot not up yet); a link lost later is "
                             "always reopened")
    parser.add_argument("--check", action="store_true",
                        help="validate the settings, print them and exit")
    parser.add_argument("--live", type=_live_address, default=None, metavar="HOST:PORT",
                        help="serve the live view (a web page of the aircraft, the estimate "
                             "and the status) on HOST:PORT, or 127.0.0.1 with :PORT or PORT; "
                             "port 0: any free one, logged (overrides [live]; docs/live.md)")


def _live_address(text: str) -> tuple[str, int]:
    from companion.adapters.live.address import AddressError, parse_address

    try:
        return parse_address(text)
    except AddressError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from exc


def build_settings(args: argparse.Namespace) -> Settings:
    settings = load_settings(args.config) if args.config is not None else Settings()
    vehicle: dict[str, Any] = {}
    record: dict[str, Any] = {}
    if args.connection:
        vehicle["connection"] = args.connection
    if args.record is not None:
        record["directory"] = str(args.record)
    live: dict[str, Any] = {}
    if getattr(args, "live", None) is not None:
        live = {"enabled": True, "host": args.live[0], "port": args.live[1]}
    if vehicle or record or live:
        settings = with_overrides(settings, vehicle=vehicle, record=record, live=live)
    return settings


RECONNECT_S = 2.0
STOP_GRACE_S = 0.5  # a signalled loop ends at its next wake; a link still opening, not
# The shutdown bound (examples/companion.service's TimeoutStopSec is matched to it): the
# grace above, the swarm's and the link's bounded stops (adapters.aio), the live view's
# (milliseconds; bounded at 0.5 s) and the close.
SHUTDOWN_BOUND_S = 2.0


async def run_service(settings: Settings, duration_s: float | None = None,
                      reconnect: bool = False) -> int:
    """Run the service until signalled (or ``duration_s``); reopen a link that drops.

    A link that cannot be opened at all is an error (exit 1) unless ``reconnect``
    (``--wait-for-link``), which keeps retrying every ``RECONNECT_S``. Under
    systemd the daemon reports READY and pings the watchdog from its loop.
    """
    from companion.service.loop import TrackingService
    from companion.service.recorder import FlightRecorder

    clock = MonotonicClock()
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(NotImplementedError, RuntimeError):
            loop.add_signal_handler(sig, stop.set)
    recorder = None
    rec = settings.record
    if rec.directory and (rec.tlog or rec.jsonl):
        folder = Path(rec.directory) / time.strftime("%Y%m%d-%H%M%S")
        try:
            recorder = FlightRecorder(folder, clock.now_s(), tlog=rec.tlog, jsonl=rec.jsonl)
        except OSError as exc:  # checked at start; the host may have changed since
            log_event(LOG, "record_failed", logging.ERROR, directory=str(folder),
                      reason=str(exc))
            return 2
        log_event(LOG, "recording", directory=str(folder))
    keep = state_path(settings.engage.state_file, rec.directory)
    if keep is None and settings.engage.auto_engage:
        log_event(LOG, "override_in_memory", logging.WARNING,
                  reason="no engage.state_file or record.directory: a pilot override "
                         "does not survive a restart")
    service = TrackingService(settings, clock, recorder=recorder,
                              override_store=OverrideStore(keep))
    notifier = SystemdNotifier()
    alive_file = AliveFile(settings.status.alive_file)

    def alive(t_s: float) -> None:
        notifier.alive(t_s)
        alive_file.alive(t_s)

    service.on_alive = alive
    end = clock.now_s() + duration_s if duration_s is not None else math.inf
    opened = False
    hold = RealtimeHold(realtime_request(settings))
    live = None
    try:
        log_realtime(hold.acquire().status)
        live = await start_live_view(settings, service)
        notifier.ready(f"connecting to {settings.vehicle.connection}")
        # The outer loop owns the reconnect policy: a TCP autopilot that restarts or a
        # serial adapter that is replugged is reopened; the track and the supervisor
        # (which has stopped commanding on the heartbeat timeout) carry over.
        while not stop.is_set() and clock.now_s() < end:
            alive(clock.now_s())
            try:
                await run_until_stopped(service, None if math.isinf(end)
                                        else end - clock.now_s(), stop)
                opened = True
            except OSError as exc:
                log_event(LOG, "link_failed", logging.ERROR,
                          connection=settings.vehicle.connection, reason=str(exc))
                if not opened and not reconnect:
                    return 1
            if stop.is_set() or clock.now_s() >= end:
                break
            alive(clock.now_s())
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(stop.wait(), RECONNECT_S)
            log_event(LOG, "reconnecting", connection=settings.vehicle.connection)
    finally:
        notifier.status("stopping")
        if live is not None:
            await live.close()
        notifier.close()
        hold.release()
        if recorder is not None:
            recorder.close()
    return 0


async def run_until_stopped(service: Any, duration_s: float | None,
                            stop: asyncio.Event) -> None:
    """``service.run`` that ends soon after ``stop`` whatever it is doing.

    The loop sees ``stop`` at its next wake (a tick period); a link still opening
    (a TCP connect, bounded at 3 s) does not, so after ``STOP_GRACE_S`` it is
    cancelled, with the bounded stop of :func:`stop_tasks`.
    """
    task = asyncio.create_task(service.run(duration_s, stop))
    stopper = asyncio.create_task(stop.wait())
    try:
        await asyncio.wait({task, stopper}, return_when=asyncio.FIRST_COMPLETED)
        if not task.done():
            await asyncio.wait({task}, timeout=STOP_GRACE_S)
    finally:
        await stop_tasks([t for t in (task, stopper) if not t.done()], what="service")
    if not task.cancelled():
        task.result()  # the link's OSError to the reconnect policy


async def start_live_view(settings: Settings, service: Any) -> Any:
    """The ``[live]`` view of ``service`` when enabled (None otherwise, or if it cannot bind).

    A ground-test aid: a port already taken is logged and the daemon flies on.
    """
    if not settings.live.enabled:
        return None
    from companion.service.live import LiveView, start_live

    try:
        return await start_live(LiveView([service], source="companion run"),
                                settings.live.host, settings.live.port)
    except OSError as exc:
        log_event(LOG, "live_view_failed", logging.ERROR, host=settings.live.host,
                  port=settings.live.port, reason=str(exc))
        return None


def realtime_request(settings: Settings) -> RealtimeRequest:
    r = settings.realtime
    return RealtimeRequest(r.cpu_latency_us, r.sched_priority, r.lock_memory,
                           parse_cpu_list(r.cpu_affinity))


def log_realtime(status: RealtimeStatus) -> None:
    for aid in status.applied:
        log_event(LOG, "realtime", applied=aid)
    for aid, reason in status.refused.items():
        log_event(LOG, "realtime_refused", logging.WARNING, setting=f"realtime.{aid}",
                  reason=reason)


def main(args: argparse.Namespace) -> int:
    try:
        settings = build_settings(args)
    except SettingsError as exc:
        print(f"companion run: {exc}", file=sys.stderr)
        return 2
    problems = host_problems(settings)
    for problem in problems:
        print(f"companion run: {problem}", file=sys.stderr)
    if problems:
        return 2
    configure_logging(settings.log.format, settings.log.level)
    if args.check:
        from dataclasses import asdict
        for section, values in asdict(settings).items():
            for key, value in values.items():
                if (section, key) == ("swarm", "password") and value:
                    value = "***"  # never echo a secret
                print(f"{section}.{key} = {value!r}")
        return 0
    return run_bounded(run_service(settings, args.duration, args.wait_for_link))
