"""The monitor (allan_ros.monitor): block statistics against their references, and the seeded
Monte Carlo of the change test and the temperature slope on synthetic static data run through
the live node's core (short CI variant; ALLAN_ROS_MONTE_CARLO=long for the stated numbers).

Measured numbers (the long variant, README Monitoring) are printed by each test (pytest -s).
"""

from __future__ import annotations

import io
import math
import os
from typing import Any

import numpy as np
import pytest
from monitor_helpers import FS, Change, long_run, run
from scipy import special
from scipy.signal import welch

from allan_ros.allan import oadev
from allan_ros.lsm9ds1.thermal import TemperatureProfile
from allan_ros.monitor import BlockBuilder, MonitorConfig
from allan_ros.monitor.blocks import _welch_sum
from allan_ros.monitor.change import Baseline, f_interval
from allan_ros.monitor.temperature import bias_slope

LONG = long_run()


def _poisson_interval(k: int, exposure: float, confidence: float = 0.95) -> tuple[float, float]:
    """Exact (Garwood) interval of a Poisson rate: ``k`` events in ``exposure``."""
    a = 1.0 - confidence
    lo = 0.0 if k == 0 else float(special.gammaincinv(k, a / 2.0)) / exposure
    hi = float(special.gammaincinv(k + 1, 1.0 - a / 2.0)) / exposure
    return lo, hi


def _clopper_pearson(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    a = 1.0 - confidence
    lo = 0.0 if k == 0 else float(special.betaincinv(k, n - k + 1, a / 2.0))
    hi = 1.0 if k == n else float(special.betaincinv(k + 1, n - k, 1.0 - a / 2.0))
    return lo, hi


# ---------------------------------------------------------------------------- block statistics
def test_block_welch_is_scipys() -> None:
    rng = np.random.default_rng(3)
    y = rng.standard_normal((6000, 3)).cumsum(axis=0) * 0.01 + rng.standard_normal((6000, 3))
    s, k = _welch_sum(y, 238.0, 1024)
    _, ref = welch(y[:k * 1024], fs=238.0, window="hann", nperseg=1024, noverlap=0,
                   detrend="linear", axis=0)
    assert k == 5
    np.testing.assert_allclose(s / k, ref, rtol=1e-10)


def test_block_allan_sums_are_oadevs_and_pool_over_pieces() -> None:
    rng = np.random.default_rng(4)
    y = rng.standard_normal((5000, 3))
    fs, m = 100.0, 16
    bb = BlockBuilder(fs, {"g": m}, block_s=50.0, segment_s=None)
    blocks = bb.add(np.arange(5000) / fs, [y], new_piece=True)
    assert len(blocks) == 1
    ref = oadev(y, fs, taus=[m / fs]).dev[0] ** 2
    np.testing.assert_allclose(blocks[0].sensors["g"].avar(fs), ref, rtol=1e-10)
    # two pieces: the sums of each, added (no second difference spans the cut)
    bb = BlockBuilder(fs, {"g": m}, block_s=50.0, segment_s=None)
    assert not bb.add(np.arange(2000) / fs, [y[:2000]], new_piece=True)
    two = bb.add(np.arange(2000, 5000) / fs, [y[2000:]], new_piece=True)[0].sensors["g"]
    a1, a2 = oadev(y[:2000], fs, taus=[m / fs]), oadev(y[2000:], fs, taus=[m / fs])
    pooled = ((a1.dev[0] ** 2 * a1.n[0] + a2.dev[0] ** 2 * a2.n[0]) / (a1.n[0] + a2.n[0]))
    np.testing.assert_allclose(two.avar(fs), pooled, rtol=1e-10)
    assert two.count == a1.n[0] + a2.n[0]


def test_f_interval_is_the_exact_variance_ratio_interval() -> None:
    lo, hi = f_interval(2.0, 50.0, 1000.0, 0.95)
    assert lo < 2.0 < hi
    assert special.fdtr(50.0, 1000.0, 2.0 / lo) == pytest.approx(0.975)
    assert special.fdtr(50.0, 1000.0, 2.0 / hi) == pytest.approx(0.025)


def test_baseline_from_a_report_takes_the_curve_row_and_refuses_another_rate() -> None:
    report = {"sample_rate_hz": FS, "duration_s": 7200.0, "sensors": {
        "gyro": {"axes": {a: {"curve": {"tau": [0.1, 0.2, 0.4], "dev": [1e-3, 7e-4, 5e-4],
                                        "edf": [9e4, 4e4, 2e4]}} for a in "xyz"}}}}
    base = Baseline.from_report(report, {"gyro": 30}, FS, "r.json")
    assert base.sensors["gyro"].m == round(0.2 * FS)
    np.testing.assert_allclose(base.sensors["gyro"].avar, 7e-4 ** 2)
    assert base.hours == 2.0
    with pytest.raises(ValueError, match="one rate"):
        Baseline.from_report(report, {"gyro": 30}, 952.0, "r.json")


def test_bias_slope_recovers_a_line_with_white_scatter() -> None:
    rng = np.random.default_rng(5)
    t = np.linspace(20, 40, 200)
    y = 0.01 + 2e-4 * (t - 30)[:, None] + rng.normal(0, 1e-4, (200, 3))
    slope, se, ci = bias_slope(t, y)
    assert np.all(ci[:, 0] < 2e-4) and np.all(ci[:, 1] > 2e-4)
    np.testing.assert_allclose(slope, 2e-4, atol=5 * se.max())


# ---------------------------------------------------------------------------- Monte Carlo
#: the default change test with a short baseline for the CI variant
def _config(baseline_hours: float) -> MonitorConfig:
    return MonitorConfig(baseline_hours=baseline_hours)


def test_null_p_values_are_uniform_where_they_can_be_counted() -> None:
    """On stationary data the white test's p-values (every scale) and the line test's per-bin
    p-values are uniform: the exceedance rate at 1 % and 0.1 % matches, the premise of the
    Bonferroni design level (~1e-7 per test) that no run can reach directly."""
    hours = 3.0 if LONG else 0.4
    white: list[float] = []
    lines: list[np.ndarray] = []
    for seed in range(4 if LONG else 1):
        out = run(200 + seed, 3600 * (hours + 0.25), _config(0.25), collect_p=True)
        white += out.white_p
        lines += out.line_p
    w = np.asarray(white)
    ln = np.concatenate(lines)
    for q in (0.01, 0.1):
        k = int(np.sum(w < q))
        lo, hi = _clopper_pearson(k, w.size, 0.999)
        print(f"white p < {q}: {k}/{w.size} = {k / w.size:.4f} [{lo:.4f}, {hi:.4f}]")
        assert lo <= q <= hi
    for q in (1e-3, 1e-2):
        k = int(np.sum(ln < q))
        # bins overlap a little (Hann leakage): a 30 % allowance beside the binomial interval
        lo, hi = _clopper_pearson(k, ln.size, 0.999)
        print(f"line bin p < {q}: {k}/{ln.size} = {k / ln.size:.2e} [{lo:.2e}, {hi:.2e}]")
        assert lo / 1.3 <= q <= hi * 1.3


def _alarms_in(seed: int, weeks: float, baseline_h: float) -> int:
    """False alarms of one seeded stationary run: ``weeks`` of static data past the baseline."""
    out = run(seed, weeks * 7 * 86400 + baseline_h * 3600, _config(baseline_h))
    return len(out.alarms)


def test_false_alarm_rate_on_stationary_data() -> None:
    """CI variant: one hour of stationary data past a 15 min baseline raises no alarm (at the
    design rate of 0.1 per week an alarm here has probability 6e-4)."""
    weeks = 1.0 / 168.0
    alarms = _alarms_in(300, weeks, 0.25)
    print(f"false alarms: {alarms} in {weeks * 168:.3g} h of static data")
    assert alarms == 0


@pytest.mark.slow
@pytest.mark.skipif(not LONG, reason="long Monte Carlo: ALLAN_ROS_MONTE_CARLO=long")
def test_false_alarm_rate_is_at_most_one_per_week_long() -> None:
    """At the default setting (1 h baseline learnt from the data, design 0.1 per week) the
    false-alarm rate's exact 95 % upper bound is at most 1 per week: 8 seeded runs of half a
    week each (4 weeks of static data, so that 0 alarms bound the rate at 0.92 per week)."""
    from concurrent.futures import ProcessPoolExecutor

    runs, weeks_each = 8, 0.5
    with ProcessPoolExecutor(max_workers=max(1, min(runs, os.cpu_count() or 1))) as pool:
        counts = list(pool.map(_alarms_in, [300 + s for s in range(runs)],
                               [weeks_each] * runs, [1.0] * runs))
    alarms, weeks = sum(counts), runs * weeks_each
    lo, hi = _poisson_interval(alarms, weeks)
    print(f"false alarms: {alarms} in {weeks:.3g} weeks of static data (per run {counts}): "
          f"rate {alarms / weeks:.3g}/week, 95 % interval [{lo:.3g}, {hi:.3g}]")
    assert hi <= 1.0


@pytest.mark.parametrize("kind", ["white_noise", "line"])
def test_a_change_is_flagged_in_time(kind: str) -> None:
    """A 1.5x step in the gyro white noise at 238 Hz within 10 minutes, a new sinusoid line
    of 10 % of the white variance within 30 minutes, in >= 95 % of the runs."""
    runs = 100 if LONG else 3
    base_h = 0.5 if LONG else 0.1
    limit_s = 600.0 if kind == "white_noise" else 1800.0
    change = (Change(at_s=0.0, white_factor=1.5) if kind == "white_noise"
              else Change(at_s=0.0, line_fraction=0.1))
    delays: list[float] = []
    covered = 0
    for seed in range(runs):
        # the change starts at a random offset into the first block after the baseline
        at = base_h * 3600 + float(np.random.default_rng(seed).uniform(0, 60))
        ch = Change(at_s=at, white_factor=change.white_factor,
                    line_fraction=change.line_fraction)
        out = run(400 + seed, base_h * 3600 + limit_s + 600, _config(base_h), change=ch,
                  stop_at_alarm=True, blocks_after_alarm=5)
        hit = [a for a in out.alarms if a.kind == kind and a.sensor == "gyro"
               and (kind == "white_noise" or a.axis == "z")]
        if hit and hit[0].raised_at - at <= limit_s:
            delays.append(hit[0].raised_at - at)
            lo_i, hi_i = hit[0].interval          # latched, re-estimated 5 blocks later
            true = 1.5 if kind == "white_noise" else 0.1
            covered += lo_i <= true <= hi_i
        wrong = [a for a in out.alarms if a.kind != kind or a.sensor != "gyro"]
        assert not wrong, [a.text() for a in wrong]
    k = len(delays)
    lo, hi = _clopper_pearson(k, runs)
    print(f"{kind}: flagged in {k}/{runs} runs within {limit_s:.0f} s [{lo:.3f}, {hi:.3f}]; "
          f"delay median {np.median(delays):.0f} s, max {max(delays):.0f} s; the 95 % "
          f"interval 5 blocks later covers the true factor in {covered}/{k}")
    assert k / runs >= 0.95


def test_bias_temperature_slope_is_recovered_within_its_interval() -> None:
    """A gyro bias that follows a cycling die temperature: the slope's 95 % interval covers
    the true slope at the rate stated (README Monitoring)."""
    runs = 40 if LONG else 1
    slope_true = 1.745e-4                       # 0.01 dps/K, the sim's default
    profile = TemperatureProfile(start_c=30.0, warmup_c=4.0, warmup_tau_s=900.0,
                                 cycle_c=2.0, cycle_period_s=1200.0)
    inside = 0
    for seed in range(runs):
        out = run(600 + seed, (1.5 if LONG else 1.0) * 3600, _config(0.25), temperature=profile,
                  temp_coeff=slope_true, bias_band=None)
        fit = out.monitor.temperature.slope()
        assert fit is not None
        slope, se, ci = fit
        inside += int(np.sum((ci[:, 0] <= slope_true) & (slope_true <= ci[:, 1])))
        summary = out.monitor.temperature_summary()
        assert summary["bins"] and summary["bias_slope"]["value"]
    n = 3 * runs
    lo, hi = _clopper_pearson(inside, n)
    print(f"bias-temperature slope: true inside the 95 % interval in {inside}/{n} axis-runs "
          f"[{lo:.3f}, {hi:.3f}]")
    assert inside / n >= (0.9 if LONG else 2 / 3)
    assert math.isfinite(float(slope[0]))


# ---------------------------------------------------------------------------- offline, sim
def test_offline_monitor_flags_a_knock_against_a_clean_reports_baseline() -> None:
    """``allan_offline --baseline``'s path: a record's static windows through the live
    monitor, against the report of a clean record of the same chip."""
    from monitor_helpers import StaticStream

    from allan_ros.base.samples import ImuSamples
    from allan_ros.monitor.offline import monitor_record
    from allan_ros.pipeline.analysis import AnalysisConfig, analyze

    def record(seed: int, change: Change | None) -> ImuSamples:
        parts = list(StaticStream(seed, change=change).blocks(600.0))
        t = np.concatenate([p[0] for p in parts])
        g = np.concatenate([p[1] for p in parts])
        a = np.concatenate([p[2] for p in parts]) + [0.0, 0.0, 9.81]
        return ImuSamples(t, g, a)

    cfg = AnalysisConfig(fs=FS, gyro_lowpass_hz=76.0)
    clean = analyze(record(1, None), cfg)
    same = monitor_record(record(2, None), cfg, clean, "clean/report.json")
    assert same["alarms"] == [] and same["blocks_tested"] >= 8
    knocked = monitor_record(record(3, Change(at_s=300.0, white_factor=1.5)), cfg, clean,
                             "clean/report.json")
    white = [a for a in knocked["alarms"] if a["kind"] == "white_noise"]
    assert {a["axis"] for a in white} == {"x", "y", "z"}
    assert all(a["sensor"] == "gyro" and 299.0 <= a["since"] <= 361.0 for a in white)
    assert all(a["interval"][0] < 1.5 * 1.05 and a["interval"][1] > 1.5 / 1.05 for a in white)


def test_sim_chip_knock_and_temperature_follow_their_parameters() -> None:
    from allan_ros.lsm9ds1 import DriverConfig, LSM9DS1Driver, SimulatedLSM9DS1
    from allan_ros.model.synth import NoiseSpec

    sim = SimulatedLSM9DS1(gyro_noise=NoiseSpec(white=5e-4), seed=1, temperature_c=30.0)
    drv = LSM9DS1Driver(sim, DriverConfig(odr_hz=238.0), clock=lambda: sim.time,
                        sleep=sim.advance)
    drv.start(1.0)

    def read(seconds: float) -> tuple[np.ndarray, float]:
        out = []
        temp = math.nan
        for _ in range(int(seconds / 0.02)):
            sim.advance(0.02)
            r = drv.read()
            out.append(r.imu.gyro)
            temp = r.temperature_c
        return np.concatenate(out), temp

    before, t0 = read(20.0)
    sim.set_gyro_noise_factor(2.0)
    after, _ = read(20.0)
    d0 = np.diff(before, axis=0).std(axis=0)
    d1 = np.diff(after, axis=0).std(axis=0)
    np.testing.assert_allclose(d1 / d0, 2.0, rtol=0.08)      # the LPF scales both alike
    sim.set_gyro_noise_factor(1.0)
    sim.gyro_temp_coeff[:] = 1e-3
    sim.set_temperature_profile(TemperatureProfile(start_c=t0, drift_c_per_s=0.5))
    ramp, t1 = read(20.0)
    assert t1 == pytest.approx(t0 + 10.0, abs=0.1)             # 16 LSB/degC register
    rise = ramp[-1000:].mean(axis=0) - ramp[:1000].mean(axis=0)
    # 1e-3 rad/s/K over the ~8 K between the two means; the white noise's mean is 2.4e-4
    np.testing.assert_allclose(rise, 1e-3 * 0.5 * (len(ramp) - 1000) / 238.0, atol=1.5e-3)
    with pytest.raises(ValueError):
        sim.set_gyro_noise_factor(0.5)


def _temperature_bag(tmp_path: Any, seconds: float, topics: dict[str, Any]) -> tuple[Any, Any]:
    """A rosbag2 (MCAP) of a static IMU whose gyro bias follows a cycling die temperature,
    with ``topics`` (name -> 'imu_ns' or another namespace) of that temperature at 1 Hz."""
    from monitor_helpers import StaticStream

    from allan_ros.base.samples import ImuSamples
    from allan_ros.io.writers import write_rosbag2

    profile = TemperatureProfile(start_c=30.0, warmup_c=4.0, warmup_tau_s=600.0,
                                 cycle_c=2.0, cycle_period_s=900.0)
    st = StaticStream(7, temperature=profile, temp_coeff=1.745e-4, bias_band=None)
    parts = list(st.blocks(seconds))
    t0 = 1.7e9                                  # a calendar time, as a rig's stamps are
    t = np.concatenate([p[0] for p in parts]) + t0
    g = np.concatenate([p[1] for p in parts])
    a = np.concatenate([p[2] for p in parts]) + [0.0, 0.0, 9.81]
    tt = np.arange(0.0, seconds, 1.0)
    temp = (tt + t0, np.round(st.temperature_c(tt) * 16.0) / 16.0)   # 16 LSB/degC
    bag = write_rosbag2(tmp_path / "rig", {"/imu/data_raw": ImuSamples(t, g, a, "imu_link")},
                        temperatures={name: temp for name in topics})
    return bag, (ImuSamples(t, g, a, "imu_link"), temp)


def test_offline_temperature_block_is_the_live_monitors_on_the_same_samples(tmp_path: Any
                                                                            ) -> None:
    """``allan_offline`` on a bag with the driver's ``imu/temperature`` writes the report's
    ``temperature`` block: the very block the live monitor makes of the same samples and
    temperatures, the bias-temperature slope inside its interval; the input names the topic."""
    import json

    from allan_ros.io import read_bag
    from allan_ros.io.temperature import read_temperature
    from allan_ros.monitor.offline import record_blocks
    from allan_ros.offline.cli import build_parser, main, options_from_args
    from allan_ros.offline.process import analysis_config

    bag, _ = _temperature_bag(tmp_path, 2400.0, {"/imu/temperature": 0, "/other/temperature": 0})
    assert main([str(bag), "--out", str(tmp_path / "out"), "--no-plot"]) == 0
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    block = report["temperature"]
    assert report["input"]["temperature"]["topic"] == "/imu/temperature"
    assert "namespace" in report["input"]["temperature"]["why"]
    assert "monitor" not in report                   # no --baseline: no change test
    opts = options_from_args(build_parser().parse_args([str(bag)]))
    cfg = analysis_config(opts, "/imu/data_raw")
    samples = read_bag(bag)["/imu/data_raw"][0]          # the samples as the tool read them
    temp = read_temperature(bag, "/imu/temperature")
    same = record_blocks(samples, cfg, None, "", temperature=(temp.t, temp.celsius),
                         with_monitor=False)
    assert json.loads(json.dumps(same["temperature"])) == block
    slope = block["bias_slope"]
    assert len(block["bins"]) >= 2
    inside = [lo <= 1.745e-4 <= hi for lo, hi in slope["interval"]]
    assert sum(inside) >= 2, slope


def test_a_bag_with_two_foreign_temperature_topics_uses_neither(tmp_path: Any) -> None:
    import json

    from allan_ros.offline.cli import main

    bag, _ = _temperature_bag(tmp_path, 600.0, {"/a/temperature": 0, "/b/temperature": 0})
    assert main([str(bag), "--out", str(tmp_path / "out"), "--no-plot"]) == 0
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert "temperature" not in report
    assert report["input"]["temperature"]["topic"] is None
    assert "none used" in report["input"]["temperature"]["note"]


def test_a_csv_temperature_column_gives_the_bags_temperature_block(tmp_path: Any) -> None:
    """A CSV log with a die-temperature column (in kelvin here, empty cells where the sensor
    reads it once a second) gives the temperature block the bag of the same samples gives; a
    row without a temperature keeps its IMU sample; kelvin is converted, an unknown unit is
    refused by name."""
    import json

    from allan_ros.offline.cli import main

    bag, (samples, temp) = _temperature_bag(tmp_path, 1200.0, {"/imu/temperature": 0})
    assert main([str(bag), "--out", str(tmp_path / "bag"), "--no-plot"]) == 0
    from_bag = json.loads((tmp_path / "bag" / "report.json").read_text())
    # the temperature on the IMU rows it was read with (the reading's second), else empty
    celsius = np.full(len(samples), np.nan)
    rows = np.searchsorted(samples.t, temp[0])
    celsius[rows] = temp[1]
    csv = tmp_path / "rig.csv"
    table = np.column_stack([samples.t, samples.gyro, samples.accel, celsius])
    buf = io.StringIO()
    np.savetxt(buf, table, fmt="%.17g", delimiter=",",
               header="time,gyro_x,gyro_y,gyro_z,acc_x,acc_y,acc_z,die_temp [degC]",
               comments="")
    csv.write_text(buf.getvalue().replace(",nan\n", ",\n"))     # empty cells
    assert main([str(csv), "--out", str(tmp_path / "csv"), "--no-plot"]) == 0
    from_csv = json.loads((tmp_path / "csv" / "report.json").read_text())
    assert from_csv["input"]["message_count"] == len(samples)       # no row masked
    assert from_csv["input"]["temperature"]["topic"] == "column die_temp [degC]"
    assert from_csv["input"]["temperature"]["messages"] == len(temp[0])
    got, want = from_csv["temperature"], from_bag["temperature"]
    for key in ("temperature_c", "blocks"):
        assert [b[key] for b in got["bins"]] == [b[key] for b in want["bins"]]
    np.testing.assert_allclose(got["bias_slope"]["value"], want["bias_slope"]["value"],
                               rtol=1e-6)
    from allan_ros.io.csv_reader import read_csv

    head = "\n".join(csv.read_text().splitlines()[:40]) + "\n"
    kelvin = tmp_path / "kelvin.csv"
    kelvin.write_text(head.replace("die_temp [degC]", "temperature (K)"))
    k_data = read_csv(kelvin)
    c_data = read_csv(csv)
    ok = np.isfinite(k_data.temperature)
    assert ok.sum() >= 1 and "temp" not in k_data.names
    np.testing.assert_allclose(k_data.temperature[ok], c_data.temperature[:len(ok)][ok] - 273.15,
                               atol=1e-9)
    bad = tmp_path / "bad.csv"
    bad.write_text(head.replace("die_temp [degC]", "die_temp [mV]"))
    assert main([str(bad), "--out", str(tmp_path / "bad"), "--no-plot"]) == 2
