"""Chi-square confidence intervals of the Allan family (NIST SP 1065 eq. 45).

:func:`confidence_bounds` turns a deviation and its equivalent degrees of freedom (from
:mod:`allan.edf` / :mod:`allan.edf_array`, or the published EDFs of the total and Thêo kinds)
into a two-sided interval; :func:`chi2_ppf` gives scipy.stats' chi-square quantiles from
scipy.special (without importing scipy.stats, which costs seconds), once per distinct EDF.
Apart from the EDF algorithms: the fit and the monitor use the quantiles without them, the
total and Thêo kinds the bounds with EDFs of their own.
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np
from scipy import special

from allan_ros.allan.chebyshev import cheb_pieces

__all__ = ["check_confidence", "chi2_ppf", "confidence_bounds"]


def check_confidence(confidence: float) -> float:
    """``confidence`` as a float in (0, 1), else ValueError."""
    c = float(confidence)
    if not (0.0 < c < 1.0):
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    return c


_PPF_THREAD_MIN = 1 << 15     # distinct EDFs from which chi2_ppf uses two threads
_PPF_PIECE = 1 << 13


def chi2_ppf(q: float, df: Any) -> np.ndarray:
    """Quantile ``q`` of the chi-square distribution with ``df`` degrees of freedom.

    The numbers of ``scipy.stats.chi2.ppf(q, df)`` (its formula, ``2 gammaincinv(df/2, q)``,
    from ``scipy.special``, without importing ``scipy.stats``, which costs seconds), computed
    once per distinct ``df``: a curve's columns share most of their EDFs, and each quantile is
    an iterative inversion (up to ~6 us for df < 2): many are shared out to two threads.

    Parameters
    ----------
    q : float
        Probability in (0, 1).
    df : array_like
        Degrees of freedom (> 0).

    Returns
    -------
    ndarray
        The quantiles, shape of ``df``.
    """
    e = np.asarray(df, dtype=np.float64)
    if e.size <= 1:
        return np.asarray(2.0 * special.gammaincinv(0.5 * e, q), dtype=np.float64)
    u, inv = np.unique(e.ravel(), return_inverse=True)
    a = 0.5 * u
    if a.size < _PPF_THREAD_MIN:
        g = special.gammaincinv(a, q)
    else:  # two threads over pieces (an elementwise ufunc releases the GIL: the same numbers)
        g = np.empty_like(a)

        def piece(p0: int) -> None:
            g[p0:p0 + _PPF_PIECE] = special.gammaincinv(a[p0:p0 + _PPF_PIECE], q)

        with ThreadPoolExecutor(max_workers=2) as pool:
            list(pool.map(piece, range(0, a.size, _PPF_PIECE)))
    return (2.0 * g)[inv].reshape(e.shape)


#: distinct EDFs from which :func:`confidence_bounds` interpolates the quantiles, the EDFs
#: below which it never does, and the width in ln(edf) of its interpolation pieces
_PPF_FAST_MIN = 4096
_PPF_EXACT_BELOW = 1.0
_PPF_WIDTH = 0.25
_PPF_NODES = 10


def _chi2_ppf_sorted(qs: tuple[float, ...], u: np.ndarray) -> list[np.ndarray]:
    """:func:`chi2_ppf` for each probability of ``qs`` at distinct sorted EDFs ``u`` (k,):
    exact (scipy) for fewer than ``_PPF_FAST_MIN`` of them and below ``_PPF_EXACT_BELOW``; else
    ``ln(chi2_q(nu) / nu)``, an analytic function of ``ln nu``, interpolated on pieces
    ``_PPF_WIDTH`` wide in ``ln nu`` from its exact values at ``_PPF_NODES`` Chebyshev points
    each (:func:`cheb_pieces`, one set of weights for every ``q``: 40 quantiles per factor e of
    EDF instead of one per EDF).  The tests hold the result within rel. 1e-12 of
    scipy.stats.chi2.ppf."""
    if u.size < _PPF_FAST_MIN:
        return [chi2_ppf(q, u) for q in qs]
    outs = [np.empty(u.size) for _ in qs]
    low = ~(u >= _PPF_EXACT_BELOW) | ~np.isfinite(u)   # small (or infinite) EDFs: exact
    if np.any(low):
        for out, q in zip(outs, qs):
            out[low] = chi2_ppf(q, u[low])
    v = np.log(u[~low])
    if v.size:
        lo = math.floor(float(v[0]) / _PPF_WIDTH) * _PPF_WIDTH
        edges = np.arange(lo, float(v[-1]) + _PPF_WIDTH, _PPF_WIDTH)
        if edges.size < 2:
            edges = np.array([lo, lo + _PPF_WIDTH])
        piece = np.clip(np.searchsorted(edges, v, side="right") - 1, 0, edges.size - 2)
        ys = cheb_pieces(
            v, piece, edges,
            lambda t: np.stack([np.log(2.0 * special.gammaincinv(0.5 * np.exp(t), q)) - t
                                for q in qs]),
            _PPF_NODES)
        for out, y in zip(outs, ys):
            out[~low] = np.exp(y + v)
    return outs


def confidence_bounds(dev: Any, edf: Any, confidence: float = 0.683
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Chi-square confidence interval of a deviation (NIST SP 1065 eq. 45).

    ``lo = dev * sqrt(edf / chi2_{(1+p)/2}(edf))``, ``hi = dev * sqrt(edf / chi2_{(1-p)/2}(edf))``
    with ``p = confidence``: a two-sided interval, probability ``(1-p)/2`` in each tail.
    The quantiles are computed once per distinct EDF; for thousands of distinct EDFs they are
    interpolated in ``ln(edf)`` (within rel. 1e-12 of scipy.stats.chi2.ppf, tested).

    Parameters
    ----------
    dev : array_like
        Deviations (any units).
    edf : array_like
        Equivalent degrees of freedom (> 0), broadcastable against ``dev``.
    confidence : float
        Two-sided confidence level in (0, 1); default 0.683.

    Returns
    -------
    lo, hi : ndarray
        Lower and upper bounds, same units as ``dev``.
    """
    p = check_confidence(confidence)
    dv = np.asarray(dev, dtype=np.float64)
    e = np.asarray(edf, dtype=np.float64)
    if np.any(~(e > 0)):
        raise ValueError("edf must be > 0")
    # once per distinct EDF (a curve's columns share most of theirs), both quantiles
    uq, inv = np.unique(e.ravel(), return_inverse=True)
    q_hi, q_lo = (q[inv].reshape(e.shape)
                  for q in _chi2_ppf_sorted((0.5 * (1.0 + p), 0.5 * (1.0 - p)), uq))
    lo = dv * np.sqrt(e / q_hi)
    hi = dv * np.sqrt(e / q_lo)
    return np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
