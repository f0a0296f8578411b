"""Bags with known truth: the twin run offline, seen through a robot's sensors.

For tests, benchmarks and trying the calibration without a robot. A :class:`Run` (from
:func:`llrr_sim.identify.excite.run_excitation`) is the truth; :func:`write_robot_bag`
writes what a motor driver would
record: ``joint_states`` with encoder-quantised positions (``Sensors.encoder_counts`` per
motor revolution through the gearbox) and velocities differenced from them, ``motor_states``
with noisy currents, both stamped with the driver's jitter, and the ``<joint>/voltage``
commands as they were sent, or all three as one ``voltages`` message, as ``llrr-controller``
sends them (no telemetry: a robot has none). Messages are serialized with
rclpy, log times are the stamps plus a small reception delay.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Final

import numpy as np
from numpy.typing import NDArray

from llrr_msgs_py.names import JOINT_NAMES, JOINT_STATES, MOTOR_STATES, VOLTAGES, voltage_topic

FloatArray = NDArray[np.float64]

#: Log time of the first sample of a synthetic bag, ns since the epoch.
BAG_START_NS: Final = 1_760_000_000_000_000_000
_RECEPTION_DELAY_NS: Final = 200_000
#: Simulated time of the first sample (a jittered stamp never goes below 0).
_FIRST_STAMP: Final = 1.0


@dataclass(frozen=True)
class Sensors:
    """What the robot's sensors do to the truth.

    :param encoder_counts: counts per motor revolution (0: exact positions).
    :param current_noise: standard deviation of the measured current, A.
    :param stamp_jitter: stamps spread uniformly over this many seconds around the instant.
    :param seed: of the noise.
    """

    encoder_counts: int = 4096
    current_noise: float = 0.02
    stamp_jitter: float = 1.0e-3
    seed: int = 0


@dataclass(frozen=True)
class Run:
    """A simulated run: sample ``time`` (N,), ``state`` (N, 9), held ``voltage`` (N, 3)."""

    time: FloatArray
    state: FloatArray
    voltage: FloatArray
    gear_ratio: FloatArray


def measured(run: Run, sensors: Sensors) -> tuple[FloatArray, FloatArray, FloatArray,
                                                   FloatArray]:
    """Return ``(stamps, position, velocity, current)`` as the sensors report the run."""
    rng = np.random.default_rng(sensors.seed)
    position = run.state[:, 0:3]
    if sensors.encoder_counts:
        resolution = 2.0 * np.pi / (sensors.encoder_counts * run.gear_ratio)
        position = np.round(position / resolution) * resolution
    period = float(run.time[1] - run.time[0])
    velocity = np.vstack((np.zeros((1, 3)), np.diff(position, axis=0) / period)) \
        if sensors.encoder_counts else run.state[:, 3:6]
    current = run.state[:, 6:9] + rng.normal(0.0, sensors.current_noise, position.shape)
    stamps = run.time + rng.uniform(-0.5, 0.5, len(run.time)) * sensors.stamp_jitter
    return stamps, position, velocity, current


def write_robot_bag(path: Path | str, run: Run, sensors: Sensors, *,
                    combined: bool = False) -> Path:
    """Write ``run`` as a robot's bag (see the module docstring); return its directory.

    :param combined: send the commands on ``voltages`` (all three whenever one changes)
        instead of on the ``<joint>/voltage`` topics (each joint when it changes).
    """
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64, Float64MultiArray  # type: ignore[import-untyped]

    from llrr_msgs_py.conversions import joint_state
    from llrr_msgs_py.qos import COMMAND_QOS, STATE_QOS
    from llrr_sim.bag.qos import profile_to_dict
    from llrr_sim.bag.writer import BagWriter

    stamps, position, velocity, current = measured(run, sensors)
    stamps = stamps + _FIRST_STAMP
    gear = run.gear_ratio
    # Received at the sampling instant plus a delay: the jitter is the driver's stamping.
    log = BAG_START_NS + np.rint(run.time * 1e9).astype(np.int64) + _RECEPTION_DELAY_NS
    with BagWriter(path) as writer:
        states = writer.add_topic('/' + JOINT_STATES, 'sensor_msgs/msg/JointState',
                                  [profile_to_dict(STATE_QOS)])
        motors = writer.add_topic('/' + MOTOR_STATES, 'sensor_msgs/msg/JointState',
                                  [profile_to_dict(STATE_QOS)])
        command_qos = [profile_to_dict(COMMAND_QOS)]
        if combined:
            voltages = writer.add_topic('/' + VOLTAGES, 'std_msgs/msg/Float64MultiArray',
                                        command_qos)
        else:
            commands = [writer.add_topic('/' + voltage_topic(j), 'std_msgs/msg/Float64',
                                         command_qos) for j in JOINT_NAMES]
        previous = np.full(3, np.nan)
        for k in range(len(stamps)):
            t = float(stamps[k])
            writer.write(states, serialize_message(joint_state(
                t, position[k], velocity[k], np.zeros(3))), int(log[k]))
            writer.write(motors, serialize_message(joint_state(
                t, gear * position[k], gear * velocity[k], current[k])), int(log[k]) + 1000)
            # Sent after sample k was received: the plant applies it from sample k on.
            if combined and (run.voltage[k] != previous).any():
                writer.write(voltages, serialize_message(Float64MultiArray(
                    data=run.voltage[k].tolist())), int(log[k]) + 2000)
            for j in [] if combined else np.flatnonzero(run.voltage[k] != previous):
                writer.write(commands[j], serialize_message(Float64(data=float(
                    run.voltage[k, j]))), int(log[k]) + 2000 + int(j))
            previous = run.voltage[k].copy()
    return Path(path)
