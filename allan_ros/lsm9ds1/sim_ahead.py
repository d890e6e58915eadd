"""The simulated chip's samples computed ahead, in blocks (:mod:`allan_ros.lsm9ds1.sim_physics`).

The driver reads the FIFO every 20 ms and every bus transaction brings the chip's samples up to
date, so the chip used to compute a handful of samples per call: noise, the gyro's low-pass
filter and the int16 quantisation each cost far more per call than per sample. Here they are
computed for 0.25 s of the sample grid at once (:class:`SampleBlock`) and handed out as the grid
reaches them. The numbers are the same as computing exactly what each call asks: the noise
streams do not depend on how they are cut (:class:`Lookahead`), the low-pass filter runs sample
by sample with its state carried over (:class:`GyroLowpass`), the rest is per element. When
anything the samples depend on changes (the true rate, a register, the mode, a forced overrun),
the block is dropped where the grid has got to: the noise not handed out goes back to its
stream and the filter state is recomputed there, so the next block continues as if the
samples had been computed one call at a time.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

_INT16_MIN = -32768
_INT16_MAX = 32767


def quantize(values: np.ndarray, scale: float) -> np.ndarray:
    """int16 counts of ``values / scale``, rounded to nearest and clipped (saturation)."""
    return np.clip(np.rint(values / scale), _INT16_MIN, _INT16_MAX).astype("<i2")


class Lookahead:
    """A noise generator drawn in blocks of ``block`` samples and handed out as asked: the same
    numbers as drawing exactly what is asked (the generator's streams do not depend on how they
    are cut), a few calls per second instead of one per register read. The temperature term,
    which depends on the sample times, is added when the samples are handed out."""

    def __init__(self, gen: Any, block: int) -> None:
        self.gen = gen
        self.block = int(block)
        self._buf = np.empty((0, 3))

    def next(self, n: int, temperature_delta_k: float | np.ndarray = 0.0) -> np.ndarray:
        if self._buf.shape[0] < n:
            more = self.gen.next(max(n - self._buf.shape[0], self.block))
            self._buf = np.concatenate((self._buf, more))
        out, self._buf = self._buf[:n], self._buf[n:]
        if np.any(temperature_delta_k):
            out = out + self.gen.temperature_term(
                np.broadcast_to(np.asarray(temperature_delta_k, dtype=np.float64), (n,))
                if np.ndim(temperature_delta_k) == 0 else temperature_delta_k)
        return out

    def unread(self, noise: np.ndarray) -> None:
        """Put samples drawn by :meth:`next` (without a temperature term) back in front."""
        if noise.shape[0]:
            self._buf = np.concatenate((noise, self._buf))


class GyroLowpass:
    """The gyro's digital low-pass path (DS Figure 28): each configured cutoff as a 2nd-order
    Butterworth section at cutoff/ODR (the datasheet gives cutoffs, not the filter order; the
    cutoffs scale with the actual ODR, so the design is in normalised frequency). The filter
    state carries over between blocks; a new configuration starts settled on its first
    sample."""

    def __init__(self) -> None:
        self.key: tuple[float, tuple[float, ...]] | None = None
        self.sos: np.ndarray | None = None
        self.zi: np.ndarray | None = None

    def filter(self, odr: float, cutoffs: tuple[float, ...], gyro: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray | None]:
        """``gyro`` (n, 3) through the path; returns it and the state before it (None: no
        filter configured)."""
        key = (odr, cutoffs)
        if key != self.key:
            from scipy.signal import butter, sosfilt_zi

            self.key = key
            if cutoffs:
                self.sos = np.vstack([butter(2, fc / (odr / 2.0), output="sos")
                                      for fc in cutoffs])
                self.zi = sosfilt_zi(self.sos)[:, :, None] * gyro[0][None, None, :]
            else:
                self.sos = self.zi = None
        if self.sos is None:
            return gyro, None
        from scipy.signal import sosfilt

        zi0 = self.zi
        out, self.zi = sosfilt(self.sos, gyro, axis=0, zi=zi0)
        return np.asarray(out), zi0

    def rewind(self, zi0: np.ndarray, gyro: np.ndarray) -> None:
        """Set the state to the one after ``gyro`` from ``zi0`` (a block dropped part-way)."""
        if gyro.shape[0] == 0 or self.sos is None:
            self.zi = zi0
            return
        from scipy.signal import sosfilt

        self.zi = sosfilt(self.sos, gyro, axis=0, zi=zi0)[1]


@dataclass
class SampleBlock:
    """Samples of grid indices ``k0 .. k0 + len(t) - 1``, computed at once; ``kc`` is the next
    one to hand out. ``key`` is what they were computed from (the chip's state): another key
    drops the block."""

    key: tuple[Any, ...]
    k0: int
    kc: int
    t: np.ndarray                  # sample times [s]
    temp: np.ndarray               # die temperature at them [degC]
    raw: np.ndarray                # (n, 6) int16 gyro x, y, z, accel x, y, z
    noise: tuple[tuple[Lookahead, np.ndarray] | None, ...]   # the noise drawn, per stream
    lpf: tuple[np.ndarray, np.ndarray] | None   # (state before row 0, filter input), or None

    @property
    def k1(self) -> int:
        """One past the last grid index of the block."""
        return self.k0 + self.t.shape[0]

    def take(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The next ``n`` samples' (times, temperatures, raw rows)."""
        i = self.kc - self.k0
        self.kc += n
        return self.t[i:i + n], self.temp[i:i + n], self.raw[i:i + n]

    def drop(self, lowpass: GyroLowpass) -> None:
        """Give back what was not handed out: the noise to its streams, the filter state of
        the grid position reached."""
        i = self.kc - self.k0
        for part in self.noise:
            if part is not None:
                part[0].unread(part[1][i:])
        if self.lpf is not None:
            lowpass.rewind(self.lpf[0], self.lpf[1][:i])
