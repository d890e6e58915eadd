"""Monte Carlo of the defaults on real-like records (``real_like.py``: white + flicker + random
walk + a wandering 0.5 Hz disturbance with odd harmonics + an 18 Hz line on one axis + a
first-order low-pass + coarse rounding; a heavy-tailed quarter; a drifting first quarter),
fitted through the package's route with the samples' evidence (``analysis.build_report`` with
``sample_evidence``), by default and over an expert's range (from 3 s).

Claims (one-sided binomial tests at 0.1 %, as ``test_fit_coverage``):

* identified N, B, K: the 95 % interval covers the truth on >= 90 % of the axes;
* N, B, K only bounded: the bound is >= the truth on >= 95 % of them;
* imu.yaml's N within x1.5 of the truth on every record, its K at most x3 above the truth
  where it is only a bound (it may be below it only where identified);
* the default and the expert range never give disjoint 95 % intervals;
* the drifting quarter is flagged ``not stationary`` on most axes, the stationary records
  rarely; the heavy-tailed quarter is flagged ``heavy``.

On the drifting record, K: where the long taus' own test fails, an identified K becomes its
95 % upper bound (:func:`allan_ros.pipeline.stationarity.bound_long_terms`), and such bounds
hold the calm process's K on >= 95 % of the axes (measured, long variant: 71 of 71). Not
claimed: the coverage of the K that stays identified there (where the drift is too slow for the
long-tau test: 1 of 31 covered; the fit does not leave the drifting segment out), nor the
imu.yaml K of a drifting record (the bound of a mixture: up to 4.2x the truth).

CI runs 2 records (6 axes) of 2 h per scenario; ``ALLAN_ROS_MONTE_CARLO=long`` runs 34
records (102 axes).
"""

from __future__ import annotations

import math
import os
from dataclasses import replace

import pytest
from real_like import SCENARIOS, TERMS3, evaluate

SLOW = os.environ.get("ALLAN_ROS_MONTE_CARLO") == "long"
RECORDS, SECONDS = (34, 7200.0) if SLOW else (2, 7200.0)


def _at_least(hits: int, n: int, target: float) -> bool:
    return n == 0 or hits / n >= target - 3.1 * math.sqrt(target * (1.0 - target) / n)


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_defaults_are_right_on_real_like_records(name: str) -> None:
    sc = replace(SCENARIOS[name], seconds=SECONDS)
    tal = evaluate(sc, RECORDS, 3, seed=11)
    print(f"\n{name}: {tal.axes} axes; " + "; ".join(
        f"{t} covered {tal.covered[t]}/{tal.ident[t]}, bound holds {tal.held[t]}/"
        f"{tal.bounded[t]}, disjoint {tal.disjoint[t]}" for t in TERMS3)
        + f"; imu.yaml N/truth {min(tal.yaml_n, default=math.nan):.3f}.."
          f"{max(tal.yaml_n, default=math.nan):.3f}, K(bound)/truth max "
          f"{max(tal.yaml_k, default=math.nan):.3f}; not stationary {tal.nonstationary}, "
          f"heavy {tal.heavy}")
    problems = []
    for t in TERMS3:
        if not (sc.drift and t == "random_walk") and not _at_least(tal.covered[t],
                                                                   tal.ident[t], 0.90):
            problems.append(f"{t}: 95 % interval covers {tal.covered[t]}/{tal.ident[t]}")
        if not _at_least(tal.held[t], tal.bounded[t], 0.95):
            problems.append(f"{t}: bound holds {tal.held[t]}/{tal.bounded[t]}")
        if tal.disjoint[t]:
            problems.append(f"{t}: default and expert disjoint on {tal.disjoint[t]} axes")
    if not all(1 / 1.5 <= r <= 1.5 for r in tal.yaml_n):
        problems.append(f"imu.yaml N / truth {tal.yaml_n}")
    if not sc.drift and not all(r <= 3.0 for r in tal.yaml_k):
        problems.append(f"imu.yaml K (bound) / truth {tal.yaml_k}")
    if sc.drift and not tal.nonstationary >= 0.5 * tal.axes:
        problems.append(f"drift flagged on {tal.nonstationary}/{tal.axes} axes")
    if not sc.drift and not sc.heavy and tal.nonstationary > max(1, 0.05 * tal.axes):
        problems.append(f"stationary record flagged on {tal.nonstationary}/{tal.axes}")
    if sc.heavy and not tal.heavy >= 0.5 * tal.axes:
        problems.append(f"heavy tails flagged on {tal.heavy}/{tal.axes} axes")
    if not sc.heavy and tal.heavy > max(1, 0.05 * tal.axes):
        problems.append(f"Gaussian tails flagged heavy on {tal.heavy}/{tal.axes}")
    assert not problems, (name, problems)
