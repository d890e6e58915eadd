"""The live analyzer's spectrum (allan_ros.pipeline.live_spectrum): the Welch PSD of its static
pieces is scipy's Welch PSD of the samples, so the live fit gets the offline evidence (lines,
floor, corner, skirt) and starts where the offline fit starts on the same record."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import welch

from allan_ros.base.samples import ImuSamples
from allan_ros.model.psd_evidence import axis_evidence, linear_detrend, welch_segment
from allan_ros.pipeline import live_worker
from allan_ros.pipeline.analysis import AnalysisConfig, analyze
from allan_ros.pipeline.live_spectrum import SpectrumAccumulator
from allan_ros.pipeline.pooling import accumulator_bytes
from allan_ros.pipeline.streaming import StreamingAnalyzer
from allan_ros.pipeline.streaming_types import StreamingConfig

FS = 100.0
#: a two-tap FIR whose -3 dB point lies past Nyquist (test_evidence's skirted sensor)
_C = 0.12


def _feed(acc: SpectrumAccumulator, y: np.ndarray, rng: np.random.Generator,
          new: bool) -> None:
    i = 0
    while i < y.shape[0]:
        k = int(rng.integers(1, 3000))
        acc.add(y[i:i + k], new and i == 0)
        i += k


def test_one_piece_is_scipys_welch_and_the_offline_evidence() -> None:
    rng = np.random.default_rng(1)
    n = int(600 * FS)
    t = np.arange(n) / FS
    y = (rng.standard_normal((n, 3)) * 1e-2 + 2e-3 * np.sin(2 * np.pi * 23.7 * t)[:, None]
         + np.linspace(0.0, 0.05, n)[:, None])
    acc = SpectrumAccumulator(FS, 3)
    assert acc.psd() is None and acc.evidence() is None
    _feed(acc, y, rng, True)
    f, s, segments = acc.psd()                       # type: ignore[misc]
    nper = welch_segment(FS, n)
    assert acc.nperseg == nper == welch_segment(FS) == 8192
    for c in range(3):
        f2, s2 = welch(y[:, c], fs=FS, window="hann", nperseg=nper, noverlap=nper // 2,
                       detrend=linear_detrend(nper), scaling="density")
        np.testing.assert_array_equal(f, f2)
        np.testing.assert_allclose(s[:, c], s2, rtol=1e-10)
    assert segments == (n - nper) // (nper // 2) + 1
    for live, c in zip(acc.evidence(), range(3)):   # type: ignore[arg-type]
        off = axis_evidence(y[:, c], FS)
        assert live.white_floor == pytest.approx(off.white_floor, rel=1e-9)
        assert live.floor_band_hz == pytest.approx(off.floor_band_hz, rel=1e-12)
        assert [ln.freq_hz for ln in live.lines] == [ln.freq_hz for ln in off.lines]
        assert live.lines[0].power == pytest.approx(off.lines[0].power, rel=1e-9)
        assert live.corner_hz == off.corner_hz and live.skirt_tau_s == off.skirt_tau_s
        # float samples: no grid, live or offline; what a spectrum cannot say: the tails
        assert live.step is None and off.step is None and math.isnan(live.kurtosis)
        assert math.isnan(live.outlier_fraction)
    # values on a driver's grid (an LSB): the first segment gives the offline step
    lsb = 1.527e-4
    q = np.round(y / lsb) * lsb
    acc_q = SpectrumAccumulator(FS, 3)
    _feed(acc_q, q, rng, True)
    for live, c in zip(acc_q.evidence(), range(3)):   # type: ignore[arg-type]
        assert live.step == pytest.approx(axis_evidence(q[:, c], FS).step, rel=1e-9)
        assert live.step == pytest.approx(lsb, rel=1e-6)


def test_segments_never_span_two_pieces_and_memory_is_bounded() -> None:
    rng = np.random.default_rng(2)
    nper = 256
    a = rng.standard_normal((3000, 1))
    b = 5.0 * rng.standard_normal((1000, 1))          # another level: a seam would leak
    acc = SpectrumAccumulator(FS, 1, nper)
    _feed(acc, a, rng, True)
    _feed(acc, b, rng, True)
    f, s, k = acc.psd()                              # type: ignore[misc]
    parts = []
    for y in (a, b):
        _f, p = welch(y[:, 0], fs=FS, window="hann", nperseg=nper, noverlap=nper // 2,
                      detrend=linear_detrend(nper), scaling="density")
        parts.append(((y.shape[0] - nper) // (nper // 2) + 1, p))
    assert k == sum(w for w, _p in parts)
    np.testing.assert_allclose(s[:, 0], sum(w * p for w, p in parts) / k, rtol=1e-10)
    before = acc.bytes_for(nper, 1)
    _feed(acc, rng.standard_normal((20000, 1)), rng, False)
    assert acc.bytes_for(acc.nperseg, acc.columns) == before
    assert acc._buf.nbytes + acc._sum.nbytes + acc._window.nbytes == before
    # a tight memory bound halves the segment (the spectra take at most a quarter of what
    # the reserve leaves); at the smallest bound the analyzer accepts, the curves keep it all
    bound = 2**20 + 2**21
    spec = StreamingAnalyzer(StreamingConfig(fs=952.0, max_memory_bytes=bound))._spectra["gyro"]
    assert 64 <= spec.nperseg < welch_segment(952.0)
    assert 2 * spec.bytes_for(spec.nperseg, 3) <= (bound - 2**20) // 4
    least = 2**20 + 2 * accumulator_bytes(1.0, 1.0, 3)
    assert StreamingAnalyzer(StreamingConfig(fs=952.0, max_memory_bytes=least))._spectra == {}
    with pytest.raises(ValueError):
        SpectrumAccumulator(FS, 1, 7)


def _skirted_record(seconds: float, seed: int) -> ImuSamples:
    rng = np.random.default_rng(seed)
    n_true = 7e-4
    x = rng.standard_normal((int(seconds * FS) + 1, 3)) * n_true * math.sqrt(FS)
    g = (x[1:] + _C * x[:-1]) / (1.0 + _C)
    a = rng.standard_normal(g.shape) * 2e-3 * math.sqrt(FS) + [0.0, 0.0, 9.80665]
    return ImuSamples(100.0 + np.arange(len(g)) / FS, g, a)


def _live_report(samples: ImuSamples, spectrum: bool) -> dict:
    an = StreamingAnalyzer(StreamingConfig(fs=FS, spectrum=spectrum))
    rng = np.random.default_rng(5)
    i = 0
    while i < len(samples):
        k = int(rng.integers(50, 400))
        an.add(samples.t[i:i + k], samples.gyro[i:i + k], samples.accel[i:i + k])
        i += k
    an.flush()
    curves = {"gyro": an.gyro_result(0.683), "accel": an.accel_result(0.683)}
    return live_worker.fit(live_worker.Snapshot(curves, AnalysisConfig(), an.window_summary(),
                                                {"source": "live"}, spectra=an.spectra()))


def test_the_live_fit_starts_past_a_skirt_where_the_offline_fit_does() -> None:
    """A sensor whose filter droops without a corner (the ADIS16405 case): live, the fit now
    starts where the offline fit starts (the same skirt, the same first tau, N within 2 %);
    without its spectrum the live fit started inside the skirt."""
    samples = _skirted_record(2700.0, seed=3)
    live = _live_report(samples, True)
    blind = _live_report(samples, False)
    off = analyze(samples, AnalysisConfig(fs=FS))
    assert live["analysis"]["windows"]["count"] == off["analysis"]["windows"]["count"] == 1
    for ax in ("x", "y", "z"):
        lv, of = live["sensors"]["gyro"]["axes"][ax], off["sensors"]["gyro"]["axes"][ax]
        ev_l, ev_o = lv["evidence"]["psd"], of["evidence"]["psd"]
        assert ev_l["skirt_tau_s"] is not None and ev_l["skirt_tau_s"] == ev_o["skirt_tau_s"]
        assert ev_l["white_floor"] == pytest.approx(ev_o["white_floor"], rel=1e-9)
        assert lv["fit_range"]["tau_min_s"] == pytest.approx(of["fit_range"]["tau_min_s"],
                                                             rel=1e-9)
        assert lv["evidence"]["tails"]["heavy"] is None          # not examined live
        n = lv["terms"]["white_noise"]["value"]
        assert abs(n / 7e-4 - 1.0) < 0.02, (ax, n)
        bl = blind["sensors"]["gyro"]["axes"][ax]
        assert "evidence" not in bl
        assert bl["fit_range"]["tau_min_s"] < lv["fit_range"]["tau_min_s"]


def test_the_worker_reuses_the_evidence_of_an_unchanged_spectrum_only() -> None:
    from allan_ros.pipeline.live_spectrum import evidence_of_psd

    rng = np.random.default_rng(9)
    acc = SpectrumAccumulator(FS, 3)
    acc.add(rng.standard_normal((3 * acc.nperseg, 3)), True)
    f, s, k = acc.psd()                              # type: ignore[misc]
    steps = [None, None, None]
    first = live_worker._evidence("gyro", f, s, k, FS, steps)
    assert repr(first) == repr(evidence_of_psd(f, s, k, FS, steps))
    same = live_worker._evidence("gyro", f, s.copy(), k, FS, steps)
    assert all(a is b for a, b in zip(same, first))  # reused, not recomputed
    other = s.copy()
    other *= 2.0                                     # another spectrum, same segment count
    again = live_worker._evidence("gyro", f, other, k, FS, steps)
    assert not any(a is b for a, b in zip(again, first))
    assert repr(again) == repr(evidence_of_psd(f, other, k, FS, steps)) != repr(first)
