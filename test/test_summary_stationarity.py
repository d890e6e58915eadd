"""The stationarity verdict and its p-value in the summary (summary.csv's ``stationarity``
column, the printed table's status): a drifting record says so, a stationary one gives its
p-value."""

from __future__ import annotations

import numpy as np

from allan_ros.allan.deviations import oadev
from allan_ros.model.synth import NoiseSpec, generate
from allan_ros.offline.summary import SUMMARY_FIELDS, stationarity_cell, summary_row
from allan_ros.pipeline.analysis import AnalysisConfig, build_report, sample_evidence

FS = 100.0


def _report(drift: bool) -> dict:
    y = generate(NoiseSpec(white=1e-3, bias_instability=1e-5), FS, int(1800 * FS), axes=3,
                 seed=21)
    if drift:     # the first quarter's mean moves by 5e-3 (half a sample sigma)
        q = y.shape[0] // 4
        y[:q, 1] += 5e-3 * 0.5 * (1.0 - np.cos(np.pi * np.arange(q) / q))
    return build_report({"gyro": oadev(y, FS, taus=10)}, config=AnalysisConfig(),
                        evidence={"gyro": sample_evidence(y, FS)})


def test_the_summary_says_whether_the_record_is_stationary() -> None:
    # columns are only ever appended: stationarity follows upper_bounds
    assert SUMMARY_FIELDS.index("stationarity") == SUMMARY_FIELDS.index("upper_bounds") + 1
    calm = summary_row(_report(False), "calm.csv", "/imu")
    assert calm["stationarity"].startswith("stationary (p ")
    assert "stationary" not in calm["status"]
    p = float(calm["stationarity"].split("p ")[1].rstrip(")"))
    assert 0.01 <= p <= 1.0
    moved = summary_row(_report(True), "drift.csv", "/imu")
    assert moved["stationarity"].startswith("not stationary (p ")
    assert "gyro y" in moved["stationarity"]
    assert moved["stationarity"] in moved["status"]


def test_no_cell_without_the_test() -> None:
    assert stationarity_cell({"sensors": {"gyro": {"axes": {"x": {}}}}}) == ""
    rep = {"sensors": {"gyro": {"axes": {
        "x": {"evidence": {"stationarity": {"verdict": "stationary", "p_value": 0.4}}},
        "y": {"evidence": {"stationarity": {"verdict": "not stationary", "p_value": 3e-5}}},
        "z": {"evidence": {"stationarity": {"verdict": "too short", "p_value": None}}}}}}}
    assert stationarity_cell(rep) == "not stationary (p 3e-05: gyro y)"


def test_a_drift_in_the_long_taus_makes_k_a_bound() -> None:
    """The first quarter drifts: where the long-tau test fails, an identified K (and ramp) is
    the drift's and the calm process's mixture, so it becomes its 95 % upper bound, which
    holds the calm process's K; imu.yaml then says it is a bound. A stationary record keeps
    its identified K."""
    from allan_ros.pipeline.stationarity import bound_long_terms

    fs, n = 100.0, int(7200 * 100.0)
    truth_k = 2e-5
    y = generate(NoiseSpec(white=1e-3, random_walk=truth_k), fs, n, axes=3, seed=5)
    calm = build_report({"gyro": oadev(y, fs, taus=10)}, config=AnalysisConfig(),
                        evidence={"gyro": sample_evidence(y, fs)})
    q = n // 4
    y[:q] += 4e-3 * (1.0 - np.cos(np.pi * np.arange(q) / q))[:, None]
    moved = build_report({"gyro": oadev(y, fs, taus=10)}, config=AnalysisConfig(),
                         evidence={"gyro": sample_evidence(y, fs)})
    for ax in ("x", "y", "z"):
        c = calm["sensors"]["gyro"]["axes"][ax]
        assert c["evidence"]["stationarity"]["long_tau_stationary"]
        assert c["terms"]["random_walk"]["identifiable"]
        m = moved["sensors"]["gyro"]["axes"][ax]
        st = m["evidence"]["stationarity"]
        assert st["verdict"] == "not stationary" and not st["long_tau_stationary"]
        k = m["terms"]["random_walk"]
        assert not k["identifiable"] and "long taus are not stationary" in k["method"]
        assert k["value"] >= truth_k                  # the bound holds the calm process's K
        assert m["record_advice"]["random_walk"] is None
    status = moved["kalibr_status"]["gyroscope_random_walk"]["status"]
    assert "bound" in status, status
    assert bound_long_terms("unchanged", None) == "unchanged"
    assert bound_long_terms("unchanged", {"long_tau_stationary": True}) == "unchanged"
