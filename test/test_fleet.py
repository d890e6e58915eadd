"""``allan_offline --scheduler`` on a real ``distributed.LocalCluster`` of worker processes, and
``allan_fleet`` on its summary.

A generated fleet (test/fleet_helpers.py: 5 robots x 4 days of 30 s records written with the
project's bag writers, one robot with two IMU topics, one writing rosbag2 directories, one
degrading, one broken file) goes through the Dask path and the ``--jobs`` path: every output
file and summary.csv must be identical. The trend must flag the degrading IMU and no healthy
one. A worker process is SIGKILLed while it runs a task: no input may be lost.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import logging
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from allan_ros.offline.cli import main
from allan_ros.offline.scheduler import SchedulerSpec, merge, parse_scheduler
from allan_ros.report.write import axes_interval68

sys.path.insert(0, str(Path(__file__).resolve().parent))
from fleet_helpers import Fleet, fleet_samples, install_gate, write_fleet  # noqa: E402

distributed = pytest.importorskip("distributed")


def run(capsys: pytest.CaptureFixture[str], *argv: object) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return code, out, err


def tree(root: Path) -> dict[str, bytes]:
    """Every output file under ``root`` (report.json without its compute time, which is a
    wall-clock measurement and differs between any two runs)."""
    files = {}
    for p in sorted(root.rglob("*")):
        if p.is_file():
            data = p.read_bytes()
            if p.name.endswith("report.json"):
                doc = json.loads(data)
                doc["analysis"].pop("compute_time_s", None)
                data = json.dumps(doc, sort_keys=True).encode()
            files[str(p.relative_to(root))] = data
    return files


def wait_for(what: Callable[[], object], timeout_s: float = 240.0) -> object:
    """Poll ``what`` until it returns something truthy (bounded; never a fixed sleep)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        got = what()
        if got:
            return got
        time.sleep(0.02)
    raise AssertionError(f"timed out after {timeout_s} s waiting")


@pytest.fixture(scope="module")
def fleet(tmp_path_factory: pytest.TempPathFactory) -> Fleet:
    return write_fleet(tmp_path_factory.mktemp("fleet") / "fleet")


@pytest.fixture(scope="module")
def dask_run(fleet: Fleet, tmp_path_factory: pytest.TempPathFactory
             ) -> tuple[int, str, Path]:
    out = tmp_path_factory.mktemp("dask") / "out"
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        code = main([str(fleet.root), "--topic", "*", "--out", str(out), "--no-plot",
                     "--scheduler", "local:2", "--progress"])
    return code, err.getvalue(), out


def test_dask_batch_equals_jobs(fleet: Fleet, dask_run: tuple[int, str, Path], tmp_path: Path,
                                capsys: pytest.CaptureFixture[str]) -> None:
    code, dask_err, out = dask_run
    assert len(fleet.inputs) == 21
    # a progress bar over the whole batch (one line per 10 % when stderr is no terminal)
    bar = [ln for ln in dask_err.splitlines() if ln.startswith("allan_offline: 21 input(s) [")]
    assert bar and bar[-1].split("]")[1].strip().startswith("100.0 %"), dask_err
    assert dask_err.count("broken.bag: not a ROS 1 bag") == 1
    local = tmp_path / "jobs"
    code_jobs, _o, err = run(capsys, fleet.root, "--topic", "*", "--out", local, "--no-plot",
                             "--jobs", "2", "-q")
    assert code == code_jobs == 2  # the broken file: an input error, the others fine
    assert "broken.bag" in err
    assert (out / "summary.csv").read_bytes() == (local / "summary.csv").read_bytes()
    got, want = tree(out), tree(local)
    assert sorted(got) == sorted(want)
    assert len(want) == 1 + 3 * 24  # summary + imu.yaml, report.json, allan.csv per IMU row
    for name in want:
        assert got[name] == want[name], name
    rows = list(csv.DictReader((out / "summary.csv").open()))
    assert len(rows) == 25  # 20 bags, one with two IMUs x 4 days, the broken one
    status = {(r["input"], r["topic"]): r["status"] for r in rows}
    assert sum(not v.startswith(("error", "failed")) for v in status.values()) == 24
    assert any(v.startswith("error") for (k, _t), v in status.items() if "broken" in k)
    two = [r for r in rows if "robot_2" in r["input"]]
    assert sorted({r["topic"] for r in two}) == ["/imu0/data", "/imu1/data"]
    assert all(r["start_time"].startswith("2026-03-0") for r in rows if r["status"] == "ok")


def test_trend_flags_the_degrading_imu_only(fleet: Fleet, dask_run: tuple[int, str, Path],
                                            tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    from allan_ros.offline.fleet import main as fleet_main

    _code, _o, out = dask_run
    code = fleet_main([str(out / "summary.csv"), "--out", str(tmp_path / "trend")])
    stdout, err = capsys.readouterr()
    assert code == 1, stdout + err  # 1: an IMU is flagged
    assert "1 row(s) without values" in err  # the broken input
    rows = list(csv.DictReader((tmp_path / "trend" / "trend.csv").open()))
    imus = {(r["device"], r["topic"]) for r in rows}
    assert imus == set(fleet.imus)  # grouped by robot (path) and topic; rosbag2 dirs too
    latest = [r for r in rows if r["latest"] == "yes"]
    assert {r["date"] for r in latest} == {"2026-03-04"}
    flagged = {(r["device"], r["topic"], r["term"]) for r in latest if r["flag"] == "outside"}
    assert flagged == {(*fleet.degrading, "gyro_N")}, flagged
    tested = [r for r in latest if r["flag"]]
    assert len(tested) >= 2 * len(fleet.imus)  # N of both sensors for every IMU
    # N by the live monitor's F test on the records' white-test rows
    assert {r["test"] for r in tested if r["term"].endswith("_N")} == {"F"}
    sick = [r for r in tested if r["flag"] == "outside"]
    assert float(sick[0]["factor_lo95"]) > 1.0 and sick[0]["axis"] in "xyz"
    assert (tmp_path / "trend" / "trend.png").stat().st_size > 10_000
    assert "robot_3 /imu/data (gyro_N up" in stdout


def test_killed_worker_loses_no_input(tmp_path: Path,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    from allan_ros.io import writers

    inputs = tmp_path / "in"
    inputs.mkdir()
    for k, name in enumerate(("a", "victim")):
        writers.write_mcap(inputs / f"{name}.mcap", fleet_samples(30.0, 50 + k, 1_772_352_000))
    gate = tmp_path / "gate"
    gate.mkdir()
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None, silence_logs=logging.CRITICAL
                                  ) as cluster, distributed.Client(cluster) as client:
        pids = client.run(install_gate, str(gate), "victim")
        assert len(set(pids.values())) == 2 and os.getpid() not in pids.values()
        result: dict[str, int] = {}
        out = tmp_path / "dask"
        worker = threading.Thread(target=lambda: result.update(code=main(
            [str(inputs), "--out", str(out), "-q", "--scheduler", cluster.scheduler_address])))
        worker.start()
        running = wait_for(lambda: sorted(gate.glob("running-*")))
        pid = int(running[0].name.split("-")[1])  # type: ignore[index]
        assert pid in pids.values()
        os.kill(pid, signal.SIGKILL)  # the worker process dies in the middle of the task
        (gate / "open").touch()
        worker.join(timeout=300)
        assert not worker.is_alive()
    assert result["code"] == 0
    local = tmp_path / "jobs"
    code, _o, _e = run(capsys, inputs, "--out", local, "-q", "--jobs", "1")
    assert code == 0
    rows = list(csv.DictReader((out / "summary.csv").open()))
    assert [r["status"] for r in rows] == ["ok"] * 2
    assert (out / "summary.csv").read_bytes() == (local / "summary.csv").read_bytes()
    got, want = tree(out), tree(local)
    assert sorted(got) == sorted(want) and any(n.endswith("allan.png") for n in want)
    for name in want:
        assert got[name] == want[name], name  # the retried victim too, plot included


def test_scheduler_argument_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                   monkeypatch: pytest.MonkeyPatch) -> None:
    bag = tmp_path / "x.mcap"
    for argv in (["--scheduler", "local:0"], ["--scheduler", "local:two"],
                 ["--scheduler", "nowhere"], ["--scheduler", "local:2", "--jobs", "2"]):
        code, out, err = run(capsys, bag, "--out", tmp_path / "o", *argv)
        assert code == 2 and out == ""
        assert len(err.strip().splitlines()) == 1 and err.startswith("allan_offline: error:")
    # dask missing: one clear line, exit 2
    monkeypatch.setitem(sys.modules, "distributed", None)
    code, out, err = run(capsys, bag, "--out", tmp_path / "o", "--scheduler", "local:1")
    assert code == 2 and "pip install 'allan_ros[fleet]'" in err
    assert len(err.strip().splitlines()) == 1
    monkeypatch.undo()
    # nobody listening at the address: one line, exit 2
    import socket

    import dask

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with dask.config.set({"distributed.comm.timeouts.connect": "2s"}):
        code, out, err = run(capsys, bag, "--out", tmp_path / "o",
                             "--scheduler", f"tcp://127.0.0.1:{port}")
    assert code == 2
    assert err.strip().splitlines()[-1].startswith(
        "allan_offline: error: cannot reach the Dask scheduler at tcp://127.0.0.1:")


def test_summary_intervals() -> None:
    axes = [{"value": 1.0, "lo68": 0.9, "hi68": 1.2, "identifiable": True},
            {"value": 3.0, "lo68": 2.5, "hi68": 3.5, "identifiable": True}]
    assert axes_interval68(axes, 3.0, "max") == (2.5, 3.5)
    lo, hi = axes_interval68(axes, 2.0, "mean")
    assert lo == pytest.approx(2.0 - math.sqrt(0.1**2 + 0.5**2) / 2)
    assert hi == pytest.approx(2.0 + math.sqrt(0.2**2 + 0.5**2) / 2)
    axes[0]["identifiable"] = False  # an upper bound in the aggregate: no interval
    assert axes_interval68(axes, 3.0, "max") == (None, None)


def test_parse_scheduler_and_merge() -> None:
    assert parse_scheduler("local") == SchedulerSpec(None, None)
    assert parse_scheduler("local:3") == SchedulerSpec(None, 3)
    assert parse_scheduler("tcp://head:8786") == SchedulerSpec("tcp://head:8786", None)
    assert parse_scheduler("head:8786") == SchedulerSpec("tcp://head:8786", None)
    for bad in ("local:-1", "ftp://x:1", "head", "tcp://"):
        with pytest.raises(ValueError):
            parse_scheduler(bad)
    from allan_ros.offline.cli import Outcome

    a, b = Outcome(rows=[{"x": 1}], messages=["m1"], parts=2), Outcome(rows=[{"x": 2}], code=1)
    m = merge([a, b])
    assert m.rows == [{"x": 1}, {"x": 2}] and m.messages == ["m1"] and m.code == 1
