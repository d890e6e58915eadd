"""Static detection and gap/bad-sample segmentation of an IMU stream.

The Allan analysis of a live or recorded IMU stream must use only the stretches where the rig is
still and the samples are uniformly spaced: motion adds a deterministic signal the noise model
does not have, and a gap breaks the uniform sampling the Allan estimator assumes. This module
turns a stream into *static, gap-free windows* ``[start, stop)`` of sample indices. The same
classes run batch by batch (the analyzer node, :mod:`pipeline.streaming`) and on a whole record
(:func:`static_segments`, the offline tool) and give the same windows.

The detector itself (:class:`StaticDetector`, block-averaged and self-calibrating) lives in
:mod:`allan_ros.pipeline.detector`; it is re-exported here.

Segmentation rule (the same in the streaming and the batch form)
-----------------------------------------------------------------
A *run* is a maximal stretch of consecutive samples flagged static (so gap-free and free of bad
samples). A run ``[s, e)`` yields the window ``[s, e - trim)`` when ``e - trim - s >= min_n``
(otherwise nothing), with ``trim = round(trim_s * fs)`` (default: the detector window, because the
causal detector sees the onset of motion up to a window late) and ``min_n = ceil(min_static_s *
fs)``. In the streaming form samples are *committed* as soon as this rule guarantees them: once
the run, less its trailing ``trim`` samples, reaches ``min_n``, and from then on up to ``trim``
samples behind the newest one. Until then they are held (at most ``min_n + trim`` samples). The
committed set at any time is therefore exactly the prefix of what the batch form gives on the data
seen so far.

Gaps: the batch form splits the windows where samples are missing on the stamps' fitted grid
(:func:`allan_ros.base.stamp_grid.grid_breaks`), the streaming form where a step exceeds
``max_gap_factor / fs``. They agree wherever the stamp jitter stays under a quarter of a period;
beyond it (stamps taken on arrival) only the batch form keeps the jittered stretches whole.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from allan_ros.base.samples import ImuSamples
from allan_ros.base.stamp_grid import fit_stamp_grid, grid_breaks
from allan_ros.base.validate import check_fs as _check_fs
from allan_ros.pipeline.detector import DetectorConfig, StaticDetector

__all__ = [
    "DetectorConfig",
    "SegmentTracker",
    "StaticDetector",
    "estimate_fs",
    "gap_breaks",
    "gap_free_runs",
    "saturated_mask",
    "split_at_gaps",
    "stamp_resolution",
    "static_segments",
]


def estimate_fs(t: np.ndarray) -> float:
    """Nominal sample rate [Hz] from the stamps ``t`` [s]: a least-squares fit of stamp against
    sample index (:func:`allan_ros.base.stamp_grid.fit_stamp_grid`, the project's one rate rule).

    The sample index comes from the stamps' positions on the fitted grid, with a dropped
    sample counted only where the residual steps by more than the stamp jitter allows, so the
    rate is unbiased under jitter (uniform up to +-50 %, Gaussian up to 30 % of a period,
    sorted or not: within 0.1 % of samples/span) and under rounding: stamps of a 9.862 Hz
    sensor rounded to 10 ms have a median step of exactly 0.1 s (10 Hz, 1.4 % off), the fit
    gives 9.862 Hz. Duplicated and non-finite stamps are ignored, out-of-order ones sorted.

    Raises
    ------
    ValueError
        Fewer than two distinct finite stamps.
    """
    return fit_stamp_grid(t).rate_hz


def stamp_resolution(t: np.ndarray) -> float | None:
    """The coarsest power-of-ten step [s] (1 s down to 1 us) that every stamp is a whole
    multiple of (to 1e-6 of it), or None when the stamps are finer than 1 us (not rounded)."""
    tt = np.asarray(t, dtype=np.float64).reshape(-1)
    tt = tt[np.isfinite(tt)]
    if tt.size < 2:
        return None
    # float64 stamps of epoch seconds carry ~2e-7 s of representation error already
    tol = 8.0 * np.finfo(np.float64).eps * float(np.abs(tt).max())
    tt = tt - np.floor(tt[0])               # small numbers: the test is about the fraction
    for e in range(0, 7):
        r = 10.0 ** -e
        if r <= 10 * tol:
            break
        if np.all(np.abs(tt - r * np.rint(tt / r)) <= tol + 1e-6 * r):
            return r
    return None


@dataclass(frozen=True)
class SegmentAction:
    """One instruction of :class:`SegmentTracker`.

    ``kind='extend'``: samples ``[start, stop)`` (absolute indices) join the open window, opening
    it if none is open. ``kind='close'``: the open window ``[start, stop)`` is complete.
    """

    kind: str
    start: int
    stop: int


class SegmentTracker:
    """Applies the window rule (minimum duration, end trim) to per-sample static flags.

    Parameters
    ----------
    min_samples : int
        Minimum window length in samples (>= 1), after trimming.
    trim_samples : int
        Samples dropped at the end of every run (>= 0).

    Notes
    -----
    Streaming: :meth:`update` takes the flags of the next batch (and optional breaks) and returns
    the :class:`SegmentAction` list; samples are committed only when the rule guarantees them (see
    the module docstring). State is O(1); the caller holds at most ``min_samples +
    trim_samples`` uncommitted samples plus one batch.
    """

    def __init__(self, min_samples: int, trim_samples: int) -> None:
        if int(min_samples) < 1:
            raise ValueError(f"min_samples must be >= 1, got {min_samples!r}")
        if int(trim_samples) < 0:
            raise ValueError(f"trim_samples must be >= 0, got {trim_samples!r}")
        self.min_samples = int(min_samples)
        self.trim_samples = int(trim_samples)
        self.reset()

    def reset(self, position: int = 0) -> None:
        """Forget any run; the next sample has absolute index ``position``."""
        self.position = int(position)
        self.run_start: int | None = None
        self.window_open = False
        self.window_start = 0
        self.committed = 0

    @property
    def hold_from(self) -> int | None:
        """First absolute index not yet committed that may still be (None: nothing pending)."""
        if self.run_start is None:
            return None
        return self.committed if self.window_open else self.run_start

    def update(self, flags: np.ndarray, breaks: np.ndarray | None = None) -> list[SegmentAction]:
        """Process the flags of the next batch.

        Parameters
        ----------
        flags : ndarray of bool, shape (n,)
            Static flag per sample.
        breaks : ndarray of bool, shape (n,), optional
            True where a run may not continue from the previous sample into this one (a gap).

        Returns
        -------
        list of SegmentAction
        """
        f = np.asarray(flags, dtype=bool).reshape(-1)
        n = f.shape[0]
        actions: list[SegmentAction] = []
        if n == 0:
            return actions
        prev = np.empty(n, dtype=bool)
        prev[0] = self.run_start is not None
        prev[1:] = f[:-1]
        if breaks is None:
            brk = np.zeros(n, dtype=bool)
        else:
            brk = np.asarray(breaks, dtype=bool).reshape(-1)
            if brk.shape[0] != n:
                raise ValueError(f"breaks must have shape ({n},), got {brk.shape}")
        starts = f & (~prev | brk)
        ends = prev & (~f | brk)
        base = self.position
        for i in np.flatnonzero(starts | ends):
            if ends[i]:
                self._end_run(base + int(i), actions)
            if starts[i]:
                self.run_start = base + int(i)
        self.position = base + n
        if self.run_start is not None:
            self._progress(self.position, actions)
        return actions

    def finish(self) -> list[SegmentAction]:
        """End of the data: close the run in progress under the same rule."""
        actions: list[SegmentAction] = []
        if self.run_start is not None:
            self._end_run(self.position, actions)
        return actions

    def _end_run(self, end: int, actions: list[SegmentAction]) -> None:
        """The run ends at ``end``: commit what the window rule allows, then close it."""
        self._progress(end, actions)
        if self.window_open:
            actions.append(SegmentAction("close", self.window_start, self.committed))
        self.run_start = None
        self.window_open = False

    def _progress(self, end: int, actions: list[SegmentAction]) -> None:
        assert self.run_start is not None
        stop = end - self.trim_samples
        if self.window_open:
            if stop > self.committed:
                actions.append(SegmentAction("extend", self.committed, stop))
                self.committed = stop
        elif stop - self.run_start >= self.min_samples:
            actions.append(SegmentAction("extend", self.run_start, stop))
            self.window_open = True
            self.window_start = self.run_start
            self.committed = stop


def saturated_mask(gyro: np.ndarray, accel: np.ndarray, gyro_limit: float | None,
                   accel_limit: float | None) -> np.ndarray:
    """True where any gyro component has ``|w| >= gyro_limit`` [rad/s] or any accel component
    ``|a| >= accel_limit`` [m/s^2] (a limit of None disables that check)."""
    n = gyro.shape[0]
    out = np.zeros(n, dtype=bool)
    with np.errstate(invalid="ignore"):
        if gyro_limit is not None:
            out |= (np.abs(gyro) >= gyro_limit).any(axis=1)
        if accel_limit is not None:
            out |= (np.abs(accel) >= accel_limit).any(axis=1)
    return out


def static_segments(samples: ImuSamples, cfg: DetectorConfig, *, max_gap_factor: float = 1.5,
                    fs: float | None = None, detect_static: bool = True,
                    gyro_limit: float | None = None,
                    accel_limit: float | None = None,
                    split_gaps: bool = True) -> list[tuple[int, int]]:
    """Static, gap-free windows of a whole record (batch form).

    Parameters
    ----------
    samples : ImuSamples
        The record, in stamp order.
    cfg : DetectorConfig
        Detector and window-rule settings.
    max_gap_factor : float
        A step of more than ``max_gap_factor`` periods on the stamps' fitted grid
        (:func:`allan_ros.base.stamp_grid.grid_breaks`: 1.5 = any missing sample; stamp jitter
        does not split), or a non-increasing stamp, splits.
    fs : float, optional
        Nominal sample rate [Hz]; None estimates it from the median stamp step.
    detect_static : bool
        If False, no detector: every gap-free stretch of good samples is one window (no trim,
        no minimum duration).
    gyro_limit, accel_limit : float, optional
        Saturation limits [rad/s], [m/s^2]: a sample with any ``|component| >= limit`` is bad
        and splits (None: no check). Non-finite samples are always bad.
    split_gaps : bool
        True (default): the windows the Allan sums pool, cut at every gap. False: the *stops*
        (the detector bridges gaps up to ``cfg.bridge_s``), as the live analyzer's
        :class:`~allan_ros.pipeline.streaming_types.StopEvent` reports them.

    Returns
    -------
    list of (int, int)
        ``[start, stop)`` index ranges into ``samples``, in order, non-overlapping. Feeding the
        same samples to :class:`StaticDetector` and :class:`SegmentTracker` batch by batch gives
        the same windows.
    """
    fs = estimate_fs(samples.t) if fs is None else _check_fs(fs)
    n = len(samples)
    if n == 0:
        return []
    bad = saturated_mask(samples.gyro, samples.accel, gyro_limit, accel_limit)
    if detect_static:
        det = StaticDetector(cfg, fs, max_gap_factor=max_gap_factor)
        flags = det.update(samples, invalid=bad)
        tracker = SegmentTracker(cfg.min_samples(fs), cfg.trim_samples(fs))
        actions = tracker.update(flags) + tracker.finish()
        stops = [(a.start, a.stop) for a in actions if a.kind == "close"]
        if not split_gaps:
            return stops
        return split_at_gaps(samples.t, stops, fs, max_gap_factor=max_gap_factor,
                             breaks=grid_breaks(samples.t, max_gap_factor))
    else:
        if not (math.isfinite(max_gap_factor) and max_gap_factor > 1.0):
            raise ValueError(f"max_gap_factor must be > 1, got {max_gap_factor!r}")
        good = (np.isfinite(samples.gyro).all(axis=1) & np.isfinite(samples.accel).all(axis=1)
                & ~bad)
        return gap_free_runs(samples.t, good, fs, max_gap_factor=max_gap_factor)


def gap_breaks(t: np.ndarray, fs: float, max_gap_factor: float, prev_t: float = math.nan
               ) -> np.ndarray:
    """True where the step from the previous stamp (``prev_t`` before ``t[0]``) is a gap:
    longer than ``max_gap_factor / fs`` [s]. A NaN step (no previous stamp) is not a gap."""
    prev = np.empty(t.shape[0])
    if prev.shape[0]:
        prev[0] = prev_t
        prev[1:] = t[:-1]
    with np.errstate(invalid="ignore"):
        return (t - prev) > max_gap_factor / fs


def split_at_gaps(t: np.ndarray, segments: list[tuple[int, int]], fs: float, *,
                  max_gap_factor: float = 1.5,
                  breaks: np.ndarray | None = None) -> list[tuple[int, int]]:
    """``segments`` cut at every gap inside them (:func:`gap_breaks`, or ``breaks`` (n,) bool
    over all of ``t`` when given: the batch form passes
    :func:`allan_ros.base.stamp_grid.grid_breaks`, which stamp jitter does not trip): the static
    detector bridges short gaps (:attr:`DetectorConfig.bridge_gap_s`), the Allan sums never
    span one."""
    out: list[tuple[int, int]] = []
    for a, b in segments:
        if breaks is None:
            inner = gap_breaks(t[a:b], fs, max_gap_factor)
        else:
            inner = np.asarray(breaks[a:b], dtype=bool).copy()
            if inner.size:
                inner[0] = False
        cuts = a + np.flatnonzero(inner)
        cuts = cuts[cuts > a]
        edges = [a, *cuts.tolist(), b]
        out.extend((int(x), int(y)) for x, y in zip(edges[:-1], edges[1:]))
    return out


def gap_free_runs(t: np.ndarray, good: np.ndarray, fs: float, *,
                  max_gap_factor: float = 1.5) -> list[tuple[int, int]]:
    """``[start, stop)`` runs of good samples with no gap: a stamp step that is not positive
    or of more than ``max_gap_factor`` periods on the stamps' fitted grid splits (``fs`` is
    kept for the signature; the grid has its own period), as does a bad sample (or a non-finite
    stamp). The windows of ``static_segments(..., detect_static=False)`` and of generic
    columns (:func:`allan_ros.pipeline.analysis.analyze_columns`)."""
    if not (math.isfinite(max_gap_factor) and max_gap_factor > 1.0):
        raise ValueError(f"max_gap_factor must be > 1, got {max_gap_factor!r}")
    t = np.asarray(t, dtype=np.float64)
    good = np.asarray(good, dtype=bool) & np.isfinite(t)
    if t.size == 0:
        return []
    brk = grid_breaks(t, max_gap_factor)
    tracker = SegmentTracker(1, 0)
    actions = tracker.update(good, brk) + tracker.finish()
    return [(a.start, a.stop) for a in actions if a.kind == "close"]
