"""The small register-bus interface the LSM9DS1 driver talks through, and its Linux I2C form.

A :class:`Bus` moves bytes to and from an 8-bit register address of a 7-bit I2C device. Errors
are raised as :class:`OSError` (what ``smbus2``/``ioctl`` raise, e.g. ``[Errno 121] Remote I/O
error`` on a NACK); the driver turns them into :class:`allan_ros.lsm9ds1.driver.BusError`.
"""

from __future__ import annotations

from types import ModuleType
from typing import Any, Protocol, runtime_checkable

#: The largest transfer one SMBus "I2C block" call may move (SMBus 2.0 block limit). Longer
#: reads use a combined I2C_RDWR write+read transaction.
SMBUS_BLOCK_MAX = 32


@runtime_checkable
class Bus(Protocol):
    """A register bus: read ``n`` bytes from, or write bytes to, ``reg`` of device ``addr``.

    Multi-byte transfers rely on the device's own address auto-increment (LSM9DS1: CTRL_REG8
    IF_ADD_INC on the accel/gyro die, the MSB of the sub-address on the magnetometer die,
    DS §5.1.1). Implementations raise :class:`OSError` on a bus fault.
    """

    def read(self, addr: int, reg: int, n: int) -> bytes:
        """Read ``n`` bytes starting at register ``reg`` of the 7-bit device ``addr``."""
        ...

    def write(self, addr: int, reg: int, data: bytes) -> None:
        """Write ``data`` starting at register ``reg`` of the 7-bit device ``addr``."""
        ...


def _import_smbus2() -> ModuleType:
    try:
        import smbus2
    except ImportError as exc:  # pragma: no cover - exercised with a monkeypatched import
        raise ImportError(
            "the LSM9DS1 I2C bus needs the 'smbus2' package: install it with "
            "'pip install smbus2' (or 'sudo apt install python3-smbus2'); the simulated chip "
            "(allan_ros.lsm9ds1.SimulatedLSM9DS1) works without it"
        ) from exc
    return smbus2


class SMBus2Bus:
    """:class:`Bus` over a Linux ``/dev/i2c-N`` adapter through ``smbus2``.

    Parameters
    ----------
    bus : int or str
        Adapter number (``1`` for ``/dev/i2c-1``) or device path.
    force : bool
        Passed to ``smbus2.SMBus`` (use the address even if a kernel driver holds it).

    Notes
    -----
    Reads of up to 32 bytes use ``read_i2c_block_data`` (an SMBus I2C-block read, supported by
    most adapters); longer bursts, such as a whole LSM9DS1 FIFO (32 x 12 bytes), use one
    ``i2c_rdwr`` transaction (a write of the sub-address, a repeated start and a read, DS §5.1.1
    Table 18), which needs an adapter with plain-I2C support. ``smbus2`` is imported lazily so
    the package imports without it.
    """

    def __init__(self, bus: int | str = 1, *, force: bool = False) -> None:
        smbus2 = _import_smbus2()
        self._smbus2 = smbus2
        self._bus: Any = smbus2.SMBus(bus, force=force)

    def read(self, addr: int, reg: int, n: int) -> bytes:
        """Read ``n`` bytes from ``reg`` of ``addr``; raises :class:`OSError` on a bus fault."""
        if n < 1:
            raise ValueError(f"read length must be >= 1, got {n}")
        if n <= SMBUS_BLOCK_MAX:
            return bytes(self._bus.read_i2c_block_data(addr, reg, n))
        write = self._smbus2.i2c_msg.write(addr, [reg])
        read = self._smbus2.i2c_msg.read(addr, n)
        self._bus.i2c_rdwr(write, read)
        return bytes(read)

    def write(self, addr: int, reg: int, data: bytes) -> None:
        """Write ``data`` to ``reg`` of ``addr``; raises :class:`OSError` on a bus fault."""
        if len(data) == 0:
            raise ValueError("write needs at least one byte")
        if len(data) == 1:
            self._bus.write_byte_data(addr, reg, data[0])
        else:
            self._bus.write_i2c_block_data(addr, reg, list(data))

    def close(self) -> None:
        """Close the adapter file."""
        self._bus.close()

    def __enter__(self) -> SMBus2Bus:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class CountingBus:
    """A :class:`Bus` wrapper that counts the transfers that failed with :class:`OSError`.

    Used by the fault-injection tests and soak benchmarks as the ground truth for the driver's
    ``bus_errors`` counter; also handy on a rig to measure how flaky a wire is.
    """

    def __init__(self, bus: Bus) -> None:
        self.bus = bus
        self.failures = 0

    def read(self, addr: int, reg: int, n: int) -> bytes:
        """Read through the wrapped bus, counting a failure before re-raising it."""
        try:
            return self.bus.read(addr, reg, n)
        except OSError:
            self.failures += 1
            raise

    def write(self, addr: int, reg: int, data: bytes) -> None:
        """Write through the wrapped bus, counting a failure before re-raising it."""
        try:
            self.bus.write(addr, reg, data)
        except OSError:
            self.failures += 1
            raise
