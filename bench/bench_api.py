"""Benchmark of the public call ``allan.oadev(x, fs, taus='all')`` (not a test).

Run by hand: ``python bench/bench_api.py [--repeat 3] [--n 514000] [--axes 3]``. Times, in the
same run, on synthetic gyro rates (white rate noise + rate random walk + bias, per axis):

* ours: the whole public call ``allan.oadev(rate, fs, taus='all')`` (integration to the angle,
  the FFT sums engine, noise identification, Greenhall EDF, chi-square bounds), median of
  ``--repeat`` runs, with its phases (engine, identification + EDF, bounds) from one more run;
* the direct numpy loop: one vectorised O(N) second difference of the angle per m (the
  deviations only, no bounds), timed on a sample of m and extrapolated to every m by the sum
  of (N - 2m), as ``bench/bench_allan.py`` does.

``--kinds mdev hdev`` adds those estimators with ``taus='all'`` on ``--n-other`` samples: they
have no FFT form here (a direct O(N) loop per m), so their ratio to the direct loop is ~1.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from _common import direct_loop  # noqa: E402

from allan_ros.allan import deviations as allan
from allan_ros.allan import noise_ident  # noqa: E402
from allan_ros.allan.confidence import confidence_bounds  # noqa: E402
from allan_ros.allan.edf_array import kind_edf  # noqa: E402
from allan_ros.allan.phase import phase_from  # noqa: E402
from allan_ros.allan.taus import tau_grid  # noqa: E402


def rates(n: int, axes: int, fs: float, seed: int) -> np.ndarray:
    """Synthetic gyro rate [rad/s], (n, axes): white N = 4e-3 rad/s/sqrt(Hz), rate random
    walk K = 2e-5 rad/s^2/sqrt(Hz), a bias per axis."""
    rng = np.random.default_rng(seed)
    out = np.empty((n, axes))
    for k in range(axes):
        out[:, k] = (rng.standard_normal(n) * 4e-3 * np.sqrt(fs)
                     + np.cumsum(rng.standard_normal(n)) * (2e-5 / np.sqrt(fs)) + 0.01 * (k + 1))
    return out



def direct_mod_loop(x: np.ndarray, ms: np.ndarray) -> None:
    """The direct loop of MVAR: second differences of the m-point moving sums of x."""
    n = x.shape[0]
    cs = np.concatenate([np.zeros((1, x.shape[1])), np.cumsum(x, axis=0)])
    for m in ms.tolist():
        s = cs[m:] - cs[:-m]
        d = s[2 * m:] - 2.0 * s[m:n + 1 - 2 * m] + s[:n + 1 - 3 * m]
        np.einsum("ij,ij->j", d, d)


def direct_hdev_loop(x: np.ndarray, ms: np.ndarray) -> None:
    """The direct loop of the (non-overlapping) Hadamard variance: third differences at
    stride m."""
    n = x.shape[0]
    for m in ms.tolist():
        d = x[3 * m::m] - 3.0 * x[2 * m:n - m:m][: (n - 3 * m - 1) // m + 1]
        k = d.shape[0]
        d = d + 3.0 * x[m:n - 2 * m:m][:k] - x[:n - 3 * m:m][:k]
        np.einsum("ij,ij->j", d, d)


def timed_direct(x: np.ndarray, ms: np.ndarray, loop, work, k: int = 24,
                 cpu: list | None = None) -> float:
    """Direct-loop time for every m of ``ms`` from a sample of ``k`` of them (its CPU time,
    extrapolated the same way, appended to ``cpu`` if given)."""
    rng = np.random.default_rng(1)
    sample = np.unique(np.concatenate([ms[:4], rng.choice(ms, size=min(k, ms.size),
                                                            replace=False), ms[-2:]]))
    loop(x[:1000], ms[:1])
    t0, c0 = time.perf_counter(), time.process_time()
    loop(x, sample)
    dt, dc = time.perf_counter() - t0, time.process_time() - c0
    scale = float(work(ms).sum()) / float(work(sample).sum())
    if cpu is not None:
        cpu.append(dc * scale)
    return dt * scale


def phases(rate: np.ndarray, fs: float) -> dict[str, float]:
    """One more oadev-equivalent run split into its phases (the calls oadev makes)."""
    out = {}
    t0 = time.perf_counter()
    x = phase_from(rate, fs, "rate")
    m = tau_grid(rate.shape[0], fs, "all")
    out["integrate"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    var, cnt = allan._variances("oadev", x, m, fs)
    out["engine (FFT sums)"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    ident = noise_ident.ident_sums(x, noise_ident.ident_points(m))
    out["identification sums"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    _, edf = noise_ident.identify(kind_edf("oadev", x.shape[0], True), ident, cnt, m)
    out["rule + Greenhall EDF"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    confidence_bounds(np.sqrt(np.maximum(var, 0.0)), edf, 0.683)
    out["chi-square bounds"] = time.perf_counter() - t0
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=514_000)
    ap.add_argument("--axes", type=int, default=3)
    ap.add_argument("--fs", type=float, default=100.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--kinds", nargs="*", default=[], choices=["mdev", "hdev"])
    ap.add_argument("--n-other", type=int, default=20_000)
    args = ap.parse_args()
    print(f"load average at start: {os.getloadavg()[0]:.2f} (2 cores)")
    rate = rates(args.n, args.axes, args.fs, seed=3)
    times, cpus = [], []
    for _ in range(args.repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        res = allan.oadev(rate, args.fs, taus="all")
        times.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    t_ours = float(np.median(times))
    c_ours = float(np.median(cpus))
    ms = res.m
    x = phase_from(rate, args.fs, "rate")
    c_direct: list = []
    t_direct = timed_direct(x, ms, direct_loop, lambda m: args.n - 2 * m, cpu=c_direct)
    print(f"oadev(taus='all') on {args.n:,} x {args.axes}: {ms.size:,} taus")
    print(f"  ours, the whole public call: median {t_ours:.2f} s of {args.repeat} "
          f"(min {min(times):.2f}, max {max(times):.2f}); CPU (both threads) median "
          f"{c_ours:.2f} s")
    for k, v in phases(rate, args.fs).items():
        print(f"    {k:22s} {v:6.2f} s")
    print(f"  direct numpy loop (deviations only, extrapolated): {t_direct:.1f} s  "
          f"-> ours is {t_direct / t_ours:.0f}x faster (target >= 250x); CPU "
          f"{c_direct[0]:.1f} s -> {c_direct[0] / c_ours:.0f}x")
    for kind in args.kinds:
        r = rates(args.n_other, args.axes, args.fs, seed=4)
        t0, c0 = time.perf_counter(), time.process_time()
        got = getattr(allan, kind)(r, args.fs, taus="all")
        t_k, c_k = time.perf_counter() - t0, time.process_time() - c0
        xk = phase_from(r, args.fs, "rate")
        c_d: list = []
        if kind == "mdev":
            t_d = timed_direct(xk, got.m, direct_mod_loop, lambda m: args.n_other - 3 * m,
                               cpu=c_d)
        else:
            t_d = timed_direct(xk, got.m, direct_hdev_loop, lambda m: args.n_other // m,
                               cpu=c_d)
        print(f"  {kind}(taus='all') on {args.n_other:,} x {args.axes} ({got.m.size:,} taus): "
              f"{t_k:.2f} s, CPU {c_k:.2f} s (no FFT form: a direct loop per m inside); the "
              f"direct numpy loop (deviations only) {t_d:.2f} s, CPU {c_d[0]:.2f} s -> ours "
              f"{t_d / t_k:.2f}x")
    print(f"load average at end: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
