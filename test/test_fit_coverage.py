"""Monte Carlo of the noise-model fit on independently generated sensors (``fit_scenarios``).

Per scenario and term, over every axis of seeded records fitted through the package's route
(``allan.oadev`` on 10 taus per decade, ``noise_model.fit_result``):

* identified terms: the 95 % interval contains the truth on >= 93 % of the axes;
* terms reported as not identifiable: ``hi95`` (the value ``imu.yaml`` uses) is >= the truth on
  >= 95 % of the axes where that happens;
* an absent term is reported identifiable on <= 5 % of the axes;
* the goodness of fit flags a Gauss-Markov hump, and flags a fitting model rarely.

The fractions are checked as one-sided binomial tests at 0.1 % (3.1 standard errors of the
target rate on the number of axes behind each fraction): a seed cannot fail a true claim, and
in the slow run (102 axes per scenario) a shortfall of a few per cent fails. CI runs 6
records (18 axes) per scenario, which catches gross errors (the old elimination rule covered K
on half the axes); ``ALLAN_ROS_SLOW=1`` runs 34 (102 axes, 6 h records included).
Quantization's coverage is checked against 80 % (measured 84 %; see the README).
"""

from __future__ import annotations

import math
import os

import pytest
from fit_scenarios import SCENARIOS, evaluate

from allan_ros.noise_model import TERMS

SLOW = os.environ.get("ALLAN_ROS_SLOW") == "1"
COVER = {"quantization": 0.80}     # the others: 0.93


def _ok(rate: float, target: float, n: int, at_least: bool) -> bool:
    se = 3.1 * math.sqrt(target * (1.0 - target) / n)
    return rate >= target - se if at_least else rate <= target + se


def _check(name: str, records: int) -> None:
    sc = SCENARIOS[name]
    tal = evaluate(sc, records, 3, seed=7)
    truth = sc.truth()
    problems = []
    # a Gauss-Markov hump is not one of the five terms: there only N (which the model does
    # hold) and the misfit flag are judged
    terms = ("white_noise",) if sc.gm_sigma else TERMS
    for t in terms:
        ni = tal.ident[t]
        nu = tal.axes - ni
        if truth[t] > 0 and ni >= 10:
            cov = tal.covered[t] / ni
            if not _ok(cov, COVER.get(t, 0.93), ni, True):
                problems.append(f"{t}: 95 % interval covers on {cov:.2f} of {ni} axes")
        if truth[t] == 0 and not _ok(ni / tal.axes, 0.05, tal.axes, False):
            problems.append(f"{t} absent but identified on {ni} of {tal.axes} axes")
        if nu >= 10 and not _ok(tal.bounded[t] / nu, 0.95, nu, True):
            problems.append(f"{t}: hi95 >= truth on {tal.bounded[t]} of {nu} axes")
    if name == "gm_white":
        if tal.misfit < 0.5 * tal.axes:
            problems.append(f"a Gauss-Markov hump flagged as misfit on {tal.misfit} of "
                            f"{tal.axes} axes only")
    elif not _ok(tal.misfit / tal.axes, 0.05, tal.axes, False):
        problems.append(f"misfit on {tal.misfit} of {tal.axes} axes of a fitting model")
    assert not problems, (name, problems)


@pytest.mark.parametrize("name", [n for n in SCENARIOS if n != "NBK_6h"])
def test_fit_intervals_cover(name: str) -> None:
    _check(name, 6)


@pytest.mark.slow
@pytest.mark.skipif(not SLOW, reason="long Monte Carlo: ALLAN_ROS_SLOW=1")
@pytest.mark.parametrize("name", list(SCENARIOS))
def test_fit_intervals_cover_long(name: str) -> None:
    _check(name, 34)
