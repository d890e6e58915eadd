"""Kernels of the FFT engine (:mod:`allan_ros.allan.fast`): each with its own error bound.

The whole-record form (with its lag cut) and the blocked bands with their junctions, the two
tuned kernels the engine's bands run; their primitives (line removal, prefix sums, head sums,
dot products, the two-level autocorrelation) are in :mod:`allan_ros.allan.fast_primitives`.
The derivation and the error bound they implement are in :mod:`allan_ros.allan.fast`.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.fft as sfft
from numpy.lib.stride_tricks import as_strided

from allan_ros.allan._fft_base import (
    _AC_BLOCK,
    _AC_MIN,
    _BATCH,
    _C_FFT,
    _DOT_BLOCK,
    _LD,
    _NS_AC,
    _NS_DOT_LONG,
    _SAFETY,
    _U,
    _U_LD,
    _workers,
)
from allan_ros.allan.fast_primitives import (
    _ac_npad,
    _autocorr_blocked,
    _cumsum_rows,
    _detrend_rows,
    _dot_rows,
    _heads,
    _prefix_sq_at,
    _tree_sum_rows,
)
from allan_ros.base.unique import unique_sorted

# --------------------------------------------------------------------------- the two forms


def _det_bound(s: np.ndarray, d: np.ndarray) -> np.ndarray:
    sp = np.maximum(s.astype(np.float64), 0.0)
    return 2.0 * np.sqrt(sp * d[:, None]) + d[:, None]


def _lag_cut(n: int, ms: np.ndarray) -> int:
    """Longest lag the whole-record autocorrelation serves; longer lags are dot products.

    The autocorrelation of lags ``<= L`` costs an FFT of ``n + L`` points (``_NS_AC`` each);
    every lag ``m`` or ``2 m`` above ``L`` costs a dot product of ``n - 2m`` terms instead
    (``_NS_DOT_LONG`` each; for ``m > L`` both whole-record lagged sums, which also saves
    that ``m``'s ``2 m`` head terms). Chooses among the needed lags the cheapest cut."""
    lags = unique_sorted(np.concatenate([ms, 2 * ms]))
    cand = lags[lags >= lags[-1] // 8]
    cnt = (n - 2 * ms).astype(np.float64)
    # suffix sums over the sorted ms: dot terms of the lags above each candidate cut
    suf_r2 = np.concatenate([np.cumsum(cnt[::-1])[::-1], [0.0]])
    suf_ab = np.concatenate([np.cumsum((2.0 * cnt - 2.0 * ms)[::-1])[::-1], [0.0]])
    dots = suf_r2[np.searchsorted(2 * ms, cand, side="right")]
    dots += suf_ab[np.searchsorted(ms, cand, side="right")]
    cost = _NS_AC * (n + cand.astype(np.float64)) + _NS_DOT_LONG * dots
    return int(cand[int(np.argmin(cost))])


def _whole_form(z: np.ndarray, ms: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sums over ``j in [0, n-2m)`` of the rows of ``z`` (r, n), overwritten. (S, bound).

    ``S = [squares] - 4 A(m) - 4 B(m) + 2 R(2m)`` with the whole-record lagged sums
    ``A(m) = sum_{j<n-2m} z_j z_{j+m} = R(m) - T(m)``, ``B(m) = sum_{j<n-2m} z_{j+m} z_{j+2m}
    = R(m) - H(m)``: lags up to :func:`_lag_cut` from one FFT autocorrelation (plus the head
    sums ``H``, ``T``), longer ones as dot products (``A``, ``B``, ``R(2m)`` directly; each
    within ``u (min(L, 128) + 24 + log2 L) sqrt(E_a E_b)`` by Cauchy-Schwarz, with the
    energies of the two windows read off the prefix sums)."""
    r, n = z.shape
    d = _detrend_rows(z)
    k = ms.size
    p, g_p = _prefix_sq_at(z, np.concatenate([[n], 2 * ms, n - ms, ms, n - 2 * ms]))
    p_n = p[:, :1]
    p_2m, p_nm, p_m, p_n2m = (p[:, 1 + i * k : 1 + (i + 1) * k] for i in range(4))
    energy = p[:, 0].astype(np.float64)
    # longdouble: 11 prefix values (weights 1+1+4+4+1), each within g_p E, and 5 longdouble
    # operations on partial results <= 6 E (<= 32 u_ld E)
    sq = (p_n - p_2m) + 4 * (p_nm - p_m) + p_n2m
    # window energies (upper bounds: + 2 g_p E): heads z[:2m], tails z[n-2m:], and the
    # three windows z[0:n-2m], z[m:n-m], z[2m:n] of the lagged sums
    slack = (2.0 * g_p * energy)[:, None]
    e_hd = p_2m.astype(np.float64) + slack
    e_tl = (p_n - p_n2m).astype(np.float64) + slack
    e_w0 = p_n2m.astype(np.float64) + slack
    e_w1 = (p_nm - p_m).astype(np.float64) + slack
    e_w2 = (p_n - p_2m).astype(np.float64) + slack
    del p, p_n, p_2m, p_nm, p_m, p_n2m
    cut = _lag_cut(n, ms)
    near = ms <= cut
    fft2 = 2 * ms <= cut
    cnt = (n - 2 * ms).astype(np.float64)
    g_dot = _U * (np.minimum(cnt, _DOT_BLOCK) + 24.0 + np.log2(np.maximum(cnt, 2.0)))
    ld = _LD
    t1 = np.zeros((r, k), dtype=ld)  # 4 A + 4 B
    mag_c = np.zeros((r, k))
    err = np.zeros((r, k))
    if near.any():
        mn = ms[near]
        hd, e_h = _heads(z, mn, e_hd[:, near])
        tl, e_t = _heads(z, mn, e_tl[:, near], tail=True)
    for i in np.nonzero(~near)[0].tolist():
        m = int(ms[i])
        a_m = _dot_rows(z[:, : n - 2 * m], z[:, m : n - m])
        b_m = _dot_rows(z[:, m : n - m], z[:, 2 * m :])
        t1[:, i] = 4 * a_m.astype(ld) + 4 * b_m.astype(ld)
        mag_c[:, i] = 4 * np.abs(a_m) + 4 * np.abs(b_m)
        err[:, i] = (
            4 * g_dot[i] * (np.sqrt(e_w0[:, i] * e_w1[:, i]) + np.sqrt(e_w1[:, i] * e_w2[:, i]))
        )
    r2 = np.zeros((r, k))
    for i in np.nonzero(~fft2)[0].tolist():
        m = int(ms[i])
        r2[:, i] = _dot_rows(z[:, : n - 2 * m], z[:, 2 * m :])
        err[:, i] += 2 * g_dot[i] * np.sqrt(e_w0[:, i] * e_w2[:, i])
    lmax = max(int(ms[near][-1]) if near.any() else 0, int(2 * ms[fft2][-1]) if fft2.any() else 0)
    if lmax:
        if n > _AC_MIN:
            rr = np.stack([_autocorr_blocked(z[i], lmax) for i in range(r)])
            del z
            pb = -(-n // _AC_BLOCK)
            nlog = math.log2(2 * _AC_BLOCK * _ac_npad(pb, lmax))
            e_fft = 2.0 * _C_FFT * _U * math.sqrt(nlog) * energy  # two partial correlations
        else:
            nfft = sfft.next_fast_len(n + lmax + 1, real=True)
            while nfft % 2:
                nfft = sfft.next_fast_len(nfft + 1, real=True)
            # R(L) = DCT-I(|F|^2)[L] / nfft, L <= nfft/2 (no wrap-around: nfft > n + L)
            f = sfft.rfft(z, nfft, axis=1, workers=_workers())
            del z
            pw = f.real * f.real
            pw += f.imag * f.imag
            del f
            rr = sfft.dct(pw, type=1, axis=1, workers=_workers(), overwrite_x=True)
            del pw
            rr = rr[:, : lmax + 1] / nfft
            e_fft = _C_FFT * _U * math.sqrt(math.log2(nfft)) * energy
        if near.any():
            rm = rr[:, mn]
            t1[:, near] = 8 * rm.astype(ld) - 4 * hd.astype(ld) - 4 * tl.astype(ld)
            mag_c[:, near] = 8 * np.abs(rm) + 4 * np.abs(hd) + 4 * np.abs(tl)
            err[:, near] += 8 * e_fft[:, None] + 4 * e_h + 4 * e_t
        r2[:, fft2] = rr[:, 2 * ms[fft2]]
        err[:, fft2] += 2 * e_fft[:, None]
    s = sq - t1 + 2 * r2.astype(ld)
    mag_c += 2 * np.abs(r2)
    mag = np.abs(sq).astype(np.float64) + mag_c
    bound = (
        err
        + (12 * g_p + 32 * _U_LD) * energy[:, None]
        + 8 * _U_LD * mag
        + _U * mag_c
        + _det_bound(s, d)
    )
    return s, _SAFETY * bound


# ----------------------------------------------------------------------- blocked bands


def _block_geometry(
    n: int, big_k: int, m_hi: int
) -> tuple[int, int, int, int, int, float]:
    """(lz, nfull, nfft, nb, nbatch, gamma) of a blocked band: block length, full blocks, FFT
    length, blocks per batch, batches, and the error factor of its summed correlations (see
    _block_band)."""
    lz = big_k + 2 * m_hi
    nfull = (n - 2 * m_hi - 1) // big_k  # the rest, 2 m_hi + 1 .. K + 2 m_hi samples
    nfft = sfft.next_fast_len(lz, real=True)
    nb = max(1, min(nfull, _BATCH // nfft))
    nbatch = -(-nfull // nb)
    levels = math.ceil(math.log2(nbatch)) if nbatch > 1 else 0
    gamma = _C_FFT * _U * math.sqrt(math.log2(nfft)) + _U * (
        math.ceil(math.log2(nb)) + 2 * levels + 3
    )
    return lz, nfull, nfft, nb, nbatch, gamma


def _junctions(
    w: np.ndarray, v: np.ndarray, ms: np.ndarray, a2: np.ndarray, b2: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``G_b(m) - H_{b+1}(m)`` at the junctions of consecutive blocks, without dot products.

    ``v`` (J, 2 m_hi): the tails ``z_b[K:]`` of the earlier blocks, ``w`` (J, >= 2 m_hi) the
    heads ``z_{b+1}`` of the later ones: the same samples, detrended with different lines, so
    that ``v = w + d + e`` with ``d_i = alpha + beta i`` (least squares on ``v - w``) and a
    residual ``e`` at rounding level. Then (module docstring)
    ``G_b - H_{b+1} = sum_{i<m} w_i d_{i+m} + d_i w_{i+m} + d_i d_{i+m} + [e terms]``
    ``= (alpha + beta m) W0(m) + beta W1(m) + (alpha - beta m) (W0(2m) - W0(m))``
    ``+ beta (W1(2m) - W1(m)) + T3(m) + [e terms]`` with the prefix sums
    ``W0(t) = sum_{i<t} w_i``, ``W1(t) = sum_{i<t} i w_i`` and the closed form
    ``T3 = sum_{i<m} d_i d_{i+m}`` (longdouble); the ``e`` terms are not computed but bounded:
    ``|.| <= 2 ||v|| ||e|| + 3 ||e||^2`` (Cauchy-Schwarz over ``[0, 2m)``), with ``||e||`` from
    the computed residual ``r = v - w - d``: ``||e|| <= (1 + 3u) ||r|| + 3u ||v - w||``.

    ``a2``, ``b2`` (J, k): upper bounds of ``sum_{i<2m} w_i^2`` and ``sum_{i<2m} v_i^2``.
    Returns the sums (k,) longdouble, their magnitudes (k,) and their error bounds (k,): the
    ``e`` terms, the prefix sums and products (``(4 g_c + 16 u) (|alpha| + 3 |beta| m)
    sqrt(2 m a2)``, Cauchy-Schwarz on ``sum |w_i|``) and the closed form.
    """
    ld = _LD
    w2 = v.shape[1]
    w = w[:, :w2]
    i_f = np.arange(w2, dtype=np.float64)
    dv = v - w
    # least-squares line through v - w (any line is exact here; this one makes e smallest)
    tc = i_f - 0.5 * (w2 - 1)
    beta = np.einsum("ij,j->i", dv, tc) / float(np.einsum("j,j->", tc, tc))
    alpha = dv.mean(axis=1) - beta * (0.5 * (w2 - 1))
    res = dv - (alpha[:, None] + beta[:, None] * i_f[None, :])
    cr, dep_r = _cumsum_rows(res * res)
    cd, dep_d = _cumsum_rows(dv * dv)
    cw0, dep0 = _cumsum_rows(w)
    cw1, dep1 = _cumsum_rows(w * i_f[None, :])
    g_c = _U * (max(dep0, dep1, dep_r, dep_d) + 2)
    i1, i2 = ms - 1, 2 * ms - 1
    w0m, w02m, w1m, w12m = cw0[:, i1], cw0[:, i2], cw1[:, i1], cw1[:, i2]
    e_norm = (1.0 + 3.0 * _U) * np.sqrt(cr[:, i2] * (1.0 + g_c)) + 3.0 * _U * np.sqrt(
        cd[:, i2] * (1.0 + g_c)
    )
    del cw0, cw1, cr, cd, res, dv
    a_c = alpha[:, None]
    b_c = beta[:, None]
    mf = ms.astype(np.float64)[None, :]
    bm = b_c * mf
    t12 = (a_c + bm) * w0m + b_c * w1m + (a_c - bm) * (w02m - w0m) + b_c * (w12m - w1m)
    m_ld = ms.astype(ld)[None, :]
    al, be = alpha.astype(ld)[:, None], beta.astype(ld)[:, None]
    s1 = m_ld * (m_ld - 1) / 2
    s2 = (m_ld - 1) * m_ld * (2 * m_ld - 1) / 6
    t3 = m_ld * al * (al + be * m_ld) + (2 * al + be * m_ld) * be * s1 + be * be * s2
    c1 = np.abs(a_c) + 3.0 * np.abs(bm)
    c2 = np.abs(a_c) + 2.0 * np.abs(bm)
    err = (
        (4.0 * g_c + 16.0 * _U) * c1 * np.sqrt(2.0 * mf * a2)
        + (30.0 * _U_LD + _U) * mf * c2 * c2
        + 2.0 * np.sqrt(b2) * e_norm
        + 3.0 * e_norm * e_norm
    )
    tot = (t12.astype(ld) + t3).sum(axis=0)
    mag = (np.abs(t12) + np.abs(t3.astype(np.float64))).sum(axis=0)
    return tot, mag, err.sum(axis=0)


def _block_band(xr: np.ndarray, ms: np.ndarray,
                big_k: int) -> tuple[np.ndarray, np.ndarray, int]:
    """Sums over ``j in [0, nfull K)`` of the rows of ``xr`` (r, N) in blocks of ``K``.

    Block ``b`` holds ``z = x[bK : bK + K + 2 m_hi]`` minus its exact line and contributes
    (see the module docstring) ``[squares] - 8 C_b(m) + 4 H_b(m) - 4 G_b(m) + 2 C_b(2m)``.
    The correlations enter only through their sum over blocks, so the cross spectra
    ``conj(F z_b[:K]) F z_b`` are summed (pairwise within and across batches) and inverse
    transformed once per band and row; its lag 0 is ``sum_b E_U``. The tail ``G_b`` of a block
    and the head ``H_{b+1}`` of the next cover the same samples, up to the difference of the
    two lines removed: their difference comes from prefix sums (:func:`_junctions`), so only
    the first head and the last tail are dot products. Returns (S longdouble, bound) (r, k)
    and ``nfull``.
    """
    r, n = xr.shape
    k = ms.size
    m_hi = int(ms[-1])
    lz, nfull, nfft, nb, nbatch, gamma = _block_geometry(n, big_k, m_hi)
    workers = _workers()
    zbuf = np.empty((nb, lz))
    tmp = np.empty((nb, lz))
    ubuf = np.zeros((nb, nfft))  # z[:K] zero padded; columns >= K stay zero
    s_out = np.zeros((r, k), dtype=np.longdouble)
    b_out = np.zeros((r, k))
    ld = np.longdouble
    for row in range(r):
        win = as_strided(
            xr[row], shape=(nfull, lz), strides=(big_k * xr.strides[1], xr.strides[1]),
            writeable=False,
        )
        spectra: list[tuple[int, np.ndarray]] = []  # binary counter of partial sums
        rest = np.zeros(k, dtype=ld)  # sum over blocks of squares + 4 H - 4 G
        mag = np.zeros(k)  # magnitudes of the float64 heads and correlations
        mag_sq = np.zeros(k)  # magnitudes of the longdouble squares
        e_rest = np.zeros(k)  # head and prefix error bounds, summed over blocks
        e_xc = 0.0  # sum over blocks of sqrt(E_U E_V)
        d_tot = 0.0
        prev: tuple[np.ndarray, ...] | None = None  # the last block of the previous batch
        for c0 in range(0, nfull, nb):
            q = min(nfull, c0 + nb) - c0
            z = zbuf[:q]
            np.copyto(z, win[c0 : c0 + q])
            energy = np.empty(q)
            d_tot += float(_detrend_rows(z, tmp[:q], energy).sum())
            # sums of squares: A(t) = sum_{i<t} z_i^2, B(t) = sum_{K<=i<K+t} z_i^2
            sq_a = np.square(z[:, : 2 * m_hi])
            cs_a, dep_a = _cumsum_rows(sq_a)
            np.square(z[:, big_k:], out=sq_a)
            cs_b, dep_b = _cumsum_rows(sq_a)
            g_a = _U * (dep_a + 2)
            g_b = _U * (dep_b + 2)
            # upper bounds (for the error bound only) of E_V = sum_i z_i^2 and of
            # E_U = sum_{i<K} z_i^2; the 6 E_U of [squares] is 6 C(0) of the correlation
            e_v = energy * (1.0 + 2.0 * lz * _U)
            e_u = np.maximum(e_v - cs_b[:, -1] * (1.0 - 2.0 * g_b), 0.0)
            a1, a2 = cs_a[:, ms - 1], cs_a[:, 2 * ms - 1]
            b1, b2 = cs_b[:, ms - 1], cs_b[:, 2 * ms - 1]
            # combined in longdouble (exact conversions, 3 operations on values <= 10 e_v)
            sq = b2.astype(ld) + 4.0 * b1.astype(ld) - a2.astype(ld) - 4.0 * a1.astype(ld)
            tot_a = cs_a[:, -1] * (1.0 + g_a)
            tot_b = cs_b[:, -1] * (1.0 + g_b)
            e_sq = 5.0 * g_a * tot_a + 5.0 * g_b * tot_b
            a2u = a2 + (g_a * tot_a)[:, None]  # upper bounds of the window energies
            b2u = b2 + (g_b * tot_b)[:, None]
            del sq_a, cs_a, cs_b
            # + H of the record's first block, - G of its last, - (G_b - H_{b+1}) in between
            heads = np.zeros(k, dtype=ld)
            h_mag = np.zeros(k)
            h_err = np.zeros(k)
            if c0 == 0:
                h1, e_h1 = _heads(z[:1], ms, a2u[:1])
                heads += h1[0].astype(ld)
                h_mag += np.abs(h1[0])
                h_err += e_h1[0]
            if c0 + q == nfull:
                h2, e_h2 = _heads(z[q - 1 :, big_k:], ms, b2u[q - 1 :])
                heads -= h2[0].astype(ld)
                h_mag += np.abs(h2[0])
                h_err += e_h2[0]
            if prev is None:
                pv, pb2, cur = z[:-1, big_k:], b2u[:-1], slice(1, q)
            else:
                pv = np.concatenate([prev[0], z[:-1, big_k:]])
                pb2 = np.concatenate([prev[1], b2u[:-1]])
                cur = slice(0, q)
            if pv.shape[0]:
                j_sum, j_mag, j_err = _junctions(z[cur], pv, ms, a2u[cur], pb2)
                heads -= j_sum
                h_mag += j_mag
                h_err += j_err
            prev = (z[-1:, big_k:].copy(), b2u[-1:])
            rest += sq.sum(axis=0) + 4.0 * heads
            mag_sq += np.abs(sq).astype(np.float64).sum(axis=0)
            mag += 4.0 * h_mag
            e_rest += 4.0 * h_err + float((e_sq + 64.0 * _U_LD * e_v).sum())
            e_xc += float(np.sqrt(e_u * e_v).sum())
            # cross spectra of the blocks, summed
            ub = ubuf[:q]
            ub[:, :big_k] = z[:, :big_k]
            fu = sfft.rfft(ub, axis=1, workers=workers)
            fv = sfft.rfft(z, nfft, axis=1, workers=workers)
            np.conjugate(fu, out=fu)
            fu *= fv
            del fv
            part = _tree_sum_rows(fu).copy()
            del fu
            level = 0
            while spectra and spectra[-1][0] == level:  # pairwise over the batches
                part += spectra.pop()[1]
                level += 1
            spectra.append((level, part))
        spec = spectra.pop()[1]
        while spectra:
            spec += spectra.pop()[1]
        cc = sfft.irfft(spec, nfft, workers=workers)[: 2 * m_hi + 1]
        c_m, c_2m = cc[ms], cc[2 * ms]
        s = rest + 6.0 * ld(cc[0]) - 8.0 * c_m.astype(ld) + 2.0 * c_2m.astype(ld)
        mag += 6.0 * abs(cc[0]) + 8.0 * np.abs(c_m) + 2.0 * np.abs(c_2m)
        # FFT correlation (per block, calibrated) + pairwise spectrum summation over the
        # blocks: |delta C(L)| <= gamma * sum_f sum_b |F u_b| |F v_b| / nfft <= gamma * e_xc
        sp = np.maximum(s.astype(np.float64), 0.0)
        bound = (
            16.0 * gamma * e_xc  # weights 6 C(0) - 8 C(m) + 2 C(2m)
            + e_rest
            # longdouble combination and sum over blocks (<= nb + nbatch + 8 sequential
            # operations), float64 inputs
            + _U_LD * (nb + nbatch + 8.0) * (mag + mag_sq)
            + _U * mag
            + 2.0 * np.sqrt(sp * d_tot)  # Cauchy-Schwarz over the blocks
            + d_tot
        )
        s_out[row] = s
        b_out[row] = _SAFETY * bound
    return s_out, b_out, nfull
