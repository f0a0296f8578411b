"""``llrr bag info|plot|export|recover`` on bags made here; bad input exits non-zero."""

from __future__ import annotations

import csv
import hashlib
import subprocess
import sys

import numpy as np
import pytest
from bag_helpers import (
    FIRST_STAMP,
    TELEMETRY_FROM,
    plant_run,
    write_plant_bag,
    write_states_bag,
)

from llrr_sim.cli.bag import main


@pytest.fixture
def bag(tmp_path):
    """A twin-like bag: joint and motor states at 1 kHz for 0.2 s, hip voltage steps."""
    write_states_bag(tmp_path / 'twin', 200, 50, motor_states=True)
    return tmp_path / 'twin'


@pytest.fixture
def plant_bag(tmp_path):
    """A bag as the recorder writes one of a running plant (telemetry joins late)."""
    return write_plant_bag(tmp_path / 'plant')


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


def test_export_names_telemetry_columns_by_field_and_joint_and_levels_by_number(
        plant_bag, tmp_path):
    from llrr_msgs_py.conversions import TELEMETRY_FIELDS

    assert main(['export', str(plant_bag), '-o', str(tmp_path / 'csv')]) == 0
    with open(tmp_path / 'csv' / 'telemetry.csv') as f:
        rows = list(csv.DictReader(f))
    header = list(rows[0])
    named = [f'{field}.{joint}' for field in TELEMETRY_FIELDS for joint in ('hip', 'knee',
                                                                            'ankle')]
    assert header[-len(named):] == named and not any(c.startswith('data') for c in header)
    assert [float(r['friction_torque.hip']) for r in rows] == list(range(TELEMETRY_FROM, 50))
    assert [float(r['voltage.hip']) for r in rows][17:19] == [0.0, 5.0]  # samples 20, 21
    with open(tmp_path / 'csv' / 'diagnostics.csv') as f:
        rows = list(csv.DictReader(f))
    assert [(r['status[0].level'], r['status[1].level']) for r in rows] == [('1', '2'),
                                                                            ('0', '')]
    assert rows[0]['status[1].values[0].value'] == '2'


def test_every_tool_takes_one_mcap_file_of_the_bag(plant_bag, tmp_path, capsys):
    mcap_file = plant_bag / 'plant_0.mcap'
    assert main(['info', str(mcap_file)]) == 0
    out = capsys.readouterr().out
    assert 'Files:             plant_0.mcap' in out and 'Messages:          151' in out
    assert main(['plot', str(mcap_file)]) == 0
    assert (plant_bag / 'plant_0_plot.png').read_bytes()[:4] == b'\x89PNG'
    assert main(['export', str(mcap_file), '-t', '/hip/voltage']) == 0
    assert [p.name for p in (plant_bag / 'plant_0_csv').iterdir()] == ['hip__voltage.csv']
    assert main(['recover', str(mcap_file)]) == 0
    assert 'all files complete' in capsys.readouterr().out


def test_plot_draws_the_bags_values_from_its_start_with_one_legend(plant_bag, tmp_path,
                                                                      monkeypatch):
    from llrr_sim.simulate.plot import SIGN_CONVENTION, save_png

    saved = []

    def keep_and_save(figure, target):
        saved.append(figure)
        save_png(figure, target)

    monkeypatch.setattr('llrr_sim.analysis.plot.save_png', keep_and_save)
    out = tmp_path / 'plot.png'
    assert main(['plot', str(plant_bag), '-o', str(out)]) == 0
    assert out.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    (figure,) = saved
    stamps, position, velocity, current, volts = plant_run()
    seconds = (stamps - FIRST_STAMP) / 1e9  # the x axis starts at the bag's first sample
    late = slice(TELEMETRY_FROM, None)
    expected = {'[rad]': (seconds, position), '[rad/s]': (seconds, velocity),
                '[A]': (seconds, current), '[V]': (seconds[late], volts[late])}
    assert len(figure.axes) == len(expected)
    for ax, (unit, (x, y)) in zip(figure.axes, expected.items(), strict=True):
        assert ax.get_ylabel().endswith(unit)
        assert [line.get_label() for line in ax.lines] == ['hip', 'knee', 'ankle']
        for j, line in enumerate(ax.lines):
            np.testing.assert_allclose(line.get_xdata(), x, rtol=0, atol=1e-9)
            np.testing.assert_array_equal(line.get_ydata(), y[:, j])
        low, high = ax.get_xlim()  # padded: a step at either end is not on the frame
        assert low < 0.0 and high > seconds[-1]
    # Applied during the 10 ms before its sample: the hip's 5 V starts at sample 20, not 21.
    assert {line.get_drawstyle() for line in figure.axes[3].lines} == {'steps-pre'}
    assert len({(line.get_linestyle(), line.get_color()) for line in figure.axes[3].lines}) == 3
    # One legend, above the first panel (outside every panel's data).
    legends = [ax.get_legend() for ax in figure.axes if ax.get_legend()] + figure.legends
    assert legends == [figure.axes[0].get_legend()]
    assert [t.get_text() for t in legends[0].get_texts()] == ['hip', 'knee', 'ankle']
    figure.canvas.draw()
    assert legends[0].get_window_extent().y0 >= figure.axes[0].get_window_extent().y1
    title = figure.get_suptitle()
    # The title tells the panel's voltages: the hip's 5 V applied from sample 20 (0.20 s) on.
    assert title.startswith('plant, recorded ') and 'hip 0 V, 5 V at 0.20 s; knee 0 V' in title
    assert figure.get_supxlabel() == SIGN_CONVENTION


def test_plot_without_telemetry_holds_the_commands_from_their_sample(bag, tmp_path,
                                                                       monkeypatch):
    saved = []
    monkeypatch.setattr('llrr_sim.analysis.plot.save_png', lambda f, _: saved.append(f))
    assert main(['plot', str(bag), '-o', str(tmp_path / 'p.png')]) == 0
    voltage = saved[0].axes[3]
    hip = voltage.lines[0]
    assert hip.get_drawstyle() == 'steps-post'
    # Each command at the stamp of the joint state received before it, held to the end.
    np.testing.assert_allclose(hip.get_xdata(), [0.0, 0.05, 0.1, 0.15, 0.199], atol=1e-12)
    np.testing.assert_array_equal(hip.get_ydata(), [0.0, 5.0, 10.0, 15.0, 15.0])


def test_recover_of_a_complete_bag_changes_nothing(bag, capsys):
    before = {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in bag.iterdir()}
    assert main(['recover', str(bag)]) == 0
    assert 'all files complete' in capsys.readouterr().out
    after = {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in bag.iterdir()}
    assert after == before and len(before) == 2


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
    result = subprocess.run([sys.executable, '-m', 'llrr_sim.cli.bag', *argv],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 1
    assert result.stderr.startswith(f'llrr bag {argv[0]}: error: ')
    assert 'Traceback' not in result.stderr


def test_telemetry_is_matched_to_joint_states_by_index_despite_reception_bursts():
    from llrr_sim.analysis.twin import index_offset

    states = [i * 10_000_000 for i in range(400)]  # 100 Hz
    # Telemetry recorded from the 7th sample on, some of it received in a 12 ms late burst.
    telemetry = [t + 50_000 + (12_000_000 if 100 <= i < 120 else 0)
                 for i, t in enumerate(states[7:])]
    assert index_offset(telemetry, states) == 7
    assert index_offset(states, telemetry) == -7
