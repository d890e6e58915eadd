"""Streaming pooled Allan accumulator and analyzer (allan_ros.pipeline.streaming)."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest
from curve_helpers import assert_same_curve

from allan_ros import allan
from allan_ros.allan import noise_ident
from allan_ros.base.samples import ImuSamples
from allan_ros.pipeline.pooling import AllanAccumulator, accumulator_bytes, m_grid, pooled_oavar
from allan_ros.pipeline.segments import DetectorConfig, static_segments
from allan_ros.pipeline.streaming import StreamingAnalyzer
from allan_ros.pipeline.streaming_types import RateChangeEvent, StopEvent, StreamingConfig

G = 9.80665


def rate_record(n: int, rng: np.random.Generator, c: int = 3, bias: float = 0.3) -> np.ndarray:
    """White + random-walk rate noise on a bias (per column)."""
    white = 0.01 * rng.standard_normal((n, c))
    walk = np.cumsum(rng.standard_normal((n, c)), axis=0) * 2e-5
    return bias * (1.0 + np.arange(c)) + white + walk


def feed_random(acc: AllanAccumulator, y: np.ndarray, rng: np.random.Generator,
                hi: int) -> None:
    i = 0
    while i < y.shape[0]:
        b = int(rng.integers(1, hi))
        acc.add(y[i:i + b])
        i += b


def phase(y: np.ndarray, fs: float) -> np.ndarray:
    """Angle of one window, mean removed: x[0] = 0, x[k] = sum_{i<k} (y_i - mean) / fs."""
    x = np.zeros((y.shape[0] + 1,) + y.shape[1:])
    x[1:] = np.cumsum(y - y.mean(axis=0), axis=0) / fs
    return x


def still_imu(n: int, fs: float, rng: np.random.Generator,
              gyro_bias=(0.02, -0.01, 0.005)) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.arange(n) / fs
    gyro = np.asarray(gyro_bias) + 0.005 * rng.standard_normal((n, 3))
    gyro += np.cumsum(rng.standard_normal((n, 3)), axis=0) * 1e-6
    accel = np.array([0.2, -0.1, G]) + 0.03 * rng.standard_normal((n, 3))
    return t, gyro, accel


def walk(t: np.ndarray, gyro: np.ndarray, accel: np.ndarray, t0: float, t1: float) -> None:
    sl = (t >= t0) & (t < t1)
    w = 2 * np.pi * 1.6 * (t[sl] - t0)
    accel[sl, 2] += 2.5 * np.sin(w)
    accel[sl, 0] += 1.0 * np.sin(w / 2)
    gyro[sl, 2] += 0.7 * np.sin(w / 2)
    gyro[sl, 1] += 0.4 * np.cos(w)


# ------------------------------------------------------------------------------ grid
def test_m_grid() -> None:
    m = m_grid(952.0, 1000.0, 10)
    assert m[0] == 1 and m[-1] == 952000
    big = m[m >= 100]
    assert np.all(np.log10(big[1:] / big[:-1]) <= 0.1 + 3e-3)
    assert m_grid(100.0, 10.0, 10)[-1] == 1000           # 10**3 is on the grid anyway
    assert np.all(np.diff(m) > 0) and m.dtype == np.int64
    assert m_grid(10.0, 0.1, 3).tolist() == [1]
    with pytest.raises(ValueError):
        m_grid(10.0, -1.0)
    with pytest.raises(ValueError):
        m_grid(10.0, 1.0, 0)
    # the stated bound: <= 180 MB for 6 axes at 952 Hz with the default tau_max (3 m_max
    # angle points: the noise-identification pairs reach 3 m back)
    assert accumulator_bytes(952.0, StreamingConfig().tau_max_s, 6) <= 180e6
    acc = AllanAccumulator(952.0, m_grid(952.0, 10.0), 6)
    assert acc._buf.nbytes <= accumulator_bytes(952.0, 10.0, 6)
    acc = AllanAccumulator(952.0, [1, 9520], 6)
    assert acc._buf.nbytes == accumulator_bytes(952.0, 10.0, 6)


# ------------------------------------------------------------------- accumulator exact
@pytest.mark.parametrize("hi", [4, 300, 5000])
def test_single_window_equals_offline_oadev(hi: int) -> None:
    rng = np.random.default_rng(1)
    fs = 100.0
    n = 12000
    y = rate_record(n, rng)
    m = np.array([1, 2, 3, 5, 8, 13, 40, 100, 333, 1000, 3000, 5999])
    acc = AllanAccumulator(fs, m, 3)
    feed_random(acc, y, rng, hi)
    res = acc.result()
    ref = allan.oadev(y, fs, taus=m / fs)
    assert np.array_equal(res.m, ref.m)
    assert np.array_equal(res.n, ref.n)
    np.testing.assert_allclose(res.dev, ref.dev, rtol=1e-9, atol=0)
    np.testing.assert_allclose(res.tau, m / fs, rtol=1e-15)
    assert res.kind == "oadev" and res.dev.shape == (m.size, 3)


def test_compaction_keeps_the_sums_exact() -> None:
    """A window far longer than the buffer: many compactions and re-centrings."""
    rng = np.random.default_rng(2)
    fs = 50.0
    n = 60000
    y = rate_record(n, rng, bias=5.0)
    m = np.array([1, 2, 7, 30, 100])
    acc = AllanAccumulator(fs, m, 3)
    assert acc._cap < n / 10
    feed_random(acc, y, rng, 3000)
    s, c, ns = acc.sums()
    s_ref, c_ref = allan.oavar_sums(phase(y, fs), m)
    assert np.array_equal(c, c_ref) and ns == n
    np.testing.assert_allclose(s, s_ref, rtol=1e-9)


def test_several_windows_equal_pooled_offline_sums() -> None:
    rng = np.random.default_rng(3)
    fs = 200.0
    n = 30000
    y = rate_record(n, rng)
    y[8000:] += 0.05                                   # a bias step between windows
    segments = [(0, 7000), (7100, 7150), (8000, 21000), (21001, 21003), (22000, 30000)]
    m = np.array([1, 3, 10, 24, 25, 26, 100, 1000, 3000, 4000, 6500, 7000])
    acc = AllanAccumulator(fs, m, 3)
    for a, b in segments:
        feed_random(acc, y[a:b], rng, 700)
        acc.end_window()
    s, c, ns = acc.sums()
    # reference: allan.oavar_sums on each window's own angle, pooled by hand
    s_ref = np.zeros((m.size, 3))
    c_ref = np.zeros(m.size, dtype=np.int64)
    for a, b in segments:
        ok = (b - a + 1 - 2 * m) >= 1
        if ok.any():
            ss, cc = allan.oavar_sums(phase(y[a:b], fs), m[ok])
            s_ref[ok] += ss
            c_ref[ok] += cc
    assert np.array_equal(c, c_ref)
    assert c[-1] == 0 and c[-2] > 0
    assert ns == sum(b - a for a, b in segments)
    np.testing.assert_allclose(s[c > 0], s_ref[c > 0], rtol=1e-9)
    assert np.all(s[c == 0] == 0)
    # the offline helper applies the same rule
    pooled = pooled_oavar(y, fs, m, segments)
    s2, c2, ns2 = pooled.sumsq, pooled.counts, pooled.n_samples
    assert np.array_equal(c2, c_ref) and ns2 == ns
    np.testing.assert_allclose(s2[c > 0], s_ref[c > 0], rtol=1e-9)
    # and so does the result: the same curve, band and noise types
    assert_same_curve(acc.result(), pooled.result(fs, m))
    assert acc.windows == len(segments)
    # the identification sums, field by field (pairs, runs, counts), equal the offline ones
    ref = noise_ident.IdentSums.zeros(m, 3)
    for a, b in segments:
        ref = ref + noise_ident.ident_sums(phase(y[a:b], fs), m)
    for f in noise_ident._FIELDS:
        got, want = getattr(acc._id, f), getattr(ref, f)
        if f.startswith("k"):
            assert np.array_equal(got, want), f
        else:
            np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12 * np.abs(want).max(),
                                       err_msg=f)
    assert ref.kn[m == 1000].item() > 0 and ref.pn.any()


def test_pooled_oavar_single_window_and_1d() -> None:
    rng = np.random.default_rng(4)
    fs = 10.0
    y = rate_record(5000, rng, c=1)[:, 0]
    m = np.array([1, 4, 16, 64, 256])
    pooled = pooled_oavar(y, fs, m, [(0, 5000)])
    assert pooled.sumsq.shape == (5,) and pooled.n_samples == 5000
    ref = allan.oadev(y, fs, taus=m / fs)
    # one window: the pooled path, the live accumulator and oadev give one curve and band
    assert_same_curve(pooled.result(fs, m), ref)
    acc = AllanAccumulator(fs, m, 1)
    acc.add(y)
    assert_same_curve(acc.result(), ref)
    with pytest.raises(ValueError, match="outside"):
        pooled_oavar(y, fs, m, [(0, 6000)])
    y2 = y.copy()
    y2[3] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        pooled_oavar(y2, fs, m, [(0, 10)])
    with pytest.raises(ValueError):
        pooled_oavar(y, fs, [0, 1], [(0, 10)])


def test_large_offset_does_not_cost_precision() -> None:
    """An accelerometer axis at 1 g with mg-level noise: the reference rate keeps x small."""
    rng = np.random.default_rng(5)
    fs = 952.0
    n = 40000
    y = G + 3e-4 * rng.standard_normal((n, 1)) + np.linspace(0, 1e-3, n)[:, None]
    m = np.array([1, 2, 10, 100, 1000, 9000])
    acc = AllanAccumulator(fs, m, 1)
    feed_random(acc, y, rng, 120)
    ref = allan.oadev(y[:, 0], fs, taus=m / fs)
    np.testing.assert_allclose(acc.result().dev, ref.dev, rtol=1e-9)


def test_accumulator_errors() -> None:
    with pytest.raises(ValueError):
        AllanAccumulator(0.0, [1], 3)
    with pytest.raises(ValueError):
        AllanAccumulator(1.0, [0, 1], 3)
    with pytest.raises(ValueError):
        AllanAccumulator(1.0, [1.5], 3)
    with pytest.raises(ValueError):
        AllanAccumulator(1.0, [1], 0)
    acc = AllanAccumulator(10.0, [1, 5], 3)
    with pytest.raises(ValueError, match="shape"):
        acc.add(np.zeros((4, 2)))
    with pytest.raises(ValueError, match="finite"):
        acc.add(np.full((4, 3), np.nan))
    with pytest.raises(ValueError, match="no complete"):
        acc.result()
    acc.add(np.zeros((1, 3)))
    acc.end_window()
    acc.add(np.zeros((1, 3)))
    with pytest.raises(ValueError, match="no complete"):   # 1-sample windows: no term
        acc.result()
    acc.add(np.ones((2, 3)))
    assert acc.result().n.tolist() == [2]
    acc.reset()
    assert acc.n_samples == 0 and acc.sums()[1].sum() == 0


def test_accumulator_memory_is_bounded() -> None:
    rng = np.random.default_rng(6)
    fs = 100.0
    m = m_grid(fs, 20.0, 5)
    acc = AllanAccumulator(fs, m, 3)
    nbytes = acc.nbytes
    chunk = rate_record(2000, rng)
    tracemalloc.start()
    try:
        for _ in range(10):
            acc.add(chunk)
        first, _ = tracemalloc.get_traced_memory()
        for k in range(300):
            acc.add(chunk[: 1 + (k * 37) % 2000])
            if k % 50 == 49:
                acc.end_window()
        last, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert acc.n_samples > 20 * acc._cap          # many compactions
    assert acc.nbytes == nbytes
    assert last - first < 64 * 1024
    assert peak - first < 2 * chunk.nbytes * len(m) + 1_000_000


# ----------------------------------------------------------------------- the analyzer
def record_with_motion(fs: float, rng: np.random.Generator, seconds: float = 80.0):
    n = int(seconds * fs)
    t, gyro, accel = still_imu(n, fs, rng)
    walk(t, gyro, accel, 15.0, 22.0)
    walk(t, gyro, accel, 45.0, 50.0)
    t = t.copy()
    t[int(32 * fs):] += 0.1                            # a gap
    return t, gyro, accel


def feed_analyzer(an: StreamingAnalyzer, t, gyro, accel, rng, hi=200) -> list:
    events = []
    i = 0
    while i < t.shape[0]:
        b = int(rng.integers(1, hi))
        events += an.add(t[i:i + b], gyro[i:i + b], accel[i:i + b])
        i += b
    return events


def test_analyzer_equals_offline_pipeline() -> None:
    rng = np.random.default_rng(7)
    fs = 200.0
    t, gyro, accel = record_with_motion(fs, rng)
    det = DetectorConfig(min_static_s=3.0)
    cfg = StreamingConfig(fs=fs, tau_max_s=8.0, points_per_decade=6, detector=det)
    an = StreamingAnalyzer(cfg)
    events = feed_analyzer(an, t, gyro, accel, rng)
    events += an.flush()
    segs = static_segments(ImuSamples(t, gyro, accel), det, fs=fs)
    # the 0.1 s gap is bridged (lost samples, not a motion): the stop goes on across it, the
    # Allan windows are split there, live and offline alike
    assert len(segs) == 4
    gap = int(32 * fs)
    assert any(b == gap for _, b in segs) and any(a == gap for a, _ in segs)
    stop_segs = [(a, b) for a, b in segs if a != gap]
    stop_segs = [(a, next(b2 for a2, b2 in segs if a2 == gap) if b == gap else b)
                 for a, b in stop_segs]
    stops = [e for e in events if isinstance(e, StopEvent)]
    assert [(e.t_start, e.t_end, e.n) for e in stops] == [
        (t[a], t[b - 1], b - a) for a, b in stop_segs]
    for e, (a, b) in zip(stops, stop_segs):
        np.testing.assert_allclose(e.gyro_mean, gyro[a:b].mean(axis=0), rtol=1e-12)
        np.testing.assert_allclose(e.accel_mean, accel[a:b].mean(axis=0), rtol=1e-12)
    for sensor, data in (("gyro", gyro), ("accel", accel)):
        res = getattr(an, f"{sensor}_result")()
        ref = pooled_oavar(data, fs, an.m, segs).result(fs, an.m)
        assert_same_curve(res, ref)
        assert res.dev.shape == (ref.m.size, 3)
    cnt = an.counters
    assert cnt.accepted == t.shape[0] and cnt.gaps == 1 and cnt.windows == 3
    assert cnt.samples_lost == 20                    # a 0.105 s step at 200 Hz: 20 lost
    assert cnt.static_time_s == pytest.approx(sum(b - a for a, b in segs) / fs)
    assert cnt.rejected_nan == cnt.rejected_duplicate == cnt.rejected_out_of_order == 0
    # one window summary, live and offline: the same pieces, samples and accel mean
    summary = an.window_summary()
    assert summary.count == len(segs)
    assert summary.samples_used == sum(b - a for a, b in segs)
    assert summary.longest_s == pytest.approx(max(b - a for a, b in segs) / fs)
    np.testing.assert_allclose(summary.accel_mean,
                               np.concatenate([accel[a:b] for a, b in segs]).mean(axis=0),
                               rtol=1e-12)


def test_a_long_gap_ends_the_stop_and_short_gaps_never_read_as_motion() -> None:
    """Samples lost every second (a busy host) leave the rig static; a gap longer than the
    bridge (the detector window) ends the stop, as a motion would."""
    rng = np.random.default_rng(9)
    fs = 200.0
    t, gyro, accel = still_imu(int(60 * fs), fs, rng)
    keep = np.ones(t.shape[0], dtype=bool)
    keep[int(fs) // 2::int(fs)] = False              # one sample lost every second
    keep[int(30 * fs):int(32 * fs)] = False          # a 2 s gap: longer than the 1 s bridge
    t, gyro, accel = t[keep], gyro[keep], accel[keep]
    det = DetectorConfig(min_static_s=3.0)
    an = StreamingAnalyzer(StreamingConfig(fs=fs, tau_max_s=4.0, detector=det))
    events = feed_analyzer(an, t, gyro, accel, rng) + an.flush()
    stops = [e for e in events if isinstance(e, StopEvent)]
    assert len(stops) == 2                           # split by the long gap only
    assert stops[0].t_end < 30.0 < 32.0 <= stops[1].t_start
    cnt = an.counters
    assert cnt.gaps == 60 - 2 + 1                    # 58 single losses and the long gap
    assert cnt.samples_lost == int(60 * fs) - t.shape[0] == 58 + 2 * int(fs)
    segs = static_segments(ImuSamples(t, gyro, accel), det, fs=fs)
    assert an.window_summary().count == len(segs) > 50
    res = an.gyro_result()
    ref = pooled_oavar(gyro, fs, an.m, segs).result(fs, an.m)
    assert_same_curve(res, ref)


def test_live_rate_is_the_least_squares_fit_of_every_stamp() -> None:
    """The rate of the curves' taus is fitted over the whole stream, not taken from its first
    samples: a chip whose clock is 0.3 % fast, with stamp jitter and lost samples."""
    rng = np.random.default_rng(10)
    true_fs = 952.0 * 1.003
    n = int(120 * true_fs)
    k = np.arange(n)
    keep = rng.random(n) > 0.002                     # lost samples
    t = 50.0 + k / true_fs + rng.uniform(-0.1, 0.1, n) / true_fs
    gyro = rng.normal(0, 1e-2, (n, 3))
    accel = rng.normal(0, 1e-2, (n, 3)) + [0.0, 0.0, 9.81]
    t, gyro, accel = t[keep], gyro[keep], accel[keep]
    an = StreamingAnalyzer(StreamingConfig(tau_max_s=2.0, detector=DetectorConfig(
        min_static_s=1.0)))
    i = 0
    while i < t.shape[0]:
        an.add(t[i:i + 500], gyro[i:i + 500], accel[i:i + 500])
        i += 500
    assert an.rate_hz == pytest.approx(true_fs, rel=2e-6)
    assert an.gyro_result().fs == an.rate_hz
    assert an.status().fs == an.rate_hz


def test_stop_event_is_a_bias_estimate() -> None:
    rng = np.random.default_rng(8)
    fs = 100.0
    bias = np.array([0.031, -0.017, 0.0042])
    t, gyro, accel = still_imu(3000, fs, rng, gyro_bias=bias)
    walk(t, gyro, accel, 12.0, 15.0)
    an = StreamingAnalyzer(StreamingConfig(fs=fs, tau_max_s=2.0))
    events = feed_analyzer(an, t, gyro, accel, rng)
    stops = [e for e in events if isinstance(e, StopEvent)]
    assert len(stops) == 1                           # the second stop is still open
    assert stops[0].t_end < 12.0
    # per-sample std 0.005 over ~1000 samples: mean within ~1.6e-4 at 1 sigma
    np.testing.assert_allclose(stops[0].gyro_mean, bias, atol=1e-3)
    # the open stop already gives the estimate (a rig that never moves): the same numbers the
    # stop reports when it ends
    now = an.current_stop()
    assert now is not None and now.t_start > 15.0
    np.testing.assert_allclose(now.gyro_mean, bias, atol=1e-3)
    stops2 = an.flush()
    assert len(stops2) == 1 and stops2[0].t_start == now.t_start and stops2[0].n >= now.n
    assert an.current_stop() is None
    assert an.flush() == []


@pytest.mark.parametrize("sigmas", [(None, None), (0.01, 0.05)], ids=["calibrated", "fixed"])
def test_samples_are_held_until_the_minimum_duration(sigmas) -> None:
    rng = np.random.default_rng(9)
    fs = 100.0
    det = DetectorConfig(min_static_s=5.0, window_s=1.0, gyro_sigma=sigmas[0],
                         accel_sigma=sigmas[1])
    an = StreamingAnalyzer(StreamingConfig(fs=fs, tau_max_s=1.0, detector=det))
    t, gyro, accel = still_imu(2000, fs, rng)
    w = det.window_samples(fs)
    # the first full window ends at sample w - 1; a calibrated detector learns its noise scale
    # from that window and tests from the next block (one sample at 100 Hz) on
    first = w - 1 + int(det.calibrated)
    need = first + det.min_samples(fs) + det.trim_samples(fs)    # 699 (700) samples
    an.add(t[:need - 1], gyro[:need - 1], accel[:need - 1])
    assert an.gyro_result() is None and an.counters.static_time_s == 0
    st = an.status()
    assert st.state == "settling" and st.held_samples == need - 1 - first
    an.add(t[need - 1:need], gyro[need - 1:need], accel[need - 1:need])
    assert an.status().state == "static"
    assert an.gyro_accumulator.n_samples == det.min_samples(fs)
    assert an.status().held_samples == det.trim_samples(fs)
    # held samples stay bounded while the window grows
    for i in range(need, 2000, 50):
        an.add(t[i:i + 50], gyro[i:i + 50], accel[i:i + 50])
        assert an.status().held_samples <= det.trim_samples(fs) + 50
    assert an.gyro_result() is not None


def test_bad_samples_are_counted_and_never_raise() -> None:
    rng = np.random.default_rng(10)
    fs = 100.0
    n = 6000
    t, gyro, accel = still_imu(n, fs, rng)
    det = DetectorConfig(min_static_s=2.0)
    cfg = StreamingConfig(fs=fs, tau_max_s=2.0, detector=det, gyro_limit=4.3,
                          accel_limit=39.0)
    clean = StreamingAnalyzer(cfg)
    feed_analyzer(clean, t, gyro, accel, rng)
    n_clean_windows = clean.counters.windows
    assert n_clean_windows == 1
    # corrupt a copy: every kind of bad input
    t2, g2, a2 = t.copy(), gyro.copy(), accel.copy()
    g2[1000] = np.nan
    a2[2000, 0] = np.inf
    t2[2500] = np.nan
    g2[3000, 2] = 4.4                                 # saturated gyro
    a2[3500, 1] = -39.5                               # saturated accel
    t2[4000:] += 0.05                                 # gap of 6 periods
    ins_dup = 4500                                    # duplicated sample (exact copy)
    ins_ooo = 5000                                    # an old sample arriving late
    order = np.concatenate([np.arange(ins_dup + 1), [ins_dup], np.arange(ins_dup + 1, ins_ooo),
                            [ins_ooo - 300], np.arange(ins_ooo, n)])
    t3, g3, a3 = t2[order], g2[order], a2[order]
    an = StreamingAnalyzer(cfg)
    events = feed_analyzer(an, t3, g3, a3, rng)
    cnt = an.counters
    assert cnt.rejected_nan == 3
    assert cnt.saturated == 2
    assert cnt.rejected_duplicate == 1
    assert cnt.rejected_out_of_order == 1
    assert cnt.gaps == 1
    assert cnt.accepted == n - 5
    assert cnt.rate_changes == 0
    stops = [e for e in events if isinstance(e, StopEvent)] + an.flush()
    # the windows end at every bad sample; none contains one. The short gap is bridged: the
    # stop goes on across it, the Allan windows are split there
    bad_t = [t2[999], t2[1000], t[2000], t[2500], t2[3000], t2[3500]]
    for e in stops:
        for tb in bad_t:
            assert not (e.t_start <= tb <= e.t_end) or tb in (t2[999],)
    assert len(stops) == 6
    assert any(e.t_start < t2[3999] and e.t_end >= t2[4000] for e in stops)
    # duplicated / out-of-order samples are dropped without ending the window: the result
    # equals the batch pipeline on the record with them removed
    s = ImuSamples(t2, g2, a2)
    segs = static_segments(s, det, fs=fs, gyro_limit=4.3, accel_limit=39.0)
    assert len(segs) == 7 and any(b == 4000 for _, b in segs)
    merged = [list(segs[0])]
    for a, b in segs[1:]:
        if a == 4000 and merged[-1][1] == 4000:
            merged[-1][1] = b
        else:
            merged.append([a, b])
    assert [(e.t_start, e.t_end, e.n) for e in stops] == [
        (t2[a], t2[b - 1], b - a) for a, b in merged]
    assert_same_curve(an.gyro_result(), pooled_oavar(g2, fs, an.m, segs).result(fs, an.m))
    # garbage in one batch, then good data: still no exception
    an.add(np.full(5, np.nan), np.full((5, 3), np.inf), np.zeros((5, 3)))
    an.add([], np.empty((0, 3)), np.empty((0, 3)))
    an.add(t3[-1] + 0.01, gyro[0], accel[0])             # a single sample, 1-D arrays
    assert an.counters.rejected_nan == 8
    with pytest.raises(ValueError, match="gyro"):
        an.add(np.arange(3.0), np.zeros((2, 3)), np.zeros((3, 3)))


def test_rate_change_resets_with_a_warning() -> None:
    rng = np.random.default_rng(11)
    det = DetectorConfig(min_static_s=2.0, window_s=0.5)
    an = StreamingAnalyzer(StreamingConfig(fs=None, tau_max_s=2.0, detector=det,
                                           rate_check_samples=128))
    t1, g1, a1 = still_imu(4000, 200.0, rng)              # 20 s at 200 Hz
    events = feed_analyzer(an, t1, g1, a1, rng, hi=60)
    assert an.fs == pytest.approx(200.0, rel=1e-9)
    assert an.gyro_result() is not None
    t2, g2, a2 = still_imu(2000, 100.0, rng)              # then 20 s at 100 Hz
    t2 = t2 + t1[-1] + 0.01
    events2 = feed_analyzer(an, t2, g2, a2, rng, hi=60)
    changes = [e for e in events2 if isinstance(e, RateChangeEvent)]
    assert len(changes) == 1
    assert changes[0].old_fs == pytest.approx(200.0)
    assert changes[0].measured_fs == pytest.approx(100.0, rel=0.01)
    assert an.counters.rate_changes == 1
    st = an.status()
    assert any("sample rate changed" in w for w in st.warnings)
    assert an.fs == pytest.approx(100.0, rel=1e-9)
    res = an.gyro_result()
    assert res is not None and res.fs == pytest.approx(100.0)
    # the curve was reset: only samples at the new rate are in it
    assert an.gyro_accumulator.n_samples < 2000
    assert [e for e in events if isinstance(e, RateChangeEvent)] == []


def test_fs_estimated_from_stamps_gives_the_fixed_fs_result() -> None:
    rng = np.random.default_rng(12)
    fs = 200.0
    t, gyro, accel = record_with_motion(fs, rng, seconds=40.0)
    det = DetectorConfig(min_static_s=3.0)
    fixed = StreamingAnalyzer(StreamingConfig(fs=fs, tau_max_s=4.0, detector=det))
    est = StreamingAnalyzer(StreamingConfig(fs=None, tau_max_s=4.0, detector=det))
    assert est.status().state == "estimating_fs" and est.gyro_result() is None
    feed_analyzer(fixed, t, gyro, accel, rng)
    feed_analyzer(est, t, gyro, accel, rng)
    assert est.fs == pytest.approx(fs, rel=1e-9)
    np.testing.assert_allclose(est.gyro_result().dev, fixed.gyro_result().dev, rtol=1e-9)
    np.testing.assert_allclose(est.accel_result().dev, fixed.accel_result().dev, rtol=1e-9)
    ce, cf = est.counters, fixed.counters
    assert ce.static_time_s == pytest.approx(cf.static_time_s, rel=1e-12)
    assert (ce.accepted, ce.gaps, ce.windows) == (cf.accepted, cf.gaps, cf.windows)


def test_reset_and_config_validation() -> None:
    rng = np.random.default_rng(13)
    an = StreamingAnalyzer(StreamingConfig(fs=100.0, tau_max_s=1.0,
                                           detector=DetectorConfig(min_static_s=1.0)))
    t, g, a = still_imu(1000, 100.0, rng)
    an.add(t, g, a)
    assert an.counters.accepted == 1000 and an.gyro_result() is not None
    an.reset()
    assert an.counters.accepted == 0 and an.gyro_result() is None
    an.add(t, g, a)                                   # the same stamps are new after reset
    assert an.counters.accepted == 1000
    assert an.status().memory_bytes == 2 * accumulator_bytes(100.0, 1.0, 3) + 2 * (
        an.gyro_accumulator.nbytes - accumulator_bytes(100.0, 1.0, 3))
    cfg = StreamingConfig(m=[10, 1, 10, 3])
    assert cfg.m == (1, 3, 10)
    for bad in (dict(fs=0.0), dict(m=[0]), dict(tau_max_s=0.0), dict(gyro_limit=-1.0),
                dict(max_gap_factor=0.5), dict(rate_tolerance=2.0), dict(points_per_decade=0)):
        with pytest.raises(ValueError):
            StreamingConfig(**bad)


@pytest.mark.parametrize("odr", [14.9, 59.5, 119.0, 238.0, 476.0, 952.0])
def test_defaults_find_the_still_chip_at_every_odr(odr: float) -> None:
    """The simulated LSM9DS1 read by the real driver: with default settings the analyzer is
    static within 60 s at every output data rate (a fixed 0.01 rad/s scale never was at 952 Hz,
    where the chip's own per-sample noise is about 0.015 rad/s)."""
    from allan_ros.lsm9ds1 import DriverConfig, LSM9DS1Driver, SimulatedLSM9DS1
    from allan_ros.nodes.demo import ACCEL_TRUTH, GYRO_TRUTH

    sim = SimulatedLSM9DS1(gyro_noise=GYRO_TRUTH, accel_noise=ACCEL_TRUTH, seed=3,
                           mag_noise=2e-7)
    driver = LSM9DS1Driver(sim, DriverConfig(odr_hz=odr), clock=lambda: sim.time,
                           sleep=sim.advance)
    an = StreamingAnalyzer(StreamingConfig(tau_max_s=10.0))
    period = min(0.2, 0.8 * 32.0 / odr)
    while sim.time < 60.0 and an.status().state != "static":
        sim.advance(period)
        imu = driver.read().imu
        if len(imu):
            an.add(imu.t, imu.gyro, imu.accel)
    assert an.status().state == "static", odr


# ------------------------------------------------------------------ hostile streams
def test_a_stream_cannot_talk_the_analyzer_into_a_huge_rate() -> None:
    """600 samples stamped 1 us apart first (a 1 MHz 'rate'), then good 100 Hz data: the
    rate out of range is rejected and counted, memory stays under its bound, the good data are
    analysed (before: a 55.9 GiB allocation attempt)."""
    rng = np.random.default_rng(21)
    cfg = StreamingConfig(tau_max_s=5.0, detector=DetectorConfig(min_static_s=1.0))
    an = StreamingAnalyzer(cfg)
    t_bad = 10.0 + np.arange(600) * 1e-6
    g, a = still_imu(600, 100.0, rng)[1:]
    for i in range(0, 600, 50):
        an.add(t_bad[i:i + 50], g[i:i + 50], a[i:i + 50])
    t, gyro, accel = still_imu(3000, 100.0, rng)
    for i in range(0, 3000, 50):
        an.add(11.0 + t[i:i + 50], gyro[i:i + 50], accel[i:i + 50])
        assert an.status().memory_bytes <= cfg.max_memory_bytes
    assert an.fs == pytest.approx(100.0, rel=1e-6)
    assert an.counters.rejected_rate >= 512
    assert any("outside" in w for w in an.status().warnings)
    assert an.gyro_result() is not None


def test_dropped_messages_are_not_a_rate_change() -> None:
    """A 1000 Hz stream losing 7 of 8 messages at random for a while (a burst the transport
    could not keep up with): gaps, not five spurious 'rate changes'."""
    rng = np.random.default_rng(22)
    fs = 1000.0
    t, gyro, accel = still_imu(40000, fs, rng)
    keep = np.ones(t.size, dtype=bool)
    burst = slice(10000, 30000)
    keep[burst] = rng.random(20000) < 1 / 8
    an = StreamingAnalyzer(StreamingConfig(tau_max_s=1.0))
    events = []
    tk, gk, ak = t[keep], gyro[keep], accel[keep]
    for i in range(0, tk.size, 100):
        events += an.add(tk[i:i + 100], gk[i:i + 100], ak[i:i + 100])
    assert an.counters.rate_changes == 0 and an.fs == pytest.approx(fs)
    assert an.counters.gaps > 1000


def test_a_sustained_rate_change_is_still_seen() -> None:
    rng = np.random.default_rng(23)
    t1, g1, a1 = still_imu(4000, 200.0, rng)
    t2, g2, a2 = still_imu(4000, 100.0, rng)
    an = StreamingAnalyzer(StreamingConfig(tau_max_s=1.0))
    events = []
    for t, g, a in ((t1, g1, a1), (t2 + t1[-1] + 0.01, g2, a2)):
        for i in range(0, t.size, 100):
            events += an.add(t[i:i + 100], g[i:i + 100], a[i:i + 100])
    changes = [e for e in events if isinstance(e, RateChangeEvent)]
    assert len(changes) == 1 and changes[0].measured_fs == pytest.approx(100.0, rel=0.01)
    assert an.fs == pytest.approx(100.0, rel=1e-6)


def test_memory_stays_under_its_bound_at_any_rate() -> None:
    """A legitimate 8 kHz stream with tau_max_s = 1000 s would need 2.4 GB: the grid ends at the
    longest tau that fits in max_memory_bytes, with a warning."""
    rng = np.random.default_rng(24)
    fs = 8000.0
    cfg = StreamingConfig(tau_max_s=1000.0, max_memory_bytes=64 * 2**20)
    an = StreamingAnalyzer(cfg)
    t, gyro, accel = still_imu(2000, fs, rng)
    an.add(t, gyro, accel)
    assert an.fs == pytest.approx(fs)
    assert an.status().memory_bytes <= cfg.max_memory_bytes
    assert an.m is not None and an.m[-1] / fs < 1000.0
    assert any("max_memory_bytes" in w for w in an.status().warnings)
    with pytest.raises(ValueError, match="fs_min_hz"):
        StreamingConfig(fs=20000.0)


@pytest.mark.parametrize("ahead_s", [3600.0, 2.0**31 - 1.0])
def test_one_bad_stamp_is_rejected_and_the_stream_goes_on(ahead_s: float) -> None:
    """A single message stamped an hour ahead (or at the 2038 limit) must not become the new
    clock: every later sample would be rejected as out of order."""
    rng = np.random.default_rng(11)
    fs = 200.0
    t, gyro, accel = still_imu(int(40 * fs), fs, rng)
    t = t + 1000.0
    bad = int(20 * fs)
    t2 = t.copy()
    t2[bad] = ahead_s if ahead_s > 1e9 else t[bad] + ahead_s
    an = StreamingAnalyzer(StreamingConfig(fs=fs, tau_max_s=2.0,
                                           detector=DetectorConfig(min_static_s=3.0)))
    feed_analyzer(an, t2, gyro, accel, rng)
    cnt = an.counters
    assert cnt.rejected_stamp_jump == 1
    assert cnt.accepted == t.shape[0] - 1
    assert cnt.rejected_out_of_order == 0
    assert an.status().state == "static"             # analysing again after the bad stamp
    now = an.current_stop()                          # (its last 1 s held back by the trim)
    assert now is not None and now.t_start > t[bad] and now.t_end >= t[-1] - 1.0
    assert an.rate_hz == pytest.approx(fs, rel=1e-9)


def test_a_real_clock_jump_is_followed() -> None:
    rng = np.random.default_rng(12)
    fs = 200.0
    t, gyro, accel = still_imu(int(40 * fs), fs, rng)
    t[int(20 * fs):] += 3600.0                       # the clock really moved on
    an = StreamingAnalyzer(StreamingConfig(fs=fs, tau_max_s=2.0,
                                           detector=DetectorConfig(min_static_s=3.0)))
    stops = [e for e in feed_analyzer(an, t, gyro, accel, rng) if isinstance(e, StopEvent)]
    cnt = an.counters
    assert cnt.rejected_stamp_jump == 0 and cnt.accepted == t.shape[0]
    assert len(stops) == 1 and stops[0].t_end < t[int(20 * fs)]   # the long gap ended it
    assert an.rate_hz == pytest.approx(fs, rel=1e-9)
