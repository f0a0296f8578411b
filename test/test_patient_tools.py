"""The same ``patient.*`` names everywhere: the plant node's parameters and config, and
``llrr-simulate``'s settings; the example files; off means the empty robot bit for bit."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from llrr_sim.loader import load_plant
from llrr_sim.model.simulator import simulate
from llrr_sim.paramfile import load_params_files
from llrr_sim.patient import known_names
from llrr_sim.patient.params import PatientParams, effective_plant, to_flat
from llrr_sim.schema import Kind
from llrr_sim.simulate.cli import main as simulate_main
from llrr_sim.twin.config import PARAMETER_SPECS, build_config

ROOT = Path(__file__).resolve().parents[1]
LLRR = ROOT / 'config' / 'llrr.yaml'
EXAMPLES = {'small': ('female', 1.51, 49.0), 'median': ('male', 1.75, 78.0),
            'large': ('male', 1.88, 101.0)}


def test_patient_names_are_declared_plant_node_parameters_once() -> None:
    specs = {spec.name: spec for spec in PARAMETER_SPECS}
    assert known_names() <= set(specs)
    assert [spec.name for spec in PARAMETER_SPECS].count('patient.height') == 1
    assert specs['patient.enabled'].kind is Kind.BOOL and specs['patient.enabled'].default is False
    assert specs['patient.sex'].kind is Kind.STRING
    assert specs['patient.spasticity.knee_extensors'].kind is Kind.DOUBLE
    assert specs['patient.height'].rule.words == 'within [1.2, 2.2] m'
    for name, value in to_flat(PatientParams()).items():
        assert specs[name].check(value) == value  # every default passes its own type check


@pytest.mark.parametrize('size', sorted(EXAMPLES))
def test_example_files_give_the_same_plant_to_the_node_and_the_simulator(size: str) -> None:
    files = [LLRR, ROOT / 'config' / f'patient_{size}.yaml']
    settings = load_plant(files)
    assert settings.warnings == ()
    values = load_params_files(files)
    assert build_config(values).plant == settings.params == effective_plant(values)
    sex, height, mass = EXAMPLES[size]
    assert (values['patient.sex'], values['patient.height'], values['patient.body_mass']) == (
        sex, height, mass)
    assert settings.params.passive.enabled and settings.params.hip.mass > 3.2 + 0.14 * mass


def test_patient_off_in_the_files_is_the_empty_robot_bit_for_bit(tmp_path: Path) -> None:
    off = tmp_path / 'off.yaml'
    off.write_text((ROOT / 'config' / 'patient_large.yaml').read_text().replace(
        'enabled: true', 'enabled: false'))
    empty, strapped_off = load_plant([LLRR]), load_plant([LLRR, off])
    assert strapped_off.params == empty.params
    voltage = (5.0, -3.0, 1.0)
    runs = [simulate(s.params, duration=0.5, voltage=voltage, rate=500.0,
                     integration_step=s.integration_step) for s in (empty, strapped_off)]
    for name in ('position', 'velocity', 'current', 'passive_torque'):
        np.testing.assert_array_equal(getattr(runs[0], name), getattr(runs[1], name))


def test_llrr_simulate_runs_the_median_patient(tmp_path: Path, capsys) -> None:
    output = tmp_path / 'run.csv'
    status = simulate_main(['--params', str(LLRR), str(ROOT / 'config' / 'patient_median.yaml'),
                            '--voltage', 'hip=0', 'knee=0', 'ankle=0', '--duration', '0.5',
                            '--output', str(output), '--set', 'patient.height=1.8'])
    assert status == 0, capsys.readouterr().err
    assert output.read_text().count('\n') > 10
    assert simulate_main(['--set', 'patient.height=2.5', '--duration', '0.1',
                          '--voltage', 'hip=0', '--output', str(output)]) == 2
    assert 'patient.height' in capsys.readouterr().err


def test_llrr_exercise_refuses_the_median_patient_on_the_hip_and_runs_the_small_one(
        tmp_path: Path, capsys) -> None:
    """Issue 10 through the tools: the median leg needs more hip voltage than the supply
    gives during cpm_knee, the small one does not (docs/patient.md)."""
    import json
    import re

    from llrr_sim.exercise import cli as exercise

    def run(size: str) -> tuple[int, str, Path]:
        report = tmp_path / f'{size}.json'
        code = exercise.main(['--params', str(LLRR), str(ROOT / 'config' / 'cpm_knee.yaml'),
                              str(ROOT / 'config' / f'patient_{size}.yaml'),
                              '--report', str(report)])
        return code, capsys.readouterr().err, report

    code, err, report = run('median')
    assert code == exercise.EXIT_REFUSED and not report.exists()
    reason = re.search(r'refused: (\w+) would need ([\d.]+) V \(([\d.]+) N m\).*beyond '
                       r'([\d.]+) V \(90% of supply_voltage 24 V\)', err)
    assert reason is not None and err.count('\n') == 1, err
    joint, needed, torque, allowed = reason[1], *map(float, reason.group(2, 3, 4))
    assert joint == 'hip' and needed > allowed == pytest.approx(0.9 * 24.0) and torque > 0.0
    code, err, report = run('small')
    assert code == 0, err
    result = json.loads(report.read_text())
    assert result['completed'] and result['safety_events'] == []
    assert max(j['peak_voltage'] for j in result['joints'].values()) < 0.9 * 24.0
