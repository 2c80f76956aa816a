"""Closed-loop speed: the 400 s paper-5.3 scenario at 50 Hz with the OTSCKF in the loop.

Reports simulated / wall seconds (target >= 200x real time), side by side with
the named baseline "truth" (the same loop with the true target state, no
estimator), so the estimator's share of the cost is visible on any machine.
"""

from __future__ import annotations

import time

from companion.eval.closed_loop import ClosedLoopConfig, metrics, run
from sim_bridge.world.target import WeavingTarget

DURATION_S = 400.0
TARGET_SPEEDUP = 200.0


def _speedup(estimator: str, repeats: int = 3) -> tuple[float, dict[str, object]]:
    best = float("inf")
    m: dict[str, object] = {}
    for i in range(repeats):
        cfg = ClosedLoopConfig(law="iclgl", target=WeavingTarget(), duration_s=DURATION_S,
                               dt_s=0.02, estimator=estimator, seed=i)
        t0 = time.perf_counter()
        res = run(cfg)
        best = min(best, time.perf_counter() - t0)
        m = dict(metrics(res))
    return DURATION_S / best, m


def main() -> int:
    truth, _ = _speedup("truth")
    ots, m = _speedup("otsckf")
    print(f"closed loop paper-5.3, {DURATION_S:.0f} s at 50 Hz, ICLGL (best of 3):")
    print(f"  baseline truth : {truth:7.0f}x real time")
    print(f"  otsckf in loop : {ots:7.0f}x real time  ({ots / truth:.2f} of baseline)  "
          f"target >= {TARGET_SPEEDUP:.0f}x: {'met' if ots >= TARGET_SPEEDUP else 'MISSED'}")
    print(f"  (last run: radial rms after capture {m['radial_error_rms_after_capture_m']:.1f} m, "
          f"max {m['radial_error_max_after_capture_m']:.1f} m)")
    return 0
