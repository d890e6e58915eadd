"""``allan_analyzer``: live Allan deviation and IEEE 952 noise terms of an IMU stream.

Subscribes ``imu/data_raw`` (sensor_msgs/Imu, sensor-data QoS, history :data:`IMU_DEPTH`).
The executor never runs a callback per message: every ``batch_period_s`` a timer takes every
queued message as serialized bytes and decodes the batch with numpy
(:mod:`io.imu_cdr`), then hands it to :class:`pipeline.streaming.StreamingAnalyzer`
(static detection, pooled overlapping Allan sums in bounded memory). Every ``publish_period_s``
the pooled curves go through :func:`pipeline.analysis.build_report` — the function the offline
tool uses — on the fit worker (:mod:`pipeline.live_worker`, a process by default), and the
result is published, latched (RELIABLE + TRANSIENT_LOCAL, depth 1):

* ``allan/gyro/curve``, ``allan/accel/curve`` (std_msgs/Float64MultiArray, axis x field x tau)
* ``allan/gyro/noise``, ``allan/accel/noise`` (std_msgs/Float64MultiArray, axis x term x field)
* ``allan/noise_covariance`` (sensor_msgs/Imu: per-sample covariance diagonals N^2 fs from the
  fit, zero readings; what a Kalman filter puts in its measurement noise)
* ``allan/gyro_bias`` (geometry_msgs/Vector3Stamped: mean rate of the last stop, rad/s)

plus the monitor (:mod:`allan_ros.nodes.monitor_wiring`: ``allan/alarm``, ``allan/plot``,
``imu/temperature`` in, ``~/rebaseline``; the change test of :mod:`allan_ros.monitor` fed the
static samples as they are committed), ``/diagnostics`` (:mod:`.analyzer_diagnostics`) and,
when ``republish_covariance`` is set, ``imu/data_cov`` (the input stream with its covariance
diagonals filled from the fit). Services (std_srvs/Trigger):
``~/reset`` and ``~/save`` (``imu.yaml``, ``report.json``, ``allan.csv`` [, ``allan.png``] into
``output_dir``, same format as ``allan_offline``); with ``output_dir`` set the worker also
writes that set after every fit, so a shutdown finds the files current.

Nothing blocks the executor: the fit, the plot and the files run on the worker, whose
completion wakes the executor through a guard condition; ``~/save`` is a coroutine in a
callback group of its own, so while it waits the timers, ``~/reset`` and the parameter services
go on (a waiting coroutine holds its group). A fit started before a ``~/reset`` is dropped,
never published or written.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from collections.abc import Callable
from concurrent.futures import BrokenExecutor, Future
from pathlib import Path
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3Stamped
from rclpy.callback_groups import CallbackGroup, MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rclpy.qos_overriding_options import QoSOverridingOptions
from rclpy.task import Future as RclpyFuture
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from allan_ros.io.imu_cdr import decode_imu_payloads, set_covariances
from allan_ros.nodes.analyzer_diagnostics import AnalyzerDiagnostics
from allan_ros.nodes.analyzer_messages import bias_msg, covariance_msg, unknown_covariance_msg
from allan_ros.nodes.common import (
    DIAGNOSTICS_QOS,
    IMU_DEPTH,
    LATCHED_QOS,
    SENSOR_QOS,
    Param,
    StartupError,
    declare,
    diagnostic_array,
    reject_read_only,
    run,
    strip_help,
    to_time,
)
from allan_ros.nodes.messages import curve_msg, empty_curve_msg, empty_noise_msg, noise_msg
from allan_ros.nodes.monitor_wiring import MONITOR_PARAMS, MonitorWiring
from allan_ros.pipeline import live_worker
from allan_ros.pipeline.analysis import AnalysisConfig
from allan_ros.pipeline.live_worker import make_pool
from allan_ros.pipeline.segments import DetectorConfig
from allan_ros.pipeline.streaming import StreamingAnalyzer
from allan_ros.pipeline.streaming_types import StopEvent, StreamingConfig
from allan_ros.report.exports import parse_exports
from allan_ros.report.types import AXES, Report

PARAMS = [
    Param("fs_hz", 0.0, "nominal IMU rate [Hz]; 0 estimates it from the stamps", 0.0, 10000.0,
          read_only=True),
    Param("points_per_decade", 10, "tau grid density (log-spaced averaging factors)", 1, 100,
          read_only=True),
    Param("tau_max_s", 1000.0, "largest averaging time [s]; memory grows with it (README)",
          0.01, 100000.0, read_only=True),
    Param("max_memory_mb", 512.0, "bound of the Allan buffers [MiB]: a rate that would need more "
          "ends the tau grid earlier (with a warning)", 4.0, 65536.0, read_only=True),
    Param("static_window_s", 1.0, "static detector window [s]", 0.01, 60.0, read_only=True),
    Param("gyro_noise_sigma", 0.0, "detector: per-sample gyro noise [rad/s]; 0 = learnt from "
          "the data", 0.0, 10.0, read_only=True),
    Param("accel_noise_sigma", 0.0, "detector: per-sample accel noise [m/s^2]; 0 = learnt from "
          "the data", 0.0, 100.0, read_only=True),
    Param("static_threshold", 12.0, "detector threshold on the test statistic (static below)",
          1e-3, 1e6, read_only=True),
    Param("static_hysteresis", 1.25, "detector hysteresis factor (>= 1)", 1.0, 100.0,
          read_only=True),
    Param("min_static_s", 5.0, "minimum duration of a static window [s]", 0.0, 3600.0,
          read_only=True),
    Param("gyro_limit", 0.0, "saturation limit [rad/s]: a sample at it ends the window; 0 = off",
          0.0, 1000.0, read_only=True),
    Param("accel_limit", 0.0, "saturation limit [m/s^2]; 0 = off", 0.0, 10000.0,
          read_only=True),
    Param("max_gap_factor", 1.5, "a stamp step above this many periods ends the window",
          1.01, 1000.0, read_only=True),
    Param("publish_period_s", 10.0, "period of the curve/fit publication [s]", 0.1, 3600.0,
          read_only=True),
    Param("batch_period_s", 1.0, "period at which every queued message is taken and analysed "
          "in one batch [s]: longer batches cost less CPU per sample (docs/performance.md); "
          "the subscription's history holds 5000 messages", 0.001, 10.0, read_only=True),
    Param("fit_tau_min_s", 0.0, "fit the noise model from this tau [s] on; 0 = from the data "
          "(filter-shaped short taus left out)", 0.0, 100000.0, read_only=True),
    Param("fit_tau_max_s", 0.0, "fit the noise model up to this tau [s]; 0 = every tau", 0.0,
          100000.0, read_only=True),
    Param("gyro_lowpass_hz", 0.0, "the gyro's output low-pass cutoff [Hz] (LSM9DS1: LPF1 of "
          "its ODR, datasheet Table 46; the launch file sets it): the gyro fit starts at 10 / "
          "cutoff or later; 0 = unknown", 0.0, 10000.0, read_only=True),
    Param("confidence", 0.683, "two-sided confidence level of the deviation bounds", 0.01, 0.999),
    Param("kalibr_mode", "max", "per-axis combination for imu.yaml: 'max' (worst axis) or "
          "'mean'", choices=("max", "mean")),
    Param("max_gyro_noise_density", 0.0, "WARN above this white gyro noise [rad/s/sqrt(Hz)]; "
          "0 = off", 0.0, 10.0),
    Param("max_accel_noise_density", 0.0, "WARN above this white accel noise "
          "[m/s^2/sqrt(Hz)]; 0 = off", 0.0, 100.0),
    Param("max_gyro_bias_instability", 0.0, "WARN above this gyro bias instability [rad/s]; "
          "0 = off", 0.0, 10.0),
    Param("stale_timeout_s", 2.0, "diagnostics go STALE after this long without data [s]",
          0.1, 3600.0),
    Param("output_dir", "", "directory for ~/save and the save on shutdown; '' = none"),
    Param("exports", "kalibr", "the consumers' files written with every save, comma-separated: "
          "kalibr (imu.yaml), openvins, vins, orbslam3, gtsam, robot_localization, px4, matlab, "
          "or all (docs/exports.md)"),
    Param("fit_worker", "process", "where the fit and the plot run: 'process' (a worker "
          "process, off the interpreter lock) or 'thread'", choices=("process", "thread"),
          read_only=True),
    Param("republish_covariance", False, "republish the input on imu/data_cov with covariance "
          "diagonals from the fit", read_only=True),
]


PARAMS += MONITOR_PARAMS


def streaming_config(values: dict[str, Any]) -> StreamingConfig:
    """The :class:`StreamingConfig` the parameters describe."""
    det = DetectorConfig(window_s=values["static_window_s"],
                         gyro_sigma=values["gyro_noise_sigma"] or None,
                         accel_sigma=values["accel_noise_sigma"] or None,
                         threshold=values["static_threshold"],
                         hysteresis=values["static_hysteresis"],
                         min_static_s=values["min_static_s"])
    return StreamingConfig(
        fs=values["fs_hz"] or None, points_per_decade=int(values["points_per_decade"]),
        tau_max_s=float(values["tau_max_s"]), detector=det,
        gyro_limit=values["gyro_limit"] or None, accel_limit=values["accel_limit"] or None,
        max_gap_factor=float(values["max_gap_factor"]),
        max_memory_bytes=int(values["max_memory_mb"] * 2**20))


class _TakenByTimer(CallbackGroup):
    """The IMU subscription's group: the executor never waits on it nor runs its callback; the
    batch timer takes every queued message at once (one wake per batch, not one per message)."""

    def can_execute(self, entity: Any) -> bool:
        return False

    def beginning_execution(self, entity: Any) -> bool:
        return False

    def ending_execution(self, entity: Any) -> None:
        return None


def _never_called(_msg: bytes) -> None:  # pragma: no cover - the batch timer takes the queue
    raise AssertionError("the IMU subscription is taken by the batch timer")


class AllanAnalyzerNode(Node):
    """Thin wrapper around :class:`StreamingAnalyzer`; see the module docstring."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("allan_analyzer", **kwargs)
        self.values = declare(self, PARAMS)
        try:
            parse_exports(str(self.values["exports"]))
        except ValueError as exc:
            raise StartupError(f"parameter exports={self.values['exports']!r}: {exc}") from None
        self.add_on_set_parameters_callback(reject_read_only(PARAMS))
        self.add_on_set_parameters_callback(self._on_params)
        self.analyzer = StreamingAnalyzer(streaming_config(self.values))
        # the analyzer's state: one callback at a time touches it, whatever the executor
        self._lock = threading.RLock()
        self._last_data = -math.inf
        self.received = 0                # messages taken from the subscription
        self.undecodable = 0             # of them, not a decodable sensor_msgs/Imu
        self.report: dict[str, Any] | None = None
        self.last_stop: StopEvent | None = None
        self.publish_errors = 0
        self._last_error = ""
        self._white_var: dict[str, np.ndarray] = {}
        self._covariances: tuple[list[float], list[float]] | None = None
        # the fit, the plot and the files run on one worker, a process by default (see
        # live_worker); its completions are run on the executor, woken by self._wake
        self._fit_pool = make_pool(str(self.values["fit_worker"]))
        self._generation = 0             # bumped by ~/reset and a rate change
        self._fit_job: Future[Any] | None = None
        self._write_job: Future[Any] | None = None
        self._finished: list[Callable[[], None]] = []
        self._finished_lock = threading.Lock()
        self._saved = False              # output_dir holds the set of a published fit
        self._closing = False
        self.snapshots = 0               # curve snapshots taken (report["input"]["snapshot"])
        self._report_accepted = -1       # samples accepted when self.report's snapshot was taken
        self.frame_id = "imu_link"       # the input's frame (REP-145), from its messages
        self._diagnostics = AnalyzerDiagnostics()   # the per-sensor /diagnostics statuses

        state = MutuallyExclusiveCallbackGroup()
        self._wake = self.create_guard_condition(self._on_worker_done, callback_group=state)
        # best effort by default (it then takes any sensor publisher); QoS overrides accepted,
        # e.g. qos_overrides./imu/data_raw.subscription.reliability:=reliable
        self.sub = self.create_subscription(
            Imu, "imu/data_raw", _never_called, SENSOR_QOS, callback_group=_TakenByTimer(),
            raw=True, qos_overriding_options=QoSOverridingOptions.with_default_policies())
        self.topic = self.sub.topic_name
        pub = self.create_publisher
        self.pub_curve = {s: pub(Float64MultiArray, f"allan/{s}/curve", LATCHED_QOS)
                          for s in ("gyro", "accel")}
        self.pub_noise = {s: pub(Float64MultiArray, f"allan/{s}/noise", LATCHED_QOS)
                          for s in ("gyro", "accel")}
        self.pub_cov = pub(Imu, "allan/noise_covariance", LATCHED_QOS)
        self.pub_bias = pub(Vector3Stamped, "allan/gyro_bias", LATCHED_QOS)
        self.pub_diag = pub(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
        self.pub_republish = (pub(Imu, "imu/data_cov", SENSOR_QOS)
                              if self.values["republish_covariance"] else None)
        # the change test, the temperature bins and allan/plot (README Monitoring)
        self.monitor = MonitorWiring(self, self.values, callback_group=state,
                                     submit=self._submit, lock=self._lock)
        self.analyzer.static_listener = (
            lambda t, g, a, new: self.monitor.on_static(t, g, a, new, self.analyzer.fs))
        self.create_service(Trigger, "~/reset", self._on_reset, callback_group=state)
        # a coroutine holds its group while it waits: ~/save has a group of its own
        self.create_service(Trigger, "~/save", self._on_save,
                            callback_group=MutuallyExclusiveCallbackGroup())
        self.create_timer(float(self.values["batch_period_s"]), self._on_batch,
                          callback_group=state)
        self.create_timer(float(self.values["publish_period_s"]), self._on_publish,
                          callback_group=state)
        self.create_timer(1.0, self._on_diagnostics, callback_group=state)
        v = self.values
        self.get_logger().info(
            f"listening on {self.topic} (history {IMU_DEPTH}); rate "
            f"{(str(v['fs_hz']) + ' Hz') if v['fs_hz'] else 'from the stamps'}; fit every "
            f"{v['publish_period_s']:g} s on a {v['fit_worker']} worker; output_dir "
            f"{v['output_dir'] or '(none: ~/save refuses)'}; taus to {v['tau_max_s']:g} s")

    def _on_params(self, changes: list[Any]) -> Any:
        from rcl_interfaces.msg import SetParametersResult

        for change in changes:
            if change.name == "kalibr_mode" and change.value not in ("max", "mean"):
                return SetParametersResult(successful=False, reason="kalibr_mode: max or mean")
            if change.name == "exports":
                try:
                    parse_exports(str(change.value))
                except ValueError as exc:
                    return SetParametersResult(successful=False, reason=f"exports: {exc}")
        for change in changes:
            self.values[change.name] = change.value
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------------ input
    def _take(self) -> list[bytes]:
        """Every message queued on the subscription (at most :data:`IMU_DEPTH`), serialized."""
        out: list[bytes] = []
        handle = self.sub.handle
        with handle:
            while len(out) < IMU_DEPTH:
                got = handle.take_message(Imu, True)
                if got is None:
                    break
                out.append(got[0])
        return out

    def _on_batch(self) -> None:
        """Take the queue, decode it in one go, feed the analyzer (vectorised)."""
        with self._lock:
            self._take_and_feed()

    def flush(self) -> list[StopEvent]:
        """Take what is queued and end the stream there (close the open window under the
        window rule), as at the end of a recording; returns the stops completed."""
        with self._lock:
            self._take_and_feed()
            return self.analyzer.flush()

    def _take_and_feed(self) -> None:
        raw = self._take()
        if not raw:
            return
        self.received += len(raw)
        self._last_data = time.monotonic()
        batch = decode_imu_payloads(raw)
        self.undecodable += batch.undecodable
        self.frame_id = batch.frame_id or self.frame_id
        if self.pub_republish is not None and self._covariances is not None:
            for msg in set_covariances(raw, *self._covariances):
                self.pub_republish.publish(msg)
        try:
            events = self.analyzer.add(batch.t, batch.gyro, batch.accel)
        except Exception as exc:  # never let a callback die; count it in diagnostics
            self.publish_errors += 1
            self._last_error = f"analysis: {exc}"
            self.get_logger().error(self._last_error)
            return
        for ev in events:
            if isinstance(ev, StopEvent):
                self.last_stop = ev
                self._publish_bias(ev)
            else:
                self.get_logger().warn(
                    f"sample rate changed ({ev.old_fs:.3f} -> {ev.measured_fs:.3f} Hz): "
                    "analysis reset")
                self._invalidate_outputs()

    def _publish_bias(self, ev: StopEvent) -> None:
        self.pub_bias.publish(bias_msg(to_time(ev.t_end), self.frame_id, ev.gyro_mean))

    # ------------------------------------------------------------------ the worker
    def _submit(self, fn: Callable[..., Any], *args: Any,
                then: Callable[[Future[Any]], None] | None = None) -> Future[Any]:
        """Run ``fn(*args)`` on the worker (a worker process that died, killed or out of
        memory, is replaced once); ``then(future)`` runs on the executor when it is done."""
        try:
            fut = self._fit_pool.submit(fn, *args)
        except BrokenExecutor:
            self.get_logger().warn("the fit worker died: starting a new one")
            self._fit_pool = make_pool(str(self.values["fit_worker"]))
            fut = self._fit_pool.submit(fn, *args)
        if then is not None:
            fut.add_done_callback(lambda f: self._from_worker(then, f))
        return fut

    def _from_worker(self, then: Callable[[Future[Any]], None], fut: Future[Any]) -> None:
        """On the worker's thread: queue ``then`` and wake the executor (guard conditions are
        the thread-safe way in; an rclpy Future completed here would wake nothing)."""
        with self._finished_lock:
            self._finished.append(lambda: then(fut))
        try:
            self._wake.trigger()
        except Exception:  # the node is gone (shutdown): nothing waits any more
            pass

    def _on_worker_done(self) -> None:
        with self._finished_lock:
            jobs, self._finished = self._finished, []
        for job in jobs:
            job()

    # ------------------------------------------------------------------ results
    def compute_report(self) -> dict[str, Any] | None:
        """The current report (schema 1) from the pooled sums, or None before any terms
        (computed on the calling thread)."""
        args = self._snapshot()
        return None if args is None else live_worker.fit(args)

    def _snapshot(self) -> live_worker.Snapshot | None:
        """A snapshot of the curves and of what the report says about them (taken here, on the
        executor's thread: cheap); :func:`live_worker.fit` turns it into a report on the
        worker. None before there are curves."""
        conf = float(self.values["confidence"])
        with self._lock:
            gyro = self.analyzer.gyro_result(conf)
            accel = self.analyzer.accel_result(conf)
            if gyro is None or accel is None:
                return None
            c = self.analyzer.counters
            windows = self.analyzer.window_summary()
            spectra = self.analyzer.spectra()
        cfg = AnalysisConfig(confidence=conf, kalibr_mode=str(self.values["kalibr_mode"]),
                             rostopic=self.topic, taus=int(self.values["points_per_decade"]),
                             fit_tau_min_s=self.values["fit_tau_min_s"] or None,
                             fit_tau_max_s=self.values["fit_tau_max_s"] or None,
                             gyro_lowpass_hz=self.values["gyro_lowpass_hz"] or None)
        self.snapshots += 1
        meta = {"source": "live", "topic": self.topic, "counters": dict(c.__dict__),
                "snapshot": self.snapshots}
        return live_worker.Snapshot({"gyro": gyro, "accel": accel}, cfg, windows, meta,
                                    blocks=self.monitor.report_blocks(), spectra=spectra)

    def _on_publish(self) -> None:
        """Start the next fit off the executor (one at a time): it takes up to seconds on a
        slow computer, and the executor must keep taking samples. The stop in progress, if
        any, gives the bias estimate meanwhile."""
        stop = self.analyzer.current_stop()
        if stop is not None:
            self._publish_bias(stop)
        if self._fit_job is not None or self._closing:
            return
        try:
            args = self._snapshot()
            if args is not None:
                gen = self._generation
                self._fit_job = self._submit(live_worker.fit, args,
                                             then=lambda f: self._fit_done(f, gen))
        except Exception as exc:
            self.publish_errors += 1
            self._last_error = f"fit: {exc}"
            self.get_logger().error(self._last_error)

    def _fit_done(self, fut: Future[Any], generation: int) -> None:
        """A fit finished: publish it and write the output set, unless a reset came since."""
        if fut is self._fit_job:
            self._fit_job = None
        if generation != self._generation or self._closing:
            return                       # a fit of data from before ~/reset: dropped
        try:
            report = fut.result()
        except Exception as exc:  # a fit failure must not kill the node
            self.publish_errors += 1
            self._last_error = f"fit: {exc}"
            self.get_logger().error(self._last_error)
            return
        self._publish_report(report)
        self.monitor.after_fit(report, self.frame_id)
        out = str(self.values["output_dir"])
        if out and self._write_job is None:
            self._write_job = self._submit(live_worker.write_report, report, out,
                                           self._exports(), then=self._write_done)

    def _write_done(self, fut: Future[Any]) -> None:
        self._write_job = None
        try:
            error = fut.result()
        except Exception as exc:
            error = f"{type(exc).__name__}: {exc}"
        if error:
            self.get_logger().warn(f"outputs not written: {error}")
        else:
            self._saved = True

    def _publish_report(self, report: dict[str, Any]) -> None:
        self.report = report
        self._report_accepted = int(report["input"]["counters"]["accepted"])
        rep = Report.from_json(report)
        for s in ("gyro", "accel"):
            block = rep.sensor(s)
            if block is None:
                continue
            self.pub_curve[s].publish(curve_msg(block))
            self.pub_noise[s].publish(noise_msg(block))
            self._white_var[s] = np.array([block.axes[a].discrete_time
                                           .white_noise_variance_per_sample for a in AXES])
        cov = covariance_msg(self.get_clock().now().to_msg(), self.frame_id,
                             self._white_var["gyro"], self._white_var["accel"])
        self._covariances = (list(cov.angular_velocity_covariance),
                             list(cov.linear_acceleration_covariance))
        self.pub_cov.publish(cov)

    # ------------------------------------------------------------------ health
    def diagnostics(self) -> list[Any]:
        """One DiagnosticStatus per sensor (built from the last report and the counters), then
        the monitor's."""
        with self._lock:
            st = self.analyzer.status()
        out = self._diagnostics.statuses(
            st, self.report, self.values, received=self.received, undecodable=self.undecodable,
            last_data=self._last_data, topic=self.topic,
            publish_error=self._last_error if self.publish_errors else None)
        out.append(self.monitor.diagnostic(self.topic))
        return out

    def _on_diagnostics(self) -> None:
        statuses = self.diagnostics()
        self.monitor.publish_alarm(statuses[-1])
        self.pub_diag.publish(diagnostic_array(self, statuses))

    # ------------------------------------------------------------------ services
    def _invalidate_outputs(self) -> None:
        """The analysis restarted (``~/reset``, a rate change): drop the old fit and latch
        empty outputs, so no subscriber, late joiners included, keeps a stale fit: curves with
        no taus, NaN noise terms, covariances marked unknown (element 0 = -1, as sensor_msgs/Imu
        defines), a NaN gyro bias. A fit still running is dropped when it ends."""
        self._generation += 1
        self._fit_job = None
        self.report = None
        self._white_var = {}
        self._covariances = None
        self.last_stop = None
        for s in ("gyro", "accel"):
            self.pub_curve[s].publish(empty_curve_msg())
            self.pub_noise[s].publish(empty_noise_msg())
        cov = unknown_covariance_msg(self.get_clock().now().to_msg(), self.frame_id)
        self.pub_cov.publish(cov)
        self.pub_bias.publish(bias_msg(cov.header.stamp, self.frame_id, [math.nan] * 3))

    def _on_reset(self, request: Any, response: Any) -> Any:
        with self._lock:
            self.analyzer.reset()
        self._diagnostics.reset()
        self._invalidate_outputs()
        self.monitor.reset()
        self.publish_errors = 0
        self.get_logger().info("~/reset: analysis restarted, outputs emptied")
        response.success, response.message = True, "analysis reset"
        return response

    def save(self) -> dict[str, Path]:
        """Write the current report into ``output_dir`` (atomically), on the calling thread;
        raises on failure. The last published report is written as it is when no sample was
        accepted since its snapshot (no refit)."""
        return live_worker.save(*self._save_args())[1]

    def _exports(self) -> tuple[str, ...]:
        """The consumers' files each save writes (the ``exports`` parameter)."""
        return parse_exports(str(self.values["exports"]))

    def _save_args(self) -> tuple[str, dict[str, Any] | None, live_worker.Snapshot | None,
                                  tuple[str, ...]]:
        """What :func:`live_worker.save` needs (taken on the executor's thread): the output
        directory and the current report, or a snapshot to fit. Raises ValueError when there is
        nothing to save."""
        out = str(self.values["output_dir"])
        if not out:
            raise ValueError("output_dir is not set")
        self._on_batch()
        current = self.report
        if current is not None and self._report_accepted == self.analyzer.counters.accepted:
            return out, current, None, self._exports()
        args = self._snapshot()
        if args is None:
            raise ValueError("no static data analysed yet")
        return out, None, args, self._exports()

    async def _on_save(self, request: Any, response: Any) -> Any:
        """``~/save``: the fit and the plot run on the worker; the executor keeps taking
        samples, publishing diagnostics and answering other services while this call waits
        (its own callback group; the worker's completion wakes the executor)."""
        t0 = time.monotonic()
        try:
            done: RclpyFuture = RclpyFuture()
            self._submit(live_worker.save, *self._save_args(), then=done.set_result)
            finished = await done
            written = finished.result()[1]
        except Exception as exc:
            response.success, response.message = False, f"not saved: {exc}"
            self.get_logger().warn(f"~/save: {response.message}")
            return response
        response.success = True
        response.message = "wrote " + ", ".join(str(p) for p in written.values())
        self.get_logger().info(f"~/save: {response.message} in {time.monotonic() - t0:.2f} s")
        return response

    def destroy_node(self) -> None:
        """Shut down quickly: with ``output_dir`` set the worker has written the output set
        after every fit, so the files are current to the last published fit and a write in
        progress gets ``_SHUTDOWN_WAIT_S`` to finish; only when no fit was ever saved does the
        shutdown wait for a fit and a save. Then the worker is stopped and the node destroyed."""
        self._closing = True
        out = str(self.values.get("output_dir") or "")
        try:
            job = self._write_job
            if out and self._saved and job is not None:
                try:
                    job.result(timeout=_SHUTDOWN_WAIT_S)
                except Exception:  # the wait ran out, or the job failed: the last set stays
                    pass
            if out and not self._saved:
                try:
                    self._submit(live_worker.save, *self._save_args()).result()
                except Exception as exc:
                    self.get_logger().warn(f"no save on shutdown: {exc}")
        finally:
            live_worker.stop_pool(self._fit_pool)
            super().destroy_node()


#: Seconds a fit in progress may take to finish at shutdown when the files are already current.
_SHUTDOWN_WAIT_S = 1.0


def main(argv: list[str] | None = None) -> int:
    """``ros2 run allan_ros allan_analyzer [--ros-args ...]``."""
    if strip_help(argv, "allan_analyzer", __doc__ or "", PARAMS):
        return 0
    args = None if argv is None else ["allan_analyzer", *argv]
    return run(lambda: AllanAnalyzerNode(), args)


if __name__ == "__main__":
    sys.exit(main())
