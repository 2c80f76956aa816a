"""A private Mosquitto broker for the demo and the tests.

Starts the system's ``mosquitto`` (Debian package ``mosquitto``) on a loopback
port with its own configuration: no anonymous access, a password file made
with ``mosquitto_passwd``, and an ACL under which each companion (user name =
its UAV id) reads the whole swarm and writes only below its own
``companion/v1/<swarm>/<uav_id>/``. The same files are what an integrator
deploys on a real broker (see the README).
"""

from __future__ import annotations

import getpass
import shutil
import socket
import subprocess
import tempfile
import time
from collections.abc import Mapping
from pathlib import Path
from types import TracebackType

ACL = """\
# Every authenticated companion reads the whole swarm tree...
pattern read companion/v1/#
# ...and writes only its own state, status and detections (user name = UAV id).
pattern write companion/v1/+/%u/#
"""


MAX_PACKET_BYTES = 16384  # twice payloads.MAX_PAYLOAD_BYTES: room for the topic and header


class BrokerUnavailableError(RuntimeError):
    """mosquitto is not installed or did not start."""


def free_tcp_port(host: str = "127.0.0.1") -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


class MosquittoBroker:
    """``with MosquittoBroker({"uav1": "pw1"}) as broker: broker.port``; stop/kill/start."""

    def __init__(self, users: Mapping[str, str], host: str = "127.0.0.1",
                 port: int | None = None, workdir: Path | None = None) -> None:
        exe = shutil.which("mosquitto") or (
            "/usr/sbin/mosquitto" if Path("/usr/sbin/mosquitto").exists() else None)
        passwd = shutil.which("mosquitto_passwd")
        if exe is None or passwd is None:
            raise BrokerUnavailableError(
                "mosquitto not found: install the Debian package 'mosquitto' "
                "(make test and .ci/run do so when run as root)")
        self.exe, self._passwd_exe = exe, passwd
        self.host = host
        self.port = port or free_tcp_port(host)
        self._tmp: tempfile.TemporaryDirectory[str] | None = None
        if workdir is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="companion-mosquitto-")
            workdir = Path(self._tmp.name)
        self.workdir = workdir
        self.users = dict(users)
        self._proc: subprocess.Popen[bytes] | None = None
        self._write_config()

    def _write_config(self) -> None:
        pw = self.workdir / "passwd"
        pw.write_text("")
        for user, password in self.users.items():
            subprocess.run([self._passwd_exe, "-b", str(pw), user, password], check=True,
                           capture_output=True)
        pw.chmod(0o600)
        acl = self.workdir / "acl"
        acl.write_text(ACL)
        acl.chmod(0o600)
        self.config_path = self.workdir / "mosquitto.conf"
        self.config_path.write_text(
            # Keep the invoking user: as root, mosquitto would otherwise drop to
            # user "mosquitto", which cannot read this private folder.
            f"user {getpass.getuser()}\n"
            f"per_listener_settings true\n"
            f"listener {self.port} {self.host}\n"
            f"allow_anonymous false\n"
            f"password_file {pw}\n"
            f"acl_file {acl}\n"
            # Refuse (and disconnect) a client sending a packet larger than any payload a
            # companion accepts plus the topic and header, before it reaches the swarm.
            f"max_packet_size {MAX_PACKET_BYTES}\n"
            f"persistence false\n"
            f"log_dest file {self.workdir / 'mosquitto.log'}\n"
            f"log_type error\nlog_type warning\nlog_type notice\n"
        )

    @property
    def running(self) -> bool:
        return self._proc is not None and self._proc.poll() is None

    def start(self, timeout_s: float = 5.0) -> None:
        if self.running:
            return
        self._proc = subprocess.Popen([self.exe, "-c", str(self.config_path)],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self._proc.poll() is not None:
                err = self._proc.stderr.read().decode() if self._proc.stderr else ""
                raise BrokerUnavailableError(f"mosquitto exited: {err.strip()}")
            try:
                with socket.create_connection((self.host, self.port), timeout=0.2):
                    return
            except OSError:
                time.sleep(0.02)
        self.stop()
        raise BrokerUnavailableError(f"mosquitto did not listen on {self.host}:{self.port}")

    def stop(self) -> None:
        """Stop the broker gracefully (clients see a disconnect)."""
        if self._proc is not None:
            self._proc.terminate()
            try:
                self._proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
            if self._proc.stderr:
                self._proc.stderr.close()
            self._proc = None

    def kill(self) -> None:
        """Kill the broker abruptly, as a crash or a pulled cable would."""
        if self._proc is not None:
            self._proc.kill()
            self._proc.wait()
            if self._proc.stderr:
                self._proc.stderr.close()
            self._proc = None

    def __enter__(self) -> MosquittoBroker:
        self.start()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.stop()
        if self._tmp is not None:
            self._tmp.cleanup()
