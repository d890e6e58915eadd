"""The summary of an ``allan_offline`` run: one row per input and IMU (``summary.csv``, the
printed table). ``allan_fleet`` reads ``summary.csv`` back by these column names.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from allan_ros.offline.guards import escape_name

#: The unit of each value column of ``summary.csv``, by its short name.
VALUE_UNITS = {"gyro_N": "rad/s/sqrt(Hz)", "gyro_B": "rad/s", "gyro_K": "rad/s^2/sqrt(Hz)",
               "accel_N": "m/s^2/sqrt(Hz)", "accel_K": "m/s^3/sqrt(Hz)"}


def value_column(key: str) -> str:
    """The ``summary.csv`` column of a value, e.g. ``gyro_N [rad/s/sqrt(Hz)]``."""
    return f"{key} [{VALUE_UNITS[key]}]"


def interval_columns(key: str) -> tuple[str, str]:
    """The ``summary.csv`` columns of a value's 68.3 % interval (``*_lo68``, ``*_hi68``)."""
    return f"{key}_lo68 [{VALUE_UNITS[key]}]", f"{key}_hi68 [{VALUE_UNITS[key]}]"


#: the values whose 68.3 % interval summary.csv carries (the ones allan_fleet follows)
INTERVAL_KEYS = ("gyro_N", "gyro_B", "accel_N")

#: the unit of each sensor's Allan deviation (the white-test columns)
ADEV_UNITS = {"gyro": "rad/s", "accel": "m/s^2"}
WHITE_AXES = ("x", "y", "z")


def white_columns(sensor: str) -> tuple[str, ...]:
    """The ``summary.csv`` columns of a sensor's white-test row: its tau, then the Allan
    deviation and its EDF per axis (``gyro_white_tau [s]``, ``gyro_white_adev_x [rad/s]``,
    ``gyro_white_edf_x``, ...)."""
    unit = ADEV_UNITS[sensor]
    return (f"{sensor}_white_tau [s]",
            *(f"{sensor}_white_adev_{a} [{unit}]" for a in WHITE_AXES),
            *(f"{sensor}_white_edf_{a}" for a in WHITE_AXES))


SUMMARY_FIELDS = (
    "input", "topic", "samples", "rate_hz", "static_s",
    *(value_column(k) for k in VALUE_UNITS), "status",
    "start_time", *(c for k in INTERVAL_KEYS for c in interval_columns(k)),
    "upper_bounds", "stationarity", *white_columns("gyro"), *white_columns("accel"),
)
"""Columns of ``summary.csv`` (N white noise, B bias instability, K random walk, SI units).

After ``status`` (columns are only ever appended): ``start_time``, the earliest stamp of the
record in ISO 8601 UTC, and the 68.3 % interval of the N and B columns (the axis that gives the
value in ``--kalibr-mode max``; the axes' bounds combined as independent in ``mean``; empty where
the value is only an upper bound). ``allan_fleet`` reads them. ``upper_bounds``: the value
columns (short names, space-separated: ``gyro_B gyro_K accel_K``) that hold a 95 % upper bound
rather than an estimate, because the record does not identify the term on the axis that gives
the value (``max``) or on some axis (``mean``); ``gyro_B`` is then the bound over the axes,
else the value over the axes that identify B. The printed table marks those cells ``<``, as the
plot does. ``stationarity``: the halves/quarters test's verdict (:mod:`allan_ros.stationarity`)
with the smallest p-value over the axes, e.g. ``not stationary (p 7.3e-05: gyro z, accel x)``
(empty without the samples' evidence, the live analyzer's case); a record that is not
stationary also says so in ``status``. Last, per sensor, the **white-test row** of the
record's curves (:func:`white_row_cells`): the tau of the live monitor's white-noise test and,
per axis, the Allan deviation there with its EDF; ``allan_fleet`` tests the white noise N by
the monitor's F test on them.
"""
BOUND_MARK = "< "
"""How the printed table marks a 95 % upper bound (the plot's ``B < 1.4e-4``)."""
_SHORT = ("input", "topic", "samples", "rate_hz", "static_s", "gyro_N", "gyro_B", "gyro_K",
          "accel_N", "accel_K", "status")


def blank_row(display: str, topic: str, **values: Any) -> dict[str, Any]:
    """A summary row with every column empty but ``input``, ``topic`` and ``values``."""
    row: dict[str, Any] = dict.fromkeys(SUMMARY_FIELDS, "")
    row.update(input=display, topic=topic)
    for k, v in values.items():
        row[k] = v
    return row


def _agg(values: Sequence[float | None], mode: str) -> float | None:
    vals = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    if not vals:
        return None
    return max(vals) if mode == "max" else float(np.mean(vals))


def _holds_a_bound(terms: Sequence[Any], value: float, mode: str) -> bool:
    """True when the ``imu.yaml`` value aggregated over the axes' ``terms`` (term views) is
    not the aggregate of identified values alone: it then rests on a 95 % upper bound."""
    ident = _agg([t.value for t in terms if t.identifiable], mode)
    return ident is None or not math.isclose(ident, value, rel_tol=1e-9)


def summary_row(report: Mapping[str, Any], display: str, topic: str) -> dict[str, Any]:
    """One summary row from a report: white noise N and random walk K as in ``imu.yaml``,
    bias instability B over the axes by the Kalibr mode (identifiable values only), the
    intervals of N and B and the record's start time (see :data:`SUMMARY_FIELDS`)."""
    from allan_ros.report.types import as_report
    from allan_ros.report.write import axes_interval68, fit_misfits, start_time_iso

    rep = as_report(report)
    win = rep.windows
    mode = report.get("analysis", {}).get("kalibr_mode", "max")
    kal = rep.kalibr or {}
    row = blank_row(display, topic, samples=report.get("input", {}).get("message_count", ""),
                    rate_hz=rep.sample_rate_hz, static_s=win.get("static_time_s"),
                    start_time=start_time_iso(report))
    bounds: list[str] = []
    gyro = rep.sensor("gyro")
    if gyro:
        all_b = [ax.term("bias_instability") for ax in gyro]
        ident = [b for b in all_b if b.identifiable]
        row["gyro_B [rad/s]"] = _agg([b.value for b in ident], mode)
        row["gyro_B_lo68 [rad/s]"], row["gyro_B_hi68 [rad/s]"] = axes_interval68(
            ident, row["gyro_B [rad/s]"], mode)
        if not ident:      # no axis identifies B: its bound, marked as one
            row["gyro_B [rad/s]"] = _agg([b.hi95 for b in all_b], mode)
            if row["gyro_B [rad/s]"] is not None:
                bounds.append("gyro_B")
    for column, key, sensor, term in (
            ("gyro_N [rad/s/sqrt(Hz)]", "gyroscope_noise_density", "gyro", "white_noise"),
            ("gyro_K [rad/s^2/sqrt(Hz)]", "gyroscope_random_walk", "gyro", "random_walk"),
            ("accel_N [m/s^2/sqrt(Hz)]", "accelerometer_noise_density", "accel", "white_noise"),
            ("accel_K [m/s^3/sqrt(Hz)]", "accelerometer_random_walk", "accel", "random_walk")):
        row[column] = kal.get(key)
        block = rep.sensor(sensor)
        if block and row[column] is not None and _holds_a_bound(
                [ax.term(term) for ax in block], float(row[column]), mode):
            bounds.append(column.split(" ")[0])
    row["upper_bounds"] = " ".join(bounds)
    for sensor, unit in (("gyro", "rad/s/sqrt(Hz)"), ("accel", "m/s^2/sqrt(Hz)")):
        block = rep.sensor(sensor)
        if block:
            wn = [ax.term("white_noise") for ax in block]
            lo, hi = axes_interval68(wn, row[f"{sensor}_N [{unit}]"], mode)
            row[f"{sensor}_N_lo68 [{unit}]"], row[f"{sensor}_N_hi68 [{unit}]"] = lo, hi
    lost = report.get("input", {}).get("lost") or []
    misfit = fit_misfits(rep)
    row["stationarity"] = stationarity_cell(report)
    for sensor in ADEV_UNITS:
        row.update(white_row_cells(report, sensor))
    status = [f"partial: {len(lost)} lost-data note(s)"] if lost else []
    if row["stationarity"].startswith("not"):
        status.append(row["stationarity"])
    if misfit:
        status.append("misfit: " + ", ".join(m.split(":")[0] for m in misfit))
    flagged = [c.code for c in rep.checks]
    if flagged:
        status.append("checks: " + ", ".join(dict.fromkeys(flagged)))
    row["status"] = "; ".join(status) or "ok"
    return row


def white_row_cells(report: Mapping[str, Any], sensor: str) -> dict[str, float]:
    """The white-test columns (:func:`white_columns`) of one sensor of a report: the curve
    row at the live monitor's white-test tau (:func:`allan_ros.monitor.white_m` at the
    record's rate, past the gyro's low-pass when the report states it), read as
    :meth:`allan_ros.monitor.Baseline.from_report` reads a baseline. Empty when the sensor has
    no three-axis curve that reaches that tau."""
    from allan_ros.monitor.blocks import white_m
    from allan_ros.monitor.change import white_row

    fs = report.get("sample_rate_hz")
    axes = ((report.get("sensors") or {}).get(sensor) or {}).get("axes") or {}
    if not fs or tuple(axes) != WHITE_AXES:
        return {}
    lowpass = (report.get("analysis") or {}).get("gyro_lowpass_hz") if sensor == "gyro" else None
    m, dev, edf = white_row(axes, float(fs), white_m(float(fs), lowpass))
    if not m:
        return {}
    cols = white_columns(sensor)
    return {cols[0]: m / float(fs), **dict(zip(cols[1:4], map(float, dev))),
            **dict(zip(cols[4:], map(float, edf)))}


def stationarity_cell(report: Mapping[str, Any]) -> str:
    """The stationarity verdict over the axes with the smallest p-value: ``stationary (p
    0.24)`` or ``not stationary (p 7.3e-05: gyro z, accel x)`` naming the axes that fail;
    empty where no axis carries the test."""
    tests = []
    for sensor, block in (report.get("sensors") or {}).items():
        for ax, d in (block.get("axes") or {}).items():
            st = (d.get("evidence") or {}).get("stationarity") or {}
            if st.get("p_value") is not None:
                tests.append((float(st["p_value"]), st.get("verdict"), f"{sensor} {ax}"))
    if not tests:
        return ""
    p_min = min(t[0] for t in tests)
    failing = [name for _, verdict, name in tests if verdict == "not stationary"]
    if failing:
        return f"not stationary (p {p_min:.2g}: {', '.join(failing)})"
    return f"stationary (p {p_min:.2g})"


def _cell(v: Any) -> str:
    if v is None or v == "":
        return ""
    if isinstance(v, float):
        if not math.isfinite(v):
            return ""
        if 1e3 <= abs(v) < 1e7:          # seconds, sample counts, rates: no 1.998e+04
            return f"{v:.0f}"
        return f"{v:.4g}" if 1e-2 <= abs(v) < 1e3 else f"{v:.3e}"
    return escape_name(str(v))


def summary_csv(rows: Sequence[Mapping[str, Any]]) -> str:
    """``summary.csv`` text (full float precision; non-UTF-8 names escaped)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(SUMMARY_FIELDS)
    for r in rows:
        w.writerow(["" if r.get(k) is None else (repr(r[k]) if isinstance(r[k], float)
                                                  else escape_name(str(r[k])))
                    for k in SUMMARY_FIELDS])
    return buf.getvalue()


def format_table(rows: Sequence[Mapping[str, Any]]) -> str:
    """The summary as an aligned text table (N, B, K in SI units as in summary.csv; a 95 %
    upper bound marked ``< ``, see ``upper_bounds`` in :data:`SUMMARY_FIELDS`)."""
    shown = SUMMARY_FIELDS[:len(_SHORT)]

    def cells_of(r: Mapping[str, Any]) -> list[str]:
        bound = set(str(r.get("upper_bounds") or "").split())
        return [(BOUND_MARK if short in bound else "") + _cell(r.get(k))
                for k, short in zip(shown, _SHORT)]

    cells = [list(_SHORT)] + [cells_of(r) for r in rows]
    widths = [max(len(c[i]) for c in cells) for i in range(len(_SHORT) - 1)]
    lines = []
    for c in cells:
        lines.append("  ".join(x.ljust(w) for x, w in zip(c, widths)) + "  " + c[-1])
    lines.append("units: N gyro rad/s/sqrt(Hz), accel m/s^2/sqrt(Hz); B rad/s; K gyro "
                 "rad/s^2/sqrt(Hz), accel m/s^3/sqrt(Hz)")
    if any(r.get("upper_bounds") for r in rows):
        lines.append(f"{BOUND_MARK.strip()}: a 95 % upper bound (the record does not identify "
                     "the term; report.json record_advice says how much longer to record)")
    return "\n".join(lines)


__all__ = ["BOUND_MARK", "INTERVAL_KEYS", "SUMMARY_FIELDS", "VALUE_UNITS", "format_table",
           "interval_columns", "stationarity_cell", "summary_csv", "summary_row",
           "value_column"]
