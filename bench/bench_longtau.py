"""Benchmark: TOTDEV and Thêo1 on a 3 h record at 400 Hz (4.32 M samples x 6 axes).

Not a test: run by hand, ``python bench/bench_longtau.py [--samples N] [--axes C]
[--prefix P]``. Synthetic gyro-like data per axis (white rate noise + rate random walk +
bias). In the same run it times:

* ours: ``allan.totdev`` and ``allan.theo1`` (``taus='octave'``, noise type identified) on
  the whole record, every axis, end to end (results with intervals);
* the direct sums on a prefix of ``P`` samples (one axis): ``total.totvar_sums_direct``
  (O(N) per m) and ``theo.theo1_sums_direct`` (O(N m) per m, at the octave factors the
  prefix allows), extrapolated to the full record and every axis by their cost models
  ``sum_m N`` and ``sum_m (N - m) m / 2`` fitted on the prefix (per-term cost);
* the agreement of ours with the direct sums on the prefix (largest relative difference).

Target: ``theo1`` and ``totdev`` each <= 60 s for 4.32 M samples x 6 axes. Each line gives
the wall time, the CPU time of this process (``theo1`` runs two columns at a time) and the
load average around it (the machine is shared: wall time under load is not the code's).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from allan_ros import allan  # noqa: E402
from allan_ros.allan import theo, total  # noqa: E402
from allan_ros.allan.result import AllanResult  # noqa: E402


def _data(n: int, c: int, seed: int = 29) -> np.ndarray:
    rng = np.random.default_rng(seed)
    white = 1e-3 * rng.standard_normal((n, c))
    rrw = 1e-7 * np.cumsum(rng.standard_normal((n, c)), axis=0)
    return white + rrw + 0.01


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--samples", type=int, default=4_320_000)
    ap.add_argument("--axes", type=int, default=6)
    ap.add_argument("--fs", type=float, default=400.0)
    ap.add_argument("--prefix", type=int, default=60_000)
    args = ap.parse_args()
    y = _data(args.samples, args.axes)
    fs = args.fs

    def timed(name: str, fn: Callable[..., AllanResult]) -> tuple[AllanResult, float]:
        load0 = os.getloadavg()[0]
        t0, c0 = time.perf_counter(), time.process_time()
        res = fn(y, fs)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        print(f"{name:7s} ours: {args.samples} x {args.axes}, {res.m.size} taus: "
              f"wall {wall:.1f} s, cpu {cpu:.1f} s (load {load0:.1f} -> "
              f"{os.getloadavg()[0]:.1f})", flush=True)
        return res, wall

    rt, t_tot = timed("totdev", allan.totdev)
    r1, t_theo = timed("theo1", allan.theo1)

    # the direct sums on a prefix, one axis, extrapolated by their cost models
    xp, _ = allan.phase_record(y[:args.prefix, :1], fs)
    npf = xp.shape[0]
    mt = rt.m[rt.m <= (npf - 1) // 2]
    t0 = time.perf_counter()
    dt = total.totvar_sums_direct(xp, mt)
    c_tot = (time.perf_counter() - t0) / (mt.size * npf)
    m1 = r1.m[r1.m <= npf - 2]
    t0 = time.perf_counter()
    d1 = theo.theo1_sums_direct(xp, m1)
    c_theo = (time.perf_counter() - t0) / float(np.sum((npf - m1) * (m1 // 2)))
    n_full = args.samples + 1
    est_tot = c_tot * rt.m.size * n_full * args.axes
    est_theo = c_theo * float(np.sum((n_full - r1.m) * (r1.m // 2))) * args.axes
    print(f"totdev  direct (prefix {args.prefix}, extrapolated): {est_tot:.1f} s")
    print(f"theo1   direct (prefix {args.prefix}, extrapolated): {est_theo:.3g} s "
          f"({est_theo / 86400:.3g} days)")
    e_tot = float(np.max(np.abs(total.totvar_sums(xp, mt) / dt - 1)))
    e_theo = float(np.max(np.abs(theo.theo1_sums(xp, m1) / d1 - 1)))
    print(f"agreement on the prefix: totvar rel {e_tot:.2g}, theo1 rel {e_theo:.2g}")
    print(f"target <= 60 s each: totdev {'met' if t_tot <= 60 else 'NOT met'}, "
          f"theo1 {'met' if t_theo <= 60 else 'NOT met'}")


if __name__ == "__main__":
    main()
