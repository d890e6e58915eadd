"""How a record is analysed: :class:`AnalysisConfig`, the one configuration of every entry point
(the offline tool builds it from its options, the analyzer node from its parameters, the API
takes it directly).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from allan_ros.pipeline.long_tau import check_kinds
from allan_ros.pipeline.segments import DetectorConfig

__all__ = ["AnalysisConfig"]


@dataclass(frozen=True)
class AnalysisConfig:
    """How a record is analysed.

    Attributes
    ----------
    taus : str, int or array
        Tau grid as for :func:`allan.deviations.oadev`: ``'octave'``, ``'decade'``, ``'all'``, an
        int points per decade, or explicit seconds. Default 10 points per decade.
    detect_static : bool
        Run the static detector and pool only static windows (motion excluded). When false,
        every gap-free stretch counts as one window.
    detector : DetectorConfig
        Static-detector settings (thresholds, hysteresis, minimum static duration).
    max_gap_factor : float
        A step between stamps larger than this many nominal periods splits a window.
    confidence : float
        Two-sided confidence level of the deviation bounds.
    kalibr_mode : str
        ``'max'`` (worst axis, default: a filter tuned to it is never over-confident) or
        ``'mean'`` over the three axes.
    rostopic : str
        Topic written into ``imu.yaml``.
    fs : float or None
        Sample rate [Hz]; None estimates it from the median stamp step.
    fit_tau_min_s, fit_tau_max_s : float or None
        Averaging times [s] the noise model is fitted between; None: from the data (the
        short-tau region shaped by the sensor's filter left out, :mod:`allan_ros.model.fit_range`)
        and no upper limit.
    fit_auto_range : bool
        Leave the filter-shaped short-tau points out automatically (default True).
    model_selection : bool
        Compare the rule's range and term set with later starts and other term sets by an
        information criterion and widen the intervals to the candidates the data cannot tell
        apart (:mod:`model.model_select`, default True); False: the rule's fit alone.
    robust : bool
        Clip each rate sample's deviation from its 1 s running median at 6 robust sigmas
        before the Allan sums (:mod:`pipeline.robust`; offline and API, default False): heavy
        tails no longer dominate N. The evidence is still taken on the samples as recorded.
    gyro_lowpass_hz : float or None
        The gyro's known output low-pass cutoff [Hz] (the LSM9DS1's LPF1 at its ODR, DS
        Table 46): the gyro fit starts at :func:`model.fit_range.tau_min_for_lowpass` of it
        or where the data show the shaping to end, whichever is later. None: unknown.
    accel_unit_given, gyro_unit_given : bool
        The user named the unit of the data (``--accel-unit``/``--gyro-unit``): the unit checks
        (:func:`allan_ros.pipeline.checks.unit_checks`) do not second-guess it.
    kinds : tuple of str
        Long-tau kinds to add beside the OADEV curve
        (:data:`allan_ros.pipeline.long_tau.LONG_KINDS`: ``totdev``, ``theo1``, ``theoh``,
        ...), on the longest static window (:func:`allan_ros.pipeline.long_tau.add_long_curves`).
        Default none.
    """

    taus: Any = 10
    detect_static: bool = True
    detector: DetectorConfig = field(default_factory=DetectorConfig)
    max_gap_factor: float = 1.5
    confidence: float = 0.683
    kalibr_mode: str = "max"
    rostopic: str = "/imu/data_raw"
    fs: float | None = None
    fit_tau_min_s: float | None = None
    fit_tau_max_s: float | None = None
    fit_auto_range: bool = True
    model_selection: bool = True
    robust: bool = False
    gyro_lowpass_hz: float | None = None
    accel_unit_given: bool = False
    gyro_unit_given: bool = False
    kinds: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "kinds", check_kinds(self.kinds))
