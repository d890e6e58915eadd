"""The static detector: a windowed variance test that calibrates itself from the data.

Detector
--------
A windowed energy / GLRT detector in the style of Skog et al. (2010), "Zero-velocity detection -
an algorithm evaluation", IEEE Trans. Biomed. Eng. 57(11), run on *block means*: the stream is
first averaged over blocks of ``D = max(1, round(fs / 100 Hz))`` consecutive samples, so the
detector sees about 100 samples per second at every output data rate. Over a causal window of the
last ``W`` blocks (``W`` = the detector window, ``window_s``, in blocks; at least 2) ending at
block ``k``

.. math::

    T_k = \\frac{1}{W} \\sum_{j=k-W+1}^{k} \\sum_{i \\in \\text{axes}}
          \\frac{(x_{j,i} - \\hat x_i)^2}{\\sigma_i^2}

over the three gyro and three accelerometer axes, with, depending on the configuration,

* ``gyro_mode='deviation'`` (default): :math:`\\hat x` = the window mean of the gyro. A MEMS
  gyro at rest reads its bias (LSM9DS1 datasheet: +-30 dps typical zero-rate level at the 2000 dps
  range), which Skog's original statistic (:math:`\\hat\\omega = 0`, ``gyro_mode='raw'``) would
  take for rotation. The deviation form is insensitive to the bias; the price is less sensitivity
  to motion slower than the window (slow rotation shows up in the accelerometer as a tilt, which
  is kept).
* ``accel_mode='deviation'`` (default): :math:`\\hat a` = the window mean of the accelerometer.
  ``accel_mode='gravity'`` adds Skog's :math:`W(\\|\\bar a\\| - g)^2/\\bar\\sigma_a^2` (sustained
  linear acceleration) but also flags an uncalibrated accelerometer whose magnitude at rest
  differs from ``gravity`` (LSM9DS1: +-90 mg typical zero-g offset, 0.9 m/s^2), so it is opt-in.

With the ``sigma_i`` right, a still rig gives :math:`T \\approx 6 (W-1)/W` (a chi-square mean
with six degrees of freedom per block), whence the default ``threshold=12``. Block averaging
makes the sensitivity to motion the same at every rate: a per-sample test at 952 Hz would see a
slow sway against ten times the noise variance it sees at 95 Hz.

Noise scale: fixed or from the data
-----------------------------------
``gyro_sigma``/``accel_sigma`` given: ``sigma_i`` is that per-sample standard deviation, scaled to
block means as ``sigma / sqrt(D)`` (white noise). Left at None (the default), the detector
*calibrates itself*: every complete, non-overlapping window of ``W`` blocks of a run yields the
sample variance ``v_i`` of each axis, and ``sigma_i^2`` is the 25th percentile of the latest
:data:`CAL_MEMORY` (120) such windows divided by the same percentile of ``chi^2_{W-1}/(W-1)``
(exact for white noise): a sensor whose noise steps up is static again once three quarters of
them are the new noise's. Only windows that look like noise enter: the von Neumann ratio of
variance to half the mean squared successive difference is about 1 for white noise (up to about
3 for the sensor's own low-pass filtered noise) and large for motion, which is smooth at 100 Hz;
windows with a ratio above 8 on any axis are left out. The percentile comes from a fixed
log-spaced histogram (0.01 decade), so the memory is bounded whatever the run length, the result
does not depend on how the stream is cut into batches, and the scale follows the data in any
unit (deg/s, g, ...). Until the first such window is complete the detector says *moving*.
An axis whose quiet windows have zero variance (a dead or coarsely quantised axis) is left out
of the test.

Hysteresis: the state goes *moving -> static* when ``T < threshold / hysteresis`` and *static ->
moving* when ``T > threshold``. A raw sample carries the state after the last block complete at
or before it; the first ``W - 1`` blocks after a (re)start have no full window and are moving.
The detector restarts after a long gap (a stamp step longer than ``bridge_gap_s``, default the
detector window: a short gap is lost samples, not a motion, and the state carries across it), or
a non-increasing stamp, and after an invalid sample (NaN/inf or flagged bad); invalid samples are
never static. The calibration survives restarts (it describes the sensor, not the stop).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from allan_ros.base.samples import ImuSamples
from allan_ros.base.units import STANDARD_GRAVITY
from allan_ros.base.validate import check_fs

__all__ = ["CAL_MEMORY", "DetectorConfig", "StaticDetector", "block_factor"]

_GYRO_MODES = ("deviation", "raw")
_ACCEL_MODES = ("deviation", "gravity")

#: Rate [Hz] the detector averages the stream down to.
BLOCK_RATE_HZ = 100.0
#: Percentile (as a fraction) of the quiet windows' variances that sets the noise scale.
CAL_QUANTILE = 0.25
#: Largest von Neumann ratio (variance / half mean squared successive difference) of a window
#: taken for noise.
CAL_MAX_RATIO = 8.0
#: Quiet windows the noise scale is the percentile of: the latest ones (2 min of the default
#: 1 s window). A sensor whose noise steps up (a knock: the gyro's white noise 2x) reads as
#: moving until three quarters of them are the new noise's, 90 windows; with every window so
#: far it read as moving for three times as long as it had run before the step, which hid the
#: step from the monitor.
CAL_MEMORY = 120
# log10(variance) histogram of the calibration windows: bin 0 holds zero variances.
_H_LO, _H_STEP, _H_BINS = -40.0, 0.01, 8000
# Blocks tested at a time (arrays of 18 x 4096 floats: a fresh 20 MB array per pass over
# 150 k blocks cost more in page faults than the pass).
_RUN_BLOCKS = 4096
# Rows of (gyro, accel) copied side by side at a time (12 MB).
_PIECE_ROWS = 1 << 18


def block_factor(fs: float) -> int:
    """Samples per detector block at ``fs`` [Hz]: ``max(1, round(fs / 100 Hz))``."""
    return max(1, int(round(float(fs) / BLOCK_RATE_HZ)))


@dataclass(frozen=True)
class DetectorConfig:
    """Settings of the static detector and of the window rule.

    Attributes
    ----------
    window_s : float
        Length of the detector window [s] (at least 2 blocks). Default 1.0 s.
    gyro_sigma : float or None
        Per-sample gyro noise standard deviation [rad/s] (rate noise density x sqrt(fs)); None
        (default) calibrates it from the data (module docstring).
    accel_sigma : float or None
        Per-sample accelerometer noise standard deviation [m/s^2]; None (default) calibrates it.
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
        ``'deviation'`` (default) or ``'gravity'`` (adds ``(|a_mean| - g)^2``).
    trim_s : float or None
        Samples [s] dropped at the end of every run; None (default) = ``window_s``.
    bridge_gap_s : float or None
        The longest stamp gap [s] across which the detector's state carries on (default None
        = ``window_s``): samples lost for a moment (a busy host, a dropped message) are a gap in
        the record, not a motion. The Allan sums still never span a gap: the windows are split
        there (:func:`pipeline.segments.split_at_gaps`). A longer gap restarts the detector,
        as a motion would: the rig may have moved meanwhile.
    """

    window_s: float = 1.0
    gyro_sigma: float | None = None
    accel_sigma: float | None = None
    threshold: float = 12.0
    hysteresis: float = 1.25
    min_static_s: float = 5.0
    gravity: float = STANDARD_GRAVITY
    gyro_mode: str = "deviation"
    accel_mode: str = "deviation"
    trim_s: float | None = None
    bridge_gap_s: float | None = None

    def __post_init__(self) -> None:
        for name in ("window_s", "threshold", "gravity"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"DetectorConfig.{name} must be finite and > 0, got {value!r}")
        for name in ("gyro_sigma", "accel_sigma"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0):
                raise ValueError(
                    f"DetectorConfig.{name} must be None (from the data) or finite and > 0, "
                    f"got {value!r}")
        if not (math.isfinite(self.hysteresis) and self.hysteresis >= 1.0):
            raise ValueError(f"DetectorConfig.hysteresis must be >= 1, got {self.hysteresis!r}")
        if not (math.isfinite(self.min_static_s) and self.min_static_s >= 0):
            raise ValueError(
                f"DetectorConfig.min_static_s must be >= 0, got {self.min_static_s!r}")
        if self.trim_s is not None and not (math.isfinite(self.trim_s) and self.trim_s >= 0):
            raise ValueError(f"DetectorConfig.trim_s must be None or >= 0, got {self.trim_s!r}")
        if self.bridge_gap_s is not None and not (math.isfinite(self.bridge_gap_s)
                                                  and self.bridge_gap_s >= 0):
            raise ValueError("DetectorConfig.bridge_gap_s must be None or >= 0, got "
                             f"{self.bridge_gap_s!r}")
        if self.gyro_mode not in _GYRO_MODES:
            raise ValueError(f"DetectorConfig.gyro_mode must be one of {_GYRO_MODES}, "
                             f"got {self.gyro_mode!r}")
        if self.accel_mode not in _ACCEL_MODES:
            raise ValueError(f"DetectorConfig.accel_mode must be one of {_ACCEL_MODES}, "
                             f"got {self.accel_mode!r}")

    @property
    def calibrated(self) -> bool:
        """True when the noise scale comes from the data (a sigma left at None)."""
        return self.gyro_sigma is None or self.accel_sigma is None

    def window_samples(self, fs: float) -> int:
        """Detector window length in samples at ``fs`` [Hz] (at least 2)."""
        return max(2, int(round(self.window_s * fs)))

    def window_blocks(self, fs: float) -> int:
        """Detector window length ``W`` in blocks of :func:`block_factor` samples (>= 2)."""
        return max(2, int(round(self.window_s * fs / block_factor(fs))))

    def trim_samples(self, fs: float) -> int:
        """Samples dropped at the end of each run at ``fs`` [Hz]."""
        if self.trim_s is None:
            return self.window_samples(fs)
        return int(round(self.trim_s * fs))

    @property
    def bridge_s(self) -> float:
        """The longest gap [s] the detector bridges (``bridge_gap_s``, or ``window_s``)."""
        return self.window_s if self.bridge_gap_s is None else self.bridge_gap_s

    def min_samples(self, fs: float) -> int:
        """Minimum window length in samples at ``fs`` [Hz] (at least 1)."""
        return max(1, int(math.ceil(self.min_static_s * fs - 1e-9)))



def as_rows(values: np.ndarray, name: str, n: int) -> np.ndarray:
    """``values`` as a float64 (n, 3) array (a single 3-vector for n == 1); ValueError else."""
    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim == 1 and n == 1 and arr.shape[0] == 3:
        arr = arr.reshape(1, 3)
    if arr.shape != (n, 3):
        raise ValueError(f"{name} must have shape ({n}, 3), got {arr.shape}")
    return arr


def _chi2_quantile_over_dof(q: float, dof: int) -> float:
    """``chi2.ppf(q, dof) / dof`` (scipy.special, cheaper to import than scipy.stats)."""
    from scipy.special import gammaincinv

    return float(2.0 * gammaincinv(0.5 * dof, q) / dof)


class StaticDetector:
    """Causal block-averaged static detector with hysteresis and self-calibrated noise scale.

    Feeding a record in any number of batches gives bit-for-bit the flags of feeding it at once:
    block sums are sequential, window sums are differences of running prefix sums carried across
    batches (sequential ``cumsum``) taken about a reference block fixed at each (re)start, and the
    calibration is updated only at window boundaries counted in blocks.

    Parameters
    ----------
    cfg : DetectorConfig
        Detector settings.
    fs : float
        Nominal sample rate [Hz].
    max_gap_factor : float
        A stamp step larger than ``max_gap_factor / fs`` [s] is a gap; the detector restarts
        after a non-increasing stamp or a gap longer than ``cfg.bridge_s`` (and carries on
        across a shorter one).

    Notes
    -----
    The minimum static duration and the end trim are *not* applied here (they need to see the
    future); :class:`pipeline.segments.SegmentTracker` applies them. State: the last ``W`` prefix
    rows (18 floats each), one partial block and the calibration histogram (6 x 8000 counts), so
    memory is O(W) plus a constant.
    """

    def __init__(self, cfg: DetectorConfig, fs: float, *, max_gap_factor: float = 1.5) -> None:
        self.cfg = cfg
        self.fs = check_fs(fs)
        if not (math.isfinite(max_gap_factor) and max_gap_factor > 1.0):
            raise ValueError(f"max_gap_factor must be > 1, got {max_gap_factor!r}")
        self.max_gap_factor = float(max_gap_factor)
        self.decimation = block_factor(self.fs)
        self.window = cfg.window_blocks(self.fs)
        # a gap up to the bridge keeps the detector's state (DetectorConfig.bridge_gap_s)
        self._max_dt = max(self.max_gap_factor / self.fs, cfg.bridge_s)
        self._enter = cfg.threshold / cfg.hysteresis
        d = float(self.decimation)
        fixed = np.full(6, np.nan)
        if cfg.gyro_sigma is not None:
            fixed[0:3] = cfg.gyro_sigma ** 2 / d
        if cfg.accel_sigma is not None:
            fixed[3:6] = cfg.accel_sigma ** 2 / d
        self._fixed_sig2 = fixed
        self._cal_norm = (_chi2_quantile_over_dof(CAL_QUANTILE, self.window - 1)
                          if cfg.calibrated else 1.0)
        self.last_statistic = np.empty(0)
        self.reset()

    # ------------------------------------------------------------------------------ state
    def _restart(self) -> None:
        self._n = 0                     # blocks in the current run
        self._static = False
        self._stat = math.inf           # statistic of the last complete block
        self._hist: np.ndarray | None = None
        self._ref = np.zeros(6)
        self._prev = np.zeros(6)        # last block, minus the reference
        self._pend = np.zeros(6)        # sum of the samples of the open block
        self._pend_n = 0

    def reset(self) -> None:
        """Forget everything, the calibration included: the next sample starts a new stream."""
        self._last_t = math.nan
        self._last_invalid = True
        # cumulative counts of the per-axis histogram of log10 variance (kept cumulative: a
        # cumsum of the 8000 bins per calibrated window was a third of the detector's time)
        self._cum = np.zeros((6, _H_BINS), dtype=np.int64)
        self._n_cal = 0
        self._ring = np.zeros((CAL_MEMORY, 6), dtype=np.int64)   # the latest windows' bins
        self._sig2 = self._fixed_sig2.copy()
        self._restart()

    @property
    def calibration_windows(self) -> int:
        """Number of quiet windows seen so far (the scale is of the latest :data:`CAL_MEMORY`)."""
        return self._n_cal

    @property
    def noise_sigma(self) -> np.ndarray:
        """Per-sample noise standard deviation the test uses, per axis (gyro x, y, z [rad/s],
        accel x, y, z [m/s^2] in the input's units); NaN where not known yet."""
        return np.sqrt(self._sig2 * self.decimation)

    # ------------------------------------------------------------------------------ input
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
            ``self.last_statistic`` holds ``T`` per sample (that of the last complete block;
            inf where undefined).
        """
        return self.update_arrays(samples.t, samples.gyro, samples.accel, invalid=invalid)

    def update_arrays(self, t: np.ndarray, gyro: np.ndarray, accel: np.ndarray, *,
                      invalid: np.ndarray | None = None) -> np.ndarray:
        """As :meth:`update`, from arrays ``t`` (n,) [s], ``gyro`` (n, 3), ``accel`` (n, 3)."""
        t = np.asarray(t, dtype=np.float64).reshape(-1)
        n = t.shape[0]
        gyro = as_rows(gyro, "gyro", n)
        accel = as_rows(accel, "accel", n)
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
            # in pieces (the detector is batch-invariant, bit for bit): a (n, 6) copy of a
            # whole 3 h record was 200 MB of the offline tool's peak memory
            for a in range(c0, c1, _PIECE_ROWS):
                b = min(a + _PIECE_ROWS, c1)
                x = np.concatenate((gyro[a:b], accel[a:b]), axis=1)
                flags[a:b], stat[a:b] = self._piece(x)
        return flags

    # ------------------------------------------------------------------------------ blocks
    def _blocks(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Means of the blocks completed by the samples ``x`` (b, 6) and the index in ``x`` of
        the sample completing each; the open block's sum is carried (sequential sums)."""
        d = self.decimation
        b = x.shape[0]
        if d == 1:
            return x, np.arange(b)
        sums: list[np.ndarray] = []
        ends: list[np.ndarray] = []
        pos = 0
        if self._pend_n:
            need = d - self._pend_n
            acc = self._pend
            for j in range(min(need, b)):
                acc = acc + x[j]
            if b < need:
                self._pend, self._pend_n = acc, self._pend_n + b
                return np.empty((0, 6)), np.empty(0, dtype=np.int64)
            sums.append(acc[None, :])
            ends.append(np.array([need - 1]))
            pos = need
        nfull = (b - pos) // d
        if nfull:
            stop = pos + nfull * d
            acc = x[pos:stop:d].copy()
            for j in range(1, d):
                acc = acc + x[pos + j:stop:d]
            sums.append(acc)
            ends.append(pos + d - 1 + d * np.arange(nfull))
            pos = stop
        if pos < b:
            acc = x[pos].copy()
            for j in range(pos + 1, b):
                acc = acc + x[j]
            self._pend, self._pend_n = acc, b - pos
        else:
            self._pend, self._pend_n = np.zeros(6), 0
        if not sums:
            return np.empty((0, 6)), np.empty(0, dtype=np.int64)
        return np.concatenate(sums) / d, np.concatenate(ends)

    def _piece(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Flags and statistic of the samples ``x`` (b, 6) of a restart-free run."""
        b = x.shape[0]
        prev_state, prev_stat = self._static, self._stat
        blocks, ends = self._blocks(x)
        nb = blocks.shape[0]
        bstat = np.empty(nb)
        bstate = np.zeros(nb, dtype=bool)
        for pos in range(0, nb, _RUN_BLOCKS):    # pieces that stay in the cache
            stop = min(pos + _RUN_BLOCKS, nb)
            bstate[pos:stop], bstat[pos:stop] = self._run(blocks[pos:stop])
        # raw sample -> state after the last block complete at or before it
        flags = np.empty(b, dtype=bool)
        stat = np.empty(b)
        k = np.searchsorted(ends, np.arange(b), side="right") - 1
        have = k >= 0
        flags[~have] = prev_state
        stat[~have] = prev_stat
        flags[have] = bstate[k[have]]
        stat[have] = bstat[k[have]]
        if nb:
            self._static = bool(bstate[-1])
            self._stat = float(bstat[-1])
        return flags, stat

    def _run(self, xb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """State and statistic of consecutive blocks ``xb`` (c, 6) of a restart-free run;
        updates the calibration at every window boundary they complete.

        The window sums of all ``c`` blocks come from one sequential prefix sum (the same
        numbers block by block or at once); the noise scale changes only at a calibration
        boundary, so each block is tested with the scale of the windows complete before it.
        """
        cfg = self.cfg
        c = xb.shape[0]
        w = self.window
        if self._n == 0:
            self._ref = xb[0].copy()
            self._prev = np.zeros(6)
            self._hist = np.zeros((1, 18))
        assert self._hist is not None
        d = (xb - self._ref).T                  # (6, c): the prefix sums run along rows
        q = np.empty((18, c + 1))
        q[:, 0] = self._hist[-1]
        q[0:6, 1:] = d
        q[6:12, 1:] = d * d
        step = np.diff(np.concatenate((self._prev[:, None], d), axis=1), axis=1)
        q[12:18, 1:] = step * step
        self._prev = d[:, -1].copy()
        pnew = np.cumsum(q, axis=1)  # sequential: bit-identical however the stream is cut
        h = self._hist.shape[0]
        pall = np.concatenate((self._hist.T, pnew[:, 1:]), axis=1)   # (18, h + c)
        i = np.arange(c)
        lo_idx = np.maximum(h + i - w, 0)
        count = self._n + i + 1                 # blocks of the run up to each one
        ok = count >= w
        s = np.ascontiguousarray((pnew[:, 1:] - pall[:, lo_idx]).T)
        s1 = s[:, 0:6]
        dev = s[:, 6:12] - s1 * s1 / w          # W x (population variance) per axis
        term = dev.copy()
        if cfg.gyro_mode == "raw":
            r = self._ref[0:3]
            term[:, 0:3] = s[:, 6:9] + 2.0 * s1[:, 0:3] * r + w * r * r
        # the noise scale of each block: that after the calibration windows closed before it
        ends = np.flatnonzero(count % w == 0) if cfg.calibrated else np.zeros(0, np.int64)
        # each block in ends closes a calibration window: W - 1 differences inside it
        inner = (pall[12:18, h + ends] - pall[12:18, h + ends - w + 1]).T
        before = self._sig2.copy()          # _calibrate updates the scale in place
        scales = np.concatenate((before[None, :],
                                 self._calibrate(dev[ends] / (w - 1), inner / (w - 1))))
        sig2 = scales[np.searchsorted(ends, i, side="left")]
        stat = np.full(c, np.inf)
        use = np.isfinite(sig2) & (sig2 > 0)
        code = use @ (1 << np.arange(6))
        cuts = np.flatnonzero(np.diff(code)) + 1
        for g0, g1 in zip([0, *cuts.tolist()], [*cuts.tolist(), c]):
            u = use[g0]
            if not u.any():
                continue
            sg = sig2[g0:g1]
            tot = (np.maximum(term[g0:g1][:, u], 0.0) / sg[:, u]).sum(axis=1)
            if cfg.accel_mode == "gravity":
                mean = self._ref[None, 3:6] + s1[g0:g1, 3:6] / w
                mag = np.sqrt((mean * mean).sum(axis=1))
                if u[3:6].any():
                    sa2 = sg[:, 3:6][:, u[3:6]].mean(axis=1)
                    tot = tot + w * (mag - cfg.gravity) ** 2 / sa2
            stat[g0:g1] = np.where(ok[g0:g1], tot / w, np.inf)
        # hysteresis, vectorised: the last decisive event (exit / enter) wins
        event = np.where(stat > cfg.threshold, 0, np.where(stat < self._enter, 1, -1))
        last = np.maximum.accumulate(np.where(event >= 0, i, -1))
        state = np.where(last >= 0, event[np.maximum(last, 0)], 1 if self._static else 0)
        flags = state == 1
        self._static = bool(flags[-1])
        self._n += c
        keep = min(self._n + 1, w + 1)
        self._hist = np.ascontiguousarray(pall[:, -keep:].T)
        return flags, stat

    def _calibrate(self, var: np.ndarray, msd: np.ndarray) -> np.ndarray:
        """Enter windows' per-axis variances ``var`` (k, 6) (mean squared successive
        differences ``msd``), in order, into the noise scale, each if it looks like noise;
        returns the scale ``sigma^2`` in effect after each window (k, 6)."""
        var = np.maximum(var, 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(var > 0, 2.0 * var / msd, 1.0)
        noise = np.all(ratio <= CAL_MAX_RATIO, axis=1).tolist()
        with np.errstate(divide="ignore"):
            pos = np.floor((np.log10(var) - _H_LO) / _H_STEP) + 1
        bins = np.clip(np.where(var > 0, pos, 0), 0, _H_BINS - 1).astype(np.int64).tolist()
        out = np.empty(var.shape)
        cfg = self.cfg
        last = None
        for k, row in enumerate(bins):
            if noise[k]:
                slot = self._n_cal % CAL_MEMORY
                if self._n_cal >= CAL_MEMORY:       # the oldest window leaves the memory
                    for j, b in enumerate(self._ring[slot].tolist()):
                        self._cum[j, b:] -= 1
                for j, b in enumerate(row):
                    self._cum[j, b:] += 1
                self._ring[slot] = row
                self._n_cal += 1
                # the number of bins whose cumulative count is below the target
                # (non-decreasing counts); whole counts: below q * n is below its ceiling
                target = math.ceil(CAL_QUANTILE * min(self._n_cal, CAL_MEMORY))
                idx = [int(np.searchsorted(r, target)) for r in self._cum]
                if idx != last:             # the same bins give the same scale
                    last = idx
                    ix = np.array(idx, dtype=np.int64)
                    level = np.where(ix > 0, 10.0 ** (_H_LO + (ix - 0.5) * _H_STEP), 0.0)
                    sig2 = level / self._cal_norm
                    if cfg.gyro_sigma is None:
                        self._sig2[0:3] = sig2[0:3]
                    if cfg.accel_sigma is None:
                        self._sig2[3:6] = sig2[3:6]
            out[k] = self._sig2
        return out
