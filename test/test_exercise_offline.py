"""Closed loop offline: the example exercises, spasms, refusals and the llrr-exercise CLI."""

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg

from llrr_sim import loader
from llrr_sim.control.closed_loop import Disturbance, run_exercise, spasm
from llrr_sim.exercise import cli, output
from llrr_sim.model.simulator import Simulator

ROOT = Path(__file__).resolve().parents[1]
KNEE_FILES = [str(ROOT / 'config/llrr.yaml'), str(ROOT / 'config/cpm_knee.yaml')]
EXAMPLES = ('cpm_knee', 'cpm_hip_knee', 'cpm_ankle')
KNEE = 1


def settings(example, *overrides):
    return loader.load([ROOT / 'config/llrr.yaml', ROOT / f'config/{example}.yaml'],
                                  list(overrides))


def run(example, disturbance=None, *overrides):
    s = settings(example, *overrides)
    return s, run_exercise(s.plant.params, s.control, s.plant.integration_step, disturbance)


@pytest.mark.parametrize('example', EXAMPLES)
def test_example_exercise_tracks_within_a_degree_and_stays_in_the_soft_range(example):
    s, result = run(example)
    plant = s.plant.params
    assert plant.gravity == (0.0, -9.81, 0.0) and plant.hip.static_friction > 0.0
    assert result.completed and result.repetitions == 3 and not result.events
    error = np.degrees(result.error)
    assert np.all(np.sqrt(np.mean(error ** 2, axis=0)) <= 1.0)
    assert np.all(np.max(np.abs(error), axis=0) <= 3.0)
    margin = s.control.safety.rom_margin
    for j, joint in enumerate(plant.joints):
        assert np.all(result.position[:, j] >= joint.position_min + margin)
        assert np.all(result.position[:, j] <= joint.position_max - margin)
    # The exercise really moved: each cycle reaches the end posture.
    end = np.array(s.control.exercise.end_posture)
    assert np.min(np.max(np.abs(result.position - end), axis=1)) < math.radians(0.5)


@pytest.mark.parametrize('example, pushed', [('cpm_knee', 0.0), ('cpm_hip_knee', 0.0),
                                             ('cpm_knee', 6.0)])
def test_the_closed_loop_integrates_the_plant_as_the_simulator_does(example, pushed):
    # The compiled loop carries the step's end rates and the held external torque from one
    # period to the next; a Simulator stepped period by period with the logged voltages (and
    # the same knee push from 1 s to 2 s) starts every call afresh.
    s = settings(example)
    step = s.plant.integration_step
    result = run_exercise(s.plant.params, s.control, step, spasm(KNEE, pushed, 1.0, 1.0),
                          duration=3.0)
    assert round(1.0 / (s.control.controller.control_rate * step)) == 1  # a step a period
    sim = Simulator(s.plant.params, step)
    worst = 0.0
    for k in range(len(result.time) - 1):
        torque = np.zeros(3)
        torque[KNEE] = pushed if 1.0 <= result.time[k] + 1e-9 * step < 2.0 else 0.0
        sim.advance(result.voltage[k], 1, torque)
        state = sim.sample()
        worst = max(worst, np.max(np.abs(state.position - result.position[k + 1])),
                    np.max(np.abs(state.current - result.current[k + 1])))
    assert np.ptp(result.position, axis=0).max() > 0.1  # it moved
    assert worst <= 1e-12


def test_feedforward_of_the_model_buys_accuracy():
    _, model = run('cpm_hip_knee')
    _, plain = run('cpm_hip_knee', None, ('controller.feedforward', 'none'))
    rms = [np.sqrt(np.mean(r.error ** 2, axis=0)) for r in (model, plain)]
    assert np.all(rms[0][:2] * 5.0 < rms[1][:2])


#: The torque rules out of the way, for the tracking-error path (a 40 N m spasm passes the
#: default 6 N m unexpected torque and 30 N m knee cap first: test_control_monitor.py has
#: those rules).
NO_TORQUE_RULES = (('safety.max_interaction_torque', [1000.0, 1000.0, 1000.0]),
                   ('safety.max_unexpected_torque', [1000.0, 1000.0, 1000.0]))


@pytest.mark.parametrize('torque', [-40.0, 40.0])
def test_strong_knee_spasm_latches_a_tracking_fault_and_the_leg_is_held_safely(torque):
    onset = 7.0  # mid-movement of the first cycle
    s, result = run('cpm_knee', spasm(KNEE, torque, onset, 0.5), *NO_TORQUE_RULES)
    fault = result.fault
    assert fault is not None and not result.completed
    assert (fault.kind, fault.joint) == ('tracking_error', 'knee')
    assert onset < fault.time <= onset + 0.2
    assert abs(fault.value) > s.control.safety.max_tracking_error
    # From the fault on the leg is held (docs/safety.md): the target trails it by at most
    # max_tracking_error, so once the spasm lets go the knee is returned at most that far;
    # the joints nobody pushed stay put; the leg comes to rest.
    after = result.time >= fault.time
    assert np.count_nonzero(after) > 1000
    band = s.control.safety.max_tracking_error
    assert np.all(np.abs(result.reference[after] - result.position[after]) <= band + 1e-12)
    released = result.position[result.time >= onset + 0.5, KNEE]
    assert np.max(np.abs(released - released[0])) <= band + math.radians(1.0)
    moved = np.max(np.abs(result.position[after] - result.position[after][0]), axis=0)
    assert moved[0] < math.radians(5.0) and moved[2] < math.radians(5.0)
    late = result.time > onset + 1.5
    assert np.max(np.abs(result.velocity[late])) < 1e-3


@pytest.mark.parametrize('example, torque, onset', [
    ('cpm_knee', 40.0, 4.0), ('cpm_knee', -40.0, 7.0), ('cpm_hip_knee', 40.0, 4.0),
    ('cpm_hip_knee', -40.0, 7.0), ('cpm_hip_knee', 25.0, 4.0)])
def test_after_a_knee_fault_the_joints_nobody_pushed_move_less_than_5_degrees(
        example, torque, onset):
    # The defect of stop 10: the hold followed a joint away from its nearer limit, and the
    # hip, pushed only through its coupling with the knee's spasm, drifted 7-11 deg (towards
    # mid-range, where the hold followed it: -60 to -40 deg seen live). The bar for
    # the leg after a fault is 5 deg; the hold's stiffness (hip kp 400 N m/rad) against the
    # coupling torque gives under 2.
    _, result = run(example, spasm(KNEE, torque, onset, 0.5))
    assert result.fault is not None and result.fault.joint == 'knee'
    after = result.time >= result.fault.time
    moved = np.max(np.abs(result.position[after] - result.position[after][0]), axis=0)
    assert moved[0] < math.radians(5.0) and moved[2] < math.radians(5.0), np.degrees(moved)


def test_spasm_the_controller_can_ride_out_does_not_stop_the_exercise():
    _, result = run('cpm_knee', spasm(KNEE, 5.0, 7.0, 0.3))
    assert result.completed and not result.events and result.fault is None
    assert np.max(np.abs(np.degrees(result.error))) <= 3.0


def test_disturbance_with_nan_is_rejected():
    with pytest.raises(ValueError, match='finite'):
        Disturbance(np.array([0.0, 1.0]), np.array([[0.0, 0.0, 0.0], [0.0, math.nan, 0.0]]))


def test_exercise_cli_writes_csv_report_and_plot(tmp_path, capsys):
    torques = tmp_path / 'torques.csv'
    torques.write_text('time,hip,knee,ankle\n0,0,0,0\n7.0,0,5,0\n7.3,0,0,0\n')
    out, report, plot = tmp_path / 'run.csv', tmp_path / 'report.json', tmp_path / 'run.png'
    code = cli.main(['--params', *KNEE_FILES, '--set', 'exercise.repetitions=1',
                     '--disturbance', str(torques),
                     '--output', str(out), '--report', str(report), '--plot', str(plot)])
    assert code == 0, capsys.readouterr().err
    with out.open() as stream:
        rows = list(csv.reader(stream))
    quantities = ('reference', 'position', 'velocity', 'voltage', 'current')
    assert rows[0] == ['time', *(f'{j}_{q}' for j in ('hip', 'knee', 'ankle') for q in quantities)]
    assert float(rows[2][0]) == pytest.approx(0.001)
    data = json.loads(report.read_text())
    assert data['completed'] is True and data['repetitions'] == 1
    assert data['safety_events'] == [] and data['supply_energy'] > 0.0
    for joint in ('hip', 'knee', 'ankle'):
        assert set(data['joints'][joint]) == {'rms_error', 'max_error', 'peak_current',
                                              'peak_voltage'}
    assert plot.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_exercise_plot_reads_in_both_angle_conventions_with_the_limits():
    example = settings('cpm_knee', ('exercise.repetitions', 1))
    plant, safety = example.plant.params, example.control.safety
    result = run_exercise(plant, example.control, example.plant.integration_step, None,
                          duration=0.5)
    figure = output.figure(result, 'title', plant, safety)
    knee = figure.axes[1]
    assert knee.get_ylabel() == 'knee q [deg]'
    (flexion,) = knee.child_axes  # the right axis: knee flexion = -q
    assert flexion.get_ylabel() == 'knee flexion [deg]'
    q_min, q_max = plant.knee.position_min, plant.knee.position_max
    margin = safety.rom_margin
    levels = sorted(round(line.get_ydata()[0], 9) for line in knee.lines[2:])
    assert levels == pytest.approx(np.degrees(sorted([q_min, q_min + margin, q_max - margin,
                                                      q_max])))
    FigureCanvasAgg(figure).draw()  # the right axes take their limits from the left ones
    pairs = [(0, 'hip flexion', 1.0, 90.0), (1, 'knee flexion', -1.0, 0.0),
             (2, 'ankle plantarflexion', -1.0, 90.0)]  # anatomical = sign q + offset (deg)
    for panel, name, sign, offset in pairs:
        left = figure.axes[panel]
        (right,) = left.child_axes
        assert right.get_ylabel() == f'{name} [deg]'
        np.testing.assert_allclose(sorted(right.get_ylim()),
                                   sorted(sign * np.array(left.get_ylim()) + offset))


def test_exercise_cli_refusal_and_bad_input_are_one_line(tmp_path, capsys):
    args = ['--params', *KNEE_FILES]
    report = tmp_path / 'report.json'
    code = cli.main([*args, '--set', 'exercise.end_posture=[-1.0,0.05,1.5]',
                     '--report', str(report)])
    err = capsys.readouterr().err
    assert code == cli.EXIT_REFUSED and not report.exists()
    assert err.count('\n') == 1 and 'exercise refused' in err and 'knee' in err
    code = cli.main([*args, '--set', 'controller.feedforwrd=none'])
    err = capsys.readouterr().err
    assert code == cli.EXIT_USAGE and 'did you mean controller.feedforward' in err
    assert err.count('\n') == 1
    code = cli.main([*args, '--duration', 'inf'])
    err = capsys.readouterr().err
    assert code == cli.EXIT_USAGE and 'inf must be a positive finite number' in err
    # A misspelt group: no controller name starts so, still the suggestion (issue 25, 10).
    code = cli.main([*args, '--set', 'controler.kp=[1.0, 1.0, 1.0]'])
    err = capsys.readouterr().err
    assert code == cli.EXIT_USAGE and 'did you mean controller.kp' in err
    assert cli.main(['--help']) == 0
    assert 'disturbance CSV' in capsys.readouterr().out


def test_exercise_cli_takes_the_ros_spelling_of_set(capsys):
    # The end posture beyond the knee's soft range is refused: the value took effect.
    code = cli.main(['--params', *KNEE_FILES, '--set', 'exercise.end_posture:=[-1.0,0.05,1.5]'])
    assert code == cli.EXIT_REFUSED and 'knee' in capsys.readouterr().err


def test_exercise_cli_reports_a_fault(tmp_path, capsys):
    torques = tmp_path / 'torques.csv'
    torques.write_text('time,hip,knee,ankle\n0,0,0,0\n7.0,0,-40,0\n7.5,0,0,0\n')
    report = tmp_path / 'report.json'
    code = cli.main(['--params', *KNEE_FILES, '--disturbance', str(torques),
                     '--report', str(report), '--set',
                     'safety.max_interaction_torque=[1000.0, 1000.0, 1000.0]', '--set',
                     'safety.max_unexpected_torque=[1000.0, 1000.0, 1000.0]'])
    assert code == cli.EXIT_FAULT
    assert 'safety fault: tracking_error on knee' in capsys.readouterr().err
    events = json.loads(report.read_text())['safety_events']
    assert events[0]['kind'] == 'tracking_error' and events[0]['joint'] == 'knee'
    assert 7.0 < events[0]['time'] <= 7.2
