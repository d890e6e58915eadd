"""Hostile and broken input: nothing crashes, hangs, exhausts memory or misleads.

Every case is a small input generated in ``tmp_path``; each test failed before the fix it
pins (the issue's closing note lists them with before/after). The live analyzer's rate-change
rule and the driver's start-up are tested in ``test_streaming.py`` / ``test_nodes.py``.
"""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from allan_ros.base.samples import ImuSamples
from allan_ros.io import InputError, read_bag, read_csv
from allan_ros.io.writers import write_mcap
from allan_ros.offline.cli import main
from allan_ros.pipeline import checks
from allan_ros.pipeline.analysis import AnalysisConfig, analyze
from allan_ros.pipeline.streaming import StreamingAnalyzer
from allan_ros.pipeline.streaming_types import StreamingConfig

FS = 100.0
T0 = 1.7e9


def make(n: int, seed: int = 0, fs: float = FS) -> ImuSamples:
    """A resting IMU: white gyro/accel noise, +g on z, uniform stamps."""
    rng = np.random.default_rng(seed)
    t = T0 + np.arange(n) / fs
    gyro = rng.normal(0.0, 0.01, (n, 3))
    accel = rng.normal(0.0, 0.05, (n, 3)) + [0.0, 0.0, 9.80665]
    return ImuSamples(t, gyro, accel, "imu")


def run_cli(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    code = main([*args, "--no-plot"])
    out, err = capsys.readouterr()
    assert "Traceback" not in err and "Warning" not in err, err
    return code, out, err


def error_lines(err: str) -> list[str]:
    return [ln for ln in err.splitlines() if ln.startswith("allan_offline: error:")]


def summary(out_dir: Path) -> list[dict[str, str]]:
    with open(out_dir / "summary.csv", newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


# =============================================================================================
# implausible values never reach the sums


def test_one_huge_gyro_sample_costs_one_window_not_the_analysis() -> None:
    s = make(6000, seed=1)
    g = s.gyro.copy()
    g[3000, 1] = 1e308                       # finite, but 1e308**2 = inf in the sums
    bad = ImuSamples(s.t, g, s.accel, "imu")
    rep = analyze(bad, AnalysisConfig())
    win = rep["analysis"]["windows"]
    assert win["rejected_implausible"] == 1
    assert win["count"] == 2                 # the window is split there, nothing else lost
    good = analyze(s, AnalysisConfig())["analysis"]["windows"]["static_time_s"]
    assert good - win["static_time_s"] < 3.0     # the bad sample + detector edges
    n = rep["sensors"]["gyro"]["axes"]["y"]["terms"]["white_noise"]["value"]
    assert math.isfinite(n) and 0.5e-3 < n < 2e-3
    assert any(c["check"] == "implausible_values" for c in rep["input"]["checks"])


def test_streaming_rejects_implausible_values_like_nan() -> None:
    s = make(4000, seed=2)
    a = s.accel.copy()
    a[2000, 0] = -1e300
    an = StreamingAnalyzer(StreamingConfig(fs=FS, tau_max_s=5.0))
    for i in range(0, 4000, 100):
        an.add(s.t[i:i + 100], s.gyro[i:i + 100], a[i:i + 100])
    an.flush()
    c = an.counters
    assert c.rejected_nan == 1 and c.accepted == 3999
    res = an.accel_result()
    assert res is not None and np.all(np.isfinite(res.dev)) and np.all(res.dev > 0)


def test_implausible_mask_bounds() -> None:
    g = np.array([[0.0, 0.0, 999.0], [0.0, 0.0, 1001.0], [np.nan, 0, 0], [0, 0, 0]])
    a = np.array([[0.0, 0.0, 9.8], [0.0, 0.0, 9.8], [0.0, 0.0, 9.8], [0, 0, -2e4]])
    assert checks.implausible_mask(g, a).tolist() == [False, True, False, True]


def test_dead_axis_is_reported_and_left_out_of_imu_yaml(tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]
                                                        ) -> None:
    s = make(3000, seed=3)
    g = s.gyro.copy()
    g[:, 2] = 0.0
    path = write_mcap(tmp_path / "dead.mcap", {"/imu": ImuSamples(s.t, g, s.accel, "imu")})
    code, out, err = run_cli(capsys, str(path), "--out", str(tmp_path / "o"))
    assert code == 0
    rep = json.loads((tmp_path / "o" / "report.json").read_text())
    dead = [c for c in rep["input"]["checks"] if c["check"] == "dead_axis"]
    assert len(dead) == 1 and "gyro axis z" in dead[0]["message"]
    notes = (tmp_path / "o" / "imu.yaml").read_text()
    assert "gyro axis z left out" in notes
    assert "upper bound on axis z" not in notes and "axis x, y, z: the record does not " \
        "identify the white" not in notes
    assert "dead_axis" in summary(tmp_path / "o")[0]["status"]
    assert "gyro axis z is constant" in err


def test_csv_inf_cell_is_masked_and_reported(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    s = make(2000, seed=4)
    rows = np.column_stack([s.t - T0, s.gyro, s.accel])
    p = tmp_path / "imu.csv"
    lines = ["t,gx,gy,gz,ax,ay,az"] + [",".join(repr(float(v)) for v in r) for r in rows]
    lines[1001] = lines[1001].replace(lines[1001].split(",")[2], "inf", 1)
    p.write_text("\n".join(lines) + "\n")
    data = read_csv(p)
    assert data.n_invalid == 1 and not data.valid[1000]
    code, _out, err = run_cli(capsys, str(p), "--out", str(tmp_path / "o"))
    assert code == 0
    assert "1 CSV rows with NaN/inf/empty cells masked" in err


# =============================================================================================
# bounded by construction


def billion_laughs(d: Path) -> Path:
    d.mkdir()
    lol = "a: &a ['x','x','x','x','x','x','x','x','x']\n" + "".join(
        f"{c}: &{c} [*{p},*{p},*{p},*{p},*{p},*{p},*{p},*{p},*{p}]\n"
        for p, c in zip("abcdefgh", "bcdefghi"))
    (d / "metadata.yaml").write_text(
        lol + "rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: *i\n")
    return d


def test_yaml_alias_bomb_is_one_error_row_and_the_batch_goes_on(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    root = tmp_path / "bags"
    root.mkdir()
    bomb = billion_laughs(root / "a_bomb")
    with pytest.raises(InputError, match="aliases"):
        read_bag(bomb)
    write_mcap(root / "b_good.mcap", {"/imu": make(1500, seed=5)})
    out = tmp_path / "o"
    code, _out, err = run_cli(capsys, str(root), "--out", str(out), "-q", "--jobs", "1")
    assert code == 2
    rows = summary(out)
    assert [r["status"].split(":")[0] for r in rows] == ["error", "ok"]
    assert "billion laughs" in rows[0]["status"]
    assert len(error_lines(err)) == 1


# =============================================================================================
# honest about conflicts


def _mk(t: np.ndarray, seed: int = 0) -> ImuSamples:
    rng = np.random.default_rng(seed)
    n = t.size
    return ImuSamples(t, rng.normal(0.0, 0.01, (n, 3)),
                      rng.normal(0.0, 0.05, (n, 3)) + [0.0, 0.0, 9.80665], "imu")


def conflict_cases(tmp_path: Path) -> dict[str, tuple[Path, list[str], str, str]]:
    """name -> (input, extra args, expected check, fixing option named in the message)."""
    n = 3000
    ns = (1_700_000_000 * 10**9 + np.arange(n) * 10_000_000).astype(np.int64)
    t = T0 + np.arange(n) / FS
    rng = np.random.default_rng(7)
    shuffled = ns.copy()
    rng.shuffle(shuffled)
    second = T0 + 0.003 + np.arange(int(n / FS * 37)) / 37.0      # 37 Hz beside 100 Hz
    cases: dict[str, tuple[Path, list[str], str, str]] = {}
    p = write_mcap(tmp_path / "rate.mcap", {"/imu": _mk(t)})
    cases["rate"] = (p, ["--rate", "50"], "contradicts the stamps", "leave out --rate")
    p = write_mcap(tmp_path / "mixed.mcap", {"/imu": _mk(np.sort(np.concatenate([t, second])))})
    cases["mixed"] = (p, [], "two publishers on one topic", "--time-base log")
    p = write_mcap(tmp_path / "zero.mcap", {"/imu": _mk(t)},
                   stamps_ns={"/imu": np.zeros(n, np.int64)}, log_time_ns={"/imu": ns})
    cases["zero"] = (p, [], "stamps do not increase", "--time-base log")
    p = write_mcap(tmp_path / "shuffled.mcap", {"/imu": _mk(t)},
                   stamps_ns={"/imu": shuffled}, log_time_ns={"/imu": ns})
    cases["shuffled"] = (p, [], "go backwards", "--time-base log")
    csvp = tmp_path / "rate.csv"
    s = _mk(t)
    csvp.write_text("t,gx,gy,gz,ax,ay,az\n" + "".join(
        ",".join(repr(float(v)) for v in row) + "\n"
        for row in np.column_stack([t - T0, s.gyro, s.accel])))
    cases["csv rate"] = (csvp, ["--rate", "200"], "contradicts the stamps", "leave out --rate")
    return cases


def test_conflicts_are_refused_naming_cause_and_fix(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]
                                                    ) -> None:
    for name, (path, extra, cause, fix) in conflict_cases(tmp_path).items():
        out = tmp_path / f"o_{name.replace(' ', '_')}"
        code, _out, err = run_cli(capsys, str(path), "--out", str(out), "-q", *extra)
        lines = error_lines(err)
        assert code == 2 and len(lines) == 1, (name, err)
        assert cause in lines[0] and fix in lines[0], (name, lines[0])
        assert "record at least" not in lines[0], name
        assert summary(out)[0]["status"].startswith("error:"), name
    # the fix works: the shuffled header stamps analysed on the log time
    path = tmp_path / "shuffled.mcap"
    code, _out, err = run_cli(capsys, str(path), "--out", str(tmp_path / "ok"), "-q",
                              "--time-base", "log")
    assert code == 0, err


def test_static_time_longer_than_the_record_is_an_error() -> None:
    rep = {"sample_rate_hz": 50.0, "input": {"duration_s": 120.0},
           "analysis": {"windows": {"static_time_s": 238.0}}, "sensors": {}}
    found = checks.result_checks(rep, rate=50.0)
    assert [c["check"] for c in found] == ["static_longer_than_record"]
    assert "--rate" in found[0]["message"]
    rep["analysis"]["windows"]["static_time_s"] = 119.0
    assert checks.result_checks(rep) == []


# =============================================================================================
# every numeric option has a range; bad options are one line, no warnings, no traceback


@pytest.fixture(scope="module")
def small_mcap(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("small")
    return write_mcap(d / "s.mcap", {"/imu": make(1500, seed=8)})


@pytest.mark.parametrize("args, needle", [
    (["--delimiter", ";;"], "--delimiter"),
    (["--delimiter", "\n"], "--delimiter"),
    (["--delimiter", "1"], "--delimiter"),
    (["--rate", "1e300"], "--rate"),
    (["--rate", "nan"], "--rate"),
    (["--gyro-sigma", "1e300"], "--gyro-sigma"),
    (["--accel-sigma", "0"], "--accel-sigma"),
    (["--min-static", "1e12"], "--min-static"),
    (["--max-gap-factor", "inf"], "--max-gap-factor"),
    (["--tau-max", "1e9"], "--tau-max"),
    (["--taus", "100000"], "--taus"),
    (["--jobs", "100000"], "--jobs"),
    (["--confidence", "nan"], "--confidence"),
    (["--out", ""], "--out is empty"),
])
def test_bad_numeric_options_are_one_line(small_mcap: Path, tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str],
                                          args: list[str], needle: str) -> None:
    argv = [str(small_mcap), "--out", str(tmp_path / "o"), *args]
    if args[0] == "--out":
        argv = [str(small_mcap), *args]
    code, _out, err = run_cli(capsys, *argv)
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert needle in err


def test_taus_all_and_tau_max_are_bounded_before_allocating(
        small_mcap: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import tracemalloc

    tracemalloc.start()
    try:
        code, _out, err = run_cli(capsys, str(small_mcap), "--out", str(tmp_path / "o"),
                                  "--tau-max", "3e6", "--taus", "all", "-q")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert code == 2 and "averaging times (limit 1,000,000" in err and "--tau-max" in err
    assert peak < 200e6
    # the window limit of taus='all' holds in the core, before the grid is built
    with pytest.raises(checks.LimitError):
        checks.check_grid(3_000_000, "all")
    assert checks.grid_size(1001, "all") == 500


def test_no_numpy_warning_reaches_the_terminal(tmp_path: Path) -> None:
    """A real process (pytest would swallow the warnings): stderr has only our lines."""
    import subprocess
    import sys

    hdr = tmp_path / "h.csv"
    hdr.write_text("t,gx,gy,gz,ax,ay,az\n")
    s = make(1500, seed=9)
    g = s.gyro.copy()
    g[700] = 1e308
    big = write_mcap(tmp_path / "big.mcap", {"/imu": ImuSamples(s.t, g, s.accel, "imu")})
    for args, code in (([str(hdr)], 2), ([str(big)], 0)):
        proc = subprocess.run([sys.executable, "-m", "allan_ros.offline.cli", *args, "--no-plot",
                               "--out", str(tmp_path / "o"), "-q"], capture_output=True,
                              text=True, timeout=300)
        assert proc.returncode == code, proc.stderr
        assert "Warning" not in proc.stderr and "warn(" not in proc.stderr, proc.stderr
        assert len(proc.stderr.strip().splitlines()) == (1 if code else 0), proc.stderr


def test_jobs_are_capped_and_say_so(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                    ) -> None:
    root = tmp_path / "in"
    root.mkdir()
    for k in range(2):
        write_mcap(root / f"r{k}.mcap", {"/imu": make(1500, seed=10 + k)})
    code, _out, err = run_cli(capsys, str(root), "--out", str(tmp_path / "o"), "--jobs", "1000")
    assert code == 0
    assert "--jobs 1000 capped at 2" in err


# =============================================================================================
# never block


def test_fifos_are_refused_alone_and_in_a_folder(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    fifo = tmp_path / "in" / "pipe.mcap"
    fifo.parent.mkdir()
    os.mkfifo(fifo)
    write_mcap(tmp_path / "in" / "ok.mcap", {"/imu": make(1500, seed=12)})
    code, _out, err = run_cli(capsys, str(fifo), "--out", str(tmp_path / "o1"), "-q")
    assert code == 2 and "FIFO" in err and len(error_lines(err)) == 1
    code, _out, err = run_cli(capsys, str(tmp_path / "in"), "--out", str(tmp_path / "o2"), "-q")
    assert code == 2
    rows = {Path(r["input"]).name: r["status"] for r in summary(tmp_path / "o2")}
    assert rows["ok.mcap"] == "ok" and "FIFO" in rows["pipe.mcap"]
    # a FIFO inside a bag folder is refused too, never opened
    bag = tmp_path / "bag"
    bag.mkdir()
    os.mkfifo(bag / "bag_0.mcap")
    with pytest.raises(InputError, match="FIFO"):
        read_bag(bag)
    code, _out, err = run_cli(capsys, "-", "--out", str(tmp_path / "o3"), "-q")
    assert code == 2 and "stdin is not supported" in err


def test_unreadable_folders_are_error_rows(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    root = tmp_path / "in"
    (root / "locked").mkdir(parents=True)
    write_mcap(root / "ok.mcap", {"/imu": make(1500, seed=13)})
    locked = str(root / "locked")
    real = os.scandir

    def scandir(path: object = ".") -> object:       # as for chmod 000 (the tests run as root)
        if isinstance(path, (str, Path)) and os.fspath(path) == locked:
            raise PermissionError(13, "Permission denied", locked)
        return real(path)                             # type: ignore[call-overload]

    monkeypatch.setattr(os, "scandir", scandir)
    from allan_ros.offline.inputs import expand_inputs

    found, batch = expand_inputs([root])
    assert batch and Path(locked) in found
    monkeypatch.setattr("pathlib.Path.iterdir", lambda self: (_ for _ in ()).throw(
        PermissionError(13, "Permission denied", str(self))) if str(self) == locked
        else real_iterdir(self))
    code, _out, err = run_cli(capsys, str(root), "--out", str(tmp_path / "o"), "-q",
                              "--jobs", "1")
    assert code == 2
    rows = {Path(r["input"]).name: r["status"] for r in summary(tmp_path / "o")}
    assert rows["ok.mcap"] == "ok" and "Permission denied" in rows["locked"]


real_iterdir = Path.iterdir


# =============================================================================================
# output sets


def test_out_equal_to_or_inside_an_input_is_refused(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    root = tmp_path / "in"
    root.mkdir()
    write_mcap(root / "a.mcap", {"/imu": make(1500, seed=14)})
    write_mcap(root / "b.mcap", {"/imu": make(1500, seed=15)})
    for out in (root, root / "results", root / "." / "x" / ".."):
        code, _out, err = run_cli(capsys, str(root), "--out", str(out), "-q")
        assert code == 2 and len(error_lines(err)) == 1, err
        assert "choose an output folder outside the inputs" in err
    assert sorted(p.name for p in root.iterdir()) == ["a.mcap", "b.mcap"]


def test_non_utf8_names_are_escaped_in_the_summary(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    root = tmp_path / "in"
    root.mkdir()
    bad = os.fsdecode(b"b\xffd.mcap")
    write_mcap(root / "ok.mcap", {"/imu": make(1500, seed=16)})
    (root / bad).write_bytes((root / "ok.mcap").read_bytes())
    code, out, _err = run_cli(capsys, str(root), "--out", str(tmp_path / "o"), "-q")
    assert code == 0
    rows = summary(tmp_path / "o")
    assert len(rows) == 2 and all(r["status"] == "ok" for r in rows)
    assert any("b\\xffd.mcap" in r["input"] for r in rows) and "b\\xffd.mcap" in out


def _report(version: float) -> dict:
    return {"schema": 1, "sensors": {}, "version": version, "kalibr": {
        "accelerometer_noise_density": version, "accelerometer_random_walk": 1e-4,
        "gyroscope_noise_density": 1e-4, "gyroscope_random_walk": 1e-5, "update_rate": 100.0,
        "rostopic": "/imu"}}


def test_a_full_disk_mid_set_leaves_the_previous_set(tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    import errno

    from allan_ros.report import write as report_mod

    out = tmp_path / "o"
    report_mod.write_outputs(_report(1.0), out, plot=False)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert sorted(before) == ["allan.csv", "imu.yaml", "report.json"]
    real_fsync = os.fsync
    calls = {"n": 0}

    def fsync(fd: int) -> None:
        import stat

        calls["n"] += stat.S_ISREG(os.fstat(fd).st_mode)
        if calls["n"] == 2:             # the second file of the set hits a full disk
            raise OSError(errno.ENOSPC, "No space left on device")
        real_fsync(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    with pytest.raises(OSError, match="No space"):
        report_mod.write_outputs(_report(2.0), out, plot=False)
    monkeypatch.setattr(os, "fsync", real_fsync)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before   # no temp folder left
    # a complete new set replaces the old one, and drops what the new set lacks
    (out / "allan.png").write_bytes(b"old plot")
    written = report_mod.write_outputs({**_report(3.0), "kalibr": None}, out, plot=False)
    assert sorted(p.name for p in out.iterdir()) == ["allan.csv", "report.json"]
    assert sorted(written) == ["allan.csv", "report.json"]
    assert json.loads((out / "report.json").read_text())["version"] == 3.0


# =============================================================================================
# messages that point the right way


def test_an_imu_topic_without_messages_is_empty_not_missing(tmp_path: Path) -> None:
    path = write_mcap(tmp_path / "e.mcap", {"/imu": ImuSamples.empty("imu")})
    with pytest.raises(InputError, match=r"topic '/imu' is empty \(0 messages\)"):
        read_bag(path)


# =============================================================================================
# fuzzing the CSV reader's options (beside the MCAP fuzz tests of test_reliability.py)

_DELIMS = [",", ";", "\t", " ", "|", ":", None, ";;", "\n", "", "1", ".", "-", "e", "#", "\r",
           "\x00", "tab", "\\t"]
_COMMENTS = ["#", "%", "//", "", "\n", ",", "1", "-", "nan", " #", "\"", "#\n"]
_NAMES = ["t", "gx", "gy", "gz", "ax", "ay", "az", "_", "y", "q", "-", ""]


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                   HealthCheck.function_scoped_fixture])
@given(values=st.lists(st.lists(st.one_of(
           st.floats(allow_nan=False, allow_infinity=False, width=64), st.just(math.nan)),
           min_size=4, max_size=4), min_size=1, max_size=12),
       k=st.integers(1, 4), delim=st.sampled_from(_DELIMS), write_delim=st.sampled_from(
           [",", ";", "\t", " ", "|"]), comments=st.sampled_from(_COMMENTS),
       columns=st.one_of(st.none(), st.lists(st.sampled_from(_NAMES), min_size=0, max_size=5)
                         .map(",".join), st.text(max_size=8)),
       header=st.booleans(), comment_at=st.lists(st.integers(0, 12), max_size=3),
       empty_as=st.sampled_from(["", "nan", "NA"]))
def test_fuzz_csv_reader_options(tmp_path: Path, values: list, k: int, delim: str | None,
                                 write_delim: str, comments: str, columns: str | None,
                                 header: bool, comment_at: list, empty_as: str) -> None:
    table = np.array([row[:k] for row in values], dtype=np.float64)
    if delim is not None and delim not in ("tab", "\\t") and len(delim) == 1:
        write_delim = delim if delim not in "\n\r" else write_delim
    if delim in ("tab", "\\t"):
        # the file is what the option names: a space-written row read as tab-separated is one
        # cell per line, and " 0.0" (an empty cell, a space, 0.0) is then the number 0.0, not
        # the (NaN, 0.0) the table had (hypothesis found it; the reader is right)
        write_delim = "\t"
    if empty_as == "":          # a row of empty cells only is a blank line: no row at all
        table = table[~np.isnan(table).all(axis=1)]
    cells = [[empty_as if math.isnan(v) else repr(float(v)) for v in row] for row in table]
    lines = [write_delim.join(c) for c in cells]
    for i in sorted(comment_at, reverse=True):
        if comments and "\n" not in comments:
            lines.insert(min(i, len(lines)), comments + " a comment, 1,2,3")
    heads = [f"h{j}" for j in range(k)]
    if header:
        lines.insert(0, write_delim.join(heads))
    p = tmp_path / "f.csv"
    p.write_text("\n".join(lines) + "\n")
    try:
        data = read_csv(p, delimiter=delim, comments=comments, columns=columns, rate_hz=1.0)
    except (InputError, ValueError) as exc:
        msg = str(exc)
        assert msg and "\n" not in msg and "Traceback" not in msg, msg
        return
    # success: exactly the written numbers, in the named order, nothing made up or dropped
    if columns is not None:
        names = [n.strip() for n in columns.split(",")]
    elif header:
        names = heads
    else:
        names = (["t", "gx", "gy", "gz", "ax", "ay", "az"] if k == 7 else
                 ["gx", "gy", "gz", "ax", "ay", "az"] if k == 6 else [f"c{j}" for j in range(k)])
    keep = [(j, n) for j, n in enumerate(names) if n not in ("_", "-", "")]
    used = [(j, n) for j, n in keep if n != "t"]
    assert list(data.names) == [n for _j, n in used]
    want = table[:, [j for j, _n in used]]
    assert data.data.shape == want.shape
    assert np.array_equal(data.data.view(np.uint64)[~np.isnan(want)],
                          want.view(np.uint64)[~np.isnan(want)])
    assert np.array_equal(np.isnan(data.data), np.isnan(want))
    tcol = [j for j, n in keep if n == "t"]
    if tcol:
        # epoch-sized stamps are read in the unit the reader names (units["time"])
        unit = (data.units or {}).get("time") or "s"
        scale = {"ms": 1e-3, "us": 1e-6, "ns": 1e-9}.get(unit[:2], 1.0)
        assert "epoch" in unit or scale == 1.0, unit
        want_t = table[:, tcol[0]] * scale
        assert data.t is not None
        if scale == 1e-9:       # ns columns are re-read as integers: to the nanosecond
            assert np.allclose(data.t, want_t, rtol=1e-15, atol=1e-9, equal_nan=True)
        else:
            assert np.array_equal(data.t, want_t, equal_nan=True)
    rows_ok = ~np.isnan(want).any(axis=1)
    if tcol:
        rows_ok &= ~np.isnan(table[:, tcol[0]])
    assert np.array_equal(data.valid, rows_ok)


def test_generic_csv_outlier_is_rejected_like_nan(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    y = np.random.default_rng(17).normal(0.0, 1e-9, 2000)
    y[900] = 1e308
    p = tmp_path / "clock.csv"
    p.write_text("".join(f"{float(v)!r}\n" for v in y))
    code, _out, err = run_cli(capsys, str(p), "--columns", "y", "--rate", "1", "--out",
                              str(tmp_path / "o"))
    assert code == 0, err
    rep = json.loads((tmp_path / "o" / "report.json").read_text())
    assert rep["analysis"]["windows"]["rejected_outliers"] == 1
    assert [c["check"] for c in rep["input"]["checks"]] == ["implausible_values"]
    dev = rep["sensors"]["data"]["axes"]["c0"]["curve"]["dev"]
    assert all(math.isfinite(d) and d < 1e-8 for d in dev)


def test_a_dead_sensor_is_refused_naming_it(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    s = make(3000, seed=18)
    stuck = np.full_like(s.gyro, 0.0123)  # a stuck gyro; exact zeros are "not provided"
    path = write_mcap(tmp_path / "z.mcap", {"/imu": ImuSamples(s.t, stuck, s.accel, "imu")})
    rep = analyze(ImuSamples(s.t, np.zeros_like(s.gyro), s.accel, "imu"))
    assert "kalibr" not in rep            # no imu.yaml from a dead gyro, live or offline
    code, _out, err = run_cli(capsys, str(path), "--out", str(tmp_path / "o"), "-q")
    lines = error_lines(err)
    assert code == 2 and len(lines) == 1 and "every gyro axis is constant" in lines[0]
    assert "record at least" not in lines[0]
