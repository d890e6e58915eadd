"""The paper's eq. 4: the overlapping Allan deviation straight from the rate samples.

:func:`oadev_rate_corrected` (the square of the inner sum, NIST SP 1065 eq. 9: the Allan
variance) and :func:`oadev_rate_printed` (the sum of squares as printed: not the Allan
variance), O(N m) per averaging factor: reference implementations that document the misprint,
apart from the estimators of :mod:`.deviations` (which never use them).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from allan_ros.allan.phase import as_2d
from allan_ros.allan.taus import _check_fs

__all__ = ["oadev_rate_corrected", "oadev_rate_printed"]


def _rate_ref_prep(rate: Any, fs: float, m: Any) -> tuple[np.ndarray, bool, np.ndarray]:
    _check_fs(fs)
    arr, one_d = as_2d(rate, 0, "rate")
    mi = np.atleast_1d(np.asarray(m))
    if mi.ndim != 1 or not np.all(np.round(mi) == mi) or np.any(mi < 1):
        raise ValueError("m must be integer averaging factors >= 1")
    mi = mi.astype(np.int64)
    if np.any(arr.shape[0] - 2 * mi + 1 < 1):
        raise ValueError(f"averaging factor too large for {arr.shape[0]} rate samples "
                         "(need N - 2m + 1 >= 1)")
    return arr, one_d, mi


def oadev_rate_corrected(rate: Any, fs: float, m: Any) -> np.ndarray:
    """Overlapping Allan deviation straight from the rate samples: the paper's eq. 4, corrected.

    AVAR(tau) = 1/(2 m^2 (N-2m+1)) sum_{j=0}^{N-2m} [ sum_{k=j}^{j+m-1} (y[k+m] - y[k]) ]^2
    with raw rate samples y (N of them) — the *square of the inner sum*, NIST SP 1065 eq. 9.
    It equals the angle form (eq. 2, :func:`oadev`) exactly; here it is evaluated literally
    with an O(N m) moving-window sum, as a reference only.

    Parameters
    ----------
    rate : array_like, shape (N,) or (N, c)
        Rate samples (rad/s, m/s^2, fractional frequency).
    fs : float
        Sample rate in Hz (not needed by the formula; checked for consistency of the API).
    m : int or array_like of int, shape (k,)
        Averaging factors.

    Returns
    -------
    ndarray, shape (k,) or (k, c)
        Deviations in units of the rate.
    """
    arr, one_d, mi = _rate_ref_prep(rate, fs, m)
    y = arr - arr.mean(axis=0)
    n = y.shape[0]
    out = np.empty((mi.size, y.shape[1]))
    for i, mm in enumerate(mi.tolist()):
        dy = y[mm:] - y[:-mm]                         # (N - m, c): y[k+m] - y[k]
        win = np.lib.stride_tricks.sliding_window_view(dy, mm, axis=0)  # (N-2m+1, c, m)
        inner = win.sum(axis=-1)                      # sum_{k=j}^{j+m-1}
        cnt = n - 2 * mm + 1
        out[i] = np.sqrt(np.sum(inner * inner, axis=0) / (2.0 * mm * mm * cnt))
    return out[:, 0] if one_d else out


def oadev_rate_printed(rate: Any, fs: float, m: Any) -> np.ndarray:
    """The paper's eq. 4 *as printed*: a sum of squares instead of the square of the sum.

    "AVAR" = 1/(2 m^2 (N-2m+1)) sum_{j=0}^{N-2m} sum_{k=j}^{j+m-1} (y[k+m] - y[k])^2 with raw
    rate samples (the averaging bars dropped, as the paper's authors note).  This is NOT the
    Allan variance: its expectation happens to agree for white rate noise (sigma^2 / m), but
    every realisation differs, and for correlated noise it is wrong (a rate ramp R gives
    R^2 tau tau0 / 2 instead of R^2 tau^2 / 2).  Kept to document the misprint.

    Parameters
    ----------
    rate : array_like, shape (N,) or (N, c)
        Rate samples.
    fs : float
        Sample rate in Hz (unused by the formula).
    m : int or array_like of int, shape (k,)
        Averaging factors.

    Returns
    -------
    ndarray, shape (k,) or (k, c)
        Square root of the printed expression.
    """
    arr, one_d, mi = _rate_ref_prep(rate, fs, m)
    y = arr - arr.mean(axis=0)
    n = y.shape[0]
    out = np.empty((mi.size, y.shape[1]))
    for i, mm in enumerate(mi.tolist()):
        dy = y[mm:] - y[:-mm]
        win = np.lib.stride_tricks.sliding_window_view(dy * dy, mm, axis=0)
        cnt = n - 2 * mm + 1
        out[i] = np.sqrt(win.sum(axis=-1).sum(axis=0) / (2.0 * mm * mm * cnt))
    return out[:, 0] if one_d else out
