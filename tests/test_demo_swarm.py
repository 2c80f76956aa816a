"""``companion demo --uavs 3``: the swarm demo starts its own broker and writes its outputs."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import pytest

from companion.cli import main


@pytest.mark.skipif(shutil.which("mosquitto") is None and not Path("/usr/sbin/mosquitto").exists(),
                    reason="the Debian package mosquitto is not installed (make test installs it)")
def test_swarm_demo_prints_the_phase_table_and_writes_json_and_plot(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "swarm"
    # Every UAV with its gimbal camera (the range-bearing team is the end-to-end tests').
    rc = main(["demo", "--uavs", "3", "--out", str(out), "--duration", "40", "--seed", "2",
               "--json", str(tmp_path / "s.json"), "--sensor", "camera"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "MQTT (Mosquitto), camera sensor" in text
    assert "| UAV | alive | phase at end (deg) | gap ahead (deg)" in text
    assert text.count("| uav") == 3
    m = json.loads((tmp_path / "s.json").read_text())
    assert m == json.loads((out / "demo.json").read_text())
    for key in ("phase_error_rms_deg", "phase_error_max_deg", "radial_error_rms_m",
                "estimate_rmse_own_m", "estimate_rmse_fused_m"):
        assert key in m
    assert len(m["radial_error_rms_m"]) == 3
    assert m["sensor"] == "camera"
    # Each companion tracked on its camera's sights (10 Hz; the first seconds engage).
    assert all(c["detections_used"] > 200 for c in m["companions"])
    # 40 s is too short to settle (about 60 s on paper-5.4: the end-to-end tests measure
    # that); unsettled, the figures are taken over the second half, and are finite.
    assert not m["settled"] and math.isfinite(m["phase_error_rms_deg"])
    assert all(math.isfinite(r) for r in m["radial_error_rms_m"])
    assert all(c["non_finite"] == 0 and c["mqtt_connects"] >= 1 for c in m["companions"])
    assert (out / "demo.png").stat().st_size > 10_000
    assert (out / "summary.md").read_text() == text.split("wrote ")[0].rstrip("\n") + "\n"
