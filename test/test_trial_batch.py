"""Batched closed loop: a run from the batch is the same run done alone (no ROS).

The batch kernel (:func:`llrr_sim.control.batch.run_batch`) reduces each run to its metrics
online; here they are checked against the same run by ``run_exercise`` and by the
``llrr-exercise`` CLI, against numpy over the single run's log (an independent reduction),
and for independence from the batch's order, size and thread count.
"""

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from llrr_sim import loader
from llrr_sim.control.batch import ExerciseCase, outcome, run_batch
from llrr_sim.control.closed_loop import run_exercise, spasm
from llrr_sim.control.safety import MotionRefused
from llrr_sim.exercise import cli

ROOT = Path(__file__).resolve().parents[1]
KNEE = 1
ONE_CYCLE = ('exercise.repetitions', 1)
#: The small patient with a spastic knee (MAS 3 both ways: resists above 0.33 rad/s).
SPASTIC = [('patient.spasticity.knee_flexors', 3.0), ('patient.spasticity.knee_extensors', 3.0)]
SPASTIC_FILES = ['config/llrr.yaml', 'config/cpm_knee.yaml', 'config/patient_small.yaml']


def _case(files, overrides, step=None, disturbance=None):
    settings = loader.load([ROOT / f for f in files], [ONE_CYCLE, *overrides])
    return ExerciseCase(settings.plant.params, settings.control,
                        step or settings.plant.integration_step, disturbance)


def _cases():
    knee = ['config/llrr.yaml', 'config/cpm_knee.yaml']
    return {
        'knee 1 ms': _case(knee, [], 0.001),
        'spastic small patient 0.5 ms': _case(SPASTIC_FILES, SPASTIC, 0.0005),
        'spasm fault': _case(knee, [], 0.001, spasm(KNEE, 40.0, 7.0, 0.5)),
        'tight tracking bar': _case(['config/llrr.yaml', 'config/cpm_hip_knee.yaml'],
                                    [('safety.max_tracking_error', 0.0005)]),
        'refused (median patient, hip overloaded)':
            _case([*knee, 'config/patient_median.yaml'], []),
        'ankle 1 ms': _case(['config/llrr.yaml', 'config/cpm_ankle.yaml'], [], 0.001),
    }


@pytest.fixture(scope='module')
def cases():
    return _cases()


@pytest.fixture(scope='module')
def batch(cases):
    return dict(zip(cases, run_batch(list(cases.values())), strict=True))


@pytest.fixture(scope='module')
def alone(cases):
    runs = {}
    for name, case in cases.items():
        try:
            runs[name] = run_exercise(case.plant, case.control, case.integration_step,
                                      case.disturbance)
        except MotionRefused as refusal:
            runs[name] = refusal
    return runs


def _bits(result):
    """The outcome as text: equal text is equal bits (repr round-trips, NaN included)."""
    return repr(result)


def test_the_cases_cover_what_a_study_meets(cases, batch):
    steps = {case.integration_step for case in cases.values()}
    assert steps == {0.0005, 0.001}
    spastic = cases['spastic small patient 0.5 ms'].plant.passive
    assert spastic.enabled and np.max(spastic.spastic_gain) > 0.0
    # A 40 N m spasm passes the knee's 6 N m unexpected-torque limit first (2 ms after its
    # onset), then its 30 N m interaction-torque cap (15 ms).
    assert batch['spasm fault'].event_kinds[:2] == ('unexpected_torque', 'interaction_torque')
    assert batch['tight tracking bar'].event_kinds == ('tracking_error',)
    assert 'hip would need' in batch['refused (median patient, hip overloaded)'].refused
    completed = [name for name, result in batch.items() if result.completed]
    assert completed == ['knee 1 ms', 'spastic small patient 0.5 ms', 'ankle 1 ms']


def test_a_run_from_the_batch_is_the_run_alone_bit_for_bit(batch, alone):
    for name, result in batch.items():
        single = alone[name]
        if isinstance(single, MotionRefused):
            assert result.refused == str(single) and not result.completed
            assert math.isnan(result.rms_error[0]) and result.repetitions == 0
            continue
        assert result.refused == ''
        assert _bits(result) == _bits(outcome(single)), name


def test_online_metrics_equal_numpy_over_the_single_runs_log(batch, alone):
    # The kernel reduces each period as it goes; numpy reduces the logged rows afterwards.
    for name, result in batch.items():
        run = alone[name]
        if isinstance(run, MotionRefused):
            continue
        error = run.reference - run.position
        np.testing.assert_allclose(result.rms_error, np.sqrt(np.mean(error ** 2, axis=0)),
                                   rtol=1e-12, atol=1e-15)
        np.testing.assert_array_equal(result.max_error, np.max(np.abs(error), axis=0))
        np.testing.assert_array_equal(result.peak_current,
                                      np.max(np.abs(run.current), axis=0))
        mean_current = 0.5 * (run.current[1:] + run.current[:-1])
        energy = np.sum(run.voltage[:-1] * mean_current * np.diff(run.time)[:, None])
        assert result.supply_energy == pytest.approx(energy, rel=1e-12)
        np.testing.assert_array_equal(result.final_position, run.position[-1])
        assert result.duration == run.time[-1]
        assert result.event_kinds == tuple(e.kind for e in run.events)
        assert result.completed == run.completed
        assert result.repetitions == run.repetitions


def test_the_fault_ends_the_run_three_seconds_later_and_no_cycle_is_counted(batch, alone):
    result, run = batch['spasm fault'], alone['spasm fault']
    assert run.fault is not None and run.fault.kind == 'unexpected_torque'
    assert not result.completed and result.repetitions == 0
    assert result.duration == pytest.approx(run.fault.time + 3.0, abs=1e-3)


def test_batch_equals_the_llrr_exercise_report(tmp_path, batch):
    report, log = tmp_path / 'report.json', tmp_path / 'run.csv'
    sets = [arg for name, value in [ONE_CYCLE, *SPASTIC] for arg in ('--set', f'{name}={value}')]
    code = cli.main(['--params', *(str(ROOT / f) for f in SPASTIC_FILES), *sets,
                     '--set', 'integration_step=0.0005',
                     '--report', str(report), '--output', str(log)])
    assert code == 0
    data = json.loads(report.read_text())
    result = batch['spastic small patient 0.5 ms']
    for j, joint in enumerate(('hip', 'knee', 'ankle')):
        metrics = data['joints'][joint]
        assert metrics['rms_error'] == pytest.approx(result.rms_error[j], abs=1e-9)
        assert metrics['max_error'] == pytest.approx(result.max_error[j], abs=1e-9)
        assert metrics['peak_current'] == pytest.approx(result.peak_current[j], abs=1e-9)
    assert data['supply_energy'] == pytest.approx(result.supply_energy, abs=1e-9)
    assert data['completed'] is result.completed is True
    assert data['repetitions'] == result.repetitions == 1
    assert [event['kind'] for event in data['safety_events']] == list(result.event_kinds)
    assert data['duration'] == pytest.approx(result.duration, abs=1e-12)
    with log.open() as stream:
        last = list(csv.DictReader(stream))[-1]
    final = [float(last[f'{joint}_position']) for joint in ('hip', 'knee', 'ankle')]
    np.testing.assert_allclose(final, result.final_position, rtol=0.0, atol=1e-9)


def test_outcomes_do_not_depend_on_order_size_or_threads(cases, batch):
    names = list(cases)
    expected = [_bits(batch[name]) for name in names]
    backwards = run_batch([cases[name] for name in reversed(names)], threads=2)
    assert [_bits(result) for result in reversed(backwards)] == expected
    alone = run_batch([cases['spasm fault']], threads=0)
    assert _bits(alone[0]) == _bits(batch['spasm fault'])
    twice = run_batch([cases['ankle 1 ms'], cases['knee 1 ms'], cases['ankle 1 ms']])
    assert [_bits(result) for result in twice] == [_bits(batch['ankle 1 ms']),
                                                   _bits(batch['knee 1 ms']),
                                                   _bits(batch['ankle 1 ms'])]
    assert run_batch([]) == []


def test_a_batch_of_refusals_runs_nothing():
    case = _cases()['refused (median patient, hip overloaded)']
    (result,) = run_batch([case])
    assert result.refused and result.duration == 0.0 and result.event_kinds == ()


def test_negative_thread_count_is_refused():
    with pytest.raises(ValueError, match='threads'):
        run_batch([], threads=-1)
