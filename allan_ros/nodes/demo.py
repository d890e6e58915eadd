"""``allan_demo``: the README's main job — no hardware, faster than real time.

A simulated LSM9DS1 (register-level chip model with known IEEE 952 noise, stamps in simulated
time) is read through the real driver logic (FIFO drain, scaling, stamp smoothing) and fed to
the live analyzer's streaming core, exactly as ``lsm9ds1_driver`` + ``allan_analyzer`` do on a
rig but without DDS in between. At the end it prints the fitted noise terms beside the simulated
truth and writes ``imu.yaml``, ``report.json``, ``allan.csv`` and ``allan.png``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from allan_ros.lsm9ds1 import DriverConfig, LSM9DS1Driver, SimulatedLSM9DS1
from allan_ros.model.synth import NoiseSpec
from allan_ros.offline.guards import closed_stdout_exits_quietly
from allan_ros.offline.progress import Progress
from allan_ros.pipeline import live_worker
from allan_ros.pipeline.analysis_config import AnalysisConfig
from allan_ros.pipeline.streaming import StreamingAnalyzer
from allan_ros.pipeline.streaming_types import StreamingConfig
from allan_ros.report.types import Report, as_report
from allan_ros.report.write import kalibr_yaml, write_outputs

#: The simulated truth (per axis, SI): a consumer-grade MEMS IMU.
GYRO_TRUTH = NoiseSpec(white=5.0e-4, bias_instability=5.0e-5, random_walk=2.0e-6, bias=0.01)
ACCEL_TRUTH = NoiseSpec(white=2.0e-3, bias_instability=2.0e-4, random_walk=2.0e-5)
_TRUTH_KEYS = {"white_noise": "white", "bias_instability": "bias_instability",
               "random_walk": "random_walk"}


def simulate(duration_s: float, odr_hz: float, seed: int, *, read_period_s: float = 0.2,
             progress: Progress | None = None) -> StreamingAnalyzer:
    """Run the simulated chip + driver + streaming analyzer for ``duration_s`` simulated s."""
    sim = SimulatedLSM9DS1(gyro_noise=GYRO_TRUTH, accel_noise=ACCEL_TRUTH, seed=seed,
                           mag_noise=2e-7)
    driver = LSM9DS1Driver(sim, DriverConfig(odr_hz=odr_hz), clock=lambda: sim.time,
                           sleep=sim.advance)
    analyzer = StreamingAnalyzer(StreamingConfig(tau_max_s=max(1.0, duration_s / 4.0)))
    # keep the FIFO (32 samples) from overflowing: read faster than it fills
    period = min(read_period_s, 0.8 * 32.0 / odr_hz)
    while sim.time < duration_s:
        sim.advance(period)
        reading = driver.read()
        imu = reading.imu
        if len(imu):
            analyzer.add(imu.t, imu.gyro, imu.accel)
        if progress:
            progress.update(sim.time)
    analyzer.flush()
    return analyzer


def truth_table(report: Report | Mapping[str, Any],
                sensors: tuple[str, ...] = ("gyro", "accel")) -> str:
    """Fitted terms beside the simulated truth: each value and its 95 % interval the mean
    over the axes (``imu.yaml`` takes the worst axis instead: :func:`demo_text`), marked
    ``<`` where the record does not identify the term on any axis (the mean of the axes' 95 %
    upper bounds, itself an upper bound of the mean) and ``(< on y)`` where only some axes
    bound it."""
    truth = {"gyro": GYRO_TRUTH, "accel": ACCEL_TRUTH}
    lines = [f"{'sensor':6} {'term':17} {'fitted (mean of x,y,z)':>24} "
             f"{'95 % interval (mean)':>25} {'truth':>10}  unit"]
    rep = as_report(report)
    bounded = False
    for s in sensors:
        block = rep.sensor(s)
        if block is None:
            continue
        for term, key in _TRUTH_KEYS.items():
            axes = list(block)
            vals = [ax.term(term) for ax in axes]
            v = np.mean([t.value or 0.0 for t in vals])
            lo = np.mean([t.lo95 or 0.0 for t in vals])
            hi = np.mean([t.hi95 if t.hi95 is not None else math.nan for t in vals])
            only = [ax.name for ax, t in zip(axes, vals) if not t.identifiable]
            flag = "" if not only else "<" if len(only) == len(vals) else \
                f"(< on {','.join(only)})"
            bounded = bounded or bool(only)
            lines.append(f"{s:6} {term:17} {flag:>12} {v:11.4e} [{lo:10.3e}, {hi:10.3e}]"
                         f" {getattr(truth[s], key):10.3e}  {vals[0].unit}")
    if bounded:
        lines.append("<: a 95 % upper bound, the record does not identify the term (on the "
                     "axes named: there only)")
    return "\n".join(lines)


def demo_text(report: Report | Mapping[str, Any], written: Mapping[str, Any],
              wall_s: float) -> str:
    """Everything ``allan_demo`` prints on stdout, from its report, the files it wrote and the
    run's wall time [s] (the one machine-dependent number, in the first line)."""
    rep = as_report(report)
    raw = rep.raw
    inp = raw.get("input", {})
    win = rep.windows
    duration = float(inp.get("simulated_s", 0.0))
    mode = str(raw.get("analysis", {}).get("kalibr_mode", "max"))
    rule = ("each value the worst of the x, y, z axes" if mode == "max"
            else "each value the mean over the axes")
    out = [f"simulated {duration:.0f} s of an LSM9DS1 at {float(inp.get('odr_hz', 0.0)):g} Hz "
           f"in {wall_s:.1f} s wall ({duration / wall_s:.0f}x real time); "
           f"{win.get('samples_total')} samples, {float(win.get('static_time_s', 0.0)):.0f} s "
           f"static in {win.get('count')} window(s)", "", truth_table(report), "",
           f"Kalibr imu.yaml (kalibr_mode {mode}: {rule}; the table above: their mean):",
           kalibr_yaml(raw["kalibr"], raw.get("kalibr_notes"), raw.get("kalibr_status"))]
    out += [f"wrote {kind:12} {path}" for kind, path in written.items()]
    if "allan.png" not in written:
        from allan_ros.report.plot import MISSING_MATPLOTLIB

        out.append(MISSING_MATPLOTLIB)
    return "\n".join(out)


@closed_stdout_exits_quietly
def main(argv: list[str] | None = None) -> int:
    """Run the demo; returns the process exit code."""
    parser = argparse.ArgumentParser(prog="allan_demo", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--duration", type=float, default=3600.0,
                        help="simulated time [s] (default 3600)")
    parser.add_argument("--odr", type=float, default=119.0,
                        help="LSM9DS1 output data rate [Hz] (default 119)")
    parser.add_argument("--seed", type=int, default=1, help="noise seed (default 1)")
    parser.add_argument("--out", type=Path, default=Path("allan_demo_out"),
                        help="output directory (default ./allan_demo_out)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    if not (args.duration > 0):
        parser.error("--duration must be > 0")
    t0 = time.perf_counter()
    progress = Progress(args.duration, "simulating", enabled=not args.quiet)
    try:
        analyzer = simulate(args.duration, args.odr, args.seed, progress=progress)
    except ValueError as exc:
        print(f"allan_demo: {exc}", file=sys.stderr)
        return 2
    gyro, accel = analyzer.gyro_result(), analyzer.accel_result()
    if gyro is None or accel is None:
        print("allan_demo: no static data was analysed (duration too short?)", file=sys.stderr)
        return 1
    windows = analyzer.window_summary()
    # the fit starts past the shaping of the chip's gyro low-pass (LPF1 at this ODR), as the
    # launch file tells the live analyzer
    lowpass = min(DriverConfig(odr_hz=args.odr).gyro_cutoffs_hz)
    # the live analyzer's route: its snapshot (curves, windows, the static pieces' spectra)
    # through the worker's fit
    report = live_worker.fit(live_worker.Snapshot(
        {"gyro": gyro, "accel": accel}, AnalysisConfig(gyro_lowpass_hz=lowpass), windows,
        {"source": "allan_demo (simulated LSM9DS1)", "odr_hz": args.odr, "seed": args.seed,
         "simulated_s": args.duration,
         "truth": {"gyro": GYRO_TRUTH.__dict__, "accel": ACCEL_TRUTH.__dict__}},
        spectra=analyzer.spectra()))
    written = write_outputs(report, args.out)
    # the paths as the user gave --out, not resolved: the same text on every machine
    shown = {kind: args.out / Path(path).name for kind, path in written.items()}
    print(demo_text(report, shown, time.perf_counter() - t0))
    return 0


if __name__ == "__main__":
    sys.exit(main())
