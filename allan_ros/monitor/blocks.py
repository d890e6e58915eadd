"""Block statistics of static data: what the change test compares, one block at a time.

A *block* is ``block_s`` seconds of static samples (the windows the static detector committed,
in the order they came; a block may hold pieces of several windows, never a motion or a gap
inside a piece). Per sensor and axis a block keeps:

* the overlapping Allan sums at one averaging factor ``m`` (the *white-test* tau
  ``tau_w = m / fs``, chosen where white rate noise dominates the curve): the sum of the squared
  second differences of the integrated rate and their count, pooled over the pieces exactly as
  :mod:`allan_ros.pooling` pools windows, so ``AVAR(tau_w) = S / (2 tau_w^2 count)``; and its
  EDF, the sum over the pieces of Greenhall's EDF for white rate noise (``alpha = 0``, point
  samples of the angle; :func:`allan_ros.allan.edf.greenhall_edf`), so that
  ``AVAR_block / AVAR_true ~ chi2(edf) / edf`` under white noise;
* a Welch PSD (Hann window, disjoint segments, linear detrend per segment; Welch 1967) of
  ``nper = 2^ceil(log2(segment_s fs))`` samples per segment, as the sum of the segments'
  periodograms and their EDF per bin, ``2 K`` over the ``K`` segments
  (:func:`periodogram_edf`), pieces adding;
* the mean rate (a bias estimate) and the mean temperature [degC] when one is known.

No ROS here; :class:`BlockBuilder` is fed by :class:`allan_ros.streaming.StreamingAnalyzer`'s
static-sample hook live and by the static windows of a record offline, the same blocks.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from allan_ros.allan.edf import greenhall_edf

__all__ = ["BlockBuilder", "BlockStats", "SensorBlock", "as_columns", "block_frequencies",
           "periodogram_edf", "segment_length", "white_m"]


def segment_length(fs: float, segment_s: float) -> int:
    """Welch segment length [samples]: ``2^ceil(log2(segment_s fs))``, at least 64."""
    return max(64, 2 ** int(math.ceil(math.log2(max(segment_s * fs, 2.0)))))


def white_m(fs: float, lowpass_hz: float | None = None, minimum: int = 8) -> int:
    """The white-test averaging factor: the first ``m >= minimum`` with ``m / fs >= 10 /
    lowpass_hz`` (the fit's own start past a low-pass output filter,
    :mod:`allan_ros.fit_range`), so the block variance is white noise's, not the filter's."""
    m = int(minimum)
    if lowpass_hz:
        m = max(m, int(math.ceil(10.0 * fs / float(lowpass_hz))))
    return m


def periodogram_edf(segments: int) -> float:
    """EDF per bin of the mean of ``segments`` periodograms of disjoint segments: ``2 K``
    (each periodogram bin of a locally flat Gaussian spectrum is ``S chi2(2) / 2``, disjoint
    segments independent; not at DC or Nyquist). Overlapping segments (Welch's 50 %) would
    give more EDF, ``2 K / (1 + 2 rho^2)``, but their average is not chi-square: its tail
    is heavier than that EDF says (3x the nominal rate at p = 1e-4, measured), and the line
    test lives in the far tail."""
    return 2.0 * int(segments)


@dataclass
class SensorBlock:
    """One sensor's statistics over a block (columns = axes); see the module docstring.

    ``sumsq`` (c,) [rate^2 s^2] and ``count``: the Allan sums at ``m``; ``edf`` (c,);
    ``psd_sum`` (bins, c) [rate^2/Hz] the sum of the ``segments`` periodograms, ``psd_edf``
    their EDF per bin; ``rate_sum`` (c,) and ``n``: the sum of the samples and their number.
    """

    m: int
    sumsq: np.ndarray
    count: int
    edf: float
    psd_sum: np.ndarray | None
    segments: int
    psd_edf: float
    rate_sum: np.ndarray
    n: int

    def avar(self, fs: float) -> np.ndarray:
        """The block's overlapping AVAR at ``tau_w = m / fs`` per axis [rate^2] (NaN: none)."""
        tau = self.m / fs
        with np.errstate(invalid="ignore", divide="ignore"):
            return self.sumsq / (2.0 * tau * tau * self.count)

    @property
    def mean(self) -> np.ndarray:
        """Mean rate per axis (the bias over the block) [rate]."""
        return self.rate_sum / max(self.n, 1)

    def psd(self) -> np.ndarray | None:
        """The block's Welch PSD (bins, c) [rate^2/Hz], None without a whole segment."""
        if self.psd_sum is None or not self.segments:
            return None
        return self.psd_sum / self.segments


@dataclass
class BlockStats:
    """A block of static data: its span [s] (first and last stamp), samples, per-sensor
    statistics, and mean temperature [degC] (None when no temperature is known)."""

    t_start: float
    t_end: float
    n: int
    sensors: dict[str, SensorBlock]
    temperature_c: float | None = None
    temperature_span_c: tuple[float, float] | None = None


def _allan_sums(y: np.ndarray, m: int, tau0: float) -> tuple[np.ndarray, int]:
    """Sum of squared overlapping second differences at ``m`` of one piece's integrated rate
    (the pooling rule of :mod:`allan_ros.pooling`) and their number."""
    n = y.shape[0]
    terms = n + 1 - 2 * m
    if terms < 1:
        return np.zeros(y.shape[1]), 0
    x = np.empty((n + 1, y.shape[1]))
    x[0] = 0.0
    np.cumsum((y - y.mean(axis=0)) * tau0, axis=0, out=x[1:])
    d = x[2 * m:] - 2.0 * x[m:-m] + x[:-2 * m]
    return np.einsum("ij,ij->j", d, d), terms


def _welch_sum(y: np.ndarray, fs: float, nper: int) -> tuple[np.ndarray | None, int]:
    """Sum of the Hann periodograms (one-sided density) of one piece's disjoint segments,
    each linearly detrended (bins, c), and their number: ``scipy.signal.welch``'s numbers
    (``noverlap=0``) times ``K`` (tested), vectorised over the segments (its per-segment
    detrend cost 30 ms a block)."""
    k = y.shape[0] // nper
    if k <= 0:
        return None, 0
    seg = y[: k * nper].reshape(k, nper, y.shape[1]).transpose(0, 2, 1)     # (k, c, n)
    u = np.arange(nper) - (nper - 1) / 2.0
    centred = seg - seg.mean(axis=2, keepdims=True)
    slope = np.einsum("kcn,n->kc", centred, u) / float(u @ u)
    w = _hann(nper)
    x = (centred - slope[:, :, None] * u) * w
    spec = np.abs(np.fft.rfft(x, axis=2)) ** 2
    spec *= 1.0 / (fs * float(w @ w))
    spec[:, :, 1:(nper + 1) // 2] *= 2.0        # one-sided: every bin but DC and Nyquist
    return spec.sum(axis=0).T, k


def _hann(n: int) -> np.ndarray:
    """scipy's periodic Hann window of ``n`` points."""
    return 0.5 - 0.5 * np.cos(2.0 * np.pi * np.arange(n) / n)


@dataclass
class _Pending:
    # per piece: its chunks as they came (joined once, when the block is done), per sensor
    pieces: list[list[list[np.ndarray]]] = field(default_factory=list)
    stamps: list[list[np.ndarray]] = field(default_factory=list)
    n: int = 0


class BlockBuilder:
    """Cuts static samples into blocks of ``block_s`` seconds and computes their statistics.

    Parameters
    ----------
    fs : float
        Sample rate [Hz].
    m : mapping sensor -> int
        White-test averaging factor per sensor (:func:`white_m`).
    block_s : float
        Static seconds per block.
    segment_s : float or None
        Welch segment length [s] (:func:`segment_length`); None: no spectrum.

    Feed it with :meth:`add` (the samples of one static piece so far, per sensor an (n, c)
    array; ``new_piece`` where the samples do not continue the previous ones: a new window,
    a gap). It returns the blocks completed. Memory: one block of samples.
    """

    def __init__(self, fs: float, m: Mapping[str, int], block_s: float = 60.0,
                 segment_s: float | None = 4.0) -> None:
        if not (math.isfinite(block_s) and block_s > 0):
            raise ValueError(f"block_s must be > 0 s, got {block_s!r}")
        self.fs = float(fs)
        self.m = {k: int(v) for k, v in m.items()}
        self.names = tuple(self.m)
        self.block_n = max(1, int(round(block_s * self.fs)))
        self.nper = segment_length(self.fs, segment_s) if segment_s else 0
        self._p = _Pending()
        #: stamps (n,) [s] -> temperature [degC] at them, or None where none is known
        self.temperature_at: Callable[[np.ndarray], np.ndarray | None] | None = None

    def set_temperature(self, t: np.ndarray, temp_c: np.ndarray) -> None:
        """A temperature series [s], [degC] the blocks interpolate their temperature from
        (an offline record's); live, :attr:`temperature_at` is the monitor's."""
        t = np.asarray(t, dtype=np.float64)
        temp = np.asarray(temp_c, dtype=np.float64)
        ok = np.isfinite(t) & np.isfinite(temp)
        tt, vv = t[ok], temp[ok]
        order = np.argsort(tt, kind="stable")
        tt, vv = tt[order], vv[order]

        def at(stamps: np.ndarray) -> np.ndarray | None:
            if not tt.size or tt[-1] < stamps[0] - 1.0 or tt[0] > stamps[-1] + 1.0:
                return None
            return np.interp(stamps, tt, vv)

        self.temperature_at = at

    def reset(self) -> None:
        """Drop the open block."""
        self._p = _Pending()

    def add(self, t: np.ndarray, data: Sequence[np.ndarray], *,
            new_piece: bool) -> list[BlockStats]:
        """Samples ``t`` (n,) and one (n, c) array per sensor (in ``m``'s order) of a static
        piece; returns the blocks completed (each holds exactly ``block_s`` of samples)."""
        out: list[BlockStats] = []
        start = 0
        n = int(np.shape(t)[0])
        p = self._p
        while start < n:
            take = min(n - start, self.block_n - p.n)
            seg = [np.asarray(d[start:start + take], dtype=np.float64) for d in data]
            ts = np.asarray(t[start:start + take], dtype=np.float64)
            if new_piece or not p.pieces:
                p.pieces.append([[d] for d in seg])
                p.stamps.append([ts])
            else:
                for chunks, d in zip(p.pieces[-1], seg):
                    chunks.append(d)
                p.stamps[-1].append(ts)
            p.n += take
            start += take
            new_piece = False
            if p.n >= self.block_n:
                out.append(self._finish())
                p = self._p = _Pending()
                new_piece = True     # the next block starts a piece of its own
        return out

    def _finish(self) -> BlockStats:
        p = self._p
        pieces = [[np.concatenate(chunks) for chunks in piece] for piece in p.pieces]
        tau0 = 1.0 / self.fs
        sensors: dict[str, SensorBlock] = {}
        for i, name in enumerate(self.names):
            m = self.m[name]
            cols = pieces[0][i].shape[1]
            sumsq = np.zeros(cols)
            count, edf, segs, psd_edf = 0, 0.0, 0, 0.0
            psd: np.ndarray | None = None
            rate_sum = np.zeros(cols)
            for piece in pieces:
                y = piece[i]
                rate_sum += y.sum(axis=0)
                s, c = _allan_sums(y, m, tau0)
                if c:
                    sumsq += s
                    count += c
                    edf += greenhall_edf(0, 2, m, m, m, y.shape[0] + 1, sampled=True)
                if self.nper:
                    ps, k = _welch_sum(y, self.fs, self.nper)
                    if ps is not None:
                        psd = ps if psd is None else psd + ps
                        segs += k
                        psd_edf += periodogram_edf(k)
            sensors[name] = SensorBlock(m, sumsq, count, edf, psd, segs, psd_edf, rate_sum,
                                        p.n)
        stamps = np.concatenate([c for piece in p.stamps for c in piece])
        temp = span = None
        at = None if self.temperature_at is None else self.temperature_at(stamps)
        if at is not None:
            temp = float(at.mean())
            span = (float(at.min()), float(at.max()))
        return BlockStats(float(stamps[0]), float(stamps[-1]), p.n, sensors, temp, span)


def block_frequencies(fs: float, nper: int) -> np.ndarray:
    """The Welch bins' frequencies [Hz] of a block's PSD."""
    return np.fft.rfftfreq(nper, 1.0 / fs)


def as_columns(values: Any) -> np.ndarray:
    """``values`` as a float (n, c) array (a 1-D input is one column)."""
    arr = np.asarray(values, dtype=np.float64)
    return arr[:, None] if arr.ndim == 1 else arr
