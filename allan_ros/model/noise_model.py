"""IEEE Std 952 / 1293 noise-model fit of an Allan-variance curve, per axis.

Model (IEEE Std 952-1997 Annex C; IEEE Std 1293; El-Sheimy et al. 2008)::

    AVAR(tau) = 3 Q^2/tau^2 + N^2/tau + (2 ln2/pi) B^2 + K^2 tau/3 + R^2 tau^2/2

with, for a gyro (an accelerometer reads m/s for rad): Q quantization [rad], N white-rate noise
density = angle random walk [rad/s/sqrt(Hz)], B bias instability [rad/s], K rate random walk
[rad/s^2/sqrt(Hz)], R rate ramp [rad/s^2]; optionally a Gauss-Markov and a sinusoidal rate
(:mod:`allan_ros.model.optional_terms`).

:func:`fit_axis` runs the stages: the usable curve points and their EDF, the chi-square ML fit
(EDF-weighted NNLS, :mod:`allan_ros.model.fit`) with each point's EDF then taken from the
fitted model (:mod:`allan_ros.allan.covariance`), Q and R entered only where the likelihood
ratio reaches chi2_1(0.99), the optional terms, every term's profile-likelihood interval with
the model's other terms free and the sandwich (correlation) and misfit inflations, the ceiling
of the curve's upper band (:mod:`allan_ros.model.ceiling`), the classic slope read-offs and
the record-length advice (:mod:`allan_ros.model.advice`). ``docs/noise_model.md`` gives the
method and the reasons for each choice.

Example
-------
A 20-minute simulated gyro at 100 Hz, fitted and turned into a Kalibr block::

    python -c "
    from allan_ros.model.synth import NoiseSpec, generate
    from allan_ros.allan.deviations import oadev
    from allan_ros.model.noise_model import fit_result
    from allan_ros.model.outputs import kalibr_block
    g = generate(NoiseSpec(white=2e-4, bias_instability=5e-5, random_walk=3e-6), 100.0,
                 120_000, seed=1)
    a = generate(NoiseSpec(white=2e-3, bias_instability=4e-4, random_walk=4e-5), 100.0,
                 120_000, seed=2)
    gf = fit_result(oadev(g, 100.0, taus=10), sensor='gyro')
    af = fit_result(oadev(a, 100.0, taus=10), sensor='accel')
    print(gf[0].terms['white_noise'])
    print(kalibr_block(gf, af, 100.0))
    "
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from allan_ros.allan.covariance import AvarCovariance, covariance_model
from allan_ros.model.advice import record_advice
from allan_ros.model.ceiling import cap_terms, term_ceilings
from allan_ros.model.fit import (
    _FLOOR,
    CHI2_1_68,
    CHI2_1_95,
    CHI2_1_99,
    CHI2_1_UPPER,
    MISFIT_P,
    TERMS,
    GoodnessOfFit,
    _Fitter,
    _goodness,
    _kappa,
    _profile_bounds,
    approx_edf,
    model_avar,
)
from allan_ros.model.optional_terms import (
    GaussMarkovTerm,
    OptionalFit,
    SinusoidTerm,
    optional_terms,
    tau_of_min,
    whitened,
)
from allan_ros.model.terms import Term

__all__ = [
    "TERMS",
    "UNITS",
    "Term",
    "AxisFit",
    "fit_axis",
    "fit_result",
    "model_avar",
    "approx_edf",
    "short_tau_slope",
    "slope_readoffs",
    "GoodnessOfFit",
    "MISFIT_P",
]

_SYMBOL = {"quantization": "Q", "white_noise": "N", "bias_instability": "B",
           "random_walk": "K", "rate_ramp": "R"}

#: Units of each term per sensor kind; ``data`` is a generic rate ``u`` (e.g. fractional freq.).
UNITS: dict[str, dict[str, str]] = {
    "gyro": {"quantization": "rad", "white_noise": "rad/s/sqrt(Hz)",
             "bias_instability": "rad/s", "random_walk": "rad/s^2/sqrt(Hz)",
             "rate_ramp": "rad/s^2"},
    "accel": {"quantization": "m/s", "white_noise": "m/s^2/sqrt(Hz)",
              "bias_instability": "m/s^2", "random_walk": "m/s^3/sqrt(Hz)",
              "rate_ramp": "m/s^3"},
    "data": {"quantization": "u*s", "white_noise": "u/sqrt(Hz)", "bias_instability": "u",
             "random_walk": "u/s/sqrt(Hz)", "rate_ramp": "u/s"},
}



@dataclass(frozen=True)
class AxisFit:
    """The fit of one axis.

    Attributes
    ----------
    terms : dict
        ``TERMS`` name -> :class:`Term`.
    readoffs : dict
        Classic slope read-offs (same names and units as ``terms``), None where the curve has
        no part with the term's slope.
    short_tau_slope : float
        Least-squares log-log slope of ADEV over the first decade of tau (-0.5 for white noise).
    record_advice : dict
        Extra record length [s] for +-10 % at 68 % per term (0.0: already there; None: unknown
        or more than 1e4 times the record).
    sensor, fs, n_samples, tau_b, deviance, points, kappa
        Sensor kind, sample rate [Hz], samples, tau [s] of the fitted ADEV minimum, final
        deviance, number of curve points used, interval inflation per term (correlation
        times misfit scale).
    gof : GoodnessOfFit or None
        Goodness of fit (None when the curve had fewer than two usable points).
    gauss_markov : GaussMarkovTerm or None
        The optional exponentially correlated (Gauss-Markov) rate term (None when the curve
        had fewer than two usable points); ``identifiable`` False when it is not in the model.
    sinusoid : SinusoidTerm or None
        The optional sinusoidal rate term, likewise.
    """

    terms: dict[str, Term]
    readoffs: dict[str, float | None]
    short_tau_slope: float
    record_advice: dict[str, float | None]
    sensor: str = "gyro"
    fs: float | None = None
    n_samples: int | None = None
    tau_b: float | None = None
    deviance: float = float("nan")
    points: int = 0
    kappa: dict[str, float] = field(default_factory=dict)
    gof: GoodnessOfFit | None = None
    gauss_markov: GaussMarkovTerm | None = None
    sinusoid: SinusoidTerm | None = None



# ----------------------------------------------------------------------------- read-offs


def short_tau_slope(tau: np.ndarray, avar: np.ndarray, decades: float = 1.0) -> float:
    """Least-squares slope of log ADEV vs log tau over the first ``decades`` of the curve.

    White rate noise gives -0.5 (the paper's Table II). NaN when fewer than 2 points.
    """
    tau = np.asarray(tau, dtype=np.float64)
    avar = np.asarray(avar, dtype=np.float64)
    ok = np.isfinite(avar) & (avar > 0) & (tau > 0)
    tau, avar = tau[ok], avar[ok]
    if tau.size < 2:
        return float("nan")
    sel = tau <= tau[0] * 10.0**decades
    if np.count_nonzero(sel) < 3:
        sel = np.arange(tau.size) < min(3, tau.size)
    x = np.log10(tau[sel])
    y = 0.5 * np.log10(avar[sel])
    return float(np.polyfit(x, y, 1)[0])


def slope_readoffs(tau: np.ndarray, avar: np.ndarray) -> dict[str, float | None]:
    """Classic slope read-offs on the ADEV curve (IEEE 952 Annex C; see module docstring)."""
    tau = np.asarray(tau, dtype=np.float64)
    avar = np.asarray(avar, dtype=np.float64)
    ok = np.isfinite(avar) & (avar > 0) & (tau > 0)
    tau, adev = tau[ok], np.sqrt(avar[ok])
    out: dict[str, float | None] = dict.fromkeys(TERMS)
    if tau.size < 3:
        if tau.size:
            out["bias_instability"] = float(np.min(adev) / math.sqrt(_FLOOR))
        return out
    lt, la = np.log10(tau), np.log10(adev)
    slope = np.gradient(la, lt)
    # slope, tau of the read-off, value of the term from the line's value there
    spec = {"quantization": (-1.0, math.sqrt(3.0), 1.0),
            "white_noise": (-0.5, 1.0, 1.0),
            "random_walk": (0.5, 3.0, 1.0),
            "rate_ramp": (1.0, math.sqrt(2.0), 1.0)}
    # Q and N live at the short-tau end, K and R at the long end: searching the whole curve
    # would read a -1 slope off the noisy last points (few terms) as quantization.
    k_short = max(2, int(math.ceil(0.4 * tau.size)))
    regions = {"quantization": slice(0, k_short), "white_noise": slice(0, k_short),
               "random_walk": slice(tau.size // 3, None), "rate_ramp": slice(tau.size // 3, None)}
    for name, (s, t0, _) in spec.items():
        idx = np.arange(tau.size)[regions[name]]
        i = int(idx[np.argmin(np.abs(slope[idx] - s))])
        if abs(slope[i] - s) > 0.25:
            continue
        out[name] = float(adev[i] * (t0 / tau[i]) ** s)
    out["bias_instability"] = float(np.min(adev) / math.sqrt(_FLOOR))
    return out


# ----------------------------------------------------------------------------- the axis fit


def _check_sensor(sensor: str) -> str:
    if sensor not in UNITS:
        raise ValueError(f"sensor must be one of {sorted(UNITS)}, got {sensor!r}")
    return sensor


#: At most this many curve points enter the fit (its error model is a k x k correlation
#: matrix whose kernels cost k^2 lag sums, avar_cov): denser curves (``taus='all'``: every
#: m, or 100 per decade) are thinned to the points nearest a log-uniform grid, ~20 per
#: decade on a 1-hour record at 400 Hz (every m below ~20 is kept); neighbours that close are
#: correlated at 0.977 (white rate) to 0.996 (rate random walk), so more points add next to
#: no information to the fit (400 points took 8 s and 0.7 GB for the kernels); read-offs use
#: the whole curve.
FIT_MAX_POINTS = 120


def _log_thin(t: np.ndarray, k: int) -> np.ndarray:
    """Indices of the sorted ``t`` (> 0) nearest ``k`` log-uniform points, both ends kept."""
    grid = np.geomspace(t[0], t[-1], k)
    hi = np.clip(np.searchsorted(t, grid), 1, t.size - 1)
    lo = hi - 1
    near = np.where(np.log(grid / t[lo]) < np.log(t[hi] / grid), lo, hi)
    return np.unique(np.concatenate([[0], near, [t.size - 1]]))




def fit_axis(tau: Any, avar: Any, edf: Any = None, *, sensor: str = "gyro",
             n_samples: int | None = None, fs: float | None = None,
             allow_quantization: bool = True, allow_rate_ramp: bool = True) -> AxisFit:
    """Fit the five IEEE 952 terms to one Allan-variance curve.

    Parameters
    ----------
    tau : array_like, shape (k,)
        Averaging times [s].
    avar : array_like, shape (k,)
        Allan variance [(rad/s)^2 or (m/s^2)^2]; non-finite or non-positive points are dropped.
    edf : array_like, shape (k,), or None
        Equivalent degrees of freedom of each point. None: NIST SP 1065 Table 5 approximations
        from ``n_samples`` and ``fs`` for the locally dominant noise type (needs both).
    sensor : {'gyro', 'accel', 'data'}
        Selects the units in the output.
    n_samples : int, optional
        Rate samples in the record (record length ``n_samples/fs`` for the advice).
    fs : float, optional
        Sample rate [Hz] (default ``1/tau[0]``).
    allow_quantization : bool
        False keeps Q out of the model (the samples' evidence does not support it,
        :func:`allan_ros.model.evidence_rules.quantization_supported`); its term is then the
        bound of a model without it.
    allow_rate_ramp : bool
        False keeps R out of the model likewise (a candidate model without it,
        :mod:`allan_ros.model_select`).

    Returns
    -------
    AxisFit
    """
    sensor = _check_sensor(sensor)
    t, a, nu_given, fs = _usable_points(tau, avar, edf, fs, n_samples)
    units = UNITS[sensor]
    slope0 = short_tau_slope(t, a)
    readoffs = slope_readoffs(t, a)
    if t.size < 2:
        nan = float("nan")
        empty = {n: Term(n, nan, nan, nan, nan, nan, units[n], False, "no usable curve points")
                 for n in TERMS}
        return AxisFit(empty, readoffs, slope0, dict.fromkeys(TERMS), sensor=sensor,
                       fs=fs, n_samples=n_samples, points=int(t.size))
    if nu_given is None:
        if n_samples is None or fs is None:
            raise ValueError("edf is None: give n_samples and fs for the EDF approximation")
        nu = approx_edf(t, fs, int(n_samples), np.full(t.size, -1.0))
    else:
        nu = nu_given
    if t.size > FIT_MAX_POINTS:  # dense grids ('all'): the fit's k x k correlation matrix
        keep = _log_thin(t, FIT_MAX_POINTS)
        t, a, nu = t[keep], a[keep], nu[keep]
    assert fs is not None   # set from t[0] when not given (t is not empty here)
    nu_curve = nu           # the curve's own band (the ceiling's, allan_ros.model.ceiling)
    cov = covariance_model(t, float(fs), n_samples)
    fitter, c_hat, d_min, nu = _ml_fit(t, a, nu, cov, n_samples, nu_given is None)
    model_terms, c_hat, d_min = _power_terms(fitter, cov, c_hat, d_min, allow_quantization,
                                             allow_rate_ramp)
    opt = optional_terms(t, a, nu, cov, fitter, c_hat, d_min, model_terms)
    terms, kappas, gof, ctx = _term_intervals(opt, cov, t, units)
    gm, sine = opt.terms(sensor, ctx)
    # no value or bound above what the curve's upper band allows at any fitted tau
    terms = cap_terms(terms, term_ceilings(t, a, nu_curve))
    tau_b = tau_of_min(t, opt.c_hat, opt.extras)
    # the advice extrapolates the five power-law terms (a Gauss-Markov term or sinusoid, where
    # fitted, is left out of that extrapolation)
    advice = record_advice(t, opt.c_hat[:5], terms, fs, n_samples)
    return AxisFit(terms, readoffs, slope0, advice, sensor=sensor,
                   fs=None if fs is None else float(fs),
                   n_samples=None if n_samples is None else int(n_samples), tau_b=tau_b,
                   deviance=float(opt.d_min), points=int(t.size), kappa=kappas, gof=gof,
                   gauss_markov=gm, sinusoid=sine)


def _usable_points(tau: Any, avar: Any, edf: Any, fs: float | None, n_samples: int | None
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, float | None]:
    """The checked curve's usable points in tau order: ``(tau, avar, edf or None, fs)`` (fs
    ``1/tau[0]`` when not given); ValueError for inconsistent arguments."""
    tau = np.asarray(tau, dtype=np.float64).reshape(-1)
    avar = np.asarray(avar, dtype=np.float64).reshape(-1)
    if tau.shape != avar.shape:
        raise ValueError(f"tau {tau.shape} and avar {avar.shape} differ in shape")
    if edf is not None:
        edf = np.asarray(edf, dtype=np.float64).reshape(-1)
        if edf.shape != tau.shape:
            raise ValueError(f"edf {edf.shape} and tau {tau.shape} differ in shape")
    if fs is not None and not (math.isfinite(float(fs)) and float(fs) > 0):
        raise ValueError(f"fs must be a positive finite number of Hz, got {fs!r}")
    if n_samples is not None and int(n_samples) < 2:
        raise ValueError(f"n_samples must be >= 2, got {n_samples!r}")
    ok = np.isfinite(tau) & (tau > 0) & np.isfinite(avar) & (avar > 0)
    if edf is not None:
        ok &= np.isfinite(edf) & (edf > 0)
    order = np.argsort(tau[ok])
    t, a = tau[ok][order], avar[ok][order]
    if fs is None and t.size:
        fs = 1.0 / float(t[0])
    return t, a, (None if edf is None else edf[ok][order]), fs


def _ml_fit(t: np.ndarray, a: np.ndarray, nu: np.ndarray, cov: AvarCovariance,
            n_samples: int | None, approximated: bool
            ) -> tuple[_Fitter, np.ndarray, float, np.ndarray]:
    """The five-term ML fit; with ``n_samples`` refitted with each point's EDF under the
    fitted model (where several noises mix it differs from the single-type value the curve's
    EDF assumed; the smaller of the two where the curve gave one). Returns the fitter, the
    coefficients, the deviance and the EDF used."""
    fitter = _Fitter(t, a, nu)
    c_hat, d_min = fitter.fit()
    if n_samples is not None:
        nu_model = cov.edf(c_hat, fitter.phi @ c_hat)
        nu = nu_model if approximated else np.minimum(nu, nu_model)
        fitter = _Fitter(t, a, nu)
        c_hat, d_min = fitter.fit(start=c_hat)
    return fitter, c_hat, d_min, nu


def _power_terms(fitter: _Fitter, cov: AvarCovariance, c_hat: np.ndarray, d_min: float,
                 allow_quantization: bool, allow_rate_ramp: bool
                 ) -> tuple[np.ndarray, np.ndarray, float]:
    """Which power-law terms are in the model, and the fit in it.

    N, B and K always (they are what an IMU has, and a term dropped because it trades off
    against another would let the survivor's interval pretend it is zero); Q and R only where
    the data demand them (likelihood ratio / kappa >= chi2_1(0.99)): they trade off against N
    and K on the few points at the ends of the curve."""
    model_terms = np.ones(5, dtype=bool)
    for j in (4, 0):
        allowed = allow_rate_ramp if j == 4 else allow_quantization
        if allowed and not c_hat[j] > 0:
            c_j, d_j, lr = c_hat, d_min, 0.0        # not in the fit: nothing to test
        else:
            # the fit without the term (what a term kept out of the model gets)
            start = c_hat.copy()
            start[j] = 0.0
            sub = model_terms.copy()
            sub[j] = False
            c_j, d_j = fitter.fit({j: 0.0}, start=start, free=sub)
            lr = 0.0
            if allowed:     # the likelihood ratio of its absence over its inflation
                g0 = fitter.phi * (fitter.sw / (fitter.phi @ c_hat))[:, None]
                lr = (d_j - d_min) / _kappa(g0, cov.correlation(c_hat), j,
                                            model_terms & (c_hat > 0))
        if lr < CHI2_1_99:
            model_terms[j] = False
            c_hat, d_min = c_j, d_j
    return model_terms, c_hat, d_min


def _term_intervals(opt: OptionalFit, cov: AvarCovariance, t: np.ndarray,
                    units: dict[str, str]
                    ) -> tuple[dict[str, Term], dict[str, float], GoodnessOfFit, tuple]:
    """Every power-law term's value, profile-likelihood intervals and identifiability in the
    final model (its other terms refitted, >= 0, at every profile point), the inflations, the
    goodness of fit and the context the optional terms' bounds take."""
    fitter, c_hat, d_min, model_terms, extras = (opt.fitter, opt.c_hat, opt.d_min,
                                                 opt.model_terms, opt.extras)
    g, corr = whitened(cov, fitter, c_hat, extras)
    active = np.append(model_terms & (c_hat > 0), [True] * len(extras))
    gof = _goodness(t, fitter, np.append(c_hat, np.ones(len(extras))), d_min, g, corr)
    terms: dict[str, Term] = {}
    kappas: dict[str, float] = {}
    for j, name in enumerate(TERMS):
        kap = _kappa(g, corr, j, active) * gof.scale
        kappas[name] = kap
        free = model_terms.copy()
        free[j] = False
        ((lo68, hi68), (lo95, hi95), (_, hi_up)), d0 = _profile_bounds(
            fitter, j, c_hat, d_min, (kap * CHI2_1_68, kap * CHI2_1_95, kap * CHI2_1_UPPER),
            free)
        lr = d0 / kap
        # the likelihood ratio against the term's absence; Q and R must earn their place more
        # clearly (they trade off against N and K on the few points at the curve's ends)
        ident = bool(model_terms[j] and lr >= (CHI2_1_99 if j in (0, 4) else CHI2_1_95)
                     and lo95 > 0.0)
        infl = f"correlation inflation {kap / gof.scale:.2f}" + (
            f", misfit scale {gof.scale:.2f}" if gof.scale > 1.0 else "")
        if ident:
            value = math.sqrt(c_hat[j])
            method = ("chi-square ML fit (EDF-weighted NNLS); profile-likelihood bounds "
                      f"with the model's other terms free, {infl}")
        else:
            # an axis whose term goes unidentified is one whose record ran low: the two-sided
            # 95 % bound, chosen after that decision, covers the truth on too few of them (76 %
            # for K of an accelerometer); the chi2_1(0.999) profile bound still covers >= 95 %
            # of them (test/test_fit_coverage.py)
            hi95 = hi_up
            value = math.sqrt(hi95)
            method = ("not identifiable: value is the 95 % upper bound (profile likelihood "
                      f"at chi2_1(0.999), the model's other terms free, {infl})")
        terms[name] = Term(name, value, math.sqrt(lo68), math.sqrt(hi68), math.sqrt(lo95),
                           math.sqrt(hi95), units[name], ident, method,
                           math.sqrt(c_hat[j]))
    ctx = (c_hat, d_min, g, corr, active, gof.scale, kappas, fitter.p)
    return terms, kappas, gof, ctx


def _n_samples_of(result: Any) -> int | None:
    known = getattr(result, "n_samples", None)
    if known is not None:
        return int(known)
    try:
        n = np.asarray(result.n, dtype=np.int64)
        m = np.asarray(result.m, dtype=np.int64)
        if n.size == 0:
            return None
        return int(np.max(n + 2 * m) - 1)
    except (AttributeError, TypeError, ValueError):
        return None


def fit_result(result: Any, *, sensor: str = "gyro") -> list[AxisFit]:
    """Fit every column of an :class:`allan.result.AllanResult` (one AxisFit per column).

    The result must be an Allan variance (``kind`` 'adev' or 'oadev'); ``n_samples`` is
    recovered from the term counts (``n + 2m - 1``).
    """
    _check_sensor(sensor)
    kind = getattr(result, "kind", "oadev")
    if kind not in ("adev", "oadev"):
        raise ValueError(f"the IEEE 952 model fits an Allan variance, not {kind!r}")
    var = np.asarray(result.dev, dtype=np.float64) ** 2
    edf = np.asarray(result.edf, dtype=np.float64)
    if var.ndim == 1:
        var, edf = var[:, None], edf[:, None]
    ns = _n_samples_of(result)
    return [fit_axis(result.tau, var[:, i], edf[:, i], sensor=sensor, n_samples=ns,
                     fs=float(result.fs)) for i in range(var.shape[1])]
