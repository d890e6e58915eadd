"""The monitor over a recorded file: ``allan_offline --baseline report.json`` (no ROS).

The record's static windows (the very windows of its Allan sums,
:func:`allan_ros.analysis.static_windows`) are fed, in order, to the live node's monitor
(:class:`allan_ros.monitor.live.LiveMonitor`), with the record's die temperature where it has
one: the same blocks, change test, alarms and temperature bins as the analyzer would have
made of the same samples. The report gets the ``monitor`` block (with a baseline) and the
``temperature`` block (with a temperature), as the node's report does.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from allan_ros.monitor.change import MonitorConfig
from allan_ros.monitor.live import LiveMonitorConfig, monitor_samples

__all__ = ["load_baseline", "monitor_record", "record_blocks"]


def load_baseline(path: str) -> dict[str, Any]:
    """The report (schema 1) at ``path`` (a ``report.json``, or a directory holding one);
    ValueError naming the problem."""
    p = Path(path).expanduser()
    if p.is_dir():
        p = p / "report.json"
    try:
        data = json.loads(p.read_text())
    except OSError as exc:
        raise ValueError(f"baseline {path}: {exc.strerror or exc}") from None
    except ValueError as exc:
        raise ValueError(f"baseline {path}: not JSON ({exc})") from None
    if not isinstance(data, dict) or "sensors" not in data:
        raise ValueError(f"baseline {path}: not an allan_ros report.json")
    return data


def record_blocks(samples: Any, config: Any, baseline: Mapping[str, Any] | None,
                  source: str, monitor: MonitorConfig | None = None,
                  temperature: tuple[np.ndarray, np.ndarray] | None = None,
                  with_monitor: bool = True, static: Any = None) -> dict[str, Any]:
    """The report's ``monitor`` block (when ``with_monitor``: the static windows tested block
    by block against ``baseline``, a report, or with None the first ``baseline_hours`` of the
    record) and ``temperature`` block (when ``temperature``, ``(t [s], degC)`` on the samples'
    time base, gives the blocks a temperature), as :meth:`LiveMonitor` makes them live.
    ``static``: :func:`allan_ros.pipeline.analysis.static_windows` of ``samples`` under
    ``config`` when the caller has found them (the analysis did)."""
    from allan_ros.pipeline.analysis import static_windows

    clean, segments, fs, _, _ = static or static_windows(samples, config)
    sensors = tuple(s for s in ("gyro", "accel") if s in clean.sensors
                    and len(clean.axes_of(s)) == 3)
    cfg = LiveMonitorConfig(monitor=monitor or MonitorConfig(),
                            gyro_lowpass_hz=config.gyro_lowpass_hz, sensors=sensors)
    if temperature is not None and not len(temperature[0]):
        temperature = None
    mon = monitor_samples(clean.t, clean.gyro, clean.accel, segments, fs, cfg, baseline,
                          source, temperature=temperature)
    out: dict[str, Any] = {}
    if with_monitor:
        out["monitor"] = mon.summary() or {"blocks_tested": 0, "alarms": [],
                                           "note": "no static data to test"}
    temp = mon.temperature_summary() if temperature is not None else None
    if temp is not None:
        out["temperature"] = temp
    return out


def monitor_record(samples: Any, config: Any, baseline: Mapping[str, Any] | None,
                   source: str, monitor: MonitorConfig | None = None) -> dict[str, Any]:
    """The ``monitor`` block of a record's report (:func:`record_blocks` without a
    temperature)."""
    return record_blocks(samples, config, baseline, source, monitor)["monitor"]
