"""``llrr-recorder`` as a separate process: nothing lost on SIGINT, bounded loss on SIGKILL."""

from __future__ import annotations

import math
import re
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
    log_times_in_file_order,
    read_with_rosbags,
)
from mcap.reader import make_reader
from rosharness import Harness, fresh_domain, lossless_qos, node_process, ros_env, script

from llrr_sim.bag import msgdefs
from llrr_sim.bag.metadata import read_metadata
from llrr_sim.bag.reader import BagReader
from llrr_sim.processes import first_message_line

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
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    domain, bag, count = fresh_domain(), tmp_path / 'run', 2000
    payloads = [joint_state_cdr(i) for i in range(count)]
    with node_process(recorder(bag), domain, log=tmp_path / 'rec.log') as proc, \
            Harness(domain) as harness:
        states = harness.node.create_publisher(JointState, '/joint_states', lossless_qos(count))
        wait_subscribed(harness, states)
        window_start = time.time_ns()
        publish_paced(states, payloads, 1000.0)
        window_end = time.time_ns()
        # A topic appearing later is recorded too (topics is empty: everything).
        late = harness.node.create_publisher(Float64, 'late/volts', lossless_qos(20))
        wait_subscribed(harness, late)
        publish_paced(late, [float64_cdr(v) for v in range(20)], 200.0)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30) == 0, (tmp_path / 'rec.log').read_text()
        stopped = time.time_ns()
    log = (tmp_path / 'rec.log').read_text()  # says at once what it is doing, then the summary
    assert log.index(f'finishing bag {bag} ...') < log.index('wrote 2020 messages on 2 topics')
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
    # Publish and receive times in their order (their difference, the latency, depends
    # on the machine's load: not asserted).
    assert window_start <= sent[0] and sent[-1] <= window_end and received[-1] <= stopped
    assert np.all(received >= sent)
    assert np.all(np.diff(sent) > 0)  # the publisher's own timestamps, in order


def test_sigkill_then_recover_keeps_everything_up_to_the_last_flush(tmp_path):
    from std_msgs.msg import Float64

    domain, bag, rate, flush = fresh_domain(), tmp_path / 'killed', 1000.0, 0.5
    argv = recorder(bag, f'flush_interval:={flush}', 'max_bag_duration:=0.8', "topics:=['volts']")
    with node_process(argv, domain) as proc, Harness(domain) as harness:
        published = 2300
        volts = harness.node.create_publisher(Float64, 'volts', lossless_qos(published))
        wait_subscribed(harness, volts)
        publish_paced(volts, [float64_cdr(v) for v in range(published)], rate)
        proc.kill()
        proc.wait()
    result = subprocess.run([sys.executable, '-m', 'llrr_sim.cli.bag', 'recover', str(bag)],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    _, messages = read_with_rosbags(bag)
    values = [deserialize(d, FLOAT64).data for _, _, d in messages]
    assert values == list(map(float, range(len(values))))  # a gap-free prefix
    # What arrived after the last flush is lost: about one interval on a machine that keeps
    # up, more when the recorder falls behind: not asserted.
    assert 0 < len(values) <= published
    # Split files finished before the kill stay as they are; the count reported is what was
    # salvaged from the unfinished ones.
    info = read_metadata(bag)
    assert len(info.files) >= 3
    rewritten = re.fullmatch(r'recovered (\d+) messages in (.+); bag now holds (\d+) messages '
                             r'on 1 topics\n', result.stdout)
    assert rewritten, result.stdout
    names = rewritten[2].split(', ')
    assert names == [info.files[-1].path]  # only the last file was open
    assert int(rewritten[1]) == info.files[-1].message_count > 0
    assert int(rewritten[3]) == len(values) == info.message_count


def sequences_by_topic(bag):
    """Return each topic's publication sequence numbers, read with the ``mcap`` library."""
    found = {}
    for path in sorted(bag.glob('*.mcap')):
        with open(path, 'rb') as stream:
            for _, channel, message in make_reader(stream).iter_messages(log_time_order=False):
                found.setdefault(channel.topic, []).append(message.sequence)
    return found


def test_records_the_running_plant_without_gaps(tmp_path):
    from sensor_msgs.msg import JointState

    from llrr_sim.model.params import PlantParams

    domain, bag = fresh_domain(), tmp_path / 'plant'
    topics = "['joint_states', 'motor_states', 'telemetry']"
    with node_process([script('llrr-plant'), '--ros-args', '-p', 'publish_rate:=500.0'],
                      domain, log=tmp_path / 'plant.log'), \
            node_process(recorder(bag, f'topics:={topics}', 'flush_interval:=0.1'), domain,
                         log=tmp_path / 'rec.log') as proc, Harness(domain) as harness:
        # The plant is up (JIT compiled) once it publishes; then wait for the recorder.
        received = []
        harness.node.create_subscription(JointState, '/motor_states', received.append, 10)
        harness.spin_until(lambda: received, timeout=60)
        # The recorder subscribes to each topic once it sees the topic's type: wait until
        # its bag holds a first message of every topic (its log says so), not only one.
        log = tmp_path / 'rec.log'
        firsts = [first_message_line(f'/{t}') for t in ('joint_states', 'motor_states',
                                                        'telemetry')]
        harness.spin_until(lambda: all(line in log.read_text() for line in firsts),
                           timeout=60)
        # 400 more samples, however long the plant takes for them on a busy machine.
        seen = len(received)
        harness.spin_until(lambda: len(received) >= seen + 400, timeout=120)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30) == 0, (tmp_path / 'rec.log').read_text()
    connections, messages = read_with_rosbags(bag)
    assert {c.topic: c.msgtype for c in connections} == {
        '/joint_states': JOINT_STATE, '/motor_states': JOINT_STATE,
        '/telemetry': 'std_msgs/msg/Float64MultiArray'}
    # The bag ends at the stop: what the running plant sent after it is not waited for (the
    # recorder took 5 s to stop, waiting for a quiet 0.3 s that a plant never gives).
    stopped = re.search(r'\[(\d+)\.(\d{9})\] \[llrr_recorder\]: finishing bag',
                        (tmp_path / 'rec.log').read_text())
    assert stopped, (tmp_path / 'rec.log').read_text()
    assert max(t for _, t, _ in messages) < int(stopped[1]) * 10**9 + int(stopped[2])
    stamped = {}
    for topic in ('/joint_states', '/motor_states'):
        states = [deserialize(d, JOINT_STATE) for t, _, d in messages if t == topic]
        assert all(list(s.name) == ['hip', 'knee', 'ankle'] for s in states)
        stamps = np.array([s.header.stamp.sec + s.header.stamp.nanosec * 1e-9 for s in states])
        assert len(stamps) > 300
        np.testing.assert_allclose(np.diff(stamps), 1 / 500.0, atol=1e-9)  # none missing
        stamped[topic] = dict(zip(np.round(stamps * 500).astype(int),
                                  (np.array(s.position) for s in states), strict=True))
    # Telemetry has no stamp: the publisher's sequence numbers show that none is missing.
    sequences = sequences_by_topic(bag)
    assert set(sequences) == {'/joint_states', '/motor_states', '/telemetry'}
    for topic, sequence in sequences.items():
        assert len(sequence) > 300 and np.all(np.diff(sequence) == 1), topic
    # motor position = gear ratio x joint position, sample by sample.
    ratios = np.array([getattr(PlantParams(), j).gear_ratio for j in ('hip', 'knee', 'ankle')])
    common = sorted(set(stamped['/joint_states']) & set(stamped['/motor_states']))
    assert len(common) > 300
    for k in common:
        np.testing.assert_allclose(stamped['/motor_states'][k],
                                   ratios * stamped['/joint_states'][k], rtol=1e-12)
    # The file is in log-time order (what mcap doctor --strict-message-order checks), although
    # the recorder takes the three queues one after another; frequent flushes make batches.
    order = log_times_in_file_order(bag / 'plant_0.mcap')
    assert order == sorted(order)


@pytest.mark.parametrize('param,message,status', [
    ('bag_path:={tmp}/file/bag', 'cannot create bag directory', 1),
    ('compression:=gzip', "parameter 'compression' = 'gzip': must be one of none, zstd, lz4", 2),
    ('flush_interval:=0.0', "parameter 'flush_interval' = 0.0: must be > 0", 2),
    # Below the declared range: rclpy's own words were "Invalid parameter value (-1.0) ...".
    ('flush_interval:=-1.0', "parameter 'flush_interval' = -1.0: must be > 0", 2),
    ('chunk_size:=big', "parameter 'chunk_size' = 'big': must be an integer", 2),
    ('flush_intervall:=2.0', "unknown parameter 'flush_intervall' from -p "
     'flush_intervall:=2.0 (did you mean flush_interval?)', 2),
])
def test_bad_parameters_exit_with_a_clear_message(tmp_path, param, message, status):
    (tmp_path / 'file').write_text('')
    argv = [script('llrr-recorder'), '--ros-args', '-p', f'bag_path:={tmp_path}/bag',
            '-p', param.format(tmp=tmp_path)]
    result = subprocess.run(argv, capture_output=True, text=True, timeout=60,
                            env=ros_env(fresh_domain()))
    assert result.returncode == status
    assert result.stderr.startswith('llrr-recorder: error: ') and message in result.stderr
    assert 'Traceback' not in result.stderr


def test_help_describes_every_parameter_and_starts_no_node(tmp_path):
    from llrr_sim.nodes.bag_settings import RECORDER_SPECS

    result = subprocess.run([script('llrr-recorder'), '--ros-args', '--help'],
                            capture_output=True, text=True, timeout=60, cwd=tmp_path,
                            env=ros_env(fresh_domain()))
    assert result.returncode == 0 and result.stderr == ''
    for spec in RECORDER_SPECS:
        assert f'\n  {spec.name}: {spec.kind.value}' in result.stdout
    assert 'flush_interval: double [s], default 1, > 0' in result.stdout
    assert 'examples:' in result.stdout and 'docs: docs/bags.md' in result.stdout
    assert not (tmp_path / 'bags').exists()  # no bag started


@pytest.mark.parametrize('compression', ['zstd', 'lz4'])
def test_max_duration_stops_by_itself_and_splits_compress(tmp_path, compression):
    from std_msgs.msg import Float64

    domain, bag = fresh_domain(), tmp_path / 'timed'
    argv = recorder(bag, 'max_duration:=3', 'max_bag_duration:=0.4',
                    f'compression:={compression}', "topics:=['volts']")
    started = time.monotonic()
    with node_process(argv, domain) as proc, Harness(domain) as harness:
        # 3 s of log time at 500 Hz are 1500 messages; more wait while it writes the bag.
        volts = harness.node.create_publisher(Float64, 'volts', lossless_qos(4000))
        wait_subscribed(harness, volts)
        sent = 0
        while proc.poll() is None and time.monotonic() < started + 120:
            volts.publish(float64_cdr(sent))
            sent += 1
            time.sleep(0.002)
        assert proc.wait(timeout=30) == 0
        ran = time.monotonic() - started
    # It stopped by itself, no sooner than 3 s after it started, and split every 0.4 s of
    # log time (how much of the 3 s discovery took depends on the machine's load).
    info = read_metadata(bag)
    assert ran >= 3.0 and 0 < info.duration <= ran * 1e9
    assert len(info.files) >= math.ceil(info.duration / 0.4e9)
    assert all(f.duration < 0.4e9 for f in info.files)
    for file in info.files:
        with open(bag / file.path, 'rb') as stream:
            chunks = make_reader(stream).get_summary().chunk_indexes
        assert chunks and {c.compression for c in chunks} == {compression}, file.path
        assert sum(c.compressed_size for c in chunks) < sum(c.uncompressed_size for c in chunks)
    _, messages = read_with_rosbags(bag)
    assert len(messages) == info.message_count >= len(info.files)
    values = [deserialize(d, FLOAT64).data for _, _, d in messages]
    assert values == list(map(float, range(len(values))))
