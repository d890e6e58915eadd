"""The LSM9DS1 driver's configuration: ODR, ranges, filters, FIFO, timing, fault thresholds,
validated on construction, and the register values and derived numbers (scales, settle
samples, gyro low-pass cutoffs) it implies. DS below is ST DocID025715 Rev 2."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import allan_ros.lsm9ds1.registers as R

__all__ = ["DriverConfig"]


@dataclass(frozen=True)
class DriverConfig:
    """Configuration of the LSM9DS1 (validated on construction; ``ValueError`` if invalid).

    Parameters
    ----------
    odr_hz : float
        Accel+gyro output data rate [Hz]: 14.9, 59.5, 119, 238, 476 or 952 (DS Table 46).
    gyro_range_dps : int
        Gyro full scale: 245, 500 or 2000 dps (DS Table 3, Table 45).
    accel_range_g : int
        Accel full scale: 2, 4, 8 or 16 g (DS Table 3, Table 67).
    mag_enabled : bool
        Configure and read the magnetometer die.
    mag_odr_hz : float
        Magnetometer ODR [Hz]: 0.625 ... 80 (DS Table 111).
    mag_range_gauss : int
        Magnetometer full scale: 4, 8, 12 or 16 gauss (DS Table 114).
    mag_performance : str
        ``'low_power'``, ``'medium'``, ``'high'`` or ``'ultra_high'`` (OM/OMZ, DS Tables
        110/120).
    ag_address, mag_address : int
        7-bit I2C addresses (0x6A/0x6B, 0x1C/0x1E; DS Tables 19/20).
    bandwidth : int
        Gyro BW_G code 0..3 (CTRL_REG1_G bits 1-0); selects the LPF2 cutoff of DS Table 47
        (only in the output path with ``gyro_lpf2``).
    gyro_lpf2 : bool
        Route the gyro output through LPF2 (CTRL_REG2_G OUT_SEL = 10, DS Figure 28).
    accel_bandwidth_hz : int or None
        Accel anti-aliasing bandwidth 408, 211, 105 or 50 Hz (BW_SCAL_ODR = 1), or None for the
        ODR-dependent default (DS Table 67).
    frame_id : str
        Frame id of the published :class:`~allan_ros.base.samples.ImuSamples`.
    burst_samples : int
        FIFO samples per burst transfer (12 bytes each), 1..32. Bursts above 2 samples
        (24 bytes) need an adapter with plain I2C (``i2c_rdwr``) support.
    retries : int
        Attempts per (idempotent) register transfer, >= 1.
    stuck_samples : int
        Identical consecutive raw samples that flag a stuck output (0 disables the check).
    reinit_on_stuck : bool
        Re-initialise the chip when a stuck output is detected.
    stall_timeout_s : float
        No new sample for this long (and at least 20 periods) triggers a re-initialisation.
    stamp_time_constant_s : float
        Final time constant of the stamp PLL [s] (see :mod:`allan_ros.lsm9ds1.drain`).
    reset_wait_s : float
        Wait after the soft reset [s] (10 ms as in the Adafruit/Arduino drivers; the datasheet
        gives no boot time).
    """

    odr_hz: float = 119.0
    gyro_range_dps: int = 245
    accel_range_g: int = 2
    mag_enabled: bool = True
    mag_odr_hz: float = 20.0
    mag_range_gauss: int = 4
    mag_performance: str = "ultra_high"
    ag_address: int = R.AG_ADDRESS_SA0_HIGH
    mag_address: int = R.M_ADDRESS_SA1_HIGH
    bandwidth: int = 0
    gyro_lpf2: bool = False
    accel_bandwidth_hz: int | None = None
    frame_id: str = "imu_link"
    burst_samples: int = 32
    retries: int = 3
    stuck_samples: int = 200
    reinit_on_stuck: bool = True
    stall_timeout_s: float = 0.5
    stamp_time_constant_s: float = 30.0
    reset_wait_s: float = 0.01

    def __post_init__(self) -> None:
        object.__setattr__(self, "odr_hz", R.match_rate(self.odr_hz, R.GYRO_ODR_CODES,
                                                        "odr_hz"))
        object.__setattr__(self, "mag_odr_hz", R.match_rate(self.mag_odr_hz, R.MAG_ODR_CODES,
                                                            "mag_odr_hz"))
        checks: list[tuple[str, object, Any]] = [
            ("gyro_range_dps", self.gyro_range_dps, R.GYRO_FS_CODES),
            ("accel_range_g", self.accel_range_g, R.ACCEL_FS_CODES),
            ("mag_range_gauss", self.mag_range_gauss, R.MAG_FS_CODES),
            ("mag_performance", self.mag_performance, R.MAG_PERFORMANCE_CODES),
            ("ag_address", self.ag_address, R.AG_ADDRESSES),
            ("mag_address", self.mag_address, R.M_ADDRESSES),
            ("bandwidth", self.bandwidth, (0, 1, 2, 3)),
        ]
        if self.accel_bandwidth_hz is not None:
            checks.append(("accel_bandwidth_hz", self.accel_bandwidth_hz, R.ACCEL_BW_CODES))
        for name, value, allowed in checks:
            if isinstance(value, bool) or value not in allowed:  # type: ignore[operator]
                shown = sorted(allowed) if not isinstance(allowed, dict) else list(allowed)
                vals = ", ".join(f"0x{v:02X}" if "address" in name else str(v) for v in shown)
                raise ValueError(f"{name} must be one of {vals}; got {value!r}")
        if not (1 <= int(self.burst_samples) <= R.FIFO_DEPTH):
            raise ValueError(f"burst_samples must be in 1..32, got {self.burst_samples!r}")
        if int(self.retries) < 1:
            raise ValueError(f"retries must be >= 1, got {self.retries!r}")
        if int(self.stuck_samples) < 0 or int(self.stuck_samples) == 1:
            raise ValueError(f"stuck_samples must be 0 (off) or >= 2, got {self.stuck_samples!r}")
        for name in ("stall_timeout_s", "stamp_time_constant_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be > 0 seconds, got {v!r}")
        if not (math.isfinite(self.reset_wait_s) and self.reset_wait_s >= 0):
            raise ValueError(f"reset_wait_s must be >= 0 seconds, got {self.reset_wait_s!r}")

    # -- derived values
    @property
    def gyro_cutoffs_hz(self) -> tuple[float, ...]:
        """The gyro output's low-pass cutoffs [Hz] in this configuration (DS Tables 46/47:
        LPF1 of the ODR, then LPF2 of BW_G with ``gyro_lpf2``)."""
        return R.gyro_cutoffs_hz(self.odr_hz, self.bandwidth, self.gyro_lpf2)

    @property
    def gyro_scale(self) -> float:
        """Gyro scale [(rad/s)/LSB] (DS Table 3)."""
        return R.gyro_scale_rad_s(self.gyro_range_dps)

    @property
    def accel_scale(self) -> float:
        """Accel scale [(m/s^2)/LSB] (DS Table 3, mg times standard gravity)."""
        return R.accel_scale_m_s2(self.accel_range_g)

    @property
    def mag_scale(self) -> float:
        """Magnetometer scale [tesla/LSB] (DS Table 3)."""
        return R.mag_scale_tesla(self.mag_range_gauss)

    def register_values(self) -> dict[str, int]:
        """The configuration register bytes :meth:`LSM9DS1Driver.initialize` writes."""
        odr_code = R.GYRO_ODR_CODES[self.odr_hz]
        xl = (odr_code << 5) | (R.ACCEL_FS_CODES[self.accel_range_g] << 3)
        if self.accel_bandwidth_hz is not None:
            xl |= R.CTRL_REG6_XL_BW_SCAL_ODR | R.ACCEL_BW_CODES[self.accel_bandwidth_hz]
        om = R.MAG_PERFORMANCE_CODES[self.mag_performance]
        return {
            "CTRL_REG8": R.CTRL_REG8_BDU | R.CTRL_REG8_IF_ADD_INC,
            "CTRL_REG4": R.CTRL_REG4_XYZ_G,
            "CTRL_REG5_XL": R.CTRL_REG5_XL_XYZ,
            "CTRL_REG2_G": R.OUT_SEL_LPF2 if self.gyro_lpf2 else R.OUT_SEL_LPF1,
            "CTRL_REG3_G": 0x00,
            "CTRL_REG6_XL": xl,
            "CTRL_REG7_XL": 0x00,
            "CTRL_REG1_G": (odr_code << 5) | (R.GYRO_FS_CODES[self.gyro_range_dps] << 3)
            | self.bandwidth,
            "CTRL_REG9": R.CTRL_REG9_FIFO_EN,
            "FIFO_CTRL": R.FMODE_CONTINUOUS << 5,
            "CTRL_REG1_M": R.CTRL_REG1_M_TEMP_COMP | (om << 5)
            | (R.MAG_ODR_CODES[self.mag_odr_hz] << 2),
            "CTRL_REG2_M": R.MAG_FS_CODES[self.mag_range_gauss] << 5,
            "CTRL_REG4_M": om << 2,
            "CTRL_REG5_M": R.CTRL_REG5_M_BDU,
            "CTRL_REG3_M": R.MD_CONTINUOUS,
        }

    def settle_samples(self) -> int:
        """Samples discarded after (re)initialisation: the turn-on samples of DS Tables 11
        and 12 and at least the first FIFO sample (DS §3.5)."""
        gyro = R.GYRO_TURN_ON_SAMPLES[self.odr_hz][1 if self.gyro_lpf2 else 0]
        if self.accel_bandwidth_hz is None:  # BW_SCAL_ODR = 0 (DS Table 67)
            bw = {952.0: 408, 476.0: 211, 238.0: 105, 119.0: 50}.get(self.odr_hz, 408)
        else:
            bw = self.accel_bandwidth_hz
        col = {408: 0, 211: 1, 105: 2, 50: 3}[bw]
        accel = R.ACCEL_TURN_ON_SAMPLES[self.odr_hz][col]
        return max(1, gyro, accel)
