"""``companion demo``: the emulator and the service end to end, on a short flight."""

from __future__ import annotations

import json
import math
from pathlib import Path

from pymavlink import mavutil

from companion.cli import main


def test_demo_writes_its_table_json_plot_and_records(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    rc = main(["demo", "--out", str(out), "--duration", "80", "--speedup", "30", "--seed", "2",
               "--no-offline", "--json", str(tmp_path / "d.json")])
    assert rc == 0
    summary = json.loads((tmp_path / "d.json").read_text())
    for key in ("radial_error_rms_m", "radial_error_max_m", "converge_time_s", "commands_sent",
                "detections_used"):
        assert key in summary
    assert summary["commands_sent"] > 20 * 60
    assert summary["commands_received_by_autopilot"] == summary["commands_sent"]
    assert summary["detections_used"] >= 0.9 * summary["detections_sent"]
    assert summary["final_mode"] == "GUIDED"
    assert summary["capture_time_s"] is not None and math.isfinite(summary["radial_error_rms_m"])
    assert (out / "demo.png").stat().st_size > 10_000
    assert "end to end" in (out / "summary.md").read_text()
    log = mavutil.mavlink_connection(str(out / "record" / "flight.tlog"))
    n = 0
    while (m := log.recv_match(type="SET_ATTITUDE_TARGET")) is not None:
        n += 1
        assert m.type_mask == 198
    log.close()
    assert n == summary["commands_sent"]
    assert (out / "truth.jsonl").stat().st_size > 0
    assert main(["replay", str(out / "record"), "--plot", str(tmp_path / "r.png"),
                 "--json", str(tmp_path / "r.json")]) == 0
    assert (tmp_path / "r.png").stat().st_size > 10_000
    replay = json.loads((tmp_path / "r.json").read_text())
    assert replay["commands_sent"] == summary["commands_sent"]
    assert replay["start_utc"].startswith("20")  # the tlog's clock, UTC
    health = summary["health"]
    assert health["detections"] >= summary["detections_used"] and health["ticks"] > 0


def test_in_image_fraction_counts_the_frames_from_tracking_on(tmp_path: Path) -> None:
    from companion.demo import in_image_fraction

    truth = tmp_path / "truth.jsonl"
    rows = [{"kind": "header", "t_s": 0.0}]
    rows += [{"kind": "camera_frame", "t_s": 0.1 * k, "image_t_s": 0.1 * k - 0.05,
              "in_image": k % 10 != 3 and k > 5} for k in range(1, 101)]
    rows.append({"kind": "state", "t_s": 10.0, "camera_frame": "not one"})
    truth.write_text("".join(json.dumps(r) + "\n" for r in rows))
    # Frames from image time 2.0 s on: 80 of them (k = 21..100), 8 without the target.
    assert in_image_fraction(truth, 2.0) == 72 / 80
    assert in_image_fraction(truth, None) is None
    assert in_image_fraction(truth, 100.0) is None
