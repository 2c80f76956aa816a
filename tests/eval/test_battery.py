"""The guidance scenario battery: seeded draws in the documented ranges, feasibility, CLI."""

from __future__ import annotations

import json
import math
from dataclasses import fields, replace
from pathlib import Path

import pytest

from companion.cli import main
from companion.eval.battery import BatteryCase, battery_cases, case_feasibility
from companion.eval.closed_loop import LAWS
from companion.eval.guidance import (
    Options,
    battery_case,
    evaluate,
    report_markdown,
    scenario_cases,
)
from sim_bridge.world.target import ManoeuvringTarget

BANK_LIMIT_RAD = math.radians(45.0)


def test_battery_cases_are_seeded_and_in_the_documented_ranges() -> None:
    cases = battery_cases(200, seed=3)
    assert cases == battery_cases(200, seed=3)
    assert cases != battery_cases(200, seed=4)
    assert battery_cases(24, seed=3) == cases[:24]  # a larger battery extends a smaller one
    for c in cases:
        assert c.airspeed_m_s in (22.0, 25.0) and c.radius_m in (200.0, 300.0)
        assert 0.0 <= c.target_speed_m_s <= 0.6 * c.airspeed_m_s
        assert 0.0 <= c.max_turn_rate_rad_s <= 0.1
        assert 0.0 <= c.wind_speed_m_s <= 0.3 * c.airspeed_m_s + 1e-9
        assert 0.0 <= c.gust_sigma_m_s <= 1.5
        assert 400.0 <= c.start_range_m <= 900.0
        assert -math.pi <= c.own_heading_rad <= math.pi
        assert c.duration_s == 300.0
    assert [c.direction for c in cases[:4]] == ["cw", "ccw", "cw", "ccw"]
    assert sum(c.direction == "cw" for c in cases) == sum(c.direction == "ccw" for c in cases)
    for attr, values in (("airspeed_m_s", {22.0, 25.0}), ("radius_m", {200.0, 300.0})):
        assert {getattr(c, attr) for c in cases} == values
    # The draws spread over their ranges (not stuck at one end).
    assert max(c.target_speed_m_s / c.airspeed_m_s for c in cases) > 0.55
    assert max(c.wind_speed_m_s / c.airspeed_m_s for c in cases) > 0.27
    assert len({c.label for c in cases}) == len(cases)


def test_battery_case_target_follows_its_parameters() -> None:
    c = battery_cases(3, seed=0)[2]
    target = c.target()
    assert isinstance(target, ManoeuvringTarget) and target == c.target()
    s0 = target.initial()
    assert (s0.north_m, s0.east_m, s0.speed_m_s) == (0.0, 0.0, c.target_speed_m_s)
    assert all(abs(target.turn_rate_at(t)) <= c.max_turn_rate_rad_s for t in range(300))
    assert c.wind().mean_ne_m_s == (c.wind_north_m_s, c.wind_east_m_s)


def test_battery_case_checks_its_ranges() -> None:
    good = battery_cases(1)[0]
    with pytest.raises(ValueError, match="target_speed_m_s"):
        replace(good, target_speed_m_s=good.airspeed_m_s)
    with pytest.raises(ValueError, match="direction"):
        replace(good, direction="up")  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        replace(good, radius_m=0.0)


def _into_wind_case(target_fraction: float, wind_fraction: float, into_wind: bool
                    ) -> BatteryCase:
    """A straight target at ``target_fraction`` Va; the wind along (or against) its course."""
    va = 25.0
    probe = BatteryCase("probe", 7, target_fraction * va, 0.0, 0.0, 0.0, 0.0, "cw", va, 200.0,
                        600.0, 0.0, 0.0, duration_s=40.0)
    heading = probe.target().initial().heading_rad
    towards = heading + (math.pi if into_wind else 0.0)
    label = "into wind" if into_wind else "with the wind"
    return replace(probe, label=label, wind_north_m_s=wind_fraction * va * math.cos(towards),
                   wind_east_m_s=wind_fraction * va * math.sin(towards))


def test_fast_target_against_the_wind_is_bank_limited_with_the_wind_it_is_not() -> None:
    # Against the wind the target frame sees |w - v_t| = 0.9 Va: (1.9 Va)^2 / 200 m is
    # 11.3 m/s^2 against 0.85 g tan 45 deg = 8.3. With the wind it sees 0.3 Va: 5.3 m/s^2.
    limited = case_feasibility(_into_wind_case(0.6, 0.3, True), BANK_LIMIT_RAD)
    assert not limited.feasible
    assert limited.peak_accel_m_s2 == pytest.approx((25.0 + 22.5) ** 2 / 200.0)
    assert limited.usable_accel_m_s2 == pytest.approx(0.85 * 9.80665)
    assert limited.min_radius_m == pytest.approx(47.5**2 / (0.85 * 9.80665))
    ok = case_feasibility(_into_wind_case(0.6, 0.3, False), BANK_LIMIT_RAD)
    assert ok.feasible
    assert ok.peak_accel_m_s2 == pytest.approx(32.5**2 / 200.0)


def test_feasibility_counts_gusts_and_the_target_turn() -> None:
    base = _into_wind_case(0.4, 0.0, True)
    calm = case_feasibility(base, BANK_LIMIT_RAD)
    gusty = case_feasibility(replace(base, gust_sigma_m_s=1.5), BANK_LIMIT_RAD)
    assert gusty.peak_accel_m_s2 == pytest.approx((25.0 + 10.0 + 3.0) ** 2 / 200.0)
    assert calm.peak_accel_m_s2 == pytest.approx(35.0**2 / 200.0)
    turning = case_feasibility(replace(base, max_turn_rate_rad_s=0.1), BANK_LIMIT_RAD)
    assert calm.peak_accel_m_s2 < turning.peak_accel_m_s2 <= calm.peak_accel_m_s2 + 10.0 * 0.1


def test_battery_scenario_sets_every_laws_circle_and_keeps_the_options() -> None:
    opts = Options(duration_s=40.0, battery_cases=4, battery_seed=2, eps=0.5,
                   turn_feedforward=True, turn_rate_ratio=0.7)
    cases = scenario_cases("battery", opts)
    drawn = battery_cases(4, seed=2, duration_s=40.0)
    assert [c.battery for c in cases] == drawn
    for case, bc in zip(cases, drawn, strict=True):
        cfg = case.config
        assert case.label == bc.label and case.laws == LAWS
        assert cfg.duration_s == 40.0 and cfg.airspeed_m_s == bc.airspeed_m_s
        assert (cfg.own_north_m, cfg.own_east_m) == (bc.own_north_m, bc.own_east_m)
        assert cfg.wind == bc.wind() and cfg.target == bc.target()
        assert cfg.airframe.turn_rate_ratio == 0.7
        assert cfg.iclgl_gains.eps == 0.5 and cfg.iclgl_gains.turn_feedforward
        for law in LAWS:
            assert replace(cfg, law=law).radius_m == bc.radius_m
        for f in fields(cfg):
            gains = getattr(cfg, f.name)
            if f.name.endswith("_gains") and hasattr(gains, "direction"):
                assert gains.direction == bc.direction, f.name
        assert case.feasibility is not None
    assert {c.battery.direction for c in cases if c.battery} == {"cw", "ccw"}
    # The turn-rate ratio is an aircraft option, not a battery one.
    (plain,) = scenario_cases("paper-5.2", Options(turn_rate_ratio=0.7))
    assert plain.config.airframe.turn_rate_ratio == 0.7
    with pytest.raises(ValueError, match="battery_cases"):
        scenario_cases("battery", Options(battery_cases=0))


def test_a_bank_limited_case_is_reported_apart_and_left_out_of_the_law_row() -> None:
    opts = Options(duration_s=40.0, battery_cases=1)
    (template,) = scenario_cases("battery", opts)
    limited = battery_case(template.config, _into_wind_case(0.6, 0.3, True))
    feasible = battery_case(template.config, _into_wind_case(0.6, 0.3, False))
    assert limited.bank_limited and not feasible.bank_limited
    laws_out, _ = evaluate("battery", ("l1",), 1, 1, opts, keep=0, progress=False,
                           cases=[limited, feasible])
    law = laws_out["l1"]
    assert (law["bank_limited_cases"], law["feasible_cases"], law["total_runs"]) == (1, 1, 1)
    by_label = {c["label"]: c for c in law["cases"]}
    assert by_label["into wind"]["bank_limited"] is True
    assert by_label["into wind"]["feasibility"]["feasible"] is False
    assert by_label["with the wind"]["bank_limited"] is False
    # The law row is the feasible case's figures.
    assert law["radial_error_rms_after_capture_m"] == pytest.approx(
        by_label["with the wind"]["radial_error_rms_after_capture_m"])
    text = report_markdown({"scenario": "battery", "estimator": "truth", "wind_ne_m_s": [0, 0],
                            "runs": 1, "seed": 1, "laws": laws_out})
    feasible_part, limited_part = text.split("l1, bank-limited cases:")
    assert "l1, feasible cases:" in feasible_part and "| with the wind |" in feasible_part
    assert "| into wind |" in limited_part and "| yes |" in limited_part
    assert "| into wind |" not in feasible_part
    assert "| 1/2 |" in text.splitlines()[4]  # the law row: 1 bank-limited case of 2


def test_cli_battery_writes_json_with_feasibility_and_worst_case_plots(tmp_path: Path) -> None:
    out, plots = tmp_path / "b.json", tmp_path / "plots"
    rc = main(["eval", "guidance", "--scenario", "battery", "--cases", "2", "--duration", "30",
               "--law", "l1", "--json", str(out), "--plot-dir", str(plots), "--no-progress",
               "--report", str(tmp_path / "b.md")])
    assert rc == 0
    data = json.loads(out.read_text())
    assert data["scenario"] == "battery" and data["turn_rate_ratio"] == 1.0
    battery = data["battery"]
    assert battery["cases"] == 2 and battery["seed"] == 0 and len(battery["case_list"]) == 2
    labels = [c.label for c in battery_cases(2)]
    for entry, label in zip(battery["case_list"], labels, strict=True):
        assert entry["label"] == label
        assert set(entry["feasibility"]) == {"feasible", "peak_accel_m_s2",
                                             "usable_accel_m_s2", "min_radius_m"}
        assert isinstance(entry["bank_limited"], bool)
    law = data["laws"]["l1"]
    assert law["bank_limited_cases"] + law["feasible_cases"] == 2
    for c in law["cases"]:
        assert "feasibility" in c and "bank_limited" in c
        for key in ("bank_rate_rms_after_capture_deg_s", "bank_rate_rms_deg_s",
                    "radial_error_min_after_capture_m"):
            assert key in c
    pngs = sorted(p.name for p in plots.glob("*.png"))
    assert len(pngs) == 2 and all(p.endswith("_l1.png") for p in pngs)
    assert all(any(p.startswith(label.split()[0]) for p in pngs) for label in labels)
    assert all((plots / p).stat().st_size > 10_000 for p in pngs)
    assert "bank rate cap. deg/s" in (tmp_path / "b.md").read_text()


def test_cli_rejects_a_bad_turn_ratio_and_case_count(capsys: pytest.CaptureFixture[str]) -> None:
    for argv in (["--turn-ratio", "0.1"], ["--cases", "0"]):
        with pytest.raises(SystemExit):
            main(["eval", "guidance", "--scenario", "battery", *argv])
    assert "turn_rate_ratio" in capsys.readouterr().err
