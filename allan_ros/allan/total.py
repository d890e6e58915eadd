"""The total deviations: TOTDEV, MTOTDEV, TTOTDEV and HTOTDEV, with confidence intervals.

The total variances reach longer averaging times than the Allan family with more degrees of
freedom there, by extending the record (or each subsequence) with reflected copies of itself
(NIST SP 1065, W. J. Riley, *Handbook of Frequency Stability Analysis*, 2008, sec. 5.2.11-5.2.14;
D. A. Howe, "The total deviation approach to long-term characterization of frequency
stability", IEEE Trans. UFFC 47, 2000). ``N`` phase points ``x`` (the integrated, de-meaned rate
as in :mod:`allan_ros.allan.phase`), averaging factor ``m``, ``tau = m tau0``:

===========  ================================================================================
kind         variance
===========  ================================================================================
``totdev``   1/(2 tau^2 (N-2)) sum_{i=1}^{N-2} (x*[i-m] - 2 x[i] + x*[i+m])^2 (SP1065 eq. 25),
             x* the record extended at both ends by inverted reflection:
             x*[-j] = 2 x[0] - x[j], x*[N-1+j] = 2 x[N-1] - x[N-1-j], j = 1..N-2.
``mtotdev``  1/(2 tau^2 (N-3m+1)) sum_n [1/(6m) sum_{j<6m} z_n(j)^2] (SP1065 eq. 27): each
             subsequence of 3m phase points, its half-average slope removed, is extended by
             uninverted reflection to 9m points; z_n(j) = mean of the m-point blocks
             (b[j] - 2 b[j+m] + b[j+2m]) / m of that extension.
``ttotdev``  tau^2 / 3 * MTOTVAR (SP1065 eq. 28).
``htotdev``  1/(6 (N-3m+1)) sum_n [1/(6m) sum_{j<6m} h_n(j)^2] (SP1065 eq. 29), the same
             construction on subsequences of 3m *rate* samples (``N - 1`` of them), h_n(j) the
             second difference of m-sample averages (a third difference of the phase); at
             m = 1 the overlapping Hadamard deviation (Stable32, Howe et al. 2000); divided by
             its bias 1 + a(alpha) (:func:`htotvar_bias`), as Stable32 prints it.
===========  ================================================================================

Cost and exactness. TOTDEV: with ``x[0] = x[N-1] = 0`` (the de-trending of
:mod:`allan.phase` makes it so, and TOTVAR does not see a straight line) the extension is
an odd, ``P = 2(N-1)``-periodic sequence, and the sum over ``i = 1..N-2`` is half the sum over
one period. Two exact forms of it, each from one circular FFT autocorrelation of one period
for every ``m``: the phase form ``(6 R(0) - 8 R(m) + 2 R(2m)) / 2`` (``R`` of the extended
phase) and the rate form ``sum_{|L| < 2m} rho_m(L) R_y(L) / 2`` (``R_y`` of its first
difference, ``rho_m`` the autocorrelation of ``m`` times -1 then ``m`` times +1; ``O(m)``
per ``m``). The error estimate of each is the OADEV engine's calibrated FFT model
(:mod:`allan_ros.fast`): ``SAFETY C_FFT u sqrt(log2 P)`` times ``8 R(0)``, resp.
``R_y(0) sum |rho_m| / 2``, plus the rounding of the de-trending (``2 sqrt(S D) + D``,
``D = 9 u^2 max|x|^2 (N-2)``). Per ``m`` the form with the smaller estimate is taken (the rate
form at short ``m``, where the phase form cancels ``N/m``-fold, the phase form at long
``m``), and the direct O(N) sum wherever that estimate exceeds ``1e-10`` of the result
(short ``m`` when a rate random walk dominates the rate); ``test/test_total.py`` holds every
value within ``rel 1e-10`` of the direct sum (seen: below ``2e-13``). MTOTDEV, TTOTDEV and
HTOTDEV are direct vectorised sums over the subsequences, O(N m) per ``m`` (exact up to
summation rounding).

EDF (the chi-square interval of SP 1065 eq. 45): TOTVAR ``b N / m - c`` (SP 1065 Table 11,
Howe) for alpha = 0, -1, -2, Greenhall's OADEV EDF for phase noise (alpha = 2, 1, where TOTVAR
and AVAR agree); MTOTVAR and TTOTVAR ``b N / m - c`` (SP 1065 Table 12) for alpha = 2..-2;
HTOTVAR ``(N / m) / (b0 + b1 m / N)`` (SP 1065 Table 13) for alpha = 0..-4, Greenhall's OHDEV
EDF for alpha = 2, 1. ``N`` is the number of phase points. The noise type per tau is the
caller's or that of :func:`allan_ros.allan.noise_ident.identify` (the package's one rule).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.fft

from allan_ros.allan._fft_base import _C_FFT, _SAFETY, _TOL, _U
from allan_ros.allan.confidence import check_confidence, confidence_bounds
from allan_ros.allan.edf import greenhall_edf
from allan_ros.allan.noise_ident import ident_points, ident_sums, identify
from allan_ros.allan.phase import phase_record
from allan_ros.allan.result import AllanResult
from allan_ros.allan.taus import TauSpec, log_grid
from allan_ros.base.validate import check_fs

__all__ = ["TOTAL_KINDS", "totdev", "mtotdev", "ttotdev", "htotdev", "totvar_sums",
           "totvar_sums_direct", "long_grid", "make_result"]

TOTAL_KINDS: tuple[str, ...] = ("totdev", "mtotdev", "ttotdev", "htotdev")

#: relative error estimate above which the direct sum replaces the FFT one (the engine's)
_GATE = _TOL
#: elements of the (rows, 9m) work arrays of the subsequence sums per block
_WORK = 1 << 22

# SP 1065 Table 11 (TOTVAR), Table 12 (MTOTVAR/TTOTVAR), Table 13 (HTOTVAR)
_TOT_BC = {0: (1.50, 0.0), -1: (1.17, 0.22), -2: (0.93, 0.36)}
_MTOT_BC = {2: (1.90, 2.10), 1: (1.20, 1.40), 0: (1.10, 1.20), -1: (0.85, 0.50),
            -2: (0.75, 0.31)}
#: HTOTVAR bias 1 + a(alpha) (Howe et al. 2000; removed by Stable32, whose tables this matches)
_HTOT_BIAS = {0: 0.995, -1: 0.851, -2: 0.771, -3: 0.717, -4: 0.679}
_HTOT_B = {0: (0.559, 1.004), -1: (0.868, 1.140), -2: (0.938, 1.696), -3: (0.974, 2.554),
           -4: (1.276, 3.149)}


# --------------------------------------------------------------------------------------------
# grids
# --------------------------------------------------------------------------------------------
def long_grid(n_phase: int, fs: float, taus: TauSpec, m_max: int, *, m_min: int = 1,
              even: bool = False, tau_per_m: float = 1.0) -> tuple[np.ndarray,
                                                                   np.ndarray | None]:
    """Averaging factors of a long-tau kind: ``(m, tau_requested)``.

    Named grids as :func:`allan_ros.allan.taus.tau_grid` makes them (``'octave'``: powers of two,
    ``'decade'``: 1, 2, 4 x 10^k, ``'all'``, an int: points per decade), restricted to
    ``m_min <= m <= m_max`` (and even ``m`` when ``even``; a points-per-decade grid is rounded
    up to even factors); explicit averaging times [s] give one row each, in their order, at
    ``m = round(tau fs / tau_per_m)`` (Thêo1: ``tau = 0.75 m / fs``, ``tau_per_m = 0.75``), a
    time outside the valid range being an error.
    """
    fs = check_fs(fs)
    if m_max < m_min:
        raise ValueError(f"too few samples: {n_phase} phase points allow no averaging factor "
                         f">= {m_min}")
    if isinstance(taus, (bool, np.bool_)):
        raise ValueError(f"taus must be a string, an int or an array of seconds, got {taus!r}")
    if isinstance(taus, str):
        if taus == "octave":
            m = 2 ** np.arange(int(math.floor(math.log2(max(m_max, 1)))) + 1, dtype=np.int64)
        elif taus == "decade":
            dec = int(math.floor(math.log10(max(m_max, 1))))
            m = np.array([f * 10**k for k in range(dec + 1) for f in (1, 2, 4)], dtype=np.int64)
        elif taus == "all":
            m = np.arange(1, m_max + 1, dtype=np.int64)
        else:
            raise ValueError(
                f"unknown taus {taus!r}; expected 'octave', 'decade', 'all', an int "
                "(points per decade) or an array of averaging times in seconds")
    elif isinstance(taus, (int, np.integer)):
        if int(taus) < 1:
            raise ValueError(f"points per decade must be >= 1, got {taus}")
        m = log_grid(m_max, int(taus))
        if even:
            m = np.unique(m + (m % 2))
    else:
        t = np.atleast_1d(np.asarray(taus, dtype=np.float64)).ravel()
        if t.size == 0 or not np.all(np.isfinite(t)) or np.any(t <= 0):
            raise ValueError("taus must be finite, positive averaging times")
        mf = np.round(t * fs / tau_per_m)
        if even:
            mf = 2.0 * np.round(t * fs / tau_per_m / 2.0)
        bad = (mf < m_min) | (mf > m_max)
        if np.any(bad):
            raise ValueError(
                f"tau {t[bad].tolist()} s outside the valid range "
                f"[{m_min * tau_per_m / fs!r}, {m_max * tau_per_m / fs!r}] s")
        return mf.astype(np.int64), t
    m = m[(m >= m_min) & (m <= m_max)]
    if even:
        m = m[m % 2 == 0]
    if m.size == 0:
        raise ValueError(f"no valid averaging factor in [{m_min}, {m_max}] for taus={taus!r}")
    return m.astype(np.int64), None


# --------------------------------------------------------------------------------------------
# results
# --------------------------------------------------------------------------------------------
EdfFn = Callable[[int, np.ndarray], np.ndarray]


def make_result(kind: str, fs: float, x: np.ndarray, m: np.ndarray, tau: np.ndarray,
                var: np.ndarray, cnt: np.ndarray, edf_fn: EdfFn, noise_type: Any,
                confidence: float, one_d: bool, t_req: np.ndarray | None,
                alphas: tuple[int, ...] = (2, 1, 0, -1, -2),
                bias: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None
                ) -> AllanResult:
    """An :class:`~allan.result.AllanResult` from variances (k, c) at factors ``m`` (k,).

    The noise type per row and column is ``noise_type`` (an int or array, as in
    :func:`allan.deviations.oadev`) or, for None, :func:`allan.noise_ident.identify` on the
    phase record ``x`` (N, c) with the EDF function ``edf_fn(alpha, m) -> edf (k,)`` of the
    kind; the interval is the chi-square one of :func:`allan.confidence.confidence_bounds`.
    ``bias(alpha (k, c), m (k,)) -> factor (k, c)``, if given, divides the variance once the
    noise type is known (HTOTVAR's bias removal).
    """
    conf = check_confidence(confidence)
    k, c = var.shape
    if noise_type is None:
        mu = np.unique(m)
        ident = ident_sums(x, ident_points(mu))
        # the published EDFs of the total kinds may exceed the number of terms (the reflected
        # extension adds terms): no cap at ``cnt`` (Stable32 has none either)
        alpha, edf = identify(edf_fn, ident, np.full(k, np.inf), m)
    else:
        a = np.asarray(noise_type)
        if a.dtype.kind not in "iuf" or not np.all(np.round(a) == a):
            raise ValueError(f"noise_type must be None, an int alpha or an array of ints, "
                             f"got {noise_type!r}")
        a = a.astype(np.int64)
        if a.ndim == 0:
            a = np.full((k, c), int(a))
        elif a.shape == (k,):
            a = np.repeat(a[:, None], c, axis=1)
        elif a.shape != (k, c):
            raise ValueError(f"noise_type array must have shape ({k},) or ({k}, {c})")
        bad = sorted(set(np.unique(a).tolist()) - set(alphas))
        if bad:
            raise ValueError(f"noise_type alpha {bad} not defined for {kind} "
                             f"(valid: {list(alphas)})")
        alpha = a
        edf = np.empty((k, c))
        for av in np.unique(a).tolist():
            col = edf_fn(int(av), m)
            edf = np.where(a == av, col[:, None], edf)
    if bias is not None:
        var = var / bias(alpha, m)
    dev = np.sqrt(np.maximum(var, 0.0))
    lo, hi = confidence_bounds(dev, edf, conf)
    if one_d:
        dev, edf, lo, hi, alpha = dev[:, 0], edf[:, 0], lo[:, 0], hi[:, 0], alpha[:, 0]
    return AllanResult(kind=kind, fs=fs, m=m, tau=tau, dev=dev, n=cnt, edf=edf, lo=lo, hi=hi,
                       confidence=conf, n_samples=int(x.shape[0]) - 1, alpha=alpha,
                       tau_requested=t_req)


def _greenhall(kind_d: int, n_phase: int, sampled: bool) -> Callable[[int, int], float]:
    """Greenhall's EDF of the overlapping unmodified variance of order ``kind_d``."""
    return lambda a, mm: greenhall_edf(a, kind_d, mm, mm, mm, n_phase, sampled=sampled)


def totvar_edf(n_phase: int, sampled: bool = False) -> EdfFn:
    """EDF of TOTVAR: ``b N / m - c`` (SP 1065 Table 11) for alpha 0, -1, -2; Greenhall's OADEV
    EDF (d = 2, F = S = m) for alpha 2, 1; ``N`` phase points."""
    gh = _greenhall(2, n_phase, sampled)

    def f(alpha: int, m: np.ndarray) -> np.ndarray:
        mf = np.asarray(m, dtype=np.float64)
        if alpha in _TOT_BC:
            b, c = _TOT_BC[alpha]
            return np.maximum(b * n_phase / mf - c, 1.0)
        return np.array([gh(alpha, int(v)) if n_phase >= 2 * v + 1 else 1.0
                         for v in np.asarray(m).tolist()])
    return f


def mtotvar_edf(n_phase: int) -> EdfFn:
    """EDF of MTOTVAR and TTOTVAR: ``b N / m - c`` (SP 1065 Table 12), alpha 2..-2."""
    def f(alpha: int, m: np.ndarray) -> np.ndarray:
        b, c = _MTOT_BC[alpha]
        return np.maximum(b * n_phase / np.asarray(m, dtype=np.float64) - c, 1.0)
    return f


def htotvar_edf(n_phase: int, sampled: bool = False) -> EdfFn:
    """EDF of HTOTVAR: ``(N/m) / (b0 + b1 m / N)`` (SP 1065 Table 13) for alpha 0..-4;
    Greenhall's OHDEV EDF (d = 3, F = S = m) for alpha 2, 1."""
    gh = _greenhall(3, n_phase, sampled)

    def f(alpha: int, m: np.ndarray) -> np.ndarray:
        mf = np.asarray(m, dtype=np.float64)
        if alpha in _HTOT_B:
            b0, b1 = _HTOT_B[alpha]
            r = n_phase / mf
            return np.maximum(r / (b0 + b1 / r), 1.0)
        return np.array([gh(alpha, int(v)) if n_phase >= 3 * v + 1 else 1.0
                         for v in np.asarray(m).tolist()])
    return f


# --------------------------------------------------------------------------------------------
# TOTVAR sums
# --------------------------------------------------------------------------------------------
def _extended(col: np.ndarray) -> np.ndarray:
    """The record with the inverted reflections of SP 1065 eq. 25 on both ends, (3N-4,)."""
    n = col.shape[0]
    left = 2.0 * col[0] - col[n - 2:0:-1]            # x*[-(N-2)] .. x*[-1]
    right = 2.0 * col[-1] - col[n - 2:0:-1]          # x*[N] .. x*[2N-3]
    return np.concatenate([left, col, right])


def totvar_sums_direct(x: np.ndarray, m: Any) -> np.ndarray:
    """``sum_{i=1}^{N-2} (x*[i-m] - 2 x[i] + x*[i+m])^2`` per ``m`` (k,) and column of ``x``
    (N, c): the direct O(N) evaluation of SP 1065 eq. 25 (the reference; units of x^2), on
    the record less its end-to-end line (which TOTVAR does not see; it keeps the differences
    free of the rounding of a large drift)."""
    xa = np.asarray(x, dtype=np.float64)
    xa = xa[:, None] if xa.ndim == 1 else xa
    n = xa.shape[0]
    ramp = np.arange(n, dtype=np.float64) / (n - 1)
    xa = (xa - xa[0]) - (xa[-1] - xa[0]) * ramp[:, None]
    mi = np.atleast_1d(np.asarray(m, dtype=np.int64))
    out = np.empty((mi.size, xa.shape[1]))
    for j in range(xa.shape[1]):
        e = _extended(xa[:, j])
        o = n - 2                                     # index of x[0] in e
        mid = e[o + 1:o + n - 1]
        for k, mm in enumerate(mi.tolist()):
            d = (e[o + 1 - mm:o + n - 1 - mm] - mid) - (mid - e[o + 1 + mm:o + n - 1 + mm])
            out[k, j] = float(np.einsum("i,i->", d, d))
    return out


def _rho_abs(m: np.ndarray) -> np.ndarray:
    """``sum_{|L| < 2m} |rho_m(L)|`` of the rate form's weights (:func:`_rate_form`), in
    closed form: ``2m + 2 (sum_{L<=m} |2m - 3L| + m (m - 1) / 2)``."""
    mf = m.astype(np.float64)
    l0 = (2 * m) // 3                                  # 2m - 3L >= 0 up to L0
    l0f = l0.astype(np.float64)
    pos = 2.0 * mf * l0f - 1.5 * l0f * (l0f + 1.0)
    neg = 1.5 * (mf * (mf + 1.0) - l0f * (l0f + 1.0)) - 2.0 * mf * (mf - l0f)
    return 2.0 * mf + 2.0 * (pos + neg + mf * (mf - 1.0) / 2.0)


def totvar_sums(x: np.ndarray, m: Any) -> np.ndarray:
    """:func:`totvar_sums_direct` at FFT cost (module docstring), within rel. ``1e-10`` of it
    by the error estimate: per ``m`` the phase form
    ``(6 R(0) - 8 R(m) + 2 R(2m)) / 2`` or the rate form ``sum_L rho_m(L) R_y(L) / 2``,
    whichever error estimate is smaller, the direct sum where that estimate exceeds
    ``1e-10`` of the result.
    """
    xa = np.asarray(x, dtype=np.float64)
    xa = xa[:, None] if xa.ndim == 1 else xa
    n = xa.shape[0]
    mi = np.atleast_1d(np.asarray(m, dtype=np.int64))
    if np.any(mi < 1) or np.any(mi > n - 1):
        raise ValueError(f"averaging factors must be in 1..{n - 1} for {n} phase points")
    ramp = np.arange(n, dtype=np.float64) / (n - 1)
    period = 2 * (n - 1)
    fft_err = _SAFETY * _C_FFT * _U * math.sqrt(math.log2(period))
    y_ok = 2 * mi < period // 2 + 1             # the rate form's lags 0..2m do not wrap
    rho_abs = _rho_abs(mi[y_ok]) if np.any(y_ok) else np.zeros(0)
    out = np.empty((mi.size, xa.shape[1]))
    for j in range(xa.shape[1]):
        col = xa[:, j]
        z = (col - col[0]) - (col[-1] - col[0]) * ramp   # the same TOTVAR, z[0] = z[-1] = 0
        z[0] = 0.0
        z[-1] = 0.0
        per = np.concatenate([z[:-1], -z[:0:-1]])         # z[0..N-2], -z[N-1..1]: one period
        r = _circular_autocorr(per)
        s_x = 0.5 * (6.0 * r[0] - 8.0 * r[mi % period] + 2.0 * r[(2 * mi) % period])
        e_x = fft_err * 8.0 * r[0]
        s = s_x.copy()
        e = np.full(mi.size, e_x)
        if np.any(y_ok):
            ry = _circular_autocorr(np.diff(np.concatenate([per, per[:1]])))
            s_y = np.array([_rate_form(ry, mm) for mm in mi[y_ok].tolist()])
            e_y = fft_err * ry[0] * rho_abs / 2.0
            better = e_y < e[y_ok]
            idx = np.flatnonzero(y_ok)[better]
            s[idx], e[idx] = s_y[better], e_y[better]
        # the rounding of z = fl(x - line): each of the three points within u max|x|
        det = 9.0 * _U * _U * float(np.max(np.abs(col))) ** 2 * (n - 2)
        e = e + 2.0 * np.sqrt(np.abs(s) * det) + det
        bad = ~(e <= _GATE * np.abs(s))
        if np.any(bad):
            s[bad] = totvar_sums_direct(col, mi[bad])[:, 0]
        out[:, j] = s
    return out


def _circular_autocorr(v: np.ndarray) -> np.ndarray:
    spec = scipy.fft.rfft(v)
    return scipy.fft.irfft(spec.real ** 2 + spec.imag ** 2, v.size)


def _rate_form(ry: np.ndarray, m: int) -> float:
    """``sum_{|L| <= 2m} rho_m(L) R_y(L) / 2``: rho_m the autocorrelation of m times -1 then
    m times +1 (``2m - 3|L|`` to ``|L| = m``, ``|L| - 2m`` beyond)."""
    lag = np.arange(1, 2 * m, dtype=np.float64)
    rho = np.where(lag <= m, 2.0 * m - 3.0 * lag, lag - 2.0 * m)
    return 0.5 * (2.0 * m * float(ry[0]) + 2.0 * float(rho @ ry[1:2 * m]))


# --------------------------------------------------------------------------------------------
# the subsequence kinds (MTOTVAR, TTOTVAR, HTOTVAR)
# --------------------------------------------------------------------------------------------
def _half_average_detrend(sub: np.ndarray) -> np.ndarray:
    """Rows (r, L) less their half-average slope (SP 1065 sec. 5.2.12): the means of the first
    and last ``floor(L/2)`` points, ``ceil(L/2)`` samples apart... divided by their distance."""
    length = sub.shape[1]
    h = length // 2
    m1 = sub[:, :h].mean(axis=1)
    m2 = sub[:, length - h:].mean(axis=1)
    dist = (length + 1) / 2.0 if length % 2 else length / 2.0
    slope = (m2 - m1) / dist
    return sub - slope[:, None] * np.arange(length, dtype=np.float64)[None, :]


def _reflected_blocks_sumsq(sub: np.ndarray, m: int) -> np.ndarray:
    """For rows (r, 3m) de-trended: sum over j < 6m of ((b_j - 2 b_{j+m} + b_{j+2m}) / m)^2,
    b_j the sum of the m points from j of the 9m-point uninverted reflection."""
    ext = np.concatenate([sub[:, ::-1], sub, sub[:, ::-1]], axis=1)
    c = np.zeros((ext.shape[0], ext.shape[1] + 1))
    np.cumsum(ext, axis=1, out=c[:, 1:])
    b = c[:, m:] - c[:, :-m]                          # block sums b_0 .. b_{8m}
    d = (b[:, :6 * m] - 2.0 * b[:, m:7 * m] + b[:, 2 * m:8 * m]) / m
    return np.einsum("ij,ij->i", d, d)


def _subsequence_sums(seq: np.ndarray, m: int) -> float:
    """``sum_n [1/(6m) sum_j z_n(j)^2]`` over the ``len(seq) - 3m + 1`` subsequences of 3m
    points of ``seq`` (1-D), in blocks of rows."""
    nsub = seq.shape[0] - 3 * m + 1
    win = np.lib.stride_tricks.sliding_window_view(seq, 3 * m)
    rows = max(1, _WORK // (9 * m))
    parts = []
    for a in range(0, nsub, rows):
        sub = _half_average_detrend(np.asarray(win[a:a + rows], dtype=np.float64))
        parts.append(float(np.sum(_reflected_blocks_sumsq(sub, m))))
    return math.fsum(parts) / (6.0 * m)


def htotvar_bias(alpha: np.ndarray, m: np.ndarray) -> np.ndarray:
    """HTOTVAR's bias ``E[HTOTVAR] / HVAR = 1 + a`` (Howe, Beard, Greenhall, Riley, "A total
    estimator of the Hadamard function used for GPS operations", 32nd PTTI, 2000): 0.995,
    0.851, 0.771, 0.717, 0.679 for alpha = 0..-4; 1 for phase noise and at m = 1 (OHVAR)."""
    f = np.ones(alpha.shape)
    for a, b in _HTOT_BIAS.items():
        f = np.where(alpha == a, b, f)
    return np.where((np.asarray(m) == 1)[:, None], 1.0, f)


def _mtot_var(x: np.ndarray, m: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = x.shape[0]
    cnt = (n - 3 * m + 1).astype(np.int64)
    var = np.empty((m.size, x.shape[1]))
    for k, mm in enumerate(m.tolist()):
        for j in range(x.shape[1]):
            var[k, j] = _subsequence_sums(x[:, j], mm) / (2.0 * tau[k] ** 2 * cnt[k])
    return var, cnt


def _htot_var(x: np.ndarray, m: np.ndarray, fs: float) -> tuple[np.ndarray, np.ndarray]:
    n = x.shape[0]
    y = np.diff(x, axis=0) * fs                       # the rate samples (N - 1)
    cnt = np.where(m == 1, n - 3, n - 1 - 3 * m + 1).astype(np.int64)
    var = np.empty((m.size, x.shape[1]))
    for k, mm in enumerate(m.tolist()):
        for j in range(x.shape[1]):
            if mm == 1:   # the overlapping Hadamard variance (Stable32)
                d3 = x[3:, j] - 3.0 * x[2:-1, j] + 3.0 * x[1:-2, j] - x[:-3, j]
                var[k, j] = math.fsum(d3 * d3) * fs * fs / (6.0 * cnt[k])
            else:
                var[k, j] = _subsequence_sums(y[:, j], mm) / (6.0 * cnt[k])
    return var, cnt


# --------------------------------------------------------------------------------------------
# public deviations
# --------------------------------------------------------------------------------------------
def _total(kind: str, data: Any, fs: float, taus: TauSpec, data_type: str, noise_type: Any,
           confidence: float, axis: int) -> AllanResult:
    fs = check_fs(fs)
    x, one_d = phase_record(data, fs, data_type, axis)
    n = int(x.shape[0])
    sampled = data_type != "phase"
    alphas: tuple[int, ...] = (2, 1, 0, -1, -2)
    if kind == "totdev":
        m, t_req = long_grid(n, fs, taus, (n - 1) // 2)
        tau = m / fs
        cnt = np.full(m.size, n - 2, dtype=np.int64)
        var = totvar_sums(x, m) / (2.0 * tau[:, None] ** 2 * (n - 2))
        edf_fn = totvar_edf(n, sampled)
    elif kind in ("mtotdev", "ttotdev"):
        m, t_req = long_grid(n, fs, taus, (n - 1) // 3)
        tau = m / fs
        var, cnt = _mtot_var(x, m, tau)
        if kind == "ttotdev":
            var = var * (tau[:, None] ** 2 / 3.0)
        edf_fn = mtotvar_edf(n)
    else:
        m, t_req = long_grid(n, fs, taus, (n - 1) // 3)
        tau = m / fs
        var, cnt = _htot_var(x, m, fs)
        edf_fn, alphas = htotvar_edf(n, sampled), (2, 1, 0, -1, -2, -3, -4)
    if n < 4 or np.any(cnt < 1):
        raise ValueError(f"too few samples for {kind}: {n} phase points")
    return make_result(kind, fs, x, m, tau, var, cnt, edf_fn, noise_type, confidence, one_d,
                       t_req, alphas, htotvar_bias if kind == "htotdev" else None)


_DOC = """
    Parameters
    ----------
    data : array_like, shape (N,) or (N, c)
        Rate samples (``data_type='rate'``, integrated with their mean removed) or phase /
        angle samples (``'phase'``, end-to-end line removed), along ``axis``.
    fs : float
        Sample rate in Hz.
    taus : str, int or array_like
        ``'octave'`` (default), ``'decade'``, ``'all'``, points per decade, or averaging times
        in seconds (one row each; out of range: ValueError); see :func:`long_grid`.
    data_type : {'rate', 'freq', 'phase'}
        As in :func:`allan_ros.allan.deviations.oadev`.
    noise_type : None, int or array_like
        Power-law alpha of the rate noise for the EDF; None: identified per tau and column by
        :func:`allan_ros.allan.noise_ident.identify` (the package's rule).
    confidence : float
        Two-sided confidence level of ``[lo, hi]``, default 0.683.
    axis : int
        Sample axis of ``data``.

    Returns
    -------
    AllanResult
        ``kind`` this estimator's name, ``dev`` in units of the input rate (TTOTDEV: times
        seconds), ``lo``/``hi`` the chi-square interval with this kind's EDF.
"""


def _doc(fn: Callable[..., AllanResult]) -> Callable[..., AllanResult]:
    fn.__doc__ = (fn.__doc__ or "").rstrip() + "\n" + _DOC
    return fn


@_doc
def totdev(data: Any, fs: float = 1.0, *, taus: TauSpec = "octave", data_type: str = "rate",
           noise_type: Any = None, confidence: float = 0.683, axis: int = 0) -> AllanResult:
    """Total deviation (NIST SP 1065 eq. 25; Howe 2000), to tau = T/2.

    TOTVAR(tau) = 1/(2 tau^2 (N-2)) sum_{i=1}^{N-2} (x*[i-m] - 2x[i] + x*[i+m])^2 on the record
    extended by inverted reflection at both ends; one FFT for every tau (module docstring).
    EDF ``b N / m - c`` (SP 1065 Table 11), Greenhall's OADEV EDF for phase noise.
    """
    return _total("totdev", data, fs, taus, data_type, noise_type, confidence, axis)


@_doc
def mtotdev(data: Any, fs: float = 1.0, *, taus: TauSpec = "octave", data_type: str = "rate",
            noise_type: Any = None, confidence: float = 0.683, axis: int = 0) -> AllanResult:
    """Modified total deviation (NIST SP 1065 eq. 27; Howe & Vernotte, 31st PTTI, 1999).

    MTOTVAR(tau) = 1/(2 tau^2 (N-3m+1)) sum_n 1/(6m) sum_{j<6m} z_n(j)^2 over the subsequences
    of 3m points, half-average de-trended and extended by uninverted reflection to 9m points.
    EDF ``b N / m - c`` (SP 1065 Table 12). O(N m) per tau.
    """
    return _total("mtotdev", data, fs, taus, data_type, noise_type, confidence, axis)


@_doc
def ttotdev(data: Any, fs: float = 1.0, *, taus: TauSpec = "octave", data_type: str = "rate",
            noise_type: Any = None, confidence: float = 0.683, axis: int = 0) -> AllanResult:
    """Time total deviation (NIST SP 1065 eq. 28): TTOTDEV = tau / sqrt(3) * MTOTDEV.

    For rate input in rad/s an angle deviation in rad. EDF as for MTOTDEV.
    """
    return _total("ttotdev", data, fs, taus, data_type, noise_type, confidence, axis)


@_doc
def htotdev(data: Any, fs: float = 1.0, *, taus: TauSpec = "octave", data_type: str = "rate",
            noise_type: Any = None, confidence: float = 0.683, axis: int = 0) -> AllanResult:
    """Hadamard total deviation (NIST SP 1065 eq. 29; Howe et al., 32nd PTTI, 2000).

    HTOTVAR(tau) = 1/(6 (N-3m+1)) sum_n 1/(6m) sum_{j<6m} h_n(j)^2, the MTOTVAR construction
    on subsequences of 3m rate samples (second differences of m-sample averages); OHDEV at
    m = 1. EDF ``(N/m) / (b0 + b1 m/N)`` (SP 1065 Table 13), Greenhall's OHDEV EDF for phase
    noise. O(N m) per tau.
    """
    return _total("htotdev", data, fs, taus, data_type, noise_type, confidence, axis)
