"""The long-tau kinds in the analysis and allan_offline --kind (allan_ros.long_tau)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from test_cli import make_samples, run

from allan_ros import allan
from allan_ros.pipeline import long_tau
from allan_ros.pipeline.analysis import AnalysisConfig, analyze
from allan_ros.report import plot
from allan_ros.report.types import as_report


def test_kinds_are_checked() -> None:
    assert long_tau.check_kinds("theoh, totdev,theoh") == ("theoh", "totdev")
    assert AnalysisConfig(kinds=("TOTDEV",)).kinds == ("totdev",)
    with pytest.raises(ValueError, match="theo1"):
        long_tau.check_kinds("oadev")


def test_report_stores_each_kind_per_axis_as_the_library_computes_it() -> None:
    rec = make_samples(60.0, seed=3)
    rep = analyze(rec, AnalysisConfig(kinds=("totdev", "theoh"), detect_static=False))
    a, b = rep["analysis"]["long_kinds"]["window"]
    assert rep["analysis"]["long_kinds"]["kinds"] == ["totdev", "theoh"]
    fs = rep["sample_rate_hz"]
    want = allan.theoh(rec.gyro[a:b], fs, taus="octave", confidence=0.683)
    got = rep["sensors"]["gyro"]["axes"]["y"]["long_curves"]["theoh"]
    np.testing.assert_array_equal(got["dev"], want.dev[:, 1])
    np.testing.assert_array_equal(got["tau"], want.tau)
    assert set(got) >= {"tau", "dev", "lo", "hi", "n", "edf", "alpha"}
    view = as_report(rep).sensor("accel").axes["z"]
    assert set(view.long_curves) == {"totdev", "theoh"}
    # the longer curve reaches further than the pooled OADEV curve
    assert max(view.long_curves["theoh"].tau) > max(view.curve.tau)
    if plot.have_matplotlib():
        assert plot.render_png(rep, dpi=40)


def test_offline_kind_flag(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from allan_ros.io import writers

    path = writers.write_mcap(tmp_path / "rec.mcap", make_samples(40.0, seed=5))
    code, _, err = run(capsys, path, "--out", tmp_path / "out", "--no-plot", "-q",
                       "--kind", "theo1,totdev")
    assert code == 0, err
    rep = json.loads((tmp_path / "out" / "report.json").read_text())
    assert set(rep["sensors"]["gyro"]["axes"]["x"]["long_curves"]) == {"theo1", "totdev"}
    code, _, err = run(capsys, path, "--out", tmp_path / "o2", "--kind", "nope")
    assert code != 0 and "unknown kind" in err
