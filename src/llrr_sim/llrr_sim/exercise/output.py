"""What ``llrr-exercise`` writes: the CSV log, the JSON report and the PNG plot."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any, Final, TextIO

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from llrr_sim.control.closed_loop import ExerciseRun
from llrr_sim.control.config import SafetyConfig
from llrr_sim.control.safety import soft_range
from llrr_sim.faults.spec import Fault
from llrr_sim.model.params import JOINT_NAMES, PlantParams
from llrr_sim.patient.elastic import ANATOMICAL, FRAME_OFFSET, FRAME_SIGN
from llrr_sim.simulate.output import write_csv_columns
from llrr_sim.simulate.plot import (
    AXIS_LABELS,
    JOINT_STYLES,
    finish_figure,
    pad_time_axis,
    shade_windows,
)

# Per joint, in this order; units rad, rad, rad/s, V, A.
QUANTITIES: Final = ('reference', 'position', 'velocity', 'voltage', 'current')
CSV_COLUMNS: Final = ('time', *(f'{joint}_{quantity}' for joint in JOINT_NAMES
                                for quantity in QUANTITIES))
#: Per joint (sign, offset in deg): the anatomical angle the exercise files speak from q in
#: deg (patient.elastic's frames, docs/model.md "Angle conventions").
ANATOMICAL_DEG: Final = tuple((sign, math.degrees(offset))
                              for sign, offset in zip(FRAME_SIGN, FRAME_OFFSET, strict=True))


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


def fault_windows(faults: Sequence[Fault], end: float) -> list[tuple[float, float]]:
    """Return each fault's window ``(onset, end)`` within a run that ends at ``end`` (s)."""
    return [(f.onset, min(f.end, end)) for f in faults if f.onset <= end]


def figure(run: ExerciseRun, title: str, plant: PlantParams, safety: SafetyConfig,
           faults: Sequence[Fault] = ()) -> Figure:
    """Return the plot: per joint reference vs actual, then error, voltage, current.

    Each joint's angle is drawn in the paper's q (left axis) and in the anatomical
    convention the exercise files speak (right axis: hip flexion = q + 90 deg, knee flexion
    = -q, ankle plantarflexion = 90 deg - q), with the hard stops and the soft range
    (``safety.rom_margin`` inside them). The reference is the wide pale line behind the
    angle; the error, voltage and current panels carry their safety limits (named in the
    corner when far off the data's scale); safety events are red vertical lines, the
    windows of ``faults`` (onset to end) are shaded.
    """
    fig = Figure(figsize=(9.0, 14.0), layout='constrained')
    axes = fig.subplots(6, 1, sharex=True, height_ratios=(1.1, 1.1, 1.1, 1, 1, 1))
    hard = np.degrees([(j.position_min, j.position_max) for j in plant.joints])
    soft = np.degrees(soft_range(plant, safety))
    for j, joint in enumerate(JOINT_NAMES):
        style = JOINT_STYLES[joint]
        ax = axes[j]
        ax.plot(run.time, np.degrees(run.reference[:, j]), color=style['color'],
                linewidth=5.0, alpha=0.25, solid_capstyle='butt', label='reference (pale)')
        ax.plot(run.time, np.degrees(run.position[:, j]), label=joint, **style)
        for edge, (kind, line) in enumerate(((soft, '--'), (hard, '-'))):
            for side in (0, 1):
                ax.axhline(kind[j, side], color='0.35', linestyle=line, linewidth=0.9,
                           label=(None if side else ('soft range', 'hard stop')[edge]))
        ax.set_ylabel(f'{joint} q [deg]')
        sign, offset = ANATOMICAL_DEG[j]
        right = ax.secondary_yaxis('right', functions=(lambda q, s=sign, o=offset: s * q + o,
                                                       lambda a, s=sign, o=offset: s * (a - o)))
        right.set_ylabel(f'{ANATOMICAL[j]} [deg]')
    panels = (('error q_ref - q [deg]', np.degrees(run.error),
               math.degrees(safety.max_tracking_error), 'deg', 'tracking error limit'),
              (AXIS_LABELS['voltage'], run.voltage, plant.supply_voltage, 'V', 'supply'),
              (AXIS_LABELS['current'], run.current, safety.max_current, 'A', 'current limit'))
    for ax, (label, values, limit, unit, name) in zip(axes[3:], panels, strict=True):
        for j, joint in enumerate(JOINT_NAMES):
            ax.plot(run.time, values[:, j], label=joint, **JOINT_STYLES[joint])
        ax.set_ylabel(label)
        _limit_lines(ax, limit, f'{name} +-{limit:.3g} {unit}')
    for ax in axes:
        ax.grid(True, alpha=0.3)
        for event in run.events:
            ax.axvline(event.time, color='red', linewidth=1.0, alpha=0.7)
    for k, event in enumerate(run.events):
        axes[0].annotate(f' {event.kind}\n {event.joint}', (event.time, 0.98 - 0.16 * (k % 5)),
                         xycoords=('data', 'axes fraction'), color='red', fontsize=8,
                         ha='left', va='top')
    shade_windows(axes, fault_windows(faults, float(run.time[-1])))
    pad_time_axis(axes[0], float(run.time[0]), float(run.time[-1]))
    finish_figure(fig, title, 'time t [s]')
    # One legend above the panels: the three joints, then the reference and the limits.
    joints = [ax.lines[1] for ax in axes[:3]]
    handles = [*joints, *axes[0].lines[:1], *axes[0].lines[2:5:2],
               *[patch for patch in axes[0].patches if patch.get_label() == 'fault window']]
    axes[0].legend(handles, [h.get_label() for h in handles], loc='lower center',
                   bbox_to_anchor=(0.5, 1.0), ncols=len(handles), frameon=False,
                   fontsize='small')
    return fig


def _limit_lines(ax: Axes, limit: float, label: str) -> None:
    """Draw +-``limit``, or name it in the corner if it would squash the data below 1/4."""
    low, high = ax.get_ylim()
    if limit <= 4.0 * max(abs(low), abs(high)):
        for sign in (1.0, -1.0):
            ax.axhline(sign * limit, color='red', linestyle='--', linewidth=0.9, alpha=0.8)
        ax.text(0.005, 0.97, label, transform=ax.transAxes, fontsize=8, color='red',
                ha='left', va='top')
    else:
        ax.text(0.005, 0.97, f'{label}: off this scale', transform=ax.transAxes, fontsize=8,
                color='red', ha='left', va='top')
