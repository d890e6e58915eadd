"""The Gauss-Markov term: its Allan variance formula, and the fit that enters it."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.signal import lfilter

from allan_ros.allan.deviations import oadev
from allan_ros.model.fit import approx_edf
from allan_ros.model.gm_sinusoid import GM_PEAK_ADEV, GM_PEAK_TAU, gm_avar, gm_dlogt, gm_slope
from allan_ros.model.noise_model import fit_axis
from allan_ros.model.outputs import axis_fit_to_dict, discrete_time, kalibr_block
from allan_ros.model.synth import gauss_markov_avar


def _ar1_avar(m: int, a: float, sigma: float) -> float:
    """Exact Allan variance of the sampled AR(1) (autocovariance sigma^2 a^|l|) at factor m:
    Var(mean of m) less the covariance of two adjacent means."""
    lag = np.arange(-(m - 1), m)
    w = m - np.abs(lag)
    var = float((w * a ** np.abs(lag)).sum()) / m**2
    cov = float((w * a ** np.abs(lag + m)).sum()) / m**2
    return sigma**2 * (var - cov)


def test_formula_is_the_sampled_process_in_the_continuous_limit() -> None:
    fs, corr_time, sigma = 100.0, 2.0, 1.5
    a = math.exp(-1.0 / (fs * corr_time))
    rel = [abs(_ar1_avar(m, a, sigma) / gm_avar(np.array([m / fs]), sigma, corr_time)[0] - 1)
           for m in (10, 100, 1000, 3000)]
    # point samples differ from the continuous process only where tau ~ the sample interval
    assert rel[0] < 0.01 and max(rel[1:]) < 1e-4


def test_formula_limits_peak_and_the_synth_closed_form() -> None:
    tau = np.geomspace(1e-4, 1e5, 200)
    np.testing.assert_allclose(gm_avar(tau, 2.0, 3.0), gauss_markov_avar(tau, 2.0, 3.0),
                               rtol=1e-9)
    # tau << T: rate random walk K^2 tau/3, K^2 = 2 sigma^2/T; tau >> T: white, N^2 = 2 s^2 T
    assert gm_avar(np.array([1e-5]), 2.0, 3.0)[0] == pytest.approx(2 * 4.0 / 3.0 * 1e-5 / 3.0,
                                                                   rel=1e-5)
    assert gm_avar(np.array([1e6]), 2.0, 3.0)[0] == pytest.approx(2 * 4.0 * 3.0 / 1e6,
                                                                  rel=1e-5)
    x = np.geomspace(0.5, 5.0, 200_001)
    y = gm_avar(x, 1.0, 1.0)
    i = int(np.argmax(y))
    assert x[i] == pytest.approx(GM_PEAK_TAU, rel=1e-4)
    assert math.sqrt(y[i]) == pytest.approx(GM_PEAK_ADEV, rel=1e-5)
    s = gm_slope(np.array([1e-3, GM_PEAK_TAU, 1e4]), 1.0)
    np.testing.assert_allclose(s, [1.0, 0.0, -1.0], atol=2e-3)
    h = 1e-3
    num = (gm_avar(tau, 1.0, 3.0 * math.exp(h)) - gm_avar(tau, 1.0, 3.0 * math.exp(-h))) / (2 * h)
    np.testing.assert_allclose(gm_dlogt(tau, 3.0), num, rtol=1e-5, atol=1e-12)


def test_formula_against_simulated_records() -> None:
    # an AR(1) generator of its own (not the package's): 8 records of 2^18 samples
    fs, corr_time, sigma = 100.0, 1.0, 0.3
    a = math.exp(-1.0 / (fs * corr_time))
    rng = np.random.default_rng(5)
    n, k = 1 << 18, 8
    w = sigma * math.sqrt(1 - a * a) * rng.standard_normal((n, k))
    w[0] = sigma * rng.standard_normal(k)
    y = lfilter([1.0], [1.0, -a], w, axis=0)
    res = oadev(y, fs, taus=4)
    tau = np.asarray(res.tau)
    keep = (tau >= 0.1) & (tau <= 100.0)
    mean = (np.asarray(res.dev) ** 2).mean(axis=1)[keep]
    edf = np.asarray(res.edf).sum(axis=1)[keep]     # the records are independent
    want = gm_avar(tau[keep], sigma, corr_time)
    z = (mean / want - 1.0) / np.sqrt(2.0 / edf)
    assert np.all(np.abs(z) < 4.0), z


def _curve(fs: float, n: int, white: float, sigma: float, corr_time: float):
    m = np.unique(np.round(np.geomspace(1, n // 4, 60)).astype(int))
    tau = m / fs
    avar = white**2 / tau + (gm_avar(tau, sigma, corr_time) if sigma else 0.0)
    return tau, avar, approx_edf(tau, fs, n, np.full(tau.size, -1.0))


def test_fit_identifies_a_gauss_markov_hump_and_not_the_b_k_it_mimics() -> None:
    fs, n = 100.0, 360_000
    tau, avar, edf = _curve(fs, n, 5e-4, 2e-3, 20.0)
    fit = fit_axis(tau, avar, edf, fs=fs, n_samples=n)
    gm = fit.gauss_markov
    assert gm is not None and gm.identifiable and gm.statistic >= gm.threshold
    assert gm.sigma.value == pytest.approx(2e-3, rel=0.01)
    assert gm.corr_time.value == pytest.approx(20.0, rel=0.02)
    assert gm.sigma.lo95 < gm.sigma.lo68 < 2e-3 < gm.sigma.hi68 < gm.sigma.hi95
    assert gm.corr_time.lo95 < 20.0 < gm.corr_time.hi95 < math.inf
    assert fit.gof is not None and fit.gof.status == "ok"
    assert not fit.terms["bias_instability"].identifiable
    assert not fit.terms["random_walk"].identifiable
    assert fit.terms["white_noise"].value == pytest.approx(5e-4, rel=0.01)
    d = axis_fit_to_dict(fit, "gyro")
    g = d["terms"]["gauss_markov"]
    assert g["identifiable"] and g["unit"] == "rad/s"
    assert g["correlation_time_s"]["value"] == pytest.approx(gm.corr_time.value)
    json.dumps(d, allow_nan=False)
    # a filter's values come from the term, not from the grid
    dt = discrete_time(fit, fs)
    assert dt["gauss_markov_source"] == "gauss_markov term"
    assert dt["gauss_markov_sigma"] == pytest.approx(gm.sigma.value)
    assert dt["gauss_markov_tau_s"] == pytest.approx(gm.corr_time.value)
    assert (dt["gauss_markov_tau_s_lo95"] <= dt["gauss_markov_tau_s"]
            <= dt["gauss_markov_tau_s_hi95"])
    assert dt["gauss_markov_phi"] == pytest.approx(math.exp(-1.0 / (fs * gm.corr_time.value)))
    notes = kalibr_block([fit], [fit], fs)["notes"]
    assert any("Gauss-Markov bias" in s for s in notes)


def test_white_noise_gets_no_gauss_markov_term() -> None:
    fs, n = 100.0, 180_000
    tau, avar, edf = _curve(fs, n, 1e-3, 0.0, 1.0)
    fit = fit_axis(tau, avar, edf, fs=fs, n_samples=n)
    gm = fit.gauss_markov
    assert gm is not None and not gm.identifiable and gm.statistic < gm.threshold
    assert math.isnan(gm.sigma.value) and "not in the model" in gm.method
    g = axis_fit_to_dict(fit, "gyro")["terms"]["gauss_markov"]
    assert g["value"] is None and not g["identifiable"]
    dt = discrete_time(fit, fs)
    assert dt["gauss_markov_source"] is None and dt["gauss_markov_tau_s"] is None
    assert "not determined" in dt["gauss_markov_note"]


def test_sinusoid_formula_against_a_generated_record() -> None:
    from allan_ros.model.gm_sinusoid import SINE_PEAK_TAU, sine_avar

    fs, amp, f0 = 100.0, 0.2, 0.7
    t = np.arange(1 << 17) / fs
    y = amp * np.sin(2 * math.pi * f0 * t + 0.3)[:, None]
    res = oadev(y, fs, taus=8)
    tau = np.asarray(res.tau)
    keep = tau < 20.0                       # many periods per estimate
    want = sine_avar(tau[keep], amp, f0)
    got = np.asarray(res.dev)[keep, 0] ** 2
    big = want > 1e-3 * amp**2              # away from the zeros at tau = k / f0
    np.testing.assert_allclose(got[big], want[big], rtol=0.02)
    x = np.geomspace(0.2, 0.6, 400_001)
    assert x[int(np.argmax(sine_avar(x, 1.0, 1.0)))] == pytest.approx(SINE_PEAK_TAU, rel=1e-4)


def test_fit_identifies_a_sinusoid_and_white_noise_gets_none() -> None:
    from allan_ros.model.gm_sinusoid import sine_avar

    fs, n = 100.0, 180_000
    tau, avar, edf = _curve(fs, n, 1e-3, 0.0, 1.0)
    sine = fit_axis(tau, avar + sine_avar(tau, 1e-3, 0.5), edf, fs=fs, n_samples=n)
    s = sine.sinusoid
    assert s is not None and s.identifiable and s.statistic >= s.threshold
    assert s.amplitude.value == pytest.approx(1e-3, rel=0.01)
    assert s.frequency.value == pytest.approx(0.5, rel=0.01)
    assert s.amplitude.lo95 < 1e-3 < s.amplitude.hi95
    assert s.frequency.lo95 < 0.5 < s.frequency.hi95
    assert not sine.gauss_markov.identifiable
    assert not sine.terms["quantization"].identifiable
    d = axis_fit_to_dict(sine, "gyro")["terms"]["sinusoid"]
    assert d["identifiable"] and d["frequency_hz"]["unit"] == "Hz"
    json.dumps(d, allow_nan=False)
    assert any("sinusoidal rate" in x for x in kalibr_block([sine], [sine], fs)["notes"])
    white = fit_axis(tau, avar, edf, fs=fs, n_samples=n)
    assert not white.sinusoid.identifiable and "not in the model" in white.sinusoid.method
    assert axis_fit_to_dict(white, "gyro")["terms"]["sinusoid"]["value"] is None


def test_a_short_filtered_record_keeps_its_white_noise_out_of_a_gauss_markov_term() -> None:
    """The live rig's case: the simulated LSM9DS1 at 238 Hz (gyro through LPF1, 76 Hz), an
    analyzer told no cutoff, a few seconds of record fitted to 1 s. The filtered start must not
    be taken for a Gauss-Markov hump or a sinusoid that carries the white noise (it was, on 3
    of 36 axes, with N 0.36x the truth, while a hump's peak could lie right at the curve's
    start)."""
    from allan_ros.lsm9ds1 import DriverConfig, LSM9DS1Driver, SimulatedLSM9DS1
    from allan_ros.model.synth import NoiseSpec
    from allan_ros.pipeline.analysis import AnalysisConfig, build_report
    from allan_ros.pipeline.segments import DetectorConfig
    from allan_ros.pipeline.streaming import StreamingAnalyzer
    from allan_ros.pipeline.streaming_types import StreamingConfig

    bad = []
    for seed in range(12):
        sim = SimulatedLSM9DS1(gyro_noise=NoiseSpec(white=5e-4, bias_instability=5e-5,
                                                    random_walk=2e-6, bias=0.01),
                               accel_noise=NoiseSpec(white=2e-3), seed=seed)
        drv = LSM9DS1Driver(sim, DriverConfig(odr_hz=238.0), clock=lambda s=sim: s.time,
                            sleep=sim.advance)
        drv.start()
        an = StreamingAnalyzer(StreamingConfig(tau_max_s=1.0, detector=DetectorConfig(
            min_static_s=1.0, window_s=0.25)))
        while sim.time < 8.0 + seed % 5:
            sim.advance(0.05)
            r = drv.read()
            if len(r.imu):
                an.add(r.imu.t, r.imu.gyro, r.imu.accel)
        an.flush()
        gyro, accel = an.gyro_result(), an.accel_result()
        assert gyro is not None and accel is not None
        rep = build_report({"gyro": gyro, "accel": accel}, config=AnalysisConfig())
        for axis, ax in rep["sensors"]["gyro"]["axes"].items():
            t = ax["terms"]
            n = t["white_noise"]["value"]
            if (t["gauss_markov"]["identifiable"] or t["sinusoid"]["identifiable"]
                    or not 0.7 < n / 5e-4 < 1.3):
                bad.append((seed, axis, n))
    assert not bad, bad
