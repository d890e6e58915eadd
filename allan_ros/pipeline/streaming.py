"""Live Allan analysis for a ROS node: stamps, static detection, windows, pooled sums, stops.

:class:`StreamingAnalyzer` puts it together: stamp checks, static detection, windows, two
accumulators (gyro, accel; :class:`pipeline.pooling.AllanAccumulator`, which implements the
pooling rule shared with the offline path), stop events with the mean rate of every stop (a gyro
bias estimate: "use every stop to zero the drift") and counters. Its settings, events and
snapshots are in :mod:`.streaming_types`; the stamp checks and the rate tracking in
:mod:`.rate_tracking`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from allan_ros.allan.result import AllanResult
from allan_ros.base.samples import ImuSamples
from allan_ros.pipeline.checks import implausible_mask
from allan_ros.pipeline.live_spectrum import SpectrumAccumulator
from allan_ros.pipeline.pooling import (
    AllanAccumulator,
    accumulator_bytes,
    m_grid,
    max_m_for_bytes,
)
from allan_ros.pipeline.rate_tracking import RateFit, RateWatch, stamp_jumps, stamp_order
from allan_ros.pipeline.segments import (
    SegmentTracker,
    StaticDetector,
    estimate_fs,
    gap_breaks,
    saturated_mask,
)
from allan_ros.pipeline.streaming_types import (
    SUMS_RESERVE,
    AnalyzerStatus,
    Event,
    RateChangeEvent,
    StopEvent,
    StreamCounters,
    StreamingConfig,
)
from allan_ros.pipeline.window_summary import WindowSummary

__all__ = ["StreamingAnalyzer"]


class StreamingAnalyzer:
    """Live IMU noise analysis: feed batches of samples, read pooled Allan curves.

    Pipeline per batch: drop duplicated / out-of-order stamps; flag NaN/inf and saturated samples
    (they end the window); count gaps; watch the sample rate; run :class:`StaticDetector` and
    :class:`SegmentTracker` (same windows as :func:`pipeline.segments.static_segments` on the
    whole record); commit the samples the window rule guarantees to two
    :class:`AllanAccumulator` (gyro, accel: 3 columns each). Nothing raises on bad samples.

    Parameters
    ----------
    config : StreamingConfig, optional
        Settings (defaults: see :class:`StreamingConfig`).

    Notes
    -----
    Memory is bounded: the accumulators (:func:`accumulator_bytes`), the detector's O(window)
    state and at most ``min_static + trim`` held samples plus one batch. Counters are kept across
    a rate-change reset; the curves restart.
    """

    def __init__(self, config: StreamingConfig | None = None) -> None:
        self.config = config or StreamingConfig()
        #: called with ``(t, gyro, accel, new_piece)`` for every run of samples committed to
        #: the Allan sums (static, gap-free; ``new_piece`` where they do not continue the
        #: previous run): the monitor's input (:class:`allan_ros.monitor.live.LiveMonitor`)
        self.static_listener: Callable[[np.ndarray, np.ndarray, np.ndarray, bool],
                                       None] | None = None
        self.reset()

    # ---------------------------------------------------------------- lifecycle
    def reset(self) -> None:
        """Back to the initial state: no curves, zero counters, ``fs`` as configured."""
        self._counts: dict[str, Any] = {f: 0 for f in StreamCounters.__dataclass_fields__}
        self._counts["static_time_s"] = 0.0
        self._warnings: list[str] = []
        self._last_t = -math.inf
        self._jump: tuple[float, float] | None = None   # (clock before, stamp of) a jump
        self._received = 0
        self.fs: float | None = None
        self.m: np.ndarray | None = None
        self._gyro_acc: AllanAccumulator | None = None
        self._accel_acc: AllanAccumulator | None = None
        self._spectra: dict[str, SpectrumAccumulator] = {}
        self._restart(self.config.fs)

    def _restart(self, fs: float | None) -> None:
        """Drop curves and pipeline state (not counters); start at ``fs`` or estimate it."""
        cfg = self.config
        self._est: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
        self._est_n = 0
        self._prev_t = math.nan
        self._rate_watch = RateWatch(int(cfg.rate_check_samples), cfg.rate_tolerance,
                                     cfg.fs_min_hz, cfg.fs_max_hz)
        self._hold = (np.empty(0), np.empty((0, 3)), np.empty((0, 3)))
        self._hold_start = 0
        self._win: dict[str, Any] | None = None
        self._pieces = 0                 # gap-free windows pooled
        self._used = 0                   # samples in them
        self._longest = 0                # samples of the longest
        self._piece_n = 0                # samples of the open one
        self._accel_sum = np.zeros(3)
        self._commit_t = math.nan        # stamp of the last committed sample
        self._rate_fit = RateFit(cfg.stamp_jump_s)
        self._spectra = {}
        self.fs = None
        self._det: StaticDetector | None = None
        self._tracker: SegmentTracker | None = None
        if fs is not None:
            self._start(float(fs))

    def _start(self, fs: float) -> None:
        cfg = self.config
        self.fs = fs
        m = np.asarray(cfg.m, dtype=np.int64) if cfg.m is not None else m_grid(
            fs, cfg.tau_max_s, int(cfg.points_per_decade))
        # 1 MiB of the budget for the per-tau sums (O(taus x axes), tens of kB)
        avail = int(cfg.max_memory_bytes) - SUMS_RESERVE
        nper = SpectrumAccumulator.segment_within(fs, 3, avail // 8)
        spectra = 2 * SpectrumAccumulator.bytes_for(nper, 3)
        fits = spectra <= avail // 4 and avail - spectra >= 2 * accumulator_bytes(1.0, 1.0, 3)
        spectra = spectra if cfg.spectrum and fits else 0
        m_cap = max_m_for_bytes((avail - spectra) // 2, 3)
        if m[-1] > m_cap:
            m = m[m <= m_cap]
            if cfg.m is None and (m.size == 0 or m[-1] < m_cap):
                m = np.append(m, np.int64(m_cap))
            self._warn(f"at {fs:.6g} Hz, tau_max_s = {cfg.tau_max_s:g} s needs more than "
                       f"max_memory_bytes = {int(cfg.max_memory_bytes)}: the grid ends at "
                       f"tau = {m_cap / fs:.6g} s")
        same = (self._gyro_acc is not None and self.m is not None
                and np.array_equal(m, self.m) and self._gyro_acc.fs == fs)
        self.m = m
        if same:
            assert self._gyro_acc is not None and self._accel_acc is not None
            self._gyro_acc.reset()
            self._accel_acc.reset()
        else:
            self._gyro_acc = None
            self._accel_acc = None   # free the old buffers before allocating new ones
            self._gyro_acc = AllanAccumulator(fs, m, 3)
            self._accel_acc = AllanAccumulator(fs, m, 3)
        self._spectra = ({s: SpectrumAccumulator(fs, 3, nper) for s in ("gyro", "accel")}
                         if spectra else {})
        self._det = StaticDetector(cfg.detector, fs, max_gap_factor=cfg.max_gap_factor)
        self._tracker = SegmentTracker(cfg.detector.min_samples(fs),
                                       cfg.detector.trim_samples(fs))
        self._hold_start = 0

    def _warn(self, msg: str) -> None:
        self._warnings.append(msg)
        del self._warnings[:-16]

    # ---------------------------------------------------------------- feeding
    def add_samples(self, samples: ImuSamples) -> list[Event]:
        """:meth:`add` for an :class:`~allan_ros.base.samples.ImuSamples` block."""
        return self.add(samples.t, samples.gyro, samples.accel)

    def add(self, t: Any, gyro: Any, accel: Any) -> list[Event]:
        """Feed the next samples of the stream.

        Parameters
        ----------
        t : array_like, shape (n,)
            Stamps [s].
        gyro : array_like, shape (n, 3)
            Angular rate [rad/s].
        accel : array_like, shape (n, 3)
            Specific force [m/s^2].

        Returns
        -------
        list of StopEvent or RateChangeEvent
            Windows completed (and rate changes seen) in this batch, in order.

        Raises
        ------
        ValueError
            Only if the arrays have inconsistent shapes (bad samples never raise).
        """
        tt = np.asarray(t, dtype=np.float64).reshape(-1)
        n = tt.shape[0]
        g = np.asarray(gyro, dtype=np.float64)
        a = np.asarray(accel, dtype=np.float64)
        if n == 1:
            g = g.reshape(1, -1) if g.ndim == 1 else g
            a = a.reshape(1, -1) if a.ndim == 1 else a
        if g.shape != (n, 3) or a.shape != (n, 3):
            raise ValueError(f"expected t (n,), gyro (n, 3), accel (n, 3) with n = {n}, got "
                             f"gyro {g.shape}, accel {a.shape}")
        events: list[Event] = []
        if n == 0:
            return events
        jumps = stamp_jumps(tt, self._last_t, self.config.stamp_jump_s)
        if jumps.size:       # each jump alone: the samples after it decide what it was
            cuts = np.unique(np.concatenate(([0, n], jumps, jumps + 1)))
            at = set(jumps.tolist())
            for c0, c1 in zip(cuts[:-1].tolist(), cuts[1:].tolist()):
                if c1 > c0:
                    events += self._add(tt[c0:c1], g[c0:c1], a[c0:c1], jump=c0 in at)
            return events
        return self._add(tt, g, a)

    def _add(self, tt: np.ndarray, g: np.ndarray, a: np.ndarray, *,
             jump: bool = False) -> list[Event]:
        """:meth:`add` of samples with no jump inside, or of the one jumped sample
        (``jump``)."""
        events: list[Event] = []
        n = tt.shape[0]
        c = self._counts
        if self._jump is not None:
            pre, jumped = self._jump
            with np.errstate(invalid="ignore"):
                resumed = (tt > pre) & (tt < jumped)
            if resumed.any():            # the clock went on from before: one bad stamp
                self._last_t = pre
                c["accepted"] -= 1
                c["rejected_stamp_jump"] += 1
                self._warn(f"a stamp {jumped - pre:.6g} s ahead of the clock was rejected "
                           "(the samples after it continue the clock from before it)")
            if resumed.any() or np.any(tt > jumped):
                self._jump = None
        if jump:
            self._jump = (self._last_t, float(tt[0]))
        # stamp order: drop duplicates and out-of-order samples
        fin_t, dup, ooo, self._last_t = stamp_order(tt, self._last_t)
        keep = ~(dup | ooo)
        self._received += n
        c["rejected_duplicate"] += int(dup.sum())
        c["rejected_out_of_order"] += int(ooo.sum())
        if not keep.all():
            tt, g, a = tt[keep], g[keep], a[keep]
            fin_t = fin_t[keep]
        if tt.shape[0] == 0:
            return events
        finite = fin_t & np.isfinite(g).all(axis=1) & np.isfinite(a).all(axis=1)
        finite &= ~implausible_mask(g, a)   # beyond any IMU's range: rejected like NaN
        sat = finite & saturated_mask(g, a, self.config.gyro_limit, self.config.accel_limit)
        bad = ~finite | sat
        c["rejected_nan"] += int((~finite).sum())
        c["saturated"] += int(sat.sum())
        c["accepted"] += int((~bad).sum())
        self._feed(tt, g, a, bad, events)
        return events

    def _feed(self, t: np.ndarray, g: np.ndarray, a: np.ndarray, bad: np.ndarray,
              events: list[Event]) -> None:
        if self.fs is None:
            self._est.append((t, g, a, bad))
            self._est_n += int(np.isfinite(t).sum())
            if self._est_n < int(self.config.fs_estimate_samples):
                return
            parts = self._est
            self._est = []
            self._est_n = 0
            t = np.concatenate([p[0] for p in parts])
            g = np.concatenate([p[1] for p in parts])
            a = np.concatenate([p[2] for p in parts])
            bad = np.concatenate([p[3] for p in parts])
            try:
                fs = estimate_fs(t)
            except ValueError:
                self._warn("could not estimate the sample rate: no increasing stamps")
                return
            cfg = self.config
            if not (cfg.fs_min_hz <= fs <= cfg.fs_max_hz):
                self._counts["rejected_rate"] += int((~bad).sum())
                self._warn(f"the stamps of {t.shape[0]} samples give {fs:.6g} Hz, outside "
                           f"[{cfg.fs_min_hz:g}, {cfg.fs_max_hz:g}] Hz: samples dropped, "
                           "estimating the rate anew")
                return
            self._start(fs)
        self._process(t, g, a, bad, events)

    def _process(self, t: np.ndarray, g: np.ndarray, a: np.ndarray, bad: np.ndarray,
                 events: list[Event]) -> None:
        cfg = self.config
        fs = self.fs
        assert fs is not None and self._det is not None and self._tracker is not None
        n = t.shape[0]
        tprev = np.empty(n)
        tprev[0] = self._prev_t
        tprev[1:] = t[:-1]
        dt = t - tprev
        self._prev_t = float(t[-1])
        with np.errstate(invalid="ignore"):
            fine = np.isfinite(dt) & (dt > 0)
            gap = fine & (dt > cfg.max_gap_factor / fs)
            self._counts["gaps"] += int(gap.sum())
            if gap.any():
                self._counts["samples_lost"] += int(np.maximum(
                    np.rint(dt[gap] * fs) - 1, 0).sum())
        self._rate_fit.add(t, self.rate_hz or fs)
        # sample-rate watch: median of the last rate_check_samples stamp steps
        self._rate_watch.add(dt[fine])
        measured = self._rate_watch.check(fs)
        if measured is not None:
            self._rate_change(float(t[-1]), fs, measured, events)
            self._feed(t, g, a, bad, events)
            return
        flags = self._det.update_arrays(t, g, a, invalid=bad)
        actions = self._tracker.update(flags)
        self._apply(actions, t, g, a, events)

    def _apply(self, actions: list[Any], t: np.ndarray, g: np.ndarray, a: np.ndarray,
               events: list[Event]) -> None:
        assert self._tracker is not None and self.fs is not None
        ht, hg, ha = self._hold
        if ht.shape[0]:
            t = np.concatenate((ht, t))
            g = np.concatenate((hg, g))
            a = np.concatenate((ha, a))
        base = self._hold_start
        for act in actions:
            if act.kind == "extend":
                i0, i1 = act.start - base, act.stop - base
                self._commit(t[i0:i1], g[i0:i1], a[i0:i1])
            else:
                events.append(self._close())
        start = self._tracker.hold_from
        end = self._tracker.position
        if start is None or start >= end:
            self._hold = (np.empty(0), np.empty((0, 3)), np.empty((0, 3)))
            self._hold_start = end
        else:
            i0 = start - base
            self._hold = (t[i0:].copy(), g[i0:].copy(), a[i0:].copy())
            self._hold_start = start

    def _commit(self, t: np.ndarray, g: np.ndarray, a: np.ndarray) -> None:
        """Add samples of the open stop to the sums; a gap inside them (or since the last
        committed sample) closes the Allan window there, not the stop."""
        assert self._gyro_acc is not None and self._accel_acc is not None
        assert self.fs is not None
        if self._win is None:
            self._win = {"t0": float(t[0]), "sg": np.zeros(3), "sa": np.zeros(3), "n": 0}
            self._counts["windows"] += 1
            self._commit_t = math.nan
            self._new_piece()
        cuts = np.flatnonzero(gap_breaks(t, self.fs, self.config.max_gap_factor,
                                         self._commit_t)).tolist()
        start = 0
        for c in [*cuts, t.shape[0]]:
            if c > start:
                if self.static_listener is not None:
                    self.static_listener(t[start:c], g[start:c], a[start:c],
                                         self._piece_n == 0)
                self._add_piece(g[start:c], a[start:c])
            if c < t.shape[0] and self._piece_n:
                self._end_piece()
                self._new_piece()
            start = c
        self._commit_t = float(t[-1])
        w = self._win
        w["t1"] = float(t[-1])
        w["sg"] = w["sg"] + g.sum(axis=0)
        w["sa"] = w["sa"] + a.sum(axis=0)
        w["n"] += t.shape[0]
        self._counts["static_time_s"] += t.shape[0] / self.fs

    def _new_piece(self) -> None:
        self._pieces += 1
        self._piece_n = 0

    def _add_piece(self, g: np.ndarray, a: np.ndarray) -> None:
        assert self._gyro_acc is not None and self._accel_acc is not None
        self._gyro_acc.add(g)
        self._accel_acc.add(a)
        if self._spectra:
            self._spectra["gyro"].add(g, self._piece_n == 0)
            self._spectra["accel"].add(a, self._piece_n == 0)
        self._piece_n += g.shape[0]
        self._used += g.shape[0]
        self._longest = max(self._longest, self._piece_n)
        self._accel_sum = self._accel_sum + a.sum(axis=0)

    def _end_piece(self) -> None:
        assert self._gyro_acc is not None and self._accel_acc is not None
        self._gyro_acc.end_window()
        self._accel_acc.end_window()

    def _close(self) -> StopEvent:
        assert self._gyro_acc is not None and self._accel_acc is not None
        assert self._win is not None
        self._end_piece()
        w = self._win
        self._win = None
        return StopEvent(t_start=w["t0"], t_end=w["t1"], gyro_mean=w["sg"] / w["n"],
                         accel_mean=w["sa"] / w["n"], n=int(w["n"]))

    def current_stop(self) -> StopEvent | None:
        """The stop in progress so far (samples committed to the open window: it has already
        lasted ``min_static_s``), or None while moving: on a rig that never moves the bias
        estimate need not wait for a stop to end."""
        w = self._win
        if w is None or not w["n"]:
            return None
        return StopEvent(t_start=w["t0"], t_end=w["t1"], gyro_mean=w["sg"] / w["n"],
                         accel_mean=w["sa"] / w["n"], n=int(w["n"]))

    def _rate_change(self, t: float, old_fs: float, measured: float,
                     events: list[Event]) -> None:
        self._counts["rate_changes"] += 1
        self._warn(f"sample rate changed from {old_fs:.6g} Hz to about {measured:.6g} Hz at "
                   f"t = {t:.6f} s: curves reset, re-estimating the rate")
        if self._win is not None:
            events.append(self._close())
        events.append(RateChangeEvent(t=t, old_fs=old_fs, measured_fs=measured))
        self._restart(None)

    def flush(self) -> list[StopEvent]:
        """End of stream (or a pause): close the open window under the window rule.

        The detector restarts, as after a gap. Returns the completed stop, if any.
        """
        out: list[StopEvent] = []
        if self._tracker is None or self._det is None:
            return out
        actions = self._tracker.finish()
        evs: list[Event] = []
        self._apply(actions, np.empty(0), np.empty((0, 3)), np.empty((0, 3)), evs)
        out = [e for e in evs if isinstance(e, StopEvent)]
        self._det.reset()
        self._tracker.reset(self._tracker.position)
        self._hold = (np.empty(0), np.empty((0, 3)), np.empty((0, 3)))
        self._hold_start = self._tracker.position
        self._prev_t = math.nan
        return out

    # ---------------------------------------------------------------- results
    @property
    def counters(self) -> StreamCounters:
        """Snapshot of the counters."""
        return StreamCounters(**self._counts)

    @property
    def gyro_accumulator(self) -> AllanAccumulator | None:
        """The gyro accumulator (None until ``fs`` is known)."""
        return self._gyro_acc if self.fs is not None else None

    @property
    def accel_accumulator(self) -> AllanAccumulator | None:
        """The accel accumulator (None until ``fs`` is known)."""
        return self._accel_acc if self.fs is not None else None

    @property
    def rate_hz(self) -> float | None:
        """The sample rate [Hz] the results are labelled with: the configured ``fs``, else the
        least-squares fit of stamp against sample index over every accepted stamp since the
        (re)start (the offline rule, :func:`allan_ros.pipeline.segments.estimate_fs`, on the whole
        record rather than its first ``fs_estimate_samples``); None before ``fs`` is known."""
        if self.fs is None:
            return None
        if self.config.fs is not None:
            return float(self.config.fs)
        fitted = self._rate_fit.rate
        return fitted if fitted is not None else self.fs

    def window_summary(self) -> WindowSummary:
        """The windows pooled into the current curves, in the offline tool's terms."""
        rate = self.rate_hz or 1.0
        used = self._used
        return WindowSummary(
            count=self._pieces, samples_used=used, static_time_s=used / rate,
            longest_s=self._longest / rate, samples_total=self._received,
            rejected_implausible=int(self._counts["rejected_nan"]),
            accel_mean=tuple((self._accel_sum / used).tolist()) if used else None)

    def spectra(self) -> dict[str, tuple[np.ndarray, np.ndarray, int, list[float | None]]]:
        """Per sensor the Welch PSD of the static pieces so far and the values' grid steps
        (``(f [Hz], S (bins, 3), segments, steps)``, :class:`SpectrumAccumulator`); a sensor
        without a full segment yet is left out. A copy: the live fit's worker turns it into
        evidence."""
        out = {}
        for sensor, acc in self._spectra.items():
            got = acc.psd()
            if got is not None:
                out[sensor] = (*got, list(acc.steps or [None] * acc.columns))
        return out

    def _result(self, acc: AllanAccumulator | None, confidence: float,
                alpha: Any) -> AllanResult | None:
        if acc is None or self.fs is None or not np.any(acc.sums()[1] > 0):
            return None
        return acc.result(confidence, alpha=alpha, rate_hz=self.rate_hz)

    def gyro_result(self, confidence: float = 0.683, *, alpha: Any = None) -> AllanResult | None:
        """Pooled OADEV of the gyro [rad/s], shape (k, 3), or None before the first term."""
        return self._result(self.gyro_accumulator, confidence, alpha)

    def accel_result(self, confidence: float = 0.683, *,
                     alpha: Any = None) -> AllanResult | None:
        """Pooled OADEV of the accelerometer [m/s^2], shape (k, 3), or None before the first
        term."""
        return self._result(self.accel_accumulator, confidence, alpha)

    def status(self) -> AnalyzerStatus:
        """Counters, state and warnings for diagnostics."""
        if self.fs is None or self._tracker is None:
            state = "estimating_fs"
        elif self._tracker.window_open:
            state = "static"
        elif self._tracker.run_start is not None:
            state = "settling"
        else:
            state = "moving"
        mem = sum(acc.nbytes for acc in (self._gyro_acc, self._accel_acc) if acc is not None)
        return AnalyzerStatus(fs=self.rate_hz, state=state, counters=self.counters,
                              warnings=tuple(self._warnings),
                              held_samples=int(self._hold[0].shape[0]) + self._est_n,
                              memory_bytes=int(mem))
