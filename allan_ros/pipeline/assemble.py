"""The report assembler: every entry point's report (schema 1) is built here, once.

The offline analysis (:func:`pipeline.analysis.analyze` and ``analyze_columns``),
``allan_offline`` (its monitor and temperature blocks, its CSV notes), the live analyzer's
worker (:func:`pipeline.live_worker.fit`), the demo and the API all call :func:`build_report`
with the fitted curves and a :class:`ReportExtras` of what else they know; nothing adds to a
report after it is built, so live and offline reports cannot differ in shape.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from allan_ros import __version__
from allan_ros.allan.result import AllanResult
from allan_ros.model.evidence_rules import white_check
from allan_ros.model.fit_range import fit_in_range
from allan_ros.model.outputs import axis_fit_to_dict, discrete_time, kalibr_block
from allan_ros.model.psd_evidence import AxisEvidence
from allan_ros.pipeline.analysis_config import AnalysisConfig
from allan_ros.pipeline.checks import (
    ACCEL_MAX_M_S2,
    GYRO_MAX_RAD_S,
    SPREAD_FACTOR,
    dead_axes,
    result_checks,
    unit_checks,
)
from allan_ros.pipeline.clipping import CLIP_DROP_FRACTION
from allan_ros.pipeline.long_tau import LongCurves
from allan_ros.pipeline.stationarity import bound_long_terms
from allan_ros.pipeline.window_summary import WindowSummary, as_window_dict
from allan_ros.report.types import AXES, Sensor
from allan_ros.report.write import SCHEMA_VERSION

__all__ = ["KALIBR_SENSOR_KEYS", "UNITS", "ReportExtras", "build_report", "evidence_block",
           "tails_note"]

UNITS = {"gyro": "rad/s", "accel": "m/s^2"}

#: the analysis method of an IMU report (``analysis.method``)
IMU_METHOD = ("overlapping Allan deviation of the integrated rate, pooled over static windows "
              "(NIST SP 1065 eq. 11; IEEE Std 952 model fit)")


@dataclass(frozen=True)
class ReportExtras:
    """What an entry point knows beside the curves, handed to :func:`build_report` before the
    report is built.

    Attributes
    ----------
    method : str or None
        ``analysis.method`` in place of the IMU one (generic columns).
    partial_axes : mapping
        The axes analysed of a sensor that has fewer than three (``input.partial_axes`` and a
        Kalibr note say so).
    stamps : mapping or None
        ``input.stamps``, :func:`pipeline.analysis.stamp_check`; its ``note`` becomes a
        ``rounded_stamps`` warning.
    robust : mapping or None
        ``analysis.robust`` (:func:`pipeline.analysis.robust_samples`).
    long_curves : LongCurves or None
        Each axis's ``long_curves`` and ``analysis.long_kinds``.
    started : float or None
        :func:`time.perf_counter` when the analysis started: ``analysis.compute_time_s``.
    blocks : mapping
        Top-level blocks of other stages: the monitor's ``monitor`` and ``temperature``.
    kalibr_notes : sequence of str
        imu.yaml notes after the analysis' own (where there is a Kalibr block).
    """

    method: str | None = None
    partial_axes: Mapping[str, Sequence[str]] = field(default_factory=dict)
    stamps: Mapping[str, Any] | None = None
    robust: Mapping[str, Any] | None = None
    long_curves: LongCurves | None = None
    started: float | None = None
    blocks: Mapping[str, Any] = field(default_factory=dict)
    kalibr_notes: Sequence[str] = ()


def build_report(results: Mapping[str, AllanResult], *, config: AnalysisConfig,
                 windows: WindowSummary | Mapping[str, Any] | None = None,
                 input_meta: Mapping[str, Any] | None = None,
                 units: Mapping[str, str] | None = None,
                 axis_names: Mapping[str, Sequence[str]] | None = None,
                 evidence: Mapping[str, Sequence[AxisEvidence]] | None = None,
                 extras: ReportExtras | None = None) -> dict[str, Any]:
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
    uses the curve alone. ``extras``: what the entry point adds (:class:`ReportExtras`).
    """
    extras = extras or ReportExtras()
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
    report = _report_skeleton(fs, windows, input_meta, config, sensors, extras.method)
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
    unit_block, found = _unit_checks(sensors, windows, results, config)
    if unit_block is not None:
        report["input"]["unit_checks"] = unit_block
        checks.extend(found)
    report["input"]["checks"] = checks
    _add_extras(report, extras, windows)
    return report


def _add_extras(report: dict[str, Any], extras: ReportExtras,
                windows: Mapping[str, Any] | None) -> None:
    """The entry point's part of the report under construction (:class:`ReportExtras`)."""
    if extras.partial_axes:
        said = "; ".join(f"{s} axes {', '.join(a)} only" for s, a in extras.partial_axes.items())
        why = ("the other axes are clipped: input.checks" if (windows or {}).get("clipped")
               else "no other axis was measured")
        report["input"]["partial_axes"] = {s: list(a) for s, a in extras.partial_axes.items()}
        if report.get("kalibr"):
            report.setdefault("kalibr_notes", []).append(
                f"the analysis has {said}: the values are those axes' ({why})")
    if extras.stamps is not None:
        report["input"]["stamps"] = dict(extras.stamps)
        if extras.stamps["note"]:
            report["input"].setdefault("checks", []).append(
                {"check": "rounded_stamps", "severity": "warning",
                 "message": extras.stamps["note"]})
    if extras.robust is not None:
        report["analysis"]["robust"] = dict(extras.robust)
    if extras.long_curves is not None:
        for sensor, columns in extras.long_curves.axes.items():
            for axis, curves in zip(report["sensors"][sensor]["axes"].values(), columns):
                axis["long_curves"] = dict(curves)
        report["analysis"]["long_kinds"] = dict(extras.long_curves.block)
    if extras.started is not None:
        report["analysis"]["compute_time_s"] = time.perf_counter() - extras.started
    report.update(extras.blocks)
    if extras.kalibr_notes and "kalibr" in report:
        report.setdefault("kalibr_notes", []).extend(extras.kalibr_notes)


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
                     sensors: dict[str, Any], method: str | None) -> dict[str, Any]:
    """The report's fixed part: schema, generator, rate, duration, input, analysis, sensors."""
    return {
        "schema": SCHEMA_VERSION,
        "generator": f"allan_ros {__version__}",
        "sample_rate_hz": fs,
        "duration_s": (windows or {}).get("static_time_s"),
        "input": dict(input_meta or {}),
        "analysis": {
            "method": method or IMU_METHOD,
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


def _unit_checks(sensors: Mapping[str, Any], windows: Mapping[str, Any] | None,
                 results: Mapping[str, AllanResult], config: AnalysisConfig
                 ) -> tuple[dict[str, Any] | None, list[dict[str, Any]]]:
    """The unit checks' block and findings (None, [] when there is nothing to check): the
    static accel mean and the fitted gyro white noise."""
    accel_mean = (windows or {}).get("accel_mean")
    block = sensors.get("gyro")
    gyro = Sensor("gyro", block) if block else None
    white = [ax.term("white_noise").value for ax in gyro] if gyro else None
    steps = [ax.evidence.quantization_step for ax in gyro] if gyro else None
    if accel_mean is None and white is None:
        return None, []
    block, found = unit_checks(accel_mean if "accel" in results else None, white,
                               gyro_step=steps,
                               accel_unit_given=config.accel_unit_given,
                               gyro_unit_given=config.gyro_unit_given)
    return block, list(found)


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
