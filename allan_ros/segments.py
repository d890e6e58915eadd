"""Static detection and gap/bad-sample segmentation of an IMU stream.

The Allan analysis of a live or recorded IMU stream must use only the stretches where the rig is
still and the samples are uniformly spaced: motion adds a deterministic signal the noise model
does not have, and a gap breaks the uniform sampling the Allan estimator assumes. This module
turns a stream into *static, gap-free windows* ``[start, stop)`` of sample indices. The same
classes run batch by batch (the analyzer node, :mod:`allan_ros.streaming`) and on a whole record
(:func:`static_segments`, the offline tool) and give the same windows.

Detector
--------
A windowed energy / GLRT detector in the style of Skog et al. (2010), "Zero-velocity detection -
an algorithm evaluation", IEEE Trans. Biomed. Eng. 57(11). For a causal window of the last ``W``
samples ending at sample ``k``

.. math::

    T_k = \\frac{1}{W} \\sum_{j=k-W+1}^{k} \\left( \\frac{\\|a_j - \\hat a\\|^2}{\\sigma_a^2}
          + \\frac{\\|\\omega_j - \\hat\\omega\\|^2}{\\sigma_\\omega^2} \\right)

with, depending on the configuration,

* ``gyro_mode='deviation'`` (default): :math:`\\hat\\omega` = the window mean of the gyro. A MEMS
  gyro at rest reads its bias (LSM9DS1 datasheet: +-30 dps typical zero-rate level at the 2000 dps
  range), which Skog's
  original statistic (:math:`\\hat\\omega = 0`, ``gyro_mode='raw'``) would take for rotation.
  The deviation form is insensitive to the bias; the price is less sensitivity to motion slower
  than the window (slow rotation shows up in the accelerometer as a tilt, which is kept).
* ``accel_mode='deviation'`` (default): :math:`\\hat a` = the window mean of the accelerometer.
  ``accel_mode='gravity'`` is Skog's form :math:`\\hat a = g\\,\\bar a/\\|\\bar a\\|`, which adds
  :math:`W(\\|\\bar a\\| - g)^2/\\sigma_a^2` (sustained linear acceleration) but also flags an
  uncalibrated accelerometer whose magnitude at rest differs from ``gravity`` (LSM9DS1: +-90 mg
  typical zero-g offset, 0.9 m/s^2), so it is opt-in.

``sigma_a``/``sigma_w`` are the per-sample noise standard deviations (noise density times
sqrt(fs)); with them right, a still rig gives :math:`T \\approx 6 (W-1)/W` (a chi-square mean with
six degrees of freedom per sample), whence the default ``threshold=12``. Sensitivity with the
defaults (1 s window, sigmas 0.01 rad/s and 0.05 m/s^2): walking (1-2 Hz, T ~ 1e3-1e4) and a tilt
sway of 2 deg at 0.5 Hz or 5 deg at 0.2 Hz (T > 15) are rejected; a 0.5 deg sway at 0.5 Hz is
not (T ~ 4): lower the sigmas to the sensor's real noise for a stricter detector.

Hysteresis: the state goes *moving -> static* when ``T < threshold / hysteresis`` and *static ->
moving* when ``T > threshold``. The first ``W - 1`` samples after a (re)start have no full window
and are moving. The detector restarts after a gap (a stamp step larger than ``max_gap_factor``
nominal periods, or a non-increasing stamp) and after an invalid sample (NaN/inf or flagged
saturated); invalid samples are never static.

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
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from allan_ros.samples import ImuSamples

__all__ = [
    "DetectorConfig",
    "SegmentTracker",
    "StaticDetector",
    "estimate_fs",
    "static_segments",
]

_GYRO_MODES = ("deviation", "raw")
_ACCEL_MODES = ("deviation", "gravity")


@dataclass(frozen=True)
class DetectorConfig:
    """Settings of the static detector and of the window rule.

    Attributes
    ----------
    window_s : float
        Length of the detector window [s] (at least 2 samples). Default 1.0 s.
    gyro_sigma : float
        Per-sample gyro noise standard deviation [rad/s] (rate noise density x sqrt(fs)).
        Default 0.01 rad/s, generous for a MEMS gyro at ~1 kHz.
    accel_sigma : float
        Per-sample accelerometer noise standard deviation [m/s^2]. Default 0.05 m/s^2.
    threshold : float
        Detector threshold on ``T`` (dimensionless); static -> moving above it. Default 12.
    hysteresis : float
        >= 1; moving -> static below ``threshold / hysteresis``. Default 1.25.
    min_static_s : float
        Minimum duration [s] of a window (after trimming) to be used. Default 5 s.
    gravity : float
        Magnitude of gravity [m/s^2] for ``accel_mode='gravity'``. Default 9.80665.
    gyro_mode : str
        ``'deviation'`` (default: deviation from the window mean, bias-insensitive) or
        ``'raw'`` (Skog's ``||w||^2``; needs a bias-free gyro).
    accel_mode : str
        ``'deviation'`` (default) or ``'gravity'`` (Skog's ``||a - g a_mean/|a_mean| ||^2``).
    trim_s : float or None
        Samples [s] dropped at the end of every run; None (default) = ``window_s``.
    """

    window_s: float = 1.0
    gyro_sigma: float = 0.01
    accel_sigma: float = 0.05
    threshold: float = 12.0
    hysteresis: float = 1.25
    min_static_s: float = 5.0
    gravity: float = 9.80665
    gyro_mode: str = "deviation"
    accel_mode: str = "deviation"
    trim_s: float | None = None

    def __post_init__(self) -> None:
        for name in ("window_s", "gyro_sigma", "accel_sigma", "threshold", "gravity"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"DetectorConfig.{name} must be finite and > 0, got {value!r}")
        if not (math.isfinite(self.hysteresis) and self.hysteresis >= 1.0):
            raise ValueError(f"DetectorConfig.hysteresis must be >= 1, got {self.hysteresis!r}")
        if not (math.isfinite(self.min_static_s) and self.min_static_s >= 0):
            raise ValueError(
                f"DetectorConfig.min_static_s must be >= 0, got {self.min_static_s!r}")
        if self.trim_s is not None and not (math.isfinite(self.trim_s) and self.trim_s >= 0):
            raise ValueError(f"DetectorConfig.trim_s must be None or >= 0, got {self.trim_s!r}")
        if self.gyro_mode not in _GYRO_MODES:
            raise ValueError(f"DetectorConfig.gyro_mode must be one of {_GYRO_MODES}, "
                             f"got {self.gyro_mode!r}")
        if self.accel_mode not in _ACCEL_MODES:
            raise ValueError(f"DetectorConfig.accel_mode must be one of {_ACCEL_MODES}, "
                             f"got {self.accel_mode!r}")

    def window_samples(self, fs: float) -> int:
        """Detector window length ``W`` in samples at ``fs`` [Hz] (at least 2)."""
        return max(2, int(round(self.window_s * fs)))

    def trim_samples(self, fs: float) -> int:
        """Samples dropped at the end of each run at ``fs`` [Hz]."""
        if self.trim_s is None:
            return self.window_samples(fs)
        return int(round(self.trim_s * fs))

    def min_samples(self, fs: float) -> int:
        """Minimum window length in samples at ``fs`` [Hz] (at least 1)."""
        return max(1, int(math.ceil(self.min_static_s * fs - 1e-9)))


def estimate_fs(t: np.ndarray) -> float:
    """Nominal sample rate [Hz] from the median positive, finite stamp step of ``t`` [s]."""
    dt = np.diff(np.asarray(t, dtype=np.float64).reshape(-1))
    dt = dt[np.isfinite(dt) & (dt > 0)]
    if dt.size == 0:
        raise ValueError("cannot estimate the sample rate: fewer than two increasing stamps")
    return float(1.0 / np.median(dt))


def _check_fs(fs: float) -> float:
    fs = float(fs)
    if not (math.isfinite(fs) and fs > 0):
        raise ValueError(f"fs must be finite and > 0 Hz, got {fs!r}")
    return fs


def _as_rows(values: np.ndarray, name: str, n: int) -> np.ndarray:
    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim == 1 and n == 1 and arr.shape[0] == 3:
        arr = arr.reshape(1, 3)
    if arr.shape != (n, 3):
        raise ValueError(f"{name} must have shape ({n}, 3), got {arr.shape}")
    return arr


class StaticDetector:
    """Causal windowed static detector with hysteresis, restartable at gaps (streaming form).

    Feeding a record in any number of batches gives bit-for-bit the flags of feeding it at once:
    the window sums are differences of running prefix sums carried across batches (sequential
    ``cumsum``), taken about a reference sample fixed at each (re)start.

    Parameters
    ----------
    cfg : DetectorConfig
        Detector settings.
    fs : float
        Nominal sample rate [Hz].
    max_gap_factor : float
        A stamp step larger than ``max_gap_factor / fs`` [s] (or a non-increasing one) restarts
        the detector.

    Notes
    -----
    The minimum static duration and the end trim are *not* applied here (they need to see the
    future); :class:`SegmentTracker` applies them. State: the last ``W`` prefix sums (8 floats
    each), so memory is O(W).
    """

    def __init__(self, cfg: DetectorConfig, fs: float, *, max_gap_factor: float = 1.5) -> None:
        self.cfg = cfg
        self.fs = _check_fs(fs)
        if not (math.isfinite(max_gap_factor) and max_gap_factor > 1.0):
            raise ValueError(f"max_gap_factor must be > 1, got {max_gap_factor!r}")
        self.max_gap_factor = float(max_gap_factor)
        self.window = cfg.window_samples(self.fs)
        self._max_dt = self.max_gap_factor / self.fs
        self._enter = cfg.threshold / cfg.hysteresis
        self._last_t = math.nan
        self._last_invalid = True
        self.last_statistic = np.empty(0)
        self._restart()

    def _restart(self) -> None:
        self._n = 0
        self._static = False
        self._hist: np.ndarray | None = None
        self._ref_g = np.zeros(3)
        self._ref_a = np.zeros(3)

    def reset(self) -> None:
        """Forget everything: the next sample starts a new stream."""
        self._last_t = math.nan
        self._last_invalid = True
        self._restart()

    def update(self, samples: ImuSamples, *, invalid: np.ndarray | None = None) -> np.ndarray:
        """Static flag of every sample of the next batch.

        Parameters
        ----------
        samples : ImuSamples
            The next samples of the stream, in order.
        invalid : ndarray of bool, shape (n,), optional
            Samples to treat as bad (e.g. saturated); non-finite samples are always bad.

        Returns
        -------
        ndarray of bool, shape (n,)
            True where the sample is static (hysteresis applied; no minimum duration).
            ``self.last_statistic`` holds ``T`` for the batch (inf where undefined).
        """
        return self.update_arrays(samples.t, samples.gyro, samples.accel, invalid=invalid)

    def update_arrays(self, t: np.ndarray, gyro: np.ndarray, accel: np.ndarray, *,
                      invalid: np.ndarray | None = None) -> np.ndarray:
        """As :meth:`update`, from arrays ``t`` (n,) [s], ``gyro`` (n, 3), ``accel`` (n, 3)."""
        t = np.asarray(t, dtype=np.float64).reshape(-1)
        n = t.shape[0]
        gyro = _as_rows(gyro, "gyro", n)
        accel = _as_rows(accel, "accel", n)
        flags = np.zeros(n, dtype=bool)
        stat = np.full(n, np.inf)
        self.last_statistic = stat
        if n == 0:
            return flags
        valid = np.isfinite(t) & np.isfinite(gyro).all(axis=1) & np.isfinite(accel).all(axis=1)
        if invalid is not None:
            bad = np.asarray(invalid, dtype=bool).reshape(-1)
            if bad.shape[0] != n:
                raise ValueError(f"invalid must have shape ({n},), got {bad.shape}")
            valid &= ~bad
        tprev = np.empty(n)
        tprev[0] = self._last_t
        tprev[1:] = t[:-1]
        dt = t - tprev
        with np.errstate(invalid="ignore"):
            restart = ~(dt > 0) | (dt > self._max_dt)
        prev_bad = np.empty(n, dtype=bool)
        prev_bad[0] = self._last_invalid
        prev_bad[1:] = ~valid[:-1]
        restart |= prev_bad
        self._last_t = float(t[-1])
        self._last_invalid = bool(~valid[-1])

        bad_idx = np.flatnonzero(~valid)
        cuts = np.unique(np.concatenate((
            [0, n], np.flatnonzero(restart), bad_idx, bad_idx + 1)))
        for c0, c1 in zip(cuts[:-1], cuts[1:]):
            if not valid[c0]:  # a single bad sample: never static, restart after it
                self._restart()
                continue
            if restart[c0]:
                self._restart()
            flags[c0:c1], stat[c0:c1] = self._piece(gyro[c0:c1], accel[c0:c1])
        return flags

    def _piece(self, g: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Flags and statistic of a restart-free run of valid samples."""
        cfg = self.cfg
        b = g.shape[0]
        w = self.window
        if self._n == 0:
            self._ref_g = g[0].copy()
            self._ref_a = a[0].copy()
            self._hist = np.zeros((1, 8))
        assert self._hist is not None
        dg = g - self._ref_g
        da = a - self._ref_a
        q = np.empty((b + 1, 8))
        q[0] = self._hist[-1]
        q[1:, 0:3] = dg
        q[1:, 3] = dg[:, 0] * dg[:, 0] + dg[:, 1] * dg[:, 1] + dg[:, 2] * dg[:, 2]
        q[1:, 4:7] = da
        q[1:, 7] = da[:, 0] * da[:, 0] + da[:, 1] * da[:, 1] + da[:, 2] * da[:, 2]
        pnew = np.cumsum(q, axis=0)  # sequential: bit-identical however the stream is cut
        h = self._hist.shape[0]
        pall = np.concatenate((self._hist, pnew[1:]))
        i = np.arange(b)
        hi_idx = h + i
        lo_idx = hi_idx - w
        ok = (self._n + i + 1) >= w
        s = pall[hi_idx] - pall[np.maximum(lo_idx, 0)]
        sg = s[:, 0:3]
        sa = s[:, 4:7]
        sg2 = sg[:, 0] * sg[:, 0] + sg[:, 1] * sg[:, 1] + sg[:, 2] * sg[:, 2]
        sa2 = sa[:, 0] * sa[:, 0] + sa[:, 1] * sa[:, 1] + sa[:, 2] * sa[:, 2]
        if cfg.gyro_mode == "deviation":
            gterm = s[:, 3] - sg2 / w
        else:
            rg = self._ref_g
            gterm = s[:, 3] + 2.0 * (sg[:, 0] * rg[0] + sg[:, 1] * rg[1] + sg[:, 2] * rg[2]) \
                + w * float(rg @ rg)
        aterm = s[:, 7] - sa2 / w
        if cfg.accel_mode == "gravity":
            mean = self._ref_a[None, :] + sa / w
            mag = np.sqrt(mean[:, 0] ** 2 + mean[:, 1] ** 2 + mean[:, 2] ** 2)
            aterm = aterm + w * (mag - cfg.gravity) ** 2
        stat = (np.maximum(gterm, 0.0) / cfg.gyro_sigma ** 2
                + np.maximum(aterm, 0.0) / cfg.accel_sigma ** 2) / w
        stat = np.where(ok, stat, np.inf)
        # hysteresis, vectorised: the last decisive event (exit / enter) wins
        event = np.where(stat > cfg.threshold, 0, np.where(stat < self._enter, 1, -1))
        last = np.maximum.accumulate(np.where(event >= 0, i, -1))
        state = np.where(last >= 0, event[np.maximum(last, 0)], 1 if self._static else 0)
        flags = state == 1
        self._static = bool(flags[-1])
        self._n += b
        keep = min(self._n + 1, w)
        self._hist = pall[-keep:].copy()
        return flags, stat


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
                    accel_limit: float | None = None) -> list[tuple[int, int]]:
    """Static, gap-free windows of a whole record (batch form).

    Parameters
    ----------
    samples : ImuSamples
        The record, in stamp order.
    cfg : DetectorConfig
        Detector and window-rule settings.
    max_gap_factor : float
        A stamp step larger than ``max_gap_factor / fs`` [s], or a non-increasing one, splits.
    fs : float, optional
        Nominal sample rate [Hz]; None estimates it from the median stamp step.
    detect_static : bool
        If False, no detector: every gap-free stretch of good samples is one window (no trim,
        no minimum duration).
    gyro_limit, accel_limit : float, optional
        Saturation limits [rad/s], [m/s^2]: a sample with any ``|component| >= limit`` is bad
        and splits (None: no check). Non-finite samples are always bad.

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
    else:
        if not (math.isfinite(max_gap_factor) and max_gap_factor > 1.0):
            raise ValueError(f"max_gap_factor must be > 1, got {max_gap_factor!r}")
        t = samples.t
        good = (np.isfinite(t) & np.isfinite(samples.gyro).all(axis=1)
                & np.isfinite(samples.accel).all(axis=1) & ~bad)
        dt = np.diff(t)
        brk = np.zeros(n, dtype=bool)
        with np.errstate(invalid="ignore"):
            brk[1:] = ~(dt > 0) | (dt > max_gap_factor / fs)
        tracker = SegmentTracker(1, 0)
        actions = tracker.update(good, brk) + tracker.finish()
    return [(a.start, a.stop) for a in actions if a.kind == "close"]
