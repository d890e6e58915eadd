"""LSM9DS1 9-axis IMU: register map, bus, simulated chip and driver logic (no ROS imports).

- :mod:`~allan_ros.lsm9ds1.registers`: register map, codes and scales (ST DocID025715 Rev 2).
- :mod:`~allan_ros.lsm9ds1.bus`: the :class:`Bus` protocol and :class:`SMBus2Bus` (Linux I2C
  through ``smbus2``, imported lazily).
- :mod:`~allan_ros.lsm9ds1.sim`: :class:`SimulatedLSM9DS1`, a register-level model of the chip.
- :mod:`~allan_ros.lsm9ds1.sim_physics`: :class:`SensorPhysics`, its base: what the simulated
  chip senses and when (time, sample grids, noise, temperature, gyro low-pass).
- :mod:`~allan_ros.lsm9ds1.thermal`: :class:`TemperatureProfile`, the simulated die
  temperature (the gyro zero-rate level follows it).
- :mod:`~allan_ros.lsm9ds1.config`: :class:`DriverConfig`, validated, with the register values
  and derived numbers it implies.
- :mod:`~allan_ros.lsm9ds1.driver`: :class:`LSM9DS1Driver` with :class:`DriverReading` and
  :class:`DriverCounters` (init, reading, scaling, fault handling).
- :mod:`~allan_ros.lsm9ds1.drain`: the driver's FIFO drain (bursts, the stuck-output check,
  :class:`SampleClock`: the stamp PLL).
"""

from __future__ import annotations

from allan_ros.lsm9ds1.bus import Bus, CountingBus, SMBus2Bus
from allan_ros.lsm9ds1.config import DriverConfig
from allan_ros.lsm9ds1.driver import (
    BusError,
    DeviceNotFoundError,
    DriverCounters,
    DriverReading,
    LSM9DS1Driver,
    LSM9DS1Error,
)
from allan_ros.lsm9ds1.sim import SimulatedLSM9DS1

__all__ = [
    "Bus",
    "BusError",
    "CountingBus",
    "DeviceNotFoundError",
    "DriverConfig",
    "DriverCounters",
    "DriverReading",
    "LSM9DS1Driver",
    "LSM9DS1Error",
    "SMBus2Bus",
    "SimulatedLSM9DS1",
]
