"""One interface for every target estimator (Stone Soup style: states are values).

Frame: local NED; target mean ``[north_m, east_m, heading_rad, speed_m_s]``.

Every estimator has ``initialise(measurement, ...)``, ``predict(state, t_s)``
(to an absolute time), ``update(state, measurement) -> UpdateResult`` (which
predicts to the measurement's own time first) and ``estimate(state)``; none
mutates its inputs. A measurement is any :data:`companion.core.types.Measurement`
(range-bearing ``Detection``, camera ``LineOfSight``, geolocated ``PositionFix``,
cooperative ``GnssFix``; their models are in
:mod:`companion.core.estimation.measurements`). ``update`` validates the
measurement and, on rejection, returns the input state unchanged with a typed
:class:`Rejection`:

* ``BAD_SIGMA``: a sigma that is zero, negative or not finite (or a
  ``PositionFix`` correlation outside (-1, 1));
* ``NON_FINITE``: any other field not finite;
* ``NEGATIVE_RANGE``: ``range_m < 0``;
* ``OUT_OF_ORDER``: the measurement is older than the estimate;
* ``SINGULAR``: range below ``min_range_m`` (overflight: the bearing is
  undefined), a line of sight too near the horizon or the nadir or from a
  camera not above the terrain, or a predicted innovation covariance that is
  not positive definite;
* ``GATED``: normalised innovation squared beyond the chi-square gate
  (degrees of freedom those of the measurement kind: 2, or 4 for a GNSS fix
  with velocity; default probability 0.999, threshold ``-2 ln(1 - p)`` at 2 dof).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Generic, Protocol, TypeVar

import numpy as np

from companion.core.geometry import FloatArray, wrap_angle
from companion.core.types import Detection, Measurement, TargetEstimate


class RejectionReason(enum.Enum):
    NON_FINITE = "non_finite"
    NEGATIVE_RANGE = "negative_range"
    OUT_OF_ORDER = "out_of_order"
    BAD_SIGMA = "bad_sigma"
    GATED = "gated"
    SINGULAR = "singular"


@dataclass(frozen=True, slots=True)
class Rejection:
    reason: RejectionReason
    message: str


class FilterState(Protocol):
    """What every filter state offers: its time (s)."""

    @property
    def t_s(self) -> float: ...


S = TypeVar("S", bound=FilterState)


T = TypeVar("T")


@dataclass(frozen=True, slots=True)
class UpdateResult(Generic[T]):
    """Outcome of an update: the new state (or the input state when rejected)."""

    state: T
    accepted: bool
    rejection: Rejection | None
    nis: float


class Estimator(Protocol[S]):
    """The estimator interface (see the module docstring)."""

    @property
    def name(self) -> str: ...

    def initialise(self, measurement: Measurement, *, speed_m_s: float = 0.0,
                   heading_rad: float = 0.0, speed_sigma_m_s: float = 10.0,
                   heading_sigma_rad: float = 1.0,
                   turn_rate_rad_s: float = 0.0,
                   turn_rate_sigma_rad_s: float = 0.05) -> S: ...

    def los_bias(self, state: S) -> tuple[FloatArray, FloatArray] | None: ...

    def with_los_bias(self, state: S, prior: tuple[FloatArray, FloatArray]) -> S: ...

    def predict(self, state: S, t_s: float) -> S: ...

    def update(self, state: S, measurement: Measurement) -> UpdateResult[S]: ...

    def estimate(self, state: S) -> TargetEstimate: ...


def gate_threshold(probability: float, dof: int = 2) -> float:
    """Chi-square quantile ``x`` with ``P(chi2_dof <= x) = probability``, for even ``dof``.

    At 2 dof the closed form ``-2 ln(1 - p)``. At ``dof = 2 j`` the survival
    function is ``exp(-y) sum_{i<j} y^i / i!`` with ``y = x / 2``; Newton's method
    on its logarithm (concave and decreasing in ``y``, so the iterates close in
    from above after the first step) from the 2-dof root.
    """
    if not 0.0 < probability < 1.0:
        raise ValueError(f"probability {probability} must be in (0, 1)")
    if dof == 2:
        return -2.0 * math.log1p(-probability)
    if dof < 2 or dof % 2:
        raise ValueError(f"the gate is closed-form only for even dof >= 2, not {dof}")
    return _even_dof_quantile(probability, dof // 2)


@lru_cache(maxsize=16)
def _even_dof_quantile(probability: float, j: int) -> float:
    log_tail = math.log1p(-probability)
    y = -log_tail
    for _ in range(100):
        terms = [1.0]
        for i in range(1, j):
            terms.append(terms[-1] * y / i)
        total = math.fsum(terms)
        g = math.log(total) - y - log_tail
        step = g / (terms[-1] / total)  # g' = -(y^(j-1) / (j-1)!) / total
        y += step
        if abs(step) <= 1e-14 * y:
            break
    return 2.0 * y


def check_detection(detection: Detection, t_s: float, min_range_m: float) -> Rejection | None:
    """Input validation shared by every filter; ``t_s`` is the estimate's time."""
    d = detection
    for name, val in (("sigma_range_m", d.sigma_range_m),
                      ("sigma_bearing_rad", d.sigma_bearing_rad)):
        if not (math.isfinite(val) and val > 0.0):
            return Rejection(RejectionReason.BAD_SIGMA, f"{name} = {val} must be finite and > 0")
    for name, val in (("t_s", d.t_s), ("range_m", d.range_m), ("bearing_rad", d.bearing_rad),
                      ("observer_north_m", d.observer_north_m),
                      ("observer_east_m", d.observer_east_m)):
        if not math.isfinite(val):
            return Rejection(RejectionReason.NON_FINITE, f"{name} = {val} is not finite")
    if d.range_m < 0.0:
        return Rejection(RejectionReason.NEGATIVE_RANGE, f"range_m = {d.range_m} < 0")
    if d.t_s < t_s:
        return Rejection(RejectionReason.OUT_OF_ORDER,
                         f"detection at t = {d.t_s} s is older than the estimate ({t_s} s)")
    if d.range_m < min_range_m:
        return Rejection(RejectionReason.SINGULAR,
                         f"range_m = {d.range_m} < {min_range_m}: bearing undefined (overflight)")
    return None


def check_predict_time(state_t_s: float, t_s: float) -> float:
    """Interval to predict over; going back in time or to a non-finite time is an error."""
    if not math.isfinite(t_s):
        raise ValueError(f"predict to a non-finite time {t_s}")
    if t_s < state_t_s:
        raise ValueError(f"cannot predict back in time: {t_s} s < estimate at {state_t_s} s")
    return t_s - state_t_s


def detection_prior(detection: Detection, *, speed_m_s: float, heading_rad: float,
                    speed_sigma_m_s: float, heading_sigma_rad: float
                    ) -> tuple[FloatArray, FloatArray]:
    """Mean and covariance of ``[n, e, psi, v]`` from a first detection and a velocity prior.

    Position: the detection converted from polar, covariance ``J R J^T`` with
    ``J = d(n, e)/d(r, phi)`` (first-order; the detection must not be at
    overflight). Heading and speed: the given prior, independent of position.

    The defaults of ``initialise`` (speed 0 +- 10 m/s, heading 0 +- 1 rad) say
    "velocity unknown" as well as a polar state can. Keep ``heading_sigma_rad``
    well below pi / 2: the cubature points sit at +- sqrt(n) sigma, so at pi / 2
    a 4-state filter's two heading points coincide at +-pi and it loses the
    heading axis (it then settles on the reversed track). Even at 1 rad, a
    zero-speed prior whose heading is about 90 deg off the true course can
    settle on a wrong track. A velocity prior from a window of detections is
    the robust start; the defaults are the fallback.
    """
    r, phi = detection.range_m, detection.bearing_rad
    c, s = math.cos(phi), math.sin(phi)
    J = np.array([[c, -r * s], [s, r * c]])
    R = np.diag([detection.sigma_range_m**2, detection.sigma_bearing_rad**2])
    P = np.zeros((4, 4))
    P[:2, :2] = J @ R @ J.T
    P[2, 2] = heading_sigma_rad**2
    P[3, 3] = speed_sigma_m_s**2
    x = np.array([detection.observer_north_m + r * c, detection.observer_east_m + r * s,
                  wrap_angle(heading_rad), speed_m_s])
    return x, P


def check_initial(detection: Detection, min_range_m: float, **prior: float) -> None:
    """Raise ``ValueError`` when a first detection or prior cannot start a track."""
    rej = check_detection(detection, -math.inf, min_range_m)
    if rej is not None:
        raise ValueError(f"cannot initialise from this detection: {rej.message}")
    check_prior(**prior)


def check_prior(**prior: float) -> None:
    """Raise ``ValueError`` unless every prior value is finite and every sigma > 0."""
    for name, val in prior.items():
        if not math.isfinite(val):
            raise ValueError(f"{name} = {val} is not finite")
        if "sigma" in name and not val > 0.0:
            raise ValueError(f"{name} = {val} must be > 0")
