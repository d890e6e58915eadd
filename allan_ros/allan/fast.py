"""Overlapping Allan sums for every averaging factor at FFT cost.

The overlapping Allan variance (NIST SP 1065 eq. 11, IEEE Std 952) of phase/angle samples
``x_j`` taken every ``tau0`` seconds is ``AVAR(m tau0) = S(m) / (2 (m tau0)^2 (N - 2m))`` with

    S(m) = sum_{j=0}^{N-2m-1} (x_{j+2m} - 2 x_{j+m} + x_j)^2 .

Evaluated directly this costs ``O(N)`` per averaging factor ``m``, ``O(N^2)`` for every ``m``.
:func:`oavar_sums_fast` returns the same sums for any set of ``m`` in ``O(N log N)`` per band of
``m`` (``O(N log^2 N)`` for all of them) with a per-``m`` error bound, falling back to the direct
sum wherever the bound does not guarantee a relative error below ``1e-10`` (so the result equals
the direct evaluation within ``rel 1e-9`` at every ``m``).

Derivation
----------
Expanding the square, for a record ``z`` of length ``n`` and a sum over ``j in [0, J)``::

    S = sum z_{j+2m}^2 + 4 sum z_{j+m}^2 + sum z_j^2
        - 4 sum z_j z_{j+m} - 4 sum z_{j+m} z_{j+2m} + 2 sum z_j z_{j+2m}.

The three sums of squares are differences of prefix sums of ``z^2`` (``O(1)`` per ``m``). The
lagged products are restricted-range correlations, rewritten exactly as one FFT correlation
plus short "head" sums ``H(m) = sum_{i<m} z_i z_{i+m}``:

* Whole record (``J = n - 2m``), with ``R(L) = sum_i z_i z_{i+L}`` (one zero-padded FFT
  autocorrelation) and ``T(m)`` the head sum of the reversed record::

      S = [squares] - 8 R(m) + 4 H(m) + 4 T(m) + 2 R(2m).

  Lags above a cost-chosen cut (:func:`_lag_cut`; dense grids) are dot products instead, so
  that the FFT needs only ``n + cut`` points rather than ``2 n``.

* Fixed-length block (``J = K`` with ``z`` holding ``K + 2 m_hi`` samples), with
  ``C(L) = sum_{i<K} z_i z_{i+L}`` (one FFT cross-correlation; ``C(0) = E_U = sum_{i<K}
  z_i^2``) and ``G(m)`` the head sum of ``z[K:]``::

      S = [squares] - 8 C(m) + 4 H(m) - 4 G(m) + 2 C(2m).

Head sums for many ``m`` at once come from a divide-and-conquer of FFT correlations over the
dyadic blocks of the ``(i, m)`` triangle ``i < m`` (``O(M log^2 M)`` for all ``m <= M``), or
from direct dot products when only a few ``m`` are wanted. Over the blocks of a band they
telescope: the tail ``G_b`` of block ``b`` and the head ``H_{b+1}`` of the next one cover the
same samples, detrended with two different lines, so ``G_b - H_{b+1}`` follows from prefix
sums and the (fitted) line difference in ``O(1)`` per ``m`` (:func:`_junctions`); only the
first head and the last tail of a band are dot products.

Conditioning. The expansion cancels terms of size ``sum z^2`` down to ``S``. Two exact steps
keep ``sum z^2`` small: (1) a straight line is removed from every block (a second difference
annihilates a line). The subtracted line ``a + b j`` is built on a power-of-two grid so that
every value of it is exactly representable; the only rounding is then that of
``fl(x_j - line_j)``, at most ``u |z_j|`` (``u = 2^-53``). Two passes remove the slope to
working precision even under a bias of ``1e4`` times the noise. (2) Short averaging factors
work on short blocks: ``m <= 256`` on blocks of ``K = 8 m_hi`` samples (white noise dominates
the shortest averaging times of every IMU), every longer ``m`` on the whole record; where the
bound then fails (drifting data: ``sum z^2 / S`` of the whole record grows with ``N / m``),
those ``m`` are redone in blocks sized by the data: a band reaches down from its longest
``m`` as far as the bound predicted for its block length (from the energy of the record cut
into detrended blocks of that length) allows, at least by a factor of 16
(:func:`_retry_groups`); the remainder of ``2 m_hi + 1 .. K + 2 m_hi`` samples of a blocked
band is in the whole-record form.

Error bound (per ``m`` and column, summed over blocks), with ``E = sum z^2`` of the block::

    |dS| <= SAFETY * ( w e_fft + 4 e_H + 4 e_G + 4 e_J + e_sq + e_comb + e_det ),
    e_fft = C_FFT u sqrt(log2 n_fft) sqrt(E_U E_V) (FFT correlation, C_FFT = 2;
            blocks: plus u (log2 n_b + 2 log2 n_batch + 3) for the pairwise sum of the
            cross spectra; weight w = 6 + 8 + 2 for C(0), C(m), C(2m); whole record:
            w = 8 + 2, a lag beyond the cut a dot product, u (128 + 24 + log2 L) sqrt(E E'))
    e_J   = (4 g_c + 16 u)(|a| + 3 |b| m) sqrt(2 m E_2m) + 2 sqrt(E'_2m) e + 3 e^2 per junction
            (prefix sums; the residual e of the fitted line difference, computed)
    e_H   = u (B + C_FFT sum_levels sqrt(log2 2h)) E_h  (divide and conquer)  or
            u (min(m, 128) + 24 + log2 m) E_2m / 2 (blocked dot products, pairwise total)
    e_det = 2 sqrt(S D) + D,  D = 72 u^2 (E_1 + E_2)          (rounding of the detrending)

with ``E_h`` the energy of the head window of the longest ``m`` and ``E_2m = sum_{i<2m} z_i^2``
the energy of the window of that ``m`` (``sum_{i<m} |z_i z_{i+m}| <= E_2m / 2`` by AM-GM; read
off the prefix sums below, plus their own error).

The sums of squares (``e_sq``). Whole record: the squares are formed and summed in
``longdouble`` (80-bit x87 on x86-64 Linux, ``u_ld = 2^-64``; the float64 ``z`` converts
exactly, each square is within ``u_ld z_i^2``): block sums of ``b = 32`` squares, prefix sums
of the block sums in levels of ``b`` sequential additions, plus the partial block of each of
the ``4 k + 1`` prefix values wanted (the record itself is never copied to longdouble), so
every prefix value is within ``g_P E``, ``g_P = u_ld (levels (b + 1) + 2 b + 4)`` (Higham
ch. 4, ``gamma_k <= (k + 1) u`` for ``k u << 1``). ``[squares]`` takes 11 prefix values
(weights 1 + 1 + 4 + 4 + 1) and 5 longdouble operations on partial results ``<= 6 E``::

    e_sq = 12 g_P E + 32 u_ld E              (~0.9 u E at N = 4e6; was 12 g_P E ~ 1700 u E
                                              with float64 prefix sums)

Blocks: ``[squares] = 6 E_U + B(2m) + 4 B(m) - A(2m) - 4 A(m)`` with ``E_U = C(0)`` (taken
from the correlation, so under its bound) and ``A``, ``B`` the float64 prefix sums of
``z[:2 m_hi]^2`` and ``z[K:]^2`` (within ``g_A A_tot``, ``g_B B_tot``, ``g = u (depth + 2)``);
the combination is in longdouble::

    e_sq = 5 g_A A_tot + 5 g_B B_tot + 64 u_ld E_V

(was ``6 u (128 + 24 + log2 K) E_U + ...`` with a blocked dot product for ``E_U``). The final
combination of the terms is in longdouble from float64 inputs: ``e_comb = 8 u_ld M + u M_c``
(whole record) or ``u_ld (n_b + n_batch + 8) M + u M_c`` (blocks: the sums over the blocks
are sequential), with ``M = |squares| + 8|C(m)| + 4|H| + 4|G| + 2|C(2m)|`` (and the other
terms of each form) and ``M_c = M - |squares|`` (a last rounding of each float64 input, on
top of its own bound). ``u_ld`` is read from
``np.finfo(np.longdouble)``, so the bound stays valid where ``longdouble`` is float64.

``SAFETY = 4``. The FFT term is calibrated rather than worst case: Higham's norm-wise bound
(ch. 24) grows like ``u log2(n)``, but the measured error of the correlations on detrended
random-walk, flicker and double-random-walk blocks (n = 1e3 .. 1e6) is ``2-4 u E``, i.e.
``<= 1.2 u sqrt(log2 n) E``; with ``C_FFT = 2`` and ``SAFETY`` the margin is ``>= 6x`` over
the largest error observed (the tests check ``|fast - exact| <= bound`` at every m).
Where ``bound > 1e-10 S`` (short ``m`` on strongly drifting data: random walk
or flicker of the rate dominating, white angle noise of tiny amplitude under a huge ramp, ...)
the sum is evaluated directly from the original ``x`` instead, vectorised over columns. Bands
holding only a few requested ``m`` are evaluated directly when that is cheaper.

References
----------
NIST SP 1065, "Handbook of Frequency Stability Analysis", W. J. Riley (2008), eq. 11.
IEEE Std 952-1997, Annex C. N. J. Higham, "Accuracy and Stability of Numerical Algorithms",
2nd ed., SIAM (2002), ch. 4 (summation) and ch. 24 (FFT error bound).
"""

from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from allan_ros.allan._fft_base import (
    _BATCH,
    _BETA,
    _GATE_MIN_N,
    _GROUP,
    _MAX_THREADS,
    _NS_BLOCK,
    _NS_DIRECT,
    _NS_DOT,
    _NS_FFT,
    _RHO,
    _RHO_FIRST,
    _SAFETY,
    _SPLIT_MIN,
    _THREAD_LOCAL,
    _THREADS_MAX_N,
    _TOL,
    _U,
    _copy,
)
from allan_ros.allan.fast_kernels import _block_band, _block_geometry, _whole_form
from allan_ros.allan.fast_primitives import _cumsum_depth, _detrend_rows, _direct_rows

__all__ = ["oavar_sums_fast"]

# --------------------------------------------------------------------------- validation


def _as_rows(x: np.ndarray) -> tuple[np.ndarray, bool]:
    arr = np.asarray(x)
    if arr.ndim not in (1, 2):
        raise ValueError(f"x must be 1-D (N,) or 2-D (N, c), got shape {arr.shape}")
    if not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)):
        raise ValueError(f"x must be real numeric, got dtype {arr.dtype}")
    arr = arr.astype(np.float64, copy=False)
    one_d = arr.ndim == 1
    if one_d:
        arr = arr[:, None]
    if arr.shape[1] == 0:
        raise ValueError("x has no columns")
    if not np.all(np.isfinite(arr)):
        raise ValueError("x contains NaN or infinite values")
    return arr, one_d


def _check_m(m: np.ndarray, n: int) -> np.ndarray:
    marr = np.asarray(m)
    if marr.ndim != 1:
        raise ValueError(f"m must be a 1-D array of averaging factors, got shape {marr.shape}")
    if marr.size == 0:
        return marr.astype(np.int64)
    if np.issubdtype(marr.dtype, np.floating):
        if not np.all(np.isfinite(marr)) or np.any(marr != np.round(marr)):
            raise ValueError("m must hold integer averaging factors")
    elif not np.issubdtype(marr.dtype, np.integer):
        raise ValueError(f"m must be integer, got dtype {marr.dtype}")
    mi = marr.astype(np.int64)
    if np.any(mi < 1):
        raise ValueError("averaging factors m must be >= 1")
    if np.any(n - 2 * mi < 1):
        raise ValueError(
            f"averaging factor m = {int(mi.max())} too large for N = {n} samples "
            f"(need N - 2m >= 1, i.e. m <= {(n - 1) // 2})"
        )
    return mi


# --------------------------------------------------------------------------- driver


def _plan(n: int, ms: np.ndarray) -> list[tuple[np.ndarray, int]]:
    """Split sorted unique ``ms`` into bands ``(ms_band, K)``; ``K = 0`` is the whole form.

    Two bands: ``m <= min(_RHO_FIRST, m_cap)`` in blocks of ``K = _BETA m_hi`` (white noise
    dominates the shortest averaging times of every IMU, so one block length serves them),
    and every longer ``m`` in the whole-record form, whose one autocorrelation serves all of
    them at the cost of their head sums (``m_cap = n / (3 _BETA)``: ``3 K <= n``). Where the
    bound fails (drifting data: the whole-record form is accurate only for ``n / m`` below a
    data-dependent ratio; the blocked band on data whose shortest ``m`` are not white), the
    ``m <= m_cap`` are redone in finer blocks, in bands ``(m_hi / _RHO, m_hi]`` of block
    length ``K = _BETA max(m)`` (:func:`_retry_groups`), before any direct fallback.
    """
    bands: list[tuple[np.ndarray, int]] = []
    top = min(_RHO_FIRST, n // (3 * _BETA))
    up = int(np.searchsorted(ms, top, side="right"))
    if up:
        bands.append((ms[:up], _BETA * int(ms[up - 1])))
    if up < ms.size:
        bands.append((ms[up:], 0))
    return bands


def _block_energy(xr: np.ndarray, big_k: int) -> np.ndarray:
    """``sum_b sum_i z_b,i^2`` (r,) of the rows of ``xr`` cut into blocks of ``big_k`` samples,
    each without its straight line: the energy that sets a blocked band's error bound."""
    r, n = xr.shape
    nblk = n // big_k
    if nblk == 0:
        return np.full(r, np.inf)
    out = np.zeros(r)
    step = max(1, _BATCH // big_k)
    buf = np.empty((min(step, nblk), big_k))
    e = np.empty(buf.shape[0])
    for row in range(r):
        blocks = xr[row, : nblk * big_k].reshape(nblk, big_k)
        for c0 in range(0, nblk, step):
            q = min(nblk, c0 + step) - c0
            z = buf[:q]
            np.copyto(z, blocks[c0 : c0 + q])
            _detrend_rows(z, energy=e[:q])
            out[row] += float(e[:q].sum())
        out[row] *= n / (nblk * big_k)
    return out


def _retry_groups(
    xr: np.ndarray,
    band: np.ndarray,
    big_k: int,
    s: np.ndarray,
    b: np.ndarray,
    force: bool = False,
    predict: bool = True,
) -> list[np.ndarray]:
    """Index arrays into ``band`` to redo in finer blocks, sized by the data's conditioning.

    The candidates are the ``m`` whose bound failed (``b > _TOL s``; ``s``, ``b`` (r, k)) that
    a finer block length serves (``m <= m_cap`` for the whole-record band, ``_BETA m < K``
    for a blocked one). From the longest down, each group takes ``K = _BETA m_top`` and
    reaches down as far as the predicted bound of that block length allows,
    ``SAFETY E(K) (1 + 2 m_top / K) (16 gamma(K) + 10 g_cs w) <= _TOL S(m) / 8`` (the
    correlation and the prefix sums of squares, ``w = 2 m_top / (K + 2 m_top)`` their share
    of the energy; ``E(K)``: the energy of the record cut into detrended blocks of ``K``,
    :func:`_block_energy`; ``S(m)``: the failed result, good enough where its bound is below
    ``S / 10``), and at least to ``m_top / _RHO`` (only that far: ``predict=False``). Groups
    whose direct sums are cheaper are left to the direct fallback (``force``: never).
    """
    r, n = xr.shape
    sf = s.astype(np.float64)
    ok = np.all(b <= _TOL * sf, axis=0)
    cand = ~ok & (band <= n // (3 * _BETA))
    if big_k:
        cand &= _BETA * band < big_k
    left = np.nonzero(cand)[0]
    groups: list[np.ndarray] = []
    with np.errstate(divide="ignore", invalid="ignore"):
        s_est = np.where(b < 0.1 * sf, sf, np.nan)  # (r, k)
    while left.size:
        top = int(band[left[-1]])
        k_g = _BETA * top
        fits = band[left] * _RHO > top
        if predict:
            gamma = _block_geometry(n, k_g, top)[-1]
            share = 2.0 * top / (k_g + 2.0 * top)
            g_cs = _U * (_cumsum_depth(2 * top) + 2)
            pred_num = (
                _SAFETY
                * _block_energy(xr, k_g)
                * (1.0 + 2.0 * top / k_g)
                * (16.0 * gamma + 10.0 * g_cs * share)
            )
            with np.errstate(divide="ignore", invalid="ignore"):
                fits |= np.all(pred_num[:, None] <= 0.125 * _TOL * s_est[:, left], axis=0)
        j = left.size
        while j > 0 and fits[j - 1]:
            j -= 1
        g, left = left[j:], left[:j]
        sub = band[g]
        if force or _NS_DIRECT * float((n - 2 * sub).sum()) > _band_fast_cost(n, sub, k_g):
            groups.append(g)
    return groups


def _band_fast_cost(n: int, ms: np.ndarray, big_k: int) -> float:
    m_sum = float(ms.sum())
    if big_k == 0:
        nfft = n + 2 * int(ms[-1])
        return 2.5 * _NS_FFT * nfft + 4 * _NS_DOT * m_sum + 3 * _NS_DIRECT * n
    nblk = n / big_k
    return _NS_BLOCK * n + 4 * _NS_DOT * m_sum * nblk


def _whole_gated(xr: np.ndarray, ms: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_whole_form` of a copy of ``xr``. With column threads, the whole-record forms of
    long rows (the record-sized workspace: ~24 bytes per sample) run one at a time, in one
    workspace shared by the threads, while the other thread goes on with its blocked bands:
    the peak memory of one workspace, not two."""
    gate = getattr(_THREAD_LOCAL, "gate", None)
    if gate is None or xr.shape[1] < _GATE_MIN_N:
        return _whole_form(_copy(xr), ms)
    with gate[0]:
        _THREAD_LOCAL.ws_gated = gate[1]
        try:
            return _whole_form(_copy(xr), ms)
        finally:
            _THREAD_LOCAL.ws_gated = None


def _band_rows(xr: np.ndarray, ms: np.ndarray, big_k: int) -> tuple[np.ndarray, np.ndarray]:
    """Fast sums (longdouble) and bounds (r, k) of one band for rows ``xr`` (r, N)."""
    if big_k == 0:
        return _whole_gated(xr, ms)
    s_tot, b_tot, nfull = _block_band(xr, ms, big_k)
    s_last, b_last = _whole_gated(xr[:, nfull * big_k :], ms)
    return s_tot + s_last, b_tot + b_last


def _keep_accurate(
    s: np.ndarray, b: np.ndarray, idx: np.ndarray, s_new: np.ndarray, b_new: np.ndarray
) -> None:
    """Take the redone sums ``s_new`` (r, len(idx)) into ``s[:, idx]`` (and their bounds)
    where they are accurate enough; elsewhere keep the earlier ones (the fallback decides)."""
    better = b_new <= _TOL * s_new.astype(np.float64)
    s[:, idx] = np.where(better, s_new, s[:, idx])
    b[:, idx] = np.where(better, b_new, b[:, idx])


def _fast_impl(
    x: np.ndarray, m: np.ndarray, *, fallback: bool = True, force: str | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]:
    """Engine: (S (k, c), count (k,), bound (k, c), direct mask (k, c), one_d).

    ``force='fast'`` disables the cost-based choice of the direct sum for whole bands (for
    tests); ``fallback=False`` returns the raw fast result even where its bound is too large.
    """
    arr, one_d = _as_rows(x)
    n, c = arr.shape
    mi = _check_m(m, n)
    count = (n - 2 * mi).astype(np.int64)
    if mi.size == 0:
        empty = np.zeros((0, c))
        return empty, count, empty, np.zeros((0, c), dtype=bool), one_d
    ms, inverse = np.unique(mi, return_inverse=True)
    s_all = np.zeros((ms.size, c))
    b_all = np.zeros((ms.size, c))
    direct = np.zeros((ms.size, c), dtype=bool)
    bands = _plan(n, ms)

    gate: tuple[threading.Lock, dict] = (threading.Lock(), {})

    def run_group(g0: int, g1: int, threaded: bool) -> None:
        if threaded:
            _THREAD_LOCAL.fft_workers = 1
            if not hasattr(_THREAD_LOCAL, "ws"):  # a pool thread of this call
                _THREAD_LOCAL.ws = {}
                _THREAD_LOCAL.gate = gate
        xr = np.ascontiguousarray(arr[:, g0:g1].T)
        pos = 0
        for band, big_k in bands:
            sl = slice(pos, pos + band.size)
            pos += band.size
            cost_direct = _NS_DIRECT * float((n - 2 * band).sum())
            if force != "fast" and cost_direct <= _band_fast_cost(n, band, big_k):
                direct[sl, g0:g1] = True
                for i, mv in enumerate(band.tolist()):
                    s_all[sl.start + i, g0:g1] = _direct_rows(xr, mv)
                continue
            s, b = _band_rows(xr, band, big_k)
            # m whose bound fails: finer blocks first (see _plan), then the direct fallback
            for retry in _retry_groups(xr, band, big_k, s, b, force == "fast"):
                sub = band[retry]
                s_r, b_r = _band_rows(xr, sub, _BETA * int(sub[-1]))
                # where even the data-sized blocks fail: bands of ratio _RHO, once
                for fine in _retry_groups(xr, sub, _BETA * int(sub[-1]), s_r, b_r,
                                          force == "fast", predict=False):
                    sub2 = sub[fine]
                    _keep_accurate(s_r, b_r, fine, *_band_rows(xr, sub2, _BETA * int(sub2[-1])))
                _keep_accurate(s, b, retry, s_r, b_r)
            s_all[sl, g0:g1] = s.T.astype(np.float64)
            b_all[sl, g0:g1] = b.T
        if fallback:
            bad = ~(b_all[:, g0:g1] <= _TOL * s_all[:, g0:g1]) & ~direct[:, g0:g1]
            for i in np.nonzero(bad.any(axis=1))[0].tolist():
                cols = np.nonzero(bad[i])[0]
                s_all[i, g0 + cols] = _direct_rows(xr[cols], int(ms[i]))
                direct[i, g0 + cols] = True
                b_all[i, g0 + cols] = 0.0

    group = max(1, _GROUP // n)
    if c > 1 and n * c >= _SPLIT_MIN:  # at least two groups: both cores (3 axes: 2 + 1)
        group = min(group, -(-c // 2))
    groups = [(g0, min(c, g0 + group)) for g0 in range(0, c, group)]
    if len(groups) > 1 and n <= _THREADS_MAX_N:
        # columns are independent: two threads (numpy and pocketfft release the GIL)
        with ThreadPoolExecutor(max_workers=_MAX_THREADS) as pool:
            for fut in [pool.submit(run_group, g0, g1, True) for g0, g1 in groups]:
                fut.result()
    else:
        _THREAD_LOCAL.ws = {}  # scratch arrays, reused by the column groups of this call
        try:
            for g0, g1 in groups:
                run_group(g0, g1, False)
        finally:
            del _THREAD_LOCAL.ws
    return s_all[inverse], count, b_all[inverse], direct[inverse], one_d


def oavar_sums_fast(x: np.ndarray, m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Overlapping Allan sums for many averaging factors at FFT cost.

    Same contract as ``allan.oavar_sums`` (NIST SP 1065 eq. 11, before the division by
    ``2 tau^2 count``), computed by the FFT expansion described in the module docstring.

    Parameters
    ----------
    x : np.ndarray
        Phase/angle samples (rad, m/s, or seconds of time error), shape (N,) or (N, c),
        samples along axis 0. Must be finite.
    m : np.ndarray
        Integer averaging factors (k,), each ``1 <= m <= (N - 1) // 2``; any order,
        duplicates allowed.

    Returns
    -------
    sumsq : np.ndarray
        ``S[k] = sum_{j=0}^{N-2m-1} (x[j+2m] - 2 x[j+m] + x[j])^2`` in units of ``x`` squared,
        shape (k,) for 1-D ``x`` or (k, c). Equal to the direct evaluation within a relative
        ``1e-9`` at every ``m``: where the error bound of the fast expansion exceeds
        ``1e-10 S`` the direct sum is used for that ``m`` and column.
    count : np.ndarray
        ``N - 2m`` (k,), int64, the number of terms of each sum.

    Raises
    ------
    ValueError
        If ``x`` is not 1-D/2-D real finite data, or ``m`` is not a 1-D array of integers with
        ``1 <= m <= (N - 1) // 2``.
    """
    s, count, _, _, one_d = _fast_impl(x, m)
    return (s[:, 0] if one_d else s), count
