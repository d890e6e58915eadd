"""What the static windows of an analysis were: one typed summary for the live and the offline
path (``report.json``'s ``analysis.windows``), so the same checks run on both."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

__all__ = ["WindowSummary", "as_window_dict"]


@dataclass(frozen=True)
class WindowSummary:
    """The static, gap-free windows pooled into the Allan sums.

    Attributes
    ----------
    count : int
        Gap-free windows pooled (a stop split by a gap counts its pieces).
    samples_used : int
        Samples in them.
    static_time_s : float
        ``samples_used / fs`` [s].
    longest_s : float
        The longest window [s].
    samples_total : int
        Samples of the record (offline) or received (live).
    rejected_implausible : int
        Samples rejected like NaN: non-finite or beyond any IMU's range.
    accel_mean : tuple of 3 float or None
        Mean specific force over the windows [input units] (the accelerometer unit check
        reads it); None without accelerometer data, or with only some of its axes.
    clipped : tuple of dict
        Clipped axis sides left out (offline, :func:`allan_ros.pipeline.clipping.reject_clipped`):
        ``{'sensor', 'axis', 'value', 'count', 'action'}`` each.
    axes : dict
        Sensor -> the axes analysed, for a sensor with fewer than three (a single-axis log,
        a clipped axis left out); empty otherwise.
    longest_window : (int, int) or None
        ``[start, stop)`` sample indices of the longest window (offline: the samples the
        spectrum evidence is taken from); None live, where no samples are kept.
    """

    count: int
    samples_used: int
    static_time_s: float
    longest_s: float
    samples_total: int
    rejected_implausible: int = 0
    accel_mean: tuple[float, float, float] | None = None
    clipped: tuple[Mapping[str, Any], ...] = ()
    axes: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    longest_window: tuple[int, int] | None = None

    def to_dict(self) -> dict[str, Any]:
        """The ``analysis.windows`` block of report.json (keys in the schema's order)."""
        out: dict[str, Any] = {"count": int(self.count), "samples_used": int(self.samples_used)}
        if self.accel_mean is not None:
            out["accel_mean"] = [float(v) for v in self.accel_mean]
        out.update(static_time_s=float(self.static_time_s), longest_s=float(self.longest_s),
                   samples_total=int(self.samples_total),
                   rejected_implausible=int(self.rejected_implausible))
        if self.clipped:
            out["clipped"] = [dict(c) for c in self.clipped]
        if self.axes:
            out["axes"] = {k: list(v) for k, v in self.axes.items()}
        if self.longest_window is not None:
            out["longest_window"] = [int(v) for v in self.longest_window]
        return out


def as_window_dict(windows: WindowSummary | Mapping[str, Any] | None) -> dict[str, Any]:
    """``windows`` as the report's dict (a mapping is copied as it is)."""
    if windows is None:
        return {}
    if isinstance(windows, WindowSummary):
        return windows.to_dict()
    return dict(windows)
