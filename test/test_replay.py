"""``llrr-replay`` as a separate process: same messages and timing, options, bad input."""

from __future__ import annotations

import signal
import subprocess
import time

import numpy as np
import pytest
from bag_helpers import (
    FLOAT64,
    JOINT_STATE,
    RELIABLE,
    START,
    float64_cdr,
    joint_state_cdr,
    write_states_bag,
)
from rosharness import Harness, fresh_domain, lossless_qos, node_process, ros_env, script

from llrr_sim.bag.reader import BagReader
from llrr_sim.bag.writer import BagWriter
from llrr_sim.client import ClientError, PlantClient

pytestmark = pytest.mark.ros


def replay(bag, *params):
    return [script('llrr-replay'), '--ros-args', '-p', f'bag_path:={bag}',
            *[arg for p in params for arg in ('-p', p)]]


def recorder(bag, topics):
    return [script('llrr-recorder'), '--ros-args', '-p', f'bag_path:={bag}',
            '-p', f'topics:={topics}']


def messages_by_topic(bag):
    with BagReader(bag) as reader:
        found = {}
        for m in reader.messages():
            found.setdefault(m.topic, []).append(m)
        return found


def test_record_replay_record_gives_the_same_messages_and_timing(tmp_path):
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    domain, first, second = fresh_domain(), tmp_path / 'first', tmp_path / 'second'
    topics = "['/joint_states', '/hip/voltage']"
    rng = np.random.default_rng(7)
    # Irregular intervals (0.5..1.5 ms) so that a replayer ignoring the timing would show.
    gaps = rng.uniform(0.5e-3, 1.5e-3, 1200)
    with node_process(recorder(first, topics), domain) as rec, Harness(domain) as harness:
        states = harness.node.create_publisher(JointState, '/joint_states',
                                               lossless_qos(len(gaps)))
        volts = harness.node.create_publisher(Float64, '/hip/voltage', lossless_qos(len(gaps)))
        harness.spin_until(lambda: states.get_subscription_count() and
                           volts.get_subscription_count(), timeout=30)
        harness.spin_for(0.3)
        due = time.monotonic()
        for i, gap in enumerate(gaps):
            due += gap
            time.sleep(max(0.0, due - time.monotonic()))
            states.publish(joint_state_cdr(i))
            if i % 20 == 0:
                volts.publish(float64_cdr(i / 20))
        rec.send_signal(signal.SIGINT)
        assert rec.wait(timeout=30) == 0
    with node_process(recorder(second, topics), domain) as rec:
        player = subprocess.run(replay(first, 'wait_for_subscribers:=1'), env=ros_env(domain),
                                capture_output=True, text=True, timeout=60)
        assert player.returncode == 0, player.stderr
        rec.send_signal(signal.SIGINT)
        assert rec.wait(timeout=30) == 0
    original, again = messages_by_topic(first), messages_by_topic(second)
    assert len(original['/joint_states']) == 1200 and len(original['/hip/voltage']) == 60
    for topic in original:
        assert [m.data for m in again[topic]] == [m.data for m in original[topic]]
    # Sent in the recorded order across topics (the sender's timestamps); how closely the
    # recorded timing is kept is timing, measured by bench/bench_replay_span.py.
    recorded_order = [m.data for m in sorted((m for ms in original.values() for m in ms),
                                             key=lambda m: m.log_time)]
    sent_order = [m.data for m in sorted((m for ms in again.values() for m in ms),
                                         key=lambda m: m.publish_time)]
    assert sent_order == recorded_order


@pytest.fixture
def bag(tmp_path):
    """Joint states every ms for 1 s, a hip voltage every 10 ms."""
    write_states_bag(tmp_path / 'bag', 1000)
    return tmp_path / 'bag'


def test_topic_selection_offset_rate_remapping_and_clock(bag):
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    domain = fresh_domain()
    with Harness(domain) as harness:
        states, clocks = [], []
        harness.node.create_subscription(  # two arguments: with the sender's timestamp
            JointState, '/replayed/joint_states',
            lambda m, info: states.append((info['source_timestamp'], m.header.stamp)),
            QoSProfile(depth=1000))
        harness.node.create_subscription(Clock, '/clock', clocks.append, QoSProfile(
            depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT))
        argv = replay(bag, "topics:=['joint_states']", 'start_offset:=0.5', 'rate:=2',
                      'clock_rate:=100.0', 'wait_for_subscribers:=1')
        with node_process([*argv, '-r', '/joint_states:=/replayed/joint_states'],
                          domain) as player:
            harness.spin_until(lambda: player.poll() is not None, timeout=60)
            harness.spin_for(0.3)
        assert player.returncode == 0
        assert harness.node.count_publishers('/hip/voltage') == 0
    assert [s.nanosec // 10**6 for _, s in states] == list(range(500, 1000))
    # The timing at rate 2 is the player's (test_replay_player.py, on a fake clock).
    assert np.all(np.diff([sent for sent, _ in states]) > 0)
    # /clock is best effort: under load a tick may drop, but each one is on the 10 ms grid.
    ticks = np.array([c.clock.sec * 10**9 + c.clock.nanosec for c in clocks]) - START
    assert set(ticks) <= set(range(500 * 10**6, 1000 * 10**6, 10**7))
    assert np.all(np.diff(ticks) > 0) and len(ticks) >= 1


def test_loop_plays_again_until_interrupted(bag, tmp_path):
    from rclpy.qos import QoSProfile
    from std_msgs.msg import Float64

    domain = fresh_domain()
    with Harness(domain) as harness:
        volts = []
        harness.node.create_subscription(Float64, '/hip/voltage', volts.append,
                                         QoSProfile(depth=1000))
        argv = replay(bag, 'loop:=true', "topics:=['/hip/voltage']", 'start_offset:=0.9',
                      'wait_for_subscribers:=1')
        with node_process(argv, domain) as player:
            harness.spin_until(lambda: len(volts) >= 35, timeout=30)
            player.send_signal(signal.SIGINT)
            assert player.wait(timeout=30) == 0
    values = [m.data for m in volts[:35]]
    assert values == ([v / 10 for v in range(900, 1000, 10)] * 4)[:35]


@pytest.mark.parametrize('case', ['missing', 'no-path', 'topic', 'unknown-type', 'truncated'])
def test_bad_input_exits_1_with_a_clear_message(tmp_path, bag, case):
    params = {'missing': [f'bag_path:={tmp_path}/nope'], 'no-path': [],
              'topic': [f'bag_path:={bag}', "topics:=['/nope']"],
              'unknown-type': [f'bag_path:={tmp_path}/fake'],
              'truncated': [f'bag_path:={bag}']}[case]
    expected = {'missing': 'does not exist',
                'no-path': "parameter 'bag_path' = '': is required",
                'topic': 'topics not in', 'unknown-type': 'fake_msgs/msg/Nope',
                'truncated': 'not a complete MCAP file'}[case]
    if case == 'unknown-type':
        with BagWriter(tmp_path / 'fake') as writer:
            topic = writer.add_topic('/x', 'fake_msgs/msg/Nope', [], definition='int8 a\n',
                                     type_hash='RIHS01_' + '0' * 64)
            writer.write(topic, b'\x00\x01\x00\x00\x07', START)
    if case == 'truncated':
        data = (bag / 'bag_0.mcap').read_bytes()
        (bag / 'bag_0.mcap').write_bytes(data[:len(data) - 100])
    argv = [script('llrr-replay'), '--ros-args', *[a for p in params for a in ('-p', p)]]
    result = subprocess.run(argv, capture_output=True, text=True, timeout=60,
                            env=ros_env(fresh_domain()))
    assert result.returncode == (2 if case == 'no-path' else 1)  # 2: a bad invocation
    assert result.stderr.startswith('llrr-replay: error: ') and expected in result.stderr
    assert 'Traceback' not in result.stderr


def test_rate_set_during_playback_applies_and_a_read_only_change_is_refused(tmp_path):
    """``llrr param set`` reaches the replayer while it plays (its services answer) and the
    player takes the new rate; a value that cannot apply is refused."""
    from rclpy.qos import QoSProfile
    from std_msgs.msg import Float64

    bag, domain = tmp_path / 'long', fresh_domain()
    with BagWriter(bag) as writer:  # 15 s, one message every 10 ms
        volts = writer.add_topic('/hip/voltage', FLOAT64, [RELIABLE])
        for i in range(1500):
            writer.write(volts, float64_cdr(float(i)), START + i * 10**7)
    with Harness(domain) as harness:
        def llrr(*args):  # spinning meanwhile, so what is sent is received when it is sent
            with subprocess.Popen([script('llrr'), '--node', 'llrr_replay', *args],
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                  env=ros_env(domain)) as proc:
                harness.spin_until(lambda: proc.poll() is not None, timeout=60)
                stdout, stderr = proc.communicate()
            return subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr)

        sent = []  # (the sender's timestamp ns, the message's index in the bag)
        harness.node.create_subscription(
            Float64, '/hip/voltage',
            lambda m, info: sent.append((info['source_timestamp'], m.data)),
            QoSProfile(depth=1000))
        log = tmp_path / 'replay.log'
        with node_process(replay(bag, 'wait_for_subscribers:=1'), domain, log=log) as player:
            harness.spin_until(lambda: len(sent) >= 20, timeout=30)
            client = PlantClient(harness.node, harness.executor, plant='llrr_replay')
            refused = {}
            for name, value in (('rate', -1.0), ('start_offset', 0.5)):
                with pytest.raises(ClientError) as error:
                    client.set_parameters({name: value})
                refused[name] = str(error.value)
            changed = llrr('param', 'set', 'rate', '5')
            assert changed.returncode == 0, changed.stderr
            harness.spin_until(lambda: player.poll() is not None, timeout=60)
            harness.spin_for(0.2)
        assert player.returncode == 0
    assert refused['rate'] == "llrr_replay refused rate: parameter 'rate' = -1.0: must be > 0"
    assert 'read-only' in refused['start_offset']
    _, index = np.array(sent).T
    assert list(index) == list(range(1500))
    # Taken at run time by the player (the rate's effect: test_replay_player.py).
    assert 'rate = 5.0' in log.read_text()


def test_help_describes_every_parameter_and_starts_no_node():
    from llrr_sim.nodes.bag_settings import REPLAY_SPECS

    result = subprocess.run([script('llrr-replay'), '--help'], capture_output=True, text=True,
                            timeout=60, env=ros_env(fresh_domain()))
    assert result.returncode == 0 and result.stderr == ''  # not 'bag_path is required'
    for spec in REPLAY_SPECS:
        assert f'\n  {spec.name}: {spec.kind.value}' in result.stdout
    assert 'rate: double, default 1, > 0' in result.stdout
    assert 'examples:' in result.stdout and 'docs: docs/bags.md' in result.stdout


def test_a_bag_replayed_at_1_khz_into_a_running_listener_arrives_whole_and_in_order(tmp_path):
    """The replayer with its defaults into a listener started before it. Before the discovery
    rule it took "0 of 0 matched" for done and lost a third to a half of such a bag under
    load. Checked: every message, in the bag's order (header stamps), sent in that order
    (the sender's timestamps). The span is timing: bench/bench_replay_span.py measures it."""
    from rclpy.qos import QoSProfile
    from sensor_msgs.msg import JointState

    bag, domain, count = tmp_path / 'count', fresh_domain(), 2000
    with BagWriter(bag) as writer:
        topic = writer.add_topic('/count', JOINT_STATE, [RELIABLE])
        for i in range(count):
            writer.write(topic, joint_state_cdr(i), START + i * 10**6)
    received = []  # (the sender's timestamp, the header stamp in ms)
    with Harness(domain) as harness:
        harness.node.create_subscription(
            JointState, '/count', lambda m, info: received.append(
                (info['source_timestamp'], m.header.stamp.sec * 1000
                 + m.header.stamp.nanosec // 10**6)), QoSProfile(depth=count))
        with node_process(replay(bag), domain, log=tmp_path / 'replay.log') as player:
            harness.spin_until(lambda: player.poll() is not None, timeout=90)
            harness.spin_until(lambda: len(received) >= count, timeout=5)
        assert player.returncode == 0
    assert [stamp for _, stamp in received] == list(range(count))
    sent = [t for t, _ in received]
    assert sent == sorted(sent)
