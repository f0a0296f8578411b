"""The Markdown text of a study report (``report.md``), from the data of ``report.json``.

:func:`llrr_sim.trials.report.write_report` computes the report; this module only lays it
out, so the text can be rebuilt from a ``report.json`` alone, and writes both files
(:func:`write_files`, a fault campaign's report's too). It imports nothing heavy, so the
report's parser (:mod:`llrr_sim.trials.report_cli`) takes its default from here too.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, Final

import numpy as np

#: A run passes when every joint's rms error is within this (deg), unless report.rms_bar says.
DEFAULT_BAR_DEG: Final = 2.0
#: The worst runs ``llrr trial report`` reruns and animates as GIFs (``--animate N``).
DEFAULT_ANIMATIONS: Final = 3


def plain(value: Any) -> Any:
    """Return a number as JSON takes it: numpy's as Python's, NaN or infinite as ``None``."""
    if isinstance(value, (np.floating, float)):
        return None if not math.isfinite(float(value)) else float(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def finite(value: Any) -> Any:
    """Return ``value`` with every number, at any depth, :func:`plain` (tuples as lists)."""
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite(v) for v in value]
    return plain(value)


def write_files(target: Path, data: Mapping[str, Any],
                text: Callable[[Mapping[str, Any]], str]) -> tuple[Path, Path]:
    """Write ``report.json`` (``data``, no NaN) and ``report.md`` (``text(data)``) in ``target``.

    :return: the two paths, JSON first.
    """
    json_path = target / 'report.json'
    json_path.write_text(json.dumps(finite(data), indent=2, allow_nan=False) + '\n',
                         encoding='utf-8')
    md_path = target / 'report.md'
    md_path.write_text(text(data), encoding='utf-8')
    return json_path, md_path


def show(value: Any) -> str:
    """Return a varied input as the report prints it (4 significant digits for a float)."""
    return f'{value:.4g}' if isinstance(value, float) else str(value)


def counted(count: int, noun: str) -> str:
    """Return ``count`` and ``noun``, plural unless one: ``'1 GIF'``, ``'3 plots'``."""
    return f'{count} {noun}' if count == 1 else f'{count} {noun}s'


def percent(rate: float) -> str:
    """Return a rate in 0..1 as ``'12.5 %'``."""
    return f'{100 * rate:.1f} %'


def _rate_table(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    names = list(rows[0]['group']) if rows else []
    head = [*names, 'runs', 'pass rate (95 % interval)', 'over bar', 'safety event',
            'refused']
    lines = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
    for row in rows:
        low, high = row['interval']
        lines.append('| ' + ' | '.join([
            *[str(row['group'][n]) for n in names], str(row['runs']),
            f'{percent(row["pass_rate"])} ({percent(low)} .. {percent(high)})',
            str(row['rms_over_bar']), str(row['safety_events']), str(row['refused'])]) + ' |')
    return lines


def markdown(data: Mapping[str, Any]) -> str:
    """Return the report as Markdown, from the data :func:`write_report` writes as JSON."""
    bar = data['pass_definition']['rms_bar_rad']
    low, high = data['pass_interval']
    lines = [f'# Study report: {data["study"]}', '',
             f'{data["runs"]} of {data["design_runs"]} runs ({data["method"]} design) over '
             f'{", ".join(data["varied"])}.', '',
             '**Pass** = the exercise completed, no safety event, and every joint\'s rms '
             'tracking error within the bar (' + ', '.join(
                 f'{j} {math.degrees(b):.3g} deg' for j, b in bar.items()) + ').', '',
             f'Pass rate: **{percent(data["pass_rate"])}** (95 % Wilson interval '
             f'{percent(low)} .. {percent(high)}). Outcomes: ' + ', '.join(
                 f'{k} {v}' for k, v in data['outcomes'].items()) + '.', '',
             '## What a controller designer must care about', '']
    if data['method'] != 'saltelli':
        lines += ['Sobol first-order and total indices need `sampling.method: saltelli`; '
                  f'for this {data["method"]} design the indices are RBD-FAST first-order '
                  'estimates (no interactions).', '']
    lines += [f'- {s}' for s in data['findings']] or ['- (no sensitivity indices)']
    for metric, reason in data['sensitivity_skipped'].items():
        lines.append(f'- {metric}: no indices ({reason}).')
    lines += ['', '## Pass rate by group', '']
    for name, rows in data['groups']['one_way'].items():
        lines += [f'By {name}:', '', *_rate_table(rows), '']
    if len(data['groups']['one_way']) > 1:
        lines += ['The first two groups crossed:', '', *_rate_table(data['groups']['crossed']),
                  '']
    lines += ['## Worst runs', '']
    if data['worst']:
        lines += ['The runs that started and fell short of the pass rule: safety events first, '
                  'then by worst rms error over its bar; each command replays the run alone.',
                  '']
    else:
        lines += [f'Every one of the {data["started"]} runs that started passed: none to list.',
                  '']
    for entry in data['worst']:
        lines += [_entry_line(entry), '', f'    {entry["command"]}', '']
        if entry.get('animation'):
            lines += [f'  ![run {entry["run"]}, animated]({entry["animation"]})', '']
    refused = data['refusals']
    if refused['counts']:
        lines += ['## Refused runs', '', 'Refused before the start (the motors cannot give '
                  'what the exercise needs): ' + ', '.join(
                      f'{k} {v}' for k, v in refused['counts'].items()) + '.', '']
        for entry in refused['examples']:
            lines += [f'- run {entry["run"]}: {entry["refused"]}', '',
                      f'    {entry["command"]}', '']
    lines += ['## Sensitivity indices', '',
              'S1: share of the metric\'s variance due to the parameter alone; ST: with all '
              'its interactions; +- the 95 % bootstrap half-width.', '']
    for result in data['sensitivity']:
        note = f' {result["note"]}.' if result['note'] else ''
        lines += [f'{result["metric"]} ({result["method"]}, {result["used"]} runs used, '
                  f'{result["excluded"]} excluded):{note}', '',
                  '| parameter | S1 | ST |', '|---|---|---|']
        for i, name in enumerate(result['parameters']):
            total = ('' if result['total'] is None else
                     f'{result["total"][i]:.3f} +- {result["total_ci"][i]:.3f}')
            lines.append(f'| {name} | {result["first"][i]:.3f} +- '
                         f'{result["first_ci"][i]:.3f} | {total} |')
        lines.append('')
    lines += ['## Plots', '', *[f'![{p}]({p})' for p in data['plots']], '']
    return '\n'.join(lines)


def _entry_line(entry: Mapping[str, Any]) -> str:
    inputs = ', '.join(f'{k} = {show(v)}' for k, v in entry['inputs'].items())
    errors = ', '.join(f'{j} {v:.3g}' for j, v in entry['rms_error_deg'].items()
                       if v is not None)
    return f'- run {entry["run"]}: **{entry["outcome"]}**; rms error {errors} deg; {inputs}'
