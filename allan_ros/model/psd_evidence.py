"""What the samples say before the Allan fit: a Welch PSD per axis (white floor, narrow-band
lines, the sensor's low-pass corner), the quantization step of the values, and the tails.

Why: an Allan curve folds a line, a low-pass and white noise into one slope; a metrologist
looks at the spectrum first. Each axis's :class:`AxisEvidence` (:func:`axis_evidence`) is an
optional input of :func:`pipeline.assemble.build_report` (computed from the samples offline,
in the API and the demo; the live analyzer keeps no samples but the Welch PSD of its static
pieces, whose :func:`spectrum_evidence` has the spectrum's findings without the step and the
tails) and is used
three ways (:mod:`model.evidence_rules`): the fit starts above the lines and the low-pass,
Q is allowed only where the data support it, and N is cross-checked against the PSD floor.

Definitions (one-sided PSD ``S(f)`` [u^2/Hz] of a rate ``y``; white rate noise of AVAR
``N^2/tau`` has ``S = 2 N^2``):

* **Welch PSD** (``scipy.signal.welch``, Hann window, 50 % overlap, linear detrend per
  segment) with segments of ``2^ceil(log2(64 fs))`` samples (resolution <= 1/64 Hz), at most
  a quarter of the record.
* **Lines**: bins above the running median of the spectrum (over +-10 % in frequency, at
  least +-16 bins) by more than the chi-square quantile ``1 - 1e-3 / bins`` of a Welch
  estimate of ``2 K`` degrees of freedom (``K`` segments, halved for the overlap); a run of
  such bins, widened by the Hann main lobe (+-2 bins), is one line: frequency of its largest
  bin, power ``P = sum (S - floor) df`` [u^2], amplitude ``sqrt(2 P)``; a line at an odd or
  even multiple of a stronger one (within two bins) is marked as its harmonic.
* **White floor**: the mean line-free PSD over the flattest half decade (16 log bands per
  decade, the window of 8 consecutive bands with the smallest max/min ratio), ``N =
  sqrt(S / 2)``, with the relative standard error of that mean.
* **Low-pass corner**: the lowest band above the floor's half decade whose level is below half
  the floor (-3 dB), None when the spectrum never drops so.
* **Quantization step**: the values' smallest spacing when they lie on a grid (every value
  within 1 % of a step of a common grid, at most ``n / 4`` distinct values), else None.
* **Tails** of the first differences (drift-free, ``sqrt 2`` times the white noise): excess
  kurtosis, the fraction beyond 6 robust sigma (``1.4826 MAD``), and the N of the PSD floor
  of the record with those samples clipped at 6 robust sigma against the plain one
  (``n_clipped_ratio``; a robust fit is what a user would get with them clipped).

References: Welch (1967), IEEE Trans. Audio Electroacoust. 15(2); IEEE Std 952-1997 Annex C
(PSD and Allan variance of each term); NIST SP 1065 sec. 5.
"""

from __future__ import annotations

import bisect
import functools
import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from allan_ros.allan.confidence import chi2_ppf

__all__ = ["AxisEvidence", "Line", "axis_evidence", "evidence_of", "linear_detrend",
           "quantization_step", "spectrum_evidence", "welch_segment"]

#: Robust sigmas beyond which a first difference counts as an outlier.
OUTLIER_SIGMAS = 6.0
#: Lines are looked for from this bin up (a steep 1/f rise below is no line).
LINE_MIN_BIN = 16


@dataclass(frozen=True)
class Line:
    """A narrow-band line: ``freq_hz``, ``power`` [u^2], ``amplitude`` ``sqrt(2 P)`` [u],
    ``harmonic_of`` the frequency [Hz] of the stronger line it is a multiple of (None)."""

    freq_hz: float
    power: float
    amplitude: float
    harmonic_of: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return {"freq_hz": self.freq_hz, "power": self.power, "amplitude": self.amplitude,
                "harmonic_of_hz": self.harmonic_of}


@dataclass(frozen=True)
class AxisEvidence:
    """The evidence of one axis (module docstring). ``white_floor`` N [u/sqrt(Hz)] (NaN when
    the record is too short), ``floor_band_hz`` its decade, ``floor_rel_se`` the relative
    standard error of the PSD mean (N's is half of it), ``lines``, ``corner_hz``, ``step``
    [u] (None: no grid), ``fs`` [Hz], ``kurtosis`` (excess), ``outlier_fraction``,
    ``n_clipped_ratio`` (N with outliers clipped / N), ``stationarity`` (None where not
    tested)."""

    white_floor: float
    floor_band_hz: tuple[float, float]
    floor_rel_se: float
    lines: tuple[Line, ...]
    corner_hz: float | None
    step: float | None
    fs: float
    kurtosis: float
    outlier_fraction: float
    n_clipped_ratio: float
    #: the halves/quarters test (:func:`pipeline.stationarity.segment_agreement`), where run
    stationarity: dict[str, Any] | None = None
    #: the shortest tau [s] from which the spectrum's shape above the white floor's band (a
    #: filter's skirt, a rise) moves the Allan variance by at most :data:`SKIRT_FRACTION` of
    #: the floor's ``N^2/tau`` (:func:`skirt_tau`); None where it never does so in the grid
    skirt_tau_s: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form (the report's per-axis ``evidence.psd`` block)."""
        return {"white_floor": _fin(self.white_floor),
                "floor_band_hz": [_fin(self.floor_band_hz[0]), _fin(self.floor_band_hz[1])],
                "floor_rel_se": _fin(self.floor_rel_se),
                "lines": [ln.to_dict() for ln in self.lines],
                "lowpass_corner_hz": self.corner_hz, "skirt_tau_s": self.skirt_tau_s,
                "quantization_step": self.step,
                "kurtosis": _fin(self.kurtosis), "outlier_fraction": _fin(self.outlier_fraction),
                "n_clipped_ratio": _fin(self.n_clipped_ratio)}


def _fin(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def welch_segment(fs: float, n: int | None = None) -> int:
    """The Welch segment [samples]: ``2^ceil(log2(64 fs))`` (a resolution of at most 1/64 Hz),
    at most a quarter of a record of ``n`` samples (None: a stream, no cap), at least 64."""
    nper = 2 ** int(math.ceil(math.log2(64.0 * fs)))
    if n is not None:
        nper = min(nper, 2 ** int(math.floor(math.log2(max(n // 4, 64)))))
    return max(64, nper)


def _welch(y: np.ndarray, fs: float) -> tuple[np.ndarray, np.ndarray, int]:
    from scipy.signal import welch  # lazily: only where samples exist

    nper = welch_segment(fs, y.size)
    f, s = welch(y, fs=fs, window="hann", nperseg=nper, noverlap=nper // 2,
                 detrend=linear_detrend(nper), scaling="density")
    segments = max(1, (y.size - nper) // (nper // 2) + 1)
    return f, s, segments


@functools.lru_cache(maxsize=8)
def _ramp(n: int) -> np.ndarray:
    """The unit vector of a centred ramp of ``n`` points (read-only)."""
    t = np.arange(n, dtype=np.float64) - 0.5 * (n - 1)
    t /= math.sqrt(float(t @ t))
    t.setflags(write=False)
    return t


def linear_detrend(n: int) -> Any:
    """Each segment less its least-squares straight line, as ``detrend='linear'`` but by
    projection on the (orthogonal) constant and centred ramp: two dot products per segment
    instead of a least-squares solve (the per-segment solve was 60 % of the Welch PSD)."""
    e1 = _ramp(n)

    def detrend(x: np.ndarray) -> np.ndarray:
        x = x - x.mean(axis=-1, keepdims=True)
        # einsum, not BLAS: a BLAS dot of this size wakes its threads for every segment
        return x - np.einsum("...i,i->...", x, e1)[..., None] * e1

    return detrend


def _running_median(s: np.ndarray) -> np.ndarray:
    """The median of ``s[max(1, i - h) : i + h + 1]``, ``h = max(16, int(0.1 i))``, at every
    ``i``: both window ends only move forward, so one sorted window is kept (an insertion and
    a deletion by bisection per step) instead of a median of each window from scratch."""
    n = s.size
    if n < 2 or not np.all(np.isfinite(s)):
        out = np.empty_like(s)
        for i in range(n):
            h = max(16, int(0.1 * i))
            out[i] = np.median(s[max(1, i - h):i + h + 1])
        return out
    vals = s.tolist()
    med = [0.0] * n
    win: list[float] = []
    lo = hi = 1
    for i in range(n):
        h = max(16, int(0.1 * i))
        a, b = max(1, i - h), min(n, i + h + 1)
        while hi < b:
            bisect.insort(win, vals[hi])
            hi += 1
        while lo < a:
            del win[bisect.bisect_left(win, vals[lo])]
            lo += 1
        k = len(win)
        # np.median's value: the middle one, or the mean of the middle two
        med[i] = win[k // 2] if k % 2 else (win[k // 2 - 1] + win[k // 2]) / 2
    return np.asarray(med, dtype=s.dtype)


def _lines(f: np.ndarray, s: np.ndarray, segments: int) -> tuple[list[Line], np.ndarray]:
    """The lines and the mask of their bins."""
    df = float(f[1] - f[0])
    floor = _running_median(s)
    dof = max(2.0, float(segments))          # 2 K halved for the 50 % overlap
    thr = float(chi2_ppf(1.0 - 1e-3 / s.size, dof)) / dof
    hot = np.zeros(s.size, dtype=bool)
    # below 16 bins the running median cannot follow a steep 1/f rise: no lines there
    hot[LINE_MIN_BIN:] = s[LINE_MIN_BIN:] > thr * floor[LINE_MIN_BIN:]
    mask = hot.copy()
    for k in (1, 2):                          # the Hann main lobe
        mask[:-k] |= hot[k:]
        mask[k:] |= hot[:-k]
    lines: list[Line] = []
    i = 1
    while i < s.size:
        if not mask[i]:
            i += 1
            continue
        j = i
        while j < s.size and mask[j]:
            j += 1
        seg = slice(i, j)
        if hot[seg].any():
            power = float(np.sum(np.maximum(s[seg] - floor[seg], 0.0)) * df)
            peak = i + int(np.argmax(s[seg]))
            lines.append(Line(float(f[peak]), power, math.sqrt(2.0 * power)))
        i = j
    lines.sort(key=lambda ln: -ln.power)
    marked: list[Line] = []
    for ln in lines:
        base = next((b.freq_hz for b in marked if b.harmonic_of is None and ln.freq_hz
                     > 1.5 * b.freq_hz and abs(ln.freq_hz / b.freq_hz
                                               - round(ln.freq_hz / b.freq_hz))
                     * b.freq_hz <= 2.0 * df), None)
        marked.append(Line(ln.freq_hz, ln.power, ln.amplitude, base))
    return marked, mask


def _floor(f: np.ndarray, s: np.ndarray, mask: np.ndarray, segments: int
           ) -> tuple[float, tuple[float, float], float, float | None]:
    """(mean PSD of the flattest decade, its band, relative se, low-pass corner)."""
    nan = float("nan")
    lo = float(f[min(8, f.size - 1)])
    hi = float(f[-1])
    if not hi > lo * 10.0:
        return nan, (nan, nan), nan, None
    edges = np.geomspace(lo, hi, int(16 * math.log10(hi / lo)) + 1)
    level, counts = [], []
    for a, b in zip(edges[:-1], edges[1:]):
        sel = (f >= a) & (f < b) & ~mask
        level.append(float(np.mean(s[sel])) if sel.any() else nan)
        counts.append(int(np.count_nonzero(sel)))
    lev = np.asarray(level)
    best, spread = 0, math.inf
    for k in range(max(1, lev.size - 7)):
        w = lev[k:k + 8]
        if not np.all(np.isfinite(w)) or w.min() <= 0:
            continue
        r = float(w.max() / w.min())
        if r < spread * 0.98:           # the lowest decade among the flattest
            best, spread = k, r
    if not math.isfinite(spread):
        return nan, (nan, nan), nan, None
    band = (float(edges[best]), float(edges[min(best + 8, edges.size - 1)]))
    sel = (f >= band[0]) & (f < band[1]) & ~mask
    mean = float(np.mean(s[sel]))
    rel_se = 1.0 / math.sqrt(max(1.0, float(segments)) * max(1, int(np.count_nonzero(sel))))
    corner = None
    for k in range(best + 8, lev.size):
        if math.isfinite(lev[k]) and lev[k] < 0.5 * mean:
            corner = float(math.sqrt(edges[k] * edges[k + 1]))
            break
    return mean, band, rel_se, corner


#: the Allan variance the spectrum's shape above the floor's band may add or take at the fit's
#: first tau, over the white floor's N^2/tau (:func:`skirt_tau`)
SKIRT_FRACTION = 0.01
#: variance of a Welch band mean over that of ``segments x bins`` independent chi-square(2)
#: bins: Hann's neighbouring bins correlate (|W(1)/W(0)|^2 = 4/9, two bins apart 1/36) and
#: 50 % overlapped segments do too (1 + 2 x 0.167^2); measured on white noise: 2.04-2.09
WELCH_VARIANCE_FACTOR = (1.0 + 2.0 * 4.0 / 9.0 + 2.0 / 36.0) * (1.0 + 2.0 * 0.167**2)


def skirt_tau(f: np.ndarray, s: np.ndarray, mask: np.ndarray, floor: float, band_hi: float,
              fs: float, floor_rel_se: float = 0.0, segments: float = math.inf
              ) -> float | None:
    """The shortest tau [s] (a grid of 32 per decade from 2/fs) from which the measured
    spectrum above the floor's band moves the Allan variance by at most
    :data:`SKIRT_FRACTION` of the white floor's, at that tau and every longer one, the
    floor's own error counted; None where the spectrum there does not differ from the floor
    beyond that error, or no tau of the grid qualifies.

    The Allan variance is a linear functional of the one-sided PSD (IEEE 952 Annex C):
    ``AVAR(tau) = 2 int S(f) sin^4(pi f tau) / (pi f tau)^2 df``, ``S0 / (2 tau)`` for a white
    ``S0`` (``N^2 = S0 / 2``). Above the floor's band, a filter's skirt (or a rise) makes ``S``
    differ from ``S0``; its share of the Allan variance at ``tau``, relative to white, is

        b(tau) = 4 tau sum_i (S_i - S0) sin^4(pi f_i tau) / (pi f_i tau)^2 df / S0

    over the Welch bins above ``band_hi`` (the lines' bins, which rule 1 handles, count as
    ``S0``). Its standard deviation ``sd`` has two parts: an error ``e`` of the floor moves
    ``b`` by ``e w(tau)``, ``w`` the same sum with ``S_i - S0 = S0`` (``e``: ``floor_rel_se``
    times sqrt(:data:`WELCH_VARIANCE_FACTOR`)), and each bin's own scatter (relative variance
    ``WELCH_VARIANCE_FACTOR / segments``, the factor carrying the neighbours' correlation)
    adds ``sum (4 tau df k_i)^2`` of it. The skirt is there when ``|b|`` at the shortest tau
    exceeds ``3 sd``, and the fit starts where ``|b| + 2 sd <= SKIRT_FRACTION``. A skirt
    whose -3 dB point lies beyond the Nyquist frequency (the ADIS16405's, at 100 Hz) has no
    corner (:func:`_floor`) yet shapes the short taus; this is its measure."""
    if not (math.isfinite(floor) and floor > 0 and math.isfinite(band_hi)):
        return None
    sel = (f > band_hi) & ~mask
    if not sel.any():
        return None
    df = float(f[1] - f[0]) if f.size > 1 else 0.0
    fi = f[sel]
    dev = (s[sel] - floor) * df / floor
    taus = 2.0 / fs * 10.0 ** (np.arange(0, 32 * 5) / 32.0)
    bias = np.empty(taus.size)
    weight = np.empty(taus.size)
    scatter = np.empty(taus.size)
    rel = s[sel] / floor
    for j, tau in enumerate(taus):
        x = np.pi * fi * tau
        k = np.sin(x) ** 4 / (x * x) * (4.0 * tau * df)
        bias[j] = float(dev @ k) / df
        weight[j] = float(np.sum(k))
        scatter[j] = float(np.sum((rel * k) ** 2))
    sd = np.sqrt((weight * math.sqrt(WELCH_VARIANCE_FACTOR) * max(0.0, floor_rel_se)) ** 2
                 + scatter * WELCH_VARIANCE_FACTOR / max(1.0, float(segments)))
    if not abs(bias[0]) > 3.0 * sd[0]:
        return None
    bad = np.flatnonzero(np.abs(bias) + 2.0 * sd > SKIRT_FRACTION)
    if bad.size == 0:
        return float(taus[0])
    if bad[-1] + 1 >= taus.size:
        return None
    return float(taus[bad[-1] + 1])


def quantization_step(y: np.ndarray) -> float | None:
    """The values' grid step (module docstring: every value within 1 % of a step of a common
    grid, at most ``n / 4`` distinct values), None when they lie on no such grid."""
    vals = np.unique(y[np.isfinite(y)])
    if vals.size < 3 or vals.size > max(3, y.size // 4):
        return None
    d = np.diff(vals)
    step = float(np.min(d))
    if not step > 0:
        return None
    r = (vals - vals[0]) / step
    if float(np.max(np.abs(r - np.round(r)))) > 0.01:
        return None
    return step


def axis_evidence(y: Any, fs: float) -> AxisEvidence:
    """The evidence of one axis's rate samples ``y`` (n,) at ``fs`` [Hz] (module docstring).

    NaNs are dropped (the PSD of the rest); records shorter than 256 samples give NaN floors.
    """
    y = np.asarray(y, dtype=np.float64).reshape(-1)
    y = y[np.isfinite(y)]
    nan = float("nan")
    step = quantization_step(y)
    if y.size < 256:
        return AxisEvidence(nan, (nan, nan), nan, (), None, step, float(fs), nan, 0.0, nan)
    f, s, segments = _welch(y, fs)
    ev, mean = _spectrum(f, s, segments, fs)
    # temporaries in place (the same numbers): a 3 h column at 400 Hz is 35 MB
    d = np.diff(y)
    med = float(np.median(d))
    z = np.subtract(d, med)
    mad = 1.4826 * float(np.median(np.abs(z), overwrite_input=True))
    if mad > 0:
        z /= mad
        far = np.abs(z, out=z) > OUTLIER_SIGMAS
    else:
        far = np.zeros(d.shape, dtype=bool)
    del z
    c = np.subtract(d, float(np.mean(d)), out=d)
    sq = np.multiply(c, c)
    var = float(np.mean(sq))
    kurt = float(np.mean(np.power(c, 4, out=sq)) / var**2 - 3.0) if var > 0 else nan
    del c, d, sq
    ratio = nan
    if far.any() and mad > 0 and math.isfinite(mean):
        # the samples whose differences are outliers, clipped at 6 robust sigma of the
        # samples (the differences' sigma / sqrt 2) about the median
        ym = float(np.median(y))
        lim = OUTLIER_SIGMAS * mad / math.sqrt(2.0)
        fc, sc, seg_c = _welch(np.clip(y, ym - lim, ym + lim), fs)
        mc, _, _, _ = _floor(fc, sc, _lines(fc, sc, seg_c)[1], seg_c)
        ratio = math.sqrt(mc / mean) if mean > 0 else nan
    elif math.isfinite(mean):
        ratio = 1.0
    return replace(ev, step=step, kurtosis=kurt,
                   outlier_fraction=float(np.count_nonzero(far)) / max(1, far.size),
                   n_clipped_ratio=ratio)


def _spectrum(f: np.ndarray, s: np.ndarray, segments: int, fs: float
              ) -> tuple[AxisEvidence, float]:
    """The spectrum's findings (lines, floor, corner, skirt) and the floor's mean PSD."""
    nan = float("nan")
    lines, mask = _lines(f, s, segments)
    mean, band, rel_se, corner = _floor(f, s, mask, segments)
    return AxisEvidence(math.sqrt(mean / 2.0) if math.isfinite(mean) else nan, band, rel_se,
                        tuple(lines), corner, None, float(fs), nan, nan, nan,
                        skirt_tau_s=skirt_tau(f, s, mask, mean, band[1], fs, rel_se,
                                              segments)), mean


def spectrum_evidence(f: np.ndarray, s: np.ndarray, segments: int, fs: float,
                      step: float | None = None) -> AxisEvidence:
    """The evidence a Welch PSD alone gives (``f`` [Hz], one-sided ``s`` [u^2/Hz] the mean
    of ``segments`` Hann periodograms of :func:`welch_segment` samples, 50 % overlap): the
    lines, the white floor, the low-pass corner and the skirt, as :func:`axis_evidence` finds
    them; the quantization ``step`` where the caller found one (None: Q is not refused), the
    tails not examined (NaN). The live analyzer's evidence, from its pooled static windows
    (:class:`allan_ros.pipeline.live_spectrum.SpectrumAccumulator`)."""
    ev = _spectrum(np.asarray(f, dtype=np.float64), np.asarray(s, dtype=np.float64),
                   int(segments), fs)[0]
    return ev if step is None else replace(ev, step=float(step))


def evidence_of(rate: Any, fs: float, *, workers: int = 2) -> list[AxisEvidence]:
    """:func:`axis_evidence` of every column of ``rate`` (n,) or (n, c); long columns in
    ``workers`` threads (the sort, the FFTs and the reductions release the interpreter lock;
    each column's evidence is the same whatever the threads)."""
    arr = np.asarray(rate, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[:, None]
    cols = range(arr.shape[1])
    if workers < 2 or arr.shape[1] < 2 or arr.shape[0] < _THREAD_MIN_N:
        return [axis_evidence(arr[:, i], fs) for i in cols]
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=min(workers, arr.shape[1])) as pool:
        return list(pool.map(lambda i: axis_evidence(arr[:, i], fs), cols))


#: shortest column whose evidence is taken in threads
_THREAD_MIN_N = 1 << 16
