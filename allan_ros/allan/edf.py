"""Equivalent degrees of freedom of the Allan family: Greenhall's algorithm, one estimate.

C. A. Greenhall and W. J. Riley, "Uncertainty of stability variances based on finite
differences", Proc. 35th PTTI, 2003 (NIST SP 1065 sec. 5.3.3): :func:`greenhall_edf` is the
scalar algorithm (the readable reference, pinned to allantools and Stable32 by the tests),
with its tables and the generalised autocovariances it sums (:func:`sw`, :func:`sz`).  The
array twin for many averaging factors is :mod:`allan.edf_array`, the chi-square interval of
SP 1065 eq. 45 :mod:`allan.confidence`.  The noise type each EDF needs comes from the caller or
from :mod:`allan_ros.allan.noise_ident`.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["KIND_INFO", "edf_for", "greenhall_edf"]

#: difference order d, overlapping (estimator stride 1), modified (F = 1)
KIND_INFO: dict[str, tuple[int, bool, bool]] = {
    "adev": (2, False, False),
    "oadev": (2, True, False),
    "mdev": (2, True, True),
    "tdev": (2, True, True),
    "hdev": (3, False, False),
    "ohdev": (3, True, False),
}


# --------------------------------------------------------------------------------------------
# equivalent degrees of freedom (Greenhall & Riley 2003)
# --------------------------------------------------------------------------------------------
# Table 1 (modified variances, F = 1): (a0, a1) for alpha = 2, 1, ..., -4 and d = 1, 2, 3
GR_TABLE1 = {
    2: ((2 / 3, 1 / 3), (7 / 9, 1 / 2), (22 / 25, 2 / 3)),
    1: ((0.840, 0.345), (0.997, 0.616), (1.141, 0.843)),
    0: ((1.079, 0.368), (1.033, 0.607), (1.184, 0.848)),
    -1: (None, (1.048, 0.534), (1.180, 0.816)),
    -2: (None, (1.302, 0.535), (1.175, 0.777)),
    -3: (None, None, (1.194, 0.703)),
    -4: (None, None, (1.489, 0.702)),
}
# Table 2 (unmodified variances, F = m, alpha <= 1)
GR_TABLE2 = {
    1: ((78.6, 25.2), (790.0, 410.0), (9950.0, 6520.0)),
    0: ((2 / 3, 1 / 6), (2 / 3, 1 / 3), (7 / 9, 1 / 2)),
    -1: (None, (0.852, 0.375), (0.997, 0.617)),
    -2: (None, (1.079, 0.368), (1.033, 0.607)),
    -3: (None, None, (1.053, 0.553)),
    -4: (None, None, (1.302, 0.535)),
}
# Table 3 (unmodified, alpha = 1): (b0, b1) for d = 1, 2, 3
GR_TABLE3 = ((6.0, 4.0), (15.23, 12.0), (47.8, 40.0))
J_MAX = 100


def table_row(table: dict, alpha: int, d: int) -> tuple[float, float]:
    row = table.get(alpha, (None, None, None))[d - 1]
    if row is None:
        raise ValueError(f"no Greenhall table entry for alpha={alpha}, d={d}")
    return row


def sw(t: np.ndarray, alpha: int) -> np.ndarray:
    """Greenhall's generalised autocovariance sw(t) of the power-law phase (his eq. 7)."""
    at = np.abs(t)
    if alpha in (1, -1, -3):
        lg = np.zeros_like(at)
        np.log(at, out=lg, where=at > 0)     # t^k ln|t| -> 0 at t = 0
        if alpha == 1:
            return at**2 * lg
        if alpha == -1:
            return -(at**4) * lg
        return at**6 * lg
    if alpha == 2:
        return -at
    if alpha == 0:
        return at**3
    if alpha == -2:
        return -(at**5)
    if alpha == -4:
        return at**7
    raise ValueError(f"alpha must be an integer in -4..2, got {alpha}")


def _sx(t: np.ndarray, f: float, alpha: int) -> np.ndarray:
    """Greenhall eq. 8: F^2 [2 sw(t) - sw(t - 1/F) - sw(t + 1/F)]; sw(t, alpha+2) for F = inf."""
    if math.isinf(f):
        return sw(t, alpha + 2)
    h = 1.0 / f
    val = f * f * (2.0 * sw(t, alpha) - sw(t - h, alpha) - sw(t + h, alpha))
    if alpha == 1 and f > 1e3:
        # the second difference above loses ~log10(F^2) digits; for |t| >> h use its Taylor
        # series -sw''(t) - h^2 sw''''(t)/12 with sw = t^2 ln|t|: sw'' = 2 ln|t| + 3,
        # sw'''' = -2 / t^2 (remainder O(h^4 / t^4))
        at = np.abs(t)
        big = at >= 0.5
        if np.any(big):
            tb = at[big]
            val = np.array(val, dtype=np.float64, copy=True)
            val[big] = -(2.0 * np.log(tb) + 3.0) + h * h / (6.0 * tb * tb)
    return val


def sz(t: np.ndarray, f: float, alpha: int, d: int) -> np.ndarray:
    """Greenhall eq. 9: the d-th central difference (binomial weights) of sx at unit lag."""
    total = np.zeros_like(t, dtype=np.float64)
    for k in range(-d, d + 1):
        total = total + ((-1) ** k) * math.comb(2 * d, d + k) * _sx(t + k, f, alpha)
    return total


def _basic_sum(j: int, mm: float, s: float, f: float, alpha: int, d: int) -> float:
    """Greenhall eq. 10: BasicSum(J, M, S, F, alpha, d), all sz evaluated in one call."""
    jj = np.arange(j + 1, dtype=np.float64)
    z = sz(jj / s, f, alpha, d)
    z2 = z * z
    w = 2.0 * (1.0 - jj / mm)
    w[0] = 1.0
    w[j] = 1.0 - j / mm
    return float(np.dot(w, z2))


def sz0_sq(f: float, alpha: int, d: int) -> float:
    return float(sz(np.zeros(1), f, alpha, d)[0]) ** 2


def greenhall_edf(alpha: int, d: int, m: int, F: float, S: float, N: int, *,
                  sampled: bool = False) -> float:
    """Equivalent degrees of freedom of a finite-difference stability variance.

    C. A. Greenhall and W. J. Riley, "Uncertainty of stability variances based on finite
    differences", Proc. 35th PTTI, 2003 (the algorithm of its sec. 5, cases 1-4, Tables 1-3;
    NIST SP 1065 sec. 5.3.3).

    Parameters
    ----------
    alpha : int
        Power-law noise exponent of the fractional frequency / rate, -4..2, with alpha + 2d > 1.
    d : int
        Difference order: 1 (first difference), 2 (Allan), 3 (Hadamard).
    m : int
        Averaging factor (tau = m tau0).
    F : float
        Filter factor: ``F = m`` for the unmodified variances, ``F = 1`` for the modified
        variance (MVAR, TVAR); ``math.inf`` is accepted.
    S : float
        Stride factor, estimator stride = tau / S: ``S = m`` for the fully overlapping
        estimators (oadev, mdev, tdev, ohdev), ``S = 1`` for the non-overlapping ones (adev,
        hdev, whose stride is m).  Note that docs/API.md labels the overlapping cases "S=1";
        Greenhall's definition (used here) is stride = tau / S.
    N : int
        Number of phase points.
    sampled : bool
        The phase points are exact samples of the integrated rate (rate data: an IMU's
        angle, the phase of frequency counts).  For frequency noise (alpha <= 0) the
        point-sampled model (Greenhall's F' = infinity) is then used at every m.  Greenhall's
        algorithm, as Stable32 and allantools run it, models the unmodified variances' phase
        as averaged over tau0 (F' = F = m) wherever m (d + 1) <= 100: on white-rate samples
        that gives 3205 instead of the exact 2730 degrees of freedom at m = 1 of 4096
        samples (-8 % on the band's width); the two agree within 1 % from m = 8.

    Returns
    -------
    float
        The EDF.

    Examples
    --------
    oadev: ``greenhall_edf(a, 2, m, m, m, N)``; adev: ``greenhall_edf(a, 2, m, m, 1, N)``;
    mdev/tdev: ``greenhall_edf(a, 2, m, 1, m, N)``; ohdev: ``greenhall_edf(a, 3, m, m, m, N)``;
    hdev: ``greenhall_edf(a, 3, m, m, 1, N)``.
    """
    alpha = int(alpha)
    d = int(d)
    if d not in (1, 2, 3):
        raise ValueError(f"difference order d must be 1, 2 or 3, got {d}")
    if not -4 <= alpha <= 2 or alpha + 2 * d <= 1:
        raise ValueError(f"alpha must be in -4..2 with alpha + 2d > 1, got alpha={alpha}, d={d}")
    if m < 1 or S <= 0 or F <= 0:
        raise ValueError(f"m, F and S must be positive, got m={m}, F={F}, S={S}")
    # F = 1 with m = 1 is both the modified and the unmodified variance; Greenhall's cases give
    # the same answer for it, the unmodified branch is used
    modified = (not math.isinf(F)) and F == 1 and m > 1
    el = m / F + m * d
    if N < el:
        raise ValueError(f"N = {N} phase points is shorter than the filter length {el}")
    big_m = 1 + math.floor(S * (N - el) / m)
    j = min(big_m, (d + 1) * S)
    j = int(math.floor(j)) if not float(j).is_integer() else int(j)
    r = big_m / S
    if modified:
        if j <= J_MAX:
            inv = _basic_sum(j, big_m, S, 1.0, alpha, d) / (
                sz0_sq(1.0, alpha, d) * big_m)
        elif r > d + 1:
            a0, a1 = table_row(GR_TABLE1, alpha, d)
            inv = (a0 - a1 / r) / r
        else:
            mp = J_MAX / r
            inv = _basic_sum(J_MAX, J_MAX, mp, 1.0, alpha, d) / (
                sz0_sq(1.0, alpha, d) * J_MAX)
        return 1.0 / inv
    if alpha <= 0:
        if j <= J_MAX:
            fp = float(m) if m * (d + 1) <= J_MAX and not sampled else math.inf
            inv = _basic_sum(j, big_m, S, fp, alpha, d) / (
                sz0_sq(fp, alpha, d) * big_m)
        elif r > d + 1:
            a0, a1 = table_row(GR_TABLE2, alpha, d)
            inv = (a0 - a1 / r) / r
        else:
            mp = J_MAX / r
            inv = _basic_sum(J_MAX, J_MAX, mp, math.inf, alpha, d) / (
                sz0_sq(math.inf, alpha, d) * J_MAX)
        return 1.0 / inv
    if alpha == 1:
        if j <= J_MAX:
            inv = _basic_sum(j, big_m, S, float(m), 1, d) / (
                sz0_sq(float(m), 1, d) * big_m)
        elif r > d + 1:
            a0, a1 = table_row(GR_TABLE2, 1, d)
            b0, b1 = GR_TABLE3[d - 1]
            inv = (a0 - a1 / r) / ((b0 + b1 * math.log(m)) ** 2 * r)
        else:
            mp = J_MAX / r
            b0, b1 = GR_TABLE3[d - 1]
            inv = _basic_sum(J_MAX, J_MAX, mp, mp, 1, d) / (
                (b0 + b1 * math.log(m)) ** 2 * J_MAX)
        return 1.0 / inv
    # alpha == 2, unmodified: 1/edf = (1/M) sum_{|k| < K} (1 - |k|/r) (C(2d, d-k)/C(2d, d))^2,
    # K = ceil(r); for K > d this is (a0 - a1/r)/M, a0 = C(4d, 2d)/C(2d, d)^2, a1 = d/2
    kk = math.ceil(r)
    c0 = math.comb(2 * d, d)
    acc = 1.0
    for k in range(1, min(kk - 1, d) + 1):
        acc += 2.0 * (1.0 - k / r) * (math.comb(2 * d, d - k) / c0) ** 2
    return big_m / acc


def edf_for(kind: str, alpha: int, m: int, n_phase: int, sampled: bool = False) -> float:
    d, overlapping, modified = KIND_INFO[kind]
    f = 1 if modified else m
    s = m if overlapping else 1
    return greenhall_edf(alpha, d, m, f, s, n_phase, sampled=sampled)
