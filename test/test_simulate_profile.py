import numpy as np
import pytest

from llrr_sim.parameters import InputError
from llrr_sim.simulate.profile import VoltageProfile, parse_voltage_steps, read_profile


def test_rows_are_held_until_the_next_row_and_the_last_row_to_the_end():
    profile = VoltageProfile([0.0, 0.1, 0.3], [[1, 2, 3], [4, 5, 6], [7, 8, 9]])
    held = {0.0: 1, 0.05: 1, 0.0999: 1, 0.1: 4, 0.2999: 4, 0.3: 7, 100.0: 7}
    for time, hip in held.items():
        assert profile(time)[0] == hip, time


def test_a_row_applies_at_the_step_whose_start_time_rounds_just_below_it():
    profile = VoltageProfile([0.0, 0.003], [[0, 0, 0], [5, 0, 0]])
    step_start = 10 * 0.0003  # step 10 of a 0.3 ms step
    assert step_start < 0.003
    assert profile(step_start)[0] == 5.0
    assert profile(0.003 - 1e-6)[0] == 0.0


def test_reads_columns_in_any_order_with_bom_spaces_and_blank_lines(tmp_path):
    path = tmp_path / 'volts.csv'
    path.write_text('\ufeffknee, time ,ankle,hip\n\n-1,0,0.5,10\n2, 0.5 ,0,-3e0\n\n',
                    encoding='utf-8')
    profile = read_profile(path)
    np.testing.assert_array_equal(profile.times, [0.0, 0.5])
    np.testing.assert_array_equal(profile.volts, [[10.0, -1.0, 0.5], [-3.0, 2.0, 0.0]])


@pytest.mark.parametrize(('text', 'message'), [
    ('', 'empty file'),
    ('time,hip,knee,ankle\n', 'no data rows'),
    ('time,hip,knee\n0,1,2\n', 'line 1: header must be time,hip,knee,ankle (missing: ankle)'),
    ('time,hip,knee,ankle,elbow\n0,1,2,3,4\n', 'line 1: header must be time,hip,knee,ankle '
                                               '(unexpected: elbow)'),
    ('time,hip,hip,knee,ankle\n', 'repeated: hip'),
    ('time,hip,knee,ankle\n0,1,2,3\n0.5,1,2\n', 'line 3: expected 4 cells, got 3'),
    ('time,hip,knee,ankle\n0,1,2,3\n0.5,1,ten,3\n', "line 3 column 'knee': 'ten' is not a number"),
    ('time,hip,knee,ankle\n0,1,2,3\n\n0.5,nan,2,3\n', "line 4 column 'hip': 'nan' is not finite"),
    ('time,hip,knee,ankle\n0,1,2,-inf\n', "line 2 column 'ankle': '-inf' is not finite"),
    ('time,hip,knee,ankle\n0,1,2,3\n0.5,1,2,3\n0.2,1,2,3\n', 'line 4: time 0.2 does not increase'),
    ('time,hip,knee,ankle\n0,1,2,3\n0,1,2,3\n', 'line 3: time 0.0 does not increase'),
    ('time,hip,knee,ankle\n0.1,1,2,3\n', 'line 2: the first time must be 0'),
])
def test_bad_profiles_are_refused_with_file_and_line(tmp_path, text, message):
    path = tmp_path / 'bad.csv'
    path.write_text(text, encoding='utf-8')
    with pytest.raises(InputError, match=None) as caught:
        read_profile(path)
    assert message in str(caught.value)
    assert str(path) in str(caught.value)


def test_unreadable_profiles_are_refused(tmp_path):
    with pytest.raises(InputError, match='cannot read voltage profile .*missing.csv'):
        read_profile(tmp_path / 'missing.csv')
    binary = tmp_path / 'binary.csv'
    binary.write_bytes(b'\xff\xfe\x00\x81garbage')
    with pytest.raises(InputError, match='not a CSV text file'):
        read_profile(binary)


def test_voltage_steps_name_joints_and_default_to_zero():
    np.testing.assert_array_equal(parse_voltage_steps(['knee=-2.5', 'hip=10'])(3.0),
                                  [10.0, -2.5, 0.0])


@pytest.mark.parametrize(('items', 'message'), [
    (['hip10'], "expects JOINT=VOLTS, got 'hip10'"),
    (['elbow=1'], "unknown joint 'elbow' (joints: hip, knee, ankle)"),
    (['hip=1', 'hip=2'], "joint 'hip' given twice"),
    (['hip=ten'], "--voltage hip: 'ten' is not a number"),
    (['hip=nan'], "--voltage hip: 'nan' is not finite"),
])
def test_bad_voltage_steps_are_refused(items, message):
    with pytest.raises(InputError) as caught:
        parse_voltage_steps(items)
    assert message in str(caught.value)
