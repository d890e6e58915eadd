"""Assertions shared by the tests that pin "one analysis path": two curves are the same curve.

Equal averaging factors and term counts, and equal deviation, EDF, bounds and noise type (not
only ``dev``): the live accumulator, the pooled offline sums and ``allan.oadev`` on one window
must give the same band, not merely the same line.
"""

from __future__ import annotations

import numpy as np


def assert_same_curve(got, ref, rtol: float = 1e-9) -> None:
    """``got`` and ``ref`` (AllanResult) agree in m, n, dev, edf, lo, hi and alpha."""
    assert np.array_equal(got.m, ref.m) and np.array_equal(got.n, ref.n)
    for name in ("dev", "edf", "lo", "hi"):
        np.testing.assert_allclose(getattr(got, name), getattr(ref, name), rtol=rtol,
                                   err_msg=name)
    assert got.alpha is not None and ref.alpha is not None
    np.testing.assert_array_equal(got.alpha, ref.alpha)
