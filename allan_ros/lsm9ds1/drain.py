"""The driver's FIFO drain: the samples read out in bursts, the stuck-output check, the stamps.

:meth:`LSM9DS1Driver.read <allan_ros.lsm9ds1.driver.LSM9DS1Driver.read>` reads FIFO_SRC, then
drains the FIFO with :func:`read_fifo`, checks the raw samples with :class:`StuckCheck` and
stamps them with :class:`SampleClock`; the configuration, the SI scaling, the temperature and
magnetometer reads and the fault handling stay in :mod:`allan_ros.lsm9ds1.driver`. DS below is
ST DocID025715 Rev 2 (November 2014).

Timestamps
----------
The chip stamps nothing; the driver knows only *when* it drained the FIFO. Each drain of ``m``
samples at read time ``t_r`` (the midpoint of the FIFO_SRC transfer) says that the newest of
them was taken within the last sample period, on average ``T/2`` before ``t_r``. The driver
keeps a sample-clock model ``t_i = t_ref + (i - i_ref) T`` and corrects it with a second-order
phase-locked loop (natural period ``tau``, damping 1/sqrt(2)): the phase error
``e = (t_r - T/2) - t_last`` moves the phase by ``2 zeta (dt/tau) e``, spread linearly over the
``m`` new samples, and the period by ``T (dt/tau^2) e``. ``tau`` starts at 0.25 s and grows with
the time since lock (``tau = elapsed/4``) up to ``stamp_time_constant_s`` (gear shifting, as in
NTP), so the effective rate is learnt within seconds and then adapts slowly; ``dt`` is capped at
twice the typical read interval so that one late read (a host stall) is not over-weighted. The
published stamps
are therefore uniform to a small fraction of ``T``, track the host clock without drift (the
loop has no steady-state phase error for a constant rate offset) and are forced strictly
increasing (at least ``T/4`` apart) across overruns, faults and re-initialisations. After an
overrun or a failed burst the number of lost samples is estimated from the gap
(``round((t - t_ref)/T) - m``), so the stamps keep the sample grid and show the gap; after a
re-initialisation (the chip's sample grid restarts at an unknown phase) the phase is re-anchored
and re-learnt for 3 s with a 4x faster phase gain, while the learnt period is kept.
"""

from __future__ import annotations

import math

import numpy as np

import allan_ros.lsm9ds1.registers as R
from allan_ros.lsm9ds1.bus import Bus
from allan_ros.lsm9ds1.config import DriverConfig

_BYTES_PER_SAMPLE = 12  # gyro XYZ + accel XYZ, int16 little-endian (DS §3.3, Figure 7)
_PLL_ZETA = 1.0 / math.sqrt(2.0)
_PLL_TAU_MIN = 0.25  # s
_MIN_SPACING = 0.25  # minimum stamp spacing, in periods
_REACQUIRE_S = 3.0  # after a re-init: fast phase loop for this long
_GEAR = 4.0  # the PLL time constant grows as (time since lock) / _GEAR


def read_fifo(bus: Bus, address: int, count: int, burst_samples: int
              ) -> tuple[np.ndarray, int, int]:
    """Read ``count`` samples out of the FIFO at ``address``, at most ``burst_samples`` per
    burst from OUT_X_L_G.

    Returns the raw samples, shape (m, 6) int16 (gyro x, y, z, accel x, y, z), the samples not
    read, and the size of the burst that failed or came back short (0: none). That burst is
    dropped whole and ends the drain.
    """
    chunks: list[bytes] = []
    remaining = count
    failed = 0
    while remaining > 0:
        k = min(remaining, burst_samples)
        try:
            data = bytes(bus.read(address, R.OUT_X_L_G, _BYTES_PER_SAMPLE * k))
        except OSError:
            data = b""
        if len(data) != _BYTES_PER_SAMPLE * k:  # failed or partial burst: drop it whole
            failed = k
            break
        chunks.append(data)
        remaining -= k
    raw = np.frombuffer(b"".join(chunks), dtype="<i2").reshape(-1, 6)
    return raw, remaining, failed


class StuckCheck:
    """Flags raw samples that repeat the previous one ``stuck_samples - 1`` times (a stuck
    output; ``stuck_samples`` 0 disables the check), across drains."""

    def __init__(self, stuck_samples: int) -> None:
        self._n_stuck = stuck_samples
        self._prev_row: np.ndarray | None = None
        self._run = 0
        #: the output is stuck now (the newest sample checked was flagged)
        self.stuck = False

    def check(self, raw: np.ndarray) -> tuple[np.ndarray, bool]:
        """The stuck samples of ``raw`` (m, 6) as a mask, and whether a stuck output began."""
        m = raw.shape[0]
        n_stuck = self._n_stuck
        if m == 0 or n_stuck == 0:
            return np.zeros(m, dtype=bool), False
        prev = self._prev_row if self._prev_row is not None else raw[0] + 1
        eq = np.all(raw == np.vstack([prev[None, :], raw[:-1]]), axis=1)
        idx = np.arange(m)
        last_reset = np.maximum.accumulate(np.where(~eq, idx, -1))
        run = np.where(last_reset >= 0, idx - last_reset, self._run + 1 + idx)
        self._run = int(run[-1])
        self._prev_row = raw[-1].copy()
        mask = run >= n_stuck - 1
        was = self.stuck
        self.stuck = bool(mask[-1])
        return mask, bool(mask.any() and not (was and mask[0]))


class SampleClock:
    """The stamps of the drained samples: the sample-clock model and its PLL (module
    docstring), at the nominal ODR and up to the final time constant of ``config``."""

    def __init__(self, config: DriverConfig) -> None:
        self._cfg = config
        #: the sample period learnt by the PLL [s] (nominal before the first read)
        self.period = 1.0 / config.odr_hz
        self._t_ref: float | None = None   # stamp of the last stamped sample
        self._last_pub = -math.inf          # last stamp handed out (monotonic guard)
        self._t_prev_read = math.nan
        self._sync_start = math.nan
        self._reacquire_until = -math.inf
        self._dt_typ = math.nan
        self._hard_resync = True
        self._gap = False

    @property
    def started(self) -> bool:
        """True once a sample was stamped (the stream has begun)."""
        return self._t_ref is not None

    def restart(self) -> None:
        """After a (re)initialisation: the next stamps re-anchor the phase (the chip's sample
        grid restarted), the learnt period is kept."""
        self._hard_resync = True
        self._gap = False

    def mark_gap(self, t_read: float | None = None) -> None:
        """Samples were lost (an overrun, or a failed burst in the read at ``t_read``): the next
        stamps count them from the gap. After a failed burst the next read's interval runs
        from ``t_read``."""
        self._gap = True
        if t_read is not None:
            self._t_prev_read = t_read

    def stamp(self, m: int, t_read: float, *, behind: int, update: bool
              ) -> tuple[np.ndarray, int]:
        """Stamps of ``m`` new samples (PLL-smoothed sample clock; module docstring), and the
        samples estimated lost before them."""
        T = self.period
        idx = np.arange(m, dtype=np.float64)
        target_last = t_read - 0.5 * T - behind * T  # expected time of the newest drained one
        extra = 0
        if self._t_ref is None or self._hard_resync:
            s = target_last - (m - 1 - idx) * T
            if self._t_ref is None:
                self._sync_start = t_read
            else:  # re-initialised: the chip's sample grid restarted at an unknown phase
                self._reacquire_until = t_read + _REACQUIRE_S
            self._hard_resync = False
            self._gap = False
        else:
            if self._gap:
                extra = max(0, int(round((target_last - self._t_ref) / T)) - m)
                self._gap = False
            s = self._t_ref + (extra + 1 + idx) * T
            dt = t_read - self._t_prev_read
            if update and math.isfinite(dt) and dt > 0:
                # one read is one phase measurement: a long pause (host stall) must not give
                # it more weight than usual, so dt is capped at twice the typical interval
                if math.isfinite(self._dt_typ):
                    dt = min(dt, 2.0 * self._dt_typ)
                    self._dt_typ += 0.05 * (dt - self._dt_typ)
                else:
                    self._dt_typ = dt
                e = target_last - s[-1]
                tau = min(max((t_read - self._sync_start) / _GEAR, _PLL_TAU_MIN),
                          self._cfg.stamp_time_constant_s)
                tau = max(tau, 4.0 * dt)
                # after a re-init the phase is re-learnt quickly, the period at the slow rate
                tau_phase = tau
                if t_read < self._reacquire_until:
                    tau_phase = min(tau, max(_PLL_TAU_MIN, 0.25 * tau))
                tau_phase = max(tau_phase, 4.0 * dt)
                s = s + min(2.0 * _PLL_ZETA * dt / tau_phase, 1.0) * e * (idx + 1) / m
                period = T * (1.0 + dt * e / tau**2)
                nominal = 1.0 / self._cfg.odr_hz
                self.period = min(max(period, 0.9 * nominal), 1.1 * nominal)
        # strictly increasing, at least _MIN_SPACING periods apart
        spacing = _MIN_SPACING * T
        base = s - spacing * idx
        base[0] = max(base[0], self._last_pub + spacing)
        s = np.maximum.accumulate(base) + spacing * idx
        self._t_ref = float(s[-1])
        self._last_pub = float(s[-1])
        self._t_prev_read = t_read
        return s, extra
