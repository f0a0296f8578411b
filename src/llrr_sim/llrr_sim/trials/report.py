"""``llrr trial report RESULTS -o REPORT/``: what a study's runs say about the controller.

A run *passes* when its exercise completed, no safety event happened and every joint's rms
tracking error is within the bar (``report.rms_bar`` of the study, default 2
deg). The report gives the pass rate by patient group, the worst
runs with the ``llrr-exercise`` command that replays each alone, PNG plots (error against
body size, the map of outcomes, Sobol indices) and the global sensitivity of the main
metrics to the varied parameters (:mod:`llrr_sim.trials.sensitivity`), written as
``report.md`` and ``report.json`` (docs/trials.md explains every number).

The study's ``report:`` section is checked with the study file
(:mod:`llrr_sim.trials.report_section`); the defaults that need the results are resolved here.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
import pandas as pd
from scipy import stats  # type: ignore[import-untyped]

from llrr_sim.model.params import JOINT_NAMES
from llrr_sim.trials import plots, store
from llrr_sim.trials.report_markdown import DEFAULT_ANIMATIONS, markdown, plain, show, write_files
from llrr_sim.trials.report_section import (
    INDICATORS,
    METRIC_UNITS,
    ReportSectionError,
    check_report,
    numeric_names,
    parse_bar,
)
from llrr_sim.trials.sensitivity import Indices, SensitivityError, indices
from llrr_sim.trials.spec import SpecError, Study

#: A parameter matters to a metric from this total index on; it does not when the upper
#: end of its interval stays below NEGLIGIBLE.
MAJOR: Final = 0.1
NEGLIGIBLE: Final = 0.05
UNITS: Final = {'patient.height': 'm', 'patient.body_mass': 'kg'}
_REFUSED_JOINT: Final = re.compile(r'^(hip|knee|ankle) ')


class ReportError(ValueError):
    """The results cannot be reported (missing, empty, a wrong ``report:`` key)."""


@dataclass(frozen=True)
class Grouping:
    """Group runs by a varied parameter: by value (``edges`` None) or in bands."""

    name: str
    edges: tuple[float, ...] | None = None

    def labels(self, column: pd.Series) -> pd.Series:
        """Return the group label of each run."""
        if self.edges is None:
            return column.map(show)
        edges = self.edges
        names = [f'< {edges[0]:g}',
                 *(f'{low:g} .. {high:g}' for low, high in zip(edges, edges[1:], strict=False)),
                 f'>= {edges[-1]:g}']
        bins = np.searchsorted(np.asarray(edges), column.to_numpy(dtype=float), side='right')
        return pd.Series([names[b] for b in bins], index=column.index)

    def order(self, labels: Sequence[str]) -> list[str]:
        """Return ``labels`` in a reading order (bands from low to high)."""
        return sorted(set(labels), key=_band_key) if self.edges is not None else sorted(
            set(labels))


def _band_key(label: str) -> float:
    if label.startswith('<'):
        return -math.inf
    return float(label.lstrip('>= ').split(' ')[0])


@dataclass(frozen=True)
class ReportSettings:
    """The ``report:`` section of a study, checked."""

    rms_bar: tuple[float, float, float]
    groups: tuple[Grouping, ...]
    axes: tuple[str, ...]
    worst: int
    metrics: tuple[str, ...]


def _grouping(name: str, edges: tuple[float, ...] | None, frame: pd.DataFrame) -> Grouping:
    """Return the grouping by ``name``; a number without bands is split at its quartiles."""
    numeric = pd.api.types.is_numeric_dtype(frame[name]) and frame[name].nunique() > 6
    if edges is None and numeric:
        quartiles = np.quantile(frame[name].to_numpy(dtype=float), [0.25, 0.5, 0.75])
        edges = tuple(float(f'{q:.3g}') for q in quartiles)
    return Grouping(name, edges)


def report_settings(study: Study, frame: pd.DataFrame, rms_bar: Any = None
                    ) -> ReportSettings:
    """Return the checked ``report:`` section of ``study`` (``rms_bar`` overrides its bar).

    :raises ReportError: one line naming the wrong key.
    """
    try:
        section = check_report(study.report, study.variables)
        bar = section.rms_bar if rms_bar is None else parse_bar(rms_bar)
    except ReportSectionError as error:
        raise ReportError(str(error)) from None
    default_groups = [n for n in ('patient.sex', 'patient.height') if n in study.names]
    groups = section.groups if section.groups is not None else tuple(
        (name, None) for name in default_groups or study.names[:1])
    numeric = numeric_names(study.variables)
    default_axes = [n for n in ('patient.height', 'patient.body_mass') if n in numeric]
    axes = section.axes if section.axes is not None else tuple(default_axes or numeric[:2])
    return ReportSettings(rms_bar=bar, groups=tuple(_grouping(n, e, frame) for n, e in groups),
                          axes=axes, worst=section.worst, metrics=section.metrics)


def rms_ratio(frame: pd.DataFrame, bar: Sequence[float]) -> pd.Series:
    """Return each run's worst rms error over its joint's bar (NaN for a refused run)."""
    ratios = np.column_stack([frame[f'{j}.rms_error'].to_numpy(dtype=float) / b
                              for j, b in zip(JOINT_NAMES, bar, strict=True)])
    worst = np.full(len(frame), np.nan)
    defined = np.all(np.isfinite(ratios), axis=1)
    worst[defined] = ratios[defined].max(axis=1)
    return pd.Series(worst, index=frame.index)


def outcomes(frame: pd.DataFrame, bar: Sequence[float]) -> pd.Series:
    """Return each run's outcome as a label.

    ``pass``, ``rms over bar``, its first safety event kind, ``refused: <joint>`` (the joint
    whose motor would not suffice), ``refused`` (another reason) or ``not completed``.
    """
    ratio = rms_ratio(frame, bar)
    labels = []
    for (_, row), worst in zip(frame.iterrows(), ratio, strict=True):
        if row['refused']:
            match = _REFUSED_JOINT.match(row['refused'])
            labels.append(f'refused: {match.group(1)}' if match else 'refused')
        elif row['safety_events']:
            labels.append(row['safety_events'].split(',')[0])
        elif not row['completed']:
            labels.append('not completed')
        else:
            labels.append('pass' if worst <= 1.0 else 'rms over bar')
    return pd.Series(labels, index=frame.index)


def wilson(passes: int, runs: int) -> tuple[float, float]:
    """Return the 95 % Wilson score interval of a pass rate."""
    if runs == 0:
        return math.nan, math.nan
    z = 1.959963984540054
    rate = passes / runs
    centre = (rate + z * z / (2 * runs)) / (1 + z * z / runs)
    half = z * math.sqrt(rate * (1 - rate) / runs + z * z / (4 * runs * runs)) / (
        1 + z * z / runs)
    return max(0.0, centre - half), min(1.0, centre + half)


def pass_rates(frame: pd.DataFrame, outcome: pd.Series, groups: Sequence[Grouping]
               ) -> list[dict[str, Any]]:
    """Return one row per combination of the ``groups`` labels (every run if none)."""
    labels = pd.DataFrame({g.name: g.labels(frame[g.name]) for g in groups},
                          index=frame.index)
    orders = [g.order(list(labels[g.name])) for g in groups]
    keys = [tuple(row) for row in labels.itertuples(index=False)] if groups else [()] * len(
        frame)
    table = []
    for key in sorted(set(keys), key=lambda k: [o.index(v) for o, v in zip(orders, k,
                                                                              strict=True)]):
        chosen = np.array([k == key for k in keys])
        runs = int(chosen.sum())
        kinds = outcome[chosen]
        passes = int((kinds == 'pass').sum())
        low, high = wilson(passes, runs)
        table.append({'group': dict(zip([g.name for g in groups], key, strict=True)),
                      'runs': runs, 'passes': passes, 'pass_rate': passes / runs,
                      'interval': [low, high],
                      'refused': int(kinds.str.startswith('refused').sum()),
                      'safety_events': int((~kinds.isin(['pass', 'rms over bar',
                                                         'not completed'])
                                            & ~kinds.str.startswith('refused')).sum()),
                      'rms_over_bar': int((kinds == 'rms over bar').sum())})
    return table


def worst_runs(study: Study, frame: pd.DataFrame, outcome: pd.Series,
               bar: Sequence[float], count: int) -> list[dict[str, Any]]:
    """Return the ``count`` worst runs that started and fell short of the pass rule.

    Safety events (and exercises that did not complete) first, then by rms error over its
    bar. Empty when every run that started passed.
    """
    ratio = rms_ratio(frame, bar)
    short = (frame['refused'] == '') & (outcome != 'pass')
    event = outcome != 'rms over bar'
    order = pd.DataFrame({'event': event, 'ratio': ratio.fillna(math.inf)})[short]
    chosen = order.sort_values(['event', 'ratio'], ascending=False).index[:count]
    return [_run_entry(study, frame.loc[i], outcome[i], ratio[i]) for i in chosen]


def _run_entry(study: Study, row: pd.Series, outcome: str, ratio: float) -> dict[str, Any]:
    return {'run': int(row['run']), 'outcome': outcome,
            'inputs': {n: plain(row[n]) for n in study.names},
            'rms_error_deg': {j: plain(math.degrees(row[f'{j}.rms_error']))
                              for j in JOINT_NAMES},
            'rms_over_bar': plain(ratio), 'safety_events': row['safety_events'],
            'refused': row['refused'], 'command': store.replay_command(study, row)}


def refusals(study: Study, frame: pd.DataFrame, outcome: pd.Series, count: int
             ) -> dict[str, Any]:
    """Return the number of refused runs per outcome and up to ``count`` examples."""
    refused = outcome[outcome.str.startswith('refused')]
    examples = [_run_entry(study, frame.loc[i], outcome[i], math.nan)
                for i in refused.index[:count]]
    return {'counts': {k: int(v) for k, v in refused.value_counts().items()},
            'examples': examples}


def metric_column(frame: pd.DataFrame, outcome: pd.Series, metric: str) -> np.ndarray:
    """Return ``metric`` per run of ``frame`` (indicators are 0 or 1 in every run)."""
    if metric == 'pass':
        column = outcome == 'pass'
    elif metric == 'refused':
        column = frame['refused'] != ''
    elif metric == 'safety_event':
        column = frame['safety_events'] != ''
    else:
        column = frame[metric]
    return np.asarray(column, dtype=float)


def sensitivity(study: Study, frame: pd.DataFrame, outcome: pd.Series,
                metrics: Sequence[str]) -> tuple[list[Indices], dict[str, str]]:
    """Return the indices of each metric and, for those that have none, why.

    Runs missing from the results (an unfinished study) count as undefined.
    """
    unit = study.unit_design()[:study.total_runs]
    runs = frame['run'].to_numpy(dtype=np.int64)
    results, skipped = [], {}
    for metric in metrics:
        values = np.full(len(unit), np.nan)
        values[runs] = metric_column(frame, outcome, metric)
        try:
            results.append(indices(study.method, unit, values, study.names, metric))
        except SensitivityError as error:
            skipped[metric] = str(error)
    return results, skipped


def _direction(study: Study, frame: pd.DataFrame, outcome: pd.Series, metric: str,
               name: str) -> str:
    values, unit = _in_units(metric_column(frame, outcome, metric), metric)
    column = frame[name]
    defined = np.isfinite(values)
    if not pd.api.types.is_numeric_dtype(column):
        means = {k: float(np.mean(values[defined & (column == k).to_numpy()]))
                 for k in sorted(set(column))}
        return 'mean ' + ', '.join(f'{v:.3g}{unit} for {k}' for k, v in means.items())
    rho = float(stats.spearmanr(column.to_numpy(dtype=float)[defined], values[defined])[0])
    if not math.isfinite(rho) or abs(rho) < 0.1:
        return 'no monotone trend'
    return f'{"rises" if rho > 0 else "falls"} as it grows (Spearman {rho:+.2f})'


def findings(study: Study, frame: pd.DataFrame, outcome: pd.Series,
             results: Sequence[Indices]) -> list[str]:
    """Return, per analysed metric, which parameters matter and which do not, in words.

    A parameter matters when its total index (first-order for RBD-FAST) is at least
    :data:`MAJOR`; it is negligible when even the upper end of its interval stays below
    :data:`NEGLIGIBLE`.
    """
    sentences = []
    for result in results:
        score = result.total if result.total is not None else result.first
        half = result.total_ci if result.total_ci is not None else result.first_ci
        kind = 'ST' if result.total is not None else 'S1 (RBD-FAST)'
        ranked = sorted(range(len(score)), key=lambda i: -score[i])
        major = [i for i in ranked if score[i] >= MAJOR]
        small = [i for i in ranked if score[i] + half[i] < NEGLIGIBLE]
        minor = [i for i in ranked if i not in major and i not in small]
        parts = []
        if major:
            parts.append('matters most: ' + '; '.join(
                f'{result.parameters[i]} ({kind} {score[i]:.2f} +- {half[i]:.2f}, '
                f'{_direction(study, frame, outcome, result.metric, result.parameters[i])})'
                for i in major))
        if minor:
            parts.append('minor or unresolved: ' + ', '.join(
                f'{result.parameters[i]} ({score[i]:.2f} +- {half[i]:.2f})' for i in minor))
        if small:
            parts.append(f'negligible over the studied ranges ({kind} + interval < '
                         f'{NEGLIGIBLE}): ' + ', '.join(result.parameters[i] for i in small))
        interaction = ''
        if result.total is not None:
            share = 1.0 - sum(max(0.0, s) for s in result.first)
            if share > 0.1:
                interaction = (f' Interactions carry about {share:.0%} of its variance '
                               '(1 - sum of S1).')
        sentences.append(f'{result.metric}: ' + '. '.join(parts) + '.' + interaction
                         + _spread(metric_column(frame, outcome, result.metric), result.metric))
    return sentences


def _in_units(values: np.ndarray, metric: str) -> tuple[np.ndarray, str]:
    """Return a metric's values as the report prints them, and their unit (' deg', ' A', '')."""
    if metric in INDICATORS:
        return values, ''
    unit = METRIC_UNITS[metric.rsplit('.', 1)[-1]]
    return (np.degrees(values), ' deg') if unit == 'rad' else (values, f' {unit}')


def _spread(values: np.ndarray, metric: str) -> str:
    # Indices are shares of a variance: say how large that variance is in the metric's units.
    if metric in INDICATORS:
        return f' Share of the runs: {np.nanmean(values):.3g}.'
    shown, unit = _in_units(values, metric)
    low, high = np.nanpercentile(shown, [5, 95])
    return f' Its 5th-95th percentiles: {low:.4g} .. {high:.4g}{unit}.'


@dataclass(frozen=True)
class Report:
    """What :func:`write_report` wrote."""

    markdown: Path
    data: Path
    plots: tuple[Path, ...]
    animations: tuple[Path, ...]
    runs: int
    pass_rate: float


def _load(results: Path) -> tuple[Study, pd.DataFrame]:
    if not results.is_dir():
        raise ReportError(f'{results}: no such folder')
    try:
        frame = store.read_results(results)
        study = store.read_study(results)
    except (SpecError, store.StoreError) as error:
        raise ReportError(str(error)) from None
    if frame.empty:
        raise ReportError(f'{results}: no finished runs yet (the study has not written a '
                          'chunk)')
    return study, frame.reset_index(drop=True)


def write_report(results: Path, target: Path, rms_bar: Any = None,
                 animations: int = DEFAULT_ANIMATIONS) -> Report:
    """Write ``report.md``, ``report.json`` and the PNG plots of ``results`` under ``target``.

    The first ``animations`` worst runs are rerun and written as GIFs beside them
    (:func:`animate_worst`).

    :raises ReportError: for missing or empty results or a wrong ``report:`` key.
    :raises OSError: if ``target`` cannot be written.
    """
    study, frame = _load(results)
    settings = report_settings(study, frame, rms_bar)
    outcome = outcomes(frame, settings.rms_bar)
    results_, skipped = sensitivity(study, frame, outcome, settings.metrics)
    target.mkdir(parents=True, exist_ok=True)
    written = _plots(frame, outcome, settings, results_, target)
    worst = worst_runs(study, frame, outcome, settings.rms_bar, settings.worst)
    gifs = animate_worst(study, worst[:animations], target)
    passes = int((outcome == 'pass').sum())
    pass_rate = passes / len(frame)
    data = {
        'results': str(results), 'study': str(study.source), 'method': study.method,
        'design_runs': study.total_runs, 'runs': len(frame),
        'varied': list(study.names),
        'pass_definition': {'rms_bar_rad': dict(zip(JOINT_NAMES, settings.rms_bar,
                                                    strict=True)),
                            'rule': 'completed, no safety event, every joint rms <= bar'},
        'pass_rate': pass_rate, 'pass_interval': list(wilson(passes, len(frame))),
        'outcomes': {k: int(v) for k, v in outcome.value_counts().items()},
        'groups': {
            'one_way': {g.name: pass_rates(frame, outcome, [g]) for g in settings.groups},
            'crossed': pass_rates(frame, outcome, settings.groups[:2])},
        'started': int((frame['refused'] == '').sum()),
        'worst': worst,
        'refusals': refusals(study, frame, outcome, min(settings.worst, 5)),
        'sensitivity': [asdict(r) for r in results_], 'sensitivity_skipped': skipped,
        'findings': findings(study, frame, outcome, results_),
        'plots': [p.name for p in written],
    }
    json_path, md_path = write_files(target, data, markdown)
    return Report(markdown=md_path, data=json_path, plots=tuple(written),
                  animations=tuple(gifs), runs=len(frame), pass_rate=pass_rate)


def animate_worst(study: Study, entries: Sequence[dict[str, Any]], target: Path
                  ) -> list[Path]:
    """Rerun each worst run of ``entries`` and write its GIF into ``target``.

    The GIFs are :func:`llrr_sim.scene.rerun.animate_worst`'s, at most a few seconds each.
    """
    from llrr_sim.scene import rerun  # numba and matplotlib: only when asked

    return rerun.animate_worst(entries, target, lambda entry: rerun.Rerun(
        [], [*study.base, *study.assignments(entry['inputs'])], study.faults,
        f'run {entry["run"]}: {entry["outcome"]}'))


def _plots(frame: pd.DataFrame, outcome: pd.Series, settings: ReportSettings,
           results: Sequence[Indices], target: Path) -> list[Path]:
    written = []
    if settings.axes:
        written.append(plots.write(plots.error_figure(frame, settings.axes, settings.rms_bar,
                                                      UNITS), target / 'error_vs_size.png'))
    if len(settings.axes) == 2:
        written.append(plots.write(plots.outcome_figure(frame, outcome, settings.axes, UNITS),
                                   target / 'outcome_map.png'))
    if results:
        written.append(plots.write(plots.sobol_figure(results), target / 'sensitivity.png'))
    return written
