"""In-process tests of the ROS 2 nodes (no launch_testing).

Each test builds a private ``rclpy.context.Context``, loads the shipped YAML through
``--params-file`` like ``ros2 run`` would, and spins it as ``rclpy.spin()`` does, in a thread;
the test waits on counts and events (never on a ``spin_once`` loop, which would hide an executor
that never wakes). Services are called through clients. Assertions are on message contents.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy", reason="needs rclpy (pip install '.[ros]')")

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from geometry_msgs.msg import Vector3Stamped  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import Imu  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from allan_ros.base.samples import ImuSamples  # noqa: E402
from allan_ros.model.synth import NoiseSpec, generate  # noqa: E402
from allan_ros.nodes.analyzer_node import AllanAnalyzerNode  # noqa: E402
from allan_ros.nodes.common import LATCHED_QOS, SENSOR_QOS, to_time  # noqa: E402
from allan_ros.nodes.driver_node import LSM9DS1DriverNode  # noqa: E402
from allan_ros.nodes.messages import unpack  # noqa: E402
from allan_ros.pipeline.pooling import pooled_oavar  # noqa: E402
from allan_ros.pipeline.segments import static_segments  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DRIVER_YAML = str(ROOT / "config" / "lsm9ds1_driver.yaml")
ANALYZER_YAML = str(ROOT / "config" / "allan_analyzer.yaml")


@pytest.fixture()
def ros() -> Iterator[tuple[Context, SingleThreadedExecutor]]:
    """A private context and an executor spinning in a thread, as ``rclpy.spin()`` runs a node
    for a user: nodes added to it are served at once (a ``spin_once`` loop in the test would
    hide an executor that never wakes)."""
    ctx = Context()
    rclpy.init(context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    errors: list[BaseException] = []

    def spin() -> None:
        try:
            ex.spin()
        except ExternalShutdownException:
            pass
        except BaseException as exc:  # a callback raised: the test fails on it
            errors.append(exc)

    thread = threading.Thread(target=spin, name="executor", daemon=True)
    thread.start()
    try:
        yield ctx, ex
    finally:
        # a test that failed half-way leaves its nodes up: destroy them, or a latched publisher
        # of this test can still be discovered by the next one on the same domain
        for node in ex.get_nodes():
            ex.remove_node(node)
            try:
                node.destroy_node()
            except Exception:  # already destroyed by the test
                pass
        ex.shutdown()
        rclpy.shutdown(context=ctx)
        thread.join(timeout=30.0)
    assert not errors, errors


def spin_until(ex: SingleThreadedExecutor, cond: Callable[[], bool], timeout: float) -> bool:
    """Wait until ``cond()`` holds while ``ex`` spins in its thread; ``timeout`` [s] only ends
    a test that would otherwise hang."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.005)
    return cond()


def close(ex: SingleThreadedExecutor, *nodes: Any) -> None:
    """Take ``nodes`` out of the spinning executor, let it finish what it was running (a task
    queued behind it has run), then destroy them."""
    for node in nodes:
        ex.remove_node(node)
    fence = ex.create_task(lambda: None)
    assert spin_until(ex, fence.done, 60.0)
    for node in nodes:
        node.destroy_node()


def stamp(msg: Imu) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def levels(arrays: list[DiagnosticArray], name: str) -> list[bytes]:
    return [s.level for a in arrays for s in a.status if s.name == name]


def driver_node(ctx: Context, **overrides: object) -> LSM9DS1DriverNode:
    params = [Parameter("device", value="sim")]
    params += [Parameter(k, value=v) for k, v in overrides.items()]
    return LSM9DS1DriverNode(context=ctx, parameter_overrides=params,
                             cli_args=["--ros-args", "--params-file", DRIVER_YAML])


def analyzer_node(ctx: Context, **overrides: object) -> AllanAnalyzerNode:
    params = [Parameter(k, value=v) for k, v in overrides.items()]
    return AllanAnalyzerNode(context=ctx, parameter_overrides=params,
                             cli_args=["--ros-args", "--params-file", ANALYZER_YAML])


# ---------------------------------------------------------------------------------- driver
def test_driver_sim_publishes_rep145_imu_at_the_configured_rate(ros) -> None:
    ctx, ex = ros
    node = driver_node(ctx, odr_hz=238.0, diagnostics_period_s=0.5)
    probe = rclpy.create_node("probe", context=ctx)
    imu: list[Imu] = []
    diags: list[DiagnosticArray] = []
    mags: list = []
    from sensor_msgs.msg import MagneticField, Temperature

    temps: list = []
    probe.create_subscription(Imu, "imu/data_raw", imu.append, SENSOR_QOS)
    probe.create_subscription(MagneticField, "imu/mag", mags.append, SENSOR_QOS)
    probe.create_subscription(Temperature, "imu/temperature", temps.append, SENSOR_QOS)
    probe.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 10)
    ex.add_node(node)
    ex.add_node(probe)
    assert spin_until(ex, lambda: len(imu) >= 700 and len(diags) >= 3, 20.0)
    for timer in node.timers:  # stop the driver, then drain what is in flight
        timer.cancel()
    spin_until(ex, lambda: False, 0.3)
    t = np.array([stamp(m) for m in imu])
    dt = np.diff(t)
    assert np.all(dt > 0), "stamps must be strictly increasing"
    # uniform stamps at the configured rate (the driver smooths read-time jitter)
    assert np.median(dt) == pytest.approx(1 / 238.0, rel=0.02)
    late = dt[len(dt) // 2:]
    period = 1 / 238.0
    # uniform stamps: 95 % of the steps within 10 % of the period. Stamping with read times
    # would jump by the 20 ms timer's jitter at every read (every ~5th step); the stamp PLL
    # itself is pinned to 1e-4 of a period in test_lsm9ds1 (here it is still locking in).
    # A longer step is a real gap (samples lost on a loaded machine), which must be counted.
    assert np.percentile(np.abs(late - np.median(late)), 95) < 0.10 * period
    if np.any(dt > 1.5 * period):
        c = node.driver.counters
        lost_in_transport = node.published - len(imu)  # best-effort QoS may drop
        assert c.samples_lost + c.samples_dropped + c.fifo_overruns + lost_in_transport > 0
    acc = np.array([[m.linear_acceleration.x, m.linear_acceleration.y,
                     m.linear_acceleration.z] for m in imu])
    assert acc[:, 2].mean() == pytest.approx(9.80665, abs=0.02)  # +g on z at rest (REP-103)
    assert np.abs(acc[:, :2].mean(axis=0)).max() < 0.02
    gyro = np.array([[m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z]
                     for m in imu])
    assert gyro.mean() == pytest.approx(0.01, abs=0.002)  # the configured sim bias, rad/s
    m0 = imu[0]
    assert m0.header.frame_id == "imu_link"
    assert m0.orientation_covariance[0] == -1.0
    assert all(v == 0.0 for v in m0.angular_velocity_covariance)  # stddev 0 -> unknown
    assert mags and temps
    assert 10e-6 < math.hypot(mags[-1].magnetic_field.x, mags[-1].magnetic_field.y,
                              mags[-1].magnetic_field.z) < 100e-6  # tesla, not gauss
    assert temps[-1].temperature == pytest.approx(30.0, abs=1.0)
    st = [s for a in diags for s in a.status if s.name == "lsm9ds1_driver: imu"][-1]
    kv = {v.key: v.value for v in st.values}
    assert float(kv["configured_rate_hz"]) == 238.0
    # the rate is counted in sensor time: late reads on a busy host leave it at the ODR, only
    # samples lost to a FIFO overrun lower it, and then the status says how many
    lost = int(kv["samples_lost"]) + int(kv["samples_dropped"])
    if st.level == DiagnosticStatus.OK:
        assert float(kv["achieved_rate_hz"]) == pytest.approx(238.0, rel=0.1)
    else:
        assert st.level == DiagnosticStatus.WARN and lost > 0, st.message
        assert "samples lost" in st.message
    assert "LSM9DS1" in st.hardware_id
    close(ex, node, probe)


def test_driver_bus_fault_goes_error_and_recovers(ros) -> None:
    ctx, ex = ros
    node = driver_node(ctx, diagnostics_period_s=0.3)
    probe = rclpy.create_node("probe", context=ctx)
    diags: list[DiagnosticArray] = []
    imu: list[Imu] = []
    probe.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 10)
    probe.create_subscription(Imu, "imu/data_raw", imu.append, SENSOR_QOS)
    ex.add_node(node)
    ex.add_node(probe)
    name = "lsm9ds1_driver: imu"
    assert spin_until(ex, lambda: DiagnosticStatus.OK in levels(diags, name), 10.0)
    node.bus.nack_probability = 1.0  # a loose wire: every transfer NACKs
    n_before = len(imu)
    assert spin_until(ex, lambda: DiagnosticStatus.ERROR in levels(diags, name), 10.0)
    n_fault = len(imu)
    assert n_fault - n_before < 60  # nothing made up while the bus is dead
    node.bus.nack_probability = 0.0
    diags.clear()
    assert spin_until(ex, lambda: levels(diags, name)[-1:] == [DiagnosticStatus.OK]
                      and len(imu) > n_fault + 50, 15.0)
    t = np.array([stamp(m) for m in imu])
    assert np.all(np.diff(t) > 0)
    kv = {v.key: v.value for a in diags for s in a.status for v in s.values}
    assert int(kv["bus_errors"]) > 0
    assert int(kv["reinits"]) >= 1
    close(ex, node, probe)


def test_driver_i2c_without_bus_fails_at_start_with_a_clear_message(ros) -> None:
    from allan_ros.nodes.common import StartupError

    ctx, _ = ros
    with pytest.raises(StartupError, match="i2c"):
        LSM9DS1DriverNode(context=ctx, parameter_overrides=[
            Parameter("device", value="i2c"), Parameter("i2c_bus", value=250)],
            cli_args=["--ros-args", "--params-file", DRIVER_YAML])


@pytest.mark.parametrize("override,match", [
    (Parameter("device", value="bogus"), "device='bogus': must be one of"),
    (Parameter("odr_hz", value=2000.0), r"odr_hz=2000.0: out of range in \[14.9, 952.0\]"),
    (Parameter("burst_samples", value=64), r"burst_samples=64: out of range in \[1, 32\]"),
    (Parameter("odr_hz", value="fast"), "odr_hz='fast': expected a float"),
])
def test_driver_bad_parameters_fail_at_start_in_one_line(ros, override, match) -> None:
    from allan_ros.nodes.common import StartupError

    ctx, _ = ros
    with pytest.raises(StartupError, match=match):
        LSM9DS1DriverNode(context=ctx, parameter_overrides=[
            Parameter("device", value="sim"), override])


def test_bad_startup_value_exits_2_with_one_line() -> None:
    """What ``ros2 run allan_ros lsm9ds1_driver --ros-args -p odr_hz:=2000.0`` prints."""
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-m", "allan_ros.nodes.driver_node", "--ros-args",
                          "-p", "device:=sim", "-p", "odr_hz:=2000.0"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2, out.stderr
    lines = [ln for ln in out.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "odr_hz=2000.0" in lines[0] and "952" in lines[0], out.stderr
    assert "Traceback" not in out.stderr + out.stdout


def test_driver_integer_for_a_double_and_parameters_that_act(ros) -> None:
    ctx, ex = ros
    node = driver_node(ctx, odr_hz=238)          # ``-p odr_hz:=238`` types an integer
    assert node.get_parameter("odr_hz").value == 238.0 and node.cfg.odr_hz == 238.0
    probe = rclpy.create_node("probe_params", context=ctx)
    imu: list[Imu] = []
    probe.create_subscription(Imu, "imu/data_raw", imu.append, 10)   # default: reliable
    ex.add_node(node)
    ex.add_node(probe)
    assert spin_until(ex, lambda: len(imu) > 10, 10.0)
    assert imu[-1].angular_velocity_covariance[0] == 0.0          # unknown at start
    res = node.set_parameters([Parameter("angular_velocity_stddev", value=0.01),
                               Parameter("linear_acceleration_stddev", value=0.05),
                               Parameter("sim_nack_probability", value=0.25)])
    assert all(r.successful for r in res)
    assert node.bus.nack_probability == 0.25
    imu.clear()
    assert spin_until(ex, lambda: len(imu) > 10, 10.0)
    assert imu[-1].angular_velocity_covariance[0] == pytest.approx(1e-4)
    assert imu[-1].linear_acceleration_covariance[4] == pytest.approx(2.5e-3)
    res = node.set_parameters([Parameter("odr_hz", value=476.0)])
    assert not res[0].successful and "read-only" in res[0].reason


# ---------------------------------------------------------------------------------- analyzer
def _imu_msgs(samples: ImuSamples) -> list[Imu]:
    out = []
    for t, g, a in zip(samples.t, samples.gyro, samples.accel):
        m = Imu()
        m.header.stamp = to_time(float(t))
        m.header.frame_id = "rig_imu"
        m.orientation_covariance[0] = -1.0
        m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z = map(float, g)
        m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z = map(float, a)
        out.append(m)
    return out


def test_analyzer_matches_offline_analysis_and_latches(ros, tmp_path: Path) -> None:
    ctx, ex = ros
    fs, n = 200.0, 6000
    gyro = generate(NoiseSpec(white=1e-3, bias=0.02), fs, n, seed=3)
    accel = generate(NoiseSpec(white=4e-3), fs, n, seed=4) + np.array([0.0, 0.0, 9.80665])
    t = 1000.0 + np.arange(n) / fs
    samples = ImuSamples(t, gyro, accel, "imu_link")
    node = analyzer_node(ctx, fs_hz=fs, publish_period_s=0.5, min_static_s=2.0,
                         static_window_s=0.25, tau_max_s=4.0, output_dir=str(tmp_path))
    src = rclpy.create_node("source", context=ctx)
    pub = src.create_publisher(Imu, "imu/data_raw", SENSOR_QOS)
    ex.add_node(node)
    ex.add_node(src)
    assert spin_until(ex, lambda: pub.get_subscription_count() > 0, 5.0)
    msgs = _imu_msgs(samples)
    for i in range(0, n, 100):
        for m in msgs[i:i + 100]:
            pub.publish(m)
        want = min(n, i + 100)
        assert spin_until(ex, lambda want=want: node.received >= want, 5.0)
    assert spin_until(ex, lambda: node.analyzer.counters.accepted == n, 10.0), (
        f"analyzer accepted {node.analyzer.counters.accepted} of {n} messages")
    node.flush()
    # the fit runs off the executor: wait for a report of a snapshot taken after the flush
    taken = node.snapshots
    assert spin_until(ex, lambda: node.report is not None
                      and node.report["input"]["snapshot"] > taken, 10.0)

    # a subscriber created after publication still receives the latched outputs
    late = rclpy.create_node("late_filter", context=ctx)
    got: dict[str, list] = {"curve": [], "noise": [], "cov": [], "bias": []}
    late.create_subscription(Float64MultiArray, "allan/gyro/curve", got["curve"].append,
                             LATCHED_QOS)
    late.create_subscription(Float64MultiArray, "allan/gyro/noise", got["noise"].append,
                             LATCHED_QOS)
    late.create_subscription(Imu, "allan/noise_covariance", got["cov"].append, LATCHED_QOS)
    late.create_subscription(Vector3Stamped, "allan/gyro_bias", got["bias"].append, LATCHED_QOS)
    ex.add_node(late)
    assert spin_until(ex, lambda: all(got.values()), 5.0), {k: len(v) for k, v in got.items()}

    curve = unpack(got["curve"][-1])  # (axis, field, tau)
    assert curve.shape[:2] == (3, 5)
    m = np.rint(curve[0, 0] * fs).astype(np.int64)
    # the offline path on the same samples: same windows, same pooled sums
    cfg = node.analyzer.config.detector
    segs = static_segments(samples, cfg, fs=fs)
    assert segs
    offline = pooled_oavar(samples.gyro, fs, m, segs).result(fs, m)
    for a in range(3):
        # the published curve and its band are the offline ones
        np.testing.assert_allclose(curve[a, 1], offline.dev[:, a], rtol=1e-9)
        np.testing.assert_allclose(curve[a, 2], offline.lo[:, a], rtol=1e-9)
        np.testing.assert_allclose(curve[a, 3], offline.hi[:, a], rtol=1e-9)
        np.testing.assert_allclose(curve[a, 4], offline.n, rtol=0)
        assert np.all(curve[a, 2] < curve[a, 1]) and np.all(curve[a, 1] < curve[a, 3])
    noise = unpack(got["noise"][-1])  # (axis, term, field)
    white = noise[:, 1, 0]
    np.testing.assert_allclose(white, 1e-3, rtol=0.1)  # rad/s/sqrt(Hz)
    cov = got["cov"][-1]
    np.testing.assert_allclose(cov.angular_velocity_covariance[0], white[0] ** 2 * fs,
                               rtol=1e-6)  # per-sample variance N^2 fs
    # the outputs carry the input's frame (REP-145), not a hard-coded one
    assert cov.header.frame_id == "rig_imu" and got["bias"][-1].header.frame_id == "rig_imu"
    assert got["bias"][-1].vector.z == pytest.approx(0.02, abs=0.002)  # mean rate of the stop

    # ~/save writes the offline tool's formats
    cli = late.create_client(Trigger, "allan_analyzer/save")
    assert cli.wait_for_service(timeout_sec=5.0)
    fut = cli.call_async(Trigger.Request())
    assert spin_until(ex, fut.done, 10.0)
    assert fut.result().success, fut.result().message
    for name in ("imu.yaml", "report.json", "allan.csv"):
        assert (tmp_path / name).stat().st_size > 0
    # the node is alive after the save: diagnostics keep coming, parameters answer, a second
    # save answers too (the first ~/save used to freeze the executor for good)
    diags: list[DiagnosticArray] = []
    late.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 10)
    assert spin_until(ex, lambda: len(diags) >= 2, 30.0)
    from rcl_interfaces.srv import GetParameters

    params = late.create_client(GetParameters, "allan_analyzer/get_parameters")
    assert params.wait_for_service(timeout_sec=10.0)
    got_param = params.call_async(GetParameters.Request(names=["output_dir"]))
    assert spin_until(ex, got_param.done, 30.0)
    assert got_param.result().values[0].string_value == str(tmp_path)
    again = cli.call_async(Trigger.Request())
    assert spin_until(ex, again.done, 60.0) and again.result().success
    # exports act at the next save; an unknown one is refused
    assert not node.set_parameters([Parameter("exports", value="vins,nosuch")])[0].successful
    assert node.set_parameters([Parameter("exports", value="vins,px4")])[0].successful
    third = cli.call_async(Trigger.Request())
    assert spin_until(ex, third.done, 60.0) and third.result().success
    assert (tmp_path / "vins_imu.yaml").stat().st_size > 0
    assert "px4_ekf2_params.txt" in third.result().message
    assert not (tmp_path / "imu.yaml").exists()      # the set is what exports names

    # the report's input checks reach /diagnostics as WARN, as they reach the offline summary
    node.report["input"]["checks"] = [{"check": "dead_axis", "severity": "warning",
                                       "message": "gyro z is constant in every window"}]
    node._last_data = time.monotonic()      # not STALE, however long the steps above took
    gyro_status = next(st for st in node.diagnostics() if st.name == "allan_analyzer: gyro")
    assert gyro_status.level == DiagnosticStatus.WARN
    assert "gyro z is constant" in gyro_status.message

    # ~/reset latches empty outputs: a filter joining later never gets the old fit
    reset = late.create_client(Trigger, "allan_analyzer/reset")
    assert reset.wait_for_service(timeout_sec=5.0)
    fut = reset.call_async(Trigger.Request())
    assert spin_until(ex, fut.done, 10.0) and fut.result().success
    later = rclpy.create_node("later_filter", context=ctx)
    after: dict[str, list] = {"curve": [], "noise": [], "cov": [], "bias": []}
    later.create_subscription(Float64MultiArray, "allan/gyro/curve", after["curve"].append,
                              LATCHED_QOS)
    later.create_subscription(Float64MultiArray, "allan/gyro/noise", after["noise"].append,
                              LATCHED_QOS)
    later.create_subscription(Imu, "allan/noise_covariance", after["cov"].append, LATCHED_QOS)
    later.create_subscription(Vector3Stamped, "allan/gyro_bias", after["bias"].append,
                              LATCHED_QOS)
    ex.add_node(later)
    assert spin_until(ex, lambda: all(after.values()), 5.0), {k: len(v) for k, v in after.items()}
    assert len(after["curve"]) == 1                       # only the latest, the empty one
    assert unpack(after["curve"][0]).shape == (3, 5, 0)
    assert np.isnan(unpack(after["noise"][0])).all()
    assert after["cov"][0].angular_velocity_covariance[0] == -1.0       # "unknown" (Imu.msg)
    assert after["cov"][0].linear_acceleration_covariance[0] == -1.0
    assert np.isnan(after["bias"][0].vector.z)
    assert node.report is None
    close(ex, node, src, late, later)


def test_reset_drops_the_fit_in_progress(ros, tmp_path: Path,
                                        monkeypatch: pytest.MonkeyPatch) -> None:
    """A fit that was running when ~/reset came is never published nor written: the files
    in output_dir would otherwise pair the old data with a fresh start."""
    from allan_ros.pipeline import live_worker

    ctx, ex = ros
    started, release, returned = threading.Event(), threading.Event(), threading.Event()
    real_fit = live_worker.fit

    def gated_fit(args):  # the worker thread's fit, held until the test has reset
        started.set()
        release.wait(120.0)
        try:
            return real_fit(args)
        finally:
            returned.set()

    monkeypatch.setattr(live_worker, "fit", gated_fit)
    fs, n = 200.0, 3000
    gyro = generate(NoiseSpec(white=1e-3), fs, n, seed=5)
    accel = generate(NoiseSpec(white=4e-3), fs, n, seed=6) + np.array([0.0, 0.0, 9.80665])
    samples = ImuSamples(1000.0 + np.arange(n) / fs, gyro, accel, "imu_link")
    node = analyzer_node(ctx, fs_hz=fs, publish_period_s=0.5, min_static_s=2.0,
                         static_window_s=0.25, tau_max_s=2.0, output_dir=str(tmp_path),
                         fit_worker="thread")
    src = rclpy.create_node("source", context=ctx)
    pub = src.create_publisher(Imu, "imu/data_raw", SENSOR_QOS)
    ex.add_node(node)
    ex.add_node(src)
    assert spin_until(ex, lambda: pub.get_subscription_count() > 0, 30.0)
    for i, m in enumerate(_imu_msgs(samples)):
        pub.publish(m)
        if i % 200 == 199:
            spin_until(ex, lambda i=i: node.received > i - 100, 30.0)
    assert spin_until(ex, started.is_set, 120.0)           # a fit is running on the worker
    reset = src.create_client(Trigger, "allan_analyzer/reset")
    assert reset.wait_for_service(timeout_sec=10.0)
    fut = reset.call_async(Trigger.Request())
    assert spin_until(ex, fut.done, 60.0) and fut.result().success
    release.set()
    assert spin_until(ex, returned.is_set, 120.0)
    fence = ex.create_task(lambda: None)       # the completion reached the executor and ran
    assert spin_until(ex, lambda: fence.done() and not node._finished, 60.0)
    assert spin_until(ex, lambda: node._fit_job is None or node._fit_job.done(), 60.0)
    assert node.report is None
    assert not (tmp_path / "report.json").exists() and not (tmp_path / "imu.yaml").exists()
    close(ex, node, src)


def test_analyzer_diagnostics_stale_without_data_then_ok_while_collecting(ros) -> None:
    ctx, ex = ros
    node = analyzer_node(ctx, stale_timeout_s=0.3)
    probe = rclpy.create_node("probe", context=ctx)
    diags: list[DiagnosticArray] = []
    probe.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 10)
    ex.add_node(node)
    ex.add_node(probe)
    assert spin_until(ex, lambda: len(diags) >= 1, 5.0)
    for name in ("allan_analyzer: gyro", "allan_analyzer: accel"):
        assert levels(diags, name)[-1] == DiagnosticStatus.STALE
    node._last_data = time.monotonic() + 3600.0  # data "arriving" but nothing analysed yet
    diags.clear()
    assert spin_until(ex, lambda: len(diags) >= 1, 5.0)
    # collecting normally is OK (advice and progress go in the message, not the level)
    gyro = [st for a in diags for st in a.status if st.name == "allan_analyzer: gyro"][-1]
    assert gyro.level == DiagnosticStatus.OK
    assert gyro.message.startswith("collecting static data")
    close(ex, node, probe)


def test_driver_and_analyzer_together_on_the_simulated_chip(ros) -> None:
    """The README's rig: lsm9ds1_driver (sim) -> imu/data_raw -> allan_analyzer."""
    ctx, ex = ros
    driver = driver_node(ctx, odr_hz=238.0)
    # reliable end to end (QoS overrides), so that the messages can be counted
    analyzer = analyzer_node(ctx, publish_period_s=1.0, min_static_s=1.0,
                             static_window_s=0.25, tau_max_s=1.0, **{
                                 "qos_overrides./imu/data_raw.subscription.reliability":
                                 "reliable"})
    assert analyzer.sub.qos_profile.reliability == ReliabilityPolicy.RELIABLE
    late = rclpy.create_node("filter", context=ctx)
    probe = rclpy.create_node("probe", context=ctx)
    seen: list[Imu] = []
    probe.create_subscription(Imu, "imu/data_raw", seen.append,
                              QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE))
    ex.add_node(driver)
    ex.add_node(analyzer)
    ex.add_node(probe)
    assert spin_until(ex, lambda: analyzer.report is not None, 30.0)
    for timer in driver.timers:  # stop the chip, drain, then compare on the same messages
        timer.cancel()
    # drained when both reliable readers have every message the driver published (a count,
    # not a time: on a loaded machine the executor takes a while to empty 5000-deep queues)
    assert spin_until(ex, lambda: analyzer.received == len(seen) == driver.published, 120.0), (
        analyzer.received, len(seen), driver.published)
    analyzer.flush()
    taken = analyzer.snapshots             # the fit runs off the executor: wait for its report
    assert spin_until(ex, lambda: analyzer.report is not None
                      and analyzer.report["input"]["snapshot"] > taken, 30.0)
    noise: list[Float64MultiArray] = []
    curves: list[Float64MultiArray] = []
    late.create_subscription(Float64MultiArray, "allan/gyro/noise", noise.append, LATCHED_QOS)
    late.create_subscription(Float64MultiArray, "allan/accel/curve", curves.append, LATCHED_QOS)
    ex.add_node(late)
    assert spin_until(ex, lambda: bool(noise) and bool(curves), 5.0)
    white = unpack(noise[-1])[:, 1, 0]
    # the sim's gyro white noise density is 5e-4 rad/s/sqrt(Hz) (shipped config)
    np.testing.assert_allclose(white, 5e-4, rtol=0.3)
    c = analyzer.analyzer.counters
    assert c.rejected_out_of_order == 0 and c.rejected_nan == 0
    assert c.rate_changes == 0, analyzer.analyzer.status().warnings

    # the offline analysis of the very messages the analyzer received gives the same curve
    assert len(seen) == analyzer.received == driver.published
    samples = ImuSamples(
        [stamp(m) for m in seen],
        [[m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z] for m in seen],
        [[m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z]
         for m in seen])
    fs = analyzer.analyzer.fs
    curve = unpack(curves[-1])
    m = np.rint(curve[0, 0] * fs).astype(np.int64)
    segs = static_segments(samples, analyzer.analyzer.config.detector, fs=fs)
    offline = pooled_oavar(samples.accel, fs, m, segs).result(fs, m)
    c = analyzer.analyzer.counters
    where = (c, segs, [(b - a) / fs for a, b in segs], len(samples), fs,
             float(np.max(np.diff(samples.t))), analyzer.analyzer.status().warnings)
    assert offline.dev.shape[0] == curve.shape[2], where
    for a in range(3):
        np.testing.assert_allclose(curve[a, 1], offline.dev[:, a], rtol=1e-9, err_msg=str(where))
    close(ex, driver, analyzer, late, probe)


def test_signals_exit_cleanly_while_data_flow(ros, tmp_path: Path) -> None:
    """SIGINT (what Ctrl-C sends to ``ros2 run``) and SIGTERM (what ``ros2 launch``, systemd and
    docker stop send) to a driver and an analyzer while messages flow and the analyzer fits:
    exit code 0, no traceback, no error log, and the analyzer's save on shutdown is written,
    every time; also with SIGINT delivered twice, as Ctrl-C on ``ros2 launch`` does.
    ``ALLAN_ROS_SIGNAL_RUNS`` sets the number of runs (3 by default: each pattern once)."""
    import os
    import signal
    import subprocess
    import sys

    ctx, ex = ros
    probe = rclpy.create_node("ctrl_c_probe", context=ctx)
    seen: dict[str, int] = {"analyzer": 0}

    def on_diag(msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.name.startswith("allan_analyzer") and any(
                    kv.key == "x.fit" for kv in st.values):      # a report was published
                seen["analyzer"] += 1

    probe.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 50)
    received = []
    probe.create_subscription(Imu, "imu/data_raw", received.append, 10)   # default QoS
    ex.add_node(probe)
    runs = int(os.environ.get("ALLAN_ROS_SIGNAL_RUNS", "3"))
    for run_no in range(runs):
        # SIGINT (ros2 run), SIGTERM (launch, systemd), SIGINT twice (Ctrl-C on ros2 launch:
        # the terminal's to the process group, then launch's forwarded one)
        sig, times = ((signal.SIGINT, 1), (signal.SIGTERM, 1), (signal.SIGINT, 2))[run_no % 3]
        out_dir = tmp_path / f"run{run_no}"
        seen["analyzer"] = 0
        received.clear()
        procs = [subprocess.Popen(
            [sys.executable, "-m", mod, "--ros-args", *args],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
            for mod, args in (
                ("allan_ros.nodes.driver_node", ["-p", "device:=sim", "-p", "odr_hz:=476.0"]),
                ("allan_ros.nodes.analyzer_node", ["-p", "publish_period_s:=0.5",
                                                   "-p", "min_static_s:=1.0",
                                                   "-p", f"output_dir:={out_dir}"]))]
        try:
            # data flow to a default (reliable) subscriber, and the analyzer has results (the
            # bound only ends a hang: two interpreters, the fit worker's spawn and the first
            # fit take a minute on a loaded 2-core machine)
            assert spin_until(ex, lambda: len(received) > 100 and seen["analyzer"] > 0, 300.0), (
                run_no, len(received), seen)
        finally:
            for _ in range(times):
                for p in procs:
                    p.send_signal(sig)
                time.sleep(0.05)
            outs = [p.communicate(timeout=180)[0] for p in procs]
        for p, out in zip(procs, outs):
            assert p.returncode == 0, (run_no, sig, p.args, out[-2000:])
            assert "Traceback" not in out and "[ERROR]" not in out, (run_no, sig, out[-2000:])
            # a quiet shutdown: no "(ignored)" notes, no exception from rclpy's Task
            assert "shutdown:" not in out and "_exception" not in out, (run_no, out[-2000:])
        assert (out_dir / "report.json").exists(), (run_no, sig, outs[1][-2000:])


_SLOW_START = r"""
import sys, time
import rclpy
import rclpy.node
from allan_ros.nodes import common

real_init = rclpy.init

def slow_init(*args, **kwargs):
    print("init", flush=True)
    time.sleep(3.0)            # rclpy.init on a busy rig: before its SIGINT handler is in place
    real_init(*args, **kwargs)

rclpy.init = slow_init
sys.exit(common.run(lambda: rclpy.node.Node("slow_start"), None))
"""


def test_a_sigint_during_start_up_still_ends_the_node() -> None:
    """A SIGINT that lands after our Python handler is set but before rclpy's (rclpy.init takes
    seconds on a busy rig) used to be swallowed: the node then ran until SIGTERM. Now it exits
    0 without spinning."""
    import signal
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-c", _SLOW_START], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "init"
        proc.send_signal(signal.SIGINT)
        out = proc.communicate(timeout=120)[0]
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0 and "Traceback" not in out, out


_PUBLISHER = r"""
import sys, time
import rclpy
from rclpy.duration import Duration
from sensor_msgs.msg import Imu
from allan_ros.nodes.common import DRIVER_QOS, to_time
n, fs = int(sys.argv[1]), float(sys.argv[2])
rclpy.init()
node = rclpy.create_node("imu_952")
pub = node.create_publisher(Imu, "imu/data_raw", DRIVER_QOS)
while pub.get_subscription_count() == 0:
    rclpy.spin_once(node, timeout_sec=0.05)
rng = __import__("numpy").random.default_rng(1)
noise = rng.standard_normal((n, 6)) * [0.015, 0.015, 0.015, 0.06, 0.06, 0.06]
t0 = time.monotonic()
sent = 0
while sent < n:                 # FIFO-like bursts at the real rate; stamps exact by index
    due = min(n, int((time.monotonic() - t0) * fs) + 32)
    for i in range(sent, due):
        m = Imu()
        m.header.stamp = to_time(100.0 + i / fs)
        m.header.frame_id = "imu_link"
        w, a = noise[i, :3], noise[i, 3:]
        m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z = map(float, w)
        m.linear_acceleration.x, m.linear_acceleration.y = float(a[0]), float(a[1])
        m.linear_acceleration.z = 9.80665 + float(a[2])
        pub.publish(m)
    sent = due
    time.sleep(32 / fs)
ok = pub.wait_for_all_acked(Duration(seconds=30))
print("sent", sent, "acked", ok, flush=True)
"""


def test_analyzer_at_952_hz_loses_nothing_while_it_fits(ros) -> None:
    """952 Hz over reliable QoS from another process while the analyzer fits every second: every
    message arrives and is accepted (no gap), and /diagnostics keeps its 1 s period (median
    within 10 %, none reaching 2 s, from the messages' own stamps) while fits run on the
    worker."""
    import subprocess
    import sys

    ctx, ex = ros
    fs, n = 952.0, int(952 * 15)
    node = analyzer_node(ctx, publish_period_s=1.0, min_static_s=1.0, tau_max_s=2.0, **{
        "qos_overrides./imu/data_raw.subscription.reliability": "reliable"})
    probe = rclpy.create_node("diag_probe", context=ctx)
    stamps: list[float] = []

    def on_diag(msg: DiagnosticArray) -> None:
        if any(s.name == "allan_analyzer: gyro" for s in msg.status):
            stamps.append(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)

    probe.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 100)
    ex.add_node(node)
    ex.add_node(probe)
    proc = subprocess.Popen([sys.executable, "-c", _PUBLISHER, str(n), str(fs)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        # the publisher ends once every message is acknowledged by the analyzer's reader;
        # then the executor takes what is still queued in the reader's history
        assert spin_until(ex, lambda: proc.poll() is not None, 300.0)
        spin_until(ex, lambda: node.received >= n, 300.0)
        node._on_batch()
    finally:
        if proc.poll() is None:
            proc.kill()
        out = proc.communicate()[0]
    assert f"sent {n} acked True" in out, out[-2000:]
    c = node.analyzer.counters
    assert node.received == n and c.accepted == n and c.gaps == 0, (node.received, c)
    assert node.snapshots >= 1                 # fits ran while the data flowed (one at a
    #                                            time: how many fit in 15 s is the load's)
    periods = np.diff(stamps)
    assert periods.size >= 8
    # the diagnostics timer kept its period: a fit on the executor would stall it for the
    # fit's length; a busy machine delays single timer callbacks (1.24 s seen at load 4), so
    # the median is held to 10 % and no period may reach 2 s
    assert abs(float(np.median(periods)) - 1.0) < 0.1 and periods.max() < 2.0, periods
    close(ex, node, probe)
