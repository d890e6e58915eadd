"""The Allan deviation family and its statistics (no noise model, no report).

Modules: :mod:`.deviations` (ADEV/OADEV/MDEV/HDEV/OHDEV/TDEV and the pooled-sums
:func:`oadev_from_sums`), :mod:`.result` (:class:`AllanResult`, the result of every kind),
:mod:`.phase` (the phase record the estimators start from), :mod:`.sums` (the sums of squared
differences), :mod:`.rate_forms` (the paper's eq. 4, for reference), :mod:`.taus`
(averaging-time grids), :mod:`.edf` (Greenhall's equivalent degrees of freedom) with
:mod:`.edf_array` (on arrays of averaging factors), :mod:`.confidence` (chi-square quantiles
and confidence bounds), :mod:`.chebyshev` (the interpolation both use), :mod:`.noise_ident`
(power-law noise identification), :mod:`.fast` with :mod:`.fast_kernels` and
:mod:`.fast_primitives` (every averaging time at FFT cost), :mod:`.total` and :mod:`.theo`,
:mod:`.theo_h` (long averaging times), :mod:`.covariance` (covariance of the overlapping AVAR
estimates).

The public functions of these modules are offered here, so ``from allan_ros import allan;
allan.oadev(...)``, ``allan.totdev(...)`` is the API; this face is the one place that imports
both the classic and the long-tau kinds (a dispatch by kind name, ``getattr(allan, kind)``,
belongs above it).
"""

from allan_ros.allan.confidence import confidence_bounds
from allan_ros.allan.deviations import adev, hdev, mdev, oadev, oadev_from_sums, ohdev, tdev
from allan_ros.allan.edf import greenhall_edf
from allan_ros.allan.noise_ident import noise_id
from allan_ros.allan.phase import phase_record
from allan_ros.allan.rate_forms import oadev_rate_corrected, oadev_rate_printed
from allan_ros.allan.result import AllanResult
from allan_ros.allan.sums import FAST_MIN_TAUS, oavar_sums, oavar_sums_auto
from allan_ros.allan.taus import KINDS, tau_grid
from allan_ros.allan.theo import theo1
from allan_ros.allan.theo_h import theobr, theoh
from allan_ros.allan.total import htotdev, mtotdev, totdev, ttotdev

__all__ = [
    "FAST_MIN_TAUS", "KINDS", "AllanResult", "adev", "confidence_bounds", "greenhall_edf",
    "hdev", "htotdev", "mdev", "mtotdev", "noise_id", "oadev", "oadev_from_sums",
    "oadev_rate_corrected", "oadev_rate_printed", "oavar_sums", "oavar_sums_auto", "ohdev",
    "phase_record", "tau_grid", "tdev", "theo1", "theobr", "theoh", "totdev", "ttotdev",
]
