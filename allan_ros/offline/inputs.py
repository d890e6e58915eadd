"""Which inputs ``allan_offline`` analyses: a folder's recordings, found by content, and the
names of their output directories.

A rosbag2 directory is one input; any other directory is searched for recordings; CSV files that
are this package's own outputs or tables of text are skipped with a reason. :func:`read_input`
reads one input the way the options say (CSV columns and units, topics, unit conversion of
bags, ``--sensor``).
"""

from __future__ import annotations

import functools
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from allan_ros.offline.guards import escape_name

if TYPE_CHECKING:
    from allan_ros.io.common import RecordingMeta
    from allan_ros.offline.options import Options

RECORDING_SUFFIXES = (".mcap", ".db3", ".bag", ".csv", ".tsv")
"""File suffixes picked up when a directory of recordings is given."""



def _is_bag_dir(path: Path) -> bool:
    try:
        return path.is_dir() and (path / "metadata.yaml").is_file()
    except OSError:
        return False


def _unlisted(acc: list[Path], exc: OSError) -> None:
    acc.append(Path(exc.filename))


#: First header cells of the CSV files this package writes (allan.csv, summary.csv, trend.csv):
#: found in a folder, they are outputs of an earlier run, not recordings.
_OWN_CSV_HEADERS = (("sensor", "axis", "unit", "tau_s"), ("input", "topic", "samples"),
                    ("device", "topic", "term", "unit", "date"))


def csv_skip_reason(path: Path) -> str | None:
    """Why a CSV found in a folder is not a recording (None: it may be one). Sniffed from its
    first lines: one of this tool's own outputs (``allan.csv``, ``summary.csv``,
    ``trend.csv``, also with a topic prefix), or a table whose first data line is not numbers
    (a recording's rows are: time and values)."""
    try:
        with open(path, "rb") as fh:
            head_bytes = fh.read(65536)
    except OSError:
        return None                       # unreadable: its worker reports the error row
    lines = [t for t in (ln.strip() for ln in head_bytes.decode("utf-8", "replace")
                         .splitlines()[:200]) if t and not t.startswith(("#", "%#"))][:2]
    if not lines:
        return None
    sep = "\t" if "\t" in lines[0] else ";" if lines[0].count(";") > lines[0].count(",") else ","
    head = tuple(c.strip().strip('"').lower() for c in lines[0].split(sep))
    for own in _OWN_CSV_HEADERS:
        if head[:len(own)] == own:
            return "an output of allan_offline or allan_fleet, not a recording"
    if len(lines) < 2:
        return None

    def number(cell: str) -> bool:
        try:
            float(cell.strip().strip('"'))
        except ValueError:
            return cell.strip() == ""
        return True

    if not all(number(c) for c in lines[1].split(sep)):
        return "its rows are not numbers (not an IMU recording)"
    return None


def expand_inputs(paths: Sequence[str | os.PathLike[str]], *,
                  exclude: str | os.PathLike[str] | None = None,
                  skipped: list[tuple[Path, str]] | None = None) -> tuple[list[Path], bool]:
    """The recordings named on the command line, and whether this is a batch run.

    A rosbag2 directory (with ``metadata.yaml``) is one input; any other directory is searched
    recursively (following symlinked folders and files, each real folder once) for rosbag2
    directories and ``.mcap``/``.db3``/``.bag``/``.csv``/``.tsv`` files
    (sorted), skipping the directory ``exclude`` (the output directory, whose ``allan.csv``
    files are no input) and CSV files that are not recordings (:func:`csv_skip_reason`: this
    tool's own outputs, tables of text), which are listed in ``skipped`` with the reason. Missing
    paths are kept (their worker reports the error). Batch: several inputs, or a directory of
    recordings. A file named on the command line is always an input.
    """
    skip = Path(exclude).resolve() if exclude is not None else None
    out: list[Path] = []
    batch = len(paths) > 1
    for raw in paths:
        p = Path(raw)
        try:
            plain_dir = p.is_dir() and not _is_bag_dir(p)
        except OSError:                 # unreadable: its worker reports the error row
            plain_dir = False
        if plain_dir:
            batch = True
            found: list[Path] = []
            unreadable: list[Path] = []   # folders os.walk cannot list: error rows, not skipped
            seen: set[Path] = set()       # real folders walked: a symlink loop ends here
            for root, dirs, files in os.walk(p, onerror=functools.partial(_unlisted, unreadable),
                                             followlinks=True):
                r = Path(root)
                real = r.resolve()
                if (skip is not None and real == skip) or real in seen:
                    dirs[:] = []
                    continue
                seen.add(real)
                if r != p and _is_bag_dir(r):
                    found.append(r)
                    dirs[:] = []
                    continue
                dirs.sort()
                for f in sorted(files):
                    if Path(f).suffix.lower() not in RECORDING_SUFFIXES:
                        continue
                    why = (csv_skip_reason(r / f) if Path(f).suffix.lower() in (".csv", ".tsv")
                           else None)
                    if why is None:
                        found.append(r / f)
                    elif skipped is not None:
                        skipped.append((r / f, why))
            if unreadable and unreadable[0] == p:
                unreadable = unreadable[1:]
                found.append(p)            # the folder itself: its worker says why
            found.extend(unreadable)
            if not found:
                out.append(p)  # its worker says: not a recording
            out.extend(sorted(found))
        else:
            out.append(p)
    return list(dict.fromkeys(out)), batch


def input_names(paths: Sequence[Path]) -> list[str]:
    """Unique, safe directory names for batch outputs (relative path from the common parent)."""
    from allan_ros.report.write import safe_name

    absolute = [p.absolute() for p in paths]
    try:
        common = Path(os.path.commonpath([str(a.parent) for a in absolute]))
    except ValueError:
        common = None
    names: list[str] = []
    for a in absolute:
        rel = a.relative_to(common) if common is not None else Path(a.name)
        base = safe_name(str(rel), default="input")
        name, k = base, 2
        while name in names:
            name, k = f"{base}_{k}", k + 1
        names.append(name)
    return names


# ---------------------------------------------------------------------------------------------
# reading one input


def masked_note(data: Any) -> list[str]:
    """The ``lost`` note of a CSV's masked rows (none when every row is valid)."""
    n = data.n_invalid
    if not n:
        return []
    first = int(np.argmin(data.valid)) + 1
    return [f"{n} CSV rows with NaN/inf/empty cells masked (first: data row {first}); windows are "
            f"split there, nothing is interpolated"]


def read_input(path: Path, opts: Options, progress: Any | None
          ) -> tuple[dict[str, tuple[Any, RecordingMeta, Any | None]], Any | None,
                     list[tuple[str, str]]]:
    """Read one input as ``opts`` say (columns, units, topics, ``--sensor``): (per topic
    ``(samples, metadata, temperature)``, generic CsvData or None, [(topic, error)]); the
    temperature is a CSV's temperature column (:func:`csv_temperature`), else None (a bag's
    temperature topic is read with the analysis). InputError if unusable."""
    from allan_ros.io import (
        ALL_IMU_TOPICS,
        IMU_TYPE,
        InputError,
        list_topics,
        read_bag,
        sniff,
    )
    from allan_ros.io.common import RecordingMeta

    kind = sniff(path)
    if kind == "csv":
        from allan_ros.io.csv_reader import read_csv

        data = read_csv(path, columns=opts.columns, delimiter=opts.delimiter, rate_hz=opts.rate,
                        gyro_unit=opts.gyro_unit, accel_unit=opts.accel_unit,
                        time_unit=opts.time_unit)
        if not data.imu_sensors:
            if opts.sensor:
                raise InputError(f"{path}: --sensor {opts.sensor}: the file has no IMU columns "
                                 f"({', '.join(data.names)}); map them with --columns")
            return {}, data, []
        samples = only_sensor(data.to_imu(drop_invalid=True), opts, str(path))
        if len(samples) == 0:
            raise InputError(f"{path}: no valid rows (every row has a NaN, inf or empty cell)")
        meta: RecordingMeta = {
            "path": str(path), "storage": "csv", "topic": "csv", "msgtype": "csv",
            "message_count": len(samples), "rows": len(data), "n_masked_rows": data.n_invalid,
            "columns": list(data.names), "time_base": "csv", "lost": masked_note(data)}
        if data.units:
            meta["units"] = dict(data.units)
        return {"csv": (samples, meta, csv_temperature(data))}, None, []
    topic: Any = None if opts.topics is None else list(opts.topics)
    errors: list[tuple[str, str]] = []
    if opts.topics == (ALL_IMU_TOPICS,):
        listing = list_topics(path)
        imu = sorted(t for t, (ty, _n) in listing.items() if ty == IMU_TYPE)
        empty = [t for t in imu if listing[t][1] == 0]
        errors = [(t, f"{path}: topic {t!r} is empty (0 messages)") for t in empty]
        topic = [t for t in imu if t not in empty]
        if not topic:
            if errors:
                return {}, None, errors
            topic = ALL_IMU_TOPICS  # let the reader say there is none
    cb = progress.callback if progress is not None else None
    got = read_bag(path, topic=topic, time_base=opts.time_base, progress=cb)
    for t, (s, _m) in list(got.items()):
        if len(s) == 0:
            errors.append((t, f"{path}: topic {t!r} has no readable messages"))
            del got[t]
    scale_g, scale_a = unit_scales(opts)
    if scale_g != 1.0 or scale_a != 1.0:     # a bag recorded in other units than REP-103's
        from allan_ros.base.samples import ImuSamples

        got = {t: (ImuSamples(s.t, s.gyro * scale_g, s.accel * scale_a, s.frame_id, s.sensors,
                              s.channels),
                   RecordingMeta(**m, units_converted={"gyro": opts.gyro_unit,
                                                       "accel": opts.accel_unit}))
               for t, (s, m) in got.items()}
    out: dict[str, tuple[Any, RecordingMeta, Any | None]] = {
        t: (only_sensor(s, opts, f"{path}: topic {t!r}"), m, None) for t, (s, m) in got.items()}
    return out, None, errors


def csv_temperature(data: Any) -> Any | None:
    """The die temperature of a CSV's temperature column (:class:`allan_ros.io.temperature.
    Temperature`, named ``column <header>``) on the rows with a time and a plausible reading
    (the rest counted as left out), or None when the file has no such column."""
    from allan_ros.io.temperature import Temperature, plausible_celsius

    if data.temperature is None:
        return None
    t = data.times()
    ok = np.isfinite(t) & np.isfinite(data.temperature)
    keep = ok & plausible_celsius(data.temperature)
    return Temperature(t[keep], data.temperature[keep], f"column {data.temperature_column}",
                       int(np.count_nonzero(ok & ~keep)))


def only_sensor(samples: Any, opts: Options, where: str) -> Any:
    """``--sensor``: the analysis restricted to one sensor, which the record must have."""
    from allan_ros.io import InputError
    from allan_ros.io.common import one_sensor

    if not opts.sensor:
        return samples
    if opts.sensor not in samples.sensors:
        other = samples.sensors[0]
        raise InputError(f"{where}: --sensor {opts.sensor}: the recording has no {opts.sensor} "
                         f"data ({one_sensor(other)} IMU); use --sensor {other} or leave it out")
    return samples.only((opts.sensor,))


def unit_scales(opts: Options) -> tuple[float, float]:
    """Factors to rad/s and m/s^2 of ``--gyro-unit`` / ``--accel-unit`` (the CSV reader's)."""
    if not (opts.gyro_unit or opts.accel_unit):
        return 1.0, 1.0                  # SI already: a bag's run needs no CSV reader
    from allan_ros.io.csv_reader import ACCEL_UNITS, GYRO_UNITS

    return GYRO_UNITS[opts.gyro_unit or "rad/s"], ACCEL_UNITS[opts.accel_unit or "m/s^2"]




def report_input(meta: Mapping[str, Any], display: str, timing: Mapping[str, Any]
                 ) -> dict[str, Any]:
    """The report's ``input`` block for one input: its (escaped) file name, display name and
    topic, the reader's timing report, the lost-data notes, then every other key of the
    reader's metadata."""
    out = {
        "file": escape_name(str(meta.get("path", display))),
        "name": display,
        "topic": meta.get("topic", ""),
        "message_count": int(meta.get("message_count", timing.get("n", 0))),
        "duration_s": timing.get("duration_s"),
        "rate_hz": timing.get("rate_hz"),
        "n_gaps": timing.get("n_gaps", 0),
        "n_out_of_order": timing.get("n_out_of_order", 0),
        "lost": list(meta.get("lost") or []),
        "timing": dict(timing),
    }
    for k, v in meta.items():
        if k not in out and k != "path":
            out[k] = v
    return out


__all__ = ["RECORDING_SUFFIXES", "csv_skip_reason", "expand_inputs", "input_names", "report_input",
           "masked_note", "only_sensor", "read_input", "unit_scales"]
