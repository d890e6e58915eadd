"""The analyzer node's sensor_msgs/geometry_msgs outputs: ``allan/noise_covariance`` (Imu) and
``allan/gyro_bias`` (Vector3Stamped), and their "unknown" forms latched after a reset.

Beside :mod:`allan_ros.nodes.messages` (the curve and noise arrays, whose layouts it pins): these
two carry no layout of their own, only the standard messages' conventions (sensor_msgs/Imu:
element 0 of a covariance = -1 means unknown), so the node's callbacks only publish them.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Vector3Stamped
from sensor_msgs.msg import Imu

from allan_ros.nodes.common import diagonal_covariance

__all__ = ["bias_msg", "covariance_msg", "unknown_covariance_msg"]


def covariance_msg(stamp: Time, frame_id: str, gyro_var: Sequence[float] | np.ndarray,
                   accel_var: Sequence[float] | np.ndarray) -> Imu:
    """``allan/noise_covariance``: zero readings, the orientation marked unknown, the
    per-sample white-noise variances (per axis) on the covariance diagonals."""
    cov = Imu()
    cov.header.stamp = stamp
    cov.header.frame_id = frame_id
    cov.orientation_covariance[0] = -1.0
    cov.angular_velocity_covariance = diagonal_covariance(gyro_var)
    cov.linear_acceleration_covariance = diagonal_covariance(accel_var)
    return cov


def unknown_covariance_msg(stamp: Time, frame_id: str) -> Imu:
    """``allan/noise_covariance`` with no fit: every covariance marked unknown (element 0 = -1,
    as sensor_msgs/Imu defines)."""
    cov = Imu()
    cov.header.stamp = stamp
    cov.header.frame_id = frame_id
    cov.orientation_covariance[0] = -1.0
    cov.angular_velocity_covariance[0] = -1.0
    cov.linear_acceleration_covariance[0] = -1.0
    return cov


def bias_msg(stamp: Time, frame_id: str, gyro_mean: Iterable[float]) -> Vector3Stamped:
    """``allan/gyro_bias``: the mean rate of a stop [rad/s] (NaN: no estimate)."""
    msg = Vector3Stamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.vector.x, msg.vector.y, msg.vector.z = (float(x) for x in gyro_mean)
    return msg
