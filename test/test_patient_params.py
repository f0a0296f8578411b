"""The patient layer without the integrator: the anthropometric table, the passive moments
against the published formula, their signs, validation, and the ``llrr patient`` report."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest
from patient_helpers import riener_edrich_moments, riener_edrich_torque

from llrr_sim.cli.main import main as llrr
from llrr_sim.model.errors import ParameterError
from llrr_sim.model.params import PlantParams
from llrr_sim.model.simulator import passive_torque
from llrr_sim.patient.demand import hold_torque, stall_torque
from llrr_sim.patient.elastic import elastic_torque
from llrr_sim.patient.params import PatientParams, apply, body_segments, effective_plant

# [hip, knee, ankle] in rad (paper frames): standing, seated, flexed, both ends of each range.
POSTURES = np.radians([
    (-90.0, 0.0, 90.0), (0.0, -90.0, 90.0), (-45.0, -45.0, 70.0), (20.0, -120.0, 105.0),
    (-110.0, 5.0, 40.0), (30.0, -135.0, 110.0), (-60.0, -10.0, 100.0),
])


def test_passive_moments_equal_the_published_formula_by_hand() -> None:
    plant = effective_plant({'patient.enabled': True, 'patient.damping.hip': 0.0})
    for q in POSTURES:
        expected = riener_edrich_torque(q)
        np.testing.assert_allclose(elastic_torque(q), expected, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(passive_torque(plant, q, np.zeros(3)), expected, rtol=1e-12,
                                   atol=1e-12)
    # One posture worked through in full: seated (hip flexion 90, knee flexion 90, foot at
    # right angles: ankle plantarflexion 0).
    m_hip, m_knee, m_ankle = riener_edrich_moments(90.0, 90.0, 0.0)
    assert m_hip == pytest.approx(math.exp(1.4655 - 0.306 - 6.75)
                                  - math.exp(1.3403 - 2.034 + 2.745) + 8.072, abs=1e-12)
    np.testing.assert_allclose(elastic_torque(np.radians((0.0, -90.0, 90.0))),
                               (m_hip, -m_knee, -m_ankle), rtol=1e-12)


def test_knee_moment_at_hyperextension_is_plausible_with_0150() -> None:
    """At the knee's hyperextension stop (q2 = +5 deg) the moment is some 20 N m; with the
    1.50 transcription it would be 16 kN m."""
    torque = elastic_torque(np.radians((-90.0, 5.0, 90.0)))[1]
    assert -30.0 < torque < -15.0


@pytest.mark.parametrize('joint', [0, 1, 2], ids=['hip', 'knee', 'ankle'])
def test_passive_moments_push_back_from_the_ends_of_the_range(joint: int) -> None:
    """At each end of a joint's range the elastic torque points back into it, whatever the
    other joints do within their ranges; except that the model puts the hip's neutral beyond
    120 deg of flexion once the knee folds past about 129 deg (slack hamstrings), so the
    hip's upper end is tested with knee flexion up to 120 deg."""
    plant = PlantParams()
    low = [j.position_min for j in plant.joints]
    high = [j.position_max for j in plant.joints]
    if joint == 0:
        low[1] = math.radians(-120.0)
    rng = np.random.default_rng(joint)
    for _ in range(50):
        q = rng.uniform(low, high)
        q[joint] = low[joint]
        assert elastic_torque(q)[joint] > 0.0, q
        q[joint] = high[joint]
        assert elastic_torque(q)[joint] < 0.0, q


def test_segments_follow_de_leva_for_the_reference_subjects() -> None:
    """De Leva's mean subjects (1.741 m, 73.0 kg male; 1.735 m, 61.9 kg female) get exactly
    the table's lengths, and masses are the table's fractions."""
    male = body_segments(PatientParams(sex='male', height=1.741, body_mass=73.0))
    assert [round(s.length, 10) for s in male] == [0.4222, 0.4403, 0.2581]
    assert male[0].mass == pytest.approx(0.1416 * 73.0)
    assert male[0].com_distance == pytest.approx(0.4095 * 0.4222)
    assert male[0].inertia == pytest.approx(0.1416 * 73.0 * (0.329 * 0.4222) ** 2)
    female = body_segments(PatientParams(sex='female', height=1.735, body_mass=61.9))
    assert [round(s.length, 10) for s in female] == [0.3685, 0.4386, 0.2283]
    assert female[1].mass == pytest.approx(0.0481 * 61.9)
    measured = body_segments(PatientParams(thigh_length=0.45, shank_length=0.41))
    assert (measured[0].length, measured[1].length) == (0.45, 0.41)


def test_composite_link_adds_mass_and_keeps_the_moment_of_the_parts() -> None:
    patient = PatientParams(enabled=True)
    plant = apply(PlantParams(), patient)
    thigh = body_segments(patient)[0]
    assert plant.hip.length == thigh.length
    assert plant.hip.mass == pytest.approx(3.2 + thigh.mass)
    robot_com = 0.2 * thigh.length / 0.4
    assert plant.hip.mass * plant.hip.com_distance == pytest.approx(
        3.2 * robot_com + thigh.mass * thigh.com_distance)
    assert plant.ankle.length == 0.33  # the foot plate is not adjusted


@pytest.mark.parametrize(('name', 'value', 'message'), [
    ('patient.height', 1.1, 'within [1.2, 2.2] m'),
    ('patient.height', 2.3, 'within [1.2, 2.2] m'),
    ('patient.body_mass', 29.0, 'within [30.0, 200.0] kg'),
    ('patient.body_mass', 250, 'within [30.0, 200.0] kg'),
    ('patient.sex', 'other', 'must be one of female, male'),
    ('patient.thigh_length', 0.1, 'must be 0 or within [0.25, 0.65] m'),
    ('patient.spasticity.knee_extensors', 2.5, 'must be a MAS grade'),
    ('patient.enabled', 'yes', 'must be a boolean (true or false)'),
    ('patient.damping.knee', -1.0, 'within [0.0, 20.0]'),
    ('patient.height', 'tall', 'must be a number'),
])
def test_out_of_range_values_are_refused_in_one_line(name: str, value: object,
                                                     message: str) -> None:
    with pytest.raises(ParameterError, match=re.escape(message)) as error:
        effective_plant({'patient.enabled': True, name: value})
    assert name in str(error.value) and '\n' not in str(error.value)


def test_patient_needs_the_hard_stops() -> None:
    with pytest.raises(ParameterError, match="'limits_enabled'.*patient.enabled"):
        effective_plant({'patient.enabled': True, 'limits_enabled': False})


def test_holding_the_stretched_empty_robot_needs_the_papers_28_nm() -> None:
    """docs/model.md: 28.3 N m at the hip holds Table 2's straight horizontal leg (q = 0):
    g times the sum of mass times lever arm."""
    torque = hold_torque(PlantParams(), np.zeros(3))
    lever = 3.2 * 0.2 + 3.1 * (0.4 + 0.24) + 0.25 * (0.4 + 0.48 + 0.165)
    assert torque[0] == pytest.approx(9.81 * lever, rel=1e-12)
    np.testing.assert_allclose(stall_torque(PlantParams()), 19 * 0.08 * 24.0 / 1.2)


PATIENT_FILE = """
/**/llrr_plant:
  ros__parameters:
    patient: {height: 1.62, sex: female, body_mass: 55.0}
"""


def test_llrr_patient_report_json_and_plot(tmp_path, capsys) -> None:
    params, plot = tmp_path / 'patient.yaml', tmp_path / 'passive.png'
    params.write_text(PATIENT_FILE)
    assert llrr(['patient', '--params', str(params), '--posture', '0', '-1.5708', '1.5708',
                 '--json', '--plot', str(plot)]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report['patient']['height'] == 1.62 and not report['patient']['enabled_in_config']
    assert [s['segment'] for s in report['segments']] == ['thigh', 'shank', 'foot']
    assert report['segments'][0]['mass'] == pytest.approx(0.1478 * 55.0, abs=1e-4)
    assert report['passive']['anatomical_deg'] == [90.0, 90.0, 0.0]
    np.testing.assert_allclose(report['passive']['torque'],
                               riener_edrich_torque(np.array((0.0, -1.5708, 1.5708))),
                               atol=1e-3)
    assert {e['exercise'] for e in report['exercises']} == {'knee', 'knee_seated', 'hip_knee',
                                                            'ankle'}
    assert plot.stat().st_size > 10_000


def test_llrr_patient_reads_exercise_files(tmp_path, capsys) -> None:
    exercise = tmp_path / 'cpm_test.yaml'
    exercise.write_text('/**/llrr_controller:\n  ros__parameters:\n    exercise:\n'
                        '      start_posture: [-1.5708, -1.5708, 1.5708]\n'
                        '      end_posture: [-1.5708, -0.2618, 1.5708]\n'
                        '      max_speed: 0.5\n')
    assert llrr(['patient', '--exercise', str(exercise), '--json']) == 0
    [result] = json.loads(capsys.readouterr().out)['exercises']
    assert result['exercise'] == 'cpm_test' and result['max_speed'] == 0.5


@pytest.mark.parametrize(('text', 'message'), [
    ('/**/llrr_plant:\n  ros__parameters:\n    patient: {height: 3.0}\n', 'patient.height'),
    ('/**/llrr_plant: [1, 2\n', 'not valid YAML'),
])
def test_llrr_patient_bad_input_is_one_line(tmp_path, capsys, text, message) -> None:
    params = tmp_path / 'bad.yaml'
    params.write_text(text)
    assert llrr(['patient', '--params', str(params)]) == 2  # a wrong invocation
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and message in err


@pytest.mark.parametrize(('text', 'message'), [
    ('      max_speed: -0.5\n', "parameter 'exercise.max_speed' = -0.5: must be > 0"),
    ('', 'missing exercise.max_speed'),
])
def test_llrr_patient_checks_exercise_files_with_the_loaders_rules(tmp_path, capsys, text,
                                                                   message) -> None:
    exercise = tmp_path / 'cpm_bad.yaml'
    exercise.write_text('/**/llrr_controller:\n  ros__parameters:\n    exercise:\n'
                        '      start_posture: [-1.5708, -1.5708, 1.5708]\n'
                        '      end_posture: [-1.5708, -0.2618, 1.5708]\n' + text)
    assert llrr(['patient', '--exercise', str(exercise)]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and message in err


def test_a_patient_value_out_of_range_is_named_as_the_user_types_it() -> None:
    # The fields declare their whole flat names: the error of a patient built directly (a
    # study, a test) names the parameter as params files and --set spell it.
    with pytest.raises(ParameterError, match=r"parameter 'patient\.height' = 3\.0: must be "
                                             r'within \[1\.2, 2\.2\] m'):
        PatientParams(height=3.0)
