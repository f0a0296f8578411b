import csv
import dataclasses
import io
import subprocess
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread
from rosharness import script

from llrr_sim.model.params import JOINT_NAMES, from_flat
from llrr_sim.model.simulator import simulate
from llrr_sim.paramfile import load_params_files
from llrr_sim.simulate.cli import main
from llrr_sim.simulate.output import CSV_COLUMNS
from llrr_sim.simulate.plot import save_png

CONFIG = Path(__file__).resolve().parents[1] / 'config'
FIG5 = [str(CONFIG / 'llrr.yaml'), str(CONFIG / 'paper_fig5.yaml')]
NO_GRAVITY = ['--set', 'gravity=[0.0,0.0,0.0]']
# Table 2: joint torque per amp, Kg * Km.
TORQUE_PER_AMP = 19 * 0.08


def read_csv(text):
    rows = list(csv.reader(io.StringIO(text)))
    return rows[0], np.array(rows[1:], dtype=float)


def run(capsys, *argv):
    code = main([str(arg) for arg in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_steps_from_rest_write_the_documented_csv(tmp_path, capsys):
    out = tmp_path / 'out.csv'
    code, stdout, stderr = run(capsys, '--params', *FIG5, '--voltage', 'hip=10', 'knee=0',
                               '--duration', 0.05, '--rate', 200, *NO_GRAVITY, '--output', out)
    assert (code, stdout, stderr) == (0, '', '')
    header, table = read_csv(out.read_text())
    assert header == list(CSV_COLUMNS)
    assert header[:5] == ['time', 'hip_position', 'hip_velocity', 'hip_current', 'hip_effort']
    np.testing.assert_allclose(table[:, 0], np.arange(11) / 200, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(table[0, 1:], 0.0)  # q = 0 at rest, no current yet
    hip = table[:, 1:5]
    assert np.all(hip[1:, 2] > 0) and np.all(np.diff(hip[:, 0]) > 0)  # 10 V turns it forwards
    np.testing.assert_allclose(table[:, 4::4], TORQUE_PER_AMP * table[:, 3::4], rtol=1e-12)


def test_without_output_the_csv_goes_to_standard_output(capsys):
    code, stdout, stderr = run(capsys, '--voltage', 'knee=-3', '--duration', 0.01,
                               '--set', 'hip.initial_position=-1.0')
    assert (code, stderr) == (0, '')
    header, table = read_csv(stdout)
    assert header == list(CSV_COLUMNS) and table.shape == (11, 13)
    assert table[0, 1] == -1.0


def test_a_profile_switches_the_voltage_at_its_row_times(tmp_path, capsys):
    profile = tmp_path / 'volts.csv'
    profile.write_text('time,hip,knee,ankle\n0,0,0,0\n0.02,10,0,0\n')
    out = tmp_path / 'out.csv'
    code, _, stderr = run(capsys, '--params', *FIG5, *NO_GRAVITY, '--profile', profile,
                          '--duration', 0.04, '--output', out)
    assert (code, stderr) == (0, '')
    _, table = read_csv(out.read_text())
    before = table[:, 0] <= 0.02
    np.testing.assert_array_equal(table[before, 1:], 0.0)  # at rest, 0 V: nothing moves
    assert np.all(table[~before, 3] > 0) and table[-1, 1] > 0
    # The same run through the model API: config/llrr.yaml's 1 ms step, 10 V from step 20.
    params = dataclasses.replace(from_flat(load_params_files(FIG5)), gravity=(0.0, 0.0, 0.0))
    model = simulate(params, lambda t: (10.0 if t >= 0.02 - 1e-12 else 0.0, 0.0, 0.0), 0.04,
                     1000, integration_step=0.001)
    columns = [model.time] + [getattr(model, quantity)[:, j] for j in range(3)
                            for quantity in ('position', 'velocity', 'current', 'effort')]
    np.testing.assert_array_equal(table, np.column_stack(columns))


def test_the_plot_is_a_png_with_four_panels_of_three_joints(tmp_path, capsys, monkeypatch):
    saved = []

    def keep_and_save(figure, target):
        saved.append(figure)
        save_png(figure, target)

    monkeypatch.setattr('llrr_sim.simulate.plot.save_png', keep_and_save)
    plot, out = tmp_path / 'run.png', tmp_path / 'out.csv'
    code, stdout, _ = run(capsys, '--voltage', 'hip=5', 'knee=-4', 'ankle=3', '--duration',
                          0.05, '--output', out, '--plot', plot)
    assert code == 0 and stdout == ''
    assert plot.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    height, width, _ = imread(plot).shape
    assert width > 600 and height > width
    header, table = read_csv(out.read_text())
    (figure,) = saved
    # The demo's panel set (llrr bag plot), voltage last: what drove the joints.
    units = {'position': '[rad]', 'velocity': '[rad/s]', 'current': '[A]', 'voltage': '[V]'}
    panels = [ax for ax in figure.axes if ax.lines]
    assert len(figure.axes) == len(panels) == len(units)
    for ax, (quantity, unit) in zip(panels, units.items(), strict=True):
        assert ax.get_ylabel().endswith(unit)
        assert [line.get_label() for line in ax.lines] == list(JOINT_NAMES)
        for line, joint, volts in zip(ax.lines, JOINT_NAMES, (5.0, -4.0, 3.0), strict=True):
            np.testing.assert_array_equal(line.get_xdata(), table[:, 0])
            expected = (np.full(len(table), volts) if quantity == 'voltage'
                        else table[:, header.index(f'{joint}_{quantity}')])
            np.testing.assert_array_equal(line.get_ydata(), expected)
    low, high = panels[0].get_xlim()  # a step at either end is not drawn on the frame
    assert low < 0.0 and high > 0.05
    moving = table[-1, [header.index(f'{j}_position') for j in JOINT_NAMES]]
    assert np.all(moving != 0.0)  # three distinct lines per panel, so a swap shows


def test_progress_is_shown_on_request_and_not_on_a_pipe(capsys):
    code, _, stderr = run(capsys, '--voltage', 'hip=1', '--duration', 0.01, '--progress')
    assert code == 0 and stderr.startswith('\rllrr-simulate:') and '100.0%' in stderr
    code, _, stderr = run(capsys, '--voltage', 'hip=1', '--duration', 0.01)
    assert code == 0 and stderr == ''


def test_voltages_beyond_the_supply_are_clamped_with_a_warning(capsys):
    code, _, stderr = run(capsys, '--voltage', 'hip=30', '--duration', 0.001)
    assert code == 0
    assert stderr == ('llrr-simulate: warning: hip voltage 30 V exceeds supply_voltage 24 V; '
                      'clamped\n')


def test_a_rate_off_the_step_grid_rounds_sample_times_with_a_warning(capsys):
    code, stdout, stderr = run(capsys, '--voltage', 'hip=1', '--duration', 0.01, '--rate', 300,
                               '--set', 'integration_step=0.001')
    assert code == 0 and 'sample times are rounded to the step grid' in stderr
    _, table = read_csv(stdout)
    np.testing.assert_allclose(table[:, 0], [0.0, 0.003, 0.007, 0.01], atol=1e-15)


def test_help_exits_zero(capsys):
    code, stdout, _ = run(capsys, '--help')
    assert code == 0 and 'zero-order hold' in stdout and '--profile' in stdout


def bad_profile(tmp_path):
    path = tmp_path / 'bad.csv'
    path.write_text('time,hip,knee,ankle\n0,1,2,3\n0.5,1,NaN,3\n')
    return path


def bad_yaml(tmp_path):
    path = tmp_path / 'bad.yaml'
    path.write_text('/**:\n  ros__parameters: [unclosed\n')
    return path


@pytest.mark.parametrize(('argv', 'code', 'message'), [
    ([], 2, 'the following arguments are required'),
    (['--voltage', 'hip=1', '--profile', 'x.csv', '--duration', '1'], 2, 'not allowed with'),
    (['--voltage', 'hip=1'], 2, 'required: --duration'),
    (['--voltage', 'hip=1', '--duration', '-1'], 2, "-1 must be a positive finite number"),
    (['--voltage', 'hip=1', '--duration', 'inf'], 2, "inf must be a positive finite number"),
    (['--voltage', 'hip=1', '--duration', '1', '--rate', 'fast'], 2, "'fast' is not a number"),
    (['--voltage', 'hip=1', '--duration', '1', '--bogus'], 2, 'unrecognized arguments: --bogus'),
    (['--voltage', 'hip=ten', '--duration', '1'], 2, "--voltage hip: 'ten' is not a number"),
    (['--voltage', 'elbow=1', '--duration', '1'], 2, "unknown joint 'elbow'"),
    (['--voltage', 'hip=1', '--duration', '1', '--set', 'hip.mas=2'], 2,
     '--set hip.mas: unknown parameter (did you mean hip.mass'),
    (['--voltage', 'hip=1', '--duration', '1', '--set', 'hip.mas:=2'], 2,
     '--set hip.mas: unknown parameter (did you mean hip.mass'),
    (['--voltage', 'hip=1', '--duration', '1', '--set', 'hip.mass=-2'], 2,
     "parameter 'hip.mass' = -2"),
    (['--voltage', 'hip=1', '--duration', '1', '--set', 'limits_enabled=maybe'], 2,
     "'limits_enabled' = 'maybe': must be a boolean"),
    (['--voltage', 'hip=1', '--duration', '1', '--set', 'gravity'], 2,
     "--set expects NAME=VALUE or NAME:=VALUE, got 'gravity'"),
    (['--params', 'missing.yaml', '--voltage', 'hip=1', '--duration', '1'], 2,
     'cannot read params file missing.yaml'),
    (['--params', bad_yaml, '--voltage', 'hip=1', '--duration', '1'], 2, 'is not valid YAML'),
    (['--profile', bad_profile, '--duration', '1'], 2,
     "line 3 column 'knee': 'NaN' is not finite"),
    (['--voltage', 'hip=1', '--duration', '1', '--output', '/no/such/dir/out.csv'], 2,
     'folder /no/such/dir does not exist'),
    (['--voltage', 'hip=1', '--duration', '1', '--plot', '/'], 2, '/: is a directory'),
    (['--voltage', 'hip=1', '--duration', '1e4', '--rate', '1e4'], 2,
     'gives 100000001 samples, more than 2000000; lower --rate'),
    (['--voltage', 'hip=1', '--duration', '0.01', '--output', '/dev/full'], 1,
     '/dev/full: No space left on device'),
])
def test_bad_input_is_one_line_on_stderr_and_a_nonzero_exit(tmp_path, capsys, argv, code,
                                                              message):
    argv = [arg(tmp_path) if callable(arg) else arg for arg in argv]
    got, stdout, stderr = run(capsys, *argv)
    assert got == code
    assert stderr.count('\n') == 1 and stderr.startswith('llrr-simulate: error: ')
    assert message in stderr
    assert 'Traceback' not in stderr + stdout


def test_the_installed_script_runs(tmp_path):
    done = subprocess.run(
        [script('llrr-simulate'), '--params', *FIG5, '--voltage', 'hip=10',
         '--duration', '0.01', '--rate', '1000'],
        capture_output=True, text=True, timeout=120, check=False)
    assert (done.returncode, done.stderr) == (0, '')
    header, table = read_csv(done.stdout)
    assert header == list(CSV_COLUMNS) and table.shape == (11, 13)
