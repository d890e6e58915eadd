"""The curve's ceiling on each IEEE 952 term: no value or bound above what the curve allows.

Every term of the model adds a non-negative Allan variance, so a term's contribution can never
exceed the Allan variance of the sensor at any averaging time (IEEE Std 952-1997 Annex C: each
slope line lies on or below the curve). With ``phi_j(tau)`` the term's AVAR at unit
coefficient (:func:`allan_ros.model.fit._basis`: ``3/tau^2, 1/tau, 2 ln2/pi, tau/3,
tau^2/2``) and ``U_i`` an upper confidence bound of the true AVAR at ``tau_i``, the squared
coefficient is bounded by

    c_j <= C_j = min_i U_i / phi_j(tau_i),    U_i = a_i nu_i / chi2_{nu_i}(alpha / k)

(``a_i`` the estimate, ``nu_i`` its EDF, ``k`` the points; the one-sided per-point level
``alpha / k`` is Bonferroni's, so all ``k`` bands hold together with probability >= 1 - alpha,
correlated or not, and ``C_j`` is a 95 % upper bound for ``alpha = 0.05`` whatever the model,
a misfit included). Only the points the model is fitted on enter: below the fit range a
sensor's low-pass puts the curve under ``N^2/tau`` (:mod:`allan_ros.model.fit_range`), which the
ceiling must not read as a bound on N.

The fit range may still hold the last of a low-pass's shaping (``fit_range``: the white-noise
Allan variance 1-2 % below ``N^2/tau`` at its start), so the ceiling is taken
``CEILING_MARGIN`` (5 %) above the band. It caps (:func:`cap_terms`) the terms the record only
bounds: their profile bound at ``chi2_1(0.999)``, chosen to cover after the identification
decision and inflated by the quasi-likelihood scale on a misfit axis, may lie far above the
curve (4-49x on real records); where it is above ``C_j`` the value and its upper bounds become
``C_j``. An identified term keeps its profile interval: on a misfit axis whose fit range still
holds a strongly filter-shaped start (a short record through the LSM9DS1's 76 Hz LPF1 at
238 Hz) the curve lies well below ``N^2/tau`` there, and a ceiling would cut the truth.
``Term.ceiling`` and ``Term.ceiling_tau_s`` say where the curve sets it for every term.
Reference: IEEE Std 952-1997 Annex C;
Bonferroni's inequality (e.g. Casella & Berger, *Statistical Inference*, 2nd ed., sec. 11.3).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from allan_ros.allan.confidence import chi2_ppf
from allan_ros.model.fit import TERMS, _basis

if TYPE_CHECKING:
    from allan_ros.model.terms import Term

__all__ = ["CEILING_ALPHA", "CEILING_MARGIN", "cap_terms", "term_ceilings"]

#: Joint one-sided error rate of the curve's upper bands behind the ceiling (95 % bound).
CEILING_ALPHA = 0.05
#: Relative allowance on the ceiling's variance for a low-pass's residual shaping.
CEILING_MARGIN = 1.05


def term_ceilings(tau: np.ndarray, avar: np.ndarray, edf: np.ndarray,
                  alpha: float = CEILING_ALPHA) -> dict[str, tuple[float, float]]:
    """Per term, the ceiling ``C_j`` on its squared coefficient and the tau [s] that sets it.

    Parameters
    ----------
    tau, avar, edf : array_like, shape (k,)
        The fitted points: averaging times [s], Allan variance, equivalent degrees of freedom.
    alpha : float
        Joint probability that any of the ``k`` upper bands lies below the true AVAR.

    Returns
    -------
    dict
        ``TERMS`` name -> (ceiling on the squared coefficient, tau [s] of the binding point);
        ``(inf, nan)`` without usable points.
    """
    tau = np.asarray(tau, dtype=np.float64).reshape(-1)
    avar = np.asarray(avar, dtype=np.float64).reshape(-1)
    edf = np.asarray(edf, dtype=np.float64).reshape(-1)
    ok = np.isfinite(tau) & (tau > 0) & np.isfinite(avar) & (avar > 0) & np.isfinite(edf) \
        & (edf > 0)
    out = dict.fromkeys(TERMS, (math.inf, math.nan))
    k = int(np.count_nonzero(ok))
    if k == 0:
        return out
    t, a, nu = tau[ok], avar[ok], edf[ok]
    upper = CEILING_MARGIN * a * nu / chi2_ppf(alpha / k, nu)
    ratio = upper[:, None] / _basis(t)
    for j, name in enumerate(TERMS):
        i = int(np.argmin(ratio[:, j]))
        out[name] = (float(ratio[i, j]), float(t[i]))
    return out


def cap_terms(terms: dict[str, Term], ceilings: dict[str, tuple[float, float]]
              ) -> dict[str, Term]:
    """The terms with value and bounds capped at the curve's ceiling (coefficients, not
    squares: ``sqrt(C_j)``) where the term is not identified, each carrying ``ceiling`` and
    ``ceiling_tau_s``; a capped term says so in its ``method``. The maximum-likelihood
    ``estimate`` is left as fitted."""
    out: dict[str, Term] = {}
    for name, term in terms.items():
        c2, tau_c = ceilings.get(name, (math.inf, math.nan))
        cap = math.sqrt(c2) if math.isfinite(c2) else math.inf
        if term.identifiable:
            out[name] = replace(term, ceiling=cap, ceiling_tau_s=tau_c)
            continue
        capped = bool(term.hi95 > cap or term.value > cap)
        method = term.method
        if capped:
            method += (f"; capped at the curve's ceiling {cap:.3g} (its 95 % joint upper band "
                       f"at tau {tau_c:.3g} s: no term exceeds the curve)")
        out[name] = replace(term, value=min(term.value, cap), lo68=min(term.lo68, cap),
                            hi68=min(term.hi68, cap), lo95=min(term.lo95, cap),
                            hi95=min(term.hi95, cap), method=method, ceiling=cap,
                            ceiling_tau_s=tau_c, capped=capped)
    return out
