"""Bags as time series: the generic arrays per topic and the twin's alignment rule."""

from __future__ import annotations

import numpy as np
import pytest
from bag_helpers import (
    DIAGNOSTICS,
    FIRST_STAMP,
    FLOAT64,
    JOINT_STATE,
    PERIOD,
    RELIABLE,
    SAMPLES,
    START,
    STEP_AFTER,
    TELEMETRY_FROM,
    diagnostics_cdr,
    float64_cdr,
    joint_state_arrays_cdr,
    plant_run,
    write_plant_bag,
)

from llrr_sim.analysis.twin import joint_voltages, twin_columns, twin_series
from llrr_sim.bag.errors import BagError
from llrr_sim.bag.series import read_series
from llrr_sim.bag.writer import BagWriter

MULTI_ARRAY = 'std_msgs/msg/Float64MultiArray'


def test_each_topic_is_arrays_with_one_row_per_message_in_log_time_order(tmp_path):
    rng = np.random.default_rng(3)
    position = rng.normal(size=(300, 3))
    bag = tmp_path / 'split'
    # Written out of order, across several files: rows come back in log-time order.
    order = rng.permutation(300)
    with BagWriter(bag, max_file_size=8000) as writer:
        states = writer.add_topic('/joint_states', JOINT_STATE, [RELIABLE])
        diagnostics = writer.add_topic('/diagnostics', DIAGNOSTICS, [RELIABLE])
        for i in order:
            writer.write(states, joint_state_arrays_cdr(7 * 10**9 + i, position[i],
                                                        [i, 0, 0], []), START + i * 1000,
                         START + i * 1000 - 17)
        writer.write(diagnostics, diagnostics_cdr([2, 3]), START)
        writer.write(diagnostics, diagnostics_cdr([1]), START + 1)
    assert len(list(bag.glob('*.mcap'))) >= 3
    data = read_series(bag)
    states_series = data['/joint_states']
    assert len(states_series) == 300 and states_series.type == JOINT_STATE
    np.testing.assert_array_equal(states_series.log_time, START + np.arange(300) * 1000)
    np.testing.assert_array_equal(states_series.publish_time, states_series.log_time - 17)
    np.testing.assert_array_equal(states_series.stamp, 7 * 10**9 + np.arange(300))
    np.testing.assert_array_equal(states_series.fields['position'], position)
    assert states_series.fields['velocity'][:, 0].tolist() == list(range(300))
    assert states_series.fields['effort'].shape == (300, 0)
    assert states_series.fields['name'].tolist() == [['hip', 'knee', 'ankle']] * 300
    status = data['/diagnostics'].fields
    assert status['status[0].level'].tolist() == [2, 1]  # byte fields as numbers
    assert status['status[1].level'].tolist() == [3, None]  # missing in the second message
    assert data.start == START and data.info.message_count == 302
    assert list(read_series(bag, ['/diagnostics']).topics) == ['/diagnostics']
    with pytest.raises(BagError, match='topics not in the bag: /nope'):
        read_series(bag, ['/nope'])


def test_the_twin_series_follows_the_documented_alignment_rule(tmp_path):
    stamps, position, velocity, current, volts = plant_run()
    twin = twin_series(write_plant_bag(tmp_path / 'plant'))
    seconds = stamps / 1e9
    assert twin.sim_time and twin.start == FIRST_STAMP / 1e9 and twin.log_start == START
    assert twin.joint_states is not None and twin.motor_states is not None
    np.testing.assert_array_equal(twin.joint_states.time, seconds)
    np.testing.assert_array_equal(twin.joint_states.position, position)
    np.testing.assert_array_equal(twin.joint_states.velocity, velocity)
    np.testing.assert_array_equal(twin.motor_states.position, 2 * position)
    np.testing.assert_array_equal(twin.motor_states.effort, current)
    # Telemetry joined at sample 3: matched by index to the joint states it came with
    # (its friction_torque row holds the sample number).
    assert twin.telemetry is not None
    samples = twin.telemetry.fields['friction_torque'][:, 0]
    np.testing.assert_array_equal(samples, np.arange(TELEMETRY_FROM, SAMPLES))
    np.testing.assert_array_equal(twin.telemetry.time, seconds[TELEMETRY_FROM:])
    np.testing.assert_array_equal(twin.telemetry.fields['voltage'], volts[TELEMETRY_FROM:])
    # Commands at the stamp of the joint state received before them, held per joint.
    assert twin.commands is not None
    np.testing.assert_array_equal(twin.commands.time, seconds[[0, STEP_AFTER]])
    np.testing.assert_array_equal(twin.commands.voltage, [[0, 0, 0], [5, 0, 0]])
    assert twin.topics == {'joint_states': '/joint_states', 'motor_states': '/motor_states',
                           'telemetry': '/telemetry', 'hip/voltage': '/hip/voltage'}


def test_joints_come_in_contract_order_and_one_plant_namespace_is_chosen(tmp_path):
    bag = tmp_path / 'two'
    with BagWriter(bag) as writer:
        first = writer.add_topic('/a/joint_states', JOINT_STATE, [RELIABLE])
        other = writer.add_topic('/b/joint_states', JOINT_STATE, [RELIABLE])
        knee_a = writer.add_topic('/a/knee/voltage', FLOAT64, [RELIABLE])
        knee_b = writer.add_topic('/b/knee/voltage', FLOAT64, [RELIABLE])
        for k in range(5):
            stamp = FIRST_STAMP + k * PERIOD
            writer.write(first, joint_state_arrays_cdr(stamp, [3, 1, 2], [30, 10, 20], [],
                                                       names=('ankle', 'hip', 'knee')),
                         START + k * PERIOD)
            writer.write(other, joint_state_arrays_cdr(stamp, [9, 9, 9], [9, 9, 9], []),
                         START + k * PERIOD + 1)
        writer.write(knee_a, float64_cdr(-2.0), START - 5)  # before any joint state
        writer.write(knee_b, float64_cdr(7.0), START + 2)
    twin = twin_series(bag)
    assert twin.topics == {'joint_states': '/a/joint_states', 'knee/voltage': '/a/knee/voltage'}
    assert twin.joint_states is not None and twin.joint_states.effort is None
    np.testing.assert_array_equal(twin.joint_states.position, [[1, 2, 3]] * 5)
    np.testing.assert_array_equal(twin.joint_states.velocity, [[10, 20, 30]] * 5)
    assert twin.commands is not None  # placed at the first joint state
    np.testing.assert_array_equal(twin.commands.time, [FIRST_STAMP / 1e9])
    np.testing.assert_array_equal(twin.commands.voltage, [[0, -2, 0]])


def test_without_joint_states_everything_is_on_the_log_time_axis(tmp_path):
    bag = tmp_path / 'commands'
    with BagWriter(bag) as writer:
        hip = writer.add_topic('/hip/voltage', FLOAT64, [RELIABLE])
        ankle = writer.add_topic('/ankle/voltage', FLOAT64, [RELIABLE])
        writer.write(hip, float64_cdr(1.0), START)
        writer.write(ankle, float64_cdr(3.0), START + 250 * 10**6)
        writer.write(hip, float64_cdr(2.0), START + 500 * 10**6)
    twin = twin_series(bag)
    assert not twin.sim_time and twin.start == 0.0 and twin.joint_states is None
    assert twin.commands is not None
    np.testing.assert_array_equal(twin.commands.time, [0.0, 0.25, 0.5])
    np.testing.assert_array_equal(twin.commands.voltage, [[1, 0, 0], [1, 0, 3], [2, 0, 3]])
    other = tmp_path / 'other'
    with BagWriter(other) as writer:
        writer.write(writer.add_topic('/chatter', FLOAT64, [RELIABLE]), float64_cdr(1.0),
                     START)
    with pytest.raises(BagError, match='no joint_states, motor_states, telemetry'):
        twin_series(other)


def _voltages_cdr(values) -> bytes:
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64MultiArray

    return serialize_message(Float64MultiArray(data=[float(v) for v in values]))


def test_a_voltages_message_is_the_three_joint_commands_at_its_log_time(tmp_path):
    commands = [(1, [1.0, -2.0, 3.0]), (3, [4.0, 5.0, -6.0])]  # (after sample, volts)
    series = {}
    for form in ('joint', 'voltages'):
        bag = tmp_path / form
        with BagWriter(bag) as writer:
            states = writer.add_topic('/joint_states', JOINT_STATE, [RELIABLE])
            joints = [writer.add_topic(f'/{j}/voltage', FLOAT64, [RELIABLE])
                      for j in ('hip', 'knee', 'ankle')]
            voltages = writer.add_topic('/voltages', MULTI_ARRAY, [RELIABLE])
            for k in range(5):
                writer.write(states, joint_state_arrays_cdr(FIRST_STAMP + k * PERIOD, [k] * 3,
                                                            [0] * 3, []), START + k * PERIOD)
            for k, volts in commands:
                log = START + k * PERIOD + 10
                if form == 'voltages':
                    writer.write(voltages, _voltages_cdr(volts), log)
                else:
                    for topic, value in zip(joints, volts, strict=True):
                        writer.write(topic, float64_cdr(value), log)
            # The plant rejects it whole: not one finite value per joint.
            writer.write(voltages, _voltages_cdr([9.0, np.nan, 9.0]), START + 2 * PERIOD + 20)
        series[form] = twin_series(bag).commands
    assert series['joint'] is not None and series['voltages'] is not None
    times = (FIRST_STAMP + np.array([1, 1, 1, 3, 3, 3]) * PERIOD) / 1e9
    held = [[1, 0, 0], [1, -2, 0], [1, -2, 3], [4, -2, 3], [4, 5, 3], [4, 5, -6]]
    for form in series.values():
        np.testing.assert_array_equal(form.time, times)
        np.testing.assert_array_equal(form.voltage, held)
    assert joint_voltages([9.0, 9.0]) is None and joint_voltages([1, 2, 3]) is not None
    named = twin_columns(read_series(tmp_path / 'voltages')['/voltages']).fields
    assert 'data' not in named
    np.testing.assert_array_equal(named['voltage.ankle'], [3.0, 9.0, -6.0])


def test_twin_columns_are_named_by_field_and_joint(tmp_path):
    from llrr_msgs_py.conversions import TELEMETRY_FIELDS

    data = read_series(write_plant_bag(tmp_path / 'plant'))
    named = twin_columns(data['/telemetry']).fields
    assert 'data' not in named
    np.testing.assert_array_equal(named['friction_torque.hip'],
                                  np.arange(TELEMETRY_FROM, SAMPLES))
    assert [k for k in named if '.' in k and k.split('.')[0] in TELEMETRY_FIELDS] == [
        f'{f}.{j}' for f in TELEMETRY_FIELDS for j in ('hip', 'knee', 'ankle')]
    assert twin_columns(data['/joint_states']) is data['/joint_states']
