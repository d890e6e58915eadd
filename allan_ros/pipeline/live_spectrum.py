"""The live analyzer's spectrum: a Welch PSD of the static, gap-free pieces, in bounded memory.

The offline analysis looks at the samples' spectrum before the Allan fit
(:mod:`allan_ros.model.psd_evidence`: lines, the white floor, a low-pass corner or skirt) and
lets it steer the fit (:mod:`allan_ros.model.evidence_rules`). The live analyzer keeps no
samples, so it keeps their spectrum instead: :class:`SpectrumAccumulator` takes the same pieces
as the Allan sums (:class:`allan_ros.pipeline.streaming.StreamingAnalyzer`) and sums Hann
periodograms of :func:`~allan_ros.model.psd_evidence.welch_segment` samples (the offline
segment of a long record: 2^ceil(log2(64 fs)), 69 s at 238 Hz) with 50 % overlap, each less its
least-squares line, as ``scipy.signal.welch`` does; a segment never spans two pieces (a gap or
a motion ends it). The first segment's values also give the quantization step (a driver's LSB:
the offline rule on one segment's values), so Q is admitted live as offline. Its mean is the
Welch PSD of the pooled static data: over one piece it is ``scipy.signal.welch`` of that piece
(1.2e-12 apart; ``test/test_live_spectrum.py`` pins 1e-10), which is what the offline evidence
takes of a record's longest window.

Memory: one segment of samples and one spectrum per column (at 952 Hz, 2^16 samples: 1.5 MB and
0.8 MB per three-axis sensor), whatever the length of the stream. CPU: a detrend, a window and a
real FFT per half segment of samples: 14 ms for a three-axis sensor at 2^16 samples on this
2-core machine (measured beside a CI run and three CPU hogs), every 34 s at 952 Hz, under 0.1 %
of a core for both sensors.
"""

from __future__ import annotations

import numpy as np

from allan_ros.model.psd_evidence import (
    AxisEvidence,
    linear_detrend,
    quantization_step,
    spectrum_evidence,
    welch_segment,
)

__all__ = ["SpectrumAccumulator", "evidence_of_psd"]


class SpectrumAccumulator:
    """Welch PSD of a stream of gap-free pieces of ``columns`` rate columns at ``fs`` [Hz]
    (module docstring); ``nperseg`` [samples] defaults to the offline evidence's segment."""

    def __init__(self, fs: float, columns: int, nperseg: int | None = None) -> None:
        from scipy.signal import get_window

        if not (fs > 0 and np.isfinite(fs)):
            raise ValueError(f"fs must be a positive rate, got {fs!r}")
        self.fs = float(fs)
        self.nperseg = int(nperseg or welch_segment(self.fs))
        if self.nperseg < 8 or self.nperseg % 2:
            raise ValueError(f"nperseg must be an even number >= 8, got {self.nperseg}")
        self.columns = int(columns)
        self._hop = self.nperseg // 2
        # scipy's 'hann' (periodic) window and its density scaling, as scipy.signal.welch
        self._window = np.asarray(get_window("hann", self.nperseg), dtype=np.float64)
        self._scale = 1.0 / (self.fs * float(np.sum(self._window ** 2)))
        self._detrend = linear_detrend(self.nperseg)
        self._buf = np.empty((self.nperseg, self.columns))
        self._fill = 0
        self._sum = np.zeros((self.nperseg // 2 + 1, self.columns))
        self.segments = 0
        #: per column the values' grid step found on the first segment
        #: (:func:`~allan_ros.model.psd_evidence.quantization_step`; None: no grid), None before
        self.steps: list[float | None] | None = None

    @staticmethod
    def bytes_for(nperseg: int, columns: int) -> int:
        """The bytes an accumulator of ``nperseg`` samples and ``columns`` columns keeps."""
        return 8 * (nperseg * (columns + 1) + (nperseg // 2 + 1) * columns)

    @classmethod
    def segment_within(cls, fs: float, columns: int, max_bytes: int) -> int:
        """The offline segment at ``fs`` (:func:`welch_segment`), halved until an accumulator
        of ``columns`` columns fits in ``max_bytes`` (at least 64)."""
        nper = welch_segment(fs)
        while nper > 64 and cls.bytes_for(nper, columns) > max_bytes:
            nper //= 2
        return nper

    def reset(self) -> None:
        """No segments, no partial segment."""
        self._sum[:] = 0.0
        self._fill = 0
        self.segments = 0
        self.steps = None

    def add(self, x: np.ndarray, new_piece: bool = False) -> None:
        """Samples ``x`` (n, columns) continuing the current piece, or starting a new one
        (``new_piece``: the partial segment of the last one is dropped)."""
        x = np.asarray(x, dtype=np.float64).reshape(-1, self.columns)
        if new_piece:
            self._fill = 0
        i, n = 0, x.shape[0]
        while i < n:
            take = min(self.nperseg - self._fill, n - i)
            self._buf[self._fill:self._fill + take] = x[i:i + take]
            self._fill += take
            i += take
            if self._fill == self.nperseg:
                self._segment()
                self._buf[:self._hop] = self._buf[self._hop:]
                self._fill = self._hop

    def _segment(self) -> None:
        if self.steps is None:     # the values as recorded: the offline evidence's step
            self.steps = [quantization_step(self._buf[:, c]) for c in range(self.columns)]
        seg = self._detrend(self._buf.T) * self._window
        p = np.abs(np.fft.rfft(seg, axis=-1)) ** 2 * self._scale
        p[:, 1:-1] *= 2.0          # one-sided; DC and Nyquist once (nperseg even)
        self._sum += p.T
        self.segments += 1

    def psd(self) -> tuple[np.ndarray, np.ndarray, int] | None:
        """``(f [Hz], S (bins, columns) [u^2/Hz], segments)``: the Welch PSD so far; None
        before the first segment."""
        if not self.segments:
            return None
        f = np.fft.rfftfreq(self.nperseg, 1.0 / self.fs)
        return f, self._sum / self.segments, self.segments

    def evidence(self) -> list[AxisEvidence] | None:
        """:func:`evidence_of_psd` of the PSD so far (with the grid steps); None before the
        first segment."""
        got = self.psd()
        return None if got is None else evidence_of_psd(*got, self.fs, self.steps)


def evidence_of_psd(f: np.ndarray, psd: np.ndarray, segments: int, fs: float,
                    steps: list[float | None] | None = None) -> list[AxisEvidence]:
    """Per column of ``psd`` (bins, columns) [u^2/Hz] at the frequencies ``f`` [Hz], the mean
    of ``segments`` periodograms, with the column's grid step from ``steps``:
    :func:`~allan_ros.model.psd_evidence.spectrum_evidence`."""
    psd = np.asarray(psd, dtype=np.float64).reshape(len(f), -1)
    steps = list(steps) if steps is not None else [None] * psd.shape[1]
    return [spectrum_evidence(f, psd[:, c], segments, fs, steps[c])
            for c in range(psd.shape[1])]
