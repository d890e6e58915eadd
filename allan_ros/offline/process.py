"""One input of ``allan_offline``: read it, analyse each IMU topic, write its files
(:func:`process_input`, the task of the ``--jobs`` pool and of the Dask runner alike) and hand
back an :class:`Outcome`."""

from __future__ import annotations

import functools
import math
import os
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from allan_ros.offline.guards import (
    quiet,
    refuse,
    split_hint,
)
from allan_ros.offline.inputs import (
    masked_note,
    read_input,
    report_input,
)
from allan_ros.offline.options import EXIT_FAILURE, EXIT_OK, EXIT_USAGE, PROG, Options
from allan_ros.offline.summary import (
    blank_row,
    summary_row,
)
from allan_ros.report.types import as_report

if TYPE_CHECKING:
    from allan_ros.io.common import RecordingMeta

PROGRESS_MIN_BYTES = 16 << 20
"""Inputs at least this large get a progress bar on a terminal (``--progress`` forces it)."""


class AnalysisFailure(Exception):
    """The input was read but could not be analysed (exit code 1)."""


def analysis_config(opts: Options, rostopic: str | None = None) -> Any:
    """The :class:`allan_ros.pipeline.analysis.AnalysisConfig` the options describe.

    ``rostopic`` (the analysed topic) goes into ``imu.yaml`` unless ``--rostopic`` overrides.
    """
    from allan_ros.pipeline.analysis_config import AnalysisConfig
    from allan_ros.pipeline.segments import DetectorConfig

    det: dict[str, Any] = {}
    if opts.gyro_sigma is not None:
        det["gyro_sigma"] = opts.gyro_sigma
    if opts.accel_sigma is not None:
        det["accel_sigma"] = opts.accel_sigma
    if opts.min_static is not None:
        det["min_static_s"] = opts.min_static
    kw: dict[str, Any] = {}
    topic = opts.rostopic or rostopic
    if topic:
        kw["rostopic"] = topic
    return AnalysisConfig(taus=opts.taus, detect_static=opts.detect_static,
                          detector=DetectorConfig(**det), max_gap_factor=opts.max_gap_factor,
                          confidence=opts.confidence, kalibr_mode=opts.kalibr_mode,
                          fs=opts.rate, fit_tau_min_s=opts.fit_tau_min,
                          accel_unit_given=opts.accel_unit is not None,
                          gyro_unit_given=opts.gyro_unit is not None,
                          fit_tau_max_s=opts.fit_tau_max, fit_auto_range=opts.fit_auto_range,
                          gyro_lowpass_hz=opts.gyro_lowpass, kinds=opts.kind,
                          robust=opts.robust, **kw)



@dataclass
class Outcome:
    """What a worker hands back: summary rows, exit code, messages for stderr, reports.

    ``parts``: how many analyses (one per IMU topic) the input holds; see
    :func:`process_input`'s ``part``.
    """

    rows: list[dict[str, Any]] = field(default_factory=list)
    code: int = EXIT_OK
    messages: list[str] = field(default_factory=list)
    reports: list[dict[str, Any]] = field(default_factory=list)
    missing_plot: bool = False
    parts: int = 1

    def fail(self, code: int, display: str, topic: str, message: str) -> None:
        self.code = max(self.code, code)
        kind = "error" if code == EXIT_USAGE else "analysis failed"
        self.messages.append(f"{PROG}: {kind}: {message}")
        self.rows.append(blank_row(display, topic, status=f"{'error' if code == 2 else 'failed'}: "
                                                      f"{message}"))


def _tau_max_m(opts: Options, fs: float) -> int:
    """Smallest averaging factor of the ``--taus`` grid with tau >= ``--tau-max``."""
    from allan_ros.allan.taus import tau_grid

    assert opts.tau_max is not None
    target = opts.tau_max * fs * (1.0 - 1e-9)
    if opts.taus == "all":          # every m: no grid to build (it would be tau_max * fs long)
        return max(1, math.ceil(target))
    n_big = int(4.0 * opts.tau_max * fs) + 16
    m = tau_grid(n_big, fs, opts.taus, kind="oadev")
    above = m[m >= target]
    return int(above[0]) if above.size else max(1, math.ceil(target))


def _need_text(opts: Options, cfg: Any, fs: float | None) -> str:
    """How much static, gap-free record the analysis needs, in words."""
    dt = 1.0 / fs if fs else 0.0
    det = cfg.detector
    edge = 2.0 * (det.window_s if det.trim_s is None else max(det.window_s, det.trim_s))
    base = (det.min_static_s + edge) if opts.detect_static else 3.0 * dt
    if opts.tau_max and fs:
        m = _tau_max_m(opts, fs)
        # overlapping Allan deviation at m needs N - 2m >= 2 phase points, N = n + 1 samples
        need = max(base, (2 * m + 1) * dt + (edge if opts.detect_static else 0.0))
        what = (f"tau = {m * dt:.4g} s (the first --taus grid point >= --tau-max "
                f"{opts.tau_max:g} s) needs a window of 2 tau + 1 sample"
                + (f" plus {edge:g} s of detector edges" if opts.detect_static else ""))
    else:
        need = base
        what = (f"the static detector needs {det.min_static_s:g} s (--min-static) plus "
                f"{edge:g} s of edges" if opts.detect_static else "at least 3 samples")
    return f"{what}: record at least {math.ceil(need * 10.0) / 10.0:.1f} s of static, " \
           "gap-free data"


def _analyse_imu(samples: Any, meta: RecordingMeta, opts: Options, display: str,
                 phase: Callable[[str], None] | None, given_temperature: Any = None
                 ) -> dict[str, Any]:
    from allan_ros.io import InputError, timing_report
    from allan_ros.io.common import one_sensor
    from allan_ros.pipeline.analysis import analyze, estimate_rate, static_windows
    from allan_ros.pipeline.checks import LimitError, check_grid, timing_checks

    topic = meta.get("topic", "")
    cfg = analysis_config(opts, topic if meta.get("storage") != "csv" else None)
    header_units = meta.get("units") or {}
    if header_units:        # a unit the CSV header states is a given unit
        cfg = replace(cfg, gyro_unit_given=cfg.gyro_unit_given or "gyro" in header_units,
                      accel_unit_given=cfg.accel_unit_given or "accel" in header_units)
    timing = timing_report(samples.t, gap_factor=opts.max_gap_factor)
    input_meta = report_input(meta, display, timing)
    base = opts.time_base if meta.get("storage") != "csv" else "csv"
    input_meta["checks"] = refuse(f"{display} {topic}", timing_checks(
        samples.t, rate=opts.rate, time_base=base)) + [
        {"check": "sensor_not_provided", "severity": "warning",
         "message": f"{why}: the {sensor} is not provided (sensor_msgs/Imu) and left out; "
                    f"{one_sensor(samples.sensors[0])} report"}
        for sensor, why in (meta.get("not_provided") or {}).items()]

    temperature, temperature_info = _temperature(meta, opts, given_temperature)
    if temperature_info is not None:
        input_meta["temperature"] = temperature_info

    def rate() -> float | None:    # only for the messages and the --tau-max grid check
        try:
            return float(cfg.fs) if cfg.fs else estimate_rate(samples.t)
        except ValueError:
            return None

    try:
        fs = rate() if opts.tau_max and opts.taus == "all" else None
        if fs:   # the grid --tau-max asks for
            check_grid(2 * _tau_max_m(opts, fs) + 2, "all",
                       what=f"--tau-max {opts.tau_max:g} s with --taus all at {fs:.6g} Hz")
        monitored = bool(opts.baseline) or temperature is not None
        # the windows are found once: the analysis and the offline monitor share them
        static = static_windows(samples, cfg) if monitored and not cfg.robust else None
        blocks = _monitor_blocks(samples, cfg, opts, temperature, static, display, topic) \
            if monitored else {}
        notes = ([f"rostopic {cfg.rostopic} is a placeholder: a CSV input names no topic; set "
                  "the one your bags use with --rostopic"]
                 if meta.get("storage") == "csv" and not opts.rostopic else [])
        report = analyze(samples, cfg, input_meta=input_meta, progress=phase, static=static,
                         blocks=blocks, kalibr_notes=notes)
    except LimitError as exc:
        raise InputError(f"{display} {topic}: {exc}") from None
    except ValueError as exc:
        raise AnalysisFailure(f"{display} {topic}: {exc}; {_need_text(opts, cfg, rate())}"
                              f"{split_hint(timing, base)}") from None
    refuse(f"{display} {topic}", report["input"]["checks"])
    _check_tau_max(report, opts, cfg, display, topic)
    return report


def _monitor_blocks(samples: Any, cfg: Any, opts: Options, temperature: Any, static: Any,
                    display: str, topic: str) -> dict[str, Any]:
    """The offline monitor's report blocks (``monitor`` with ``--baseline``, ``temperature``
    with a die temperature): :func:`allan_ros.monitor.offline.record_blocks`."""
    from allan_ros.monitor.offline import load_baseline, record_blocks

    try:
        baseline = load_baseline(opts.baseline) if opts.baseline else None
        return record_blocks(samples, cfg, baseline, opts.baseline or "",
                             temperature=temperature, with_monitor=bool(opts.baseline),
                             static=static)
    except ValueError as exc:
        raise AnalysisFailure(f"{display} {topic}: --baseline: {exc}") from None


def _temperature(meta: RecordingMeta, opts: Options, given: Any = None
                 ) -> tuple[tuple[Any, Any] | None, dict[str, Any] | None]:
    """The die temperature beside the IMU data on the IMU's time base: ``given`` (a CSV's
    temperature column), else a bag's ``sensor_msgs/Temperature`` topic
    (:mod:`allan_ros.io.temperature`), or None; and what was used, left out or could not be
    read, for the report's ``input.temperature`` (None: no temperature at all)."""
    from allan_ros.io import InputError, list_topics
    from allan_ros.io.common import TEMPERATURE_TYPE
    from allan_ros.io.temperature import read_temperature, temperature_topic

    if given is not None:
        return _temperature_info(given, given.topic, "the CSV's temperature column")
    if meta.get("storage") == "csv" or not meta.get("path"):
        return None, None
    try:
        topics = list_topics(meta["path"])
        topic, why = temperature_topic(topics, meta.get("topic", ""))
        if topic is None:
            several = sum(ty == TEMPERATURE_TYPE for ty, _n in topics.values())
            return None, ({"topic": None, "note": why} if several else None)
        temp = read_temperature(meta["path"], topic, opts.time_base)
    except InputError as exc:
        return None, {"topic": None, "note": one_line(exc)}
    return _temperature_info(temp, topic, why)


def _temperature_info(temp: Any, topic: str, why: str
                      ) -> tuple[tuple[Any, Any] | None, dict[str, Any]]:
    """``(t, degC)`` of a :class:`~allan_ros.io.temperature.Temperature` (None when empty)
    and the report's ``input.temperature`` block for it."""
    info: dict[str, Any] = {"topic": topic, "why": why, "messages": len(temp)}
    if temp.n_left_out:
        info["left_out"] = temp.n_left_out
        info["note"] = (f"{temp.n_left_out} temperature reading(s) undecodable or outside "
                        "-100..200 degC, left out")
    return ((temp.t, temp.celsius) if len(temp) else None), info


def _check_tau_max(report: Mapping[str, Any], opts: Options, cfg: Any, display: str,
                   topic: str) -> None:
    if not opts.tau_max:
        return
    rep = as_report(report)
    fs = float(rep.sample_rate_hz or 0.0)
    longest = float(rep.windows.get("longest_s") or 0.0)
    taus = [max(ax.curve.tau, default=0.0) for s in rep.sensors.values() for ax in s]
    reached = float(min(taus, default=0.0))
    if reached * fs < _tau_max_m(opts, fs) - 0.5:
        raise AnalysisFailure(
            f"{display} {topic}: record too short for tau up to {opts.tau_max:g} s: the longest "
            f"static, gap-free window is {longest:.1f} s (largest tau {reached:.1f} s); "
            f"{_need_text(opts, cfg, fs)}"
        )


def _analyse_generic(data: Any, opts: Options, display: str) -> dict[str, Any]:
    """Overlapping Allan deviation of generic CSV columns (``sensors.data``, no Kalibr):
    :func:`allan_ros.pipeline.analysis.analyze_columns`, with the CLI's messages and exit codes."""
    from allan_ros.io import InputError, timing_report
    from allan_ros.pipeline.analysis import RecordTooShort, analyze_columns
    from allan_ros.pipeline.checks import LimitError, timing_checks

    cfg = analysis_config(opts)
    fs = float(data.rate_hz)
    t = data.times()
    timing = timing_report(t, gap_factor=opts.max_gap_factor)
    found = refuse(display, timing_checks(t, rate=opts.rate, time_base="csv")
                   if data.t is not None else [])
    meta = {"path": data.path, "storage": "csv", "topic": "data", "msgtype": "csv",
            "message_count": len(data), "columns": list(data.names),
            "lost": masked_note(data), "checks": found, **({"units": dict(data.units)}
                                                            if data.units else {})}
    try:
        report = analyze_columns(data.data, t, data.valid, fs, cfg,
                                 input_meta=report_input(meta, display, timing))
    except RecordTooShort as exc:
        need = _need_text(replace(opts, detect_static=False), cfg, fs)
        raise AnalysisFailure(f"{display}: {exc}; {need}") from None
    except LimitError as exc:
        raise InputError(f"{display}: {exc}") from None
    except ValueError as exc:
        raise AnalysisFailure(f"{display}: {exc}") from None
    refuse(display, report["input"]["checks"])
    _check_tau_max(report, replace(opts, detect_static=False), cfg, display, "")
    return report


@quiet
def process_input(path: str | os.PathLike[str], out_dir: str | os.PathLike[str] | None,
                  opts: Options, display: str | None = None, *,
                  interactive: bool = False, part: int | None = None) -> Outcome:
    """Read, analyse and write one input (the worker of a batch; picklable arguments).

    Parameters
    ----------
    path : path-like
        The recording.
    out_dir : path-like or None
        Directory for its outputs (created); None writes no files (``--json`` without
        ``--out``: the reports come back in the outcome).
    opts : Options
    display : str, optional
        Name of the input in messages and the summary (default: the path).
    interactive : bool
        Draw the progress bar (main process only).
    part : int, optional
        Analyse only the ``part``-th of the input's analyses (one per IMU topic, in the order
        and with the file names of the whole run); part 0 also reports the read errors. The
        outcome's ``parts`` says how many there are, so that the outcomes of parts
        ``0 .. parts-1`` concatenated equal the whole run's (a distributed batch runs one task
        per part: :mod:`allan_ros.offline.scheduler`). None (default): all of them.

    Returns
    -------
    Outcome
        Never raises for bad input: the errors are in ``code``/``messages``/``rows``.
    """
    from allan_ros.io import InputError
    from allan_ros.offline.progress import Progress

    p = Path(path)
    display = display or str(p)
    res = Outcome()
    show = _show_progress(p, opts, interactive)
    progress = Progress(0, f"reading {p.name}", enabled=show) if show else None
    try:
        per_topic, generic, errors = read_input(p, opts, progress)
    except (InputError, ValueError, OSError) as exc:
        res.fail(EXIT_USAGE, display, ", ".join(opts.topics or ()), one_line(exc))
        return res
    if progress is not None:
        progress.update(progress.total)
    for t, msg in errors if part in (None, 0) else ():
        res.fail(EXIT_USAGE, display, t, msg)
    jobs = _jobs(per_topic, generic, opts, display, show)
    # the topic prefixes the file names only where the input has several IMU topics (an
    # empty one included), or the command line named several; '*' on a bag with one IMU
    # writes imu.yaml
    multi = len(per_topic) + len(errors) > 1 or (
        opts.topics is not None and len(opts.topics) > 1 and opts.topics != ("*",))
    prefixes = _prefixes([topic for topic, _ in jobs], multi and generic is None)
    res.parts = len(jobs)
    chain: list[dict[str, Any]] = []      # the IMU reports, for --export kalibr's imu_chain.yaml
    for index, (topic, run) in enumerate(jobs):
        if part is not None and index != part:
            continue
        report = _analyse_and_write(run, res, display, "" if topic == "csv" else topic,
                                    out_dir, prefixes[index], opts)
        if report is not None and report.get("kalibr"):
            chain.append(report)
    if (part is None and out_dir is not None and "kalibr" in (opts.exports or ())
            and len(chain) > 1):
        _write_chain(chain, out_dir, opts, res, display)
    return res


def _show_progress(p: Path, opts: Options, interactive: bool) -> bool:
    """Whether reading ``p`` draws a progress bar (a big input on a terminal, or asked)."""
    if not interactive or opts.progress == "never":
        return False
    big = _size(p) >= PROGRESS_MIN_BYTES
    return opts.progress == "always" or (sys.stderr.isatty() and big)


def _jobs(per_topic: Mapping[str, Any], generic: Any, opts: Options, display: str,
          show: bool) -> list[tuple[str, Callable[[], dict[str, Any]]]]:
    """One analysis per IMU topic (or one for generic columns), each a call giving a report."""

    def phase_for(topic: str) -> Callable[[str], None]:
        def phase(text: str) -> None:
            if show:
                sys.stderr.write(f"{topic}: {text} ...\n")
        return phase

    jobs: list[tuple[str, Callable[[], dict[str, Any]]]] = []
    if generic is not None:
        jobs.append(("data", lambda: _analyse_generic(generic, opts, display)))
    for topic, (samples, meta, temperature) in per_topic.items():
        jobs.append((topic, functools.partial(_analyse_imu, samples, meta, opts, display,
                                              phase_for(topic), temperature)))
    return jobs


def _prefixes(topics: list[str], multi: bool) -> list[str]:
    """The file-name prefix of each analysis: '' for a single one, else the topic's safe
    name, made unique in order (``imu``, ``imu_2`` ...)."""
    from allan_ros.report.write import safe_name

    prefixes: list[str] = []
    out = []
    for topic in topics:
        prefix = ""
        if multi:
            base = safe_name(topic)
            prefix, k = base, 2
            while prefix in prefixes:
                prefix, k = f"{base}_{k}", k + 1
            prefixes.append(prefix)
        out.append(prefix)
    return out


def _analyse_and_write(run: Callable[[], dict[str, Any]], res: Outcome, display: str,
                       shown_topic: str, out_dir: str | os.PathLike[str] | None, prefix: str,
                       opts: Options) -> dict[str, Any] | None:
    """Run one analysis, write its files and add its summary row and messages to ``res``;
    the report, or None when it failed (the failure is in ``res``)."""
    from allan_ros.io import InputError
    from allan_ros.report.write import write_outputs

    try:
        report = run()
    except InputError as exc:       # a refused conflict or limit: exit 2, one line
        res.fail(EXIT_USAGE, display, shown_topic, one_line(exc))
        return None
    except AnalysisFailure as exc:
        res.fail(EXIT_FAILURE, display, shown_topic, str(exc))
        return None
    except Exception as exc:  # an unexpected failure must not stop a batch
        res.fail(EXIT_FAILURE, display, shown_topic,
                 f"{display} {shown_topic}: unexpected {type(exc).__name__}: "
                 f"{one_line(exc)}")
        return None
    if not opts.quiet:
        res.messages.extend(_notes(report, display, shown_topic))
    written: dict[str, Any] = {}
    if out_dir is not None:     # None: --json without --out writes no files
        try:
            written = write_outputs(report, out_dir, prefix=prefix, plot=opts.plot,
                                    exports=opts.exports or ("kalibr",))
        except (OSError, ValueError) as exc:
            res.fail(EXIT_USAGE, display, shown_topic,
                     f"cannot write outputs: {one_line(exc)}")
            return None
        if opts.plot and "allan.png" not in written:
            res.missing_plot = True
    res.rows.append(summary_row(report, display, shown_topic))
    if opts.json:
        res.reports.append(report)
    elif not opts.quiet:
        res.messages.append(f"{display} {shown_topic}: wrote "
                            + ", ".join(str(v) for v in written.values()))
    return report


def _write_chain(chain: list[dict[str, Any]], out_dir: str | os.PathLike[str], opts: Options,
                 res: Outcome, display: str) -> None:
    """``--export kalibr`` over several IMUs: their ``imu_chain.yaml``."""
    from allan_ros.report.exports import write_kalibr_chain

    try:
        path = write_kalibr_chain(chain, out_dir)
    except (OSError, ValueError) as exc:
        res.fail(EXIT_USAGE, display, "", f"cannot write the IMU chain: {one_line(exc)}")
    else:
        if not opts.quiet and not opts.json:
            res.messages.append(f"{display}: wrote {path}")


def _size(p: Path) -> int:
    try:
        if p.is_dir():
            return sum(f.stat().st_size for f in p.iterdir() if f.is_file())
        return p.stat().st_size
    except OSError:
        return 0


def one_line(exc: BaseException) -> str:
    text = str(exc) or type(exc).__name__
    if isinstance(exc, OSError) and exc.filename and exc.strerror:
        text = f"{exc.filename}: {exc.strerror}"
    # the library names its keyword arguments; the user knows the flags
    text = text.replace("give the sample rate (rate_hz)", "give the sample rate with --rate HZ")
    return " ".join(text.split())


def _notes(report: Mapping[str, Any], display: str, topic: str) -> list[str]:
    """Warnings for stderr: lost data, gaps, out-of-order stamps."""
    inp = report.get("input", {})
    timing = inp.get("timing", {})
    where = f"{display} {topic}".strip()
    out = [f"{PROG}: warning: {where}: lost data: {note}" for note in inp.get("lost") or []]
    out += [f"{PROG}: warning: {where}: {c['message']}" for c in inp.get("checks") or []]
    if timing.get("n_gaps"):
        out.append(f"{PROG}: note: {where}: {timing['n_gaps']} gap(s) in the stamps; windows "
                   "are split there (no interpolation)")
    if timing.get("n_out_of_order"):
        out.append(f"{PROG}: note: {where}: {timing['n_out_of_order']} out-of-order stamp(s)")
    mon = report.get("monitor") or {}
    out += [f"{PROG}: warning: {where}: monitor: {a['text']}" for a in mon.get("alarms") or []]
    if mon.get("baseline_error"):
        out.append(f"{PROG}: warning: {where}: monitor: {mon['baseline_error']}")
    return out
