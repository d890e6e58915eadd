"""Confidence bands that cover as stated: seeded Monte Carlo over power-law noise.

The records are made by FFT spectral shaping of white noise (``power_law.py``: rate PSD
|2 sin(pi f)|^alpha, true 1/f for flicker), cut from a 4x longer circular record, so the
expected Allan variance of the process is known exactly from its discrete spectrum
(:func:`power_law.true_avar`); the generator is checked against that first. Then, at every
octave tau *including the last three*, the 68.3 % band of
``allan.oadev`` and of the pooled pipeline (two windows) must contain the true deviation in
60-76 % of the records (the test allows for the Monte-Carlo noise, see ``_check``). CI runs
200 records per case; ``ALLAN_ROS_MONTE_CARLO=long`` 2000 (run by hand; CI runs the 200).
"""

from __future__ import annotations

import os

import numpy as np
import pytest
from power_law import phase, power_law, true_avar

from allan_ros import allan
from allan_ros.allan import noise_ident
from allan_ros.allan.edf_array import kind_edf
from allan_ros.pipeline.pooling import pooled_oavar

# the long Monte Carlo runs by hand (its figures are the README's tables); CI runs the short one
SLOW = os.environ.get("ALLAN_ROS_MONTE_CARLO") == "long"
N = 4096


def imu_mix(n: int, reps: int, rng: np.random.Generator):
    """White rate + flicker rate + rate random walk, crossing over inside the octave grid."""
    parts = [(0, 1.0), (-1, 0.06), (-2, 0.004)]
    ys, specs = zip(*(power_law(a, n, reps, rng) for a, _ in parts))
    y = sum(g * yy for (_, g), yy in zip(parts, ys))

    def truth(m: np.ndarray) -> np.ndarray:
        return sum(g**2 * true_avar(s, m) for (_, g), s in zip(parts, specs))
    return y, truth


CASES = {"alpha+2": 2, "alpha+1": 1, "alpha0": 0, "alpha-1": -1, "alpha-2": -2, "imu": None}


def _records(case: str, reps: int, seed: int):
    rng = np.random.default_rng(seed)
    a = CASES[case]
    if a is None:
        return imu_mix(N, reps, rng)
    y, spec = power_law(a, N, reps, rng)
    return y, (lambda m: true_avar(spec, m))


def test_generator_matches_theory() -> None:
    m = np.array([1, 4, 32, 256, 1024])
    for i, a in enumerate((2, 1, 0, -1, -2)):
        y, spec = power_law(a, N, 200, np.random.default_rng(100 + i))
        r = allan.oadev(y, 1.0, taus=m, noise_type=0)
        mean = (r.dev**2).mean(axis=1)
        # 200 records: the mean AVAR is known to a few % at the longest tau
        tol = 3.0 * np.sqrt(2.0 / (200 * r.edf[:, 0])) + 0.01
        assert np.all(np.abs(mean / true_avar(spec, m) - 1.0) < tol), (a, mean)


def test_identification_statistics_match_their_tables() -> None:
    # the calibrated means of noise_ident (m = 16) re-derived from fresh records
    m = np.array([16])
    for i, a in enumerate(noise_ident.ALPHAS):
        y, _ = power_law(a, N, 100, np.random.default_rng(200 + i))
        s = noise_ident.ident_sums(phase(y), m)
        rm = float(np.mean(s.pm / s.qm))
        rh = float(np.mean(s.ph / s.qh))
        rn = float(np.log(np.mean(s.pn / (16 * s.qn))))
        assert rm == pytest.approx(noise_ident._MU["rm"][a][4], abs=0.015), a
        assert rh == pytest.approx(noise_ident._MU["rh"][a][4], abs=0.015), a
        assert rn == pytest.approx(noise_ident._MU["rn"][a][4], abs=0.03), a
    # white PM and white FM have exact values at every m (the weights of the differences):
    # r_m -2/3 and -1/2, r_h 0 and 1/4, R(n) 1/m and (for large m) 1/2
    lm = np.array(noise_ident._LOG2M)
    mu = noise_ident._MU
    np.testing.assert_allclose(mu["rm"][2], -2 / 3, atol=0.01)
    np.testing.assert_allclose(mu["rm"][0], -0.5, atol=0.01)
    np.testing.assert_allclose(mu["rh"][2][1:], 0.0, atol=0.01)
    np.testing.assert_allclose(mu["rh"][0][1:], 0.25, atol=0.01)
    np.testing.assert_allclose(mu["rn"][2], -lm * np.log(2.0), atol=0.01)
    # (R(n) of white FM tends to 1/2: a Monte-Carlo entry, to its noise)
    np.testing.assert_allclose(mu["rn"][0][-3:], np.log(0.5), atol=0.03)


def _coverage(case: str, reps: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    y, truth = _records(case, reps, seed)
    r = allan.oadev(y, 1.0, taus="octave")
    tv = np.sqrt(truth(r.m))[:, None]
    cov_one = ((r.lo <= tv) & (tv <= r.hi)).mean(axis=1)
    pooled = pooled_oavar(y, 1.0, r.m, [(0, N // 2), (N // 2, N)]).result(1.0, r.m)
    tp = np.sqrt(truth(pooled.m))[:, None]
    cov_pool = ((pooled.lo <= tp) & (tp <= pooled.hi)).mean(axis=1)
    return cov_one, cov_pool


def _check(case: str, cov: np.ndarray, reps: int) -> None:
    # The claim: the band's true coverage lies in 60-76 % at every tau.  Tested as a binomial
    # test per cell at 0.1 % (3.1 standard errors of a 68 % coverage on ``reps`` records), so
    # a seed cannot fail a true claim and a band too narrow or too wide by more than the
    # Monte-Carlo noise fails: 200 records in CI catch gross errors (the carried-over types
    # of the old rule gave 15 %), the 2000 of the slow run pin the range to +-3 %.
    se = 3.1 * np.sqrt(0.683 * 0.317 / reps)
    hi = np.full(cov.shape, 0.76 + se)
    # the longest tau (m = N/4, two independent terms for frequency noise) is the one cell
    # where the statistics cannot tell the types apart: the widest plausible band is taken
    # and over-covers (86 % for flicker PM, 77 % for white FM over 2000 records; README)
    hi[-1] = 0.90 + se
    assert np.all((cov >= 0.60 - se) & (cov <= hi)), (case, np.round(cov, 3).tolist())


@pytest.mark.parametrize("case", list(CASES))
def test_band_coverage(case: str) -> None:
    one, pooled = _coverage(case, 200, seed=1000 + list(CASES).index(case))
    _check(case, one, 200)
    _check(case, pooled, 200)


@pytest.mark.slow
@pytest.mark.skipif(not SLOW, reason="long Monte Carlo: ALLAN_ROS_MONTE_CARLO=long")
@pytest.mark.parametrize("case", list(CASES))
def test_band_coverage_long(case: str) -> None:
    one, pooled = _coverage(case, 2000, seed=2000 + list(CASES).index(case))
    _check(case, one, 2000)
    _check(case, pooled, 2000)


def test_few_spans_do_not_read_white_fm_as_phase_noise() -> None:
    # the seeded record of the report: white FM at 200 Hz, tau = 629 s is m = N / 2.86; the
    # statistics there (r_h alone) read it as flicker PM with EDF 53 where white FM has 2.4
    r = allan.oadev(np.random.default_rng(5003).standard_normal(360000), 200.0, taus=10,
                    confidence=0.95)
    last = r.m > 360000 / 16
    assert np.all(r.alpha[last] <= 0), r.alpha[last]
    white_fm = kind_edf("oadev", 360001, False)(0, r.m[last])
    assert np.all(r.edf[last] <= white_fm * (1 + 1e-9)), (r.edf[last], white_fm)


def _few_spans(reps: int, n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Coverage of the 68.3 % band at the taus of the 10-per-decade grid within 16 m of the
    record's end, and the fraction read as phase noise there, on white-FM records."""
    y, spec = power_law(0, n, reps, np.random.default_rng(seed))
    r = allan.oadev(y, 1.0, taus=10)
    tv = np.sqrt(true_avar(spec, r.m))[:, None]
    few = n / r.m < 16
    inside = (r.lo <= tv) & (tv <= r.hi)
    return inside[few].mean(axis=1), (r.alpha[few] >= 1).mean(axis=1), n / r.m[few]


def _check_few_spans(reps: int, n: int, seed: int) -> None:
    cov, phase, spans = _few_spans(reps, n, seed)
    se = 3.1 * np.sqrt(0.683 * 0.317 / reps)
    # each record's band, not only the average: no white-FM record read as phase noise (whose
    # band covered 0-21 % of the time), and the coverage never below the stated 68.3 %; the
    # widest plausible band of the last taus over-covers (up to 0.89 at N = 2.6 m)
    assert np.all(phase == 0.0), (np.round(spans, 2).tolist(), phase.tolist())
    assert np.all((cov >= 0.683 - se) & (cov <= 0.92 + se)), (np.round(spans, 2).tolist(),
                                                               np.round(cov, 3).tolist())


def test_band_coverage_at_few_spans() -> None:
    _check_few_spans(150, 16384, seed=5100)


@pytest.mark.slow
@pytest.mark.skipif(not SLOW, reason="long Monte Carlo: ALLAN_ROS_MONTE_CARLO=long")
def test_band_coverage_at_few_spans_long() -> None:
    _check_few_spans(1000, 65536, seed=5200)
