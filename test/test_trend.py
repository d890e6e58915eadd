"""Noise trends (allan_ros.offline.trend) and the ``allan_fleet`` executable.

The test's calibration is measured on seeded synthetic fleets whose records scatter exactly as
their stated 68.3 % intervals say: the per-test z must be standard normal, Holm's family-wise
false-alarm rate at most alpha, and a real rise must be flagged.
"""

from __future__ import annotations

import csv
import datetime as dt
import io
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from allan_ros.offline.fleet import TREND_FIELDS
from allan_ros.offline.fleet import main as fleet_main
from allan_ros.offline.fleet_rows import device_keys, path_date, record_date, stamp_date
from allan_ros.offline.summary import SUMMARY_FIELDS
from allan_ros.offline.trend import (
    TERMS,
    Estimate,
    Record,
    White,
    build_series,
    build_white,
    check_trends,
    flagged_imus,
    pool,
)

DAY0 = dt.date(2026, 3, 1)


def synthetic_fleet(rng: np.random.Generator, *, imus: int, days: int,
                    rise: dict[int, float] | None = None, extra: float = 0.0) -> list[Record]:
    """``imus`` IMUs x ``days`` dates; every term's record scatters by its own sigma in log
    space (plus ``extra`` day-to-day scatter the intervals do not state); ``rise[i]`` scales
    IMU i's gyro N on the last day."""
    out = []
    for i in range(imus):
        truth = {t.key: 10 ** rng.uniform(-4, -2) for t in TERMS}
        for d in range(days):
            values = {}
            for t in TERMS:
                s = rng.uniform(0.01, 0.05)
                mu = math.log(truth[t.key])
                if rise and i in rise and d == days - 1 and t.key == "gyro_N":
                    mu += math.log(rise[i])
                x = mu + s * rng.standard_normal() + extra * rng.standard_normal()
                values[t.key] = Estimate(math.exp(x), math.exp(x - s), math.exp(x + s))
            out.append(Record(f"robot_{i}", "/imu", DAY0 + dt.timedelta(days=d), "", values))
    return out


def test_z_is_standard_normal_and_holm_keeps_alpha() -> None:
    rng = np.random.default_rng(20260301)
    fleets, alpha = 200, 0.05
    zs, any_flag = [], 0
    for _ in range(fleets):
        checks = check_trends(build_series(synthetic_fleet(rng, imus=30, days=5)), alpha=alpha)
        zs.extend(c.z for c in checks if c.z is not None)
        any_flag += bool(flagged_imus(checks))
    z = np.asarray(zs)
    assert z.size == fleets * 30 * 3
    # the combination of the two uncertainties is right: z ~ N(0, 1)
    assert abs(z.mean()) < 0.03 and abs(z.std() - 1.0) < 0.03
    assert 0.040 < np.mean(np.abs(z) > 1.96) < 0.060
    # 90 tests per fleet: uncorrected, about 99 % of the fleets would have a false flag
    assert any_flag / fleets < alpha + 3 * math.sqrt(alpha * (1 - alpha) / fleets)


def test_a_rise_is_flagged_and_only_it() -> None:
    rng = np.random.default_rng(7)
    fleets, hits, false = 50, 0, 0
    for _ in range(fleets):
        checks = check_trends(build_series(synthetic_fleet(
            rng, imus=20, days=4, rise={3: 1.3})), alpha=0.01)
        hot = [(c.device, c.term, c.direction) for c in checks if c.flagged]
        hits += ("robot_3", "gyro_N", "up") in hot
        false += any(h[0] != "robot_3" or h[1] != "gyro_N" for h in hot)
    assert hits == fleets  # a 30 % rise over intervals of 1-5 %: always found
    assert false <= 3  # the others at the family-wise rate (binomial(50, 0.01): P(>3) < 0.2 %)


def test_scatter_beyond_the_intervals() -> None:
    """A history that varies from day to day more than the records' intervals say is flagged
    everywhere unless --scatter states it; history_p shows the need."""
    rng = np.random.default_rng(11)
    records = synthetic_fleet(rng, imus=30, days=6, extra=0.10)
    plain = check_trends(build_series(records), alpha=0.01)
    assert len(flagged_imus(plain)) >= 10
    assert np.median([c.history_p for c in plain if c.history_p is not None]) < 1e-3
    fleets, false = 100, 0
    for _ in range(fleets):
        recs = synthetic_fleet(rng, imus=30, days=6, extra=0.10)
        false += bool(flagged_imus(check_trends(build_series(recs), alpha=0.05, scatter=0.12)))
    assert false / fleets <= 0.05 + 3 * math.sqrt(0.05 * 0.95 / fleets)


def white_fleet(rng: np.random.Generator, *, imus: int, days: int,
                rise: dict[int, float] | None = None, extra: float = 0.0) -> list[Record]:
    """:func:`synthetic_fleet` with white-test rows: per sensor and axis an Allan variance
    drawn as ``sigma^2 chi2(nu) / nu`` (``nu`` 30-30000, as records of 1 min to 10 h give),
    times a day-to-day factor ``exp(2 extra g)``; ``rise[i]`` scales IMU i's gyro N (its
    AVAR by the square) on the last day, on one axis (y)."""
    out = []
    for rec in synthetic_fleet(rng, imus=imus, days=days):
        i, d = int(rec.device.split("_")[1]), (rec.date - DAY0).days
        white = {}
        for sensor in ("gyro", "accel"):
            sig2 = (1e-3 if sensor == "gyro" else 4e-3) ** 2 * (1.0 + 0.1 * i)
            nu = 10 ** rng.uniform(1.5, 4.5, 3)
            v = sig2 * rng.chisquare(nu) / nu * np.exp(2 * extra * rng.standard_normal(3))
            if rise and i in rise and d == days - 1 and sensor == "gyro":
                v[1] *= rise[i] ** 2
            white[sensor] = White(0.08, tuple(v), tuple(nu))
        out.append(Record(rec.device, rec.topic, rec.date, "", rec.values, white))
    return out


def test_white_noise_f_test_keeps_alpha_and_finds_a_rise() -> None:
    """The monitor's F test in the fleet: under no change a check's p-value (the smallest of
    three axes, times three) is uniform in its lower tail, Holm keeps alpha over the fleet,
    a 10 % rise of one axis's white noise on well-measured records is found; B keeps the
    log-space z test."""
    rng = np.random.default_rng(20261222)
    fleets, alpha = 120, 0.05
    ps, any_flag = [], 0
    for _ in range(fleets):
        recs = white_fleet(rng, imus=30, days=5)
        checks = check_trends(build_series(recs), alpha=alpha, white=build_white(recs))
        assert {c.test for c in checks if c.term != "gyro_B"} == {"F"}
        assert {c.test for c in checks if c.term == "gyro_B"} == {"z"}
        ps.extend(c.p for c in checks if c.test == "F")
        any_flag += bool(flagged_imus(checks))
    p = np.asarray(ps)
    assert p.size == fleets * 30 * 2
    for q in (0.01, 0.05, 0.2):      # P(3 min(U1, U2, U3) < q) = 1 - (1 - q/3)^3
        want = 1.0 - (1.0 - q / 3.0) ** 3
        assert abs(np.mean(p < q) - want) < 4 * math.sqrt(want * (1 - want) / p.size), q
    assert any_flag / fleets < alpha + 3 * math.sqrt(alpha * (1 - alpha) / fleets)
    hits = 0
    for _ in range(50):
        recs = white_fleet(rng, imus=20, days=4, rise={3: 1.5})
        checks = check_trends(build_series(recs), alpha=0.01, white=build_white(recs))
        hot = [(c.device, c.term, c.direction, c.axis) for c in checks if c.flagged]
        hits += ("robot_3", "gyro_N", "up", "y") in hot
    assert hits >= 45     # a 1.5x factor on one axis; nu as low as 30 hides some


def test_f_test_factor_interval_scatter_and_fallback() -> None:
    """The factor's 95 % F interval covers the true factor; day-to-day scatter beyond the
    EDFs flags everywhere unless --scatter states it; rows without white-test columns (an
    older summary) or at another tau fall back to the z test."""
    rng = np.random.default_rng(3)
    cover = total = 0
    for _ in range(40):
        recs = white_fleet(rng, imus=10, days=4, rise={2: 1.2})
        for c in check_trends(build_series(recs), white=build_white(recs)):
            if c.device == "robot_2" and c.term == "gyro_N" and c.axis == "y":
                total += 1
                cover += c.interval[0] <= 1.2 <= c.interval[1]
    assert total >= 30 and cover / total >= 0.85
    noisy = white_fleet(rng, imus=30, days=6, extra=0.10)
    assert len(flagged_imus(check_trends(build_series(noisy), alpha=0.01,
                                         white=build_white(noisy)))) >= 10
    false = 0
    for _ in range(100):
        recs = white_fleet(rng, imus=30, days=6, extra=0.10)
        false += bool(flagged_imus(check_trends(build_series(recs), alpha=0.05, scatter=0.12,
                                                white=build_white(recs))))
    assert false / 100 <= 0.05 + 3 * math.sqrt(0.05 * 0.95 / 100)
    recs = white_fleet(rng, imus=2, days=4)
    old = [Record(r.device, r.topic, r.date, "", r.values,
                  {} if r.date == DAY0 + dt.timedelta(days=3) else r.white) for r in recs]
    assert {c.test for c in check_trends(build_series(old), white=build_white(old))} == {"z"}
    moved = [Record(r.device, r.topic, r.date, "", r.values,
                    {k: White(0.16, w.avar, w.edf) for k, w in r.white.items()}
                    if r.date == DAY0 else r.white) for r in recs]
    assert {c.test for c in check_trends(build_series(moved), white=build_white(moved))} \
        == {"z"}


def test_pool_and_history() -> None:
    a = Estimate(1.0, math.exp(-0.1), math.exp(0.1))       # sigma 0.1 in log
    b = Estimate(math.exp(0.3), math.exp(0.2), math.exp(0.4))  # sigma 0.1
    p, hp = pool([a, b])
    assert p.value == pytest.approx(math.exp(0.15))
    assert p.sigma == pytest.approx(0.1 / math.sqrt(2))
    assert hp == pytest.approx(math.erfc(0.15 / 0.1), rel=1e-9)  # chi2 1 dof: 2 (1 - Phi(z))
    assert p.records == 2
    bare, none = pool([Estimate(2.0), Estimate(8.0)])
    assert bare.value == pytest.approx(4.0) and bare.sigma is None and none is None
    # too little history, or no interval: not tested
    recs = [Record("r", "/imu", DAY0 + dt.timedelta(days=d), "",
                   {"gyro_N": Estimate(1.0 + d, 0.9 + d, 1.1 + d), "gyro_B": Estimate(1.0)})
            for d in range(2)]
    checks = check_trends(build_series(recs))
    assert [c.term for c in checks] == ["gyro_N", "gyro_B"]
    assert all(c.z is None and not c.flagged and c.history_dates == 1 for c in checks)
    # two records on one date are pooled into one point
    same = [Record("r", "/imu", DAY0, "", {"gyro_N": Estimate(1.0, 0.9, 1.1)})] * 2
    assert build_series(same)[("r", "/imu")]["gyro_N"][0][1].records == 2
    with pytest.raises(ValueError):
        check_trends({}, alpha=1.5)


def test_device_keys_and_dates() -> None:
    paths = ["/data/fleet/robot_1/2026-03-01.mcap", "/data/fleet/robot_1/2026-03-02.mcap",
             "/data/fleet/robot_5/rosbag2_2026_03_01-08_15_00",
             "/data/fleet/2026-03-02/robot_7.db3", "/data/fleet/imu_12345678/20260303.bag"]
    assert device_keys(paths) == ["robot_1", "robot_1", "robot_5", "robot_7", "imu_12345678"]
    assert device_keys(paths, part=2) == ["robot_1", "robot_1", "robot_5", "2026-03-02",
                                          "imu_12345678"]
    assert device_keys(paths, regex=r"(robot_\d+)") == ["robot_1", "robot_1", "robot_5",
                                                        "robot_7", None]
    assert device_keys(["x/unit-A/a.mcap"], regex=r"unit-(?P<device>\w)") == ["A"]
    assert path_date(paths[2]) == dt.date(2026, 3, 1)
    assert path_date(paths[4]) == dt.date(2026, 3, 3)
    assert path_date("serial_12349999/x.mcap") is None
    assert stamp_date("2026-03-04T23:59:59.500Z") == dt.date(2026, 3, 4)
    assert stamp_date("1970-01-01T00:16:40.000Z") is None  # stamps since boot: no date
    row = {"input": "robot_1/2026-03-05.mcap", "start_time": "1970-01-01T00:16:40.000Z"}
    assert record_date(row) == dt.date(2026, 3, 5)
    assert record_date(row, "stamp") is None
    row["start_time"] = "2026-02-27T08:00:00.000Z"
    assert record_date(row) == dt.date(2026, 2, 27)
    assert record_date(row, "path") == dt.date(2026, 3, 5)


def summary_text(rows: list[dict[str, object]]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=SUMMARY_FIELDS, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: r.get(k, "") for k in SUMMARY_FIELDS})
    return buf.getvalue()


def fleet_rows(rise: float) -> list[dict[str, object]]:
    rows: list[dict[str, object]] = []
    rng = np.random.default_rng(5)
    for robot in ("a", "b", "c"):
        for d in range(4):
            v = 1e-3 * (rise if robot == "b" and d == 3 else 1.0) * math.exp(
                0.02 * rng.standard_normal())
            rows.append({"input": f"fleet/robot_{robot}/2026-03-0{d + 1}.mcap",
                         "topic": "/imu/data", "status": "ok",
                         "start_time": f"2026-03-0{d + 1}T08:00:00.000Z",
                         TERMS[0].column: v, TERMS[0].lo: v * math.exp(-0.02),
                         TERMS[0].hi: v * math.exp(0.02)})
    rows.append({"input": "fleet/robot_a/broken.bag", "topic": "*", "status": "error: x"})
    return rows


def test_allan_fleet_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    healthy = tmp_path / "healthy.csv"
    healthy.write_text(summary_text(fleet_rows(1.0)))
    code = fleet_main([str(healthy), "--out", str(tmp_path / "t1"), "--no-plot"])
    out, err = capsys.readouterr()
    assert code == 0, out + err
    assert "0 of 3 IMU(s) flagged" in out and "1 row(s) without values" in err
    assert not (tmp_path / "t1" / "trend.png").exists()
    rows = list(csv.DictReader((tmp_path / "t1" / "trend.csv").open()))
    assert tuple(rows[0]) == TREND_FIELDS and len(rows) == 12
    assert [r["flag"] for r in rows if r["latest"]] == ["inside"] * 3
    sick = tmp_path / "sick"
    sick.mkdir()
    (sick / "summary.csv").write_text(summary_text(fleet_rows(1.4)))
    # the same rows twice (two summaries of one run) change nothing but a note
    code = fleet_main([str(sick), str(sick / "summary.csv"), "--out", str(tmp_path / "t2"),
                       "--device-regex", r"robot_(\w)/"])
    out, err = capsys.readouterr()
    assert code == 1
    assert "1 of 3 IMU(s) flagged" in out and "b /imu/data (gyro_N up" in out
    assert "12 duplicate row(s) skipped" in err
    assert (tmp_path / "t2" / "trend.png").read_bytes()[:4] == b"\x89PNG"


def test_allan_fleet_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                               monkeypatch: pytest.MonkeyPatch) -> None:
    not_summary = tmp_path / "other.csv"
    not_summary.write_text("a,b\n1,2\n")
    no_dates = tmp_path / "nodates.csv"
    no_dates.write_text(summary_text([{"input": "x.mcap", "topic": "/imu", "status": "ok",
                                       TERMS[0].column: 1e-3}]))
    for argv in ([str(tmp_path / "missing.csv")], [str(not_summary)], [str(no_dates)],
                 [str(no_dates), "--device-regex", "("], [str(no_dates), "--alpha", "2"],
                 [str(no_dates), "--device-part", "1", "--device-regex", "x"]):
        code = fleet_main([*argv, "--out", str(tmp_path / "o")])
        out, err = capsys.readouterr()
        assert code == 2, argv
        assert err.startswith("allan_fleet: error:") and len(err.strip().splitlines()) == 1, err
    # matplotlib missing: the csv still, a note instead of the png
    good = tmp_path / "good.csv"
    good.write_text(summary_text(fleet_rows(1.0)))
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    code = fleet_main([str(good), "--out", str(tmp_path / "np")])
    out, err = capsys.readouterr()
    assert code == 0 and "trend.png not written: matplotlib is not installed" in err
    assert (tmp_path / "np" / "trend.csv").is_file()
    assert not (tmp_path / "np" / "trend.png").exists()
