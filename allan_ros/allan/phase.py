"""The phase (angle) record every estimator of the Allan family works on.

The rate samples ``y`` (gyro rad/s, accel m/s^2 or fractional frequency) are integrated with
their sample mean removed::

    x[0] = 0,   x[k] = tau0 * sum_{i<k} (y[i] - mean(y)),   tau0 = 1 / fs.

Removing the mean rate adds a linear function of time to ``x``, which every estimator
annihilates exactly (they are built from second or third differences of ``x``), so it changes
nothing but the rounding error: it keeps ``|x|`` small, so a constant bias of any size does not
cost precision.  Phase input is treated the same way (its end-to-end linear trend is removed).

A module of its own (below :mod:`.deviations`, :mod:`.total`, :mod:`.theo` and
:mod:`.theo_h`, which all start from this record), with the argument checks of the sample
arrays.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from allan_ros.allan.taus import _check_fs, check_data_type
from allan_ros.base.validate import check_real, check_value_range

__all__ = ["BLOCK", "as_2d", "phase_from", "phase_record"]

BLOCK = 1 << 16          # samples per block in the vectorised loops


def as_2d(data: Any, axis: int, what: str = "data") -> tuple[np.ndarray, bool]:
    """``data`` as float64 (N, c) with samples along axis 0; flag True for 1-D input."""
    arr = check_real(data, what)
    if arr.ndim == 0:
        raise ValueError(f"{what} must be a 1-D or 2-D array, got a scalar")
    if arr.ndim > 2:
        raise ValueError(f"{what} must be a 1-D or 2-D array, got {arr.ndim} dimensions")
    if not -arr.ndim <= axis < arr.ndim:
        raise ValueError(f"axis {axis} out of range for {arr.ndim}-D {what}")
    if arr.ndim == 2 and axis % 2 == 1:
        arr = arr.T
    if arr.shape[0] == 0 or arr.size == 0:
        raise ValueError(f"{what} is empty")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{what} contains NaN or infinite values")
    check_value_range(arr, what)
    one_d = arr.ndim == 1
    return (arr[:, None] if one_d else arr), one_d


def _integrate_demeaned(col: np.ndarray, tau0: float, out: np.ndarray) -> None:
    """``out[:] = tau0 * cumsum(col - mean(col))``, blockwise, without an O(N) temporary.

    The mean is computed in two passes (pairwise sum, then the compensated sum of the
    residuals), so what is integrated has a zero mean to the last ulp.  Within blocks of
    ``BLOCK`` samples a plain running sum is used; the block offsets are accumulated with
    Neumaier's compensated summation, so the rounding error of ``out`` grows like
    ``sqrt(block)`` ulps of the running sum instead of ``sqrt(N)``.
    """
    n = col.shape[0]
    b = BLOCK
    mu = float(np.mean(col))
    buf = np.empty(min(b, n))
    parts = []
    for a in range(0, n, b):
        u = buf[: min(b, n - a)]
        np.subtract(col[a: a + b], mu, out=u)
        parts.append(float(np.add.reduce(u)))
    mu += math.fsum(parts) / n
    s = 0.0
    comp = 0.0
    for a in range(0, n, b):
        u = buf[: min(b, n - a)]
        np.subtract(col[a: a + b], mu, out=u)
        u *= tau0
        o = out[a: a + b]
        np.cumsum(u, out=o)
        total = float(o[-1])
        off = s + comp
        if off != 0.0:
            o += off
        t = s + total                                   # Neumaier step on the offsets
        if abs(s) >= abs(total):
            comp += (s - t) + total
        else:
            comp += (total - t) + s
        s = t


def phase_from(arr: np.ndarray, fs: float, data_type: str) -> np.ndarray:
    """Phase record (N_phase, c), Fortran order (contiguous columns), de-trended as documented."""
    n, c = arr.shape
    tau0 = 1.0 / fs
    if data_type == "rate":
        x = np.empty((n + 1, c), dtype=np.float64, order="F")
        x[0, :] = 0.0
        for j in range(c):
            _integrate_demeaned(arr[:, j], tau0, x[1:, j])
        return x
    if data_type == "phase":
        x = np.empty((n, c), dtype=np.float64, order="F")
        ramp = np.arange(n, dtype=np.float64) / max(n - 1, 1)
        for j in range(c):
            col = arr[:, j]
            x0 = float(col[0])
            slope = float(col[-1]) - x0
            x[:, j] = (col - x0) - slope * ramp
        return x
    raise ValueError(f"data_type must be 'rate', 'freq' or 'phase', got {data_type!r}")


def phase_record(data: Any, fs: float, data_type: str = "rate",
                 axis: int = 0) -> tuple[np.ndarray, bool]:
    """The phase (angle) record every estimator works on, and whether ``data`` was 1-D.

    Rate samples are integrated with their mean removed, phase samples have their end-to-end
    line removed (module docstring); the result has shape (N_phase, c), contiguous columns.

    Parameters
    ----------
    data : array_like, shape (N,) or (N, c)
        Rate or phase samples along ``axis``.
    fs : float
        Sample rate in Hz.
    data_type : {'rate', 'freq', 'phase'}
        What the samples are.
    axis : int
        Sample axis of ``data``.

    Returns
    -------
    x : ndarray, shape (N_phase, c)
        Phase record (units of the rate times seconds).
    one_d : bool
        True for 1-D ``data``.
    """
    fs = _check_fs(fs)
    data_type = check_data_type(data_type)
    arr, one_d = as_2d(data, axis)
    return phase_from(arr, fs, data_type), one_d

