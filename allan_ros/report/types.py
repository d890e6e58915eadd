"""Typed access to a report (schema 1): what every reader of ``report.json`` uses.

``pipeline.assemble.build_report`` produces the report as plain JSON data (so ``report.json``
is that data, written once); the readers — the CLI summary, the ROS messages, the diagnostics, the
plot, ``allan.csv``, the demo's table — read it through these frozen views instead of string
keys, so a renamed or missing key is a type error in one place rather than a silent ``None``
in eight. Each view wraps the mapping it reads and gives it back unchanged
(:meth:`Report.to_json`): the report stays schema 1 byte for byte. ``test_report_types.py``
resolves every property on reports from every entry point (offline, live, demo, API), which
is what ties these types to the producer.

Units are SI, as in the report: seconds, Hz, rad/s (gyro) and m/s^2 (accel) and their
noise-coefficient units (each term carries its ``unit``).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

SCHEMA = 1
#: the axes of a sensor block, in order (REP-103 body axes)
AXES = ("x", "y", "z")


def _f(v: Any) -> float:
    """A JSON number or null as a float (null: NaN)."""
    return math.nan if v is None else float(v)


def _opt(v: Any) -> float | None:
    return None if v is None else float(v)


@dataclass(frozen=True)
class Curve:
    """One axis's Allan deviation curve: per tau [s] the deviation, its bounds, the number
    of terms and the EDF (``None`` where a value is not finite)."""

    #: the report keys this view reads
    KEYS = ("tau", "dev", "lo", "hi", "n", "edf")
    raw: Mapping[str, Any]

    @property
    def tau(self) -> list[float]:
        return [float(v) for v in self.raw["tau"]]

    @property
    def dev(self) -> list[float]:
        return [_f(v) for v in self.raw["dev"]]

    @property
    def lo(self) -> list[float]:
        return [_f(v) for v in self.raw["lo"]]

    @property
    def hi(self) -> list[float]:
        return [_f(v) for v in self.raw["hi"]]

    @property
    def n(self) -> list[float]:
        return [_f(v) for v in self.raw["n"]]

    @property
    def edf(self) -> list[float]:
        return [_f(v) for v in self.raw.get("edf", [None] * len(self.raw["tau"]))]

    def column(self, name: str) -> list[Any]:
        """A column as stored (``None`` kept): tau, dev, lo, hi, n or edf."""
        if name == "edf" and "edf" not in self.raw:
            return [None] * len(self.raw["tau"])
        return list(self.raw[name])

    def __len__(self) -> int:
        return len(self.raw["tau"])


@dataclass(frozen=True)
class TermValue:
    """A fitted IEEE 952 term: ``value`` (the ML estimate where identifiable, else the 95 %
    upper bound), its 68 % and 95 % intervals, ``estimate`` (the ML value, also where only
    bounded; None in reports made before it existed), unit, identifiability, method."""

    #: the report keys this view reads
    KEYS = ("value", "estimate", "lo68", "hi68", "lo95", "hi95", "unit", "identifiable", "method")
    raw: Mapping[str, Any]

    @property
    def value(self) -> float | None:
        return _opt(self.raw.get("value"))

    @property
    def estimate(self) -> float | None:
        return _opt(self.raw.get("estimate"))

    @property
    def has_estimate(self) -> bool:
        return "estimate" in self.raw

    @property
    def lo68(self) -> float | None:
        return _opt(self.raw.get("lo68"))

    @property
    def hi68(self) -> float | None:
        return _opt(self.raw.get("hi68"))

    @property
    def lo95(self) -> float | None:
        return _opt(self.raw.get("lo95"))

    @property
    def hi95(self) -> float | None:
        return _opt(self.raw.get("hi95"))

    @property
    def unit(self) -> str:
        return str(self.raw.get("unit", ""))

    @property
    def identifiable(self) -> bool:
        return bool(self.raw.get("identifiable", False))

    @property
    def method(self) -> str:
        return str(self.raw.get("method", ""))

    @property
    def status(self) -> str:
        """What ``value`` is: 'identified' or '95 % bound', with ', curve ceiling' where the
        curve capped it and ', misfit axis' (:func:`allan_ros.model.outputs.term_status`);
        from ``identifiable`` in reports made before the key existed."""
        default = "identified" if self.identifiable else "95 % bound"
        return str(self.raw.get("status", default))

    @property
    def ceiling(self) -> float | None:
        """The curve's 95 % ceiling on the term (:mod:`allan_ros.model.ceiling`); None where not
        computed (the Gauss-Markov and sinusoid terms, older reports)."""
        return _opt(self.raw.get("ceiling"))

    @property
    def capped(self) -> bool:
        """The curve's ceiling capped the value or a bound."""
        return bool(self.raw.get("capped", False))

    @property
    def correlation_time_s(self) -> TermValue | None:
        """The Gauss-Markov term's correlation time T [s] (value, intervals); None for the
        other terms."""
        d = self.raw.get("correlation_time_s")
        return None if d is None else TermValue(d)

    @property
    def frequency_hz(self) -> TermValue | None:
        """The sinusoidal term's frequency [Hz] (value, intervals); None for the others."""
        d = self.raw.get("frequency_hz")
        return None if d is None else TermValue(d)


@dataclass(frozen=True)
class Fit:
    """Goodness of fit of an axis's noise model: deviance against its dof, the status
    (``ok`` or ``misfit``), the interval scale a misfit applied, the tau range fitted [s]."""

    #: the report keys this view reads
    KEYS = ("status", "deviance", "dof", "chi2_per_dof", "p_value", "interval_scale", "tau_min_s",
            "tau_max_s")
    raw: Mapping[str, Any]

    @property
    def status(self) -> str:
        return str(self.raw.get("status", "?"))

    @property
    def misfit(self) -> bool:
        return self.status == "misfit"

    @property
    def deviance(self) -> float | None:
        return _opt(self.raw.get("deviance"))

    @property
    def dof(self) -> float | None:
        return _opt(self.raw.get("dof"))

    @property
    def chi2_per_dof(self) -> float | None:
        return _opt(self.raw.get("chi2_per_dof"))

    @property
    def p_value(self) -> float | None:
        return _opt(self.raw.get("p_value"))

    @property
    def interval_scale(self) -> float:
        v = self.raw.get("interval_scale")
        return 1.0 if v is None else float(v)

    @property
    def tau_min_s(self) -> float | None:
        return _opt(self.raw.get("tau_min_s"))

    @property
    def tau_max_s(self) -> float | None:
        return _opt(self.raw.get("tau_max_s"))


@dataclass(frozen=True)
class FitRange:
    """The tau range the model was fitted on [s] (None: from the curve's end) and why
    (``all``, ``user`` or ``auto: ...``), with the number of points left out."""

    #: the report keys this view reads
    KEYS = ("tau_min_s", "tau_max_s", "source", "excluded_points")
    raw: Mapping[str, Any]

    @property
    def tau_min_s(self) -> float | None:
        return _opt(self.raw.get("tau_min_s"))

    @property
    def tau_max_s(self) -> float | None:
        return _opt(self.raw.get("tau_max_s"))

    @property
    def source(self) -> str:
        return str(self.raw.get("source", "all"))

    @property
    def excluded_points(self) -> int:
        return int(self.raw.get("excluded_points", 0) or 0)


@dataclass(frozen=True)
class DiscreteTime:
    """Values a discrete-time Kalman filter takes directly (per sample / per step)."""

    #: the report keys this view reads
    KEYS = ("white_noise_variance_per_sample", "bias_random_walk_variance_per_step")
    raw: Mapping[str, Any]

    @property
    def white_noise_variance_per_sample(self) -> float:
        return _f(self.raw.get("white_noise_variance_per_sample"))

    @property
    def bias_random_walk_variance_per_step(self) -> float:
        return _f(self.raw.get("bias_random_walk_variance_per_step"))

    def get(self, key: str) -> Any:
        """Any other value of the block by its report key (e.g. the Gauss-Markov model)."""
        return self.raw.get(key)


@dataclass(frozen=True)
class Evidence:
    """An axis's ``evidence`` block (:func:`allan_ros.pipeline.assemble.evidence_block`): the PSD's
    findings, N against the PSD floor, stationarity and tails; every property None where the
    report has no evidence."""

    raw: Mapping[str, Any]

    @property
    def present(self) -> bool:
        return bool(self.raw)

    @property
    def psd_white_floor(self) -> float | None:
        return _opt((self.raw.get("psd") or {}).get("white_floor"))

    @property
    def quantization_step(self) -> float | None:
        """The values' grid step [input units] where they lie on one, else None."""
        return _opt((self.raw.get("psd") or {}).get("quantization_step"))

    @property
    def n_agrees(self) -> bool | None:
        v = (self.raw.get("white_noise_check") or {}).get("agree")
        return None if v is None else bool(v)

    @property
    def stationarity_verdict(self) -> str | None:
        v = (self.raw.get("stationarity") or {}).get("verdict")
        return None if v is None else str(v)

    @property
    def stationarity_p(self) -> float | None:
        return _opt((self.raw.get("stationarity") or {}).get("p_value"))

    @property
    def heavy_tails(self) -> bool | None:
        v = (self.raw.get("tails") or {}).get("heavy")
        return None if v is None else bool(v)


@dataclass(frozen=True)
class Axis:
    """One sensor axis: curve, terms, fit, fit range, read-offs, advice, filter values."""

    #: the report keys this view reads
    KEYS = ("curve", "terms", "fit", "fit_range", "readoffs", "record_advice_text",
            "discrete_time")
    name: str
    raw: Mapping[str, Any]

    @property
    def curve(self) -> Curve:
        return Curve(self.raw["curve"])

    @property
    def long_curves(self) -> dict[str, Curve]:
        """The long-tau kinds' curves (:mod:`allan_ros.pipeline.long_tau`) by kind; only
        when the analysis asked for kinds (so not among ``KEYS``), else empty."""
        return {k: Curve(v) for k, v in (self.raw.get("long_curves") or {}).items()}

    @property
    def terms(self) -> dict[str, TermValue]:
        return {k: TermValue(v or {}) for k, v in (self.raw.get("terms") or {}).items()}

    def term(self, name: str) -> TermValue:
        """A term by name; an empty one (no value, not identifiable) when absent."""
        return TermValue((self.raw.get("terms") or {}).get(name) or {})

    @property
    def fit(self) -> Fit:
        return Fit(self.raw.get("fit") or {})

    @property
    def fit_range(self) -> FitRange:
        return FitRange(self.raw.get("fit_range") or {})

    @property
    def readoffs(self) -> dict[str, float | None]:
        return {k: _opt(v) for k, v in (self.raw.get("readoffs") or {}).items()}

    @property
    def record_advice_text(self) -> list[str]:
        return [str(s) for s in self.raw.get("record_advice_text") or []]

    @property
    def discrete_time(self) -> DiscreteTime:
        return DiscreteTime(self.raw.get("discrete_time") or {})

    @property
    def evidence(self) -> Evidence:
        """What the samples said (PSD, N check, stationarity, tails); empty where the report
        was made from Allan sums alone (live)."""
        return Evidence(self.raw.get("evidence") or {})


@dataclass(frozen=True)
class Sensor:
    """One sensor block (``gyro`` or ``accel``): its unit and its axes in order."""

    #: the report keys this view reads
    KEYS = ("unit", "axes")
    name: str
    raw: Mapping[str, Any]

    @property
    def unit(self) -> str:
        return str(self.raw.get("unit", ""))

    @property
    def axes(self) -> dict[str, Axis]:
        return {k: Axis(k, v) for k, v in (self.raw.get("axes") or {}).items()}

    def __iter__(self) -> Iterator[Axis]:
        return iter(self.axes.values())


@dataclass(frozen=True)
class Check:
    """One input check: its code (the report's ``check`` key), severity (info, warning,
    error) and message."""

    #: the report keys this view reads
    KEYS = ("check", "severity", "message")
    raw: Mapping[str, Any]

    @property
    def code(self) -> str:
        """The check's short name (``dead_axis``, ``rounded_stamps`` ...)."""
        return str(self.raw.get("check", ""))

    @property
    def severity(self) -> str:
        return str(self.raw.get("severity", "info"))

    @property
    def message(self) -> str:
        return str(self.raw.get("message", ""))


@dataclass(frozen=True)
class Report:
    """A whole report (schema 1). ``Report.from_json(json.load(f))``; ``to_json()`` gives
    the same data back."""

    #: the report keys this view reads
    KEYS = ("schema", "sample_rate_hz", "duration_s", "input", "analysis", "sensors")
    raw: Mapping[str, Any]

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> Report:
        """Wrap report data; a report of another schema is a ValueError."""
        schema = data.get("schema", SCHEMA)
        if schema != SCHEMA:
            raise ValueError(f"report schema {schema!r} is not {SCHEMA} (this allan_ros reads "
                             f"schema {SCHEMA})")
        return cls(data)

    def to_json(self) -> Mapping[str, Any]:
        """The report data, unchanged (what ``report.json`` holds)."""
        return self.raw

    @property
    def sensors(self) -> dict[str, Sensor]:
        return {k: Sensor(k, v) for k, v in (self.raw.get("sensors") or {}).items()}

    def sensor(self, name: str) -> Sensor | None:
        block = (self.raw.get("sensors") or {}).get(name)
        return None if not block else Sensor(name, block)

    @property
    def confidence(self) -> float:
        """Two-sided level of the curves' bands (0.683 when the report does not say)."""
        return float((self.raw.get("analysis") or {}).get("confidence", 0.683))

    @property
    def sample_rate_hz(self) -> float | None:
        return _opt(self.raw.get("sample_rate_hz"))

    @property
    def duration_s(self) -> float | None:
        return _opt(self.raw.get("duration_s"))

    @property
    def checks(self) -> list[Check]:
        return [Check(c) for c in (self.raw.get("input") or {}).get("checks") or []]

    @property
    def windows(self) -> Mapping[str, Any]:
        return (self.raw.get("analysis") or {}).get("windows") or {}

    @property
    def kalibr(self) -> Mapping[str, Any] | None:
        return self.raw.get("kalibr")

    @property
    def kalibr_status(self) -> Mapping[str, Any]:
        """Per ``imu.yaml`` noise key what its value is (status, axis, fit, capped, model,
        text); empty in reports without it."""
        return self.raw.get("kalibr_status") or {}


def as_report(report: Report | Mapping[str, Any]) -> Report:
    """A :class:`Report` from either a Report or report data."""
    return report if isinstance(report, Report) else Report.from_json(report)


def as_sensor(block: Sensor | Mapping[str, Any], name: str = "") -> Sensor:
    """A :class:`Sensor` from either a Sensor or one sensor block of report data."""
    return block if isinstance(block, Sensor) else Sensor(name, block)


def as_term(term: TermValue | Mapping[str, Any] | None) -> TermValue:
    """A :class:`TermValue` from either a TermValue or term data (None: an empty term)."""
    return term if isinstance(term, TermValue) else TermValue(term or {})


__all__ = ["AXES", "SCHEMA", "Axis", "Check", "Curve", "DiscreteTime", "Evidence", "Fit",
           "FitRange", "Report", "Sensor", "TermValue", "as_report", "as_sensor", "as_term"]
