"""``allan.png``: the Allan deviation plot of a report (matplotlib is an optional extra).

Log-log, one panel per sensor: each axis's curve (solid, its colour) with its confidence band
(the report's level, 68.3 % by default), the fitted IEEE 952 model of each axis (dotted, a
darker shade of the axis's colour; dash-dot and a red banner where the fit is a misfit; the
Gauss-Markov and sinusoid terms included where the fit has them), each identified term's line
(dashed, one colour per term, named in the legend; a term found on a misfit axis fainter and
marked doubtful), the classic read-off points of identified terms (circles where the term's
slope line touches the curve), the averaging times left out of the fit (``fit_range``: grey
where any axis left them out, a strip in each axis's colour for its own range), a legend naming
each of these, and a box with every axis's fitted N, B, K (and Q, R where identified) with their
95 % intervals. The y-range is the data's (curves and bands), so a term's line that falls off
(a sinusoid's tau^-2 tail and its zeros) cannot squash the panel.
"""

from __future__ import annotations

import io
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from allan_ros.model.ieee952 import READOFF_TAU_S, TERMS, term_avar
from allan_ros.report.model_curve import EXTRA_TERMS, extra_avar, fitted_avar
from allan_ros.report.types import Axis, Report, Sensor, as_report, as_sensor

MISSING_MATPLOTLIB = (
    "allan.png not written: matplotlib is not installed "
    "(pip install 'allan_ros[plot]' or pip install matplotlib)"
)

_COLORS = {"x": "tab:red", "y": "tab:green", "z": "tab:blue"}
#: each axis's model line: a darker shade of its data colour, so the three can be told apart
#: and none is mistaken for data
_MODEL_COLORS = {"x": "darkred", "y": "darkgreen", "z": "navy"}
_MODEL_STYLE: dict[str, Any] = {"ls": ":", "lw": 1.5}
_MISFIT_MODEL_STYLE: dict[str, Any] = {"ls": "-.", "lw": 1.2}
#: one colour per term line, none of them an axis colour; dashed
_TERM_COLORS = {"quantization": "tab:purple", "white_noise": "0.45",
                "bias_instability": "tab:brown", "random_walk": "tab:olive",
                "rate_ramp": "tab:pink", "gauss_markov": "tab:cyan", "sinusoid": "goldenrod"}
_TERM_STYLE: dict[str, Any] = {"ls": "--", "lw": 0.9, "alpha": 0.85}
#: a term the fit found on an axis it does not describe (misfit): fainter, marked doubtful
_DOUBTFUL_STYLE: dict[str, Any] = {"ls": "--", "lw": 0.7, "alpha": 0.35}
_TERM_NAMES = {"quantization": "Q quantization", "white_noise": "N white noise",
               "bias_instability": "B bias instability", "random_walk": "K random walk",
               "rate_ramp": "R rate ramp", "gauss_markov": "Gauss-Markov",
               "sinusoid": "sinusoid"}
#: slope of each read-off term's ADEV line (IEEE 952 Annex C): sigma = value (tau / tau0)^s
_READOFF_SLOPE = {"quantization": -1.0, "white_noise": -0.5, "random_walk": 0.5,
                  "rate_ramp": 1.0}
# the terms whose values are written on the plot (Kalman filters' inputs), with short names;
# Q and R only where identified
_VALUE_TERMS = (("white_noise", "N"), ("bias_instability", "B"), ("random_walk", "K"))
_OPTIONAL_TERMS = (("quantization", "Q"), ("rate_ramp", "R"))
_SHORT = {"quantization": "Q", "white_noise": "N", "bias_instability": "B",
          "random_walk": "K", "rate_ramp": "R"}
#: the optional terms of the model: on a misfit axis their entry says little (the test that
#: admitted them assumed the model)
_FOUND_BY_TEST = ("quantization", "rate_ramp", "gauss_markov", "sinusoid")
_DOUBTFUL = "on a misfit axis: doubtful"
#: the legend's place is searched ("best") for curves of at most this many points in all
_BEST_LEGEND_POINTS = 6000

def have_matplotlib() -> bool:
    """True when matplotlib can be imported."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return False
    return True


def render_png(report: Report | Mapping[str, Any], *, dpi: int = 110) -> bytes | None:
    """The plot as PNG bytes, or None when matplotlib is missing."""
    if not have_matplotlib():
        return None
    fig = build_figure(report, dpi=dpi)
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def build_figure(report: Report | Mapping[str, Any], *, dpi: int = 110) -> Any:
    """The matplotlib Figure of :func:`render_png` (needs matplotlib)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    rep = as_report(report)
    sensors = rep.sensors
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
    conf = f"{100 * rep.confidence:.1f} %"
    for ax, sensor in zip(axes, sensors.values()):
        _draw_sensor(ax, sensor, conf)
    return fig


class _Drawn:
    """What a panel drew, for its legend: the term lines (name -> doubtful or not), the
    read-off terms, whether a model line and a misfit were drawn."""

    def __init__(self) -> None:
        self.terms: dict[str, bool] = {}
        self.readoffs: list[str] = []
        self.misfits: list[str] = []
        self.model = False
        self.long: list[str] = []


def _draw_sensor(ax: Any, sensor: Sensor, conf: str) -> None:
    """One panel: each axis's curve and band, the model, the terms, the read-offs, the fit
    range, a legend saying what each element is and a box with the fitted N, B, K."""
    from matplotlib.ticker import LogLocator

    drawn = _Drawn()
    for axd in sensor:
        _draw_axis(ax, axd, drawn)
    span = _data_span(sensor)
    excluded = _shade_fit_range(ax, sensor)
    text = values_text(sensor)
    if drawn.misfits:
        text = ("MODEL MISFIT: " + ", ".join(drawn.misfits) + "; intervals inflated"
                + ("\n" + text if text else ""))
    if span is not None:      # the data's range: a falling term line cannot squash it
        (x0, x1), (y0, y1) = span
        ax.set_xlim(x0 / 1.25, x1 * 1.25)
        # room below the data for the box of values (its lines at 6.5 pt, ~9.4 pt apart,
        # in an axes ~300 pt high), so that it never covers a curve
        lo, hi = math.log(y0 / 1.6), math.log(y1 * 1.6)
        f = min(0.45, (9.4 * (text.count("\n") + 1) + 10.0) / 300.0) if text else 0.0
        ax.set_ylim(math.exp(lo - (hi - lo) * f / (1.0 - f)), math.exp(hi))
    ax.set_xlabel("averaging time tau [s]")
    ax.set_ylabel(f"Allan deviation [{sensor.unit}]")
    ax.set_title(f"{sensor.name}: overlapping Allan deviation (shaded: {conf} confidence "
                 "bands; box: 95 % intervals)", fontsize=9, y=1.0)  # y: no placement pass
    # minor ticks at 2 and 5 of each decade, not 2..9: every tick is an artist (about a
    # third of the drawing time with eight)
    for axis in (ax.xaxis, ax.yaxis):
        axis.set_minor_locator(LogLocator(base=10.0, subs=(2.0, 5.0)))
    ax.grid(True, which="both", alpha=0.3)
    if text:
        box = ({"boxstyle": "round", "fc": "mistyrose", "ec": "darkred", "lw": 1.5}
               if drawn.misfits else {"boxstyle": "round", "fc": "white", "ec": "0.6"})
        ax.text(0.015, 0.015, text, transform=ax.transAxes, fontsize=6.5, family="monospace",
                va="bottom", ha="left", color="darkred" if drawn.misfits else "black",
                bbox={**box, "alpha": 0.85})
    # "best": where it covers the fewest curve points, lines and the box (the data's corner
    # differs: white noise falls from the upper left, a random walk rises to the right); its
    # search counts every vertex, 1.5 s for 3 x 200 k taus: dense curves keep the upper right
    points = sum(len(axd.curve.tau) for axd in sensor)
    ax.legend(handles=_legend_handles(ax, drawn, conf, excluded), fontsize=6.5,
              loc="best" if points <= _BEST_LEGEND_POINTS else "upper right",
              framealpha=0.85)


def _draw_axis(ax: Any, axd: Axis, drawn: _Drawn) -> None:
    """One axis: its curve and band, its model line, its identified terms' lines and its
    read-off points."""
    c = axd.curve
    tau = np.asarray(c.tau, float)
    dev, lo, hi = (np.asarray(v, float) for v in (c.dev, c.lo, c.hi))
    color = _COLORS.get(axd.name)
    fit = axd.fit
    label = f"{axd.name} axis"
    if fit.misfit:
        ratio = fit.chi2_per_dof
        drawn.misfits.append(f"{axd.name} (chi2/dof {ratio:.3g})" if ratio is not None
                             else axd.name)
        label += " (model misfit)"
    ax.loglog(tau, dev, "-", marker=".", ms=3, color=color, lw=1.4, label=label)
    ax.fill_between(tau, lo, hi, color=color, alpha=0.18, lw=0)
    for kind, lc in axd.long_curves.items():     # the long-tau kinds: dashed, own marker
        ltau, ldev = np.asarray(lc.tau, float), np.asarray(lc.dev, float)
        ax.loglog(ltau, ldev, color=color, label="_nolegend_", **_long_style(kind))
        if kind not in drawn.long:
            drawn.long.append(kind)
    if not len(tau):
        return
    tt = np.geomspace(tau[0], tau[-1], 200)
    model = fitted_avar(axd.terms, tt)
    if np.any(model > 0):
        ax.loglog(tt, np.sqrt(model), color=_MODEL_COLORS.get(axd.name, "black"),
                  **(_MISFIT_MODEL_STYLE if fit.misfit else _MODEL_STYLE))
        drawn.model = True
    for name in (*TERMS, *EXTRA_TERMS):
        term = axd.term(name)
        if not (term.value and term.identifiable):
            continue
        line = (term_avar(name, term.value, tt) if name in TERMS
                else extra_avar(name, term, term.value, tt))
        if not np.any(line > 0):
            continue
        doubtful = fit.misfit and name in _FOUND_BY_TEST
        with np.errstate(divide="ignore"):
            ax.loglog(tt, np.sqrt(line), color=_TERM_COLORS[name],
                      **(_DOUBTFUL_STYLE if doubtful else _TERM_STYLE))
        drawn.terms[name] = drawn.terms.get(name, False) or doubtful
    for name, value in axd.readoffs.items():
        # a read-off of a term the record does not resolve would float far from every
        # line: only the identified terms are marked, where their slope line touches the
        # curve (the line's value at the read-off tau is the term's value)
        point = _readoff_point(name, value, tau, dev) if axd.term(name).identifiable else None
        if point is not None:
            ax.plot([point[0]], [point[1]], "o", mfc="none", color=color, ms=6)
            if name not in drawn.readoffs:
                drawn.readoffs.append(name)


def _readoff_point(name: str, value: float | None, tau: np.ndarray, dev: np.ndarray
                   ) -> tuple[float, float] | None:
    """Where the read-off line of ``name`` (slope ``s`` through ``value`` at the read-off
    tau, IEEE 952 Annex C) touches the curve: the curve point nearest to it in log-log.
    None for a term without a slope read-off or a curve without points."""
    s, t0 = _READOFF_SLOPE.get(name), READOFF_TAU_S.get(name)
    ok = np.isfinite(dev) & (dev > 0) & (tau > 0)
    if s is None or t0 is None or not value or not np.any(ok):
        return None
    t, d = tau[ok], dev[ok]
    miss = np.abs(np.log(d / (float(value) * (t / t0) ** s)))
    # a white-noise line runs along a whole stretch of the curve: of the points on it
    # (within 5 %), the one nearest the read-off tau
    near = np.flatnonzero(miss <= max(0.05, float(miss.min())))
    i = int(near[np.argmin(np.abs(np.log(t[near] / t0)))])
    return float(t[i]), float(d[i])


def _data_span(sensor: Sensor) -> tuple[tuple[float, float], tuple[float, float]] | None:
    """The taus and the deviations (curves and their bands) of every axis: ((tau min, tau
    max), (lowest, highest)), positive finite values only; None without data."""
    taus: list[np.ndarray] = []
    ys: list[np.ndarray] = []
    for axd in sensor:
        c = axd.curve
        taus.append(np.asarray(c.tau, float))
        ys.extend(np.asarray(v, float) for v in (c.dev, c.lo, c.hi))
    t = np.concatenate(taus) if taus else np.zeros(0)
    y = np.concatenate(ys) if ys else np.zeros(0)
    t, y = t[np.isfinite(t) & (t > 0)], y[np.isfinite(y) & (y > 0)]
    if not t.size or not y.size:
        return None
    return (float(t.min()), float(t.max())), (float(y.min()), float(y.max()))


def _legend_handles(ax: Any, drawn: _Drawn, conf: str, excluded: str) -> list[Any]:
    """The legend: the axes' curves, the band, the model, each drawn term, the read-offs,
    the fit range."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles, _ = ax.get_legend_handles_labels()
    handles = [h for h in handles if not isinstance(h, Patch)]    # the fit-range spans
    handles.append(Patch(color="0.3", alpha=0.18, lw=0, label=f"shaded: {conf} confidence band"))
    if drawn.model:
        handles.append(Line2D([], [], color="0.15", label="fitted IEEE 952 model, per axis"
                              + ("\n(darker; dash-dot: misfit)" if drawn.misfits
                                 else " (darker)"), **_MODEL_STYLE))
    for name in (*TERMS, *EXTRA_TERMS):
        if name in drawn.terms:
            doubtful = drawn.terms[name]
            handles.append(Line2D([], [], color=_TERM_COLORS[name],
                                  label=f"term {_TERM_NAMES[name]}"
                                  + (f"\n({_DOUBTFUL})" if doubtful else ""),
                                  **(_DOUBTFUL_STYLE if doubtful else _TERM_STYLE)))
    if drawn.readoffs:
        handles.append(Line2D([], [], ls="none", marker="o", mfc="none", color="0.2", ms=6,
                              label="read-off: " + ", ".join(
                                  f"{_SHORT[n]} at {READOFF_TAU_S[n]:.3g} s"
                                  for n in TERMS if n in drawn.readoffs)
                              + "\n(where the slope line touches the curve)"))
    for kind in drawn.long:
        handles.append(Line2D([], [], color="0.3", label=f"{_LONG_NAMES.get(kind, kind)} "
                              "(longest static window)", **_long_style(kind)))
    if excluded:
        handles.append(Patch(color="0.5", alpha=0.15, lw=0, label=excluded))
    return handles


_LONG_NAMES = {"totdev": "TOTDEV", "mtotdev": "MTOTDEV", "ttotdev": "TTOTDEV",
               "htotdev": "HTOTDEV", "theo1": "Thêo1", "theobr": "ThêoBR", "theoh": "ThêoH"}
_LONG_MARKERS = {"totdev": "s", "mtotdev": "D", "ttotdev": "v", "htotdev": "^", "theo1": "x",
                 "theobr": "+", "theoh": "*"}


def _long_style(kind: str) -> dict[str, Any]:
    """Dashed, thinner than the OADEV curve, one marker per kind."""
    return {"ls": "--", "lw": 1.0, "marker": _LONG_MARKERS.get(kind, "o"), "ms": 4,
            "mfc": "none", "alpha": 0.9}


def values_text(sensor: Sensor | Mapping[str, Any]) -> str:
    """The fitted N, B, K of every axis with their 95 % intervals (a term the record does
    not resolve: its 95 % upper bound), and Q, R, a Gauss-Markov term (sigma, T) or a sinusoid
    (amplitude, frequency) where the fit identified one (marked doubtful on a misfit axis: the
    test that admitted the term assumed the model), one axis per line, as written on the
    plot."""
    sensor = as_sensor(sensor)
    rows: list[str] = []
    extra: list[str] = []
    units: list[str] = []
    for axd in sensor:
        cells = []
        for name, short in _VALUE_TERMS:
            term = axd.term(name)
            if term.value is None:
                continue
            if term.identifiable:
                cells.append(f"{short} {_num(term.value)} [{_num(term.lo95)}, "
                             f"{_num(term.hi95)}]")
            else:
                bound = term.hi95 if term.hi95 is not None else term.value
                cells.append(f"{short} < {_num(bound)}")
            entry = f"{short} [{term.unit}]"
            if term.unit and entry not in units:
                units.append(entry)
        if cells:
            rows.append(f"{axd.name}  " + "   ".join(cells))
        extra.extend(_found_terms_text(axd))
    if not rows and not extra:
        return ""
    return "\n".join(["fitted values, 95 % intervals (<: upper bound)", *rows,
                      ", ".join(units), *extra])


def _found_terms_text(axd: Axis) -> list[str]:
    """The box's lines for the terms a test admitted on ``axd`` (Q, R, Gauss-Markov,
    sinusoid), each with its 95 % interval, ``(on a misfit axis: doubtful)`` where the fit is
    a misfit."""
    out: list[str] = []
    tail = f" ({_DOUBTFUL})" if axd.fit.misfit else ""
    for name, short in _OPTIONAL_TERMS:
        t = axd.term(name)
        if t.identifiable and t.value:
            out.append(f"{axd.name}  {short} {_num(t.value)} [{_num(t.lo95)}, "
                       f"{_num(t.hi95)}] {t.unit}{tail}")
    gm, sine = axd.term("gauss_markov"), axd.term("sinusoid")
    t_gm, f_sine = gm.correlation_time_s, sine.frequency_hz
    if gm.identifiable and gm.value is not None and t_gm is not None:
        out.append(f"{axd.name}  Gauss-Markov sigma {_num(gm.value)} [{_num(gm.lo95)}, "
                   f"{_num(gm.hi95)}] {gm.unit}, T {_short(t_gm.value)} "
                   f"[{_short(t_gm.lo95)}, {_short(t_gm.hi95)}] s{tail}")
    if sine.identifiable and sine.value is not None and f_sine is not None:
        out.append(f"{axd.name}  sinusoid {_num(sine.value)} [{_num(sine.lo95)}, "
                   f"{_num(sine.hi95)}] {sine.unit} at {_short(f_sine.value)} Hz{tail}")
    return out


def _num(value: float | None) -> str:
    """3 significant digits, exponent without padding: 5.04e-4."""
    if value is None or not math.isfinite(value):
        return "?"
    if value == 0.0:
        return "0"
    mant, exp = f"{value:.2e}".split("e")
    return f"{mant}e{int(exp)}"


def _short(value: float | None) -> str:
    """3 significant digits in plain notation where that reads better (19.1, 0.25)."""
    if value is None or not math.isfinite(value):
        return "?"
    return f"{value:.3g}"


def _shade_fit_range(ax: Any, sensor: Sensor) -> str:
    """Grey out the averaging times the noise model was not fitted on: grey where any axis
    left them out (the union of the axes' ``fit_range`` exclusions), and, where the axes
    differ, a strip along the top in each axis's colour over its own excluded taus. Returns
    the legend label (it gives each axis's limits), or "" when every tau was fitted."""
    taus = [t for axd in sensor for t in axd.curve.tau]
    if not taus:
        return ""
    t0, t1 = min(taus), max(taus)
    # per axis: the excluded short taus end at tau_min_s, the long ones start at tau_max_s
    spans = [(axd.name, axd.fit_range.tau_min_s if (axd.fit_range.tau_min_s or 0) > t0
              else None, axd.fit_range.tau_max_s if (axd.fit_range.tau_max_s or math.inf) < t1
              else None, axd.fit_range.source) for axd in sensor]
    lows = [lo for _n, lo, _h, _s in spans if lo is not None]
    highs = [hi for _n, _l, hi, _s in spans if hi is not None]
    if not lows and not highs:
        return ""
    same = len({(lo, hi) for _n, lo, hi, _s in spans}) == 1
    auto = any(src.startswith("auto") for _n, lo, hi, src in spans if lo or hi)
    label = _fit_range_label(spans, same, auto)
    grey = {"color": "0.5", "alpha": 0.15, "lw": 0}
    if lows:         # the grey span carries the legend's label (the legend draws its own)
        ax.axvspan(t0, max(lows), label=label, **grey)
    if highs:
        ax.axvspan(min(highs), t1, label="_nolegend_" if lows else label, **grey)
    if not same:
        for k, (name, lo, hi, _s) in enumerate(spans):
            band = {"ymin": 1.0 - 0.018 * (k + 1), "ymax": 1.0 - 0.018 * k, "lw": 0,
                    "color": _COLORS.get(name, "0.3"), "alpha": 0.7,
                    "label": f"_fit range of {name}"}
            if lo is not None:
                ax.axvspan(t0, lo, **band)
            if hi is not None:
                ax.axvspan(hi, t1, **band)
    return label


def _fit_range_label(spans: list[tuple[str, float | None, float | None, str]], same: bool,
                     auto: bool) -> str:
    """The legend label of the fit-range shading: the limit of every axis ((name, excluded
    below, excluded above, source) per axis)."""

    def limits(lo: float | None, hi: float | None) -> str:
        parts = ([f"< {_short(lo)} s"] if lo is not None else []) + (
            [f"> {_short(hi)} s"] if hi is not None else [])
        return " and ".join(parts) or "none"

    head = "not fitted" + (" (filter-shaped)" if auto else "")
    if same:
        return f"{head}: tau {limits(spans[0][1], spans[0][2])}"
    groups: dict[str, list[str]] = {}
    for name, lo, hi, _s in spans:
        groups.setdefault(limits(lo, hi), []).append(name)
    return (f"{head}, grey: any axis\n(top strips: " + "; ".join(
        f"{', '.join(names)} {lim}" for lim, names in groups.items()) + ")")
