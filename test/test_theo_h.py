"""ThêoBR and ThêoH (allan_ros.theo_h): the definition of NIST SP 1065 eqs. 31-32, checked
against an independent direct evaluation, and the hybrid's rows."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_allan_reference import phase_dat

from allan_ros import allan
from allan_ros.allan import theo, theo_h


def _bias_direct(x: np.ndarray) -> float:
    n_ph = x.size
    n = int(math.floor(0.1 * n_ph / 3 - 3))
    ratios = []
    for i in range(n + 1):
        ma, mt = 9 + 3 * i, 12 + 4 * i
        d2 = x[2 * ma:] - 2 * x[ma:-ma] + x[:-2 * ma]
        avar = float(np.dot(d2, d2)) / (2 * ma * ma * d2.size)
        th = theo.theo1_sums_direct(x, [mt])[0, 0] / (0.75 * (n_ph - mt) * mt * mt)
        ratios.append(avar / th)
    return float(np.mean(ratios))


def test_theobr_is_theo1_times_the_mean_avar_ratio() -> None:
    x = phase_dat()
    want = _bias_direct(x)
    assert theo_h.theobr_bias(x)[0] == pytest.approx(want, rel=1e-10)
    br = allan.theobr(x, 1.0, data_type="phase", noise_type=0)
    t1 = allan.theo1(x, 1.0, data_type="phase", noise_type=0)
    assert br.kind == "theobr"
    np.testing.assert_allclose(br.dev, t1.dev * math.sqrt(want), rtol=1e-10)
    np.testing.assert_allclose(br.lo / br.dev, t1.lo / t1.dev, rtol=1e-12)
    np.testing.assert_array_equal(br.edf, t1.edf)


def test_theoh_is_oadev_below_a_tenth_of_the_record_and_theobr_above() -> None:
    rng = np.random.default_rng(29)
    y = rng.standard_normal((4000, 2)) + 0.01 * np.cumsum(rng.standard_normal((4000, 2)), 0)
    fs = 10.0
    h = allan.theoh(y, fs)
    k = (4001 // 10) / fs
    a = allan.oadev(y, fs)
    b = allan.theobr(y, fs)
    lo, hi = h.tau < k, h.tau >= k
    assert h.kind == "theoh" and np.all(np.diff(h.tau) > 0)
    np.testing.assert_array_equal(h.dev[lo], a.dev[a.tau < k])
    np.testing.assert_array_equal(h.dev[hi], b.dev[b.tau >= k])
    assert h.tau.max() == b.tau.max() > a.tau.max()        # the long end is ThêoBR's
    # explicit times keep their order, each from its side of k
    t = np.array([300.0, 1.0, 60.0])
    he = allan.theoh(y, fs, taus=t)
    np.testing.assert_allclose(he.tau_requested, t)
    np.testing.assert_array_equal(he.dev[1], allan.oadev(y, fs, taus=[1.0]).dev[0])
    np.testing.assert_array_equal(he.dev[0], allan.theobr(y, fs, taus=[300.0]).dev[0])


def test_theobr_needs_a_hundred_points() -> None:
    with pytest.raises(ValueError):
        theo_h.theobr_bias(np.cumsum(np.ones(50)))
