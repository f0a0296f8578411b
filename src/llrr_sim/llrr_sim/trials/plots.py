"""The PNG plots of a study report: error against body size, the outcome map, Sobol bars."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Final

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

from llrr_sim.model.params import JOINT_NAMES
from llrr_sim.simulate.plot import JOINT_STYLES, save_png
from llrr_sim.trials.sensitivity import Indices

#: Marker colour of each run outcome that is not a safety event kind.
OUTCOME_COLOURS = {'pass': 'tab:green', 'rms over bar': 'tab:orange',
                   'not completed': 'tab:brown'}
EVENT_COLOURS = ('tab:red', 'tab:purple', 'tab:pink', 'tab:olive', 'tab:cyan', 'black')
REFUSED_COLOURS = ('0.45', '0.7', '0.25')
#: Run markers: large and opaque enough to see one run, edged so that overlaps stay apart.
MARKER: Final[dict[str, Any]] = {'s': 22, 'alpha': 0.8, 'edgecolors': 'white', 'linewidths': 0.4}


def _label(name: str, units: Mapping[str, str]) -> str:
    unit = units.get(name, '')
    return f'{name} [{unit}]' if unit else name


def outcome_colours(outcomes: Sequence[str]) -> dict[str, str]:
    """Return a colour per outcome: fixed ones first, then events, then refusals (greys)."""
    colours: dict[str, str] = {}
    events = iter(EVENT_COLOURS)
    refusals = iter(REFUSED_COLOURS)
    for outcome in sorted(set(outcomes)):
        if outcome in OUTCOME_COLOURS:
            colours[outcome] = OUTCOME_COLOURS[outcome]
        elif outcome.startswith('refused'):
            colours[outcome] = next(refusals, '0.5')
        else:
            colours[outcome] = next(events, 'black')
    return colours


def error_figure(frame: pd.DataFrame, axes: Sequence[str], bar: Sequence[float],
                 units: Mapping[str, str]) -> Figure:
    """Return the rms tracking error of each joint against each of ``axes`` (log scale).

    Runs that were refused have no error: they are drawn as grey ticks under the data. Each
    distinct bar is one line, named with every joint it applies to.
    """
    figure = Figure(figsize=(5.0 * len(axes), 4.8), layout='constrained')
    panels = figure.subplots(1, len(axes), squeeze=False, sharey=True)[0]
    refused = frame['refused'] != ''
    errors = np.degrees(np.array([frame[f'{j}.rms_error'] for j in JOINT_NAMES]))
    finite = errors[np.isfinite(errors) & (errors > 0)]
    floor = float(finite.min()) / 2 if finite.size else 1e-3
    bars: dict[float, list[str]] = {}
    for joint, value in zip(JOINT_NAMES, np.degrees(bar), strict=True):
        bars.setdefault(round(float(value), 9), []).append(joint)
    for ax, name in zip(panels, axes, strict=True):
        x = frame[name].to_numpy(dtype=float)
        for index, joint in enumerate(JOINT_NAMES):
            ax.scatter(x, errors[index], color=JOINT_STYLES[joint]['color'],
                       label=f'{joint} rms error', **MARKER)
        for value, joints in bars.items():
            style = JOINT_STYLES[joints[0]] if len(joints) == 1 else {'color': '0.2'}
            ax.axhline(value, color=style['color'], linewidth=1.2, linestyle='--',
                       label=f'bar {", ".join(joints)}: {value:g} deg')
        if refused.any():
            ax.scatter(x[refused.to_numpy()], np.full(int(refused.sum()), floor), marker='|',
                       color='0.4', s=40, label='refused (no error)')
        _degree_log_axis(ax)
        ax.set_xlabel(_label(name, units))
        ax.grid(True, alpha=0.3, which='both')
    panels[0].set_ylabel('rms tracking error [deg]')
    figure.legend(*panels[0].get_legend_handles_labels(), loc='outside lower center',
                  ncols=3, fontsize='small')
    figure.suptitle('Tracking error against body size')
    return figure


def _degree_log_axis(ax: Axes) -> None:
    """Log scale with plain numbers at the decades (0.1, 1, 10 deg, not 10^-1, 10^0)."""
    ax.set_yscale('log')
    ax.yaxis.set_major_locator(LogLocator(base=10.0, subs=(1.0, 2.0, 5.0)))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda value, _: f'{value:g}'))
    ax.yaxis.set_minor_formatter(NullFormatter())


def outcome_figure(frame: pd.DataFrame, outcomes: pd.Series, axes: Sequence[str],
                   units: Mapping[str, str]) -> Figure:
    """Return the map of run outcomes (pass, over the bar, event kind, refusal) on ``axes``."""
    figure = Figure(figsize=(8.0, 5.0), layout='constrained')
    ax = figure.subplots()
    colours = outcome_colours(list(outcomes))
    x, y = (frame[name].to_numpy(dtype=float) for name in axes)
    counts = outcomes.value_counts()
    for outcome, colour in sorted(colours.items(), key=lambda item: -counts[item[0]]):
        chosen = (outcomes == outcome).to_numpy()  # the rarest outcomes drawn last, on top
        ax.scatter(x[chosen], y[chosen], color=colour, label=f'{outcome} ({int(chosen.sum())})',
                   **MARKER)
    ax.set_xlabel(_label(axes[0], units))
    ax.set_ylabel(_label(axes[1], units))
    ax.grid(True, alpha=0.3)
    figure.legend(loc='outside right upper', fontsize='small', title='outcome (runs)')
    figure.suptitle('Outcome of each run: safety events and refusals')
    return figure


def sobol_figure(results: Sequence[Indices]) -> Figure:
    """Return one bar panel per metric: first-order and total indices with their intervals."""
    columns = min(3, len(results))
    rows = -(-len(results) // columns)
    names = results[0].parameters
    figure = Figure(figsize=(4.6 * columns, 0.9 + (1.2 + 0.28 * len(names)) * rows),
                    layout='constrained')
    panels = figure.subplots(rows, columns, squeeze=False, sharey=True).ravel()
    position = np.arange(len(names))
    for ax, result in zip(panels, results, strict=False):
        ax.barh(position - 0.2, result.first, height=0.4, xerr=result.first_ci,
                color='tab:blue', label='first order S1', capsize=2)
        if result.total is not None:
            ax.barh(position + 0.2, result.total, height=0.4, xerr=result.total_ci,
                    color='tab:orange', label='total ST', capsize=2)
        ax.axvline(0.0, color='0.3', linewidth=0.8)
        ax.set_title(f'{result.metric} ({result.method}, {result.used} runs)',
                     fontsize='medium')
        ax.set_xlim(-0.1, 1.05)
        ax.set_xlabel('index: share of the variance')
        ax.grid(True, axis='x', alpha=0.3)
    for ax in panels[len(results):]:
        ax.set_visible(False)
    panels[0].set_yticks(position, names)
    panels[0].invert_yaxis()
    figure.legend(*panels[0].get_legend_handles_labels(), loc='outside lower center', ncols=2,
                  fontsize='small')
    figure.suptitle('Sensitivity indices (error bars: 95 % confidence intervals)')
    return figure


def write(figure: Figure, target: Path) -> Path:
    """Save ``figure`` as PNG to ``target``; return ``target``."""
    save_png(figure, target)
    return target
