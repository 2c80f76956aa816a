from __future__ import annotations

import math

import pytest

from companion.core.timesync import StampMapper


def test_offset_is_the_minimum_over_the_window() -> None:
    m = StampMapper(window=3)
    assert math.isnan(m.offset_s)
    # remote clock 100 s behind ours; latencies 0.05, 0.30, 0.02 s
    assert m.map(900.0, 1000.05) == pytest.approx(1000.05)
    assert m.map(901.0, 1001.30) == pytest.approx(1001.05)  # the delayed one is corrected
    m.map(902.0, 1002.02)
    assert m.offset_s == pytest.approx(100.02)
    for k in range(3):  # the old minimum slides out: drift is followed
        m.map(910.0 + k, 1010.5 + k)
    assert m.offset_s == pytest.approx(100.5)


def test_a_stamp_never_maps_after_its_arrival() -> None:
    m = StampMapper()
    m.map(0.0, 10.0)
    assert m.map(5.0, 12.0) == 12.0  # remote clock jumped ahead: clamp to arrival


def test_window_must_be_positive() -> None:
    with pytest.raises(ValueError):
        StampMapper(window=0)


def test_one_future_stamp_is_refused_and_moves_nothing() -> None:
    m = StampMapper(outlier_s=0.5)
    for k in range(20):
        assert m.map_or_refuse(900.0 + k, 1000.05 + k) == pytest.approx(1000.05 + k)
    assert m.map_or_refuse(925.0, 1020.1) is None  # stamped 5 s ahead
    assert m.map(925.0, 1020.1) == 1020.1  # the lenient form: never after arrival
    assert m.offset_s == pytest.approx(100.05) and m.outliers == 2
    # Less late than usual, within the bound: taken, and lowers the offset (by <= 0.5 s).
    assert m.map_or_refuse(921.0, 1021.03) == pytest.approx(1021.03)
    assert m.offset_s == pytest.approx(100.03)


def test_an_early_outlier_is_dropped_once_the_median_has_moved() -> None:
    m = StampMapper(outlier_s=0.5)
    m.map(910.0, 1000.0)  # the first sample, 10 s in the future: nothing to judge it by
    assert m.map_or_refuse(901.0, 1001.05) == pytest.approx(1001.05)
    assert m.offset_s == pytest.approx(100.05)


def test_walking_the_offset_down_needs_half_the_window() -> None:
    m = StampMapper(window=64, outlier_s=0.5)
    for k in range(64):
        m.map(k * 0.1, 100.0 + k * 0.1 + 0.05)
    for step in range(1, 20):  # each forged sample 0.4 s ahead of the last
        m.map(6.4 + step * 0.1 + 0.4 * step, 106.4 + step * 0.1)
        m.map(6.4 + step * 0.1, 106.4 + step * 0.1 + 0.05)  # the genuine ones go on
    assert m.offset_s >= 100.05 - 0.5


def test_a_real_clock_step_is_followed_after_reanchor_s() -> None:
    m = StampMapper(outlier_s=0.5, reanchor_s=2.0)
    for k in range(30):
        m.map(k * 0.1, 100.0 + k * 0.1 + 0.05)
    refused = 0
    for k in range(30, 60):  # the remote clock jumps 5 s ahead and stays there
        if m.map_or_refuse(k * 0.1 + 5.0, 100.0 + k * 0.1 + 0.05) is None:
            refused += 1
    assert refused == 20 and m.reanchors == 1  # 2 s of 10 Hz samples, then followed
    assert m.offset_s == pytest.approx(95.05)


def test_bad_arguments_refused() -> None:
    with pytest.raises(ValueError):
        StampMapper(outlier_s=0.0)
    with pytest.raises(ValueError):
        StampMapper(reanchor_count=0)
    assert StampMapper().map_or_refuse(math.nan, 1.0) is None
