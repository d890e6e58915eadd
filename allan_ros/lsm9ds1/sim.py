"""A register-level model of the LSM9DS1 that behaves as a :class:`~allan_ros.lsm9ds1.bus.Bus`.

:class:`SimulatedLSM9DS1` answers on the accel/gyro address and the magnetometer address with
the registers, reset values, address auto-increment, burst wrap-around and the 32-slot FIFO of
the chip (DS = ST DocID025715 Rev 2). It produces samples on its own sample grid in simulated
time (either a ``clock`` callable, e.g. ``time.monotonic`` for a real-time demo, or explicit
:meth:`SimulatedLSM9DS1.advance` calls, as fast as the host can go), quantised to int16 with the
configured sensitivity and clipped at the int16 output range. Noise is IEEE 952 noise from
:class:`allan_ros.model.synth.NoiseGenerator`, in physical units.

Modelled chip behaviour
-----------------------
- Registers and defaults of DS Tables 21/22; writes to read-only or reserved addresses are
  ignored and logged in :attr:`SimulatedLSM9DS1.illegal_writes`.
- Operating modes (DS §3.1, Figure 5): writing CTRL_REG6_XL with ODR_XL != 0 runs the
  accelerometer alone (gyro powered down); writing CTRL_REG1_G with ODR_G != 0 runs both at the
  gyro ODR. So the order of the init writes matters, as on the chip.
- AG auto-increment follows CTRL_REG8.IF_ADD_INC; a burst from OUT_X_G runs through OUT_Z_G,
  jumps to OUT_X_XL and wraps from OUT_Z_XL back to OUT_X_G (DS §3.3, Figure 7; accel-only:
  back to OUT_X_XL, Figure 6). Reading OUT_Z_H_XL (2Dh) completes a sample and pops the FIFO.
- Magnetometer auto-increment only with the MSB of the sub-address set (DS §5.1.1).
- FIFO (DS §3.5): enabled by CTRL_REG9.FIFO_EN; Bypass (FMODE 000) keeps it empty and resets
  it; FIFO mode (001) stops when full; Continuous (110, and the triggered modes, simplified)
  overwrites the oldest slot and sets FIFO_SRC.OVRN, which clears once a sample is read.
- CTRL_REG8.SW_RESET and CTRL_REG2_M.SOFT_RST restore the default registers at once (the
  datasheet gives no boot time).

The sensor physics under the registers (simulated time, the sample grids, the noise, the gyro
low-pass, the die temperature and the gyro bias that follows it, a knock) is the base class,
:class:`~allan_ros.lsm9ds1.sim_physics.SensorPhysics`.

Fault injection (see the methods): NACK / I/O errors raised as ``OSError(EREMOTEIO)`` as
``smbus2`` does, optionally after part of the transfer took effect; a wrong WHO_AM_I; a forced
FIFO overrun that loses samples; a stuck output that repeats one sample; a chip reset.
"""

from __future__ import annotations

import errno
import os
from collections import deque
from collections.abc import Callable, Sequence

import numpy as np

import allan_ros.lsm9ds1.registers as R
from allan_ros.lsm9ds1.sim_ahead import quantize as _quantize
from allan_ros.lsm9ds1.sim_physics import SensorPhysics


def _bus_error() -> OSError:
    return OSError(errno.EREMOTEIO, os.strerror(errno.EREMOTEIO))


class SimulatedLSM9DS1(SensorPhysics):
    """Simulated LSM9DS1 (accel/gyro die + magnetometer die) implementing the ``Bus`` protocol.

    This class holds the registers, the FIFO, the bus and the faults; its base class
    :class:`~allan_ros.lsm9ds1.sim_physics.SensorPhysics` the sensor side, and its parameters
    and attributes (time, the true state, noise, temperature, the seed) are documented there.

    Parameters
    ----------
    ag_address, mag_address : int
        7-bit I2C addresses (DS Tables 19/20).
    mag_present : bool
        Whether the magnetometer die answers at all.
    record_times : bool
        Keep the true time and the 12 raw bytes of every sample read out of the FIFO in
        :attr:`popped_times` and :attr:`popped_rows` (for tests).

    Attributes
    ----------
    nack_probability : float
        Probability that any transfer fails with ``OSError``.
    partial_probability : float
        Probability that a failing transfer already took effect in part (bytes clocked out).
    write_log : list of (addr, reg, value)
        Every byte written (legal or not), in order.
    illegal_writes : list of (addr, reg, value)
        Writes to read-only or reserved registers (ignored by the chip model).
    transfers : int
        Number of bus transactions attempted.
    """

    def __init__(
        self,
        *,
        clock: Callable[[], float] | None = None,
        start_time: float = 0.0,
        ag_address: int = R.AG_ADDRESS_SA0_HIGH,
        mag_address: int = R.M_ADDRESS_SA1_HIGH,
        mag_present: bool = True,
        odr_error: float = 0.0,
        gyro_noise: object | None = None,
        accel_noise: object | None = None,
        mag_noise: float = 0.0,
        true_gyro: Sequence[float] = (0.0, 0.0, 0.0),
        true_accel: Sequence[float] = (0.0, 0.0, R.STANDARD_GRAVITY),
        mag_field: Sequence[float] = (22e-6, 0.0, -42e-6),
        temperature_c: float = 25.0,
        temperature_drift_c_per_s: float = 0.0,
        seed: int | None = None,
        record_times: bool = False,
    ) -> None:
        if ag_address not in range(0x80) or mag_address not in range(0x80):
            raise ValueError("I2C addresses must be 7-bit (0x00..0x7F)")
        if ag_address == mag_address:
            raise ValueError("the accel/gyro and magnetometer addresses must differ")
        super().__init__(
            clock=clock, start_time=start_time, odr_error=odr_error, gyro_noise=gyro_noise,
            accel_noise=accel_noise, mag_noise=mag_noise, true_gyro=true_gyro,
            true_accel=true_accel, mag_field=mag_field, temperature_c=temperature_c,
            temperature_drift_c_per_s=temperature_drift_c_per_s, seed=seed)
        self.ag_address = int(ag_address)
        self.mag_address = int(mag_address)
        self.mag_present = bool(mag_present)
        self.record_times = bool(record_times)
        self.popped_times: list[float] = []
        self.popped_rows: list[bytes] = []

        # faults
        self.nack_probability = 0.0
        self.partial_probability = 0.0
        self._fail_next = 0
        self._fail_partial = False
        self._who_am_i: dict[int, int] = {}
        self._stuck = False
        self._stuck_row: bytes | None = None

        self.write_log: list[tuple[int, int, int]] = []
        self.illegal_writes: list[tuple[int, int, int]] = []
        self.transfers = 0
        self.samples_produced = 0
        self.chip_resets = 0
        self._reset_ag()
        self._reset_m()

    # ------------------------------------------------------------------ faults
    def fail_next(self, k: int, *, partial: bool = False) -> None:
        """Make the next ``k`` transfers fail with ``OSError(EREMOTEIO)``.

        With ``partial`` a failing read has already clocked out part of its bytes (so FIFO
        samples may be consumed) and a failing write has already taken effect.
        """
        if k < 0:
            raise ValueError(f"k must be >= 0, got {k}")
        self._fail_next = int(k)
        self._fail_partial = bool(partial)

    def set_who_am_i(self, address: int, value: int | None) -> None:
        """Make WHO_AM_I at ``address`` read ``value`` (None restores the true identity)."""
        if value is None:
            self._who_am_i.pop(address, None)
        else:
            self._who_am_i[int(address)] = int(value) & 0xFF

    def force_overrun(self, n_lost: int = 1) -> None:
        """Lose ``n_lost`` samples as a real overrun does, setting FIFO_SRC.OVRN.

        In continuous mode the chip overwrites the *oldest* slots (DS §3.5.3), so the loss sits
        between the last sample read and the oldest one still in the FIFO: the oldest
        ``n_lost`` queued samples are dropped. When fewer are queued, the rest of the loss is
        taken from the next samples due (they never reach the FIFO).
        """
        if n_lost < 1:
            raise ValueError(f"n_lost must be >= 1, got {n_lost}")
        self._sync()
        if self._odr <= 0:
            return
        self._drop_block()       # the lost samples' noise is drawn from the streams below
        queued = min(int(n_lost), len(self._fifo))
        for _ in range(queued):
            self._fifo.popleft()
        rest = int(n_lost) - queued
        if rest:
            for gen in (self._gen_gyro, self._gen_accel):  # keep the noise records continuous
                if gen is not None:
                    gen.next(rest)  # type: ignore[attr-defined]
            self._grid_k += rest  # these grid samples never reach the FIFO
            self.samples_produced += rest
        self._ovrn = True

    def set_stuck(self, stuck: bool = True) -> None:
        """Freeze the output: every new sample repeats the last produced one (stuck chip)."""
        self._stuck = bool(stuck)
        self._stuck_row = self._latest if stuck else None

    def reset_chip(self) -> None:
        """A spontaneous chip reset (brown-out): all registers back to their defaults."""
        self._sync()
        self._reset_ag()
        self._reset_m()
        self.chip_resets += 1

    # ------------------------------------------------------------------ inspection
    def register(self, address: int, reg: int) -> int:
        """The stored value of register ``reg`` on die ``address`` (no side effects)."""
        if address == self.ag_address:
            return self._ag[reg]
        if address == self.mag_address:
            return self._m[reg]
        raise ValueError(f"no die at address 0x{address:02X}")

    @property
    def fifo_level(self) -> int:
        """Unread samples in the FIFO (FIFO_SRC.FSS)."""
        self._sync()
        return len(self._fifo)

    @property
    def odr_hz(self) -> float:
        """Nominal ODR of the running mode [Hz] (0 when powered down)."""
        return self._odr

    @property
    def gyro_on(self) -> bool:
        """True when accel and gyro both run (CTRL_REG1_G mode, DS §3.1)."""
        return self._mode == "both"

    # ------------------------------------------------------------------ Bus protocol
    def read(self, addr: int, reg: int, n: int) -> bytes:
        """Read ``n`` bytes from ``reg`` of ``addr`` (``Bus`` protocol)."""
        if n < 1:
            raise ValueError(f"read length must be >= 1, got {n}")
        limit = self._begin(addr)
        if addr == self.ag_address:
            out = self._ag_read(reg & 0x7F, n, limit)
        else:
            out = self._m_read(reg & 0x7F, bool(reg & R.M_AUTO_INCREMENT), n, limit)
        if limit is not None:
            raise _bus_error()
        return out

    def write(self, addr: int, reg: int, data: bytes) -> None:
        """Write ``data`` to ``reg`` of ``addr`` (``Bus`` protocol)."""
        if len(data) == 0:
            raise ValueError("write needs at least one byte")
        limit = self._begin(addr)
        if limit is not None:
            if limit == 0:
                raise _bus_error()
            limit = len(data)  # a write that fails after the data phase took effect
        if addr == self.ag_address:
            self._ag_write(reg & 0x7F, bytes(data))
        else:
            self._m_write(reg & 0x7F, bool(reg & R.M_AUTO_INCREMENT), bytes(data))
        if limit is not None:
            raise _bus_error()

    # ------------------------------------------------------------------ internals
    def _begin(self, addr: int) -> int | None:
        """Common transaction start: count, sync, address check, fault decision.

        Returns None for a good transfer, else the number of bytes to process before failing.
        """
        self.transfers += 1
        self._sync()
        if addr != self.ag_address and not (self.mag_present and addr == self.mag_address):
            raise _bus_error()  # nobody acknowledges the address
        fail = False
        partial = False
        if self._fail_next > 0:
            self._fail_next -= 1
            fail, partial = True, self._fail_partial
        elif self.nack_probability > 0 and self._rng_fault.random() < self.nack_probability:
            fail = True
            partial = self._rng_fault.random() < self.partial_probability
        if not fail:
            return None
        return -1 if partial else 0

    def _reset_ag(self) -> None:
        self._ag = bytearray(0x80)
        for reg, val in R.AG_DEFAULTS.items():
            self._ag[reg] = val
        self._fifo: deque[tuple[bytes, float]] = deque()
        self._ovrn = False
        self._latest = bytes(12)
        self._out_row: bytes = bytes(12)
        self._temp_raw = R.temperature_to_raw(float(self.temperature_at(self.time)))
        self._new_data = 0
        self._mode = "off"
        self._odr = 0.0
        self._grid_t0 = 0.0
        self._grid_k = 0
        self._gen_gyro = None
        self._gen_accel = None

    def _reset_m(self) -> None:
        self._m = bytearray(0x80)
        for reg, val in R.M_DEFAULTS.items():
            self._m[reg] = val
        self._mag_raw = bytes(6)
        self._mag_status = 0
        self._mag_odr = 0.0
        self._mag_t0 = 0.0
        self._mag_k = 0

    # --- configuration decoded from the registers
    def _gyro_fs(self) -> int:
        code = (self._ag[R.CTRL_REG1_G] >> 3) & 0b11
        inv = {v: k for k, v in R.GYRO_FS_CODES.items()}
        return inv.get(code, 245)  # code 10 is "not available" (DS Table 45)

    def _accel_fs(self) -> int:
        code = (self._ag[R.CTRL_REG6_XL] >> 3) & 0b11
        return {v: k for k, v in R.ACCEL_FS_CODES.items()}[code]

    def _mag_fs(self) -> int:
        code = (self._m[R.CTRL_REG2_M] >> 5) & 0b11
        return {v: k for k, v in R.MAG_FS_CODES.items()}[code]

    def gyro_cutoffs_hz(self) -> tuple[float, ...]:
        """The gyro output path's low-pass cutoffs [Hz] as configured now (DS Tables 46/47:
        LPF1, and LPF2 with CTRL_REG2_G OUT_SEL = 10); empty while the gyro is off."""
        if self._mode != "both" or self._odr <= 0:
            return ()
        bw = self._ag[R.CTRL_REG1_G] & 0b11
        lpf2 = (self._ag[R.CTRL_REG2_G] & 0b11) == R.OUT_SEL_LPF2
        return R.gyro_cutoffs_hz(self._odr, bw, lpf2)

    def _fifo_active(self) -> bool:
        return bool(self._ag[R.CTRL_REG9] & R.CTRL_REG9_FIFO_EN) and self._fmode() != 0

    def _fmode(self) -> int:
        return (self._ag[R.FIFO_CTRL] >> 5) & 0b111

    def _update_mag_mode(self) -> None:
        md = self._m[R.CTRL_REG3_M] & 0b11
        odr = 0.0
        if md == R.MD_CONTINUOUS:
            code = (self._m[R.CTRL_REG1_M] >> 2) & 0b111
            odr = {v: k for k, v in R.MAG_ODR_CODES.items()}[code]
        if odr != self._mag_odr:
            self._mag_odr = odr
            self._mag_k = 0
            self._mag_t0 = self.time + (1.0 / odr if odr > 0 else 0.0)

    # --- sample production (SensorPhysics._sync calls these)
    def _produce(self, n: int, period: float) -> None:
        """The next ``n`` grid samples (from ``self._grid_k``) into the FIFO."""
        times, temp, raw_all = self._grid_samples(n, period)
        self.samples_produced += n
        fifo_mode = self._fifo_active() and self._fmode() == R.FMODE_FIFO
        if fifo_mode:  # FIFO mode keeps the first samples until full (DS §3.5.2)
            sel = np.arange(min(n, R.FIFO_DEPTH - len(self._fifo)))
            sel = np.union1d(sel, [n - 1])
        else:  # only the newest 33 can matter (32 slots + the overwrite that sets OVRN)
            sel = np.arange(max(0, n - R.FIFO_DEPTH - 1), n)
        raw = raw_all[sel]
        rows = [raw[i].tobytes() for i in range(sel.size)]
        if self._stuck:
            if self._stuck_row is None:
                self._stuck_row = rows[0]
            rows = [self._stuck_row] * sel.size
        else:
            self._temp_raw = R.temperature_to_raw(float(temp[-1]))
        self._latest = rows[-1]
        self._new_data = R.STATUS_XLDA | R.STATUS_TDA | (R.STATUS_GDA if self._mode == "both"
                                                          else 0)
        if not self._fifo_active():
            self._fifo.clear()
            return
        for row, t in zip(rows, times[sel]):
            if len(self._fifo) >= R.FIFO_DEPTH:
                if fifo_mode:
                    break  # FIFO mode stops collecting when full (DS §3.5.2)
                self._fifo.popleft()  # continuous: the oldest slot is overwritten (DS §3.5.3)
                self._ovrn = True
            self._fifo.append((row, float(t)))

    def _produce_mag(self, new: int) -> None:
        b_die = self._mag_sample()
        if self._stuck:
            raw = self._mag_raw
        else:
            raw = _quantize(b_die, R.mag_scale_tesla(self._mag_fs())).tobytes()
        if self._mag_status & R.STATUS_M_ZYXDA or new > 1:
            self._mag_status |= R.STATUS_M_ZYXOR | 0x70
        self._mag_status |= R.STATUS_M_ZYXDA | 0x07
        self._mag_raw = raw

    # --- AG register access
    def _ag_next(self, reg: int) -> int:
        if not self._ag[R.CTRL_REG8] & R.CTRL_REG8_IF_ADD_INC:
            return reg
        if reg == R.OUT_Z_H_G and self._mode == "both":
            return R.OUT_X_L_XL  # DS §3.3, Figure 7
        if reg == R.OUT_Z_H_XL:
            return R.OUT_X_L_G if self._mode == "both" else R.OUT_X_L_XL  # Figures 7 / 6
        return min(reg + 1, 0x7F)

    def _current_row(self) -> bytes:
        if self._fifo_active():
            return self._fifo[0][0] if self._fifo else self._out_row
        return self._latest

    def _ag_byte(self, reg: int) -> int:
        if reg == R.WHO_AM_I:
            return self._who_am_i.get(self.ag_address, R.WHO_AM_I_AG_VALUE)
        if reg == R.FIFO_SRC:
            count = len(self._fifo) if self._fifo_active() else 0
            fth = self._ag[R.FIFO_CTRL] & 0x1F
            val = min(count, R.FIFO_DEPTH)
            if fth and count >= fth:
                val |= R.FIFO_SRC_FTH
            if self._ovrn:
                val |= R.FIFO_SRC_OVRN
            return val
        if reg in (R.STATUS_REG, R.STATUS_REG_2):
            return self._new_data
        if reg in (R.OUT_TEMP_L, R.OUT_TEMP_H):
            word = self._temp_raw & 0xFFFF  # 12-bit value sign-extended to 16 (DS §7.17)
            return word & 0xFF if reg == R.OUT_TEMP_L else word >> 8
        if R.OUT_X_L_G <= reg <= R.OUT_Z_H_G:
            return self._current_row()[reg - R.OUT_X_L_G]
        if R.OUT_X_L_XL <= reg <= R.OUT_Z_H_XL:
            val = self._current_row()[6 + reg - R.OUT_X_L_XL]
            if reg == R.OUT_Z_H_XL:
                self._pop()
            return val
        return self._ag[reg]

    def _pop(self) -> None:
        self._new_data = 0
        if self._fifo_active() and self._fifo:
            row, t = self._fifo.popleft()
            self._out_row = row
            self._ovrn = False
            if self.record_times:
                self.popped_times.append(t)
                self.popped_rows.append(row)

    def _ag_read(self, reg: int, n: int, limit: int | None) -> bytes:
        if limit is not None:
            if limit == 0:
                return b""
            n = int(self._rng_fault.integers(1, n)) if n > 1 else 1
        out = bytearray()
        if (reg == R.OUT_X_L_G and n % 12 == 0 and self._mode == "both"
                and self._ag[R.CTRL_REG8] & R.CTRL_REG8_IF_ADD_INC):
            # fast path of the byte loop for whole-sample bursts: the same rows and pops
            k = n // 12
            self._new_data = 0
            if not self._fifo_active():
                return self._latest * k
            fifo = self._fifo
            for _ in range(min(k, len(fifo))):
                row, t = fifo.popleft()
                out += row
                self._out_row = row
                self._ovrn = False
                if self.record_times:
                    self.popped_times.append(t)
                    self.popped_rows.append(row)
            out += self._out_row * (k - len(out) // 12)  # an empty FIFO repeats its last row
            return bytes(out)
        for _ in range(n):
            out.append(self._ag_byte(reg))
            reg = self._ag_next(reg)
        return bytes(out)

    def _ag_write(self, reg: int, data: bytes) -> None:
        for value in data:
            self.write_log.append((self.ag_address, reg, value))
            if reg in R.AG_RESERVED or reg in R.AG_READ_ONLY:
                self.illegal_writes.append((self.ag_address, reg, value))
            else:
                self._ag_store(reg, value)
            reg = min(reg + 1, 0x7F) if self._ag[R.CTRL_REG8] & R.CTRL_REG8_IF_ADD_INC else reg

    def _ag_store(self, reg: int, value: int) -> None:
        if reg == R.CTRL_REG8 and value & R.CTRL_REG8_SW_RESET:
            self._reset_ag()  # SW_RESET clears itself (DS §7.26)
            return
        if reg == R.CTRL_REG8:
            value &= ~R.CTRL_REG8_BOOT & 0xFF  # BOOT reloads the trims and clears itself
        old_fifo_active = self._fifo_active()
        self._ag[reg] = value
        if reg == R.CTRL_REG1_G:
            code = value >> 5
            if code in R.GYRO_ODR_CODES.values():
                odr = {v: k for k, v in R.GYRO_ODR_CODES.items()}[code]
                self._set_mode("both", odr)
            else:
                self._accel_only_or_off()
        elif reg == R.CTRL_REG6_XL:
            code = value >> 5
            if code in R.ACCEL_ONLY_ODR:
                self._set_mode("accel", R.ACCEL_ONLY_ODR[code])  # gyro powers down (DS §3.1)
            elif self._mode != "both":
                self._set_mode("off", 0.0)
        elif reg in (R.FIFO_CTRL, R.CTRL_REG9):
            if not self._fifo_active() or not old_fifo_active:
                self._fifo.clear()  # Bypass resets the FIFO (DS §3.5.1)
                self._ovrn = False

    def _accel_only_or_off(self) -> None:
        code = self._ag[R.CTRL_REG6_XL] >> 5
        if code in R.ACCEL_ONLY_ODR:
            self._set_mode("accel", R.ACCEL_ONLY_ODR[code])
        else:
            self._set_mode("off", 0.0)

    # --- magnetometer register access
    def _m_byte(self, reg: int) -> int:
        if reg == R.WHO_AM_I_M:
            return self._who_am_i.get(self.mag_address, R.WHO_AM_I_M_VALUE)
        if reg == R.STATUS_REG_M:
            return self._mag_status
        if R.OUT_X_L_M <= reg <= R.OUT_Z_H_M:
            val = self._mag_raw[reg - R.OUT_X_L_M]
            if reg == R.OUT_Z_H_M:
                self._mag_status = 0
            return val
        if reg not in R.M_VALID:
            return 0
        return self._m[reg]

    def _m_read(self, reg: int, inc: bool, n: int, limit: int | None) -> bytes:
        if limit is not None:
            if limit == 0:
                return b""
            n = int(self._rng_fault.integers(1, n)) if n > 1 else 1
        out = bytearray()
        for _ in range(n):
            out.append(self._m_byte(reg))
            if inc:
                reg = min(reg + 1, 0x7F)
        return bytes(out)

    def _m_write(self, reg: int, inc: bool, data: bytes) -> None:
        for value in data:
            self.write_log.append((self.mag_address, reg, value))
            if reg not in R.M_VALID or reg in R.M_READ_ONLY:
                self.illegal_writes.append((self.mag_address, reg, value))
            elif reg == R.CTRL_REG2_M and value & R.CTRL_REG2_M_SOFT_RST:
                self._reset_m()  # SOFT_RST restores the defaults (DS §8.6)
            else:
                self._m[reg] = value & ~R.CTRL_REG2_M_REBOOT & 0xFF if reg == R.CTRL_REG2_M \
                    else value
                if reg in (R.CTRL_REG1_M, R.CTRL_REG3_M):
                    self._update_mag_mode()
            if inc:
                reg = min(reg + 1, 0x7F)
