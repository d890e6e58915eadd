"""Is the static record one stationary process? Its halves and quarters against each other.

A record whose first quarter drifts (a warm-up, a temperature step) or whose noise changes
mid-way is not the one process an Allan fit describes. The test: cut the record into halves
and into quarters; in each segment estimate the overlapping Allan variance at two averaging
times -- ``tau_short`` (``max(1 s, 10 tau0)``, white-noise dominated) and ``tau_long`` (a
sixteenth of a quarter, where a drift or a random walk shows) -- with its EDF (the band rule
of :func:`allan_ros.allan.deviations.oadev`). Under stationarity the segments' ``x_i = ln AVAR_i``
estimate one value with variances ``psi_1(nu_i / 2)`` (trigamma: the variance of the log of a
chi-square over its degrees of freedom), so

    X^2 = sum_i (x_i - xbar_w)^2 / var_i,   xbar_w the inverse-variance weighted mean,

is chi-square with ``k - 1`` degrees of freedom. The four tests (halves and quarters, two
taus) are combined by Bonferroni: ``p = min(1, 4 min p_j)``; the verdict is ``stationary``
when ``p >= STATIONARITY_P`` (0.01). The band's EDF is the conservative one (the plausible
noise type with the fewest degrees of freedom), so the test errs towards ``stationary``.

Reference: NIST SP 1065 sec. 5.2 (EDF and chi-square intervals of AVAR); Cochran's Q test of
homogeneity of independent estimates (Cochran 1954, Biometrics 10(1)).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.special import gammaincc, polygamma

__all__ = ["LONG_TERMS", "STATIONARITY_P", "bound_long_terms", "segment_agreement"]

#: Below this combined p-value the segments disagree: the record is not stationary.
STATIONARITY_P = 0.01


def _avar_at(y: np.ndarray, fs: float, taus: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    from allan_ros.allan.deviations import oadev

    r = oadev(y, fs, taus=taus)
    return np.asarray(r.dev, dtype=np.float64) ** 2, np.asarray(r.edf, dtype=np.float64)


def segment_agreement(y: Any, fs: float) -> dict[str, Any]:
    """The stationarity test of one axis's rate samples ``y`` (n,) at ``fs`` [Hz].

    Returns the report's per-axis ``stationarity`` block: ``verdict`` ('stationary',
    'not stationary' or 'too short'), ``p_value``, ``taus_s``, and per split (``halves``,
    ``quarters``) the segments' Allan deviations at each tau, the statistic and p-value,
    ``largest_ratio``: the largest segment's AVAR over the smallest's at the tau that decides,
    and ``long_tau_stationary``: whether the long tau's tests alone pass (with the same
    Bonferroni factor; False: :func:`bound_long_terms` applies).
    """
    y = np.asarray(y, dtype=np.float64).reshape(-1)
    y = y[np.isfinite(y)]
    fs = float(fs)
    quarter = y.size // 4
    tau_short = max(1.0, 10.0 / fs)
    tau_long = quarter / fs / 16.0
    if quarter < 64 or tau_long < 2.0 * tau_short:
        return {"verdict": "too short", "p_value": None, "taus_s": None, "halves": None,
                "quarters": None,
                "note": "a quarter of the record is too short to test the segments"}
    taus = np.array([round(tau_short * fs), round(tau_long * fs)]) / fs
    out: dict[str, Any] = {"taus_s": taus.tolist()}
    ps: list[float] = []
    worst = (math.inf, "", 1.0, 0.0)
    for name, k in (("halves", 2), ("quarters", 4)):
        size = y.size // k
        av, nu = [], []
        for i in range(k):
            a, e = _avar_at(y[i * size:(i + 1) * size], fs, taus)
            av.append(a)
            nu.append(e)
        avar = np.vstack(av)                     # (k, 2)
        edf = np.vstack(nu)
        x = np.log(avar)
        var = polygamma(1, edf / 2.0)
        w = 1.0 / var
        xbar = (w * x).sum(axis=0) / w.sum(axis=0)
        stat = ((x - xbar) ** 2 * w).sum(axis=0)
        p = gammaincc((k - 1) / 2.0, stat / 2.0)
        out[name] = {"adev": np.sqrt(avar).tolist(), "edf": edf.tolist(),
                     "statistic": stat.tolist(), "p_value": p.tolist()}
        for j in range(2):
            ps.append(float(p[j]))
            if p[j] < worst[0]:
                worst = (float(p[j]), name, float(taus[j]),
                         float(avar[:, j].max() / avar[:, j].min()))
    p_all = min(1.0, len(ps) * min(ps))
    out["p_value"] = p_all
    stationary = p_all >= STATIONARITY_P
    out["verdict"] = "stationary" if stationary else "not stationary"
    # the long tau's two tests (ps[1], ps[3]) under the same Bonferroni factor: where they
    # fail, a drift or a change lives in the long taus, where K and the ramp are read
    out["long_tau_stationary"] = bool(min(1.0, len(ps) * min(ps[1], ps[3])) >= STATIONARITY_P)
    out["largest_ratio"] = worst[3]
    out["note"] = (f"halves and quarters agree (p {p_all:.2g})" if stationary else
                   f"the {worst[1]} disagree at tau {worst[2]:.3g} s (p {p_all:.2g}; AVAR "
                   f"differs up to x{worst[3]:.2f} between segments): a drift or a change "
                   "of the noise; the fit describes their mixture")
    return out


#: the terms read at the long taus: on a record whose long taus disagree between segments
#: (a drift, a change) their estimates describe a mixture
LONG_TERMS = ("random_walk", "rate_ramp")


def bound_long_terms(fit: Any, stationarity: dict[str, Any] | None) -> Any:
    """``fit`` (a :class:`allan_ros.model.noise_model.AxisFit`) with its identified long-tau
    terms (:data:`LONG_TERMS`) turned into their 95 % upper bounds when the stationarity test
    says the long taus are not stationary (``long_tau_stationary`` False); else ``fit``.

    Why: a drift or a noise change adds Allan variance where it lives; the estimate of K (or
    the ramp) from the whole record is then the mixture's, above the calm process's, with an
    interval that does not cover it (8 of 99 axes on the drifting real-like records). What
    the record does support is a bound: the added variance cannot lower the curve, so the 95 %
    upper bound still holds the calm process's value. imu.yaml then carries the bound and
    says so, as for any term the record only bounds."""
    if not stationarity or stationarity.get("long_tau_stationary", True):
        return fit
    from dataclasses import replace

    terms = dict(fit.terms)
    advice = dict(fit.record_advice)
    changed = False
    for name in LONG_TERMS:
        t = terms.get(name)
        if t is None or not t.identifiable or not math.isfinite(t.hi95):
            continue
        terms[name] = replace(t, value=t.hi95, identifiable=False,
                              method=f"95 % upper bound: the record's long taus are not "
                                     f"stationary (a drift or a change; {t.method})")
        advice[name] = None         # no longer record of this kind makes it stationary
        changed = True
    return replace(fit, terms=terms, record_advice=advice) if changed else fit
