"""``allan_fleet``: noise trends per IMU across robots and days, from ``summary.csv`` files.

Reads one or more ``summary.csv`` written by ``allan_offline`` (a directory stands for its
``summary.csv``), groups the rows by IMU (device key + topic) and recording date, writes
``trend.csv`` and ``trend.png`` (white noise N and bias instability B per IMU over time with
their 68.3 % intervals) and flags every IMU whose latest N or B lies outside what its own
history predicts: the statistics are in :mod:`allan_ros.offline.trend`.

Exit codes: 0 no IMU flagged, 1 at least one IMU flagged, 2 usage or input error (one line).
"""

from __future__ import annotations

import argparse
import csv
import io
import math
import re
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from allan_ros.offline.fleet_rows import DATE_FROM, PLAUSIBLE, place_rows
from allan_ros.offline.guards import Parser, UsageError, closed_stdout_exits_quietly, in_range
from allan_ros.offline.trend import (
    TERMS,
    Check,
    Series,
    build_series,
    build_white,
    check_trends,
    flagged_imus,
)

PROG = "allan_fleet"
EXIT_OK, EXIT_FLAGGED, EXIT_USAGE = 0, 1, 2
MISSING_MATPLOTLIB = (f"{PROG}: note: trend.png not written: matplotlib is not installed "
                      "(pip install 'allan_ros[plot]')")

TREND_FIELDS = (
    "device", "topic", "term", "unit", "date", "records", "value", "lo68", "hi68",
    "latest", "history_value", "history_lo68", "history_hi68", "history_dates", "history_p",
    "z", "p", "threshold", "flag", "test", "axis", "factor", "factor_lo95", "factor_hi95",
)
"""Columns of ``trend.csv``: one row per IMU, term and date; the test columns (``history_*``,
``z``, ``p``, ``threshold``, ``flag``, ``test`` ...) on the latest date's row. ``flag``:
``outside`` (the latest value differs from the history: flagged), ``inside``, or empty (not
tested: too little history or no interval). ``test``: ``F`` (the white noise's F test on the
white-test rows, on ``axis``; ``z`` is then the normal score of ``p``) or ``z``; ``factor``:
the latest value over the history's, with its 95 % interval."""

EPILOG = f"""\
The IMU is the device key plus the topic. Device key (default): the input's path without its
dates, times and recording suffix, less the directories all inputs share; or --device-regex
(its group 'device', else group 1) or --device-part (one path component). Date: the record's
start stamp (summary column start_time) when it is a calendar time, else a date in the path.

Test: per IMU and term (gyro N, gyro B, accel N), the latest date against the pooled earlier
dates. White noise N: the live monitor's F test of the Allan variance at its white-test tau
(summary columns *_white_*), per axis; B (and N from older summaries): both uncertainties
combined in log space, from the 68.3 % intervals. Holm's procedure over all tests keeps the
chance of any false flag at --alpha.

outputs (in --out): trend.csv, trend.png (needs matplotlib)
exit codes: {EXIT_OK} no IMU flagged, {EXIT_FLAGGED} an IMU flagged, {EXIT_USAGE} usage or input
error.

examples:
  allan_fleet allan_out/summary.csv
  allan_fleet march/ april/ --device-regex 'robot_(\\d+)' --out trends
"""


#: A finite number >= 0 (allan_offline's option-range type).
_fraction = in_range(0.0, math.inf, lo_open=False)


def _alpha(text: str) -> float:
    v = _fraction(text)
    if not 0 < v < 1:
        raise argparse.ArgumentTypeError(f"expected a probability in (0, 1), got {text!r}")
    return v


def _count(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {v}")
    return v


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``allan_fleet``."""
    p = Parser(prog=PROG, epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
                description="Noise trends per IMU across a fleet: which IMUs are degrading? "
                            "(from allan_offline's summary.csv)")
    p.add_argument("summaries", nargs="+", metavar="SUMMARY",
                   help="summary.csv file(s) of allan_offline, or directories holding one")
    p.add_argument("-o", "--out", type=Path, default=Path("allan_trend"), metavar="DIR",
                   help="output directory for trend.csv and trend.png (default ./allan_trend)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--device-regex", metavar="REGEX",
                   help="device key: re.search on the input path; group 'device', else group 1")
    g.add_argument("--device-part", type=int, metavar="K",
                   help="device key: path component K (0 first, -1 the last)")
    p.add_argument("--date-from", choices=DATE_FROM, default="auto",
                   help="recording date: start stamp, path, or auto (stamp if a calendar "
                        "time, else path; default)")
    p.add_argument("--alpha", type=_alpha, default=0.01,
                   help="family-wise false-alarm probability over all tests (default 0.01)")
    p.add_argument("--min-history", type=_count, default=2, metavar="DATES",
                   help="earlier dates an IMU needs before it is tested (default 2)")
    p.add_argument("--scatter", type=_fraction, default=0.0, metavar="FRACTION",
                   help="day-to-day variation beyond the records' intervals, added in "
                        "quadrature (e.g. 0.05 for 5 %%; default 0)")
    p.add_argument("--no-plot", action="store_true", help="do not write trend.png")
    p.add_argument("-q", "--quiet", action="store_true", help="no table, no notes")
    return p


# ---------------------------------------------------------------------------------------------
# input


def read_summaries(paths: Sequence[str]) -> list[dict[str, str]]:
    """The rows of every summary.csv (UsageError with one line for anything unusable)."""
    rows: list[dict[str, str]] = []
    for raw in paths:
        path = Path(raw)
        if path.is_dir():
            path = path / "summary.csv"
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            why = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
            raise UsageError(f"{path}: cannot read ({why})") from None
        try:
            reader = csv.DictReader(io.StringIO(text))
            fields = reader.fieldnames or []
            got = list(reader)
        except csv.Error as exc:
            raise UsageError(f"{path}: not a CSV file ({exc})") from None
        if "input" not in fields or "topic" not in fields or not any(
                t.column in fields for t in TERMS):
            raise UsageError(f"{path}: not a summary.csv of allan_offline (no input, topic and "
                             f"{TERMS[0].column} columns)")
        rows.extend({k: (v or "") for k, v in r.items() if k is not None} for r in got)
    return rows


# ---------------------------------------------------------------------------------------------
# output


def _g(v: float | None) -> str:
    return "" if v is None else repr(float(v))


def trend_csv(series: Series, checks: Sequence[Check]) -> str:
    """``trend.csv`` text (:data:`TREND_FIELDS`)."""
    by = {(c.device, c.topic, c.term): c for c in checks}
    units = {t.key: t.unit for t in TERMS}
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(TREND_FIELDS)
    for (device, topic), per in series.items():
        for term in TERMS:
            days = per.get(term.key) or []
            c = by.get((device, topic, term.key))
            for k, (date, e) in enumerate(days):
                row = [device, topic, term.key, units[term.key], date.isoformat(), e.records,
                       _g(e.value), _g(e.lo68), _g(e.hi68)]
                if c is not None and k == len(days) - 1:
                    h = c.history
                    flag = "" if c.p is None else ("outside" if c.flagged else "inside")
                    row += ["yes", _g(h.value if h else None), _g(h.lo68 if h else None),
                            _g(h.hi68 if h else None), c.history_dates, _g(c.history_p),
                            _g(c.z), _g(c.p), _g(c.threshold), flag, c.test, c.axis,
                            _g(c.factor), _g(c.interval[0] if c.interval else None),
                            _g(c.interval[1] if c.interval else None)]
                else:
                    row += [""] * 15
                w.writerow(row)
    return buf.getvalue()


def _short(v: float | None) -> str:
    return "-" if v is None else f"{v:.3e}"


def _test_cell(c: Check) -> str:
    if c.p is None:
        return "-"
    return f"F {c.axis}-axis" if c.test == "F" else f"z {c.z:+.1f}"


def _factor_cell(c: Check) -> str:
    if c.factor is None or c.interval is None:
        return "-"
    return f"{c.factor:.3f}x [{c.interval[0]:.3f}, {c.interval[1]:.3f}]"


def format_checks(checks: Sequence[Check]) -> str:
    """The tests as an aligned text table, one line per IMU and term."""
    head = ["device", "topic", "term", "latest", "value", "68 % interval", "history",
            "68 % interval", "test", "factor [95 %]", "verdict"]
    cells = [head]
    for c in checks:
        h = c.history
        verdict = ("not tested" if c.p is None else
                   (f"OUTSIDE ({c.direction})" if c.flagged else "inside"))
        cells.append([
            c.device, c.topic, c.term, c.latest_date.isoformat(), _short(c.latest.value),
            f"[{_short(c.latest.lo68)}, {_short(c.latest.hi68)}]", _short(h.value if h else None),
            f"[{_short(h.lo68 if h else None)}, {_short(h.hi68 if h else None)}]" if h else "-",
            _test_cell(c), _factor_cell(c), verdict])
    widths = [max(len(r[i]) for r in cells) for i in range(len(head) - 1)]
    return "\n".join("  ".join(x.ljust(w) for x, w in zip(r, widths)) + "  " + r[-1]
                     for r in cells)


def render_png(series: Series, checks: Sequence[Check], *, dpi: int = 100) -> bytes | None:
    """``trend.png``: one panel per term, each IMU's values over the dates with 68.3 %
    error bars; flagged IMUs in colour and named, a flagged latest value circled in red over
    the band of its history's 68.3 % interval. None when matplotlib is missing."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.dates as mdates
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    flagged = set(flagged_imus(checks))
    terms = [t for t in TERMS if any(t.key in per for per in series.values())]
    fig, axes = plt.subplots(len(terms) or 1, 1, figsize=(9, 2.8 * max(1, len(terms))),
                             squeeze=False, sharex=True)
    colors = iter(plt.rcParams["axes.prop_cycle"].by_key()["color"] * 10)
    color_of = {imu: next(colors) for imu in sorted(flagged)}
    for ax, term in zip(axes[:, 0], terms):
        for imu, per in series.items():
            days = per.get(term.key)
            if not days:
                continue
            x = [d for d, _e in days]
            y = [e.value for _d, e in days]
            lo = [e.value - (e.lo68 if e.lo68 is not None else e.value) for _d, e in days]
            hi = [(e.hi68 if e.hi68 is not None else e.value) - e.value for _d, e in days]
            hot = imu in flagged
            ax.errorbar(x, y, yerr=[lo, hi], marker="o", ms=4 if hot else 2, capsize=2,
                        lw=1.8 if hot else 0.7, color=color_of.get(imu, "0.6"),
                        alpha=1.0 if hot else 0.6, zorder=3 if hot else 2,
                        label=f"{imu[0]} {imu[1]} (flagged)" if hot else None)
        for c in checks:
            if c.flagged and c.term == term.key and c.history is not None:
                days = series[(c.device, c.topic)][term.key]
                ax.fill_between([d for d, _e in days[:-1]] + [c.latest_date],
                                c.history.lo68 or c.history.value,
                                c.history.hi68 or c.history.value,
                                color=color_of[(c.device, c.topic)], alpha=0.15, lw=0,
                                label=f"{c.device} {c.topic}: history 68 %")
                ax.plot([c.latest_date], [c.latest.value], "o", ms=11, mfc="none",
                        mec="red", mew=1.5, zorder=4)
        ax.set_yscale("log")
        ax.set_ylabel(f"{term.key} [{term.unit}]")
        ax.set_title(term.label, fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
        if any(imu in flagged for imu in series if term.key in series[imu]):
            ax.legend(fontsize=7, loc="best")
    axes[-1, 0].set_xlabel("recording date")
    axes[-1, 0].xaxis.set_major_formatter(mdates.DateFormatter("%Y-%m-%d"))
    axes[-1, 0].xaxis.set_major_locator(mdates.AutoDateLocator(minticks=3, maxticks=10))
    fig.autofmt_xdate()
    fig.suptitle(f"{len(series)} IMU(s), {len(flagged)} flagged; bars: 68.3 % intervals",
                 fontsize=10)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()


# ---------------------------------------------------------------------------------------------
# main


def _err(text: str) -> None:
    print(text, file=sys.stderr)


@closed_stdout_exits_quietly
def main(argv: list[str] | None = None) -> int:
    """Run ``allan_fleet``; returns the exit code (0 none flagged, 1 flagged, 2 error)."""
    try:
        args = build_parser().parse_args(argv)
        rows = read_summaries(args.summaries)
        placed = place_rows(rows, date_from=args.date_from, device_regex=args.device_regex,
                            device_part=args.device_part)
    except UsageError as exc:
        _err(f"{PROG}: error: {exc}")
        return EXIT_USAGE
    except SystemExit as exc:  # --help
        return int(exc.code or 0) if isinstance(exc.code, int) else EXIT_USAGE
    except (ValueError, re.error) as exc:  # a bad --device-regex
        _err(f"{PROG}: error: {' '.join(str(exc).split())}")
        return EXIT_USAGE
    notes = _notes(placed, args)
    if not placed.records:
        _err(f"{PROG}: error: no usable row in the summaries"
             + (f" ({notes[0].split(': ', 2)[-1]})" if notes else ""))
        return EXIT_USAGE
    series = build_series(placed.records)
    checks = check_trends(series, alpha=args.alpha, min_history=args.min_history,
                          scatter=args.scatter, white=build_white(placed.records))
    from allan_ros.report.write import atomic_write_bytes, atomic_write_text

    try:
        args.out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(args.out / "trend.csv", trend_csv(series, checks))
        png = None if args.no_plot else render_png(series, checks)
        if png is not None:
            atomic_write_bytes(args.out / "trend.png", png)
    except OSError as exc:
        _err(f"{PROG}: error: cannot write to {args.out}: {exc.strerror or exc}")
        return EXIT_USAGE
    if not args.quiet:
        for n in notes:
            _err(n)
        if png is None and not args.no_plot:
            _err(MISSING_MATPLOTLIB)
        print(format_checks(checks))
    hot = flagged_imus(checks)
    n_tests = sum(c.p is not None for c in checks)
    blind = [c for c in checks if c.p is None and c.history_dates >= args.min_history]
    if n_tests == 0 and blind:
        # an older summary format (no 68 % intervals): a degrading IMU would pass unseen
        c = blind[0]
        _err(f"{PROG}: error: no test possible: {len(blind)} IMU term(s) have "
             f"{args.min_history}+ dates but no 68 % interval (first: {c.device} {c.topic} "
             f"{c.term}); the summaries lack the *_lo68/*_hi68 columns: re-run allan_offline "
             "on the records to write them")
        return EXIT_USAGE
    if not args.quiet:
        names = "; ".join(f"{d} {t} ({_why(checks, d, t)})" for d, t in hot)
        print(f"{len(hot)} of {len(series)} IMU(s) flagged (Holm, family-wise alpha "
              f"{args.alpha:g} over {n_tests} test(s))" + (f": {names}" if hot else ""))
    return EXIT_FLAGGED if hot else EXIT_OK


def _why(checks: Sequence[Check], device: str, topic: str) -> str:
    return ", ".join(f"{c.term} {c.direction} {_factor_cell(c)}"
                     + (f" on {c.axis}" if c.axis else "") for c in checks
                     if c.flagged and c.z is not None and (c.device, c.topic) == (device, topic))


def _notes(placed: Any, args: Any) -> list[str]:
    out = []
    if placed.failed:
        out.append(f"{PROG}: note: {placed.failed} row(s) without values (failed inputs) "
                   "skipped")
    if placed.duplicates:
        out.append(f"{PROG}: note: {placed.duplicates} duplicate row(s) skipped")
    if placed.rejected:
        out.append(f"{PROG}: warning: {len(placed.rejected)} value(s) not a plausible noise "
                   f"figure (NaN, inf, <= 0 or outside {PLAUSIBLE[0]:g}..{PLAUSIBLE[1]:g}) "
                   f"left out (first: {placed.rejected[0]})")
    if placed.no_device:
        out.append(f"{PROG}: warning: {len(placed.no_device)} row(s) without a device key "
                   f"skipped (first: {placed.no_device[0]})")
    if placed.no_date:
        out.append(f"{PROG}: warning: {len(placed.no_date)} row(s) without a recording date "
                   f"(no calendar start_time, no date in the path) skipped (first: "
                   f"{placed.no_date[0]}); see --date-from")
    return out


__all__ = ["TREND_FIELDS", "build_parser", "format_checks", "main", "read_summaries",
           "render_png", "trend_csv"]

if __name__ == "__main__":
    sys.exit(main())
