"""The noise-model fit in the forms its users read: Kalibr, a Kalman filter, datasheets, JSON.

:func:`kalibr_block` (``imu.yaml`` values), :func:`discrete_time` (per-sample and per-step
variances for a filter at the sensor rate, and a Gauss-Markov bias where the data determine
it), :func:`datasheet_units`, :func:`advice_text` and :func:`axis_fit_to_dict` (the report's
per-axis block) turn an :class:`allan_ros.model.noise_model.AxisFit` into what a user reads; the
fit itself is :mod:`allan_ros.model.noise_model`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from allan_ros.base.units import STANDARD_GRAVITY
from allan_ros.model.fit import _FLOOR, TERMS, _finite
from allan_ros.model.ieee952 import GM_PEAK_ADEV, GM_PEAK_TAU
from allan_ros.model.noise_model import (
    _SYMBOL,
    UNITS,
    AxisFit,
    Term,
    _check_sensor,
)
from allan_ros.model.optional_terms import GaussMarkovTerm, SinusoidTerm

__all__ = ["KALIBR_MODE_RULES", "advice_text", "axis_fit_to_dict", "datasheet_units",
           "discrete_time", "gauss_markov_to_dict", "kalibr_block", "sinusoid_to_dict",
           "term_status"]

_DEG = 180.0 / math.pi


def _floor_for(term: Term, floor: float | None) -> float | None:
    """The PSD floor where it stands in for an N the Allan fit only bounds (finite, > 0, not
    above the bound), else None."""
    if term.identifiable or floor is None or not (math.isfinite(floor) and floor > 0):
        return None
    return floor if floor <= term.hi95 else None


def _kalibr_value(fits: Sequence[AxisFit], name: str, mode: str,
                  exclude: Sequence[int] = (), floors: Sequence[float | None] = ()
                  ) -> tuple[float, list[int], int | None]:
    """The value of one Kalibr key over the axes, the axes that only bound it and, in max
    mode, the axis whose value it is (None in mean mode); ``floors``: per axis the PSD
    floor's N that replaces an N the fit only bounds (:func:`_floor_for`)."""
    vals, flagged, index = [], [], []
    for i, f in enumerate(fits):
        if i in exclude:
            continue
        term = f.terms[name]
        v = term.value if term.identifiable else term.hi95
        floor = _floor_for(term, floors[i] if i < len(floors) else None)
        if floor is not None:
            v = floor
        elif not term.identifiable:
            flagged.append(i)
        vals.append(v)
        index.append(i)
    arr = np.asarray(vals, dtype=np.float64)
    good = np.isfinite(arr) & (arr > 0)
    if not good.any():
        raise ValueError(f"no axis gives a finite, positive {name}: cannot write a Kalibr block")
    if mode == "max":
        k = int(np.argmax(np.where(good, arr, -np.inf)))
        return float(arr[k]), flagged, index[k]
    return float(np.mean(arr[good])), flagged, None


#: How ``imu.yaml`` combines the axes, stated in the file.
KALIBR_MODE_RULES = {
    "max": ("max mode: each value is the largest over its sensor's axes of the identified value "
            "or, where the record only bounds the term, its 95 % upper bound; no value exceeds "
            "what that axis's curve allows (its 95 % upper band at every fitted tau); an axis "
            "whose noise model misfits (chi2 p < 0.01) takes part with those capped values and is "
            "named where it sets a value"),
    "mean": ("mean mode: each value is the mean over its sensor's axes of the identified value "
             "or the 95 % upper bound, each capped by its axis's curve"),
}


def _status(fits: Sequence[AxisFit], name: str, axis: int | None,
            flagged: Sequence[int], floors: Sequence[float | None] = ()) -> dict[str, Any]:
    """What one Kalibr value is: identified / PSD floor / 95 % bound, from which axis, of
    which fit."""
    axes = "xyz"
    if axis is None:      # mean mode
        status = "identified" if not flagged else "mean with 95 % bounds"
        return {"status": status, "axis": None, "fit": None, "capped": False,
                "text": f"{status} (mean over the axes)"}
    f = fits[axis]
    term = f.terms[name]
    ax = axes[axis] if axis < 3 else f"c{axis}"
    floor = _floor_for(term, floors[axis] if axis < len(floors) else None)
    status = ("identified" if term.identifiable else
              "PSD floor" if floor is not None else "95 % bound")
    fit = f.gof.status if f.gof is not None else "no fit"
    model = "N, B, K" + "".join(f", {s}" for j, s in ((0, "Q"), (4, "R"))
                                  if f.terms[TERMS[j]].identifiable)
    if f.gauss_markov is not None and f.gauss_markov.identifiable:
        model += ", Gauss-Markov"
    if f.sinusoid is not None and f.sinusoid.identifiable:
        model += ", sinusoid"
    text = f"{status}, axis {ax}"
    if floor is not None:
        text += (f" (the Allan fit only bounds N, at {term.hi95:.3g}; the Welch PSD's white "
                 "floor is measured)")
    elif term.capped:
        text += f", capped by the curve at tau {term.ceiling_tau_s:.3g} s"
    if fit == "misfit":
        text += f", from a misfit axis (model {model}; see report.json)"
    return {"status": status, "axis": ax, "fit": fit, "capped": bool(term.capped),
            "model": model, "text": text}


def kalibr_block(gyro_fits: Sequence[AxisFit], accel_fits: Sequence[AxisFit], fs: float, *,
                 rostopic: str = "/imu/data_raw", mode: str = "max",
                 exclude: Mapping[str, Sequence[int]] | None = None,
                 psd_floors: Mapping[str, Sequence[float | None]] | None = None
                 ) -> dict[str, Any]:
    """Kalibr ``imu.yaml`` values (continuous-time densities, SI).

    Parameters
    ----------
    gyro_fits, accel_fits : sequence of AxisFit
        One per axis.
    fs : float
        IMU rate [Hz] (``update_rate``).
    rostopic : str
    mode : {'max', 'mean'}
        Worst axis (default) or mean over axes.
    exclude : mapping, optional
        ``{'gyro': [2], 'accel': []}``: axis indices left out (dead axes,
        :func:`allan_ros.pipeline.checks.dead_axes`); a note names them.
    psd_floors : mapping, optional
        ``{'accel': [N_x, N_y, N_z]}``: the Welch PSD's white floor per axis
        (:mod:`allan_ros.model.psd_evidence`). Where the Allan fit only bounds N and the floor lies
        under that bound, the floor is the axis's value (status ``PSD floor``): a measured
        density instead of a bound that a hump pushed up.

    Returns
    -------
    dict
        ``accelerometer_noise_density`` [m/s^2/sqrt(Hz)], ``accelerometer_random_walk``
        [m/s^3/sqrt(Hz)], ``gyroscope_noise_density`` [rad/s/sqrt(Hz)],
        ``gyroscope_random_walk`` [rad/s^2/sqrt(Hz)], ``rostopic``, ``update_rate`` [Hz], and
        ``notes``: a list of strings for the writer's comments (the mode's rule first, e.g. a
        random walk that is only an upper bound), and ``status``: per noise key what its
        value is (``status`` 'identified' / '95 % bound', ``axis`` that sets it in max mode,
        ``fit`` 'ok' / 'misfit' of that axis, ``capped`` by the curve's ceiling,
        ``model``, ``text`` for the file's comment). Comment strings per key:
        ``report.kalibr.KALIBR_KEYS``. Values are always > 0 (a term that is not
        identifiable contributes its 95 % upper bound, capped by the curve's ceiling);
        ``ValueError`` when no axis gives a finite positive value.
    """
    if mode not in ("max", "mean"):
        raise ValueError(f"mode must be 'max' or 'mean', got {mode!r}")
    if not (math.isfinite(float(fs)) and float(fs) > 0):
        raise ValueError(f"fs must be a positive finite number of Hz, got {fs!r}")
    if not gyro_fits or not accel_fits:
        raise ValueError("kalibr_block needs at least one gyro and one accel AxisFit")
    out: dict[str, Any] = {}
    notes: list[str] = [KALIBR_MODE_RULES[mode]]
    status: dict[str, dict[str, Any]] = {}
    axes = "xyz"
    skip = {k: sorted({int(i) for i in v}) for k, v in (exclude or {}).items()}
    for sensor, left_out in skip.items():
        if left_out:
            ax = ", ".join(axes[i] if i < 3 else f"c{i}" for i in left_out)
            notes.append(f"{sensor} axis {ax} left out: constant in every static window "
                         "(a dead or stuck channel)")
    for key, fits, name, sensor in (
        ("accelerometer_noise_density", accel_fits, "white_noise", "accel"),
        ("accelerometer_random_walk", accel_fits, "random_walk", "accel"),
        ("gyroscope_noise_density", gyro_fits, "white_noise", "gyro"),
        ("gyroscope_random_walk", gyro_fits, "random_walk", "gyro"),
    ):
        fl = (psd_floors or {}).get(sensor, ()) if name == "white_noise" else ()
        v, flagged, axis = _kalibr_value(fits, name, mode, skip.get(sensor, ()), fl)
        out[key] = v
        status[key] = _status(fits, name, axis, flagged, fl)
        if flagged:
            ax = ", ".join(axes[i] if i < 3 else f"c{i}" for i in flagged)
            adv = [fits[i].record_advice.get(name) for i in flagged]
            more = [a for a in adv if a]
            tail = (f"; at least {_hours(max(more))} more record to measure it (if it is at "
                    "its bound)" if more else "")
            notes.append(f"{key} uses the 95 % upper bound on axis {ax}: the record does not "
                         f"identify the {name.replace('_', ' ')}{tail}")
    for sensor, fits in (("gyro", gyro_fits), ("accel", accel_fits)):
        for i, f in enumerate(fits):
            if i in skip.get(sensor, ()):
                continue
            ax = axes[i] if i < 3 else f"c{i}"
            gm = f.gauss_markov
            if gm is not None and gm.identifiable:
                notes.append(
                    f"{sensor} axis {ax} has a Gauss-Markov bias (sigma "
                    f"{gm.sigma.value:.3g} {gm.sigma.unit}, T {gm.corr_time.value:.3g} s; not "
                    "a Kalibr parameter: report.json terms.gauss_markov and discrete_time)")
            sine = f.sinusoid
            if sine is not None and sine.identifiable:
                notes.append(
                    f"{sensor} axis {ax} has a sinusoidal rate (amplitude "
                    f"{sine.amplitude.value:.3g} {sine.amplitude.unit} at "
                    f"{sine.frequency.value:.4g} Hz: a vibration or a periodic disturbance; "
                    "report.json terms.sinusoid)")
    out["rostopic"] = str(rostopic)
    # the rate to the ppm (6 significant digits) the stamps of a record determine, not the
    # float noise of a least-squares fit (10.000000000009095)
    out["update_rate"] = float(f"{float(fs):.6g}")
    out["notes"] = notes
    out["status"] = status
    return out


def _hours(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


def discrete_time(fit: AxisFit, fs: float) -> dict[str, Any]:
    """Discrete-time noise values for a filter running at the sensor rate ``fs`` [Hz].

    Returns a JSON-able dict: ``white_noise_variance_per_sample`` = N^2 fs [(rad/s)^2]
    (``sensor_msgs/Imu`` covariance diagonal), ``white_noise_sigma_per_sample`` = N sqrt(fs),
    ``bias_random_walk_variance_per_step`` = K^2/fs [(rad/s)^2], and a first-order
    Gauss-Markov bias (``gauss_markov_sigma`` [rad/s] and ``gauss_markov_tau_s`` T, each with
    95 % bounds ``*_lo95``/``*_hi95``, ``gauss_markov_phi`` = exp(-1/(fs T)),
    ``gauss_markov_variance_per_step`` = sigma^2 (1 - phi^2), ``gauss_markov_driving_density``
    = sigma sqrt(2/T)) only where the data determine it, ``gauss_markov_source`` saying from
    what:

    * ``'gauss_markov term'``: the fit's Gauss-Markov term is identified (its sigma and T with
      their profile bounds);
    * ``'B/K crossing'``: B and K are both identified, so the curve's minimum is the sensor's
      (not the record's end): the GM process whose peak ADEV ``0.6174 sigma`` at ``1.893 T``
      matches the flicker floor ``0.6643 B`` at the fitted minimum ``tau_b``: ``sigma = 1.0760
      B``, ``T = tau_b / 1.893``, ``tau_b``'s bounds from those of N and K (``tau_b = sqrt(3)
      N/K`` where they cross: conservative, the N-K correlation ignored);

    else every Gauss-Markov value is None, ``gauss_markov_source`` None and
    ``gauss_markov_note`` says why. Each value's ``*_identifiable`` flag tells whether it rests
    on an upper bound.
    """
    if not (math.isfinite(float(fs)) and float(fs) > 0):
        raise ValueError(f"fs must be a positive finite number of Hz, got {fs!r}")
    fs = float(fs)
    n = fit.terms["white_noise"]
    k = fit.terms["random_walk"]
    b = fit.terms["bias_instability"]
    out: dict[str, Any] = {"fs_hz": fs}
    out["white_noise_variance_per_sample"] = _finite(n.value**2 * fs)
    out["white_noise_sigma_per_sample"] = _finite(n.value * math.sqrt(fs))
    out["white_noise_identifiable"] = n.identifiable
    out["bias_random_walk_variance_per_step"] = _finite(k.value**2 / fs)
    out["bias_random_walk_identifiable"] = k.identifiable
    gm = fit.gauss_markov
    tau_b = fit.tau_b if fit.tau_b is not None else float("nan")
    source = None
    if gm is not None and gm.identifiable:
        source = "gauss_markov term"
        sig, t_gm = gm.sigma, gm.corr_time
        vals = (sig.value, sig.lo95, sig.hi95, t_gm.value, t_gm.lo95, t_gm.hi95)
        note = "sigma, T from the fitted Gauss-Markov term (profile-likelihood 95 % bounds)"
    elif b.identifiable and k.identifiable and math.isfinite(tau_b):
        # the Gauss-Markov equivalent rests on the curve's minimum: only where both the
        # flicker floor and the random walk that ends it are identified is that minimum a
        # property of the sensor; otherwise it is the end of the record, and T would only
        # measure the record length
        source = "B/K crossing"
        ratio = math.sqrt(_FLOOR) / GM_PEAK_ADEV
        t_hat = tau_b / GM_PEAK_TAU
        root3 = math.sqrt(3.0) / GM_PEAK_TAU
        t_lo = root3 * n.lo95 / k.hi95 if k.hi95 > 0 else float("nan")
        t_hi = root3 * n.hi95 / k.lo95 if k.lo95 > 0 else float("inf")
        vals = (b.value * ratio, b.lo95 * ratio, b.hi95 * ratio, t_hat, t_lo, t_hi)
        note = ("sigma, T equivalent to the flicker floor and the tau of the curve's minimum "
                "(T bounds from N and K's, conservative)")
    out["gauss_markov_source"] = source
    if source is not None:
        sigma, s_lo, s_hi, t_gm_v, t_lo, t_hi = vals
        out["gauss_markov_sigma"] = _finite(sigma)
        out["gauss_markov_sigma_lo95"] = _finite(s_lo)
        out["gauss_markov_sigma_hi95"] = _finite(s_hi)
        out["gauss_markov_tau_s"] = _finite(t_gm_v)
        out["gauss_markov_tau_s_lo95"] = _finite(t_lo)
        out["gauss_markov_tau_s_hi95"] = _finite(t_hi)
        phi = math.exp(-1.0 / (fs * t_gm_v))
        out["gauss_markov_phi"] = phi
        out["gauss_markov_variance_per_step"] = _finite(sigma**2 * (1.0 - phi**2))
        out["gauss_markov_driving_density"] = _finite(sigma * math.sqrt(2.0 / t_gm_v))
        out["gauss_markov_note"] = note
    else:
        for key in ("sigma", "sigma_lo95", "sigma_hi95", "tau_s", "tau_s_lo95", "tau_s_hi95",
                    "phi", "variance_per_step", "driving_density"):
            out["gauss_markov_" + key] = None
        missing = [x for x, t in (("bias instability", b), ("random walk", k))
                   if not t.identifiable]
        out["gauss_markov_note"] = (
            "not determined: no Gauss-Markov term is identified and the record does not "
            "identify the " + " and the ".join(missing) + ", so the curve's minimum (and T) "
            "would only reflect the record length; use the white and random-walk values, or "
            "record longer")
    out["gauss_markov_identifiable"] = source is not None
    out["formulas"] = ("white: N^2 fs; bias random walk: K^2/fs; Gauss-Markov: the fitted "
                       "term's sigma, T, or sigma = 0.6643 B / 0.6174, T = tau_min / 1.893 "
                       "(B and K identified); phi = exp(-1/(fs T))")
    return out


def datasheet_units(fit: AxisFit, sensor: str | None = None) -> dict[str, dict[str, Any]]:
    """The fitted values in datasheet units.

    Gyro: N in deg/sqrt(h) and deg/s/sqrt(Hz), B in deg/h, K in (deg/h)/sqrt(h), Q in deg,
    R in deg/h^2. Accel: N in ug/sqrt(Hz) and m/s/sqrt(h), B in ug, K in ug/sqrt(s) and
    (m/s^2)/sqrt(h), Q in m/s, R in ug/s (g = 9.80665 m/s^2). ``data``: empty.
    """
    sensor = _check_sensor(sensor or fit.sensor)
    v = {n: fit.terms[n].value for n in TERMS}
    if sensor == "gyro":
        conv = {
            "white_noise": [("deg/sqrt(h)", _DEG * 60.0), ("deg/s/sqrt(Hz)", _DEG)],
            "bias_instability": [("deg/h", _DEG * 3600.0)],
            "random_walk": [("deg/h/sqrt(h)", _DEG * 3600.0**1.5)],
            "quantization": [("deg", _DEG)],
            "rate_ramp": [("deg/h^2", _DEG * 3600.0**2)],
        }
    elif sensor == "accel":
        conv = {
            "white_noise": [("ug/sqrt(Hz)", 1e6 / STANDARD_GRAVITY), ("m/s/sqrt(h)", 60.0)],
            "bias_instability": [("ug", 1e6 / STANDARD_GRAVITY)],
            "random_walk": [("ug/sqrt(s)", 1e6 / STANDARD_GRAVITY), ("m/s^2/sqrt(h)", 60.0)],
            "quantization": [("m/s", 1.0)],
            "rate_ramp": [("ug/s", 1e6 / STANDARD_GRAVITY)],
        }
    else:
        return {}
    out: dict[str, dict[str, Any]] = {}
    for name, lst in conv.items():
        ident = fit.terms[name].identifiable
        out[name] = {u: _finite(v[name] * f) for u, f in lst}
        out[name]["identifiable"] = ident
    return out


def advice_text(fit: AxisFit) -> list[str]:
    """Human-readable record-length advice, e.g. ``'record 2.3 h more for K'``; a term the
    record only bounds is said to be so (never "already within +-10 %")."""
    lines = []
    for name in TERMS:
        s = fit.record_advice.get(name)
        sym = _SYMBOL[name]
        if not fit.terms[name].identifiable:
            lines.append(
                f"{sym}: not identified (95 % upper bound); " + (
                    f"at least {_hours(s)} more record to measure it to +-10 % at 68 % "
                    "(if it is at its bound; longer if smaller)" if s else
                    "how much longer a record it needs cannot be told from a bound"))
        elif s is None:
            lines.append(f"{sym}: +-10 % at 68 % is out of reach of a longer record of this "
                         "kind (or the record length is unknown)")
        elif s == 0.0:
            lines.append(f"{sym}: already within +-10 % at 68 %")
        else:
            lines.append(f"record {_hours(s)} more for {sym}")
    return lines


def gauss_markov_to_dict(gm: GaussMarkovTerm) -> dict[str, Any]:
    """The report's ``terms.gauss_markov`` entry: the keys of every other term for ``sigma``
    (``value`` None when the term is not in the model), ``correlation_time_s`` (value,
    estimate, lo68, hi68, lo95, hi95; None where the data give no bound), ``statistic`` and
    ``threshold`` of its entry."""
    return _pair_dict(gm.sigma, gm.corr_time, gm.identifiable, gm.method, gm.statistic,
                      gm.threshold, "correlation_time_s", "s")


def sinusoid_to_dict(sine: SinusoidTerm) -> dict[str, Any]:
    """The report's ``terms.sinusoid`` entry: the keys of every other term for the amplitude
    (``value`` None when the term is not in the model), ``frequency_hz`` (value, estimate,
    lo68, hi68, lo95, hi95), ``statistic`` and ``threshold`` of its entry."""
    d = _pair_dict(sine.amplitude, sine.frequency, sine.identifiable, sine.method,
                   sine.statistic, sine.threshold, "frequency_hz", "Hz")
    return d


def _pair_dict(first: Term, second: Term, ident: bool, method: str, stat: float,
               threshold: float, key: str, unit: str) -> dict[str, Any]:
    return {"value": _finite(first.value), "estimate": _finite(first.estimate),
            "lo68": _finite(first.lo68), "hi68": _finite(first.hi68),
            "lo95": _finite(first.lo95), "hi95": _finite(first.hi95), "unit": first.unit,
            "identifiable": bool(ident), "method": method,
            key: {"value": _finite(second.value), "estimate": _finite(second.estimate),
                  "lo68": _finite(second.lo68), "hi68": _finite(second.hi68),
                  "lo95": _finite(second.lo95), "hi95": _finite(second.hi95), "unit": unit},
            "statistic": _finite(stat), "threshold": _finite(threshold)}


def term_status(term: Term, fit: AxisFit) -> str:
    """What a term's ``value`` is: ``'identified'``, ``'95 % bound'`` (the record only bounds
    it), with ``', curve ceiling'`` where the curve's upper band capped it and ``', misfit
    axis'`` where the axis's noise model misfits (its intervals are inflated)."""
    out = "identified" if term.identifiable else "95 % bound"
    if term.capped:
        out += ", curve ceiling"
    if fit.gof is not None and fit.gof.status == "misfit":
        out += ", misfit axis"
    return out


def axis_fit_to_dict(fit: AxisFit, sensor: str | None = None) -> dict[str, Any]:
    """A JSON-able dict of one axis fit (NaN becomes None).

    Keys: ``terms`` (name -> value, estimate, lo68, hi68, lo95, hi95, unit, identifiable,
    method, status (:func:`term_status`), ceiling and ceiling_tau_s (the curve's bound on the
    term, :mod:`allan_ros.model.ceiling`), capped; and ``gauss_markov``,
    :func:`gauss_markov_to_dict`, and ``sinusoid``, :func:`sinusoid_to_dict`),
    ``readoffs``, ``readoff_method``, ``short_tau_slope``, ``record_advice`` (extra seconds),
    ``record_advice_text``, ``datasheet_units``, ``model``, ``fit`` (deviance, points,
    tau_b_s, correlation inflation per term).
    """
    sensor = _check_sensor(sensor or fit.sensor)
    units = UNITS[sensor]
    terms = {}
    for name in TERMS:
        t = fit.terms[name]
        terms[name] = {"value": _finite(t.value), "estimate": _finite(t.estimate),
                       "lo68": _finite(t.lo68),
                       "hi68": _finite(t.hi68), "lo95": _finite(t.lo95),
                       "hi95": _finite(t.hi95), "unit": units[name],
                       "identifiable": bool(t.identifiable), "method": t.method,
                       "status": term_status(t, fit), "ceiling": _finite(t.ceiling),
                       "ceiling_tau_s": _finite(t.ceiling_tau_s), "capped": bool(t.capped)}
    if fit.gauss_markov is not None:
        terms["gauss_markov"] = gauss_markov_to_dict(fit.gauss_markov)
    if fit.sinusoid is not None:
        terms["sinusoid"] = sinusoid_to_dict(fit.sinusoid)
    return {
        "model": "AVAR = 3Q^2/tau^2 + N^2/tau + (2 ln2/pi) B^2 + K^2 tau/3 + R^2 tau^2/2 "
                 "(IEEE Std 952) [+ (2 sigma^2 T/tau)(1 - (T/2tau)(3 - 4 exp(-tau/T) + "
                 "exp(-2tau/T))) where gauss_markov is identifiable] [+ A^2 (sin^2(pi f0 "
                 "tau)/(pi f0 tau))^2 where sinusoid is identifiable]",
        "terms": terms,
        "readoffs": {n: (None if v is None else _finite(v)) for n, v in fit.readoffs.items()},
        "readoff_method": "slope lines on ADEV: N at 1 s (-1/2), K at 3 s (+1/2), Q at sqrt(3) "
                          "s (-1), R at sqrt(2) s (+1), B = min ADEV / 0.664",
        "short_tau_slope": _finite(fit.short_tau_slope),
        "record_advice": {n: (None if v is None else _finite(v))
                          for n, v in fit.record_advice.items()},
        "record_advice_text": advice_text(fit),
        "datasheet_units": datasheet_units(fit, sensor),
        "fit": {"deviance": _finite(fit.deviance), "points": fit.points,
                "tau_b_s": None if fit.tau_b is None else _finite(fit.tau_b),
                "correlation_inflation": {n: _finite(v) for n, v in fit.kappa.items()},
                **(fit.gof.to_dict() if fit.gof is not None else
                   {"status": "no fit", "dof": None, "chi2_per_dof": None, "p_value": None,
                    "interval_scale": None, "tau_min_s": None, "tau_max_s": None})},
    }
