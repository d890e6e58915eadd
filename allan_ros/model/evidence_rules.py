"""How the samples' evidence (:mod:`allan_ros.model.psd_evidence`) steers and checks the Allan fit.

Three stated rules, each applied only where evidence exists (offline, API, demo from the
samples; the live analyzer from the Welch PSD of its static pieces, without a quantization
step, so rule 3 does not act there):

1. **Lines' taus left out** (:func:`line_tau_min`). A line of power ``P`` [u^2] at ``f`` adds
   ``A^2 (sin^2(pi f tau)/(pi f tau))^2`` to the Allan variance (IEEE 952 sinusoidal noise,
   ``A^2 = 2 P``), on average over its ripple ``P / (pi f tau)^2``. The fit starts at the
   first point from which the lines' average sum stays at most ``LINE_FRACTION`` (5 %) of the
   white floor's ``N^2/tau`` and at most one standard error of the point (``sqrt(2 /
   edf)``: a strong line must fade below the precision of the short, many-term points)::

       sum_l P_l / (pi f_l tau_i)^2 <= min(LINE_FRACTION, sqrt(2 / edf_i)) N_psd^2 / tau_i

   (without the curve's EDF, the 5 % alone: ``tau_min = sum_l P_l / (pi f_l)^2 /
   (LINE_FRACTION N_psd^2)``).

   The strongest line (largest ``P/f^2``) is left to the fit's sinusoid term when the fit
   identifies one within 10 % of its frequency (:func:`line_tau_min` with ``skip``); the
   others, harmonics included, set the start.
2. **The low-pass's taus left out**: a corner ``fc`` seen in the PSD starts the fit at
   ``LOWPASS_SETTLE / fc`` (:func:`allan_ros.model.lowpass.tau_min_for_lowpass`), as a known
   one; and, corner or not, the fit starts no earlier than where the measured spectrum above
   the white floor's band moves the Allan variance by at most 1 % of the floor's ``N^2/tau``
   (:func:`allan_ros.model.psd_evidence.skirt_tau`: a skirt whose -3 dB point lies past the
   Nyquist frequency has no corner but still shapes the short taus).
3. **Q only where the step supports it** (:func:`quantization_supported`): IEEE 952's Q is
   white angle noise, the error of an angle read with a quantum ``q`` (``Q = q / sqrt(12)``,
   Annex C). Rate samples on a grid of step ``s`` carry at most the angle quantum ``s / fs``,
   so a fitted Q above ``3 s / (fs sqrt 12)`` is not quantization (on real records it is the
   tail of a line or of the low-pass) and Q is kept out of the model. Without a grid (scaled
   or filtered floats) the evidence says nothing and Q is allowed as before.

And a check: **N against the PSD floor** (:func:`white_check`): the ratio of the fitted N to
the floor's, whether the floor lies in the fit's 95 % interval, and ``agree`` when it does or
the two are within 5 %.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from allan_ros.model.lowpass import tau_min_for_lowpass
from allan_ros.model.psd_evidence import SKIRT_FRACTION, AxisEvidence

__all__ = ["LINE_FRACTION", "N_AGREE", "evidence_tau_min", "line_tau_min",
           "quantization_supported", "strongest_line", "white_check"]

#: The lines' average Allan variance allowed at the fit's first tau, over N^2/tau.
LINE_FRACTION = 0.05
#: Fitted N and the PSD floor's agree within this relative difference (or the interval).
N_AGREE = 0.05


def _weight(line: Any) -> float:
    return line.power / (math.pi * line.freq_hz) ** 2


def strongest_line(ev: AxisEvidence) -> Any:
    """The line with the largest Allan-variance weight ``P / (pi f)^2``, None without lines."""
    return max(ev.lines, key=_weight, default=None)


def line_tau_min(ev: AxisEvidence, skip: float | None = None, tau: Any = None,
                 edf: Any = None) -> float | None:
    """Rule 1's start [s]; ``skip``: the frequency [Hz] of a line the fit's sinusoid term
    carries (left out of the sum); ``tau`` [s] and ``edf`` the curve's points (None: the 5 %
    rule alone). None without lines or a floor."""
    if not ev.lines or not (math.isfinite(ev.white_floor) and ev.white_floor > 0):
        return None
    lines = [ln for ln in ev.lines
             if skip is None or abs(ln.freq_hz / skip - 1.0) > 0.1]
    if not lines:
        return None
    weight = sum(_weight(ln) for ln in lines)
    if tau is None or edf is None:
        return weight / (LINE_FRACTION * ev.white_floor**2)
    t = np.asarray(tau, dtype=np.float64)
    nu = np.asarray(edf, dtype=np.float64)
    ok = np.isfinite(t) & (t > 0) & np.isfinite(nu) & (nu > 0)
    t, nu = t[ok], nu[ok]
    ratio = weight / (t * ev.white_floor**2)      # lines' mean AVAR over N^2/tau
    good = ratio <= np.minimum(LINE_FRACTION, np.sqrt(2.0 / nu))
    bad = np.flatnonzero(~good)
    if bad.size == 0:
        return float(t[0]) if t.size else None
    return float(t[bad[-1] + 1]) if bad[-1] + 1 < t.size else float(t[-1])


def evidence_tau_min(ev: AxisEvidence, skip: float | None = None, tau: Any = None,
                     edf: Any = None) -> tuple[float | None, str]:
    """The later of rules 1 and 2 [s] and a text saying which (None, '' when neither);
    ``tau``, ``edf``: the curve's points (:func:`line_tau_min`)."""
    cands: list[tuple[float, str]] = []
    t_line = line_tau_min(ev, skip, tau, edf)
    if t_line is not None:
        freqs = ", ".join(f"{ln.freq_hz:.3g}" for ln in ev.lines
                          if skip is None or abs(ln.freq_hz / skip - 1.0) > 0.1)
        cands.append((t_line, f"evidence: PSD lines at {freqs} Hz"))
    if ev.corner_hz is not None:
        cands.append((tau_min_for_lowpass(ev.corner_hz),
                      f"evidence: PSD low-pass corner {ev.corner_hz:.3g} Hz"))
    if ev.skirt_tau_s is not None and ev.skirt_tau_s > 2.5 / ev.fs:
        cands.append((ev.skirt_tau_s,
                      f"evidence: PSD above {ev.floor_band_hz[1]:.3g} Hz shapes the Allan "
                      f"variance by more than {SKIRT_FRACTION:.0%} below {ev.skirt_tau_s:.3g} s"))
    if not cands:
        return None, ""
    return max(cands)


def quantization_supported(ev: AxisEvidence, q_fit: float) -> bool:
    """Rule 3: may a fitted Q of ``q_fit`` [u s] be quantization?"""
    if ev.step is None:
        return True
    return q_fit <= 3.0 * ev.step / (ev.fs * math.sqrt(12.0))


def white_check(ev: AxisEvidence, n_value: float, n_lo95: float, n_hi95: float,
                identified: bool) -> dict[str, Any]:
    """The fitted N against the PSD floor (the report's ``evidence.white_noise_check``)."""
    floor = ev.white_floor
    if not (math.isfinite(floor) and floor > 0 and math.isfinite(n_value)):
        return {"psd_floor": None, "ratio": None, "floor_in_interval": None, "agree": None,
                "note": "no PSD floor (record too short)"}
    ratio = n_value / floor
    inside = bool(n_lo95 <= floor <= n_hi95)
    agree = bool(identified and (inside or abs(ratio - 1.0) <= N_AGREE))
    if agree:
        note = f"N agrees with the PSD floor (ratio {ratio:.3f})"
    elif not identified:
        note = (f"N is only bounded ({n_value:.3g}) where the PSD floor gives {floor:.3g}: "
                "the Allan fit does not resolve what the spectrum shows")
    else:
        note = (f"N {n_value:.3g} disagrees with the PSD floor {floor:.3g} (ratio "
                f"{ratio:.3f}, outside the 95 % interval): the Allan fit's range or model "
                "misreads the short taus")
    return {"psd_floor": floor, "ratio": ratio, "floor_in_interval": inside, "agree": agree,
            "note": note}
