"""allan.png explains itself: a legend for every kind of element, the fitted N, B, K with
their intervals written on it, model and terms apart from the data, a misfit marked."""

from __future__ import annotations

import copy
from typing import Any

import pytest

from allan_ros.allan.deviations import oadev
from allan_ros.model.synth import NoiseSpec, generate
from allan_ros.pipeline.analysis import AnalysisConfig, build_report

pytest.importorskip("matplotlib")

from allan_ros.report.plot import build_figure, render_png, values_text  # noqa: E402

FS = 100.0


@pytest.fixture(scope="module")
def report() -> dict[str, Any]:
    # N and K resolved, B not: one panel with identified terms and an upper bound
    g = generate(NoiseSpec(white=5e-4, random_walk=2e-5), FS, int(1200 * FS), axes=3, seed=4)
    return build_report({"gyro": oadev(g, FS, taus=10, data_type="rate")},
                        config=AnalysisConfig())


def _labels(ax: Any) -> list[str]:
    return [t.get_text() for t in ax.get_legend().get_texts()]


def test_the_legend_names_lines_band_model_terms_and_read_offs(report: dict) -> None:
    ax = build_figure(report).axes[0]
    labels = _labels(ax)
    assert labels[:3] == ["x axis", "y axis", "z axis"]
    assert any("confidence band" in s for s in labels)
    assert any(s.startswith("fitted IEEE 952 model") for s in labels)
    assert "term N white noise" in labels and "term K random walk" in labels
    read = [s for s in labels if s.startswith("read-off")]
    assert len(read) == 1 and "N at 1 s" in read[0]
    assert len(labels) == len(set(labels))                 # no element named twice


def test_model_and_terms_are_drawn_apart_from_the_data(report: dict) -> None:
    ax = build_figure(report).axes[0]
    data = {ln.get_color() for ln in ax.lines if ln.get_label().endswith("axis")}
    model = [ln for ln in ax.lines if ln.get_linestyle() == ":"]
    terms = [ln for ln in ax.lines if ln.get_linestyle() == "--"]
    # one model line per axis, each its own colour, none a data colour
    assert len(model) == 3 and len({ln.get_color() for ln in model}) == 3
    assert not {ln.get_color() for ln in model} & data
    assert not {ln.get_color() for ln in terms} & data
    # one colour per term: the N lines share one, the K lines another
    colours: dict[str, int] = {}
    for ln in terms:
        colours[ln.get_color()] = colours.get(ln.get_color(), 0) + 1
    per_term: dict[str, int] = {}
    for a in report["sensors"]["gyro"]["axes"].values():
        for k, t in a["terms"].items():
            if t["identifiable"] and t["value"]:
                per_term[k] = per_term.get(k, 0) + 1
    assert sorted(colours.values()) == sorted(per_term.values()) and len(per_term) >= 2
    identified = sum(1 for a in report["sensors"]["gyro"]["axes"].values()
                     for t in a["terms"].values() if t["identifiable"] and t["value"])
    assert len(terms) == identified            # no line for a term that is only a bound


def test_the_fitted_values_are_written_with_their_intervals(report: dict) -> None:
    ax = build_figure(report).axes[0]
    texts = [t.get_text() for t in ax.texts]
    box = values_text(report["sensors"]["gyro"])
    assert box in texts
    lines = box.splitlines()
    assert len(lines) == 5                       # header, x, y, z, units
    for axis_name, line in zip("xyz", lines[1:4]):
        terms = report["sensors"]["gyro"]["axes"][axis_name]["terms"]
        assert line.startswith(axis_name)
        n = terms["white_noise"]
        assert n["identifiable"]
        value, interval = line.split("N ")[1].split(" [", 1)
        assert float(value) == pytest.approx(n["value"], rel=6e-3)
        lo, hi = (float(v) for v in interval.split("]")[0].split(", "))
        assert lo == pytest.approx(n["lo95"], rel=6e-3) and hi == pytest.approx(n["hi95"],
                                                                                rel=6e-3)
        b = terms["bias_instability"]
        if not b["identifiable"]:                 # a bound is written as one
            assert "B < " in line and "B 0" not in line
    assert "rad/s/sqrt(Hz)" in lines[-1]


def test_a_misfit_is_marked_on_the_plot(report: dict) -> None:
    bad = copy.deepcopy(report)
    fit = bad["sensors"]["gyro"]["axes"]["y"]["fit"]
    fit["status"], fit["chi2_per_dof"] = "misfit", 41.0
    ax = build_figure(bad).axes[0]
    assert "y axis (model misfit)" in _labels(ax)
    banner = [t for t in ax.texts if t.get_text().startswith("MODEL MISFIT: y (chi2/dof 41)")]
    assert len(banner) == 1
    assert [ln.get_linestyle() for ln in ax.lines].count("-.") == 1
    ok = build_figure(report).axes[0]
    assert not any("MISFIT" in t.get_text() for t in ok.texts)


def test_png_renders_for_a_report_with_an_empty_sensor(report: dict) -> None:
    empty = copy.deepcopy(report)
    for axd in empty["sensors"]["gyro"]["axes"].values():
        axd["curve"] = {"tau": [], "dev": [], "lo": [], "hi": []}
    png = render_png(empty)
    assert png is not None and png[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_gauss_markov_term_is_in_the_model_line_and_on_the_plot() -> None:
    """A fitted Gauss-Markov term (IEEE 952 exponentially correlated noise) is part of the
    dotted model, has its dashed line, and its sigma and T with intervals are written."""
    import numpy as np
    from scipy.signal import lfilter

    from allan_ros.model.ieee952 import gauss_markov_avar
    from allan_ros.report.model_curve import fitted_avar

    fs, n, corr, sigma = 20.0, 72_000, 20.0, 2e-3
    rng = np.random.default_rng(1)
    phi = np.exp(-1.0 / (fs * corr))
    gm = lfilter([1.0], [1.0, -phi], rng.standard_normal((n, 3)) * sigma * np.sqrt(1 - phi**2),
                 axis=0)
    rate = gm + rng.standard_normal((n, 3)) * 5e-4 * np.sqrt(fs)
    rep = build_report({"gyro": oadev(rate, fs, taus=10, data_type="rate")},
                       config=AnalysisConfig())
    axes = rep["sensors"]["gyro"]["axes"]
    ident = [a for a in axes.values() if a["terms"]["gauss_markov"]["identifiable"]]
    assert len(ident) >= 2
    term = ident[0]["terms"]["gauss_markov"]
    tau = np.geomspace(0.05, 1000.0, 40)
    without = {k: v for k, v in ident[0]["terms"].items() if k != "gauss_markov"}
    want = fitted_avar(without, tau) + gauss_markov_avar(
        tau, term["estimate"], term["correlation_time_s"]["estimate"])
    np.testing.assert_allclose(fitted_avar(ident[0]["terms"], tau), want, rtol=1e-12)
    box = values_text(rep["sensors"]["gyro"])
    lines = [s for s in box.splitlines() if "Gauss-Markov sigma" in s]
    assert len(lines) == len(ident)
    assert f"T {term['correlation_time_s']['value']:.3g} [" in box
    ax = build_figure(rep).axes[0]
    dashed = [ln for ln in ax.lines if ln.get_linestyle() == "--"]
    power_law = sum(1 for a in axes.values() for k, t in a["terms"].items()
                    if k not in ("gauss_markov", "sinusoid") and t["identifiable"] and t["value"])
    assert len(dashed) == power_law + len(ident)


def _data_range(rep: dict, sensor: str = "gyro") -> tuple[float, float]:
    import numpy as np

    ys = [np.asarray(a["curve"][k], float) for a in rep["sensors"][sensor]["axes"].values()
          for k in ("dev", "lo", "hi")]
    y = np.concatenate(ys)
    y = y[np.isfinite(y) & (y > 0)]
    return float(y.min()), float(y.max())


def test_the_title_names_the_band_level_drawn_and_the_box_its_own(report: dict) -> None:
    rep = build_report({"gyro": oadev(generate(NoiseSpec(white=5e-4), FS, 20_000, axes=3,
                                               seed=5), FS, taus=10, data_type="rate",
                                      confidence=0.9)}, config=AnalysisConfig(confidence=0.9))
    ax = build_figure(rep).axes[0]
    title = ax.get_title()
    assert "90.0 % confidence bands" in title and "box: 95 % intervals" in title
    assert any("90.0 % confidence band" in s for s in _labels(ax))
    assert values_text(rep["sensors"]["gyro"]).startswith("fitted values, 95 % intervals")


def test_read_off_circles_sit_on_the_curve(report: dict) -> None:
    import numpy as np

    ax = build_figure(report).axes[0]
    circles = [ln for ln in ax.lines if ln.get_marker() == "o"]
    assert circles
    for ln in circles:
        x, y = float(ln.get_xdata()[0]), float(ln.get_ydata()[0])
        name = {"tab:red": "x", "tab:green": "y", "tab:blue": "z"}[ln.get_color()]
        curve = report["sensors"]["gyro"]["axes"][name]["curve"]
        i = int(np.argmin(np.abs(np.log(np.asarray(curve["tau"]) / x))))
        assert curve["tau"][i] == pytest.approx(x, rel=1e-12)
        assert curve["dev"][i] == pytest.approx(y, rel=1e-12)


def test_a_k_read_off_is_marked_where_its_line_meets_the_curve() -> None:
    """A K read off on the rising part: the circle is on the curve there, not at 3 s on the
    extended line (far below the data, where white noise dominates)."""
    g = generate(NoiseSpec(white=1e-4, random_walk=2e-4), FS, int(1800 * FS), axes=3, seed=9)
    rep = build_report({"gyro": oadev(g, FS, taus=10, data_type="rate")},
                       config=AnalysisConfig())
    axes = rep["sensors"]["gyro"]["axes"]
    assert any(a["terms"]["random_walk"]["identifiable"] for a in axes.values())
    ax = build_figure(rep).axes[0]
    lo, hi = _data_range(rep)
    for ln in ax.lines:
        if ln.get_marker() == "o":
            assert lo <= float(ln.get_ydata()[0]) <= hi


def test_a_sinusoid_line_does_not_squash_the_panel() -> None:
    """A sinusoid term's line falls as tau^-2 with zeros at k/f: the y-range stays the data's
    (curves and bands, a factor 2 above, below it the room the box of values needs): the data
    fill at least half of the panel's height."""
    import numpy as np

    fs, n = 100.0, int(1800 * 100.0)
    t = np.arange(n) / fs
    rng = np.random.default_rng(3)
    rate = (1e-3 * np.sin(2 * np.pi * 0.5 * t + rng.uniform(0, 6.3, (3, 1))).T
            + rng.standard_normal((n, 3)) * 5e-4 * np.sqrt(fs))
    rep = build_report({"gyro": oadev(rate, fs, taus=10, data_type="rate")},
                       config=AnalysisConfig())
    axes = rep["sensors"]["gyro"]["axes"]
    assert any(a["terms"]["sinusoid"]["identifiable"] for a in axes.values())
    ax = build_figure(rep).axes[0]
    lo, hi = _data_range(rep)
    y0, y1 = ax.get_ylim()
    assert y0 <= lo and hi <= y1 <= 2 * hi
    assert np.log(hi / lo) >= 0.5 * np.log(y1 / y0), (lo, hi, y0, y1)
    assert "term sinusoid" in _labels(ax)


def test_the_fit_range_is_shown_per_axis(report: dict) -> None:
    bad = copy.deepcopy(report)
    ranges = {"x": 0.5, "y": 0.2, "z": 0.5}
    for name, axd in bad["sensors"]["gyro"]["axes"].items():
        axd["fit_range"].update(tau_min_s=ranges[name], source="auto: short-tau filter shaping")
    ax = build_figure(bad).axes[0]
    label = next(s for s in _labels(ax) if s.startswith("not fitted"))
    assert "x, z < 0.5 s" in label and "y < 0.2 s" in label and "any axis" in label
    strips = [p for p in ax.patches if p.get_label().startswith("_fit range of")]
    assert len(strips) == 3                                  # a strip per axis
    assert [p for p in ax.patches if p.get_label() == label]  # and the grey union
    same = copy.deepcopy(bad)
    for axd in same["sensors"]["gyro"]["axes"].values():
        axd["fit_range"]["tau_min_s"] = 0.5
    label = next(s for s in _labels(build_figure(same).axes[0]) if s.startswith("not fitted"))
    assert label == "not fitted (filter-shaped): tau < 0.5 s"


def test_a_term_found_on_a_misfit_axis_is_marked_doubtful(report: dict) -> None:
    bad = copy.deepcopy(report)
    y = bad["sensors"]["gyro"]["axes"]["y"]
    y["fit"]["status"], y["fit"]["chi2_per_dof"] = "misfit", 30.0
    y["terms"]["quantization"].update(identifiable=True, value=1e-4, estimate=1e-4,
                                      lo95=8e-5, hi95=1.2e-4)
    ax = build_figure(bad).axes[0]
    assert "term Q quantization\n(on a misfit axis: doubtful)" in _labels(ax)
    box = values_text(bad["sensors"]["gyro"])
    assert "y  Q 1.00e-4 [8.00e-5, 1.20e-4] rad (on a misfit axis: doubtful)" in box
    ok = copy.deepcopy(bad)
    ok["sensors"]["gyro"]["axes"]["y"]["fit"]["status"] = "ok"
    assert "term Q quantization" in _labels(build_figure(ok).axes[0])
    assert "doubtful" not in values_text(ok["sensors"]["gyro"])
