"""``allan_offline``'s flags compose as a new user expects: ``--progress`` draws
its bar with ``--jobs``, ``--topic '*'`` on a bag with one IMU names the files as without it,
``--json`` without ``--out`` writes nothing, an error is printed once, and the summary marks
upper bounds with ``<`` as the plot does."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
from test_cli import make_samples

from allan_ros.io import writers
from allan_ros.offline.cli import main
from allan_ros.offline.fleet_rows import row_estimates
from allan_ros.offline.summary import BOUND_MARK, format_table, summary_row


def run(capsys: pytest.CaptureFixture[str], *argv: object) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return code, out, err


@pytest.fixture(scope="module")
def one_imu(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("one")
    return writers.write_mcap(d / "one.mcap", {"/imu/data_raw": make_samples(60.0, seed=31)})


def test_topic_star_with_one_imu_names_the_files_without_a_prefix(
        one_imu: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _out, err = run(capsys, one_imu, "--topic", "*", "--out", tmp_path / "o",
                          "--no-plot", "-q")
    assert code == 0, err
    assert sorted(p.name for p in (tmp_path / "o").iterdir()) == [
        "allan.csv", "imu.yaml", "report.json", "summary.csv"]


def test_json_without_out_writes_no_file(one_imu: Path, tmp_path: Path,
                                         monkeypatch: pytest.MonkeyPatch,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    import json

    work = tmp_path / "cwd"
    work.mkdir()
    monkeypatch.chdir(work)
    code, out, err = run(capsys, one_imu, "--json")
    assert code == 0, err
    assert json.loads(out)["input"]["topic"] == "/imu/data_raw"
    assert list(work.iterdir()) == []               # no ./allan_out, no allan.png
    # --out given: the files are written as well
    code, out, err = run(capsys, one_imu, "--json", "--no-plot", "--out", work / "o")
    assert code == 0 and (work / "o" / "imu.yaml").is_file()


def test_an_error_is_printed_once(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    s = make_samples(30.0, seed=5)
    path = writers.write_mcap(tmp_path / "two.mcap", {"/imu/a": s, "/imu/b": s})
    code, out, err = run(capsys, path, "--out", tmp_path / "o", "--no-plot")
    assert code == 2
    assert (out + err).count("several sensor_msgs/msg/Imu topics") == 1, out + err
    assert out == ""                                # no table of error rows
    # in a batch the table is the summary: the failed input keeps its row there
    good = writers.write_mcap(tmp_path / "good.mcap", make_samples(30.0, seed=6))
    code, out, err = run(capsys, path, good, "--out", tmp_path / "b", "--no-plot", "-q")
    assert code == 2 and "good.mcap" in out and "two.mcap" in out


def test_progress_draws_one_bar_with_jobs(one_imu: Path, tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    other = writers.write_mcap(tmp_path / "two.mcap", make_samples(60.0, seed=32))
    code, _out, err = run(capsys, one_imu, other, "--jobs", "2", "--progress", "--no-plot",
                          "--out", tmp_path / "o")
    assert code == 0, err
    bars = [ln for ln in err.splitlines() if ln.startswith("allan_offline: 2 input(s) [")]
    assert bars and bars[-1].split("]")[1].strip().startswith("100.0 %"), err
    code, _out, err = run(capsys, one_imu, other, "--jobs", "2", "--no-plot", "-q",
                          "--out", tmp_path / "q")
    assert code == 0 and "input(s) [" not in err      # not drawn off a terminal by default


def test_the_summary_marks_upper_bounds_like_the_plot(
        one_imu: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """60 s of record identify N but not B or K: the table says '<' on exactly the cells that
    hold a 95 % upper bound, summary.csv names them in upper_bounds, and allan_fleet leaves
    them out of its trends."""
    import json

    out = tmp_path / "o"
    code, table, err = run(capsys, one_imu, "--out", out, "--no-plot", "-q")
    assert code == 0, err
    rep = json.loads((out / "report.json").read_text())
    row = next(csv.DictReader((out / "summary.csv").open()))
    axes = rep["sensors"]["gyro"]["axes"].values()
    b_ident = [a["terms"]["bias_instability"]["identifiable"] for a in axes]
    k_ident = [a["terms"]["random_walk"]["identifiable"] for a in axes]
    n_ident = [a["terms"]["white_noise"]["identifiable"] for a in axes]
    assert all(n_ident) and not any(b_ident) and not any(k_ident)  # the scenario
    bounds = row["upper_bounds"].split()
    assert "gyro_B" in bounds and "gyro_K" in bounds and "gyro_N" not in bounds
    # B is the bound over the axes (max mode), not left blank
    assert float(row["gyro_B [rad/s]"]) == pytest.approx(
        max(a["terms"]["bias_instability"]["hi95"] for a in axes), rel=1e-12)
    assert row["gyro_B_lo68 [rad/s]"] == "" and row["gyro_K [rad/s^2/sqrt(Hz)]"] != ""
    header, line = table.splitlines()[:2]
    cells = dict(zip(header.split(), line.replace(BOUND_MARK, "<").split()))
    for short in ("gyro_N", "gyro_B", "gyro_K", "accel_N", "accel_K"):
        assert cells[short].startswith("<") == (short in bounds), (short, line)
    assert "upper bound" in table
    est = row_estimates(row)
    assert "gyro_B" not in est and "gyro_N" in est          # fleet trends estimates only
    # the same row from the library call: an identified value is never marked
    ident = summary_row(rep, "x", "/imu")
    ident_rep = json.loads(json.dumps(rep))
    for a in ident_rep["sensors"]["gyro"]["axes"].values():
        a["terms"]["bias_instability"].update(identifiable=True, value=1e-4)
    row2 = summary_row(ident_rep, "x", "/imu")
    assert "gyro_B" in ident["upper_bounds"] and "gyro_B" not in row2["upper_bounds"]
    assert "< 1.000e-04" not in format_table([row2]) and "1.000e-04" in format_table([row2])
