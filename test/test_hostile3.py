"""Hostile and broken input, third round: jittered stamps, two writers, huge lines, IMU
inputs real users have. Each case shows a one-line error with exit 2, a salvage that names
what was lost, or a correct number."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from allan_ros.report.output_set import set_lock
from allan_ros.report.write import write_outputs

ROOT = Path(__file__).resolve().parents[1]


# =============================================================================================
# two writers into one output folder

_WRITER = textwrap.dedent("""
    import json, sys, yaml
    from pathlib import Path
    from allan_ros.report.output_set import set_lock
    from allan_ros.report.write import write_outputs
    out, tag, n = Path(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3])
    bad = fails = 0
    for i in range(n):
        rep = {"schema": 1, "sensors": {}, "run": [tag, i], "kalibr": {
            "accelerometer_noise_density": tag, "accelerometer_random_walk": 1e-4,
            "gyroscope_noise_density": 1e-4, "gyroscope_random_walk": 1e-5,
            "update_rate": float(i + 1), "rostopic": "/imu"}}
        try:
            write_outputs(rep, out, plot=False)
        except Exception as exc:
            fails += 1
            print(type(exc).__name__, exc, file=sys.stderr)
        with set_lock(out):         # a reader under the lock sees one writer's whole set
            run = json.loads((out / "report.json").read_text())["run"]
            doc = yaml.safe_load((out / "imu.yaml").read_text())
            bad += [doc["accelerometer_noise_density"], doc["update_rate"] - 1] != run
    print(fails, bad)
""")


def test_two_writers_into_one_folder_take_turns(tmp_path: Path) -> None:
    """Two processes writing 150 sets each into one folder: no write fails (each used to
    delete the other's staging folder as stale: 152 of 400 FileNotFoundError), and every
    snapshot pairs one run's imu.yaml with the same run's report.json (71 did not)."""
    out = tmp_path / "out"
    out.mkdir()
    script = tmp_path / "writer.py"
    script.write_text(_WRITER)
    procs = [subprocess.Popen([sys.executable, str(script), str(out), str(tag), "150"],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for tag in (1.0, 2.0)]
    for p in procs:
        stdout, stderr = p.communicate(timeout=600)
        assert p.returncode == 0, stderr
        assert stdout.split() == ["0", "0"], stderr
    assert sorted(p.name for p in out.iterdir()) == ["allan.csv", "imu.yaml", "report.json"]
    run = json.loads((out / "report.json").read_text())["run"]
    doc = yaml.safe_load((out / "imu.yaml").read_text())
    assert [doc["accelerometer_noise_density"], doc["update_rate"] - 1] == run


def test_a_killed_writers_staging_folder_goes_a_live_ones_stays(tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)
    stale = out / f".allan-set.{int(dead.stdout)}.abc"
    old_style = out / ".allan-set.xyz"
    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)"])
    try:
        busy = out / f".allan-set.{live.pid}.def"
        for d in (stale, old_style, busy):
            d.mkdir()
            (d / "imu.yaml").write_text("partial")
        rep = {"schema": 1, "sensors": {}}
        write_outputs(rep, out, plot=False)
        assert not stale.exists() and not old_style.exists()
        assert (busy / "imu.yaml").read_text() == "partial"
    finally:
        live.kill()
        live.wait()
    with set_lock(out):
        assert json.loads((out / "report.json").read_text())["schema"] == 1


# =============================================================================================
# the generic CSV path's rate is the least-squares one


def test_generic_csv_rate_is_the_least_squares_fit(tmp_path: Path) -> None:
    """Stamps of a 9.862 Hz logger rounded to 10 ms: 1 / median step says 10 Hz (1.4 % off in
    every tau); the generic path now uses the IMU path's fit."""
    from allan_ros.io import read_csv

    rng = np.random.default_rng(3)
    t = np.round(np.arange(5000) / 9.862, 2)
    p = tmp_path / "log.csv"
    np.savetxt(p, np.column_stack([t, rng.normal(size=t.size)]), delimiter=",",
               header="time,y", comments="", fmt="%.6f")
    data = read_csv(p, columns=["t", "y"])
    assert data.rate_hz == pytest.approx(9.862, rel=1e-5)
    env = {**os.environ, "MPLBACKEND": "Agg"}
    r = subprocess.run([sys.executable, "-m", "allan_ros.offline.cli", str(p), "--columns", "t,y",
                        "-o", str(tmp_path / "o"), "--no-plot"],
                       capture_output=True, text=True, env=env, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    rep = json.loads((tmp_path / "o" / "report.json").read_text())
    assert rep["sample_rate_hz"] == pytest.approx(9.862, rel=1e-5)


# =============================================================================================
# memory and time: line length and column count bounded

_CAPPED = textwrap.dedent("""
    import resource, sys
    resource.setrlimit(resource.RLIMIT_AS, (1 << 31, 1 << 31))      # 2 GiB address space
    from allan_ros.offline.cli import main
    sys.exit(main(sys.argv[1:]))
""")


@pytest.mark.parametrize("head", [b"", b"time,y\n0,1\n0.01,2\n", b"1,2,3,4,5,6,7"])
def test_a_huge_line_is_refused_in_bounded_memory(tmp_path: Path, head: bytes) -> None:
    """A 3 GiB CSV without a line break (sparse: made in no time) under a 2 GiB address-space
    cap: a one-line error and exit 2 (it was a MemoryError traceback at 2.1 GB RSS)."""
    p = tmp_path / "huge.csv"
    with open(p, "wb") as fh:
        fh.write(head)
        fh.truncate(3 << 30)
    script = tmp_path / "capped.py"
    script.write_text(_CAPPED)
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
           "MPLBACKEND": "Agg"}
    r = subprocess.run([sys.executable, str(script), str(p), "-o", str(tmp_path / "o"),
                        "--no-plot"], capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 2, r.stderr
    assert "longer than 1,048,576 bytes" in r.stderr and "Traceback" not in r.stderr
    line = head.count(b"\n") + 1
    assert f"line {line} " in r.stderr


def test_a_long_line_after_good_rows_is_named(tmp_path: Path) -> None:
    from allan_ros.io import InputError, read_csv

    p = tmp_path / "x.csv"
    p.write_bytes(b"t,y\n" + b"0,1\n" * 10 + b"1," * 600_000 + b"\n0,1\n")
    with pytest.raises(InputError, match=r"line 12 is longer"):
        read_csv(p)


def test_thousands_of_generic_columns_are_refused_naming_columns(tmp_path: Path) -> None:
    """5000 generic columns took 568 s of fits: now a one-line error naming --columns; the
    columns picked with --columns are analysed."""
    from allan_ros.offline.cli import main

    rng = np.random.default_rng(4)
    p = tmp_path / "wide.csv"
    np.savetxt(p, rng.normal(size=(400, 5000)), delimiter=",", fmt="%.3f")
    err = tmp_path / "err.txt"
    with open(err, "w") as fh, pytest.MonkeyPatch.context() as mp:
        mp.setattr(sys, "stderr", fh)
        code = main([str(p), "--rate", "100", "-o", str(tmp_path / "o"), "--no-plot"])
    text = err.read_text()
    assert code == 2 and "5,000 data columns, at most 64" in text and "--columns" in text
    assert text.count("\n") <= 2
    assert main([str(p), "--rate", "100", "--columns", "y0,_,y2", "-o", str(tmp_path / "o2"),
                 "--no-plot"]) == 0
    rep = json.loads((tmp_path / "o2" / "report.json").read_text())
    assert rep["input"]["columns"] == ["y0", "y2"]


# =============================================================================================
# inputs real users have: text logs by content, symlinked recordings


def _imu_csv(path: Path, n: int = 6000, fs: float = 100.0, seed: int = 5) -> None:
    rng = np.random.default_rng(seed)
    t = 1.7e9 + np.arange(n) / fs
    g = rng.normal(0, 1e-3, (n, 3))
    a = rng.normal(0, 1e-2, (n, 3)) + [0, 0, 9.80665]
    np.savetxt(path, np.column_stack([t, g, a]), delimiter=",", fmt="%.9f",
               header="time,gx,gy,gz,ax,ay,az", comments="")


def test_a_csv_named_bag_is_read_as_the_csv_it_is(tmp_path: Path) -> None:
    from allan_ros.io import sniff
    from allan_ros.offline.cli import main

    p = tmp_path / "log.bag"
    _imu_csv(p)
    assert sniff(p) == "csv"
    assert main([str(p), "-o", str(tmp_path / "o"), "--no-plot", "--tau-max", "5"]) == 0
    assert json.loads((tmp_path / "o" / "report.json").read_text())["sample_rate_hz"] == \
        pytest.approx(100.0)
    # --columns applies to it like to any CSV
    assert main([str(p), "--columns", "t,gx,gy,gz", "-o", str(tmp_path / "o2"), "--no-plot",
                 "--tau-max", "5"]) == 0
    # a binary file with a .bag name is still no bag
    b = tmp_path / "junk.bag"
    b.write_bytes(b"\x00\x01\x02garbage" * 100)
    assert main([str(b), "-o", str(tmp_path / "o3")]) == 2


def test_symlinked_recordings_in_a_folder_scan_are_found(tmp_path: Path) -> None:
    """A symlinked recording folder and a symlinked file each give a row (they were skipped
    silently, exit 0); a symlink loop does not hang the scan."""
    from allan_ros.offline.inputs import expand_inputs

    real = tmp_path / "real"
    (real / "deep").mkdir(parents=True)
    _imu_csv(real / "deep" / "a.csv")
    _imu_csv(real / "b.csv", seed=6)
    scan = tmp_path / "scan"
    scan.mkdir()
    (scan / "linked_dir").symlink_to(real / "deep", target_is_directory=True)
    (scan / "linked.csv").symlink_to(real / "b.csv")
    (scan / "loop").symlink_to(scan, target_is_directory=True)
    found, batch = expand_inputs([scan])
    assert batch
    assert sorted(p.name for p in found) == ["a.csv", "linked.csv"]


# =============================================================================================
# units in CSV headers, epoch time columns, deg/s refused


def _write(path: Path, header: str, cols: list[np.ndarray], fmt: str = "%.9f") -> None:
    np.savetxt(path, np.column_stack(cols), delimiter=",", header=header, comments="", fmt=fmt)


def test_header_units_are_applied_and_said(tmp_path: Path) -> None:
    """``gyro_x [deg/s]`` was read as rad/s (N 57x high, status ok, imu.yaml written) and
    ``time [ms]`` as seconds (0.1 Hz); now both are converted and input.units says so."""
    from allan_ros.io import read_csv

    rng = np.random.default_rng(8)
    n = 2000
    t_ms = np.arange(n) * 10.0
    g = rng.normal(0, 1.0, (n, 3))
    p = tmp_path / "u.csv"
    _write(p, "time [ms],gyro_x [deg/s],gyro_y [deg/s],gyro_z [deg/s]", [t_ms, g])
    d = read_csv(p)
    assert d.rate_hz == pytest.approx(100.0)
    np.testing.assert_allclose(d.column("gx"), np.deg2rad(g[:, 0]), rtol=1e-6, atol=1e-9)
    assert "deg/s" in d.units["gyro"] and "header" in d.units["gyro"]
    assert d.units["time"].startswith("ms")
    # a given unit wins over the header
    assert read_csv(p, gyro_unit="rad/s").column("gx") == pytest.approx(g[:, 0], abs=1e-6)
    # accel in g by header; a sensor's columns that disagree, or a unit not understood: refused
    _write(p, "t,ax [g],ay [g],az [g]", [t_ms / 1e3, np.ones((n, 3))])
    assert read_csv(p).column("az") == pytest.approx(9.80665)
    from allan_ros.io import InputError

    _write(p, "t,gx [deg/s],gy [rad/s],gz [deg/s]", [t_ms / 1e3, g])
    with pytest.raises(InputError, match="header units differ.*--gyro-unit"):
        read_csv(p)
    _write(p, "t,gx [furlong/fortnight],gy,gz", [t_ms / 1e3, g])
    with pytest.raises(InputError, match="'furlong/fortnight' is not one.*--gyro-unit"):
        read_csv(p)


@pytest.mark.parametrize("unit,scale", [("ms", 1e3), ("us", 1e6), ("ns", 1e9)])
def test_epoch_time_columns_in_ms_us_ns_are_read_as_such(tmp_path: Path, unit: str,
                                                          scale: float) -> None:
    """Epoch-ms and epoch-ns time columns were read as seconds (0.1 Hz; 1e-7 Hz with a
    warning suggesting deg/s)."""
    from allan_ros.io import read_csv

    n = 3000
    t = 1.7e9 + np.arange(n) / 100.0
    p = tmp_path / "e.csv"
    if unit == "ns":
        ns = (np.int64(1_700_000_000) * 10**9 + np.arange(n, dtype=np.int64) * 10_000_000)
        p.write_text("t,y\n" + "".join(f"{v},{i % 7}\n" for i, v in enumerate(ns)))
    else:
        _write(p, "t,y", [np.round(t * scale), np.arange(n) % 7], fmt="%.0f")
    d = read_csv(p)
    assert d.rate_hz == pytest.approx(100.0, rel=1e-6)
    assert d.t is not None and d.t[0] == pytest.approx(1.7e9)
    assert d.units["time"].startswith(unit) and "epoch" in d.units["time"]
    assert read_csv(p, time_unit="s").rate_hz == pytest.approx(100.0 / scale, rel=1e-6)


def test_a_clock_from_zero_is_not_taken_for_epoch_stamps() -> None:
    """Epoch stamps lie close together at their size; a time column from 0 to 2e11 s (found by
    the CSV fuzz test) has the median of epoch-ms stamps but is a clock from zero: seconds."""
    from allan_ros.io.csv_units import epoch_time_unit

    assert epoch_time_unit(np.array([0.0, 2e11])) is None
    assert epoch_time_unit(np.linspace(0.0, 3e11, 1000)) is None
    stamps = 1.7e12 + np.arange(100_000) * 10.0            # 1000 s of epoch ms at 100 Hz
    assert epoch_time_unit(stamps) == "ms"
    stamps[:5] = 0.0                                          # a few zero rows (glitches)
    assert epoch_time_unit(stamps) == "ms"
    assert epoch_time_unit(1.7e18 + np.arange(1000) * 1e7) == "ns"


def test_deg_per_s_gyro_without_a_unit_stops_naming_gyro_unit(tmp_path: Path) -> None:
    """deg/s data without --gyro-unit used to warn and write an imu.yaml 57x wrong; now exit 2
    with one line naming the flag, like accel in g; a header unit counts as given."""
    from allan_ros.offline.cli import main

    rng = np.random.default_rng(9)
    n = 60_000
    t = 1.7e9 + np.arange(n) / 100.0
    g = np.rad2deg(rng.normal(0, 0.03, (n, 3)))         # N = 3e-3 rad/s/rtHz: in deg/s 0.17
    a = rng.normal(0, 0.01, (n, 3)) + [0, 0, 9.80665]
    p = tmp_path / "d.csv"
    _write(p, "t,gx,gy,gz,ax,ay,az", [t, g, a])
    err = tmp_path / "err.txt"
    with open(err, "w") as fh, pytest.MonkeyPatch.context() as mp:
        mp.setattr(sys, "stderr", fh)
        code = main([str(p), "-o", str(tmp_path / "o"), "--no-plot", "-q"])
    text = err.read_text()
    assert code == 2 and "--gyro-unit deg/s" in text and len(text.strip().splitlines()) == 1
    assert not (tmp_path / "o" / "imu.yaml").exists()
    assert main([str(p), "-o", str(tmp_path / "o2"), "--no-plot", "-q",
                 "--gyro-unit", "deg/s"]) == 0
    _write(p, "t,gx [deg/s],gy [deg/s],gz [deg/s],ax,ay,az", [t, g, a])
    assert main([str(p), "-o", str(tmp_path / "o3"), "--no-plot", "-q"]) == 0
    rep = json.loads((tmp_path / "o3" / "report.json").read_text())
    assert "header" in rep["input"]["units"]["gyro"]
    assert rep["kalibr"]["gyroscope_noise_density"] == pytest.approx(0.03 / 10, rel=0.1)


def _low_noise_deg_s_bag(path: Path, *, lsb_deg_s: float | None) -> Path:
    """A 10 min MCAP of a low-noise gyro (N = 1e-4 rad/s/rtHz, 5.7e-3 in deg/s: under the
    0.01 line) logged in deg/s, on the LSM9DS1's 245 dps grid when ``lsb_deg_s`` is given."""
    from allan_ros.base.samples import ImuSamples
    from allan_ros.io.writers import write_mcap

    rng = np.random.default_rng(21)
    fs, n = 100.0, 60_000
    g = np.rad2deg(rng.normal(0, 1e-4 * np.sqrt(fs), (n, 3)))
    if lsb_deg_s:
        g = np.round(g / lsb_deg_s) * lsb_deg_s
    a = rng.normal(0, 0.01, (n, 3)) + [0, 0, 9.80665]
    return write_mcap(path, ImuSamples(t=1.7e9 + np.arange(n) / fs, gyro=g, accel=a))


def test_low_noise_deg_per_s_gyro_in_a_bag_is_caught(tmp_path: Path) -> None:
    """A low-noise gyro in deg/s reads N = 5.7e-3 "rad/s/rtHz", under the 0.01 error line:
    on the sensor's deg/s LSB grid (8.75e-3, coarser than any rad/s LSB) it is an error naming
    --gyro-unit; without a grid, a warning that still names it; --gyro-unit deg/s analyses it."""
    from allan_ros.offline.cli import main

    grid = _low_noise_deg_s_bag(tmp_path / "grid.mcap", lsb_deg_s=8.75e-3)
    err = tmp_path / "err.txt"
    with open(err, "w") as fh, pytest.MonkeyPatch.context() as mp:
        mp.setattr(sys, "stderr", fh)
        code = main([str(grid), "-o", str(tmp_path / "o"), "--no-plot", "-q"])
    text = err.read_text()
    assert code == 2 and "grid of 0.00875" in text and "--gyro-unit deg/s" in text
    assert main([str(grid), "-o", str(tmp_path / "o2"), "--no-plot", "-q",
                 "--gyro-unit", "deg/s"]) == 0
    rep = json.loads((tmp_path / "o2" / "report.json").read_text())
    assert rep["kalibr"]["gyroscope_noise_density"] == pytest.approx(1e-4, rel=0.15)
    smooth = _low_noise_deg_s_bag(tmp_path / "smooth.mcap", lsb_deg_s=None)
    assert main([str(smooth), "-o", str(tmp_path / "o3"), "--no-plot", "-q"]) == 0
    rep = json.loads((tmp_path / "o3" / "report.json").read_text())
    found = {c["check"]: c for c in rep["input"]["checks"]}
    assert found["gyro_unit"]["severity"] == "warning"
    assert "--gyro-unit deg/s" in found["gyro_unit"]["message"]


def test_microseconds_in_the_nanosec_field_are_named(tmp_path: Path) -> None:
    """A driver that writes microseconds into header.stamp.nanosec used to get "record at least
    7.0 s" for a 120 s record; now one line naming the field, and the log time still works."""
    from allan_ros.base.samples import ImuSamples
    from allan_ros.io.writers import write_mcap
    from allan_ros.offline.cli import main

    rng = np.random.default_rng(4)
    fs, n = 100.0, 12_000
    t = 1.7e9 + np.arange(n) / fs
    sec = np.floor(t).astype(np.int64)
    usec = np.round((t - sec) * 1e6).astype(np.int64)
    g = rng.normal(0, 1e-3, (n, 3))
    a = rng.normal(0, 0.01, (n, 3)) + [0, 0, 9.80665]
    bag = write_mcap(tmp_path / "us.mcap", ImuSamples(t=t, gyro=g, accel=a),
                     stamps_ns=sec * 1_000_000_000 + usec,
                     log_time_ns=np.round(t * 1e9).astype(np.int64))
    err = tmp_path / "err.txt"
    with open(err, "w") as fh, pytest.MonkeyPatch.context() as mp:
        mp.setattr(sys, "stderr", fh)
        code = main([str(bag), "-o", str(tmp_path / "o"), "--no-plot", "-q"])
    text = err.read_text()
    assert code == 2 and len(text.strip().splitlines()) == 1
    assert "microseconds into header.stamp.nanosec" in text and "--time-base log" in text
    assert main([str(bag), "-o", str(tmp_path / "o2"), "--no-plot", "-q",
                 "--time-base", "log"]) == 0


# =============================================================================================
# single-axis and partial IMU columns


def test_single_axis_gyro_gives_that_axis_report(tmp_path: Path) -> None:
    """``--columns t,gx`` was refused as "incomplete IMU columns"; now the gyro x report, the
    same curve as the full IMU's x axis, with imu.yaml saying which axis the values are."""
    from allan_ros.offline.cli import main
    from allan_ros.report.plot import render_png

    p = tmp_path / "full.csv"
    _imu_csv(p, n=20_000)
    assert main([str(p), "--columns", "t,gx", "-o", str(tmp_path / "x"), "--no-plot", "-q",
                 "--tau-max", "20"]) == 0
    assert main([str(p), "-o", str(tmp_path / "f"), "--no-plot", "-q", "--tau-max", "20"]) == 0
    one = json.loads((tmp_path / "x" / "report.json").read_text())
    full = json.loads((tmp_path / "f" / "report.json").read_text())
    assert {k: list(v["axes"]) for k, v in one["sensors"].items()} == {"gyro": ["x"]}
    assert one["input"]["partial_axes"] == {"gyro": ["x"]}
    assert one["sensors"]["gyro"]["axes"]["x"]["curve"]["dev"] == pytest.approx(
        full["sensors"]["gyro"]["axes"]["x"]["curve"]["dev"], rel=1e-9)
    assert any("gyro axes x only" in n for n in one["kalibr_notes"])
    assert "gyro axes x only" in (tmp_path / "x" / "imu.yaml").read_text()
    assert "accelerometer_noise_density" not in one["kalibr"]
    assert render_png(one) is None or render_png(one)[:4] == b"\x89PNG"


# =============================================================================================
# Python API arguments


def test_api_arguments_out_of_range_are_one_line_value_errors() -> None:
    """Complex input lost its imaginary part; fs = 1e300 gave NaN deviations; data scaled by
    1e-300 gave 0 without a word and by 1e200 inf; 20 M explicit taus took 3.2 GB; 3e7 taus
    per decade a MemoryError; analyze(samples, {dict}) an AttributeError."""
    from allan_ros.allan.deviations import oadev
    from allan_ros.base.samples import ImuSamples
    from allan_ros.pipeline.analysis import AnalysisConfig, analyze

    x = np.random.default_rng(12).normal(size=2000)
    cases = [((x + 1j * x, 1.0), {}, "complex"), ((x, 1e300), {}, "fs must lie"),
             ((x * 1e-300, 1.0), {}, "underflow"), ((x * 1e200, 1.0), {}, "overflow"),
             ((x, 1.0), {"taus": np.ones(20_000_000)}, "at most 1,000,000"),
             ((x, 1.0), {"taus": 30_000_000}, "points per decade must be <= 10000")]
    for args, kw, msg in cases:
        with pytest.raises(ValueError, match=msg):
            oadev(*args, **kw)
    # the extremes the ranges keep give finite, positive, exactly scaled deviations
    ref = oadev(x, 1.0).dev
    for scale, fs in ((1e-90, 1e-12), (1e90, 1e12), (1e90, 1e-12), (1e-90, 1e12)):
        r = oadev(x * scale, fs, taus=np.array([1.0, 4.0]) / fs).dev
        assert np.all(np.isfinite(r)) and np.all(r > 0)
        np.testing.assert_allclose(r.ravel() / scale, oadev(x, 1.0, taus=[1.0, 4.0]).dev.ravel(),
                                   rtol=1e-9)
    assert ref.shape[0] > 3
    rng = np.random.default_rng(13)
    n = 3000
    s = ImuSamples(np.arange(n) / 100.0, rng.normal(0, 1e-3, (n, 3)),
                   rng.normal(0, 1e-2, (n, 3)) + [0, 0, 9.80665])
    a = analyze(s, {"fs": 100.0, "detect_static": False})
    b = analyze(s, AnalysisConfig(fs=100.0, detect_static=False))
    assert a["kalibr"] == b["kalibr"]
    with pytest.raises(TypeError, match="unexpected keyword"):
        analyze(s, {"no_such_option": 1})
    with pytest.raises(TypeError, match="AnalysisConfig"):
        analyze(s, 42)  # type: ignore[arg-type]


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scale=st.floats(1e-320, 1e300) | st.just(0.0), fs=st.floats(1e-320, 1e300),
       n=st.integers(1, 60), taus=st.one_of(st.sampled_from(["octave", "decade", "all"]),
                                            st.integers(-3, 20_000)))
def test_property_estimator_arguments(scale: float, fs: float, n: int, taus: object) -> None:
    """Any scale, rate, length and tau spec: a finite, non-negative result or a ValueError --
    never NaN, inf, a silent zero of non-zero data, or another exception."""
    from allan_ros.allan.deviations import oadev

    x = np.random.default_rng(n).normal(size=n) * scale
    try:
        r = oadev(x, fs, taus=taus)  # type: ignore[arg-type]
    except ValueError:
        return
    assert np.all(np.isfinite(r.dev)) and np.all(r.dev >= 0)
    if scale > 0 and n > 4:
        assert np.all(r.dev > 0)


# =============================================================================================
# allan_fleet on broken summaries


def _summary(path: Path, rows: list[dict[str, str]], intervals: bool = True) -> Path:
    import csv

    from allan_ros.offline.trend import TERMS

    cols = ["input", "topic", "start_time"]
    for t in TERMS:
        cols += [t.column, t.lo, t.hi] if intervals else [t.column]
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    return path


def _row(robot: int, day: int, n: float = 5e-4, b: float = 1e-5, a: float = 2e-3,
         start: str | None = None) -> dict[str, str]:
    from allan_ros.offline.trend import TERMS

    row = {"input": f"robot_{robot}/2026-03-0{day + 1}.mcap", "topic": "/imu",
           "start_time": start or f"2026-03-0{day + 1}T08:00:00Z"}
    for t, v in zip(TERMS, (n, b, a)):
        row.update({t.column: repr(v), t.lo: repr(v * 0.97), t.hi: repr(v * 1.03)})
    return row


def _fleet(tmp_path: Path, *args: str) -> tuple[int, str]:
    from allan_ros.offline.fleet import main

    err = tmp_path / "err.txt"
    with open(err, "w") as fh, pytest.MonkeyPatch.context() as mp:
        mp.setattr(sys, "stderr", fh)
        code = main([*args, "--out", str(tmp_path / "trend"), "--no-plot"])
    return code, err.read_text()


def test_fleet_older_format_without_intervals_is_an_error(tmp_path: Path) -> None:
    """An older summary without the 68 % intervals tested nothing and exited 0 ("0
    test(s)"): a degrading IMU passed. Now exit 2 saying why."""
    rows = [_row(r, d, n=5e-4 * (1 + d if r == 1 else 1)) for r in (1, 2) for d in range(4)]
    old = _summary(tmp_path / "old.csv", rows, intervals=False)
    code, err = _fleet(tmp_path, str(old))
    assert code == 2 and "no test possible" in err and "lo68" in err
    new = _summary(tmp_path / "new.csv", rows)
    code, _err = _fleet(tmp_path, str(new))
    assert code == 1                                    # robot 1 degrades: flagged


def test_fleet_bad_values_and_future_dates_are_noted(tmp_path: Path) -> None:
    """NaN, inf, zero, negative and 1e308 values were dropped without a note (1e308 gave a
    history of 2.9e100); a start_time of 9999-12-31 became the latest date."""
    rows = [_row(r, d) for r in (1, 2) for d in range(4)]
    for bad in ("nan", "inf", "0", "-1e-4", "1e308"):
        rows.append({**_row(3, 0), **{"gyro_N [rad/s/sqrt(Hz)]": bad}})
    rows.append({**_row(2, 0, n=9e-4, start="9999-12-31T00:00:00Z"),
                 "input": "robot_2/latest.mcap"})         # no date in the path either
    code, err = _fleet(tmp_path, str(_summary(tmp_path / "s.csv", rows)))
    assert code == 0, err
    assert "5 value(s) not a plausible noise figure" in err and "gyro_N = nan" in err
    assert "1 row(s) without a recording date" in err
    import csv

    trend = list(csv.DictReader(open(tmp_path / "trend" / "trend.csv")))
    assert all(r["date"] < "9999" for r in trend)
    hist = [float(r["history_value"]) for r in trend if r["history_value"]]
    assert hist and max(hist) < 1.0


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(cells=st.lists(st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr),
                                st.text(max_size=8), st.just("")), min_size=8, max_size=8),
       start=st.one_of(st.text(max_size=25), st.datetimes().map(lambda d: d.isoformat())))
def test_property_fleet_summaries(tmp_path: Path, cells: list[str], start: str) -> None:
    """Any cell text in a summary row beside good ones: exit 0, 1 or 2 with no traceback, and
    every value the trend uses is a plausible one."""
    import csv

    from allan_ros.offline.fleet_rows import PLAUSIBLE
    from allan_ros.offline.trend import TERMS

    rows = [_row(r, d) for r in (1, 2) for d in range(3)]
    bad = {"input": "robot_3/2026-03-02.mcap", "topic": "/imu", "start_time": start}
    keys = [k for t in TERMS for k in (t.column, t.lo, t.hi)]
    bad.update(zip(keys, cells))
    code, err = _fleet(tmp_path, str(_summary(tmp_path / "p.csv", rows + [bad])))
    assert code in (0, 1, 2) and "Traceback" not in err
    if code != 2:
        for r in csv.DictReader(open(tmp_path / "trend" / "trend.csv")):
            if r["value"]:
                assert PLAUSIBLE[0] <= float(r["value"]) <= PLAUSIBLE[1]


# =============================================================================================
# clipping seen offline


def test_clipped_axis_is_left_out_and_said() -> None:
    """31 % of gyro-y samples pinned at the full scale gave N 26 % low and status ok; now the
    axis is left out with a warning naming it, and a few clipped samples end their windows;
    unclipped, quantised data are never called clipped."""
    from allan_ros.base.samples import ImuSamples
    from allan_ros.model.synth import NoiseSpec, generate
    from allan_ros.pipeline.analysis import analyze
    from allan_ros.pipeline.clipping import pinned_samples

    fs, n = 100.0, 90_000
    g = generate(NoiseSpec(white=4e-3), fs, n, seed=1)
    a = generate(NoiseSpec(white=2e-3), fs, n, seed=2) + [0, 0, 9.80665]
    t = np.arange(n) / fs
    clipped = g.copy()
    clipped[:, 1] = np.minimum(clipped[:, 1], np.quantile(g[:, 1], 0.69))
    rep = analyze(ImuSamples(t, clipped, a))
    assert list(rep["sensors"]["gyro"]["axes"]) == ["x", "z"]
    msg = next(c["message"] for c in rep["input"]["checks"] if c["check"] == "clipped")
    assert "gyro y" in msg and "31.0 %" in msg and "axis left out" in msg
    n_x = rep["sensors"]["gyro"]["axes"]["x"]["terms"]["white_noise"]["value"]
    assert n_x == pytest.approx(4e-3, rel=0.05)
    few = g.copy()
    few[:, 2] = np.maximum(few[:, 2], np.quantile(g[:, 2], 0.002))
    rep = analyze(ImuSamples(t, few, a))
    msg = next(c["message"] for c in rep["input"]["checks"] if c["check"] == "clipped")
    assert "gyro z" in msg and "samples left out" in msg
    assert rep["sensors"]["gyro"]["axes"]["z"]["terms"]["white_noise"]["value"] == \
        pytest.approx(4e-3, rel=0.05)
    # coarse quantisation (8 LSB per sigma) and continuous data: nothing is pinned
    lsb = 4e-3 * np.sqrt(fs) / 8
    for x in (g, np.round(g / lsb) * lsb, np.round(a / 1e-3) * 1e-3):
        assert pinned_samples(x)[1] == []
    assert not any(c["check"] == "clipped" for c in analyze(ImuSamples(t, g, a))["input"]
                   .get("checks", []))


# =============================================================================================
# jittered stamps end to end


@pytest.mark.parametrize("kind", ["uniform40", "gauss20"])
def test_jittered_stamps_give_the_true_rate_and_noise(kind: str) -> None:
    """A true 100 Hz record stamped on arrival (+-40 % uniform, sorted) read 117.3 Hz with gyro
    N 7.7 % low; Gaussian 20 % read 106.7 Hz. Now the rate, the windows (one: jitter splits
    nothing) and N are right, and the record is not cut into pieces too short to use."""
    from allan_ros.base.samples import ImuSamples
    from allan_ros.model.synth import NoiseSpec, generate
    from allan_ros.pipeline.analysis import analyze

    fs, n = 100.0, 30_000
    rng = np.random.default_rng(27)
    u = rng.uniform(-0.4, 0.4, n) if kind == "uniform40" else rng.normal(0, 0.2, n)
    t = np.sort(1.7e9 + (np.arange(n) + u) / fs)
    g = generate(NoiseSpec(white=4e-3), fs, n, seed=3)
    a = generate(NoiseSpec(white=2e-3), fs, n, seed=4) + [0, 0, 9.80665]
    rep = analyze(ImuSamples(t, g, a))
    assert rep["sample_rate_hz"] == pytest.approx(100.0, rel=1e-4)
    assert rep["analysis"]["windows"]["count"] == 1
    for ax in "xyz":
        assert rep["sensors"]["gyro"]["axes"][ax]["terms"]["white_noise"]["value"] == \
            pytest.approx(4e-3, rel=0.05)
    from allan_ros.io import timing_report

    assert timing_report(t)["n_gaps"] == 0


# =============================================================================================
# a ROS 1 bag whose header says chunk_count = 0


def test_ros1_bag_with_zero_chunk_count_is_salvaged(tmp_path: Path) -> None:
    """"no Imu topic (topics: none)" for a bag with 12 000 intact messages whose header says
    chunk_count = 0; now the salvage reader reads them all and says the index was not used."""
    from allan_ros.base.samples import ImuSamples
    from allan_ros.io import list_topics, read_bag
    from allan_ros.io.writers import write_rosbag1

    n = 12_000
    rng = np.random.default_rng(14)
    s = ImuSamples(1.7e9 + np.arange(n) / 100.0, rng.normal(0, 1e-3, (n, 3)),
                   rng.normal(0, 1e-2, (n, 3)) + [0, 0, 9.80665])
    p = write_rosbag1(tmp_path / "ok.bag", {"/imu/data": s})
    raw = bytearray(p.read_bytes())
    at = raw.find(b"chunk_count=") + len(b"chunk_count=")
    raw[at:at + 4] = b"\0\0\0\0"
    bad = tmp_path / "cc0.bag"
    bad.write_bytes(bytes(raw))
    assert list_topics(bad) == {"/imu/data": ("sensor_msgs/msg/Imu", n)}
    (got, meta), = read_bag(bad).values()
    assert len(got) == n and meta["reader"] == "ros1-salvage"
    np.testing.assert_array_equal(got.gyro, s.gyro)
    assert any("chunk_count" in note for note in meta["notes"])


# =============================================================================================
# property: CSV headers and units

_UNIT_TEXT = st.sampled_from(["", " [deg/s]", " (rad/s)", " [dps]", " [g]", " (m/s^2)",
                              " [mg]", " [ms]", " (s)", " [ns]", " [us]", " [furlong]", " []",
                              " [deg/s", " ((g))", " [°/s]"])
_NAMES = st.sampled_from(["time", "t", "gyro_x", "gyro_y", "gyro_z", "acc_x", "acc_y", "acc_z",
                          "temp", "x", "gx", "az", "%time", "stamp"])


@settings(max_examples=120, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(cells=st.lists(st.tuples(_NAMES, _UNIT_TEXT), min_size=1, max_size=8))
def test_property_csv_headers_and_units(tmp_path: Path, cells: list[tuple[str, str]]) -> None:
    """Any header of aliases and unit suffixes over numeric rows: read_csv gives data whose
    gyro/accel columns are the file's values times one of the units' factors, or a one-line
    InputError/ValueError -- never another exception, never a unit ignored silently."""
    from allan_ros.io import InputError, read_csv
    from allan_ros.io.csv_reader import ACCEL_UNITS, GYRO_UNITS

    header = ",".join(n + u for n, u in cells)
    rows = np.column_stack([np.arange(50) * 0.01 + 1.0] + [np.full(50, 2.0)] * (len(cells) - 1))
    p = tmp_path / "h.csv"
    p.write_text(header + "\n" + "\n".join(",".join(repr(float(v)) for v in r) for r in rows))
    try:
        d = read_csv(p)
    except (InputError, ValueError) as exc:
        assert "\n" not in str(exc)
        return
    factors = {"g": set(GYRO_UNITS.values()), "a": set(ACCEL_UNITS.values())}
    for j, name in enumerate(d.names):
        if name in ("gx", "gy", "gz", "ax", "ay", "az"):
            got = float(d.data[0, j]) / 2.0
            assert any(abs(got - f) <= 1e-12 * f for f in factors[name[0]]), (header, name)
            gyro_units = {u for n, u in cells if n in ("gyro_x", "gyro_y", "gyro_z", "gx")}
            if name[0] == "g" and gyro_units and gyro_units <= {" [deg/s]", " [dps]",
                                                                  " [°/s]"}:
                assert got == pytest.approx(np.pi / 180.0), header    # never ignored
    for kind in d.units:
        assert kind in ("gyro", "accel", "time")
