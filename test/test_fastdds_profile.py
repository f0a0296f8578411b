"""The opt-in Fast DDS profile ``config/fastdds_1khz.xml``: accepted, applied, contract kept."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from rosharness import Harness, fresh_domain, node_process, script
from sensor_msgs.msg import JointState

from llrr_msgs_py.qos import STATE_QOS

PROFILE = Path(__file__).resolve().parents[1] / 'config' / 'fastdds_1khz.xml'
NS = '{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}'


def test_profile_sets_only_writer_timing_and_is_the_default():
    # rmw_fastrtps applies a data_writer profile only if it is the default one (or named
    # after a topic); it then sets reliability, durability and history from the ROS QoS, but
    # keeps a larger XML depth, and under LOCALHOST replaces the transports. So the profile
    # must hold nothing but the writers' <times>.
    profiles = ET.parse(PROFILE).getroot().find(f'{NS}profiles')
    assert profiles is not None
    (writer,) = list(profiles)
    assert writer.tag == f'{NS}data_writer' and writer.get('is_default_profile') == 'true'
    assert [child.tag for child in writer] == [f'{NS}times']


def _switches_by_thread(pid: int) -> dict[str, int]:
    counts: dict[str, int] = {}
    for task in Path(f'/proc/{pid}/task').iterdir():
        name = (task / 'comm').read_text().strip()
        status = dict(line.split(':\t', 1) for line in (task / 'status').read_text().splitlines()
                      if ':\t' in line)
        counts[name] = counts.get(name, 0) + int(status['voluntary_ctxt_switches']) + int(
            status['nonvoluntary_ctxt_switches'])
    return counts


def _event_thread_switches(pid: int) -> int:
    counts = {name: n for name, n in _switches_by_thread(pid).items() if name.startswith('dds.ev')}
    assert counts, 'no Fast DDS event thread (dds.ev.*) in the plant'
    return sum(counts.values())


def test_plant_with_the_profile_keeps_the_contract_and_its_event_thread_quiet(tmp_path):
    domain = fresh_domain()
    log = tmp_path / 'plant.log'
    argv = [script('llrr-plant'), '--ros-args', '-p', 'publish_rate:=1000.0']
    profile = {'FASTRTPS_DEFAULT_PROFILES_FILE': str(PROFILE)}
    with node_process(argv, domain, log=log, **profile) as proc, Harness(domain) as harness:
        samples: list[JointState] = []
        harness.node.create_subscription(JointState, 'joint_states', samples.append, STATE_QOS)
        harness.spin_until(lambda: len(samples) > 100, timeout=30.0)
        before, first = _event_thread_switches(proc.pid), len(samples)
        # A count of samples, not a time: the wake-ups per sample do not depend on the load.
        harness.spin_until(lambda: len(samples) >= first + 1000, timeout=120.0)
        wakeups = _event_thread_switches(proc.pid) - before
        received = len(samples) - first
        offered = {topic: harness.node.get_publishers_info_by_topic(topic)[0].qos_profile
                   for topic in ('joint_states', 'robot_description')}
        (command,) = harness.node.get_subscriptions_info_by_topic('hip/voltage')
    assert 'XMLPARSER' not in log.read_text(errors='replace')
    assert received >= 1000
    # Without the profile each reliable write restarts the reader's 0 ms NACK-suppression
    # timer and wakes the event thread: 1.8 wake-ups per sample here. With 10 ms, 0.2.
    assert wakeups < 0.5 * received, (wakeups, received)
    assert (offered['joint_states'].reliability.name,
            offered['joint_states'].durability.name) == ('RELIABLE', 'VOLATILE')
    assert offered['robot_description'].durability.name == 'TRANSIENT_LOCAL'
    assert command.qos_profile.reliability.name == 'RELIABLE'
