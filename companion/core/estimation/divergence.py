"""Divergence of a track from its innovations, and its restart.

A filter whose estimate has left the target gates out every measurement that
follows: each one's NIS is beyond the gate, so none corrects it, and it never
comes back (measured: the OTSCKF and the augmented CKF on a cooperative
target's GNSS lost 5 of 20 runs of paper-5.1 after the F2 turn ends abruptly,
every later fix gated). The measurements still arrive on time, and they agree
with each other: it is the track that is wrong, not the sensor.

:class:`DivergenceMonitor` watches the outcome of each update: a run of gated
measurements with no acceptance between them, at least ``min_gated`` of them
spanning at least ``window_s``, is a divergence. The owner then restarts the
track from that run (:func:`restart`): the filter is initialised on the
newest measurement, with the constant-velocity prior fitted to the run
(``track_init.velocity_prior``; a GNSS fix's own velocity wins in the
estimator's ``initialise``). A gated outlier or two among accepted ones never
triggers it: any acceptance ends the run.

Pure and sans-io: time is each measurement's ``t_s``.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Any

from companion.core.estimation.base import Estimator
from companion.core.estimation.track_init import prior_kwargs, velocity_prior
from companion.core.types import Measurement

MAX_RUN_KEPT = 64  # measurements of the gated run kept for the restart's velocity fit


@dataclass(frozen=True, slots=True)
class DivergenceLimits:
    """When a run of gated measurements is a divergence.

    window_s: the run spans at least this long, s, > 0 (3 s: longer than any
        outlier burst, shorter than the service's ``lost_time_s``).
    min_gated: and holds at least this many measurements, >= 1.
    """

    window_s: float = 3.0
    min_gated: int = 10

    def __post_init__(self) -> None:
        if not self.window_s > 0.0:
            raise ValueError(f"window_s must be > 0, got {self.window_s}")
        if self.min_gated < 1:
            raise ValueError(f"min_gated must be >= 1, got {self.min_gated}")


class DivergenceMonitor:
    """The current run of gated measurements (see the module docstring)."""

    def __init__(self, limits: DivergenceLimits | None = None) -> None:
        self.limits = limits or DivergenceLimits()
        self.run: deque[Measurement] = deque(maxlen=MAX_RUN_KEPT)
        self._count = 0
        self._first_t_s = 0.0

    def accepted(self) -> None:
        """An update was accepted: the run ends."""
        self.run.clear()
        self._count = 0

    def gated(self, m: Measurement) -> bool:
        """``m`` was gated out; True when the run is now a divergence."""
        if self._count == 0:
            self._first_t_s = m.t_s
        self._count += 1
        self.run.append(m)
        lim = self.limits
        return self._count >= lim.min_gated and m.t_s - self._first_t_s >= lim.window_s


def restart(estimator: Estimator[Any], run: list[Measurement], previous: Any = None) -> Any:
    """A new filter state from a diverged track's gated run: on its newest measurement,
    with the velocity fitted to the run (the estimator's own prior without a fit). The
    camera's line-of-sight biases, when the filter carries them, are kept from
    ``previous`` (the diverged state): the target was lost, not the gimbal's bias."""
    if not run:
        raise ValueError("restart needs the gated measurements")
    ordered = sorted(run, key=lambda m: m.t_s)
    state = estimator.initialise(ordered[-1], **prior_kwargs(velocity_prior(ordered)))
    bias = None if previous is None else estimator.los_bias(previous)
    return state if bias is None else estimator.with_los_bias(state, bias)


__all__ = ["DivergenceLimits", "DivergenceMonitor", "restart"]
