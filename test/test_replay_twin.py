"""The digital-twin use case: replayed voltage commands drive a fresh plant the same way.

Run 1: a commander publishes voltages at 100 Hz to a plant (0 V, then a step on all three
joints) while the recorder records commands and joint states. Run 2: a fresh plant gets the
recorded commands from ``llrr-replay`` while a second recorder records its joint states.

How the comparison can be exact enough: the plant starts at rest in its hanging equilibrium,
so until the step it publishes the same state whenever it was started; after the step its
fixed-step integrator is deterministic. The unknown is only when, in each plant's simulated
time, the step arrived. It is found in each run as the first sample with motor torque
(``effort``) not zero, and run 2 is compared with run 1 shifted by the difference, sample by
sample (both on the 1 ms publish grid). What remains is the step's position inside a publish
interval (one 0.5 ms integration step) and the replay's timing error between the three
joints' commands (well below the plant's 1 ms tick). The voltages are modest (speeds below
0.5 rad/s), so 1.5 ms of misalignment stays below 1e-3 rad.
"""

from __future__ import annotations

import signal
import subprocess
import time

import numpy as np
import pytest
from bag_helpers import JOINT_STATE, deserialize, float64_cdr
from rosharness import Harness, fresh_domain, lossless_qos, node_process, ros_env, script

from llrr_sim.bag.reader import BagReader

pytestmark = pytest.mark.ros
STEP_VOLTS = (3.0, -2.0, 2.5)
VOLTAGE_TOPICS = ('/hip/voltage', '/knee/voltage', '/ankle/voltage')
RECORDED = ('/joint_states', '/telemetry', *VOLTAGE_TOPICS)
PLANT = [script('llrr-plant'), '--ros-args', '-p', 'publish_rate:=1000.0']


def recorder(bag, topics):
    return [script('llrr-recorder'), '--ros-args', '-p', f'bag_path:={bag}',
            '-p', f'topics:={list(topics)}']


def wait_for_plant_and_recorder(harness, recorded_topics):
    """Wait for the plant's first state, and for the recorder to have discovered the plant.

    The recorder subscribes a topic as soon as any endpoint shows its type (ours will do),
    so its subscriptions alone do not say it sees the plant; ``/telemetry`` has only the
    plant's publisher, and the recorder subscribes it once it has discovered the plant.
    """
    from sensor_msgs.msg import JointState

    received = []
    sub = harness.node.create_subscription(JointState, '/joint_states', received.append, 10)
    harness.spin_until(lambda: received, timeout=90)  # the plant is up once it publishes
    harness.spin_until(lambda: all(harness.node.count_subscribers(t) >= (
        2 if t == '/joint_states' else 1) for t in recorded_topics), timeout=30)
    harness.node.destroy_subscription(sub)
    harness.spin_for(0.3)


def joint_samples(bag):
    """Return stamps (s) and (N, 3) positions and efforts of ``/joint_states``."""
    with BagReader(bag) as reader:
        states = [deserialize(m.data, JOINT_STATE) for m in reader.messages(['/joint_states'])]
    stamps = np.array([s.header.stamp.sec + s.header.stamp.nanosec * 1e-9 for s in states])
    return stamps, np.array([s.position for s in states]), np.array([s.effort for s in states])


def first_torque(efforts):
    return int(np.argmax(np.any(efforts != 0.0, axis=1)))


def test_replayed_commands_reproduce_the_recorded_joint_states(tmp_path):
    from std_msgs.msg import Float64

    first, second = tmp_path / 'original', tmp_path / 'replayed'
    domain, domain2 = fresh_domain(), fresh_domain()
    # The second plant starts now too (it rests in equilibrium meanwhile): saves a start-up.
    with node_process(PLANT, domain2, log=tmp_path / 'plant2.log'), \
            node_process(PLANT, domain, log=tmp_path / 'plant1.log'), \
            node_process(recorder(first, RECORDED), domain) as rec, \
            Harness(domain) as harness:
        publishers = [harness.node.create_publisher(Float64, t, lossless_qos(150))
                      for t in VOLTAGE_TOPICS]
        harness.spin_until(lambda: all(p.get_subscription_count() >= 2 for p in publishers),
                           timeout=90)
        wait_for_plant_and_recorder(harness, RECORDED)
        start = time.monotonic()
        for tick in range(150):  # 1.5 s at 100 Hz: 0 V for 0.3 s, then the step
            time.sleep(max(0.0, start + tick / 100 - time.monotonic()))
            for publisher, volts in zip(publishers, STEP_VOLTS, strict=True):
                publisher.publish(float64_cdr(volts if tick >= 30 else 0.0))
        rec.send_signal(signal.SIGINT)
        assert rec.wait(timeout=30) == 0

        with node_process(recorder(second, ('/joint_states', '/telemetry')), domain2) as rec, \
                Harness(domain2) as harness:
            wait_for_plant_and_recorder(harness, ('/joint_states', '/telemetry'))
            player = subprocess.run(
                [script('llrr-replay'), '--ros-args', '-p', f'bag_path:={first}',
                 '-p', f'topics:={list(VOLTAGE_TOPICS)}', '-p', 'wait_for_subscribers:=1'],
                env=ros_env(domain2), capture_output=True, text=True, timeout=60)
            assert player.returncode == 0, player.stderr
            harness.spin_for(0.2)
            rec.send_signal(signal.SIGINT)
            assert rec.wait(timeout=30) == 0

    stamps1, q1, effort1 = joint_samples(first)
    stamps2, q2, effort2 = joint_samples(second)
    edge1, edge2 = first_torque(effort1), first_torque(effort2)
    assert edge1 > 100 and edge2 > 100  # both plants were at rest before the step
    np.testing.assert_array_equal(q1[edge1 - 1], q2[edge2 - 1])  # the same resting state
    count = min(len(q1) - edge1, len(q2) - edge2, 1100)
    assert count >= 1000  # at least one simulated second after the step
    shift = stamps2[edge2] - stamps1[edge1]
    np.testing.assert_allclose(stamps2[edge2:edge2 + count] - stamps1[edge1:edge1 + count],
                               shift, atol=1e-9)  # no sample missing in either run
    motion = np.abs(q1[edge1:edge1 + count] - q1[edge1 - 1]).max(axis=0)
    assert np.all(motion > 0.05), motion  # every joint really moved
    error = np.abs(q2[edge2:edge2 + count] - q1[edge1:edge1 + count]).max(axis=0)
    assert np.all(error < 1e-3), error
