"""LSM9DS1 driver logic: initialisation, reading, SI scaling, fault handling.

No ROS here: the ROS node wraps :class:`LSM9DS1Driver`, calling :meth:`LSM9DS1Driver.read`
from a timer and publishing :attr:`DriverReading.imu` (REP-103 SI units) and the magnetometer,
temperature and counters. DS below is ST DocID025715 Rev 2 (November 2014). The FIFO drain
itself (the bursts, the stuck-output check and the stamps with their PLL) is in
:mod:`allan_ros.lsm9ds1.drain`.
"""

from __future__ import annotations

import errno
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, fields

import numpy as np

import allan_ros.lsm9ds1.registers as R
from allan_ros.base.samples import ImuSamples
from allan_ros.lsm9ds1.bus import Bus
from allan_ros.lsm9ds1.config import DriverConfig
from allan_ros.lsm9ds1.drain import SampleClock, StuckCheck, read_fifo


class LSM9DS1Error(Exception):
    """Base class of the driver's errors."""


class BusError(LSM9DS1Error):
    """A register transfer failed (after the retries), or the chip's state is inconsistent.

    Attributes
    ----------
    address, register : int or None
        7-bit I2C address and register of the failing transfer.
    """

    def __init__(self, message: str, *, address: int | None = None,
                 register: int | None = None) -> None:
        super().__init__(message)
        self.address = address
        self.register = register


class DeviceNotFoundError(LSM9DS1Error):
    """No LSM9DS1 die answered at ``address`` with the expected WHO_AM_I value.

    Attributes
    ----------
    address : int
        7-bit I2C address probed.
    value : int or None
        The WHO_AM_I value read (None if the read itself failed).
    expected : int
        The expected identity (0x68 accel/gyro, 0x3D magnetometer; DS §7.11, §8.4).
    die : str
        ``'accelerometer/gyroscope'`` or ``'magnetometer'``.
    """

    def __init__(self, die: str, address: int, value: int | None, expected: int,
                 detail: str = "") -> None:
        self.die = die
        self.address = address
        self.value = value
        self.expected = expected
        if value is None:
            msg = (f"no LSM9DS1 {die} answered at I2C address 0x{address:02X} (reading WHO_AM_I "
                   f"0x{R.WHO_AM_I:02X} failed: {detail}); check the wiring, the bus number and "
                   f"the address pin (SDO_A/G: 0x6A/0x6B, SDO_M: 0x1C/0x1E)")
        else:
            msg = (f"no LSM9DS1 {die} at I2C address 0x{address:02X}: WHO_AM_I (register "
                   f"0x{R.WHO_AM_I:02X}) read 0x{value:02X}, expected 0x{expected:02X}")
        super().__init__(msg)


@dataclass(frozen=True)
class DriverCounters:
    """Cumulative driver counters since construction (a snapshot).

    Attributes
    ----------
    reads : int
        :meth:`LSM9DS1Driver.read` calls that returned a reading.
    samples : int
        IMU samples returned.
    fifo_overruns : int
        Reads that found FIFO_SRC.OVRN set (samples were overwritten in the chip), from
        the stream's first sample on.
    samples_lost : int
        Samples estimated lost (overruns, failed bursts) from the gap in the sample clock.
    bus_errors : int
        Failed transfers (``OSError`` or short read), including the ones retried.
    samples_dropped : int
        Samples of FIFO bursts that failed or came back short: discarded, never returned.
    samples_discarded : int
        Turn-on samples discarded after each (re)initialisation (DS Tables 11/12, §3.5).
    samples_stuck : int
        Samples discarded because the output was stuck.
    stuck_events : int
        Times a stuck output was detected.
    stalls : int
        Times no sample arrived within the stall timeout.
    reinits : int
        Re-initialisations after the first successful initialisation.
    mag_samples : int
        Magnetometer samples returned.
    mag_overruns : int
        Magnetometer samples overwritten before they were read (STATUS_REG_M.ZYXOR).
    """

    reads: int = 0
    samples: int = 0
    fifo_overruns: int = 0
    samples_lost: int = 0
    bus_errors: int = 0
    samples_dropped: int = 0
    samples_discarded: int = 0
    samples_stuck: int = 0
    stuck_events: int = 0
    stalls: int = 0
    reinits: int = 0
    mag_samples: int = 0
    mag_overruns: int = 0

    def as_dict(self) -> dict[str, int]:
        """The counters as a plain dict (for diagnostics)."""
        return {f.name: int(getattr(self, f.name)) for f in fields(self)}


@dataclass(frozen=True)
class DriverReading:
    """What one :meth:`LSM9DS1Driver.read` returns.

    Attributes
    ----------
    imu : ImuSamples
        New accel/gyro samples: ``t`` [s, the driver clock], ``gyro`` [rad/s], ``accel``
        [m/s^2], in the accel/gyro frame of DS Figure 1.
    mag_t : ndarray, shape (k,)
        Magnetometer sample times [s] (k is 0 or 1 per read).
    mag : ndarray, shape (k, 3)
        Magnetic field [tesla], rotated into the accel/gyro frame (``registers.MAG_TO_AG``).
    temperature_c : float
        Die temperature [degC] (``25 + raw/16``, DS Table 5; the offset is uncertain), NaN if
        it could not be read.
    read_time : float
        Driver-clock time of the FIFO_SRC read [s].
    overrun : bool
        FIFO_SRC.OVRN was set (samples were lost in the chip).
    stuck : bool
        The output is currently flagged stuck (its samples are discarded).
    reinitialized : bool
        This call (re)initialised the chip.
    counters : DriverCounters
        Snapshot of the counters after this read.
    """

    imu: ImuSamples
    mag_t: np.ndarray
    mag: np.ndarray
    temperature_c: float
    read_time: float
    overrun: bool
    stuck: bool
    reinitialized: bool
    counters: DriverCounters = field(default_factory=DriverCounters)


class LSM9DS1Driver:
    """The LSM9DS1 accel/gyro/magnetometer over a register :class:`~allan_ros.lsm9ds1.bus.Bus`.

    Parameters
    ----------
    bus : Bus
        :class:`~allan_ros.lsm9ds1.bus.SMBus2Bus` or
        :class:`~allan_ros.lsm9ds1.sim.SimulatedLSM9DS1`.
    config : DriverConfig or None
        Chip configuration (defaults: 119 Hz, 245 dps, 2 g, magnetometer at 20 Hz).
    clock : callable
        Returns the time [s] used for the stamps (default ``time.time``; a ROS node passes
        its clock, the simulator its ``time``).
    sleep : callable
        ``sleep(seconds)`` used during the reset (default ``time.sleep``; with a clockless
        simulator pass ``sim.advance``).

    Notes
    -----
    :meth:`read` initialises the chip first if needed (first call, or after a fault), so a node
    may simply call it from a timer. It raises :class:`BusError` when it cannot even read the
    FIFO state (the next call re-initialises) and :class:`DeviceNotFoundError` /
    :class:`BusError` when the (re)initialisation fails; both derive from
    :class:`LSM9DS1Error`. Samples read during a fault are never returned.
    """

    def __init__(self, bus: Bus, config: DriverConfig | None = None, *,
                 clock: Callable[[], float] = time.time,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        if not (hasattr(bus, "read") and hasattr(bus, "write")):
            raise ValueError("bus must provide read(addr, reg, n) and write(addr, reg, data)")
        self._bus = bus
        self._cfg = config if config is not None else DriverConfig()
        self._clock = clock
        self._sleep = sleep
        self._c: dict[str, int] = DriverCounters().as_dict()
        self._retries = int(self._cfg.retries)   # per transfer (start() raises it for a while)
        self._initialized_once = False
        self._needs_init = True
        self._stamps = SampleClock(self._cfg)
        # sample bookkeeping
        self._discard = 0
        self._stuck_check = StuckCheck(self._cfg.stuck_samples)
        self._last_sample_time = math.nan
        self._last_mag_t = -math.inf
        self._ovrn_open = False

    # ------------------------------------------------------------------ properties
    @property
    def config(self) -> DriverConfig:
        """The configuration."""
        return self._cfg

    @property
    def counters(self) -> DriverCounters:
        """Snapshot of the counters."""
        return DriverCounters(**self._c)

    @property
    def initialized(self) -> bool:
        """True when the chip is configured and no fault asks for a re-initialisation."""
        return not self._needs_init

    @property
    def rate_estimate_hz(self) -> float:
        """The sample rate learnt by the stamp PLL [Hz] (nominal ODR before the first read)."""
        return 1.0 / self._stamps.period

    # ------------------------------------------------------------------ transfers
    def _read(self, addr: int, reg: int, n: int) -> bytes:
        last: Exception | None = None
        for _ in range(self._retries):
            try:
                data = bytes(self._bus.read(addr, reg, n))
            except OSError as exc:
                self._c["bus_errors"] += 1
                last = exc
                continue
            if len(data) != n:
                self._c["bus_errors"] += 1
                last = OSError(errno.EIO, f"short read: {len(data)} of {n} bytes")
                continue
            return data
        raise BusError(f"I2C read of {n} byte(s) from register 0x{reg & 0x7F:02X} at address "
                       f"0x{addr:02X} failed after {self._retries} attempt(s): {last}",
                       address=addr, register=reg & 0x7F) from last

    def _write(self, addr: int, reg: int, value: int) -> None:
        last: Exception | None = None
        for _ in range(self._retries):
            try:
                self._bus.write(addr, reg, bytes([value & 0xFF]))
                return
            except OSError as exc:
                self._c["bus_errors"] += 1
                last = exc
        raise BusError(f"I2C write of 0x{value:02X} to register 0x{reg:02X} at address "
                       f"0x{addr:02X} failed after {self._retries} attempt(s): {last}",
                       address=addr, register=reg) from last

    def _who_am_i(self, addr: int, expected: int, die: str) -> None:
        try:
            value = self._read(addr, R.WHO_AM_I, 1)[0]
        except BusError as exc:
            raise DeviceNotFoundError(die, addr, None, expected, str(exc.__cause__)) from exc
        if value != expected:
            raise DeviceNotFoundError(die, addr, value, expected)

    # ------------------------------------------------------------------ initialisation
    def start(self, timeout_s: float = 5.0) -> int:
        """:meth:`initialize`, retried with exponential back-off (50 ms doubling to 1 s) for up
        to ``timeout_s`` [s] of the driver's clock, so a flaky bus at power-up is ridden through
        as the running driver rides through it. Each new attempt also doubles the retries per
        transfer (``retries``, 2x, 4x, ... up to 32), since one lost transfer out of the ~30 of
        the sequence restarts it: with half of the transfers failing, the third attempt succeeds
        99 % of the time. A die that answers with the wrong WHO_AM_I is not an LSM9DS1: that
        fails at once (nothing is written to it).

        Returns
        -------
        int
            The number of attempts it took (1 when the first succeeded).

        Raises
        ------
        DeviceNotFoundError, BusError
            The last failure, once ``timeout_s`` has passed without a successful start.
        """
        if not (math.isfinite(timeout_s) and timeout_s >= 0):
            raise ValueError(f"timeout_s must be finite and >= 0, got {timeout_s!r}")
        t_end = self._clock() + float(timeout_s)
        wait = 0.05
        attempts = 0
        base = int(self._cfg.retries)
        try:
            while True:
                attempts += 1
                self._retries = min(max(base, 32), base << min(attempts - 1, 5))
                try:
                    self.initialize()
                    return attempts
                except DeviceNotFoundError as exc:
                    if exc.value is not None:
                        raise
                    if self._clock() + wait > t_end:
                        raise
                except BusError:
                    if self._clock() + wait > t_end:
                        raise
                self._sleep(wait)
                wait = min(2.0 * wait, 1.0)
        finally:
            self._retries = base

    def initialize(self) -> None:
        """Reset and configure the chip (see :meth:`DriverConfig.register_values`).

        Sequence: WHO_AM_I of both dies (nothing is written to a device that is not an
        LSM9DS1); soft reset (CTRL_REG8 = 0x05 SW_RESET | IF_ADD_INC, DS §7.26;
        CTRL_REG2_M = 0x0C REBOOT | SOFT_RST, DS §8.6), wait, WHO_AM_I again; CTRL_REG8 =
        BDU | IF_ADD_INC; FIFO to Bypass (resets it, DS §3.5.1) and disabled; axes enabled;
        gyro filter path; CTRL_REG6_XL (accel FS/bandwidth) *before* CTRL_REG1_G (ODR, gyro FS,
        BW_G), because writing CTRL_REG6_XL alone runs the accelerometer only (DS §3.1);
        magnetometer ODR/performance/scale/BDU, then continuous mode (DS §8.5-8.9); finally
        FIFO_EN and Continuous mode (DS §3.5.3), and a read-back check.

        Raises
        ------
        DeviceNotFoundError
            A die does not answer or has the wrong WHO_AM_I.
        BusError
            A transfer failed after the retries, or a register did not read back.
        """
        cfg = self._cfg
        ag, m = cfg.ag_address, cfg.mag_address
        self._needs_init = True
        self._who_am_i(ag, R.WHO_AM_I_AG_VALUE, "accelerometer/gyroscope")
        if cfg.mag_enabled:
            self._who_am_i(m, R.WHO_AM_I_M_VALUE, "magnetometer")
        self._write(ag, R.CTRL_REG8, R.CTRL_REG8_SW_RESET | R.CTRL_REG8_IF_ADD_INC)
        if cfg.mag_enabled:
            self._write(m, R.CTRL_REG2_M, R.CTRL_REG2_M_REBOOT | R.CTRL_REG2_M_SOFT_RST)
        self._sleep(cfg.reset_wait_s)
        for _ in range(10):  # SW_RESET clears itself after the boot (DS §7.26)
            if not self._read(ag, R.CTRL_REG8, 1)[0] & R.CTRL_REG8_SW_RESET:
                break
            self._sleep(cfg.reset_wait_s)
        else:
            raise BusError(f"LSM9DS1 at 0x{ag:02X} did not finish its soft reset",
                           address=ag, register=R.CTRL_REG8)
        self._who_am_i(ag, R.WHO_AM_I_AG_VALUE, "accelerometer/gyroscope")
        v = cfg.register_values()
        ag_sequence = [
            (R.CTRL_REG8, v["CTRL_REG8"]),
            (R.FIFO_CTRL, R.FMODE_BYPASS << 5),
            (R.CTRL_REG9, 0x00),
            (R.CTRL_REG4, v["CTRL_REG4"]),
            (R.CTRL_REG5_XL, v["CTRL_REG5_XL"]),
            (R.CTRL_REG2_G, v["CTRL_REG2_G"]),
            (R.CTRL_REG3_G, v["CTRL_REG3_G"]),
            (R.CTRL_REG6_XL, v["CTRL_REG6_XL"]),
            (R.CTRL_REG7_XL, v["CTRL_REG7_XL"]),
            (R.CTRL_REG1_G, v["CTRL_REG1_G"]),
        ]
        for reg, val in ag_sequence:
            self._write(ag, reg, val)
        if cfg.mag_enabled:
            for reg in (R.CTRL_REG1_M, R.CTRL_REG2_M, R.CTRL_REG4_M, R.CTRL_REG5_M,
                        R.CTRL_REG3_M):
                name = {R.CTRL_REG1_M: "CTRL_REG1_M", R.CTRL_REG2_M: "CTRL_REG2_M",
                        R.CTRL_REG4_M: "CTRL_REG4_M", R.CTRL_REG5_M: "CTRL_REG5_M",
                        R.CTRL_REG3_M: "CTRL_REG3_M"}[reg]
                self._write(m, reg, v[name])
        self._write(ag, R.CTRL_REG9, v["CTRL_REG9"])
        self._write(ag, R.FIFO_CTRL, v["FIFO_CTRL"])
        # read-back check of the registers that matter most
        checks = [(ag, R.CTRL_REG1_G, v["CTRL_REG1_G"]), (ag, R.CTRL_REG6_XL, v["CTRL_REG6_XL"]),
                  (ag, R.CTRL_REG8, v["CTRL_REG8"]), (ag, R.CTRL_REG9, v["CTRL_REG9"]),
                  (ag, R.FIFO_CTRL, v["FIFO_CTRL"])]
        if cfg.mag_enabled:
            checks += [(m, R.CTRL_REG1_M, v["CTRL_REG1_M"]), (m, R.CTRL_REG2_M, v["CTRL_REG2_M"]),
                       (m, R.CTRL_REG3_M, v["CTRL_REG3_M"])]
        for addr, reg, want in checks:
            got = self._read(addr, reg, 1)[0]
            if got != want:
                raise BusError(f"register 0x{reg:02X} at address 0x{addr:02X} reads back "
                               f"0x{got:02X}, wrote 0x{want:02X}", address=addr, register=reg)
        if self._initialized_once:
            self._c["reinits"] += 1
        self._initialized_once = True
        self._needs_init = False
        self._discard = cfg.settle_samples()
        self._stamps.restart()
        self._last_sample_time = self._clock()

    def reinitialize(self) -> None:
        """Re-initialise now (after a fault); keeps the counters and the learnt sample rate."""
        self._needs_init = True
        self.initialize()

    # ------------------------------------------------------------------ reading
    def read(self) -> DriverReading:
        """Drain the FIFO and return the new samples in SI units with smoothed stamps.

        Returns
        -------
        DriverReading

        Raises
        ------
        BusError
            FIFO_SRC could not be read (the next call re-initialises), or re-init failed.
        DeviceNotFoundError
            Re-initialisation found no LSM9DS1.
        """
        cfg = self._cfg
        reinit = False
        if self._needs_init:
            self.initialize()
            reinit = True
        t_a = self._clock()
        try:
            ctrl, src = self._read(cfg.ag_address, R.FIFO_CTRL, 2)
        except BusError:
            self._needs_init = True
            raise
        t_read = 0.5 * (t_a + self._clock())
        if ctrl != cfg.register_values()["FIFO_CTRL"]:
            # FIFO_CTRL resets to 0 (Bypass): the chip was reset or lost its configuration
            self.initialize()
            return self._reading(self._empty(), t_read, math.nan, False, True)
        count = min(src & R.FIFO_SRC_FSS_MASK, R.FIFO_DEPTH)
        overrun = bool(src & R.FIFO_SRC_OVRN)
        if overrun:
            # one event per overrun: OVRN stays set until a sample is read (DS §3.5.3). Before
            # the stream's first sample nothing was lost (the node's first timer tick may come
            # after the FIFO filled up): the stream starts at the first read
            if not self._ovrn_open and self._stamps.started:
                self._c["fifo_overruns"] += 1
            self._stamps.mark_gap()

        raw, remaining, failed = read_fifo(self._bus, cfg.ag_address, count, cfg.burst_samples)
        fault = failed > 0
        if fault:
            self._c["bus_errors"] += 1
            self._c["samples_dropped"] += failed
        m = raw.shape[0]
        self._ovrn_open = overrun and m == 0

        if m:
            t, lost = self._stamps.stamp(m, t_read, behind=remaining, update=not fault)
            self._c["samples_lost"] += lost
            self._last_sample_time = t_read
        else:
            t = np.empty(0)
            self._check_stall(t_read)
        if fault:
            self._stamps.mark_gap(t_read)

        keep = np.ones(m, dtype=bool)
        if self._discard and m:
            n_disc = min(self._discard, m)
            keep[:n_disc] = False
            self._discard -= n_disc
            self._c["samples_discarded"] += n_disc
        stuck_mask, stuck_event = self._stuck_check.check(raw)
        if stuck_event:
            self._c["stuck_events"] += 1
            if cfg.reinit_on_stuck:
                self._needs_init = True
        n_stuck = int(np.count_nonzero(stuck_mask & keep))
        self._c["samples_stuck"] += n_stuck
        keep &= ~stuck_mask

        gyro = raw[keep, :3].astype(np.float64) * cfg.gyro_scale
        accel = raw[keep, 3:].astype(np.float64) * cfg.accel_scale
        imu = ImuSamples(t[keep], gyro, accel, cfg.frame_id)
        self._c["samples"] += len(imu)

        temp = self._read_temperature()
        mag_t, mag = self._read_mag(t_read)
        return self._reading(imu, t_read, temp, overrun, reinit, mag_t, mag)

    # ------------------------------------------------------------------ pieces of read()
    def _empty(self) -> ImuSamples:
        return ImuSamples.empty(self._cfg.frame_id)

    def _reading(self, imu: ImuSamples, t_read: float, temp: float, overrun: bool,
                 reinit: bool, mag_t: np.ndarray | None = None,
                 mag: np.ndarray | None = None) -> DriverReading:
        self._c["reads"] += 1
        return DriverReading(
            imu=imu,
            mag_t=np.empty(0) if mag_t is None else mag_t,
            mag=np.empty((0, 3)) if mag is None else mag,
            temperature_c=temp, read_time=t_read, overrun=overrun, stuck=self._stuck_check.stuck,
            reinitialized=reinit, counters=self.counters)

    def _check_stall(self, t_read: float) -> None:
        idle = t_read - self._last_sample_time
        if idle > max(self._cfg.stall_timeout_s, 20.0 * self._stamps.period):
            self._c["stalls"] += 1
            self._needs_init = True
            self._last_sample_time = t_read

    def _read_temperature(self) -> float:
        try:
            lo, hi = self._read(self._cfg.ag_address, R.OUT_TEMP_L, 2)
        except BusError:
            self._needs_init = True
            return math.nan
        raw = int.from_bytes(bytes([lo, hi]), "little", signed=True)
        return R.temperature_from_raw(raw)

    def _read_mag(self, t_read: float) -> tuple[np.ndarray, np.ndarray]:
        cfg = self._cfg
        if not cfg.mag_enabled:
            return np.empty(0), np.empty((0, 3))
        try:  # STATUS_REG_M then OUT_X_L_M..OUT_Z_H_M; MSB of SUB = auto-increment (DS §5.1.1)
            data = self._read(cfg.mag_address, R.STATUS_REG_M | R.M_AUTO_INCREMENT, 7)
        except BusError:
            self._needs_init = True
            return np.empty(0), np.empty((0, 3))
        status = data[0]
        if not status & R.STATUS_M_ZYXDA:
            return np.empty(0), np.empty((0, 3))
        if status & R.STATUS_M_ZYXOR:
            self._c["mag_overruns"] += 1
        raw = np.frombuffer(data[1:], dtype="<i2").astype(np.float64)
        b = R.MAG_TO_AG @ (raw * cfg.mag_scale)
        t = max(t_read - 0.5 / cfg.mag_odr_hz, self._last_mag_t + 1e-6)
        self._last_mag_t = t
        self._c["mag_samples"] += 1
        return np.array([t]), b.reshape(1, 3)
