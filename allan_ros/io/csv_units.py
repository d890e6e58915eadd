"""Units of a text log's columns: from the caller, from the header, or from the time column's
magnitude -- never assumed silently where the file says otherwise.

A header cell's unit is its last bracketed part: ``gyro_x [deg/s]``, ``time (ms)``,
``acc_z [m/s^2]``. :func:`resolve_units` gives the unit of each sensor's columns and of the
time column, in that order of precedence: the caller's (``--gyro-unit`` ...), the header's
(every column of a sensor must agree), SI. A time column without a given or written unit whose
values sit where epoch milliseconds, microseconds or nanoseconds do (above 1e11: year 5138 in
seconds) is read in that unit. Each unit not from the caller is said in the returned sources,
which the report carries (``input.units``).
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence

import numpy as np

from allan_ros.io.common import InputError

__all__ = ["epoch_time_unit", "header_unit", "resolve_units"]

_BRACKET = re.compile(r"[\[(]\s*([^\])]*?)\s*[\])]\s*$")

#: Spellings of units in headers -> the canonical names the reader takes.
_SPELLINGS: dict[str, dict[str, str]] = {
    "gyro": {"rad/s": "rad/s", "rad/sec": "rad/s", "rad s^-1": "rad/s", "rad*s^-1": "rad/s",
             "rps": "rad/s", "deg/s": "deg/s", "deg/sec": "deg/s", "dps": "deg/s",
             "°/s": "deg/s", "degree/s": "deg/s", "degrees/s": "deg/s"},
    "accel": {"m/s^2": "m/s^2", "m/s2": "m/s^2", "m/s²": "m/s^2", "m/s/s": "m/s^2",
              "m s^-2": "m/s^2", "m/sec^2": "m/s^2", "g": "g", "mg": "mg"},
    "time": {"s": "s", "sec": "s", "second": "s", "seconds": "s", "ms": "ms", "msec": "ms",
             "us": "us", "µs": "us", "μs": "us", "usec": "us", "ns": "ns", "nsec": "ns"},
}
_SENSOR_OF = {"gx": "gyro", "gy": "gyro", "gz": "gyro", "ax": "accel", "ay": "accel",
              "az": "accel", "t": "time"}
_FLAG = {"gyro": "--gyro-unit", "accel": "--accel-unit", "time": "--time-unit"}


def header_unit(token: str) -> str | None:
    """The unit text of a header cell (its last bracketed part), or None."""
    m = _BRACKET.search(token.strip().strip("\"'"))
    return m.group(1).strip() if m and m.group(1).strip() else None


def epoch_time_unit(t_raw: np.ndarray) -> str | None:
    """'ms', 'us' or 'ns' when the time column's values are epoch stamps in that unit: their
    median magnitude 1e11 to 1e14, to 1e17, above, and their middle 80 % spanning less than half
    of it (a log's epoch stamps lie close together; a clock that starts at zero is not one);
    None when they may be seconds."""
    t = np.abs(np.asarray(t_raw, dtype=np.float64))
    t = t[np.isfinite(t)]
    if t.size == 0:
        return None
    med = float(np.median(t))
    if med < 1e11:
        return None
    lo, hi = np.percentile(t, [10.0, 90.0])
    if hi - lo > 0.5 * med:
        return None
    return "ms" if med < 1e14 else "us" if med < 1e17 else "ns"


def resolve_units(path: object, header: Sequence[str] | None, names: Sequence[str], *,
                  given: Mapping[str, str | None]) -> tuple[dict[str, str | None], dict[str, str]]:
    """Units of the gyro, accel and time columns: ``({'gyro': .., 'accel': .., 'time': ..},
    sources)``. ``given`` the caller's units (None: not given); ``names`` the canonical column
    names in file order, ``header`` the raw header cells (None: no header). A time unit left
    None is decided from the values (:func:`epoch_time_unit`). InputError when a header unit
    is not understood or a sensor's columns disagree."""
    units: dict[str, str | None] = {k: given.get(k) for k in ("gyro", "accel", "time")}
    sources: dict[str, str] = {}
    if header is None:
        return units, sources
    found: dict[str, dict[str, str]] = {"gyro": {}, "accel": {}, "time": {}}
    for cell, name in zip(header, names):
        kind = _SENSOR_OF.get(name)
        text = header_unit(cell)
        if kind is None or text is None:
            continue
        canon = _SPELLINGS[kind].get(text.lower().replace(" ", "") if kind != "time"
                                     else text.lower())
        if canon is None:
            canon = _SPELLINGS[kind].get(text)
        if canon is None:
            if units[kind] is not None:
                continue            # the caller said; the header's note is theirs to judge
            raise InputError(f"{path}: column {cell.strip()!r}: unit {text!r} is not one the "
                             f"reader converts; pass {_FLAG[kind]} (or convert the column)")
        found[kind][cell.strip()] = canon
    for kind, cells in found.items():
        if not cells or units[kind] is not None:
            continue
        distinct = sorted(set(cells.values()))
        if len(distinct) > 1:
            raise InputError(f"{path}: the {kind} columns' header units differ ("
                             + ", ".join(f"{c}" for c in cells) + f"); pass {_FLAG[kind]}")
        units[kind] = distinct[0]
        sources[kind] = f"{distinct[0]} (from the header: {', '.join(cells)})"
    return units, sources
