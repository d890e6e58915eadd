"""Tests of allan_ros.model.noise_model: the IEEE 952 fit, its intervals, flags and outputs.

Truth comes from allan_ros.model.synth records with known coefficients (or exact model curves);
no expected number is copied from our own output.
"""

from __future__ import annotations

import json
import math
import re
import textwrap

import numpy as np
import pytest
from reference_helpers import direct_oavar

from allan_ros.allan.deviations import oadev
from allan_ros.model.noise_model import (
    TERMS,
    UNITS,
    approx_edf,
    fit_axis,
    fit_result,
    model_avar,
    short_tau_slope,
    slope_readoffs,
)
from allan_ros.model.outputs import axis_fit_to_dict, datasheet_units, discrete_time, kalibr_block
from allan_ros.model.synth import NoiseSpec, gauss_markov_avar, generate
from allan_ros.report.kalibr import KALIBR_KEYS

FLOOR = 2.0 * math.log(2.0) / math.pi




def _coeffs(**kw: float) -> dict[str, float]:
    return {t: kw.get(t, 0.0) for t in TERMS}


# ------------------------------------------------------------------ exact curves


def test_exact_curve_recovers_all_five_terms() -> None:
    truth = _coeffs(quantization=3e-6, white_noise=2e-4, bias_instability=5e-5,
                    random_walk=3e-6, rate_ramp=1e-7)
    fs, n = 100.0, 2_000_000
    m = np.unique(np.round(np.geomspace(1, n // 3, 60)).astype(int))
    tau = m / fs
    avar = model_avar(tau, truth)
    edf = approx_edf(tau, fs, n, np.zeros(tau.size)) * 100.0  # very precise points
    fit = fit_axis(tau, avar, edf, sensor="gyro", fs=fs)
    for name, v in truth.items():
        t = fit.terms[name]
        assert t.identifiable, name
        assert t.value == pytest.approx(v, rel=1e-3), name
        assert t.lo95 <= v <= t.hi95
        assert t.unit == UNITS["gyro"][name]


def test_readoffs_on_pure_curves() -> None:
    tau = np.geomspace(0.01, 1e4, 71)
    n_only = slope_readoffs(tau, model_avar(tau, _coeffs(white_noise=3e-4)))
    assert n_only["white_noise"] == pytest.approx(3e-4, rel=1e-9)
    assert n_only["random_walk"] is None and n_only["rate_ramp"] is None
    k_only = slope_readoffs(tau, model_avar(tau, _coeffs(random_walk=2e-6)))
    assert k_only["random_walk"] == pytest.approx(2e-6, rel=1e-9)
    q_only = slope_readoffs(tau, model_avar(tau, _coeffs(quantization=1e-5)))
    assert q_only["quantization"] == pytest.approx(1e-5, rel=1e-9)
    r_only = slope_readoffs(tau, model_avar(tau, _coeffs(rate_ramp=1e-6)))
    assert r_only["rate_ramp"] == pytest.approx(1e-6, rel=1e-9)
    b_only = slope_readoffs(tau, model_avar(tau, _coeffs(bias_instability=4e-5)))
    assert b_only["bias_instability"] == pytest.approx(4e-5, rel=1e-9)
    # 0.664 is sqrt(2 ln2 / pi); ori-drs/allan_variance_ros would report 0.664 B
    assert math.sqrt(FLOOR) == pytest.approx(0.664, abs=5e-4)


def test_short_tau_slope_of_ideal_curves() -> None:
    tau = np.geomspace(0.01, 100, 41)
    assert short_tau_slope(tau, 1e-6 / tau) == pytest.approx(-0.5, abs=1e-12)
    assert short_tau_slope(tau, 1e-6 * tau) == pytest.approx(0.5, abs=1e-12)


# ------------------------------------------------------------------ synthetic records


def test_white_only_table_ii_slope_and_flags() -> None:
    """Paper Table II: white-noise records give a -0.5 short-tau slope; only N identified."""
    fs, n_dens = 100.0, 1e-3
    slopes = []
    for seed in range(3):
        x = generate(NoiseSpec(white=n_dens), fs, 100_000, axes=1, seed=seed)
        fit = fit_result(oadev(x, fs))[0]
        slopes.append(fit.short_tau_slope)
        n = fit.terms["white_noise"]
        assert n.identifiable
        assert n.value == pytest.approx(n_dens, rel=0.02)
        assert not fit.terms["random_walk"].identifiable
        assert not fit.terms["rate_ramp"].identifiable
        for t in fit.terms.values():  # never a silent zero
            assert t.value > 0 and math.isfinite(t.value)
    assert np.all(np.abs(np.array(slopes) + 0.5) < 0.02), slopes


def test_fit_without_allan_module_edf_from_approximation() -> None:
    """The fit on a curve from the test's own direct estimator, EDF from NIST Table 5."""
    fs = 50.0
    spec = NoiseSpec(white=2e-4, random_walk=2e-5)
    x = generate(spec, fs, 200_000, axes=1, seed=7)[:, 0]
    m = np.unique(np.round(np.geomspace(1, 200_000 // 4, 25)).astype(int))
    avar = direct_oavar(x, fs, m)
    fit = fit_axis(m / fs, avar, None, sensor="accel", n_samples=x.size, fs=fs)
    n = fit.terms["white_noise"]
    k = fit.terms["random_walk"]
    assert n.identifiable and n.value == pytest.approx(2e-4, rel=0.02)
    assert k.identifiable and k.value == pytest.approx(2e-5, rel=0.3)
    assert n.lo95 < n.lo68 < n.value < n.hi68 < n.hi95
    assert n.unit == "m/s^2/sqrt(Hz)" and k.unit == "m/s^3/sqrt(Hz)"


COVERAGE_SPEC = NoiseSpec(white=4.7e-5, bias_instability=5e-5, random_walk=1.28e-5)


def test_coverage_of_95_percent_intervals_over_30_seeds() -> None:
    """N, B, K 95 % intervals contain the truth in >= 90 % of 30 independent records.

    10-minute records at 100 Hz with the white/flicker and flicker/RW crossovers at about 2 s
    and 20 s (octave grid, Greenhall EDF from allan.oadev).
    """
    fs, n = 100.0, 60_000
    truth = {"white_noise": COVERAGE_SPEC.white,
             "bias_instability": COVERAGE_SPEC.bias_instability,
             "random_walk": COVERAGE_SPEC.random_walk}
    hits = {k: 0 for k in truth}
    seeds = range(2000, 2030)
    for seed in seeds:
        x = generate(COVERAGE_SPEC, fs, n, axes=1, seed=seed)
        fit = fit_result(oadev(x, fs))[0]
        for k, v in truth.items():
            t = fit.terms[k]
            assert t.lo95 <= t.lo68 <= t.hi68 <= t.hi95
            hits[k] += t.lo95 <= v <= t.hi95
    cover = {k: h / len(seeds) for k, h in hits.items()}
    assert all(c >= 0.9 for c in cover.values()), cover


def test_three_hour_record_accuracy_median() -> None:
    """3 h at 100 Hz (1.08 M samples): N within 2 %, B and K within 25 % in the median."""
    fs, n = 100.0, 1_080_000
    spec = NoiseSpec(white=5e-5, bias_instability=4e-5, random_walk=5e-6)
    ratios: dict[str, list[float]] = {"white_noise": [], "bias_instability": [],
                                      "random_walk": []}
    truth = {"white_noise": spec.white, "bias_instability": spec.bias_instability,
             "random_walk": spec.random_walk}
    fits = []
    for seed in (31, 32, 33):
        x = generate(spec, fs, n, axes=1, seed=seed)
        fit = fit_result(oadev(x, fs))[0]
        fits.append(fit)
        for k in ratios:
            ratios[k].append(fit.terms[k].value / truth[k])
    med = {k: float(np.median(v)) for k, v in ratios.items()}
    assert abs(med["white_noise"] - 1.0) < 0.02, med
    assert abs(med["bias_instability"] - 1.0) < 0.25, med
    assert abs(med["random_walk"] - 1.0) < 0.25, med
    assert sum(f.terms["random_walk"].identifiable for f in fits) >= 2
    # the record is long enough for N already; advice values are non-negative or None
    for f in fits:
        assert f.record_advice["white_noise"] == 0.0
        assert all(v is None or v >= 0 for v in f.record_advice.values())
        # slope read-offs agree with the fit to within the usual read-off bias
        assert f.readoffs["white_noise"] == pytest.approx(spec.white, rel=0.1)


def test_thirty_second_record_sensible_flags() -> None:
    fs = 100.0
    gyro = generate(NoiseSpec(white=2e-4, bias_instability=5e-5, random_walk=3e-6), fs, 3000,
                    seed=3)
    accel = generate(NoiseSpec(white=2e-3, bias_instability=4e-4, random_walk=4e-5), fs, 3000,
                     seed=4)
    gf = fit_result(oadev(gyro, fs), sensor="gyro")
    af = fit_result(oadev(accel, fs), sensor="accel")
    assert len(gf) == 3 and len(af) == 3
    for fit in gf + af:
        assert fit.terms["white_noise"].identifiable
        assert not fit.terms["random_walk"].identifiable
        for t in fit.terms.values():
            vals = (t.value, t.lo68, t.hi68, t.lo95, t.hi95)
            assert all(math.isfinite(v) for v in vals), t
            assert t.value > 0
        k_more = fit.record_advice["random_walk"]
        assert k_more is None or k_more > 0
        json.dumps(axis_fit_to_dict(fit), allow_nan=False)
    kb = kalibr_block(gf, af, fs)
    for key in ("accelerometer_noise_density", "accelerometer_random_walk",
                "gyroscope_noise_density", "gyroscope_random_walk"):
        assert kb[key] > 0 and math.isfinite(kb[key])
    assert any("gyroscope_random_walk" in note and "upper bound" in note
               for note in kb["notes"])


# ------------------------------------------------------------------ outputs


def _fit_3axes(seed: int, spec: NoiseSpec, sensor: str, n: int = 60_000) -> list:
    x = generate(spec, 100.0, n, seed=seed)
    return fit_result(oadev(x, 100.0), sensor=sensor)


def test_kalibr_block_max_and_mean() -> None:
    specs = [NoiseSpec(white=1e-4), NoiseSpec(white=2e-4), NoiseSpec(white=4e-4)]
    x = generate(specs, 100.0, 60_000, axes=3, seed=9)
    gf = fit_result(oadev(x, 100.0), sensor="gyro")
    af = _fit_3axes(10, NoiseSpec(white=1e-3, random_walk=1e-4), "accel")
    kmax = kalibr_block(gf, af, 100.0, rostopic="/imu", mode="max")
    kmean = kalibr_block(gf, af, 100.0, mode="mean")
    assert kmax["gyroscope_noise_density"] == pytest.approx(4e-4, rel=0.03)
    assert kmean["gyroscope_noise_density"] == pytest.approx(7e-4 / 3, rel=0.03)
    assert kmax["rostopic"] == "/imu" and kmax["update_rate"] == 100.0
    # update_rate to the ppm the stamps support, not a fit's float noise
    assert kalibr_block(gf, af, 10.000000000009095)["update_rate"] == 10.0
    assert kalibr_block(gf, af, 9.862000011794645)["update_rate"] == 9.862
    assert set(KALIBR_KEYS) >= {k for k in kmax if k not in ("notes", "status")}
    with pytest.raises(ValueError):
        kalibr_block(gf, af, 100.0, mode="median")
    with pytest.raises(ValueError):
        kalibr_block(gf, [], 100.0)


def _exact_fit(**kw: float) -> object:
    fs, n = 100.0, 2_000_000
    m = np.unique(np.round(np.geomspace(1, n // 3, 60)).astype(int))
    tau = m / fs
    edf = approx_edf(tau, fs, n, np.zeros(tau.size)) * 100.0  # very precise points
    return fit_axis(tau, model_avar(tau, _coeffs(**kw)), edf, sensor="gyro", fs=fs)


def test_discrete_time_and_gauss_markov_equivalent() -> None:
    fs = 100.0
    fit = _exact_fit(white_noise=2e-4, bias_instability=5e-5, random_walk=1e-5)
    assert fit.terms["bias_instability"].identifiable and fit.terms["random_walk"].identifiable
    dt = discrete_time(fit, fs)
    n = fit.terms["white_noise"].value
    k = fit.terms["random_walk"].value
    b = fit.terms["bias_instability"]
    assert dt["white_noise_variance_per_sample"] == pytest.approx(n**2 * fs, rel=1e-12)
    assert dt["bias_random_walk_variance_per_step"] == pytest.approx(k**2 / fs, rel=1e-12)
    # the GM process peaks exactly at the flicker floor, at the tau of the curve minimum
    assert dt["gauss_markov_identifiable"] and dt["gauss_markov_source"] == "B/K crossing"
    assert not fit.gauss_markov.identifiable
    sigma, t_gm = dt["gauss_markov_sigma"], dt["gauss_markov_tau_s"]
    assert dt["gauss_markov_sigma_lo95"] <= sigma <= dt["gauss_markov_sigma_hi95"]
    # T's bounds from N's and K's (tau_b = sqrt(3) N / K where they cross)
    assert t_gm == pytest.approx(math.sqrt(3.0) * n / k / 1.893, rel=0.02)
    assert dt["gauss_markov_tau_s_lo95"] < t_gm < dt["gauss_markov_tau_s_hi95"]
    tau = np.geomspace(t_gm / 100, t_gm * 100, 20001)
    gm = gauss_markov_avar(tau, sigma, t_gm)
    i = int(np.argmax(gm))
    assert gm[i] == pytest.approx(FLOOR * b.value**2, rel=1e-3)
    assert tau[i] == pytest.approx(fit.tau_b, rel=0.01)
    phi = dt["gauss_markov_phi"]
    assert dt["gauss_markov_variance_per_step"] == pytest.approx(sigma**2 * (1 - phi**2))
    json.dumps(dt, allow_nan=False)


def test_gauss_markov_values_only_where_the_data_determine_them() -> None:
    # flicker floor but no random walk: the curve's minimum is the end of the record, so a
    # correlation time would only measure the record length (the 837 s of any 1 h record)
    fit = _exact_fit(white_noise=2e-4, bias_instability=5e-5)
    assert fit.terms["bias_instability"].identifiable
    assert not fit.terms["random_walk"].identifiable
    dt = discrete_time(fit, 100.0)
    assert not dt["gauss_markov_identifiable"]
    for key in ("gauss_markov_sigma", "gauss_markov_tau_s", "gauss_markov_phi",
                "gauss_markov_variance_per_step"):
        assert dt[key] is None, key
    assert "random walk" in dt["gauss_markov_note"] and "record" in dt["gauss_markov_note"]
    assert dt["white_noise_variance_per_sample"] == pytest.approx(
        fit.terms["white_noise"].value ** 2 * 100.0)


def test_axis_fit_to_dict_and_datasheet_units() -> None:
    deg = math.pi / 180.0
    spec = NoiseSpec(white=0.5 * deg / 60.0, bias_instability=10.0 * deg / 3600.0)
    fit = _fit_3axes(13, spec, "gyro", n=120_000)[0]
    d = axis_fit_to_dict(fit, "gyro")
    text = json.dumps(d, allow_nan=False)
    assert "rad/s/sqrt(Hz)" in text
    for name in TERMS:
        term = d["terms"][name]
        assert set(term) >= {"value", "lo68", "hi68", "lo95", "hi95", "unit", "identifiable",
                             "method"}
    ds = datasheet_units(fit, "gyro")
    # deg/sqrt(h) and deg/h of the fitted values, converted back by hand
    assert ds["white_noise"]["deg/sqrt(h)"] == pytest.approx(
        fit.terms["white_noise"].value / deg * 60.0, rel=1e-12)
    assert ds["white_noise"]["deg/sqrt(h)"] == pytest.approx(0.5, rel=0.03)
    assert ds["bias_instability"]["deg/h"] == pytest.approx(10.0, rel=0.3)
    accel = NoiseSpec(white=100e-6 * 9.80665)  # 100 ug/sqrt(Hz)
    af = _fit_3axes(14, accel, "accel")[0]
    assert datasheet_units(af, "accel")["white_noise"]["ug/sqrt(Hz)"] == pytest.approx(
        100.0, rel=0.03)
    assert any(re.match(r"(record .* more for [QNBKR])|([QNBKR]: )", s)
               for s in d["record_advice_text"])


def test_docstring_example_runs(capsys: pytest.CaptureFixture[str]) -> None:
    import allan_ros.model.noise_model as nm

    doc = nm.__doc__ or ""
    code = doc.split('python -c "', 1)[1].split('"\n', 1)[0]
    exec(compile(textwrap.dedent(code), "noise_model-docstring", "exec"), {})
    out = capsys.readouterr().out
    assert "gyroscope_noise_density" in out and "Term(" in out


def test_bad_arguments() -> None:
    tau = np.array([0.1, 1.0, 10.0])
    with pytest.raises(ValueError):
        fit_axis(tau, np.ones(2), None, n_samples=100, fs=10.0)
    with pytest.raises(ValueError):
        fit_axis(tau, np.ones(3), None)  # no EDF and no record size
    with pytest.raises(ValueError):
        fit_axis(tau, np.ones(3), np.ones(3), sensor="magnetometer")
    with pytest.raises(ValueError):
        discrete_time(fit_axis(tau, 1e-6 / tau, np.full(3, 50.0)), 0.0)
    # unusable points are dropped, an empty curve gives flagged NaN terms, not an exception
    empty = fit_axis(tau, np.full(3, np.nan), np.ones(3))
    assert not any(t.identifiable for t in empty.terms.values())
    json.dumps(axis_fit_to_dict(empty), allow_nan=False)


def test_fit_axis_with_explicit_edf_needs_no_rate() -> None:
    """A curve with its own EDF fits without fs / n_samples given."""
    from allan_ros.model.noise_model import fit_axis

    tau = np.geomspace(0.01, 100.0, 40)
    avar = (1e-3) ** 2 / tau
    fit = fit_axis(tau, avar, np.full(tau.size, 200.0), sensor="gyro")
    assert fit.terms["white_noise"].value == pytest.approx(1e-3, rel=1e-3)


def test_readoffs_ignore_a_noisy_drop_at_the_long_end() -> None:
    """A -1 slope in the last few (few-term) points is not quantization; N is still read."""
    from allan_ros.model.noise_model import slope_readoffs

    tau = np.geomspace(0.01, 1000.0, 51)
    adev = 1e-3 / np.sqrt(tau) + 1e-4
    adev[-4:] = adev[-5] * (tau[-5] / tau[-4:])  # the last points fall like 1/tau
    r = slope_readoffs(tau, adev**2)
    assert r["quantization"] is None
    assert r["white_noise"] == pytest.approx(1e-3, rel=0.15)


def test_pooled_results_carry_their_sample_count_to_the_fit() -> None:
    """oadev_from_sums keeps n_samples (all windows), and fit_result uses it."""
    from allan_ros.allan.deviations import oadev, oadev_from_sums
    from allan_ros.model.noise_model import _n_samples_of

    rng = np.random.default_rng(3)
    y = rng.standard_normal(5000)
    r = oadev(y, 10.0, taus="octave")
    assert r.n_samples == 5000 == _n_samples_of(r)
    pooled = oadev_from_sums(10.0, [1, 2], [10.0, 20.0], [4000, 3996], n_samples=4002,
                             alpha=0)
    assert _n_samples_of(pooled) == 4002


def test_every_m_curve_is_thinned_for_the_fit() -> None:
    """taus='all' curves (every m): the fit uses at most FIT_MAX_POINTS log-spaced points (its
    k x k correlation matrix of 100 k points would need 80 GB) and gives the same terms as
    the fit of a dense log grid of the same curve."""
    from allan_ros.allan.fast import oavar_sums_fast
    from allan_ros.model.noise_model import FIT_MAX_POINTS

    fs = 50.0
    spec = NoiseSpec(white=2e-4, random_walk=2e-5)
    x = generate(spec, fs, 200_000, axes=1, seed=7)[:, 0]
    theta = np.concatenate([[0.0], np.cumsum(x) / fs])
    m = np.arange(1, (theta.size - 1) // 2 + 1)
    sums, count = oavar_sums_fast(theta, m)
    tau = m / fs
    avar = sums / (2.0 * tau**2 * count)
    fit = fit_axis(tau, avar, None, sensor="accel", n_samples=x.size, fs=fs)
    assert fit.points <= FIT_MAX_POINTS < m.size
    n = fit.terms["white_noise"]
    k = fit.terms["random_walk"]
    assert n.identifiable and n.value == pytest.approx(2e-4, rel=0.02)
    assert k.identifiable and k.value == pytest.approx(2e-5, rel=0.3)
    sel = np.unique(np.round(np.geomspace(1, m[-1], 300)).astype(int)) - 1
    ref = fit_axis(tau[sel], avar[sel], None, sensor="accel", n_samples=x.size, fs=fs)
    assert n.value == pytest.approx(ref.terms["white_noise"].value, rel=0.01)


def test_goodness_of_fit_flags_a_curve_that_is_not_the_model() -> None:
    fs, n = 100.0, 360_000
    m = np.unique(np.round(np.geomspace(1, n // 4, 45)).astype(int))
    tau = m / fs
    edf = approx_edf(tau, fs, n, np.full(tau.size, -1.0))
    # the five-term model itself: ok, deviance near its dof
    good = fit_axis(tau, model_avar(tau, _coeffs(white_noise=5e-4, random_walk=2e-6)), edf,
                    fs=fs, n_samples=n)
    assert good.gof is not None and good.gof.status == "ok"
    assert good.gof.chi2_per_dof < 1.0 and good.gof.scale == 1.0
    assert good.gof.tau_min_s == tau[0] and good.gof.tau_max_s == tau[-1]
    # white noise with a narrow bump at 3 s (a resonance; a Gauss-Markov hump, a decade and
    # a half wide, is a term of the model now: test_noise_gm.py): the model cannot follow it
    hump = 5e-4**2 / tau * (1.0 + 4.0 * np.exp(-0.5 * (np.log(tau / 3.0) / 0.15) ** 2))
    bad = fit_axis(tau, hump, edf, fs=fs, n_samples=n)
    assert bad.gof is not None and bad.gof.status == "misfit" and bad.gof.p_value < 0.01
    assert bad.gof.scale == pytest.approx(bad.gof.chi2_per_dof) and bad.gof.scale > 1.0
    # a misfit widens the intervals by its scale, and the report says so
    assert "misfit scale" in bad.terms["white_noise"].method
    d = axis_fit_to_dict(bad, "gyro")["fit"]
    assert d["status"] == "misfit" and d["chi2_per_dof"] > 1 and 0 <= d["p_value"] < 0.01
    assert set(d) >= {"deviance", "dof", "chi2_per_dof", "p_value", "status", "tau_min_s",
                      "tau_max_s", "interval_scale"}
    json.dumps(d, allow_nan=False)
    from allan_ros.offline.summary import summary_row
    from allan_ros.report.write import fit_misfits
    report = {"sensors": {"gyro": {"axes": {"x": {"fit": d, "terms": {
        "bias_instability": {"value": None, "identifiable": False}}}}}}}
    lines = fit_misfits(report)
    assert len(lines) == 1 and lines[0].startswith("gyro x: noise model misfit")
    assert summary_row(report, "in.mcap", "/imu")["status"] == "misfit: gyro x"


def test_plotted_model_is_the_fitted_curve_even_where_terms_are_bounds() -> None:
    # the dotted model line is the ML fit (every term at its estimate); an upper bound is not
    # part of the curve, and dropping an unidentified estimate would draw a line below the data
    from allan_ros.report.model_curve import fitted_avar as plot_model

    fit = _exact_fit(white_noise=2e-4, random_walk=1e-5)
    d = axis_fit_to_dict(fit, "gyro")["terms"]
    tau = np.geomspace(0.01, 1e4, 30)
    want = model_avar(tau, {n: fit.terms[n].estimate for n in TERMS})
    np.testing.assert_allclose(plot_model(d, tau), want, rtol=1e-12)
    d["random_walk"] = {"value": 9.0, "estimate": 0.0, "identifiable": False}
    assert np.all(plot_model(d, tau) < want * 1.0000001)       # the bound is not drawn
    old = {"white_noise": {"value": 2e-4, "identifiable": True},
           "random_walk": {"value": 1e-5, "identifiable": False}}   # reports before estimates
    np.testing.assert_allclose(plot_model(old, tau), (2e-4) ** 2 / tau)


def test_a_misfit_says_where_the_curve_leaves_the_model() -> None:
    """fit_misfits names the tau span where the curve departs most from the fitted model, on
    which side, and what lies there (a hump in the middle, a skirt at the start)."""
    from allan_ros.report.write import fit_misfits

    tau = np.geomspace(0.01, 1000.0, 41)
    n = 1e-3
    dev = n / np.sqrt(tau)
    hump = (tau > 1.0) & (tau < 10.0)
    dev = np.where(hump, dev * 1.3, dev)
    axis = {"curve": {"tau": tau.tolist(), "dev": dev.tolist(), "edf": [200.0] * tau.size},
            "terms": {"white_noise": {"value": n, "estimate": n, "identifiable": True}},
            "fit": {"status": "misfit", "chi2_per_dof": 9.0, "p_value": 1e-6,
                    "interval_scale": 9.0, "tau_min_s": 0.01, "tau_max_s": None}}
    line = fit_misfits({"sensors": {"gyro": {"axes": {"x": axis}}}})[0]
    assert "the curve lies 30 % above the model at 1.33-7.5 s" in line, line
    assert "hump" in line
    skirt = np.where(tau < 0.05, dev * 0.8, dev)
    axis["curve"]["dev"] = np.where(hump, dev / 1.3, skirt).tolist()
    line = fit_misfits({"sensors": {"gyro": {"axes": {"x": axis}}}})[0]
    assert "20 % below the model at 0.01-0.0422 s (a filter's skirt" in line, line
