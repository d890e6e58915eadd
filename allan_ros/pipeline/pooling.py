"""Pooled overlapping Allan sums over windows: the offline form and the live accumulator.

Pooling rule (offline and live alike)
-------------------------------------
The record is cut into static, gap-free windows (:mod:`pipeline.segments`). Each window of
``N`` rate samples ``y`` is integrated on its own to ``N + 1`` angle points

    x[0] = 0,   x[k] = tau0 * sum_{i<k} (y[i] - r),   tau0 = 1 / fs,

and contributes, for every averaging factor ``m`` with ``N + 1 - 2m >= 1``, the
``N + 1 - 2m`` overlapping second differences that fit inside it,

    S(m) += sum_j (x[j+2m] - 2 x[j+m] + x[j])^2,     count(m) += N + 1 - 2m.

Windows are pooled by adding ``S`` and ``count`` (no term spans a gap or a motion): the pooled
overlapping Allan variance is ``AVAR(tau) = S / (2 tau^2 count)``, ``tau = m tau0`` (NIST SP 1065
eq. 11), by :func:`allan.deviations.oadev_from_sums` with ``n_samples`` = all samples of all
windows. The reference rate ``r`` is immaterial in exact arithmetic (a second difference
annihilates a line): offline (:func:`pooled_oavar`) it is the window's mean, as in
:func:`allan.deviations.oadev`, live (:class:`AllanAccumulator`) the mean of the window's
first batch (it cannot see the window's end); the two agree to ~1e-12 relative.

Numerics over long windows: :class:`AllanAccumulator` integrates in float64 and re-centres its
angle buffer (a constant, which the second difference annihilates) at every compaction, so
``|x|`` stays of the order of the angle walked over ``3 m_max`` samples, not over the window
(24 h at 952 Hz is 8.2e7 samples); the sums are Neumaier-compensated.

Both also pool the noise-identification sums of :mod:`allan_ros.allan.noise_ident` over the same
windows (:class:`PooledSums`): the bands, too, are one rule. The live analyzer feeding an
accumulator from a ROS node is :class:`allan_ros.pipeline.streaming.StreamingAnalyzer`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any, NamedTuple

import numpy as np

from allan_ros import allan
from allan_ros.allan import noise_ident
from allan_ros.allan.noise_ident import IdentSums
from allan_ros.allan.result import AllanResult
from allan_ros.allan.taus import log_grid
from allan_ros.base.unique import unique_sorted
from allan_ros.base.validate import check_fs

__all__ = [
    "AllanAccumulator",
    "PooledSums",
    "accumulator_bytes",
    "max_m_for_bytes",
    "check_fs",
    "check_m",
    "m_grid",
    "pooled_oavar",
]

_GATHER_MAX = 256          # chunks up to this many samples: one vectorised gather over all m



def check_m(m: Any) -> np.ndarray:
    ma = np.atleast_1d(np.asarray(m))
    if ma.ndim != 1 or ma.size == 0:
        raise ValueError("m must be a non-empty 1-D array of averaging factors")
    if not np.all(np.isfinite(ma)) or not np.all(np.round(ma) == ma) or np.any(ma < 1):
        raise ValueError("m must contain integer averaging factors >= 1")
    return unique_sorted(ma.astype(np.int64))


def m_grid(fs: float, tau_max_s: float, points_per_decade: int = 10) -> np.ndarray:
    """Log-spaced averaging factors ``m = round(10**(i / points_per_decade))``, 1 <= m <=
    ``m_max = floor(tau_max_s * fs)``, duplicates removed, plus ``m_max`` itself unless the
    last grid point is within half a grid step of it (int64).

    Parameters
    ----------
    fs : float
        Sample rate [Hz].
    tau_max_s : float
        Largest averaging time [s] (at least one sample period).
    points_per_decade : int
        Grid density (>= 1).
    """
    fs = check_fs(fs)
    if not (math.isfinite(tau_max_s) and tau_max_s > 0):
        raise ValueError(f"tau_max_s must be finite and > 0 s, got {tau_max_s!r}")
    ppd = int(points_per_decade)
    if ppd < 1 or ppd != points_per_decade:
        raise ValueError(f"points_per_decade must be an int >= 1, got {points_per_decade!r}")
    m_max = max(1, int(math.floor(tau_max_s * fs + 1e-9)))
    # the grid of allan.tau_grid(..., ppd), reaching tau_max unless a point is close
    return log_grid(m_max, ppd, reach_end=True)


def _capacity(m_max: int) -> tuple[int, int]:
    # 3 m_max angle points: the Allan terms need 2 m back, the lag-m identification pairs 3 m
    keep = 3 * int(m_max)
    return keep, keep + max(keep // 4, 4096)


def accumulator_bytes(fs: float, tau_max_s: float, columns: int) -> int:
    """Upper bound [bytes] of the angle buffer of an :class:`AllanAccumulator` whose largest
    averaging factor is at most ``m_max = floor(tau_max_s * fs)``:
    ``8 * columns * (3 m_max + max(3 m_max // 4, 4096))``.

    For 6 axes (gyro + accel) at 952 Hz and the default ``tau_max_s = 1000`` the bound is
    8 * 6 * 3 570 000 = 171.4 MB (1.25 x the 3 m_max strictly needed: 2 m for the Allan terms,
    3 m for the lag-m noise-identification pairs; the slack makes the compaction cost O(1) per
    sample), reached by the default grid (:func:`m_grid` ends at ``m_max``). The per-tau sums
    add O(k c) bytes.
    """
    m_max = max(1, int(math.floor(check_fs(fs) * tau_max_s + 1e-9)))
    return 8 * int(columns) * _capacity(m_max)[1]


def max_m_for_bytes(max_bytes: int, columns: int) -> int:
    """Largest ``m_max`` whose angle buffer (:func:`accumulator_bytes`) for ``columns`` columns
    fits in ``max_bytes`` bytes (0 if not even ``m_max = 1`` fits)."""
    per = 8 * int(columns)
    m = max(0, int(max_bytes) // (per * 4))        # 3.75 m columns-wide, rounded down
    while m > 0 and per * _capacity(m)[1] > max_bytes:
        m -= 1
    while per * _capacity(m + 1)[1] <= max_bytes:
        m += 1
    return m


class AllanAccumulator:
    """Pooled overlapping Allan sums over windows of rate samples, fed batch by batch.

    Implements the pooling rule of the module docstring for a fixed grid of averaging factors:
    every second difference ``x[j+2m] - 2x[j+m] + x[j]`` with all three points in the current
    window is added exactly once, as soon as its last point arrives.

    Parameters
    ----------
    fs : float
        Sample rate [Hz].
    m : array_like of int, shape (k,)
        Averaging factors (sorted, duplicates removed).
    columns : int
        Number of sensor axes (columns of the rate samples).

    Notes
    -----
    Besides the Allan sums it accumulates the noise-identification sums
    (:class:`allan_ros.allan.noise_ident.IdentSums`: lag-m and lag-m/2 products of the same second
    differences and their R(n) runs, over the same pairs and runs as
    :func:`allan_ros.allan.noise_ident.ident_sums` of a window).

    Memory is bounded by the largest averaging factor, not by the run length: one float64 angle
    buffer of ``3 m_max + max(3 m_max // 4, 4096)`` rows x ``columns`` (see
    :func:`accumulator_bytes`; 85.7 MB for 3 axes, ``m_max = 952 000``, i.e. tau_max = 1000 s at
    952 Hz), plus O(k c) sums. Work per sample is O(k c): a batch of up to 256 samples is one
    vectorised gather over all (m, sample) pairs, a longer one a vectorised slice per m.
    """

    def __init__(self, fs: float, m: Any, columns: int) -> None:
        self.fs = check_fs(fs)
        self.m = check_m(m)
        if int(columns) < 1 or int(columns) != columns:
            raise ValueError(f"columns must be an int >= 1, got {columns!r}")
        self.columns = int(columns)
        self._tau0 = 1.0 / self.fs
        self._keep, self._cap = _capacity(int(self.m[-1]))
        self._buf = np.empty((self._cap, self.columns))
        self._two_m = 2 * self.m
        k = self.m.size
        self._sum = np.zeros((k, self.columns))
        self._comp = np.zeros((k, self.columns))
        self._count = np.zeros(k, dtype=np.int64)
        self._half = self.m // 2
        self._id = IdentSums.zeros(self.m, self.columns)
        # partial sums of the open R(n) run (IdentSums: disjoint runs of m second differences
        # from the window's first) and of its squares, per m and column; restarted with every
        # window
        self._run = np.zeros((k, 2 * self.columns))
        self.n_samples = 0
        self.windows = 0
        self._pos = 0        # next free row of the buffer
        self._wlen = 0       # angle points of the current window (0: no window open)
        self._ref = np.zeros(self.columns)

    # ---------------------------------------------------------------- state
    @property
    def nbytes(self) -> int:
        """Bytes held by the accumulator's arrays (constant after construction)."""
        return int(self._buf.nbytes + self._sum.nbytes + self._comp.nbytes
                   + self._count.nbytes + 6 * self._id.pm.nbytes + 3 * self._id.km.nbytes
                   + self._run.nbytes)

    @property
    def window_open(self) -> bool:
        """True while a window is being extended."""
        return self._wlen > 0

    @property
    def window_samples(self) -> int:
        """Rate samples in the current window so far."""
        return max(self._wlen - 1, 0)

    def sums(self) -> tuple[np.ndarray, np.ndarray, int]:
        """Copies of the pooled ``(sumsq (k, c), count (k,), n_samples)``."""
        return self._sum + self._comp, self._count.copy(), self.n_samples

    def reset(self) -> None:
        """Drop all sums and the open window."""
        self._sum[:] = 0.0
        self._comp[:] = 0.0
        self._count[:] = 0
        self._id = IdentSums.zeros(self.m, self.columns)
        self.n_samples = 0
        self.windows = 0
        self._pos = 0
        self._wlen = 0

    # ---------------------------------------------------------------- feeding
    def end_window(self) -> None:
        """Close the current window (gap, motion, bad sample): no term will span this point."""
        self._wlen = 0
        self._pos = 0

    def add(self, values: np.ndarray) -> None:
        """Extend the current window (opening one if needed) with rate samples.

        Parameters
        ----------
        values : ndarray, shape (n, columns)
            Rate samples (rad/s, m/s^2, ...), uniformly spaced at ``1 / fs``, finite.
        """
        v = np.asarray(values, dtype=np.float64)
        if v.ndim == 1 and self.columns == 1:
            v = v[:, None]
        if v.ndim != 2 or v.shape[1] != self.columns:
            raise ValueError(f"values must have shape (n, {self.columns}), got {v.shape}")
        n = v.shape[0]
        if n == 0:
            return
        if not np.all(np.isfinite(v)):
            raise ValueError("values must be finite (reject NaN/inf samples before add())")
        if self._wlen == 0:
            self._ref = v.mean(axis=0)
            self._run[:] = 0.0
            self._buf[0] = 0.0
            self._pos = 1
            self._wlen = 1
            self.windows += 1
        inc = (v - self._ref) * self._tau0
        done = 0
        while done < n:
            if self._pos == self._cap:
                self._compact()
            b = min(self._cap - self._pos, n - done)
            self._extend(inc[done:done + b])
            done += b
        self.n_samples += n

    def _compact(self) -> None:
        """Move the last ``2 m_max`` angle points to the front and re-centre them."""
        keep = self._keep
        src = self._pos - keep
        step = src                       # forward copy in non-overlapping blocks
        for d0 in range(0, keep, step):
            d1 = min(d0 + step, keep)
            self._buf[d0:d1] = self._buf[src + d0:src + d1]
        self._buf[:keep] -= self._buf[keep - 1].copy()
        self._pos = keep

    def _extend(self, inc: np.ndarray) -> None:
        b = inc.shape[0]
        pos = self._pos
        p0 = self._wlen                  # window index of the first new angle point
        buf = self._buf
        new = buf[pos:pos + b]
        np.cumsum(inc, axis=0, out=new)
        new += buf[pos - 1]
        # averaging factors with at least one complete term among the new points
        kk = int(np.searchsorted(self._two_m, p0 + b - 1, side="right"))
        if kk:
            m = self.m[:kk]
            part = np.empty((kk, self.columns))
            cnt = np.empty(kk, dtype=np.int64)
            if b <= _GATHER_MAX:
                i = np.arange(b)
                idx = pos + i
                valid = (p0 + i)[None, :] >= self._two_m[:kk, None]
                lag1 = idx[None, :] - m[:, None]
                lag2 = np.maximum(lag1 - m[:, None], 0)
                x1 = buf[np.maximum(lag1, 0)]
                x2 = buf[lag2]
                d = buf[idx][None, :, :] - 2.0 * x1 + x2
                d *= valid[:, :, None]
                d2 = d * d
                part[:] = d2.sum(axis=1)
                cnt[:] = valid.sum(axis=1)
                jw = (p0 + i)[None, :]
                ids = self._id
                # lag m: D(j - m) shares x[j-m] and x[j-2m] with D(j)
                ok = jw >= 3 * m[:, None]
                dl = x1 - 2.0 * x2 + buf[np.maximum(lag2 - m[:, None], 0)]
                self._add_pairs(kk, ok, d, d2, dl, ids.pm, ids.qm, ids.km)
                # disjoint runs of m terms from the window's first: a run ends at term index
                # jw - 2m = m - 1 (mod m); the running sums restart there
                self._add_runs(kk, valid & ((jw - 2 * m[:, None]) % m[:, None] == m[:, None] - 1)
                               & (m[:, None] >= 2), d, d2)
                # lag h = m // 2 (none for m = 1)
                h = self._half[:kk, None]
                ok = (h >= 1) & (jw >= self._two_m[:kk, None] + h)
                i0 = np.maximum(idx[None, :] - h, 0)
                dl = (buf[i0] - 2.0 * buf[np.maximum(i0 - m[:, None], 0)]
                      + buf[np.maximum(i0 - 2 * m[:, None], 0)])
                self._add_pairs(kk, ok, d, d2, dl, ids.ph, ids.qh, ids.kh)
            else:
                self._extend_sliced(kk, pos, p0, b, part, cnt)
            # Neumaier-compensated accumulation of the pooled sums
            s = self._sum[:kk]
            t = s + part
            big = np.abs(s) >= np.abs(part)
            self._comp[:kk] += np.where(big, (s - t) + part, (part - t) + s)
            self._sum[:kk] = t
            self._count[:kk] += cnt
        self._pos = pos + b
        self._wlen = p0 + b

    def _extend_sliced(self, kk: int, pos: int, p0: int, b: int, part: np.ndarray,
                       cnt: np.ndarray) -> None:
        """The terms of the first kk factors among ``b`` new points at buffer row ``pos`` (window
        index ``p0``), one slice per factor (batches longer than the gather's): their sums into
        ``part``/``cnt``, the identification sums into ``self._id``. A term's value and every
        sum are computed by the same numpy operations on the same operands whatever the
        batch's cut, so the sums are those of the gathered branch's rule."""
        buf = self._buf
        c = self.columns
        ids = self._id
        s1 = pos + b
        # the running sums of the terms and of their squares (R(n) runs), one buffer reused
        cz = np.empty((b + 1, 2 * c))
        for j, mj in enumerate(self.m[:kk].tolist()):
            start = max(0, 2 * mj - p0)
            s0 = pos + start
            bj = b - start
            d = buf[s0:s1] - 2.0 * buf[s0 - mj:s1 - mj] + buf[s0 - 2 * mj:s1 - 2 * mj]
            dd = np.einsum("ij,ij->j", d, d)
            part[j] = dd
            cnt[j] = bj
            if mj >= 2:
                # disjoint runs of m terms from the window's first: the run ends at the terms
                # whose window index minus 2m is m - 1 (mod m)
                first_end = (mj - 1 - (start + p0 - 2 * mj)) % mj
                self._add_runs_at(j, mj, first_end, d, cz[:bj + 1])
            for lj, p, q, k in ((mj, ids.pm, ids.qm, ids.km),
                                (mj // 2, ids.ph, ids.qh, ids.kh)):
                first = max(0, 2 * mj + lj - p0)
                if lj < 1 or first >= b:
                    continue
                a0 = pos + first - lj
                a1 = s1 - lj
                cur = d[first - start:]
                prev = (buf[a0:a1] - 2.0 * buf[a0 - mj:a1 - mj]
                        + buf[a0 - 2 * mj:a1 - 2 * mj])
                p[j] += np.einsum("ij,ij->j", cur, prev)
                # cur is all of d once the window is 3m long: its sum of squares is dd
                cc = dd if first == start else np.einsum("ij,ij->j", cur, cur)
                q[j] += 0.5 * (cc + np.einsum("ij,ij->j", prev, prev))
                k[j] += b - first

    def _add_runs_at(self, j: int, mj: int, first_end: int, d: np.ndarray,
                     cz: np.ndarray) -> None:
        """:meth:`_add_runs` for factor ``j`` over a slice ``d`` (b', columns) whose runs end
        at ``first_end``, ``first_end + mj``, ...; ``cz`` (b' + 1, 2 columns) is scratch."""
        c = self.columns
        b = d.shape[0]
        cz[0] = 0.0
        cz[1:, :c] = d
        np.multiply(d, d, out=cz[1:, c:])
        np.cumsum(cz[1:], axis=0, out=cz[1:])
        self._take_runs(j, mj, np.arange(first_end, b, mj), cz)

    @staticmethod
    def _add_pairs(kk: int, ok: np.ndarray, d: np.ndarray, d2: np.ndarray, dl: np.ndarray,
                   p: np.ndarray, q: np.ndarray, c: np.ndarray) -> None:
        """Add the pairs (D(j), D(j - lag)) marked ``ok`` (kk, b) of a gathered batch: ``d``
        the masked D(j), ``d2`` its squares, ``dl`` the D(j - lag) (kk, b, columns)."""
        dl *= ok[:, :, None]
        p[:kk] += np.einsum("kbc,kbc->kc", d, dl)
        q[:kk] += 0.5 * (np.einsum("kb,kbc->kc", ok.astype(np.float64), d2)
                         + np.einsum("kbc,kbc->kc", dl, dl))
        c[:kk] += ok.sum(axis=1)

    def _add_runs(self, kk: int, ends: np.ndarray, d: np.ndarray, d2: np.ndarray) -> None:
        """Add the disjoint runs of the first kk factors that end in a gathered batch
        (``ends`` (kk, b); ``d``, ``d2`` (kk, b, columns): the masked terms and squares) to the
        R(n) sums, and carry the open runs' partial sums to the next batch."""
        c = self.columns
        b = d.shape[1]
        cz = np.zeros((kk, b + 1, 2 * c))     # running sums of the terms and their squares
        np.cumsum(d, axis=1, out=cz[:, 1:, :c])
        np.cumsum(d2, axis=1, out=cz[:, 1:, c:])
        state = self._run[:kk]
        k_end, p_end = np.nonzero(ends)        # a few: one run per m samples
        if k_end.size:
            start = p_end + 1 - self.m[k_end]  # the run ending at p starts at p + 1 - m
            run = cz[k_end, p_end + 1] - cz[k_end, np.maximum(start, 0)]
            run += (start < 0)[:, None] * state[k_end]   # ... its earlier part carried over
            ids = self._id
            # np.nonzero is row-major: each factor's ends are one contiguous, ordered segment
            first = np.flatnonzero(np.r_[True, k_end[1:] != k_end[:-1]])
            rows_e = k_end[first]
            ids.pn[rows_e] += np.add.reduceat(run[:, :c] * run[:, :c], first, axis=0)
            ids.qn[rows_e] += np.add.reduceat(run[:, c:], first, axis=0)
            ids.kn[rows_e] += np.diff(np.r_[first, k_end.size])
            last = np.full(kk, -1)
            last[rows_e] = p_end[np.r_[first[1:], k_end.size] - 1]
        else:
            last = np.full(kk, -1)
        # the open run after the batch: from the last end, or the carried part plus the batch
        rows = np.arange(kk)
        state[:] = cz[rows, b] - cz[rows, last + 1] + (last < 0)[:, None] * state

    def _add_runs_one(self, j: int, ends: np.ndarray, d: np.ndarray, d2: np.ndarray) -> None:
        """:meth:`_add_runs` for factor ``j`` over a slice (``d``, ``d2`` (b', columns))."""
        c = self.columns
        b = d.shape[0]
        mj = int(self.m[j])
        cz = np.zeros((b + 1, 2 * c))
        np.cumsum(d, axis=0, out=cz[1:, :c])
        np.cumsum(d2, axis=0, out=cz[1:, c:])
        self._take_runs(j, mj, np.flatnonzero(ends), cz)

    def _take_runs(self, j: int, mj: int, p: np.ndarray, cz: np.ndarray) -> None:
        """Add factor ``j``'s runs of ``mj`` terms that end at the slice positions ``p`` to the
        R(n) sums (``cz`` (b + 1, 2 columns): the slice's running sums of the terms and their
        squares), the first with its part carried from the previous slice, and carry the open
        run after the last end (or the whole slice) to the next."""
        c = self.columns
        b = cz.shape[0] - 1
        if p.size:
            st = p + 1 - mj
            run = cz[p + 1] - cz[np.maximum(st, 0)] + (st < 0)[:, None] * self._run[j]
            self._id.pn[j] += np.einsum("bc,bc->c", run[:, :c], run[:, :c])
            self._id.qn[j] += run[:, c:].sum(axis=0)
            self._id.kn[j] += int(p.size)
            self._run[j] = cz[b] - cz[p[-1] + 1]
        else:
            self._run[j] = self._run[j] + cz[b]

    def _id_targets(self, kk: int) -> list[tuple[np.ndarray, np.ndarray, np.ndarray,
                                                  np.ndarray]]:
        """(lags, products, squares, counts) views of the first kk rows, lag m and lag m//2."""
        ids = self._id
        return [(self.m[:kk], ids.pm[:kk], ids.qm[:kk], ids.km[:kk]),
                (self._half[:kk], ids.ph[:kk], ids.qh[:kk], ids.kh[:kk])]

    # ---------------------------------------------------------------- result
    def pooled(self) -> PooledSums:
        """What the windows so far pool to: the same :class:`PooledSums` value the offline
        :func:`pooled_oavar` returns (sums with their compensation, counts, samples, the
        identification sums at ``ident_points(m)``)."""
        sumsq = self._sum + self._comp
        ident = self._id.select(np.searchsorted(self.m, noise_ident.ident_points(self.m)))
        return PooledSums(sumsq[:, 0] if self.columns == 1 else sumsq, self._count.copy(),
                          self.n_samples, ident)

    def result(self, confidence: float = 0.683, *, alpha: Any = None,
               rate_hz: float | None = None) -> AllanResult:
        """The pooled overlapping Allan deviation for every ``m`` with at least one term:
        ``self.pooled().result(...)``, the one route offline pooling takes too.

        ``rate_hz``: the sample rate [Hz] the taus are labelled with (``m / rate_hz``), when a
        better estimate than the ``fs`` the sums were built at is known (the live analyzer's
        least-squares fit of all its stamps). The Allan variance of rate samples does not
        depend on the rate: the angle sums, built with ``1 / fs``, are rescaled by
        ``(fs / rate_hz)^2`` so that only the taus move.

        Raises
        ------
        ValueError
            If no averaging factor has a complete term yet.
        """
        if not np.any(self._count > 0):
            raise ValueError("no complete Allan term yet (windows shorter than 2 samples)")
        sums = self.pooled()
        if rate_hz is None or rate_hz == self.fs:
            return sums.result(self.fs, self.m, confidence, alpha=alpha)
        rate = check_fs(rate_hz)
        sums = sums._replace(sumsq=sums.sumsq * (self.fs / rate) ** 2)
        return sums.result(rate, self.m, confidence, alpha=alpha)


def _window_phase(y: np.ndarray, fs: float) -> np.ndarray:
    """Angle points (N + 1, c) of one window, its own mean rate removed (module docstring)."""
    n, c = y.shape
    mu = y.mean(axis=0)
    mu = mu + (y - mu).mean(axis=0)          # second pass: the mean to the last ulp
    # Fortran order (the sums take x.T without a copy), each column integrated in place
    x = np.empty((n + 1, c), order="F")
    x[0] = 0.0
    for j in range(c):
        np.multiply(np.subtract(y[:, j], mu[j], out=x[1:, j]), 1.0 / fs, out=x[1:, j])
        np.cumsum(x[1:, j], out=x[1:, j])
    return x


SumsFn = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


class PooledSums(NamedTuple):
    """What the pooling of windows yields (offline and live alike)."""

    sumsq: np.ndarray       #: (k,) or (k, c) pooled sums of squared second differences
    counts: np.ndarray      #: (k,) pooled number of terms
    n_samples: int          #: samples in the windows
    ident: IdentSums        #: pooled noise-identification sums (at ``ident_points(m)``)

    def result(self, fs: float, m: np.ndarray, confidence: float = 0.683, *,
               alpha: Any = None) -> AllanResult:
        """The pooled curve for the factors with at least one term, bands by the one rule
        (:func:`allan.deviations.oadev_from_sums`, EDF with ``N = n_samples + 1``); ``alpha``
        fixes the noise type of the bands instead."""
        keep = self.counts > 0
        return allan.oadev_from_sums(fs, np.asarray(m)[keep], self.sumsq[keep],
                                     self.counts[keep], n_samples=int(self.n_samples),
                                     ident=self.ident, alpha=alpha, confidence=confidence)


def pooled_oavar(rate: np.ndarray, fs: float, m: Any,
                 segments: Sequence[tuple[int, int]], *,
                 sums: SumsFn | None = None) -> PooledSums:
    """Pooled overlapping Allan sums of ``rate`` over windows (the offline half of the rule).

    Parameters
    ----------
    rate : ndarray, shape (n,) or (n, c)
        Rate samples (rad/s, m/s^2, ...) at ``fs``.
    fs : float
        Sample rate [Hz].
    m : array_like of int, shape (k,)
        Averaging factors (>= 1), in the order wanted for the output.
    segments : sequence of (int, int)
        Windows ``[start, stop)`` of sample indices (e.g. from
        :func:`allan_ros.pipeline.segments.static_segments`).
    sums : callable, optional
        ``sums(x, m) -> (S, count)`` with the contract of :func:`allan.sums.oavar_sums`;
        default :func:`allan.sums.oavar_sums_auto` (direct for few ``m``, the FFT engine
        of :mod:`allan_ros.allan.fast` for many).

    Returns
    -------
    PooledSums
        ``sumsq`` (k,) or (k, c): pooled sums of squared second differences of the angle
        (module docstring); ``counts`` (k,): pooled number of terms (0 where no window is
        longer than ``2m - 1`` samples); ``n_samples``: total samples in the windows (the
        ``n_samples`` of ``oadev_from_sums``); ``ident``: the pooled noise-identification
        sums at :func:`allan_ros.allan.noise_ident.ident_points` of ``m``.
    """
    fs = check_fs(fs)
    arr = np.asarray(rate, dtype=np.float64)
    if arr.ndim not in (1, 2):
        raise ValueError(f"rate must be 1-D or 2-D, got {arr.ndim} dimensions")
    one_d = arr.ndim == 1
    a2 = arr[:, None] if one_d else arr
    ma = np.atleast_1d(np.asarray(m))
    if ma.ndim != 1 or ma.size == 0 or not np.all(np.round(ma) == ma) or np.any(ma < 1):
        raise ValueError("m must be a non-empty 1-D array of integer averaging factors >= 1")
    mi = ma.astype(np.int64)
    fn = allan.oavar_sums_auto if sums is None else sums
    total = np.zeros((mi.size, a2.shape[1]))
    count = np.zeros(mi.size, dtype=np.int64)
    m_id = noise_ident.ident_points(mi)
    ident = IdentSums.zeros(m_id, a2.shape[1])
    n_samples = 0
    n = a2.shape[0]
    # a window's identification sums (direct, in two threads) beside its Allan sums (FFT)
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="ident") as pool:
        for start, stop in segments:
            start, stop = int(start), int(stop)
            if not (0 <= start <= stop <= n):
                raise ValueError(f"segment [{start}, {stop}) outside the record of {n} samples")
            length = stop - start
            if length == 0:
                continue
            y = a2[start:stop]
            if not np.all(np.isfinite(y)):
                raise ValueError(f"segment [{start}, {stop}) contains non-finite samples")
            n_samples += length
            ok = (length + 1 - 2 * mi) >= 1
            if not np.any(ok):
                continue
            x = _window_phase(y, fs)
            job = pool.submit(noise_ident.ident_sums, x, m_id, workers=2)
            s, c = fn(x, mi[ok])
            total[ok] += np.asarray(s).reshape(int(ok.sum()), a2.shape[1])
            count[ok] += np.asarray(c, dtype=np.int64)
            ident = ident + job.result()
    return PooledSums(total[:, 0] if one_d else total, count, n_samples, ident)
