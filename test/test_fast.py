"""Tests of allan_ros.allan.fast: FFT-cost overlapping Allan sums against a direct reference.

The reference is an independent direct loop over m (written here, not allan.oavar_sums). To make
the reference itself exact, the test data are put on a dyadic grid: rate samples are multiples
of 2^-q and small enough that every partial sum (the angle) and every second difference
x[j+2m] - 2 x[j+m] + x[j] is exact in float64; the only rounding of the reference is then the
final sum of squares (relative error ~ log2(N) u).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import lfilter

from allan_ros.allan.fast import _fast_impl, _plan, oavar_sums_fast

REL = 1e-9


def direct_reference(x: np.ndarray, ms: np.ndarray) -> np.ndarray:
    """sum_j (x[j+2m] - 2 x[j+m] + x[j])^2 for every m, by a plain loop (axis 0)."""
    n = x.shape[0]
    cols = x.reshape(n, -1).T.copy()  # contiguous columns: pairwise summation in np.sum
    out = np.empty((ms.size, cols.shape[0]))
    for i, m in enumerate(ms.tolist()):
        d = cols[:, 2 * m :] - 2.0 * cols[:, m : n - m] + cols[:, : n - 2 * m]
        out[i] = np.sum(d * d, axis=1)
    return out.reshape((ms.size,) + x.shape[1:])


def dyadic_angle(rate: np.ndarray, q: int = 20) -> np.ndarray:
    """Quantise rate to multiples of 2^-q and integrate exactly (asserts exactness)."""
    r = np.round(rate * 2.0**q) / 2.0**q
    x = np.cumsum(r, axis=0)
    assert np.max(np.abs(x)) < 2.0 ** (50 - q), "angle too large for exact dyadic integration"
    return x


def make(kind: str, n: int, cols: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    w = rng.standard_normal((n, cols))
    if kind == "white":  # white rate noise (angle random walk)
        rate = w
    elif kind == "white_bias":  # large bias: 1e4 x the noise
        rate = 1e4 + w
    elif kind == "flicker":  # 1/f rate noise approximated by a bank of first-order filters
        rate = np.zeros((n, cols))
        for tc in np.logspace(0.5, np.log10(n), 6):
            phi = np.exp(-1.0 / tc)
            rate += lfilter(
                [np.sqrt(1 - phi * phi)], [1.0, -phi], rng.standard_normal((n, cols)), axis=0
            )
        rate += 0.05 * w
    elif kind == "random_walk":  # rate random walk plus a little white noise
        rate = np.cumsum(w, axis=0) * 0.02 + 0.5 * rng.standard_normal((n, cols))
    elif kind == "ramp":  # rate ramp, bias and white noise
        t = np.arange(n, dtype=np.float64)[:, None]
        rate = 3e3 + 1e-2 * t + w
    elif kind == "quantization":  # white angle noise: x itself white
        return np.round(w * 2.0**20) / 2.0**20
    else:
        raise AssertionError(kind)
    return dyadic_angle(rate)


def check_all_m(x: np.ndarray, ms: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    n = x.shape[0]
    if ms is None:
        ms = np.arange(1, (n - 1) // 2 + 1)
    s, count = oavar_sums_fast(x, ms)
    ref = direct_reference(x, ms)
    assert s.shape == ref.shape
    np.testing.assert_array_equal(count, n - 2 * ms)
    assert count.dtype == np.int64
    rel = np.abs(s - ref) / np.abs(ref)
    worst = rel.max(axis=-1) if rel.ndim > 1 else rel
    assert np.all(rel <= REL), f"max rel err {rel.max():.3g} at m={ms[np.argmax(worst)]}"
    return s, ref


@pytest.fixture
def band_calls(monkeypatch: pytest.MonkeyPatch) -> list:
    """Every band the engine computes, as (m_lo, m_hi, K) in call order (K = 0: whole)."""
    from allan_ros.allan import fast

    calls: list[tuple[int, int, int]] = []
    real = fast._band_rows

    def spy(xr, ms, big_k):
        calls.append((int(ms[0]), int(ms[-1]), big_k))
        return real(xr, ms, big_k)

    monkeypatch.setattr(fast, "_band_rows", spy)
    return calls


@pytest.mark.parametrize(
    "kind,n,seed",
    [
        ("white", 3001, 1),
        ("white", 100_000, 2),
        ("white_bias", 20_000, 3),
        ("flicker", 20_000, 4),
        ("random_walk", 20_000, 5),
        ("ramp", 12_000, 6),
        ("quantization", 20_000, 7),
    ],
)
def test_every_m_matches_direct(kind: str, n: int, seed: int) -> None:
    x = make(kind, n, 1, seed)[:, 0]
    check_all_m(x)


def test_multicolumn_and_column_independence() -> None:
    x = np.concatenate([make("white", 8000, 2, 11), make("random_walk", 8000, 1, 12)], axis=1)
    s, _ = check_all_m(x)
    assert s.shape == (3999, 3)
    # each column equals the 1-D result of that column
    ms = np.arange(1, 4000)
    for k in range(3):
        sk, _ = oavar_sums_fast(x[:, k], ms)
        np.testing.assert_allclose(s[:, k], sk, rtol=1e-12)


def test_bound_is_valid_for_the_raw_fast_result() -> None:
    """Without the fallback, |fast - exact| <= bound at every m, and the bound is not vacuous."""
    for kind, seed in [("white", 21), ("flicker", 22), ("random_walk", 23), ("white_bias", 24)]:
        x = make(kind, 30_000, 1, seed)
        ms = np.arange(1, 15_000)
        s, _, bound, direct, _ = _fast_impl(x, ms, fallback=False, force="fast")
        assert not direct.any()
        ref = direct_reference(x, ms)
        err = np.abs(s - ref)
        assert np.all(err <= bound), f"{kind}: bound violated at m={ms[np.argmax(err - bound)]}"
        ok = bound <= 1e-10 * s
        # the fast path is accepted at most averaging factors (fallback only where needed)
        assert ok.mean() > 0.8, f"{kind}: fast result accepted at only {ok.mean():.2%} of m"


def test_fallback_used_where_bound_fails() -> None:
    # pure rate random walk: at short m the second differences are tiny against the angle
    rng = np.random.default_rng(31)
    n = 6000
    x = dyadic_angle(np.cumsum(rng.standard_normal((n, 1)), axis=0) * 0.01)
    ms = np.arange(1, (n - 1) // 2 + 1)
    s, _, _, direct, _ = _fast_impl(x, ms)
    ref = direct_reference(x, ms)
    assert np.all(np.abs(s - ref) <= REL * ref)
    assert direct.any()


def test_dense_grid_unsorted_duplicates_and_1d_shapes() -> None:
    x = make("flicker", 50_000, 2, 41)
    ms = np.unique(np.round(np.logspace(0, np.log10(24_999), 300)).astype(np.int64))
    ms_shuffled = np.concatenate([ms[::-1], ms[:5]])
    s, count = oavar_sums_fast(x, ms_shuffled)
    ref = direct_reference(x, ms_shuffled)
    assert s.shape == (ms_shuffled.size, 2)
    assert np.all(np.abs(s - ref) <= REL * ref)
    np.testing.assert_array_equal(count, 50_000 - 2 * ms_shuffled)
    s1, c1 = oavar_sums_fast(x[:, 0], ms)
    assert s1.shape == (ms.size,) and c1.shape == (ms.size,)


@pytest.mark.parametrize("n", [3, 4, 5, 6, 7, 33, 64, 65, 129, 257])
def test_small_n_every_m(n: int) -> None:
    x = make("white", n, 2, n)
    check_all_m(x)
    check_all_m(x[:, 0])


def test_m_max_and_m_one() -> None:
    x = make("random_walk", 10_001, 1, 51)[:, 0]
    for ms in (np.array([1]), np.array([5000]), np.array([1, 5000]), np.array([4999, 2, 1])):
        check_all_m(x, ms)


def test_band_plan_covers_each_m_once() -> None:
    for n in (3, 100, 5000, 10**6, 4_300_000):
        ms = np.arange(1, (n - 1) // 2 + 1)
        bands = _plan(n, ms)
        got = np.concatenate([b for b, _ in bands])
        np.testing.assert_array_equal(got, ms)
        for b, big_k in bands:
            if big_k:
                assert big_k >= 8 * b[-1] and 3 * big_k <= n


def test_pure_line_and_constant_give_zero() -> None:
    n = 1000
    x = np.arange(n, dtype=np.float64) * 0.25 + 7.0
    s, _ = oavar_sums_fast(x, np.arange(1, 500))
    np.testing.assert_array_equal(s, 0.0)
    s, _ = oavar_sums_fast(np.full((n, 2), 3.5), np.array([1, 10, 499]))
    np.testing.assert_array_equal(s, 0.0)


def test_integer_input_and_integer_valued_float_m() -> None:
    rng = np.random.default_rng(61)
    x = np.cumsum(rng.integers(-5, 6, size=4000))
    ms = np.array([1.0, 7.0, 1999.0])
    s, count = oavar_sums_fast(x, ms)
    ref = direct_reference(x.astype(np.float64), ms.astype(np.int64))
    assert np.all(np.abs(s - ref) <= REL * ref)
    assert count.dtype == np.int64


def test_empty_m() -> None:
    s, count = oavar_sums_fast(np.zeros((10, 3)), np.array([], dtype=np.int64))
    assert s.shape == (0, 3) and count.shape == (0,)


@pytest.mark.parametrize(
    "x,m",
    [
        (np.zeros(10), np.array([0])),
        (np.zeros(10), np.array([-1])),
        (np.zeros(10), np.array([5])),  # N - 2m = 0
        (np.zeros(2), np.array([1])),
        (np.zeros(10), np.array([1.5])),
        (np.zeros(10), np.array([[1]])),
        (np.zeros((10, 2, 2)), np.array([1])),
        (np.array([0.0, np.nan, 1.0, 2.0, 3.0]), np.array([1])),
        (np.array([0.0, np.inf, 1.0, 2.0, 3.0]), np.array([1])),
        (np.array(["a", "b", "c"]), np.array([1])),
        (np.zeros((10, 0)), np.array([1])),
    ],
)
def test_bad_arguments(x: np.ndarray, m: np.ndarray) -> None:
    with pytest.raises(ValueError):
        oavar_sums_fast(x, m)


def test_oadev_all_taus_uses_the_fast_engine_and_matches_direct(monkeypatch) -> None:
    """allan.oadev(taus='all') goes through oavar_sums_fast and equals the direct loop."""
    from allan_ros import allan
    from allan_ros.allan import fast

    rng = np.random.default_rng(11)
    y = rng.standard_normal((4001, 2)) + 50.0  # with a large bias
    calls = []
    real = fast.oavar_sums_fast

    def spy(x, m):
        calls.append(len(m))
        return real(x, m)

    monkeypatch.setattr(fast, "oavar_sums_fast", spy)
    r = allan.oadev(y, 10.0, taus="all")
    assert calls and calls[0] == r.m.size >= allan.FAST_MIN_TAUS
    x = np.vstack([np.zeros((1, 2)), np.cumsum(y - y.mean(axis=0), axis=0) / 10.0])
    s, c = allan.oavar_sums(x, r.m)
    direct = np.sqrt(s / (2 * r.tau[:, None] ** 2 * c[:, None]))
    np.testing.assert_allclose(r.dev, direct, rtol=1e-9)
    calls.clear()
    allan.oadev(y, 10.0, taus="octave")  # few taus: the direct loop
    assert not calls


def test_two_level_autocorrelation_matches_plain_fft() -> None:
    """The blocked (2-D) autocorrelation of long records equals the zero-padded FFT one."""
    import scipy.fft as sfft

    from allan_ros.allan.fast_primitives import _AC_BLOCK, _autocorr_blocked

    rng = np.random.default_rng(71)
    for n in (3 * _AC_BLOCK, 3 * _AC_BLOCK + 17, 5 * _AC_BLOCK - 1):
        z = rng.standard_normal(n)
        f = sfft.rfft(z, 2 * n)
        ref = sfft.irfft(f.real**2 + f.imag**2, 2 * n)[:n]
        got = _autocorr_blocked(z, n - 1)
        assert got.shape == (n,)
        lags = [0, 1, _AC_BLOCK - 1, _AC_BLOCK, _AC_BLOCK + 1, 2 * _AC_BLOCK, n - 2, n - 1]
        exact = np.array([z[: n - lag] @ z[lag:] for lag in lags])
        np.testing.assert_allclose(got[lags], exact, rtol=0, atol=1e-9 * (z @ z))
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12 * (z @ z))


def test_two_level_autocorrelation_short_lags_and_many_row_chunks(monkeypatch) -> None:
    """Lags up to a cut well below n (shorter FFT along the blocks), with the block spectra
    computed in several chunks of rows (small blocks) and a partial last block; also on the
    scipy path (numpy < 2 has no FFT out=)."""
    from allan_ros.allan import fast_primitives as fast

    monkeypatch.setattr(fast, "_AC_BLOCK", 64)
    monkeypatch.setattr(fast, "_AC_CHUNK", 64 * 7)  # 7 rows per chunk
    rng = np.random.default_rng(72)
    for fft_out in (True, False):
        monkeypatch.setattr(fast, "_FFT_OUT", fft_out)
        for n, lmax in [(64 * 200 + 13, 64 * 60 + 5), (64 * 150, 64 * 149 + 63), (64 * 90, 64)]:
            z = rng.standard_normal(n)
            got = fast._autocorr_blocked(z, lmax)
            assert got.shape == (lmax + 1,)
            lags = np.unique(np.linspace(0, lmax, 40).astype(int))
            exact = np.array([z[: n - lag] @ z[lag:] for lag in lags])
            np.testing.assert_allclose(got[lags], exact, rtol=0, atol=1e-12 * (z @ z))


def test_long_record_whole_form_and_bound() -> None:
    """Records above _AC_MIN (two-level autocorrelation in the whole-record form)."""
    from allan_ros.allan.fast_kernels import _AC_MIN

    n = _AC_MIN + 40_001
    x = np.concatenate([make("white", n, 1, 81), make("random_walk", n, 1, 82)], axis=1)
    ms = np.unique(
        np.concatenate([[1, 2, 17, 300, 5000], np.linspace(n // 24, (n - 1) // 2, 10)])
    ).astype(np.int64)
    ref = direct_reference(x, ms)
    s, _, bound, direct, _ = _fast_impl(x, ms, fallback=False, force="fast")
    assert not direct.any()
    assert np.all(np.abs(s - ref) <= bound)
    s2, _ = oavar_sums_fast(x, ms)
    assert np.all(np.abs(s2 - ref) <= REL * ref)


def test_chunked_detrend_and_uncached_basis(monkeypatch) -> None:
    """The chunked line removal of long rows (forced on short ones) stays exact."""
    from allan_ros.allan import fast_primitives

    monkeypatch.setattr(fast_primitives, "_BASIS_CACHE_MAX", 1 << 10)
    for kind, seed in [("white_bias", 91), ("ramp", 92), ("random_walk", 93)]:
        check_all_m(make(kind, 9000, 1, seed)[:, 0])


def test_many_batches_spectrum_summation_levels(monkeypatch) -> None:
    """Tiny batches: the cross spectra of many batches are summed over several levels."""
    from allan_ros.allan import fast, fast_kernels, fast_primitives

    monkeypatch.setattr(fast, "_BATCH", 1 << 9)
    monkeypatch.setattr(fast_kernels, "_BATCH", 1 << 9)
    monkeypatch.setattr(fast_primitives, "_BATCH", 1 << 9)
    x = make("flicker", 30_000, 2, 95)
    ms = np.arange(1, 15_000)
    s, _, bound, direct, _ = _fast_impl(x, ms, fallback=False, force="fast")
    ref = direct_reference(x, ms)
    assert not direct.any()
    assert np.all(np.abs(s - ref) <= bound)
    s2, _ = oavar_sums_fast(x, ms)
    assert np.all(np.abs(s2 - ref) <= REL * ref)


def test_plan_is_one_blocked_band_then_the_whole_record() -> None:
    """m <= min(256, n / 24) in blocks of 8 m_hi; every longer m in the whole-record form."""
    from allan_ros.allan.fast import _BETA, _RHO_FIRST

    for n in (30, 3001, 30_000, 514_000, 4_320_000):
        ms = np.arange(1, (n - 1) // 2 + 1)
        bands = _plan(n, ms)
        top = min(_RHO_FIRST, n // (3 * _BETA))
        assert bands[0][1] == _BETA * top and bands[0][0][-1] == top
        assert bands[-1][1] == 0 and bands[-1][0][0] == top + 1
        assert len(bands) == 2


def test_folded_band_retried_in_blocks_where_whole_bound_fails(band_calls: list) -> None:
    """Random walk: short m of the folded band fail the whole-record bound and are redone in
    blocks (not directly); the result still equals the direct sum at every m."""
    calls = band_calls
    n = 30_000
    x = make("random_walk", n, 1, 5)[:, 0]
    s, _ = check_all_m(x)
    whole_lo = next(lo for lo, _, big_k in calls if big_k == 0)
    retried = [(lo, hi) for lo, hi, big_k in calls if big_k and lo >= whole_lo]
    assert retried, calls
    assert all(hi <= n // 24 for _, hi in retried)


def test_folded_band_few_failing_m_go_direct(band_calls: list) -> None:
    """When only a few m of the folded band fail the whole-record bound, the direct sum is
    cheaper than a blocked band: no retry in blocks, the fallback takes them."""
    calls = band_calls
    n = 30_000
    x = make("random_walk", n, 1, 5)
    ms = np.concatenate([[300, 301], np.arange(1300, 15_000, 7)])
    s, _, _, direct, _ = _fast_impl(x, ms)
    assert [(lo, big_k) for lo, _, big_k in calls] == [(300, 0)]  # nothing redone in blocks
    assert direct[:2].all()
    ref = direct_reference(x, ms)
    assert np.all(np.abs(s - ref) <= REL * ref)


def test_longdouble_prefix_sums_of_squares_and_their_bound() -> None:
    """The prefix sums of z^2 are longdouble, within g * total of the exact sums at every index
    asked for (block edges, partial blocks, both ends), and their bound term 12 g E of the
    whole-record form is below u E (it was ~1700 u E in float64)."""
    from fractions import Fraction

    from allan_ros.allan.fast_primitives import _U, _U_LD, _prefix_sq_at

    rng = np.random.default_rng(101)
    n = 3000
    z = rng.standard_normal((2, n)) * np.array([[1.0], [1e6]])
    z[1, ::7] *= 1e-9  # wide dynamic range
    idx = np.array([n, 0, 1, 31, 32, 33, 1024, 1025, 2999, 1500, 31, n - 1])
    p, g = _prefix_sq_at(z, idx)
    assert p.dtype == np.longdouble and p.shape == (2, idx.size)
    assert g <= 200 * _U_LD
    if np.finfo(np.longdouble).nmant >= 63:  # 80-bit x87 extended precision
        assert 12 * g < _U
    for r in range(2):
        exact = [Fraction(0)]
        for k in range(n):
            exact.append(exact[-1] + Fraction(z[r, k]) ** 2)
        total = Fraction(*p[r, 0].as_integer_ratio())
        for j, t in enumerate(idx.tolist()):
            err = abs(Fraction(*p[r, j].as_integer_ratio()) - exact[t])
            assert err <= Fraction(g) * total, (r, t)
        assert exact[n] > 0 and abs(total - exact[n]) <= Fraction(g) * exact[n]


def test_per_m_head_bound_is_valid_and_tighter() -> None:
    """Blocked dot-product head sums with the per-m energies sum_{i<2m} z_i^2 (AM-GM)."""
    from fractions import Fraction

    from allan_ros.allan.fast_primitives import _heads

    rng = np.random.default_rng(102)
    z = np.cumsum(rng.standard_normal((1, 4000)), axis=1)
    ms = np.array([1, 5, 130, 700, 1999])
    e_pref = np.array([[z[0, : 2 * m] @ z[0, : 2 * m] for m in ms]]) * (1 + 1e-12)
    h_glob, b_glob = _heads(z, ms)
    h, b = _heads(z, ms, e_pref)
    np.testing.assert_array_equal(h, h_glob)
    assert np.all(b <= b_glob) and b[0, 0] < 1e-3 * b_glob[0, 0]
    for i, m in enumerate(ms.tolist()):
        exact = sum(Fraction(z[0, j]) * Fraction(z[0, j + m]) for j in range(m))
        assert abs(Fraction(h[0, i]) - exact) <= Fraction(b[0, i])


def test_retry_after_the_whole_record_form(band_calls: list) -> None:
    """Gyro-like angle (white + rate random walk + bias, as in bench/) and rate random walk:
    the whole-record form serves the long m; the m whose bound fails are redone in one
    data-sized blocked band (and, where that fails too, in bands of ratio 16); the raw
    result is within its bound at every m and the final one equals the direct sums."""
    from allan_ros.allan import fast

    calls = band_calls
    rng = np.random.default_rng(103)
    n = 200_000
    rate = 0.08 * rng.standard_normal(n) + np.cumsum(rng.standard_normal(n)) * 1e-4 + 1.0
    gyro = dyadic_angle((rate - rate.mean())[:, None], q=26)
    ms = np.unique(np.round(np.logspace(0, np.log10((n - 1) // 2), 300)).astype(np.int64))
    for x in (gyro, make("random_walk", n, 1, 104)):
        calls.clear()
        s, _, bound, _, _ = _fast_impl(x, ms, fallback=False)
        ref = direct_reference(x, ms)
        assert np.all(np.abs(s - ref) <= bound)
        whole = next(lo for lo, _, big_k in calls if big_k == 0)
        retried = [(lo, hi) for lo, hi, big_k in calls if big_k and lo >= whole]
        assert retried and retried[0][1] <= n // 24
        for lo, hi in retried[1:]:  # where the data-sized band fails: bands of ratio _RHO
            assert retried[0][0] <= lo and hi <= retried[0][1] and hi < fast._RHO * lo
        s2, _ = oavar_sums_fast(x, ms)
        assert np.all(np.abs(s2 - ref) <= REL * ref)


def test_retry_groups_follow_the_predicted_bound(monkeypatch) -> None:
    """The retry groups reach as far down as the predicted bound of their block length
    allows: small block energies give one group over all failing m, large ones groups of
    ratio _RHO; a group whose direct sums are cheaper is left to the direct fallback."""
    from allan_ros.allan import fast

    n = 1_000_000
    xr = np.zeros((1, n))
    band = np.unique(np.round(np.logspace(np.log10(300), np.log10(40_000), 200)).astype(int))
    s = np.ones((1, band.size))
    b = np.full((1, band.size), 1e-6)  # every m failed (but S is trustworthy: b < S / 10)
    monkeypatch.setattr(fast, "_block_energy", lambda xr, k: np.array([1e-9]))
    groups = fast._retry_groups(xr, band, 0, s, b)
    assert len(groups) == 1 and groups[0].size == band.size
    monkeypatch.setattr(fast, "_block_energy", lambda xr, k: np.array([1e9]))
    groups = fast._retry_groups(xr, band, 0, s, b)
    assert len(groups) == 2 and sum(g.size for g in groups) == band.size
    for g in groups:
        assert band[g[-1]] < fast._RHO * band[g[0]]
    few = band[-3:]
    assert fast._retry_groups(xr, few, 0, s[:, -3:], b[:, -3:]) == []  # direct is cheaper


def test_long_lags_as_dot_products_on_a_dense_grid() -> None:
    """Dense grids: the whole-record autocorrelation stops at a lag cut below the longest lag
    (shorter FFT, also in the two-level form); the longer lags are dot products. Exact
    within the bound and rel 1e-9 after the fallback, on both FFT paths."""
    from allan_ros.allan.fast_kernels import _AC_MIN, _lag_cut

    for n, kind, seed in [(60_000, "flicker", 121), (_AC_MIN + 40_000, "white", 122)]:
        x = make(kind, n, 1, seed)
        ms = np.unique(np.round(np.logspace(0, np.log10((n - 1) // 2), 120)).astype(np.int64))
        whole = ms[ms > 256]
        assert _lag_cut(n, whole) < 2 * whole[-1]
        s, _, bound, _, _ = _fast_impl(x, ms, fallback=False, force="fast")
        ref = direct_reference(x, ms)
        assert np.all(np.abs(s - ref) <= bound)
        check_all_m(x[:, 0], ms)


def test_junction_identity_exact_and_within_bound() -> None:
    """G_b - H_{b+1} from prefix sums and the fitted line difference equals the dot products
    of the two detrended blocks over their common samples (exact rational arithmetic),
    within the returned bound, under a large bias and slope (lines differ between blocks)."""
    from fractions import Fraction

    from allan_ros.allan.fast_kernels import _LD, _junctions
    from allan_ros.allan.fast_primitives import _detrend_rows

    rng = np.random.default_rng(111)
    big_k, m_hi = 64, 8
    lz = big_k + 2 * m_hi
    j = np.arange(2 * big_k + lz)
    x = 5e3 + 37.0 * j + np.cumsum(np.cumsum(rng.standard_normal(j.size))) * 0.3
    blocks = np.stack([x[:lz], x[big_k : big_k + lz]])
    _detrend_rows(blocks)
    ms = np.arange(1, m_hi + 1)
    v, w = blocks[0, big_k:], blocks[1]
    a2 = np.array([[w[: 2 * m] @ w[: 2 * m] for m in ms]]) * (1 + 1e-9)
    b2 = np.array([[v[: 2 * m] @ v[: 2 * m] for m in ms]]) * (1 + 1e-9)
    tot, mag, err = _junctions(blocks[1:], blocks[:1, big_k:], ms, a2, b2)
    assert tot.dtype == _LD and np.all(mag > 0)
    for i, m in enumerate(ms.tolist()):
        g = sum(Fraction(v[t]) * Fraction(v[t + m]) for t in range(m))
        h = sum(Fraction(w[t]) * Fraction(w[t + m]) for t in range(m))
        got = Fraction(*tot[i].as_integer_ratio())
        assert abs(got - (g - h)) <= Fraction(err[i]), m
        assert err[i] < 1e-12 * float(abs(g) + abs(h))  # and the bound is tight
    # the lines differ between the blocks: the correction is not trivially zero
    assert np.all(np.abs(tot.astype(float)) > 0)


def test_blocked_band_needs_two_head_sums_per_row(monkeypatch) -> None:
    """Only the first block's head and the last block's tail are dot products, however many
    blocks and batches; the junctions telescope (and the result stays within its bound)."""
    from allan_ros.allan import fast, fast_kernels, fast_primitives

    calls = []
    real = fast_primitives._heads

    def spy(z, ms, e_pref=None):
        calls.append(z.shape[0])
        return real(z, ms, e_pref)

    monkeypatch.setattr(fast_kernels, "_heads", spy)
    monkeypatch.setattr(fast_kernels, "_BATCH", 1 << 11)  # several batches: junctions across them
    monkeypatch.setattr(fast, "_BATCH", 1 << 11)
    ms = np.arange(20, 257)
    for kind, seed in [("ramp", 112), ("white_bias", 113)]:
        calls.clear()
        x = make(kind, 40_000, 2, seed)
        s, b, nfull = fast._block_band(np.ascontiguousarray(x.T), ms, 8 * 256)
        assert nfull > 10 and calls == [1, 1, 1, 1]
        ref = np.stack(  # sums over j < nfull K only
            [direct_reference(x[: nfull * 2048 + 2 * m], np.array([m]))[0] for m in ms.tolist()]
        )
        assert np.all(np.abs(s.astype(np.float64) - ref.T) <= b)
        if kind == "white_bias":  # well conditioned: accurate enough without any fallback
            assert np.all(b <= 1e-10 * ref.T)


def test_whole_record_forms_of_long_rows_run_one_at_a_time(monkeypatch) -> None:
    """With column threads, whole-record forms of rows >= _GATE_MIN_N never overlap (their
    record-sized workspace exists once), and the result equals the ungated one exactly."""
    import threading
    import time

    from allan_ros.allan import fast

    x = make("flicker", 30_000, 4, 131)
    ms = np.unique(np.round(np.logspace(0, np.log10(14_999), 150)).astype(np.int64))
    monkeypatch.setattr(fast, "_GROUP", 30_000)  # one column per group: four threads' worth
    ungated, _ = oavar_sums_fast(x, ms)
    monkeypatch.setattr(fast, "_GATE_MIN_N", 1000)
    lock = threading.Lock()
    active, peak = [0], [0]
    real = fast._whole_form

    def spy(z, m):
        if z.shape[1] < 1000:  # short remainders of blocked bands are not gated
            return real(z, m)
        with lock:
            active[0] += 1
            peak[0] = max(peak[0], active[0])
        time.sleep(0.01)  # widen the window in which an overlap would show
        try:
            return real(z, m)
        finally:
            with lock:
                active[0] -= 1

    monkeypatch.setattr(fast, "_whole_form", spy)
    gated, _ = oavar_sums_fast(x, ms)
    assert peak[0] == 1
    np.testing.assert_array_equal(gated, ungated)
    monkeypatch.setattr(fast, "_GATE_MIN_N", 10**9)  # the spy sees the overlap without it
    peak[0] = 0
    oavar_sums_fast(x, ms)
    assert peak[0] == 2
    check_all_m(x, ms)
