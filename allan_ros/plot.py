"""``allan.png``: the Allan deviation plot of a report (matplotlib is an optional extra).

Log-log, one panel per sensor, each axis with its confidence band, the fitted IEEE 952 model
and each identified term's asymptote (dashed), the classic read-off points marked, and the
averaging times left out of the fit (``fit_range``) greyed out.
"""

from __future__ import annotations

import io
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

MISSING_MATPLOTLIB = (
    "allan.png not written: matplotlib is not installed "
    "(pip install 'allan_ros[plot]' or pip install matplotlib)"
)

_COLORS = {"x": "tab:red", "y": "tab:green", "z": "tab:blue"}
# AVAR(tau) of each IEEE 952 term for coefficient c: term -> f(c, tau)
_TERM_AVAR = {
    "quantization": lambda c, t: 3.0 * c**2 / t**2,
    "white_noise": lambda c, t: c**2 / t,
    "bias_instability": lambda c, t: (2.0 * math.log(2.0) / math.pi) * c**2 * np.ones_like(t),
    "random_walk": lambda c, t: c**2 * t / 3.0,
    "rate_ramp": lambda c, t: c**2 * t**2 / 2.0,
}
_READOFF_TAU = {"white_noise": 1.0, "random_walk": 3.0, "quantization": math.sqrt(3.0),
                "rate_ramp": math.sqrt(2.0)}


def have_matplotlib() -> bool:
    """True when matplotlib can be imported."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return False
    return True


def model_avar(terms: Mapping[str, Any], tau: np.ndarray) -> np.ndarray:
    """The fitted model's Allan variance at ``tau`` [s] from a report's ``terms`` block: every
    term at its maximum-likelihood ``estimate`` (the curve the fit found, identified or not),
    or, for reports without estimates, the identified values."""
    total = np.zeros_like(tau, dtype=float)
    for name, f in _TERM_AVAR.items():
        term = terms.get(name) or {}
        if "estimate" in term:
            value = term.get("estimate")
        else:
            value = term.get("value") if term.get("identifiable", False) else None
        if value:
            total += f(float(value), tau)
    return total


def render_png(report: Mapping[str, Any], *, dpi: int = 110) -> bytes | None:
    """The plot as PNG bytes, or None when matplotlib is missing."""
    if not have_matplotlib():
        return None
    fig = build_figure(report, dpi=dpi)
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def build_figure(report: Mapping[str, Any], *, dpi: int = 110) -> Any:
    """The matplotlib Figure of :func:`render_png` (needs matplotlib)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure
    from matplotlib.ticker import LogLocator

    sensors = report.get("sensors", {})
    ncol = max(1, len(sensors))
    width, height = 7.0 * ncol, 5.2
    fig = Figure(figsize=(width, height), dpi=dpi)
    # fixed margins [in] for the tick labels, axis labels and titles: constrained layout
    # measured every text of the figure for them, 1-2 s of a ~2 s save
    left, right, gap = 0.85, 0.2, 0.95
    axes_w = (width - left - right - (ncol - 1) * gap) / ncol
    fig.subplots_adjust(left=left / width, right=1.0 - right / width, bottom=0.6 / height,
                        top=1.0 - 0.35 / height, wspace=gap / axes_w)
    axes = fig.subplots(1, ncol, squeeze=False)[0]
    for ax, (sensor, block) in zip(axes, sensors.items()):
        unit = block.get("unit", "")
        for axis_name, axd in block.get("axes", {}).items():
            c = axd["curve"]
            tau = np.asarray(c["tau"], float)
            dev = np.asarray([np.nan if v is None else v for v in c["dev"]], float)
            lo = np.asarray([np.nan if v is None else v for v in c["lo"]], float)
            hi = np.asarray([np.nan if v is None else v for v in c["hi"]], float)
            color = _COLORS.get(axis_name)
            fit = axd.get("fit") or {}
            label = axis_name
            if fit.get("status") == "misfit":
                ratio = fit.get("chi2_per_dof")
                label += (f" (model misfit, chi2/dof {ratio:.1f})" if ratio is not None
                          else " (model misfit)")
            ax.loglog(tau, dev, "-", color=color, lw=1.4, label=label)
            ax.fill_between(tau, lo, hi, color=color, alpha=0.18, lw=0)
            terms = axd.get("terms", {})
            if len(tau):
                tt = np.geomspace(tau[0], tau[-1], 200)
                model = model_avar(terms, tt)
                if np.any(model > 0):
                    ax.loglog(tt, np.sqrt(model), ":", color=color, lw=1.2)
                for name, f in _TERM_AVAR.items():
                    term = terms.get(name) or {}
                    if term.get("value") and term.get("identifiable", False):
                        ax.loglog(tt, np.sqrt(f(float(term["value"]), tt)), "--", color=color,
                                  lw=0.7, alpha=0.6)
            for name, value in (axd.get("readoffs") or {}).items():
                t0 = _READOFF_TAU.get(name)
                known = (terms.get(name) or {}).get("identifiable", False)
                # a read-off of a term the record does not resolve would float far from
                # every line: only the identified terms are marked
                if value and t0 and known and len(tau) and tau[0] <= t0 <= tau[-1]:
                    y = math.sqrt(float(_TERM_AVAR[name](float(value), np.array([t0]))[0]))
                    ax.plot([t0], [y], "o", mfc="none", color=color, ms=6)
        _shade_fit_range(ax, block)
        ax.set_xlabel("averaging time tau [s]")
        ax.set_ylabel(f"Allan deviation [{unit}]")
        ax.set_title(f"{sensor}: overlapping ADEV, {_conf(report)} bands; model dotted, "
                     "terms dashed", fontsize=9, y=1.0)  # y: no title placement pass
        # minor ticks at 2 and 5 of each decade, not 2..9: every tick is an artist (about a
        # third of the drawing time with eight)
        for axis in (ax.xaxis, ax.yaxis):
            axis.set_minor_locator(LogLocator(base=10.0, subs=(2.0, 5.0)))
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    return fig


def _shade_fit_range(ax: Any, block: Mapping[str, Any]) -> None:
    """Grey out the averaging times the noise model was not fitted on (every axis's
    ``fit_range``; where the axes differ, the widest excluded span)."""
    taus = [t for axd in block.get("axes", {}).values() for t in axd["curve"]["tau"]]
    if not taus:
        return
    t0, t1 = min(taus), max(taus)
    ranges = [axd.get("fit_range") or {} for axd in block.get("axes", {}).values()]
    lows = [r["tau_min_s"] for r in ranges if r.get("tau_min_s")]
    highs = [r["tau_max_s"] for r in ranges if r.get("tau_max_s")]
    sources = {r.get("source") for r in ranges if r.get("tau_min_s") or r.get("tau_max_s")}
    label = "not fitted" + (" (filter-shaped)" if any(str(x).startswith("auto")
                                                       for x in sources) else "")
    if lows and max(lows) > t0:
        ax.axvspan(t0, max(lows), color="0.5", alpha=0.12, lw=0, label=label)
        label = "_nolegend_"
    if highs and min(highs) < t1:
        ax.axvspan(min(highs), t1, color="0.5", alpha=0.12, lw=0, label=label)


def _conf(report: Mapping[str, Any]) -> str:
    conf = (report.get("analysis") or {}).get("confidence", 0.683)
    return f"{100 * float(conf):.1f} %"
