"""Target estimation: the OTSCKF and its peers behind one interface.

``make_estimator(name, config)`` with names ``otsckf``, ``ckf_aug``, ``ckf_cv``,
``imm``; every estimator has ``initialise``, ``predict``, ``update`` and
``estimate`` (see :mod:`companion.core.estimation.base`).
"""

from companion.core.estimation.base import (
    Estimator,
    FilterState,
    Rejection,
    RejectionReason,
    UpdateResult,
)
from companion.core.estimation.config import EstimatorConfig
from companion.core.estimation.registry import ESTIMATOR_NAMES, make_estimator

__all__ = [
    "ESTIMATOR_NAMES",
    "Estimator",
    "EstimatorConfig",
    "FilterState",
    "Rejection",
    "RejectionReason",
    "UpdateResult",
    "make_estimator",
]
