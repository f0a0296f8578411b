"""What ``llrr identify`` leaves: the params file, the printed tables, the report PNG."""

from __future__ import annotations

import datetime
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from llrr_msgs_py.names import PLANT_NODE
from llrr_sim.identify.fit import ChannelStats, FitResult, Prediction
from llrr_sim.identify.shadow import Thresholds
from llrr_sim.model.params import JOINT_NAMES

#: Node name of the shadow twin; its section of the output holds the monitor's thresholds.
SHADOW_NODE = 'llrr_shadow'


def shown(value: float, sigma: float) -> str:
    """Return ``value`` to the digits its uncertainty resolves (at least 6, two of sigma)."""
    digits = 6
    if math.isfinite(sigma) and sigma > 0.0 and value != 0.0:
        digits = max(digits, math.ceil(math.log10(abs(value) / sigma)) + 2)
    return f'{value:.{min(digits, 17)}g}'


def _list(values: np.ndarray) -> str:
    return '[' + ', '.join(f'{v:.6g}' for v in values) + ']'


def params_document(result: FitResult, thresholds: Thresholds, *, base_files: Sequence[str],
                    bags: Sequence[str], integration_step: float, resync_period: float,
                    window: float) -> str:
    """Return the output params file: identified values over the base, shadow thresholds."""
    when = datetime.datetime.now(datetime.UTC).strftime('%Y-%m-%d %H:%M UTC')
    lines = [f'# Identified by llrr identify, {when}, from {", ".join(bags)}.',
             f'# Overlays {", ".join(base_files) or "the defaults (Table 2)"}: give both, base '
             'first (--params-file BASE --params-file THIS).',
             '# Each value is the fit; the comment its standard uncertainty (one sigma).']
    unidentified = [e.name for e in result.estimates if not e.identified]
    if unidentified:
        lines.append('# Not identified (base value kept): ' + ', '.join(unidentified))
    lines += [f'/**/{PLANT_NODE}:', '  ros__parameters:']
    for joint in JOINT_NAMES:
        found = [e for e in result.estimates if e.identified and e.name.startswith(joint + '.')]
        if not found:
            continue
        lines.append(f'    {joint}:')
        for e in found:
            field = e.name.split('.', 1)[1]
            lines.append(f'      {field}: {shown(e.value, e.sigma)}   # +- {e.sigma:.2g} '
                         f'({100 * e.sigma / abs(e.value):.2g} %), base {e.base:.6g}')
    lines += [f'/**/{SHADOW_NODE}:', '  ros__parameters:',
              f'    integration_step: {integration_step:g}',
              f'    resync_period: {resync_period:g}', f'    window: {window:g}',
              f'    warn_position: {_list(thresholds.warn_position)}   # rad, windowed rms',
              f'    error_position: {_list(thresholds.error_position)}']
    if thresholds.warn_current is not None and thresholds.error_current is not None:
        lines += [f'    warn_current: {_list(thresholds.warn_current)}   # A, windowed rms',
                  f'    error_current: {_list(thresholds.error_current)}']
    return '\n'.join(lines) + '\n'


def estimate_table(result: FitResult) -> list[str]:
    """One line per parameter: fitted value, uncertainty, base, or why not identified."""
    lines = [f'{"parameter":28s} {"value":>11s} {"sigma":>10s} {"base":>10s}']
    for e in result.estimates:
        if e.identified:
            lines.append(f'{e.name:28s} {shown(e.value, e.sigma):>11s} {e.sigma:10.2g} '
                         f'{e.base:10.6g}')
        else:
            lines.append(f'{e.name:28s} {"unidentified":>11s} {"":10s} {e.base:10.6g}  '
                         f'{e.note}')
    return lines


def stats_table(label: str, stats: ChannelStats, noise_position: np.ndarray,
                noise_current: np.ndarray | None) -> list[str]:
    """Per joint rms and fit percentage, and the rms over the noise floor."""
    lines = [f'{label}: {"joint":6s} {"pos rms [rad]":>13s} {"fit %":>7s} {"/noise":>7s}'
             + (f' {"cur rms [A]":>11s} {"fit %":>7s} {"/noise":>7s}'
                if stats.current_rms is not None else '')]
    for j, joint in enumerate(JOINT_NAMES):
        line = (f'{" " * len(label)}  {joint:6s} {stats.position_rms[j]:13.3g} '
                f'{stats.position_fit[j]:7.2f} {stats.position_rms[j] / noise_position[j]:7.2f}')
        if stats.current_rms is not None and stats.current_fit is not None \
                and noise_current is not None:
            line += (f' {stats.current_rms[j]:11.3g} {stats.current_fit[j]:7.2f} '
                     f'{stats.current_rms[j] / noise_current[j]:7.2f}')
        lines.append(line)
    return lines


def write_report(path: Path | str, panels: Sequence[tuple[str, Sequence[Prediction]]]) -> None:
    """Measured against twin and residuals (positions, currents) for each labelled set.

    A residual is measured minus twin: positive where the robot went further (or drew more
    current) than the identified twin predicts.
    """
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    has_current = all(p.current is not None for _, preds in panels for p in preds)
    rows = 4 if has_current else 2
    fig, axes = plt.subplots(rows, len(panels), figsize=(7 * len(panels), 2.6 * rows),
                             squeeze=False, sharex='col')
    colours = ('tab:blue', 'tab:orange', 'tab:green')
    for c, (label, predictions) in enumerate(panels):
        first = predictions[0]
        time = first.time - first.time[0, 0]
        for j, joint in enumerate(JOINT_NAMES):
            for s in range(len(time)):
                keyword = {'label': joint} if s == 0 else {}
                axes[0, c].plot(time[s], first.position[s, :, j], color=colours[j], lw=1.2,
                                **keyword)
                axes[0, c].plot(time[s], first.simulated_position[s, :, j], color='k',
                                lw=0.6, ls='--')
                axes[1, c].plot(time[s], 1e3 * (first.position[s, :, j]
                                                - first.simulated_position[s, :, j]),
                                color=colours[j], lw=0.6)
                if has_current and first.current is not None \
                        and first.simulated_current is not None:
                    axes[2, c].plot(time[s], first.current[s, :, j], color=colours[j], lw=0.8)
                    axes[2, c].plot(time[s], first.simulated_current[s, :, j], color='k',
                                    lw=0.5, ls='--')
                    axes[3, c].plot(time[s], first.current[s, :, j]
                                    - first.simulated_current[s, :, j], color=colours[j],
                                    lw=0.5)
        axes[0, c].set_title(f'{label}: {Path(first.name).name} (measured coloured, twin '
                             'dashed, segments from measured states)', fontsize=9)
        axes[0, c].set_ylabel('position [rad]')
        axes[1, c].set_ylabel('residual q - q_twin [mrad]')
        if has_current:
            axes[2, c].set_ylabel('current [A]')
            axes[3, c].set_ylabel('residual i - i_twin [A]')
        axes[-1, c].set_xlabel('time [s]')
        axes[0, c].legend(loc='upper right', fontsize=8)
    fig.suptitle('Identified twin against the measurements; residual = measured - twin '
                 '(positive: the robot went further or drew more current)', fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
