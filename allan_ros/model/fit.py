"""The numeric core of the IEEE 952 noise-model fit: basis, EDF fallback, the sandwich
inflation, the constrained chi-square ML fitter, profile-likelihood bounds and the goodness of
fit (the correlation matrix it takes comes from :mod:`allan_ros.allan.covariance`).

The method is described in :mod:`allan_ros.model.noise_model` (which builds the per-axis fit, its
term selection, read-offs and advice on top of these pieces); everything here is pure numpy /
scipy on arrays in SI units.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import brentq, nnls
from scipy.special import chdtrc

from allan_ros.allan.confidence import chi2_ppf
from allan_ros.model.ieee952 import FLICKER_FLOOR, TERMS, term_avar

__all__ = ["CHI2_1_68", "CHI2_1_95", "CHI2_1_99", "CHI2_1_UPPER", "TERMS", "GoodnessOfFit",
           "MISFIT_P", "approx_edf", "model_avar"]

_FLOOR = FLICKER_FLOOR

#: chi-square (1 dof) quantiles of the profile-likelihood thresholds: the 68.3 %, 95 % and
#: 99 % intervals and entries, and the deviance of the upper bound reported for a term that
#: is not identified (0.999)
CHI2_1_68 = float(chi2_ppf(0.6827, 1.0))
CHI2_1_95 = float(chi2_ppf(0.95, 1.0))
CHI2_1_99 = float(chi2_ppf(0.99, 1.0))
CHI2_1_UPPER = float(chi2_ppf(0.999, 1.0))


# ----------------------------------------------------------------------------- basis / model


def _basis(tau: np.ndarray) -> np.ndarray:
    """(k, 5) AVAR of each IEEE 952 term at unit coefficient (:func:`ieee952.term_avar`)."""
    tau = np.asarray(tau, dtype=np.float64)
    return np.stack([term_avar(name, 1.0, tau) for name in TERMS], axis=1)


def model_avar(tau: np.ndarray, coeffs: dict[str, float] | Sequence[float]) -> np.ndarray:
    """IEEE 952 Allan variance at ``tau`` [s] from coefficients (Q, N, B, K, R) in SI.

    ``coeffs`` is a mapping from ``TERMS`` names (missing: 0) or a 5-sequence in TERMS order.
    """
    if isinstance(coeffs, dict):
        v = np.array([float(coeffs.get(t, 0.0) or 0.0) for t in TERMS])
    else:
        v = np.asarray(coeffs, dtype=np.float64)
        if v.shape != (5,):
            raise ValueError("coeffs must be a mapping or 5 values (Q, N, B, K, R)")
    return _basis(np.asarray(tau, dtype=np.float64)) @ (v**2)


# ----------------------------------------------------------------------------- EDF fallback


def _edf_type(mu: int, n: float, m: np.ndarray) -> np.ndarray:
    """NIST SP 1065 Table 5 overlapping-ADEV EDF approximations (Howe et al.), N phase pts."""
    m = np.asarray(m, dtype=np.float64)
    if mu <= -2:  # white PM (quantization)
        e = (n + 1.0) * (n - 2.0 * m) / (2.0 * (n - m))
    elif mu == -1:  # white FM
        e = (3.0 * (n - 1.0) / (2.0 * m) - 2.0 * (n - 2.0) / n) * 4.0 * m**2 / (4.0 * m**2 + 5.0)
    elif mu == 0:  # flicker FM
        e = np.where(m <= 1, 2.0 * (n - 2.0) ** 2 / (2.3 * n - 4.9),
                     5.0 * n**2 / (4.0 * m * (n + 3.0 * m)))
    else:  # random-walk FM (also used for the ramp)
        e = ((n - 2.0) / m) * ((n - 1.0) ** 2 - 3.0 * m * (n - 1.0) + 4.0 * m**2) / (n - 3.0) ** 2
    return np.maximum(e, 1.0)


def approx_edf(tau: np.ndarray, fs: float, n_samples: int, mu: np.ndarray) -> np.ndarray:
    """Approximate EDF of overlapping AVAR points (the first fit's weights when no EDF is
    given).

    Parameters
    ----------
    tau : array, seconds. fs : Hz. n_samples : rate samples in the record.
    mu : array
        Local log-log slope of the AVAR (-2 quantization ... +1 random walk); the EDF is
        interpolated in log between the integer noise types of NIST SP 1065 Table 5.
    """
    tau = np.asarray(tau, dtype=np.float64)
    m = np.maximum(np.round(tau * fs), 1.0)
    n = float(n_samples) + 1.0
    mu = np.clip(np.broadcast_to(np.asarray(mu, dtype=np.float64), tau.shape), -2.0, 1.0)
    lo = np.minimum(np.floor(mu), 0.0).astype(int)  # -2, -1 or 0; mu = 1 uses frac = 1
    frac = mu - lo
    with np.errstate(divide="ignore", invalid="ignore"):
        table = np.log(np.stack([_edf_type(k, n, m) for k in (-2, -1, 0, 1)]))  # (4, k)
    idx = np.arange(tau.size)
    e0 = table[lo + 2, idx]
    e1 = table[lo + 3, idx]
    return np.exp((1.0 - frac) * e0 + frac * e1)


# ----------------------------------------------------------------------------- correlation


def _kappa(g: np.ndarray, corr: np.ndarray, j: int, active: np.ndarray) -> float:
    cols = np.union1d(np.flatnonzero(active), [j]).astype(int)
    gg = g[:, cols]
    h = gg.T @ gg
    try:
        hinv = np.linalg.pinv(h)
    except np.linalg.LinAlgError:
        return 1.0
    v = hinv @ (gg.T @ corr @ gg) @ hinv
    k = int(np.flatnonzero(cols == j)[0])
    if not (hinv[k, k] > 0 and np.isfinite(v[k, k])):
        return 1.0
    return float(max(1.0, v[k, k] / hinv[k, k]))


def _sandwich_sd(g: np.ndarray, corr: np.ndarray, cols: np.ndarray) -> np.ndarray:
    gg = g[:, cols]
    hinv = np.linalg.pinv(gg.T @ gg)
    v = hinv @ (gg.T @ corr @ gg) @ hinv
    return np.sqrt(np.maximum(np.diag(v), 0.0))


# ----------------------------------------------------------------------------- the ML fit


def _deviance(a: np.ndarray, nu: np.ndarray, m: np.ndarray) -> float:
    if (m <= 0).any():
        return math.inf
    r = a / m
    return float((nu * (r - 1.0 - np.log(r))).sum())


class _Fitter:
    """Constrained chi-square ML fit of c >= 0 with some coefficients optionally fixed."""

    def __init__(self, tau: np.ndarray, a: np.ndarray, nu: np.ndarray,
                 extra: np.ndarray | None = None) -> None:
        """``extra`` (k, e): further non-negative basis columns after the five IEEE 952 ones
        (a Gauss-Markov term at a fixed correlation time, a sinusoid at a fixed frequency)."""
        self.a, self.nu = a, nu
        self.phi = _basis(tau)
        k = self.phi.shape[0]
        if extra is not None:
            self.phi = np.hstack([self.phi, np.asarray(extra).reshape(k, -1)])
        self.p = self.phi.shape[1]
        self.sw = np.sqrt(nu / 2.0)

    def fit(self, fixed: dict[int, float] | None = None, start: np.ndarray | None = None,
            free: np.ndarray | None = None) -> tuple[np.ndarray, float]:
        fixed = fixed or {}
        free_idx = [j for j in range(self.p) if j not in fixed and (free is None or free[j])]
        c = np.zeros(self.p)
        fixed_mask = np.zeros(self.p, dtype=bool)
        for j, v in fixed.items():
            c[j] = v
            fixed_mask[j] = True
        offset = self.phi @ c
        if start is not None and np.all(self.phi @ np.where(fixed_mask, c, start) > 0):
            c[free_idx] = start[free_idx]
            w_model = self.phi @ c
            best_d = _deviance(self.a, self.nu, w_model)
        else:
            w_model = self.a.copy()
            best_d = math.inf
        best = c.copy()
        if not free_idx:
            return c, _deviance(self.a, self.nu, offset)
        phif = self.phi[:, free_idx]
        fi = np.asarray(free_idx)
        rhs = self.a - offset
        maxiter = 50 * len(free_idx)
        for _ in range(60):
            wt = self.sw / w_model
            amat = phif * wt[:, None]
            scale = np.sqrt(np.add.reduce(amat * amat, axis=0))  # np.linalg.norm(axis=0)
            scale[scale == 0] = 1.0
            y, _ = nnls(amat / scale, rhs * wt, maxiter=maxiter)
            cand = c.copy()
            cand[fi] = y / scale
            d_new = _deviance(self.a, self.nu, self.phi @ cand)
            step = 1.0
            while d_new > best_d and step > 1e-3 and math.isfinite(best_d):
                step *= 0.5
                mix = best + step * (cand - best)
                d_new = _deviance(self.a, self.nu, self.phi @ mix)
                if d_new <= best_d:
                    cand = mix
            if d_new > best_d:
                break
            conv = best_d - d_new < 1e-8 * max(1.0, abs(d_new))
            best, best_d = cand, d_new
            w_model = np.maximum(self.phi @ best, 1e-300)
            if conv:
                break
        return best, best_d

    def profile(self, j: int, v: float, c_hat: np.ndarray, free: np.ndarray
                ) -> tuple[np.ndarray, float]:
        """The fit with ``c_j = v`` fixed and ``free`` refitted, from ``c_hat`` (``c_j = v``):
        ``(c, deviance)``."""
        start = c_hat.copy()
        start[j] = v
        return self.fit({j: v}, start=start, free=free)


def _crossing(excess: Callable[[float], float], thr: float, r_hat: float, r0: float,
              floor: float | None) -> float | None:
    """The r = sqrt(c_j) on r0's side of r_hat where ``excess(r^2)`` crosses ``thr``.

    Brent on ``sqrt(excess) - sqrt(thr)``, which is nearly linear in ``r - r_hat`` near the
    optimum (the deviance is nearly quadratic there), in a bracket from the guess r0: for the
    lower side (``floor``: the lowest r, where the excess is known to exceed thr) it is
    [floor, r0] or [r0, r_hat]; for the upper side (floor None) r0's distance from r_hat is
    doubled until the excess exceeds thr. None when no bracket is found (the caller falls
    back to a wider search)."""
    st = math.sqrt(thr)

    def h(r: float) -> float:
        return math.sqrt(max(excess(r * r), 0.0)) - st

    if r0 == r_hat:
        return None
    h0 = h(r0)
    if floor is not None:
        a, b = (r0, r_hat) if h0 >= 0.0 else (floor, r0)
    elif h0 >= 0.0:
        a, b = r_hat, r0
    else:
        d, a = r0 - r_hat, r0
        for _ in range(40):
            d *= 2.0
            b = r_hat + d
            if h(b) >= 0.0:
                break
            a = b
        else:
            return None
    lo_r, hi_r = min(a, b), max(a, b)
    try:
        return float(brentq(h, lo_r, hi_r, xtol=1e-12 * max(abs(hi_r), 1e-300), rtol=1e-5,
                            maxiter=60))
    except ValueError:
        return None


def _profile_bounds(fitter: _Fitter, j: int, c_hat: np.ndarray, d_min: float,
                    thresholds: Sequence[float],
                    free: np.ndarray) -> tuple[list[tuple[float, float]], float]:
    """Profile-likelihood (lo, hi) of c_j for each deviance threshold (``free``: the other
    coefficients refitted; the rest stay 0), and the deviance excess of ``c_j = 0`` (the
    likelihood-ratio statistic of the term's absence; 0 when the fit already has it at 0)."""
    phi_j = fitter.phi[:, j]
    v_scale = float(np.min(fitter.a / phi_j))  # term alone reaching the data at one point

    seen: dict[float, float] = {}   # the thresholds' searches meet the same points
    # warm starts: each profile point starts from the solution at the nearest point done
    done_lv: list[float] = []
    done_c: list[np.ndarray] = []

    def excess(v: float) -> float:
        e = seen.get(v)
        if e is None:
            start = c_hat
            if v > 0 and done_lv:
                lv = math.log(v)
                start = done_c[min(range(len(done_lv)), key=lambda i: abs(done_lv[i] - lv))]
            c, d = fitter.profile(j, v, start, free)
            if v > 0:
                done_lv.append(math.log(v))
                done_c.append(c)
            e = seen[v] = d - d_min
        return e

    d0 = excess(0.0) if c_hat[j] > 0 else 0.0
    r_hat = math.sqrt(max(c_hat[j], 0.0))
    out = []
    prev: tuple[float, float, float] | None = None   # (threshold, r_lo, r_hi) found last
    for thr in thresholds:
        # lower bound
        if c_hat[j] <= 0 or d0 <= thr:
            lo = 0.0
        else:
            # near the bound the excess is about quadratic in r = sqrt(c_j): start from the
            # last threshold's bound scaled by sqrt(thr / thr_last), else from r_hat / 2
            r0 = (r_hat - (r_hat - prev[1]) * math.sqrt(thr / prev[0])
                  if prev is not None and prev[1] < r_hat else 0.5 * r_hat)
            r = _crossing(excess, thr, r_hat, max(r0, 0.0), 0.0)
            lo = 0.0 if r is None else r * r
        # upper bound: from the last threshold's bound or the mirror of the lower one; where
        # neither exists, a geometric search then Brent in log v
        r_lo = math.sqrt(lo)
        r = None
        if prev is not None and prev[2] > r_hat:
            r = _crossing(excess, thr, r_hat,
                          r_hat + (prev[2] - r_hat) * math.sqrt(thr / prev[0]), None)
        elif c_hat[j] > 0 and lo > 0:
            r = _crossing(excess, thr, r_hat, 2.0 * r_hat - r_lo, None)
        if r is not None:
            hi = r * r
        else:
            v_lo = max(c_hat[j], v_scale * 1e-10)
            v_hi = v_lo
            e_hi = excess(v_hi) if v_hi != c_hat[j] else 0.0
            tries = 0
            while e_hi <= thr and tries < 40:
                v_lo = v_hi
                v_hi *= 10.0 if v_hi < v_scale else 3.0
                e_hi = excess(v_hi)
                tries += 1
            if e_hi <= thr:
                hi = v_hi
            elif v_lo >= v_hi:
                hi = v_hi
            else:
                try:
                    lv = brentq(lambda u, t=thr: excess(math.exp(u)) - t, math.log(v_lo),
                                math.log(v_hi), xtol=1e-5, maxiter=60)
                    hi = math.exp(lv)
                except ValueError:
                    hi = v_hi
        prev = (thr, r_lo, math.sqrt(hi))
        out.append((lo, hi))
    return out, d0


# ----------------------------------------------------------------------------- goodness of fit


#: a fit whose deviance the model's own noise explains with probability below this is a misfit
MISFIT_P = 0.01


@dataclass(frozen=True)
class GoodnessOfFit:
    """How well the five-term model explains the curve (see :func:`_goodness`).

    ``deviance`` of the ML fit; ``dof`` its expected value under the model (the curve points
    less the fitted terms, corrected for the correlation of overlapping points: a
    Satterthwaite chi-square ``scale * chi2(nu)``); ``chi2_per_dof = deviance / dof`` (about 1
    for a fitting model); ``p_value`` of the deviance under that distribution; ``status``
    ``'ok'`` or ``'misfit'`` (``p_value < MISFIT_P``); ``scale`` the quasi-likelihood factor
    by which a misfit widens every interval (``chi2_per_dof``, else 1); ``tau_min_s``,
    ``tau_max_s`` the range of the points fitted.
    """

    deviance: float
    dof: float
    chi2_per_dof: float
    p_value: float
    status: str
    scale: float
    tau_min_s: float
    tau_max_s: float

    def to_dict(self) -> dict[str, Any]:
        return {"deviance": _finite(self.deviance), "dof": _finite(self.dof),
                "chi2_per_dof": _finite(self.chi2_per_dof), "p_value": _finite(self.p_value),
                "status": self.status, "interval_scale": _finite(self.scale),
                "tau_min_s": _finite(self.tau_min_s), "tau_max_s": _finite(self.tau_max_s)}


def _goodness(t: np.ndarray, fitter: _Fitter, c_hat: np.ndarray, d_min: float, g: np.ndarray,
              corr: np.ndarray) -> GoodnessOfFit:
    """Goodness of fit of the ML curve.

    The deviance is close to ``z' M z`` with ``z`` the standardised errors (correlation ``C``,
    the module's model of overlapping points) and ``M`` the projection off the fitted terms'
    columns of the whitened Jacobian ``G``. Its mean is ``tr(MC)`` and its variance
    ``2 tr((MC)^2)``: it is matched to ``s chi2(nu)`` (Satterthwaite), ``s = tr((MC)^2) /
    tr(MC)``, ``nu = tr(MC)^2 / tr((MC)^2)``. Independent points would give ``nu = k - p``.
    """
    k = t.size
    cols = np.flatnonzero(c_hat > 0)
    gg = g[:, cols]
    if cols.size and k > cols.size:
        proj = np.eye(k) - gg @ np.linalg.pinv(gg.T @ gg) @ gg.T
    else:
        proj = np.eye(k)
    mc = proj @ corr
    e1 = float(np.trace(mc))
    e2 = float(np.trace(mc @ mc))
    nan = float("nan")
    tmin, tmax = float(t[0]), float(t[-1])
    if not (e1 > 1e-9 and e2 > 0 and math.isfinite(d_min)):
        return GoodnessOfFit(float(d_min), 0.0, nan, nan, "ok", 1.0, tmin, tmax)
    s, nu = e2 / e1, e1 * e1 / e2
    p = float(chdtrc(nu, d_min / s))  # scipy.stats.chi2.sf(d_min / s, nu)
    ratio = float(d_min / e1)
    misfit = p < MISFIT_P
    return GoodnessOfFit(float(d_min), e1, ratio, p, "misfit" if misfit else "ok",
                         max(1.0, ratio) if misfit else 1.0, tmin, tmax)


def _finite(v: float) -> float | None:
    return float(v) if v is not None and math.isfinite(v) else None
