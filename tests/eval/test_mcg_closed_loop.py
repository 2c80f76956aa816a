"""MCG in closed loop: capture against the Dubins bound, no steady offset when the
aircraft turns less than its bank implies (the emulator's turn-rate ratio)."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from companion.eval.closed_loop import metrics, run
from companion.eval.guidance import Options, dubins_bound_s, scenario_cases


@pytest.mark.parametrize("heading_deg", [0.0, 90.0, 180.0, 225.0])
def test_capture_from_the_paper_headings_is_within_1_2_of_the_dubins_minimum(
        heading_deg: float) -> None:
    base = scenario_cases("paper-5.2", Options(duration_s=80.0))[0].config
    cfg = replace(base, law="mcg", own_heading_rad=math.radians(heading_deg))
    m = metrics(run(cfg))
    assert m["converge_time_s"] is not None
    assert m["converge_time_s"] <= 1.2 * dubins_bound_s(cfg)
    # No overshoot inside the circle beyond the +-5 % band on the way in.
    assert m["radial_error_min_after_capture_m"] > -0.05 * cfg.radius_m


def test_turn_rate_ratio_0_7_leaves_no_steady_offset_where_iclgl_keeps_one() -> None:
    base = scenario_cases("paper-5.2", Options(turn_rate_ratio=0.7, duration_s=300.0))[0].config
    mcg = metrics(run(replace(base, law="mcg")))
    iclgl = metrics(run(replace(base, law="iclgl_sym")))
    assert abs(mcg["radial_error_mean_m"]) <= 1.0
    # The same aircraft under ICLGL, which assumes the full turn: a steady outward offset.
    assert iclgl["radial_error_mean_m"] > 2.0
