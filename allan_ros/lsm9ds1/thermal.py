"""The simulated chip's die temperature and the gyro zero-rate level that follows it.

What the datasheet (ST DocID025715 Rev 2) gives and what it does not:

* the temperature sensor (Table 5): 16 LSB/degC, 0 LSB at 25 degC (typical), refreshed at
  59.5 Hz with the gyro on (50 Hz off), operating range -40 to +85 degC; the simulated
  OUT_TEMP register follows that (quantised at 1/16 degC, clipped to the 12-bit range);
* the zero-rate level's change with temperature: Table 3 has no such row, and sec. 2.6.2
  says only that the zero-rate level "changes very little over temperature and time". The
  simulated slope is therefore a parameter (``gyro_temp_coeff`` [rad/s/K], per axis); the
  driver's default, 1.745e-4 rad/s/K (0.01 dps/K), is an assumed value of the order of a
  consumer MEMS gyro, not an LSM9DS1 figure.

The die temperature is ``T(t) = T0 + warmup (1 - exp(-t / warmup_tau)) + drift t +
cycle sin(2 pi t / cycle_period)`` (t from the start): self-heating after power-up, a slow
drift of the room and an HVAC-like cycle, each optional. The simulated chip applies both in
:class:`~allan_ros.lsm9ds1.sim_physics.SensorPhysics`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["TemperatureProfile"]


@dataclass(frozen=True)
class TemperatureProfile:
    """Die temperature over time (module docstring). ``start_c`` [degC]; ``warmup_c`` [K]
    and ``warmup_tau_s`` [s]; ``drift_c_per_s`` [K/s]; ``cycle_c`` [K] amplitude and
    ``cycle_period_s`` [s]. The result is clipped to the operating range, -40 to +85 degC."""

    start_c: float = 25.0
    warmup_c: float = 0.0
    warmup_tau_s: float = 600.0
    drift_c_per_s: float = 0.0
    cycle_c: float = 0.0
    cycle_period_s: float = 1800.0

    def __post_init__(self) -> None:
        for name in ("start_c", "warmup_c", "drift_c_per_s", "cycle_c"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name} must be finite")
        for name in ("warmup_tau_s", "cycle_period_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be > 0 s, got {v!r}")

    def at(self, t: float | np.ndarray) -> np.ndarray:
        """Temperature [degC] at ``t`` [s since the start]."""
        tt = np.asarray(t, dtype=np.float64)
        temp = (self.start_c + self.drift_c_per_s * tt
                + self.warmup_c * -np.expm1(-np.maximum(tt, 0.0) / self.warmup_tau_s)
                + self.cycle_c * np.sin(2.0 * np.pi * tt / self.cycle_period_s))
        return np.clip(temp, -40.0, 85.0)
