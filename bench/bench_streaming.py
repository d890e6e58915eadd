"""Benchmark of the live analysis (not a test): CPU per sample and memory over a simulated day.

Usage::

    PYTHONPATH=. python bench/bench_streaming.py [--hours 24] [--rt-seconds 120]

Part 1 (real time): a :class:`~pipeline.streaming.StreamingAnalyzer` with the default settings
(952 Hz, 6 axes, tau_max 1000 s) is first filled with 2100 s of still data, so that every
averaging factor of the grid is active (the worst case), then fed ``--rt-seconds`` of data in
batches of 50 samples, as a node's subscription callback would; the CPU time per sample and the
fraction of one core at 952 Hz are printed.

Part 2 (a day): ``--hours`` of synthetic still data with a 30 s walking burst every two hours are
fed in batches of 100 s; the process RSS, the accumulators' buffers and the CPU time are printed
along the way. RSS must stop growing once the angle buffers are full (after ~2000 s).
"""

from __future__ import annotations

import argparse
import resource
import time

import numpy as np
from _common import rss_mb

from allan_ros.pipeline.pooling import accumulator_bytes
from allan_ros.pipeline.streaming import StreamingAnalyzer
from allan_ros.pipeline.streaming_types import StreamingConfig

BASE_RSS = 0.0
FS = 952.0
G = 9.80665


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


class Source:
    """Synthetic 6-axis IMU at rest: white noise, bias random walk, optional walking bursts."""

    def __init__(self, seed: int = 0) -> None:
        self.rng = np.random.default_rng(seed)
        self.k = 0
        self.gb = np.array([0.02, -0.01, 0.005])
        self.ab = np.array([0.2, -0.1, G])

    def next(self, n: int, walking: tuple[float, float] | None = None
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        rng = self.rng
        t = (self.k + np.arange(n)) / FS
        self.k += n
        gw = np.cumsum(rng.standard_normal((n, 3)), axis=0) * 2e-7
        aw = np.cumsum(rng.standard_normal((n, 3)), axis=0) * 1e-6
        gyro = self.gb + gw + 0.005 * rng.standard_normal((n, 3))
        accel = self.ab + aw + 0.03 * rng.standard_normal((n, 3))
        self.gb = self.gb + gw[-1]
        self.ab = self.ab + aw[-1]
        if walking is not None:
            sl = (t >= walking[0]) & (t < walking[1])
            w = 2 * np.pi * 1.8 * t[sl]
            accel[sl, 2] += 2.5 * np.sin(w)
            gyro[sl, 2] += 0.6 * np.sin(w / 2)
        return t, gyro, accel


def realtime(rt_seconds: float) -> None:
    an = StreamingAnalyzer(StreamingConfig(fs=FS))
    src = Source(1)
    big = int(100 * FS)
    for _ in range(21):                                   # 2100 s: all m active
        an.add(*src.next(big))
    assert an.m is not None
    n_batches = int(rt_seconds * FS / 50)
    batches = [src.next(50) for _ in range(n_batches)]
    c0 = time.process_time()
    w0 = time.perf_counter()
    for t, g, a in batches:
        an.add(t, g, a)
    cpu = time.process_time() - c0
    wall = time.perf_counter() - w0
    n = n_batches * 50
    per = cpu / n
    print("== real time: batches of 50 samples, 952 Hz, gyro + accel (6 axes) ==")
    print(f"averaging factors: {an.m.size} (tau {an.m[0] / FS:.4g} .. {an.m[-1] / FS:.4g} s)")
    print(f"samples fed: {n} ({n / FS:.0f} s of data) after 2100 s of warm-up")
    print(f"CPU per sample: {per * 1e6:.2f} us  (wall {wall / n * 1e6:.2f} us)")
    print(f"CPU per batch of 50: {per * 50 * 1e3:.3f} ms")
    print(f"fraction of one core at {FS:.0f} Hz: {100 * per * FS:.2f} %  (target < 5 %)")
    print(f"state: {an.status().state}, committed {an.counters.static_time_s:.0f} s")


def day(hours: float) -> None:
    print(f"\n== {hours:g} h of data in batches of 100 s ==")
    print(f"RSS of the interpreter with numpy/scipy/allan_ros imported: {BASE_RSS:.1f} MB")
    r0 = rss_mb()
    an = StreamingAnalyzer(StreamingConfig(fs=FS))
    src = Source(2)
    big = int(100 * FS)
    total = int(hours * 3600 * FS)
    fed = 0
    c0 = time.process_time()
    w0 = time.perf_counter()
    next_report = 0.0
    rss_after_fill = None
    print(f"RSS before: {r0:.1f} MB; accumulator buffers: "
          f"{2 * an.gyro_accumulator.nbytes / 1e6:.1f} MB allocated "  # type: ignore[union-attr]
          f"(bound {accumulator_bytes(FS, 1000.0, 6) / 1e6:.1f} MB)")
    print(f"{'sim h':>6} {'RSS MB':>8} {'CPU s':>8} {'windows':>8} {'static h':>9}")
    while fed < total:
        n = min(big, total - fed)
        t_start = fed / FS
        walking = None
        if round(t_start) % 7200 == 3600:                  # a 30 s walk every 2 h
            walking = (t_start + 20.0, t_start + 50.0)
        an.add(*src.next(n, walking))
        fed += n
        if fed / FS >= 2500 and rss_after_fill is None:
            rss_after_fill = rss_mb()
        if fed / FS / 3600.0 >= next_report or fed >= total:
            c = an.counters
            print(f"{fed / FS / 3600:6.2f} {rss_mb():8.1f} {time.process_time() - c0:8.1f} "
                  f"{c.windows:8d} {c.static_time_s / 3600:9.3f}", flush=True)
            next_report += 2.0
    cpu = time.process_time() - c0
    wall = time.perf_counter() - w0
    res = an.gyro_result()
    print(f"CPU {cpu:.1f} s, wall {wall:.1f} s for {fed} samples "
          f"({cpu / fed * 1e6:.2f} us/sample in big batches)")
    filled = "n/a (run shorter than 2500 s)" if rss_after_fill is None else \
        f"{rss_after_fill:.1f} MB"
    print(f"RSS: after 2500 s {filled}, at the end {rss_mb():.1f} MB, "
          f"peak {peak_rss_mb():.1f} MB")
    if res is not None:
        i = int(np.argmin(np.abs(res.tau - 1.0)))
        print(f"gyro OADEV at tau = {res.tau[i]:.3g} s: {res.dev[i]} rad/s "
              f"(white 0.005 rad/s per sample -> 0.005/sqrt(m) = "
              f"{0.005 / np.sqrt(res.m[i]):.4e} expected)")
        print(f"largest tau with terms: {res.tau[-1]:.0f} s, {res.n[-1]} terms")
    print(f"status: {an.status().counters}")


def main() -> None:
    global BASE_RSS
    BASE_RSS = rss_mb()
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--hours", type=float, default=24.0)
    ap.add_argument("--rt-seconds", type=float, default=120.0)
    args = ap.parse_args()
    realtime(args.rt_seconds)
    day(args.hours)


if __name__ == "__main__":
    main()
