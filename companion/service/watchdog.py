"""The systemd service protocol: READY once running, WATCHDOG pings from the loop itself.

Under a unit with ``Type=notify`` and ``WatchdogSec=`` systemd sets
``NOTIFY_SOCKET`` and ``WATCHDOG_USEC``; the daemon says READY=1 when its loop
starts and pings WATCHDOG=1 every half period. The pings come from the loop's
own iterations (``alive``), not from a thread or a task of their own: a loop
that stops turning, stuck in a computation or waiting on something that never
comes, stops pinging, and systemd restarts the service after ``WatchdogSec``.
Outside systemd (no ``NOTIFY_SOCKET``) every call does nothing. The protocol
itself is the ``systemd_watchdog`` package's; its own pacing reads the wall
clock, which a companion computer may step when it sets its time from GNSS,
so the pace here runs on the clock the loop gives.
"""

from __future__ import annotations

import logging
import math
import os
import socket
from collections.abc import Callable
from pathlib import Path

from systemd_watchdog.systemd_watchdog import WatchDog

from companion.service.logs import log_event

LOG = logging.getLogger("companion.daemon")


class SystemdNotifier:
    """sd_notify for the daemon (see the module docstring); a context manager."""

    def __init__(self) -> None:
        self._socket = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self._wd = WatchDog(sock=self._socket)
        self.enabled = self._wd.is_enabled
        usec = self._wd.timeout
        self.watchdog_s = usec / 1e6 if self.enabled and usec < 86_400_000_000 else math.inf
        self._next_ping_s = -math.inf
        self.pings = 0
        self._failed = False

    def __enter__(self) -> SystemdNotifier:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._socket.close()

    def ready(self, status: str = "") -> None:
        """The loop runs: systemd may consider the start complete."""
        self._send(self._wd.ready)
        if status:
            self.status(status)

    def status(self, text: str) -> None:
        """A one-line state for ``systemctl status``."""
        self._send(lambda: self._wd.status(text))

    def alive(self, t_s: float) -> None:
        """The loop turned at ``t_s``: ping when half the watchdog period has passed."""
        if not math.isfinite(self.watchdog_s) or t_s < self._next_ping_s:
            return
        self._next_ping_s = t_s + self.watchdog_s / 2.0
        if self._send(self._wd.notify):
            self.pings += 1

    def _send(self, call: Callable[[], None]) -> bool:
        if not self.enabled:
            return False
        try:
            call()
        except OSError as exc:  # systemd restarting, or the socket gone: fly on
            if not self._failed:
                self._failed = True
                log_event(LOG, "sd_notify_failed", logging.WARNING, reason=str(exc))
            return False
        return True


class AliveFile:
    """A file the loop touches as it turns: the liveness a container healthcheck reads.

    Where there is no systemd (a container), ``status.alive_file`` names a file
    whose modification time the loop's own iterations renew every
    ``period_s`` of the loop clock; a healthcheck compares it with the wall
    clock. As with the watchdog pings, a stuck loop stops renewing it. An empty
    path disables it; a file that cannot be written is logged once and the
    daemon flies on.
    """

    def __init__(self, path: str, period_s: float = 1.0) -> None:
        self.path = Path(path) if path else None
        self.period_s = period_s
        self._next_s = -math.inf
        self.touches = 0
        self._failed = False

    def alive(self, t_s: float) -> None:
        if self.path is None or t_s < self._next_s:
            return
        self._next_s = t_s + self.period_s
        try:
            self.path.touch()
            os.utime(self.path)
        except OSError as exc:
            if not self._failed:
                self._failed = True
                log_event(LOG, "alive_file_failed", logging.WARNING, path=str(self.path),
                          reason=str(exc))
            return
        self.touches += 1


__all__ = ["AliveFile", "SystemdNotifier"]
