"""What the simulated LSM9DS1 senses, and when: the sensor physics under its registers.

:class:`SensorPhysics` is the base class of :class:`~allan_ros.lsm9ds1.sim.SimulatedLSM9DS1`
and holds what is not about registers, the FIFO or the bus (those are in
:mod:`allan_ros.lsm9ds1.sim`): the simulated time, the true rate, specific force and field,
their IEEE 952 noise (:class:`allan_ros.model.synth.NoiseGenerator`, in physical units), the
die temperature and what follows it, and the chip's sample grids (accel/gyro, magnetometer),
whose samples go through the gyro low-pass and the int16 quantisation in blocks computed
ahead (:mod:`allan_ros.lsm9ds1.sim_ahead`). DS = ST DocID025715 Rev 2.

The gyro output runs through LPF1 at the ODR's cutoff of DS Table 46 and, with CTRL_REG2_G
OUT_SEL = 10, through LPF2 at the BW_G cutoff of Table 47 (each a 2nd-order Butterworth
section: the datasheet gives the cutoffs, not the order), so the shortest averaging times of a
simulated record are filter-shaped as a real chip's are.

Temperature and a knock (:mod:`allan_ros.lsm9ds1.thermal`): the die temperature follows a
:class:`~allan_ros.lsm9ds1.thermal.TemperatureProfile` (warm-up, drift, cycle) once one is set,
the gyro zero-rate level follows it by :attr:`SensorPhysics.gyro_temp_coeff` [rad/s/K], and
:meth:`SensorPhysics.set_gyro_noise_factor` raises the gyro white noise at runtime.

The chip's registers decide what runs: the chip calls :meth:`SensorPhysics._set_mode` when its
operating mode changes, sets the magnetometer's grid, and supplies what this class leaves to
it: ``_produce`` and ``_produce_mag`` take the samples due into its FIFO and output registers,
``_gyro_fs``, ``_accel_fs`` and ``gyro_cutoffs_hz`` read its registers.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

import allan_ros.lsm9ds1.registers as R
from allan_ros.lsm9ds1.sim_ahead import GyroLowpass, Lookahead, SampleBlock
from allan_ros.lsm9ds1.sim_ahead import quantize as _quantize
from allan_ros.lsm9ds1.thermal import TemperatureProfile

_CHUNK = 1 << 16  # samples generated per noise block when the simulator jumps far ahead
#: Seconds of samples the chip computes ahead (noise, low-pass, quantisation: their cost is
#: mostly per call, and the driver reads every 20 ms); the output does not depend on it
#: (:mod:`allan_ros.lsm9ds1.sim_ahead`).
_LOOKAHEAD_S = 0.25


def _vec3(value: Sequence[float] | np.ndarray, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be 3 finite numbers, got {value!r}")
    return arr


class SensorPhysics:
    """The sensing side of :class:`~allan_ros.lsm9ds1.sim.SimulatedLSM9DS1` (module docstring).

    Parameters
    ----------
    clock : callable or None
        Returns the simulated time in seconds. None: time moves only with :meth:`advance`.
    start_time : float
        Initial simulated time [s] when ``clock`` is None.
    odr_error : float
        Fractional error of the chip's sample clock: the true ODR is ``odr * (1 + odr_error)``.
    gyro_noise, accel_noise : allan_ros.model.synth.NoiseSpec, sequence of three, or None
        IEEE 952 noise added to the true rate [rad/s] / specific force [m/s^2]. None: no noise.
    mag_noise : float
        White noise of the magnetometer per sample [tesla, 1 sigma].
    true_gyro : 3 floats
        True angular rate in the accel/gyro frame [rad/s] (rig at rest: zeros).
    true_accel : 3 floats
        True specific force in the accel/gyro frame [m/s^2] (flat, at rest: ``(0, 0, +g)``).
    mag_field : 3 floats
        Magnetic field in the accel/gyro frame [tesla]; the chip measures it in the
        magnetometer die's frame (:data:`allan_ros.lsm9ds1.registers.MAG_TO_AG`).
    temperature_c : float
        Die temperature at ``start_time`` [degC].
    temperature_drift_c_per_s : float
        Linear temperature drift [degC/s]; it also drives the ``temp_coeff`` of the noise specs.
    seed : int or None
        Seeds the noise, the sample phase and the random faults.

    Attributes
    ----------
    true_gyro, true_accel, mag_field : ndarray (3,)
        Mutable true state (assign new arrays to change it).
    """

    def __init__(
        self,
        *,
        clock: Callable[[], float] | None,
        start_time: float,
        odr_error: float,
        gyro_noise: object | None,
        accel_noise: object | None,
        mag_noise: float,
        true_gyro: Sequence[float],
        true_accel: Sequence[float],
        mag_field: Sequence[float],
        temperature_c: float,
        temperature_drift_c_per_s: float,
        seed: int | None,
    ) -> None:
        if not (-0.5 < odr_error < 0.5):
            raise ValueError(f"odr_error must be in (-0.5, 0.5), got {odr_error!r}")
        if mag_noise < 0 or not math.isfinite(mag_noise):
            raise ValueError(f"mag_noise must be >= 0, got {mag_noise!r}")
        self._clock = clock
        self._now = float(start_time)
        self._t_origin = float(clock()) if clock is not None else float(start_time)
        self.odr_error = float(odr_error)
        self.gyro_noise = gyro_noise
        self.accel_noise = accel_noise
        self.mag_noise = float(mag_noise)
        self.true_gyro = _vec3(true_gyro, "true_gyro")
        self.true_accel = _vec3(true_accel, "true_accel")
        self.mag_field = _vec3(mag_field, "mag_field")
        self.temperature_c = float(temperature_c)
        self.temperature_drift_c_per_s = float(temperature_drift_c_per_s)
        self._profile: TemperatureProfile | None = None
        self._profile_t0 = 0.0
        #: gyro zero-rate change per kelvin [rad/s/K] (3,) about :attr:`gyro_temp_ref_c`
        #: (the start temperature: the configured bias holds there)
        self.gyro_temp_coeff = np.zeros(3)
        self.gyro_temp_ref_c = self.temperature_c
        #: the gyro white noise's factor on the configured density (a knock; 1: none)
        self.gyro_noise_factor = 1.0

        ss = np.random.SeedSequence(seed)
        s_gyro, s_accel, s_mag, s_fault, s_phase, s_knock = ss.spawn(6)
        self._rng_knock = np.random.default_rng(s_knock)
        self._seed_gyro = s_gyro
        self._seed_accel = s_accel
        self._rng_mag = np.random.default_rng(s_mag)
        self._rng_fault = np.random.default_rng(s_fault)  # the chip's random faults
        self._rng_phase = np.random.default_rng(s_phase)

        # the sample grid (the chip's registers start and stop it: _set_mode)
        self._mode = "off"
        self._gen_gyro: object | None = None
        self._gen_accel: object | None = None
        self._odr: float = 0.0
        self._grid_t0 = 0.0
        self._grid_k: int = 0
        self._lowpass = GyroLowpass()
        self._block: SampleBlock | None = None
        # the magnetometer's sample grid (the chip's CTRL_REG1_M/CTRL_REG3_M set it)
        self._mag_odr = 0.0
        self._mag_t0 = 0.0
        self._mag_k = 0

    # ------------------------------------------------------------------ left to the chip
    def _produce(self, n: int, period: float) -> None:
        """The next ``n`` grid samples (from ``self._grid_k``) into the chip's FIFO."""
        raise NotImplementedError

    def _produce_mag(self, new: int) -> None:
        """A magnetometer sample (``new`` of them due) into the chip's output registers."""
        raise NotImplementedError

    def _gyro_fs(self) -> int:
        """The gyro full scale [dps] the chip's registers select."""
        raise NotImplementedError

    def _accel_fs(self) -> int:
        """The accelerometer full scale [g] the chip's registers select."""
        raise NotImplementedError

    def gyro_cutoffs_hz(self) -> tuple[float, ...]:
        """The gyro output path's low-pass cutoffs [Hz] the chip's registers select."""
        raise NotImplementedError

    # ------------------------------------------------------------------ time
    @property
    def time(self) -> float:
        """Current simulated time [s]."""
        return float(self._clock()) if self._clock is not None else self._now

    def advance(self, dt: float) -> None:
        """Move simulated time forward by ``dt`` seconds and produce the samples due."""
        if self._clock is not None:
            raise ValueError("advance() is only for a simulator without a clock")
        if not (dt >= 0 and math.isfinite(dt)):
            raise ValueError(f"dt must be a finite number >= 0, got {dt!r}")
        self._now += float(dt)
        self._sync()

    def _sync(self) -> None:
        """Bring the samples up to now: the grid samples due go to the chip (``_produce``,
        ``_produce_mag``)."""
        now = self.time
        if self._odr > 0:
            period = 1.0 / (self._odr * (1.0 + self.odr_error))
            k_end = math.floor((now - self._grid_t0) / period) + 1  # samples with t <= now
            while k_end > self._grid_k:
                n = min(k_end - self._grid_k, _CHUNK)
                self._produce(n, period)
                self._grid_k += n
        if self._mag_odr > 0:
            period = 1.0 / self._mag_odr
            k_end = math.floor((now - self._mag_t0) / period) + 1
            if k_end > self._mag_k:
                new = k_end - self._mag_k
                self._mag_k = k_end
                self._produce_mag(new)

    # ------------------------------------------------------------------ temperature, knock
    def temperature_at(self, t: float | np.ndarray) -> float | np.ndarray:
        """True die temperature [degC] at simulated time ``t``: the profile of
        :meth:`set_temperature_profile` once one is set, else ``temperature_c`` plus the
        linear drift."""
        if self._profile is not None:
            out = self._profile.at(np.asarray(t, dtype=np.float64) - self._profile_t0)
            return float(out) if np.ndim(out) == 0 else out
        return self.temperature_c + self.temperature_drift_c_per_s * (t - self._t_origin)

    def set_temperature_profile(self, profile: TemperatureProfile | None) -> None:
        """From now on the die temperature follows ``profile`` (its time 0 is now; None: back
        to ``temperature_c`` and the linear drift). The gyro bias follows it through
        :attr:`gyro_temp_coeff`."""
        self._sync()
        self._profile = profile
        self._profile_t0 = self.time

    def set_gyro_noise_factor(self, factor: float) -> None:
        """A knock: from now on the gyro's white noise density is ``factor`` times the
        configured one (an independent white term of density ``N sqrt(factor^2 - 1)`` is
        added; ``factor >= 1``; 1 restores the chip)."""
        if not (math.isfinite(factor) and factor >= 1.0):
            raise ValueError(f"the gyro noise factor must be >= 1, got {factor!r}")
        self._sync()
        self.gyro_noise_factor = float(factor)

    def _white_density(self) -> np.ndarray:
        """The configured gyro white noise density per axis [rad/s/sqrt(Hz)]."""
        spec = self.gyro_noise
        if spec is None:
            return np.zeros(3)
        if isinstance(spec, (list, tuple)):
            return np.array([float(getattr(x, "white", 0.0)) for x in spec])
        return np.full(3, float(getattr(spec, "white", 0.0)))

    # ------------------------------------------------------------------ the sample grid
    def _set_mode(self, mode: str, odr: float) -> None:
        now = self.time
        if mode == self._mode and odr == self._odr:
            return
        self._mode = mode
        self._odr = odr
        self._grid_k = 0
        if odr > 0:
            period = 1.0 / (odr * (1.0 + self.odr_error))
            self._grid_t0 = now + float(self._rng_phase.uniform(0.0, period))
            fs_true = odr * (1.0 + self.odr_error)
            self._gen_gyro = self._make_gen(self.gyro_noise, fs_true, self._seed_gyro)
            self._gen_accel = self._make_gen(self.accel_noise, fs_true, self._seed_accel)

    @staticmethod
    def _make_gen(spec: object | None, fs: float, seed: np.random.SeedSequence) -> object | None:
        if spec is None:
            return None
        from allan_ros.model.synth import NoiseGenerator

        gen = NoiseGenerator(spec, fs, axes=3, seed=seed.spawn(1)[0])  # type: ignore[arg-type]
        return Lookahead(gen, max(64, int(round(_LOOKAHEAD_S * fs))))

    def _grid_samples(self, n: int, period: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The next ``n`` grid samples (from ``self._grid_k``): their times, die temperatures
        and raw (n, 6) rows, from the block computed ahead (a new one when it is used up or
        what the samples depend on changed)."""
        key = self._block_key()
        block = self._block
        if block is not None and (block.key != key or block.kc != self._grid_k
                                  or block.k1 < self._grid_k + n):
            self._drop_block()
            block = None
        if block is None:
            ahead = max(64, int(round(_LOOKAHEAD_S / period)))
            block = self._block = self._compute_block(max(n, ahead), period, key)
        return block.take(n)

    def _block_key(self) -> tuple[Any, ...]:
        """What the samples depend on, besides the grid position (see SampleBlock)."""
        return (self._mode, self._odr, self.odr_error, self._grid_t0, id(self._gen_gyro),
                id(self._gen_accel), self.true_gyro.tobytes(), self.true_accel.tobytes(),
                self._gyro_fs(), self._accel_fs(), self.gyro_cutoffs_hz(), self.temperature_c,
                self.temperature_drift_c_per_s, self._t_origin, id(self._profile),
                self._profile_t0, self.gyro_temp_coeff.tobytes(), self.gyro_temp_ref_c,
                self.gyro_noise_factor)

    def _drop_block(self) -> None:
        if self._block is not None:
            self._block.drop(self._lowpass)
            self._block = None

    def _compute_block(self, n: int, period: float, key: tuple[Any, ...]) -> SampleBlock:
        """The next ``n`` grid samples from grid index ``self._grid_k`` on."""
        k0 = self._grid_k
        times = self._grid_t0 + (k0 + np.arange(n)) * period
        temp = np.asarray(self.temperature_at(times), dtype=np.float64)
        dtemp = temp - self.temperature_c
        gyro = np.broadcast_to(self.true_gyro, (n, 3)).copy()
        accel = np.broadcast_to(self.true_accel, (n, 3)).copy()
        noise: list[tuple[Lookahead, np.ndarray] | None] = []
        for gen, out in ((self._gen_gyro, gyro), (self._gen_accel, accel)):
            if not isinstance(gen, Lookahead):
                noise.append(None)
                continue
            drawn = gen.next(n)
            noise.append((gen, drawn))
            out += drawn + gen.gen.temperature_term(dtemp) if np.any(dtemp) else drawn
        if np.any(self.gyro_temp_coeff):
            gyro += (temp - self.gyro_temp_ref_c)[:, None] * self.gyro_temp_coeff[None, :]
        if self.gyro_noise_factor > 1.0 and self._odr > 0:
            fs_true = self._odr * (1.0 + self.odr_error)
            extra = self._white_density() * math.sqrt(self.gyro_noise_factor**2 - 1.0)
            gyro += self._rng_knock.standard_normal((n, 3)) * (extra * math.sqrt(fs_true))
        lpf = None
        if self._mode != "both":
            gyro[:] = 0.0
        else:
            gyro_in = gyro
            gyro, zi0 = self._lowpass.filter(self._odr, self.gyro_cutoffs_hz(), gyro_in)
            lpf = None if zi0 is None else (zi0, gyro_in)
        raw = np.empty((n, 6), dtype="<i2")
        raw[:, :3] = _quantize(gyro, R.gyro_scale_rad_s(self._gyro_fs()))
        raw[:, 3:] = _quantize(accel, R.accel_scale_m_s2(self._accel_fs()))
        return SampleBlock(key, k0, k0, times, temp, raw, tuple(noise), lpf)

    # ------------------------------------------------------------------ the magnetometer
    def _mag_sample(self) -> np.ndarray:
        """The field the magnetometer die measures now [tesla]: in its frame, with its noise."""
        b_die = R.MAG_TO_AG.T @ self.mag_field
        if self.mag_noise > 0:
            b_die = b_die + self._rng_mag.normal(0.0, self.mag_noise, 3)
        return b_die
