"""Synthetic IEEE Std 952 inertial-sensor noise, batch and streaming.

Every axis is the sum of independent terms whose Allan variance is known in closed form
(IEEE Std 952-1997 Annex C, IEEE Std 1293; NIST SP 1065 for the Allan variance itself)::

    AVAR(tau) = 3 Q^2 / tau^2 + N^2 / tau + (2 ln2 / pi) B^2 + K^2 tau / 3 + R^2 tau^2 / 2

Per-sample realisation at sample rate ``fs`` (``tau0 = 1/fs``), sample index ``k`` from 0:

* White rate noise ``N`` [rad/s/sqrt(Hz)] (angle random walk): independent Gaussian samples
  of standard deviation ``N sqrt(fs)`` (two-sided rate PSD ``N^2``); the integrated angle is a
  random walk with ``Var(angle(t)) = N^2 t``, so ``AVAR = N^2/tau``.
* Quantization ``Q`` [rad]: white *angle* noise ``q_k ~ N(0, Q^2)`` added to the integrated
  angle, realised in the rate as ``fs (q_k - q_{k-1})`` (with ``q_{-1}`` drawn at start, so the
  process is stationary). The second difference of the angle over ``m >= 1`` samples is then
  ``q_{j+2m} - 2 q_{j+m} + q_j`` with variance ``6 Q^2``, so ``AVAR = 6 Q^2 / (2 tau^2)
  = 3 Q^2/tau^2`` exactly for every ``m``. (Its rate PSD is IEEE 952's ``(4Q^2/tau0)
  sin^2(pi f tau0)``.) ``Q`` is the RMS angle error, e.g. ``step/sqrt(12)`` for a quantizer.
* Bias instability ``B`` [rad/s]: flicker (1/f) rate noise with one-sided PSD
  ``S(f) = B^2 / (pi f)`` (two-sided ``B^2/(2 pi f)``, IEEE 952), whose Allan variance is
  ``4 * B^2/(2 pi) * integral(sin^4 u / u^3 du) = (2 ln2/pi) B^2``. It is realised as a sum of
  first-order Gauss-Markov (AR(1)) processes with correlation times ``T_i`` log-spaced with
  ratio ``r`` (``PER_DECADE`` per decade) and *equal* variances

      sigma_i^2 = B^2 ln(r) / pi.

  Derivation (analytic, not fitted): a GM process of variance ``s^2`` and correlation time
  ``T`` has one-sided PSD ``4 s^2 T / (1 + (2 pi f T)^2)``. Replacing the sum over ``T_i`` by
  an integral over ``ln T`` with density ``1/ln r`` gives
  ``(4 s^2/ln r) * integral_0^inf dT / (1 + (2 pi f T)^2) = s^2 / (f ln r)``; equating this to
  ``B^2/(pi f)`` gives the weights above. With 1.5 components per decade (``r = 10^(2/3)``)
  the log-periodic ripple of the Allan floor is about 0.1 % (the PSD ripple scales as
  ``exp(-pi^2 / ln r)``). A finite band of ``T_i``
  makes the floor fall off near its ends: with ``T_min = tau_lo / 50`` and
  ``T_max = 15 tau_hi`` the Allan variance of the sum (closed form, ``gauss_markov_avar``)
  equals the floor within 1.5 % for ``tau_lo <= tau <= tau_hi``. ``bias_band = (tau_lo, tau_hi)``
  is that flat band in seconds; the default is ``(5/fs, 1e4 s)`` (about 2.8 h), independent of
  the record length so that batch and streaming generation agree. Each sample of a component is
  the exact *average over its sample interval* ``h = 1/fs`` of a continuous Ornstein-Uhlenbeck
  process (what an integrating sensor delivers), so the Allan variance at every ``tau = m h``
  equals the continuous-time formula, also for ``T_i < h``. Those averages form an ARMA(1,1)
  sequence, ``y_k = phi y_{k-1} + e_k + theta e_{k-1}``, ``phi = exp(-u)``, ``u = h/T_i``,
  with autocovariance ``g0 = 2 s^2 (u - 1 + e^-u)/u^2``, ``g_k = s^2 (1 - e^-u)^2 e^-(k-1)u/u^2``;
  ``theta`` and ``Var(e)`` follow from the MA(1) factorisation of ``y_k - phi y_{k-1}``. The
  recursion runs in ``scipy.signal.lfilter`` with its state carried between blocks and started
  from the stationary distribution.
* Rate random walk ``K`` [rad/s^2/sqrt(Hz)]: the rate integrates white increments of standard
  deviation ``K / sqrt(fs)`` (starting at 0): ``AVAR = K^2 tau / 3`` (plus ``O(tau0/tau)``).
* Rate ramp ``R`` [rad/s^2]: ``R t`` with ``t = k / fs``: ``AVAR = R^2 tau^2 / 2``.
* Constant ``bias`` [rad/s] and a temperature term ``temp_coeff * temperature_delta_k``.

For an accelerometer read m/s for rad everywhere (N in m/s^2/sqrt(Hz), B in m/s^2, ...).

Random numbers: one ``numpy.random.Generator`` per generator; every block draws one
``(n, streams)`` standard-normal array (C order), so the sequence of draws does not depend on
how the record is cut into blocks: ``generate(spec, fs, n, seed=s)`` equals the concatenation
of ``NoiseGenerator(spec, fs, seed=s).next(n1)``, ``.next(n2)``, ... with ``n1 + n2 + ... = n``.

Example
-------
>>> from allan_ros.model.synth import NoiseSpec, generate
>>> spec = NoiseSpec(white=1e-3, bias_instability=2e-5, random_walk=1e-6)
>>> x = generate(spec, fs=100.0, n=1000, axes=3, seed=1)
>>> x.shape
(1000, 3)
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np
from scipy.signal import lfilter

from allan_ros.base.validate import check_fs as _check_fs
from allan_ros.model.ieee952 import gauss_markov_avar, term_avar

__all__ = [
    "PER_DECADE",
    "NoiseSpec",
    "NoiseGenerator",
    "generate",
    "default_bias_band",
    "flicker_components",
    "gauss_markov_avar",
    "spec_avar",
]

#: Gauss-Markov components per decade of correlation time for the flicker term.
PER_DECADE = 1.5
#: Flat-band edge factors: T_min = tau_lo / _LO_FACTOR, T_max = tau_hi * _HI_FACTOR.
_LO_FACTOR = 50.0
_HI_FACTOR = 15.0


@dataclass(frozen=True)
class NoiseSpec:
    """IEEE 952 noise coefficients of one axis, SI units (gyro shown; accel: m/s for rad).

    Attributes
    ----------
    white : float
        N, white rate noise density [rad/s/sqrt(Hz)] (angle random walk).
    bias_instability : float
        B [rad/s]; flicker floor of the Allan variance ``(2 ln2/pi) B^2``.
    random_walk : float
        K, rate random walk [rad/s^2/sqrt(Hz)].
    rate_ramp : float
        R [rad/s^2]; the rate contains ``R t`` (may be negative).
    quantization : float
        Q [rad]; RMS white angle noise, ``AVAR = 3 Q^2/tau^2``.
    bias : float
        Constant bias [rad/s] (any sign).
    temp_coeff : float
        Bias change per kelvin of temperature change [rad/s/K] (any sign).
    """

    white: float = 0.0
    bias_instability: float = 0.0
    random_walk: float = 0.0
    rate_ramp: float = 0.0
    quantization: float = 0.0
    bias: float = 0.0
    temp_coeff: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            try:
                fv = float(v)
            except (TypeError, ValueError):
                raise ValueError(f"NoiseSpec.{f.name} must be a real number, got {v!r}") from None
            if not np.isfinite(fv):
                raise ValueError(f"NoiseSpec.{f.name} must be finite, got {v!r}")
            if f.name in ("white", "bias_instability", "random_walk", "quantization") and fv < 0:
                raise ValueError(f"NoiseSpec.{f.name} must be >= 0, got {v!r}")



def default_bias_band(fs: float) -> tuple[float, float]:
    """Default flat band ``(tau_lo, tau_hi)`` of the flicker floor in seconds.

    ``(5/fs, max(1e4, 50/fs))``: from five samples to about 2.8 hours (the shortest
    correlation time is then a tenth of a sample interval, see the module docstring).
    """
    fsf = _check_fs(fs)
    return (5.0 / fsf, max(1.0e4, 50.0 / fsf))


def _check_band(band: tuple[float, float] | None, fs: float) -> tuple[float, float]:
    if band is None:
        return default_bias_band(fs)
    try:
        lo, hi = (float(band[0]), float(band[1]))
    except (TypeError, ValueError, IndexError):
        raise ValueError(
            f"bias_band must be a (tau_lo, tau_hi) pair of seconds, got {band!r}"
        ) from None
    if not (np.isfinite(lo) and np.isfinite(hi)) or lo <= 0 or hi <= lo:
        raise ValueError(f"bias_band must satisfy 0 < tau_lo < tau_hi < inf, got {band!r}")
    return lo, hi


def flicker_components(
    bias_instability: float, fs: float, bias_band: tuple[float, float] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Markov components realising flicker rate noise of bias instability ``B``.

    Parameters
    ----------
    bias_instability : float
        B [rad/s] (or m/s^2).
    fs : float
        Sample rate [Hz] (only used for the default band).
    bias_band : (float, float) or None
        Flat band ``(tau_lo, tau_hi)`` of the Allan floor [s]; None: ``default_bias_band(fs)``.

    Returns
    -------
    T : ndarray
        Correlation times [s], log-spaced from ``tau_lo/50`` to ``15 tau_hi``,
        ``PER_DECADE`` per decade.
    sigma : ndarray
        Standard deviation of each component, ``B sqrt(ln(r)/pi)`` (same units as B).
    """
    lo, hi = _check_band(bias_band, fs)
    t_min, t_max = lo / _LO_FACTOR, hi * _HI_FACTOR
    ncomp = int(np.ceil(np.log10(t_max / t_min) * PER_DECADE)) + 1
    T = np.geomspace(t_min, t_max, ncomp)
    ratio = T[1] / T[0]
    sigma = np.full(ncomp, float(bias_instability) * np.sqrt(np.log(ratio) / np.pi))
    return T, sigma


def _averaged_ou_arma(
    T: np.ndarray, h: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """ARMA(1,1) of interval averages of a unit-variance OU process (see module docstring).

    Returns ``phi, theta, e_sd, z_sd``: AR and MA coefficients, innovation standard deviation
    and the stationary standard deviation of the ``lfilter`` state ``z = phi y + theta e``.
    """
    u = h / np.asarray(T, dtype=np.float64)
    phi = np.exp(-u)
    # u - 1 + e^-u without cancellation
    small = u < 1e-3
    a = np.where(small, u**2 / 2 - u**3 / 6 + u**4 / 24, u + np.expm1(-u))
    g0 = 2.0 * a / u**2
    g1 = np.expm1(-u) ** 2 / u**2
    c0 = g0 * (1.0 + phi**2) - 2.0 * phi * g1
    c1 = g1 - phi * g0
    rho = np.where(c0 > 0, c1 / c0, 0.0)
    rho = np.clip(rho, -0.5 + 1e-15, 0.5 - 1e-15)
    with np.errstate(divide="ignore", invalid="ignore"):
        theta = np.where(np.abs(rho) > 1e-12,
                         (1.0 - np.sqrt(1.0 - 4.0 * rho**2)) / (2.0 * rho), rho)
    e_var = c0 / (1.0 + theta**2)
    z_var = phi**2 * g0 + theta**2 * e_var + 2.0 * phi * theta * e_var
    return phi, theta, np.sqrt(e_var), np.sqrt(np.maximum(z_var, 0.0))


def spec_avar(
    tau: np.ndarray,
    spec: NoiseSpec,
    fs: float | None = None,
    bias_band: tuple[float, float] | None = None,
) -> np.ndarray:
    """Allan variance of a ``NoiseSpec`` [(rad/s)^2].

    With ``fs`` None the ideal IEEE 952 formula is used (flicker floor ``(2 ln2/pi) B^2`` at
    every tau); with ``fs`` given the flicker term is the exact sum of the Gauss-Markov
    components that ``generate`` uses (continuous-time formula).
    """
    tau = np.asarray(tau, dtype=np.float64)
    out = (term_avar("quantization", spec.quantization, tau)
           + term_avar("white_noise", spec.white, tau)
           + term_avar("random_walk", spec.random_walk, tau)
           + term_avar("rate_ramp", spec.rate_ramp, tau))
    if fs is None:
        return out + term_avar("bias_instability", spec.bias_instability, tau)
    T, sig = flicker_components(spec.bias_instability, fs, bias_band)
    for t_i, s_i in zip(T, sig):
        out = out + gauss_markov_avar(tau, s_i, t_i)
    return out


def _spec_arrays(spec: NoiseSpec | Sequence[NoiseSpec], axes: int) -> dict[str, np.ndarray]:
    if isinstance(spec, NoiseSpec):
        specs = [spec] * axes
    else:
        specs = list(spec)
        if len(specs) != axes or not all(isinstance(s, NoiseSpec) for s in specs):
            raise ValueError(f"spec must be a NoiseSpec or a sequence of {axes} NoiseSpec")
    return {
        f.name: np.array([float(getattr(s, f.name)) for s in specs]) for f in fields(NoiseSpec)
    }


class NoiseGenerator:
    """Streaming IEEE 952 noise: successive ``next(n)`` calls continue one record exactly.

    Parameters
    ----------
    spec : NoiseSpec or sequence of NoiseSpec
        Noise coefficients (one for all axes, or one per axis), SI units.
    fs : float
        Sample rate [Hz].
    axes : int
        Number of columns (independent axes).
    seed : int, numpy Generator, SeedSequence or None
        Seed of ``numpy.random.default_rng``.
    bias_band : (float, float) or None
        Flat band of the flicker floor [s], see the module docstring (extension of the API).
    """

    def __init__(
        self,
        spec: NoiseSpec | Sequence[NoiseSpec],
        fs: float,
        *,
        axes: int = 3,
        seed: int | np.random.Generator | np.random.SeedSequence | None = None,
        bias_band: tuple[float, float] | None = None,
    ) -> None:
        self.fs = _check_fs(fs)
        if isinstance(axes, bool) or not isinstance(axes, (int, np.integer)) or axes < 1:
            raise ValueError(f"axes must be a positive int, got {axes!r}")
        self.axes = int(axes)
        self._p = _spec_arrays(spec, self.axes)
        self.bias_band = _check_band(bias_band, self.fs)
        self._rng = np.random.default_rng(seed)
        self._k = 0  # global index of the next sample
        p = self._p
        self._use_white = bool(np.any(p["white"] > 0))
        self._use_quant = bool(np.any(p["quantization"] > 0))
        self._use_rrw = bool(np.any(p["random_walk"] > 0))
        self._use_flicker = bool(np.any(p["bias_instability"] > 0))
        if self._use_flicker:
            T, sig1 = flicker_components(1.0, self.fs, self.bias_band)
            phi, theta, e_sd, z_sd = _averaged_ou_arma(T, 1.0 / self.fs)
            self._gm_phi, self._gm_theta = phi, theta
            b_ax = p["bias_instability"][None, :]
            # per component, per axis: innovation sd and stationary sd of the filter state
            self._gm_innov = (sig1 * e_sd)[:, None] * b_ax
            self._gm_sigma = (sig1 * z_sd)[:, None] * b_ax
        else:
            self._gm_phi = np.zeros(0)
            self._gm_theta = np.zeros(0)
            self._gm_sigma = np.zeros((0, self.axes))
            self._gm_innov = np.zeros((0, self.axes))
        ncomp = self._gm_phi.size
        self._streams = self.axes * (
            int(self._use_white) + int(self._use_quant) + int(self._use_rrw) + ncomp
        )
        # initial states, drawn once (so that they do not depend on the block sizes)
        init = self._rng.standard_normal((ncomp + 1) * self.axes).reshape(ncomp + 1, self.axes)
        self._q_prev = init[0] * p["quantization"]  # angle quantization noise q_{-1} [rad]
        self._gm_state = init[1:] * self._gm_sigma  # lfilter state z_{-1} of each component
        self._rrw_state = np.zeros(self.axes)  # rate random walk value before sample 0

    @property
    def samples_generated(self) -> int:
        """Number of samples produced so far."""
        return self._k

    def temperature_term(self, temperature_delta_k: float | np.ndarray) -> np.ndarray:
        """``temp_coeff * temperature_delta_k`` per axis (the term :meth:`next` adds), shape
        (n, axes) for an (n,) or (n, axes) input."""
        dt = np.asarray(temperature_delta_k, dtype=np.float64)
        if dt.ndim == 1:
            dt = dt[:, None]
        return self._p["temp_coeff"][None, :] * dt

    def next(self, n: int, temperature_delta_k: float | np.ndarray = 0.0) -> np.ndarray:
        """Produce the next ``n`` samples.

        Parameters
        ----------
        n : int
            Number of samples (>= 0).
        temperature_delta_k : float or array_like, shape (n,) or (n, axes)
            Temperature minus the reference temperature [K]; adds
            ``temp_coeff * temperature_delta_k``.

        Returns
        -------
        ndarray, shape (n, axes)
            Rate samples [rad/s] (or m/s^2).
        """
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise ValueError(f"n must be a non-negative int, got {n!r}")
        n = int(n)
        ax = self.axes
        p = self._p
        dt = np.asarray(temperature_delta_k, dtype=np.float64)
        if dt.ndim == 1:
            if dt.shape[0] != n:
                raise ValueError(f"temperature_delta_k has {dt.shape[0]} values, expected {n}")
            dt = dt[:, None]
        elif dt.ndim == 2 and dt.shape not in ((n, ax), (n, 1)):
            raise ValueError(f"temperature_delta_k shape {dt.shape} is not ({n}, {ax})")
        elif dt.ndim > 2:
            raise ValueError("temperature_delta_k must be a scalar, (n,) or (n, axes)")
        if not np.all(np.isfinite(dt)):
            raise ValueError("temperature_delta_k must be finite")
        k = np.arange(self._k, self._k + n, dtype=np.float64)
        out = np.empty((n, ax))
        out[:] = p["bias"][None, :] + p["rate_ramp"][None, :] * (k / self.fs)[:, None]
        out += p["temp_coeff"][None, :] * dt
        if n == 0:
            return out
        z = self._rng.standard_normal((n, self._streams))
        c = 0
        if self._use_white:
            out += z[:, c : c + ax] * (p["white"] * np.sqrt(self.fs))[None, :]
            c += ax
        if self._use_quant:
            q = z[:, c : c + ax] * p["quantization"][None, :]
            c += ax
            dq = np.empty_like(q)
            dq[0] = q[0] - self._q_prev
            dq[1:] = q[1:] - q[:-1]
            self._q_prev = q[-1].copy()
            out += self.fs * dq
        if self._use_rrw:
            w = z[:, c : c + ax] * (p["random_walk"] / np.sqrt(self.fs))[None, :]
            c += ax
            # cumsum with the carried state as first element: bit-identical across blocks
            rw = np.cumsum(np.vstack([self._rrw_state[None, :], w]), axis=0)
            self._rrw_state = rw[-1].copy()
            out += rw[1:]
        for i, phi in enumerate(self._gm_phi):
            w = z[:, c : c + ax] * self._gm_innov[i][None, :]
            c += ax
            y, zf = lfilter([1.0, self._gm_theta[i]], [1.0, -phi], w, axis=0,
                            zi=self._gm_state[i][None, :])
            self._gm_state[i] = zf[0]
            out += y
        self._k += n
        return out


def generate(
    spec: NoiseSpec | Sequence[NoiseSpec],
    fs: float,
    n: int,
    *,
    axes: int = 3,
    seed: int | np.random.Generator | np.random.SeedSequence | None = None,
    bias_band: tuple[float, float] | None = None,
) -> np.ndarray:
    """Generate ``n`` samples of IEEE 952 noise, shape ``(n, axes)`` [rad/s or m/s^2].

    Identical to ``NoiseGenerator(spec, fs, axes=axes, seed=seed, bias_band=bias_band).next(n)``
    (see the module docstring for the per-sample model of every term).
    """
    return NoiseGenerator(spec, fs, axes=axes, seed=seed, bias_band=bias_band).next(n)
