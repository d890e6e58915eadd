"""The analysis report (schema 1) and its writers: ``imu.yaml``, ``report.json``, ``allan.csv``.

Every file is written atomically: the text goes to a temporary file in the same directory, is
flushed and fsync'ed, then renamed over the target (``os.replace`` is atomic on POSIX), so a
crash or a kill mid-save leaves either the old file or the new one, never half a file. A set
(:func:`write_outputs`) is written whole into a temporary folder first and then renamed in,
so a full disk mid-write leaves the previous set, never a mix of two runs.

Output names never come from the input: topic names and frame ids are reduced to a safe slug
(:func:`safe_name`) and every path is checked to stay inside the output directory
(:func:`safe_join`).

Report schema 1 (``report.json``; scripts rely on it, new keys may be added, none removed)::

    schema: 1
    generator: "allan_ros <version>"
    sample_rate_hz: float            # rate the analysis used [Hz]
    duration_s: float                # span of the accepted samples [s]
    input: {...}                     # file, topic, storage, message_count, timing, lost, ...
    analysis: {...}                  # confidence, taus, static windows, samples used, ...
    kalibr: {accelerometer_noise_density, accelerometer_random_walk, gyroscope_noise_density,
             gyroscope_random_walk, update_rate, rostopic}   # same values as imu.yaml
    kalibr_notes: [str]              # imu.yaml's NOTE lines (the mode's rule first)
    kalibr_status: {<noise key>: {status: "identified" | "PSD floor" | "95 % bound", axis,
                    fit, capped, model, text}}    # what each value is (imu.yaml's comment)
                                     # (gyro-only / accel-only IMU: that sensor's keys only)
    sensors:
      gyro | accel | data:
        unit: "rad/s" | "m/s^2" | ...
        axes:
          x | y | z | c0 ...:
            curve: {tau, dev, lo, hi, n, edf}          # lists; lo/hi = confidence bounds
            terms: {quantization, white_noise, bias_instability, random_walk, rate_ramp:
                    {value, estimate, lo68, hi68, lo95, hi95, unit, identifiable, method,
                     status, ceiling, ceiling_tau_s, capped},
                    gauss_markov: {the same keys for sigma (value None when not in the
                    model), correlation_time_s: {value, estimate, lo68, hi68, lo95, hi95,
                    unit}, statistic, threshold},
                    sinusoid: {the same keys for the amplitude, frequency_hz: {...},
                    statistic, threshold}}
                                     # estimate: the ML value (the fitted curve) even where
                                     # value is an upper bound
            readoffs, short_tau_slope, record_advice, datasheet_units, discrete_time
            fit: {deviance, dof, chi2_per_dof, p_value, status: "ok" | "misfit",
                  interval_scale, tau_min_s, tau_max_s, points, tau_b_s, ...}
"""

from __future__ import annotations

import csv
import datetime as dt
import io
import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from allan_ros.report.files import (
    atomic_write_bytes,
    atomic_write_text,
    safe_join,
    safe_name,
)
from allan_ros.report.kalibr import KALIBR_KEYS, kalibr_yaml
from allan_ros.report.output_set import swap_in
from allan_ros.report.types import Report, TermValue, as_report, as_term

SCHEMA_VERSION = 1

# written here, defined beside their kin (file safety in files, the Kalibr text in kalibr)
__all__ = ["KALIBR_KEYS", "SCHEMA_VERSION", "atomic_write_bytes", "atomic_write_text",
           "axes_interval68", "curves_csv", "fit_misfits", "kalibr_yaml", "report_json",
           "safe_join", "safe_name", "start_time_iso", "to_jsonable", "write_outputs"]

def to_jsonable(obj: Any) -> Any:
    """Convert numpy types and non-finite floats into strict JSON values (NaN/inf -> null)."""
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        value = float(obj)
        return value if math.isfinite(value) else None
    return obj


def fit_misfits(report: Report | Mapping[str, Any]) -> list[str]:
    """One line per axis whose noise-model fit is a misfit (the model does not explain the
    curve: its intervals are widened, the values are to be read with care), e.g.
    ``'gyro x: noise model misfit (chi2/dof 14.2, p 3e-06), intervals widened about x3.8'``."""
    out = []
    for sensor in as_report(report).sensors.values():
        for ax in sensor:
            fit = ax.fit
            if not fit.misfit:
                continue
            out.append(f"{sensor.name} {ax.name}: noise model misfit (chi2/dof "
                       f"{_num(fit.chi2_per_dof, '.1f')}, p {_num(fit.p_value, '.1g')}), "
                       f"intervals widened about x{_num(fit.interval_scale ** 0.5, '.1f')}"
                       + _misfit_where(ax.raw))
    return out


def _misfit_where(axis: Mapping[str, Any]) -> str:
    """Why an axis misfits, in the curve's words: where its deviation leaves the fitted model
    most (the largest standardised residual ``ln(AVAR / model) / sqrt(2 / edf)`` in the fit
    range, with the run of same-sign residuals around it), e.g. ``'; the curve lies 12 %
    above the model at 2.1-8.4 s (a hump, a line or a drift the model lacks)'``; '' without a
    curve."""
    from allan_ros.report.model_curve import fitted_avar

    curve, fit = axis.get("curve") or {}, axis.get("fit") or {}
    try:
        tau, dev, edf = (np.asarray(curve[k], dtype=np.float64) for k in ("tau", "dev", "edf"))
    except (KeyError, TypeError, ValueError):
        return ""
    lo = float(fit.get("tau_min_s") or 0.0)
    hi = float(fit.get("tau_max_s") or math.inf)
    sel = (np.isfinite(tau) & np.isfinite(dev) & (dev > 0) & np.isfinite(edf) & (edf > 0)
           & (tau >= lo * (1 - 1e-9)) & (tau <= hi * (1 + 1e-9)))
    if np.count_nonzero(sel) < 2:
        return ""
    tau, dev, edf = tau[sel], dev[sel], edf[sel]
    model = fitted_avar(axis.get("terms") or {}, tau)
    if not np.all(np.isfinite(model) & (model > 0)):
        return ""
    r = np.log(dev * dev / model)
    z = r / np.sqrt(2.0 / edf)
    k = int(np.argmax(np.abs(z)))
    a = b = k
    while a > 0 and np.sign(r[a - 1]) == np.sign(r[k]) and abs(z[a - 1]) > 1.0:
        a -= 1
    while b < r.size - 1 and np.sign(r[b + 1]) == np.sign(r[k]) and abs(z[b + 1]) > 1.0:
        b += 1
    pct = abs(math.expm1(0.5 * float(r[k]))) * 100.0      # in deviation
    where = (f"at {tau[a]:.3g}-{tau[b]:.3g} s" if b > a else f"at {tau[k]:.3g} s")
    above = bool(r[k] > 0)
    if tau[a] >= tau[-1] / 10.0:        # the last decade: few terms, the slow terms' region
        hint = ("a drift or a wander beyond the model's random walk and ramp" if above else
                "the longest taus fall below the random walk or ramp fitted there")
    elif tau[b] <= 10.0 * tau[0]:       # the first decade fitted: the sensor's fast side
        hint = ("a line or a hump the model lacks" if above else
                "a filter's skirt or a notch the model lacks")
    else:
        hint = ("a hump (a Gauss-Markov process) or a line the model lacks" if above else
                "a dip the model lacks")
    return f"; the curve lies {pct:.2g} % {'above' if above else 'below'} the model {where} " \
           f"({hint})"


def axes_interval68(terms: Sequence[TermValue | Mapping[str, Any]], value: Any, mode: str
                    ) -> tuple[float | None, float | None]:
    """The 68.3 % interval of a summary value aggregated over the axes' ``terms`` (term views
    or term data).

    ``max``: the bounds of the (identified) axis whose value it is. ``mean``: the mean of the
    axes' bounds' distances, combined as independent (root sum of squares / n). (None, None)
    when the value is not an aggregate of identified axes (e.g. a 95 % upper bound).
    """
    views = [as_term(t) for t in terms]
    if value is None or not views or not all(t.identifiable for t in views):
        return None, None
    vals, lo, hi = ([getattr(t, k) for t in views] for k in ("value", "lo68", "hi68"))
    if any(x is None for x in (*vals, *lo, *hi)):
        return None, None
    v = float(value)
    if mode == "max":
        k = int(np.argmax(vals))
        return (lo[k], hi[k]) if vals[k] == v else (None, None)
    n = len(vals)
    if not math.isclose(float(np.mean(vals)), v, rel_tol=1e-12):
        return None, None
    down = math.sqrt(sum((a - b) ** 2 for a, b in zip(vals, lo))) / n
    up = math.sqrt(sum((b - a) ** 2 for a, b in zip(vals, hi))) / n
    return v - down, v + up


def start_time_iso(report: Mapping[str, Any]) -> str:
    """The earliest stamp of the record as ISO 8601 UTC ('' when unknown)."""
    t = (report.get("input", {}).get("timing") or {}).get("start_s")
    if t is None or not math.isfinite(float(t)):
        return ""
    try:
        when = dt.datetime.fromtimestamp(float(t), tz=dt.timezone.utc)
    except (OverflowError, OSError, ValueError):
        return ""
    return when.isoformat(timespec="milliseconds").replace("+00:00", "Z")


def _num(v: Any, spec: str) -> str:
    return "?" if v is None else format(float(v), spec)


def report_json(report: Mapping[str, Any]) -> str:
    """The report as strict JSON text (``allow_nan=False``: NaN would break other parsers)."""
    return json.dumps(to_jsonable(report), indent=2, allow_nan=False) + "\n"


def curves_csv(report: Report | Mapping[str, Any]) -> str:
    """``allan.csv``: one row per sensor, axis and tau: tau, dev, lower, upper, n, edf."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["sensor", "axis", "unit", "tau_s", "dev", "lower", "upper", "n", "edf"])
    for sensor in as_report(report).sensors.values():
        for ax in sensor:
            c = ax.curve
            for row in zip(*(c.column(k) for k in ("tau", "dev", "lo", "hi", "n", "edf"))):
                writer.writerow([sensor.name, ax.name, sensor.unit]
                                + ["" if v is None else _fmt(v) for v in row])
    return buf.getvalue()


def _fmt(v: Any) -> str:
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    f = float(v)
    return repr(f) if math.isfinite(f) else ""


_SET = ("imu.yaml", "report.json", "allan.csv", "allan.png")
"""The files of one output set (with a prefix: ``<prefix>_imu.yaml`` ...)."""


def write_outputs(report: Mapping[str, Any], out_dir: str | os.PathLike[str], *,
                  prefix: str = "", plot: bool = True,
                  exports: Sequence[str] = ("kalibr",)) -> dict[str, Path]:
    """Write ``imu.yaml`` (when the report has a Kalibr block), ``report.json``, ``allan.csv``
    and, when matplotlib is installed and ``plot`` is true, ``allan.png`` as one set.

    The whole set is first written into a temporary folder inside ``out_dir`` (each file
    fsync'ed); only when every file is on disk are they renamed over the previous set, and
    files of the previous set that the new one lacks (an ``allan.png`` after ``--no-plot``,
    an ``imu.yaml`` of an IMU report) are removed. A full disk or any error while writing
    leaves the previous set untouched; renames need no space, so what remains is the
    moment of the renames themselves. Writers of one set in one folder take turns under a
    lock, each with its own staging folder (:func:`report.output_set.swap_in`). ``prefix``
    (passed through :func:`safe_name`) distinguishes several IMUs of one input in the same
    directory. ``exports`` names the consumers' files of the set
    (:data:`report.exports.EXPORTS`; ``kalibr`` is ``imu.yaml``, the default); an export the
    set no longer has is removed with the rest. Returns the written paths by kind.
    """
    from allan_ros.report import exports as exports_mod

    names = exports_mod.parse_exports(exports)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    pre = f"{safe_name(prefix)}_" if prefix else ""
    contents: dict[str, bytes] = {}
    kalibr = report.get("kalibr")
    if kalibr and "kalibr" in names:
        contents["imu.yaml"] = kalibr_yaml(kalibr, report.get("kalibr_notes"),
                                          report.get("kalibr_status")).encode("utf-8")
    contents.update(exports_mod.export_files(report, [n for n in names if n != "kalibr"]))
    contents["report.json"] = report_json(report).encode("utf-8")
    contents["allan.csv"] = curves_csv(report).encode("utf-8")
    if plot:
        from allan_ros.report import plot as plot_mod

        png = plot_mod.render_png(report)
        if png is not None:
            contents["allan.png"] = png
    kinds = (*_SET, *(f for f in exports_mod.EXPORT_FILES.values() if f not in _SET))
    targets = {kind: safe_join(out, f"{pre}{kind}") for kind in kinds}
    return swap_in(targets["report.json"].parent, pre, contents, targets)
