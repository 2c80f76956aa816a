"""The pilot's override, kept in a small file so that it survives a restart.

When the pilot (or the autopilot's own failsafe) takes the vehicle out of
GUIDED/OFFBOARD, the safety supervisor never asks for it again; that decision
must not end with the process. The loop writes it here the moment it is taken
and removes the file when the pilot hands control back; a daemon that starts
and finds it comes up in OVERRIDE (docs/mavlink.md, "The safety supervisor").

The file is one JSON object, ``{"override": true, "mode": "LOITER"}``, written
to a temporary file in the same folder, flushed to disk and renamed over the
old one, so a kill at any moment leaves the old file or the new one, never a
torn one. A file that exists but cannot be read or parsed counts as an
override: the safe reading of a decision we cannot read.
"""

from __future__ import annotations

import contextlib
import json
import os
from dataclasses import dataclass
from pathlib import Path

STATE_NAME = "engage.state"


@dataclass(frozen=True, slots=True)
class Restored:
    override: bool
    mode: str = ""
    problem: str = ""  # why the file could not be read (then override is True)


def state_path(state_file: str, record_directory: str) -> Path | None:
    """Where the override is kept: ``state_file``, else in ``record_directory``, else nowhere."""
    if state_file:
        return Path(state_file)
    if record_directory:
        return Path(record_directory) / STATE_NAME
    return None


class OverrideStore:
    """Read, write and clear the override file (``path`` None: nothing is kept)."""

    def __init__(self, path: Path | None) -> None:
        self.path = path

    def load(self) -> Restored:
        if self.path is None:
            return Restored(False)
        try:
            text = self.path.read_text()
        except FileNotFoundError:
            return Restored(False)
        except OSError as exc:
            return Restored(True, problem=f"cannot read ({exc.strerror})")
        try:
            data = json.loads(text)
        except ValueError:
            return Restored(True, problem="not JSON")
        if not isinstance(data, dict) or not isinstance(data.get("override"), bool):
            return Restored(True, problem="no override field")
        return Restored(data["override"], str(data.get("mode", "")))

    def save(self, mode: str) -> None:
        """The pilot took over in ``mode``: written atomically and flushed to disk."""
        if self.path is None:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.tmp")
        with tmp.open("w") as f:
            json.dump({"override": True, "mode": mode}, f)
            f.write("\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, self.path)
        self._sync_folder()

    def clear(self) -> None:
        """The pilot handed control back."""
        if self.path is None:
            return
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()
        self._sync_folder()

    def _sync_folder(self) -> None:
        assert self.path is not None
        with contextlib.suppress(OSError):
            fd = os.open(self.path.parent, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)


__all__ = ["STATE_NAME", "OverrideStore", "Restored", "state_path"]
