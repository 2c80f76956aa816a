"""``[realtime]`` host aids: applied on the real kernel interfaces, released after, and a
refused aid is reported without stopping anything."""

from __future__ import annotations

import asyncio
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from companion.service import daemon
from companion.service.logs import configure_logging
from companion.service.realtime import (
    PM_QOS_DEVICE,
    RealtimeHold,
    RealtimeRequest,
    parse_cpu_list,
    read_cpu_latency_us,
)
from companion.service.settings import SettingsError, settings_from_dict

privileged = pytest.mark.skipif(
    os.geteuid() != 0 or not os.access(PM_QOS_DEVICE, os.W_OK),
    reason="needs root and a writable /dev/cpu_dma_latency")


def _locked_kib() -> int:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmLck:"):
            return int(line.split()[1])
    raise AssertionError("no VmLck in /proc/self/status")


@privileged
def test_cpu_latency_request_is_held_while_open_and_dropped_after() -> None:
    before = read_cpu_latency_us()
    want = min(before - 1, 37) if before > 0 else 0
    with RealtimeHold(RealtimeRequest(cpu_latency_us=want)) as hold:
        assert hold.status.applied == [f"cpu_latency_us={want}"]
        assert read_cpu_latency_us() <= want  # the kernel's aggregate honours ours
    assert read_cpu_latency_us() == before


@privileged
def test_fifo_priority_and_memory_lock_are_applied_then_put_back() -> None:
    policy = os.sched_getscheduler(0)
    with RealtimeHold(RealtimeRequest(sched_priority=5, lock_memory=True)) as hold:
        assert os.sched_getscheduler(0) == os.SCHED_FIFO
        assert os.sched_getparam(0).sched_priority == 5
        assert _locked_kib() > 1000  # the interpreter, numpy and all
        assert hold.status.refused == {}
    assert os.sched_getscheduler(0) == policy
    assert _locked_kib() == 0


def test_an_aid_the_host_refuses_is_reported_not_raised(tmp_path: Path) -> None:
    missing = tmp_path / "no_such_device"
    with RealtimeHold(RealtimeRequest(cpu_latency_us=0), device=missing) as hold:
        assert hold.status.applied == []
        assert str(missing) in hold.status.refused["cpu_latency_us"]
        assert "No such file" in hold.status.refused["cpu_latency_us"]


def test_nothing_is_asked_by_default() -> None:
    r = daemon.realtime_request(settings_from_dict({}))
    assert r == RealtimeRequest()
    with RealtimeHold(r) as hold:
        assert hold.status.applied == [] and hold.status.refused == {}


@pytest.mark.parametrize(("key", "value", "why"), [
    ("cpu_latency_us", -2, "must be -1 (off) or in 0..100000 us"),
    ("cpu_latency_us", 200_000, "must be -1 (off) or in 0..100000 us"),
    ("sched_priority", 100, "must be in 0..99"),
    ("cpu_affinity", "1-", "must be a CPU list such as '1' or '0,2-3'"),
    ("cpu_affinity", "3-1", "must be a CPU list such as '1' or '0,2-3'"),
    ("cpu_affinity", "x", "must be a CPU list such as '1' or '0,2-3'"),
])
def test_bad_realtime_settings_fail_with_their_name(key: str, value: object, why: str) -> None:
    with pytest.raises(SettingsError, match=re.escape(f"realtime.{key} = {value!r}: {why}")):
        settings_from_dict({"realtime": {key: value}})


def test_cpu_lists_read_as_the_kernel_writes_them() -> None:
    assert parse_cpu_list("") == frozenset()
    assert parse_cpu_list("1") == {1}
    assert parse_cpu_list("0,2-3") == {0, 2, 3}
    assert daemon.realtime_request(
        settings_from_dict({"realtime": {"cpu_affinity": "0"}})).cpu_affinity == {0}


def test_the_daemon_is_pinned_to_its_cpus_and_unpinned_after() -> None:
    cpus = os.sched_getaffinity(0)
    one = max(cpus)
    with RealtimeHold(RealtimeRequest(cpu_affinity=frozenset({one}))) as hold:
        assert os.sched_getaffinity(0) == {one}
        assert hold.status.applied == [f"cpu_affinity={one}"]
    assert os.sched_getaffinity(0) == cpus


def test_pinning_to_a_cpu_the_host_lacks_is_refused_and_leaves_affinity_alone() -> None:
    cpus = os.sched_getaffinity(0)
    with RealtimeHold(RealtimeRequest(cpu_affinity=frozenset({4095}))) as hold:
        assert "CPUs 4095: Invalid argument" in hold.status.refused["cpu_affinity"]
        assert os.sched_getaffinity(0) == cpus


@privileged
def test_the_daemon_holds_the_request_while_it_runs(capsys: pytest.CaptureFixture[str]) -> None:
    before = read_cpu_latency_us()
    want = min(before - 1, 41) if before > 0 else 0
    settings = settings_from_dict({"vehicle": {"connection": "udpin://192.0.2.1:14550"},
                                   "realtime": {"cpu_latency_us": want}})
    configure_logging("json", "info")
    # The link cannot open (exit 1): the request is taken first and dropped on the way out.
    assert asyncio.run(daemon.run_service(settings, duration_s=0.1)) == 1
    events = [json.loads(line) for line in capsys.readouterr().err.splitlines()]
    assert {"level": "info", "logger": "companion.daemon", "event": "realtime",
            "applied": f"cpu_latency_us={want}"} in events
    assert read_cpu_latency_us() == before


@pytest.mark.skipif(shutil.which("setpriv") is None or os.geteuid() != 0,
                    reason="needs root and util-linux setpriv to drop capabilities")
def test_the_daemon_flies_on_when_the_host_refuses_an_aid(tmp_path: Path) -> None:
    # A real unprivileged start: root without capabilities cannot take SCHED_FIFO or lock
    # memory. The daemon says so, names the setting, and runs its link to the end.
    cfg = tmp_path / "c.toml"
    cfg.write_text('[vehicle]\nconnection = "udpin://127.0.0.1:0"\n'
                   '[realtime]\nsched_priority = 10\nlock_memory = true\n'
                   '[log]\nformat = "json"\n')
    proc = subprocess.run(
        ["setpriv", "--bounding-set=-all", "--inh-caps=-all", sys.executable, "-c",
         "import sys; from companion.cli import main; sys.exit(main(sys.argv[1:]))",
         "run", "--config", str(cfg), "--duration", "0.5"],
        capture_output=True, text=True, timeout=60, check=False)
    assert proc.returncode == 0, proc.stderr
    events = [json.loads(line) for line in proc.stderr.splitlines() if line.startswith("{")]
    refused = {e["setting"]: e["reason"] for e in events if e["event"] == "realtime_refused"}
    assert "Operation not permitted" in refused["realtime.sched_priority"]
    assert "mlockall" in refused["realtime.lock_memory"]


def test_cpus_the_host_does_not_have_are_refused_not_logged_as_applied() -> None:
    import os

    from companion.service.realtime import RealtimeHold, RealtimeRequest

    before = os.sched_getaffinity(0)
    hold = RealtimeHold(RealtimeRequest(cpu_affinity=frozenset(range(1000)))).acquire()
    try:
        assert not any(a.startswith("cpu_affinity") for a in hold.status.applied)
        assert "not on this host" in hold.status.refused["cpu_affinity"]
        assert os.sched_getaffinity(0) == before
    finally:
        hold.release()
