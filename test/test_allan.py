"""Tests of allan.deviations: identities, numerics, API, the paper's eq. 4, allantools cross-check.

allantools (a test-only dependency) is the independent implementation the deviations, the
Greenhall EDF, the lag-1 autocorrelation noise identification and the chi-square bounds are
checked against; the published reference values are in test_allan_reference.py.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from allan_ros import allan
from allan_ros.allan import noise_ident
from allan_ros.allan.phase import BLOCK, _integrate_demeaned, phase_from
from allan_ros.allan.result import AllanResult
from allan_ros.allan.sums import mod_sumsq
from allan_ros.allan.taus import _n_terms

at = pytest.importorskip("allantools")
ci = pytest.importorskip("allantools.ci")

KINDS = ("adev", "oadev", "mdev", "hdev", "ohdev", "tdev")


def fn(kind: str):
    return getattr(allan, kind)


def power_law_rate(alpha: int, n: int, seed: int) -> np.ndarray:
    """Rate (frequency) noise with PSD ~ f^alpha by spectral shaping of white noise."""
    rng = np.random.default_rng(seed)
    w = rng.standard_normal(n)
    spec = np.fft.rfft(w)
    f = np.fft.rfftfreq(n)
    f[0] = f[1]
    spec *= f ** (alpha / 2.0)
    spec[0] = 0.0
    return np.fft.irfft(spec, n)


# ------------------------------------------------------------------------------------------
# result type and shapes
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", allan.KINDS)
def test_every_estimator_documents_its_parameters(kind: str) -> None:
    # one shared text (deviations._ESTIMATOR_DOC) after each estimator's own summary
    doc = fn(kind).__doc__ or ""
    assert doc.index("Parameters") > 0 and "Raises" in doc
    for name in ("data", "fs", "taus", "data_type", "noise_type", "confidence", "axis"):
        assert f"\n    {name} : " in doc, (kind, name)


def test_result_fields_and_shapes_1d() -> None:
    rng = np.random.default_rng(0)
    r = allan.oadev(rng.standard_normal(2000), 100.0, taus="octave")
    assert isinstance(r, AllanResult)
    assert r.kind == "oadev" and r.fs == 100.0 and r.confidence == 0.683
    k = r.m.size
    assert r.m.dtype == np.int64 and r.n.dtype == np.int64
    np.testing.assert_array_equal(r.tau, r.m / 100.0)
    for a in (r.dev, r.edf, r.lo, r.hi, r.var):
        assert a.shape == (k,)
    np.testing.assert_allclose(r.var, r.dev**2)
    assert np.all(r.lo < r.dev) and np.all(r.dev < r.hi)
    assert np.all(r.edf > 0)
    with pytest.raises(AttributeError):
        r.kind = "adev"  # type: ignore[misc]


@pytest.mark.parametrize("kind", KINDS)
def test_columns_equal_single_axis_runs_and_axis_argument(kind: str) -> None:
    rng = np.random.default_rng(1)
    data = rng.standard_normal((1500, 3)) * [1.0, 2.0, 0.5] + [0.1, -3.0, 9.0]
    r = fn(kind)(data, 50.0, taus="octave")
    assert r.dev.shape == (r.m.size, 3) and r.edf.shape == r.dev.shape
    assert r.lo.shape == r.dev.shape and r.hi.shape == r.dev.shape
    for j in range(3):
        rj = fn(kind)(data[:, j], 50.0, taus="octave")
        np.testing.assert_array_equal(rj.m, r.m)
        np.testing.assert_allclose(r.dev[:, j], rj.dev, rtol=1e-13)
        np.testing.assert_allclose(r.edf[:, j], rj.edf, rtol=1e-13)
    rt = fn(kind)(data.T, 50.0, taus="octave", axis=1)
    np.testing.assert_allclose(rt.dev, r.dev, rtol=1e-13)
    rt2 = fn(kind)(data.T, 50.0, taus="octave", axis=-1)
    np.testing.assert_allclose(rt2.dev, r.dev, rtol=1e-13)


# ------------------------------------------------------------------------------------------
# identities
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", KINDS)
def test_constant_gives_zero(kind: str) -> None:
    r = fn(kind)(np.full(500, 3.7), 10.0, taus="all")
    assert np.all(r.dev == 0.0) and np.all(r.lo == 0.0) and np.all(r.hi == 0.0)
    rp = fn(kind)(np.full(500, -2.5), 10.0, taus="octave", data_type="phase")
    assert np.all(rp.dev == 0.0)


@pytest.mark.parametrize("kind", ["adev", "oadev", "mdev"])
def test_rate_ramp(kind: str) -> None:
    # a rate ramp R (rad/s^2): AVAR = MVAR = R^2 tau^2 / 2 (IEEE 952 C.1; SP1065 Table 10)
    fs, r_ramp = 20.0, 3e-4
    t = np.arange(4000) / fs
    r = fn(kind)(r_ramp * t + 0.25, fs, taus="all")
    np.testing.assert_allclose(r.var, r_ramp**2 * r.tau**2 / 2.0, rtol=1e-7)


@pytest.mark.parametrize("kind", ["hdev", "ohdev"])
def test_rate_ramp_rejected_by_hadamard(kind: str) -> None:
    fs, r_ramp = 20.0, 3e-4
    t = np.arange(4000) / fs
    r = fn(kind)(r_ramp * t + 0.25, fs, taus="octave")
    # exactly zero in exact arithmetic: check against the ramp's Allan level
    assert np.all(r.dev < 1e-7 * r_ramp * r.tau)


def test_white_rate_noise_density() -> None:
    # white rate noise of density N (rad/s/sqrt(Hz)): OADEV(tau) = N / sqrt(tau)
    fs, dens = 200.0, 0.01
    rng = np.random.default_rng(7)
    y = dens * math.sqrt(fs) * rng.standard_normal(200_000) + 0.05
    # with the true noise type the 99.7 % intervals cover N / sqrt(tau) at every tau ...
    r = allan.oadev(y, fs, taus="octave", confidence=0.997, noise_type=0)
    expect = dens / np.sqrt(r.tau)
    assert np.all(r.lo <= expect) and np.all(expect <= r.hi)
    # ... and the 68.3 % ones at most taus
    r68 = allan.oadev(y, fs, taus="octave", noise_type=0)
    inside = (r68.lo <= expect) & (expect <= r68.hi)
    assert inside.mean() >= 0.5
    # the identification finds white FM (alpha 0) wherever it has >= 500 decimated points
    ra = allan.oadev(y, fs, taus="octave")
    alpha = ra.alpha
    enough = 200_001 // ra.m >= 500
    assert enough.sum() >= 8 and np.all(alpha[enough] == 0)
    np.testing.assert_array_equal(ra.edf[enough], r68.edf[enough])


# ------------------------------------------------------------------------------------------
# numerics
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", KINDS)
def test_constant_bias_invariance(kind: str) -> None:
    rng = np.random.default_rng(11)
    sigma = 2e-3
    y = sigma * rng.standard_normal((20_000, 2))
    r0 = fn(kind)(y, 100.0, taus="octave", noise_type=0)
    r1 = fn(kind)(y + 1e4 * sigma, 100.0, taus="octave", noise_type=0)
    np.testing.assert_allclose(r1.dev, r0.dev, rtol=1e-9)
    # phase input with a frequency offset of 1e4 x the noise (a linear phase ramp)
    x = np.concatenate([np.zeros((1, 2)), np.cumsum(y, axis=0)]) / 100.0
    ramp = (1e4 * sigma) * np.arange(x.shape[0])[:, None] / 100.0
    p0 = fn(kind)(x, 100.0, taus="octave", data_type="phase", noise_type=0)
    p1 = fn(kind)(x + ramp, 100.0, taus="octave", data_type="phase", noise_type=0)
    np.testing.assert_allclose(p1.dev, p0.dev, rtol=1e-9)
    np.testing.assert_allclose(p0.dev, r0.dev, rtol=1e-9)


def test_36_million_samples_stable() -> None:
    # 36 M samples (10 h at 1 kHz) with a bias 1e4 x the noise: the OADEV sums at m = 1, 2 and
    # the MDEV running sum at m = 1 against differences formed directly from the rate samples
    # (no integration, so no loss of precision)
    n, fs, sigma = 36_000_000, 1000.0, 1e-3
    y = np.random.default_rng(36).standard_normal(n)
    y *= sigma
    d1 = np.diff(y)                                # tau0 * (second difference of x), m = 1
    ref1 = float(np.dot(d1, d1))
    d2 = d1[:-2] + d1[1:-1]
    d2 += d1[1:-1]
    d2 += d1[2:]                                   # y[k+2] + y[k+3] - y[k] - y[k+1], m = 2
    ref2 = float(np.dot(d2, d2))
    del d1, d2
    y += 1e4 * sigma
    x = phase_from(y[:, None], fs, "rate")
    del y
    s, cnt = allan.oavar_sums(x, np.array([1, 2]))
    assert cnt.tolist() == [n - 1, n - 3]
    np.testing.assert_allclose(s[:, 0] * fs**2, [ref1, ref2], rtol=1e-9)
    sm, nm = mod_sumsq(x[:, 0], 1)          # MVAR(m=1) = AVAR(m=1)
    assert nm == n - 1
    assert sm * fs**2 == pytest.approx(ref1, rel=1e-9)
    # and the public path on the same record agrees with the sums
    r = allan.oadev_from_sums(fs, [1, 2], s[:, 0], cnt, n_samples=n, alpha=0)
    np.testing.assert_allclose(r.var, [ref1 / (2 * (n - 1)), ref2 / (2 * 4 * (n - 3))],
                               rtol=1e-9)


def test_blocked_integration_matches_extended_precision() -> None:
    # the integrated record equals the extended-precision one up to a linear trend (the mean
    # is only representable to an ulp; a linear phase term is annihilated by every estimator)
    rng = np.random.default_rng(5)
    for n in (3 * BLOCK + 123, 10):
        v = rng.standard_normal(n) + 1e3
        out = np.empty(n)
        _integrate_demeaned(v, 0.01, out)
        vl = v.astype(np.longdouble)
        ref = np.cumsum((vl - vl.mean()) * np.longdouble(0.01)).astype(np.float64)
        k = np.arange(n)
        resid = out - ref
        resid -= np.polyval(np.polyfit(k, resid, 1), k)
        assert np.max(np.abs(resid)) < 1e-13 * max(1.0, np.max(np.abs(ref)))
        assert abs(out[-1]) < n * 1e-13 * 0.01 * 10


# ------------------------------------------------------------------------------------------
# allantools cross-check
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("taus", ["octave", "decade", "all", "explicit"])
@pytest.mark.parametrize("data_type", ["rate", "phase"])
def test_against_allantools(kind: str, taus: str, data_type: str) -> None:
    rng = np.random.default_rng(abs(hash((kind, taus, data_type))) % 2**32)
    fs = 4.0
    n = 437 if taus == "all" else 1234
    y = 1e-3 * rng.standard_normal(n) + 5e-4 * np.cumsum(rng.standard_normal(n)) / 30 + 0.7
    data = y if data_type == "rate" else np.cumsum(y) / fs + 3.0
    tspec = np.array([0.25, 0.5, 0.75, 3.0, 10.0, 10.1, 55.0]) if taus == "explicit" else taus
    r = fn(kind)(data, fs, taus=tspec, data_type=data_type, noise_type=0)
    a_tau, a_dev, _err, a_n = getattr(at, kind)(
        data, fs, data_type="freq" if data_type == "rate" else "phase",
        taus=tspec)
    if taus == "explicit":
        # ours: one row per requested time (10.0 and 10.1 s both give m = 40); allantools
        # merges them and drops 55 s where the kind has no two terms
        rows = np.unique(r.m, return_index=True)[1]
        assert r.tau_requested is not None and r.tau_requested.tolist() == tspec.tolist()
        r = dataclasses.replace(r, tau=r.tau[rows], n=r.n[rows], dev=r.dev[rows])
    else:
        assert r.tau_requested is None
    np.testing.assert_allclose(r.tau, a_tau, rtol=1e-15)
    np.testing.assert_array_equal(r.n, a_n.astype(np.int64))
    np.testing.assert_allclose(r.dev, a_dev, rtol=1e-9)


def _at_edf(alpha: int, d: int, m: int, n: int, overlapping: bool, modified: bool) -> float:
    return float(ci.edf_greenhall(alpha=alpha, d=d, m=m, N=n, overlapping=overlapping,
                                  modified=modified))


EDF_CASES = [
    # (d, overlapping, modified): F = 1 if modified else m, S = m if overlapping else 1
    (2, True, False), (2, False, False), (2, True, True), (3, True, False), (3, False, False),
    (1, True, False), (1, False, False),
]


@pytest.mark.parametrize("d,overlapping,modified", EDF_CASES)
def test_greenhall_edf_against_allantools(d: int, overlapping: bool, modified: bool) -> None:
    checked = 0
    for alpha in range(-4, 3):
        if alpha + 2 * d <= 1 or (modified and alpha < -2):
            continue
        for m in (1, 2, 3, 7, 16, 33, 50, 120, 400):
            for n in (5 * m + 10, 60 * m + 7, 1001, 20000, 300000):
                if n < m * (d + 1) + 1:
                    continue
                f = 1 if modified else m
                s = m if overlapping else 1
                try:
                    ref = _at_edf(alpha, d, m, n, overlapping, modified)
                except (NotImplementedError, AssertionError):
                    # allantools lacks Greenhall's case 4 with K <= d, and its Table 2 lookup
                    # rejects alpha = -4
                    continue
                ours = allan.greenhall_edf(alpha, d, m, f, s, n)
                assert ours == pytest.approx(ref, rel=1e-9), (alpha, d, m, n)
                checked += 1
    assert checked > 50


def test_greenhall_edf_cases_reached() -> None:
    # table branches: case 1.2 (modified, J > 100, r > d+1), 1.3 (r <= d+1), 2.2, 2.3, 3.2
    cases = [(0, 2, 50, 1, 50, 10000, True, True), (0, 2, 50, 1, 50, 250, True, True),
             (0, 2, 50, 50, 50, 10000, True, False), (-1, 2, 50, 50, 50, 260, True, False),
             (1, 2, 50, 50, 50, 10000, True, False), (1, 3, 40, 40, 40, 200, True, False),
             (2, 2, 50, 50, 50, 10000, True, False)]
    for alpha, d, m, f, s, n, ov, mod in cases:
        ref = _at_edf(alpha, d, m, n, ov, mod)
        assert allan.greenhall_edf(alpha, d, m, f, s, n) == pytest.approx(ref, rel=1e-9)


def test_greenhall_edf_white_pm_few_terms_and_large_m() -> None:
    # alpha = 2 unmodified with K = ceil(r) <= d (allantools: NotImplemented): one term ->
    # 1 degree of freedom; two terms of white-PM second differences (correlation -4/6):
    # edf = 2 / (1 + (4/6)^2); the value rises monotonically with the record
    assert allan.greenhall_edf(2, 2, 10, 10, 1, 30) == pytest.approx(1.0)
    assert allan.greenhall_edf(2, 2, 10, 10, 1, 31) == pytest.approx(2.0 / (1 + (4 / 6) ** 2))
    vals = [allan.greenhall_edf(2, 2, 10, 10, 1, n) for n in (31, 41, 51, 61, 200)]
    assert all(b > a for a, b in zip(vals, vals[1:]))
    # flicker PM at very large m (the Taylor branch of sx): finite, positive, smooth in m
    e = [allan.greenhall_edf(1, 2, m, m, 1, 40 * m) for m in (10**5, 10**6, 10**7)]
    assert all(np.isfinite(e)) and all(v > 0 for v in e)
    assert abs(e[1] / e[0] - 1) < 0.1 and abs(e[2] / e[1] - 1) < 0.1


def test_greenhall_edf_bad_arguments() -> None:
    with pytest.raises(ValueError, match="alpha"):
        allan.greenhall_edf(-3, 2, 4, 4, 4, 100)
    with pytest.raises(ValueError, match="d must"):
        allan.greenhall_edf(0, 4, 4, 4, 4, 100)
    with pytest.raises(ValueError, match="shorter"):
        allan.greenhall_edf(0, 2, 40, 40, 40, 50)


@pytest.mark.parametrize("alpha", [2, 1, 0, -1, -2])
def test_noise_id_against_allantools(alpha: int) -> None:
    y = power_law_rate(alpha, 4096, seed=100 + alpha)
    x = np.concatenate([[0.0], np.cumsum(y)])
    for dmax in (2, 3):
        for m in (1, 2, 5, 16, 64):
            ref = ci.autocorr_noise_id(x, m, data_type="phase", dmin=0, dmax=dmax)[0]
            assert allan.noise_id(x, m, dmax=dmax) == ref, (alpha, dmax, m)
    # and it finds the generated type at short tau
    assert allan.noise_id(x, 1, dmax=2) == alpha
    assert allan.noise_id(x[:20], 1) is None


@pytest.mark.parametrize("kind", ["oadev", "adev", "mdev", "ohdev"])
def test_confidence_interval_against_allantools_noise_id(kind: str) -> None:
    y = power_law_rate(-1, 3000, seed=9) + 0.2 * power_law_rate(0, 3000, seed=10)
    x = np.concatenate([[0.0], np.cumsum(y)])
    r = fn(kind)(x, 1.0, taus=[1.0, 4.0, 16.0, 64.0], data_type="phase")
    d = 3 if kind in ("hdev", "ohdev") else 2
    overlapping = kind in ("oadev", "mdev", "tdev", "ohdev")
    modified = kind in ("mdev", "tdev")
    # our own identification picks the type (r.alpha); for that type the interval is
    # allantools' Greenhall EDF and chi-square interval to the last digit
    for i, m in enumerate(r.m.tolist()):
        edf = ci.edf_greenhall(alpha=int(r.alpha[i]), d=d, m=m, N=x.size,
                               overlapping=overlapping, modified=modified)
        lo, hi = ci.confidence_interval(r.dev[i], edf, ci=0.683)
        assert r.lo[i] == pytest.approx(lo, rel=1e-9)
        assert r.hi[i] == pytest.approx(hi, rel=1e-9)


def test_confidence_bounds_against_allantools() -> None:
    for edf in (1.0, 2.5, 17.0, 300.0, 1e5):
        for conf in (0.683, 0.9, 0.95):
            lo, hi = allan.confidence_bounds(2.0, edf, conf)
            rlo, rhi = ci.confidence_interval(2.0, edf, conf)
            assert float(lo) == pytest.approx(rlo, rel=1e-12)
            assert float(hi) == pytest.approx(rhi, rel=1e-12)
    lo, hi = allan.confidence_bounds(np.array([[1.0, 2.0]]), np.array([[10.0, 20.0]]))
    assert lo.shape == (1, 2) and np.all(lo < [1.0, 2.0]) and np.all(hi > [1.0, 2.0])
    with pytest.raises(ValueError):
        allan.confidence_bounds(1.0, 0.0)
    with pytest.raises(ValueError):
        allan.confidence_bounds(1.0, 5.0, 1.5)


def test_wider_confidence_gives_wider_interval_and_edf_independent_of_it() -> None:
    y = np.random.default_rng(3).standard_normal(3000)
    a = allan.oadev(y, 1.0)
    b = allan.oadev(y, 1.0, confidence=0.95)
    np.testing.assert_array_equal(a.edf, b.edf)
    assert np.all(b.lo < a.lo) and np.all(b.hi > a.hi) and b.confidence == 0.95


def test_noise_type_argument_forms() -> None:
    y = np.random.default_rng(4).standard_normal((3000, 2))
    r_int = allan.oadev(y, 1.0, noise_type=-1)
    k = r_int.m.size
    r_k = allan.oadev(y, 1.0, noise_type=np.full(k, -1))
    r_kc = allan.oadev(y, 1.0, noise_type=np.full((k, 2), -1))
    np.testing.assert_array_equal(r_int.edf, r_k.edf)
    np.testing.assert_array_equal(r_int.edf, r_kc.edf)
    for m, e in zip(r_int.m.tolist(), r_int.edf[:, 0].tolist()):
        # rate data: the point-sampled model at every m (allantools' from m (d+1) > 100 on)
        assert e == pytest.approx(allan.greenhall_edf(-1, 2, m, m, m, 3001, sampled=True),
                                  rel=1e-12)
        if m * 3 > 100:
            assert e == pytest.approx(_at_edf(-1, 2, m, 3001, True, False), rel=1e-12)
    # phase data keep Greenhall's tau0-averaged phase (Stable32, allantools) at every m
    x = np.vstack([np.zeros((1, 2)), np.cumsum(y - y.mean(axis=0), axis=0)])
    r_ph = allan.oadev(x, 1.0, noise_type=-1, data_type="phase")
    for m, e in zip(r_ph.m.tolist(), r_ph.edf[:, 0].tolist()):
        assert e == pytest.approx(_at_edf(-1, 2, m, 3001, True, False), rel=1e-12)
    # Hadamard accepts alpha down to -4, the Allan family only to -2
    allan.ohdev(y, 1.0, noise_type=-4)
    with pytest.raises(ValueError, match="noise_type"):
        allan.oadev(y, 1.0, noise_type=-3)
    with pytest.raises(ValueError, match="noise_type"):
        allan.oadev(y, 1.0, noise_type=3)
    with pytest.raises(ValueError, match="noise_type"):
        allan.oadev(y, 1.0, noise_type=0.5)
    with pytest.raises(ValueError, match="shape"):
        allan.oadev(y, 1.0, noise_type=np.zeros(k + 1, dtype=int))
    with pytest.raises(ValueError, match="noise_type"):
        allan.oadev(y, 1.0, noise_type="white")


# ------------------------------------------------------------------------------------------
# tau grid
# ------------------------------------------------------------------------------------------
def test_tau_grid_conventions() -> None:
    # 1000 rate samples -> 1001 phase points
    assert allan.tau_grid(1000, 1.0, "octave").tolist() == [2**k for k in range(9)]
    assert allan.tau_grid(1000, 1.0, "octave", kind="adev").tolist() == [2**k for k in range(9)]
    assert allan.tau_grid(1000, 1.0, "octave", kind="hdev").tolist() == [2**k for k in range(8)]
    assert allan.tau_grid(1000, 1.0, "decade").tolist() == [1, 2, 4, 10, 20, 40, 100, 200, 400]
    assert allan.tau_grid(1000, 1.0, "decade", kind="mdev").tolist() == [
        1, 2, 4, 10, 20, 40, 100, 200]
    assert allan.tau_grid(1000, 1.0, "all").tolist() == list(range(1, 500))
    assert allan.tau_grid(1001, 1.0, "all", data_type="phase").tolist() == list(range(1, 500))
    g = allan.tau_grid(100000, 10.0, 4)
    assert g[:5].tolist() == [1, 2, 3, 6, 10] and g[-1] <= 49999
    assert np.all(np.diff(g) > 0)
    # explicit seconds: rounded to m, duplicates removed, too long ones dropped
    g = allan.tau_grid(1000, 10.0, [0.1, 0.12, 0.26, 0.3, 1.0, 1e6])
    assert g.tolist() == [1, 3, 10]
    assert allan.tau_grid(1000, 10.0, 0.5).tolist() == [5]


def test_explicit_taus_are_reported_as_requested() -> None:
    y = np.random.default_rng(3).standard_normal((1000, 2))
    req = [1.0, 0.1, 0.14, 1.0, 0.26]
    r = allan.oadev(y, 10.0, taus=req, noise_type=[0, 2, 0, -1, 1])
    # one row per request, in its order, the used time beside the asked one
    assert r.m.tolist() == [10, 1, 1, 10, 3]
    assert r.tau_requested is not None and r.tau_requested.tolist() == req
    np.testing.assert_allclose(r.tau, [1.0, 0.1, 0.1, 1.0, 0.3])
    # a per-tau noise_type lines up with the request
    assert r.alpha[:, 0].tolist() == [0, 2, 0, -1, 1]
    assert r.dev[0].tolist() == r.dev[3].tolist() and r.dev[1].tolist() == r.dev[2].tolist()
    assert r.edf[0, 0] != r.edf[3, 0]               # same estimate, different noise types
    g = allan.oadev(y, 10.0, taus="all")
    np.testing.assert_allclose(r.dev[[1, 4, 0]], g.dev[[0, 2, 9]], rtol=1e-12)
    # identified types and bands are those of the same factors on a grid
    a = allan.oadev(y, 10.0, taus=[0.3, 0.1, 0.3])
    b = allan.oadev(y, 10.0, taus=[0.1, 0.3])
    np.testing.assert_array_equal(a.edf, b.edf[[1, 0, 1]])
    # never silently dropped: too long is an error naming the time
    with pytest.raises(ValueError, match=r"tau \[1000.0\] s longer than the largest valid"):
        allan.oadev(y, 10.0, taus=[1.0, 1000.0])
    with pytest.raises(ValueError, match="shorter than the sample interval"):
        allan.oadev(y, 10.0, taus=[0.01])


def test_freq_is_rate_data() -> None:
    y = np.random.default_rng(4).standard_normal(500)
    for fn_ in (allan.oadev, allan.mdev, allan.hdev):
        a, b = fn_(y, 2.0, data_type="freq"), fn_(y, 2.0, data_type="rate")
        np.testing.assert_array_equal(a.dev, b.dev)
        np.testing.assert_array_equal(a.lo, b.lo)
    assert allan.tau_grid(500, 2.0, "octave", data_type="freq").tolist() == [
        1, 2, 4, 8, 16, 32, 64, 128]
    with pytest.raises(ValueError, match="'rate', 'freq' or 'phase'"):
        allan.oadev(y, 2.0, data_type="frequency")


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("n", [40, 41, 42, 43, 1000])
def test_tau_grid_last_m_has_two_terms(kind: str, n: int) -> None:
    m = allan.tau_grid(n, 1.0, "all", kind=kind)
    nt = _n_terms(kind, n + 1, np.array([m[-1], m[-1] + 1]))
    assert nt[0] >= 2 and nt[1] < 2
    r = fn(kind)(np.random.default_rng(n).standard_normal(n), 1.0, taus="all")
    assert r.m[-1] == m[-1] and r.n[-1] >= 2


# ------------------------------------------------------------------------------------------
# building blocks used by the streaming accumulator
# ------------------------------------------------------------------------------------------
def test_oavar_sums_contract() -> None:
    rng = np.random.default_rng(8)
    x = np.cumsum(rng.standard_normal((700, 2)), axis=0)
    m = np.array([1, 3, 10, 349])
    s, cnt = allan.oavar_sums(x, m)
    assert s.shape == (4, 2) and cnt.dtype == np.int64
    assert cnt.tolist() == [698, 694, 680, 2]
    for i, mm in enumerate(m):
        d = x[2 * mm:] - 2 * x[mm:-mm] + x[:-2 * mm]
        np.testing.assert_allclose(s[i], (d * d).sum(axis=0), rtol=1e-12)
    s1, _ = allan.oavar_sums(x[:, 1], m)
    assert s1.shape == (4,)
    np.testing.assert_allclose(s1, s[:, 1], rtol=1e-14)
    with pytest.raises(ValueError):
        allan.oavar_sums(x, [350])
    with pytest.raises(ValueError):
        allan.oavar_sums(x, [0])


def test_oadev_from_sums_equals_oadev() -> None:
    rng = np.random.default_rng(12)
    y = rng.standard_normal((5000, 3))
    fs = 100.0
    r = allan.oadev(y, fs, taus="octave", noise_type=0)
    x = phase_from(y, fs, "rate")
    s, cnt = allan.oavar_sums(x, r.m)
    rs = allan.oadev_from_sums(fs, r.m, s, cnt, n_samples=5000, alpha=0)
    assert rs.kind == "oadev" and rs.fs == fs
    np.testing.assert_array_equal(rs.m, r.m)
    np.testing.assert_array_equal(rs.n, r.n)
    np.testing.assert_allclose(rs.dev, r.dev, rtol=1e-14)
    np.testing.assert_allclose(rs.edf, r.edf, rtol=1e-14)
    np.testing.assert_allclose(rs.lo, r.lo, rtol=1e-14)
    np.testing.assert_allclose(rs.hi, r.hi, rtol=1e-14)
    # with the identification sums of the same record: the same types, EDF and bounds as
    # oadev's own identification
    auto = allan.oadev(y, fs, taus="octave")
    ident = noise_ident.ident_sums(x, r.m)
    ra = allan.oadev_from_sums(fs, r.m, s, cnt, n_samples=5000, ident=ident)
    np.testing.assert_array_equal(ra.alpha, auto.alpha)
    np.testing.assert_allclose(ra.edf, auto.edf, rtol=1e-14)
    np.testing.assert_allclose(ra.lo, auto.lo, rtol=1e-14)
    r1 = allan.oadev_from_sums(fs, r.m, s[:, 0], cnt, n_samples=5000, alpha=0)
    assert r1.dev.shape == (r.m.size,) and r1.alpha.shape == (r.m.size,)


def test_oadev_from_sums_given_alpha_and_errors() -> None:
    m = 2 ** np.arange(10)
    fs = 1.0
    tau = m / fs
    count = 100_000 - 2 * m
    for mu, alpha in ((-1.0, 0), (0.0, -1), (1.0, -2), (-2.0, 1)):
        avar = tau**mu
        sumsq = avar * 2.0 * tau**2 * count
        r = allan.oadev_from_sums(fs, m, sumsq, count, n_samples=100_000, alpha=alpha)
        np.testing.assert_allclose(r.var, avar, rtol=1e-12)
        assert np.all(r.alpha == alpha)
        for i, mm in enumerate(m.tolist()):
            e = allan.greenhall_edf(alpha, 2, mm, mm, mm, 100_001, sampled=True)
            assert r.edf[i] == pytest.approx(e, rel=1e-12), (mu, mm)
    one = allan.oadev_from_sums(fs, [4], [8.0], [10], n_samples=100, alpha=0)
    assert one.edf[0] == pytest.approx(allan.greenhall_edf(0, 2, 4, 4, 4, 101, sampled=True))
    # no identification sums and no type: refused, never a guessed type
    with pytest.raises(ValueError, match="ident"):
        allan.oadev_from_sums(fs, m, np.ones(10), count, n_samples=100_000)
    with pytest.raises(ValueError):
        allan.oadev_from_sums(fs, m, np.ones(3), count, n_samples=100_000, alpha=0)
    with pytest.raises(ValueError):
        allan.oadev_from_sums(fs, m, np.ones(10), np.zeros(10), n_samples=100_000, alpha=0)
    with pytest.raises(ValueError):
        allan.oadev_from_sums(0.0, m, np.ones(10), count, n_samples=100_000, alpha=0)
    with pytest.raises(ValueError):
        allan.oadev_from_sums(fs, m, np.ones(10), count, n_samples=100, alpha=0)


# ------------------------------------------------------------------------------------------
# the paper's eq. 4
# ------------------------------------------------------------------------------------------
def test_paper_eq4_corrected_equals_angle_form() -> None:
    rng = np.random.default_rng(2024)
    y = rng.standard_normal((3000, 2)) * 0.01 + 0.3
    m = np.array([1, 2, 5, 17, 100, 640])
    fs = 50.0
    ref = allan.oadev(y, fs, taus=m / fs, noise_type=0).dev
    got = allan.oadev_rate_corrected(y, fs, m)
    np.testing.assert_allclose(got, ref, rtol=1e-12)
    np.testing.assert_allclose(allan.oadev_rate_corrected(y[:, 0], fs, m), ref[:, 0],
                               rtol=1e-12)


def test_paper_eq4_as_printed_differs() -> None:
    # sum of squares instead of the square of the inner sum: not the Allan variance
    rng = np.random.default_rng(2025)
    y = rng.standard_normal(3000)
    m = np.array([2, 5, 17, 100])
    good = allan.oadev_rate_corrected(y, 1.0, m)
    bad = allan.oadev_rate_printed(y, 1.0, m)
    assert np.all(np.abs(bad / good - 1.0) > 1e-3)
    # m = 1: the inner sum has a single term, both forms coincide
    np.testing.assert_allclose(allan.oadev_rate_printed(y, 1.0, [1]),
                               allan.oadev_rate_corrected(y, 1.0, [1]), rtol=1e-13)
    # on a rate ramp R the printed form gives R^2 m tau0^2 / 2 instead of R^2 tau^2 / 2
    ramp = 1e-3 * np.arange(2000.0)
    np.testing.assert_allclose(allan.oadev_rate_printed(ramp, 1.0, m) ** 2,
                               1e-6 * m / 2.0, rtol=1e-9)
    np.testing.assert_allclose(allan.oadev_rate_corrected(ramp, 1.0, m) ** 2,
                               1e-6 * m**2 / 2.0, rtol=1e-9)


# ------------------------------------------------------------------------------------------
# bad arguments
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", KINDS)
def test_bad_arguments(kind: str) -> None:
    f = fn(kind)
    y = np.random.default_rng(0).standard_normal(100)
    with pytest.raises(ValueError, match="empty"):
        f([], 1.0)
    with pytest.raises(ValueError, match="empty"):
        f(np.zeros((0, 3)), 1.0)
    with pytest.raises(ValueError, match="fs"):
        f(y, 0.0)
    with pytest.raises(ValueError, match="fs"):
        f(y, -5.0)
    with pytest.raises(ValueError, match="fs"):
        f(y, float("nan"))
    with pytest.raises(ValueError, match="unknown taus"):
        f(y, 1.0, taus="octaves")
    with pytest.raises(ValueError, match="shorter than the sample interval"):
        f(y, 10.0, taus=[0.05, 1.0])
    with pytest.raises(ValueError, match="too few samples"):
        f(y[:2], 1.0)
    with pytest.raises(ValueError, match="data_type"):
        f(y, 1.0, data_type="frequency")
    with pytest.raises(ValueError, match="confidence"):
        f(y, 1.0, confidence=1.0)
    with pytest.raises(ValueError, match="NaN"):
        f(np.r_[y, np.nan], 1.0)
    with pytest.raises(ValueError, match="dimensions"):
        f(np.zeros((10, 2, 2)), 1.0)
    with pytest.raises(ValueError, match="axis"):
        f(y, 1.0, axis=1)
    with pytest.raises(ValueError, match="longer than the largest valid tau"):
        f(y, 1.0, taus=[1e6])
    with pytest.raises(ValueError, match="points per decade"):
        f(y, 1.0, taus=0)
    with pytest.raises(ValueError, match="taus must be"):
        f(y, 1.0, taus=True)


def test_minimum_lengths() -> None:
    # the shortest records with one valid estimate (>= 2 terms at m = 1)
    for kind, n_rate in (("adev", 3), ("oadev", 3), ("mdev", 3), ("tdev", 3), ("hdev", 4),
                         ("ohdev", 4)):
        y = np.arange(n_rate, dtype=float) ** 2
        r = fn(kind)(y, 1.0)
        assert r.m.tolist() == [1] and r.n[0] == 2
        with pytest.raises(ValueError, match="too few samples"):
            fn(kind)(y[:-1], 1.0)
    with pytest.raises(ValueError, match="unknown deviation kind"):
        allan.tau_grid(100, 1.0, "octave", kind="totdev")


def test_vectorised_edf_equals_the_scalar_greenhall_edf() -> None:
    """The EDF table for many taus (taus='all') evaluates Greenhall's closed forms and the
    few-degrees-of-freedom BasicSum on arrays; it equals greenhall_edf at every m, every
    kind and noise type, through all of its branches (J <= 100, r > d + 1, r <= d + 1, the
    Taylor form of alpha = 1 for F' > 1e3)."""
    from allan_ros.allan.edf import KIND_INFO, edf_for
    from allan_ros.allan.edf_array import _edf_many

    for kind, (d, _, _) in KIND_INFO.items():
        for n in (1000, 100_000):
            m_max = (n - 1) // (2 if d == 2 and kind in ("adev", "oadev") else 3) - 1
            ms = np.unique(np.concatenate([
                np.arange(1, 60), np.round(np.geomspace(1, m_max, 200)).astype(int),
                np.arange(m_max - 40, m_max + 1)]))
            for alpha in range(-4, 3):
                if alpha + 2 * d <= 1:
                    continue
                try:
                    ref = np.array([edf_for(kind, alpha, int(m), n) for m in ms])
                except ValueError:  # no Greenhall table entry: both raise
                    with pytest.raises(ValueError):
                        _edf_many(kind, alpha, ms, n)
                    continue
                got = _edf_many(kind, alpha, ms, n)
                np.testing.assert_allclose(got, ref, rtol=1e-13, atol=0)


def test_chi2_ppf_is_scipy_stats_chi2_ppf() -> None:
    """confidence.chi2_ppf (scipy.special, once per distinct EDF, threads for many) gives the
    numbers of scipy.stats.chi2.ppf, for scalars, shapes and repeated values."""
    from scipy import stats

    from allan_ros.allan.confidence import chi2_ppf

    rng = np.random.default_rng(5)
    many = np.concatenate([rng.uniform(0.5, 2.0, 40_000), rng.uniform(2.0, 1e6, 40_000)])
    many = np.stack([many, many[::-1], np.round(many)], axis=1)   # repeated values
    for q in (0.1585, 0.8415, 0.025, 0.975):
        for df in (3.3, np.array([1.0]), np.array([[1.5, 2.5], [1.5, 7.0]]), many):
            got, ref = chi2_ppf(q, df), stats.chi2.ppf(q, df)
            assert np.shape(got) == np.shape(ref)
            np.testing.assert_array_equal(got, ref)


def test_vectorised_edf_of_sampled_phase_and_unique_sorted() -> None:
    """The array EDF with ``sampled=True`` (F' = inf for frequency noise at every m: rate
    data) equals the scalar function; unique_sorted is np.unique of integers."""
    from allan_ros.allan.edf import KIND_INFO, edf_for
    from allan_ros.allan.edf_array import _edf_many
    from allan_ros.base.unique import unique_sorted

    n = 20_000
    for kind, (d, _, _) in KIND_INFO.items():
        ms = np.unique(np.round(np.geomspace(1, n // (d + 1) - 2, 120)).astype(int))
        for alpha in (1, 0, -1, -2):
            if alpha + 2 * d <= 1:
                continue
            ref = np.array([edf_for(kind, alpha, int(m), n, True) for m in ms])
            np.testing.assert_allclose(_edf_many(kind, alpha, ms, n, True), ref, rtol=1e-13,
                                       atol=0)
    rng = np.random.default_rng(2)
    for a in (np.array([], dtype=np.int64), np.array([7]), rng.integers(0, 50, 999),
              rng.integers(1, 10**6, 200_000), np.arange(40)[::-1]):
        got = unique_sorted(a)
        np.testing.assert_array_equal(got, np.unique(a))
        assert got.dtype == np.unique(a).dtype


def test_interpolated_few_dof_edf_is_within_1e_6_of_the_exact_algorithm(monkeypatch) -> None:
    """The "few degrees of freedom" branch of many taus (taus='all': ~0.3 N rows of the
    overlapping kinds) interpolates Greenhall's BasicSum between its non-analytic points; the
    EDF stays within rel. 1e-6 of the exact BasicSum at every m (measured: <= 1e-7, the
    polynomial types to rounding), for every overlapping kind and noise type."""
    from allan_ros.allan import edf_array as E
    from allan_ros.allan.edf import KIND_INFO

    calls = []
    cheb = E.cheb_pieces
    monkeypatch.setattr(E, "cheb_pieces", lambda *a, **k: calls.append(1) or cheb(*a, **k))
    for n in (100_001, 30_000):
        for kind, (d, overlapping, _) in KIND_INFO.items():
            if not overlapping:
                continue
            ms = np.arange(1, (n - 1) // (d + 1 if kind != "oadev" else 2) + 1)
            for alpha in range(-4, 2):
                if alpha + 2 * d <= 1:
                    continue
                calls.clear()
                try:
                    got = E._edf_many(kind, alpha, ms, n, True)
                except ValueError:    # no Greenhall table entry
                    continue
                assert calls or n < 100_000, (kind, alpha)   # interpolated (long records)
                with monkeypatch.context() as mp:
                    mp.setattr(E, "_FEW_ROWS_MIN", 10**12)   # every row exact
                    ref = E._edf_many(kind, alpha, ms, n, True)
                np.testing.assert_allclose(got, ref, rtol=1e-6, atol=0,
                                           err_msg=f"{kind} alpha={alpha} n={n}")


def test_confidence_bounds_of_many_edfs_match_scipy_stats() -> None:
    """confidence_bounds interpolates the chi-square quantiles of many distinct EDFs in
    ln(edf) (exact below edf = 1 and for few EDFs): within rel. 1e-12 of scipy.stats'."""
    from scipy import stats

    rng = np.random.default_rng(8)
    e = np.concatenate([rng.uniform(0.3, 3.0, 20_000),
                        np.exp(rng.uniform(0.0, np.log(5e6), 60_000))]).reshape(-1, 2)
    dev = rng.uniform(0.5, 2.0, e.shape)
    for conf in (0.683, 0.95, 0.99):
        lo, hi = allan.confidence_bounds(dev, e, conf)
        p = conf
        np.testing.assert_allclose(lo, dev * np.sqrt(e / stats.chi2.ppf(0.5 * (1 + p), e)),
                                   rtol=1e-12, atol=0)
        np.testing.assert_allclose(hi, dev * np.sqrt(e / stats.chi2.ppf(0.5 * (1 - p), e)),
                                   rtol=1e-12, atol=0)


def test_one_log_grid_rule_behind_tau_grid_and_m_grid() -> None:
    """tau_grid's points-per-decade grid and the live pooling.m_grid are one rule
    (taus.log_grid): the same points up to m_max, m_grid also ending at m_max itself."""
    from allan_ros.allan.taus import _largest_m, log_grid
    from allan_ros.pipeline.pooling import m_grid

    for n, p in [(1000, 10), (514_000, 100), (123_457, 3), (5, 1)]:
        mmax = _largest_m(n, "oadev", "rate")
        g = allan.tau_grid(n, 100.0, p)
        assert g.tolist() == log_grid(mmax, p).tolist()
        live = m_grid(100.0, mmax / 100.0, p)
        assert live[: g.size].tolist() == g.tolist()
        close = mmax <= g[-1] * 10.0 ** (0.5 / p)       # the last point within half a step
        assert live.size == g.size + (0 if close else 1)
        assert live[-1] == (g[-1] if close else mmax)


def test_repeated_long_taus_keep_the_exact_edf() -> None:
    """Many rows at one long tau (explicit taus repeated, a given noise type) reach the
    interpolated few-degrees-of-freedom branch as one distinct r: the exact EDF, finite bounds."""
    from allan_ros.allan.edf import edf_for

    x = np.random.default_rng(0).standard_normal((20_000, 2))
    r = allan.oadev(x, 1.0, taus=np.full(300, 9000.0), noise_type=0)
    np.testing.assert_allclose(r.edf, edf_for("oadev", 0, 9000, 20_001, True), rtol=1e-13)
    assert np.all(np.isfinite(r.lo)) and np.all(np.isfinite(r.hi))
