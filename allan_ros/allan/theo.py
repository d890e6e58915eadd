"""Thêo1: a two-sample variance that reaches tau = 0.75 T, direct and at FFT cost.

NIST SP 1065 eq. 30 (D. A. Howe and T. N. Tasset, "Thêo1: characterization of very long-term
frequency stability", 18th EFTF, 2004), ``N`` phase points, even ``m >= 10``, effective
averaging time ``tau = 0.75 m tau0``::

    Theo1(m) = 1 / (0.75 (N-m) (m tau0)^2) S(m),
    S(m) = sum_{i=0}^{N-m-1} sum_{u=1}^{m/2} (1/u) (x[i] - x[i+u] + x[i+m] - x[i+m-u])^2 .

Direct, ``S`` costs O(N m) per ``m`` (:func:`theo1_sums_direct`). :func:`theo1_sums` takes
it from the lag-domain engine of :mod:`allan_ros.allan.theo_lag` (one FFT autocorrelation of the
rate per record for every ``m``, then ``O(m log^2 m)`` per ``m``; its error estimate below
``1e-10 S`` by construction, in ``longdouble`` where float64 does not reach it), and only
where that estimate fails (a few-term ``m`` within a few points of ``N``) from the blocked
expansion below; the records' columns run two at a time (numpy's FFTs release the GIL).

The blocked expansion. With ``s = m/2``, ``A_i = x[i] + x[i+m]``, ``K[o] = [o <= s]/o +
[o >= s]/(m-o)`` (o = 1..m-1) the square expands exactly into::

    S = H_s sum_i A_i^2 - 2 sum_i A_i (K * x)_i + sum_o K[o] sum_i x[i+o]^2 + 2 T,
    T = sum_{u=1}^{s} (1/u) [R(m-2u) - F_x(m, u) - F_xr(m, u)],

``H_s`` the harmonic number, ``(K * x)_i = sum_o K[o] x[i+o]`` one FFT correlation,
``R`` the autocorrelation (one FFT), and the two corner sums ``F = sum_{p+q<m, q-p even >= 0}
x[p] x[q] 2/(m-(q-p))`` of the record and of the reversed record (the lagged products that
the window of ``i`` leaves out at both ends), each a half convolution
(:func:`allan_ros.allan.theo_lag.corner_sums`, ``O(m log^2 m)``).

The expansion cancels terms of size ``E = H_s sum A^2 + sum K x^2`` down to ``S``; the
sum over ``i`` is cut into blocks of ``4 m`` terms, each less its own least-squares quadratic
on its span of ``5 m`` points (Thêo1 does not see a line; a quadratic ``a t^2`` adds
``2 a u (m - u)`` to every term of lag ``u``, whose share of ``S`` is added back in closed form
from prefix sums of the residual), so that ``E / S`` stays of order ``H_s`` whatever the record
length. Error estimate per block: ``4 u log2(n_fft) E'`` (``u = 2^-53``, ``E' = E`` plus
``H_s`` times twice ``R(0)`` and four times the energy of the first and last ``m`` points,
which bound the corner and lag terms); the estimates of the blocks add up, and where their
sum exceeds ``5e-12 S`` the worst blocks are redone in blocks 8 times shorter until it does
not (directly below 64 terms). This estimate is empirical (not a proven bound), as is the
lag engine's; ``test/test_total.py`` holds :func:`theo1_sums` within rel. ``1e-10`` of
:func:`theo1_sums_direct` and the lag engine within its own estimate (seen: ``1e-14 ..
5e-12`` relative, below 0.3 of the estimate). Half-widths ``m/2 <= 32`` are summed directly
on this path.

EDF (SP 1065 sec. 5.2.14, Howe & Tasset 2004), ``r = 0.75 m`` and ``N`` phase points:

* alpha = 2:  ``0.86 (N+1)(N - 4r/3) / (N - r) * r / (r + 1.14)``
* alpha = 1:  ``(4.798 N^2 - 6.374 N r + 12.387 r) / (sqrt(r + 36.6) (N - r)) * r / (r + 0.3)``
* alpha = 0:  ``((4.1 N + 0.8) / r - (3.1 N + 6.5) / N) * r^1.5 / (r^1.5 + 5.2)``
* alpha = -1: ``(2 N^2 - 1.3 N r - 3.5 r) / (N r) * r^3 / (r^3 + 2.3)``
* alpha = -2: ``(4.4 N - 2) / (2.9 r) * ((4.4 N - 1)^2 - 8.6 r (4.4 N - 1) + 11.4 r^2) /
  (4.4 N - 3)^2``

(no published reference table lists Thêo1 bounds: these are not pinned by a test against
Stable32). Thêo1 is biased against AVAR for every noise type but white FM; this module
returns it unbiased-for-white-FM, as Stable32 prints it with alpha = 0.
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np

import allan_ros.allan.theo_lag as theo_lag
from allan_ros.allan._fft_base import _MAX_THREADS
from allan_ros.allan.phase import phase_record
from allan_ros.allan.result import AllanResult
from allan_ros.allan.taus import TauSpec
from allan_ros.allan.total import EdfFn, long_grid, make_result
from allan_ros.base.validate import check_fs

__all__ = ["theo1", "theo1_sums", "theo1_sums_direct", "theo1_edf"]

_U = 2.0 ** -53
#: relative error bound above which a block is summed directly; the bound's constant
_GATE = 5e-12
_ERR = 4.0
#: terms per block of the FFT path, in units of m
_BLOCK_TERMS = 4
#: blocks of fewer terms are summed directly
_MIN_BLOCK = 64
#: below this half-width s the direct O(N s) sum is used (it is cheaper and exact)
_DIRECT_S = 32
#: elements per batch of the divide-and-conquer work arrays
_BATCH = 1 << 22
#: records at least this long are processed two columns at a time
_THREAD_MIN_N = 1 << 16


def theo1_sums_direct(x: np.ndarray, m: Any) -> np.ndarray:
    """``S(m)`` of the module docstring per ``m`` (k,) and column of ``x`` (N, c), directly:
    O(N m) per ``m`` (the reference)."""
    xa = np.asarray(x, dtype=np.float64)
    xa = xa[:, None] if xa.ndim == 1 else xa
    n_all = xa.shape[0]
    mi = np.atleast_1d(np.asarray(m, dtype=np.int64))
    out = np.zeros((mi.size, xa.shape[1]))
    for j in range(xa.shape[1]):
        col = xa[:, j]
        for k, mm in enumerate(mi.tolist()):
            n = n_all - mm
            parts = []
            for u in range(1, mm // 2 + 1):
                d = (col[:n] - col[u:u + n]) + (col[mm:mm + n] - col[mm - u:mm - u + n])
                parts.append(float(np.dot(d, d)) / u)
            out[k, j] = math.fsum(parts)
    return out


def _kernel(m: int) -> np.ndarray:
    """``K[o]``, o = 0..m-1 (K[0] = 0)."""
    s = m // 2
    o = np.arange(m, dtype=np.float64)
    k = np.zeros(m)
    k[1:s + 1] += 1.0 / o[1:s + 1]
    k[s:] += 1.0 / (m - o[s:])
    return k


def _fast_len(n: int) -> int:
    """The smallest 2^k or 3 2^k that is >= n."""
    p = 1 << int(math.ceil(math.log2(max(n, 2))))
    return 3 * p // 4 if 3 * p // 4 >= n else p


def _theo1_fft(zb: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray]:
    """``(S(m), error bound)`` per row of ``zb`` (nb, L): each row a record of its own
    (``L - m`` terms), de-trended here, by the expansion of the module docstring."""
    nb, n_all = zb.shape
    # each row less its least-squares quadratic a t^2 + b t + c (orthogonal basis): Thêo1 does
    # not see the line, and the quadratic adds c_u = 2 a u (m - u) to every term of lag u,
    # whose contribution is added back exactly below
    tc = np.arange(n_all, dtype=np.float64) - 0.5 * (n_all - 1)
    q2 = tc * tc - float(np.mean(tc * tc))
    a2 = (zb @ q2) / float(q2 @ q2)
    a1 = (zb @ tc) / float(tc @ tc)
    z = zb - zb.mean(axis=1, keepdims=True) - a1[:, None] * tc[None, :] - a2[:, None] * q2[None, :]
    n = n_all - m
    s = m // 2
    a = z[:, :n] + z[:, m:m + n]
    kern = _kernel(m)
    # lags and correlation offsets up to m: n_all + m points suffice (no circular wrap)
    nfft = _fast_len(n_all + m)
    spec = np.fft.rfft(z, nfft, axis=1)
    c = np.fft.irfft(spec * np.conj(np.fft.rfft(kern, nfft))[None, :], nfft, axis=1)[:, :n]
    r_full = np.fft.irfft(spec.real ** 2 + spec.imag ** 2, nfft, axis=1)
    p2 = np.zeros((nb, n_all + 1))
    np.cumsum(z * z, axis=1, out=p2[:, 1:])
    harm = float(np.sum(1.0 / np.arange(1, s + 1)))
    sq_a = np.einsum("ij,ij->i", a, a)
    o = np.arange(1, m)
    sq_k = (p2[:, o + n] - p2[:, o]) @ kern[1:]
    u = np.arange(1, s + 1)
    rt = r_full[:, m - 2 * u] @ (1.0 / u)
    corners = theo_lag.corner_sums(np.concatenate([z, z[:, ::-1]]), m)[0]
    t = rt - corners[:nb] - corners[nb:]
    total = harm * sq_a - 2.0 * np.einsum("ij,ij->i", a, c) + sq_k + 2.0 * t
    # the quadratic's share: sum_u (1/u) sum_i [2 c_u W_iu + c_u^2], W the residual's terms
    pz = np.zeros((nb, n_all + 1))
    np.cumsum(z, axis=1, out=pz[:, 1:])

    def win(o: np.ndarray) -> np.ndarray:
        return pz[:, n + o] - pz[:, o]

    w_sum = win(np.zeros(1, dtype=np.int64)) - win(u) + win(np.full(1, m)) - win(m - u)
    cu = 2.0 * a2[:, None] * (u * (m - u))[None, :]
    total = total + np.einsum("bu,bu->b", cu / u[None, :], 2.0 * w_sum + n * cu)
    ends = p2[:, m] + (p2[:, n_all] - p2[:, n_all - m])
    energy = harm * (sq_a + 2.0 * r_full[:, 0] + 4.0 * ends) + sq_k
    bound = _ERR * _U * math.log2(nfft) * energy
    return total, bound


def _theo1_range(z: np.ndarray, m: int, i0: int, n: int, kb: int) -> float:
    """``S(m)`` restricted to the terms ``i0 <= i < i0 + n`` of ``z``, in blocks of ``kb``
    terms; a block whose bound fails is redone in blocks 8 times shorter (its quadratic fits
    a shorter span better), directly below ``_MIN_BLOCK`` terms."""
    if kb < _MIN_BLOCK or n < _MIN_BLOCK:
        return float(theo1_sums_direct(z[i0:i0 + n + m], [m])[0, 0])
    kb = min(kb, n)
    nfull = n // kb
    parts: list[float] = []
    rows = max(1, _BATCH // (8 * (kb + m)))
    win = np.lib.stride_tricks.sliding_window_view(z[i0:i0 + n + m], kb + m)
    starts: list[np.ndarray] = []
    vals: list[np.ndarray] = []
    bounds: list[np.ndarray] = []
    for r0 in range(0, nfull, rows):
        idx = np.arange(r0, min(r0 + rows, nfull)) * kb
        v, bd = _theo1_fft(np.asarray(win[idx]), m)
        starts.append(idx)
        vals.append(v)
        bounds.append(bd)
    if nfull:
        st, va, bo = np.concatenate(starts), np.concatenate(vals), np.concatenate(bounds)
        # the errors add: the total passes if the summed bounds do; else the worst blocks
        # (largest bound relative to their value) are redone until it does
        bad = np.zeros(va.size, dtype=bool)
        if not bo.sum() <= _GATE * abs(va.sum()):
            order = np.argsort(-(bo / np.maximum(np.abs(va), 1e-300)))
            left = bo.sum()
            for i in order.tolist():
                if left <= _GATE * abs(va.sum()):
                    break
                bad[i] = True
                left -= bo[i]
        parts.extend(va[~bad].tolist())
        for j0 in st[bad].tolist():
            parts.append(_theo1_range(z, m, i0 + j0, kb, kb // 8))
    rest = n - nfull * kb
    if rest:
        parts.append(_theo1_range(z, m, i0 + nfull * kb, rest, rest))   # one shorter block
    return math.fsum(parts)


def _theo1_col(z: np.ndarray, m: int) -> float:
    """``S(m)`` of one column: direct for ``m/2 <= _DIRECT_S``, else by blocks of
    ``_BLOCK_TERMS m`` terms (:func:`_theo1_range`)."""
    n = z.shape[0] - m
    if m // 2 <= _DIRECT_S:
        return float(theo1_sums_direct(z, [m])[0, 0])
    seg_v, seg_b = _theo1_fft(z[None, :n + m], m) if n <= _BLOCK_TERMS * m else (None, None)
    if seg_v is not None and seg_b is not None and seg_b[0] <= _GATE * abs(seg_v[0]):
        return float(seg_v[0])
    return _theo1_range(z, m, 0, n, _BLOCK_TERMS * m)


def theo1_sums(x: np.ndarray, m: Any) -> np.ndarray:
    """:func:`theo1_sums_direct` at FFT cost (module docstring): the lag engine of
    :mod:`allan_ros.allan.theo_lag`, the blocked expansion where its estimate exceeds ``1e-10 S``.

    Parameters
    ----------
    x : ndarray, shape (N,) or (N, c)
        Phase / angle record.
    m : array_like of int, shape (k,)
        Even averaging factors, ``2 <= m <= N - 1``.

    Returns
    -------
    ndarray, shape (k, c)
        ``S(m)`` (units of x squared).
    """
    xa = np.asarray(x, dtype=np.float64)
    xa = xa[:, None] if xa.ndim == 1 else xa
    n_all = xa.shape[0]
    mi = np.atleast_1d(np.asarray(m, dtype=np.int64))
    if np.any(mi % 2) or np.any(mi < 2) or np.any(mi > n_all - 1):
        raise ValueError(f"Thêo1 averaging factors must be even, in 2..{n_all - 1}")
    out = np.empty((mi.size, xa.shape[1]))

    def column(j: int) -> None:
        col = np.ascontiguousarray(xa[:, j])
        rec = theo_lag.LagRecord.make(col, int(mi.max()) - 1)
        for k, mm in enumerate(mi.tolist()):
            if 2 * mm > n_all and mm // 2 > _DIRECT_S:
                # fewer terms than the window: the whole-record expansion needs no longdouble
                # autocorrelation (the lag engine's cancellation grows as m / (N - m))
                v1, b1 = _theo1_fft(col[None, :], mm)
                if b1[0] <= theo_lag._TOL * abs(v1[0]):
                    out[k, j] = v1[0]
                    continue
            v, _, ok = theo_lag.theo1_lag_sums(rec, mm)
            out[k, j] = v if ok else _theo1_col(col, mm)

    cols = range(xa.shape[1])
    if xa.shape[1] > 1 and n_all >= _THREAD_MIN_N:
        # numpy's FFTs and array operations release the GIL: two columns at a time
        with ThreadPoolExecutor(_MAX_THREADS) as pool:
            list(pool.map(column, cols))
    else:
        for j in cols:
            column(j)
    return out


def theo1_edf(n_phase: int) -> EdfFn:
    """Thêo1's EDF (module docstring; SP 1065 sec. 5.2.14) for ``n_phase`` points."""
    nn = float(n_phase)

    def f(alpha: int, m: np.ndarray) -> np.ndarray:
        r = 0.75 * np.asarray(m, dtype=np.float64)
        if alpha == 2:
            e = 0.86 * (nn + 1) * (nn - 4 * r / 3) / (nn - r) * r / (r + 1.14)
        elif alpha == 1:
            e = ((4.798 * nn * nn - 6.374 * nn * r + 12.387 * r)
                 / (np.sqrt(r + 36.6) * (nn - r)) * r / (r + 0.3))
        elif alpha == 0:
            e = ((4.1 * nn + 0.8) / r - (3.1 * nn + 6.5) / nn) * r ** 1.5 / (r ** 1.5 + 5.2)
        elif alpha == -1:
            e = (2 * nn * nn - 1.3 * nn * r - 3.5 * r) / (nn * r) * r ** 3 / (r ** 3 + 2.3)
        else:
            b = 4.4 * nn
            e = ((b - 2) / (2.9 * r) * ((b - 1) ** 2 - 8.6 * r * (b - 1) + 11.4 * r * r)
                 / (b - 3) ** 2)
        return np.maximum(e, 1.0)
    return f


def theo1(data: Any, fs: float = 1.0, *, taus: TauSpec = "octave", data_type: str = "rate",
          noise_type: Any = None, confidence: float = 0.683, axis: int = 0) -> AllanResult:
    """Thêo1 deviation (NIST SP 1065 eq. 30; Howe & Tasset 2004), to tau = 0.75 T.

    Theo1(m) = 1/(0.75 (N-m) (m tau0)^2) sum_{i<N-m} sum_{u=1}^{m/2} (1/u)
    (x[i] - x[i+u] + x[i+m] - x[i+m-u])^2 at the effective ``tau = 0.75 m tau0``, ``m`` even,
    ``10 <= m <= N - 1``; FFT cost (module docstring). EDF of Howe & Tasset (module docstring).

    Parameters
    ----------
    data : array_like, shape (N,) or (N, c)
        Rate or phase samples along ``axis`` (as :func:`allan_ros.allan.deviations.oadev`).
    fs : float
        Sample rate in Hz.
    taus : str, int or array_like
        Named grid (even factors >= 10 of it), points per decade (rounded up to even factors)
        or effective averaging times ``0.75 m / fs`` [s] (nearest even ``m``).
    data_type : {'rate', 'freq', 'phase'}
        What the samples are.
    noise_type : None, int or array_like
        Power-law alpha (2..-2) for the EDF; None: :func:`allan_ros.allan.noise_ident.identify`.
    confidence : float
        Two-sided confidence level, default 0.683.
    axis : int
        Sample axis of ``data``.

    Returns
    -------
    AllanResult
        ``kind='theo1'``, ``tau = 0.75 m / fs``, ``n = (N - m) m / 2`` terms.
    """
    fs = check_fs(fs)
    x, one_d = phase_record(data, fs, data_type, axis)
    n = int(x.shape[0])
    m_max = n - 1 if (n - 1) % 2 == 0 else n - 2
    m, t_req = long_grid(n, fs, taus, m_max, m_min=10, even=True, tau_per_m=0.75)
    var = theo1_sums(x, m) / (0.75 * (n - m)[:, None] * (m[:, None] / fs) ** 2)
    cnt = ((n - m) * (m // 2)).astype(np.int64)
    return make_result("theo1", fs, x, m, 0.75 * m / fs, var, cnt, theo1_edf(n), noise_type,
                       confidence, one_d, t_req)
