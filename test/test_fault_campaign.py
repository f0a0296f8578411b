"""Fault campaigns (``llrr faults``, ``trials/campaign*.py``) and single-fault safety.

The single-fault test (issue 23 part 4) runs every fault of ``config/faults/checklist.yaml``
once, on the knee CPM with the small patient at the checklist's first onset (the full
checklist, both exercises, three patients and two onsets, is the campaign's: docs/safety.md),
and checks each against the bars; where the robot cannot meet a bar, the report must say so.
"""

from __future__ import annotations

import dataclasses
import json
import math
import shlex
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip('distributed')

from llrr_sim import loader  # noqa: E402
from llrr_sim.cli.main import main as llrr  # noqa: E402
from llrr_sim.control.closed_loop import run_exercise  # noqa: E402
from llrr_sim.control.safety import soft_range  # noqa: E402
from llrr_sim.exercise.cli import main as exercise_main  # noqa: E402
from llrr_sim.faults.spec import KIND_NAMES, parse_fault  # noqa: E402
from llrr_sim.model.packing import COULOMB, GEAR, KM, VISCOUS  # noqa: E402
from llrr_sim.trials import campaign as cp  # noqa: E402
from llrr_sim.trials.campaign_report import write_report  # noqa: E402
from llrr_sim.trials.engine import run_study  # noqa: E402
from llrr_sim.trials.store import read_results  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CHECKLIST = ROOT / 'config/faults/checklist.yaml'
EXERCISE, PATIENT = 'cpm_knee', 'patient_small'


@pytest.fixture(scope='module')
def checklist() -> cp.Campaign:
    return cp.load_campaign(CHECKLIST)


@pytest.fixture(scope='module')
def single_faults(checklist: cp.Campaign, tmp_path_factory: pytest.TempPathFactory
                  ) -> tuple[Path, dict[str, dict]]:
    """Every checklist fault once (knee CPM, small patient, first onset), stored and reported."""
    onset = checklist.onsets[0]
    inputs = {'exercise': np.array([EXERCISE] * len(checklist.labels), dtype=object),
              'patient': np.array([PATIENT] * len(checklist.labels), dtype=object),
              'fault': np.array(checklist.labels, dtype=object),
              'onset': np.full(len(checklist.labels), onset)}
    rows = cp.run_chunk(checklist, inputs)
    folder = tmp_path_factory.mktemp('single') / 'results'
    store = cp.open_store(folder, checklist)
    runs = np.arange(len(rows), dtype=np.int64)
    store.write(0, cp.chunk_table(checklist, runs, runs, inputs, rows))
    write_report(folder, folder / 'report', animations=0)  # GIFs: their own test
    return folder, dict(zip(checklist.labels, rows, strict=True))


def test_the_checklist_covers_every_fault_kind_exercise_and_patient(checklist):
    assert set(KIND_NAMES) <= {f.kind for f in checklist.faults}
    assert {p.stem for p in checklist.exercises} == {'cpm_knee', 'cpm_hip_knee'}
    assert {p.stem for p in checklist.patients} == {'patient_small', 'patient_median',
                                                     'patient_large'}
    inputs = checklist.inputs(checklist.unit_design())
    cases = set(zip(*(inputs[name] for name in cp.DESIGN), strict=True))
    assert len(cases) == checklist.total_runs == (2 * 3 * len(checklist.faults)
                                                  * len(checklist.onsets))


#: The checklist's faults that do not meet the bars in the test's case (knee CPM, small
#: patient, onset 4.5 s), with the outcome the report gives and why (docs/safety.md, "The
#: checklist's results"). A fault that starts or stops meeting them fails the test: this
#: list and the docs then change with it.
NOT_MET = {
    # The robot cannot: the motor's torque is gone and Table 2 has no brake.
    'driver_stuck knee': 'hazard, no brake',
    'supply_sag': 'hazard, no brake',
    'power_loss': 'hazard, no brake',
    # Seen 4 ms after its onset (unexpected_torque), but beyond the knee motor's reach: the
    # hold needs 36 N m (gravity 10.7, the passive moment 5.3, the push 20) of its 30.4 N m
    # at stall, saturates, and the push takes the knee 18 deg.
    'voluntary_push knee': 'hazard, beyond the motor',
}


def test_every_single_fault_meets_the_bars_or_the_report_says_it_is_not_met(
        single_faults, checklist):
    folder, rows = single_faults
    report = json.loads((folder / 'report' / 'report.json').read_text())
    said = {(item['kind'], item['outcome']): item['sentence'] for item in report['cannot_meet']}
    text = (folder / 'report' / 'report.md').read_text()
    bars = checklist.bars
    missed = {}
    for label, row in rows.items():
        assert row['refused'] == '', f'{label}: refused ({row["refused"]})'
        # The bars, from the row's measures (not from its outcome).
        broken = (row['hard_stop_hit'] or row['beyond_soft'] > bars.soft_range
                  or row['speed_ratio'] > 1 + bars.over_cap
                  or row['interaction_ratio'] > 1 + bars.over_cap or row['drop'] > bars.drop)
        late = row['needs_detection'] and not row['action_latency'] <= bars.detection
        if broken or late:
            missed[label] = row['outcome']
            sentence = said[(row['kind'], row['outcome'])]
            assert sentence in text, label
            assert ('cannot meet' if row['outcome'] in ('hazard, no brake',
                                                        'hazard, beyond the motor')
                    else 'not met') in sentence, label
        else:
            assert row['outcome'] in ('safe, detected', 'safe, undetected'), label
    assert missed == NOT_MET


#: Of :data:`NOT_MET`, the faults that would lead to a hazard and are not detected within
#: 100 ms of their first action: none (the obstruction, which the knee reaches 2.7 s after
#: its onset, is seen 25 ms after it first pushes).
DETECTED_LATE: set[str] = set()


def test_a_fault_that_would_lead_to_a_hazard_is_detected_within_100_ms(single_faults):
    _, rows = single_faults
    needing = {label: row for label, row in rows.items() if row['needs_detection']}
    assert {'power_loss', 'open_circuit hip', 'states_lost', 'obstruction knee'} <= set(needing)
    late = {label for label, row in needing.items()
            if not (row['detected'] and 0.0 <= row['action_latency'] <= 0.1 + 1e-9)}
    assert late == DETECTED_LATE


def test_the_obstruction_acts_when_the_knee_reaches_it_and_is_seen_within_100_ms(
        single_faults, checklist):
    folder, rows = single_faults
    row = rows['obstruction knee']
    fault = checklist.fault('obstruction knee', checklist.onsets[0])
    angle = fault.describe()['angle']
    # Independently of the kernels: the spring pushes from the first period that starts
    # with the knee beyond its angle (the log's rows are the periods' starts).
    settings = checklist.settings(EXERCISE, PATIENT)
    run = run_exercise(settings.plant.params, settings.control,
                       settings.plant.integration_step, faults=(fault,))
    beyond = (run.time >= fault.onset - 1e-9) & (run.position[:, 1] > angle)
    contact = float(run.time[np.argmax(beyond)])
    assert beyond.any() and row['acted_after'] == pytest.approx(contact - fault.onset,
                                                                abs=1e-12)
    assert row['acted_after'] > 2.0                    # the knee gets there seconds later
    assert 0.0 <= row['action_latency'] < 0.1          # the bar's latency: from contact
    assert row['latency'] == pytest.approx(row['acted_after'] + row['action_latency'])
    assert row['detected_by'] == 'unexpected_torque' and row['outcome'] == 'safe, detected'
    # The report gives both: from the onset and from the first action.
    summary = json.loads((folder / 'report' / 'report.json').read_text())['latencies']
    obstruction = summary['obstruction']
    assert obstruction['max_ms'] == pytest.approx(1000.0 * row['latency'])
    assert obstruction['action_max_ms'] == pytest.approx(1000.0 * row['action_latency'])


def test_an_obstruction_beyond_the_exercises_range_never_acts(checklist):
    # The knee CPM goes from 90 to 15 deg of flexion (q2 -90 to -15 deg): a rail at the
    # straight knee (q2 = 0) is never met, so the run is the fault-free one.
    far = parse_fault({'kind': 'obstruction', 'joint': 'knee', 'onset': 0.0, 'angle': 0.0,
                       'stiffness': 2000.0, 'side': 1})
    campaign = dataclasses.replace(checklist, faults=(far,), labels=('obstruction knee',))
    onset = checklist.onsets[0]
    row = cp.run_case(campaign, EXERCISE, PATIENT, 'obstruction knee', onset)
    settings = checklist.settings(EXERCISE, PATIENT)
    run = run_exercise(settings.plant.params, settings.control,
                       settings.plant.integration_step, faults=(far.shifted(onset),))
    assert np.max(run.position[:, 1]) < 0.0
    assert math.isnan(run.fault_acted) and math.isnan(row['acted_after'])
    assert math.isnan(row['action_latency']) and not row['detected']
    assert row['outcome'] == 'safe, undetected' and row['unguarded_hazards'] == ''


def test_power_loss_drops_the_leg_without_a_brake_and_not_with_one(single_faults, checklist):
    _, rows = single_faults
    bare, braked = rows['power_loss'], rows['power_loss #2']
    assert bare['no_brake'] and not braked['no_brake']
    assert bare['drop'] > math.radians(5.0) and 'drop' in bare['hazards']
    # Independently: with the hip at -60 deg and the knee near -90 deg the shank hangs at
    # hip + knee = -150 deg, 60 deg short of hanging (-90): it falls with the knee angle
    # rising, the thigh with the hip angle falling. The drop is the larger fall.
    settings = checklist.settings(EXERCISE, PATIENT)
    fault = checklist.fault('power_loss', checklist.onsets[0])
    run = run_exercise(settings.plant.params, settings.control,
                       settings.plant.integration_step, faults=(fault,))
    after = run.position[run.time >= run.fault.time - 1e-9]
    hip_fall, knee_fall = after[0, 0] - after[:, 0].min(), after[:, 1].max() - after[0, 1]
    assert bare['drop'] == pytest.approx(max(hip_fall, knee_fall), abs=1e-12)
    assert braked['drop'] < math.radians(5.0) and not braked['hazard']
    assert bare['final_state'] == 'at rest' and bare['stop_category'] == 2
    assert braked['detected_by'] == 'implausible_current' and braked['latency'] == 0.0


def _stall_torque(joint: str) -> float:
    # Table 2's motor at stall on the supply, from config/llrr.yaml, independently of the
    # packed tables: k_t Kg eta U / R, the gear lossless (eta 1) as the model has it.
    plant = yaml.safe_load((ROOT / 'config/llrr.yaml').read_text())['/**/llrr_plant'][
        'ros__parameters']
    motor = plant[joint]
    return (motor['torque_constant'] * motor['gear_ratio'] * 1.0 * plant['supply_voltage']
            / motor['resistance'])


def test_a_push_the_knee_motor_cannot_hold_is_beyond_the_motor_and_said_so(single_faults,
                                                                          checklist):
    folder, rows = single_faults
    row = rows['voluntary_push knee']
    stall = _stall_torque('knee')
    assert stall == pytest.approx(30.4)
    assert row['outcome'] == 'hazard, beyond the motor' and row['beyond_motor'] == 'knee'
    assert row['torque_available'] == pytest.approx(stall, rel=1e-12)
    # Holding needs the push (20 N m) and the knee's gravity, less the passive moment: more
    # than the motor gives, and the run shows why: the knee's voltage sat at the supply
    # through the 11 ms (5 L / R) before the bar broke.
    assert stall < row['torque_needed'] < 20.0 + stall
    settings = checklist.settings(EXERCISE, PATIENT)
    fault = checklist.fault('voluntary_push knee', checklist.onsets[0])
    run = run_exercise(settings.plant.params, settings.control,
                       settings.plant.integration_step, faults=(fault,))
    breach = int(np.searchsorted(run.time, fault.onset + row['hazard_after'] - 1e-9))
    knee = settings.plant.params.joints[1]
    window = math.ceil(5 * knee.inductance / knee.resistance / 1e-3)
    assert np.all(np.abs(run.voltage[breach - window:breach + 1, 1])
                  == settings.plant.params.supply_voltage)
    sentence = next(item['sentence'] for item in json.loads(
        (folder / 'report' / 'report.json').read_text())['cannot_meet']
        if item['kind'] == 'voluntary_push')
    assert 'the robot cannot meet it' in sentence and 'at the knee' in sentence
    assert f"needs {row['torque_needed']:.1f} N m of the knee motor" in sentence
    assert f'gives {stall:.1f} N m at stall' in sentence


def test_a_push_the_knee_motor_holds_but_not_within_the_bar_is_the_controllers(checklist):
    # 8 N m at the same moment needs 24 N m of the knee (gravity and passive moment 16):
    # within its 30.4; the hold's spring yields to it (1.8 deg), beyond a drop bar of 1 deg.
    push = parse_fault({'kind': 'voluntary_push', 'joint': 'knee', 'onset': 0.0, 'end': 1.0,
                        'torque': 8.0})
    campaign = dataclasses.replace(checklist, faults=(push,), labels=('push',),
                                   bars=cp.Bars(drop=math.radians(1.0)))
    row = cp.run_case(campaign, EXERCISE, PATIENT, 'push', checklist.onsets[0])
    settings = checklist.settings(EXERCISE, PATIENT)
    run = run_exercise(settings.plant.params, settings.control,
                       settings.plant.integration_step,
                       faults=(push.shifted(checklist.onsets[0]),))
    assert np.max(np.abs(run.voltage[:, 1])) < settings.plant.params.supply_voltage
    assert row['hazards'] == 'drop' and row['outcome'] == 'hazard'
    assert row['beyond_motor'] == '' and math.isnan(row['torque_needed'])


def test_the_interaction_torque_of_a_held_push_is_the_push():
    # The bare robot (no patient, hence no passive moments) at rest in the knee CPM's end
    # hold, pushed with T: the joint's torque balance at rest makes the motor's torque
    # beyond gravity -T, within the static friction either way (the push held, not stopped:
    # the unexpected-torque rule out of the way).
    settings = loader.load([ROOT / 'config/llrr.yaml', ROOT / 'config/cpm_knee.yaml'],
                           [('exercise.repetitions', 1),
                            ('safety.max_unexpected_torque', [1000.0, 1000.0, 1000.0])])
    push = 10.0
    fault = parse_fault({'kind': 'voluntary_push', 'joint': 'knee', 'onset': 8.6, 'end': 9.4,
                         'torque': push})
    run = run_exercise(settings.plant.params, settings.control,
                       settings.plant.integration_step, faults=(fault,))
    assert run.events == []
    joints, table = cp.pack(settings.plant.params)
    torque = cp.interaction_torques(run.position, run.velocity, run.current, joints, table,
                                    settings.control.controller.friction_velocity)
    still = (run.time > 8.9) & (run.time < fault.end) & (np.abs(run.velocity[:, 1]) < 1e-3)
    assert still.sum() > 100
    knee = settings.plant.params.joints[1]
    np.testing.assert_allclose(torque[still, 1], -push, atol=knee.static_friction)


def _bits(values: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(values).view(np.int64)


def test_the_measures_compiled_pass_gives_numpys_numbers_bit_for_bit(checklist):
    # The compiled per-row pass (G(q), the interaction torque, each bar's worst joint, the
    # drop) stands in for numpy's formulas over the joints, for speed: the campaign's rows
    # must not move by a bit (signed zeros included).
    settings = checklist.settings(EXERCISE, PATIENT)
    plant, control = settings.plant.params, settings.control
    run = run_exercise(plant, control, settings.plant.integration_step,
                       faults=(checklist.fault('clonus knee', 4.5),))
    q, qd, current = run.position, run.velocity, run.current
    joints, table = cp.pack(plant)
    hard = np.array([(j.position_min, j.position_max) for j in plant.joints])
    soft = soft_range(plant, control.safety)
    caps = np.array(control.safety.max_interaction_torque)
    ramp = control.controller.friction_velocity
    gravity, torque, series = cp._row_series(q, qd, current, joints, table, ramp, hard, soft,
                                             caps)
    friction = (np.clip(qd / ramp, -1.0, 1.0) * joints[:, COULOMB]
                + joints[:, VISCOUS] * qd)
    expected = joints[:, GEAR] * joints[:, KM] * current - cp.gravity_rows(q, joints, table) \
        - friction
    assert np.array_equal(_bits(torque), _bits(expected))
    per_row = (np.max(np.maximum(hard[:, 0] - q, q - hard[:, 1]), axis=1),
               np.max(np.maximum(soft[:, 0] - q, q - soft[:, 1]), axis=1),
               np.max(np.abs(qd), axis=1), np.max(np.abs(expected) / caps, axis=1))
    for got, want in zip(series, per_row, strict=True):
        assert np.array_equal(_bits(got), _bits(want))
    start = len(q) // 3
    for base, pull in ((run.reference[start:], -np.sign(gravity[start:])),   # along the path
                       (q[start:start + 1], -np.sign(gravity[start:start + 1]))):  # stopped
        drop = np.zeros(len(q))
        drop[start:] = np.max((q[start:] - base) * pull, axis=1)
        assert np.array_equal(_bits(cp._drops(q, start, base, pull)), _bits(drop))


def test_the_unguarded_run_has_no_monitor(checklist):
    settings = checklist.settings(EXERCISE, PATIENT)
    fault = checklist.fault('states_lost', 4.5)
    run = run_exercise(settings.plant.params, cp.unguarded(settings.control),
                       settings.plant.integration_step, faults=(fault,))
    assert run.events == [] and run.fault is None


def test_the_replay_command_runs_the_same_case_alone(single_faults, checklist, tmp_path):
    folder, rows = single_faults
    frame = read_results(folder)
    row = frame[frame['fault'] == 'encoder_frozen knee'].iloc[0]
    words = shlex.split(cp.replay_command(checklist, row))
    assert words[0] == 'llrr-exercise'
    out = tmp_path / 'replay.json'
    assert exercise_main([*words[1:], '--report', str(out)]) == 4  # a safety fault
    events = json.loads(out.read_text())['safety_events']
    first = next(e for e in events if e['time'] >= row['onset'] - 1e-9)
    assert first['kind'] == row['detected_by']
    assert first['time'] - row['onset'] == pytest.approx(row['latency'], abs=1e-9)


def test_the_worst_run_asked_for_is_animated_and_linked(single_faults, checklist, tmp_path,
                                                        capsys):
    from PIL import Image

    folder, _ = single_faults
    target = tmp_path / 'report'
    assert llrr(['faults', 'report', str(folder), '-o', str(target), '--animate', '1']) == 0
    assert capsys.readouterr().out.endswith(' and 1 GIF\n')
    data = json.loads((target / 'report.json').read_text())
    worst = [cell['worst'] for row in data['matrix'] for outcome, cell in row['cells'].items()
             if outcome != 'refused']
    animated = [entry for entry in worst if 'animation' in entry]
    assert len(animated) == 1
    entry = animated[0]
    assert entry['severity'] == max(w['severity'] for w in worst)  # the most severe started
    assert entry['animation'] == f"worst_1_run_{entry['run']}.gif"
    assert f"![run {entry['run']}, animated]({entry['animation']})" in (
        target / 'report.md').read_text()
    # The run's length decides the frames: at most 5 s of GIF at 10 fps (sped up to fit).
    settings = checklist.settings(entry['exercise'], entry['patient'])
    run = run_exercise(settings.plant.params, settings.control,
                       settings.plant.integration_step,
                       faults=(checklist.fault(entry['fault'], entry['onset']),))
    duration = float(run.time[-1] - run.time[0])
    with Image.open(target / entry['animation']) as gif:
        assert gif.n_frames == (51 if duration >= 5.0 else math.floor(10 * duration) + 1)
        assert gif.info['duration'] == 100  # ms per frame


def test_a_campaign_runs_on_the_engine_and_resumes(checklist, tmp_path):
    small = dataclasses.replace(checklist, exercises=checklist.exercises[:1],
                                patients=checklist.patients[:1],
                                faults=checklist.faults[:2], labels=checklist.labels[:2],
                                onsets=checklist.onsets[:1], runs=2, chunk_size=1,
                                bases=checklist.bases[:1])
    folder = tmp_path / 'results'
    first = run_study(small, folder, workers=1, job=cp.CAMPAIGN_JOB)
    assert (first.runs, first.ran, first.skipped) == (2, 2, 0)
    again = run_study(small, folder, workers=1, job=cp.CAMPAIGN_JOB)
    assert (again.ran, again.skipped) == (0, 2)
    frame = read_results(folder)
    direct = cp.run_case(small, EXERCISE, PATIENT, small.labels[1], small.onsets[0])
    stored = frame.iloc[1]
    assert stored['fault'] == small.labels[1]
    for name in ('outcome', 'detected_by', 'hazards', 'final_state'):
        assert stored[name] == direct[name]
    assert stored['drop'] == direct['drop'] and stored['peak_speed'] == direct['peak_speed']


@pytest.mark.parametrize(('text', 'key'), [
    ('exercises: [../cpm_knee.yaml]\npatients: [../patient_small.yaml]\nonsets: [1]\n'
     'faults: [{kind: clonus, joint: knee, amplitude: 1}]\nextra: 1\n', 'extra'),
    ('exercises: [../cpm_knee.yaml]\npatients: [../patient_small.yaml]\nonsets: [1]\n'
     'faults: [{kind: clonus, joint: knee, amplitude: 1, onset: 2}]\n', 'faults[0]'),
    ('exercises: [../cpm_knee.yaml]\npatients: [../patient_small.yaml]\nonsets: [1]\n'
     'faults: [{kind: clonnus, joint: knee}]\n', 'faults[0].kind'),
    ('exercises: [../missing.yaml]\npatients: [../patient_small.yaml]\nonsets: [1]\n'
     'faults: [{kind: states_lost}]\n', 'exercises'),
    ('exercises: [../cpm_knee.yaml]\npatients: [../patient_small.yaml]\nonsets: [1]\n'
     'faults: [{kind: states_lost}]\nbars: {dropp: 3 deg}\n', 'bars.dropp'),
])
def test_a_wrong_campaign_is_one_line_naming_the_key(text, key, tmp_path):
    folder = tmp_path / 'faults'
    folder.mkdir()
    for name in ('cpm_knee.yaml', 'patient_small.yaml', 'llrr.yaml'):
        (tmp_path / name).write_text((ROOT / 'config' / name).read_text())
    path = folder / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(cp.CampaignError) as error:
        cp.load_campaign(path)
    message = str(error.value)
    assert '\n' not in message and f': {key}' in message


def test_llrr_faults_has_a_real_help_and_refuses_bad_input_in_one_line(tmp_path, capsys):
    with pytest.raises(SystemExit) as done:
        llrr(['faults', '--help'])
    assert done.value.code == 0
    shown = capsys.readouterr().out
    assert 'llrr faults CAMPAIGN.yaml -o DIR' in shown and 'report' in shown
    assert llrr(['faults', str(tmp_path / 'none.yaml'), '-o', str(tmp_path / 'r')]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith('llrr faults: error:') and '\n' not in err
    assert llrr(['faults', 'report', str(tmp_path), '-o', str(tmp_path / 'r')]) == 2
    assert '\n' not in capsys.readouterr().err.strip()


def test_the_exercise_plot_shades_each_fault_window(checklist):
    from llrr_sim.exercise.output import figure

    settings = checklist.settings(EXERCISE, PATIENT)
    fault = checklist.fault('voluntary_push knee', 11.0)   # 11.0 to 12.0 s
    run = run_exercise(settings.plant.params, settings.control,
                       settings.plant.integration_step, faults=(fault,))
    fig = figure(run, 'shaded', settings.plant.params, settings.control.safety, (fault,))
    for ax in fig.axes[:6]:
        spans = [p.get_x() for p in ax.patches], [p.get_x() + p.get_width() for p in ax.patches]
        assert spans == ([fault.onset], [fault.end])
