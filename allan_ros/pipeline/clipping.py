"""Clipped (saturated) samples of a recorded IMU: values pinned at the sensor's full scale.

A sensor driven past its range reports the range's end value again and again: an axis whose
largest (or smallest) value occurs many times, far more often than the next value inward, is
clipped there. Those samples are not the signal (the noise above the limit is cut off: 31 % of
gyro-y samples pinned at +245 dps gave an N 26 % low with status ok), so the offline analysis
treats them like NaN -- each ends its window and never reaches the sums -- and says how many
per axis. The live node has its configured ``gyro_limit`` / ``accel_limit`` for the same job.

Rule (per axis, on the finite values): the extreme value ``v`` is *pinned* when it occurs at
least :data:`MIN_PINNED` times and at least :data:`PINNED_RATIO` times as often as the most
frequent other value within the axis's outer 1 % on that side. Continuous data have each value
once; quantised data have their extremes in thin tails (a count falling toward the edge), so
neither is pinned.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from allan_ros.base.samples import ImuSamples
from allan_ros.report.types import AXES

__all__ = ["CLIP_DROP_FRACTION", "MIN_PINNED", "PINNED_RATIO", "Pinned", "pinned_samples",
           "reject_clipped"]

#: Fewest repeats of an extreme value that can be clipping.
MIN_PINNED = 10
#: How much more often than its neighbours in the tail a clipped extreme occurs.
PINNED_RATIO = 5.0


@dataclass(frozen=True)
class Pinned:
    """One clipped side of one axis: ``column`` index, the pinned ``value``, its ``count``."""

    column: int
    value: float
    count: int


def _side(x: np.ndarray, top: bool) -> tuple[float, int] | None:
    v = float(x.max() if top else x.min())
    at = x == v
    count = int(np.count_nonzero(at))
    if count < MIN_PINNED:
        return None
    rest = x[~at]
    if rest.size == 0:
        return None                    # a constant axis: dead, not clipped (checks.dead_axes)
    edge = np.quantile(rest, 0.99 if top else 0.01)
    tail = rest[rest >= edge] if top else rest[rest <= edge]
    _vals, counts = np.unique(tail, return_counts=True)
    neighbour = int(counts.max()) if counts.size else 0
    return (v, count) if count >= PINNED_RATIO * max(neighbour, 1) else None


def pinned_samples(x: np.ndarray, columns: tuple[int, ...] | None = None
                   ) -> tuple[np.ndarray, list[Pinned]]:
    """Rows of ``x`` (n, c) with a clipped value on any of ``columns`` (default: all), and
    what is clipped where (module docstring for the rule)."""
    arr = np.asarray(x, dtype=np.float64)
    arr = arr.reshape(arr.shape[0], -1)
    mask = np.zeros(arr.shape[0], dtype=bool)
    found: list[Pinned] = []
    for j in (range(arr.shape[1]) if columns is None else columns):
        col = arr[:, j]
        fin = col[np.isfinite(col)]
        if fin.size < 2 * MIN_PINNED:
            continue
        for top in (True, False):
            hit = _side(fin, top)
            if hit is not None:
                found.append(Pinned(j, hit[0], hit[1]))
                mask |= col == hit[0]
    return mask, found


#: Fraction of an axis's samples clipped above which the axis is left out (below it, the
#: clipped samples are, like NaN: a few end their windows, many would leave no window).
CLIP_DROP_FRACTION = 0.01


def reject_clipped(samples: ImuSamples) -> tuple[ImuSamples, list[dict[str, Any]]]:
    """The samples without their clipped data (:func:`pinned_samples` on
    the analysed sensors' channels): an axis clipped on more than :data:`CLIP_DROP_FRACTION` of
    its samples is left out of the analysis (``channels``), fewer clipped rows are set to NaN.
    Returns per clipped axis side ``{'sensor', 'axis', 'value', 'count', 'action'}`` (value in
    the input's units; action 'axis left out' or 'samples left out'). ValueError when no
    axis is left."""
    n = max(len(samples), 1)
    bad = np.zeros(len(samples), dtype=bool)
    drop: set[str] = set()
    said: list[dict[str, Any]] = []
    for sensor in samples.sensors:
        x = getattr(samples, sensor)
        for p in pinned_samples(x, samples.axes_of(sensor))[1]:
            channel = ("g" if sensor == "gyro" else "a") + AXES[p.column]
            whole = p.count / n > CLIP_DROP_FRACTION
            if whole:
                drop.add(channel)
            else:
                bad |= x[:, p.column] == p.value
            said.append({"sensor": sensor, "axis": AXES[p.column], "value": p.value,
                         "count": p.count,
                         "action": "axis left out" if whole else "samples left out"})
    if not said:
        return samples, []
    channels = tuple(c for c in samples.channels if c not in drop)
    sensors = tuple(s for s in samples.sensors if any(c[0] == s[0] for c in channels))
    if not sensors:
        raise ValueError("every axis is clipped (pinned at the full scale): nothing to analyse")
    gyro, accel = samples.gyro.copy(), samples.accel.copy()
    gyro[bad] = np.nan
    accel[bad] = np.nan
    return ImuSamples(samples.t, gyro, accel, samples.frame_id, sensors, channels), said
