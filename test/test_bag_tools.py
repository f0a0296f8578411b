"""``llrr bag info|plot|export|recover`` on bags made here; bad input exits non-zero."""

from __future__ import annotations

import csv
import subprocess
import sys

import pytest
from bag_helpers import FLOAT64, JOINT_STATE, RELIABLE, START, float64_cdr, joint_state_cdr

from llrr_sim.bag.cli import main
from llrr_sim.bag.writer import BagWriter


@pytest.fixture
def bag(tmp_path):
    """A twin-like bag: joint and motor states at 1 kHz for 0.2 s, hip voltage steps."""
    path = tmp_path / 'twin'
    with BagWriter(path) as writer:
        joints = writer.add_topic('/joint_states', JOINT_STATE, [RELIABLE])
        motors = writer.add_topic('/motor_states', JOINT_STATE, [RELIABLE])
        hip = writer.add_topic('/hip/voltage', FLOAT64, [RELIABLE])
        for i in range(200):
            writer.write(joints, joint_state_cdr(i, position=i / 1000), START + i * 10**6)
            writer.write(motors, joint_state_cdr(i), START + i * 10**6 + 1)
            if i % 50 == 0:
                writer.write(hip, float64_cdr(i / 10), START + i * 10**6 + 2)
    return path


def test_info_lists_topics_types_counts_and_duration(bag, capsys):
    assert main(['info', str(bag)]) == 0
    out = capsys.readouterr().out
    assert 'Files:             twin_0.mcap' in out
    assert 'Messages:          404' in out
    assert 'Duration:          0.199000001s' in out
    assert ('Topic: /joint_states | Type: sensor_msgs/msg/JointState | Count: 200 | '
            'Serialization Format: cdr') in out
    assert 'Topic: /hip/voltage | Type: std_msgs/msg/Float64 | Count: 4' in out


def test_export_writes_one_csv_per_topic_with_the_field_values(bag, tmp_path, capsys):
    assert main(['export', str(bag), '-o', str(tmp_path / 'csv')]) == 0
    with open(tmp_path / 'csv' / 'joint_states.csv') as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 200
    assert float(rows[150]['position[0]']) == 0.15
    assert float(rows[150]['time']) == pytest.approx(0.15)
    assert rows[150]['name[2]'] == 'ankle' and rows[150]['header.stamp.nanosec'] == '150000000'
    with open(tmp_path / 'csv' / 'hip__voltage.csv') as f:
        assert [float(r['data']) for r in csv.DictReader(f)] == [0.0, 5.0, 10.0, 15.0]


def test_plot_writes_a_png(bag, tmp_path):
    out = tmp_path / 'plot.png'
    assert main(['plot', str(bag), '-o', str(out)]) == 0
    assert out.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and out.stat().st_size > 20_000


def test_recover_of_a_complete_bag_changes_nothing(bag, capsys):
    before = (bag / 'metadata.yaml').read_text()
    assert main(['recover', str(bag)]) == 0
    assert 'all files complete' in capsys.readouterr().out
    assert (bag / 'metadata.yaml').read_text() == before


@pytest.mark.parametrize('case', ['missing', 'no-metadata', 'truncated', 'topic', 'unwritable'])
def test_bad_input_exits_1_with_a_message_and_no_traceback(bag, tmp_path, case):
    argv = {'missing': ['info', str(tmp_path / 'nope')],
            'no-metadata': ['info', str(tmp_path)],
            'truncated': ['export', str(bag)],
            'topic': ['export', str(bag), '-t', '/nope'],
            'unwritable': ['plot', str(bag), '-o', str(bag / 'metadata.yaml' / 'x.png')]}[case]
    if case == 'truncated':
        data = (bag / 'twin_0.mcap').read_bytes()
        (bag / 'twin_0.mcap').write_bytes(data[:len(data) // 2])
    result = subprocess.run([sys.executable, '-m', 'llrr_sim.bag.cli', *argv],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 1
    assert result.stderr.startswith(f'llrr bag {argv[0]}: error: ')
    assert 'Traceback' not in result.stderr


def test_telemetry_is_matched_to_joint_states_by_index_despite_reception_bursts():
    from llrr_sim.bag.plot import _index_offset

    states = [i * 10_000_000 for i in range(400)]  # 100 Hz
    # Telemetry recorded from the 7th sample on, some of it received in a 12 ms late burst.
    telemetry = [t + 50_000 + (12_000_000 if 100 <= i < 120 else 0)
                 for i, t in enumerate(states[7:])]
    assert _index_offset(telemetry, states) == 7
    assert _index_offset(states, telemetry) == -7
