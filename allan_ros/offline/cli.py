"""``allan_offline``: IMU noise analysis of recordings (rosbag2 MCAP/sqlite3, ROS 1 bags, CSV).

For every input and IMU topic the tool reads the samples (``header.stamp`` or log time, never
interpolated or re-sorted), reports the timing (rate, jitter, gaps, out-of-order stamps), pools
the overlapping Allan variance over the static, gap-free windows (the same
:func:`allan_ros.pipeline.analysis.analyze` the live analyzer uses; NIST SP 1065 eq. 11), fits the
IEEE Std 952 noise model and writes ``imu.yaml`` (Kalibr), ``report.json`` (schema 1),
``allan.csv`` and ``allan.png``.

A gyro-only or accel-only IMU (a CSV with one sensor's three columns, a bag whose other sensor is
"not provided": all zero or covariance[0] == -1) gets the report of that sensor; ``--sensor``
restricts a full IMU to one. A CSV file without gyro/accel columns (e.g. one fractional-frequency
column) is analysed
generically (overlapping Allan deviation per column, ``sensors.data`` in the report, no Kalibr
block).

Several inputs, or a directory of recordings, are processed in parallel worker processes, each
writing into ``OUT/<input name>/``; a summary table (one row per input and IMU) is printed and
written to ``OUT/summary.csv``.

Exit codes: 0 ok, 1 analysis failure (e.g. a record too short), 2 usage or input error. With
several inputs the exit code is the worst one.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from allan_ros.offline.guards import (
    MAX_PER_DECADE,
    Parser,
    UsageError,
    argument_type,
    cap_jobs,
    closed_stdout_exits_quietly,
    delimiter_arg,
    escape_name,
    in_range,
    jobs_arg,
    quiet,
    renamed,
)
from allan_ros.offline.inputs import (
    RECORDING_SUFFIXES,
    csv_skip_reason,
    expand_inputs,
    input_names,
)
from allan_ros.offline.options import EXIT_FAILURE, EXIT_OK, EXIT_USAGE, PROG, Options
from allan_ros.offline.process import (
    AnalysisFailure,
    Outcome,
    analysis_config,
    one_line,
    process_input,
)
from allan_ros.offline.summary import (
    SUMMARY_FIELDS,
    format_table,
    summary_csv,
    summary_row,
)
from allan_ros.pipeline.long_tau import LONG_KINDS, check_kinds

# the names this module had before the options and the per-input work moved out
__all__ = ["EXIT_FAILURE", "EXIT_OK", "EXIT_USAGE", "PROG", "AnalysisFailure", "Options",
           "Outcome", "UsageError", "analysis_config", "build_parser", "main",
           "options_from_args", "parse_taus", "process_input", "run_inputs"]

TAU_CHOICES = ("octave", "decade", "all")

EPILOG = """\
inputs:
  a rosbag2 directory (metadata.yaml; MCAP or sqlite3 storage), a bare .mcap, a .db3, a ROS 1
  .bag, a .csv/.tsv file, or a directory of such recordings (searched recursively; a rosbag2
  directory counts as one input).

outputs (in --out; with several inputs in --out/<input name>/, plus --out/summary.csv):
  imu.yaml     Kalibr IMU noise model (not for generic CSV data)
  report.json  full report, schema 1 (input timing, gaps, lost data, curves, fitted terms)
  allan.csv    the Allan deviation curves with confidence bounds
  allan.png    the plot (needs matplotlib)
  --export     each consumer's noise file too: OpenVINS, VINS, ORB-SLAM3, GTSAM,
               robot_localization, PX4, MATLAB (docs/exports.md)
  several IMU topics of one input get the topic as a file-name prefix.

exit codes: 0 ok, 1 analysis failure (record too short, ...), 2 usage or input error.

examples:
  allan_offline rosbag2_2024_06_01/ --out imu_noise
  allan_offline robot.mcap --topic /imu/data_raw --json > report.json
  allan_offline fleet_bags/ --topic '*' --jobs 4
  allan_offline /shared/fleet_bags/ --topic '*' --scheduler tcp://head:8786 --out /shared/out
  allan_offline log.csv --columns t,gx,gy,gz,ax,ay,az --gyro-unit deg/s --accel-unit g
  allan_offline gyro_log.csv --columns t,gx,gy,gz      # a gyro-only IMU
  allan_offline clock.csv --columns y --rate 1
"""


# ---------------------------------------------------------------------------------------------
# options


def parse_taus(text: str) -> str | int:
    """``--taus``: 'octave', 'decade', 'all' or a positive int (points per decade)."""
    t = text.strip().lower()
    if t in TAU_CHOICES:
        return t
    try:
        p = int(t)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected octave, decade, all or points per decade (int >= 1), got {text!r}"
        ) from None
    if not 1 <= p <= MAX_PER_DECADE:
        raise argparse.ArgumentTypeError(
            f"points per decade must be in 1 .. {MAX_PER_DECADE}, got {p}")
    return p


@argument_type
def _scheduler(text: str) -> Any:
    from allan_ros.offline.scheduler import parse_scheduler

    return parse_scheduler(text)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``allan_offline``."""
    p = Parser(
        prog=PROG,
        description="IMU noise analysis (Allan deviation, IEEE 952 fit, Kalibr imu.yaml) of "
                    "rosbag2 (MCAP, sqlite3), ROS 1 bags and CSV files.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("inputs", nargs="+", metavar="INPUT",
                   help="recording(s): bag directory, .mcap, .db3, .bag, .csv/.tsv, or a "
                        "directory of recordings")
    p.add_argument("-o", "--out", default=None, metavar="DIR",
                   help="output directory (default ./allan_out; with --json and no --out "
                        "nothing is written); nothing is written outside it")
    _add_topic_args(p)
    _add_csv_args(p)
    _add_analysis_args(p)
    _add_output_args(p)
    return p


def _add_topic_args(p: argparse.ArgumentParser) -> None:
    """The 'topics and time' group: which topics, which time base, the rate."""
    g = p.add_argument_group("topics and time")
    g.add_argument("-t", "--topic", action="append", metavar="TOPIC",
                   help="sensor_msgs/msg/Imu topic (repeatable); '*' = every Imu topic; "
                        "default: the only Imu topic of the recording")
    g.add_argument("--all-topics", action="store_true", help="same as --topic '*'")
    g.add_argument("--time-base", choices=("header", "log"), default="header",
                   help="header.stamp (default) or the recorder's log time")
    g.add_argument("--rate", type=in_range(0.0, 1e7), metavar="HZ",
                   help="sample rate [Hz], up to 1e7 (default: from the stamps; required for "
                        "a CSV file without time column; refused when it contradicts them)")


def _add_csv_args(p: argparse.ArgumentParser) -> None:
    """The 'CSV input' group: columns, units, delimiter."""
    c = p.add_argument_group("CSV input")
    c.add_argument("--columns", metavar="NAMES",
                   help="file columns in order, e.g. t,gx,gy,gz,ax,ay,az,temp ('_' skips a "
                        "column; temp is a die temperature in degC; other names are generic "
                        "data columns, e.g. y); default: from the header or the column count")
    c.add_argument("--gyro-unit", choices=("rad/s", "deg/s"),
                   help="unit of the gyro data (default rad/s, checked: a white noise no MEMS "
                   "gyro has warns); a bag's values are converted too")
    c.add_argument("--accel-unit", choices=("m/s^2", "g", "mg"),
                   help="unit of the accel data (default m/s^2, checked: |a| of 1 or 1000 at "
                   "rest stops with exit 2); a bag's values are converted too")
    c.add_argument("--time-unit", choices=("s", "ms", "us", "ns"),
                   help="unit of the time column (default s; ns for a %%time header)")
    c.add_argument("--delimiter", type=delimiter_arg, metavar="CHAR",
                   help="field separator (default: tab, comma or semicolon from the first "
                        "line, else whitespace)")


def _add_analysis_args(p: argparse.ArgumentParser) -> None:
    """The 'analysis' group: tau grid, static detector, fit range, long-tau curves, baseline."""
    a = p.add_argument_group("analysis")
    a.add_argument("--taus", type=parse_taus, default=10, metavar="GRID",
                   help="tau grid: octave, decade, all (at most 1e6 taus), or points per "
                        "decade 1..1000 (default 10)")
    a.add_argument("--tau-max", type=in_range(0.0, 1e8), metavar="S",
                   help="require averaging times up to S seconds, at most 1e8 (fails, saying "
                        "how long a record is needed, when the static data are too short)")
    a.add_argument("--confidence", type=float, default=0.683, metavar="P",
                   help="two-sided confidence level of the bounds (default 0.683)")
    a.add_argument("--kalibr-mode", choices=("max", "mean"), default="max",
                   help="imu.yaml value over the axes: worst (default) or mean")
    a.add_argument("--no-static-detection", action="store_true",
                   help="use every gap-free stretch instead of the detected static windows")
    a.add_argument("--gyro-noise-sigma", "--gyro-sigma", dest="gyro_sigma",
                   action=renamed("--gyro-noise-sigma"),
                   type=in_range(1e-9, 10.0, lo_open=False), metavar="RAD_S",
                   help="static detector: per-sample gyro noise [rad/s], 1e-9..10 (default: "
                   "learnt from the quietest windows of the record, in its own units)")
    a.add_argument("--accel-noise-sigma", "--accel-sigma", dest="accel_sigma",
                   action=renamed("--accel-noise-sigma"),
                   type=in_range(1e-9, 100.0, lo_open=False), metavar="M_S2",
                   help="static detector: per-sample accel noise [m/s^2], 1e-9..100 (default: "
                        "learnt from the data)")
    a.add_argument("--min-static-s", "--min-static", dest="min_static",
                   action=renamed("--min-static-s"), type=in_range(0.0, 86400.0), metavar="S",
                   help="static detector: shortest window used [s], up to 86400 (default 5)")
    a.add_argument("--fit-tau-min-s", "--fit-tau-min", dest="fit_tau_min",
                   action=renamed("--fit-tau-min-s"), type=in_range(0.0, 1e9), metavar="S",
                   help="fit the noise model from this tau [s] on (default: from the data, "
                   "leaving out the short taus a sensor's low-pass filter shapes)")
    a.add_argument("--fit-tau-max-s", "--fit-tau-max", dest="fit_tau_max",
                   action=renamed("--fit-tau-max-s"), type=in_range(0.0, 1e9), metavar="S",
                   help="fit the noise model up to this tau [s] (default: every tau)")
    a.add_argument("--no-auto-fit-range", action="store_true",
                   help="fit every tau (no automatic exclusion of filter-shaped short taus)")
    a.add_argument("--robust", action="store_true",
                   help="clip each sample's deviation from its 1 s running median at 6 robust "
                        "sigmas before the Allan sums (heavy tails, spikes); off by default: "
                        "where the tails are the sensor's real noise the clipped N is low")
    a.add_argument("--gyro-lowpass-hz", type=in_range(0.0, 1e6), metavar="HZ",
                   help="the gyro's output low-pass cutoff [Hz] (an LSM9DS1: LPF1 of its ODR, "
                        "5/19/38/76/100/100 Hz at 14.9 ... 952 Hz): the gyro fit starts at "
                        "10/HZ or later (default: found from the data alone)")
    a.add_argument("--kind", type=_kinds_arg, default=(), metavar="LIST",
                   help="long-tau curves beside OADEV, comma-separated: "
                        + ", ".join(LONG_KINDS) + " (on the longest static window; stored "
                        "in report.json as long_curves, dashed in the plot)")
    a.add_argument("--max-gap-factor", type=in_range(1.0, 1000.0), default=1.5, metavar="F",
                   help="a stamp step above F nominal periods is a gap that splits a window, "
                        "F in (1, 1000] (default 1.5)")
    a.add_argument("--sensor", choices=("gyro", "accel"),
                   help="analyse only this sensor of the IMU (default: every sensor the "
                        "recording has; a gyro-only or accel-only log is found by itself)")
    a.add_argument("--rostopic", metavar="TOPIC",
                   help="rostopic written into imu.yaml (default: the analysed topic)")
    a.add_argument("--baseline", metavar="REPORT",
                   help="test the record's static data block by block against this "
                        "report.json (or a directory holding one), as the live analyzer's "
                        "monitor does: the report's monitor block and a warning per alarm "
                        "(docs/monitoring.md)")


def _add_output_args(p: argparse.ArgumentParser) -> None:
    """The 'output' group: what is written or printed, workers, progress."""
    o = p.add_argument_group("output")
    o.add_argument("--json", action="store_true",
                   help="print the report as JSON on stdout (nothing else goes to stdout)")
    o.add_argument("--no-plot", action="store_true", help="do not write allan.png")
    o.add_argument("--export", type=_exports_arg, metavar="LIST",
                   help="consumers' noise files to write, comma-separated: kalibr (imu.yaml, "
                        "the default; imu_chain.yaml too for several topics), openvins, vins, "
                        "orbslam3, gtsam, robot_localization, px4, matlab, or all "
                        "(docs/exports.md)")
    o.add_argument("-j", "--jobs", type=jobs_arg, metavar="N",
                   help="worker processes for several inputs (default min(cpus, inputs); "
                        "capped at 2 x cpus and at the number of inputs)")
    o.add_argument("--scheduler", type=_scheduler, metavar="ADDRESS",
                   help="one task per input and IMU topic on a Dask cluster: the address of a "
                        "running 'dask scheduler' (tcp://host:8786) or local[:N] (N local "
                        "worker processes); needs pip install 'allan_ros[fleet]'; inputs and "
                        "--out on storage every worker sees (README: Fleet)")
    o.add_argument("-q", "--quiet", action="store_true",
                   help="no progress bar and no notes on stderr (errors are still printed)")
    o.add_argument("--progress", action="store_true",
                   help="always draw the progress bar (default: on a terminal, large inputs)")


def options_from_args(args: argparse.Namespace) -> Options:
    """Validate the parsed flags and turn them into :class:`Options` (UsageError if bad)."""
    if not (0.0 < args.confidence < 1.0):
        raise UsageError(f"--confidence must be in (0, 1), got {args.confidence}")
    if not (args.max_gap_factor > 1.0):
        raise UsageError(f"--max-gap-factor must be > 1, got {args.max_gap_factor}")
    if args.fit_tau_min is not None and args.fit_tau_max is not None \
            and not args.fit_tau_min < args.fit_tau_max:
        raise UsageError(f"--fit-tau-min-s ({args.fit_tau_min} s) must be below --fit-tau-max-s "
                         f"({args.fit_tau_max} s)")
    if getattr(args, "scheduler", None) is not None and args.jobs:
        raise UsageError("--jobs and --scheduler exclude each other (the cluster's workers "
                         "do the work)")
    topics: tuple[str, ...] | None = None
    if args.all_topics or (args.topic and "*" in args.topic):
        topics = ("*",)
    elif args.topic:
        topics = tuple(dict.fromkeys(args.topic))
    return Options(
        topics=topics, time_base=args.time_base, rate=args.rate, columns=args.columns,
        gyro_unit=args.gyro_unit, accel_unit=args.accel_unit, time_unit=args.time_unit,
        delimiter=args.delimiter, taus=args.taus, tau_max=args.tau_max,
        confidence=args.confidence, kalibr_mode=args.kalibr_mode,
        detect_static=not args.no_static_detection, gyro_sigma=args.gyro_sigma,
        accel_sigma=args.accel_sigma, min_static=args.min_static,
        max_gap_factor=args.max_gap_factor, fit_tau_min=args.fit_tau_min,
        fit_tau_max=args.fit_tau_max, fit_auto_range=not args.no_auto_fit_range,
        robust=args.robust, gyro_lowpass=args.gyro_lowpass_hz,
        rostopic=args.rostopic, sensor=args.sensor, plot=not args.no_plot,
        json=args.json, quiet=args.quiet,
        progress="never" if args.quiet else ("always" if args.progress else "auto"),
        exports=args.export,
        kind=args.kind, baseline=_baseline_arg(args.baseline),
    )


def _baseline_arg(path: str | None) -> str | None:
    """``--baseline``: a readable report.json (UsageError otherwise)."""
    if path is None:
        return None
    from allan_ros.monitor.offline import load_baseline

    try:
        load_baseline(path)
    except ValueError as exc:
        raise UsageError(f"--baseline: {exc}") from None
    return path


def _kinds_arg(text: str) -> tuple[str, ...]:
    try:
        return check_kinds(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _exports_arg(text: str) -> tuple[str, ...]:
    from allan_ros.report.exports import parse_exports

    try:
        return parse_exports(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


# ---------------------------------------------------------------------------------------------
# main


def _err(text: str) -> None:
    print(escape_name(text), file=sys.stderr)


@closed_stdout_exits_quietly
@quiet
def main(argv: list[str] | None = None) -> int:
    """Run ``allan_offline``; returns the exit code (0 ok, 1 analysis failure, 2 usage/input)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        opts = options_from_args(args)
    except UsageError as exc:
        _err(f"{PROG}: error: {exc}")
        return EXIT_USAGE
    except SystemExit as exc:  # --help
        return int(exc.code or 0) if isinstance(exc.code, int) else EXIT_USAGE

    from allan_ros.pipeline.checks import out_conflict
    from allan_ros.report.write import atomic_write_text, report_json, safe_join

    # --json without --out: the report goes to stdout and no file is written
    out_root: Path | None = None
    if args.out is not None or not opts.json:
        out_arg = "allan_out" if args.out is None else args.out
        bad_out = out_conflict(out_arg, args.inputs)
        if bad_out:
            _err(f"{PROG}: error: {bad_out}")
            return EXIT_USAGE
        out_root = Path(out_arg)
        try:
            out_root.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            _err(f"{PROG}: error: cannot create the output directory: {one_line(exc)}")
            return EXIT_USAGE
    skipped: list[tuple[Path, str]] = []
    paths, batch = expand_inputs(args.inputs, exclude=out_root, skipped=skipped)
    for path, why in skipped:
        if not opts.quiet:
            _err(f"{PROG}: note: skipped {escape_name(str(path))}: {why}")
    names = input_names(paths) if batch else None
    displays = [escape_name(str(p)) for p in paths]
    try:
        outcomes = run_inputs(paths, out_root, names, displays, opts,
                              jobs=args.jobs, scheduler=args.scheduler)
    except (UsageError, ValueError) as exc:
        _err(f"{PROG}: error: {one_line(exc)}")
        return EXIT_USAGE
    rows = [r for o in outcomes for r in o.rows]
    code = max((o.code for o in outcomes), default=EXIT_OK)
    if any(o.missing_plot for o in outcomes):
        from allan_ros.report.plot import MISSING_MATPLOTLIB

        _err(MISSING_MATPLOTLIB)
    try:
        if out_root is not None:
            atomic_write_text(safe_join(out_root, "summary.csv"), summary_csv(rows))
    except (OSError, ValueError) as exc:
        _err(f"{PROG}: error: cannot write summary.csv: {one_line(exc)}")
        code = max(code, EXIT_USAGE)
    # one input that gave no analysis: its error lines (stderr) say it all, a table of
    # error rows would print them a second time
    table = batch or any(not str(r.get("status", "")).startswith(("error", "failed"))
                         for r in rows)
    if opts.json:
        reports = [r for o in outcomes for r in o.reports]
        if not batch and len(reports) == 1 and len(rows) == 1:
            sys.stdout.write(report_json(reports[0]))
        else:
            doc = {"schema": 1, "summary": rows, "reports": reports}
            sys.stdout.write(report_json(doc))
        if not opts.quiet and table:
            _err(format_table(rows))
    elif table:
        print(format_table(rows))
    sys.stdout.flush()
    return code


def run_inputs(paths: Sequence[Path], out_root: Path | None, names: Sequence[str] | None,
               displays: Sequence[str], opts: Options, *, jobs: int | None = None,
               scheduler: Any = None) -> list[Outcome]:
    """Process the inputs: one in the main process (``names`` None: outputs straight into
    ``out_root``), a batch in ``out_root/<name>/`` by ``jobs`` worker processes or on a Dask
    ``scheduler`` (:mod:`offline.scheduler`). Each outcome's messages go to stderr as soon as it
    is in; the outcomes come back in input order. ``out_root`` None writes no files
    (``--json`` without ``--out``). With several inputs, ``--progress`` (or a terminal) draws
    one bar over the batch. ValueError/UsageError for an unusable output name or cluster."""
    from allan_ros.report.write import safe_join

    if out_root is None:
        dirs: list[Path | None] = [None] * len(paths)
    else:
        dirs = ([safe_join(out_root, n) for n in names] if names is not None
                else [out_root])
    if scheduler is not None:  # a Dask cluster: allan_ros.offline.scheduler
        from allan_ros.offline.scheduler import FleetError, run_batch

        try:
            return run_batch(list(paths), dirs, list(displays), opts, scheduler,
                             flush=lambda o: _flush(o, opts))
        except FleetError as exc:
            raise UsageError(one_line(exc)) from None
    if names is None:
        outcome = process_input(paths[0], out_root, opts, displays[0], interactive=True)
        _flush(outcome, opts)
        return [outcome]
    n_jobs, note = cap_jobs(jobs, len(paths), os.cpu_count() or 1)
    if note and not opts.quiet:
        _err(f"{PROG}: note: {note}")
    bar = _batch_progress(len(paths), opts)
    outcomes: list[Outcome] = []
    if n_jobs == 1:
        for p, d, disp in zip(paths, dirs, displays):
            outcomes.append(process_input(p, d, opts, disp))
            _flush(outcomes[-1], opts)
            bar.update(len(outcomes))
        return outcomes
    from concurrent.futures import ProcessPoolExecutor, as_completed

    with ProcessPoolExecutor(max_workers=n_jobs) as pool:
        futs = {pool.submit(process_input, p, d, opts, disp): i
                for i, (p, d, disp) in enumerate(zip(paths, dirs, displays))}
        got: dict[int, Outcome] = {}
        for done, fut in enumerate(as_completed(futs), 1):  # the bar as they finish,
            i = futs[fut]                                  # the messages in input order
            try:
                got[i] = fut.result()
            except Exception as exc:  # a crashed worker process
                o = Outcome()
                o.fail(EXIT_FAILURE, displays[i], "",
                       f"{displays[i]}: worker failed: {one_line(exc)}")
                got[i] = o
            bar.update(done)
            while len(outcomes) in got:
                outcomes.append(got.pop(len(outcomes)))
                _flush(outcomes[-1], opts)
    return outcomes


def _batch_progress(n: int, opts: Options) -> Any:
    """One progress bar over a batch of ``n`` inputs (``--progress``, or auto on a
    terminal; the workers draw none)."""
    from allan_ros.offline.progress import Progress

    show = opts.progress == "always" or (opts.progress == "auto" and sys.stderr.isatty())
    return Progress(n, f"{PROG}: {n} input(s)", enabled=show)


def _flush(outcome: Outcome, opts: Options) -> None:
    for m in outcome.messages:
        _err(m)
    outcome.messages = []


__all__ = [
    "EXIT_FAILURE",
    "EXIT_OK",
    "EXIT_USAGE",
    "RECORDING_SUFFIXES",
    "SUMMARY_FIELDS",
    "Options",
    "build_parser",
    "csv_skip_reason",
    "escape_name",
    "expand_inputs",
    "format_table",
    "input_names",
    "main",
    "process_input",
    "run_inputs",
    "summary_csv",
    "summary_row",
]

if __name__ == "__main__":
    sys.exit(main())
