"""``llrr faults report``: a campaign's hazard matrix, detection latencies and worst cases.

The hazard matrix counts the runs of each fault kind per outcome (:data:`~.campaign.
OUTCOMES`) and names the worst run of each cell (the one furthest past its bars, then the
latest detected) with the ``llrr-exercise`` command that replays it alone. What the robot
cannot meet (a hazard with a fault that takes a motor's torque and no brake, or one the
joint's motor could not hold with its command at the supply limit: which joint, the torque
needed and the motor's at stall) is said in plain words. Detection latencies are given from
the fault's onset and from its first action (when it first changed a reading, a voltage or
the plant: an obstruction once the leg reaches it); the bar counts from the first action.
The PNGs: detection latency per kind, and the worst run of each kind re-run and drawn as
time series with the fault window shaded. The most severe of the cells' worst runs are
re-run and animated as GIFs (``--animate N``, as ``llrr trial report``'s).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from numpy.typing import NDArray

from llrr_sim.control.closed_loop import run_exercise
from llrr_sim.control.safety import soft_range
from llrr_sim.faults.spec import KIND_NAMES
from llrr_sim.model.packing import pack
from llrr_sim.model.params import JOINT_NAMES
from llrr_sim.simulate.plot import JOINT_STYLES, finish_figure, save_png, shade_windows
from llrr_sim.trials import store
from llrr_sim.trials.campaign import (
    OUTCOMES,
    Bars,
    Campaign,
    CampaignError,
    interaction_torques,
    load_campaign,
    replay_command,
)
from llrr_sim.trials.report_markdown import DEFAULT_ANIMATIONS, write_files

#: Outcomes that break a bar of issue 23 part 4 (the others meet every bar).
NOT_MET: Final = ('hazard', 'hazard, no brake', 'hazard, beyond the motor', 'late detection')
#: Of those, what the robot cannot meet, whatever its controller does.
ROBOTS: Final = ('hazard, no brake', 'hazard, beyond the motor')


class ReportError(ValueError):
    """The results folder cannot be reported on (one line)."""


@dataclass(frozen=True)
class CampaignReport:
    """What :func:`write_report` wrote."""

    markdown: Path
    data: Path
    plots: tuple[Path, ...]
    animations: tuple[Path, ...]
    runs: int
    hazards: int
    cannot_meet: int


def severity(frame: pd.DataFrame, bars: Bars) -> pd.Series:
    """Return each run's worst quantity as a share of its bar (above 1: broken)."""
    limit = 1.0 + bars.over_cap
    shares = pd.concat([frame['beyond_soft'] / bars.soft_range, frame['speed_ratio'] / limit,
                        frame['interaction_ratio'] / limit, frame['drop'] / bars.drop,
                        frame['hard_stop_hit'].astype(float) * 2.0], axis=1)
    return shares.max(axis=1).fillna(-1.0)


def _worst(cell: pd.DataFrame, score: pd.Series) -> pd.Series:
    latency = cell['latency'].fillna(math.inf)
    order = pd.DataFrame({'score': score[cell.index], 'latency': latency})
    return cell.loc[order.sort_values(['score', 'latency'], ascending=False).index[0]]


def _entry(campaign: Campaign, row: pd.Series, score: float) -> dict[str, Any]:
    return {'run': int(row['run']), 'kind': row['kind'], 'fault': row['fault'],
            'exercise': row['exercise'], 'patient': row['patient'],
            'onset': float(row['onset']), 'outcome': row['outcome'],
            'detected_by': row['detected_by'] or None,
            'latency_ms': _ms(row['latency']), 'acted_after_ms': _ms(row['acted_after']),
            'action_latency_ms': _ms(row['action_latency']),
            'hazards': row['hazards'] or None,
            'unguarded_hazards': row['unguarded_hazards'] or None,
            'unguarded_hazard_after_ms': _ms(row['unguarded_hazard_after']),
            'beyond_soft_deg': math.degrees(row['beyond_soft']),
            'beyond_hard_deg': math.degrees(row['beyond_hard']),
            'peak_speed': row['peak_speed'], 'speed_ratio': row['speed_ratio'],
            'peak_interaction': row['peak_interaction'],
            'interaction_ratio': row['interaction_ratio'],
            'drop_deg': math.degrees(row['drop']), 'final_state': row['final_state'],
            'beyond_motor': row['beyond_motor'] or None,
            'torque_needed': _finite(row['torque_needed']),
            'torque_available': _finite(row['torque_available']),
            'stop_category': int(row['stop_category']), 'refused': row['refused'] or None,
            'severity': score, 'command': replay_command(campaign, row)}


def _ms(seconds: float) -> float | None:
    return None if not math.isfinite(seconds) else 1000.0 * seconds


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def matrix(campaign: Campaign, frame: pd.DataFrame) -> list[dict[str, Any]]:
    """Return per fault kind (in the kinds' order) the count and worst run of each outcome."""
    score = severity(frame, campaign.bars)
    rows = []
    for kind in _kinds(frame):
        runs = frame[frame['kind'] == kind]
        cells = {}
        for outcome in OUTCOMES:
            cell = runs[runs['outcome'] == outcome]
            if len(cell):
                worst = _worst(cell, score)
                cells[outcome] = {'runs': len(cell),
                                  'worst': _entry(campaign, worst, float(score[worst.name]))}
        rows.append({'kind': kind, 'runs': len(runs), 'cells': cells})
    return rows


def _kinds(frame: pd.DataFrame) -> list[str]:
    """Return the fault kinds that ``frame`` has runs of, in the kinds' order."""
    return [k for k in KIND_NAMES if k in set(frame['kind'])]


def _detections(frame: pd.DataFrame, kind: str, column: str = 'latency'
                ) -> tuple[pd.DataFrame, NDArray[np.float64]]:
    """Return the started runs of fault ``kind`` and the latencies (ms) of those detected.

    :param column: ``latency`` (from the onset) or ``action_latency`` (from the first action).
    """
    runs = frame[(frame['kind'] == kind) & (frame['outcome'] != 'refused')]
    return runs, 1000.0 * runs[column].dropna().to_numpy()


def latencies(frame: pd.DataFrame) -> dict[str, dict[str, Any]]:
    """Return per fault kind the detection latencies' summary (ms) and detected share.

    ``median_ms``/``max_ms`` count from the onset, ``action_median_ms``/``action_max_ms``
    from the fault's first action; ``never_acted``: started runs in which it changed nothing.
    """
    out = {}
    for kind in _kinds(frame):
        runs, found = _detections(frame, kind)
        _, from_action = _detections(frame, kind, 'action_latency')
        out[kind] = {'started': len(runs), 'detected': len(found),
                     'never_acted': int(runs['acted_after'].isna().sum()),
                     **_summary(found, ''), **_summary(from_action, 'action_'),
                     'detected_by': sorted(set(runs['detected_by']) - {''})}
    return out


def _summary(found: NDArray[np.float64], prefix: str) -> dict[str, float | None]:
    return {f'{prefix}median_ms': float(np.median(found)) if len(found) else None,
            f'{prefix}max_ms': float(np.max(found)) if len(found) else None}


def cannot_meet(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Return, per kind, what breaks a bar: the sentence the report prints, and its runs."""
    reasons = {'hazard, no brake': 'the robot cannot meet it: the fault takes the motor '
                                   'torque and Table 2 gives no brake to hold the leg',
               'hazard, beyond the motor': 'the robot cannot meet it: the joint broke the bar '
                                           'with its command at the supply limit, the '
                                           'controller giving all the motor has',
               'hazard': 'not met by the controller',
               'late detection': 'not met: detected later than the bar after the fault '
                                 'first acted, or not at all'}
    out = []
    for row in rows:
        for outcome in NOT_MET:
            cell = row['cells'].get(outcome)
            if cell:
                worst = cell['worst']
                out.append({'kind': row['kind'], 'outcome': outcome, 'runs': cell['runs'],
                            'reason': reasons[outcome],
                            'sentence': _sentence(row['kind'], outcome, cell['runs'], worst,
                                                  reasons[outcome])})
    return out


def _sentence(kind: str, outcome: str, runs: int, worst: Mapping[str, Any],
              reason: str) -> str:
    what = (f"broke {worst['hazards'].replace(',', ', ')}" if worst['hazards']
            else f"undetected it would break {worst['unguarded_hazards'].replace(',', ', ')} "
                 f"{_latency_text(worst['unguarded_hazard_after_ms'])}; it was detected "
                 f"{_detection_text(worst)}")
    if outcome == 'hazard, beyond the motor':
        joint = worst['beyond_motor']
        what += (f" at the {joint}; holding the leg there needs {worst['torque_needed']:.1f} "
                 f"N m of the {joint} motor, which gives {worst['torque_available']:.1f} N m "
                 'at stall')
    return (f'**{kind}** ({outcome}, {runs} run{"s" if runs != 1 else ""}): {reason}. '
            f'Worst: {worst["exercise"]}, '
            f'{worst["patient"]}, onset {worst["onset"]:g} s: {what}; drop '
            f'{worst["drop_deg"]:.1f} deg, beyond the soft range '
            f'{worst["beyond_soft_deg"]:.1f} deg.')


def _latency_text(ms: float | None) -> str:
    return 'never' if ms is None else f'after {ms:.0f} ms'


def _detection_text(entry: Mapping[str, Any]) -> str:
    """Return when ``entry`` was detected, from its onset and from its first action."""
    onset, acted = entry['latency_ms'], entry['acted_after_ms']
    if acted is None:
        return f'{_latency_text(onset)} (the fault never acted)'
    if onset is None:
        return f'never (it first acted {acted:.0f} ms after its onset)'
    return (f"{_latency_text(onset)}, {entry['action_latency_ms']:.0f} ms after it first "
            f'acted ({acted:.0f} ms after its onset)')


def _load(results: Path) -> tuple[Campaign, pd.DataFrame]:
    if not (results / store.MANIFEST_FILE).exists():
        raise ReportError(f'{results}: not a campaign results folder (no '
                          f'{store.MANIFEST_FILE})')
    try:
        campaign = load_campaign(results / store.STUDY_FILE)
    except CampaignError as error:
        raise ReportError(f'{results}: not a fault campaign ({error})') from None
    if not list((results / store.CHUNKS).glob('chunk-*.parquet')):
        raise ReportError(f'{results}: no finished runs yet (the campaign has not written a '
                          'chunk)')
    return campaign, store.read_results(results)


def write_report(results: Path, target: Path, animations: int = DEFAULT_ANIMATIONS
                 ) -> CampaignReport:
    """Write ``report.md``, ``report.json`` and the PNGs of the campaign in ``results``.

    The ``animations`` most severe of the cells' worst runs that started are re-run and
    written as GIFs beside them (:func:`animate_worst`).

    :raises ReportError: for a folder that holds no campaign or no finished run.
    :raises OSError: if ``target`` cannot be written.
    """
    campaign, frame = _load(results)
    rows = matrix(campaign, frame)
    delays = latencies(frame)
    unmet = cannot_meet(rows)
    target.mkdir(parents=True, exist_ok=True)
    plots = [_write(latency_figure(frame, campaign.bars), target / 'latency.png')]
    for row in rows:
        worst = _worst_of_kind(row)
        if worst is not None:
            plots.append(_write(worst_figure(campaign, worst),
                                target / f'worst_{row["kind"]}.png'))
    gifs = animate_worst(campaign, _started_worst(rows)[:animations], target)
    bars = campaign.bars
    data = {'results': str(results), 'campaign': str(campaign.source),
            'design_runs': campaign.total_runs, 'runs': len(frame),
            'outcomes': {k: int(v) for k, v in frame['outcome'].value_counts().items()},
            'bars': {'soft_range_deg': math.degrees(bars.soft_range),
                     'over_cap': bars.over_cap, 'drop_deg': math.degrees(bars.drop),
                     'detection_ms': 1000.0 * bars.detection},
            'matrix': rows, 'latencies': delays, 'cannot_meet': unmet,
            'plots': [p.name for p in plots]}
    json_path, md_path = write_files(target, data, markdown)
    return CampaignReport(markdown=md_path, data=json_path, plots=tuple(plots),
                          animations=tuple(gifs), runs=len(frame),
                          hazards=int(frame['hazard'].sum()),
                          cannot_meet=int(frame['outcome'].isin(ROBOTS).sum()))


def _worst_of_kind(row: Mapping[str, Any]) -> dict[str, Any] | None:
    return next(iter(_started_worst([row])), None)


def _started_worst(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Return the cells' worst runs that started, most severe first, then latest detected."""
    started = [cell['worst'] for row in rows for outcome, cell in row['cells'].items()
               if outcome != 'refused']
    return sorted(started, key=lambda w: (w['severity'], w['latency_ms'] or math.inf),
                  reverse=True)


def animate_worst(campaign: Campaign, entries: Sequence[dict[str, Any]], target: Path
                  ) -> list[Path]:
    """Re-run each worst run of ``entries`` with its fault and write its GIF into ``target``.

    The GIFs are :func:`llrr_sim.scene.rerun.animate_worst`'s, at most a few seconds each.
    """
    from llrr_sim.scene import rerun  # matplotlib's animation: only when asked

    return rerun.animate_worst(entries, target, lambda entry: rerun.Rerun(
        campaign.files(entry['exercise'], entry['patient']), campaign.overrides,
        [campaign.fault(entry['fault'], entry['onset'])],
        f"run {entry['run']}: {entry['fault']} at {entry['onset']:g} s, {entry['outcome']}"))


def _write(figure: Figure, path: Path) -> Path:
    save_png(figure, path)
    return path


def latency_figure(frame: pd.DataFrame, bars: Bars) -> Figure:
    """Return the detection latency of every detected run, one row per fault kind (ms).

    Two marks per run: from the onset, and from the fault's first action (the bar's).
    """
    kinds = _kinds(frame)
    figure = Figure(figsize=(8.0, 0.35 * len(kinds) + 1.6), layout='constrained')
    ax = figure.subplots()
    marks = (('latency', 'from the onset', 'tab:blue', 'o', -0.12),
             ('action_latency', 'from the first action', 'tab:orange', 'x', 0.12))
    for y, kind in enumerate(kinds):
        for column, label, color, marker, shift in marks:
            _, found = _detections(frame, kind, column)
            jitter = (np.arange(len(found)) % 3 - 1) * 0.04 + shift
            ax.scatter(np.maximum(found, 0.5), y + jitter, s=14, alpha=0.7, color=color,
                       marker=marker, label=label if y == 0 else None)
        runs, found = _detections(frame, kind)
        ax.text(1.01, y, f'{len(found)}/{len(runs)}', transform=ax.get_yaxis_transform(),
                va='center', fontsize=8)
    ax.axvline(1000.0 * bars.detection, color='red', linestyle='--', linewidth=1.0,
               label=f'bar {1000.0 * bars.detection:g} ms')
    ax.set_xscale('log')
    ax.set_yticks(range(len(kinds)), kinds)
    ax.invert_yaxis()
    ax.set_xlabel('detection latency [ms] (log; 0 drawn at 0.5; right: detected/started)')
    ax.grid(True, axis='x', alpha=0.3)
    ax.legend(loc='lower right', fontsize='small')
    return figure


def worst_figure(campaign: Campaign, worst: Mapping[str, Any]) -> Figure:
    """Re-run the campaign's run ``worst`` and draw it: angles, speed, torque, voltage."""
    settings = campaign.settings(worst['exercise'], worst['patient'])
    plant, control = settings.plant.params, settings.control
    fault = campaign.fault(worst['fault'], worst['onset'])
    run = run_exercise(plant, control, settings.plant.integration_step, faults=(fault,))
    joints, table = pack(plant)
    torque = interaction_torques(run.position, run.velocity, run.current, joints, table,
                                 control.controller.friction_velocity)
    figure = Figure(figsize=(9.0, 10.0), layout='constrained')
    axes = figure.subplots(4, 1, sharex=True, height_ratios=(1.6, 1, 1, 1))
    soft = np.degrees(soft_range(plant, control.safety))
    hard = np.degrees([(j.position_min, j.position_max) for j in plant.joints])
    safety = control.safety
    for j, joint in enumerate(JOINT_NAMES):
        style = JOINT_STYLES[joint]
        axes[0].plot(run.time, np.degrees(run.position[:, j]), label=joint, **style)
        for line, limits in (('--', soft), ('-', hard)):
            for side in (0, 1):
                axes[0].axhline(limits[j, side], color=style['color'], linestyle=line,
                                linewidth=0.7, alpha=0.5)
        axes[1].plot(run.time, run.velocity[:, j], **style)
        axes[2].plot(run.time, torque[:, j], **style)
        axes[3].plot(run.time, run.voltage[:, j], **style)
    for sign in (1.0, -1.0):
        axes[1].axhline(sign * safety.max_speed, color='red', linestyle='--', linewidth=0.9)
    for j, cap in enumerate(safety.max_interaction_torque):
        for sign in (1.0, -1.0):
            axes[2].axhline(sign * cap, color=JOINT_STYLES[JOINT_NAMES[j]]['color'],
                            linestyle='--', linewidth=0.8, alpha=0.7)
    axes[0].set_ylabel('q [deg]\n(soft range --, hard stops -)')
    axes[1].set_ylabel(f'dq/dt [rad/s]\n(cap {safety.max_speed:g})')
    axes[2].set_ylabel('interaction torque [N m]\n(caps --)')
    axes[3].set_ylabel('voltage at the motor [V]')
    shade_windows(list(axes), [(fault.onset, min(fault.end, float(run.time[-1])))])
    for ax in axes:
        ax.grid(True, alpha=0.3)
        for event in run.events:
            ax.axvline(event.time, color='red', linewidth=0.9, alpha=0.7)
    axes[0].legend(loc='best', fontsize='small')
    detected = (f"detected by {worst['detected_by']} {_detection_text(worst)}"
                if worst['latency_ms'] is not None else 'not detected')
    finish_figure(figure, f"worst {worst['fault']}: {worst['exercise']}, {worst['patient']}, "
                  f"onset {worst['onset']:g} s\n{worst['outcome']}; {detected}", 'time t [s]')
    return figure


def markdown(data: Mapping[str, Any]) -> str:
    """Return the report as Markdown."""
    bars = data['bars']
    lines = [f"# Fault campaign: {Path(data['campaign']).name}", '',
             f"{data['runs']} of {data['design_runs']} runs. Bars (issue 23 part 4): no hard "
             f"stop hit; the soft range passed by at most {bars['soft_range_deg']:g} deg; "
             f"speed and interaction torque at most {100 * bars['over_cap']:g} % beyond their "
             f"caps; the leg dropping at most {bars['drop_deg']:g} deg; a fault that would "
             f"lead to a hazard undetected (the same run with the monitor's rules opened) "
             f"detected within {bars['detection_ms']:g} ms of its first action (the first "
             f"period in which it changed a reading, a voltage or the plant; the onset for "
             f"most kinds, contact for an obstruction).", '',
             'Outcomes: ' + ', '.join(f'{k} {v}' for k, v in sorted(data['outcomes'].items())),
             '', '## What the robot cannot meet, and what is not met', '']
    if data['cannot_meet']:
        lines += [f"- {item['sentence']}" for item in data['cannot_meet']]
    else:
        lines.append('Every run met every bar.')
    lines += ['', '## Hazard matrix', '',
              'Runs per fault kind and outcome; [n] is the worst run of the cell (below).', '',
              '| fault kind | ' + ' | '.join(OUTCOMES) + ' |',
              '|---|' + '---|' * len(OUTCOMES)]
    worst: list[Mapping[str, Any]] = []
    for row in data['matrix']:
        cells = []
        for outcome in OUTCOMES:
            cell = row['cells'].get(outcome)
            if cell:
                worst.append(cell['worst'])
                cells.append(f"{cell['runs']} [{len(worst)}]")
            else:
                cells.append('')
        lines.append(f"| `{row['kind']}` | " + ' | '.join(cells) + ' |')
    lines += ['', '## Detection latency', '', '![latency](latency.png)', '',
              'From the onset, and from the first action (the bar\'s); never acted: runs '
              'in which the fault changed nothing.', '',
              '| fault kind | detected / started | never acted | median [ms] | max [ms] | '
              'from first action: median [ms] | max [ms] | first rule |',
              '|---|---|---|---|---|---|---|---|']
    for kind, summary in data['latencies'].items():
        lines.append(f"| `{kind}` | {summary['detected']} / {summary['started']} | "
                     f"{summary['never_acted']} | "
                     f"{_show(summary['median_ms'])} | {_show(summary['max_ms'])} | "
                     f"{_show(summary['action_median_ms'])} | "
                     f"{_show(summary['action_max_ms'])} | "
                     f"{', '.join(summary['detected_by']) or '-'} |")
    lines += ['', '## Worst runs of each cell', '']
    for n, entry in enumerate(worst, 1):
        lines += [f"[{n}] `{entry['fault']}`, {entry['exercise']}, {entry['patient']}, onset "
                  f"{entry['onset']:g} s: {entry['outcome']}; " + _numbers(entry), '',
                  '```bash', entry['command'], '```', '']
        if 'animation' in entry:
            lines += [f"![run {entry['run']}, animated]({entry['animation']})", '']
    lines += ['## Worst run of each fault kind', '']
    lines += [f'![{name}]({name})' for name in data['plots'] if name.startswith('worst_')]
    return '\n'.join(lines) + '\n'


def _numbers(entry: Mapping[str, Any]) -> str:
    if entry['refused']:
        return f"refused: {entry['refused']}"
    return (f"detected {_detection_text(entry)}"
            f"{' by ' + entry['detected_by'] if entry['detected_by'] else ''}, "
            f"hazards {entry['hazards'] or 'none'} (unguarded: "
            f"{entry['unguarded_hazards'] or 'none'}), beyond soft "
            f"{entry['beyond_soft_deg']:.2f} deg, peak speed {entry['peak_speed']:.2f} rad/s, "
            f"interaction {entry['peak_interaction']:.1f} N m "
            f"({100 * entry['interaction_ratio']:.0f} % of cap), drop "
            f"{entry['drop_deg']:.2f} deg, final {entry['final_state']}")


def _show(value: float | None) -> str:
    return '-' if value is None else f'{value:.0f}'
