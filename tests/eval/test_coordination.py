"""N UAVs in closed loop on simulated time (paper 5.4): spacing, lossy links, a lost UAV."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from companion.cli import main
from companion.core.coordination import CoordinationGains
from companion.eval.coordination import CoordinationConfig, metrics, run, start_east_m


def test_start_positions_follow_the_paper_then_spread_east() -> None:
    assert [start_east_m(i) for i in range(5)] == [0.0, 100.0, -100.0, 200.0, -200.0]


def test_improved_law_spaces_three_uavs_within_5_deg_rms() -> None:
    m = metrics(run(CoordinationConfig(law="improved", duration_s=200.0)))
    assert m["settled"]
    assert m["phase_error_rms_deg"] <= 5.0


def test_improved_law_with_half_second_delay_and_20_percent_loss() -> None:
    m = metrics(run(CoordinationConfig(law="improved", duration_s=200.0, delay_s=0.5,
                                       loss=0.2, seed=3)))
    assert m["settled"]
    assert m["phase_error_rms_deg"] <= 10.0
    assert m["min_separation_m"] >= 50.0


def test_survivors_re_space_after_a_uav_is_lost() -> None:
    res = run(CoordinationConfig(law="improved", uavs=4, duration_s=260.0, drop=(2, 150.0)))
    m = metrics(res)
    assert m["respace_time_s"] is not None and m["respace_time_s"] < 100.0
    # At the end the three survivors are 120 deg apart (true phases).
    assert math.degrees(float(res.phase_error_rad[-1])) < 10.0
    assert np.all(np.isnan(res.own_ne_m[-1, 2]))


def test_paper_law_runs_and_reports_its_phase_error() -> None:
    m = metrics(run(CoordinationConfig(law="paper", duration_s=150.0)))
    assert m["phase_error_max_deg"] is not None and m["phase_error_max_deg"] > 0.0


def test_eval_coordination_cli_writes_json(tmp_path: Path) -> None:
    rc = main(["eval", "coordination", "--uavs", "3", "--law", "improved", "--duration", "60",
               "--loss", "0.1", "--delay-s", "0.2", "--drop-uav", "1@40",
               "--json", str(tmp_path / "c.json"), "--report", str(tmp_path / "c.md"),
               "--plot", str(tmp_path / "c.png")])
    assert rc == 0
    data = json.loads((tmp_path / "c.json").read_text())
    law = data["laws"]["improved"]
    for key in ("phase_error_max_deg", "phase_error_rms_deg", "settle_time_s",
                "radial_error_rms_m", "min_separation_m", "bank_max_deg", "airspeed_min_m_s",
                "airspeed_max_m_s"):
        assert key in law
    assert len(law["radial_error_rms_m"]) == 3
    assert (tmp_path / "c.png").stat().st_size > 10_000


def test_three_uavs_keep_the_minimum_separation_through_the_capture() -> None:
    # Deterministic (true target, no link loss); the closest approach comes in the
    # first ~10 s, while the UAVs turn from the line-abreast start onto the circle.
    res = run(CoordinationConfig(law="improved", duration_s=60.0))
    assert float(np.min(res.min_separation_m)) >= res.config.gains.min_separation_m


def test_eight_uavs_keep_the_minimum_separation_with_delay_and_loss() -> None:
    # Line abreast at 100 m steps, 0.5 s delay, 20 % loss (seeded): the reactive
    # rule alone came to 35-39 m here; the look-ahead keeps 50 m.
    res = run(CoordinationConfig(law="improved", uavs=8, duration_s=60.0, delay_s=0.5,
                                 loss=0.2, seed=3))
    assert float(np.min(res.min_separation_m)) >= res.config.gains.min_separation_m


def test_the_minimum_separation_is_configurable() -> None:
    gains = CoordinationGains(min_separation_m=70.0)
    res = run(CoordinationConfig(law="improved", duration_s=40.0, gains=gains))
    assert float(np.min(res.min_separation_m)) >= 70.0


@pytest.mark.parametrize("uavs", [5, 8])
def test_improved_law_spaces_up_to_eight_uavs(uavs: int) -> None:
    res = run(CoordinationConfig(law="improved", uavs=uavs, duration_s=200.0))
    m = metrics(res)
    assert m["settled"]
    assert m["phase_error_rms_deg"] <= 5.0
    assert max(m["radial_error_rms_m"]) < 5.0
    assert m["min_separation_m"] >= res.config.gains.min_separation_m
    assert m["airspeed_min_m_s"] >= 16.0 - 1e-9 and m["airspeed_max_m_s"] <= 34.0 + 1e-9
