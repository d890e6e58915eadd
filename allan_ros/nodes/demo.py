"""``allan_demo``: the README's main job, without hardware.

Until the live analyzer lands (issue 6) the demo simulates one hour of a resting gyro with
known IEEE 952 noise (:mod:`allan_ros.synth`), computes its overlapping Allan deviation with
confidence bounds (:func:`allan_ros.allan.oadev`) and prints it beside the simulated truth.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from allan_ros.allan import oadev
from allan_ros.synth import NoiseSpec, generate


def main(argv: list[str] | None = None) -> int:
    """Run the demo; returns the process exit code."""
    parser = argparse.ArgumentParser(prog="allan_demo", description=__doc__)
    parser.add_argument("--duration", type=float, default=3600.0, help="simulated seconds")
    parser.add_argument("--rate", type=float, default=100.0, help="sample rate [Hz]")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--out", type=Path, default=None, help="directory for allan.csv")
    args = parser.parse_args(argv)
    spec = NoiseSpec(white=5e-4, bias_instability=5e-5, random_walk=2e-6, bias=0.01)
    n = int(args.duration * args.rate)
    rate = generate(spec, args.rate, n, axes=3, seed=args.seed)
    r = oadev(rate, args.rate, taus="octave")
    print(f"simulated gyro: N={spec.white:g} rad/s/sqrt(Hz), B={spec.bias_instability:g} rad/s,"
          f" K={spec.random_walk:g} rad/s^2/sqrt(Hz); {n} samples at {args.rate:g} Hz")
    print(f"{'tau [s]':>10} {'adev x':>11} {'[lo, hi] 68.3 %':>25} {'model':>11}")
    for i, tau in enumerate(r.tau):
        model = math.sqrt(spec.white**2 / tau + 2 * math.log(2) / math.pi
                          * spec.bias_instability**2 + spec.random_walk**2 * tau / 3)
        print(f"{tau:10.3f} {r.dev[i, 0]:11.4e} [{r.lo[i, 0]:11.4e}, {r.hi[i, 0]:11.4e}]"
              f" {model:11.4e}")
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        rows = np.column_stack([r.tau, r.dev, r.lo, r.hi, r.n])
        np.savetxt(args.out / "allan.csv", rows, delimiter=",",
                   header="tau_s,dev_x,dev_y,dev_z,lo_x,lo_y,lo_z,hi_x,hi_y,hi_z,n")
        print(f"wrote {args.out / 'allan.csv'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
