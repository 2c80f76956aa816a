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
