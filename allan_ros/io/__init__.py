"""Readers for IMU recordings: rosbag2 (MCAP, sqlite3), ROS 1 bags, bare MCAP files and CSV.

The entry points are :func:`read_imu` (``topic -> ImuSamples``, the contract of docs/API.md),
:func:`read_bag` (``topic -> (ImuSamples, metadata)``), :func:`list_imu_topics`,
:func:`list_topics`, :func:`read_csv` and :func:`timing_report`.

Format dispatch
---------------
* a ``.mcap`` file, or a rosbag2 directory whose ``metadata.yaml`` says ``storage_identifier:
  mcap``: the vectorised MCAP reader of :mod:`allan_ros.io.mcap_fast` (CDR decoded in bulk with
  numpy; messages it cannot decode go through the rosbags deserializer);
* a ``.db3`` file or a sqlite3 rosbag2 directory, and a ROS 1 ``.bag``: :mod:`allan_ros.io.bags`
  (rosbags);
* ``.csv``, ``.tsv``, ``.txt``: :mod:`allan_ros.io.csv_reader`.

Time base
---------
``time_base='header'`` (default) uses ``header.stamp`` (``sec + nanosec * 1e-9`` s),
``time_base='log'`` the recorder's receive time (``log_time`` / rosbag2 ``timestamp``).
Samples are returned in recording (log-time) order and are never interpolated or re-sorted by
stamp; :func:`timing_report` tells the rate, jitter, gaps, out-of-order and duplicate stamps.

No rclpy is imported here.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from allan_ros.samples import ImuSamples

IMU_TYPE = "sensor_msgs/msg/Imu"
"""The ROS 2 message type the readers decode (ROS 1 ``sensor_msgs/Imu`` is normalised to it)."""

ALL_IMU_TOPICS = "*"
"""Pass as ``topic`` to read every ``sensor_msgs/msg/Imu`` topic of a recording."""

TIME_BASES = ("header", "log")

ProgressCallback = Callable[[int, int], None]
"""``progress(bytes_done, bytes_total)``; called now and then while a file is read."""

TopicArg = str | Sequence[str] | None


class InputError(ValueError):
    """Bad, corrupt, missing or unsuitable input; the message is one clear line.

    The CLI maps it to exit code 2.
    """


# ---------------------------------------------------------------------------------------------
# shared helpers (used by the submodules)


def stamps_to_seconds(sec: np.ndarray, nanosec: np.ndarray) -> np.ndarray:
    """Convert ROS time stamps to float64 seconds, ``sec + nanosec * 1e-9``.

    Every reader uses this one formula so that all paths give bit-identical times.

    Parameters
    ----------
    sec : ndarray of int
        Whole seconds (``builtin_interfaces/Time.sec``, int32).
    nanosec : ndarray of int
        Nanoseconds (``uint32``, normally below 1e9).

    Returns
    -------
    ndarray of float64
        Seconds.  Near the Unix epoch of today float64 resolves about 0.24 microseconds.
    """
    return np.asarray(sec, dtype=np.float64) + np.asarray(nanosec, dtype=np.float64) * 1e-9


def ns_to_seconds(ns: np.ndarray) -> np.ndarray:
    """Convert integer nanoseconds (e.g. MCAP ``log_time``) to seconds like stamps_to_seconds."""
    ns = np.asarray(ns)
    if ns.dtype.kind == "u":
        ns = ns.astype(np.int64)
    return stamps_to_seconds(ns // 1_000_000_000, ns % 1_000_000_000)


def check_time_base(time_base: str) -> str:
    """Validate ``time_base`` ('header' or 'log')."""
    if time_base not in TIME_BASES:
        raise ValueError(f"time_base must be 'header' or 'log', got {time_base!r}")
    return time_base


def select_topics(
    available: Mapping[str, str], topic: TopicArg, path: str | os.PathLike[str]
) -> list[str]:
    """Choose the topics to read.

    Parameters
    ----------
    available : mapping
        ``topic -> message type`` of the recording (ROS 2 type names).
    topic : str, sequence of str, '*' or None
        None: the single ``sensor_msgs/msg/Imu`` topic (an error lists the candidates when there
        are none or several). ``'*'`` (:data:`ALL_IMU_TOPICS`): every Imu topic. A name or a list
        of names: exactly those, each of which must exist and be of type Imu.
    path : path-like
        The recording (for the messages).

    Returns
    -------
    list of str

    Raises
    ------
    InputError
        No/several Imu topics, unknown topic, or a topic of another type.
    """
    imu = sorted(t for t, ty in available.items() if ty == IMU_TYPE)
    name = os.fspath(path)
    if topic is None or topic == ALL_IMU_TOPICS:
        if not imu:
            listing = ", ".join(f"{t} [{ty}]" for t, ty in sorted(available.items())) or "none"
            raise InputError(f"{name}: no {IMU_TYPE} topic in the recording (topics: {listing})")
        if topic is None and len(imu) > 1:
            raise InputError(
                f"{name}: several {IMU_TYPE} topics, choose one with --topic: {', '.join(imu)}"
            )
        return imu
    wanted = [topic] if isinstance(topic, str) else list(topic)
    if not wanted:
        raise ValueError("topic: an empty list of topics")
    for t in wanted:
        if not isinstance(t, str):
            raise ValueError(f"topic: expected str, got {type(t).__name__}")
        if t not in available:
            cands = ", ".join(imu) if imu else "none"
            raise InputError(
                f"{name}: no topic {t!r} in the recording ({IMU_TYPE} topics: {cands})"
            )
        if available[t] != IMU_TYPE:
            raise InputError(
                f"{name}: topic {t!r} has type {available[t]}, expected {IMU_TYPE}"
            )
    return list(dict.fromkeys(wanted))


def timing_report(
    t: np.ndarray, *, gap_factor: float = 1.5, max_gaps: int = 20
) -> dict[str, Any]:
    """Actual rate, jitter, gaps, out-of-order and duplicate samples of a time vector.

    Nothing is interpolated or re-ordered; this only describes ``t`` as recorded.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times in seconds, in recording order. Non-finite entries are counted and ignored.
    gap_factor : float
        An interval ``dt > gap_factor * median(dt)`` is a gap.
    max_gaps : int
        At most this many gaps are listed (the largest; ``n_gaps`` counts all).

    Returns
    -------
    dict
        JSON-able (plain floats/ints/None): ``n``, ``duration_s`` (last - first finite time),
        ``rate_hz`` (1 / median of the positive intervals), ``dt_median_s``, ``dt_min_s``,
        ``dt_max_s``, ``start_s`` (the earliest finite time [s]: POSIX time for ROS stamps),
        ``rate_hz_mean`` (1 / mean of the regular intervals
        ``0 < dt <= gap_factor * median``: the better rate figure when the stamps are quantised,
        as float64 seconds near today's epoch are, to about 0.24 microseconds), ``jitter_s``
        (standard deviation of the regular intervals; that quantisation puts a floor of about
        0.1 microseconds under it), ``n_gaps``, ``gaps`` (list of ``{"index", "t_s",
        "dt_s", "missing"}``, ``index`` the sample after the gap, ``missing`` about
        ``round(dt / median) - 1`` samples), ``gaps_truncated``, ``n_out_of_order`` (dt < 0),
        ``n_duplicates`` (dt == 0), ``n_nonfinite``.
    """
    if gap_factor <= 1.0:
        raise ValueError(f"gap_factor must be > 1, got {gap_factor}")
    if max_gaps < 0:
        raise ValueError(f"max_gaps must be >= 0, got {max_gaps}")
    t = np.asarray(t, dtype=np.float64).reshape(-1)
    finite = np.isfinite(t)
    n_nonfinite = int(t.size - np.count_nonzero(finite))
    tf = t[finite]
    rep: dict[str, Any] = {
        "n": int(t.size),
        "duration_s": None,
        "start_s": None,
        "rate_hz": None,
        "rate_hz_mean": None,
        "dt_median_s": None,
        "dt_min_s": None,
        "dt_max_s": None,
        "jitter_s": None,
        "n_gaps": 0,
        "gaps": [],
        "gaps_truncated": False,
        "n_out_of_order": 0,
        "n_duplicates": 0,
        "n_nonfinite": n_nonfinite,
    }
    if tf.size >= 1:
        rep["duration_s"] = float(tf[-1] - tf[0]) if tf.size > 1 else 0.0
        rep["start_s"] = float(tf.min())
    if tf.size < 2:
        return rep
    index = np.flatnonzero(finite)
    dt = np.diff(tf)
    rep["n_out_of_order"] = int(np.count_nonzero(dt < 0))
    rep["n_duplicates"] = int(np.count_nonzero(dt == 0))
    rep["dt_min_s"] = float(dt.min())
    rep["dt_max_s"] = float(dt.max())
    pos = dt[dt > 0]
    if pos.size == 0:
        return rep
    med = float(np.median(pos))
    rep["dt_median_s"] = med
    rep["rate_hz"] = 1.0 / med
    regular = pos[pos <= gap_factor * med]
    rep["rate_hz_mean"] = float(1.0 / np.mean(regular))
    rep["jitter_s"] = float(np.std(regular))
    gap_idx = np.flatnonzero(dt > gap_factor * med)
    rep["n_gaps"] = int(gap_idx.size)
    if gap_idx.size:
        if gap_idx.size > max_gaps:
            order = np.argsort(dt[gap_idx], kind="stable")[::-1][:max_gaps]
            gap_idx = np.sort(gap_idx[order])
            rep["gaps_truncated"] = True
        rep["gaps"] = [
            {
                "index": int(index[i + 1]),
                "t_s": float(tf[i + 1]),
                "dt_s": float(dt[i]),
                "missing": max(int(math.floor(dt[i] / med + 0.5)) - 1, 0),
            }
            for i in gap_idx
        ]
    return rep


# ---------------------------------------------------------------------------------------------
# dispatch

_CSV_SUFFIXES = (".csv", ".tsv", ".txt")
_MCAP_MAGIC = b"\x89MCAP0\r\n"
_BAG1_MAGIC = b"#ROSBAG V2.0\n"
_SQLITE_MAGIC = b"SQLite format 3\x00"


def _sniff(path: Path) -> str:
    """Storage kind of ``path``: 'mcap', 'mcap-dir', 'sqlite3', 'sqlite3-dir', 'ros1', 'csv'.

    Only regular files are ever opened: a FIFO, device or socket (alone, or inside a bag
    directory) is refused from its ``stat``, so a read can never block on it.
    """
    from allan_ros.checks import not_regular

    if str(path) == "-":
        raise InputError("-: reading a recording from stdin is not supported (the readers "
                         "seek); save it to a file and pass its path")
    if not path.exists():
        raise InputError(f"{path}: no such file or directory")
    what = not_regular(path)
    if what:
        raise InputError(f"{path}: {what}, not a regular file: refused (reading it could block "
                         "forever); save the recording to a file and pass its path")
    if path.is_dir():
        meta = path / "metadata.yaml"
        try:
            inner = [f for f in sorted(path.iterdir()) if not_regular(f)
                     and f.suffix.lower() in (".mcap", ".db3", ".yaml", ".zstd")]
        except OSError as exc:
            raise InputError(f"{path}: cannot read the folder ({exc.strerror or exc})") from None
        if inner:
            raise InputError(f"{inner[0]}: {not_regular(inner[0])}, not a regular file: "
                             "refused (reading it could block forever)")
        if meta.is_file():
            from allan_ros.io.bags import rosbag2_storage

            storage = rosbag2_storage(path)
            if storage == "mcap":
                return "mcap-dir"
            if storage == "sqlite3":
                return "sqlite3-dir"
            if storage.startswith("compressed-"):
                return "compressed-dir"
            raise InputError(f"{path}: unsupported rosbag2 storage {storage!r}")
        if sorted(path.glob("*.mcap")):
            return "mcap-dir"
        raise InputError(f"{path}: not a rosbag2 directory (no metadata.yaml, no .mcap file)")
    try:
        with open(path, "rb") as f:
            head = f.read(16)
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if head.startswith(_MCAP_MAGIC):
        return "mcap"
    if head.startswith(_SQLITE_MAGIC):
        return "sqlite3"
    if head.startswith(_BAG1_MAGIC):
        return "ros1"
    suffix = path.suffix.lower()
    if suffix in _CSV_SUFFIXES:
        return "csv"
    if not head:
        raise InputError(f"{path}: empty file, not a recording")
    if suffix == ".mcap":
        raise InputError(f"{path}: not an MCAP file (bad magic)")
    if suffix == ".db3":
        raise InputError(f"{path}: not a sqlite3 rosbag2 file (bad header)")
    if suffix == ".bag":
        raise InputError(f"{path}: not a ROS 1 bag (bad header, only bag format 2.0 is read)")
    raise InputError(f"{path}: not a recognised recording (MCAP, rosbag2, ROS 1 bag or CSV)")


def read_bag(
    path: str | os.PathLike[str],
    *,
    topic: TopicArg = None,
    time_base: str = "header",
    progress: ProgressCallback | None = None,
    fast: bool = True,
) -> dict[str, tuple[ImuSamples, dict[str, Any]]]:
    """Read IMU samples and per-topic metadata from a recording.

    Parameters
    ----------
    path : path-like
        A ``.mcap`` file, a rosbag2 directory (MCAP or sqlite3 storage), a ``.db3`` file, a ROS 1
        ``.bag``, or a CSV/TSV file (read with :func:`read_csv` defaults, header names mapped).
    topic : str, list of str, '*' or None
        See :func:`select_topics`. Ignored for CSV (whose key is ``'csv'``).
    time_base : {'header', 'log'}
        ``header.stamp`` or the recorder's log time, in seconds.
    progress : callable, optional
        ``progress(bytes_done, bytes_total)``; the library never prints.
    fast : bool
        Use the vectorised MCAP decoder (default). False reads MCAP with rosbags instead (slow,
        for cross-checks).

    Returns
    -------
    dict
        ``topic -> (ImuSamples, metadata)``; metadata keys: ``path``, ``storage``, ``topic``,
        ``msgtype``, ``message_count``, ``frame_id``, ``frame_ids`` (distinct ids seen, at most
        10), ``time_base``, ``reader`` ('fast' or 'rosbags'), ``lost`` (list of one-line notes
        about unreadable data: truncation, corrupt chunks, undecodable messages; empty if
        none), ``n_lost_messages`` (known lost messages, a lower bound), ``notes``.

    Raises
    ------
    InputError
        Missing file, not a recording, unreadable, no/ambiguous/wrong-type/empty topic.
    """
    check_time_base(time_base)
    p = Path(path)
    kind = _sniff(p)
    if kind == "csv":
        from allan_ros.io.csv_reader import read_csv

        data = read_csv(p)
        samples = data.to_imu(drop_invalid=True)
        meta = {
            "path": str(p),
            "storage": "csv",
            "topic": "csv",
            "msgtype": "csv",
            "message_count": len(samples),
            "frame_id": "",
            "frame_ids": [],
            "time_base": "csv",
            "reader": "csv",
            "lost": (
                [f"{data.n_invalid} rows with NaN/inf/empty cells dropped"]
                if data.n_invalid else []
            ),
            "n_lost_messages": int(data.n_invalid),
            "notes": [],
        }
        return {"csv": (samples, meta)}
    if kind in ("mcap", "mcap-dir") and fast:
        from allan_ros.io.mcap_fast import read_mcap

        return read_mcap(p, topic=topic, time_base=time_base, progress=progress)
    from allan_ros.io.bags import read_rosbags

    return read_rosbags(p, topic=topic, time_base=time_base, progress=progress)


def read_imu(
    path: str | os.PathLike[str],
    *,
    topic: TopicArg = None,
    time_base: str = "header",
    progress: ProgressCallback | None = None,
) -> dict[str, ImuSamples]:
    """Read IMU samples per topic (docs/API.md); :func:`read_bag` also gives the metadata.

    Parameters
    ----------
    path, topic, time_base, progress
        As for :func:`read_bag`.

    Returns
    -------
    dict
        ``topic -> ImuSamples`` (t in s, gyro in rad/s, accel in m/s^2).
    """
    return {
        k: s for k, (s, _meta) in read_bag(
            path, topic=topic, time_base=time_base, progress=progress
        ).items()
    }


def list_topics(path: str | os.PathLike[str]) -> dict[str, tuple[str, int]]:
    """All topics of a recording: ``topic -> (message type, message count)``.

    Counts come from the index/summary when present (MCAP summary, rosbag2 metadata) and are -1
    when unknown without a full scan.
    """
    p = Path(path)
    kind = _sniff(p)
    if kind == "csv":
        raise InputError(f"{p}: a CSV file has no topics")
    if kind in ("mcap", "mcap-dir"):
        from allan_ros.io.mcap_fast import mcap_topics

        return mcap_topics(p)
    from allan_ros.io.bags import rosbags_topics

    return rosbags_topics(p)


def list_imu_topics(path: str | os.PathLike[str]) -> list[str]:
    """The ``sensor_msgs/msg/Imu`` topics of a recording, sorted."""
    return sorted(t for t, (ty, _n) in list_topics(path).items() if ty == IMU_TYPE)


from allan_ros.io.csv_reader import CsvData, read_csv  # noqa: E402

__all__ = [
    "ALL_IMU_TOPICS",
    "IMU_TYPE",
    "CsvData",
    "InputError",
    "ProgressCallback",
    "list_imu_topics",
    "list_topics",
    "ns_to_seconds",
    "read_bag",
    "read_csv",
    "read_imu",
    "select_topics",
    "stamps_to_seconds",
    "timing_report",
]
