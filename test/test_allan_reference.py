"""allan_ros.allan.deviations against published reference values (NIST / Stable32).

Sources (numbers carried over as literal tables; the reference files are not read here):

* NBS14 10-point and 1000-point data sets and their published deviations: W. J. Riley, "The
  Calculation of Time Domain Frequency Stability" (Table III) and NIST SP 1065 pp. 107-108, as
  transcribed in allantools (tests/nbs14) -> /work/shared/reference/nist/nbs14.json.
* PHASE.DAT (the NBS14 1000-point set integrated to phase with its mean removed, distributed
  with Stable32) and the Stable32 1.60 result tables phase_dat_<kind>.txt (all taus, without
  confidence intervals) and phase_dat_<kind>_octave.txt (octave taus with Min/Max Sigma at
  confidence factor 0.683) -> /work/shared/reference/nist/.

PHASE.DAT is regenerated here from the NBS14 recipe: n[0] = 1234567890,
n[i+1] = 16807 n[i] mod 2147483647, y = n / 2147483647 (1000 values), x = [0, cumsum(y - mean)].
"""

from __future__ import annotations

import numpy as np
import pytest

from allan_ros import allan

KINDS = ("adev", "oadev", "mdev", "hdev", "ohdev", "tdev")


def nbs14_1000() -> np.ndarray:
    """The NBS14 1000-point fractional-frequency set (Lehmer generator, see module doc)."""
    n = np.empty(1000, dtype=np.int64)
    n[0] = 1234567890
    for i in range(999):
        n[i + 1] = (16807 * int(n[i])) % 2147483647
    return n / 2147483647.0


def phase_dat() -> np.ndarray:
    """PHASE.DAT: the 1000-point set integrated (tau0 = 1 s) with its mean removed."""
    y = nbs14_1000()
    return np.concatenate([[0.0], np.cumsum(y - y.mean())])


def test_generator_check_values() -> None:
    # nbs14.json: "Check: n[1]=395529916, n[2]=1209410747, n[3]=633705974"
    y = nbs14_1000()
    assert np.round(y[1:4] * 2147483647).astype(np.int64).tolist() == [
        395529916, 1209410747, 633705974]
    x = phase_dat()
    assert x.shape == (1001,)
    # PHASE.DAT header: Maximum = 4.356529e+00, Minimum = -4.707879e+00, Average = -5.403683e-01
    assert x.max() == pytest.approx(4.356529, rel=1e-6)
    assert x.min() == pytest.approx(-4.707879, rel=1e-6)
    assert x.mean() == pytest.approx(-5.403683e-01, rel=1e-6)


# NBS14 10-point set (nbs14.json "nbs14_10point"; Riley Table III, SP1065 p. 107), tau0 = 1 s
NBS14_10_FREQ = [892.0, 809.0, 823.0, 798.0, 671.0, 644.0, 883.0, 903.0, 677.0]
NBS14_10_PHASE = [0.00000, 103.11111, 123.22222, 157.33333, 166.44444, 48.55555, -96.33333,
                  -2.22222, 111.88889, 0.00000]
NBS14_10 = {  # tau = 1, 2 s
    "adev": [91.22945, 115.8082],
    "oadev": [91.22945, 85.95287],
    "mdev": [91.22945, 74.78849],
    "hdev": [70.80608, 116.7980],
    "ohdev": [70.80607, 85.61487],
    "tdev": [52.67135, 86.35831],
}
# NBS14 1000-point set (nbs14.json "nbs14_1000point"; SP1065 p. 108), tau = 1, 10, 100 s
NBS14_1000 = {
    "adev": [2.922319e-01, 9.965736e-02, 3.897804e-02],
    "oadev": [2.922319e-01, 9.159953e-02, 3.241343e-02],
    "mdev": [2.922319e-01, 6.172376e-02, 2.170921e-02],
    "hdev": [2.943883e-01, 1.052754e-01, 3.910860e-02],
    "ohdev": [2.943883e-01, 9.581083e-02, 3.237638e-02],
    "tdev": [1.687202e-01, 3.563623e-01, 1.253382e+00],
}


@pytest.mark.parametrize("kind", KINDS)
def test_nbs14_10point_freq(kind: str) -> None:
    r = getattr(allan, kind)(NBS14_10_FREQ, 1.0, taus=[1.0, 2.0])
    assert r.m.tolist() == [1, 2]
    np.testing.assert_allclose(r.dev, NBS14_10[kind], rtol=1e-6)


@pytest.mark.parametrize("kind", KINDS)
def test_nbs14_10point_phase(kind: str) -> None:
    # the published phase values are rounded to 1e-5, i.e. rel ~1e-7 of the differences
    r = getattr(allan, kind)(NBS14_10_PHASE, 1.0, taus=[1.0, 2.0], data_type="phase")
    np.testing.assert_allclose(r.dev, NBS14_10[kind], rtol=1e-6)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("data_type", ["rate", "phase"])
def test_nbs14_1000point(kind: str, data_type: str) -> None:
    data = nbs14_1000() if data_type == "rate" else phase_dat()
    r = getattr(allan, kind)(data, 1.0, taus=[1.0, 10.0, 100.0], data_type=data_type)
    assert r.m.tolist() == [1, 10, 100]
    np.testing.assert_allclose(r.dev, NBS14_1000[kind], rtol=1e-6)


# Stable32 1.60, PHASE.DAT, octave taus: (AF, #, alpha, Min Sigma, Sigma, Max Sigma)
STABLE32_OCTAVE = {
    "adev": [  # phase_dat_adev_octave.txt
        (1, 999, 0, 2.8515e-01, 2.9223e-01, 2.9987e-01),
        (2, 499, 0, 1.9787e-01, 2.0510e-01, 2.1319e-01),
        (4, 249, 0, 1.4201e-01, 1.4943e-01, 1.5815e-01),
        (8, 124, 0, 1.0254e-01, 1.1013e-01, 1.1971e-01),
        (16, 61, 0, 5.6510e-02, 6.2381e-02, 7.0567e-02),
        (32, 30, 0, 4.9153e-02, 5.6233e-02, 6.7635e-02),
        (64, 14, 0, 2.7109e-02, 3.2550e-02, 4.3537e-02),
        (128, 6, 0, 2.6481e-02, 3.3855e-02, 5.5744e-02),
    ],
    "oadev": [  # phase_dat_oadev_octave.txt
        (1, 999, 0, 2.8515e-01, 2.9223e-01, 2.9987e-01),
        (2, 997, 0, 1.9520e-01, 2.0102e-01, 2.0738e-01),
        (4, 993, 0, 1.3931e-01, 1.4479e-01, 1.5098e-01),
        (8, 985, 0, 1.0038e-01, 1.0570e-01, 1.1198e-01),
        (16, 969, 0, 5.7696e-02, 6.1915e-02, 6.7217e-02),
        (32, 937, 0, 4.3654e-02, 4.8082e-02, 5.4202e-02),
        (64, 873, 0, 3.1755e-02, 3.6237e-02, 4.3377e-02),
        (128, 745, 0, 2.3045e-02, 2.7674e-02, 3.7027e-02),
    ],
    "mdev": [  # phase_dat_mdev_octave.txt
        (1, 999, 0, 2.8515e-01, 2.9223e-01, 2.9987e-01),
        (2, 996, 0, 1.5336e-01, 1.5821e-01, 1.6355e-01),
        (4, 990, 0, 1.0322e-01, 1.0780e-01, 1.1304e-01),
        (8, 978, 0, 6.9840e-02, 7.4192e-02, 7.9481e-02),
        (16, 954, 0, 3.8022e-02, 4.1376e-02, 4.5809e-02),
        (32, 906, 0, 3.0466e-02, 3.4255e-02, 3.9933e-02),
        (64, 810, 0, 2.3687e-02, 2.7871e-02, 3.5511e-02),
        (128, 618, 0, 1.4874e-02, 1.8669e-02, 2.8584e-02),
    ],
    "hdev": [  # phase_dat_hdev_octave.txt
        (1, 998, 0, 2.8635e-01, 2.9439e-01, 3.0315e-01),
        (2, 498, 0, 1.9887e-01, 2.0716e-01, 2.1659e-01),
        (4, 248, 0, 1.4054e-01, 1.4890e-01, 1.5896e-01),
        (8, 123, 0, 1.0744e-01, 1.1649e-01, 1.2829e-01),
        (16, 60, 0, 5.3296e-02, 5.9589e-02, 6.8811e-02),
        (32, 29, 0, 4.6987e-02, 5.4697e-02, 6.8092e-02),
        (64, 13, 0, 2.4870e-02, 3.0569e-02, 4.3652e-02),
        (128, 5, 0, 2.8841e-02, 3.8060e-02, 7.3807e-02),
    ],
    "ohdev": [  # phase_dat_ohdev_octave.txt
        (1, 998, 0, 2.8635e-01, 2.9439e-01, 3.0315e-01),
        (2, 995, 0, 1.9491e-01, 2.0125e-01, 2.0825e-01),
        (4, 989, 0, 1.3777e-01, 1.4368e-01, 1.5043e-01),
        (8, 977, 0, 1.0388e-01, 1.0987e-01, 1.1704e-01),
        (16, 953, 0, 5.6173e-02, 6.0638e-02, 6.6369e-02),
        (32, 905, 0, 4.0664e-02, 4.5095e-02, 5.1382e-02),
        (64, 809, 0, 2.9271e-02, 3.3824e-02, 4.1477e-02),
        (128, 617, 0, 2.3761e-02, 2.9147e-02, 4.1367e-02),
    ],
    "tdev": [  # phase_dat_tdev_octave.txt
        (1, 999, 0, 1.6463e-01, 1.6872e-01, 1.7313e-01),
        (2, 996, 0, 1.7709e-01, 1.8268e-01, 1.8885e-01),
        (4, 990, 0, 2.3838e-01, 2.4895e-01, 2.6106e-01),
        (8, 978, 0, 3.2258e-01, 3.4268e-01, 3.6710e-01),
        (16, 954, 0, 3.5123e-01, 3.8221e-01, 4.2317e-01),
        (32, 906, 0, 5.6287e-01, 6.3287e-01, 7.3777e-01),
        (64, 810, 0, 8.7525e-01, 1.0298e+00, 1.3122e+00),
        (128, 618, 0, 1.0992e+00, 1.3797e+00, 2.1124e+00),
    ],
}

# Stable32 1.60, PHASE.DAT, all-tau tables (no confidence intervals listed there): a spread of
# rows (AF, #, alpha, Sigma)
STABLE32_FULL = {
    "adev": [  # phase_dat_adev.txt, rows 18 of 125
        (1, 999, 0, 2.9223e-01),
        (8, 124, 0, 1.1013e-01),
        (16, 61, 0, 6.2381e-02),
        (23, 42, 0, 4.9683e-02),
        (30, 32, 0, 5.8551e-02),
        (37, 26, 0, 4.6495e-02),
        (45, 21, 0, 4.0104e-02),
        (52, 18, 0, 4.8085e-02),
        (59, 15, 0, 3.7013e-02),
        (67, 13, 0, 4.0879e-02),
        (77, 11, 0, 2.9515e-02),
        (91, 9, 0, 3.3019e-02),
        (107, 8, 1, 3.8396e-02),
        (121, 7, 1, 2.1198e-02),
        (135, 6, 1, 3.8878e-02),
        (152, 5, 1, 1.7911e-02),
        (176, 4, 1, 2.0248e-02),
        (197, 4, 1, 1.0839e-02),
    ],
    "oadev": [  # phase_dat_oadev.txt, rows 18 of 139
        (1, 999, 0, 2.9223e-01),
        (9, 983, 0, 9.8404e-02),
        (17, 967, 0, 5.8895e-02),
        (25, 951, 0, 5.1175e-02),
        (33, 935, 0, 4.7873e-02),
        (42, 917, 0, 4.4347e-02),
        (50, 901, 0, 3.9502e-02),
        (58, 885, 0, 3.7180e-02),
        (66, 869, 0, 3.6055e-02),
        (77, 847, 0, 3.5298e-02),
        (93, 815, 0, 3.3540e-02),
        (109, 783, 1, 3.0793e-02),
        (125, 751, 1, 2.8233e-02),
        (143, 715, 1, 2.4561e-02),
        (167, 667, 1, 2.0640e-02),
        (191, 619, 1, 1.7511e-02),
        (215, 571, 1, 1.4600e-02),
        (247, 507, 1, 1.1195e-02),
    ],
    "mdev": [  # phase_dat_mdev.txt, rows 18 of 139
        (1, 999, 0, 2.9223e-01),
        (9, 975, 0, 6.7680e-02),
        (17, 951, 0, 3.9975e-02),
        (25, 927, 0, 3.6766e-02),
        (33, 903, 0, 3.3781e-02),
        (42, 876, 0, 3.0040e-02),
        (50, 852, 0, 2.8742e-02),
        (58, 828, 0, 2.8320e-02),
        (66, 804, 0, 2.7653e-02),
        (77, 771, 0, 2.5738e-02),
        (93, 723, 0, 2.2778e-02),
        (109, 675, 1, 2.0639e-02),
        (125, 627, 1, 1.8998e-02),
        (143, 573, 1, 1.6790e-02),
        (167, 501, 1, 1.2731e-02),
        (191, 429, 1, 8.3238e-03),
        (215, 357, 1, 5.4146e-03),
        (247, 261, 1, 4.2609e-03),
    ],
    "hdev": [  # phase_dat_hdev.txt, rows 18 of 125
        (1, 998, 0, 2.9439e-01),
        (8, 123, 0, 1.1649e-01),
        (16, 60, 0, 5.9589e-02),
        (23, 41, 0, 4.7835e-02),
        (30, 31, 0, 5.8132e-02),
        (37, 25, 0, 4.7077e-02),
        (45, 20, 0, 3.4595e-02),
        (52, 17, 0, 4.5796e-02),
        (59, 14, 0, 3.6985e-02),
        (67, 12, 0, 4.1555e-02),
        (77, 10, 0, 2.8289e-02),
        (91, 8, 0, 3.1256e-02),
        (107, 7, 1, 3.8702e-02),
        (121, 6, 1, 2.0560e-02),
        (135, 5, 1, 4.2327e-02),
        (152, 4, 1, 1.8385e-02),
        (176, 3, 1, 1.7524e-02),
        (197, 3, 1, 1.2963e-02),
    ],
    "ohdev": [  # phase_dat_ohdev.txt, rows 18 of 139
        (1, 998, 0, 2.9439e-01),
        (9, 974, 0, 1.0296e-01),
        (17, 950, 0, 5.6677e-02),
        (25, 926, 0, 4.8357e-02),
        (33, 902, 0, 4.5068e-02),
        (42, 875, 0, 4.2317e-02),
        (50, 851, 0, 3.6968e-02),
        (58, 827, 0, 3.4692e-02),
        (66, 803, 0, 3.3815e-02),
        (77, 770, 0, 3.3409e-02),
        (93, 722, 0, 3.3084e-02),
        (109, 674, 1, 3.1334e-02),
        (125, 626, 1, 2.9671e-02),
        (143, 572, 1, 2.5501e-02),
        (167, 500, 1, 2.1407e-02),
        (191, 428, 1, 1.7846e-02),
        (215, 356, 1, 1.4316e-02),
        (247, 260, 1, 1.1150e-02),
    ],
    "tdev": [  # phase_dat_tdev.txt, rows 18 of 139
        (1, 999, 0, 1.6872e-01),
        (9, 975, 0, 3.5167e-01),
        (17, 951, 0, 3.9236e-01),
        (25, 927, 0, 5.3067e-01),
        (33, 903, 0, 6.4362e-01),
        (42, 876, 0, 7.2843e-01),
        (50, 852, 0, 8.2972e-01),
        (58, 828, 0, 9.4834e-01),
        (66, 804, 0, 1.0537e+00),
        (77, 771, 0, 1.1442e+00),
        (93, 723, 0, 1.2230e+00),
        (109, 675, 1, 1.2989e+00),
        (125, 627, 1, 1.3711e+00),
        (143, 573, 1, 1.3862e+00),
        (167, 501, 1, 1.2275e+00),
        (191, 429, 1, 9.1790e-01),
        (215, 357, 1, 6.7211e-01),
        (247, 261, 1, 6.0763e-01),
    ],
}


@pytest.mark.parametrize("kind", KINDS)
def test_stable32_octave_table(kind: str) -> None:
    rows = np.array(STABLE32_OCTAVE[kind])
    x = phase_dat()
    r = getattr(allan, kind)(x, 1.0, taus="octave", data_type="phase")
    # our octave grid is the allantools one (m up to the last estimate with >= 2 terms);
    # Stable32 stops at its stop ratio N/4 (N/5 for adev, hdev): its rows are a prefix of ours
    k = len(rows)
    assert r.m[:k].tolist() == rows[:, 0].astype(int).tolist()
    assert r.n[:k].tolist() == rows[:, 1].astype(int).tolist()
    np.testing.assert_allclose(r.dev[:k], rows[:, 4], rtol=1e-4)
    # Stable32 identifies white FM (alpha 0) at every octave tau. Where our rule
    # (noise_ident) also settles on white FM the bounds agree to 1e-3 (the residual, ~4e-4,
    # is systematic: Stable32's intervals are very slightly narrower; the table's 5-digit
    # rounding alone is 5e-5). Where the record is too short to exclude other types our
    # band is the widest plausible one: never narrower than Stable32's.
    assert np.all(rows[:, 2] == 0)
    same = r.alpha[:k] == 0
    assert same.sum() >= k - 3 and np.all(same[: k - 3])
    np.testing.assert_allclose(r.lo[:k][same], rows[same, 3], rtol=1e-3)
    np.testing.assert_allclose(r.hi[:k][same], rows[same, 5], rtol=1e-3)
    assert np.all(r.lo[:k] <= rows[:, 3] * (1 + 1e-3))
    assert np.all(r.hi[:k] >= rows[:, 5] * (1 - 1e-3))
    r0 = getattr(allan, kind)(x, 1.0, taus=rows[:, 0], data_type="phase",
                              noise_type=rows[:, 2].astype(int))
    np.testing.assert_allclose(r0.lo, rows[:, 3], rtol=1e-3)
    np.testing.assert_allclose(r0.hi, rows[:, 5], rtol=1e-3)
    assert r0.confidence == 0.683


@pytest.mark.parametrize("kind", KINDS)
def test_stable32_full_table_rows(kind: str) -> None:
    rows = np.array(STABLE32_FULL[kind])
    x = phase_dat()
    r = getattr(allan, kind)(x, 1.0, taus=rows[:, 0], data_type="phase", noise_type=0)
    assert r.m.tolist() == rows[:, 0].astype(int).tolist()
    assert r.n.tolist() == rows[:, 1].astype(int).tolist()
    np.testing.assert_allclose(r.dev, rows[:, 3], rtol=1e-4)


@pytest.mark.parametrize("kind", KINDS)
def test_stable32_noise_id_where_lag1_applies(kind: str) -> None:
    # Stable32's Alpha column vs the lag-1 autocorrelation identification, for the rows with
    # at least 30 decimated points (beyond that Stable32 switches to other estimators)
    rows = np.array(STABLE32_FULL[kind])
    x = phase_dat()
    dmax = 3 if kind in ("hdev", "ohdev") else 2
    checked = 0
    for m, _n, alpha, _dev in rows:
        if len(x[:: int(m)]) >= 30:
            assert allan.noise_id(x, int(m), dmax=dmax) == int(alpha), m
            checked += 1
    assert checked >= 5
