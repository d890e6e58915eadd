"""The curve's ceiling (allan_ros.model.ceiling) and imu.yaml's per-value status comments.

* the ceiling is the smallest ratio of the curve's joint upper band to the term's shape, at the
  tau that sets it;
* on a real-like record (a 0.5 Hz disturbance, an 18 Hz line, a low-pass, coarse rounding:
  the misfit axes of real records) no bound of a term the record does not identify puts its Allan
  variance above the band at any fitted tau, while an identified term keeps its interval;
* imu.yaml says per value what it is and from which axis, and states the max-mode rule.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml
from real_like import SCENARIOS, record

from allan_ros.allan.confidence import chi2_ppf
from allan_ros.allan.deviations import oadev
from allan_ros.model.ceiling import CEILING_ALPHA, CEILING_MARGIN, term_ceilings
from allan_ros.model.fit import TERMS, _basis
from allan_ros.pipeline.analysis import AnalysisConfig, build_report
from allan_ros.report.write import write_outputs


def test_ceiling_is_the_tightest_band_over_the_terms_shape() -> None:
    tau = np.geomspace(0.01, 100.0, 41)
    avar = 1e-8 / tau + 1e-12 * tau          # N^2 = 1e-8, K^2/3 = 1e-12
    edf = np.full(tau.size, 5000.0)
    ceil = term_ceilings(tau, avar, edf)
    upper = CEILING_MARGIN * avar * 5000.0 / float(chi2_ppf(CEILING_ALPHA / tau.size, 5000.0))
    ratio = upper[:, None] / _basis(tau)
    for j, name in enumerate(TERMS):
        c2, at = ceil[name]
        assert c2 == pytest.approx(float(ratio[:, j].min()), rel=1e-12)
        assert at == tau[int(np.argmin(ratio[:, j]))]
    # N's ceiling where white noise dominates (the short end), K's at the long end
    assert ceil["white_noise"][1] < 1.0 < ceil["random_walk"][1]
    assert 1e-8 < ceil["white_noise"][0] < 1.25e-8
    assert term_ceilings(tau[:0], avar[:0], edf[:0])["white_noise"][0] == math.inf


@pytest.fixture(scope="module")
def real_like_report() -> dict:
    sc = SCENARIOS["real_like"]
    res = oadev(record(sc, 3, np.random.default_rng(1)), sc.fs, taus=10)
    return build_report({"gyro": res, "accel": res}, config=AnalysisConfig())


def test_no_capped_term_exceeds_the_curve(real_like_report: dict) -> None:
    capped = 0
    for ax in real_like_report["sensors"]["gyro"]["axes"].values():
        c = ax["curve"]
        fit = ax["fit"]
        tau = np.asarray(c["tau"], dtype=float)
        sel = (tau >= fit["tau_min_s"] * (1 - 1e-9)) & (tau <= fit["tau_max_s"] * (1 + 1e-9))
        misfit = fit["status"] == "misfit"
        for j, name in enumerate(TERMS):
            t = ax["terms"][name]
            assert t["ceiling"] is not None and t["ceiling"] > 0
            if t["identifiable"]:
                assert not t["capped"] and "curve ceiling" not in t["status"]
                continue
            capped += t["capped"]
            assert t["value"] <= t["ceiling"] * (1 + 1e-12)
            assert t["hi95"] <= t["ceiling"] * (1 + 1e-12)
            # the ceiling is set at a fitted tau, and at every fitted tau the term's Allan
            # variance at its bound stays under the curve's joint 95 % upper band
            at = int(np.argmin(np.abs(tau - t["ceiling_tau_s"])))
            assert sel[at]
            edf = np.asarray(c["edf"], dtype=float)[sel]
            band = CEILING_MARGIN * np.asarray(c["dev"], dtype=float)[sel] ** 2 * edf / (
                chi2_ppf(CEILING_ALPHA / edf.size, edf))
            assert np.all(t["hi95"] ** 2 * _basis(tau[sel])[:, j] <= band * (1 + 1e-9))
            assert t["status"].startswith("identified" if t["identifiable"] else "95 % bound")
            assert ("misfit axis" in t["status"]) == misfit
    assert capped > 0      # the scenario's misfit axes are what the ceiling is for


def test_imu_yaml_says_what_each_value_is(real_like_report: dict, tmp_path) -> None:
    write_outputs(real_like_report, tmp_path)
    text = (tmp_path / "imu.yaml").read_text()
    assert "# NOTE: max mode: each value is the largest over its sensor's axes" in text
    values = yaml.safe_load(text)
    status = real_like_report["kalibr_status"]
    for key in ("gyroscope_noise_density", "gyroscope_random_walk",
                "accelerometer_noise_density", "accelerometer_random_walk"):
        line = next(ln for ln in text.splitlines() if ln.startswith(key + ":"))
        st = status[key]
        assert st["status"] in ("identified", "95 % bound")
        assert f"axis {st['axis']}" in line and line.split("# ", 1)[1].count(st["status"]) == 1
        assert ("from a misfit axis" in line) == (st["fit"] == "misfit")
        ax = real_like_report["sensors"]["gyro" if key.startswith("gyro") else "accel"][
            "axes"][st["axis"]]
        name = "white_noise" if key.endswith("noise_density") else "random_walk"
        assert values[key] == pytest.approx(ax["terms"][name]["value"], rel=1e-12)
