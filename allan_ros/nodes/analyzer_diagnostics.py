"""The analyzer node's ``/diagnostics``: one DiagnosticStatus per sensor (``allan_analyzer:
gyro``, ``allan_analyzer: accel``), with the analyzer's counters as key/values.

The decisions (levels, messages, thresholds, the report's key/values) are
:func:`allan_ros.pipeline.health.analyzer_health`'s; this module gathers their inputs from the
analyzer's status and the node's counters and renders the result with
:func:`allan_ros.nodes.common.status`. The third status, ``allan_analyzer: monitor``, is
:meth:`allan_ros.nodes.monitor_wiring.MonitorWiring.diagnostic`'s.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus

from allan_ros.nodes.common import status
from allan_ros.pipeline.health import analyzer_health, term_limits
from allan_ros.pipeline.streaming_types import AnalyzerStatus

__all__ = ["AnalyzerDiagnostics", "counter_values"]


def counter_values(st: AnalyzerStatus, received: int,
                   undecodable: int) -> list[tuple[str, Any]]:
    """The key/values every sensor's status carries: the analyzer's state and counters and the
    node's message counts (``received``, ``undecodable``)."""
    c = st.counters
    return [("state", st.state), ("fs_hz", st.fs or 0.0), ("received", received),
            ("static_time_s", c.static_time_s), ("windows", c.windows),
            ("accepted", c.accepted), ("rejected_nan", c.rejected_nan),
            ("rejected_out_of_order", c.rejected_out_of_order),
            ("rejected_duplicate", c.rejected_duplicate),
            ("rejected_stamp_jump", c.rejected_stamp_jump),
            ("undecodable", undecodable), ("saturated", c.saturated),
            ("gaps", c.gaps), ("samples_lost", c.samples_lost),
            ("rate_changes", c.rate_changes), ("rejected_rate", c.rejected_rate),
            ("memory_bytes", st.memory_bytes)]


class AnalyzerDiagnostics:
    """Builds the per-sensor statuses. Keeps the gaps and samples lost at the last status, so
    that each status reports those since the one before."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """Count from the analyzer's counters at zero (they restart on ``~/reset``)."""
        self._gap_ref = (0, 0, time.monotonic())   # gaps, samples lost at the last status

    def statuses(self, st: AnalyzerStatus, report: dict[str, Any] | None,
                 values: Mapping[str, Any], *, received: int, undecodable: int,
                 last_data: float, topic: str,
                 publish_error: str | None) -> list[DiagnosticStatus]:
        """One DiagnosticStatus per sensor (built from the last report and the counters).

        ``values``: the node's parameters (the term limits, ``stale_timeout_s``);
        ``last_data``: ``time.monotonic()`` when the last IMU message came; ``publish_error``:
        the last failed publication's text, None when publishing works."""
        c = st.counters
        common = counter_values(st, received, undecodable)
        limits = term_limits(values["max_gyro_noise_density"],
                             values["max_gyro_bias_instability"],
                             values["max_accel_noise_density"])
        now = time.monotonic()
        since = now - last_data
        gaps, lost, t_ref = self._gap_ref
        self._gap_ref = (c.gaps, c.samples_lost, now)
        out = []
        for sensor in ("gyro", "accel"):
            h = analyzer_health(
                report, sensor, state=st.state, static_time_s=c.static_time_s,
                windows=c.windows, common_values=common, limits=limits,
                stale_for_s=since, stale_timeout_s=float(values["stale_timeout_s"]),
                topic=topic, publish_error=publish_error, gaps=max(c.gaps - gaps, 0),
                samples_lost=max(c.samples_lost - lost, 0), period_s=now - t_ref)
            out.append(status(f"allan_analyzer: {sensor}", topic, int(h.level),
                              h.message, h.values))
        return out
