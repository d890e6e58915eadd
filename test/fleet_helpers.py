"""A simulated fleet of IMU recordings for the fleet tests and ``bench/bench_fleet.py``.

Robots x days of short static records written with the project's own bag writers
(allan_ros.io.writers) from seeded IEEE 952 noise (allan_ros.model.synth). The stamps start on the
recording day (08:00 UTC plus a few minutes per robot), so the summary's ``start_time`` gives
the date. One robot can be made to degrade: its gyro white noise grows day by day.
"""

from __future__ import annotations

import datetime as dt
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from allan_ros.base.samples import ImuSamples
from allan_ros.io import stamps_to_seconds, writers
from allan_ros.model.synth import NoiseSpec, generate

FS = 100.0
GYRO_N, ACCEL_N = 5.0e-4, 2.0e-3
G = 9.80665
DAY0 = dt.date(2026, 3, 1)


def fleet_samples(duration_s: float, seed: int, t0_s: int, *, gyro_n: float = GYRO_N,
                  fs: float = FS) -> ImuSamples:
    """A static record at ``fs`` [Hz]: gyro white noise ``gyro_n`` [rad/s/sqrt(Hz)] plus a
    small random walk, accel white noise ACCEL_N [m/s^2/sqrt(Hz)] on +g; stamps on an exact
    nanosecond grid from ``t0_s`` (POSIX seconds)."""
    n = int(round(duration_s * fs))
    step = int(round(1e9 / fs))
    ns = np.int64(t0_s) * 1_000_000_000 + np.arange(n, dtype=np.int64) * step
    t = stamps_to_seconds(ns // 1_000_000_000, ns % 1_000_000_000)
    gyro = generate(NoiseSpec(white=gyro_n, random_walk=1e-5, bias=0.003), fs, n, seed=seed)
    accel = generate(NoiseSpec(white=ACCEL_N, random_walk=2e-5), fs, n, seed=seed + 7919)
    return ImuSamples(t, gyro, accel + np.array([0.0, 0.0, G]), "imu_link")


@dataclass
class Fleet:
    """What :func:`write_fleet` wrote: the root, the inputs, the degrading IMU."""

    root: Path
    inputs: list[Path] = field(default_factory=list)
    degrading: tuple[str, str] | None = None      # (robot, topic)
    imus: list[tuple[str, str]] = field(default_factory=list)
    broken: Path | None = None


def write_fleet(root: Path, *, robots: int = 5, days: int = 4, duration_s: float = 30.0,
                degrade: int | None = 3, growth: Sequence[float] = (1.0, 1.25, 1.6, 2.0),
                two_imus: int | None = 2, rosbag2_robot: int | None = 5,
                broken: bool = True, seed: int = 1000) -> Fleet:
    """Write ``robots`` x ``days`` recordings under ``root/robot_<r>/``.

    Robot ``degrade`` has its gyro white noise multiplied by ``growth[day]``; robot
    ``two_imus`` records two IMU topics (``/imu0/data``, ``/imu1/data``) in each bag; robot
    ``rosbag2_robot`` writes rosbag2 directories (sqlite3 storage) named like ``ros2 bag
    record`` does (``rosbag2_YYYY_MM_DD-HH_MM_SS``), the others bare ``YYYY-MM-DD.mcap``
    files. ``broken`` adds a file that is not a bag. Every record has its own seed.
    """
    fleet = Fleet(root)
    for r in range(1, robots + 1):
        d = root / f"robot_{r}"
        d.mkdir(parents=True, exist_ok=True)
        topics = ["/imu0/data", "/imu1/data"] if r == two_imus else ["/imu/data"]
        fleet.imus.extend((f"robot_{r}", t) for t in topics)
        if r == degrade:
            fleet.degrading = (f"robot_{r}", topics[0])
        for day in range(days):
            date = DAY0 + dt.timedelta(days=day)
            start = dt.datetime(date.year, date.month, date.day, 8,
                                tzinfo=dt.timezone.utc) + dt.timedelta(minutes=3 * r)
            t0 = int(start.timestamp())
            gn = GYRO_N * (growth[day] if r == degrade else 1.0)
            recs = {t: fleet_samples(duration_s, seed + 100 * r + 10 * day + k, t0, gyro_n=gn)
                    for k, t in enumerate(topics)}
            if r == rosbag2_robot:
                path = d / start.strftime("rosbag2_%Y_%m_%d-%H_%M_%S")
                writers.write_rosbag2(path, recs, storage="sqlite3")
            else:
                path = writers.write_mcap(d / f"{date.isoformat()}.mcap", recs)
            fleet.inputs.append(path)
    if broken:
        fleet.broken = root / "robot_1" / "broken.bag"
        fleet.broken.write_bytes(b"this is not a bag\n" * 8)
        fleet.inputs.append(fleet.broken)
    return fleet


def install_gate(gate: str, victim: str) -> int:
    """Fault injection, run inside each worker process (``Client.run``): the analysis of an
    input whose name contains ``victim`` announces itself (a file ``running-<pid>`` in
    ``gate``) and waits until the file ``gate/open`` exists. Returns the process id."""
    import allan_ros.offline.process as process

    real = process._analyse_imu

    def gated(samples: Any, meta: Any, opts: Any, display: str, phase: Any,
              *rest: Any) -> Any:
        if victim in display:
            Path(gate, f"running-{os.getpid()}").touch()
            deadline = time.monotonic() + 300.0
            while not Path(gate, "open").exists():
                if time.monotonic() > deadline:
                    raise TimeoutError("the test never opened the gate")
                time.sleep(0.02)
        return real(samples, meta, opts, display, phase, *rest)

    process._analyse_imu = gated
    return os.getpid()


__all__ = ["ACCEL_N", "DAY0", "FS", "GYRO_N", "Fleet", "fleet_samples", "install_gate",
           "write_fleet"]
