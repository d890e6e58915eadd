"""Noise trends across a fleet: which IMUs are degrading? (the numeric core of ``allan_fleet``).

Input: the rows of ``allan_offline``'s ``summary.csv`` (one per recording and IMU topic), each
with the white noise N and bias instability B of the record and their 68.3 % intervals and the
white-test rows, placed in the fleet (IMU and date) by :mod:`allan_ros.offline.fleet_rows`.

* **The test of the white noise N** (gyro and accelerometer) is the live monitor's
  (:mod:`allan_ros.monitor.change`): an F test of the Allan variance at the monitor's
  white-test tau, per axis. A record's variance there is ``sigma^2 chi2(nu) / nu`` with
  ``nu`` its Greenhall EDF (summary.csv's ``*_white_*`` columns); the records of a date and
  then the dates of the history are pooled with their EDFs as weights (``sum(nu v) /
  sum(nu)`` on ``sum(nu)`` degrees of freedom, the pooled variance of independent
  estimates), and the latest date's variance over the history's is ``F(nu_l, nu_h)`` under
  "no change". The axis with the smallest two-sided p-value speaks for the sensor, its p
  times the number of axes (Bonferroni); the factor on the history is ``sqrt(ratio)`` with
  the exact F interval (95 %). ``scatter`` enters as a log-variance ``4 ln(1 + scatter)^2``
  per date added to ``2 / nu`` (Satterthwaite: ``nu' = 2 / (2 / nu + 4 ln(1 + scatter)^2)``).
  Rows without the white-test columns (summaries of older versions), or whose tau differs
  from the history's by more than 1 %, fall back to the test below.
* **The test of the other terms** (bias instability B; N without white-test columns), in log
  space (the intervals are close to symmetric there): a record's standard error is half the
  width of its 68.3 % interval, ``s = (ln hi68 - ln lo68) / 2``; the history (every date
  before the latest) is pooled with inverse-variance weights, ``x_h = sum(w x) / sum(w)``,
  ``s_h = 1 / sqrt(sum(w))``, ``w = 1 / s^2``; the latest date is compared with it by
  ``z = (x_latest - x_h) / sqrt(s_latest^2 + s_h^2)``, two-sided ``p = 2 (1 - Phi(|z|))``.
* Over all the tests of a run (IMUs x terms) Holm's step-down procedure keeps the
  family-wise false-alarm rate at ``alpha`` (default 1 %): a healthy fleet has every IMU
  inside with probability >= 99 %, whatever its size. ``scatter`` (a fraction) adds a
  day-to-day variation that the records' own intervals do not contain (temperature,
  mounting) in quadrature to every date; the history's chi-square p-value (``history_p``:
  are the earlier dates consistent with one value?) tells when that is needed.

No ROS, no printing, no files: :mod:`allan_ros.offline.fleet` reads and writes.
"""

from __future__ import annotations

import datetime as dt
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from scipy import stats

from allan_ros.monitor.change import f_interval, f_test
from allan_ros.offline.summary import (
    INTERVAL_KEYS,
    VALUE_UNITS,
    interval_columns,
    value_column,
)


@dataclass(frozen=True)
class Term:
    """A summary quantity that is followed over time (its summary.csv columns, its unit)."""

    key: str
    column: str
    lo: str
    hi: str
    unit: str
    label: str


_LABELS = {"gyro_N": "gyro white noise N", "gyro_B": "gyro bias instability B",
           "accel_N": "accel white noise N"}
TERMS: tuple[Term, ...] = tuple(
    Term(k, value_column(k), *interval_columns(k), VALUE_UNITS[k], _LABELS[k])
    for k in INTERVAL_KEYS)
"""The followed terms: white noise N of both sensors, bias instability B of the gyro."""

# ---------------------------------------------------------------------------------------------
# estimates


def log_sigma(value: float, lo68: float | None, hi68: float | None) -> float | None:
    """Standard error of ``ln(value)`` from a 68.3 % interval (None when there is none).

    Half the interval's width in log space; only the upper half when the lower bound is 0.
    """
    if not (value > 0 and math.isfinite(value)) or hi68 is None or not hi68 > value:
        return None
    if lo68 is not None and 0 < lo68 < value:
        return (math.log(hi68) - math.log(lo68)) / 2.0
    return math.log(hi68 / value)


@dataclass(frozen=True)
class Estimate:
    """A positive estimate ``value`` with its 68.3 % interval; ``records`` pooled into it."""

    value: float
    lo68: float | None = None
    hi68: float | None = None
    records: int = 1

    @property
    def sigma(self) -> float | None:
        """Standard error of ln(value), or None (no interval)."""
        return log_sigma(self.value, self.lo68, self.hi68)


def _from_log(x: float, s: float, records: int) -> Estimate:
    return Estimate(math.exp(x), math.exp(x - s), math.exp(x + s), records)


def pool(estimates: Sequence[Estimate], scatter: float = 0.0) -> tuple[Estimate, float | None]:
    """Inverse-variance mean in log space of ``estimates`` (those with an interval), and the
    chi-square p-value of their consistency with one value (None for fewer than two).

    ``scatter``: a relative extra variation per estimate, added in quadrature
    (``s^2 + ln(1 + scatter)^2``). Estimates without an interval are used only when none has
    one (geometric mean, no interval).
    """
    with_s = [(math.log(e.value), e.sigma) for e in estimates if e.sigma is not None]
    n = sum(e.records for e in estimates)
    if not with_s:
        x = sum(math.log(e.value) for e in estimates) / len(estimates)
        return Estimate(math.exp(x), None, None, n), None
    extra = math.log1p(scatter) ** 2
    w = [1.0 / (s * s + extra) for _x, s in with_s]
    sw = sum(w)
    xm = sum(wi * x for wi, (x, _s) in zip(w, with_s)) / sw
    p = None
    if len(with_s) >= 2:
        chi2 = sum(wi * (x - xm) ** 2 for wi, (x, _s) in zip(w, with_s))
        p = float(stats.chi2.sf(chi2, len(with_s) - 1))
    return _from_log(xm, 1.0 / math.sqrt(sw), n), p


@dataclass(frozen=True)
class White:
    """One sensor's white-test row of a record (or of pooled records): ``tau_s`` [s] the
    live monitor's white-test tau, per axis the Allan variance ``avar`` there [unit^2] and
    its ``edf``; ``records`` pooled into it."""

    tau_s: float
    avar: tuple[float, ...]
    edf: tuple[float, ...]
    records: int = 1


#: the sensor whose white-test row tests a term
WHITE_OF = {"gyro_N": "gyro", "accel_N": "accel"}
#: how far the white-test taus of two records may differ and still be pooled (relative)
TAU_MATCH = 0.01


def _same_row(a: White, b: White) -> bool:
    """Whether two white-test rows have the same axes and taus within :data:`TAU_MATCH`."""
    return len(a.avar) == len(b.avar) and abs(a.tau_s / b.tau_s - 1.0) <= TAU_MATCH


def _deflate(w: White, extra: float) -> White:
    """``w`` with a log-variance ``extra`` per axis added to ``2 / nu`` (Satterthwaite)."""
    if not extra:
        return w
    return White(w.tau_s, w.avar, tuple(2.0 / (2.0 / e + extra) for e in w.edf),
                 w.records)


def pool_white(items: Sequence[White], extra: float = 0.0) -> White | None:
    """EDF-weighted pool of white-test rows at one tau (module docstring), each first given
    the log-variance ``extra`` of the AVAR (``4 ln(1 + scatter)^2``); None when the rows'
    taus or axes differ."""
    if not items:
        return None
    items = [_deflate(w, extra) for w in items]
    if not all(_same_row(w, items[0]) for w in items):
        return None
    tau, axes = items[0].tau_s, len(items[0].avar)
    nu = [sum(w.edf[a] for w in items) for a in range(axes)]
    avar = [sum(w.edf[a] * w.avar[a] for w in items) / nu[a] for a in range(axes)]
    return White(tau, tuple(avar), tuple(nu), sum(w.records for w in items))


def white_test(latest: White, history: White, confidence: float = 0.95
               ) -> tuple[float, str, float, tuple[float, float]] | None:
    """The F test of ``latest`` against ``history`` (module docstring): ``(p, axis, factor,
    interval)`` with ``p`` Bonferroni-corrected over the axes and the white-noise factor's
    exact F interval at ``confidence``; None when the taus or axes differ."""
    if not _same_row(latest, history):
        return None
    best: tuple[float, int, float] | None = None
    for a, (vl, vh) in enumerate(zip(latest.avar, history.avar)):
        ratio = vl / vh
        pa = f_test(ratio, latest.edf[a], history.edf[a])
        if best is None or pa < best[0]:
            best = (pa, a, ratio)
    assert best is not None
    pa, a, ratio = best
    lo, hi = f_interval(ratio, latest.edf[a], history.edf[a], confidence)
    axis = "xyz"[a] if len(latest.avar) == 3 else str(a)
    return min(1.0, pa * len(latest.avar)), axis, math.sqrt(ratio), (math.sqrt(lo),
                                                                       math.sqrt(hi))


# ---------------------------------------------------------------------------------------------
# records


@dataclass(frozen=True)
class Record:
    """One summary row placed in the fleet: IMU (device, topic), date, the term estimates
    and, per sensor, the white-test row (absent in summaries of older versions)."""

    device: str
    topic: str
    date: dt.date
    source: str
    values: Mapping[str, Estimate]
    white: Mapping[str, White] = field(default_factory=dict)


# ---------------------------------------------------------------------------------------------
# series and the test

Series = dict[tuple[str, str], dict[str, list[tuple[dt.date, Estimate]]]]
WhiteSeries = dict[tuple[str, str], dict[str, dict[dt.date, White]]]


def _grouped(records: Iterable[Record], items: Callable[[Record], Mapping[str, Any]]
             ) -> dict[tuple[str, str], dict[str, dict[dt.date, list[Any]]]]:
    """``items(record)`` (a term's estimates, a sensor's white-test rows) of every record,
    grouped by IMU ``(device, topic)``, key and date."""
    raw: dict[tuple[str, str], dict[str, dict[dt.date, list[Any]]]] = {}
    for r in records:
        per = raw.setdefault((r.device, r.topic), {})
        for k, v in items(r).items():
            per.setdefault(k, {}).setdefault(r.date, []).append(v)
    return raw


def build_series(records: Iterable[Record]) -> Series:
    """Per IMU ``(device, topic)`` and term: ``[(date, estimate pooled over that date)]``,
    sorted by date."""
    raw = _grouped(records, lambda r: r.values)
    out: Series = {}
    for imu in sorted(raw):
        out[imu] = {}
        for term in TERMS:
            days = raw[imu].get(term.key)
            if days:
                out[imu][term.key] = [(d, pool(days[d])[0]) for d in sorted(days)]
    return out


def build_white(records: Iterable[Record]) -> WhiteSeries:
    """Per IMU ``(device, topic)`` and sensor: ``{date: white-test row pooled over that
    date}`` (dates whose records' taus differ are left out)."""
    raw = _grouped(records, lambda r: r.white)
    out: WhiteSeries = {}
    for imu, per in raw.items():
        out[imu] = {}
        for sensor, days in per.items():
            pooled = {d: pool_white(ws) for d, ws in sorted(days.items())}
            out[imu][sensor] = {d: w for d, w in pooled.items() if w is not None}
    return out


@dataclass(frozen=True)
class Check:
    """The test of one IMU's latest date against its history, for one term.

    ``z``, ``p`` are None (and ``flagged`` False) when there is too little history or no
    interval; ``threshold`` is the Holm level ``p`` was compared with. ``test`` says which
    test gave ``p``: ``F`` (the white noise's F test on ``axis``; ``z`` is then the signed
    normal score of ``p``) or ``z`` (log space); ``factor`` is the latest value over the
    history's with its 95 % ``interval``.
    """

    device: str
    topic: str
    term: str
    latest_date: dt.date
    latest: Estimate
    history: Estimate | None
    history_dates: int
    history_p: float | None
    z: float | None
    p: float | None
    threshold: float | None
    flagged: bool
    test: str = ""
    axis: str = ""
    factor: float | None = None
    interval: tuple[float, float] | None = None

    @property
    def direction(self) -> str:
        """'up' or 'down' for a tested check, '' otherwise."""
        if self.z is None:
            return ""
        return "up" if self.z > 0 else "down"


def check_trends(series: Series, *, alpha: float = 0.01, min_history: int = 2,
                 scatter: float = 0.0, white: WhiteSeries | None = None) -> list[Check]:
    """Test every IMU's latest date against its earlier ones (module docstring).

    Parameters
    ----------
    series : Series
        From :func:`build_series`.
    alpha : float
        Family-wise false-alarm probability over all tests of the call (Holm's step-down).
    min_history : int
        Earlier dates (with intervals) an IMU needs before it is tested.
    scatter : float
        Relative day-to-day variation added in quadrature to every date (0: the records'
        intervals alone).
    white : WhiteSeries, optional
        From :func:`build_white`: the white noise N is then tested by the F test where the
        latest date and ``min_history`` earlier ones have white-test rows at one tau.

    Returns
    -------
    list of Check
        One per IMU and term with data, in the order of ``series`` and :data:`TERMS`.
    """
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha must be in (0, 1), got {alpha}")
    if min_history < 1:
        raise ValueError(f"min_history must be >= 1, got {min_history}")
    if not (scatter >= 0.0 and math.isfinite(scatter)):
        raise ValueError(f"scatter must be a finite fraction >= 0, got {scatter}")
    extra = math.log1p(scatter) ** 2
    pre: list[dict[str, object]] = []
    for (device, topic), per in series.items():
        for term in TERMS:
            days = per.get(term.key)
            if not days:
                continue
            latest_date, latest = days[-1]
            hist = [e for _d, e in days[:-1] if e.sigma is not None]
            item: dict[str, object] = dict(device=device, topic=topic, term=term.key,
                                           latest_date=latest_date, latest=latest,
                                           history=None, history_dates=len(days) - 1,
                                           history_p=None, z=None, p=None)
            if days[:-1]:
                h, hp = pool([e for _d, e in days[:-1]], scatter)
                item.update(history=h, history_p=hp)
                if len(hist) >= min_history and latest.sigma is not None and h.sigma:
                    s2 = latest.sigma ** 2 + extra + h.sigma ** 2
                    z = (math.log(latest.value) - math.log(h.value)) / math.sqrt(s2)
                    half = float(stats.norm.ppf(0.975)) * math.sqrt(s2)
                    ratio = latest.value / h.value
                    item.update(z=z, p=float(2.0 * stats.norm.sf(abs(z))), test="z",
                                factor=ratio, interval=(ratio * math.exp(-half),
                                                        ratio * math.exp(half)))
            f = _f_item(white, (device, topic), term.key, latest_date, min_history, extra)
            if f is not None:
                item.update(f)
            pre.append(item)
    tested = sorted((i for i, c in enumerate(pre) if c["p"] is not None),
                    key=lambda i: (float(pre[i]["p"]), i))  # type: ignore[arg-type]
    m = len(tested)
    thresholds: dict[int, float] = {}
    flagged: set[int] = set()
    stopped = False
    for rank, i in enumerate(tested):
        thr = alpha / (m - rank)
        thresholds[i] = thr
        if not stopped and float(pre[i]["p"]) < thr:  # type: ignore[arg-type]
            flagged.add(i)
        else:
            stopped = True
    return [Check(threshold=thresholds.get(i), flagged=i in flagged, **c)  # type: ignore[arg-type]
            for i, c in enumerate(pre)]


def _f_item(white: WhiteSeries | None, imu: tuple[str, str], term: str, latest_date: dt.date,
            min_history: int, extra: float) -> dict[str, object] | None:
    """The F test's fields of a check (None where it cannot run: see :func:`check_trends`)."""
    sensor = WHITE_OF.get(term)
    days = ((white or {}).get(imu) or {}).get(sensor or "") or {}
    if sensor is None or latest_date not in days:
        return None
    earlier = [w for d, w in days.items() if d < latest_date]
    if len(earlier) < min_history:
        return None
    history = pool_white(earlier, 4.0 * extra)
    if history is None:
        return None
    latest = _deflate(days[latest_date], 4.0 * extra)
    out = white_test(latest, history)
    if out is None:
        return None
    p, axis, factor, interval = out
    z = math.copysign(float(stats.norm.isf(p / 2.0)), factor - 1.0) if p < 1.0 else 0.0
    return dict(z=z, p=p, test="F", axis=axis, factor=factor, interval=interval)


def flagged_imus(checks: Iterable[Check]) -> list[tuple[str, str]]:
    """The IMUs (device, topic) with at least one flagged term, in order."""
    out: list[tuple[str, str]] = []
    for c in checks:
        if c.flagged and (c.device, c.topic) not in out:
            out.append((c.device, c.topic))
    return out


__all__ = [
    "TERMS",
    "Check",
    "Estimate",
    "Record",
    "Series",
    "Term",
    "White",
    "WhiteSeries",
    "build_series",
    "build_white",
    "check_trends",
    "flagged_imus",
    "log_sigma",
    "pool",
    "pool_white",
    "white_test",
]
