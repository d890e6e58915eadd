"""The total deviations and Thêo1 (allan.total, allan.theo) against Stable32 and
against their direct sums.

Reference values: Stable32 1.53/1.60 result tables for PHASE.DAT in
/work/shared/reference/nist/ (phase_dat_<kind>_octave.txt: AF, #, alpha, Min Sigma, Sigma,
Max Sigma at confidence factor 0.683; phase_dat_totdev.txt and phase_dat_theo1_alpha0.txt:
all taus, no intervals), carried over here as literal rows (the files are not read).
"""

from __future__ import annotations

import numpy as np
import pytest
from test_allan_reference import nbs14_1000, phase_dat

from allan_ros import allan
from allan_ros.allan import theo, theo_lag, total

# Stable32 1.60, PHASE.DAT, octave taus: (AF, #, alpha, Min Sigma, Sigma, Max Sigma); the
# rows commented out in the reference files are included (the deviations match there too)
OCTAVE = {
    "totdev": [  # phase_dat_totdev_octave.txt
        (1, 999, 0, 2.8707e-01, 2.9223e-01, 2.9768e-01),
        (2, 999, 0, 1.9592e-01, 2.0089e-01, 2.0625e-01),
        (4, 999, 0, 1.3947e-01, 1.4444e-01, 1.4998e-01),
        (8, 999, 0, 1.0039e-01, 1.0540e-01, 1.1126e-01),
        (16, 999, 0, 5.7732e-02, 6.1788e-02, 6.6839e-02),
        (32, 999, 0, 4.4255e-02, 4.8580e-02, 5.4484e-02),
        (64, 999, 0, 3.1639e-02, 3.5905e-02, 4.2546e-02),
        (128, 999, 0, 2.6406e-02, 3.1259e-02, 4.0383e-02),
        (256, 999, 0, 1.0734e-02, 1.3369e-02, 1.9924e-02),
    ],
    "mtotdev": [  # phase_dat_mtotdev_octave.txt
        (1, 999, 0, 2.0163e-01, 2.0664e-01, 2.1204e-01),
        (2, 996, 0, 1.3898e-01, 1.4337e-01, 1.4821e-01),
        (4, 990, 0, 9.0598e-02, 9.4613e-02, 9.9218e-02),
        (8, 978, 0, 6.1866e-02, 6.5721e-02, 7.0406e-02),
        (16, 954, 0, 3.4536e-02, 3.7135e-02, 4.0425e-02),
        (32, 906, 0, 2.6331e-02, 2.9114e-02, 3.3017e-02),
        (64, 810, 0, 2.0550e-02, 2.3606e-02, 2.8612e-02),
        (128, 618, 1, 1.3978e-02, 1.6668e-02, 2.1915e-02),
        (256, 234, 1, 4.6190e-03, 5.9607e-03, 1.0238e-02),
    ],
    "ttotdev": [  # phase_dat_ttotdev_octave.txt
        (1, 999, 0, 1.1641e-01, 1.1930e-01, 1.2242e-01),
        (2, 996, 0, 1.6048e-01, 1.6555e-01, 1.7114e-01),
        (4, 990, 0, 2.0923e-01, 2.1850e-01, 2.2913e-01),
        (8, 978, 0, 2.8575e-01, 3.0355e-01, 3.2519e-01),
        (16, 954, 0, 3.1903e-01, 3.4304e-01, 3.7343e-01),
        (32, 906, 0, 4.8647e-01, 5.3788e-01, 6.1000e-01),
        (64, 810, 0, 7.5934e-01, 8.7227e-01, 1.0572e+00),
        (128, 618, 1, 1.0330e+00, 1.2318e+00, 1.6195e+00),
        (256, 234, 1, 6.8269e-01, 8.8101e-01, 1.5131e+00),
    ],
    "htotdev": [  # phase_dat_htotdev_octave.txt
        (1, 998, 0, 2.8670e-01, 2.9439e-01, 3.0274e-01),
        (2, 995, 0, 1.9726e-01, 2.0297e-01, 2.0922e-01),
        (4, 989, 0, 1.3744e-01, 1.4252e-01, 1.4821e-01),
        (8, 977, 0, 1.0303e-01, 1.0822e-01, 1.1430e-01),
        (16, 953, 0, 6.1280e-02, 6.5265e-02, 7.0151e-02),
        (32, 905, 0, 4.0870e-02, 4.4644e-02, 4.9703e-02),
        (64, 809, 0, 2.9694e-02, 3.3576e-02, 3.9530e-02),
        (128, 617, 1, 2.6309e-02, 2.8790e-02, 3.2137e-02),
        (256, 233, 1, 1.2846e-02, 1.4773e-02, 1.7946e-02),
    ],
}

THEO1 = [  # phase_dat_theo1_alpha0.txt, every 6th row
    (10, 1.0757e-01),
    (22, 6.7875e-02),
    (34, 5.2309e-02),
    (46, 4.6251e-02),
    (58, 4.1427e-02),
    (70, 3.8206e-02),
    (82, 3.5120e-02),
    (94, 3.2777e-02),
    (106, 3.1133e-02),
    (118, 3.0066e-02),
    (130, 2.9945e-02),
    (142, 2.9607e-02),
    (166, 2.7971e-02),
    (190, 2.5189e-02),
    (214, 2.3145e-02),
    (238, 2.1817e-02),
    (262, 2.0555e-02),
    (286, 1.9102e-02),
    (322, 1.7086e-02),
    (358, 1.5432e-02),
    (394, 1.4441e-02),
    (430, 1.3529e-02),
    (478, 1.2864e-02),
    (526, 1.2229e-02),
    (574, 1.1840e-02),
    (634, 1.0789e-02),
    (694, 9.4422e-03),
    (762, 7.5609e-03),
    (834, 9.9848e-03),
    (914, 8.6773e-03),
    (998, 5.0234e-03),
    (998, 5.0234e-03),
]
TOTDEV_ALL = [  # phase_dat_totdev.txt, every 10th row
    (1, 2.9223e-01),
    (11, 8.4551e-02),
    (21, 5.3150e-02),
    (31, 4.9001e-02),
    (41, 4.4418e-02),
    (51, 3.8569e-02),
    (61, 3.6323e-02),
    (71, 3.5214e-02),
    (91, 3.4549e-02),
    (111, 3.3320e-02),
    (131, 3.0862e-02),
    (155, 2.7550e-02),
    (185, 2.3084e-02),
    (215, 1.8548e-02),
    (255, 1.3487e-02),
    (297, 9.8395e-03),
    (347, 8.4407e-03),
    (405, 6.5681e-03),
    (471, 8.1012e-03),
    (499, 8.2053e-03),
]

MTOTDEV_ALL_153 = [  # phase_dat_mtotdev.txt (Stable32 1.53), every 12th row: (AF, alpha, dev)
    (1, 0, 2.4185e-01),
    (13, 0, 5.1608e-02),
    (25, 0, 3.6662e-02),
    (37, 0, 3.2318e-02),
    (49, 0, 2.9551e-02),
    (61, 0, 2.8052e-02),
    (75, 0, 2.5998e-02),
    (99, 1, 2.1565e-02),
    (123, 1, 1.8864e-02),
    (149, 0, 1.6689e-02),
    (185, 0, 1.1526e-02),
    (223, 0, 8.2697e-03),
    (271, 0, 6.4272e-03),
    (327, 0, 4.9619e-03),
    (332, 0, 4.6727e-03),
]


_PRINTED = 5e-5      # 5 significant digits: half a unit of the last one, relative


@pytest.mark.parametrize("kind", ["totdev", "mtotdev", "ttotdev", "htotdev"])
def test_octave_deviations_match_stable32(kind: str) -> None:
    rows = np.array(OCTAVE[kind])
    r = getattr(allan, kind)(phase_dat(), 1.0, taus="octave", data_type="phase",
                             noise_type=rows[:, 2].astype(int))
    assert r.m.tolist() == rows[:, 0].astype(int).tolist()
    assert r.n.tolist() == rows[:, 1].astype(int).tolist()
    np.testing.assert_allclose(r.dev, rows[:, 4], rtol=_PRINTED)


def test_totdev_bounds_match_stable32() -> None:
    # Howe's EDF 1.5 N / m (SP 1065 Table 11, white FM), N = 1001 phase points; Stable32's
    # bounds imply N ~ 1003 (within 4e-4): rtol 1e-3, as for the Allan kinds
    rows = np.array(OCTAVE["totdev"])
    r = allan.totdev(phase_dat(), 1.0, taus="octave", data_type="phase", noise_type=0)
    np.testing.assert_allclose(r.lo, rows[:, 3], rtol=1e-3)
    np.testing.assert_allclose(r.hi, rows[:, 5], rtol=1e-3)
    np.testing.assert_allclose(r.edf, 1.5 * 1001 / r.m, rtol=1e-12)


@pytest.mark.parametrize("kind", ["mtotdev", "ttotdev", "htotdev"])
def test_subsequence_kinds_bounds_follow_sp1065(kind: str) -> None:
    # Stable32 1.60's printed bounds for these kinds imply EDFs that follow neither SP 1065
    # Table 12 nor Table 13 (see the module docstring of allan.total); the bounds here are
    # the published formulas', checked as such
    rows = np.array(OCTAVE[kind])
    r = getattr(allan, kind)(phase_dat(), 1.0, taus="octave", data_type="phase", noise_type=0)
    n, m = 1001.0, r.m.astype(float)
    want = (1.10 * n / m - 1.20) if kind != "htotdev" else (n / m) / (0.559 + 1.004 * m / n)
    assert np.all(r.lo < r.dev) and np.all(r.hi > r.dev)
    np.testing.assert_allclose(r.edf, np.maximum(want, 1.0), rtol=1e-12)
    assert r.dev[0] == pytest.approx(rows[0, 4], rel=_PRINTED)


def test_totdev_all_taus_match_stable32() -> None:
    rows = np.array(TOTDEV_ALL)
    r = allan.totdev(phase_dat(), 1.0, taus=rows[:, 0], data_type="phase")
    assert r.m.tolist() == rows[:, 0].astype(int).tolist()
    np.testing.assert_allclose(r.dev, rows[:, 1], rtol=_PRINTED)


def test_theo1_matches_stable32() -> None:
    rows = np.array(THEO1)
    r = allan.theo1(phase_dat(), 1.0, taus=0.75 * rows[:, 0], data_type="phase", noise_type=0)
    assert r.m.tolist() == rows[:, 0].astype(int).tolist()
    np.testing.assert_allclose(r.tau, 0.75 * rows[:, 0])
    np.testing.assert_allclose(r.dev, rows[:, 1], rtol=_PRINTED)
    np.testing.assert_array_equal(r.n, (1001 - r.m) * (r.m // 2))


def test_rate_and_phase_input_agree() -> None:
    y = nbs14_1000()
    for kind in ("totdev", "mtotdev", "htotdev", "theo1"):
        a = getattr(allan, kind)(y, 1.0, taus="octave", noise_type=0)
        b = getattr(allan, kind)(phase_dat(), 1.0, taus="octave", data_type="phase",
                                 noise_type=0)
        np.testing.assert_allclose(a.dev, b.dev, rtol=1e-9)


def _records(n: int) -> list[np.ndarray]:
    rng = np.random.default_rng(20261222)
    w = rng.standard_normal(n)
    return [np.cumsum(w),                                              # white rate
            np.cumsum(np.cumsum(rng.standard_normal(n))) * 1e-2 + np.cumsum(w)
            + 1e3 * np.arange(n),                                      # + rate random walk
            w]                                                         # white angle


def test_totvar_fft_equals_direct_sum() -> None:
    for x in _records(2500):
        m = np.arange(1, (x.size - 1) // 2 + 1)
        a = total.totvar_sums(x, m)
        b = total.totvar_sums_direct(x, m)
        np.testing.assert_allclose(a, b, rtol=1e-10)      # the gate; seen: 2e-13


def test_theo1_fft_equals_direct_sum() -> None:
    for x in _records(6000):
        m = np.array([10, 64, 66, 130, 512, 1000, 2048, 4000, 5998])
        a = theo.theo1_sums(x, m)
        b = theo.theo1_sums_direct(x, m)
        np.testing.assert_allclose(a, b, rtol=1e-10)      # the engine's gate


def test_theo1_lag_engine_within_its_error_estimate() -> None:
    rng = np.random.default_rng(29)
    n = 3000
    t = np.arange(n, dtype=np.float64)
    records = _records(n) + [np.cumsum(rng.standard_normal(n)) + 1e-3 * t ** 2 + 5.0 * t,
                             np.cumsum(np.cumsum(rng.standard_normal(n)))]
    gated = 0
    for x in records:
        rec = theo_lag.LagRecord.make(x, n - 1)
        for m in (10, 16, 64, 256, 1000, 1500, 2000, 2500, 2990, 2998):
            v, err, ok = theo_lag.theo1_lag_sums(rec, m)
            d = theo.theo1_sums_direct(x, [m])[0, 0]
            assert abs(v - d) <= err, (m, v, d, err)
            if ok:
                assert err <= 1e-10 * abs(v)
            gated += not ok
    assert 0 < gated < 15          # the few-term largest m go to the blocked expansion


def test_theo1_kernel_and_corner_equal_their_direct_sums() -> None:
    for m in (2, 10, 64, 130, 1000):
        lag = np.arange(m)
        want = sum((2 * np.maximum(0, u - lag) - np.maximum(0, u - np.abs(lag - (m - u)))) / u
                   for u in range(1, m // 2 + 1))
        np.testing.assert_allclose(theo_lag.g_kernel(m).astype(float), want, rtol=0,
                                   atol=1e-14 * m)   # the float64 sum here
    rng = np.random.default_rng(3)
    for m in (2, 10, 34, 300):
        z = np.cumsum(rng.standard_normal((2, m + 3)), axis=1) * 1e3 + 7.0
        f, err = theo_lag.corner_sums(z, m)
        want = [sum(float(np.dot(z[r, :u], z[r, m - 2 * u:m - u])) / u
                    for u in range(1, m // 2 + 1)) for r in range(2)]
        assert np.all(np.abs(f - want) <= err)


def test_theo1_blocks_equal_one_record() -> None:
    # the expansion on a whole record (no blocks, no fallback) equals the direct sum
    x = _records(3000)[0]
    for m in (66, 400, 2998):
        v, bound = theo._theo1_fft(x[None, :], m)
        d = theo.theo1_sums_direct(x, [m])[0, 0]
        assert abs(v[0] - d) <= bound[0]


def test_identified_noise_and_shapes() -> None:
    x = _records(1500)[0]
    cols = np.stack([x, 2.0 * x], axis=1)
    for kind in ("totdev", "mtotdev", "ttotdev", "htotdev", "theo1"):
        r = getattr(allan, kind)(cols, 10.0, taus=4, data_type="phase")
        assert r.kind == kind and r.dev.shape == (r.m.size, 2)
        assert r.alpha is not None and r.alpha.shape == r.dev.shape
        np.testing.assert_allclose(r.dev[:, 1], 2.0 * r.dev[:, 0], rtol=1e-12)
        assert np.all(r.lo <= r.dev) and np.all(r.hi >= r.dev)


def test_bad_arguments() -> None:
    x = phase_dat()
    with pytest.raises(ValueError):
        allan.totdev(x, 1.0, taus=[600.0], data_type="phase")
    with pytest.raises(ValueError):
        allan.theo1(x, 1.0, taus=[3.0], data_type="phase")
    with pytest.raises(ValueError):
        allan.htotdev(x, 1.0, data_type="phase", noise_type=5)
    with pytest.raises(ValueError):
        theo.theo1_sums(x, [11])


def test_mtotdev_stable32_153_table_is_bias_removed() -> None:
    # Stable32 1.53's all-tau MTOTDEV table is the 1.60 value divided by the square root of
    # MTOTVAR's bias for the row's noise type (0.73 white FM, 0.83 flicker PM: Howe &
    # Vernotte 1999; Riley, CI2): ours (unbiased as 1.60 prints it) times that factor
    bias = {0: 0.73, 1: 0.83, -1: 0.70, -2: 0.69, 2: 0.94}
    rows = np.array(MTOTDEV_ALL_153)
    r = allan.mtotdev(phase_dat(), 1.0, taus=rows[:, 0], data_type="phase", noise_type=0)
    want = rows[:, 2] * np.sqrt([bias[int(a)] for a in rows[:, 1]])
    np.testing.assert_allclose(r.dev, want, rtol=_PRINTED)
