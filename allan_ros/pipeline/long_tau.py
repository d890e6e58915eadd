"""The long-tau kinds in the analysis: TOTDEV, MTOTDEV, TTOTDEV, HTOTDEV, Thêo1, ThêoBR,
ThêoH beside the pooled OADEV curve of every axis.

The total and Thêo kinds extend one contiguous record (reflections, Thêo1's long window), so
they are computed on the longest static window of the analysis (the one the spectrum
evidence comes from), octave grid, the analysis's confidence level, the noise type
identified per tau as each kind does (:mod:`allan_ros.allan.total`, :mod:`allan_ros.allan.theo`,
:mod:`allan_ros.allan.theo_h`). The report stores each as
``sensors.<s>.axes.<a>.long_curves.<kind>`` with the keys of the OADEV ``curve`` (``tau, dev,
lo, hi, n, edf``) plus ``alpha``, and ``analysis.long_kinds`` says which kinds, on which
window.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from allan_ros import allan

__all__ = ["LONG_KINDS", "SLOW_KINDS", "SLOW_MAX_SAMPLES", "LongCurves", "check_kinds",
           "long_curves"]

LONG_KINDS: tuple[str, ...] = ("totdev", "mtotdev", "ttotdev", "htotdev", "theo1", "theobr",
                               "theoh")
#: the kinds that are direct O(N m) sums per tau (O(N^2) for an octave grid)
SLOW_KINDS: tuple[str, ...] = ("mtotdev", "ttotdev", "htotdev")
#: longest window (samples) the slow kinds are computed on (~1 min on the 2-core machine)
SLOW_MAX_SAMPLES = 200_000


def check_kinds(kinds: str | Iterable[str] | None) -> tuple[str, ...]:
    """The kinds asked for, as a tuple (a comma-separated string or names; duplicates
    dropped, order kept); ValueError naming the valid ones for anything else."""
    if kinds is None:
        return ()
    items = kinds.split(",") if isinstance(kinds, str) else list(kinds)
    out: list[str] = []
    for k in items:
        name = str(k).strip().lower()
        if not name:
            continue
        if name not in LONG_KINDS:
            raise ValueError(f"unknown kind {k!r}; expected one of {', '.join(LONG_KINDS)}")
        if name not in out:
            out.append(name)
    return tuple(out)


def _curve(res: allan.AllanResult, i: int) -> dict[str, Any]:
    def col(v: Any) -> list[Any]:
        a = np.asarray(v)
        return (a[:, i] if a.ndim == 2 else a).tolist()
    return {"tau": res.tau.tolist(), "dev": col(res.dev), "lo": col(res.lo), "hi": col(res.hi),
            "n": res.n.tolist(), "edf": col(res.edf),
            "alpha": col(res.alpha) if res.alpha is not None else None}


@dataclass(frozen=True)
class LongCurves:
    """The long-tau curves of a record: ``axes[sensor][i]`` maps each kind to the curve of the
    sensor's ``i``-th column (the report's ``long_curves`` of that axis), ``block`` is the
    report's ``analysis.long_kinds``."""

    axes: Mapping[str, list[dict[str, Any]]]
    block: dict[str, Any]


def long_curves(rates: Mapping[str, np.ndarray], fs: float, kinds: Iterable[str],
                confidence: float, window: tuple[int, int]) -> LongCurves | None:
    """The ``kinds`` of every sensor's rate on ``window`` (``rates[sensor]``: (n, c), the
    columns of the report's axes in order; module docstring), None without kinds."""
    kinds = check_kinds(kinds)
    if not kinds:
        return None
    n = int(window[1] - window[0])
    slow = [k for k in kinds if k in SLOW_KINDS]
    if slow and n > SLOW_MAX_SAMPLES:
        raise ValueError(
            f"{', '.join(slow)} cost O(N m) per tau: the longest static window has {n:,} "
            f"samples (at most {SLOW_MAX_SAMPLES:,}); totdev, theo1 and theoh are FFT-fast")
    axes: dict[str, list[dict[str, Any]]] = {}
    for sensor, rate in rates.items():
        columns = rate.shape[1] if rate.ndim == 2 else 1
        axes[sensor] = [{} for _ in range(columns)]
        for kind in kinds:
            res = getattr(allan, kind)(rate, fs, taus="octave", confidence=confidence)
            for i in range(columns):
                axes[sensor][i][kind] = _curve(res, i)
    block = {
        "kinds": list(kinds), "window": [int(window[0]), int(window[1])],
        "window_s": n / fs,
        "what": "on the longest static window, octave grid, noise type per tau identified",
    }
    return LongCurves(axes, block)
