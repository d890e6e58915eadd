"""The work the live analyzer hands off its executor: the fit, the report and the output files.

``allan_analyzer`` takes a snapshot of the pooled curves on its executor's thread (cheap) and
runs :func:`fit` / :func:`save` here, on a worker. By default the worker is a separate *process*
(``fit_worker:=process``): the noise-model fit and matplotlib are Python-heavy, and in a thread
they would share the interpreter lock with the callbacks that take 952 messages a second, so on
a slow, busy computer the subscription queue would overflow while a fit runs. In a process they
run on the other core; only the snapshot (a few kB of curves) and the report travel. No ROS
import here: the worker process starts with the numeric core only.
"""

from __future__ import annotations

import multiprocessing
import signal
from collections.abc import Mapping, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from allan_ros.allan.result import AllanResult
from allan_ros.pipeline.analysis_config import AnalysisConfig
from allan_ros.pipeline.assemble import ReportExtras, build_report
from allan_ros.pipeline.live_spectrum import evidence_of_psd
from allan_ros.pipeline.window_summary import WindowSummary
from allan_ros.report.write import write_outputs

__all__ = ["WORKER_KINDS", "Snapshot", "fit", "make_pool", "plot_png", "save", "stop_pool",
           "write_report"]

WORKER_KINDS = ("process", "thread")

@dataclass(frozen=True)
class Snapshot:
    """What the live analyzer hands its worker (taken on the executor's thread, a few kB that
    travel to the worker process).

    Attributes
    ----------
    curves : mapping
        The pooled curves per sensor (``gyro``, ``accel``: :class:`AllanResult`).
    config : AnalysisConfig
        How they are fitted.
    windows : WindowSummary or mapping
        The static windows pooled so far.
    input_meta : mapping
        The report's ``input`` block (source, topic, counters, snapshot number, ...).
    blocks : mapping
        Top-level report blocks of the monitor (``monitor``, ``temperature``).
    spectra : mapping
        Per sensor ``(f, psd, segments, steps)`` of the static pieces' Welch PSD
        (:meth:`StreamingAnalyzer.spectra`): the fit's evidence.
    """

    curves: Mapping[str, AllanResult]
    config: AnalysisConfig
    windows: WindowSummary | Mapping[str, Any]
    input_meta: Mapping[str, Any]
    blocks: Mapping[str, Any] = field(default_factory=dict)
    spectra: Mapping[str, Any] = field(default_factory=dict)


def _init_worker() -> None:
    """A Ctrl-C in the terminal reaches the whole process group: the worker leaves it to the
    node, which finishes the save on shutdown and then closes the pool."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def make_pool(kind: str) -> Executor:
    """One worker: a spawned process (``'process'``; nothing of the node's threads or DDS state
    is forked) or a thread (``'thread'``)."""
    if kind == "process":
        return ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn"),
                                   initializer=_init_worker)
    if kind == "thread":
        return ThreadPoolExecutor(max_workers=1, thread_name_prefix="allan_fit")
    raise ValueError(f"worker kind must be one of {WORKER_KINDS}, got {kind!r}")


def fit(snap: Snapshot) -> dict[str, Any]:
    """The report (schema 1) of a :class:`Snapshot`: its curves fitted with the evidence of
    its spectra (as the samples' spectrum is offline,
    :func:`allan_ros.model.psd_evidence.spectrum_evidence`), its monitor blocks top-level
    blocks of the report, built once by :func:`build_report`."""
    curves = snap.curves
    evidence = {s: _evidence(s, f, psd, k, curves[s].fs, steps)
                for s, (f, psd, k, steps) in snap.spectra.items() if s in curves}
    return build_report(curves, config=snap.config, windows=snap.windows,
                        input_meta=snap.input_meta, evidence=evidence or None,
                        extras=ReportExtras(blocks=snap.blocks))


#: the last spectrum's evidence per sensor, kept by the worker (a process or a thread lives as
#: long as the node): the spectrum changes with a new segment (every half segment of samples,
#: 34 s at the default segment), the fit comes every ``publish_period_s``, and the evidence of
#: a 2^16-bin spectrum costs 0.7 s per sensor (running median and skirt on 32 769 bins)
_EVIDENCE: dict[str, tuple[Any, ...]] = {}


def _evidence(sensor: str, f: Any, psd: Any, segments: int, fs: float,
              steps: Any) -> list[Any]:
    """:func:`evidence_of_psd`, reused while the spectrum is the very one it was made of."""
    key = (segments, fs, tuple(steps))
    got = _EVIDENCE.get(sensor)
    if got is not None and got[0] == key and np.array_equal(got[1], psd) \
            and np.array_equal(got[2], f):
        return list(got[3])
    ev = evidence_of_psd(f, psd, segments, fs, steps)
    _EVIDENCE[sensor] = (key, psd, f, tuple(ev))
    return ev


def plot_png(report: Mapping[str, Any]) -> bytes | None:
    """The ``allan.png`` picture of ``report`` as PNG bytes
    (:func:`allan_ros.report.plot.render_png`; None without matplotlib): the analyzer's
    ``allan/plot``, drawn here so the node never imports matplotlib."""
    from allan_ros.report.plot import render_png

    return render_png(report)


def write_report(report: Mapping[str, Any], out_dir: str,
                 exports: Sequence[str] = ("kalibr",)) -> str | None:
    """Write the output set of ``report`` into ``out_dir`` (the analyzer's save after every
    fit; ``exports``: the consumers' files of the set, :data:`allan_ros.report.exports.EXPORTS`).
    Returns why the files could not be written, None when they were: a full disk must not
    cost the published fit."""
    try:
        write_outputs(report, out_dir, exports=exports)
    except Exception as exc:  # reported by the node, the fit is still good
        return f"{type(exc).__name__}: {exc}"
    return None


def stop_pool(pool: Executor) -> None:
    """Close ``pool`` without waiting for a job in progress: a worker process is terminated
    (its output files are written atomically, so the previous complete set stays), a worker
    thread is left to finish its job."""
    if not isinstance(pool, ProcessPoolExecutor):
        pool.shutdown(wait=False, cancel_futures=True)
        return
    # no public way to stop a running job: terminate the worker (_processes is stable since
    # Python 3.2), wait for it, then let shutdown() join the pool's manager thread, which has
    # seen the worker go; exiting with that thread still running prints an ignored exception
    for proc in list((getattr(pool, "_processes", None) or {}).values()):
        if proc.is_alive():
            proc.terminate()
        proc.join(timeout=5.0)
    pool.shutdown(wait=True, cancel_futures=True)


def save(out_dir: str, report: Mapping[str, Any] | None, snap: Snapshot | None,
         exports: Sequence[str] = ("kalibr",)) -> tuple[Mapping[str, Any], dict[str, Path]]:
    """Write the output set of ``report`` (or of a fresh fit of ``snap``) into ``out_dir``,
    with the consumers' files of ``exports``; returns the report and the written paths."""
    if report is None:
        if snap is None:
            raise ValueError("nothing to save: neither a report nor a snapshot")
        report = fit(snap)
    return report, write_outputs(report, out_dir, exports=exports)
