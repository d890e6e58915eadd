"""Static detector and window segmentation (allan_ros.pipeline.segments)."""

from __future__ import annotations

import numpy as np
import pytest

from allan_ros.base.samples import ImuSamples
from allan_ros.pipeline.segments import (
    DetectorConfig,
    SegmentTracker,
    StaticDetector,
    estimate_fs,
    static_segments,
)

G = 9.80665
FS = 952.0


def mems_still(n: int, fs: float, rng: np.random.Generator, *, gyro_bias=(0.02, -0.015, 0.004),
               accel_bias=(0.25, -0.12, 0.15)) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A still rig with LSM9DS1-like noise: white + bias + bias random walk + LSB quantisation.

    Gyro 0.005 rad/s per sample at 952 Hz (~0.0093 dps/sqrt(Hz)), 8.75 mdps LSB (245 dps
    range); accel 0.03 m/s^2 per sample, 0.061 mg LSB (2 g range); z up, uncalibrated offsets.
    """
    t = np.arange(n) / fs
    g_lsb = 8.75e-3 * np.pi / 180.0
    a_lsb = 0.061e-3 * G
    gyro = (np.asarray(gyro_bias) + 0.005 * rng.standard_normal((n, 3))
            + np.cumsum(rng.standard_normal((n, 3)), axis=0) * 2e-6)
    accel = (np.array([0.0, 0.0, G]) + np.asarray(accel_bias)
             + 0.03 * rng.standard_normal((n, 3))
             + np.cumsum(rng.standard_normal((n, 3)), axis=0) * 1e-5)
    return t, np.round(gyro / g_lsb) * g_lsb, np.round(accel / a_lsb) * a_lsb


def add_walking(t: np.ndarray, gyro: np.ndarray, accel: np.ndarray, t0: float,
                t1: float, step_hz: float) -> None:
    """Walking-like motion: vertical bounce at the step rate, sway and yaw at half of it."""
    sl = (t >= t0) & (t < t1)
    w = 2 * np.pi * step_hz * (t[sl] - t0)
    accel[sl, 2] += 2.5 * np.sin(w) + 0.8 * np.sin(2 * w)
    accel[sl, 0] += 1.2 * np.sin(w / 2)
    accel[sl, 1] += 0.6 * np.cos(w / 2)
    gyro[sl, 0] += 0.4 * np.sin(w / 2)
    gyro[sl, 1] += 0.5 * np.sin(w)
    gyro[sl, 2] += 0.8 * np.sin(w / 2 + 0.3)


def add_sway(t: np.ndarray, gyro: np.ndarray, accel: np.ndarray, t0: float, t1: float,
             amp_deg: float, hz: float) -> None:
    """A slow tilt oscillation theta = A sin(2 pi f t) about x: the gyro sees theta', the
    accelerometer the tilted gravity."""
    sl = (t >= t0) & (t < t1)
    w = 2 * np.pi * hz
    amp = np.deg2rad(amp_deg)
    theta = amp * np.sin(w * (t[sl] - t0))
    gyro[sl, 0] += amp * w * np.cos(w * (t[sl] - t0))
    accel[sl, 1] += G * np.sin(theta)
    accel[sl, 2] += G * (np.cos(theta) - 1.0)


def overlaps(segments: list[tuple[int, int]], t: np.ndarray, t0: float, t1: float) -> bool:
    return any(t[a] < t1 and t[b - 1] >= t0 for a, b in segments)


def covered(segments: list[tuple[int, int]], t: np.ndarray, t0: float, t1: float) -> float:
    """Fraction of [t0, t1) covered by the windows."""
    mask = np.zeros(t.shape[0], dtype=bool)
    for a, b in segments:
        mask[a:b] = True
    sl = (t >= t0) & (t < t1)
    return float(mask[sl].mean())


# ---------------------------------------------------------------------------------- config
def test_config_validation() -> None:
    with pytest.raises(ValueError, match="window_s"):
        DetectorConfig(window_s=0.0)
    with pytest.raises(ValueError, match="hysteresis"):
        DetectorConfig(hysteresis=0.5)
    with pytest.raises(ValueError, match="gyro_mode"):
        DetectorConfig(gyro_mode="bogus")
    with pytest.raises(ValueError, match="accel_mode"):
        DetectorConfig(accel_mode="bogus")
    with pytest.raises(ValueError, match="min_static_s"):
        DetectorConfig(min_static_s=-1.0)
    with pytest.raises(ValueError, match="gyro_sigma"):
        DetectorConfig(gyro_sigma=float("nan"))
    cfg = DetectorConfig(window_s=0.5, min_static_s=2.0)
    assert cfg.window_samples(100.0) == 50
    assert cfg.trim_samples(100.0) == 50
    assert cfg.min_samples(100.0) == 200
    assert DetectorConfig(window_s=1e-6).window_samples(100.0) == 2
    with pytest.raises(ValueError, match="max_gap_factor"):
        StaticDetector(cfg, 100.0, max_gap_factor=1.0)
    with pytest.raises(ValueError, match="fs"):
        StaticDetector(cfg, 0.0)


def test_estimate_fs() -> None:
    t = np.arange(1000) / 952.0
    t = np.concatenate([t[:500], t[499:]])           # a duplicate stamp
    t[700] = np.nan
    assert estimate_fs(t) == pytest.approx(952.0, rel=1e-9)
    with pytest.raises(ValueError):
        estimate_fs(np.ones(5))


# ------------------------------------------------------------------------- detector physics
def test_still_rig_is_accepted() -> None:
    rng = np.random.default_rng(11)
    n = int(40 * FS)
    t, gyro, accel = mems_still(n, FS, rng)
    cfg = DetectorConfig()
    det = StaticDetector(cfg, FS)
    assert det.decimation == 10 and det.window == 95     # ~100 Hz blocks, 1 s window
    flags = det.update(ImuSamples(t, gyro, accel))
    d, w = det.decimation, det.window
    # the first full window (w blocks) calibrates the noise scale; tests start a block later
    first = (w + 1) * d - 1
    assert not flags[:first].any() and flags[first]
    assert flags[first:].mean() > 0.999
    stat = det.last_statistic[first:]
    # a chi-square mean of six degrees of freedom with the scale learnt from the data
    assert np.median(stat) == pytest.approx(6.0 * (w - 1) / w, rel=0.1)
    # the scale is the per-sample noise of the record (0.005 rad/s, 0.03 m/s^2)
    np.testing.assert_allclose(det.noise_sigma, [0.005] * 3 + [0.03] * 3, rtol=0.1)
    assert det.calibration_windows == int(n / d) // w
    segs = static_segments(ImuSamples(t, gyro, accel), cfg, fs=FS)
    assert len(segs) == 1
    a, b = segs[0]
    assert a == first and b == n - cfg.trim_samples(FS)


def test_fixed_sigmas_give_the_per_sample_statistic() -> None:
    rng = np.random.default_rng(11)
    n = int(20 * FS)
    t, gyro, accel = mems_still(n, FS, rng)
    cfg = DetectorConfig(gyro_sigma=0.01, accel_sigma=0.05)
    det = StaticDetector(cfg, FS)
    flags = det.update(ImuSamples(t, gyro, accel))
    first = det.window * det.decimation - 1
    assert not flags[:first].any() and flags[first:].mean() > 0.999
    # chi-square mean 3 (s_g/sigma_g)^2 + 3 (s_a/sigma_a)^2 with the configured sigmas
    expected = 3 * (0.005 / 0.01) ** 2 + 3 * (0.03 / 0.05) ** 2
    assert np.median(det.last_statistic[first:]) == pytest.approx(expected, rel=0.1)
    np.testing.assert_allclose(det.noise_sigma, [0.01] * 3 + [0.05] * 3)
    assert det.calibration_windows == 0


@pytest.mark.parametrize("fs", [14.9, 59.5, 119.0, 238.0, 476.0, 952.0])
@pytest.mark.parametrize("scale", [1.0, 180.0 / np.pi, 1.0 / G], ids=["SI", "deg", "g"])
def test_calibrated_detector_works_at_every_rate_and_unit(fs: float, scale: float) -> None:
    """Still, then walking, then still: the same windows whatever the rate or the unit scale
    (deg/s and g data are the SI data times 57.3 and 1/9.81)."""
    rng = np.random.default_rng(int(fs * 10))
    n = int(50 * fs)
    t, gyro, accel = mems_still(n, fs, rng)
    add_walking(t, gyro, accel, 20.0, 28.0, 1.5)
    segs = static_segments(ImuSamples(t, gyro * scale, accel * scale), DetectorConfig(), fs=fs)
    assert not overlaps(segs, t, 20.0, 28.0)
    assert covered(segs, t, 0.0, 20.0) > (20.0 - 3.5) / 20.0
    assert covered(segs, t, 28.0, 50.0) > (22.0 - 3.5) / 22.0
    assert len(segs) == 2


def test_calibration_ignores_motion_and_forgets_nothing_at_gaps() -> None:
    """Motion windows do not enter the noise scale (von Neumann ratio), a gap keeps it."""
    rng = np.random.default_rng(19)
    fs = 100.0
    n = int(60 * fs)
    t, gyro, accel = mems_still(n, fs, rng)
    add_sway(t, gyro, accel, 0.0, 30.0, 5.0, 0.2)        # the record starts moving
    det = StaticDetector(DetectorConfig(), fs)
    det.update(ImuSamples(t[: n // 2], gyro[: n // 2], accel[: n // 2]))
    assert det.calibration_windows == 0                   # nothing but motion so far
    assert not np.isfinite(det.noise_sigma).any()
    flags = det.update(ImuSamples(t[n // 2:] + 5.0, gyro[n // 2:], accel[n // 2:]))
    assert det.calibration_windows > 25
    assert flags[-int(25 * fs):].all()
    np.testing.assert_allclose(det.noise_sigma, [0.005] * 3 + [0.03] * 3, rtol=0.1)


def test_a_noise_step_reads_as_static_again_within_the_calibrations_memory() -> None:
    """A gyro whose white noise doubles after ten still minutes (a knock) reads as moving only
    until the noise scale, the percentile of the latest CAL_MEMORY quiet windows, has followed:
    about 90 windows. Over every window so far it stayed 'moving' for three times the run
    before the step: 30 min here, hiding the knock from the monitor."""
    from allan_ros.pipeline.detector import CAL_MEMORY

    rng = np.random.default_rng(23)
    fs = 100.0
    pre, post = 600.0, 240.0
    n0, n = int(pre * fs), int((pre + post) * fs)
    t, gyro, accel = mems_still(n, fs, rng)
    gyro[n0:] += 0.005 * np.sqrt(3.0) * rng.standard_normal((n - n0, 3))   # sigma x 2
    det = StaticDetector(DetectorConfig(), fs)
    flags = np.concatenate([det.update(ImuSamples(t[i:i + 1000], gyro[i:i + 1000],
                                                  accel[i:i + 1000]))
                            for i in range(0, n, 1000)])
    assert flags[int(60 * fs):n0].mean() > 0.99                  # still before the knock
    assert not flags[n0 + int(10 * fs):n0 + int(60 * fs)].any()  # the step reads as moving
    back = n0 + int(1.2 * CAL_MEMORY * fs)                        # 120 windows of 1 s, +20 %
    assert flags[back:].all()
    np.testing.assert_allclose(det.noise_sigma[:3], 0.01, rtol=0.1)


def test_a_dead_axis_is_left_out() -> None:
    rng = np.random.default_rng(20)
    fs = 100.0
    n = int(30 * fs)
    t, gyro, accel = mems_still(n, fs, rng)
    gyro[:, 2] = 0.0                                      # a dead (constant) gyro axis
    add_walking(t, gyro, accel, 12.0, 18.0, 1.5)
    det = StaticDetector(DetectorConfig(), fs)
    det.update(ImuSamples(t, gyro, accel))
    assert det.noise_sigma[2] == 0.0
    segs = static_segments(ImuSamples(t, gyro, accel), DetectorConfig(), fs=fs)
    assert len(segs) == 2 and not overlaps(segs, t, 12.0, 18.0)


def test_walking_bursts_are_rejected_and_stops_between_accepted() -> None:
    rng = np.random.default_rng(12)
    n = int(90 * FS)
    t, gyro, accel = mems_still(n, FS, rng)
    bursts = [(15.0, 25.0, 1.0), (40.0, 47.0, 2.0), (62.0, 75.0, 1.6)]
    for t0, t1, hz in bursts:
        add_walking(t, gyro, accel, t0, t1, hz)
    segs = static_segments(ImuSamples(t, gyro, accel), DetectorConfig(), fs=FS)
    for t0, t1, _ in bursts:
        assert not overlaps(segs, t, t0, t1), (t0, t1)
    stills = [(0.0, 15.0), (25.0, 40.0), (47.0, 62.0), (75.0, 90.0)]
    for t0, t1 in stills:
        # everything but the detector window after the motion and the trim before it
        assert covered(segs, t, t0, t1) > (t1 - t0 - 2.2) / (t1 - t0), (t0, t1)
    assert len(segs) == 4


@pytest.mark.parametrize("amp_deg,hz", [(2.0, 0.5), (5.0, 0.2), (1.0, 1.0)])
def test_slow_sway_is_rejected(amp_deg: float, hz: float) -> None:
    rng = np.random.default_rng(13)
    n = int(60 * FS)
    t, gyro, accel = mems_still(n, FS, rng)
    add_sway(t, gyro, accel, 20.0, 40.0, amp_deg, hz)
    segs = static_segments(ImuSamples(t, gyro, accel), DetectorConfig(), fs=FS)
    assert not overlaps(segs, t, 20.0, 40.0)
    assert covered(segs, t, 0.0, 20.0) > 0.85
    assert covered(segs, t, 40.0, 60.0) > 0.85


def test_gyro_bias_needs_deviation_mode() -> None:
    """A 3 dps zero-rate offset (well inside the LSM9DS1's +-30 dps typical) keeps the raw
    Skog statistic above threshold; the default deviation form is insensitive to it."""
    rng = np.random.default_rng(14)
    n = int(20 * FS)
    t, gyro, accel = mems_still(n, FS, rng, gyro_bias=(0.05, 0.02, -0.03))
    s = ImuSamples(t, gyro, accel)
    assert len(static_segments(s, DetectorConfig(), fs=FS)) == 1
    assert static_segments(s, DetectorConfig(gyro_mode="raw"), fs=FS) == []
    # with the bias removed, raw mode accepts too
    s0 = ImuSamples(t, gyro - gyro.mean(axis=0), accel)
    assert len(static_segments(s0, DetectorConfig(gyro_mode="raw"), fs=FS)) == 1


def test_gravity_mode_checks_the_magnitude() -> None:
    rng = np.random.default_rng(15)
    n = int(20 * FS)
    t, gyro, accel = mems_still(n, FS, rng, accel_bias=(0.0, 0.0, 0.3))
    s = ImuSamples(t, gyro, accel)
    assert static_segments(s, DetectorConfig(accel_mode="gravity"), fs=FS) == []
    assert len(static_segments(s, DetectorConfig(accel_mode="gravity", gravity=G + 0.3),
                               fs=FS)) == 1
    assert len(static_segments(s, DetectorConfig(), fs=FS)) == 1


def test_hysteresis_reduces_chatter() -> None:
    """Noise scaled so that T sits at the threshold: hysteresis cuts the state changes."""
    rng = np.random.default_rng(16)
    fs = 200.0
    n = 20000
    cfg = DetectorConfig(window_s=0.2, gyro_sigma=0.01, accel_sigma=0.05, threshold=6.0,
                         hysteresis=1.0)
    t = np.arange(n) / fs
    gyro = 0.01 * rng.standard_normal((n, 3))
    accel = 0.05 * rng.standard_normal((n, 3)) + [0, 0, G]
    s = ImuSamples(t, gyro, accel)
    f1 = StaticDetector(cfg, fs).update(s)
    cfg2 = DetectorConfig(window_s=0.2, gyro_sigma=0.01, accel_sigma=0.05, threshold=6.0,
                          hysteresis=1.3)
    det2 = StaticDetector(cfg2, fs)
    f2 = det2.update(s)
    changes1 = int(np.count_nonzero(np.diff(f1.astype(int))))
    changes2 = int(np.count_nonzero(np.diff(f2.astype(int))))
    assert changes1 > 50
    assert changes2 < changes1 / 3
    # the hysteresis rule itself: entering needs T < thr/h, leaving T > thr
    stat = det2.last_statistic
    enter = np.flatnonzero(~f2[:-1] & f2[1:]) + 1
    leave = np.flatnonzero(f2[:-1] & ~f2[1:]) + 1
    assert np.all(stat[enter] < 6.0 / 1.3)
    assert np.all(stat[leave] > 6.0)


def test_min_static_duration_and_trim() -> None:
    rng = np.random.default_rng(17)
    fs = 200.0
    n = int(60 * fs)
    t, gyro, accel = mems_still(n, fs, rng)
    # stills of 3 s (too short for 5 s + 1 s window + 1 s trim) and 20 s between motion
    add_walking(t, gyro, accel, 10.0, 20.0, 1.5)
    add_walking(t, gyro, accel, 23.0, 35.0, 1.5)
    cfg = DetectorConfig(min_static_s=5.0)
    segs = static_segments(ImuSamples(t, gyro, accel), cfg, fs=fs)
    assert not overlaps(segs, t, 20.0, 23.0)
    assert all(b - a >= cfg.min_samples(fs) for a, b in segs)
    # a shorter minimum keeps the 3 s stop
    segs2 = static_segments(ImuSamples(t, gyro, accel), DetectorConfig(min_static_s=0.5),
                            fs=fs)
    assert overlaps(segs2, t, 20.0, 23.0)
    # trim: every window ends at least one window length before the motion
    for _a, b in segs:
        assert not any(t[b - 1] > t0 - 1.0 + 1.0 / fs and t[b - 1] < t0
                       for t0 in (10.0, 23.0))


# ----------------------------------------------------------------- streaming == batch
def test_streaming_flags_equal_batch_bit_for_bit() -> None:
    rng = np.random.default_rng(18)
    fs = 200.0
    n = int(80 * fs)
    t, gyro, accel = mems_still(n, fs, rng)
    add_walking(t, gyro, accel, 20.0, 30.0, 1.7)
    add_sway(t, gyro, accel, 45.0, 52.0, 3.0, 0.4)
    t = t.copy()
    t[9000:] += 0.5                                    # a gap
    gyro[12000] = np.nan                               # a bad sample
    invalid = np.zeros(n, dtype=bool)
    invalid[13000] = True                              # e.g. saturated
    for cfg in (DetectorConfig(), DetectorConfig(gyro_mode="raw", accel_mode="gravity",
                                                 gyro_sigma=0.05, threshold=30.0)):
        whole = StaticDetector(cfg, fs)
        ref = whole.update(ImuSamples(t, gyro, accel), invalid=invalid)
        ref_stat = whole.last_statistic
        det = StaticDetector(cfg, fs)
        parts, stats = [], []
        i = 0
        while i < n:
            b = int(rng.integers(1, 700))
            parts.append(det.update(ImuSamples(t[i:i + b], gyro[i:i + b], accel[i:i + b]),
                                    invalid=invalid[i:i + b]))
            stats.append(det.last_statistic)
            i += b
        assert np.array_equal(np.concatenate(parts), ref)
        assert np.array_equal(np.concatenate(stats), ref_stat)
        assert ref.any() and not ref.all()
        assert not ref[12000] and not ref[13000]


def test_tracker_streaming_equals_batch() -> None:
    rng = np.random.default_rng(19)
    fs = 200.0
    n = int(90 * fs)
    t, gyro, accel = mems_still(n, fs, rng)
    for t0, t1 in ((12.0, 18.0), (40.0, 41.0), (60.0, 70.0)):
        add_walking(t, gyro, accel, t0, t1, 1.2)
    t[15000:] += 1.0
    cfg = DetectorConfig(min_static_s=3.0)
    segs = static_segments(ImuSamples(t, gyro, accel), cfg, fs=fs)
    assert len(segs) >= 4
    for trial in range(3):
        det = StaticDetector(cfg, fs)
        tr = SegmentTracker(cfg.min_samples(fs), cfg.trim_samples(fs))
        closed: list[tuple[int, int]] = []
        extended: list[tuple[int, int]] = []
        i = 0
        while i < n:
            b = int(rng.integers(1, 50 if trial == 0 else 3000))
            flags = det.update(ImuSamples(t[i:i + b], gyro[i:i + b], accel[i:i + b]))
            for act in tr.update(flags):
                if act.kind == "extend":
                    assert act.start >= tr.position - b - cfg.min_samples(fs) - 1 - \
                        cfg.trim_samples(fs) or extended and act.start == extended[-1][1]
                    extended.append((act.start, act.stop))
                else:
                    closed.append((act.start, act.stop))
            # nothing committed beyond what the rule guarantees: trim behind the newest
            if extended:
                assert extended[-1][1] <= tr.position - cfg.trim_samples(fs)
            i += b
        for act in tr.finish():
            closed.append((act.start, act.stop))
        assert closed == segs
        # the extends tile the windows exactly
        tiles = sorted(extended)
        joined: list[list[int]] = []
        for a, b in tiles:
            if joined and joined[-1][1] == a:
                joined[-1][1] = b
            else:
                joined.append([a, b])
        assert [tuple(x) for x in joined] == segs


def test_tracker_rule_by_hand() -> None:
    tr = SegmentTracker(min_samples=3, trim_samples=2)
    f = np.array([0, 1, 1, 1, 1, 1, 1, 0, 1, 1, 1, 1, 0, 1], dtype=bool)
    acts = tr.update(f) + tr.finish()
    # run [1, 7) -> [1, 5); run [8, 12) -> [8, 10) too short; run [13, 14) -> nothing
    assert [(a.kind, a.start, a.stop) for a in acts] == [("extend", 1, 5), ("close", 1, 5)]
    tr = SegmentTracker(min_samples=3, trim_samples=2)
    out = []
    for v in f[:7]:
        out += [(a.kind, a.start, a.stop) for a in tr.update(np.array([v]))]
    assert out == [("extend", 1, 4), ("extend", 4, 5)]
    assert tr.hold_from == 5
    breaks = np.zeros(14, dtype=bool)
    breaks[4] = True
    tr = SegmentTracker(min_samples=1, trim_samples=0)
    acts = tr.update(f, breaks) + tr.finish()
    assert [(a.start, a.stop) for a in acts if a.kind == "close"] == [
        (1, 4), (4, 7), (8, 12), (13, 14)]
    with pytest.raises(ValueError):
        SegmentTracker(0, 0)
    with pytest.raises(ValueError):
        SegmentTracker(1, 0).update(f, breaks[:3])


# ------------------------------------------------------------------------- bad samples
def test_gaps_nan_saturation_and_duplicates_split_windows() -> None:
    rng = np.random.default_rng(20)
    fs = 200.0
    n = int(100 * fs)
    t, gyro, accel = mems_still(n, fs, rng)
    t = t.copy()
    t[4000:] += 0.02            # 5 periods: a gap
    t[4000 + 2000:] += 0.006    # 2.2 periods: a gap
    gyro[9000] = np.inf
    accel[12000, 1] = np.nan
    accel[15000, 2] = 40.0      # saturated
    t[18000] = t[17999]          # a duplicated stamp
    s = ImuSamples(t, gyro, accel)
    cfg = DetectorConfig(min_static_s=2.0)
    segs = static_segments(s, cfg, fs=fs, accel_limit=39.2)
    cuts = [4000, 6000, 9000, 12000, 15000, 18000]
    for a, b in segs:
        for c in cuts:
            assert not (a < c < b), (a, b, c)
        for bad in (9000, 12000, 15000):
            assert not (a <= bad < b)
    assert len(segs) == len(cuts) + 1
    # a tolerant gap factor keeps the 2.2-period step
    segs3 = static_segments(s, cfg, fs=fs, accel_limit=39.2, max_gap_factor=3.0)
    assert len(segs3) == len(cuts)
    # without a saturation limit the 40 m/s^2 spike is a motion: still not inside a window
    segs2 = static_segments(s, cfg, fs=fs)
    assert all(not (a <= 15000 < b) for a, b in segs2)


def test_detect_static_false_gives_gap_free_stretches() -> None:
    rng = np.random.default_rng(21)
    fs = 100.0
    n = 3000
    t, gyro, accel = mems_still(n, fs, rng)
    add_walking(t, gyro, accel, 5.0, 10.0, 1.5)      # motion is kept without the detector
    t = t.copy()
    t[1200:] += 1.0
    gyro[2000] = np.nan
    segs = static_segments(ImuSamples(t, gyro, accel), DetectorConfig(), fs=fs,
                           detect_static=False)
    assert segs == [(0, 1200), (1200, 2000), (2001, 3000)]
    assert static_segments(ImuSamples.empty(), DetectorConfig(), fs=fs) == []


def test_detector_reset_and_shapes() -> None:
    cfg = DetectorConfig(window_s=0.05, min_static_s=0.1)
    det = StaticDetector(cfg, 100.0)
    rng = np.random.default_rng(22)
    t, g, a = mems_still(300, 100.0, rng)
    f1 = det.update(ImuSamples(t, g, a))
    det.reset()
    f2 = det.update(ImuSamples(t, g, a))              # same stamps again: fine after reset
    assert np.array_equal(f1, f2)
    f3 = det.update(ImuSamples(t, g, a))              # without reset: stamps go back -> restart
    assert not f3[: cfg.window_samples(100.0) - 1].any()
    with pytest.raises(ValueError):
        det.update_arrays(t, g[:10], a)
    with pytest.raises(ValueError):
        det.update(ImuSamples(t, g, a), invalid=np.zeros(3, dtype=bool))
    assert det.update(ImuSamples.empty()).shape == (0,)


def test_rate_from_rounded_stamps_is_the_least_squares_one() -> None:
    """A 9.862 Hz sensor stamped to 10 ms: the median step says 10 Hz (1.4 % off in tau), the
    least-squares fit of stamp vs index says 9.862 Hz; gaps of a few samples do not bias it."""
    from allan_ros.pipeline.segments import stamp_resolution

    t = np.round(1.7e9 + np.arange(20000) / 9.862, 2)
    assert 1.0 / np.median(np.diff(t)) == pytest.approx(10.0, rel=1e-5)
    assert estimate_fs(t) == pytest.approx(9.862, rel=1e-6)
    assert stamp_resolution(t) == pytest.approx(0.01)
    t_gaps = np.delete(t, np.r_[100:103, 5000:5010, 9000:9001])
    assert estimate_fs(t_gaps) == pytest.approx(9.862, rel=1e-6)
    assert stamp_resolution(np.arange(1000) / 952.0) is None


def test_report_warns_about_rounded_stamps() -> None:
    from allan_ros.pipeline.analysis import analyze

    rng = np.random.default_rng(30)
    fs = 9.862
    n = int(600 * fs)
    t, gyro, accel = mems_still(n, fs, rng)
    t = np.round(t, 2)
    rep = analyze(ImuSamples(t, gyro, accel))
    st = rep["input"]["stamps"]
    assert st["rounded"] and st["resolution_s"] == pytest.approx(0.01)
    assert rep["sample_rate_hz"] == pytest.approx(9.862, rel=1e-5)
    assert any(c["check"] == "rounded_stamps" and "rounded to 0.01 s" in c["message"]
               for c in rep["input"]["checks"])
    exact = analyze(ImuSamples(np.arange(n) / 100.0, gyro, accel))
    assert not exact["input"]["stamps"]["rounded"]
    assert not any(c["check"] == "rounded_stamps" for c in exact["input"].get("checks", []))


def test_rate_fit_and_identification_do_not_depend_on_the_blas_thread_count() -> None:
    """Same stamps, same bits on any machine: a threaded BLAS dot product splits its sum by
    the thread count, so the rate (and every number after it in report.json) used to differ
    in its last digits between one and two OpenBLAS threads."""
    import os
    import subprocess
    import sys

    code = ("import numpy as np; from allan_ros.pipeline.segments import estimate_fs; "
            "from allan_ros.allan.noise_ident import _lag1_acf; r = np.random.default_rng(1); "
            "t = np.cumsum(np.full(300_000, 0.005)) + r.normal(0, 1e-5, 300_000); "
            "print(repr(estimate_fs(t)), repr(_lag1_acf(r.standard_normal(500_000))))")
    out = set()
    for threads in ("1", "2", "4"):
        env = {**os.environ, "OPENBLAS_NUM_THREADS": threads, "OMP_NUM_THREADS": threads}
        out.add(subprocess.run([sys.executable, "-c", code], env=env, check=True,
                               capture_output=True, text=True).stdout)
    assert len(out) == 1, out
