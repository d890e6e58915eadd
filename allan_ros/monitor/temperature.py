"""Gyro bias and white noise against the die temperature, from the blocks of static data.

Each block (:mod:`allan_ros.monitor.blocks`, default 60 s) with a known mean temperature
gives one bias observation (its mean rate) and its Allan sums at the white-test tau. The
blocks are binned by temperature (``bin_c``, default 2 degC, bins on multiples of ``bin_c``):

* per bin: blocks, static hours, the mean bias per axis with its standard error (the scatter
  of the bin's block means over sqrt(blocks); None with one block), and the white noise
  ``N = sqrt(AVAR(tau_w) tau_w)`` per axis from the bin's pooled sums with its chi-square
  interval (the pooled Greenhall EDF, :func:`allan_ros.allan.confidence.chi2_ppf`);
* over all blocks: the bias-temperature slope per axis [rate/K] (what MATLAB's
  ``gyroparams`` calls ``TemperatureBias``), fitted to the *changes* between consecutive
  blocks: ``diff(bias) = c diff(T) + e``, least squares through the origin (a rate ramp R
  would add ``R x block`` to every change and be taken for temperature where the temperature
  only rises: IEEE 952's R is negligible on a MEMS gyro over hours), a two-sided interval
  from the Newey-West (1987) standard error (Bartlett weights,
  ``L = max(1, floor(4 (n/100)^(2/9)))`` lags) and Student's t with n - 1 degrees of freedom.
  The bias wanders between blocks (rate random walk, flicker): a line through the levels
  would take that wander for temperature and its error would be far too small (measured: the
  true slope inside its 95 % interval on 1 axis in 3); its changes are nearly independent
  (the random walk's are white; the block means' white noise makes them MA(1), which the
  Newey-West lags carry). Its coverage is measured by the seeded Monte Carlo of
  ``test/test_monitor.py`` (README Monitoring).

A record without temperature has no such block (:meth:`TemperatureBins.summary` is None).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import special

from allan_ros.allan.confidence import chi2_ppf
from allan_ros.monitor.blocks import BlockStats

__all__ = ["TemperatureBins", "bias_slope"]


def bias_slope(temp_c: np.ndarray, bias: np.ndarray, confidence: float = 0.95
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Slope of ``bias`` (n, c) on ``temp_c`` (n,) per column from consecutive blocks'
    *changes* (module docstring): least squares of ``diff(bias)`` on ``diff(temp_c)`` through
    the origin, Newey-West standard error, two-sided ``confidence`` interval; ``(slope (c,),
    se (c,), interval (c, 2))``, None with fewer than 5 blocks or no temperature change."""
    t = np.asarray(temp_c, dtype=np.float64)
    y = np.asarray(bias, dtype=np.float64)
    if t.size < 5:
        return None
    dx = np.diff(t)
    dy = np.diff(y, axis=0)
    n = dx.size
    sxx = float(dx @ dx)
    if not sxx > 1e-12:
        return None
    slope = (dx @ dy) / sxx
    resid = dy - np.outer(dx, slope)
    u = dx[:, None] * resid                                   # scores (n, c)
    lags = max(1, int(math.floor(4.0 * (n / 100.0) ** (2.0 / 9.0))))
    s = np.einsum("ic,ic->c", u, u)
    for lag in range(1, min(lags, n - 1) + 1):
        w = 1.0 - lag / (lags + 1.0)
        s = s + 2.0 * w * np.einsum("ic,ic->c", u[lag:], u[:-lag])
    se = np.sqrt(np.maximum(s, 0.0) * n / (n - 1)) / sxx
    q = float(special.stdtrit(n - 1, 0.5 + confidence / 2.0))
    return slope, se, np.stack((slope - q * se, slope + q * se), axis=1)


@dataclass
class _Bin:
    blocks: int = 0
    samples: int = 0
    bias: list[np.ndarray] = field(default_factory=list)
    sumsq: np.ndarray | None = None
    count: int = 0
    edf: float = 0.0


class TemperatureBins:
    """Blocks of one sensor binned by temperature (module docstring).

    Parameters
    ----------
    fs : float
        Sample rate [Hz].
    bin_c : float
        Bin width [degC] (default 2).
    sensor : str
        The sensor whose blocks are binned (default ``'gyro'``).
    confidence : float
        Two-sided level of the intervals (default 0.95).
    """

    def __init__(self, fs: float, bin_c: float = 2.0, sensor: str = "gyro",
                 confidence: float = 0.95) -> None:
        if not (math.isfinite(bin_c) and bin_c > 0):
            raise ValueError(f"bin_c must be > 0 degC, got {bin_c!r}")
        self.fs = float(fs)
        self.bin_c = float(bin_c)
        self.sensor = sensor
        self.confidence = float(confidence)
        self.reset()

    def reset(self) -> None:
        """Forget every block."""
        self._bins: dict[int, _Bin] = {}
        self._temps: list[float] = []
        self._bias: list[np.ndarray] = []
        self._m = 0

    def add(self, block: BlockStats) -> None:
        """Bin one block (ignored without a temperature or without this sensor)."""
        sb = block.sensors.get(self.sensor)
        if block.temperature_c is None or sb is None or not sb.n:
            return
        key = int(math.floor(block.temperature_c / self.bin_c))
        b = self._bins.setdefault(key, _Bin())
        b.blocks += 1
        b.samples += sb.n
        b.bias.append(sb.mean)
        if sb.count:
            b.sumsq = sb.sumsq.copy() if b.sumsq is None else b.sumsq + sb.sumsq
            b.count += sb.count
            b.edf += sb.edf
        self._m = sb.m
        self._temps.append(float(block.temperature_c))
        self._bias.append(sb.mean)

    @property
    def blocks(self) -> int:
        return len(self._temps)

    def slope(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """:func:`bias_slope` over every block binned so far."""
        if len(self._temps) < 5:
            return None
        return bias_slope(np.asarray(self._temps), np.vstack(self._bias), self.confidence)

    def summary(self, axes: tuple[str, ...] = ("x", "y", "z")) -> dict[str, Any] | None:
        """The report's ``temperature`` block; None when no block had a temperature."""
        if not self._bins:
            return None
        tau = self._m / self.fs if self._m else math.nan
        rows = []
        a = 1.0 - self.confidence
        for key in sorted(self._bins):
            b = self._bins[key]
            bias = np.vstack(b.bias)
            mean = bias.mean(axis=0)
            se = (bias.std(axis=0, ddof=1) / math.sqrt(b.blocks)).tolist() if b.blocks > 1 \
                else None
            row: dict[str, Any] = {
                "temperature_c": [key * self.bin_c, (key + 1) * self.bin_c],
                "blocks": b.blocks, "static_hours": b.samples / self.fs / 3600.0,
                "bias": mean.tolist(), "bias_se": se}
            if b.sumsq is not None and b.count and b.edf > 0:
                avar = b.sumsq / (2.0 * tau * tau * b.count)
                n2 = avar * tau
                lo = float(chi2_ppf(a / 2.0, b.edf))
                hi = float(chi2_ppf(1.0 - a / 2.0, b.edf))
                row["white_noise"] = np.sqrt(n2).tolist()
                row["white_noise_interval"] = [[math.sqrt(v * b.edf / hi),
                                                math.sqrt(v * b.edf / lo)] for v in n2]
            rows.append(row)
        out: dict[str, Any] = {
            "sensor": self.sensor, "bin_c": self.bin_c, "confidence": self.confidence,
            "blocks": len(self._temps),
            "temperature_range_c": [min(self._temps), max(self._temps)], "bins": rows,
            "bias_slope": None}
        fit = self.slope()
        if fit is not None:
            slope, se, ci = fit
            out["bias_slope"] = {
                "unit": "input units per K", "axes": list(axes[:slope.size]),
                "value": slope.tolist(), "se": se.tolist(), "interval": ci.tolist(),
                "method": "least squares of the changes of block bias on the changes of block "
                          "temperature (through the origin), Newey-West "
                          "standard error, Student t (n - 2)"}
        return out
