"""CSV/TSV reader: IMU columns (t, gx..gz, ax..az) or generic columns (e.g. fractional frequency).

Column mapping
--------------
``columns`` names the file's columns in order (``'t,gx,gy,gz,ax,ay,az'``; ``_`` or ``-`` skips
a column; any other name is a generic data column; file columns beyond the list are ignored).
Without ``columns`` a header line, if present (a first line with a non-numeric token), is mapped
through common aliases (``time``, ``%time``, ``gyro_x``, ``angular_velocity.x``,
``field.linear_acceleration.z``, ``acc_x`` ... with any ``[unit]``/``(unit)`` suffix removed).
Without header: 7 columns are ``t,gx,gy,gz,ax,ay,az``, 6 are ``gx..az``, anything else is
generic (``c0, c1, ...``) without time column. A gyro-only or accel-only log (``t,gx,gy,gz``)
is an IMU log of that one sensor (:attr:`CsvData.imu_sensors`, :meth:`CsvData.to_imu`).
A die-temperature column (``temp``: ``temperature``, ``temp_c``, ``die_temp``, ``imu_temp`` ...)
beside IMU columns is read apart from the data (:attr:`CsvData.temperature`, degrees Celsius; a
``[K]`` or ``[degF]`` header unit is converted): its empty cells do not mask IMU rows.

Units
-----
``gyro_unit`` 'rad/s' or 'deg/s'; ``accel_unit`` 'm/s^2', 'g' (9.80665 m/s^2) or 'mg';
``time_unit`` 's', 'ms', 'us' or 'ns' (a ``%time`` header, as written by ``rostopic echo -p``,
means ns).
Integer nanosecond time columns are parsed as int64 so that epoch stamps keep their resolution.

Missing values
--------------
Empty cells, ``nan``, ``NA``, ``null`` become NaN; rows with a NaN or an infinite value in the
time or data columns are flagged in ``CsvData.valid`` (``nan_policy='mask'``, default) or rejected
(``nan_policy='raise'``). Nothing is interpolated.
"""

from __future__ import annotations

import os
import re
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from allan_ros.base.samples import ImuSamples
from allan_ros.base.stamp_grid import fit_stamp_grid
from allan_ros.base.units import STANDARD_GRAVITY
from allan_ros.io.common import InputError, stamps_to_seconds
from allan_ros.io.csv_limits import check_column_count, check_line_lengths
from allan_ros.io.csv_units import epoch_time_unit, resolve_units

IMU_COLUMNS = ("gx", "gy", "gz", "ax", "ay", "az")
#: The three columns of each sensor.
SENSOR_COLUMNS = {"gyro": IMU_COLUMNS[:3], "accel": IMU_COLUMNS[3:]}
#: Factors to rad/s and m/s^2 of the unit names ``--gyro-unit``/``--accel-unit`` accept.
GYRO_UNITS = {"rad/s": 1.0, "deg/s": np.pi / 180.0, "dps": np.pi / 180.0}
ACCEL_UNITS = {"m/s^2": 1.0, "m/s2": 1.0, "g": STANDARD_GRAVITY,
               "mg": 1e-3 * STANDARD_GRAVITY}
_TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
_SKIP = ("_", "-", "")
_MISSING = ("", "nan", "na", "n/a", "null", "none", "-nan", "+nan")

_ALIASES: dict[str, str] = {}
for _canon, _names in {
    "t": ("t", "time", "times", "timestamp", "stamp", "ts", "sec", "secs", "seconds", "time_s",
          "%time", "header.stamp", "field.header.stamp", "time_sec"),
    "gx": ("gx", "gyro_x", "gyr_x", "gyrox", "wx", "omega_x", "angular_velocity.x",
           "angular_velocity_x", "field.angular_velocity.x", "gyro.x", "w_x", "rate_x"),
    "gy": ("gy", "gyro_y", "gyr_y", "gyroy", "wy", "omega_y", "angular_velocity.y",
           "angular_velocity_y", "field.angular_velocity.y", "gyro.y", "w_y", "rate_y"),
    "gz": ("gz", "gyro_z", "gyr_z", "gyroz", "wz", "omega_z", "angular_velocity.z",
           "angular_velocity_z", "field.angular_velocity.z", "gyro.z", "w_z", "rate_z"),
    "ax": ("ax", "accel_x", "acc_x", "accx", "a_x", "linear_acceleration.x",
           "linear_acceleration_x", "field.linear_acceleration.x", "accel.x"),
    "ay": ("ay", "accel_y", "acc_y", "accy", "a_y", "linear_acceleration.y",
           "linear_acceleration_y", "field.linear_acceleration.y", "accel.y"),
    "az": ("az", "accel_z", "acc_z", "accz", "a_z", "linear_acceleration.z",
           "linear_acceleration_z", "field.linear_acceleration.z", "accel.z"),
    "temp": ("temp", "temperature", "temp_c", "temperature_c", "temp_degc", "die_temp",
             "die_temperature", "imu_temp", "imu_temperature", "field.temperature", "t_die",
             "temp_celsius"),
}.items():
    for _n in _names:
        _ALIASES[_n] = _canon


@dataclass(frozen=True)
class CsvData:
    """Columns read from a CSV/TSV file, in SI units.

    Attributes
    ----------
    path : str
        The file.
    names : tuple of str
        Names of the columns of ``data`` (canonical ``gx..az`` for IMU columns).
    data : ndarray, shape (n, c)
        The data columns, float64; gyro columns in rad/s, accel columns in m/s^2, generic
        columns as in the file.
    t : ndarray, shape (n,), or None
        Sample times in seconds, if the file has a time column.
    rate_hz : float
        The given rate, else the least-squares rate of the time column
        (:func:`allan_ros.base.stamp_grid.fit_stamp_grid`) [Hz].
    valid : ndarray of bool, shape (n,)
        Rows without NaN in ``t`` and ``data``.
    header : tuple of str or None
        The raw header tokens, if the file has a header line.
    units : dict of str
        Where the units not given by the caller came from (``{'gyro': 'deg/s (from the header:
        gyro_x [deg/s], ...)', 'time': 'ms (...)'}``); empty when all were given or SI.
    temperature : ndarray, shape (n,), or None
        The die-temperature column [degC] (NaN where empty), when the file has one beside IMU
        columns; it is not in ``data`` and does not mask rows.
    temperature_column : str
        That column's header (or ``temp`` when named by ``columns``).
    """

    path: str
    names: tuple[str, ...]
    data: np.ndarray
    t: np.ndarray | None
    rate_hz: float
    valid: np.ndarray
    header: tuple[str, ...] | None = None
    units: Mapping[str, str] = field(default_factory=dict)
    temperature: np.ndarray | None = None
    temperature_column: str = ""

    def __len__(self) -> int:
        return int(self.data.shape[0])

    @property
    def n_invalid(self) -> int:
        """Number of rows with a NaN."""
        return int(self.valid.size - np.count_nonzero(self.valid))

    @property
    def has_imu(self) -> bool:
        """True if all six IMU columns gx..az are present."""
        return all(c in self.names for c in IMU_COLUMNS)

    @property
    def imu_sensors(self) -> tuple[str, ...]:
        """The sensors with at least one of their columns present: ``('gyro', 'accel')``, one
        of them (a gyro-only or accel-only log, or a single-axis one such as ``t,gx``), or
        ``()`` (generic data)."""
        return tuple(s for s, cols in SENSOR_COLUMNS.items()
                     if any(c in self.names for c in cols))

    def column(self, name: str) -> np.ndarray:
        """One data column by name (a view)."""
        try:
            return self.data[:, self.names.index(name)]
        except ValueError:
            raise KeyError(f"no column {name!r} (columns: {', '.join(self.names)})") from None

    def times(self) -> np.ndarray:
        """``t``, or ``arange(n) / rate_hz`` when the file has no time column [s]."""
        if self.t is not None:
            return self.t
        return np.arange(len(self), dtype=np.float64) / self.rate_hz

    def to_imu(self, frame_id: str = "", *, drop_invalid: bool = True) -> ImuSamples:
        """The IMU columns as ImuSamples (rows with NaN dropped unless ``drop_invalid=False``).

        A file with only gx..gz (or only ax..az) gives a gyro-only (accel-only) block: the
        other sensor's columns are zeros and ``sensors`` leaves it out. A file with some axes
        of a sensor (``t,gx``, ``t,gx,gy,az``) gives those ``channels`` only; the missing ones
        are zeros and are never analysed.

        Raises
        ------
        InputError
            If the file has none of the columns gx..az.
        """
        sensors = self.imu_sensors
        if not sensors:
            raise InputError(
                f"{self.path}: no IMU columns gx,gy,gz and/or ax,ay,az (columns: "
                f"{', '.join(self.names)}); map them with columns='t,gx,gy,gz,ax,ay,az'"
            )
        n = len(self)
        channels = tuple(c for c in IMU_COLUMNS if c in self.names)
        parts = [np.column_stack([self.data[:, self.names.index(c)] if c in self.names
                                  else np.zeros(n) for c in SENSOR_COLUMNS[s]])
                 if s in sensors else np.zeros((n, 3)) for s in SENSOR_COLUMNS]
        gyro, accel = parts
        t = self.times()
        if drop_invalid and self.n_invalid:
            gyro, accel, t = gyro[self.valid], accel[self.valid], t[self.valid]
        return ImuSamples(t, gyro, accel, frame_id, sensors, channels)


def _normalise(name: str) -> str:
    s = name.strip().strip("\"'").strip().lower()
    s = re.sub(r"\s*[\[(][^\])]*[\])]\s*$", "", s)
    return s.replace(" ", "_")


def _parse_columns(columns: str | Sequence[str]) -> list[str]:
    names = columns.split(",") if isinstance(columns, str) else list(columns)
    out = [str(n).strip() for n in names]
    if not [n for n in out if n not in _SKIP]:
        raise ValueError("columns: no column named")
    for n in out:
        if n not in _SKIP and out.count(n) > 1:
            raise ValueError(f"columns: {n!r} given twice")
    return out


_NUMBER_START = "0123456789+-.eEinfaINFA\"'"
"""Characters a cell (a number, nan, inf, a quote) can start or contain: never a separator
or a comment prefix."""

_DELIMITER_NAMES = {"\\t": "\t", "tab": "\t", "comma": ",", "semicolon": ";", "space": " "}


def check_delimiter(delimiter: str) -> str:
    """A valid field separator: one character that cannot be part of a number or a line.

    ``'\\t'`` (a typed backslash-t) and the names tab, comma, semicolon, space are accepted.
    ValueError (one line) for anything else: several characters, a line break, a digit, a
    sign, '.', 'e', the comment character '#', a quote, a control character.
    """
    if not isinstance(delimiter, str):
        raise ValueError(f"delimiter must be a string, got {type(delimiter).__name__}")
    d = _DELIMITER_NAMES.get(delimiter.lower(), delimiter)
    if len(d) != 1:
        raise ValueError(f"delimiter must be one character (or tab), got {delimiter!r}")
    if d in _NUMBER_START + "#\r\n" or (not d.isprintable() and d != "\t"):
        raise ValueError(f"delimiter {delimiter!r} cannot separate numbers (a line break, "
                         "digit, sign, '.', 'e', quote, '#' or control character)")
    return d


def _split(line: str, delimiter: str | None) -> list[str]:
    return line.split(delimiter) if delimiter is not None else line.split()


def _is_number(tok: str) -> bool:
    t = tok.strip().strip("\"'").lower()
    if t in _MISSING:
        return True
    try:
        float(t)
    except ValueError:
        return False
    return True


def _first_line(path: Path, comments: str) -> tuple[int, str | None]:
    """Index (0-based, counting every line) and text of the first non-blank, non-comment line."""
    with open(path, encoding="utf-8-sig", errors="replace") as f:
        for i, line in enumerate(f):
            s = line.strip()
            if s and not s.startswith(comments):
                return i, line.rstrip("\r\n")
    return -1, None


def _slow_parse(
    path: Path, skip: int, delimiter: str | None, usecols: list[int], comments: str,
    ncols: int | None = None,
) -> np.ndarray:
    """Line-by-line parse that turns missing cells into NaN and names the first bad cell
    (and the first row with more cells than ``ncols``, the width of the first line)."""
    rows: list[list[float]] = []
    need = max(usecols) + 1
    with open(path, encoding="utf-8-sig", errors="replace") as f:
        for lineno, line in enumerate(f, start=1):
            if lineno <= skip:
                continue
            s = line.strip()
            if not s or s.startswith(comments):
                continue
            toks = _split(line.rstrip("\r\n"), delimiter)
            if len(toks) < need:
                raise InputError(
                    f"{path}:{lineno}: {len(toks)} columns, expected at least {need}"
                )
            if ncols is not None and len(toks) > ncols:
                raise InputError(
                    f"{path}:{lineno}: {len(toks)} columns, the file's first line has {ncols}"
                )
            row = []
            for j in usecols:
                tok = toks[j].strip().strip("\"'")
                if tok.lower() in _MISSING:
                    row.append(np.nan)
                    continue
                try:
                    row.append(float(tok))
                except ValueError:
                    raise InputError(
                        f"{path}:{lineno}: column {j + 1}: {tok[:40]!r} is not a number"
                    ) from None
            rows.append(row)
    return np.array(rows, dtype=np.float64).reshape(-1, len(usecols))


def read_csv(
    path: str | os.PathLike[str],
    *,
    columns: str | Sequence[str] | None = None,
    delimiter: str | None = None,
    rate_hz: float | None = None,
    gyro_unit: str | None = None,
    accel_unit: str | None = None,
    time_unit: str | None = None,
    nan_policy: str = "mask",
    comments: str = "#",
) -> CsvData:
    """Read a CSV/TSV/whitespace-separated file of IMU or generic samples.

    Parameters
    ----------
    path : path-like
        The file.
    columns : str or sequence of str, optional
        Names of the file columns in order, e.g. ``'t,gx,gy,gz,ax,ay,az'`` or ``'y'`` (see the
        module docstring); default: from the header or the column count.
    delimiter : str, optional
        Default: tab if the first line has one, else ',' or ';', else whitespace.
    rate_hz : float, optional
        Sample rate [Hz]; required when there is no time column.
    gyro_unit : {'rad/s', 'deg/s'}, optional
        Unit of the gyro columns in the file (converted to rad/s); default: the header's
        (``gyro_x [deg/s]``), else rad/s (:mod:`allan_ros.io.csv_units`).
    accel_unit : {'m/s^2', 'g', 'mg'}, optional
        Unit of the accel columns in the file (converted to m/s^2); default: the header's,
        else m/s^2.
    time_unit : {'s', 'ms', 'us', 'ns'}, optional
        Unit of the time column; default: the header's (``time [ms]``; ``'ns'`` for a
        ``%time`` header), else epoch ms/us/ns when the values are that large, else 's'.
        ``CsvData.units`` says where each unit not given came from.
    nan_policy : {'mask', 'raise'}
        'mask': flag rows with NaN in ``valid``; 'raise': InputError naming the first such row.
    comments : str
        Lines starting with this are skipped; it must not be able to start a cell (a digit,
        sign, '.', nan, inf, quote) nor contain the delimiter (ValueError).

    Returns
    -------
    CsvData

    Raises
    ------
    InputError
        Missing/empty file, non-numeric cells, ragged rows, no time column and no rate, NaN
        with ``nan_policy='raise'``.
    ValueError
        Bad arguments (unknown unit, bad columns spec).
    """
    delimiter = _check_arguments(delimiter, rate_hz, gyro_unit, accel_unit, time_unit,
                                 nan_policy, comments)
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: no such file")
    check_line_lengths(p)
    first_idx, first = _first_line(p, comments)
    if first is None:
        raise InputError(f"{p}: no data (empty CSV file)")
    if delimiter is None:
        delimiter = next((d for d in ("\t", ",", ";") if d in first), None)
    toks = _split(first, delimiter)
    ncols = len(toks)
    has_header = not all(_is_number(x) for x in toks)
    header = tuple(x.strip().strip("\"'") for x in toks) if has_header else None
    skip = first_idx + 1 if has_header else first_idx

    names = _column_names(p, columns, header, ncols)
    if time_unit is None:
        raw_t = header[names.index("t")] if header is not None and "t" in names else ""
        time_unit = "ns" if raw_t.strip().lower() == "%time" else None
    given = {"gyro": gyro_unit, "accel": accel_unit, "time": time_unit}
    units, sources = resolve_units(p, header, names, given=given)
    gyro_unit = units["gyro"] or "rad/s"
    accel_unit = units["accel"] or "m/s^2"
    time_unit = units["time"]

    if "temp" in names and not any(c in names for c in IMU_COLUMNS):
        names = ["temperature" if n == "temp" else n for n in names]   # generic data
    usecols = [j for j, n in enumerate(names) if n not in _SKIP]
    used = [names[j] for j in usecols]
    check_column_count(p, len([n for n in used if n not in ("t", "temp")]))
    table = _load_table(p, skip, delimiter, usecols, comments, ncols)

    t: np.ndarray | None = None
    if "t" in used:
        k = used.index("t")
        t = _time_column(p, table[:, k], time_unit, sources, skip, delimiter, usecols[k],
                         comments)
        table = np.delete(table, k, axis=1)
        used.remove("t")
    temperature: np.ndarray | None = None
    temp_name = ""
    if "temp" in used:
        k = used.index("temp")
        raw_name = header[names.index("temp")] if header is not None else "temp"
        temperature, temp_name = _temperature_column(p, table[:, k].copy(), raw_name)
        table = np.delete(table, k, axis=1)
        used.remove("temp")
    if not used:
        raise InputError(f"{p}: only a time column, no data columns")
    data = table
    for j, n in enumerate(used):
        if n in ("gx", "gy", "gz"):
            data[:, j] *= GYRO_UNITS[gyro_unit]
        elif n in ("ax", "ay", "az"):
            data[:, j] *= ACCEL_UNITS[accel_unit]
    valid = np.asarray(np.isfinite(data).all(axis=1), dtype=bool)   # NaN, inf, empty
    if t is not None:
        valid &= np.isfinite(t)
    if nan_policy == "raise" and not valid.all():
        row = int(np.argmin(valid))
        raise InputError(
            f"{p}: {int(np.count_nonzero(~valid))} rows with NaN, inf or empty cells "
            f"(first: data row {row + 1})"
        )
    rate = _rate(p, t, valid, rate_hz)
    return CsvData(str(p), tuple(used), data, t, rate, valid, header, sources, temperature,
                   temp_name)


#: header units of a temperature column: name -> (scale, offset) to degC
_TEMP_UNITS = {"c": (1.0, 0.0), "degc": (1.0, 0.0), "°c": (1.0, 0.0), "deg_c": (1.0, 0.0),
               "celsius": (1.0, 0.0), "k": (1.0, -273.15), "kelvin": (1.0, -273.15),
               "f": (5.0 / 9.0, -32.0 * 5.0 / 9.0), "degf": (5.0 / 9.0, -32.0 * 5.0 / 9.0),
               "°f": (5.0 / 9.0, -32.0 * 5.0 / 9.0), "deg_f": (5.0 / 9.0, -32.0 * 5.0 / 9.0)}


def _temperature_column(p: Path, values: np.ndarray, header: str) -> tuple[np.ndarray, str]:
    """A temperature column in degC: its header's unit (``temp [K]``, ``temperature (degF)``;
    none: degC) applied; InputError for another unit."""
    m = re.search(r"[\[(]\s*([^\])]*?)\s*[\])]\s*$", header)
    unit = (m.group(1) if m else "c").strip().lower().replace(" ", "_")
    if unit not in _TEMP_UNITS:
        raise InputError(f"{p}: temperature column {header!r}: unit {unit!r} not known "
                         "(degC, K or degF); rename the column or map it away with --columns")
    scale, offset = _TEMP_UNITS[unit]
    return values * scale + offset, header


def _check_arguments(delimiter: str | None, rate_hz: float | None, gyro_unit: str | None,
                     accel_unit: str | None, time_unit: str | None, nan_policy: str,
                     comments: str) -> str | None:
    """:func:`read_csv`'s argument checks (ValueError); returns the checked delimiter."""
    if gyro_unit is not None and gyro_unit not in GYRO_UNITS:
        raise ValueError(f"gyro_unit must be one of {sorted(GYRO_UNITS)}, got {gyro_unit!r}")
    if accel_unit is not None and accel_unit not in ACCEL_UNITS:
        raise ValueError(
            f"accel_unit must be one of {sorted(ACCEL_UNITS)}, got {accel_unit!r}"
        )
    if time_unit is not None and time_unit not in _TIME_UNITS:
        raise ValueError(f"time_unit must be one of {sorted(_TIME_UNITS)}, got {time_unit!r}")
    if nan_policy not in ("mask", "raise"):
        raise ValueError(f"nan_policy must be 'mask' or 'raise', got {nan_policy!r}")
    if rate_hz is not None and not (np.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"rate_hz must be a positive number, got {rate_hz!r}")
    if delimiter is not None:
        delimiter = check_delimiter(delimiter)
    if (not isinstance(comments, str) or not comments or any(c in comments for c in "\r\n")
            or comments[0] in _NUMBER_START or comments[0].isspace()
            or (delimiter is not None and delimiter in comments)):
        raise ValueError(f"comments must be a prefix that no number, empty cell or line break "
                         f"can start with and without the delimiter, got {comments!r}")
    return delimiter


def _column_names(p: Path, columns: str | Sequence[str] | None,
                  header: tuple[str, ...] | None, ncols: int) -> list[str]:
    """The name of every file column: as given, from the header, or from the count."""
    if columns is not None:
        names = _parse_columns(columns)
        if len(names) > ncols:
            raise InputError(f"{p}: {len(names)} columns named but the file has {ncols}")
    elif header is not None:
        names = []
        for h in header:
            c = _ALIASES.get(_normalise(h), _normalise(h) or "_")
            names.append(c if c not in names else "_")
        if any(c in names for c in IMU_COLUMNS):
            # an IMU log (both sensors, one, some axes): other columns (seq, status) are not
            # data; a temperature column is read apart
            names = [c if c in ("t", "temp", *IMU_COLUMNS) else "_" for c in names]
        else:      # generic columns: a temperature series is data under its own name
            names = [_normalise(h) if c == "temp" else c for c, h in zip(names, header)]
    elif ncols == 7:
        names = ["t", *IMU_COLUMNS]
    elif ncols == 6:
        names = list(IMU_COLUMNS)
    else:
        names = [f"c{j}" for j in range(ncols)]
    return names


def _load_table(p: Path, skip: int, delimiter: str | None, usecols: list[int], comments: str,
                ncols: int) -> np.ndarray:
    """The used columns of every data row (float64), fast path first."""
    try:
        # all columns, then select: a row with a cell too many or too few makes loadtxt fail
        # and the line-by-line parser name it (usecols would silently ignore extra cells)
        with warnings.catch_warnings():   # "input contained no data": said below, once
            warnings.simplefilter("ignore")
            table = np.loadtxt(
                p, delimiter=delimiter, skiprows=skip, comments=comments,
                ndmin=2, dtype=np.float64, encoding="utf-8-sig",
            )
        if table.shape[1] != ncols:
            raise ValueError("column count differs from the first line")
        table = table[:, usecols]
    except ValueError:
        table = _slow_parse(p, skip, delimiter, usecols, comments, ncols)
    except OSError as exc:
        raise InputError(f"{p}: cannot read ({exc.strerror or exc})") from None
    if table.shape[0] == 0:
        raise InputError(f"{p}: no data rows")
    return table


def _time_column(p: Path, raw: np.ndarray, time_unit: str | None, sources: dict[str, str],
                 skip: int, delimiter: str | None, col: int, comments: str) -> np.ndarray:
    """The time column in seconds; an unstated unit of epoch-sized values is named in
    ``sources`` (changed in place)."""
    if time_unit is None:
        time_unit = epoch_time_unit(raw) or "s"
        if time_unit != "s":
            sources["time"] = (f"{time_unit} (the time column's values are epoch "
                               f"stamps in {time_unit}; --time-unit to say otherwise)")
    t = raw * _TIME_UNITS[time_unit]
    if time_unit == "ns":
        t = _ns_column(p, skip, delimiter, col, comments, raw)
    return t


def _rate(p: Path, t: np.ndarray | None, valid: np.ndarray, rate_hz: float | None) -> float:
    """The sample rate [Hz]: as given, else the one rate rule of every path (the
    least-squares grid of the valid stamps)."""
    if rate_hz is not None:
        return float(rate_hz)
    if t is None:
        raise InputError(f"{p}: no time column; give the sample rate (rate_hz)")
    try:
        return fit_stamp_grid(t[valid]).rate_hz
    except ValueError:
        raise InputError(f"{p}: cannot derive the rate from the time column") from None


def _ns_column(
    path: Path, skip: int, delimiter: str | None, col: int, comments: str, fallback: np.ndarray
) -> np.ndarray:
    """Re-read an integer-nanosecond time column exactly (int64) -> seconds."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ns = np.loadtxt(
                path, delimiter=delimiter, skiprows=skip, usecols=[col], comments=comments,
                ndmin=1, dtype=np.int64, encoding="utf-8-sig",
            ).reshape(-1)
    except ValueError:
        return fallback * 1e-9
    if ns.shape != fallback.shape:
        return fallback * 1e-9
    return stamps_to_seconds(ns // 1_000_000_000, ns % 1_000_000_000)


__all__ = ["IMU_COLUMNS", "CsvData", "check_delimiter", "read_csv"]
