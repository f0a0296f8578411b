"""Study files, designs and the results folder of llrr trial, without a cluster."""

from __future__ import annotations

import os
import shlex
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy import stats
from scipy.stats import qmc

from llrr_sim import loader
from llrr_sim.cli.main import main as llrr
from llrr_sim.control.batch import ExerciseCase, run_batch
from llrr_sim.exercise.cli import main as llrr_exercise
from llrr_sim.trials import sampling
from llrr_sim.trials.spec import SpecError, load_study
from llrr_sim.trials.store import ResultStore, StoreError, replay_command

CONFIG = Path(__file__).resolve().parents[1] / 'config'


def study_text(**changes):
    spec = {
        'fixed': {'params': [str(CONFIG / 'llrr.yaml'), str(CONFIG / 'cpm_knee.yaml')],
                  'set': {'exercise.repetitions': 1}},
        'varied': {'patient.sex': ['female', 'male'],
                   'hip.mass': {'distribution': 'uniform', 'low': 2.5, 'high': 4.0},
                   'knee.mass': {'distribution': 'normal', 'mean': 3.1, 'sd': 0.4,
                                 'low': 2.5, 'high': 3.8}},
        'sampling': {'method': 'lhs', 'runs': 16, 'seed': 3},
        'chunk_size': 4,
        'report': {'rms_bar': 0.01, 'groups': ['patient.sex']},
    }
    for path, value in changes.items():
        *parents, key = path.split('__')
        node = spec
        for parent in parents:
            node = node[parent]
        if value is None:
            del node[key]
        else:
            node[key] = value
    return yaml.safe_dump(spec, sort_keys=False)


def write_study(tmp_path, **changes):
    path = tmp_path / 'study.yaml'
    path.write_text(study_text(**changes))
    return path


def test_lhs_puts_one_point_in_each_stratum_of_every_column():
    unit = sampling.unit_design('lhs', 3, 50, seed=11)
    for column in unit.T:
        assert sorted(np.floor(column * 50).astype(int)) == list(range(50))
    assert np.array_equal(unit, sampling.unit_design('lhs', 3, 50, seed=11))
    assert not np.array_equal(unit, sampling.unit_design('lhs', 3, 50, seed=12))


def test_sobol_and_saltelli_designs_are_the_libraries_own():
    expected = qmc.Sobol(2, seed=np.random.default_rng(5)).random(16)
    assert np.array_equal(sampling.unit_design('sobol', 2, 16, seed=5), expected)
    from SALib.sample import sobol

    problem = {'num_vars': 3, 'names': ['a', 'b', 'c'], 'bounds': [[0, 1]] * 3}
    design = sampling.unit_design('saltelli', 3, 8, seed=2)
    assert design.shape == (8 * (3 + 2), 3)
    assert np.array_equal(design, sobol.sample(problem, 8, calc_second_order=False,
                                               seed=np.random.default_rng(2)))


def test_a_saltelli_study_runs_salibs_design_of_n_times_d_plus_2_rows(tmp_path):
    study = load_study(write_study(tmp_path, sampling__method='saltelli', sampling__runs=8))
    assert (study.runs, study.total_runs, study.chunks) == (8, 8 * (3 + 2), 10)
    unit = study.unit_design()
    assert unit.shape == (40, 3)
    assert np.array_equal(unit, sampling.unit_design('saltelli', 3, 8, seed=3))


def test_grid_takes_every_level_of_every_variable_once():
    unit = sampling.unit_design('grid', 2, 6, seed=0, levels=(2, 3))
    assert [tuple(row) for row in unit] == [(a, b) for a in (0.25, 0.75)
                                            for b in (1 / 6, 0.5, 5 / 6)]


def test_values_follow_the_inverse_cdf_of_each_distribution():
    unit = np.array([0.05, 0.3, 0.5, 0.9])
    normal = sampling.Distribution('x', 'normal', (3.0, 0.5), 2.5, 3.8)
    law = stats.truncnorm((2.5 - 3.0) / 0.5, (3.8 - 3.0) / 0.5, loc=3.0, scale=0.5)
    np.testing.assert_allclose(normal.values(unit), law.ppf(unit), rtol=1e-12)
    lognormal = sampling.Distribution('x', 'lognormal', (75.0, 0.2))
    np.testing.assert_allclose(lognormal.values(unit), 75.0 * np.exp(0.2 * stats.norm.ppf(unit)),
                               rtol=1e-12)
    uniform = sampling.Distribution('x', 'uniform', (1.5, 1.9))
    np.testing.assert_allclose(uniform.values(unit), 1.5 + 0.4 * unit, rtol=1e-15)
    grades = sampling.Choice('g', (0, 1, 1.5, 2, 3, 4))
    assert list(grades.values(np.array([0.0, 0.17, 0.5, 0.99, 1.0]))) == [0, 1, 2, 4, 4]
    assert grades.override(1.5) == 1.5 and isinstance(grades.override(1.0), int)


def test_a_run_seed_depends_on_the_study_seed_and_the_run_only():
    seeds = sampling.run_seeds(9, np.arange(100))
    assert seeds.dtype == np.int64 and len(set(seeds)) == 100 and (seeds >= 0).all()
    assert sampling.run_seeds(9, np.array([57]))[0] == seeds[57]
    assert sampling.run_seeds(10, np.array([57]))[0] != seeds[57]


def test_a_study_reads_back_from_its_results_folder_with_the_same_fingerprint(tmp_path):
    study = load_study(write_study(tmp_path))
    assert study.names == ('patient.sex', 'hip.mass', 'knee.mass')
    assert (study.total_runs, study.chunks) == (16, 4)
    assert study.report == {'rms_bar': 0.01, 'groups': ['patient.sex']}
    ResultStore(tmp_path / 'out', study)
    again = load_study(tmp_path / 'out' / 'study.yaml')
    assert again.fingerprint() == study.fingerprint() and again.report == study.report
    other = load_study(write_study(tmp_path, sampling__seed=4))
    with pytest.raises(StoreError, match='another study'):
        ResultStore(tmp_path / 'out', other)
    with ResultStore(tmp_path / 'out', study).writing():
        with pytest.raises(StoreError, match='another llrr trial is writing'):
            with ResultStore(tmp_path / 'out', study).writing():
                pass
    with ResultStore(tmp_path / 'out', study).writing():  # the first writer is done
        pass
    (tmp_path / 'busy').mkdir()
    (tmp_path / 'busy' / 'notes.txt').write_text('mine')
    with pytest.raises(StoreError, match='not empty'):
        ResultStore(tmp_path / 'busy', study)


def test_a_ctrl_c_at_any_step_of_making_a_results_folder_leaves_one_the_study_resumes_in(
        tmp_path, monkeypatch):
    """A KeyboardInterrupt before or after each file operation of a first open (as a Ctrl-C
    can land between any two bytecodes), then the same study again: it opens the folder.
    It once found only chunks/, no manifest, and refused the folder as not empty."""
    study = load_study(write_study(tmp_path))
    steps: list[str] = []
    interrupt_at: list[tuple[int, bool]] = []

    def counted(function):
        def step(*args, **kwargs):
            steps.append(function.__name__)
            number = len(steps)  # mkdir(parents=True) counts its parents' after its own
            if interrupt_at == [(number, False)]:
                raise KeyboardInterrupt
            result = function(*args, **kwargs)
            if interrupt_at == [(number, True)]:
                raise KeyboardInterrupt
            return result
        return step

    monkeypatch.setattr(Path, 'mkdir', counted(Path.mkdir))
    monkeypatch.setattr(Path, 'write_bytes', counted(Path.write_bytes))
    monkeypatch.setattr(os, 'replace', counted(os.replace))
    ResultStore(tmp_path / 'whole', study)
    total = len(steps)
    assert total >= 4  # folder, manifest (write, rename), chunks/, study file
    for number in range(1, total + 1):
        for after in (False, True):
            folder = tmp_path / f'out-{number}-{after}'
            steps.clear()
            interrupt_at[:] = [(number, after)]
            with pytest.raises(KeyboardInterrupt):
                ResultStore(folder, study)
            interrupt_at.clear()
            assert [p.name for p in tmp_path.rglob('.*.tmp')] == []  # none left behind
            store = ResultStore(folder, study)
            assert (folder / 'manifest.json').exists() and store.finished() == set()


@pytest.mark.parametrize(('changes', 'words'), [
    ({'varied__patient.heigth': [1.6]}, ['varied.patient.heigth', 'did you mean patient.height']),
    ({'fixed__set__exercise.repetition': 2}, ['fixed.set.exercise.repetition', 'did you mean']),
    ({'varied__hip.mass': {'distribution': 'gauss', 'mean': 3}}, ['varied.hip.mass.distribution',
                                                                  'gauss']),
    ({'varied__hip.mass': {'distribution': 'uniform', 'low': 4, 'high': 3}}, ['varied.hip.mass',
                                                                              'low < high']),
    ({'varied__hip.mass': {'distribution': 'uniform', 'low': 2, 'hihg': 3}},
     ['hip.mass.hihg', 'did you mean high']),
    ({'varied__hip.mass': {'distribution': 'uniform', 'low': -2.0, 'high': 3.0}},
     ['varied.hip.mass', 'design reaches', 'hip.mass']),
    ({'varied__patient.sex': ['female', 'other']}, ['varied.patient.sex', "'other'"]),
    ({'sampling__method': 'sobol', 'sampling__runs': 20},
     ['sampling.runs', 'power of 2', 'between 16 and 32']),
    ({'sampling__runs': 10, 'sampling__method': 'grid'}, ['sampling.levels']),
    ({'sampling__runs': 0}, ['sampling.runs', '>= 1']),
    ({'chunk_size': 'big'}, ['chunk_size']),
    ({'fixed__params': ['missing.yaml']}, ['fixed:', 'missing.yaml']),
    ({'sampling__method': 'lhs', 'sampling__levels': 3}, ['sampling.levels', 'only for']),
    ({'varied__hip.mass': None, 'varied__knee.mass': None, 'varied__patient.sex': None},
     ['varied']),
    ({'fixed__set__hip.mass': 3.0}, ['varied.hip.mass', 'also fixed']),
    ({'samples': 3}, ['samples', 'unknown section', 'did you mean sampling']),
    # the report section too, before any run (issue 25: a typo used to fail after all runs)
    ({'report__rms_bar': {'hip': '1 dge', 'knee': '1 deg', 'ankle': '2 deg'}},
     ['report.rms_bar.hip', "'1 dge'"]),
    ({'report__rms_bar': {'hip': '1 deg', 'knee': '1 deg'}}, ['report.rms_bar', 'ankle']),
    ({'report__rms_barr': 1}, ['report.rms_barr', 'unknown key']),
    ({'report__groups': ['patient.weight']}, ['report.groups', 'patient.weight']),
    ({'report__groups': [{'name': 'hip.mass', 'bands': [3.0, 2.0]}]},
     ['report.groups.hip.mass.bands', 'increasing']),
    ({'report__axes': ['patient.sex']}, ['report.axes', 'numeric']),
    ({'report__worst': -1}, ['report.worst']),
    ({'report__sensitivity': ['speed']}, ['report.sensitivity', "'speed' is not a metric"]),
])
def test_a_wrong_study_is_one_line_naming_the_key(tmp_path, capsys, changes, words):
    path = write_study(tmp_path, **changes)
    with pytest.raises(SpecError):
        load_study(path)
    assert llrr(['trial', str(path), '-o', str(tmp_path / 'out')]) == 2  # a wrong invocation
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and err.startswith(f'llrr trial: error: {path}: '), err
    for word in words:
        assert word in err, err
    assert not (tmp_path / 'out').exists()


def test_without_the_trials_extra_the_command_says_how_to_install_it(tmp_path, capsys,
                                                                     monkeypatch):
    monkeypatch.setitem(sys.modules, 'distributed.scheduler', None)
    assert llrr(['trial', str(write_study(tmp_path)), '-o', str(tmp_path / 'out')]) == 1
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and "pip install 'llrr_sim[trials]'" in err, err


def test_help_shows_the_study_the_folder_and_the_cluster(capsys):
    with pytest.raises(SystemExit) as done:
        llrr(['trial', '--help'])
    assert done.value.code == 0
    out = capsys.readouterr().out
    assert 'STUDY.yaml -o DIR' in out and 'run' in out
    with pytest.raises(SystemExit):
        llrr(['trial', 'run', '--help'])
    out = capsys.readouterr().out
    for word in ('--scheduler', '--workers', '-o DIR', 'resume', 'STUDY.yaml'):
        assert word in out


def test_the_replay_command_reruns_a_design_row_alone_in_llrr_exercise(tmp_path, capsys):
    study = load_study(write_study(tmp_path))
    inputs = study.inputs(study.unit_design())
    row = {name: column[5] for name, column in inputs.items()}
    command = shlex.split(replay_command(study, row))
    assert command[0] == 'llrr-exercise'
    report = tmp_path / 'report.json'
    status = llrr_exercise([*command[1:], '--report', str(report)])
    capsys.readouterr()
    # Independently: the same run from the files and the assignments, no flattening.
    settings = loader.load(study.fixed, study.assignments(row))
    alone = run_batch([ExerciseCase(settings.plant.params, settings.control,
                                    settings.plant.integration_step)])[0]
    data = yaml.safe_load(report.read_text())
    assert status == (0 if alone.completed else 4)
    for index, joint in enumerate(('hip', 'knee', 'ankle')):
        assert data['joints'][joint]['max_error'] == pytest.approx(alone.max_error[index],
                                                                   rel=1e-12)
    # The worker's settings (the files' flat values shipped) are the same settings.
    assert study.settings(row) == settings
