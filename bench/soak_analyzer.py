"""Soak of the live analyzer (not a test): a simulated day at 952 Hz with bad input, RSS over time.

Usage::

    PYTHONPATH=. python bench/soak_analyzer.py [--hours 24] [--tau-max 1000]

A still IMU (white noise + bias) with a 30 s motion burst every 2 h, a 0.5 s gap every hour,
about one NaN/inf sample in 20 000, one duplicated and one late (out-of-order, 0.5 s old) sample
in 50 000, is fed to :class:`~pipeline.streaming.StreamingAnalyzer` (default settings: 6 axes,
tau_max 1000 s) in batches of 20-3000 samples, as fast as the host goes. Printed every simulated
hour: process RSS, the accumulators' buffers, counters, CPU time. The RSS must stop growing once
the angle buffers are full (after ~2000 s); the counters must match what was injected.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from _common import rss_mb

from allan_ros.pipeline.streaming import StreamingAnalyzer
from allan_ros.pipeline.streaming_types import StreamingConfig

FS = 952.0
BLOCK_S = 100.0


def block(k: int, rng: np.random.Generator, t0: float) -> tuple[np.ndarray, ...]:
    """Samples of block ``k`` (BLOCK_S seconds) and the injected bad-sample counts."""
    n = int(BLOCK_S * FS)
    start = k * BLOCK_S
    t = t0 + start + np.arange(n) / FS
    gyro = rng.normal(0.0, 0.004, (n, 3)) + [0.01, -0.02, 0.005]
    accel = rng.normal(0.0, 0.02, (n, 3)) + [0.0, 0.0, 9.80665]
    if int(start) % 7200 == 3600:                       # a 30 s motion burst every 2 h
        ph = np.arange(int(30 * FS)) / FS
        gyro[: ph.size, 2] += 1.5 * np.sin(2 * np.pi * 0.7 * ph)
        accel[: ph.size, 0] += 3.0 * np.sin(2 * np.pi * 1.3 * ph)
    bad = rng.choice(n, n // 20_000, replace=False)
    gyro[bad[::2], 0] = np.nan
    accel[bad[1::2], 2] = np.inf
    order = np.arange(n)
    dup = np.sort(rng.choice(n, n // 50_000, replace=False))
    late = np.sort(rng.choice(np.arange(1000, n), n // 50_000, replace=False))
    order = np.insert(order, dup + 1, dup)
    order = np.insert(order, np.searchsorted(order, late), late - 476)
    return t, gyro, accel, order, np.array([bad.size, dup.size, late.size])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=24.0)
    ap.add_argument("--tau-max", type=float, default=1000.0)
    args = ap.parse_args()
    rng = np.random.default_rng(1)
    an = StreamingAnalyzer(StreamingConfig(fs=FS, tau_max_s=args.tau_max))
    n_blocks = int(round(args.hours * 3600 / BLOCK_S))
    injected = np.zeros(3, np.int64)
    gap = 0.0
    cpu0, wall0 = time.process_time(), time.perf_counter()
    print(f"# {args.hours} h at {FS} Hz, tau_max {args.tau_max} s; RSS at start {rss_mb():.1f} MB")
    print("#  sim_h   rss_MB  acc_MB  accepted     nan  dup  ooo  gaps  windows  cpu_s")
    rss: list[float] = []
    for k in range(n_blocks):
        if k and int(k * BLOCK_S) % 3600 == 0:
            gap += 0.5                                  # a 0.5 s gap every hour
        t, g, a, order, inj = block(k, rng, 1.7e9 + gap)
        injected += inj
        pos = 0
        while pos < order.size:
            step = int(rng.integers(20, 3000))
            sel = order[pos:pos + step]
            pos += step
            an.add(t[sel], g[sel], a[sel])
        if int((k + 1) * BLOCK_S) % 3600 == 0 or k == n_blocks - 1:
            c = an.counters
            acc = (an.gyro_accumulator.nbytes + an.accel_accumulator.nbytes) / 1e6
            rss.append(rss_mb())
            print(f"{(k + 1) * BLOCK_S / 3600:7.1f} {rss[-1]:8.1f} {acc:7.1f} {c.accepted:9d} "
                  f"{c.rejected_nan:7d} {c.rejected_duplicate:4d} {c.rejected_out_of_order:4d} "
                  f"{c.gaps:5d} {c.windows:8d} {time.process_time() - cpu0:6.0f}", flush=True)
    an.flush()
    c = an.counters
    wall = time.perf_counter() - wall0
    print(f"# injected bad {injected[0]}, duplicates {injected[1]}, late {injected[2]}; "
          f"counted nan {c.rejected_nan}, dup {c.rejected_duplicate}, "
          f"out-of-order {c.rejected_out_of_order}")
    after = rss[min(1, len(rss) - 1):]
    print(f"# RSS after the first hour: min {min(after):.1f} MB, max {max(after):.1f} MB; "
          f"wall {wall:.0f} s ({args.hours * 3600 / wall:.0f}x real time)")
    res = an.gyro_result()
    if res is not None:
        print(f"# gyro ADEV at tau = {res.tau[0]:.4g} s: {res.dev[0]} rad/s; longest tau "
              f"{res.tau[-1]:.0f} s")


if __name__ == "__main__":
    main()
