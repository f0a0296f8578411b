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

from llrr_msgs_py.conversions import TELEMETRY_FIELDS

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
JOINT_STATE = 'sensor_msgs/msg/JointState'
#: Log time of the first message of the synthetic bags, ns since the epoch (Nov 2023).
START = 1_700_000_000_000_000_000
FLOAT64 = 'std_msgs/msg/Float64'
FLOAT64_ARRAY = 'std_msgs/msg/Float64MultiArray'
DIAGNOSTICS = 'diagnostic_msgs/msg/DiagnosticArray'
#: Row of each telemetry field in the contract's layout.
ROW = {field: i for i, field in enumerate(TELEMETRY_FIELDS)}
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


def joint_state_arrays_cdr(stamp_ns: int, position, velocity, effort,
                           names=('hip', 'knee', 'ankle')) -> bytes:
    """Return the CDR bytes of a JointState with the given stamp (ns) and arrays."""
    types = TYPESTORE.types
    msg = types[JOINT_STATE](
        header=types['std_msgs/msg/Header'](
            stamp=types['builtin_interfaces/msg/Time'](sec=stamp_ns // 10**9,
                                                       nanosec=stamp_ns % 10**9),
            frame_id=''),
        name=list(names), position=np.asarray(position, dtype=np.float64),
        velocity=np.asarray(velocity, dtype=np.float64),
        effort=np.asarray(effort, dtype=np.float64))
    return bytes(TYPESTORE.serialize_cdr(msg, JOINT_STATE))


def telemetry_cdr(table) -> bytes:
    """Return the CDR bytes of a telemetry ``Float64MultiArray`` of a (fields, 3) ``table``."""
    types = TYPESTORE.types
    dim = types['std_msgs/msg/MultiArrayDimension']
    fields = len(table)
    msg = types[FLOAT64_ARRAY](
        layout=types['std_msgs/msg/MultiArrayLayout'](
            dim=[dim(label='field', size=fields, stride=3 * fields),
                 dim(label='joint', size=3, stride=3)],
            data_offset=0),
        data=np.asarray(table, dtype=np.float64).reshape(-1))
    return bytes(TYPESTORE.serialize_cdr(msg, FLOAT64_ARRAY))


def diagnostics_cdr(levels: list[int]) -> bytes:
    """Return the CDR bytes of a DiagnosticArray with one status per entry of ``levels``."""
    types = TYPESTORE.types
    statuses = [types['diagnostic_msgs/msg/DiagnosticStatus'](
        level=level, name=f'status {i}', message='', hardware_id='',
        values=[types['diagnostic_msgs/msg/KeyValue'](key='k', value=str(level))])
        for i, level in enumerate(levels)]
    msg = types[DIAGNOSTICS](
        header=types['std_msgs/msg/Header'](
            stamp=types['builtin_interfaces/msg/Time'](sec=1, nanosec=0), frame_id=''),
        status=statuses)
    return bytes(TYPESTORE.serialize_cdr(msg, DIAGNOSTICS))


def float64_cdr(value: float) -> bytes:
    """Return the CDR bytes of a ``std_msgs/Float64``."""
    return bytes(TYPESTORE.serialize_cdr(TYPESTORE.types[FLOAT64](data=value), FLOAT64))


def read_with_rosbags(bag: Path) -> tuple[Any, list[tuple[str, int, bytes]]]:
    """Read ``bag`` with rosbags; return its connections and ``(topic, log_time, bytes)``."""
    with Reader(bag) as reader:
        connections = list(reader.connections)
        messages = [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]
    return connections, messages


def log_times_in_file_order(path: Path) -> list[int]:
    """Return the log times of MCAP file ``path`` in the order the file holds them.

    A bag file is in log-time order (what ``mcap doctor --strict-message-order`` checks) if
    this list is sorted.
    """
    from mcap.reader import make_reader

    with open(path, 'rb') as stream:
        return [m.log_time for _, _, m in make_reader(stream).iter_messages(
            log_time_order=False)]


def deserialize(data: bytes, type_name: str) -> Any:
    """Deserialize CDR ``data`` with rosbags (fails on any size mismatch)."""
    return TYPESTORE.deserialize_cdr(data, type_name)


#: The plant run of :func:`write_plant_bag`: 100 Hz samples from simulated time 638 s.
SAMPLES, FIRST_STAMP, PERIOD = 50, 638 * 10**9, 10**7
#: Telemetry is recorded from this sample on; the hip command of 5 V follows this sample.
TELEMETRY_FROM, STEP_AFTER = 3, 20


def plant_run():
    """Stamps (ns) and the (N, 3) arrays of a made-up plant run, distinct per joint."""
    k = np.arange(SAMPLES)
    stamps = FIRST_STAMP + k * PERIOD
    position = np.column_stack([np.sin(k / 10), np.cos(k / 10) - 1, 0.1 * k / SAMPLES])
    velocity = np.column_stack([np.cos(k / 10), -np.sin(k / 10), np.full(SAMPLES, 0.1)])
    current = np.column_stack([2 + k / 10, np.full(SAMPLES, -1.0), 0.5 * np.ones(SAMPLES)])
    volts = np.zeros((SAMPLES, 3))
    volts[STEP_AFTER + 1:, 0] = 5.0  # applied from the tick after the command arrived
    return stamps, position, velocity, current, volts


def write_states_bag(path: Path, count: int = 300, voltage_every: int = 10, *,
                     motor_states: bool = False, **options: Any) -> list[tuple[str, int, bytes]]:
    """Write joint states every ms and a hip voltage every ``voltage_every`` ms; return them.

    Joint state ``i`` is :func:`joint_state_cdr` with position ``i / 1000`` logged at
    ``START + i`` ms (published 1 us before), the motor states (if asked) are
    ``joint_state_cdr(i)`` 1 ns after it, the voltage ``i / 10`` V 500 ns after it, offered
    by two publishers. ``options`` go to the writer. Return (topic, log time, bytes) of each.
    """
    from llrr_sim.bag.writer import BagWriter

    written = []
    with BagWriter(path, **options) as writer:
        states = writer.add_topic('/joint_states', JOINT_STATE, [RELIABLE])
        motors = writer.add_topic('/motor_states', JOINT_STATE, [RELIABLE]) \
            if motor_states else None
        volts = writer.add_topic('/hip/voltage', FLOAT64, [RELIABLE, RELIABLE])
        for i in range(count):
            log = START + i * 10**6
            data = joint_state_cdr(i, position=i / 1000)
            writer.write(states, data, log, log - 1000)
            written.append(('/joint_states', log, data))
            if motors is not None:
                data = joint_state_cdr(i)
                writer.write(motors, data, log + 1)
                written.append(('/motor_states', log + 1, data))
            if i % voltage_every == 0:
                data = float64_cdr(i / 10)
                writer.write(volts, data, log + 500)
                written.append(('/hip/voltage', log + 500, data))
    return written


def write_plant_bag(path: Path) -> Path:
    """Write a bag as the recorder writes one of a running plant (telemetry joins late).

    Joint and motor states, telemetry from sample :data:`TELEMETRY_FROM` on (row
    ``friction_torque`` holds the sample's index, rows ``command`` and ``voltage`` the
    voltages), hip commands 0 V after sample 0 and 5 V after :data:`STEP_AFTER`, and
    diagnostics after samples 10 (levels 1, 2) and 30 (level 0).
    """
    from llrr_sim.bag.writer import BagWriter

    stamps, position, velocity, current, volts = plant_run()
    with BagWriter(path) as writer:
        joints = writer.add_topic('/joint_states', JOINT_STATE, [RELIABLE])
        motors = writer.add_topic('/motor_states', JOINT_STATE, [RELIABLE])
        telemetry = writer.add_topic('/telemetry', FLOAT64_ARRAY, [RELIABLE])
        hip = writer.add_topic('/hip/voltage', FLOAT64, [RELIABLE])
        diagnostics = writer.add_topic('/diagnostics', DIAGNOSTICS, [RELIABLE])
        for k in range(SAMPLES):
            log = START + k * PERIOD
            writer.write(joints, joint_state_arrays_cdr(
                stamps[k], position[k], velocity[k], np.zeros(3)), log)
            writer.write(motors, joint_state_arrays_cdr(
                stamps[k], 2 * position[k], velocity[k], current[k]), log + 1000)
            if k >= TELEMETRY_FROM:
                table = np.zeros((len(TELEMETRY_FIELDS), 3))
                table[ROW['command']] = table[ROW['voltage']] = volts[k]
                table[ROW['friction_torque']] = k
                writer.write(telemetry, telemetry_cdr(table), log + 2000)
            if k in (0, STEP_AFTER):
                writer.write(hip, float64_cdr(0.0 if k == 0 else 5.0), log + 2 * 10**6)
            if k == 10:
                writer.write(diagnostics, diagnostics_cdr([1, 2]), log + 3000)
            if k == 30:
                writer.write(diagnostics, diagnostics_cdr([0]), log + 3000)
    return path
