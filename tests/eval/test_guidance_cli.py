"""``companion eval guidance``: options, JSON layout, report and plot files."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from companion.cli import main
from companion.eval.closed_loop import LAWS
from companion.eval.guidance import Options, scenario_cases


def test_eval_guidance_writes_json_report_and_plot(tmp_path: Path) -> None:
    out = tmp_path / "g"
    rc = main(["eval", "guidance", "--scenario", "paper-5.2", "--law", "all",
               "--duration", "80", "--wind", "0,3", "--json", str(out / "g.json"),
               "--report", str(out / "g.md"), "--plot", str(out / "g.png")])
    assert rc == 0
    data = json.loads((out / "g.json").read_text())
    assert data["scenario"] == "paper-5.2" and data["wind_ne_m_s"] == [0.0, 3.0]
    assert set(data["laws"]) == set(LAWS)
    for m in data["laws"].values():
        for key in ("converge_time_s", "dubins_min_time_s", "radial_error_rms_m",
                    "radial_error_max_m", "radial_error_mean_m", "bank_max_deg",
                    "bank_rms_deg", "roll_rate_p99_deg_s", "saturated_fraction",
                    "bank_rate_rms_deg_s", "bank_rate_rms_after_capture_deg_s",
                    "radial_error_min_after_capture_m"):
            assert key in m
        assert m["dubins_min_time_s"] > 0.0
    assert "| iclgl |" in (out / "g.md").read_text()
    assert "bank rate cap. deg/s" in (out / "g.md").read_text()
    assert (out / "g.png").stat().st_size > 10_000


def test_scenarios_have_the_papers_cases() -> None:
    assert len(scenario_cases("paper-5.2-headings", Options())) == 17
    eps = [c for c in scenario_cases("paper-5.2-eps", Options()) if "iclgl" in c.laws]
    assert [c.config.iclgl_gains.eps for c in eps] == [0.5, 1.0, 1.5]
    (weave,) = scenario_cases("paper-5.3", Options())
    assert weave.config.target.initial().north_m == 200.0
    assert weave.config.duration_s == 400.0
    with pytest.raises(ValueError, match="unknown scenario"):
        scenario_cases("paper-9", Options())


def test_sensor_other_than_range_bearing_needs_an_estimator(
        capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["eval", "guidance", "--scenario", "paper-5.3", "--sensor", "camera",
               "--estimator", "truth", "--duration", "10", "--no-progress"])
    assert rc == 2
    assert "--sensor camera needs an estimator" in capsys.readouterr().err


def test_eval_guidance_with_a_camera_reports_the_sensor_and_the_in_view_fraction(
        tmp_path: Path) -> None:
    rc = main(["eval", "guidance", "--scenario", "paper-5.3", "--law", "mcg", "--estimator",
               "otsckf", "--sensor", "geo", "--altitude", "120", "--duration", "30",
               "--no-progress", "--json", str(tmp_path / "g.json"),
               "--report", str(tmp_path / "g.md")])
    assert rc == 0
    data = json.loads((tmp_path / "g.json").read_text())
    assert data["sensor"] == "geo" and data["altitude_m"] == 120.0
    assert 0.95 <= data["laws"]["mcg"]["target_in_view_fraction"] <= 1.0
    report = (tmp_path / "g.md").read_text()
    assert "sensor geo at 120 m" in report and "| in view |" in report
