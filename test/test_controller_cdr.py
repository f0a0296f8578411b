"""The controller node's CDR shortcuts against rclpy's own (de)serialization.

The node reads ``joint_states`` / ``motor_states`` straight from their bytes when they are
laid out as the plant's and deserializes anything else; it publishes its voltages as
pre-serialized ``Float64`` bytes. rclpy's ``serialize_message`` / ``deserialize_message`` are
the independent reference here.
"""

import struct

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from llrr_msgs_py.conversions import MessageError, joint_arrays, joint_state
from llrr_msgs_py.serialized import Float64Bytes, JointStateBytes, JointStateReader, VoltagesBytes
from llrr_sim.nodes.controller_node import combined_path
from llrr_sim.nodes.polled import read_joint_state

RNG = np.random.default_rng(7)


def _random_state(time_s):
    arrays = RNG.normal(size=(3, 3)) * 10.0 ** RNG.integers(-300, 300, size=(3, 3))
    return joint_state(time_s, *arrays)


def _assert_same(got, msg):
    expected = joint_arrays(msg)
    assert got.time == expected.time
    for field in ('position', 'velocity', 'effort'):
        np.testing.assert_array_equal(getattr(got, field), getattr(expected, field))


@pytest.mark.parametrize('time_s', [0.0, 0.001, 1.9999999995, 3599.25, 86400.123456789])
def test_reader_reads_what_rclpy_serialized_and_what_the_plant_publishes(time_s):
    reader = JointStateReader()
    msg = _random_state(time_s)
    _assert_same(reader.read(serialize_message(msg)), msg)
    plant = JointStateBytes()  # the plant's template: the bytes the controller receives
    arrays = joint_arrays(msg)
    _assert_same(reader.read(plant.pack(time_s, arrays.position, arrays.velocity,
                                        arrays.effort)), msg)


@pytest.mark.parametrize('time_s', [0.0, 1.9999999995, 86400.123456789])
def test_reader_floats_are_rclpys_values_and_step_aside_for_other_layouts(time_s):
    """The viewer's reading (Python floats, no arrays) against rclpy's deserialization."""
    reader = JointStateReader()
    msg = _random_state(time_s)
    arrays = joint_arrays(msg)
    for data in (serialize_message(msg), JointStateBytes().pack(
            time_s, arrays.position, arrays.velocity, arrays.effort)):
        stamp, *values = reader.floats(data)
        assert stamp == arrays.time
        assert values == [tuple(msg.position), tuple(msg.velocity), tuple(msg.effort)]
        assert all(type(v) is float for row in values for v in row)
    for what, other in _variants().items():
        if what != 'plain':
            assert reader.floats(serialize_message(other)) is None, what


def test_reader_ignores_the_padding_bytes():
    """CDR leaves alignment padding unwritten: whatever is there, the message is the same."""
    reader = JointStateReader()
    msg = _random_state(12.5)
    data = bytearray(serialize_message(msg))
    for offset in (17, 18, 19, 41, 42, 43, 54, 55, 88, 89, 90, 91, 120, 121, 122, 123):
        data[offset] = 0xA5
    assert deserialize_message(bytes(data), JointState) == msg  # they are padding indeed
    _assert_same(reader.read(bytes(data)), msg)


def _variants():
    base = _random_state(2.0)
    named = _random_state(2.0)
    named.name = ['knee', 'hip', 'ankle']
    framed = _random_state(2.0)
    framed.header.frame_id = 'leg'
    more = joint_state(2.0, *np.ones((3, 3)))
    more.name = ['hip', 'knee', 'ankle', 'toe']
    more.position, more.velocity, more.effort = [1.0] * 4, [2.0] * 4, [3.0] * 4
    renamed = _random_state(2.0)
    renamed.name = ['hip', 'knie', 'ankle']
    empty_effort = _random_state(2.0)
    empty_effort.effort = []
    return {'other order': named, 'a frame_id': framed, 'a fourth joint': more,
            'another name': renamed, 'no effort': empty_effort, 'plain': base}


@pytest.mark.parametrize('what', [k for k in _variants() if k != 'plain'])
def test_other_layouts_are_deserialized_by_the_node_with_the_same_result(what):
    """A driver may name other joints, in another order, with a frame: the fast path must
    step aside (None) and the node's reading must equal rclpy's."""
    reader, msg = JointStateReader(), _variants()[what]
    data = serialize_message(msg)
    assert reader.read(data) is None
    if what == 'another name':
        with pytest.raises(MessageError, match='knee'):
            read_joint_state(reader, data)
        return
    got, expected = read_joint_state(reader, data), joint_arrays(msg)
    assert got.time == expected.time
    for field in ('position', 'velocity', 'effort'):
        a, b = getattr(got, field), getattr(expected, field)
        assert (a is None) == (b is None)
        if a is not None:
            np.testing.assert_array_equal(a, b)


def test_the_arrays_read_are_writable_copies():
    """The control kernels take contiguous writable arrays (a read-only view of the bytes
    would make numba compile another signature in the first control period)."""
    arrays = JointStateReader().read(serialize_message(_random_state(1.0)))
    for values in (arrays.position, arrays.velocity, arrays.effort):
        assert values.flags.writeable and values.flags.c_contiguous and values.dtype == float


@pytest.mark.parametrize('value', [0.0, -0.0, 24.0, -3.25e-7, float('inf'), 1e308])
def test_voltage_bytes_deserialize_to_the_float64(value):
    packed = Float64Bytes().pack(value)
    assert deserialize_message(packed, Float64) == Float64(data=value)


@pytest.mark.parametrize('volts', [(0.0, -0.0, 24.0), (-3.25e-7, float('inf'), 1e308),
                                   (1.0, 2.0, 3.0)])
def test_combined_voltages_are_rclpys_bytes_but_the_padding(volts):
    """CDR of a Float64MultiArray without layout: encapsulation, dim count 0, data_offset 0,
    data count 3 (bytes 0-16), 4 bytes of unwritten padding aligning the doubles to 8
    (counted from after the encapsulation), the three doubles."""
    packed = VoltagesBytes().pack(volts)
    reference = serialize_message(Float64MultiArray(data=list(volts)))
    assert len(packed) == len(reference) == 44
    assert packed[:16] == reference[:16] == bytes((0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 3, 0, 0, 0))
    assert packed[20:] == reference[20:] == struct.pack('<3d', *volts)
    assert deserialize_message(packed, Float64MultiArray) == Float64MultiArray(data=list(volts))


PLANT, DRIVER, MONITOR = ('/', 'llrr_plant'), ('/', 'driver'), ('/', 'monitor')


@pytest.mark.parametrize(('combined', 'per_joint', 'expected'), [
    ({PLANT}, [{PLANT}] * 3, True),                     # the twin takes both
    ({PLANT, MONITOR}, [{PLANT}] * 3, True),            # and an echo of voltages
    (set(), [{DRIVER}] * 3, False),                     # a real driver: per joint
    ({MONITOR}, [{DRIVER}] * 3, False),                 # ... even with an echo of voltages
    ({PLANT}, [{PLANT}, {PLANT, DRIVER}, {PLANT}], False),  # a driver on one joint
    (set(), [set()] * 3, False),                        # nobody: per joint, as before
])
def test_the_combined_topic_only_when_it_reaches_every_driver(combined, per_joint, expected):
    assert combined_path(combined, per_joint) is expected
