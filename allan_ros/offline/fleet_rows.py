"""Summary rows placed in the fleet: which IMU and which date each row is (``allan_fleet``).

* An **IMU** is a device key plus the topic. The device key comes from the input's path: by
  default the path without its dates, times and recording suffix (and the ``rosbag2`` that
  ``ros2 bag record``'s default names leave), less the directories all inputs share
  (``fleet/robot_3/2026-03-04.mcap`` and ``fleet/robot_3/2026-03-05.mcap`` are both
  ``robot_3``); or a regular expression (its group ``device``, else its first group); or one
  path component.
* A **date** is the record's start (``start_time``, the earliest stamp, when it is a calendar
  time: year 2000 or later — stamps counted from boot or a simulation start are not), else the
  first ``YYYY-MM-DD`` / ``YYYY_MM_DD`` / ``YYYYMMDD`` in the path. Records of one IMU on one
  date are pooled.

Each row's values become the :class:`~allan_ros.offline.trend.Record` the trend test takes
(:mod:`allan_ros.offline.trend`). No ROS, no printing, no files.
"""

from __future__ import annotations

import datetime as dt
import math
import os
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

from allan_ros.offline.summary import ADEV_UNITS, white_columns
from allan_ros.offline.trend import TERMS, Estimate, Record, White

DATE_FROM = ("auto", "stamp", "path")
MIN_CALENDAR_YEAR = 2000
"""Start stamps before this year are taken as time since boot / simulation, not a date."""

_SUFFIXES = (".mcap", ".db3", ".bag", ".csv", ".tsv", ".txt")
_DATE = re.compile(r"(?<!\d)(\d{4})([-_]?)(\d{2})\2(\d{2})"
                   r"(?:[-_T ]?\d{2}[-_:]?\d{2}(?:[-_:]?\d{2})?)?(?!\d)")


def _num(text: object) -> float | None:
    try:
        v = float(str(text))
    except ValueError:
        return None
    return v if math.isfinite(v) else None


#: Values [SI] a followed term can have (a noise density or bias instability outside this is
#: a broken row: a 1e308 gyro N pooled into a history of 2.9e100).
PLAUSIBLE = (1e-15, 1e3)


def row_estimates(row: Mapping[str, str],
                  rejected: list[str] | None = None) -> dict[str, Estimate]:
    """The followed terms of a summary row that have a plausible value (finite, in
    :data:`PLAUSIBLE`; the columns ``upper_bounds`` names hold 95 % upper bounds and are left
    out); each value present but refused (NaN, inf, zero, negative, 1e308) is listed in
    ``rejected`` as ``'<column> = <text>'``."""
    out = {}
    bounds = set(str(row.get("upper_bounds") or "").split())
    for term in TERMS:
        if term.key in bounds:
            continue
        text = str(row.get(term.column, "") or "").strip()
        v = _num(text)
        if v is None or not PLAUSIBLE[0] <= v <= PLAUSIBLE[1]:
            if text and rejected is not None:
                rejected.append(f"{term.key} = {text}")
            continue
        out[term.key] = Estimate(v, _num(row.get(term.lo, "")), _num(row.get(term.hi, "")))
    return out


def row_white(row: Mapping[str, str]) -> dict[str, White]:
    """Per sensor the white-test row of a summary row (:func:`white_columns`), where every
    cell is a positive finite number (EDF >= 1)."""
    out = {}
    for sensor in ADEV_UNITS:
        cols = white_columns(sensor)
        got = [_num(row.get(c, "")) for c in cols]
        vals = [v for v in got if v is not None and v > 0]
        if len(vals) != len(cols) or min(vals[4:]) < 1.0:
            continue
        out[sensor] = White(vals[0], tuple(d * d for d in vals[1:4]), tuple(vals[4:]))
    return out


def _valid(m: re.Match[str]) -> dt.date | None:
    year = int(m.group(1))
    if not 1970 <= year < 2200:
        return None
    try:
        return dt.date(year, int(m.group(3)), int(m.group(4)))
    except ValueError:
        return None


def path_date(path: str) -> dt.date | None:
    """The last valid calendar date written in ``path`` (YYYY-MM-DD, YYYY_MM_DD, YYYYMMDD;
    years 1970-2199)."""
    found = None
    for m in _DATE.finditer(path):
        found = _valid(m) or found
    return found


def stamp_date(text: str) -> dt.date | None:
    """The UTC date of an ISO 8601 ``start_time`` when it is a calendar time (see
    :data:`MIN_CALENDAR_YEAR`) not after tomorrow, else None."""
    if not text:
        return None
    try:
        when = dt.datetime.fromisoformat(text.strip().replace("Z", "+00:00"))
    except ValueError:
        return None
    if when.tzinfo is not None:
        when = when.astimezone(dt.timezone.utc)
    tomorrow = dt.datetime.now(dt.timezone.utc).date() + dt.timedelta(days=1)
    if not MIN_CALENDAR_YEAR <= when.year or when.date() > tomorrow:
        return None         # time since boot, or a stamp from the future (9999-12-31)
    return when.date()


def record_date(row: Mapping[str, str], date_from: str = "auto") -> dt.date | None:
    """The recording date of a summary row: ``stamp``, ``path`` or ``auto`` (stamp, else
    path)."""
    if date_from not in DATE_FROM:
        raise ValueError(f"date_from must be one of {', '.join(DATE_FROM)}, got {date_from!r}")
    if date_from in ("auto", "stamp"):
        d = stamp_date(row.get("start_time", "") or "")
        if d is not None or date_from == "stamp":
            return d
    return path_date(row.get("input", "") or "")


def _strip_dates(path: str) -> str:
    p = path
    for suffix in _SUFFIXES:
        if p.lower().endswith(suffix):
            p = p[: -len(suffix)]
            break
    p = _DATE.sub(lambda m: "" if _valid(m) else m.group(0), p.rstrip("/"))
    p = re.sub(r"[-_.]+(?=/|$)", "", p)            # separators the date leaves behind
    p = re.sub(r"(?<=/)[-_.]+", "", p)
    p = re.sub(r"/+", "/", p).rstrip("/")
    # what is left of `ros2 bag record`'s default name rosbag2_<date>-<time>
    return p[: -len("/rosbag2")] if p.endswith("/rosbag2") else p


def device_keys(paths: Sequence[str], *, regex: str | None = None,
                part: int | None = None) -> list[str | None]:
    """The device key of every input path (None where the rule finds none).

    Parameters
    ----------
    paths : sequence of str
        Inputs as in summary.csv.
    regex : str, optional
        ``re.search`` on the path; group ``device``, else group 1, else the whole match.
    part : int, optional
        The path component of that index (0 first; negative from the end).

    With neither: the path without dates, times and recording suffix, less the leading
    directories all paths share.
    """
    if regex is not None and part is not None:
        raise ValueError("give a device regex or a path part, not both")
    if regex is not None:
        rx = re.compile(regex)
        keys: list[str | None] = []
        for p in paths:
            m = rx.search(p)
            if m is None:
                keys.append(None)
            elif "device" in rx.groupindex:
                keys.append(m.group("device") or None)
            else:
                keys.append((m.group(1) if rx.groups else m.group(0)) or None)
        return keys
    if part is not None:
        out: list[str | None] = []
        for p in paths:
            comps = [c for c in p.replace(os.sep, "/").split("/") if c]
            out.append(comps[part] if -len(comps) <= part < len(comps) else None)
        return out
    stripped = [_strip_dates(p.replace(os.sep, "/")) for p in paths]
    split = [s.split("/") for s in stripped]
    common = 0
    if len(split) > 1:
        for column in zip(*split):
            if len(set(column)) != 1:
                break
            common += 1
        common = min(common, min(len(c) for c in split) - 1)
    else:
        common = max(0, len(split[0]) - 1) if split else 0
    return ["/".join(c[common:]) or None for c in split]


@dataclass
class Placed:
    """Summary rows turned into :class:`Record`s, and what could not be placed."""

    records: list[Record] = field(default_factory=list)
    failed: int = 0            # rows of inputs that failed (no values)
    no_date: list[str] = field(default_factory=list)
    no_device: list[str] = field(default_factory=list)
    duplicates: int = 0
    rejected: list[str] = field(default_factory=list)   # '<input>: <column> = <text>'


def place_rows(rows: Iterable[Mapping[str, str]], *, date_from: str = "auto",
               device_regex: str | None = None, device_part: int | None = None) -> Placed:
    """Place summary rows in the fleet (device, topic, date); failed rows and exact
    duplicates (the same row in two summaries) are counted, not used."""
    rows = list(rows)
    keys = device_keys([r.get("input", "") or "" for r in rows], regex=device_regex,
                       part=device_part)
    out = Placed()
    seen: set[tuple[str, ...]] = set()
    for row, key in zip(rows, keys):
        bad: list[str] = []
        values = row_estimates(row, bad)
        out.rejected.extend(f"{row.get('input', '') or '?'}: {b}" for b in bad)
        if not values:
            out.failed += 1
            continue
        ident = tuple(str(row.get(k, "")) for k in ("input", "topic", "start_time",
                                                    TERMS[0].column, TERMS[2].column))
        if ident in seen:
            out.duplicates += 1
            continue
        seen.add(ident)
        src = row.get("input", "") or ""
        if key is None:
            out.no_device.append(src)
            continue
        date = record_date(row, date_from)
        if date is None:
            out.no_date.append(src)
            continue
        out.records.append(Record(key, row.get("topic", "") or "", date, src, values,
                                  row_white(row)))
    return out


__all__ = ["DATE_FROM", "MIN_CALENDAR_YEAR", "PLAUSIBLE", "Placed", "device_keys", "path_date",
           "place_rows", "record_date", "row_estimates", "row_white", "stamp_date"]
