"""What the settings ask of this host, checked before the daemon flies (and by ``--check``).

The settings loader checks each value on its own (a range, a format); whether
the folders can be written, the files read and the CPUs exist depends on the
machine, so it is checked here, once, with every problem reported: one line
each, starting with the setting's dotted name. ``companion run`` prints them
and exits 2 before it opens any link, under ``--check`` and at start alike.

The folder checks create what is missing and a probe file in it, then remove
both again: the permission bits alone say nothing when running as root (or
under ``/proc``, which no one can write).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

from companion.service.engage_state import state_path
from companion.service.realtime import parse_cpu_list
from companion.service.settings import Settings


def folder_problem(folder: Path) -> str | None:
    """Why files cannot be created in ``folder`` (made if missing), or None if they can."""
    missing: list[Path] = []
    p = folder
    while not p.exists():
        missing.append(p)
        if p.parent == p:
            break
        p = p.parent
    if p.exists() and not p.is_dir():
        return f"{p} is not a folder"
    created: list[Path] = []
    try:
        for m in reversed(missing):
            m.mkdir()
            created.append(m)
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        return f"cannot create files there ({exc.strerror or exc})"
    finally:
        for m in reversed(created):
            with contextlib.suppress(OSError):
                m.rmdir()
    return None


def readable_problem(path: Path) -> str | None:
    try:
        with path.open("rb") as f:
            f.read(1)
    except OSError as exc:
        return f"cannot read ({exc.strerror or exc})"
    return None


def host_cpus() -> frozenset[int]:
    """The CPUs this process may run on (its affinity mask: what the host offers it)."""
    if hasattr(os, "sched_getaffinity"):
        return frozenset(os.sched_getaffinity(0))
    return frozenset(range(os.cpu_count() or 1))


def _cpu_text(cpus: frozenset[int]) -> str:
    """The kernel's list format of a set of CPUs ("0-1,4")."""
    runs: list[str] = []
    for c in sorted(cpus):
        if runs and int(runs[-1].split("-")[-1]) == c - 1:
            runs[-1] = f"{runs[-1].split('-')[0]}-{c}"
        else:
            runs.append(str(c))
    return ",".join(runs)


def host_problems(settings: Settings, available_cpus: frozenset[int] | None = None) -> list[str]:
    """One line per setting this host cannot honour (empty: all can be)."""
    out: list[str] = []
    rec, eng = settings.record, settings.engage

    def folder(name: str, value: str, where: Path) -> None:
        why = folder_problem(where)
        if why is not None:
            out.append(f"{name} = {value!r}: {why}")

    if rec.directory and (rec.tlog or rec.jsonl):
        folder("record.directory", rec.directory, Path(rec.directory))
    keep = state_path(eng.state_file, rec.directory)
    if keep is not None:
        # The override file is replaced by a rename: its folder must take new files.
        name, value = (("engage.state_file", eng.state_file) if eng.state_file
                       else ("record.directory", rec.directory))
        if keep.is_dir():
            out.append(f"{name} = {value!r}: {keep} is a folder, not the override file")
        elif keep.exists() and (why := readable_problem(keep)) is not None:
            out.append(f"{name} = {value!r}: the override file {keep}: {why}")
        elif eng.state_file or not (rec.tlog or rec.jsonl):
            folder(name, value, keep.parent)
    if settings.status.alive_file:
        folder("status.alive_file", settings.status.alive_file,
               Path(settings.status.alive_file).parent)
    key_file = settings.vehicle.signing_passphrase_file
    if key_file and (why := readable_problem(Path(key_file))) is not None:
        out.append(f"vehicle.signing_passphrase_file = {key_file!r}: {why}")
    sw = settings.swarm
    if sw.enabled:
        for key in ("password_file", "tls_ca_file", "tls_cert_file", "tls_key_file"):
            value = getattr(sw, key)
            why = readable_problem(Path(value)) if value else None
            if why is not None:
                out.append(f"swarm.{key} = {value!r}: {why}")
    cpus = parse_cpu_list(settings.realtime.cpu_affinity)
    have = host_cpus() if available_cpus is None else available_cpus
    if cpus - have:
        out.append(f"realtime.cpu_affinity = {settings.realtime.cpu_affinity!r}: CPUs "
                   f"{_cpu_text(cpus - have)} are not available here (this process may run "
                   f"on {_cpu_text(have)})")
    return out


__all__ = ["folder_problem", "host_cpus", "host_problems"]
