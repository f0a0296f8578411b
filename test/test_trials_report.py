"""The study report: Sobol indices against analytic ones, pass rates and worst runs of a
results folder whose outcomes are made up with known counts, one-line errors."""

import json
import math
import shlex

import numpy as np
import pytest
import yaml
from SALib.test_functions import Ishigami

from llrr_sim.cli.main import main as llrr
from llrr_sim.control.batch import Outcome
from llrr_sim.trials import sampling, sensitivity
from llrr_sim.trials.report_markdown import markdown
from llrr_sim.trials.sampling import Distribution
from llrr_sim.trials.spec import load_study
from llrr_sim.trials.store import ResultStore, chunk_table

ROOT = __import__('pathlib').Path(__file__).resolve().parents[1]
NAMES = ('x1', 'x2', 'x3')
# Ishigami a = 7, b = 0.1 (Ishigami & Homma 1990; Saltelli et al. 2008, Global Sensitivity
# Analysis: The Primer, sect. 4.9): V = a^2/8 + b pi^4/5 + b^2 pi^8/18 + 1/2.
ANALYTIC_S1 = (0.3139, 0.4424, 0.0)
ANALYTIC_ST = (0.5576, 0.4424, 0.2437)
BASE = 8192


def trial_report(args, animate=0):
    """Run ``llrr trial report ARGS``; return its exit status.

    No GIFs unless asked: each reruns a run and draws it (seconds under load).
    """
    return llrr(['trial', 'report', *args, '--animate', str(animate)])


def ishigami(unit):
    """Ishigami on the inputs our design maps through uniform(-pi, pi) inverse CDFs."""
    law = Distribution('x', 'uniform', (-math.pi, math.pi))
    inputs = np.column_stack([law.values(unit[:, i]) for i in range(unit.shape[1])])
    return Ishigami.evaluate(inputs)


def saltelli_design(seed=3):
    unit = sampling.unit_design('saltelli', 3, BASE, seed)
    assert unit.shape == (sampling.design_runs('saltelli', 3, BASE), 3)
    return unit


def test_sobol_indices_of_ishigami_match_the_analytic_values_within_their_intervals():
    result = sensitivity.sobol(ishigami(saltelli_design()), NAMES, 'ishigami')
    assert result.method == 'sobol' and result.excluded == 0
    for estimate, half_width, exact in ((result.first, result.first_ci, ANALYTIC_S1),
                                        (result.total, result.total_ci, ANALYTIC_ST)):
        # 95 % bootstrap intervals (fixed seeds: deterministic); narrow enough to mean
        # something: at N = 8192 they are 0.01 .. 0.03 wide.
        assert np.all(np.asarray(half_width) < 0.04)
        assert np.all(np.abs(np.asarray(estimate) - exact) <= np.asarray(half_width))


def test_rbd_fast_gives_first_order_indices_from_any_design():
    unit = sampling.unit_design('lhs', 3, BASE, 4)
    result = sensitivity.indices('lhs', unit, ishigami(unit), NAMES, 'ishigami')
    assert result.method == 'rbd_fast' and result.total is None
    # RBD-FAST is biased by a few 1e-3 at this size (Tissot & Prieur 2012): allow 0.01.
    error = np.abs(np.asarray(result.first) - ANALYTIC_S1)
    assert np.all(error <= np.maximum(result.first_ci, 0.01))


def test_sobol_drops_the_blocks_with_an_undefined_run_and_says_how_many():
    values = ishigami(saltelli_design())
    step = len(NAMES) + 2
    values[[5, 3 * step + 1, 3 * step + 4, 100 * step]] = np.nan  # three blocks touched
    result = sensitivity.sobol(values, NAMES, 'ishigami')
    assert (result.used, result.excluded) == ((BASE - 3) * step, 3 * step)
    assert abs(result.total[0] - ANALYTIC_ST[0]) <= result.total_ci[0]
    values[step * sensitivity.MIN_BLOCKS - 1:] = np.nan
    with pytest.raises(sensitivity.SensitivityError, match='only 29 of 8192'):
        sensitivity.sobol(values, NAMES, 'ishigami')
    # With few complete blocks but many defined runs, RBD-FAST over the defined runs
    # takes the place of the Sobol indices, and says so.
    scattered = ishigami(saltelli_design())
    scattered[20 * step::step] = np.nan  # the A run of every block from the 21st on
    fallback = sensitivity.indices('saltelli', saltelli_design(), scattered, NAMES, 'f')
    assert fallback.method == 'rbd_fast' and 'only 20 of 8192' in fallback.note
    assert fallback.used == BASE * step - (BASE - 20)
    with pytest.raises(sensitivity.SensitivityError, match='no variance'):
        sensitivity.sobol(np.ones(BASE * step), NAMES, 'constant')


# A results folder with made-up outcomes: women are runs 0-199 (height 1.5 + 0.001 run m),
# men runs 200-399 (1.70 .. 1.899 m). Runs 5, 205 and 305 are refused, 7 and 207 stop on a
# tracking error, 300-304 complete with a knee error over the 2 deg bar: women pass 198 of
# 200, men 192.
RUNS = 400
REFUSED = {5, 205, 305}
FAULTED = {7: 4.0, 207: 6.0}
OVER_BAR = {r: 3.0 + 0.1 * (r - 300) for r in range(300, 305)}


def made_up_outcome(run):
    if run in REFUSED:
        nan = (math.nan,) * 3
        return Outcome(nan, nan, nan, False, 'hip would need 25.00 V (30.0 N m) at t = 1.00 s,'
                       ' beyond 21.60 V', (), math.nan, 0, 0.0)
    knee = FAULTED.get(run, OVER_BAR.get(run, 0.5 + 0.002 * run))
    rms = (math.radians(0.2), math.radians(knee), math.radians(0.2))
    return Outcome(rms, tuple(2 * e for e in rms), (3.0 + 0.1 * run, 2.0, 0.5),
                   run not in FAULTED, '', ('tracking_error',) if run in FAULTED else (),
                   400.0 + run, 3, 38.0)


def write_study(folder, report_section, method='lhs', fixed_set=None):
    folder.mkdir(parents=True, exist_ok=True)
    spec = {'fixed': {'params': [str(ROOT / 'config/llrr.yaml'),
                                 str(ROOT / 'config/cpm_knee.yaml')],
                      **({'set': fixed_set} if fixed_set else {})},
            'varied': {'patient.sex': ['female', 'male'],
                       'patient.height': {'distribution': 'uniform', 'low': 1.5, 'high': 1.9},
                       'patient.body_mass': {'distribution': 'uniform', 'low': 50,
                                             'high': 90}},
            'sampling': {'method': method, 'runs': RUNS, 'seed': 1}, 'chunk_size': 200,
            'report': report_section}
    path = folder / 'study.yaml'
    path.write_text(yaml.safe_dump(spec, sort_keys=False), encoding='utf-8')
    return load_study(path)


def made_up_results(tmp_path, report_section, fixed_set=None):
    study = write_study(tmp_path / 'spec', report_section, fixed_set=fixed_set)
    results = ResultStore(tmp_path / 'results', study)
    runs = np.arange(RUNS)
    inputs = {'patient.sex': np.array(['female'] * 200 + ['male'] * 200, dtype=object),
              'patient.height': 1.5 + 0.001 * runs, 'patient.body_mass': 50.0 + 0.1 * runs}
    for chunk in range(2):
        part = slice(200 * chunk, 200 * chunk + 200)
        table = chunk_table(study, runs[part], runs[part] + 1000,
                            {k: v[part] for k, v in inputs.items()},
                            [made_up_outcome(r) for r in runs[part]])
        results.write(chunk, table)
    return results.folder


SECTION = {'rms_bar': '2 deg', 'worst': 3,
           'groups': ['patient.sex', {'name': 'patient.height', 'bands': [1.7]}]}


def test_report_gives_the_pass_rates_worst_runs_and_files(tmp_path, capsys):
    folder = made_up_results(tmp_path, SECTION)
    assert trial_report([str(folder), '-o', str(tmp_path / 'report')]) == 0
    assert 'pass rate 97.5 %' in capsys.readouterr().out
    data = json.loads((tmp_path / 'report/report.json').read_text())
    assert (data['runs'], data['pass_rate']) == (400, 0.975)
    by_sex = {row['group']['patient.sex']: row for row in data['groups']['one_way']['patient.sex']}
    assert (by_sex['female']['passes'], by_sex['female']['runs']) == (198, 200)
    assert (by_sex['male']['passes'], by_sex['male']['refused'],
            by_sex['male']['safety_events'], by_sex['male']['rms_over_bar']) == (192, 2, 1, 5)
    bands = {row['group']['patient.height']: row['passes']
             for row in data['groups']['one_way']['patient.height']}
    assert bands == {'< 1.7': 198, '>= 1.7': 192}
    assert data['outcomes'] == {'pass': 390, 'rms over bar': 5, 'refused: hip': 3,
                                'tracking_error': 2}
    worst = data['worst']
    assert [w['run'] for w in worst] == [207, 7, 304]
    assert worst[2]['outcome'] == 'rms over bar'
    assert worst[2]['rms_error_deg']['knee'] == pytest.approx(3.4)
    words = shlex.split(worst[0]['command'])
    assert words[0] == 'llrr-exercise' and f'patient.height={1.5 + 0.001 * 207!r}' in words
    assert data['refusals']['counts'] == {'refused: hip': 3}
    # LHS design: first-order RBD-FAST estimates only; the constant ankle error has none.
    assert {r['method'] for r in data['sensitivity']} == {'rbd_fast'}
    assert 'ankle.rms_error' in data['sensitivity_skipped']
    for name in ('report.md', 'error_vs_size.png', 'outcome_map.png', 'sensitivity.png'):
        assert (tmp_path / 'report' / name).stat().st_size > 1000
    assert (tmp_path / 'report/outcome_map.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    text = (tmp_path / 'report/report.md').read_text()
    assert '| female | 200 | 99.0 %' in text and '| male | 200 | 96.0 %' in text


def test_the_worst_runs_asked_for_are_rerun_as_gifs_the_report_links(tmp_path, capsys):
    from PIL import Image

    short = {'exercise.repetitions': 1, 'exercise.hold_time': 0.2}
    folder = made_up_results(tmp_path, SECTION, fixed_set=short)
    assert trial_report([str(folder), '-o', str(tmp_path / 'r')], animate=1) == 0
    assert '3 plots and 1 GIF\n' in capsys.readouterr().out
    data = json.loads((tmp_path / 'r/report.json').read_text())
    first, second = data['worst'][:2]
    assert first['animation'] == 'worst_1_run_207.gif' and 'animation' not in second
    assert '![run 207, animated](worst_1_run_207.gif)' in (tmp_path / 'r/report.md').read_text()
    # At most 5 s of GIF at 10 fps: this run is longer (the knee's 75 deg out and back at
    # 30 deg/s alone take 5 s, cpm_knee.yaml), so it is sped up to fit 50 intervals.
    with Image.open(tmp_path / 'r' / first['animation']) as gif:
        assert gif.n_frames == 51
        assert gif.info['duration'] == 100  # ms per frame


def test_rms_bar_override_moves_the_over_bar_runs_to_pass(tmp_path, capsys):
    folder = made_up_results(tmp_path, {**SECTION, 'sensitivity': ['pass']})
    assert trial_report([str(folder), '-o', str(tmp_path / 'r'), '--rms-bar', '3.5 deg']) == 0
    data = json.loads((tmp_path / 'r/report.json').read_text())
    assert data['pass_rate'] == 395 / 400


def test_worst_runs_are_the_runs_that_fell_short_and_percentiles_carry_units(tmp_path, capsys):
    folder = made_up_results(tmp_path, {**SECTION, 'worst': 50,
                                        'sensitivity': ['hip.peak_current', 'knee.rms_error']})
    assert trial_report([str(folder), '-o', str(tmp_path / 'r')]) == 0
    data = json.loads((tmp_path / 'r/report.json').read_text())
    # 2 safety events and 5 over the bar fell short; the 390 passes are not "worst".
    assert [w['outcome'] for w in data['worst']] == ['tracking_error'] * 2 + ['rms over bar'] * 5
    current, error = data['findings']
    assert current.endswith(' A.') and error.endswith(' deg.'), data['findings']
    assert 'The runs that started and fell short' in (tmp_path / 'r/report.md').read_text()
    # When every run that started passed, the section says so instead of listing passes.
    text = markdown({**data, 'worst': []})
    assert 'Every one of the 397 runs that started passed: none to list.' in text


@pytest.mark.parametrize(('make', 'message'), [
    (lambda tmp: tmp / 'absent', 'absent: no such folder'),
    (lambda tmp: tmp, 'not a study results folder'),
    (lambda tmp: ResultStore(tmp / 'empty', write_study(tmp / 's', {})).folder,
     'no finished runs yet'),
])
def test_missing_or_empty_results_fail_in_one_line(tmp_path, capsys, make, message):
    assert trial_report([str(make(tmp_path)), '-o', str(tmp_path / 'out')]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count('\n') == 1 and 'Traceback' not in err


@pytest.mark.parametrize(('section', 'message'), [
    ({'rms_barr': 1}, 'report.rms_barr: unknown key'),
    ({'rms_bar': '2 degrees'}, 'report.rms_bar: needs a positive angle'),
    ({'groups': ['patient.weight']}, "report.groups: 'patient.weight' is not a varied"),
    ({'sensitivity': ['speed']}, "report.sensitivity: 'speed' is not a metric"),
])
def test_a_report_section_edited_wrong_after_the_run_fails_in_one_line(tmp_path, capsys,
                                                                       section, message):
    # llrr trial checks the section first (test_trials_spec.py); the section of a results
    # folder's study.yaml may still be edited afterwards, as the docs invite.
    folder = made_up_results(tmp_path, SECTION)
    study = yaml.safe_load((folder / 'study.yaml').read_text())
    (folder / 'study.yaml').write_text(yaml.safe_dump({**study, 'report': section}))
    assert trial_report([str(folder), '-o', str(tmp_path / 'out')]) == 2
    err = capsys.readouterr().err
    assert f"study.yaml: {message}" in err and err.count('\n') == 1, err


def test_help_describes_the_command(capsys):
    with pytest.raises(SystemExit) as done:
        trial_report(['--help'])
    assert done.value.code == 0
    out = capsys.readouterr().out
    assert 'RESULTS' in out and 'rms error within the bar' in out
