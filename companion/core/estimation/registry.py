"""Estimators by name: ``otsckf``, ``otsckf_imm``, ``ckf_aug``, ``ckf_cv``, ``imm``."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Literal, get_args

from companion.core.estimation.base import Estimator
from companion.core.estimation.ckf import augmented_ckf, cv_ckf
from companion.core.estimation.config import EstimatorConfig
from companion.core.estimation.imm import imm
from companion.core.estimation.otsckf import otsckf
from companion.core.estimation.otsckf_imm import otsckf_imm

EstimatorName = Literal["otsckf", "otsckf_imm", "ckf_aug", "ckf_cv", "imm"]

_BUILDERS: dict[str, Callable[[EstimatorConfig | None], Any]] = {
    "otsckf": otsckf,
    "otsckf_imm": otsckf_imm,
    "ckf_aug": augmented_ckf,
    "ckf_cv": cv_ckf,
    "imm": imm,
}
ESTIMATOR_NAMES: tuple[EstimatorName, ...] = get_args(EstimatorName)
assert set(ESTIMATOR_NAMES) == set(_BUILDERS)


def make_estimator(name: str, config: EstimatorConfig | None = None) -> Estimator[Any]:
    """The estimator called ``name`` with ``config`` (defaults: :class:`EstimatorConfig`)."""
    try:
        builder = _BUILDERS[name]
    except KeyError:
        raise ValueError(f"unknown estimator {name!r}; choose one of "
                         f"{', '.join(ESTIMATOR_NAMES)}") from None
    est: Estimator[Any] = builder(config)
    return est
