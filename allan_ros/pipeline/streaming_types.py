"""The live analyzer's settings, events and snapshots: :class:`StreamingConfig`,
:class:`StopEvent`, :class:`RateChangeEvent`, :class:`StreamCounters` and
:class:`AnalyzerStatus`.

Plain frozen dataclasses, apart from :class:`~allan_ros.pipeline.streaming.StreamingAnalyzer`
that produces them, so that their readers (the node's diagnostics, the demo, the tests) need
not read the accumulator's code to learn what a field means.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from allan_ros.pipeline.pooling import accumulator_bytes, check_fs, check_m
from allan_ros.pipeline.segments import DetectorConfig

__all__ = [
    "SUMS_RESERVE",
    "AnalyzerStatus",
    "Event",
    "RateChangeEvent",
    "StopEvent",
    "StreamCounters",
    "StreamingConfig",
]

#: Bytes of ``max_memory_bytes`` kept for the per-tau sums (O(taus x axes), tens of kB)
SUMS_RESERVE = 2**20


@dataclass(frozen=True)
class StreamingConfig:
    """Settings of :class:`~allan_ros.pipeline.streaming.StreamingAnalyzer`.

    Attributes
    ----------
    fs : float or None
        Nominal sample rate [Hz]; None (default) estimates it (median stamp step) from the first
        ``fs_estimate_samples`` samples, which are held and then processed.
    m : sequence of int or None
        Explicit averaging factors; None (default) uses :func:`m_grid` with
        ``points_per_decade`` and ``tau_max_s``.
    points_per_decade : int
        Density of the default tau grid. Default 10.
    tau_max_s : float
        Largest averaging time [s] of the default grid. Default 1000 s: 114 MB of angle buffer
        for gyro + accel at 952 Hz (:func:`accumulator_bytes`).
    detector : DetectorConfig
        Static detector and window rule (min duration, trim).
    gyro_limit, accel_limit : float or None
        Saturation limits [rad/s], [m/s^2]: a sample with any ``|component| >= limit`` ends the
        window and is not used (set just below the full scale). None (default): off.
    max_gap_factor : float
        A stamp step larger than ``max_gap_factor / fs`` ends the window. Default 1.5.
    fs_estimate_samples : int
        Samples used to estimate ``fs`` (also after a rate change). Default 256.
    rate_tolerance : float
        Relative deviation of the median stamp step over the last ``rate_check_samples`` steps
        from ``1 / fs`` that counts as a sample-rate change. Default 0.1.
    rate_check_samples : int
        Length of that median. Default 512. A rate change is accepted only when it is
        sustained and consistent: at two checks in a row (``rate_check_samples // 4`` new steps
        apart) the medians agree within ``rate_tolerance``, at least 90 % of the steps lie within
        ``rate_tolerance`` of the median (dropped messages give a mixture of multiples of the
        period, not a new rate), and the new rate is in ``[fs_min_hz, fs_max_hz]``.
    fs_min_hz, fs_max_hz : float
        The range of plausible sample rates [Hz] (default 0.1 to 10 000 Hz): an estimated rate
        outside it is rejected (its samples counted in ``rejected_rate``) and estimated anew.
    max_memory_bytes : int
        Bound [bytes] of the two accumulators, angle buffers and per-tau sums, and the two
        spectra (default 512 MiB). Where ``tau_max_s`` (or the largest explicit ``m``) at the
        stream's rate would need more, the grid ends at the largest averaging factor that
        fits, with a warning; the input can never make the analyzer allocate more. The spectra
        take at most an eighth of it each (their segment halved where the offline one does
        not fit: 2^16 samples at 952 Hz are 2.4 MB).
    spectrum : bool
        Keep the Welch PSD of the static pieces (:mod:`allan_ros.pipeline.live_spectrum`), the
        live fit's evidence (default True).
    stamp_jump_s : float
        A stamp more than this [s] ahead of every earlier one is a *jump*. When the samples
        after it continue the clock from before it, it was one bad stamp (a glitch, a 2038
        wrap): it is rejected (``rejected_stamp_jump``) and the stream goes on; otherwise the
        clock really jumped and the stream continues from the new time. Default 1 s.
    """

    fs: float | None = None
    m: tuple[int, ...] | None = None
    points_per_decade: int = 10
    tau_max_s: float = 1000.0
    detector: DetectorConfig = field(default_factory=DetectorConfig)
    gyro_limit: float | None = None
    accel_limit: float | None = None
    max_gap_factor: float = 1.5
    fs_estimate_samples: int = 256
    rate_tolerance: float = 0.1
    rate_check_samples: int = 512
    fs_min_hz: float = 0.1
    fs_max_hz: float = 10_000.0
    max_memory_bytes: int = 512 * 2**20
    stamp_jump_s: float = 1.0
    spectrum: bool = True

    def __post_init__(self) -> None:
        if self.fs is not None:
            check_fs(self.fs)
        if self.m is not None:
            object.__setattr__(self, "m", tuple(int(v) for v in check_m(self.m)))
        if not (math.isfinite(self.tau_max_s) and self.tau_max_s > 0):
            raise ValueError(f"tau_max_s must be finite and > 0 s, got {self.tau_max_s!r}")
        if int(self.points_per_decade) < 1:
            raise ValueError(f"points_per_decade must be >= 1, got {self.points_per_decade!r}")
        for name in ("gyro_limit", "accel_limit"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be None or > 0, got {v!r}")
        if not (math.isfinite(self.max_gap_factor) and self.max_gap_factor > 1.0):
            raise ValueError(f"max_gap_factor must be > 1, got {self.max_gap_factor!r}")
        if int(self.fs_estimate_samples) < 2:
            raise ValueError("fs_estimate_samples must be >= 2")
        if not (math.isfinite(self.rate_tolerance) and 0 < self.rate_tolerance < 1):
            raise ValueError(f"rate_tolerance must be in (0, 1), got {self.rate_tolerance!r}")
        if int(self.rate_check_samples) < 8:
            raise ValueError("rate_check_samples must be >= 8")
        if not (math.isfinite(self.fs_min_hz) and math.isfinite(self.fs_max_hz)
                and 0 < self.fs_min_hz < self.fs_max_hz):
            raise ValueError(f"need 0 < fs_min_hz < fs_max_hz, got {self.fs_min_hz!r}, "
                             f"{self.fs_max_hz!r}")
        if self.fs is not None and not (self.fs_min_hz <= self.fs <= self.fs_max_hz):
            raise ValueError(f"fs = {self.fs!r} Hz is outside [fs_min_hz, fs_max_hz] = "
                             f"[{self.fs_min_hz:g}, {self.fs_max_hz:g}] Hz")
        least = SUMS_RESERVE + 2 * accumulator_bytes(1.0, 1.0, 3)
        if int(self.max_memory_bytes) < least:
            raise ValueError(f"max_memory_bytes must be >= {least}, got "
                             f"{self.max_memory_bytes!r}")


@dataclass(frozen=True)
class StopEvent:
    """A completed static window ("stop"): its mean rates are a bias estimate.

    Attributes
    ----------
    t_start, t_end : float
        Stamps [s] of the first and last sample used.
    gyro_mean : ndarray, shape (3,)
        Mean angular rate over the stop [rad/s] (the gyro bias if the rig is still).
    accel_mean : ndarray, shape (3,)
        Mean specific force over the stop [m/s^2].
    n : int
        Samples in the stop.
    """

    t_start: float
    t_end: float
    gyro_mean: np.ndarray
    accel_mean: np.ndarray
    n: int


@dataclass(frozen=True)
class RateChangeEvent:
    """The sample rate changed: the analysis was reset and ``fs`` is being re-estimated.

    Attributes
    ----------
    t : float
        Stamp [s] of the last sample of the batch in which the change was seen.
    old_fs : float
        The nominal rate before [Hz].
    measured_fs : float
        1 / median stamp step over the last ``rate_check_samples`` steps [Hz].
    """

    t: float
    old_fs: float
    measured_fs: float


Event = StopEvent | RateChangeEvent


@dataclass(frozen=True)
class StreamCounters:
    """Counters of a :class:`~allan_ros.pipeline.streaming.StreamingAnalyzer` since
    construction or :meth:`~allan_ros.pipeline.streaming.StreamingAnalyzer.reset`.

    ``accepted``: samples that passed every check (stamp order, finite, not saturated).
    ``rejected_nan``: NaN/inf stamp or value, or a value no IMU can measure
    (:func:`allan_ros.pipeline.checks.implausible_mask`: beyond 1e3 rad/s or 1e4 m/s^2).
    ``rejected_out_of_order`` / ``rejected_duplicate``: stamp below / equal to the latest one
    (dropped). ``saturated``: at a saturation limit.
    ``gaps``: stamp steps above ``max_gap_factor / fs``; ``samples_lost``: the samples those
    steps skipped (``round(step * fs) - 1`` each). A gap never counts as motion: the detector
    carries its state across gaps up to ``DetectorConfig.bridge_gap_s`` and the window is split
    there (the Allan sums never span a gap); a longer gap ends the stop, like a motion.
    ``windows``: static windows opened (committed; "stops"). ``static_time_s``: committed
    samples / fs [s]. ``rate_changes``: resets on a
    sample-rate change. ``rejected_rate``: samples dropped because the rate estimated from them
    was outside ``[fs_min_hz, fs_max_hz]``. ``rejected_stamp_jump``: single stamps far ahead
    of the clock that the next samples did not follow (``StreamingConfig.stamp_jump_s``).
    """

    accepted: int = 0
    rejected_nan: int = 0
    rejected_out_of_order: int = 0
    rejected_duplicate: int = 0
    saturated: int = 0
    gaps: int = 0
    samples_lost: int = 0
    windows: int = 0
    static_time_s: float = 0.0
    rate_changes: int = 0
    rejected_rate: int = 0
    rejected_stamp_jump: int = 0


@dataclass(frozen=True)
class AnalyzerStatus:
    """Snapshot for diagnostics.

    ``state``: ``'estimating_fs'``, ``'moving'``, ``'settling'`` (static, not yet long enough)
    or ``'static'`` (a window is being committed). ``warnings``: the last (at most 16) warning
    messages. ``held_samples``: samples held until the window rule commits or drops them.
    ``memory_bytes``: bytes of the accumulators' arrays.
    """

    fs: float | None
    state: str
    counters: StreamCounters
    warnings: tuple[str, ...]
    held_samples: int
    memory_bytes: int

