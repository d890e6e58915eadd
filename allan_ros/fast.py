"""Overlapping Allan sums for every averaging factor at FFT cost (issue 8).

The overlapping Allan variance (NIST SP 1065 eq. 14, IEEE Std 952) of phase/angle samples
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

* Fixed-length block (``J = K`` with ``z`` holding ``K + 2 m_hi`` samples), with
  ``C(L) = sum_{i<K} z_i z_{i+L}`` (one FFT cross-correlation) and ``G(m)`` the head sum of
  ``z[K:]``::

      S = [squares] - 8 C(m) + 4 H(m) - 4 G(m) + 2 C(2m).

Head sums for many ``m`` at once come from a divide-and-conquer of FFT correlations over the
dyadic blocks of the ``(i, m)`` triangle ``i < m`` (``O(M log^2 M)`` for all ``m <= M``), or
from direct dot products when only a few ``m`` are wanted.

Conditioning. The expansion cancels terms of size ``sum z^2`` down to ``S``. Two exact steps
keep ``sum z^2`` small: (1) a straight line is removed from every block (a second difference
annihilates a line). The subtracted line ``a + b j`` is built on a power-of-two grid so that
every value of it is exactly representable; the only rounding is then that of
``fl(x_j - line_j)``, at most ``u |z_j|`` (``u = 2^-53``). Two passes remove the slope to
working precision even under a bias of ``1e4`` times the noise. (2) The averaging factors are
processed in bands ``(m_hi/16, m_hi]``; each band works on blocks of ``K = 8 m_hi`` samples
(the remainder of ``2 m_hi + 1 .. K + 2 m_hi`` samples, and every ``m > N / 24``, in the
whole-record form), so that ``sum z^2 / S`` stays bounded independently of the record length
for the usual power-law noises.

Error bound (per ``m`` and column, summed over blocks), with ``E = sum z^2`` of the block::

    |dS| <= SAFETY * ( 10 e_fft + 4 e_H + 4 e_G + 12 g_P E + 8 u M + e_det ),
    e_fft = C_FFT u sqrt(log2 n_fft) sqrt(E_U E_V) (FFT correlation, C_FFT = 2)
    e_H   = u (B + C_FFT sum_levels sqrt(log2 2h)) E_h  (divide and conquer)  or
            u (min(m, 128) + 24 + log2 m) E_h      (blocked dot products, pairwise total)
    g_P   = u (levels (b + 1) + 2)                 (blocked prefix sums of z^2, b = 32)
    M     = |squares| + 8|C(m)| + 4|H| + 4|G| + 2|C(2m)|       (rounding of the combination)
    e_det = 2 sqrt(S D) + D,  D = 72 u^2 (E_1 + E_2)          (rounding of the detrending)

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
NIST SP 1065, "Handbook of Frequency Stability Analysis", W. J. Riley (2008), eq. 14.
IEEE Std 952-1997, Annex C. N. J. Higham, "Accuracy and Stability of Numerical Algorithms",
2nd ed., SIAM (2002), ch. 4 (summation) and ch. 24 (FFT error bound).
"""

from __future__ import annotations

import math
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import scipy.fft as sfft
from numpy.lib.stride_tricks import as_strided

__all__ = ["oavar_sums_fast"]

_U = 2.0**-53  # unit roundoff of float64
_C_FFT = 2.0  # FFT correlation error / (u E sqrt(log2 n_fft)); observed <= 1.2 (n 1e3..1e6)
_SAFETY = 4.0
_TOL = 1e-10  # bound / S above which the direct sum is used
_RHO = 16  # band ratio m_hi / m_lo
_BETA = 8  # block length K = _BETA * m_hi
_BASE = 32  # base block of the head divide and conquer
_CS_BLOCK = 32  # block of the multi-level prefix sum
_DOT_BLOCK = 128  # block of the blocked dot products
_BATCH = 1 << 17  # elements per batch of blocks (cache-resident)
_GROUP = 1 << 23  # elements per group of columns processed together
# rough costs in ns per element (measured on the 2-core development machine)
_NS_DIRECT = 9.0
_NS_BLOCK = 60.0
_NS_FFT = 40.0
_NS_DOT = 2.5
_NS_DC = 12.0
_MAX_THREADS = 2
_THREAD_LOCAL = threading.local()


def _workers() -> int:
    """FFT threads: 1 inside the column thread pool, 2 otherwise."""
    return getattr(_THREAD_LOCAL, "fft_workers", _MAX_THREADS)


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


# --------------------------------------------------------------------------- primitives


def _direct_rows(xr: np.ndarray, m: int) -> np.ndarray:
    """Direct sum ``sum_j (x[j+2m] - 2 x[j+m] + x[j])^2`` for every row of ``xr`` (r, N)."""
    r, n = xr.shape
    nt = n - 2 * m
    out = np.zeros(r)
    step = max(1 << 14, _BATCH // max(r, 1))
    for s in range(0, nt, step):
        e = min(nt, s + step)
        d = xr[:, s + 2 * m : e + 2 * m] - 2.0 * xr[:, s + m : e + m] + xr[:, s:e]
        out += np.einsum("ij,ij->i", d, d)
    return out


def _detrend_rows(z: np.ndarray) -> np.ndarray:
    """Remove a straight line from every row of ``z`` in place, exactly representably.

    Returns ``D`` (r,): the squared rounding of the subtraction enters the Allan sum bound as
    ``sum_j e_j^2 <= D`` for the second differences ``e`` of the rounding errors.
    """
    r, n = z.shape
    d_acc = np.zeros(r)
    if n < 2:
        return d_acc
    j = np.arange(n, dtype=np.float64)
    jc = j - 0.5 * (n - 1)
    sjj = float(jc @ jc)
    for _ in range(2):
        mean = z.mean(axis=1)
        slope = (z @ jc) / sjj
        a = mean - slope * (0.5 * (n - 1))
        lmax = np.abs(a) + np.abs(slope) * (n - 1)
        ok = lmax > 1e-250
        if not np.any(ok):
            break
        expo = np.frexp(np.where(ok, lmax, 1.0))[1] - 50
        q = np.ldexp(1.0, expo)
        ka = np.where(ok, np.round(a / q), 0.0)
        kb = np.where(ok, np.round(slope / q), 0.0)
        line = kb[:, None] * j  # exact: |kb j| < 2^51
        line += ka[:, None]  # exact integers < 2^52
        line *= q[:, None]  # exact: power of two
        z -= line
        e = np.einsum("ij,ij->i", z, z)
        d_acc += e
        # a second pass only pays when the slope quantisation left a visible trend
        resid = n * ((q * n) ** 2 + 16.0 * (_U * lmax) ** 2)
        if not np.any(resid > 1e-6 * e):
            break
    return 72.0 * _U * _U * d_acc


def _cumsum_rows(a: np.ndarray) -> tuple[np.ndarray, int]:
    """Inclusive cumulative sums along axis 1, blocked in levels of ``_CS_BLOCK``.

    Returns the sums and the number of sequential additions any entry went through
    (``<= levels * (b + 1)``), so that every entry has error ``<= u * that * total``.
    """
    r, n = a.shape
    b = _CS_BLOCK
    if n <= b:
        return np.cumsum(a, axis=1), n
    nb = -(-n // b)
    buf = np.zeros((r, nb * b))
    buf[:, :n] = a
    blk = buf.reshape(r, nb, b)
    np.cumsum(blk, axis=2, out=blk)
    tot, depth = _cumsum_rows(blk[:, :, -1].copy())
    blk[:, 1:, :] += tot[:, :-1, None]
    return buf[:, :n], depth + b + 1


def _prefix_sq(z: np.ndarray) -> tuple[np.ndarray, float]:
    """Prefix sums ``P[:, k] = sum_{i<k} z[:, i]^2`` (r, n+1) and their error factor ``g``.

    Every entry is within ``g * P[:, -1]`` of the exact prefix sum of the computed squares.
    """
    r, n = z.shape
    p = np.empty((r, n + 1))
    p[:, 0] = 0.0
    np.multiply(z, z, out=p[:, 1:])
    cs, depth = _cumsum_rows(p[:, 1:])
    p[:, 1:] = cs
    return p, _U * (depth + 2)


def _heads_dc(z: np.ndarray, lmax: int) -> tuple[np.ndarray, float]:
    """All head sums ``H[:, l] = sum_{i<l} z[:, i] z[:, i+l]``, ``l = 0..lmax``.

    Divide and conquer over the dyadic blocks of the triangle ``i < l``: the block
    ``i in [a, a+h), l in [a+h, a+2h)`` (``a`` a multiple of ``2h``) is one FFT correlation of
    ``z[a:a+h]`` with ``z[2a+h:2a+3h]`` of size ``2h`` (no wrap-around); the diagonal blocks
    of size ``_BASE`` are summed directly. Returns ``H`` and the error factor ``g``:
    ``|error| <= g * sum_{i<2 lmax} z_i^2``.
    """
    r = z.shape[0]
    bsz = _BASE
    big_m = bsz
    while big_m <= lmax:
        big_m *= 2
    take = min(z.shape[1], 2 * lmax)
    length = 2 * lmax + big_m // 2 + 2 * bsz + 2
    zp = np.zeros((r, length))
    zp[:, :take] = z[:, :take]
    hlen = lmax + big_m // 2 + 2 * bsz + 2
    hh = np.zeros((r, hlen))
    s0, s1 = zp.strides
    h0, h1 = hh.strides
    nbb = lmax // bsz + 1
    hb = hh[:, : nbb * bsz].reshape(r, nbb, bsz)
    for t in range(bsz - 1):
        z1 = zp[:, t : t + bsz * nbb : bsz]
        z2 = as_strided(zp[:, t:], shape=(r, nbb, bsz), strides=(s0, 2 * bsz * s1, s1))
        hb[:, :, t + 1 :] += z1[:, :, None] * z2[:, :, t + 1 :]
    g = float(bsz)
    h = bsz
    while h < big_m:
        if lmax >= h:
            nblk = (lmax - h) // (2 * h) + 1
            uu = as_strided(zp, shape=(r, nblk, h), strides=(s0, 2 * h * s1, s1))
            vv = as_strided(zp[:, h:], shape=(r, nblk, 2 * h), strides=(s0, 4 * h * s1, s1))
            fu = sfft.rfft(uu, 2 * h, axis=2, workers=_workers())
            fv = sfft.rfft(vv, 2 * h, axis=2, workers=_workers())
            np.conjugate(fu, out=fu)
            fu *= fv
            del fv
            cc = sfft.irfft(fu, 2 * h, axis=2, workers=_workers())
            del fu
            hv = as_strided(hh[:, h:], shape=(r, nblk, h), strides=(h0, 2 * h * h1, h1))
            hv += cc[:, :, :h]
            g += _C_FFT * math.sqrt(math.log2(2 * h))
        h *= 2
    return hh[:, : lmax + 1], _U * g


def _dot_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot products of (r, m) arrays: dot products of ``_DOT_BLOCK`` elements, then a
    pairwise sum of the block results (error ``<= u (min(m, b) + 24 + log2 m) sum |a b|``)."""
    r, m = a.shape
    nb = m // _DOT_BLOCK
    if nb <= 1:
        return np.einsum("ij,ij->i", a, b)
    w = nb * _DOT_BLOCK
    blk = np.einsum(
        "ijk,ijk->ij",
        a[:, :w].reshape(r, nb, _DOT_BLOCK),
        b[:, :w].reshape(r, nb, _DOT_BLOCK),
    )
    return blk.sum(axis=1) + np.einsum("ij,ij->i", a[:, w:], b[:, w:])


def _heads(z: np.ndarray, ms: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Head sums ``sum_{i<m} z_i z_{i+m}`` (r, k) for sorted ``ms`` and their error bounds."""
    r = z.shape[0]
    lmax = int(ms[-1])
    energy = np.einsum("ij,ij->i", z[:, : 2 * lmax], z[:, : 2 * lmax])
    big_m = max(_BASE, 1 << lmax.bit_length())
    cost_dc = _NS_DC * big_m * max(1.0, math.log2(big_m)) ** 2 / 4.0
    cost_direct = _NS_DOT * float(ms.sum())
    if cost_direct <= cost_dc:
        out = np.empty((r, ms.size))
        for i, m in enumerate(ms.tolist()):
            out[:, i] = _dot_rows(z[:, :m], z[:, m : 2 * m])
        g = _U * (np.minimum(ms, _DOT_BLOCK) + 24.0 + np.log2(ms.astype(np.float64)))
        return out, energy[:, None] * g[None, :]
    hh, g0 = _heads_dc(z, lmax)
    return hh[:, ms], np.broadcast_to((g0 * energy)[:, None], (r, ms.size))


# --------------------------------------------------------------------------- the two forms


def _combine(sq, c_m, c_2m, h1, h2, sign2):
    """S = sq - 8 c_m + 4 h1 + sign2 * 4 h2 + 2 c_2m in extended precision; magnitude sum."""
    ld = np.longdouble
    s = (
        sq.astype(ld)
        - 8 * c_m.astype(ld)
        + 4 * h1.astype(ld)
        + (4 * sign2) * h2.astype(ld)
        + 2 * c_2m.astype(ld)
    )
    mag = np.abs(sq) + 8 * np.abs(c_m) + 4 * np.abs(h1) + 4 * np.abs(h2) + 2 * np.abs(c_2m)
    return s, mag


def _det_bound(s: np.ndarray, d: np.ndarray) -> np.ndarray:
    sp = np.maximum(s.astype(np.float64), 0.0)
    return 2.0 * np.sqrt(sp * d[:, None]) + d[:, None]


def _whole_form(z: np.ndarray, ms: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sums over ``j in [0, n-2m)`` of the rows of ``z`` (r, n), overwritten. (S, bound)."""
    r, n = z.shape
    d = _detrend_rows(z)
    p, g_p = _prefix_sq(z)
    energy = p[:, -1].copy()
    sq = (p[:, n][:, None] - p[:, 2 * ms]) + 4 * (p[:, n - ms] - p[:, ms]) + p[:, n - 2 * ms]
    del p
    m_hi = int(ms[-1])
    hd, e_h = _heads(z, ms)
    tl, e_t = _heads(np.ascontiguousarray(z[:, n - 2 * m_hi :][:, ::-1]), ms)
    nfft = sfft.next_fast_len(n + 2 * m_hi + 1, real=True)
    while nfft % 2:
        nfft = sfft.next_fast_len(nfft + 1, real=True)
    # autocorrelation R(L) = DCT-I(|F|^2)[L] / nfft, L <= nfft/2 (no wrap-around: nfft > n + 2m)
    f = sfft.rfft(z, nfft, axis=1, workers=_workers())
    del z
    pw = f.real * f.real
    pw += f.imag * f.imag
    del f
    rr = sfft.dct(pw, type=1, axis=1, workers=_workers(), overwrite_x=True)
    del pw
    rr = rr[:, : 2 * m_hi + 1] / nfft
    e_fft = _C_FFT * _U * math.sqrt(math.log2(nfft)) * energy
    s, mag = _combine(sq, rr[:, ms], rr[:, 2 * ms], hd, tl, +1)
    bound = (
        10 * e_fft[:, None]
        + 4 * e_h
        + 4 * e_t
        + 12 * g_p * energy[:, None]
        + 8 * _U * mag
        + _det_bound(s, d)
    )
    return s, _SAFETY * bound


def _block_form(z: np.ndarray, big_k: int, ms: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sums over ``j in [0, K)`` of rows of ``z`` (r, K + 2 m_hi), overwritten. (S, bound)."""
    r, lz = z.shape
    m_hi = int(ms[-1])
    d = _detrend_rows(z)
    p, g_p = _prefix_sq(z)
    e_u = p[:, big_k]
    e_v = p[:, -1]
    nfft = sfft.next_fast_len(lz, real=True)
    fu = sfft.rfft(z[:, :big_k], nfft, axis=1, workers=_workers())
    fv = sfft.rfft(z, nfft, axis=1, workers=_workers())
    np.conjugate(fu, out=fu)
    fu *= fv
    del fv
    cc = sfft.irfft(fu, nfft, axis=1, workers=_workers(), overwrite_x=True)[:, : 2 * m_hi + 1]
    cc = np.ascontiguousarray(cc)
    del fu
    e_fft = _C_FFT * _U * math.sqrt(math.log2(nfft)) * np.sqrt(e_u * e_v)
    h1, e_h1 = _heads(z, ms)
    h2, e_h2 = _heads(z[:, big_k:], ms)
    sq = (
        (p[:, big_k + 2 * ms] - p[:, 2 * ms])
        + 4 * (p[:, big_k + ms] - p[:, ms])
        + p[:, big_k][:, None]
    )
    s, mag = _combine(sq, cc[:, ms], cc[:, 2 * ms], h1, h2, -1)
    bound = (
        10 * e_fft[:, None]
        + 4 * e_h1
        + 4 * e_h2
        + 12 * g_p * e_v[:, None]
        + 8 * _U * mag
        + _det_bound(s, d)
    )
    return s, _SAFETY * bound


# --------------------------------------------------------------------------- driver


def _plan(n: int, ms: np.ndarray) -> list[tuple[np.ndarray, int]]:
    """Split sorted unique ``ms`` into bands ``(ms_band, K)``; ``K = 0`` is the whole form.

    Bands ``(m_hi/_RHO, m_hi]`` use blocks of ``K = _BETA m_hi`` while ``3 K <= n``; above
    ``m_cap = n / (3 _BETA)`` everything goes to one whole-record band (``n / m >= 24``).
    """
    bands: list[tuple[np.ndarray, int]] = []
    m_cap = n // (3 * _BETA)
    lo = 0
    hi = _RHO
    while lo < ms.size:
        top = min(hi, m_cap)
        up = int(np.searchsorted(ms, top, side="right"))
        if up > lo and top >= 1:
            bands.append((ms[lo:up], _BETA * int(ms[up - 1])))
        lo = up
        if hi >= m_cap:
            if lo < ms.size:
                bands.append((ms[lo:], 0))
            break
        hi *= _RHO
    return bands


def _band_fast_cost(n: int, ms: np.ndarray, big_k: int) -> float:
    m_sum = float(ms.sum())
    if big_k == 0:
        nfft = n + 2 * int(ms[-1])
        return 2.5 * _NS_FFT * nfft + 4 * _NS_DOT * m_sum + 3 * _NS_DIRECT * n
    nblk = n / big_k
    return _NS_BLOCK * n + 4 * _NS_DOT * m_sum * nblk


def _band_rows(xr: np.ndarray, ms: np.ndarray, big_k: int) -> tuple[np.ndarray, np.ndarray]:
    """Fast sums (longdouble) and bounds (r, k) of one band for rows ``xr`` (r, N)."""
    r, n = xr.shape
    if big_k == 0:
        return _whole_form(xr.copy(), ms)
    m_hi = int(ms[-1])
    lz = big_k + 2 * m_hi
    nfull = (n - 2 * m_hi - 1) // big_k  # the rest, 2 m_hi + 1 .. K + 2 m_hi samples, below
    s_tot = np.zeros((r, ms.size), dtype=np.longdouble)
    b_tot = np.zeros((r, ms.size))
    s0, s1 = xr.strides
    win = as_strided(xr, shape=(r, nfull, lz), strides=(s0, big_k * s1, s1), writeable=False)
    step = max(1, _BATCH // (lz * r))
    for c0 in range(0, nfull, step):
        c1 = min(nfull, c0 + step)
        z = np.array(win[:, c0:c1, :]).reshape(r * (c1 - c0), lz)
        s, b = _block_form(z, big_k, ms)
        s_tot += s.reshape(r, c1 - c0, ms.size).sum(axis=1)
        b_tot += b.reshape(r, c1 - c0, ms.size).sum(axis=1)
    s_last, b_last = _whole_form(xr[:, nfull * big_k :].copy(), ms)
    return s_tot + s_last, b_tot + b_last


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

    def run_group(g0: int, g1: int, threaded: bool) -> None:
        if threaded:
            _THREAD_LOCAL.fft_workers = 1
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
    groups = [(g0, min(c, g0 + group)) for g0 in range(0, c, group)]
    if len(groups) > 1 and n <= _GROUP:
        # columns are independent: two threads (numpy and pocketfft release the GIL)
        with ThreadPoolExecutor(max_workers=_MAX_THREADS) as pool:
            for fut in [pool.submit(run_group, g0, g1, True) for g0, g1 in groups]:
                fut.result()
    else:
        for g0, g1 in groups:
            run_group(g0, g1, False)
    return s_all[inverse], count, b_all[inverse], direct[inverse], one_d


def oavar_sums_fast(x: np.ndarray, m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Overlapping Allan sums for many averaging factors at FFT cost.

    Same contract as ``allan.oavar_sums`` (NIST SP 1065 eq. 14, before the division by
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
