"""The monitor on the live rig: a simulated knock (the driver's ``sim_gyro_noise_factor``
raised at runtime through its parameter service) raises ``allan/alarm`` and the ``monitor``
status on ``/diagnostics``; ``~/rebaseline`` clears it; a plain subscriber decodes the PNG of
``allan/plot`` after a fit. Nodes spun in a thread, services through clients, waits on
messages (reliable QoS)."""

from __future__ import annotations

import io

import pytest

rclpy = pytest.importorskip("rclpy", reason="needs rclpy (pip install '.[ros]')")
pytest.importorskip("matplotlib", reason="allan/plot needs matplotlib (pip install '.[plot]')")

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from rcl_interfaces.msg import Parameter as ParameterMsg  # noqa: E402
from rcl_interfaces.msg import ParameterType, ParameterValue  # noqa: E402
from rcl_interfaces.srv import SetParameters  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import CompressedImage  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from test_nodes import analyzer_node, close, driver_node, ros, spin_until  # noqa: E402, F401

from allan_ros.nodes.common import LATCHED_QOS  # noqa: E402

RELIABLE = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)


def _set_double(probe, ex, node: str, name: str, value: float) -> None:
    cli = probe.create_client(SetParameters, f"{node}/set_parameters")
    assert cli.wait_for_service(timeout_sec=10.0)
    req = SetParameters.Request()
    req.parameters = [ParameterMsg(name=name, value=ParameterValue(
        type=ParameterType.PARAMETER_DOUBLE, double_value=value))]
    fut = cli.call_async(req)
    assert spin_until(ex, fut.done, 10.0)
    assert fut.result().results[0].successful, fut.result().results[0].reason


def test_a_knock_raises_the_alarm_and_a_picture_follows_each_fit(ros) -> None:  # noqa: F811
    ctx, ex = ros
    driver = driver_node(ctx, odr_hz=238.0)
    analyzer = analyzer_node(
        ctx, publish_period_s=2.0, min_static_s=1.0, static_window_s=0.25, tau_max_s=1.0,
        gyro_lowpass_hz=76.0, monitor_block_s=5.0, baseline_hours=30.0 / 3600.0,
        plot_period_s=1.0, fit_worker="thread",
        **{"qos_overrides./imu/data_raw.subscription.reliability": "reliable"})
    probe = rclpy.create_node("rig_probe", context=ctx)
    alarms: list[DiagnosticStatus] = []
    diags: list[DiagnosticArray] = []
    plots: list[CompressedImage] = []
    probe.create_subscription(DiagnosticStatus, "allan/alarm", alarms.append, LATCHED_QOS)
    probe.create_subscription(DiagnosticArray, "/diagnostics", diags.append, RELIABLE)
    probe.create_subscription(CompressedImage, "allan/plot", plots.append, RELIABLE)
    for node in (driver, analyzer, probe):
        ex.add_node(node)

    # a picture after a fit, decoded by a plain subscriber as rqt_image_view would
    assert spin_until(ex, lambda: bool(plots), 120.0)
    assert plots[-1].format == "png"
    import matplotlib.image

    img = matplotlib.image.imread(io.BytesIO(bytes(plots[-1].data)), format="png")
    assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 300

    # the baseline learnt (30 s of static data), then blocks tested without an alarm
    mon = analyzer.monitor.monitor
    assert spin_until(ex, lambda: mon.change is not None and mon.change.blocks_tested >= 2,
                      180.0)
    assert not mon.alarms, [a.text() for a in mon.alarms]
    assert alarms and alarms[-1].level == DiagnosticStatus.OK, alarms[-1:]

    # the knock: the chip's gyro white noise 1.5x at runtime through the parameter service
    # (the monitoring Monte Carlo's step; a 2x step also reads as motion to the static detector
    # for the ~90 s its noise scale takes to follow: pipeline/detector.py, CAL_MEMORY)
    _set_double(probe, ex, "lsm9ds1_driver", "sim_gyro_noise_factor", 1.5)
    tested = mon.change.blocks_tested           # the knock is in effect from here
    assert spin_until(ex, lambda: bool(alarms) and alarms[-1].level == DiagnosticStatus.WARN,
                      120.0), [a.message for a in alarms]
    text = alarms[-1].message
    assert "gyro" in text and "white noise" in text and "baseline [" in text, text
    # raised within 30 s of static data after the knock (six 5 s blocks; 3 on a quiet machine,
    # 5 beside the rest of the suite; the Monte Carlo's 1.5x steps took 39 s median, 78 s max)
    assert mon.change.blocks_tested - tested <= 6
    factors = [a.factor for a in mon.alarms if a.sensor == "gyro" and a.kind == "white_noise"]
    assert factors and all(1.3 < f < 3.0 for f in factors), factors
    values = {kv.key: kv.value for kv in alarms[-1].values}
    assert values["alarm0.term"].startswith("gyro")
    assert spin_until(ex, lambda: any(
        s.name == "allan_analyzer: monitor" and s.level == DiagnosticStatus.WARN
        and "white noise" in s.message for a in diags for s in a.status), 10.0)

    # ~/rebaseline clears the alarm and learns anew
    cli = probe.create_client(Trigger, "allan_analyzer/rebaseline")
    assert cli.wait_for_service(timeout_sec=5.0)
    fut = cli.call_async(Trigger.Request())
    assert spin_until(ex, fut.done, 10.0) and fut.result().success
    assert spin_until(ex, lambda: alarms[-1].level == DiagnosticStatus.OK, 10.0)
    assert "learning the baseline" in alarms[-1].message
    close(ex, driver, analyzer, probe)
