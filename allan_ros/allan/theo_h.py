"""ThêoBR (bias-removed Thêo1) and ThêoH (hybrid of AVAR and ThêoBR), with intervals.

NIST SP 1065 sec. 5.2.15-5.2.16 (D. A. Howe, J. A. Taylor, T. N. Tasset, "ThêoH
bias-removal method", IEEE FCS 2006), ``N`` phase points::

    ThêoBR(m) = [ 1/(n+1) sum_{i=0}^{n} AVAR(9 + 3i) / Theo1(12 + 4i) ] Theo1(m),
    n = floor(0.1 N / 3 - 3),

each ratio at the same averaging time ``(9 + 3i) tau0 = 0.75 (12 + 4i) tau0``: Thêo1 scaled
by its mean bias against the overlapping Allan variance over ``9 tau0 .. 0.1 T``, which
removes it for any noise mix without identifying the noise. ``ThêoH`` is AVAR for
``tau < k`` and ThêoBR for ``tau >= k``, ``k = floor(N/10) tau0`` (a tenth of the record).

Cost and exactness. The bias takes Thêo1 at ``n + 1 ~ N/30`` averaging factors up to
``0.13 N``; from the lag engine (:mod:`allan_ros.allan.theo_lag`, one autocorrelation for all of
them) this is exact to its ``1e-10`` estimate. Above ``BIAS_POINTS = 20 000`` phase points
the bias is that of the record averaged in blocks of ``ba = ceil(N / 20 000)`` points
(``tau0' = ba tau0``; the idea of Taylor & Howe, "Fast ThêoBR", IEEE UFFC 57, 2010, without
their empirical correction term): an approximation of the definition, not its all-ratio mean
(measured on one white-rate and one white + random-walk-rate record: 60 000 points, blocks
of 3: bias 1.1188 for 1.1130 and 2.7363 for 2.7331; 20 000 points: 1.0119 for 1.0017 and
2.6036 for 2.5918, i.e. within about 1 %, well inside the scatter of the bias between
records); every other number is exact.

EDF: ThêoBR carries Thêo1's EDF (Howe & Tasset 2004; the bias is one scalar over ``~N/30``
ratios), ThêoH's AVAR rows Greenhall's OADEV EDF; the noise type per tau as each kind
identifies it (:func:`allan_ros.allan.noise_ident.identify`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from allan_ros.allan.deviations import oadev
from allan_ros.allan.phase import phase_record
from allan_ros.allan.result import AllanResult
from allan_ros.allan.sums import oavar_sums
from allan_ros.allan.taus import TauSpec
from allan_ros.allan.theo import theo1, theo1_sums
from allan_ros.base.validate import check_fs

__all__ = ["BIAS_POINTS", "theobr", "theoh", "theobr_bias"]

#: longest record (phase points) whose bias is taken on every sample
BIAS_POINTS = 20_000


def theobr_bias(x: np.ndarray, block: int = 1) -> np.ndarray:
    """The ThêoBR bias factor per column of the phase record ``x`` (N, c) (module docstring),
    on ``x`` averaged in blocks of ``block`` points first (1: the definition itself)."""
    xa = np.asarray(x, dtype=np.float64)
    xa = xa[:, None] if xa.ndim == 1 else xa
    if block > 1:
        nb = xa.shape[0] // block
        xa = xa[:nb * block].reshape(nb, block, -1).mean(axis=1)
    n_ph = xa.shape[0]
    n = int(math.floor(0.1 * n_ph / 3 - 3))
    if n < 0:
        raise ValueError(f"too few samples for ThêoBR: {n_ph} phase points (need >= 100)")
    i = np.arange(n + 1, dtype=np.int64)
    ma, mt = 9 + 3 * i, 12 + 4 * i
    sums, cnt = oavar_sums(xa, ma)
    avar = sums / (2.0 * (ma[:, None] ** 2) * np.asarray(cnt, dtype=np.float64).reshape(-1, 1))
    th = theo1_sums(xa, mt) / (0.75 * (n_ph - mt)[:, None] * (mt[:, None] ** 2))
    return np.asarray(np.mean(avar / th, axis=0))


def _bias_for(x: np.ndarray) -> np.ndarray:
    n = x.shape[0]
    return theobr_bias(x, 1 if n <= BIAS_POINTS else math.ceil(n / BIAS_POINTS))


def _scaled(r: AllanResult, factor: np.ndarray, kind: str) -> AllanResult:
    f = np.sqrt(factor) if np.ndim(r.dev) == 2 else float(np.sqrt(factor[0]))
    return AllanResult(kind=kind, fs=r.fs, m=r.m, tau=r.tau, dev=r.dev * f, n=r.n,
                       edf=r.edf, lo=r.lo * f, hi=r.hi * f, confidence=r.confidence,
                       n_samples=r.n_samples, alpha=r.alpha, tau_requested=r.tau_requested)


_DOC = """
    Parameters
    ----------
    data, fs, data_type, noise_type, confidence, axis
        As :func:`allan_ros.allan.theo.theo1` (rate or phase samples along ``axis``, Hz, ...).
    taus : str, int or array_like
        A named grid (``'octave'`` ...), points per decade, or averaging times [s].

    Returns
    -------
    AllanResult
"""


def theobr(data: Any, fs: float = 1.0, *, taus: TauSpec = "octave", data_type: str = "rate",
           noise_type: Any = None, confidence: float = 0.683, axis: int = 0) -> AllanResult:
    """Bias-removed Thêo1 deviation (NIST SP 1065 eq. 31; Howe, Taylor & Tasset 2006).

    ``ThêoBR(m) = bias * Theo1(m)``, ``bias`` the mean of ``AVAR(9+3i) / Theo1(12+4i)`` over
    ``i = 0..floor(0.1 N/3 - 3)`` (module docstring); on Thêo1's grid (``tau = 0.75 m /
    fs``) with Thêo1's EDF and noise types, the interval scaled with the deviation.
    """ + _DOC + """        ``kind='theobr'``.
    """
    fs = check_fs(fs)
    x, _ = phase_record(data, fs, data_type, axis)
    r = theo1(data, fs, taus=taus, data_type=data_type, noise_type=noise_type,
              confidence=confidence, axis=axis)
    return _scaled(r, _bias_for(x), "theobr")


def theoh(data: Any, fs: float = 1.0, *, taus: TauSpec = "octave", data_type: str = "rate",
          noise_type: Any = None, confidence: float = 0.683, axis: int = 0) -> AllanResult:
    """Hybrid Thêo deviation (NIST SP 1065 eq. 32): OADEV below ``k = floor(N/10) / fs``,
    ThêoBR from ``k`` to ``0.75 T``.

    Rows: the OADEV grid's ``tau < k`` (``m`` its averaging factor, Greenhall's EDF), then
    Thêo1's grid's ``tau >= k`` (``m`` Thêo1's factor, ``tau = 0.75 m / fs``, Thêo1's EDF).
    Explicit averaging times keep their order, each from the side of ``k`` it falls on.
    """ + _DOC + """        ``kind='theoh'``.
    """
    fs = check_fs(fs)
    x, _ = phase_record(data, fs, data_type, axis)
    k = (x.shape[0] // 10) / fs
    kw = dict(data_type=data_type, noise_type=noise_type, confidence=confidence, axis=axis)
    explicit = not isinstance(taus, (str, int, np.integer))
    if explicit:
        t = np.atleast_1d(np.asarray(taus, dtype=np.float64)).ravel()
        lo_t, hi_t = t[t < k], t[t >= k]
        parts = []
        if lo_t.size:
            parts.append(oadev(data, fs, taus=lo_t, **kw))
        if hi_t.size:
            parts.append(_scaled(theo1(data, fs, taus=hi_t, **kw), _bias_for(x), "theobr"))
        order = np.argsort(np.concatenate([np.flatnonzero(t < k), np.flatnonzero(t >= k)]),
                           kind="stable")
    else:
        a = oadev(data, fs, taus=taus, **kw)
        b = _scaled(theo1(data, fs, taus=taus, **kw), _bias_for(x), "theobr")
        parts = [_rows(a, a.tau < k), _rows(b, b.tau >= k)]
        order = None
    return _join(parts, order)


def _rows(r: AllanResult, keep: np.ndarray) -> AllanResult:
    def cut(v: Any) -> Any:
        return None if v is None else np.asarray(v)[keep]
    return AllanResult(kind=r.kind, fs=r.fs, m=r.m[keep], tau=r.tau[keep], dev=cut(r.dev),
                       n=r.n[keep], edf=cut(r.edf), lo=cut(r.lo), hi=cut(r.hi),
                       confidence=r.confidence, n_samples=r.n_samples, alpha=cut(r.alpha),
                       tau_requested=cut(r.tau_requested))


def _join(parts: list[AllanResult], order: np.ndarray | None) -> AllanResult:
    def cat(name: str) -> Any:
        vals = [getattr(p, name) for p in parts]
        if any(v is None for v in vals):
            return None
        out = np.concatenate([np.asarray(v) for v in vals], axis=0)
        return out if order is None else out[order]
    p0 = parts[0]
    return AllanResult(kind="theoh", fs=p0.fs, m=cat("m"), tau=cat("tau"), dev=cat("dev"),
                       n=cat("n"), edf=cat("edf"), lo=cat("lo"), hi=cat("hi"),
                       confidence=p0.confidence, n_samples=p0.n_samples, alpha=cat("alpha"),
                       tau_requested=cat("tau_requested"))
