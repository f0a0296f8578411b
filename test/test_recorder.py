"""``llrr-recorder`` as a separate process: nothing lost on SIGINT, bounded loss on SIGKILL."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from bag_helpers import (
    FLOAT64,
    JOINT_STATE,
    deserialize,
    float64_cdr,
    joint_state_cdr,
    read_with_rosbags,
)
from mcap.reader import make_reader
from rosharness import Harness, fresh_domain, node_process, ros_env, script

from llrr_sim.bag import msgdefs
from llrr_sim.bag.metadata import read_metadata
from llrr_sim.bag.reader import BagReader

pytestmark = pytest.mark.ros


def recorder(bag, *params):
    return [script('llrr-recorder'), '--ros-args', '-p', f'bag_path:={bag}',
            *[arg for p in params for arg in ('-p', p)]]


def publish_paced(publisher, payloads, rate):
    """Publish serialized ``payloads`` at ``rate`` Hz on the wall clock."""
    start = time.monotonic()
    for i, data in enumerate(payloads):
        delay = start + i / rate - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        publisher.publish(data)


def wait_subscribed(harness, publisher):
    harness.spin_until(lambda: publisher.get_subscription_count() > 0, timeout=30)
    harness.spin_for(0.3)  # the recorder's side of the match


def test_sigint_after_n_messages_at_1khz_leaves_all_n_with_the_published_bytes(tmp_path):
    from rclpy.qos import QoSProfile
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    domain, bag, count = fresh_domain(), tmp_path / 'run', 2000
    payloads = [joint_state_cdr(i) for i in range(count)]
    with node_process(recorder(bag), domain, log=tmp_path / 'rec.log') as proc, \
            Harness(domain) as harness:
        states = harness.node.create_publisher(JointState, '/joint_states', QoSProfile(depth=10))
        wait_subscribed(harness, states)
        window_start = time.time_ns()
        publish_paced(states, payloads, 1000.0)
        window_end = time.time_ns()
        # A topic appearing later is recorded too (topics is empty: everything).
        late = harness.node.create_publisher(Float64, 'late/volts', QoSProfile(depth=10))
        wait_subscribed(harness, late)
        publish_paced(late, [float64_cdr(v) for v in range(20)], 200.0)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30) == 0, (tmp_path / 'rec.log').read_text()
    connections, messages = read_with_rosbags(bag)
    assert [d for t, _, d in messages if t == '/joint_states'] == payloads
    assert [deserialize(d, FLOAT64).data for t, _, d in messages if t == '/late/volts'] == list(
        map(float, range(20)))
    by_topic = {c.topic: c for c in connections}
    assert set(by_topic) == {'/joint_states', '/late/volts'}  # not /rosout, /parameter_events
    joint = by_topic['/joint_states']
    assert joint.msgtype == JOINT_STATE and joint.digest == msgdefs.type_hash(JOINT_STATE)
    assert joint.msgdef.data == msgdefs.message_definition(JOINT_STATE)
    (offer,) = joint.ext.offered_qos_profiles
    assert (offer.reliability.name, offer.durability.name) == ('RELIABLE', 'VOLATILE')
    with BagReader(bag) as reader:
        timed = [(m.publish_time, m.log_time) for m in reader.messages(['/joint_states'])]
    sent, received = np.array(timed).T
    assert window_start <= sent[0] and received[-1] <= window_end + 10**9
    assert np.all(received >= sent) and np.median(received - sent) < 2e6  # ns
    assert np.all(np.diff(sent) > 0)  # the publisher's own timestamps, in order


def test_sigkill_then_recover_keeps_everything_up_to_the_last_flush(tmp_path):
    from rclpy.qos import QoSProfile
    from std_msgs.msg import Float64

    domain, bag, rate, flush = fresh_domain(), tmp_path / 'killed', 1000.0, 0.5
    with node_process(recorder(bag, f'flush_interval:={flush}', "topics:=['volts']"),
                      domain) as proc, Harness(domain) as harness:
        volts = harness.node.create_publisher(Float64, 'volts', QoSProfile(depth=10))
        wait_subscribed(harness, volts)
        published = 2300
        publish_paced(volts, [float64_cdr(v) for v in range(published)], rate)
        proc.kill()
        proc.wait()
    result = subprocess.run([sys.executable, '-m', 'llrr_sim.bag.cli', 'recover', str(bag)],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    _, messages = read_with_rosbags(bag)
    values = [deserialize(d, FLOAT64).data for _, _, d in messages]
    assert values == list(map(float, range(len(values))))  # a gap-free prefix
    # Lost at most what arrived after the last flush: one interval, plus scheduling slack.
    assert published - len(values) <= rate * flush + 200, len(values)


def test_records_the_running_plant_without_gaps(tmp_path):
    from sensor_msgs.msg import JointState

    domain, bag = fresh_domain(), tmp_path / 'plant'
    with node_process([script('llrr-plant'), '--ros-args', '-p', 'publish_rate:=500.0'],
                      domain, log=tmp_path / 'plant.log'), \
            node_process(recorder(bag, "topics:=['joint_states', 'motor_states']"), domain,
                         log=tmp_path / 'rec.log') as proc, Harness(domain) as harness:
        # The plant is up (JIT compiled) once it publishes; then wait for the recorder.
        received = []
        harness.node.create_subscription(JointState, '/motor_states', received.append, 10)
        harness.spin_until(lambda: received, timeout=60)
        harness.spin_until(lambda: harness.node.count_subscribers('/motor_states') > 1,
                           timeout=30)
        harness.spin_for(2.0)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30) == 0, (tmp_path / 'rec.log').read_text()
    connections, messages = read_with_rosbags(bag)
    assert {c.topic: c.msgtype for c in connections} == {'/joint_states': JOINT_STATE,
                                                         '/motor_states': JOINT_STATE}
    states = [deserialize(d, JOINT_STATE) for t, _, d in messages if t == '/joint_states']
    stamps = np.array([s.header.stamp.sec + s.header.stamp.nanosec * 1e-9 for s in states])
    assert len(stamps) > 300
    np.testing.assert_allclose(np.diff(stamps), 1 / 500.0, atol=1e-9)  # no message missing
    assert all(list(s.name) == ['hip', 'knee', 'ankle'] for s in states)


@pytest.mark.parametrize('param,message', [
    ('bag_path:={tmp}/file/bag', 'cannot create bag directory'),
    ('compression:=gzip', 'compression'),
    ('flush_interval:=0.0', 'flush_interval'),
    ('chunk_size:=big', 'chunk_size'),
])
def test_bad_parameters_exit_1_with_a_clear_message(tmp_path, param, message):
    (tmp_path / 'file').write_text('')
    argv = [script('llrr-recorder'), '--ros-args', '-p', f'bag_path:={tmp_path}/bag',
            '-p', param.format(tmp=tmp_path)]
    result = subprocess.run(argv, capture_output=True, text=True, timeout=60,
                            env=ros_env(fresh_domain()))
    assert result.returncode == 1
    assert result.stderr.startswith('llrr-recorder: error: ') and message in result.stderr
    assert 'Traceback' not in result.stderr


def test_max_duration_stops_by_itself_and_splits_compress(tmp_path):
    from rclpy.qos import QoSProfile
    from std_msgs.msg import Float64

    domain, bag = fresh_domain(), tmp_path / 'timed'
    argv = recorder(bag, 'max_duration:=3', 'max_bag_duration:=0.4', 'compression:=zstd',
                    "topics:=['volts']")
    with node_process(argv, domain) as proc, Harness(domain) as harness:
        volts = harness.node.create_publisher(Float64, 'volts', QoSProfile(depth=10))
        wait_subscribed(harness, volts)
        sent = 0
        while proc.poll() is None and sent < 10_000:
            volts.publish(float64_cdr(sent))
            sent += 1
            time.sleep(0.002)
        assert proc.wait(timeout=30) == 0
    info = read_metadata(bag)
    assert len(info.files) >= 3 and all(f.duration < 0.4e9 for f in info.files)
    with open(bag / info.files[0].path, 'rb') as stream:
        chunks = make_reader(stream).get_summary().chunk_indexes
    assert chunks and {c.compression for c in chunks} == {'zstd'}
    _, messages = read_with_rosbags(bag)
    assert len(messages) == info.message_count > 300
    values = [deserialize(d, FLOAT64).data for _, _, d in messages]
    assert values == list(map(float, range(len(values))))
