"""Tests of model.synth: the Allan signature of every IEEE 952 term, streaming continuity.

The Allan variance here is a direct overlapping estimator written in this file (NIST SP 1065
eq. for the overlapping AVAR from phase data), independent of allan_ros.allan.deviations.
"""

from __future__ import annotations

import numpy as np
import pytest
from reference_helpers import direct_oavar as oavar

from allan_ros.model.synth import (
    NoiseGenerator,
    NoiseSpec,
    default_bias_band,
    flicker_components,
    gauss_markov_avar,
    generate,
    spec_avar,
)

FLOOR = 2.0 * np.log(2.0) / np.pi




def test_streaming_equals_batch_all_terms() -> None:
    spec = NoiseSpec(white=1e-3, bias_instability=2e-5, random_walk=1e-6, rate_ramp=1e-7,
                     quantization=1e-5, bias=0.01, temp_coeff=1e-4)
    x = generate(spec, 100.0, 5000, seed=42)
    g = NoiseGenerator(spec, 100.0, seed=42)
    parts = [g.next(1), g.next(0), g.next(999), g.next(3), g.next(3997)]
    y = np.vstack(parts)
    assert x.shape == (5000, 3)
    assert np.array_equal(x, y)
    assert g.samples_generated == 5000


def test_seed_reproducible_and_axes_independent() -> None:
    spec = NoiseSpec(white=1.0)
    a = generate(spec, 10.0, 2000, axes=2, seed=1)
    b = generate(spec, 10.0, 2000, axes=2, seed=1)
    c = generate(spec, 10.0, 2000, axes=2, seed=2)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    assert abs(np.corrcoef(a[:, 0], a[:, 1])[0, 1]) < 0.1


def test_white_noise_sigma_and_avar() -> None:
    fs, n_dens = 200.0, 2e-3
    x = generate(NoiseSpec(white=n_dens), fs, 400_000, axes=1, seed=3)[:, 0]
    assert np.std(x) == pytest.approx(n_dens * np.sqrt(fs), rel=0.01)
    m = np.array([1, 10, 100, 1000])
    ratio = oavar(x, fs, m) / (n_dens**2 / (m / fs))
    # EDF of white FM overlapping AVAR at m=1000, N=4e5 is ~ 5e2: 3 sigma ~ 20 %
    assert np.all(np.abs(ratio - 1.0) < 0.2), ratio


def test_quantization_avar_is_3q2_over_tau2() -> None:
    fs, q = 100.0, 1e-4
    x = generate(NoiseSpec(quantization=q), fs, 200_000, axes=1, seed=4)[:, 0]
    m = np.array([1, 3, 10, 100, 1000])
    ratio = oavar(x, fs, m) / (3.0 * q**2 / (m / fs) ** 2)
    assert np.all(np.abs(ratio - 1.0) < 0.05), ratio
    # the integrated angle is white noise of sigma Q (up to the q_{-1} offset)
    angle = np.cumsum(x) / fs
    assert np.std(angle) == pytest.approx(q, rel=0.02)


def test_rate_random_walk_avar() -> None:
    fs, k = 10.0, 1e-3
    m = np.array([10, 30, 100, 300])
    ratios = []
    for seed in range(20):
        x = generate(NoiseSpec(random_walk=k), fs, 30_000, axes=1, seed=seed)[:, 0]
        ratios.append(oavar(x, fs, m) / (k**2 * (m / fs) / 3.0))
    med = np.median(np.array(ratios), axis=0)
    # increments: sigma K/sqrt(fs)
    x = generate(NoiseSpec(random_walk=k), fs, 10_000, axes=1, seed=99)[:, 0]
    assert np.std(np.diff(x)) == pytest.approx(k / np.sqrt(fs), rel=0.05)
    assert np.all(np.abs(med - 1.0) < 0.25), med


def test_rate_ramp_exact() -> None:
    fs, r = 50.0, 1e-3
    x = generate(NoiseSpec(rate_ramp=r, bias=0.5), fs, 5000, axes=1, seed=0)[:, 0]
    np.testing.assert_allclose(x, 0.5 + r * np.arange(5000) / fs, rtol=1e-12)
    m = np.array([1, 10, 100, 1000])
    np.testing.assert_allclose(oavar(x, fs, m), r**2 * (m / fs) ** 2 / 2.0, rtol=1e-6)


def test_temperature_term() -> None:
    spec = NoiseSpec(temp_coeff=2e-3, bias=0.1)
    g = NoiseGenerator(spec, 100.0, axes=2, seed=0)
    dt = np.linspace(0.0, 5.0, 100)
    y = g.next(100, temperature_delta_k=dt)
    np.testing.assert_allclose(y, (0.1 + 2e-3 * dt)[:, None] * np.ones((1, 2)), rtol=1e-12)
    y2 = g.next(3, temperature_delta_k=1.5)
    np.testing.assert_allclose(y2, 0.1 + 3e-3)
    with pytest.raises(ValueError):
        g.next(5, temperature_delta_k=np.zeros(4))


def test_flicker_weights_analytic_floor() -> None:
    """Closed-form AVAR of the GM sum equals (2 ln2/pi) B^2 over the documented band."""
    for fs in (10.0, 100.0, 1000.0):
        lo, hi = default_bias_band(fs)
        tau = np.geomspace(lo, hi, 200)
        ratio = spec_avar(tau, NoiseSpec(bias_instability=1.0), fs) / FLOOR
        assert np.all(np.abs(ratio - 1.0) < 0.015), (fs, ratio.min(), ratio.max())
    T, sig = flicker_components(3.0, 100.0, (1.0, 100.0))
    assert T[0] == pytest.approx(1.0 / 50) and T[-1] == pytest.approx(1500.0)
    assert np.allclose(sig, 3.0 * np.sqrt(np.log(T[1] / T[0]) / np.pi))


def test_gauss_markov_avar_formula() -> None:
    """Peak 0.6174 sigma at 1.89 T (known result), and the small/large-tau limits."""
    tau = np.geomspace(1e-4, 1e4, 20001)
    a = gauss_markov_avar(tau, 2.0, 1.0)
    i = int(np.argmax(a))
    assert np.sqrt(a[i]) / 2.0 == pytest.approx(0.6174, abs=1e-3)
    assert tau[i] == pytest.approx(1.89, rel=0.01)
    assert a[0] == pytest.approx(2 * 4.0 / 3.0 * 1e-4, rel=1e-3)  # K^2 tau / 3, K^2 = 2s^2/T
    assert a[-1] == pytest.approx(2 * 4.0 / 1e4, rel=1e-3)  # white: 2 s^2 T / tau
    # the small-tau series agrees with the closed form (cancellation there is only ~1e-13)
    xs = 0.0999
    closed = 2.0 / xs * (1.0 - (3.0 - 4.0 * np.exp(-xs) + np.exp(-2.0 * xs)) / (2.0 * xs))
    assert gauss_markov_avar(np.array([xs]), 1.0, 1.0)[0] == pytest.approx(closed, rel=1e-11)


def test_bias_instability_floor_monte_carlo() -> None:
    fs, b = 10.0, 1e-3
    m = np.array([5, 20, 100, 300, 1000, 3000])
    vals = []
    for seed in range(8):
        x = generate(NoiseSpec(bias_instability=b), fs, 200_000, axes=1, seed=seed)[:, 0]
        vals.append(oavar(x, fs, m))
    med = np.median(np.array(vals), axis=0) / (FLOOR * b**2)
    # flicker-FM EDF falls from ~1e3 at m=5 to ~30 at m=3000 for N=2e5 (median of 8 records)
    assert np.all(np.abs(med[:4] - 1.0) < 0.06), med
    assert np.all(np.abs(med[4:] - 1.0) < 0.3), med


def test_averaged_ou_components_autocovariance() -> None:
    """Each flicker component is the interval average of an OU process: check its ACF."""
    from scipy.signal import lfilter

    from allan_ros.model.synth import _averaged_ou_arma

    fs, T = 1.0, 0.7
    phi, theta, e_sd, z_sd = _averaged_ou_arma(np.array([T]), 1.0 / fs)
    rng = np.random.default_rng(5)
    e = rng.standard_normal(400_000) * e_sd[0]
    y = lfilter([1.0, theta[0]], [1.0, -phi[0]], e)[1000:]
    u = 1.0 / (fs * T)
    g0 = 2.0 * (u - 1.0 + np.exp(-u)) / u**2
    g1 = (1.0 - np.exp(-u)) ** 2 / u**2
    assert np.var(y) == pytest.approx(g0, rel=0.02)
    assert np.mean(y[1:] * y[:-1]) == pytest.approx(g1, rel=0.03)
    assert np.mean(y[2:] * y[:-2]) == pytest.approx(g1 * np.exp(-u), rel=0.06)


def test_combined_matches_model() -> None:
    fs = 100.0
    spec = NoiseSpec(white=1e-3, bias_instability=3e-5, random_walk=2e-6, quantization=2e-5)
    x = generate(spec, fs, 360_000, axes=1, seed=11)[:, 0]
    m = np.array([1, 10, 100, 1000, 10000])
    ratio = oavar(x, fs, m) / spec_avar(m / fs, spec)
    assert np.all(np.abs(ratio[:4] - 1.0) < 0.15), ratio
    assert abs(ratio[4] - 1.0) < 0.6, ratio


def test_sequence_of_specs_per_axis() -> None:
    specs = [NoiseSpec(white=1.0), NoiseSpec(white=2.0)]
    x = generate(specs, 1.0, 50_000, axes=2, seed=0)
    assert np.std(x[:, 1]) / np.std(x[:, 0]) == pytest.approx(2.0, rel=0.03)


@pytest.mark.parametrize(
    "kwargs",
    [dict(white=-1.0), dict(bias_instability=float("nan")), dict(quantization=-1e-3),
     dict(random_walk=float("inf"))],
)
def test_bad_spec(kwargs: dict) -> None:
    with pytest.raises(ValueError):
        NoiseSpec(**kwargs)


def test_bad_arguments() -> None:
    spec = NoiseSpec(white=1.0)
    with pytest.raises(ValueError):
        generate(spec, 0.0, 10)
    with pytest.raises(ValueError):
        generate(spec, 10.0, -1)
    with pytest.raises(ValueError):
        generate(spec, 10.0, 10, axes=0)
    with pytest.raises(ValueError):
        generate(spec, 10.0, 10, bias_band=(5.0, 1.0))
    with pytest.raises(ValueError):
        generate([spec], 10.0, 10, axes=3)
    assert generate(spec, 10.0, 0).shape == (0, 3)
