"""The interface contract: names, conversions, QoS, and its independence from llrr_sim."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from rclpy.qos import (
    DurabilityPolicy,
    QoSCompatibility,
    QoSProfile,
    ReliabilityPolicy,
    qos_check_compatible,
)
from sensor_msgs.msg import JointState

from llrr_msgs_py import names
from llrr_msgs_py.conversions import (
    TELEMETRY_FIELDS,
    MessageError,
    joint_arrays,
    joint_state,
    seconds,
    stamp,
    telemetry,
    telemetry_rows,
)
from llrr_msgs_py.qos import CLOCK_QOS, COMMAND_QOS, DESCRIPTION_QOS, STATE_QOS
from llrr_sim.model.params import JOINT_NAMES


def test_joint_names_mirror_the_model_and_topics_are_relative():
    assert names.JOINT_NAMES == JOINT_NAMES == ('hip', 'knee', 'ankle')
    assert [names.voltage_topic(j) for j in JOINT_NAMES] == [
        'hip/voltage', 'knee/voltage', 'ankle/voltage']
    for topic in (names.JOINT_STATES, names.MOTOR_STATES, names.TELEMETRY,
                  names.ROBOT_DESCRIPTION):
        assert not topic.startswith('/')
    with pytest.raises(ValueError, match="unknown joint 'elbow'"):
        names.voltage_topic('elbow')
    assert names.private_service('llrr_plant', '~/reset', '/llrr') == '/llrr/llrr_plant/reset'
    assert names.private_service('llrr_plant', '~/step') == '/llrr_plant/step'


def test_contract_does_not_import_llrr_sim():
    code = ('import sys, llrr_msgs_py, llrr_msgs_py.conversions, llrr_msgs_py.qos; '
            "print([m for m in sys.modules if m.startswith('llrr_sim')])")
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            timeout=60, check=True)
    assert result.stdout.strip() == '[]'


def test_stamps_are_exact_on_the_step_grid():
    assert (stamp(2000 * 0.0005).sec, stamp(2000 * 0.0005).nanosec) == (1, 0)
    assert (stamp(1.0005).sec, stamp(1.0005).nanosec) == (1, 500_000)
    assert seconds(stamp(12.345678901)) == pytest.approx(12.345678901, abs=1e-9)


def test_joint_state_round_trip_and_reordering():
    msg = joint_state(0.25, [1.0, 2.0, 3.0], [4.0, 5.0, 6.0], [7.0, 8.0, 9.0])
    assert list(msg.name) == ['hip', 'knee', 'ankle']
    arrays = joint_arrays(msg)
    assert arrays.time == 0.25
    np.testing.assert_array_equal(arrays.velocity, [4.0, 5.0, 6.0])
    # A driver may name its joints in another order, and leave fields empty.
    other = JointState(name=['ankle', 'hip', 'knee'], position=[3.0, 1.0, 2.0])
    reordered = joint_arrays(other)
    np.testing.assert_array_equal(reordered.position, [1.0, 2.0, 3.0])
    assert reordered.velocity is None and reordered.effort is None


@pytest.mark.parametrize(('msg', 'message'), [
    (JointState(name=['hip', 'knee'], position=[1.0, 2.0]), 'lacks joint\\(s\\) ankle'),
    (JointState(name=['hip', 'knee', 'ankle'], position=[1.0]), 'position has 1 values'),
])
def test_joint_state_that_breaks_the_contract_is_refused(msg, message):
    with pytest.raises(MessageError, match=message):
        joint_arrays(msg)


def test_joint_state_needs_three_values():
    with pytest.raises(MessageError, match='shape \\(3,\\)'):
        joint_state(0.0, [1.0, 2.0], [0.0] * 3, [0.0] * 3)


def test_telemetry_round_trip_and_layout():
    rows = {f: np.arange(3.0) + 10 * i for i, f in enumerate(TELEMETRY_FIELDS)}
    msg = telemetry(rows)
    assert [(d.label, d.size) for d in msg.layout.dim] == [
        ('field', len(TELEMETRY_FIELDS)), ('joint', 3)]
    back = telemetry_rows(msg)
    assert list(back) == list(TELEMETRY_FIELDS)
    for field in TELEMETRY_FIELDS:
        np.testing.assert_array_equal(back[field], rows[field])
    msg.data = msg.data[:-1]
    with pytest.raises(MessageError, match='layout'):
        telemetry_rows(msg)
    with pytest.raises(MessageError, match='lacks field'):
        telemetry({'stuck': [0, 0, 0]})


def test_telemetry_reader_reads_the_plants_bytes_and_refuses_another_layout():
    from rclpy.serialization import serialize_message

    from llrr_msgs_py.serialized import TelemetryBytes, TelemetryReader

    packer, reader = TelemetryBytes(), TelemetryReader()
    for sample in range(3):  # the first deserialized, the others read from their bytes
        rows = {f: np.arange(3.0) / 7 + 10 * i + sample for i, f in enumerate(TELEMETRY_FIELDS)}
        read = reader.floats(packer.pack(rows))
        assert list(read) == list(TELEMETRY_FIELDS)
        for field in TELEMETRY_FIELDS:
            np.testing.assert_array_equal(read[field], rows[field])
    # Other labels, the same size: another layout, deserialized (and read right).
    other = telemetry({f: np.full(3, 2.0) for f in TELEMETRY_FIELDS})
    other.layout.dim[0].label = 'fiel'  # shorter than 'field': the bytes before differ
    other.layout.dim[1].label = 'joints'
    assert reader.floats(serialize_message(other))['voltage'] == (2.0, 2.0, 2.0)
    short = telemetry({f: np.zeros(3) for f in TELEMETRY_FIELDS})
    short.data = short.data[:-1]
    with pytest.raises(MessageError, match='layout'):
        reader.floats(serialize_message(short))


def _compatible(publisher: QoSProfile, subscriber: QoSProfile) -> bool:
    # WARNING only says that system-default policies (liveliness) cannot be checked.
    return qos_check_compatible(publisher, subscriber)[0] != QoSCompatibility.ERROR


def test_qos_matches_common_publishers_and_subscribers():
    volatile = DurabilityPolicy.VOLATILE
    best_effort = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT,
                             durability=volatile)
    reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=volatile)
    assert _compatible(reliable, COMMAND_QOS)  # ros2 topic pub's default
    assert _compatible(STATE_QOS, best_effort) and _compatible(STATE_QOS, reliable)
    assert _compatible(CLOCK_QOS, best_effort) and not _compatible(CLOCK_QOS, reliable)
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    assert _compatible(DESCRIPTION_QOS, latched)
    assert DESCRIPTION_QOS.durability == DurabilityPolicy.TRANSIENT_LOCAL


def test_node_names_are_valid_and_infrastructure_topics_absolute():
    from rclpy.validate_node_name import validate_node_name
    from rclpy.validate_topic_name import validate_topic_name

    for node in (names.PLANT_NODE, names.RECORDER_NODE, names.REPLAY_NODE):
        assert validate_node_name(node)
    assert len({names.PLANT_NODE, names.RECORDER_NODE, names.REPLAY_NODE}) == 3
    for topic in (names.CLOCK, names.DIAGNOSTICS, names.ROSOUT, names.PARAMETER_EVENTS):
        assert topic.startswith('/') and validate_topic_name(topic)


def test_parameter_service_names_are_the_ones_rclpy_creates():
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(args=[], context=context)
    try:
        node = rclpy.create_node('contract_probe', namespace='/ns', context=context)
        created = {name for name, _ in node.get_service_names_and_types_by_node(
            'contract_probe', '/ns')}
        for service in (names.GET_PARAMETERS_SERVICE, names.SET_PARAMETERS_SERVICE,
                        names.DESCRIBE_PARAMETERS_SERVICE, names.LIST_PARAMETERS_SERVICE):
            assert names.private_service('contract_probe', service, '/ns') in created, service
        node.destroy_node()
    finally:
        context.try_shutdown()
