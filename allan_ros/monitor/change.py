"""The change test: is the noise of the new static data still the baseline's?

Why this statistic
------------------
The dynamic Allan variance (Galleani & Tavella, "The dynamic Allan variance", IEEE Trans.
UFFC 56(3), 2009) tracks a non-stationary noise by computing the Allan variance over a
sliding window and watching it move. Its weakness for an alarm is that a moving curve has no
stated false-alarm rate. Here the sliding window is a run of *blocks* of static data
(:mod:`allan_ros.monitor.blocks`) and each window is *tested* against the baseline with a
statistic whose null distribution the package already knows:

* **White noise** (per sensor and axis): the ratio of the window's Allan variance at the
  white-test tau ``tau_w`` to the baseline's, ``r = AVAR_w / AVAR_0``. Each is a variance
  estimate distributed as ``sigma^2 chi2(nu) / nu`` with ``nu`` its Greenhall EDF, and the
  two are independent (disjoint data), so under "no change" ``r ~ F(nu_w, nu_0)`` (the
  F-test of two variances; Snedecor). A white-noise change by a factor ``k`` scales the
  variance at ``tau_w`` by ``k^2``; the factor and its interval are ``sqrt(r)`` and
  ``sqrt(r / F_{1-a/2}), sqrt(r / F_{a/2})``: an exact F interval on a variance ratio.
  The test runs at several window lengths (``scales``, in blocks): one block sees a big step
  at once, ten blocks a smaller one; each scale's window ends at the newest block.
* **New line** (per sensor and axis): the block's Welch PSD against the baseline's, bin by
  bin: ``S_w(f) / S_0(f) ~ F(nu_w, nu_0)`` for a stationary spectrum (Welch 1967), whatever
  its shape (a low-pass, flicker, lines already there). A bin above the F quantile is a new
  line; contiguous bins (widened by the Hann main lobe) are one line, whose power is the
  excess ``sum (S_w - S_0) df`` [rate^2], stated relative to the white variance per sample.

The false-alarm rate is set per week of static data (``alarm_rate_per_week``): it is split
evenly between the white-noise and the line family and, in each, over every test a week holds
(Bonferroni: ``tests = series x scales x blocks per week``, x bins for the lines), each test
two-sided (white) or one-sided (lines) at the resulting level. Bonferroni over correlated
tests (overlapping windows) is conservative: the measured rate is below the design rate
(README Monitoring: measured by the seeded Monte Carlo of ``test/test_monitor.py``).

An alarm is latched: it stays until :meth:`ChangeMonitor.rebaseline`; while it stands its
factor and interval are re-estimated on every new block from all data since the change
(the block that started the most significant run of the alarming window), so the interval
narrows as data come in. Everything here is pure numpy/scipy.special.
"""

from __future__ import annotations

import datetime as dt
import math
from collections import deque
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import special

from allan_ros.monitor.blocks import BlockStats, block_frequencies, segment_length

__all__ = ["Alarm", "Baseline", "ChangeMonitor", "MonitorConfig", "SensorBaseline",
           "SECONDS_PER_WEEK", "f_interval", "f_test",
           "white_row"]

SECONDS_PER_WEEK = 7 * 86400.0
#: bins of the running median that gives the line test its broadband reference
_MEDIAN_BINS = 129
AXES = ("x", "y", "z")


def _running_median(x: np.ndarray, size: int) -> np.ndarray:
    """Median of ``x`` over ``size`` (odd) bins about each bin; within ``size // 2`` of an end
    the window stays whole (the first or last ``size`` bins), never padded with one bin's
    value (which would make that single noisy bin the reference)."""
    size = min(size, x.size - (1 - x.size % 2))
    h = size // 2
    med = np.median(np.lib.stride_tricks.sliding_window_view(x, size), axis=1)
    return np.concatenate((np.full(h, med[0]), med, np.full(h, med[-1])))


@dataclass(frozen=True)
class MonitorConfig:
    """Settings of the change test (module docstring).

    Attributes
    ----------
    block_s : float
        Static seconds per block (default 60 s).
    scales : tuple of int
        Window lengths of the white-noise test [blocks] (default 1 and 10).
    alarm_rate_per_week : float
        Design false-alarm rate per week of static data, all tests together (default 0.1;
        the issue's bound is 1 per week).
    baseline_hours : float
        Static hours learnt as the baseline when none is given (and for the line test's
        spectrum, which a report does not keep). Default 1 h.
    lines : bool
        Run the new-line test (default True).
    segment_s : float
        Welch segment length [s] of the line test (default 4 s: 0.23 Hz bins at 238 Hz).
    line_min_hz : float
        Lines are looked for from this frequency up [Hz] (below, rate random walk and flicker
        move the spectrum between blocks). Default 2 Hz.
    confidence : float
        Two-sided level of the factor's interval (default 0.95).
    """

    block_s: float = 60.0
    scales: tuple[int, ...] = (1, 10)
    alarm_rate_per_week: float = 0.1
    baseline_hours: float = 1.0
    lines: bool = True
    segment_s: float = 4.0
    line_min_hz: float = 2.0
    confidence: float = 0.95

    def __post_init__(self) -> None:
        if not (math.isfinite(self.block_s) and self.block_s > 0):
            raise ValueError(f"block_s must be > 0 s, got {self.block_s!r}")
        scales = tuple(int(s) for s in self.scales)
        if not scales or min(scales) < 1:
            raise ValueError(f"scales must be block counts >= 1, got {self.scales!r}")
        object.__setattr__(self, "scales", tuple(sorted(set(scales))))
        if not (self.alarm_rate_per_week > 0 and math.isfinite(self.alarm_rate_per_week)):
            raise ValueError("alarm_rate_per_week must be > 0")
        if not (self.baseline_hours > 0 and math.isfinite(self.baseline_hours)):
            raise ValueError("baseline_hours must be > 0")
        if not 0 < self.confidence < 1:
            raise ValueError("confidence must be in (0, 1)")

    def blocks_per_week(self) -> float:
        return SECONDS_PER_WEEK / self.block_s


def f_interval(ratio: float, nu1: float, nu2: float, confidence: float
               ) -> tuple[float, float]:
    """Two-sided ``confidence`` interval of a variance ratio ``sigma1^2 / sigma2^2`` whose
    estimate ``ratio`` is F(``nu1``, ``nu2``)-distributed about it."""
    a = 1.0 - confidence
    hi_q = float(special.fdtri(nu1, nu2, 1.0 - a / 2.0))
    lo_q = float(special.fdtri(nu1, nu2, a / 2.0))
    return ratio / hi_q, ratio / lo_q


def white_row(axes: Mapping[str, Any], fs: float, want: int
              ) -> tuple[int, np.ndarray, np.ndarray]:
    """The white-test row of a report's curves (``axes``: a sensor block's ``axes``, each
    with ``curve.tau``, ``curve.dev``, ``curve.edf``): the first tau whose averaging factor
    ``round(tau fs)`` is at least ``want``; returns that factor and the deviations and EDFs
    there, one per axis in the block's order, or ``(0, [], [])`` when the curve ends
    before it. The baseline of a report and ``allan_fleet``'s F test both read this row."""
    taus = np.asarray(next(iter(axes.values()))["curve"]["tau"], dtype=np.float64)
    ms = np.rint(taus * fs).astype(np.int64)
    ok = np.flatnonzero(ms >= want)
    if not ok.size:
        return 0, np.empty(0), np.empty(0)
    row = int(ok[np.argmin(ms[ok])])
    dev = np.array([float(axes[a]["curve"]["dev"][row]) for a in axes])
    edf = np.array([float(axes[a]["curve"]["edf"][row]) for a in axes])
    return int(ms[row]), dev, edf


def f_test(ratio: float, nu1: float, nu2: float) -> float:
    """Two-sided p-value of a variance ratio ``ratio`` ~ F(``nu1``, ``nu2``) under "no
    change": twice the smaller tail."""
    cdf = float(special.fdtr(nu1, nu2, ratio))
    return min(1.0, 2.0 * min(cdf, float(special.fdtrc(nu1, nu2, ratio))))


@dataclass
class SensorBaseline:
    """One sensor's baseline: ``m`` (white-test factor), ``avar`` (c,) at ``m / fs`` with its
    ``edf`` (c,), and the Welch PSD (bins, c) with its EDF per bin (None when not learnt)."""

    m: int
    avar: np.ndarray
    edf: np.ndarray
    psd: np.ndarray | None = None
    psd_edf: float = 0.0


@dataclass
class Baseline:
    """What the new data are tested against: per sensor a :class:`SensorBaseline`; ``fs``
    [Hz]; ``source`` (a report's path, or "first 1 h of static data"); ``hours`` of static
    data it is made of (None: from a report that does not say)."""

    fs: float
    sensors: dict[str, SensorBaseline]
    source: str
    hours: float | None = None

    @classmethod
    def from_blocks(cls, blocks: Iterable[BlockStats], fs: float, source: str) -> Baseline:
        """The pooled statistics of ``blocks``."""
        blocks = list(blocks)
        if not blocks:
            raise ValueError("no blocks to make a baseline of")
        tau = 1.0 / fs
        out: dict[str, SensorBaseline] = {}
        for name, first in blocks[0].sensors.items():
            sb = [b.sensors[name] for b in blocks]
            sumsq = sum(s.sumsq for s in sb)
            count = sum(s.count for s in sb)
            edf = sum(s.edf for s in sb)
            t = first.m * tau
            avar = np.asarray(sumsq) / (2.0 * t * t * count)
            psd: np.ndarray | None = None
            psd_edf = 0.0
            sums = [s.psd_sum for s in sb if s.psd_sum is not None and s.segments]
            if sums:
                psd = np.sum(sums, axis=0) / sum(s.segments for s in sb if s.psd_sum is not None)
                psd_edf = float(sum(s.psd_edf for s in sb if s.psd_sum is not None))
            out[name] = SensorBaseline(first.m, avar, np.full(avar.shape, float(edf)), psd,
                                       psd_edf)
        hours = sum(b.n for b in blocks) / fs / 3600.0
        return cls(float(fs), out, source, hours)

    @classmethod
    def from_report(cls, report: Mapping[str, Any], m: Mapping[str, int], fs: float,
                    source: str) -> Baseline:
        """The baseline of a saved ``report.json`` (live or offline, schema 1): per sensor
        the curve's AVAR and EDF at the tau nearest ``m / fs`` (the white-test factor used
        becomes that row's ``round(tau fs)``). The report's rate must be ``fs`` within 1 %."""
        rate = report.get("sample_rate_hz")
        if not rate or abs(float(rate) / fs - 1.0) > 0.01:
            raise ValueError(f"the baseline report is at {rate} Hz, the data at {fs:.6g} Hz: "
                             "a noise baseline holds at one rate only")
        out: dict[str, SensorBaseline] = {}
        for name, want in m.items():
            block = (report.get("sensors") or {}).get(name)
            if not block:
                raise ValueError(f"the baseline report has no {name} block")
            m_row, dev, edf = white_row(block["axes"], fs, want)
            if not m_row:
                raise ValueError(f"the baseline report's {name} curve ends before tau = "
                                 f"{want / fs:.3g} s")
            out[name] = SensorBaseline(m_row, dev * dev, edf)
        hours = report.get("duration_s")
        return cls(float(fs), out, source,
                   None if hours is None else float(hours) / 3600.0)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able summary (the report's ``monitor.baseline`` block)."""
        return {"source": self.source, "hours": self.hours, "sample_rate_hz": self.fs,
                "sensors": {k: {"tau_s": v.m / self.fs, "avar": v.avar.tolist(),
                                "edf": v.edf.tolist(), "spectrum": v.psd is not None}
                            for k, v in self.sensors.items()}}


@dataclass
class Alarm:
    """A latched change: ``sensor``, ``axis``, ``kind`` ('white_noise' or 'line'),
    ``factor`` (white: the noise density's factor on the baseline; line: the line's power as
    a fraction of the white variance per sample) with its ``interval`` (``confidence``),
    ``since`` [s] the first stamp of the changed data, ``freq_hz`` (a line's), ``p_value``
    of the test that raised it and ``raised_at`` [s] the last stamp of the block it came
    with."""

    sensor: str
    axis: str
    kind: str
    factor: float
    interval: tuple[float, float]
    since: float
    raised_at: float
    p_value: float
    freq_hz: float | None = None
    since_block: int = 0

    def text(self) -> str:
        """One line for a rig: 'gyro z white noise 1.52x baseline [1.38, 1.67] since
        14:02:10' (UTC)."""
        when = _clock(self.since)
        if self.kind == "white_noise":
            return (f"{self.sensor} {self.axis} white noise {self.factor:.2f}\u00d7 baseline "
                    f"[{self.interval[0]:.2f}, {self.interval[1]:.2f}] since {when}")
        return (f"{self.sensor} {self.axis} new line at {self.freq_hz:.2f} Hz, "
                f"{100 * self.factor:.3g} % of the white variance "
                f"[{100 * self.interval[0]:.3g}, {100 * self.interval[1]:.3g}] since {when}")

    def to_dict(self) -> dict[str, Any]:
        return {"sensor": self.sensor, "axis": self.axis, "kind": self.kind,
                "factor": self.factor, "interval": list(self.interval), "since": self.since,
                "raised_at": self.raised_at, "p_value": self.p_value, "freq_hz": self.freq_hz,
                "text": self.text()}


def _clock(stamp: float) -> str:
    """HH:MM:SS (UTC) of a stamp [s since the epoch]; a stamp of a simulated clock near 0
    is given as seconds."""
    if not math.isfinite(stamp):
        return "?"
    if stamp < 1e8:
        return f"t = {stamp:.0f} s"
    return dt.datetime.fromtimestamp(stamp, dt.timezone.utc).strftime("%H:%M:%S")


@dataclass
class _Series:
    """Per sensor and axis: the window of the last blocks' sums (white test)."""

    sumsq: deque[float] = field(default_factory=deque)
    count: deque[int] = field(default_factory=deque)
    edf: deque[float] = field(default_factory=deque)
    t0: deque[float] = field(default_factory=deque)


class ChangeMonitor:
    """The change test over a stream of blocks (module docstring).

    Parameters
    ----------
    config : MonitorConfig
        Settings.
    fs : float
        Sample rate [Hz].
    baseline : Baseline or None
        Given (a report's): the white test starts at once and the line test after
        ``baseline_hours`` of spectrum learnt; None: both learn ``baseline_hours`` first.
    """

    def __init__(self, config: MonitorConfig, fs: float, baseline: Baseline | None = None
                 ) -> None:
        self.config = config
        self.fs = float(fs)
        self._given = baseline
        self.rebaseline(keep_given=True)

    # ------------------------------------------------------------------ state
    def rebaseline(self, *, keep_given: bool = False) -> None:
        """Drop the alarms and the learnt baseline: the next ``baseline_hours`` of static data
        become the baseline (a given baseline too, unless ``keep_given``)."""
        if not keep_given:
            self._given = None
        self.baseline: Baseline | None = self._given
        self._learning: list[BlockStats] = []
        self._spectrum: Baseline | None = None
        self.alarms: dict[tuple[str, str, str], Alarm] = {}
        self._series: dict[tuple[str, int], _Series] = {}
        # per standing white-noise alarm: the sums since its change (squares, count, EDF)
        # and those of its first block, which the change may have begun inside of: once a
        # later block is in, the estimate leaves it out
        self._since: dict[tuple[str, str, str], list[float]] = {}
        self._first: dict[tuple[str, str, str], list[float]] = {}
        self.blocks_tested = 0
        self.blocks_seen = 0
        #: the newest block's p-values: (sensor, axis) -> the white test's per scale (a
        #: dict scale -> p) and the line test's per bin (an array)
        self.last_white_p: dict[tuple[str, str], dict[int, float]] = {}
        self.last_line_p: dict[tuple[str, str], np.ndarray] = {}
        self.last_block_end = math.nan

    def _learn_target(self) -> int:
        return max(1, int(math.ceil(self.config.baseline_hours * 3600.0 / self.config.block_s)))

    @property
    def learning(self) -> bool:
        """True while (part of) the baseline is still being learnt."""
        return self.baseline is None or (self.config.lines and self._spectrum is None)

    def learnt_fraction(self) -> float:
        """Fraction of the baseline period learnt so far (1 when done)."""
        return 1.0 if not self.learning else len(self._learning) / self._learn_target()

    # ------------------------------------------------------------------ levels
    def _n_series(self) -> int:
        assert self.baseline is not None
        return sum(v.avar.size for v in self.baseline.sensors.values())

    def white_level(self) -> float:
        """Per-test significance of the white-noise test (two-sided): the white family's half
        of ``alarm_rate_per_week`` over every test a week holds."""
        c = self.config
        share = c.alarm_rate_per_week / (2.0 if c.lines else 1.0)
        return share / (self._n_series() * len(c.scales) * c.blocks_per_week())

    def line_level(self, bins: int) -> float:
        """Per-bin significance of the line test (one-sided)."""
        c = self.config
        return (c.alarm_rate_per_week / 2.0) / (self._n_series() * bins * c.blocks_per_week())

    # ------------------------------------------------------------------ feeding
    def add_block(self, block: BlockStats) -> list[Alarm]:
        """Test one block (after the baseline is known); returns the alarms it raised."""
        self.blocks_seen += 1
        self.last_block_end = block.t_end
        if self.learning:
            self._learning.append(block)
            if len(self._learning) >= self._learn_target():
                learnt = Baseline.from_blocks(
                    self._learning, self.fs,
                    f"first {self.config.baseline_hours:g} h of static data")
                if self.baseline is None:
                    self.baseline = learnt
                self._spectrum = learnt
                self._learning = []
            if self.baseline is None or self.baseline is not self._given:
                return []
        raised = self._white(block)
        if self.config.lines and self._spectrum is not None:
            raised += self._lines(block)
        self.blocks_tested += 1
        for key, alarm in self.alarms.items():
            if key in self._since and alarm not in raised:
                sb = block.sensors.get(key[0])
                if sb is not None and sb.count:
                    j = AXES.index(key[1])
                    tot = self._since[key]
                    tot[0] += float(sb.sumsq[j])
                    tot[1] += sb.count
                    tot[2] += sb.edf
                    self._update(key)
        return raised

    def _white(self, block: BlockStats) -> list[Alarm]:
        assert self.baseline is not None
        c = self.config
        level = self.white_level()
        raised: list[Alarm] = []
        keep = max(c.scales)
        for name, base in self.baseline.sensors.items():
            sb = block.sensors.get(name)
            if sb is None or not sb.count:
                continue
            if sb.m != base.m:
                raise ValueError(f"{name}: block tested at m = {sb.m}, baseline at m = "
                                 f"{base.m}")
            for j, axis in enumerate(AXES[:base.avar.size]):
                key = (name, axis, "white_noise")
                s = self._series.setdefault((name, j), _Series())
                s.sumsq.append(float(sb.sumsq[j]))
                s.count.append(sb.count)
                s.edf.append(sb.edf)
                s.t0.append(block.t_start)
                while len(s.sumsq) > keep:
                    for q in (s.sumsq, s.count, s.edf, s.t0):
                        q.popleft()
                if key in self.alarms:
                    continue
                best: tuple[float, int] | None = None
                ps = self.last_white_p.setdefault((name, axis), {})
                for scale in c.scales:
                    if len(s.sumsq) < scale:
                        continue
                    p = self._white_p(s, scale, sb.m, float(base.avar[j]),
                                      float(base.edf[j]))[0]
                    ps[scale] = p
                    if p < level and (best is None or p < best[0]):
                        best = (p, scale)
                if best is None:
                    continue
                # the change point: the start of the window's most significant run
                scale = best[1]
                runs = [(self._white_p(s, k, sb.m, float(base.avar[j]),
                                       float(base.edf[j]))[0], k) for k in range(1, scale + 1)]
                k_run = min(runs)[1]
                alarm = Alarm(name, axis, "white_noise", math.nan, (math.nan, math.nan),
                              list(s.t0)[-k_run], block.t_end, best[0],
                              since_block=self.blocks_seen - k_run + 1)
                self.alarms[key] = alarm
                self._since[key] = [sum(list(s.sumsq)[-k_run:]), sum(list(s.count)[-k_run:]),
                                    sum(list(s.edf)[-k_run:])]
                self._first[key] = [list(s.sumsq)[-k_run], list(s.count)[-k_run],
                                    list(s.edf)[-k_run]]
                self._update(key)
                raised.append(alarm)
        return raised

    def _white_p(self, s: _Series, k: int, m: int, avar0: float, edf0: float
                 ) -> tuple[float, float, float]:
        """Two-sided p-value, ratio and EDF of the last ``k`` blocks of ``s``."""
        sq = sum(list(s.sumsq)[-k:])
        cnt = sum(list(s.count)[-k:])
        nu = sum(list(s.edf)[-k:])
        tau = m / self.fs
        ratio = sq / (2.0 * tau * tau * cnt) / avar0
        return f_test(ratio, nu, edf0), ratio, nu

    def _update(self, key: tuple[str, str, str]) -> None:
        """Re-estimate a standing alarm's factor and interval from all data since it."""
        assert self.baseline is not None
        alarm = self.alarms[key]
        if alarm.kind != "white_noise":
            return
        name, axis, _ = key
        j = AXES.index(axis)
        base = self.baseline.sensors[name]
        sq, cnt, nu = self._since[key]
        f_sq, f_cnt, f_nu = self._first[key]
        if cnt > f_cnt:
            sq, cnt, nu = sq - f_sq, cnt - f_cnt, nu - f_nu
        tau = base.m / self.fs
        ratio = sq / (2.0 * tau * tau * cnt) / float(base.avar[j])
        lo, hi = f_interval(ratio, nu, float(base.edf[j]), self.config.confidence)
        alarm.factor = math.sqrt(ratio)
        alarm.interval = (math.sqrt(lo), math.sqrt(hi))

    def _lines(self, block: BlockStats) -> list[Alarm]:
        assert self._spectrum is not None and self.baseline is not None
        raised: list[Alarm] = []
        nper = segment_length(self.fs, self.config.segment_s)
        f = block_frequencies(self.fs, nper)
        df = float(f[1] - f[0])
        lo_bin = max(16, int(math.ceil(self.config.line_min_hz / df)))
        # up to 80 % of Nyquist: above, a digital low-pass's zero at Nyquist leaves the
        # output at its quantization floor, whose ratio moves with the rest of the noise
        hi_bin = int(0.8 * (f.size - 1))
        sel = slice(lo_bin, hi_bin)
        bins = hi_bin - lo_bin
        if bins <= 0:
            return raised
        level = self.line_level(bins)
        for name, base in self._spectrum.sensors.items():
            sb = block.sensors.get(name)
            psd = None if sb is None else sb.psd()
            if psd is None or base.psd is None or not sb or not sb.psd_edf:
                continue
            nu0 = base.psd_edf
            nu = sb.psd_edf
            white_var = self._white_variance(name)
            f_median = float(special.fdtri(nu, nu0, 0.5))
            for j, axis in enumerate(AXES[:psd.shape[1]]):
                # the ratio to the baseline over the broadband change (its running median
                # over 129 bins, so a white-noise or low-pass change is no line), scaled to the
                # F distribution's median
                raw = psd[sel, j] / base.psd[sel, j]
                broad = _running_median(raw, _MEDIAN_BINS) / f_median
                ratio = raw / broad
                p = special.fdtrc(nu, nu0, ratio)
                self.last_line_p[(name, axis)] = p
                hot = np.flatnonzero(p < level)
                if not hot.size:
                    continue
                key = (name, axis, "line")
                mask = np.zeros(bins, dtype=bool)
                for k in (-2, -1, 0, 1, 2):                  # the Hann main lobe
                    idx = np.clip(hot + k, 0, bins - 1)
                    mask[idx] = True
                # the strongest line: the run of the most significant bin
                top = int(hot[np.argmin(p[hot])])
                i0, i1 = top, top
                while i0 > 0 and mask[i0 - 1]:
                    i0 -= 1
                while i1 < bins - 1 and mask[i1 + 1]:
                    i1 += 1
                run = slice(lo_bin + i0, lo_bin + i1 + 1)
                floor = base.psd[run, j] * broad[i0:i1 + 1]
                excess = psd[run, j] - floor
                power = float(np.sum(excess) * df)
                # its standard error: each bin's PSD has relative variance 2 / nu
                se = float(np.sqrt(np.sum(psd[run, j] ** 2 * 2.0 / nu
                                          + floor ** 2 * 2.0 / nu0)) * df)
                z = float(special.ndtri(0.5 + self.config.confidence / 2.0))
                wv = float(white_var[j])
                freq = float(f[lo_bin + top])
                interval = (max(power - z * se, 0.0) / wv, (power + z * se) / wv)
                old = self.alarms.get(key)
                if old is None:
                    alarm = Alarm(name, axis, "line", power / wv, interval, block.t_start,
                                  block.t_end, float(p[top]), freq)
                    self.alarms[key] = alarm
                    raised.append(alarm)
                else:              # latched: the newest block's estimate of the line
                    old.factor, old.interval, old.freq_hz = power / wv, interval, freq
        return raised

    def _white_variance(self, name: str) -> np.ndarray:
        """White rate variance per sample [rate^2] of the baseline: ``N^2 fs`` with
        ``N^2 = AVAR(tau_w) tau_w``."""
        assert self.baseline is not None
        base = self.baseline.sensors[name]
        return base.avar * (base.m / self.fs) * self.fs

    # ------------------------------------------------------------------ reading
    def summary(self) -> dict[str, Any]:
        """JSON-able state (the report's ``monitor`` block)."""
        c = self.config
        out: dict[str, Any] = {
            "block_s": c.block_s, "scales_blocks": list(c.scales),
            "alarm_rate_per_week": c.alarm_rate_per_week,
            "blocks_tested": self.blocks_tested,
            "static_hours_tested": self.blocks_tested * c.block_s / 3600.0,
            "learning": self.learning,
            "baseline": None if self.baseline is None else self.baseline.to_dict(),
            "alarms": [a.to_dict() for a in self.alarms.values()]}
        if self.baseline is not None:
            out["white_test_level"] = self.white_level()
        return out
