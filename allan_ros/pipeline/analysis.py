"""One analysis for the live node and the offline tool: samples (or pooled sums) in, report out.

Data flow::

    ImuSamples --static_segments--> static, gap-free windows
               --pooled_oavar-----> overlapping Allan sums and noise-identification sums per
                                    tau, pooled over the windows (PooledSums)
               --oadev_from_sums--> AllanResult (dev, noise type, EDF, bounds) per sensor
               --fit_result-------> IEEE 952 terms per axis (noise_model)
               --build_report-----> report dict, schema 1 (report.py writes it)

The analyzer node keeps the same pooled sums incrementally (``pooling.AllanAccumulator``) and
calls :func:`build_report` on its ``AllanResult``; the offline tool calls :func:`analyze`, which
computes the sums in one pass over the record. Same rule, same numbers.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from allan_ros import __version__
from allan_ros.allan.deviations import AllanResult, tau_grid
from allan_ros.base.samples import ImuSamples
from allan_ros.model.evidence_rules import white_check
from allan_ros.model.fit_range import fit_in_range
from allan_ros.model.outputs import axis_fit_to_dict, discrete_time, kalibr_block
from allan_ros.model.psd_evidence import AxisEvidence, evidence_of
from allan_ros.pipeline.checks import (
    ACCEL_MAX_M_S2,
    GYRO_MAX_RAD_S,
    SPREAD_FACTOR,
    check_grid,
    dead_axes,
    reject_implausible,
    result_checks,
    unit_checks,
)
from allan_ros.pipeline.long_tau import add_long_curves, check_kinds
from allan_ros.pipeline.pooling import pooled_oavar
from allan_ros.pipeline.segments import (
    DetectorConfig,
    estimate_fs,
    stamp_resolution,
    static_segments,
)
from allan_ros.pipeline.stationarity import bound_long_terms, segment_agreement
from allan_ros.pipeline.window_summary import WindowSummary, as_window_dict
from allan_ros.report.types import AXES, Report
from allan_ros.report.write import SCHEMA_VERSION

UNITS = {"gyro": "rad/s", "accel": "m/s^2"}


@dataclass(frozen=True)
class AnalysisConfig:
    """How a record is analysed.

    Attributes
    ----------
    taus : str, int or array
        Tau grid as for :func:`allan.deviations.oadev`: ``'octave'``, ``'decade'``, ``'all'``, an
        int points per decade, or explicit seconds. Default 10 points per decade.
    detect_static : bool
        Run the static detector and pool only static windows (motion excluded). When false,
        every gap-free stretch counts as one window.
    detector : DetectorConfig
        Static-detector settings (thresholds, hysteresis, minimum static duration).
    max_gap_factor : float
        A step between stamps larger than this many nominal periods splits a window.
    confidence : float
        Two-sided confidence level of the deviation bounds.
    kalibr_mode : str
        ``'max'`` (worst axis, default: a filter tuned to it is never over-confident) or
        ``'mean'`` over the three axes.
    rostopic : str
        Topic written into ``imu.yaml``.
    fs : float or None
        Sample rate [Hz]; None estimates it from the median stamp step.
    fit_tau_min_s, fit_tau_max_s : float or None
        Averaging times [s] the noise model is fitted between; None: from the data (the
        short-tau region shaped by the sensor's filter left out, :mod:`allan_ros.model.fit_range`)
        and no upper limit.
    fit_auto_range : bool
        Leave the filter-shaped short-tau points out automatically (default True).
    model_selection : bool
        Compare the rule's range and term set with later starts and other term sets by an
        information criterion and widen the intervals to the candidates the data cannot tell
        apart (:mod:`model.model_select`, default True); False: the rule's fit alone.
    robust : bool
        Clip each rate sample's deviation from its 1 s running median at 6 robust sigmas
        before the Allan sums (:mod:`pipeline.robust`; offline and API, default False): heavy
        tails no longer dominate N. The evidence is still taken on the samples as recorded.
    gyro_lowpass_hz : float or None
        The gyro's known output low-pass cutoff [Hz] (the LSM9DS1's LPF1 at its ODR, DS
        Table 46): the gyro fit starts at :func:`model.fit_range.tau_min_for_lowpass` of it
        or where the data show the shaping to end, whichever is later. None: unknown.
    accel_unit_given, gyro_unit_given : bool
        The user named the unit of the data (``--accel-unit``/``--gyro-unit``): the unit checks
        (:func:`allan_ros.pipeline.checks.unit_checks`) do not second-guess it.
    kinds : tuple of str
        Long-tau kinds to add beside the OADEV curve
        (:data:`allan_ros.pipeline.long_tau.LONG_KINDS`: ``totdev``, ``theo1``, ``theoh``,
        ...), on the longest static window (:func:`allan_ros.pipeline.long_tau.add_long_curves`).
        Default none.
    """

    taus: Any = 10
    detect_static: bool = True
    detector: DetectorConfig = field(default_factory=DetectorConfig)
    max_gap_factor: float = 1.5
    confidence: float = 0.683
    kalibr_mode: str = "max"
    rostopic: str = "/imu/data_raw"
    fs: float | None = None
    fit_tau_min_s: float | None = None
    fit_tau_max_s: float | None = None
    fit_auto_range: bool = True
    model_selection: bool = True
    robust: bool = False
    gyro_lowpass_hz: float | None = None
    accel_unit_given: bool = False
    gyro_unit_given: bool = False
    kinds: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "kinds", check_kinds(self.kinds))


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


#: Fraction of an axis's samples clipped above which the axis is left out (below it, the
#: clipped samples are, like NaN: a few end their windows, many would leave no window).
CLIP_DROP_FRACTION = 0.01


def reject_clipped(samples: ImuSamples) -> tuple[ImuSamples, list[dict[str, Any]]]:
    """The samples without their clipped data (:func:`pipeline.clipping.pinned_samples` on
    the analysed sensors' channels): an axis clipped on more than :data:`CLIP_DROP_FRACTION` of
    its samples is left out of the analysis (``channels``), fewer clipped rows are set to NaN.
    Returns per clipped axis side ``{'sensor', 'axis', 'value', 'count', 'action'}`` (value in
    the input's units; action 'axis left out' or 'samples left out'). ValueError when no
    axis is left."""
    from allan_ros.pipeline.clipping import pinned_samples

    n = max(len(samples), 1)
    bad = np.zeros(len(samples), dtype=bool)
    drop: set[str] = set()
    said: list[dict[str, Any]] = []
    for sensor in samples.sensors:
        x = getattr(samples, sensor)
        for p in pinned_samples(x, samples.axes_of(sensor))[1]:
            channel = ("g" if sensor == "gyro" else "a") + AXES[p.column]
            whole = p.count / n > CLIP_DROP_FRACTION
            if whole:
                drop.add(channel)
            else:
                bad |= x[:, p.column] == p.value
            said.append({"sensor": sensor, "axis": AXES[p.column], "value": p.value,
                         "count": p.count,
                         "action": "axis left out" if whole else "samples left out"})
    if not said:
        return samples, []
    channels = tuple(c for c in samples.channels if c not in drop)
    sensors = tuple(s for s in samples.sensors if any(c[0] == s[0] for c in channels))
    if not sensors:
        raise ValueError("every axis is clipped (pinned at the full scale): nothing to analyse")
    gyro, accel = samples.gyro.copy(), samples.accel.copy()
    gyro[bad] = np.nan
    accel[bad] = np.nan
    return ImuSamples(samples.t, gyro, accel, samples.frame_id, sensors, channels), said


def analyze(samples: ImuSamples, config: AnalysisConfig | Mapping[str, Any] | None = None, *,
            input_meta: Mapping[str, Any] | None = None,
            progress: Callable[[str], None] | None = None,
            static: StaticWindows | None = None) -> dict[str, Any]:
    """The full offline analysis of one IMU record: the report dict (schema 1).

    ``config``: an :class:`AnalysisConfig`, or a mapping of its fields (``{'fs': 100.0}``;
    an unknown key is a TypeError naming it). ``static``: :func:`static_windows` of these
    samples under this config, when the caller has them (the offline monitor needs them too);
    ignored under ``config.robust``, whose windows are those of the clipped samples."""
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
    if progress:
        progress("fitting the noise model")
    partial = dict(windows.axes)
    report = build_report(results, config=config, windows=windows, input_meta=input_meta,
                          axis_names=partial, evidence=evidence)
    if partial:
        said = "; ".join(f"{s} axes {', '.join(a)} only" for s, a in partial.items())
        why = ("the other axes are clipped: input.checks" if windows.clipped
               else "no other axis was measured")
        report["input"]["partial_axes"] = {s: list(a) for s, a in partial.items()}
        if report.get("kalibr"):
            report.setdefault("kalibr_notes", []).append(
                f"the analysis has {said}: the values are those axes' ({why})")
    fs = next(iter(results.values())).fs
    # without a given rate, fs is the least-squares rate of these very stamps
    stamps = stamp_check(samples.t, fs, fitted_hz=None if config.fs else fs)
    report["input"]["stamps"] = stamps
    if stamps["note"]:
        report["input"].setdefault("checks", []).append(
            {"check": "rounded_stamps", "severity": "warning", "message": stamps["note"]})
    if robust_block is not None:
        report["analysis"]["robust"] = robust_block
    if config.kinds:
        if progress:
            progress("long-tau kinds: " + ", ".join(config.kinds))
        rates = {s: getattr(samples, s)[a:b][:, list(samples.axes_of(s))] for s in results}
        add_long_curves(report, rates, fs_used, config.kinds, config.confidence, (a, b))
    report["analysis"]["compute_time_s"] = time.perf_counter() - t0
    return report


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
    report = build_report({"data": res}, config=config, windows=windows, input_meta=input_meta)
    report["analysis"]["method"] = ("overlapping Allan deviation of the integrated data, pooled "
                                    "over valid, gap-free runs (NIST SP 1065 eq. 11); IEEE Std "
                                    "952 model fit")
    return report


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


def build_report(results: Mapping[str, AllanResult], *, config: AnalysisConfig,
                 windows: WindowSummary | Mapping[str, Any] | None = None,
                 input_meta: Mapping[str, Any] | None = None,
                 units: Mapping[str, str] | None = None,
                 axis_names: Mapping[str, Sequence[str]] | None = None,
                 evidence: Mapping[str, Sequence[AxisEvidence]] | None = None
                 ) -> dict[str, Any]:
    """Fit every axis of every sensor and assemble the report (schema 1).

    ``results`` maps sensor names (``gyro``, ``accel``, or anything else, e.g. ``data``) to
    their :class:`AllanResult`; a Kalibr block is added when gyro or accel (or both) are
    present: with one of them (a gyro-only or accel-only IMU) it holds only that sensor's keys
    and ``kalibr_notes`` says the other's are absent. ``axis_names`` names the axes of a sensor
    whose result has fewer than three columns (a single-axis log: ``{'gyro': ('x',)}``).
    ``evidence`` (optional, per sensor one :class:`allan_ros.model.psd_evidence.AxisEvidence` per
    axis, :func:`sample_evidence`): what the samples' spectrum says; it sets the fit's start and
    Q's admission (:mod:`model.evidence_rules`) and each axis's ``evidence`` block. The live
    analyzer passes the evidence of its static pieces' Welch PSD
    (:mod:`pipeline.live_spectrum`: no quantization step, no tails); without evidence the fit
    uses the curve alone.
    """
    units = {**UNITS, **(units or {})}
    windows = as_window_dict(windows)
    fs = None
    sensors: dict[str, Any] = {}
    fits: dict[str, list[Any]] = {}
    dead: dict[str, list[int]] = {}
    for sensor, res in results.items():
        fs = res.fs
        dead[sensor] = dead_axes(res.dev)
        sensors[sensor], fits[sensor] = _sensor_block(
            sensor, res, config, units, axis_names, (evidence or {}).get(sensor))
    report = _report_skeleton(fs, windows, input_meta, config, sensors)
    imu: list[str] = [s for s in ("gyro", "accel") if s in fits]
    alive = all(len(dead[s]) < len(fits[s]) for s in imu)
    if imu and "data" not in fits and fs and alive:   # no block from a dead sensor
        floors = {s: [e.white_floor for e in ev] for s, ev in (evidence or {}).items()}
        kal, notes, status = _kalibr(fits, imu, fs, config, dead, floors)
        report["kalibr"] = kal
        report["kalibr_notes"] = notes
        report["kalibr_status"] = status
    duration = (input_meta or {}).get("duration_s")
    if duration is not None and math.isfinite(float(duration)):
        report["input"]["duration_s"] = float(duration)
    checks = list(report["input"].get("checks") or []) + _window_checks(windows)
    checks.extend(result_checks(report, rate=config.fs))
    unit_block, found = _unit_checks(report, windows, results, config)
    if unit_block is not None:
        report["input"]["unit_checks"] = unit_block
        checks.extend(found)
    report["input"]["checks"] = checks
    return report


def _sensor_block(sensor: str, res: AllanResult, config: AnalysisConfig,
                  units: Mapping[str, str], axis_names: Mapping[str, Sequence[str]] | None,
                  evidence: Sequence[AxisEvidence] | None) -> tuple[dict[str, Any], list[Any]]:
    """One sensor's report block (unit, per axis the curve, fit, fit range, discrete-time
    values and evidence) and its axis fits."""
    fit_sensor = sensor if sensor in ("gyro", "accel") else "data"
    axis_fits, ranges = fit_in_range(res, sensor=fit_sensor,
                                     tau_min_s=config.fit_tau_min_s,
                                     tau_max_s=config.fit_tau_max_s,
                                     auto=config.fit_auto_range,
                                     lowpass_hz=(config.gyro_lowpass_hz
                                                 if sensor == "gyro" else None),
                                     evidence=evidence,
                                     select_model=config.model_selection)
    if evidence is not None:    # a record whose long taus drift: K and the ramp are bounds
        axis_fits = [bound_long_terms(f, evidence[i].stationarity if i < len(evidence)
                                      else None) for i, f in enumerate(axis_fits)]
    dev = res.dev if res.dev.ndim == 2 else res.dev[:, None]
    lo = res.lo if res.lo.ndim == 2 else res.lo[:, None]
    hi = res.hi if res.hi.ndim == 2 else res.hi[:, None]
    edf = res.edf if res.edf.ndim == 2 else res.edf[:, None]
    names = (tuple(axis_names[sensor]) if axis_names and sensor in axis_names
             else AXES if dev.shape[1] == 3 else tuple(f"c{i}" for i in range(dev.shape[1])))
    axes = {}
    for i, name in enumerate(names):
        ax = {
            "curve": {"tau": res.tau, "dev": dev[:, i], "lo": lo[:, i], "hi": hi[:, i],
                      "n": res.n, "edf": edf[:, i]},
        }
        ax.update(axis_fit_to_dict(axis_fits[i], fit_sensor))
        ax["fit_range"] = ranges[i].to_dict()
        ax["discrete_time"] = discrete_time(axis_fits[i], res.fs)
        if evidence is not None and i < len(evidence):
            ax["evidence"] = evidence_block(evidence[i], axis_fits[i], ranges[i])
        axes[name] = ax
    return {"unit": units.get(sensor, "input units"), "axes": axes}, axis_fits


def _report_skeleton(fs: float | None, windows: Mapping[str, Any] | None,
                     input_meta: Mapping[str, Any] | None, config: AnalysisConfig,
                     sensors: dict[str, Any]) -> dict[str, Any]:
    """The report's fixed part: schema, generator, rate, duration, input, analysis, sensors."""
    return {
        "schema": SCHEMA_VERSION,
        "generator": f"allan_ros {__version__}",
        "sample_rate_hz": fs,
        "duration_s": (windows or {}).get("static_time_s"),
        "input": dict(input_meta or {}),
        "analysis": {
            "method": "overlapping Allan deviation of the integrated rate, pooled over static "
                      "windows (NIST SP 1065 eq. 11; IEEE Std 952 model fit)",
            "confidence": config.confidence,
            "taus": config.taus if isinstance(config.taus, (str, int)) else "explicit",
            "detect_static": config.detect_static,
            "windows": dict(windows or {}),
            "kalibr_mode": config.kalibr_mode,
            "gyro_lowpass_hz": config.gyro_lowpass_hz,
        },
        "sensors": sensors,
    }


def _window_checks(windows: Mapping[str, Any] | None) -> list[dict[str, Any]]:
    """The checks the window summary carries: rows rejected like NaN (IMU samples past the
    plausible range, generic outlier rows) and clipped samples."""
    checks = []
    for key, what in (("rejected_implausible",
                       f"sample(s) with |gyro| > {GYRO_MAX_RAD_S:g} rad/s or |accel| > "
                       f"{ACCEL_MAX_M_S2:g} m/s^2 rejected like NaN (each ends its static "
                       "window)"),
                      ("rejected_outliers",
                       f"row(s) with a value more than {SPREAD_FACTOR:g} robust spreads from "
                       "its column's median rejected like NaN (each ends its window)")):
        n = int((windows or {}).get(key) or 0)
        if n:
            checks.append({"check": "implausible_values", "severity": "warning",
                           "message": f"{n:,} {what}"})
    clipped = (windows or {}).get("clipped") or []
    if clipped:
        total = int((windows or {}).get("samples_total") or 0) or 1
        where = "; ".join(f"{c['sensor']} {c['axis']}: {c['count']:,} "
                          f"({100.0 * c['count'] / total:.1f} %) at {c['value']:.6g}, "
                          f"{c['action']}" for c in clipped)
        checks.append({"check": "clipped", "severity": "warning",
                       "message": f"samples pinned at the sensor's full scale (clipping): "
                                  f"{where} (an axis clipped on more than "
                                  f"{100 * CLIP_DROP_FRACTION:g} % of its samples is left out, "
                                  "fewer clipped samples end their windows like NaN); record "
                                  "within the range (a larger full scale) for the full data"})
    return checks


def _unit_checks(report: dict[str, Any], windows: Mapping[str, Any] | None,
                 results: Mapping[str, AllanResult], config: AnalysisConfig
                 ) -> tuple[dict[str, Any] | None, list[dict[str, Any]]]:
    """The unit checks' block and findings (None, [] when there is nothing to check): the
    static accel mean and the fitted gyro white noise."""
    accel_mean = (windows or {}).get("accel_mean")
    gyro = Report.from_json(report).sensor("gyro")
    white = [ax.term("white_noise").value for ax in gyro] if gyro else None
    steps = [ax.evidence.quantization_step for ax in gyro] if gyro else None
    if accel_mean is None and white is None:
        return None, []
    block, found = unit_checks(accel_mean if "accel" in results else None, white,
                               gyro_step=steps,
                               accel_unit_given=config.accel_unit_given,
                               gyro_unit_given=config.gyro_unit_given)
    return block, list(found)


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


def evidence_block(ev: AxisEvidence, fit: Any, fit_range: Any) -> dict[str, Any]:
    """An axis's ``evidence`` block: the PSD's findings, N against the PSD floor, whether Q
    was kept out for want of a supporting step (:mod:`allan_ros.model.evidence_rules`)."""
    n = fit.terms["white_noise"]
    return {"psd": ev.to_dict(),
            "white_noise_check": white_check(ev, n.value, n.lo95, n.hi95, n.identifiable),
            "quantization_refused": bool(fit_range.quantization_refused),
            "stationarity": ev.stationarity,
            "tails": tails_note(ev)}


def tails_note(ev: AxisEvidence) -> dict[str, Any]:
    """The tails' verdict: heavy when more than 0.1 % of the first differences lie beyond 6
    robust sigma (a Gaussian puts 2e-9 there) or their excess kurtosis exceeds 1 (0 for a
    Gaussian, negative for lines), with the effect on N of clipping them. Evidence from a
    spectrum alone (the live analyzer's) has not seen the samples: the tails are not
    examined."""
    if not math.isfinite(ev.outlier_fraction):
        return {"heavy": None, "kurtosis": None, "outlier_fraction": None,
                "n_clipped_ratio": None,
                "note": "tails not examined (the live analyzer keeps no samples)"}
    heavy = ev.outlier_fraction > 1e-3 or (math.isfinite(ev.kurtosis) and ev.kurtosis > 1.0)
    ratio = ev.n_clipped_ratio
    effect = ("" if not math.isfinite(ratio) else
              f"; N is {100.0 * (1.0 / ratio - 1.0):+.1f} % against the record clipped at 6 "
              "robust sigma")
    return {"heavy": bool(heavy), "kurtosis": ev.kurtosis if math.isfinite(ev.kurtosis)
            else None, "outlier_fraction": ev.outlier_fraction,
            "n_clipped_ratio": ratio if math.isfinite(ratio) else None,
            "note": (f"heavy tails: {100 * ev.outlier_fraction:.2g} % of the samples' steps "
                     f"beyond 6 robust sigma, excess kurtosis {ev.kurtosis:.3g}{effect}"
                     if heavy else "tails Gaussian-like")}


#: The Kalibr imu.yaml keys of each sensor.
KALIBR_SENSOR_KEYS = {
    "gyro": ("gyroscope_noise_density", "gyroscope_random_walk"),
    "accel": ("accelerometer_noise_density", "accelerometer_random_walk"),
}


def _kalibr(fits: Mapping[str, list[Any]], imu: list[str], fs: float, config: AnalysisConfig,
            dead: Mapping[str, list[int]], floors: Mapping[str, list[float]] | None = None
            ) -> tuple[dict[str, Any], list[str], dict[str, Any]]:
    """The Kalibr block, its notes and each value's status
    (:func:`allan_ros.model.outputs.kalibr_block`); for a one-sensor IMU only that sensor's
    keys.

    ``kalibr_block`` computes each key from its own sensor's fits alone, so the present
    sensor's fits stand in for the absent one and the absent sensor's keys and notes are
    dropped: the values kept are those a full IMU with the same sensor would get.
    """
    gyro = fits.get("gyro") or fits[imu[0]]
    accel = fits.get("accel") or fits[imu[0]]
    kal = kalibr_block(gyro, accel, fs, rostopic=config.rostopic, mode=config.kalibr_mode,
                       exclude={s: dead[s] for s in imu}, psd_floors=floors)
    notes = list(kal.pop("notes", []) or [])
    status = dict(kal.pop("status", {}) or {})
    if len(imu) == 2:
        return kal, notes, status
    absent = "accel" if imu == ["gyro"] else "gyro"
    keys = KALIBR_SENSOR_KEYS[absent]
    for key in keys:
        del kal[key]
        status.pop(key, None)
    notes = [n for n in notes if not n.startswith(keys)]
    what = "accelerometer" if absent == "accel" else "gyroscope"
    notes.insert(0, f"{imu[0]}-only IMU: {' and '.join(keys)} are absent (the analysis had no "
                    f"{what} data); Kalibr needs them: add them from the {what}'s own record "
                    "or datasheet")
    return kal, notes, status
