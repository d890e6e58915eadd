"""The typed report (allan_ros.report.types) and the producer agree: on reports from every
entry point (the API's build_report, the offline analysis, allan_offline's report.json of a
full and of a gyro-only IMU, the live analyzer's worker, the demo) every key a view reads is
there and every property resolves to its type; the views give the data back unchanged."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from allan_ros.allan.deviations import oadev
from allan_ros.base.samples import ImuSamples
from allan_ros.model.synth import NoiseSpec, generate
from allan_ros.pipeline import live_worker
from allan_ros.pipeline.analysis import AnalysisConfig, analyze, build_report
from allan_ros.pipeline.streaming import StreamingAnalyzer
from allan_ros.pipeline.streaming_types import StreamingConfig
from allan_ros.report import types as report_types
from allan_ros.report.types import Report
from allan_ros.report.write import report_json

FS = 100.0
N = int(300 * FS)


def _imu(seed: int = 5) -> ImuSamples:
    gyro = generate(NoiseSpec(white=5e-4, random_walk=1e-5), FS, N, axes=3, seed=seed)
    accel = generate(NoiseSpec(white=2e-3), FS, N, axes=3, seed=seed + 1)
    accel[:, 2] += 9.80665
    return ImuSamples(np.arange(N) / FS, gyro, accel)


def _api() -> dict[str, Any]:
    s = _imu()
    return build_report({"gyro": oadev(s.gyro, FS, taus=8), "accel": oadev(s.accel, FS, taus=8)},
                        config=AnalysisConfig())


def _offline() -> dict[str, Any]:
    return analyze(_imu(), AnalysisConfig())


def _cli(tmp: Path) -> dict[str, Any]:
    from allan_ros.offline.cli import main

    s = _imu()
    rows = np.column_stack([s.t, s.gyro, s.accel])
    csv = tmp / "rec.csv"
    np.savetxt(csv, rows, delimiter=",", header="t,gx,gy,gz,ax,ay,az", comments="")
    assert main([str(csv), "--out", str(tmp / "out"), "--no-plot", "--quiet"]) == 0
    return json.loads((tmp / "out" / "report.json").read_text())


def _gyro_only(tmp: Path) -> dict[str, Any]:
    from allan_ros.offline.cli import main

    s = _imu()
    csv = tmp / "gyro.csv"
    np.savetxt(csv, np.column_stack([s.t, s.gyro]), delimiter=",", header="t,gx,gy,gz",
               comments="")
    assert main([str(csv), "--out", str(tmp / "gyro_out"), "--no-plot", "--quiet"]) == 0
    return json.loads((tmp / "gyro_out" / "report.json").read_text())


def _live() -> dict[str, Any]:
    s = _imu()
    an = StreamingAnalyzer(StreamingConfig(fs=FS, tau_max_s=30.0))
    for a in range(0, N, 500):
        an.add(s.t[a:a + 500], s.gyro[a:a + 500], s.accel[a:a + 500])
    an.flush()
    gyro, accel = an.gyro_result(), an.accel_result()
    assert gyro is not None and accel is not None
    windows = an.window_summary()
    return live_worker.fit(live_worker.Snapshot({"gyro": gyro, "accel": accel}, AnalysisConfig(),
                                                windows, {"source": "live"}))


def _demo(tmp: Path) -> dict[str, Any]:
    from allan_ros.nodes.demo import main

    assert main(["--duration", "120", "--quiet", "--out", str(tmp / "demo")]) == 0
    return json.loads((tmp / "demo" / "report.json").read_text())


@pytest.fixture(scope="module")
def reports(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, Any]]:
    tmp = tmp_path_factory.mktemp("reports")
    return {"api": _api(), "offline": _offline(), "cli": _cli(tmp), "live": _live(),
            "demo": _demo(tmp), "gyro_only": _gyro_only(tmp)}


def _check_view(view: Any, where: str) -> int:
    """Every key the view reads is present; every property resolves. Returns the number of
    values read."""
    missing = [k for k in type(view).KEYS if k not in view.raw]
    assert not missing, f"{where}: {type(view).__name__} lacks {missing}"
    count = 0
    for name, attr in vars(type(view)).items():
        if isinstance(attr, property):
            value = getattr(view, name)
            assert value is not None or name in _NULLABLE, f"{where}: {name} is None"
            count += 1
    return count


# properties that are null where the report says "not determined" (fit range ends, bounds)
_NULLABLE = {"tau_min_s", "tau_max_s", "value", "estimate", "lo68", "hi68", "lo95", "hi95",
             "chi2_per_dof", "p_value", "deviance", "dof", "kalibr", "sample_rate_hz",
             "duration_s", "correlation_time_s", "frequency_hz",
             "ceiling"}   # the curve's ceiling: None for the Gauss-Markov and sinusoid terms


@pytest.mark.parametrize("entry", ["api", "offline", "cli", "live", "demo", "gyro_only"])
def test_every_view_resolves_on_every_entry_points_report(reports, entry: str) -> None:
    rep = Report.from_json(reports[entry])
    read = _check_view(rep, entry)
    assert set(rep.sensors) == ({"gyro"} if entry == "gyro_only" else {"gyro", "accel"})
    for sensor in rep.sensors.values():
        read += _check_view(sensor, f"{entry} {sensor.name}")
        assert [ax.name for ax in sensor] == list(report_types.AXES)
        for ax in sensor:
            where = f"{entry} {sensor.name} {ax.name}"
            read += _check_view(ax, where)
            curve = ax.curve
            read += _check_view(curve, where)
            k = len(curve)
            assert k > 3 and all(len(col) == k for col in
                                 (curve.tau, curve.dev, curve.lo, curve.hi, curve.n, curve.edf))
            assert all(math.isfinite(t) and t > 0 for t in curve.tau)
            assert set(ax.terms) >= {"quantization", "white_noise", "bias_instability",
                                     "random_walk", "rate_ramp"}
            for name, term in ax.terms.items():
                read += _check_view(term, where)
                # the optional terms (Gauss-Markov, sinusoid) are null when not in the model
                assert term.unit and (term.value is not None or (
                    name in ("gauss_markov", "sinusoid") and not term.identifiable))
                extra = {"gauss_markov": term.correlation_time_s,
                         "sinusoid": term.frequency_hz}.get(name)
                if name in ("gauss_markov", "sinusoid"):
                    assert extra is not None and extra.unit in ("s", "Hz")
            read += _check_view(ax.fit, where) + _check_view(ax.fit_range, where)
            read += _check_view(ax.discrete_time, where)
            assert ax.fit.status in ("ok", "misfit")
            assert ax.term("white_noise").identifiable
    for check in rep.checks:
        read += _check_view(check, entry)
    assert read > 200


def test_the_views_give_the_data_back_unchanged(reports) -> None:
    for data in reports.values():
        assert report_json(Report.from_json(data).to_json()) == report_json(data)


def test_another_schema_is_refused() -> None:
    with pytest.raises(ValueError, match="schema 2 is not 1"):
        Report.from_json({"schema": 2, "sensors": {}})


def test_views_are_frozen() -> None:
    rep = Report.from_json(_api())
    with pytest.raises(dataclasses.FrozenInstanceError):
        rep.raw = {}  # type: ignore[misc]
