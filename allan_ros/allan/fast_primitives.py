"""Primitives of the FFT engine's kernels (:mod:`allan_ros.allan.fast_kernels`), each with its
own error bound.

Direct sums, detrending on an exact power-of-two line basis, blocked prefix sums (and the
longdouble prefix sums of squares), head sums (divide and conquer of FFT correlations, or
blocked dot products), pairwise row sums, blocked dot products and the two-level
autocorrelation of long records: the building blocks the whole-record form and the blocked
bands share, apart from those two tuned kernels. The derivation and the error bound they
implement are in :mod:`allan_ros.allan.fast`.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import scipy.fft as sfft
from numpy.lib.stride_tricks import as_strided

from allan_ros.allan._fft_base import (
    _AC_BLOCK,
    _AC_CHUNK,
    _BASE,
    _BASIS_CACHE_MAX,
    _BATCH,
    _C_FFT,
    _CS_BLOCK,
    _DOT_BLOCK,
    _DT_CHUNK,
    _FFT_OUT,
    _LD,
    _NS_DC,
    _NS_DOT,
    _U,
    _U_LD,
    _scratch,
    _workers,
)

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


def _make_basis(n: int) -> tuple[np.ndarray, np.ndarray, float]:
    j = np.arange(n, dtype=np.float64)
    basis = np.empty((2, n))  # contiguous rows: the fast BLAS path for the moments
    basis[0] = 1.0
    np.subtract(j, 0.5 * (n - 1), out=basis[1])
    j.flags.writeable = False
    basis.flags.writeable = False
    return j, basis, float(np.einsum("j,j->", basis[1], basis[1]))


_cached_basis = functools.lru_cache(maxsize=16)(_make_basis)


def _line_basis(n: int) -> tuple[np.ndarray, np.ndarray, float]:
    """``j = 0..n-1``, rows ``[1, j - (n-1)/2]`` and ``sum (j - (n-1)/2)^2``; cached when small
    (the blocks of a band all have the same length; fresh large arrays cost page faults)."""
    return _cached_basis(n) if n <= _BASIS_CACHE_MAX else _make_basis(n)


def _quantised_line(
    mean: np.ndarray, slope: np.ndarray, n: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Line ``kaq + kbq j`` close to ``mean + slope (j - (n-1)/2)``, every value of which is
    exactly representable for ``0 <= j < n`` (integer multiples of a power of two ``q``)."""
    a = mean - slope * (0.5 * (n - 1))
    lmax = np.abs(a) + np.abs(slope) * (n - 1)
    ok = lmax > 1e-250
    expo = np.frexp(np.where(ok, lmax, 1.0))[1] - 50
    q = np.ldexp(1.0, expo)
    # (kb q) j is exact (|kb j| < 2^51 scaled by a power of two), and so is + ka q
    kbq = np.where(ok, np.round(slope / q), 0.0) * q
    kaq = np.where(ok, np.round(a / q), 0.0) * q
    return kaq, kbq, q, lmax, ok


def _detrend_rows_chunked(z: np.ndarray) -> np.ndarray:
    """:func:`_detrend_rows` for long rows, in cache-sized chunks (no row-length scratch)."""
    r, n = z.shape
    c = _DT_CHUNK
    t, _, _ = _line_basis(c)
    tmp = np.empty((r, c))
    jsum = 0.5 * n * (n - 1)
    sjj = n * (n * n - 1.0) / 12.0
    d_acc = np.zeros(r)
    for _ in range(2):
        s0 = np.zeros(r)
        s1 = np.zeros(r)
        for a in range(0, n, c):
            w = min(c, n - a)
            zc = z[:, a : a + w]
            cs = zc.sum(axis=1)
            s0 += cs
            s1 += a * cs
            s1 += np.einsum("ij,j->i", zc, t[:w])
        mean = s0 / n
        kaq, kbq, q, lmax, ok = _quantised_line(mean, (s1 - mean * jsum) / sjj, n)
        if not np.any(ok):
            break
        e = np.zeros(r)
        for a in range(0, n, c):
            w = min(c, n - a)
            ln = tmp[:, :w]
            np.multiply(kbq[:, None], t[None, :w], out=ln)
            ln += (kaq + kbq * a)[:, None]  # kb (a + t) q: exact integers times q
            zc = z[:, a : a + w]
            zc -= ln
            e += np.einsum("ij,ij->i", zc, zc)
        d_acc += e
        resid = n * ((q * n) ** 2 + 16.0 * (_U * lmax) ** 2)
        if not np.any(resid > 1e-6 * e):
            break
    return 72.0 * _U * _U * d_acc


def _detrend_rows(
    z: np.ndarray, tmp: np.ndarray | None = None, energy: np.ndarray | None = None
) -> np.ndarray:
    """Remove a straight line from every row of ``z`` in place, exactly representably.

    ``tmp`` is an optional scratch array of the shape of ``z`` (avoids a large allocation);
    ``energy`` (r,), optional, receives ``sum_j z_j^2`` of the result (as computed, within
    ``n u`` of it relatively). Returns ``D`` (r,): the squared rounding of the subtraction
    enters the Allan sum bound as ``sum_j e_j^2 <= D`` for the second differences ``e`` of
    the rounding errors.
    """
    r, n = z.shape
    d_acc = np.zeros(r)
    if energy is not None:
        energy[:] = np.nan
    if n < 2 or n > _BASIS_CACHE_MAX:
        if n >= 2:
            d_acc = _detrend_rows_chunked(z)
        if energy is not None:
            energy[:] = np.einsum("ij,ij->i", z, z)
        return d_acc
    j, basis, sjj = _line_basis(n)
    line = np.empty_like(z) if tmp is None else tmp
    for _ in range(2):
        # (r, 2): sum and centred first moment, one pass
        mom = np.einsum("kj,ij->ik", basis, z)
        kaq, kbq, q, lmax, ok = _quantised_line(mom[:, 0] / n, mom[:, 1] / sjj, n)
        if not np.any(ok):
            break
        np.multiply(kbq[:, None], j[None, :], out=line)
        line += kaq[:, None]
        z -= line
        e = np.einsum("ij,ij->i", z, z)
        d_acc += e
        if energy is not None:
            energy[:] = e
        # a second pass only pays when the slope quantisation left a visible trend
        resid = n * ((q * n) ** 2 + 16.0 * (_U * lmax) ** 2)
        if not np.any(resid > 1e-6 * e):
            break
    if energy is not None and np.isnan(energy).any():  # no line was removed
        energy[:] = np.einsum("ij,ij->i", z, z)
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
    buf = np.zeros((r, nb * b), dtype=a.dtype)
    buf[:, :n] = a
    blk = buf.reshape(r, nb, b)
    np.cumsum(blk, axis=2, out=blk)
    tot, depth = _cumsum_rows(blk[:, :, -1].copy())
    blk[:, 1:, :] += tot[:, :-1, None]
    return buf[:, :n], depth + b + 1


def _cumsum_depth(n: int) -> int:
    """Sequential additions of an entry of :func:`_cumsum_rows` over ``n`` elements."""
    return n if n <= _CS_BLOCK else _CS_BLOCK + 1 + _cumsum_depth(-(-n // _CS_BLOCK))


def _prefix_sq_at(z: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, float]:
    """Prefix sums ``P[:, k] = sum_{i < idx[k]} z[:, i]^2`` (r, len(idx)) in longdouble, at
    the indices ``0 <= idx <= n`` only, and their error factor ``g``: every value is within
    ``g * sum_i z_i^2`` of the exact prefix sum.

    The squares are formed in longdouble (the float64 ``z`` converts exactly; each square is
    within ``u_ld z_i^2``) in cache-sized chunks and summed in blocks of ``b = _CS_BLOCK``
    (numpy's pairwise sum, at most ``b`` sequential additions); the block sums go through
    :func:`_cumsum_rows` (``depth`` sequential additions) and each wanted prefix adds its
    partial block (``< b`` more). With Higham ch. 4 (``|error| <= gamma_k sum z_i^2``,
    ``gamma_k <= (k + 1) u_ld``): ``g = u_ld (depth + 2 b + 4)``. Never holds a longdouble
    copy of the record (that one cost 16 bytes and ~40 ns per sample), unless more than
    ``n / 8`` indices are wanted: then every prefix sum is formed, in levels of ``b``
    sequential additions (``g = u_ld (depth + 2)``).
    """
    r, n = z.shape
    b = _CS_BLOCK
    nb = n // b
    ld = _LD
    ix = np.asarray(idx, dtype=np.int64)
    if ix.size * 8 > n:  # many indices: every prefix sum, the squares summed in levels of b
        p = np.empty((r, n + 1), dtype=ld)
        p[:, 0] = 0.0
        np.multiply(z, z, out=p[:, 1:], dtype=ld)
        cs, depth = _cumsum_rows(p[:, 1:])
        p[:, 1:] = cs
        return p[:, ix], _U_LD * (depth + 2)
    blocks = np.empty((r, max(nb, 1)), dtype=ld)
    chunk = b * 1024
    buf = np.empty((r, chunk), dtype=ld)
    for a in range(0, nb * b, chunk):
        w = min(chunk, nb * b - a)
        t = buf[:, :w]
        t[...] = z[:, a : a + w]
        np.multiply(t, t, out=t)
        blocks[:, a // b : (a + w) // b] = t.reshape(r, w // b, b).sum(axis=2)
    cum = np.zeros((r, nb + 1), dtype=ld)  # cum[:, q] = sum_{i < q b} z_i^2
    depth = 0
    if nb:
        cs, depth = _cumsum_rows(blocks)
        cum[:, 1:] = cs
    q = ix // b
    lane = np.arange(b)
    offs = np.minimum(q[:, None] * b + lane[None, :], max(n - 1, 0))  # (k, b)
    part = z[:, offs].astype(ld)  # (r, k, b)
    part *= part
    part[:, ~(lane[None, :] < (ix - q * b)[:, None])] = 0.0
    return cum[:, q] + part.sum(axis=2), _U_LD * (depth + 2 * b + 4)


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


def _tree_sum_rows(a: np.ndarray) -> np.ndarray:
    """Sum of the rows of ``a`` (q, w), pairwise, overwriting ``a``: every row goes through at
    most ``ceil(log2 q)`` additions (a sequential sum over axis 0 would take ``q - 1``)."""
    q = a.shape[0]
    while q > 1:
        h = q // 2
        a[:h] += a[q - h : q]
        q -= h
    return a[0]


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


def _heads(
    z: np.ndarray, ms: np.ndarray, e_pref: np.ndarray | None = None, tail: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """Head sums ``sum_{i<m} z_i z_{i+m}`` (r, k) for sorted ``ms`` and their error bounds.

    ``e_pref`` (r, k), optional: upper bounds of ``sum_{i<2m} z_i^2`` per ``m``. The blocked
    dot products then use ``sum_{i<m} |z_i z_{i+m}| <= e_pref / 2`` (AM-GM) instead of the
    energy of ``z[:, :2 m_hi]``; the divide and conquer keeps the global bound. ``tail``:
    the head sums of the reversed rows, ``sum_{n-2m <= j < n-m} z_j z_{j+m}`` (``e_pref``
    then bounds ``sum_{j >= n-2m} z_j^2``), without a reversed copy unless the divide and
    conquer is used.
    """
    r, n = z.shape
    lmax = int(ms[-1])
    big_m = max(_BASE, 1 << lmax.bit_length())
    cost_dc = _NS_DC * big_m * max(1.0, math.log2(big_m)) ** 2 / 4.0
    cost_direct = _NS_DOT * float(ms.sum())
    if cost_direct <= cost_dc:
        out = np.empty((r, ms.size))
        for i, m in enumerate(ms.tolist()):
            if tail:
                out[:, i] = _dot_rows(z[:, n - 2 * m : n - m], z[:, n - m :])
            else:
                out[:, i] = _dot_rows(z[:, :m], z[:, m : 2 * m])
        g = _U * (np.minimum(ms, _DOT_BLOCK) + 24.0 + np.log2(ms.astype(np.float64)))
        if e_pref is not None:
            return out, 0.5 * e_pref * g[None, :]
        win = z[:, n - 2 * lmax :] if tail else z[:, : 2 * lmax]
        energy = np.einsum("ij,ij->i", win, win)
        return out, energy[:, None] * g[None, :]
    if tail:
        z = np.ascontiguousarray(z[:, n - 2 * lmax :][:, ::-1])
    energy = np.einsum("ij,ij->i", z[:, : 2 * lmax], z[:, : 2 * lmax])
    hh, g0 = _heads_dc(z, lmax)
    return hh[:, ms], np.broadcast_to((g0 * energy)[:, None], (r, ms.size))


def _ac_npad(pb: int, lmax: int) -> int:
    """Length of the FFT along the blocks in :func:`_autocorr_blocked`: block offsets up to
    ``d = lmax // B + 1`` are needed, so ``npad >= pb + d`` avoids any wrap-around, and
    ``npad >= 2 d + 1`` keeps them among the ``npad // 2 + 1`` outputs of the real FFT."""
    d = lmax // _AC_BLOCK + 1
    return sfft.next_fast_len(min(2 * pb - 1, max(pb + d, 2 * d + 1)))


def _autocorr_blocked(z: np.ndarray, lmax: int) -> np.ndarray:
    """Autocorrelation ``R(L) = sum_i z_i z_{i+L}``, ``L = 0..lmax``, of a long record ``z``.

    A two-level (cache-friendly) form of the zero-padded FFT autocorrelation: ``z`` is cut into
    ``P`` blocks ``z_p`` of ``B = _AC_BLOCK`` samples with spectra ``F_p = F_{2B}(z_p)``; the
    block cross spectra at offset ``d``, ``X_d = sum_p conj(F_p) F_{p+d}``, are one
    autocorrelation along ``p`` per frequency (an FFT over the blocks of length
    ``>= P + lmax / B + 1``: :func:`_ac_npad`);
    then ``R(dB + t) = x_d[t] + x_{d+1}[B + t]`` (``t in [0, B)``) with ``x_d`` the inverse
    transform of ``X_d`` (no wrap-around at either level). This is the 2-D form of one FFT
    correlation of length ``2B * npad``, with the same error behaviour.
    """
    n = z.size
    bsz = _AC_BLOCK
    pb = -(-n // bsz)
    npad = _ac_npad(pb, lmax)
    dmax = min(pb - 1, lmax // bsz)
    nd = min(pb, dmax + 2)  # offsets d <= dmax + 1 are used
    workers = _workers()
    # block spectra (P, B + 1), straight from z in chunks of rows (no padded copy of z)
    f = _scratch("ac_spec", (pb, bsz + 1), np.complex128)
    full = n // bsz
    rows = max(1, _AC_CHUNK // bsz)
    for r0 in range(0, pb, rows):
        r1 = min(pb, r0 + rows)
        if r1 <= full:
            blk = z[r0 * bsz : r1 * bsz].reshape(r1 - r0, bsz)
        else:  # the last, partial block, zero padded
            blk = np.zeros((r1 - r0, bsz))
            blk.reshape(-1)[: n - r0 * bsz] = z[r0 * bsz :]
        if _FFT_OUT:
            np.fft.rfft(blk, 2 * bsz, axis=1, out=f[r0:r1])
        else:
            f[r0:r1] = sfft.rfft(blk, 2 * bsz, axis=1, workers=workers)
    width = max(1, (1 << 20) // npad)
    for c0 in range(0, bsz + 1, width):
        c1 = min(bsz + 1, c0 + width)
        g = sfft.fft(f[:, c0:c1], npad, axis=0, workers=workers)
        a = np.square(g.real)
        a += np.square(g.imag)
        del g
        xx = sfft.rfft(a, axis=0, workers=workers)[:nd]  # conj(X_d) * npad
        del a
        np.conjugate(xx, out=xx)
        xx /= npad
        f[:nd, c0:c1] = xx
        del xx
    rr = np.empty((dmax + 1) * bsz)
    step = max(1, (1 << 20) // (2 * bsz))
    prev = sfft.irfft(f[0], 2 * bsz, workers=workers)
    for d0 in range(1, dmax + 2, step):
        d1 = min(dmax + 2, d0 + step, pb)
        blk = (
            sfft.irfft(f[d0:d1], 2 * bsz, axis=1, workers=workers)
            if d1 > d0
            else np.zeros((0, 2 * bsz))
        )
        for i in range(d0, min(dmax + 2, d0 + step)):
            nxt = blk[i - d0, bsz:] if i < d1 else 0.0
            rr[(i - 1) * bsz : i * bsz] = prev[:bsz] + nxt
            if i < d1:
                prev = blk[i - d0]
    return rr[: lmax + 1]
