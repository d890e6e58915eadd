"""The fitted model's curve as a report states it: the Allan variance of a report's ``terms``
block (the five IEEE 952 terms and the optional Gauss-Markov and sinusoid), which the plot
draws and ``allan.csv``'s misfit text compares the curve with. The formulas are
:mod:`allan_ros.model.ieee952`'s; the fit's own curve of coefficients is
:func:`allan_ros.model.fit.model_avar`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from allan_ros.model.ieee952 import TERMS, gauss_markov_avar, sinusoid_avar, term_avar
from allan_ros.report.types import TermValue, as_term

__all__ = ["EXTRA_TERMS", "extra_avar", "fitted_avar"]


def fitted_avar(terms: Mapping[str, Any], tau: np.ndarray) -> np.ndarray:
    """The fitted model's Allan variance at ``tau`` [s] from a report's ``terms`` block (term
    data or :class:`~allan_ros.report.types.TermValue`): every term at its maximum-likelihood
    ``estimate`` (the curve the fit found, identified or not), or, for reports without
    estimates, the identified values."""
    total = np.zeros_like(tau, dtype=float)
    for name in TERMS:
        term = as_term(terms.get(name))
        if term.has_estimate:
            value = term.estimate
        else:
            value = term.value if term.identifiable else None
        if value:
            total += term_avar(name, value, tau)
    for name in EXTRA_TERMS:
        term = as_term(terms.get(name))
        if term.estimate:
            total += extra_avar(name, term, term.estimate, tau)
    return total


#: the optional IEEE 952 terms of the fit (a parameter beside the coefficient)
EXTRA_TERMS = ("gauss_markov", "sinusoid")


def extra_avar(name: str, term: TermValue, coefficient: float, tau: np.ndarray) -> np.ndarray:
    """AVAR of the Gauss-Markov term (sigma, T) or the sinusoid (amplitude, frequency) at the
    term's estimated parameter; zero when the report lacks it."""
    param = term.correlation_time_s if name == "gauss_markov" else term.frequency_hz
    p = None if param is None else (param.estimate if param.estimate is not None
                                    else param.value)
    if not p:
        return np.zeros_like(tau, dtype=float)
    if name == "gauss_markov":
        return gauss_markov_avar(tau, coefficient, p)
    return sinusoid_avar(tau, coefficient, p)
