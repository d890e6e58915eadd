"""The Allan deviation family: ADEV, OADEV, MDEV, HDEV, OHDEV and TDEV with confidence intervals.

All estimators work on the phase (angle) record ``x`` of :mod:`allan.phase` (the rate samples
integrated with their mean removed, or the phase with its end-to-end line removed: a linear
function of time, which every estimator below annihilates exactly), through the sums of
squared differences of :mod:`allan.sums`.

Estimators (NIST SP 1065, W. J. Riley, *Handbook of Frequency Stability Analysis*, 2008; IEEE
Std 952-1997 Annex C), ``N`` phase points, averaging factor ``m``, ``tau = m tau0``:

===========  ======================================================================  ==========
kind         variance                                                                 terms n
===========  ======================================================================  ==========
``adev``     1/(2 tau^2 n) sum_j (x[jm+2m] - 2x[jm+m] + x[jm])^2  (SP1065 eq. 7)      (N-1)//m-1
``oadev``    1/(2 tau^2 n) sum_k (x[k+2m] - 2x[k+m] + x[k])^2     (SP1065 eq. 11)     N-2m
``mdev``     1/(2 m^2 tau^2 n) sum_j (sum_{i=j}^{j+m-1} x[i+2m]-2x[i+m]+x[i])^2 (14) N-3m+1
``tdev``     tau^2/3 * MVAR                                       (SP1065 eq. 15)     N-3m+1
``hdev``     1/(6 tau^2 n) sum_j (x[jm+3m]-3x[jm+2m]+3x[jm+m]-x[jm])^2 (eq. 18)     (N-1)//m-2
``ohdev``    1/(6 tau^2 n) sum_k (x[k+3m]-3x[k+2m]+3x[k+m]-x[k])^2 (SP1065 eq. 20)   N-3m
===========  ======================================================================  ==========

Confidence intervals are chi-square intervals (SP1065 eq. 45, :mod:`allan.confidence`) with the
equivalent degrees of freedom of Greenhall & Riley (2003), "Uncertainty of stability variances
based on finite differences", 35th PTTI meeting (:func:`greenhall_edf`, in :mod:`allan.edf`;
on arrays of averaging factors in :mod:`allan.edf_array`). The power-law
noise type per tau is given by the caller or chosen by :mod:`allan.noise_ident` (one rule for
every entry point, after the lag-1 autocorrelation method of Riley & Greenhall (2004), "Power
law noise identification using the lag 1 autocorrelation", 18th EFTF); :func:`noise_id`, the
decimated Stable32 form of that method, is kept there for reference. The package face
:mod:`allan_ros.allan` offers these kinds beside the long-tau ones (:mod:`allan.total`,
:mod:`allan.theo`, :mod:`allan.theo_h`), which build on this module and are not imported here.

The computation loops over ``m`` in Python and is vectorised over the samples (in blocks, so the
working memory stays O(N c) whatever the number of averaging factors).
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any, TypeVar

import numpy as np

from allan_ros.allan.confidence import check_confidence, confidence_bounds
from allan_ros.allan.edf import KIND_INFO
from allan_ros.allan.edf_array import edf_table, kind_edf
from allan_ros.allan.noise_ident import IdentSums, ident_points, ident_sums, identify
from allan_ros.allan.phase import as_2d, phase_from
from allan_ros.allan.result import AllanResult
from allan_ros.allan.sums import diff_sumsq, mod_sumsq, oavar_sums_auto
from allan_ros.allan.taus import TauSpec, _check_fs, _n_terms, _requested, check_data_type

__all__ = ["adev", "oadev", "mdev", "hdev", "ohdev", "tdev", "oadev_from_sums"]


def _variances(kind: str, x: np.ndarray, m: np.ndarray, fs: float) -> tuple[np.ndarray,
                                                                              np.ndarray]:
    """Variance (k, c) and number of terms (k,) for phase x of shape (N, c)."""
    npts, c = x.shape
    tau = m.astype(np.float64) / fs
    if kind == "oadev":
        sums, cnt0 = oavar_sums_auto(x, m)  # direct or FFT engine, whichever is cheaper
        return sums.reshape(m.size, c) / (2.0 * tau[:, None] ** 2 * cnt0[:, None]), cnt0
    d, overlapping, modified = KIND_INFO[kind]
    out = np.empty((m.size, c))
    cnt = _n_terms(kind, npts, m)
    rows = np.ascontiguousarray(x.T)      # (c, N): every column per call, contiguous rows
    for i, mm in enumerate(m.tolist()):
        if modified:
            s, _ = mod_sumsq(rows, mm)
            v = s / (2.0 * mm * mm * tau[i] ** 2 * cnt[i])
            if kind == "tdev":
                v *= tau[i] ** 2 / 3.0
        else:
            s, _ = diff_sumsq(rows, mm, d, 1 if overlapping else mm)
            v = s / ((2.0 if d == 2 else 6.0) * tau[i] ** 2 * cnt[i])
        out[i] = v
    return out, cnt.astype(np.int64)


def _alpha_range(d: int) -> tuple[int, int]:
    """Valid alpha for difference order d: alpha + 2 d > 1, and -4 <= alpha <= 2."""
    return max(2 - 2 * d, -4), 2


def _alpha_array(noise_type: Any, k: int, c: int, d: int) -> np.ndarray:
    lo, hi = _alpha_range(d)
    a = np.asarray(noise_type)
    if a.dtype.kind == "b" or a.dtype.kind not in "iuf":
        raise ValueError(f"noise_type must be None, an int alpha or an array of ints, got "
                         f"{noise_type!r}")
    if not np.all(np.isfinite(a)) or not np.all(np.round(a) == a):
        raise ValueError("noise_type must contain integer alphas")
    a = a.astype(np.int64)
    if a.ndim == 0:
        a = np.full((k, c), int(a))
    elif a.shape == (k,):
        a = np.repeat(a[:, None], c, axis=1)
    elif a.shape == (k, c):
        a = a.copy()
    else:
        raise ValueError(f"noise_type array must have shape ({k},) or ({k}, {c}), "
                         f"got {a.shape}")
    if np.any(a < lo) or np.any(a > hi):
        raise ValueError(f"noise_type alpha must be in {lo}..{hi} for difference order {d} "
                         f"(alpha + 2d > 1), got {np.unique(a).tolist()}")
    return a


# --------------------------------------------------------------------------------------------
# public deviations
# --------------------------------------------------------------------------------------------
#: phase points x columns from which the identification sums run in a thread beside the sums
_OVERLAP_MIN = 1 << 19


def _deviation(kind: str, data: Any, fs: float, taus: TauSpec, data_type: str,
               noise_type: Any, confidence: float, axis: int) -> AllanResult:
    fs = _check_fs(fs)
    conf = check_confidence(confidence)
    data_type = check_data_type(data_type)
    arr, one_d = as_2d(data, axis)
    m_req, t_req = _requested(arr.shape[0], fs, taus, kind, data_type)
    # the estimates are made once per distinct factor, then laid out as requested
    m, back = np.unique(m_req, return_inverse=True)
    x = phase_from(arr, fs, data_type)
    ident_job = None
    if noise_type is None and x.size >= _OVERLAP_MIN:
        # the identification sums (direct, O(N) per factor) run beside the Allan sums: the
        # FFT engine's column threads leave a core idle part of the time (3 axes on 2 cores)
        pool = ThreadPoolExecutor(max_workers=1)
        ident_job = pool.submit(ident_sums, x, ident_points(m))
        pool.shutdown(wait=False)
    var, cnt = _variances(kind, x, m, fs)
    d = KIND_INFO[kind][0]
    n_phase = int(x.shape[0])
    sampled = data_type == "rate"     # the angle is the exact integral of the samples
    if noise_type is None:
        ident = ident_job.result() if ident_job is not None else ident_sums(
            x, ident_points(m))
        alpha, edf = identify(kind_edf(kind, n_phase, sampled), ident, cnt, m)
        alpha, edf = alpha[back], edf[back]
    else:
        alpha = _alpha_array(noise_type, m_req.size, x.shape[1], d)
        edf = edf_table(kind, alpha, m_req, n_phase, sampled)
    var, cnt = var[back], cnt[back]
    dev = np.sqrt(np.maximum(var, 0.0))
    lo, hi = confidence_bounds(dev, edf, conf)
    if one_d:
        dev, edf, lo, hi, alpha = dev[:, 0], edf[:, 0], lo[:, 0], hi[:, 0], alpha[:, 0]
    return AllanResult(kind=kind, fs=fs, m=m_req, tau=m_req / fs, dev=dev, n=cnt, edf=edf,
                       lo=lo, hi=hi, confidence=conf, n_samples=n_phase - 1, alpha=alpha,
                       tau_requested=t_req)




# The parameters, returns and raises of the six estimators: one text, appended to each
# estimator's own summary by ``_estimator_doc``.
_ESTIMATOR_DOC = """
    Parameters
    ----------
    data : array_like, shape (N,) or (N, c)
        Rate samples (gyro rad/s, accel m/s^2, fractional frequency) for ``data_type='rate'``,
        or phase / angle samples (rad, m/s, s) for ``data_type='phase'``, along ``axis``.
    fs : float
        Sample rate in Hz (tau0 = 1/fs).
    taus : str, int or array_like
        ``'octave'`` (default), ``'decade'``, ``'all'``, an int (points per decade) or an array
        of averaging times in seconds; see :func:`tau_grid`.  Explicit times give one row
        each, in their order (duplicates included), at the nearest whole number of samples
        (``result.tau``), the time asked for beside it (``result.tau_requested``); a time
        longer than the record allows is an error.
    data_type : {'rate', 'freq', 'phase'}
        Rate samples (``'freq'``: fractional frequency, the same) are integrated to the phase
        with their mean removed (exact for every deviation); phase samples have their
        end-to-end linear trend removed (also exact).
    noise_type : None, int or array_like
        Power-law exponent alpha of the rate noise for the EDF (2 white PM / angle white,
        1 flicker PM, 0 white rate (angle random walk), -1 flicker rate (bias instability),
        -2 rate random walk; -3, -4 also for the Hadamard kinds).  None: identified per tau and
        column by :mod:`allan_ros.allan.noise_ident` (the rule of every path: lagged
        autocorrelations of the overlapping second differences; where the type is uncertain
        the widest plausible band, never a type carried over from another tau); the type used
        is ``result.alpha``.  Types -3, -4 are used only when given.  An int applies to all
        taus; an array has shape (k,) or (k, c).
    confidence : float
        Two-sided confidence level of ``[lo, hi]``, default 0.683.
    axis : int
        Sample axis of ``data``.

    Returns
    -------
    AllanResult
        ``dev`` in units of the input rate (TDEV: times seconds, i.e. angle); ``lo``/``hi``
        the two-sided ``confidence`` chi-square interval on the deviation with Greenhall's
        EDF; ``alpha`` the noise type each interval used.

    Raises
    ------
    ValueError
        Empty or non-finite data, ``fs <= 0``, unknown ``taus`` string, a tau shorter than
        ``1/fs`` or longer than the record allows, too few samples, bad
        ``noise_type``/``confidence``/``data_type``.
"""


_Fn = TypeVar("_Fn", bound=Callable[..., AllanResult])


def _estimator_doc(fn: _Fn) -> _Fn:
    fn.__doc__ = (fn.__doc__ or "").rstrip() + "\n\n" + _ESTIMATOR_DOC.strip("\n") + "\n"
    return fn


@_estimator_doc
def adev(data: Any, fs: float = 1.0, *, taus: TauSpec = "octave", data_type: str = "rate",
         noise_type: Any = None, confidence: float = 0.683, axis: int = 0) -> AllanResult:
    """Non-overlapping Allan deviation (NIST SP 1065 eq. 7; IEEE Std 952 C.1).

    AVAR(tau) = 1/(2 tau^2 n) sum_{j=0}^{n-1} (x[jm+2m] - 2x[jm+m] + x[jm])^2, n = (N-1)//m - 1.
    EDF: Greenhall with d = 2, F = m and S = 1 (Greenhall's stride factor: the estimator stride
    is tau/S = m samples, i.e. non-overlapping).
    """
    return _deviation("adev", data, fs, taus, data_type, noise_type, confidence, axis)


@_estimator_doc
def oadev(data: Any, fs: float = 1.0, *, taus: TauSpec = "octave", data_type: str = "rate",
          noise_type: Any = None, confidence: float = 0.683, axis: int = 0) -> AllanResult:
    """Overlapping Allan deviation (NIST SP 1065 eq. 11; the paper's eq. 2).

    AVAR(tau) = 1/(2 tau^2 (N-2m)) sum_{k=0}^{N-2m-1} (x[k+2m] - 2x[k+m] + x[k])^2, from the
    integrated angle x (the sums come from :func:`oavar_sums`).  EDF: Greenhall with d = 2,
    F = m, S = m (stride 1).
    """
    return _deviation("oadev", data, fs, taus, data_type, noise_type, confidence, axis)


@_estimator_doc
def mdev(data: Any, fs: float = 1.0, *, taus: TauSpec = "octave", data_type: str = "rate",
         noise_type: Any = None, confidence: float = 0.683, axis: int = 0) -> AllanResult:
    """Modified Allan deviation (NIST SP 1065 eq. 14).

    MVAR(tau) = 1/(2 m^2 tau^2 n) sum_j (sum_{i=j}^{j+m-1} x[i+2m] - 2x[i+m] + x[i])^2,
    n = N - 3m + 1.  EDF: Greenhall with d = 2, F = 1, S = m.
    """
    return _deviation("mdev", data, fs, taus, data_type, noise_type, confidence, axis)


@_estimator_doc
def hdev(data: Any, fs: float = 1.0, *, taus: TauSpec = "octave", data_type: str = "rate",
         noise_type: Any = None, confidence: float = 0.683, axis: int = 0) -> AllanResult:
    """Non-overlapping Hadamard deviation (NIST SP 1065 eq. 18).

    HVAR(tau) = 1/(6 tau^2 n) sum_j (x[jm+3m] - 3x[jm+2m] + 3x[jm+m] - x[jm])^2,
    n = (N-1)//m - 2.  EDF: Greenhall with d = 3, F = m, S = 1.
    """
    return _deviation("hdev", data, fs, taus, data_type, noise_type, confidence, axis)


@_estimator_doc
def ohdev(data: Any, fs: float = 1.0, *, taus: TauSpec = "octave", data_type: str = "rate",
          noise_type: Any = None, confidence: float = 0.683, axis: int = 0) -> AllanResult:
    """Overlapping Hadamard deviation (NIST SP 1065 eq. 20).

    HVAR(tau) = 1/(6 tau^2 (N-3m)) sum_k (x[k+3m] - 3x[k+2m] + 3x[k+m] - x[k])^2.
    EDF: Greenhall with d = 3, F = m, S = m.
    """
    return _deviation("ohdev", data, fs, taus, data_type, noise_type, confidence, axis)


@_estimator_doc
def tdev(data: Any, fs: float = 1.0, *, taus: TauSpec = "octave", data_type: str = "rate",
         noise_type: Any = None, confidence: float = 0.683, axis: int = 0) -> AllanResult:
    """Time deviation (NIST SP 1065 eq. 15): TDEV = tau / sqrt(3) * MDEV.

    For rate input in rad/s this is an angle deviation in rad.  EDF as for MDEV (d = 2,
    F = 1, S = m).
    """
    return _deviation("tdev", data, fs, taus, data_type, noise_type, confidence, axis)


# --------------------------------------------------------------------------------------------
# streaming entry point
# --------------------------------------------------------------------------------------------
def oadev_from_sums(fs: float, m: Any, sumsq: Any, count: Any, *, n_samples: int,
                    ident: IdentSums | None = None, alpha: Any = None,
                    confidence: float = 0.683) -> AllanResult:
    """Overlapping Allan deviation from (pooled) sums of squared second differences.

    AVAR(tau) = sumsq / (2 tau^2 count), tau = m / fs; the EDF is Greenhall's (d = 2, F = m,
    S = m) with N = ``n_samples + 1`` phase points; the interval is the chi-square one of
    :func:`confidence_bounds`.

    Parameters
    ----------
    fs : float
        Sample rate in Hz.
    m : array_like of int, shape (k,)
        Averaging factors.
    sumsq : array_like, shape (k,) or (k, c)
        Sums of squared second differences of the angle (units of angle squared), as returned
        by :func:`oavar_sums`, possibly summed over several windows.
    count : array_like of int, shape (k,)
        Number of terms in each sum (>= 1).
    n_samples : int
        Number of rate samples behind the sums (pooled windows: the total accepted samples);
        Greenhall's N is taken as ``n_samples + 1`` (the phase points of one record).
    ident : IdentSums, optional
        The noise-identification statistics pooled over the same windows
        (:func:`allan.noise_ident.ident_sums`, :func:`pipeline.pooling.pooled_oavar`,
        the live accumulator); the noise type per tau is chosen from them by
        :func:`allan.noise_ident.identify`, the rule every path uses. Its factors may be a
        thinned subset of ``m`` (each ``m`` uses the nearest in log tau).
    alpha : None, int or array_like
        Noise exponent for the EDF, used as given (an int or shape (k,) / (k, c)) instead of
        the identification. One of ``ident`` and ``alpha`` is required.
    confidence : float
        Two-sided confidence level, default 0.683.

    Returns
    -------
    AllanResult
        ``kind='oadev'``.
    """
    fs = _check_fs(fs)
    conf = check_confidence(confidence)
    mi = np.atleast_1d(np.asarray(m))
    if mi.ndim != 1 or mi.size == 0 or not np.all(np.round(mi) == mi) or np.any(mi < 1):
        raise ValueError("m must be a non-empty 1-D array of integer averaging factors >= 1")
    mi = mi.astype(np.int64)
    s = np.asarray(sumsq, dtype=np.float64)
    one_d = s.ndim == 1
    s2 = s[:, None] if one_d else s
    if s2.ndim != 2 or s2.shape[0] != mi.size:
        raise ValueError(f"sumsq must have shape ({mi.size},) or ({mi.size}, c), got {s.shape}")
    if np.any(~np.isfinite(s2)) or np.any(s2 < 0):
        raise ValueError("sumsq must be finite and >= 0")
    cnt = np.atleast_1d(np.asarray(count))
    if cnt.shape != mi.shape or not np.all(np.round(cnt) == cnt):
        raise ValueError(f"count must be an integer array of shape ({mi.size},)")
    cnt = cnt.astype(np.int64)
    if np.any(cnt < 1):
        raise ValueError("count must be >= 1 for every averaging factor")
    n_phase = int(n_samples) + 1
    if np.any(n_phase < 2 * mi + 1):
        raise ValueError(f"n_samples = {n_samples} is too short for averaging factor "
                         f"{int(mi.max())} (need n_samples >= 2m)")
    tau = mi / fs
    var = s2 / (2.0 * tau[:, None] ** 2 * cnt[:, None])
    if alpha is not None:
        al = _alpha_array(alpha, mi.size, s2.shape[1], 2)
        edf = edf_table("oadev", al, mi, n_phase, True)
    elif ident is None:
        raise ValueError("oadev_from_sums needs the identification sums (ident=) or a noise "
                         "type (alpha=)")
    else:
        if ident.pm.shape[1] != s2.shape[1]:
            raise ValueError(f"ident has {ident.pm.shape[1]} columns, sumsq {s2.shape[1]}")
        al, edf = identify(kind_edf("oadev", n_phase, True), ident, cnt, mi)
    dev = np.sqrt(var)
    lo, hi = confidence_bounds(dev, edf, conf)
    if one_d:
        dev, edf, lo, hi, al = dev[:, 0], edf[:, 0], lo[:, 0], hi[:, 0], al[:, 0]
    return AllanResult(kind="oadev", fs=fs, m=mi, tau=tau, dev=dev, n=cnt, edf=edf, lo=lo,
                       hi=hi, confidence=conf, n_samples=int(n_samples), alpha=al)

