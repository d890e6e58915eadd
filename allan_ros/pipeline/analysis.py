"""One analysis for the live node and the offline tool: samples (or pooled sums) in, report out.

Data flow::

    ImuSamples --static_windows----> static, gap-free windows (StaticWindows)
               --pooled_oavar------> overlapping Allan sums and noise-identification sums per
                                     tau, pooled over the windows (PooledSums)
               --oadev_from_sums---> AllanResult (dev, noise type, EDF, bounds) per sensor
               --sample_evidence---> the samples' spectrum, steps, tails, stationarity
               --build_report------> IEEE 952 terms per axis and the report dict, schema 1
                                     (pipeline.assemble; report.write writes it)

The analyzer node keeps the same pooled sums incrementally (``pooling.AllanAccumulator``) and
its worker calls :func:`~allan_ros.pipeline.assemble.build_report` on its ``AllanResult``; the
offline tool calls :func:`analyze`, which computes the sums in one pass over the record. Same
rule, same numbers. :class:`AnalysisConfig` and :func:`build_report` are offered here too:
this module is the API's face of the pipeline.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np

from allan_ros.allan.result import AllanResult
from allan_ros.allan.taus import tau_grid
from allan_ros.base.samples import ImuSamples
from allan_ros.model.psd_evidence import AxisEvidence, evidence_of
from allan_ros.pipeline.analysis_config import AnalysisConfig
from allan_ros.pipeline.assemble import ReportExtras, build_report
from allan_ros.pipeline.checks import check_grid, reject_implausible
from allan_ros.pipeline.clipping import reject_clipped
from allan_ros.pipeline.long_tau import long_curves
from allan_ros.pipeline.pooling import pooled_oavar
from allan_ros.pipeline.segments import estimate_fs, stamp_resolution, static_segments
from allan_ros.pipeline.stationarity import segment_agreement
from allan_ros.pipeline.window_summary import WindowSummary
from allan_ros.report.types import AXES

__all__ = ["AnalysisConfig", "RecordTooShort", "StaticWindows", "allan_results", "analyze",
           "analyze_columns", "build_report", "estimate_rate", "robust_samples",
           "sample_evidence", "stamp_check", "static_windows"]

#: The nominal sample rate [Hz] of a record's stamps (:func:`pipeline.segments.estimate_fs`,
#: a least-squares fit of stamp against sample index).
estimate_rate = estimate_fs


class StaticWindows(NamedTuple):
    """The samples an analysis uses and their static, gap-free windows: the samples without
    implausible and clipped values, ``[start, stop)`` windows, ``fs`` [Hz], the implausible
    samples' count and the clipped axis sides (the Allan sums' windows, and the offline
    monitor's: :func:`analyze` hands them on so that they are found once)."""

    samples: ImuSamples
    segments: list[tuple[int, int]]
    fs: float
    n_implausible: int
    clipped: list[dict[str, Any]]


def static_windows(samples: ImuSamples, config: AnalysisConfig) -> StaticWindows:
    """The :class:`StaticWindows` of ``samples`` under ``config``."""
    if len(samples) < 3:
        raise ValueError(f"record too short: {len(samples)} samples")
    fs = float(config.fs) if config.fs else estimate_rate(samples.t)
    # non-finite and physically impossible values end their window, never reach the sums;
    # so do clipped ones (pinned at the sensor's full scale)
    samples, n_implausible = reject_implausible(samples)
    samples, clipped = reject_clipped(samples)
    segments = static_segments(samples, config.detector, max_gap_factor=config.max_gap_factor,
                               fs=fs, detect_static=config.detect_static)
    return StaticWindows(samples, [(int(a), int(b)) for a, b in segments], fs, n_implausible,
                         clipped)


def allan_results(samples: ImuSamples, config: AnalysisConfig,
                  progress: Callable[[str], None] | None = None,
                  static: StaticWindows | None = None
                  ) -> tuple[dict[str, AllanResult], WindowSummary]:
    """Pooled overlapping Allan deviation of gyro and accel (those of ``samples.sensors``)
    over the static windows (``static``: those of ``samples``, when already found).

    Returns the results per sensor and the summary of the windows used.
    """
    samples, segments, fs, n_implausible, clipped = static or static_windows(samples, config)
    lengths = np.array([b - a for a, b in segments], dtype=np.int64)
    if lengths.size == 0 or lengths.max() < 3:
        raise ValueError(
            "no static window long enough for an Allan analysis: "
            f"{len(samples)} samples, longest static window {int(lengths.max(initial=0))}"
        )
    check_grid(int(lengths.max()), config.taus)   # LimitError before any allocation
    m = tau_grid(int(lengths.max()), fs, config.taus, kind="oadev")
    results: dict[str, AllanResult] = {}
    n_used = int(lengths.sum())
    for sensor in samples.sensors:
        if progress:
            progress(f"Allan sums: {sensor}")
        rate = getattr(samples, sensor)
        cols = samples.axes_of(sensor)
        if len(cols) < 3:           # a single- or two-axis log: only the axes it has
            rate = rate[:, list(cols)]
        results[sensor] = pooled_oavar(rate, fs, m, segments).result(fs, m, config.confidence)
    accel_mean = None
    if "accel" in samples.sensors and len(samples.axes_of("accel")) == 3:
        acc_sum = np.zeros(3)
        for a, b in segments:
            acc_sum += samples.accel[a:b].sum(axis=0)
        accel_mean = tuple((acc_sum / n_used).tolist())
    # the axes analysed, where a sensor has fewer than three
    partial = {s: tuple(AXES[i] for i in samples.axes_of(s)) for s in samples.sensors
               if len(samples.axes_of(s)) < 3}
    longest = int(np.argmax(lengths))
    windows = WindowSummary(count=int(lengths.size), samples_used=n_used,
                            static_time_s=n_used / fs, longest_s=int(lengths.max()) / fs,
                            samples_total=len(samples), rejected_implausible=n_implausible,
                            accel_mean=accel_mean, clipped=tuple(clipped), axes=partial,
                            longest_window=(int(segments[longest][0]),
                                            int(segments[longest][1])))
    return results, windows




def analyze(samples: ImuSamples, config: AnalysisConfig | Mapping[str, Any] | None = None, *,
            input_meta: Mapping[str, Any] | None = None,
            progress: Callable[[str], None] | None = None,
            static: StaticWindows | None = None,
            blocks: Mapping[str, Any] | None = None,
            kalibr_notes: Sequence[str] = ()) -> dict[str, Any]:
    """The full offline analysis of one IMU record: the report dict (schema 1).

    ``config``: an :class:`AnalysisConfig`, or a mapping of its fields (``{'fs': 100.0}``;
    an unknown key is a TypeError naming it). ``static``: :func:`static_windows` of these
    samples under this config, when the caller has them (the offline monitor needs them too);
    ignored under ``config.robust``, whose windows are those of the clipped samples.
    ``blocks`` (top-level blocks of other stages, e.g. the offline monitor's) and
    ``kalibr_notes`` (imu.yaml notes of the caller) go into the report as it is built
    (:class:`~allan_ros.pipeline.assemble.ReportExtras`)."""
    if isinstance(config, Mapping):
        config = AnalysisConfig(**config)
    elif config is not None and not isinstance(config, AnalysisConfig):
        raise TypeError(f"config must be an AnalysisConfig or a mapping of its fields, got "
                        f"{type(config).__name__}")
    if not isinstance(samples, ImuSamples):
        raise TypeError(f"samples must be ImuSamples, got {type(samples).__name__}")
    config = config or AnalysisConfig()
    t0 = time.perf_counter()
    raw = samples
    robust_block = None
    if config.robust:
        samples, robust_block = robust_samples(samples, config)
        static = None
    results, windows = allan_results(samples, config, progress, static)
    if progress:
        progress("the samples' spectrum")
    assert windows.longest_window is not None
    a, b = windows.longest_window
    fs_used = next(iter(results.values())).fs
    # a view where every axis is analysed (a fancy-indexed copy was 100 MB of a 3 h record);
    # the samples as recorded (raw), also under --robust
    evidence = {s: sample_evidence(_axes_view(getattr(raw, s)[a:b], raw.axes_of(s)),
                                   fs_used) for s in results}
    long = None
    if config.kinds:
        if progress:
            progress("long-tau kinds: " + ", ".join(config.kinds))
        rates = {s: getattr(samples, s)[a:b][:, list(samples.axes_of(s))] for s in results}
        long = long_curves(rates, fs_used, config.kinds, config.confidence, (a, b))
    if progress:
        progress("fitting the noise model")
    # without a given rate, fs is the least-squares rate of these very stamps
    stamps = stamp_check(samples.t, fs_used, fitted_hz=None if config.fs else fs_used)
    extras = ReportExtras(partial_axes=dict(windows.axes), stamps=stamps, robust=robust_block,
                          long_curves=long, started=t0, blocks=dict(blocks or {}),
                          kalibr_notes=tuple(kalibr_notes))
    return build_report(results, config=config, windows=windows, input_meta=input_meta,
                        axis_names=dict(windows.axes), evidence=evidence, extras=extras)


def robust_samples(samples: ImuSamples, config: AnalysisConfig
                   ) -> tuple[ImuSamples, dict[str, Any]]:
    """``samples`` with each rate column clipped (:func:`allan_ros.robust.clip_outliers`) and
    the report's ``analysis.robust`` block: what was done and the fraction clipped per axis."""
    from dataclasses import replace

    from allan_ros.pipeline.robust import ROBUST_SIGMAS, ROBUST_WINDOW_S, clip_outliers

    fs = float(config.fs) if config.fs else estimate_rate(samples.t)
    gyro, fg = clip_outliers(samples.gyro, fs)
    accel, fa = clip_outliers(samples.accel, fs)
    block = {"enabled": True,
             "rule": f"each sample's deviation from its {ROBUST_WINDOW_S:g} s running median "
                     f"clipped at {ROBUST_SIGMAS:g} robust sigmas (1.4826 MAD of the first "
                     "differences / sqrt 2)",
             "clipped_fraction": {s: {AXES[i]: float(f[i]) for i in samples.axes_of(s)}
                                  for s, f in (("gyro", fg), ("accel", fa))
                                  if s in samples.sensors}}
    return replace(samples, gyro=gyro, accel=accel), block


class RecordTooShort(ValueError):
    """No window long enough for an Allan deviation (``longest``: its samples)."""

    def __init__(self, longest: int) -> None:
        super().__init__(f"record too short: longest run of valid samples {longest}")
        self.longest = longest


def analyze_columns(values: np.ndarray, t: np.ndarray, valid: np.ndarray, fs: float,
                    config: AnalysisConfig, *,
                    input_meta: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The analysis of generic columns (a CSV that is not an IMU): the report (schema 1) with
    one ``data`` block, no detector, no Kalibr block.

    ``values`` (n, c) in the columns' own units, ``t`` (n,) seconds, ``valid`` (n,) rows to
    use, ``fs`` Hz. Windows are the runs of valid rows with no stamp gap
    (:func:`allan_ros.pipeline.segments.gap_free_runs`); a value more than
    :data:`pipeline.checks.SPREAD_FACTOR` robust spreads from its column's median is rejected
    like a NaN. Then the one route of every entry point: pooled sums, the one band rule,
    :func:`build_report`. Raises :class:`RecordTooShort` when no window has 3 samples and
    :class:`allan_ros.pipeline.checks.LimitError` when the grid would be too large.
    """
    from allan_ros.pipeline.checks import check_grid, outlier_rows
    from allan_ros.pipeline.segments import gap_free_runs

    values = np.asarray(values, dtype=np.float64)
    if values.ndim == 1:
        values = values[:, None]
    ok = np.asarray(valid, dtype=bool).copy()
    far = outlier_rows(values, ok)
    ok &= ~far
    segments = gap_free_runs(t, ok, fs, max_gap_factor=config.max_gap_factor)
    lengths = np.array([e - s for s, e in segments], dtype=np.int64)
    if lengths.size == 0 or lengths.max() < 3:
        raise RecordTooShort(int(lengths.max(initial=0)))
    check_grid(int(lengths.max()), config.taus)
    col = values[:, 0] if values.shape[1] == 1 else values
    m = tau_grid(int(lengths.max()), fs, config.taus, kind="oadev")
    res = pooled_oavar(col, fs, m, segments).result(fs, m, config.confidence)
    windows = {"count": len(segments), "samples_used": int(lengths.sum()),
               "static_time_s": float(lengths.sum()) / fs,
               "longest_s": float(lengths.max()) / fs, "samples_total": int(values.shape[0]),
               "rejected_outliers": int(np.count_nonzero(far))}
    method = ("overlapping Allan deviation of the integrated data, pooled over valid, gap-free "
              "runs (NIST SP 1065 eq. 11); IEEE Std 952 model fit")
    return build_report({"data": res}, config=config, windows=windows, input_meta=input_meta,
                        extras=ReportExtras(method=method))


def stamp_check(t: np.ndarray, fs_used: float, *,
                fitted_hz: float | None = None) -> dict[str, Any]:
    """What the stamps say about the rate: the least-squares rate, the median-step rate, the
    stamps' resolution, and a note when they are rounded coarser than 1 % of a period (the
    steps then vary by whole resolution units, and a median step would be that far off).

    ``fitted_hz``: :func:`allan_ros.pipeline.segments.estimate_fs` of ``t`` when the caller has it
    already (None: computed here)."""
    tt = np.asarray(t, dtype=np.float64)
    fitted = fitted_hz
    if fitted is None:
        try:
            fitted = estimate_fs(tt)
        except ValueError:
            fitted = float("nan")
    dt = np.diff(tt[np.isfinite(tt)])
    dt = dt[dt > 0]
    median = float(1.0 / np.median(dt)) if dt.size else float("nan")
    res = stamp_resolution(tt)
    period = 1.0 / fs_used
    # rounding matters where the steps differ by whole resolution units (a grid that is exactly
    # a multiple of the resolution, e.g. 100 Hz stamped to 10 ms, does not)
    steps = dt[dt < 1.5 * period]
    rounded = (res is not None and res > 0.01 * period and steps.size > 1
               and float(np.ptp(steps)) >= 0.5 * res)
    note = None
    if rounded and res is not None:
        note = (f"stamps are rounded to {res:g} s, {100 * res / period:.0f} % of the "
                f"{period:.6g} s period: the rate comes from a least-squares fit of stamp vs "
                f"sample index ({fitted:.6g} Hz; the median step gives {median:.6g} Hz); "
                "short-tau values carry the rounding as noise")
    return {"rate_hz": fs_used, "least_squares_rate_hz": fitted, "median_step_rate_hz": median,
            "resolution_s": res, "rounded": bool(rounded), "note": note}




def _axes_view(rate: np.ndarray, axes: Sequence[int]) -> np.ndarray:
    """The columns ``axes`` of ``rate`` (n, 3): a view when they are all three in order."""
    return rate if tuple(axes) == tuple(range(rate.shape[1])) else rate[:, list(axes)]


def sample_evidence(rate: np.ndarray, fs: float) -> list[AxisEvidence]:
    """The samples' evidence of one sensor (``rate`` (n, c), the longest static window, at
    ``fs`` [Hz]): :func:`allan_ros.model.psd_evidence.evidence_of`, the stationarity and tails
    checks beside it in the report."""
    from dataclasses import replace

    arr = np.asarray(rate, dtype=np.float64)
    arr = arr[:, None] if arr.ndim == 1 else arr
    return [replace(ev, stationarity=segment_agreement(arr[:, i], fs))
            for i, ev in enumerate(evidence_of(arr, fs))]

