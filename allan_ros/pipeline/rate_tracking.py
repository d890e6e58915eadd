"""The live analyzer's stamp checks and rate tracking: stamp jumps, stamp order, the
sample-rate watch and the least-squares rate of the stream.

Split from :mod:`allan_ros.pipeline.streaming` so that the rules about the clock (what is a
jump, a duplicate, a new sample rate; which rate the curves are labelled with) read on their
own; the analyzer keeps the counters and warnings and decides what to do with the answers.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["RateFit", "RateWatch", "stamp_jumps", "stamp_order"]


def _clock_before(tt: np.ndarray, last_t: float) -> tuple[np.ndarray, np.ndarray]:
    """The stamps with NaN/inf as -inf, and the latest stamp before each (``last_t`` before
    the first)."""
    key = np.where(np.isfinite(tt), tt, -math.inf)
    before = np.empty(tt.shape[0])
    before[0] = last_t
    np.maximum.accumulate(key[:-1], out=before[1:])
    np.maximum(before[1:], last_t, out=before[1:])
    return key, before


def stamp_jumps(tt: np.ndarray, last_t: float, jump_s: float) -> np.ndarray:
    """Indices of the stamps more than ``jump_s`` ahead of every stamp before (``last_t``: the
    latest stamp of the earlier batches)."""
    key, before = _clock_before(tt, last_t)
    with np.errstate(invalid="ignore"):
        return np.flatnonzero(np.isfinite(before) & (key - before > jump_s))


def stamp_order(tt: np.ndarray,
                last_t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Stamp order against the latest stamp so far: ``(finite, duplicate, out_of_order,
    latest)``, the masks of finite stamps, of stamps equal to / below the latest one before
    them, and the latest stamp after the batch."""
    fin_t = np.isfinite(tt)
    key, run = _clock_before(tt, last_t)
    dup = fin_t & (tt == run)
    ooo = fin_t & (tt < run)
    return fin_t, dup, ooo, max(last_t, float(key.max()))


class RateWatch:
    """The sample-rate watch: the median of the last ``size`` stamp steps (a ring buffer),
    checked every ``size // 4`` new steps under the rule of
    :class:`~allan_ros.pipeline.streaming_types.StreamingConfig` (``rate_tolerance``,
    ``rate_check_samples``, ``fs_min_hz``, ``fs_max_hz``)."""

    def __init__(self, size: int, tolerance: float, fs_min_hz: float, fs_max_hz: float) -> None:
        self.tolerance = tolerance
        self.fs_min_hz = fs_min_hz
        self.fs_max_hz = fs_max_hz
        self._dts = np.empty(int(size))
        self._dts_n = 0
        self._dts_new = 0
        self._rate_candidate: float | None = None

    def add(self, steps: np.ndarray) -> None:
        """Add positive stamp steps [s]."""
        size = self._dts.shape[0]
        if steps.size:
            if steps.size >= size:
                self._dts[:] = steps[-size:]
            else:              # ring buffer (order is irrelevant for the median)
                idx = (self._dts_n + np.arange(steps.size)) % size
                self._dts[idx] = steps
            self._dts_n += steps.size
            self._dts_new += steps.size

    def check(self, fs: float) -> float | None:
        """The measured rate [Hz] (1 / median step) when a check is due and finds the rate
        changed from ``fs``, else None."""
        size = self._dts.shape[0]
        if self._dts_n >= size and self._dts_new >= size // 4:
            self._dts_new = 0
            if self._rate_changed(fs):
                return 1.0 / float(np.median(self._dts))
        return None

    def _rate_changed(self, fs: float) -> bool:
        """The rule of ``StreamingConfig``: a sustained, consistent new rate in range."""
        tol = self.tolerance
        med = float(np.median(self._dts))
        candidate, self._rate_candidate = self._rate_candidate, None
        if abs(med * fs - 1.0) <= tol:
            return False
        consistent = float(np.mean(np.abs(self._dts / med - 1.0) <= tol)) >= 0.9
        if not consistent or not (self.fs_min_hz <= 1.0 / med <= self.fs_max_hz):
            return False
        if candidate is not None and abs(med / candidate - 1.0) <= tol:
            return True
        self._rate_candidate = med
        return False


class RateFit:
    """Least-squares line of stamp [s] against sample index over a stream, in one pass: each
    batch's moments are merged into the running ones (Chan, Golub & LeVeque's pairwise update,
    numerically stable however long the stream). The index steps by ``round(step * fs)``, so
    lost samples keep their place. A clock jump (a step above ``jump_s`` or not positive)
    starts a new segment: the slope is the pooled within-segment one (one rate, an intercept
    per segment), so neither a jump nor a bad stamp bends it."""

    def __init__(self, jump_s: float = math.inf) -> None:
        self.jump_s = jump_s
        self.n = 0
        self._t_last = math.nan
        self._ckk_done = self._ckt_done = 0.0        # closed segments
        self._new_segment(math.nan)

    def _new_segment(self, t0: float) -> None:
        self._ns = 0
        self._k = -1.0                  # index of the last stamp
        self._t0 = t0
        self._mk = self._mt = self._ckk = self._ckt = 0.0

    def add(self, t: np.ndarray, fs: float) -> None:
        t = t[np.isfinite(t)]
        if t.size == 0:
            return
        prev = np.empty(t.size)
        prev[0] = self._t_last
        prev[1:] = t[:-1]
        step = t - prev
        with np.errstate(invalid="ignore"):
            brk = ~((step > 0) & (step <= self.jump_s))
        cuts = np.flatnonzero(brk).tolist()
        edges = [0, *cuts, t.size]
        for i0, i1 in zip(edges[:-1], edges[1:]):
            if i1 <= i0:
                continue
            if brk[i0]:
                self._ckk_done += self._ckk
                self._ckt_done += self._ckt
                self._new_segment(float(t[i0]))
                steps = np.maximum(1.0, np.rint(step[i0 + 1:i1] * fs))
                k = self._k + np.concatenate(([1.0], 1.0 + np.cumsum(steps)))
            else:
                k = self._k + np.cumsum(np.maximum(1.0, np.rint(step[i0:i1] * fs)))
            self._merge(k, t[i0:i1] - self._t0)
        self._t_last = float(t[-1])

    def _merge(self, k: np.ndarray, y: np.ndarray) -> None:
        nb = k.size
        mkb, mtb = float(k.mean()), float(y.mean())
        dk, dt = k - mkb, y - mtb
        n_new = self._ns + nb
        delta_k, delta_t = mkb - self._mk, mtb - self._mt
        w = self._ns * nb / n_new
        self._ckk += float(dk @ dk) + delta_k * delta_k * w
        self._ckt += float(dk @ dt) + delta_k * delta_t * w
        self._mk += delta_k * nb / n_new
        self._mt += delta_t * nb / n_new
        self._ns = n_new
        self.n += nb
        self._k = float(k[-1])

    @property
    def rate(self) -> float | None:
        """1 / slope [Hz], or None before two stamps of one segment."""
        ckk, ckt = self._ckk_done + self._ckk, self._ckt_done + self._ckt
        if not (ckk > 0 and ckt > 0):
            return None
        return ckk / ckt

