"""The sums of squared differences of the phase behind the six classic kinds of the Allan family.

Second and third differences at lag ``m`` (:func:`diff_sumsq`), the inner sums of MVAR
(:func:`mod_sumsq`) and the overlapping Allan sums (:func:`oavar_sums`, direct O(N) per
averaging factor; :func:`oavar_sums_auto`, the FFT engine of :mod:`allan_ros.allan.fast` for
many factors).  The direct sums loop over the samples in blocks of :data:`allan.phase.BLOCK`,
so the working memory stays O(N c) whatever the number of averaging factors.  Apart from
:mod:`.deviations`, as the streaming accumulator and ThêoH use the sums without the estimators.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from allan_ros.allan.phase import BLOCK

__all__ = ["FAST_MIN_TAUS", "diff_sumsq", "mod_sumsq", "oavar_sums", "oavar_sums_auto"]


def diff_sumsq(x: np.ndarray, m: int, d: int, stride: int) -> tuple[Any, int]:
    """Sum of squares of the d-th order differences at lag m, stride ``stride``: of ``x``
    (N,), a float, or of each row of ``x`` (c, N), an array (c,) (the same numbers)."""
    rows = x[None, :] if x.ndim == 1 else x
    c, npts = rows.shape
    n = (npts - 1 - d * m) // stride + 1
    if n < 1:
        return (0.0 if x.ndim == 1 else np.zeros(c)), 0
    blk = max(1, min(n, BLOCK))
    b1 = np.empty((c, blk))
    b2 = np.empty((c, blk))
    partial: list[np.ndarray] = []
    for a in range(0, n, blk):
        ln = min(blk, n - a)
        s = a * stride
        e = s + (ln - 1) * stride + 1
        u1 = b1[:, :ln]
        u2 = b2[:, :ln]
        # first differences at lag m are formed first: they are small, so the rounding error
        # is relative to them and not to |x|
        if d == 2:
            np.subtract(rows[:, s + 2 * m: e + 2 * m: stride], rows[:, s + m: e + m: stride],
                        out=u1)
            np.subtract(rows[:, s + m: e + m: stride], rows[:, s:e:stride], out=u2)
            u1 -= u2
        else:  # d == 3: (x3 - x2) - 2 (x2 - x1) + (x1 - x0)
            np.subtract(rows[:, s + 3 * m: e + 3 * m: stride],
                        rows[:, s + 2 * m: e + 2 * m: stride], out=u1)
            np.subtract(rows[:, s + 2 * m: e + 2 * m: stride], rows[:, s + m: e + m: stride],
                        out=u2)
            u2 *= 2.0
            u1 -= u2
            np.subtract(rows[:, s + m: e + m: stride], rows[:, s:e:stride], out=u2)
            u1 += u2
        np.square(u1, out=u2)
        partial.append(np.add.reduce(u2, axis=1))   # pairwise summation along each row
    sums = np.array([math.fsum(p[i] for p in partial) for i in range(c)])
    return (float(sums[0]) if x.ndim == 1 else sums), n


def mod_sumsq(x: np.ndarray, m: int) -> tuple[Any, int]:
    """Sum over j of the squared inner sums v_j = sum_{i=j}^{j+m-1} (x[i+2m] - 2x[i+m] + x[i])
    of ``x`` (N,), a float, or of each row of ``x`` (c, N), an array (c,) (the same numbers).

    v_0 is summed directly; v_{j+1} = v_j + (x[j+3m] - 3x[j+2m] + 3x[j+m] - x[j]) is a running
    sum of small third differences (leapsecond.com adev_lib), carried across blocks.
    """
    rows = x[None, :] if x.ndim == 1 else x
    c, npts = rows.shape
    n = npts - 3 * m + 1
    if n < 1:
        return (0.0 if x.ndim == 1 else np.zeros(c)), 0
    first = (rows[:, 2 * m: 3 * m] - rows[:, m: 2 * m]) - (rows[:, m: 2 * m] - rows[:, 0:m])
    v = np.add.reduce(first, axis=1)    # pairwise (math.fsum of m terms: 3x the time of all)
    partial = [v * v]
    nd = n - 1          # number of increments
    blk = max(1, min(nd, BLOCK))
    b1 = np.empty((c, blk))
    b2 = np.empty((c, blk))
    for a in range(0, nd, blk):
        ln = min(blk, nd - a)
        u1 = b1[:, :ln]
        u2 = b2[:, :ln]
        np.subtract(rows[:, a + 3 * m: a + 3 * m + ln], rows[:, a + 2 * m: a + 2 * m + ln],
                    out=u1)
        np.subtract(rows[:, a + 2 * m: a + 2 * m + ln], rows[:, a + m: a + m + ln], out=u2)
        u2 *= 2.0
        u1 -= u2
        np.subtract(rows[:, a + m: a + m + ln], rows[:, a: a + ln], out=u2)
        u1 += u2                        # third difference at j = a .. a+ln-1
        np.cumsum(u1, axis=1, out=u1)
        u1 += v[:, None]
        v = u1[:, -1].copy()
        np.square(u1, out=u2)
        partial.append(np.add.reduce(u2, axis=1))   # pairwise summation along each row
    sums = np.array([math.fsum(p[i] for p in partial) for i in range(c)])
    return (float(sums[0]) if x.ndim == 1 else sums), n


def _check_phase_and_m(x: Any, m: Any) -> tuple[np.ndarray, bool, np.ndarray]:
    xa = np.asarray(x, dtype=np.float64)
    if xa.ndim not in (1, 2):
        raise ValueError(f"x must be a 1-D or 2-D array, got {xa.ndim} dimensions")
    if xa.shape[0] == 0 or xa.size == 0:
        raise ValueError("x is empty")
    one_d = xa.ndim == 1
    x2 = xa[:, None] if one_d else xa
    ma = np.atleast_1d(np.asarray(m))
    if ma.ndim != 1 or ma.size == 0:
        raise ValueError("m must be a non-empty 1-D array of averaging factors")
    if not np.all(np.equal(np.round(ma), ma)):
        raise ValueError("m must contain integers")
    mi = ma.astype(np.int64)
    if np.any(mi < 1):
        raise ValueError("averaging factors m must be >= 1")
    return x2, one_d, mi


def oavar_sums(x: np.ndarray, m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Overlapping Allan sums of squared second differences, direct O(N) per averaging factor.

    ``S[k] = sum_{j=0}^{N-2m-1} (x[j+2m] - 2 x[j+m] + x[j])^2`` along axis 0, with ``m = m[k]``,
    and ``count[k] = N - 2m``; AVAR(tau) = S / (2 tau^2 count) (NIST SP 1065 eq. 11; the
    paper's eq. 2).  ``x`` is the phase (angle) record, NOT divided by tau^2.

    Parameters
    ----------
    x : ndarray, shape (N,) or (N, c)
        Phase / angle samples (rad, m/s, s), samples along axis 0.
    m : array_like of int, shape (k,)
        Averaging factors, each with ``N - 2m >= 1``.

    Returns
    -------
    S : ndarray, shape (k,) or (k, c)
        Sums of squares (units of x squared).
    count : ndarray of int64, shape (k,)
        Number of terms, ``N - 2m``.
    """
    x2, one_d, mi = _check_phase_and_m(x, m)
    npts = x2.shape[0]
    count = npts - 2 * mi
    if np.any(count < 1):
        raise ValueError(f"averaging factor too large for {npts} phase points (need N - 2m >= 1)")
    c = x2.shape[1]
    out = np.empty((mi.size, c))
    rows = np.ascontiguousarray(x2.T)     # (c, N): every column per call (the same sums)
    for i, mm in enumerate(mi.tolist()):
        out[i] = diff_sumsq(rows, mm, 2, 1)[0]
    return (out[:, 0] if one_d else out), count.astype(np.int64)


#: From this many averaging factors on, :func:`oavar_sums_auto` uses the FFT engine of
#: :mod:`allan_ros.allan.fast` (measured crossover on a 2-core machine: ~150-350 taus for 1-4 M
#: samples; below it the direct O(N)-per-m loop is faster). ``taus='all'`` is always fast.
FAST_MIN_TAUS = 300


def oavar_sums_auto(x: np.ndarray, m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`oavar_sums` by the cheaper exact method: direct for few ``m``, FFT for many.

    Same contract and, to rel. 1e-9 (the fast engine's guaranteed error bound, with a direct
    fallback wherever its bound is not met), the same numbers as :func:`oavar_sums`.
    Non-finite input always takes the direct path (which propagates NaN).
    """
    mi = np.atleast_1d(np.asarray(m))
    if mi.size >= FAST_MIN_TAUS:
        arr = np.asarray(x, dtype=np.float64)
        if np.all(np.isfinite(arr)):
            from allan_ros.allan.fast import oavar_sums_fast

            return oavar_sums_fast(arr, mi)
    return oavar_sums(x, m)

