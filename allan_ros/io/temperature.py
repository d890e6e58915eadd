"""The die temperature beside an IMU topic of a recording (``sensor_msgs/msg/Temperature``).

The LSM9DS1 driver publishes ``imu/temperature`` next to ``imu/data_raw``; a bag of the rig
holds both. :func:`temperature_topic` picks the temperature topic that belongs to an IMU
topic: the one in the IMU topic's namespace (``/imu/temperature`` for ``/imu/data_raw``), else
the recording's only temperature topic; none when there are several and none shares the
namespace (said in the reason). :func:`read_temperature` reads it with rosbags (every bag
format the package reads; temperature messages are few, a few per second at most, so the
per-message deserialiser costs little beside the vectorised IMU read).

Times follow the IMU's time base: ``header.stamp`` (``'header'``) or the recorder's log time
(``'log'``), in seconds; the temperature in degrees Celsius, as the message defines it.
No rclpy is imported here.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from allan_ros.io.common import TEMPERATURE_TYPE, InputError, check_time_base

__all__ = ["TEMPERATURE_TYPE", "Temperature", "plausible_celsius", "read_temperature",
           "temperature_topic"]

#: plausible die temperatures [degC]: readings outside are left out and counted (a NaN, a
#: sensor's error code); the LSM9DS1 is specified from -40 to +85 degC
_PLAUSIBLE_C = (-100.0, 200.0)


def plausible_celsius(celsius: np.ndarray) -> np.ndarray:
    """Which readings [degC] are plausible die temperatures (finite, -100 .. 200 degC)."""
    c = np.asarray(celsius, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        return np.isfinite(c) & (c >= _PLAUSIBLE_C[0]) & (c <= _PLAUSIBLE_C[1])


@dataclass(frozen=True)
class Temperature:
    """Temperature samples of one topic: ``t`` [s], ``celsius`` [degC], the topic, and how
    many messages were left out (undecodable or implausible)."""

    t: np.ndarray
    celsius: np.ndarray
    topic: str
    n_left_out: int = 0

    def __len__(self) -> int:
        return int(self.t.shape[0])


def _namespace(topic: str) -> str:
    return topic.strip("/").rpartition("/")[0]


def temperature_topic(topics: Mapping[str, tuple[str, int]], imu_topic: str
                      ) -> tuple[str | None, str]:
    """The temperature topic of ``imu_topic`` among ``topics`` (``topic -> (type, count)``,
    as :func:`allan_ros.io.list_topics` gives): ``(topic or None, reason)``."""
    temps = sorted(t for t, (ty, n) in topics.items() if ty == TEMPERATURE_TYPE and n != 0)
    if not temps:
        return None, "no sensor_msgs/msg/Temperature topic"
    same = [t for t in temps if _namespace(t) == _namespace(imu_topic)]
    if len(same) == 1:
        return same[0], f"{same[0]} (the IMU topic's namespace)"
    if len(temps) == 1:
        return temps[0], f"{temps[0]} (the recording's only temperature topic)"
    return None, (f"{len(temps)} temperature topics ({', '.join(temps)}) and none alone in "
                  f"the namespace of {imu_topic}: none used")


def read_temperature(path: str | os.PathLike[str], topic: str, time_base: str = "header"
                     ) -> Temperature:
    """Every message of the temperature ``topic`` of the recording at ``path``, in log-time
    order. InputError when the recording cannot be opened or has no such topic."""
    from allan_ros.io.bags import _open_reader

    check_time_base(time_base)
    p = Path(path)
    reader = _open_reader(p)
    t: list[float] = []
    c: list[float] = []
    bad = 0
    try:
        conns = [x for x in reader.connections if x.topic == topic]
        if not conns:
            raise InputError(f"{p}: no topic {topic!r}")
        for conn, log_ns, raw in reader.messages(connections=conns):
            try:
                msg = reader.deserialize(raw, conn.msgtype)
                value = float(msg.temperature)
                st = msg.header.stamp
                when = (int(st.sec) + int(st.nanosec) * 1e-9 if time_base == "header"
                        else int(log_ns) * 1e-9)
            except Exception:  # an undecodable message: counted
                bad += 1
                continue
            if not plausible_celsius(np.array([value]))[0]:
                bad += 1
                continue
            t.append(when)
            c.append(value)
    finally:
        reader.close()
    return Temperature(np.asarray(t, np.float64), np.asarray(c, np.float64), topic, bad)
