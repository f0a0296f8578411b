"""What ``llrr-exercise`` writes: the CSV log, the JSON report and the PNG plot."""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Final, TextIO

import numpy as np
from matplotlib.figure import Figure

from llrr_sim.control.closed_loop import ExerciseRun
from llrr_sim.model.params import JOINT_NAMES
from llrr_sim.simulate.output import write_csv_columns
from llrr_sim.simulate.plot import AXIS_LABELS, JOINT_STYLES, finish_figure

# Per joint, in this order; units rad, rad, rad/s, V, A.
QUANTITIES: Final = ('reference', 'position', 'velocity', 'voltage', 'current')
CSV_COLUMNS: Final = ('time', *(f'{joint}_{quantity}' for joint in JOINT_NAMES
                                for quantity in QUANTITIES))


def write_csv(run: ExerciseRun, stream: TextIO) -> None:
    """Write one row per control period, :data:`CSV_COLUMNS`, exact floats (``repr``)."""
    columns = [run.time]
    for j in range(len(JOINT_NAMES)):
        columns.extend(getattr(run, quantity)[:, j] for quantity in QUANTITIES)
    write_csv_columns(dict(zip(CSV_COLUMNS, columns, strict=True)), stream)


def report(run: ExerciseRun, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """Return the report: per-joint metrics, outcome, safety events, supply energy.

    ``rms_error``/``max_error`` (rad) over the whole run, ``peak_current`` (A),
    ``peak_voltage`` (V), as the compiled loop reduced them (the numbers a batch keeps);
    ``safety_events`` at their onsets.
    """
    metrics = {'rms_error': run.rms_error, 'max_error': run.max_error,
               'peak_current': run.peak_current, 'peak_voltage': run.peak_voltage}
    joints = {joint: {name: float(values[j]) for name, values in metrics.items()}
              for j, joint in enumerate(JOINT_NAMES)}
    events = [{**dataclasses.asdict(event),
               'value': event.value if math.isfinite(event.value) else None}
              for event in run.events]
    return {'joints': joints, 'completed': run.completed, 'repetitions': run.repetitions,
            'safety_events': events, 'supply_energy': run.supply_energy,
            'duration': float(run.time[-1]), 'rejected_inputs': run.rejected, **(extra or {})}


def figure(run: ExerciseRun, title: str) -> Figure:
    """Return the plot: reference vs actual, error, voltage, current; events marked.

    The reference is the wide pale line behind each joint's angle; safety events are red
    vertical lines, named in the top panel.
    """
    fig = Figure(figsize=(9.0, 11.0), layout='constrained')
    axes = fig.subplots(4, 1, sharex=True)
    for j, joint in enumerate(JOINT_NAMES):
        style = JOINT_STYLES[joint]
        axes[0].plot(run.time, np.degrees(run.reference[:, j]), color=style['color'],
                     linewidth=5.0, alpha=0.25, solid_capstyle='butt')
        axes[0].plot(run.time, np.degrees(run.position[:, j]), label=joint, **style)
        axes[1].plot(run.time, np.degrees(run.error[:, j]), label=joint, **style)
        axes[2].plot(run.time, run.voltage[:, j], label=joint, **style)
        axes[3].plot(run.time, run.current[:, j], label=joint, **style)
    labels = ('angle q [deg]\n(pale: reference)', 'error q_ref - q [deg]',
              AXIS_LABELS['voltage'], AXIS_LABELS['current'])
    for ax, label in zip(axes, labels, strict=True):
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
        for event in run.events:
            ax.axvline(event.time, color='red', linewidth=1.0, alpha=0.7)
    for k, event in enumerate(run.events):
        axes[0].annotate(f' {event.kind}\n {event.joint}', (event.time, 0.98 - 0.16 * (k % 5)),
                         xycoords=('data', 'axes fraction'), color='red', fontsize=8,
                         ha='left', va='top')
    finish_figure(fig, title, 'time t [s]')
    return fig
