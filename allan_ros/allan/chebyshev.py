"""Piecewise Chebyshev interpolation in barycentric form, for functions costly to evaluate.

:func:`cheb_pieces` stands in for an exact, vectorised function on many points: the "few
degrees of freedom" BasicSum of :mod:`allan.edf_array` and the chi-square quantiles of
:mod:`allan.confidence`, both analytic between known points.  A module of its own, as both use
it and neither needs the other.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

__all__ = ["cheb_pieces"]


def cheb_pieces(u: np.ndarray, piece: np.ndarray, edges: np.ndarray,
                fn: Callable[[np.ndarray], np.ndarray], n: int) -> np.ndarray:
    """``fn(u)`` by interpolation: ``fn`` (vectorised, exact) is evaluated at ``n`` Chebyshev
    points of the second kind on each piece ``[edges[p], edges[p + 1]]`` that holds a ``u``
    (``piece`` its index) and interpolated there in barycentric form (nodes hit exactly take
    the node's value).  Accurate where ``fn`` is analytic on each piece.  An ``fn`` returning
    ``(f, nodes)`` gives ``(f, k)``: f functions sharing the barycentric weights."""
    have = np.bincount(piece) > 0                   # the pieces holding a u (no sort)
    pieces = np.flatnonzero(have)
    slot = (np.cumsum(have) - 1)[piece]
    k = np.arange(n, dtype=np.float64)
    cheb = np.cos(np.pi * k / (n - 1))
    bw = np.where(k % 2 == 0, 1.0, -1.0)
    bw[0] *= 0.5
    bw[-1] *= 0.5
    a0, a1 = edges[pieces], edges[pieces + 1]
    mid, half = 0.5 * (a0 + a1), 0.5 * (a1 - a0)
    nodes = mid[:, None] + half[:, None] * cheb[None, :]
    vals = np.asarray(fn(nodes.ravel()), dtype=np.float64)
    multi = vals.ndim == 2
    vals = vals.reshape((-1,) + nodes.shape)
    xs = (u - mid[slot]) / half[slot]
    diff = xs[:, None] - cheb[None, :]
    hit = diff == 0.0
    q = bw[None, :] / np.where(hit, 1.0, diff)
    qs = q.sum(axis=1)
    res = np.stack([(q * v[slot]).sum(axis=1) / qs for v in vals])
    on = hit.any(axis=1)
    if np.any(on):
        res[:, on] = vals[:, slot[on], hit[on].argmax(axis=1)]
    return res if multi else res[0]
