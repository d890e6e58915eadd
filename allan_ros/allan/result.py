"""The result type of every deviation of the Allan family: :class:`AllanResult`.

It lives in a module of its own, below the estimators that build it (the six classic kinds in
:mod:`.deviations`, the total kinds in :mod:`.total`, Thêo1/ThêoBR/ThêoH in :mod:`.theo` and
:mod:`.theo_h`), so that each of them can import it without importing the others.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["AllanResult"]


@dataclass(frozen=True)
class AllanResult:
    """A deviation curve with its confidence intervals.

    Attributes
    ----------
    kind : str
        ``'adev'``, ``'oadev'``, ``'mdev'``, ``'hdev'``, ``'ohdev'`` or ``'tdev'``.
    fs : float
        Sample rate in Hz (``1 / tau0``).
    m : ndarray of int64, shape (k,)
        Averaging factors.
    tau : ndarray, shape (k,)
        Averaging times ``m / fs`` in seconds.
    dev : ndarray, shape (k,) or (k, c)
        The deviation, in units of the input rate (TDEV: rate units times seconds, i.e. angle).
    n : ndarray of int64, shape (k,)
        Number of terms in the sum of each estimate.
    edf : ndarray, same shape as ``dev``
        Equivalent degrees of freedom (Greenhall & Riley 2003).
    lo, hi : ndarray, same shape as ``dev``
        Lower and upper bound of the two-sided ``confidence`` chi-square interval on ``dev``.
    confidence : float
        Two-sided confidence level of ``[lo, hi]`` (default 0.683, "1 sigma").
    n_samples : int or None
        Rate samples the curve comes from (phase points - 1); for curves pooled over several
        windows, all samples of all windows. Used by the fit's record-length advice.
    alpha : ndarray of int64, same shape as ``dev``, or None
        The power-law noise type whose EDF the interval uses, per tau (and column): the
        caller's ``noise_type``, or the one chosen by :mod:`allan_ros.allan.noise_ident`.
    tau_requested : ndarray, shape (k,), or None
        For explicit averaging times: the time asked for on each row [s], beside the one used
        (``tau = m / fs``, the nearest whole number of samples).  Rows follow the request
        one to one, in its order, duplicates included.  None for the named grids.
    """

    kind: str
    fs: float
    m: np.ndarray
    tau: np.ndarray
    dev: np.ndarray
    n: np.ndarray
    edf: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    confidence: float
    n_samples: int | None = None
    alpha: np.ndarray | None = None
    tau_requested: np.ndarray | None = None

    @property
    def var(self) -> np.ndarray:
        """The variance ``dev**2`` (units of the input rate squared)."""
        return np.asarray(self.dev) ** 2

