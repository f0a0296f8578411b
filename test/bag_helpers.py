"""Helpers of the bag tests: CDR bytes made by an independent serializer, bag reading.

Messages are serialized with the ``rosbags`` typestore (not rclpy, whose
``serialize_message`` pads), so the bytes are valid CDR made without our code.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
JOINT_STATE = 'sensor_msgs/msg/JointState'
#: Log time of the first message of the synthetic bags, ns since the epoch (Nov 2023).
START = 1_700_000_000_000_000_000
FLOAT64 = 'std_msgs/msg/Float64'
RELIABLE = {
    'history': 'keep_last', 'depth': 10, 'reliability': 'reliable', 'durability': 'volatile',
    'deadline': {'sec': 9223372036, 'nsec': 854775807},
    'lifespan': {'sec': 9223372036, 'nsec': 854775807}, 'liveliness': 'automatic',
    'liveliness_lease_duration': {'sec': 9223372036, 'nsec': 854775807},
    'avoid_ros_namespace_conventions': False,
}


def joint_state_cdr(index: int, position: float | None = None) -> bytes:
    """Return the CDR bytes of a JointState stamped ``index`` ms, positions from ``index``."""
    types = TYPESTORE.types
    msg = types[JOINT_STATE](
        header=types['std_msgs/msg/Header'](
            stamp=types['builtin_interfaces/msg/Time'](sec=index // 1000,
                                                       nanosec=index % 1000 * 10**6),
            frame_id=''),
        name=['hip', 'knee', 'ankle'],
        position=np.array([index if position is None else position, 0.5, -0.25]),
        velocity=np.array([0.0, 1.0, 2.0]), effort=np.zeros(3))
    return bytes(TYPESTORE.serialize_cdr(msg, JOINT_STATE))


def float64_cdr(value: float) -> bytes:
    """Return the CDR bytes of a ``std_msgs/Float64``."""
    return bytes(TYPESTORE.serialize_cdr(TYPESTORE.types[FLOAT64](data=value), FLOAT64))


def read_with_rosbags(bag: Path) -> tuple[Any, list[tuple[str, int, bytes]]]:
    """Read ``bag`` with rosbags; return its connections and ``(topic, log_time, bytes)``."""
    with Reader(bag) as reader:
        connections = list(reader.connections)
        messages = [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]
    return connections, messages


def deserialize(data: bytes, type_name: str) -> Any:
    """Deserialize CDR ``data`` with rosbags (fails on any size mismatch)."""
    return TYPESTORE.deserialize_cdr(data, type_name)
