"""Greenhall's EDF of one noise type at many averaging factors, on arrays.

:func:`_edf_many` gives the numbers of :func:`allan.edf.greenhall_edf` (the scalar reference)
at every ``m`` of a grid: the closed forms on arrays, the "few degrees of freedom" BasicSum of
the longest taus interpolated between its non-analytic points (rel. 1e-6 of exact, tested).
:func:`kind_edf` and :func:`edf_table` are the estimators' entry points (by kind name and per
tau and column).  A module apart from the scalar algorithm (whose tables and autocovariances
it uses), so that the reference reads alone.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from allan_ros.allan.chebyshev import cheb_pieces
from allan_ros.allan.edf import (
    GR_TABLE1,
    GR_TABLE2,
    GR_TABLE3,
    J_MAX,
    KIND_INFO,
    edf_for,
    sw,
    sz,
    sz0_sq,
    table_row,
)

__all__ = ["edf_table", "kind_edf"]

#: rows of (m, J + 1) work arrays per block in ``_edf_many``: 256 x 101 doubles (200 KiB) stay
#: in the L2 cache, several times faster than blocks of 4096 rows (3.3 MB) that do not
_ROWS = 256


def _sx_rows(t: np.ndarray, f: np.ndarray) -> np.ndarray:
    """:func:`allan.edf._sx` for alpha = 1 with a filter factor per row (``f`` (k, 1), finite)."""
    h = 1.0 / f
    at = np.abs(t)
    big = (f > 1e3) & (at >= 0.5)
    if big.all():  # the Taylor form everywhere (|t + k| >= 0.5 of the longest m): no difference
        hb = np.broadcast_to(h, t.shape)
        return -(2.0 * np.log(at) + 3.0) + hb * hb / (6.0 * at * at)
    val = f * f * (2.0 * sw(t, 1) - sw(t - h, 1) - sw(t + h, 1))
    if np.any(big):
        tb = np.where(big, at, 1.0)
        hb = np.broadcast_to(h, t.shape)
        val = np.where(big, -(2.0 * np.log(tb) + 3.0) + hb * hb / (6.0 * tb * tb), val)
    return val


def _edf_many(kind: str, alpha: int, m: np.ndarray, n_phase: int,
              sampled: bool = False) -> np.ndarray:
    """:func:`greenhall_edf` of one noise type at many averaging factors ``m`` (k,), the same
    numbers (the tests compare them, rel. 1e-13): the branches with a closed form (Greenhall's
    Tables 1-3, and alpha = 2) are evaluated on arrays, the "few degrees of freedom" branch
    (``M / S <= d + 1``: the longest taus) by a BasicSum over an array of ``S' = J / r``,
    interpolated between its non-analytic points where many rows share a piece
    (:func:`_few_sums`: within rel. 1e-6, tested; only for long records' dense grids);
    only the ``J <= 100`` branch (the shortest m) goes through the scalar function."""
    d, overlapping, modified = KIND_INFO[kind]
    if m.size:
        edf_for(kind, alpha, int(m[0]), n_phase, sampled)  # the scalar function's checks
    mf = m.astype(np.float64)
    f_arr = np.ones_like(mf) if modified else mf
    s_arr = mf if overlapping else np.ones_like(mf)
    el = mf / f_arr + mf * d
    if np.any(n_phase < el):
        raise ValueError(f"N = {n_phase} phase points is shorter than the filter length")
    big_m = 1.0 + np.floor(s_arr * (n_phase - el) / mf)
    j = np.minimum(big_m, (d + 1) * s_arr)
    r = big_m / s_arr
    if alpha == 2 and not modified:  # closed form at every m
        kk = np.ceil(r)
        c0 = math.comb(2 * d, d)
        acc = np.ones_like(r)
        for k in range(1, d + 1):
            acc += np.where(kk - 1 >= k, 2.0 * (1.0 - k / r) * (math.comb(2 * d, d - k) / c0) ** 2,
                            0.0)
        return big_m / acc
    out = np.empty(m.size)
    small = j <= J_MAX
    closed = ~small & (r > d + 1)
    few = ~small & ~closed
    # the J <= 100 branch: BasicSum(J, M, S, F') on arrays where F' is one number for the
    # rows (modified kinds, F = 1; frequency noise with F' = inf) or is F' = m (alpha = 1);
    # m = 1 of a modified kind is the unmodified variance, and F' = m of frequency noise at
    # m (d + 1) <= 100: the scalar function
    if modified:
        f_one = small & (mf > 1)
        f_inf = np.zeros_like(small)
    else:
        f_one = np.zeros_like(small)
        f_inf = small & (alpha <= 0) & ((mf * (d + 1) > J_MAX) | sampled)
    f_row = small & ~modified & (alpha == 1)
    for i in np.flatnonzero(small & ~f_one & ~f_inf & ~f_row).tolist():
        out[i] = edf_for(kind, alpha, int(m[i]), n_phase, sampled)
    for rows, f in ((f_one, 1.0), (f_inf, math.inf), (f_row, None)):
        idx = np.flatnonzero(rows)
        for c0 in range(0, idx.size, _ROWS):
            sel = idx[c0 : c0 + _ROWS]
            out[sel] = _small_edf(j[sel], big_m[sel], s_arr[sel], mf[sel], f, alpha, d)
    if np.any(closed):
        rc = r[closed]
        if modified:
            a0, a1 = table_row(GR_TABLE1, alpha, d)
            inv = (a0 - a1 / rc) / rc
        elif alpha <= 0:
            a0, a1 = table_row(GR_TABLE2, alpha, d)
            inv = (a0 - a1 / rc) / rc
        else:  # alpha == 1
            a0, a1 = table_row(GR_TABLE2, 1, d)
            b0, b1 = GR_TABLE3[d - 1]
            inv = (a0 - a1 / rc) / ((b0 + b1 * np.log(mf[closed])) ** 2 * rc)
        out[closed] = 1.0 / inv
    if np.any(few):
        g = _few_sums(r[few], alpha, d, modified)
        if alpha == 1 and not modified:
            b0, b1 = GR_TABLE3[d - 1]
            out[few] = ((b0 + b1 * np.log(mf[few])) ** 2 * J_MAX) / g
        else:
            f = 1.0 if modified else math.inf
            out[few] = (sz0_sq(f, alpha, d) * J_MAX) / g
    return out


#: Chebyshev nodes per smooth piece of the interpolated few-degrees-of-freedom BasicSum, the
#: widest piece in ln r, and the rows a piece needs to be interpolated (else: exact at each row)
_FEW_NODES = 16
_FEW_WIDTH = 0.5
_FEW_ROWS_MIN = 3 * _FEW_NODES


def _few_sums_exact(r: np.ndarray, alpha: int, d: int, modified: bool) -> np.ndarray:
    """``BasicSum(J, J, S', F')`` (Greenhall eq. 10 with M = J = 100, ``S' = J / r``; ``F' = 1``
    for the modified kinds, ``F' = S'`` for alpha = 1, else ``inf``) at each ``r`` (k,): the
    "few degrees of freedom" branch (``r = M / S <= d + 1``), in blocks of ``_ROWS`` rows."""
    jj = np.arange(J_MAX + 1, dtype=np.float64)
    w = 2.0 * (1.0 - jj / J_MAX)
    w[0] = 1.0
    w[J_MAX] = 0.0
    out = np.empty(r.size)
    for c0 in range(0, r.size, _ROWS):
        mp = (J_MAX / r[c0 : c0 + _ROWS])[:, None]
        if alpha == 1 and not modified:  # F' = S' = J / r varies with the row
            z = np.zeros((mp.shape[0], jj.size))
            for k in range(-d, d + 1):
                z += ((-1) ** k) * math.comb(2 * d, d + k) * _sx_rows(jj / mp + k, mp)
        else:
            z = sz(jj[None, :] / mp, 1.0 if modified else math.inf, alpha, d)
        out[c0 : c0 + _ROWS] = (z * z) @ w
    return out


def _few_breaks(alpha: int, d: int, modified: bool) -> np.ndarray:
    """The ``r`` in (0, d + 1] where the BasicSum of :func:`_few_sums_exact` is not analytic:
    where an argument of sw, ``j r / J + k`` (``+- r / J`` with F' = S'), crosses 0 (sw's
    |t|^p, t^p ln|t|), and r = 0.1, where ``_sx_rows`` takes its Taylor form (F' = 1e3)."""
    jj = np.arange(1, J_MAX + 2, dtype=np.float64)
    shifts: tuple[float, ...]
    if alpha == 1 and not modified:
        shifts, top = (-1.0, 0.0, 1.0), d
    else:
        shifts, top = (0.0,), d + 1 if modified else d
    br = [np.array([0.1])] if alpha == 1 and not modified else []
    for i in range(1, top + 1):
        for c in shifts:
            den = jj + c
            br.append(J_MAX * i / den[den > 0])
    b = np.unique(np.concatenate(br))
    return b[b <= d + 1]


def _few_sums(r: np.ndarray, alpha: int, d: int, modified: bool) -> np.ndarray:
    """:func:`_few_sums_exact` at each ``r`` (k,), interpolated where many rows share a smooth
    piece (the longest taus of ``taus='all'``: ~0.3 N rows of the overlapping kinds).

    Between the points of :func:`_few_breaks` the sum is an analytic function of ``u = ln r``
    (a polynomial in ``r`` for the types without a logarithm): each piece (at most
    ``_FEW_WIDTH`` wide in ``u``) that holds at least ``_FEW_ROWS_MIN`` rows is evaluated
    exactly at ``_FEW_NODES`` Chebyshev points and interpolated (barycentric form) at its rows;
    the other rows are exact.  The tests hold the interpolated EDF within rel. 1e-9 of the
    exact algorithm for every kind and type."""
    r, back = np.unique(r, return_inverse=True)     # repeated m (explicit taus): once each
    out = np.empty(r.size)
    if r.size < _FEW_ROWS_MIN:
        out[:] = _few_sums_exact(r, alpha, d, modified)
        return out[back]
    u = np.log(r)
    br = np.log(_few_breaks(alpha, d, modified))
    lo, hi = float(u.min()), float(u.max())
    br = br[(br > lo) & (br < hi)]
    # the kink-free stretch below the first break, cut to pieces of at most _FEW_WIDTH
    first = br[0] if br.size else hi
    extra = np.linspace(lo, first, int(np.ceil((first - lo) / _FEW_WIDTH)) + 1)[1:-1]
    edges = np.concatenate([[lo], extra, br, [hi]])
    gaps = np.diff(edges)
    wide = np.flatnonzero(gaps > _FEW_WIDTH)
    if wide.size:
        more = [np.linspace(edges[i], edges[i + 1], int(np.ceil(gaps[i] / _FEW_WIDTH)) + 1)[1:-1]
                for i in wide.tolist()]
        edges = np.unique(np.concatenate([edges, *more]))
    piece = np.clip(np.searchsorted(edges, u, side="right") - 1, 0, edges.size - 2)
    counts = np.bincount(piece, minlength=edges.size - 1)
    interp = counts >= _FEW_ROWS_MIN
    exact_rows = ~interp[piece]
    if np.any(exact_rows):
        out[exact_rows] = _few_sums_exact(r[exact_rows], alpha, d, modified)
    if np.any(~exact_rows):
        out[~exact_rows] = cheb_pieces(
            u[~exact_rows], piece[~exact_rows], edges,
            lambda v: _few_sums_exact(np.exp(v), alpha, d, modified), _FEW_NODES)
    return out[back]


def _small_edf(j: np.ndarray, big_m: np.ndarray, s: np.ndarray, mf: np.ndarray,
               f: float | None, alpha: int, d: int) -> np.ndarray:
    """The J <= 100 branch of :func:`greenhall_edf` for rows of (J, M, S, m):
    ``M / (BasicSum(J, M, S, F') / sz(0)^2)``, with ``F'`` the number ``f`` or, for
    ``f=None`` (alpha = 1), ``F' = m`` per row; BasicSum's terms beyond each row's J weigh 0."""
    jj = np.arange(int(j.max()) + 1, dtype=np.float64)
    t = jj[None, :] / s[:, None]
    if f is None:
        fr = mf[:, None]
        z = np.zeros(t.shape)
        for k in range(-d, d + 1):
            z += ((-1) ** k) * math.comb(2 * d, d + k) * _sx_rows(t + k, fr)
        z0 = z[:, 0] ** 2           # sz(0) with each row's F'
    else:
        z = sz(t, f, alpha, d)
        z0 = np.full(j.size, sz0_sq(f, alpha, d))
    w = 2.0 * (1.0 - jj[None, :] / big_m[:, None])
    w[:, 0] = 1.0
    rows = np.arange(j.size)
    ji = j.astype(np.int64)
    w[rows, ji] = 1.0 - j / big_m
    w[jj[None, :] > j[:, None]] = 0.0
    return 1.0 / ((w * (z * z)).sum(axis=1) / (z0 * big_m))


def kind_edf(kind: str, n_phase: int,
              sampled: bool = False) -> Callable[[int, np.ndarray], np.ndarray]:
    """``f(alpha, m) -> edf (k,)`` of ``kind`` on ``n_phase`` points, for
    :func:`allan_ros.allan.noise_ident.identify` (which cannot import this module)."""
    return lambda alpha, m: _edf_many(kind, int(alpha), np.asarray(m), n_phase, sampled)


def edf_table(kind: str, alpha: np.ndarray, m: np.ndarray, n_phase: int,
               sampled: bool = False) -> np.ndarray:
    """EDF (k, c) for the noise types ``alpha`` (k, c) at the averaging factors ``m`` (k,)."""
    out = np.empty(alpha.shape, dtype=np.float64)
    a_int = alpha.astype(np.int64)
    for a in np.unique(a_int).tolist():
        rows = np.flatnonzero((a_int == a).any(axis=1))
        vals = _edf_many(kind, int(a), m[rows], n_phase, sampled)
        for jcol in range(alpha.shape[1]):
            hit = a_int[rows, jcol] == a
            out[rows[hit], jcol] = vals[hit]
    return out
