"""Host settings for low event-to-command latency (settings ``[realtime]``).

The service's own work per event is a fraction of a millisecond; what decides
the tail on a companion computer is the host: an idle core that has gone into a
deep idle state (or, in a virtual machine, a halted vCPU) takes milliseconds to
wake up for the next datagram, a daemon that shares its core waits behind
other processes, and code pages that were not touched for a while may have
been paged out. The three standard remedies of real-time Linux, each optional
and held only while the daemon runs:

- ``cpu_latency_us``: a PM QoS request on ``/dev/cpu_dma_latency`` (the kernel's
  ``Documentation/power/pm_qos_interface.rst``; what ``cyclictest`` holds): the
  CPU idle governor keeps to idle states whose exit latency is within it, 0
  meaning poll. The request lasts while the file stays open and is dropped by
  the kernel when the process exits, however it exits. It costs power: idle
  cores stay awake.
- ``sched_priority``: ``SCHED_FIFO`` at that priority (1..99) for the daemon's
  main thread (the asyncio loop, and threads it starts later), so a runnable
  service preempts ordinary processes.
- ``lock_memory``: ``mlockall(MCL_CURRENT | MCL_FUTURE)``, so no page of the
  daemon is reclaimed and faulted back in on the command path.
- ``cpu_affinity``: the CPUs the daemon may run on (``sched_setaffinity``).
  On one CPU it keeps its caches and is woken on the CPU that takes the link's
  interrupt when that interrupt is steered there too (``/proc/irq/N/smp_affinity``),
  with no inter-processor wake-up in between; it needs no privilege.

Each needs privileges (root, or CAP_SYS_NICE / CAP_IPC_LOCK and write access to
``/dev/cpu_dma_latency``). One that cannot be applied is logged with the reason
and the daemon flies on without it: a latency aid is never a reason not to fly.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import errno
import os
import struct
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType

PM_QOS_DEVICE = Path("/dev/cpu_dma_latency")
MCL_CURRENT = 1
MCL_FUTURE = 2


@dataclass(frozen=True, slots=True)
class RealtimeRequest:
    """What to ask of the host; -1 / 0 / False leave that aid off."""

    cpu_latency_us: int = -1
    sched_priority: int = 0
    lock_memory: bool = False
    cpu_affinity: frozenset[int] = frozenset()


@dataclass(slots=True)
class RealtimeStatus:
    """What was applied, and why the rest was not (aid name -> reason)."""

    applied: list[str] = field(default_factory=list)
    refused: dict[str, str] = field(default_factory=dict)


def _reason(exc: OSError) -> str:
    name = errno.errorcode.get(exc.errno or 0, "")
    return f"{exc.strerror or exc}{f' ({name})' if name else ''}"


def read_cpu_latency_us(device: Path = PM_QOS_DEVICE) -> int:
    """The kernel's current aggregate CPU latency target in us (reading the PM QoS file)."""
    with device.open("rb") as f:
        data = f.read(4)
    return int(struct.unpack("i", data)[0])


class RealtimeHold:
    """Context manager: apply a :class:`RealtimeRequest` on entry, release it on exit.

    The PM QoS request and the memory lock are released on exit; the scheduling
    policy is put back to what it was.
    """

    def __init__(self, request: RealtimeRequest, device: Path = PM_QOS_DEVICE) -> None:
        self.request = request
        self.device = device
        self.status = RealtimeStatus()
        self._qos_fd: int | None = None
        self._old_sched: tuple[int, int] | None = None
        self._old_affinity: set[int] | None = None
        self._locked = False

    def __enter__(self) -> RealtimeHold:
        return self.acquire()

    def acquire(self) -> RealtimeHold:
        """Apply the request (what the host refuses is noted in ``status``)."""
        r = self.request
        if r.cpu_latency_us >= 0:
            self._hold_cpu_latency(r.cpu_latency_us)
        if r.sched_priority > 0:
            self._set_fifo(r.sched_priority)
        if r.lock_memory:
            self._lock_memory()
        if r.cpu_affinity:
            self._pin(r.cpu_affinity)
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.release()

    def release(self) -> None:
        if self._qos_fd is not None:
            os.close(self._qos_fd)
            self._qos_fd = None
        if self._old_sched is not None:
            policy, prio = self._old_sched
            with contextlib.suppress(OSError):  # leaving SCHED_FIFO fails only if never had
                os.sched_setscheduler(0, policy, os.sched_param(prio))
            self._old_sched = None
        if self._locked:
            _libc().munlockall()
            self._locked = False
        if self._old_affinity is not None:
            os.sched_setaffinity(0, self._old_affinity)
            self._old_affinity = None

    def _hold_cpu_latency(self, us: int) -> None:
        try:
            fd = os.open(self.device, os.O_WRONLY)
        except OSError as exc:
            self.status.refused["cpu_latency_us"] = f"{self.device}: {_reason(exc)}"
            return
        try:
            os.write(fd, struct.pack("i", us))
        except OSError as exc:
            os.close(fd)
            self.status.refused["cpu_latency_us"] = f"{self.device}: {_reason(exc)}"
            return
        self._qos_fd = fd
        self.status.applied.append(f"cpu_latency_us={us}")

    def _set_fifo(self, priority: int) -> None:
        if not hasattr(os, "sched_setscheduler"):
            self.status.refused["sched_priority"] = "SCHED_FIFO is not available here"
            return
        old = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        except OSError as exc:
            self.status.refused["sched_priority"] = f"SCHED_FIFO {priority}: {_reason(exc)}"
            return
        self._old_sched = old
        self.status.applied.append(f"sched_priority={priority}")

    def _pin(self, cpus: frozenset[int]) -> None:
        old = os.sched_getaffinity(0)
        try:
            os.sched_setaffinity(0, cpus)
        except OSError as exc:
            listed = ",".join(map(str, sorted(cpus)))
            self.status.refused["cpu_affinity"] = f"CPUs {listed}: {_reason(exc)}"
            return
        self._old_affinity = old
        # The kernel keeps the CPUs of the set it has and drops the rest without an error.
        got = os.sched_getaffinity(0)
        if got != cpus:
            os.sched_setaffinity(0, old)
            self._old_affinity = None
            missing = ",".join(map(str, sorted(cpus - got)))
            self.status.refused["cpu_affinity"] = f"CPUs {missing}: not on this host"
            return
        self.status.applied.append(f"cpu_affinity={','.join(map(str, sorted(cpus)))}")

    def _lock_memory(self) -> None:
        libc = _libc()
        if libc.mlockall(MCL_CURRENT | MCL_FUTURE) != 0:
            err = ctypes.get_errno()
            reason = _reason(OSError(err, os.strerror(err)))
            self.status.refused["lock_memory"] = f"mlockall: {reason}"
            return
        self._locked = True
        self.status.applied.append("lock_memory")


def parse_cpu_list(text: str) -> frozenset[int]:
    """CPUs from the kernel's list format (``"1"``, ``"0,2-3"``); ValueError if malformed."""
    cpus: set[int] = set()
    for part in filter(None, (p.strip() for p in text.split(","))):
        lo, dash, hi = part.partition("-")
        first, last = int(lo), int(hi) if dash else int(lo)
        if not 0 <= first <= last < 4096:
            raise ValueError(f"bad CPU range {part!r}")
        cpus.update(range(first, last + 1))
    return frozenset(cpus)


def _libc() -> ctypes.CDLL:
    return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)


__all__ = ["PM_QOS_DEVICE", "RealtimeHold", "RealtimeRequest", "RealtimeStatus",
           "parse_cpu_list", "read_cpu_latency_us"]
