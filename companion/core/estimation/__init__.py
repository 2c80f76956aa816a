"""Target estimation: the OTSCKF and its peers behind one interface.

``make_estimator(name, config)`` with names ``otsckf``, ``ckf_aug``, ``ckf_cv``,
``imm``; every estimator has ``initialise``, ``predict``, ``update`` and
``estimate`` (see :mod:`companion.core.estimation.base`), for every measurement
kind (:data:`companion.core.types.Measurement`; models, validation and
``ground_position`` in :mod:`companion.core.estimation.measurements`).
"""

from companion.core.estimation.base import (
    Estimator,
    FilterState,
    Rejection,
    RejectionReason,
    UpdateResult,
)
from companion.core.estimation.config import EstimatorConfig
from companion.core.estimation.measurements import ground_position
from companion.core.estimation.registry import ESTIMATOR_NAMES, make_estimator

__all__ = [
    "ESTIMATOR_NAMES",
    "Estimator",
    "EstimatorConfig",
    "FilterState",
    "Rejection",
    "RejectionReason",
    "UpdateResult",
    "ground_position",
    "make_estimator",
]
