"""The optional terms of the axis fit: a first-order Gauss-Markov rate and a sinusoidal rate
(IEEE Std 952's exponentially correlated and sinusoidal noise) tried beside the power-law
terms, each entering when its deviance drop over its inflation reaches its threshold
(``GM_ENTER``, ``SINE_ENTER``), with profile-likelihood bounds of both of its parameters.

:func:`optional_terms` is the stage of :func:`allan_ros.model.noise_model.fit_axis` after Q
and R are settled; the profiles themselves are :mod:`allan_ros.model.gm_sinusoid`'s.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar

from allan_ros.allan.covariance import AvarCovariance
from allan_ros.model.fit import CHI2_1_68, CHI2_1_95, _basis, _Fitter, _goodness, _kappa
from allan_ros.model.gm_sinusoid import (
    GM_ENTER,
    SINE_ENTER,
    SINE_PER_DECADE,
    GMProfile,
    gm_avar,
    gm_dlogt,
    gm_range,
    gm_search,
    gm_sigma2_bounds,
    gm_time_bounds,
    sine_avar,
    sine_dlogf,
    sine_range,
)
from allan_ros.model.terms import Term

__all__ = ["GM_UNITS", "Extra", "GaussMarkovTerm", "OptionalFit", "SinusoidTerm",
           "optional_terms", "tau_of_min", "whitened"]

#: (kind, column, its nonlinear parameter: T [s] or f0 [Hz]) of each optional term entered
Extra = tuple[str, int, float]


@dataclass(frozen=True)
class GaussMarkovTerm:
    """The optional first-order Gauss-Markov rate term (:mod:`allan_ros.model.gm_sinusoid`).

    ``sigma`` [rate unit] and ``corr_time`` T [s] are :class:`Term` s (profile-likelihood
    bounds; a bound the data do not give is 0 or inf); both NaN when the term is not in the
    model. ``statistic`` is the deviance drop it brings over its inflation, ``threshold`` the
    value it had to reach (:data:`allan_ros.model.gm_sinusoid.GM_ENTER`); NaN where no Gauss-Markov
    hump fits inside the curve's taus.
    """

    sigma: Term
    corr_time: Term
    identifiable: bool
    statistic: float
    threshold: float
    method: str


@dataclass(frozen=True)
class SinusoidTerm:
    """The optional sinusoidal rate term (IEEE Std 952: ``AVAR = A^2 (sin^2(pi f0 tau) /
    (pi f0 tau))^2`` for a rate ``A sin(2 pi f0 t + phase)``): ``amplitude`` A [rate unit] and
    ``frequency`` f0 [Hz] as :class:`Term` s, the rest as :class:`GaussMarkovTerm`."""

    amplitude: Term
    frequency: Term
    identifiable: bool
    statistic: float
    threshold: float
    method: str


@dataclass
class OptionalFit:
    """The fit after the optional terms' stage: the fitter, coefficients, deviance and model
    columns with the entered terms (``extras``), and what each optional term's bounds need
    (its profile, the range it was searched in and its entry statistic)."""

    fitter: _Fitter
    c_hat: np.ndarray
    d_min: float
    model_terms: np.ndarray
    extras: list[Extra]
    gm_profile: GMProfile | None
    gm_range: tuple[float, float] | None
    gm_stat: float
    sine_profile: GMProfile | None
    sine_range: tuple[float, float] | None
    sine_stat: float

    def terms(self, sensor: str, ctx: tuple) -> tuple[GaussMarkovTerm, SinusoidTerm]:
        """The two optional terms, with ``ctx`` = (c, deviance, whitened Jacobian,
        correlation, active columns, misfit scale, kappas, power-law columns) of the final
        fit (the kappas are completed here)."""
        kinds = [e[0] for e in self.extras]
        gm = _gm_term(sensor, self.gm_profile, self.gm_range, self.gm_stat,
                      kinds.index("gm") if "gm" in kinds else None, self.extras, ctx)
        sine = _sine_term(sensor, self.sine_profile, self.sine_range, self.sine_stat,
                          kinds.index("sine") if "sine" in kinds else None, self.extras, ctx)
        return gm, sine


def optional_terms(t: np.ndarray, a: np.ndarray, nu: np.ndarray, cov: AvarCovariance,
                   fitter: _Fitter, c_hat: np.ndarray, d_min: float,
                   model_terms: np.ndarray) -> OptionalFit:
    """The Gauss-Markov term (the sixth column at the T minimising the profile deviance,
    entered when its deviance drop over its inflation reaches ``GM_ENTER``), then a sinusoid
    (frequency f0) beside the model so far, likewise at ``SINE_ENTER``."""
    extras: list[Extra] = []
    gm_range_t = gm_range(t) if t.size >= 8 else None
    gm_stat = float("nan")
    prof = None
    if gm_range_t is not None:
        prof = GMProfile(t, a, nu, np.append(model_terms, True), np.append(c_hat, 0.0))
        t_try = gm_search(prof, gm_range_t)
        gm_stat, entered = _entry(cov, prof, t_try, d_min, model_terms, extras, "gm",
                                  GM_ENTER)
        if entered:
            d_min, c_hat, fitter = prof.at(t_try)
            model_terms = np.append(model_terms, True)
            extras.append(("gm", 5, t_try))
    sine_range_f = sine_range(t) if t.size >= 8 else None
    sine_stat = float("nan")
    sprof = None
    if sine_range_f is not None:
        before = fitter.phi[:, 5:] if fitter.p > 5 else None
        sprof = GMProfile(t, a, nu, np.append(model_terms, True), np.append(c_hat, 0.0),
                          column=_sine_unit, before=before)
        f_try = gm_search(sprof, sine_range_f, SINE_PER_DECADE)
        sine_stat, entered = _entry(cov, sprof, f_try, d_min, model_terms, extras, "sine",
                                    SINE_ENTER)
        if entered:
            d_min, c_hat, fitter = sprof.at(f_try)
            model_terms = np.append(model_terms, True)
            extras.append(("sine", sprof.j, f_try))
            if prof is not None and extras[0][0] == "gm":
                # the Gauss-Markov profile again, with the sinusoid beside it
                prof = GMProfile(t, a, nu, model_terms.copy(), c_hat.copy(),
                                 after=_sine_unit(t, f_try)[:, None])
    return OptionalFit(fitter, c_hat, d_min, model_terms, extras, prof, gm_range_t, gm_stat,
                       sprof, sine_range_f, sine_stat)


GM_UNITS = {"gyro": "rad/s", "accel": "m/s^2", "data": "u"}


def _sine_unit(t: np.ndarray, f: float) -> np.ndarray:
    return sine_avar(t, 1.0, f)


_JACOBIAN = {"gm": gm_dlogt, "sine": sine_dlogf}
_COLUMN = {"gm": lambda t, p: gm_avar(t, 1.0, p), "sine": _sine_unit}


def whitened(cov: AvarCovariance, fitter: _Fitter, c: np.ndarray,
              extras: Sequence[Extra]) -> tuple[np.ndarray, np.ndarray]:
    """Whitened Jacobian (the fitter's columns, then one column per nonlinear parameter of
    ``extras``: ln T, ln f0) and the correlation of the points under the fit ``c``."""
    t = cov.tau
    model = fitter.phi @ c
    jac = [(c[j] * _JACOBIAN[kind](t, p))[:, None] for kind, j, p in extras]
    g = np.hstack([fitter.phi, *jac]) * (fitter.sw / model)[:, None]
    return g, cov.correlation(c, extras)


def _entry(cov: AvarCovariance, prof: GMProfile, p: float, d_base: float,
           model_terms: np.ndarray,
           extras: list[Extra], kind: str, threshold: float
           ) -> tuple[float, bool]:
    """The entry statistic of the varying column of ``prof`` at ``p`` (deviance drop over its
    correlation inflation and the misfit scale of the larger fit) and whether it enters."""
    d1, c1, f1 = prof.at(p)
    if not (c1[prof.j] > 0 and d1 < d_base):
        return 0.0, False
    ex = [*extras, (kind, prof.j, p)]
    g1, corr1 = whitened(cov, f1, c1, ex)
    terms1 = np.append(model_terms, True)
    act1 = np.append(terms1 & (c1 > 0), [True] * len(ex))
    gof1 = _goodness(cov.tau, f1, np.append(c1, np.ones(len(ex))), d1, g1, corr1)
    stat = (d_base - d1) / (_kappa(g1, corr1, prof.j, act1) * gof1.scale)
    return float(stat), bool(stat >= threshold)


def _pair_term(names: tuple[str, str], units: tuple[str, str], label: str,
               prof: GMProfile | None, rng: tuple[float, float] | None, stat: float,
               threshold: float, idx: int | None, extras: Sequence[Extra],
               ctx: tuple, per_decade: int) -> tuple[Term, Term, bool, str]:
    """The (amplitude, parameter) Terms of an optional term: profile bounds of its squared
    amplitude (envelope over the parameter) and of the parameter, or NaN Terms saying why it
    is not in the model."""
    nan = float("nan")
    if prof is None or rng is None or idx is None:
        why = ("not in the model: " + (
            f"the curve spans too few taus for a {label}" if rng is None else
            f"its deviance drop over its inflation, {stat:.1f}, is below {threshold} (the "
            f"likelihood does not support a {label})"))
        return (Term(names[0], nan, nan, nan, nan, nan, units[0], False, why),
                Term(names[1], nan, nan, nan, nan, nan, units[1], False, why), False, why)
    c_hat, d_min, g, corr, active, scale, kappas, p_cols = ctx
    _, j, p_hat = extras[idx]
    kap_s = _kappa(g, corr, j, active) * scale
    kap_p = _kappa(g, corr, p_cols + idx, active) * scale
    kappas[names[0]] = kap_s
    kappas[names[1]] = kap_p
    limits = (rng[0] / 10.0, rng[1] * 10.0)
    (p68, p95, p_env) = gm_time_bounds(prof, p_hat, d_min,
                                       (kap_p * CHI2_1_68, kap_p * CHI2_1_95,
                                        max(kap_s, kap_p) * CHI2_1_95), limits, per_decade)
    (s68, s95) = gm_sigma2_bounds(prof, p_hat, d_min, (kap_s * CHI2_1_68, kap_s * CHI2_1_95),
                                  p_env, limits)
    ident = bool(s95[0] > 0.0)
    infl = f"correlation inflation {kap_s / scale:.2f}" + (
        f", misfit scale {scale:.2f}" if scale > 1.0 else "")
    par = "T" if names[0] == "gauss_markov" else "f0"
    method = (f"{label}, entered at deviance drop {stat:.1f} >= {threshold}; "
              f"profile-likelihood bounds with {par} and the other terms free, {infl}")
    amp = math.sqrt(c_hat[j])
    first = Term(names[0], amp, math.sqrt(s68[0]), math.sqrt(s68[1]), math.sqrt(s95[0]),
                 math.sqrt(s95[1]), units[0], ident, method, amp)
    second = Term(names[1], p_hat, p68[0], p68[1], p95[0], p95[1], units[1], ident, method,
                  p_hat)
    return first, second, ident, method


def _gm_term(sensor: str, prof: GMProfile | None, rng: tuple[float, float] | None,
             stat: float, idx: int | None, extras: Sequence[Extra],
             ctx: tuple) -> GaussMarkovTerm:
    sigma, corr_time, ident, method = _pair_term(
        ("gauss_markov", "gauss_markov_corr_time"), (GM_UNITS[sensor], "s"),
        "first-order Gauss-Markov term (IEEE Std 952 exponentially correlated noise)",
        prof, rng, stat, GM_ENTER, idx, extras, ctx, 6)
    return GaussMarkovTerm(sigma, corr_time, ident, stat, GM_ENTER, method)


def _sine_term(sensor: str, prof: GMProfile | None, rng: tuple[float, float] | None,
               stat: float, idx: int | None, extras: Sequence[Extra],
               ctx: tuple) -> SinusoidTerm:
    amp, freq, ident, method = _pair_term(
        ("sinusoid", "sinusoid_frequency"), (GM_UNITS[sensor], "Hz"),
        "sinusoidal rate (IEEE Std 952 sinusoidal noise)", prof, rng, stat, SINE_ENTER, idx,
        extras, ctx, SINE_PER_DECADE)
    return SinusoidTerm(amp, freq, ident, stat, SINE_ENTER, method)


def tau_of_min(t: np.ndarray, c: np.ndarray,
                extras: Sequence[Extra] = ()) -> float:
    """The tau [s] of the fitted model's AVAR minimum (coefficients ``c``, optional terms
    ``extras``) within ``[t[0], t[-1]]``: a 400-point log grid refined between the grid's
    neighbours."""
    def model(tau: np.ndarray) -> np.ndarray:
        out = _basis(tau) @ c[:5]
        for kind, j, p in extras:
            out = out + c[j] * _COLUMN[kind](tau, p)
        return out

    grid = np.geomspace(t[0], t[-1], 400)
    i = int(np.argmin(model(grid)))
    lo, hi = math.log(grid[max(i - 1, 0)]), math.log(grid[min(i + 1, grid.size - 1)])
    if hi > lo:   # refined between the grid's neighbours (the grid alone is 3 % coarse)
        res = minimize_scalar(lambda u: float(model(np.array([math.exp(u)]))[0]),
                              bounds=(lo, hi), method="bounded", options={"xatol": 1e-6})
        if res.fun <= float(model(grid[i:i + 1])[0]):
            return float(math.exp(res.x))
    return float(grid[i])
