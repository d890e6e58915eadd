"""Benchmark of the IMU readers (not a test).

Writes MCAP files of simulated 400 Hz ``sensor_msgs/msg/Imu`` (1 M messages and 4.32 M = 3 h)
into a temporary directory with the ``mcap`` library (zstd chunks of 1 MiB, as rosbag2 writes
them), then reads each in a fresh subprocess with

* the vectorised fast path (``allan_ros.io.read_bag``),
* rosbags (``read_bag(..., fast=False)``) on a 200 k message file, extrapolated,

and prints messages per second (wall and CPU time: other jobs on the 2 cores inflate the wall
time) and the peak resident memory of the reading process (VmHWM of /proc/self/status;
``ru_maxrss`` would include the forking parent) next to the size of the output arrays.

Usage: ``python bench/bench_read.py [--sizes 1000000 4320000] [--rosbags-n 200000]
[--dir DIR]``
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from allan_ros.io.bags import typestore  # noqa: E402
from allan_ros.io.writers import imu_cdr_payloads  # noqa: E402
from allan_ros.samples import ImuSamples  # noqa: E402

FS = 400.0
BLOCK = 100_000


def write_bench_mcap(path: Path, n: int, seed: int = 0) -> float:
    """Write n messages in blocks (bounded memory); returns the seconds it took."""
    from mcap.writer import CompressionType, Writer

    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    start_ns = 1_700_000_000_000_000_000
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=1 << 20, compression=CompressionType.ZSTD)
        w.start(profile="ros2", library="allan_ros bench")
        msgdef = typestore().generate_msgdef("sensor_msgs/msg/Imu", ros_version=2)[0]
        sid = w.register_schema("sensor_msgs/msg/Imu", "ros2msg", msgdef.encode())
        cid = w.register_channel("/imu/data_raw", "cdr", sid)
        for b0 in range(0, n, BLOCK):
            m = min(BLOCK, n - b0)
            ns = start_ns + (b0 + np.arange(m, dtype=np.int64)) * 2_500_000
            # quantised like a real 16-bit IMU: compresses as real data does
            gyro = np.round(rng.normal(0, 0.01, (m, 3)) / 1.527e-4) * 1.527e-4
            accel = np.round((rng.normal(0, 0.02, (m, 3)) + [0, 0, 9.80665]) / 5.985e-4)
            s = ImuSamples(ns * 1e-9, gyro, accel * 5.985e-4, "imu_link")
            pl = imu_cdr_payloads(s, stamps_ns=ns)
            for i, lg in enumerate(ns.tolist()):
                w.add_message(cid, log_time=lg, data=pl[i].tobytes(), publish_time=lg,
                              sequence=b0 + i)
        w.finish()
    return time.perf_counter() - t0


def _hwm_kib() -> int:
    """Peak resident set size of this process [KiB] (VmHWM; ru_maxrss as a fallback)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1])
    except OSError:
        pass
    return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)


def child(path: str, fast: bool) -> None:
    """Read one file and print a JSON line (run in a fresh interpreter)."""
    from allan_ros.io import read_bag

    rss0 = _hwm_kib()
    t0 = time.perf_counter()
    c0 = time.process_time()
    m0 = time.thread_time()
    res = read_bag(path, fast=fast)
    dt = time.perf_counter() - t0
    cpu = time.process_time() - c0
    main_cpu = time.thread_time() - m0
    (s, meta), = res.values()
    out_bytes = s.t.nbytes + s.gyro.nbytes + s.accel.nbytes
    rss = _hwm_kib()
    print(json.dumps({
        "n": len(s), "seconds": dt, "msgs_per_s": len(s) / dt, "reader": meta["reader"],
        "cpu_s": cpu, "msgs_per_cpu_s": len(s) / cpu, "main_thread_cpu_s": main_cpu,
        "peak_rss_mib": rss / 1024, "rss_before_read_mib": rss0 / 1024,
        "output_mib": out_bytes / 2**20, "lost": meta["lost"],
    }))


def run_child(path: Path, fast: bool) -> dict:
    cmd = [sys.executable, __file__, "--child", str(path)] + ([] if fast else ["--rosbags"])
    out = subprocess.run(cmd, capture_output=True, text=True, check=True,
                         env={**os.environ, "PYTHONPATH": str(ROOT)})
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1_000_000, 4_320_000])
    ap.add_argument("--rosbags-n", type=int, default=200_000)
    ap.add_argument("--dir", type=Path, default=None)
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--rosbags", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child(args.child, fast=not args.rosbags)
        return
    with tempfile.TemporaryDirectory(dir=args.dir) as tmp:
        rows = []
        for n in sorted(set(args.sizes + [args.rosbags_n])):
            path = Path(tmp) / f"imu_{n}.mcap"
            wt = write_bench_mcap(path, n)
            size = path.stat().st_size
            print(f"wrote {n:>9,} msgs ({n / FS / 3600:.2f} h at 400 Hz) in {wt:6.1f} s, "
                  f"{size / 2**20:7.1f} MiB", flush=True)
            if n in args.sizes:
                r = run_child(path, fast=True)
                rows.append(("fast", n, r))
                print(f"  fast    : {r['seconds']:6.2f} s  {r['msgs_per_s'] / 1e6:5.2f} M msgs/s"
                      f" (CPU {r['cpu_s']:.2f} s = {r['msgs_per_cpu_s'] / 1e6:.2f} M msgs/CPU-s;"
                      f" main thread {r['main_thread_cpu_s']:.2f} s, the rest is decompression"
                      " in the prefetch thread)"
                      f"  peak RSS {r['peak_rss_mib']:7.1f} MiB (interpreter+imports "
                      f"{r['rss_before_read_mib']:.0f} MiB, output arrays "
                      f"{r['output_mib']:.0f} MiB)", flush=True)
            if n == args.rosbags_n:
                r = run_child(path, fast=False)
                rows.append(("rosbags", n, r))
                print(f"  rosbags : {r['seconds']:6.2f} s  {r['msgs_per_s'] / 1e3:5.1f} k msgs/s"
                      f" (CPU {r['cpu_s']:.2f} s)"
                      f"  peak RSS {r['peak_rss_mib']:7.1f} MiB", flush=True)
            path.unlink()
        rb = [r for k, _n, r in rows if k == "rosbags"]
        if rb:
            rate = rb[0]["msgs_per_s"]
            for k, n, r in rows:
                if k == "fast":
                    print(f"{n:>9,} msgs: fast {r['seconds']:.2f} s, rosbags extrapolated "
                          f"{n / rate:.0f} s -> speed-up x{rate and r['msgs_per_s'] / rate:.0f}")


if __name__ == "__main__":
    main()
