"""``llrr bag plot``: joint positions, velocities, motor currents and voltages of a twin bag.

The data and their time axis come from :func:`llrr_sim.analysis.twin.twin_series`; labels,
line styles, legend and caption are those of ``llrr-simulate --plot``
(:mod:`llrr_sim.simulate.plot`). The x axis starts at the bag's first sample. Voltages are the
ones the plant applied (telemetry ``voltage``), each drawn over the interval that ends at its
sample, when it was applied; without telemetry, the commands, held from the sample on which
the plant took them.
"""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Final

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from numpy.typing import NDArray

from llrr_sim.analysis.twin import TwinSeries, twin_series
from llrr_sim.bag.errors import BagError
from llrr_sim.simulate.plot import (
    AXIS_LABELS,
    JOINT_STYLES,
    PANELS,
    finish_figure,
    pad_time_axis,
    save_png,
)

#: Command changes per joint a title spells out; more are summarized by their range.
_TITLE_LEVELS: Final = 3


def _panel_data(series: TwinSeries, panel: str
                ) -> tuple[NDArray[np.float64], NDArray[np.float64], str] | None:
    """Return ``(time, (N, 3) values, drawstyle)`` of one panel, or ``None`` if not recorded."""
    states, motors = series.joint_states, series.motor_states
    if panel in ('position', 'velocity'):
        values = getattr(states, panel) if states else None
        return (states.time, values, 'default') if states and values is not None else None
    if panel == 'current':
        current = motors.effort if motors else None
        return (motors.time, current, 'default') if motors and current is not None else None
    if series.telemetry is not None:
        # Applied during the steps that end at each sample: a step ending there (steps-pre).
        return series.telemetry.time, series.telemetry.fields['voltage'], 'steps-pre'
    if series.commands is not None:
        time, volts = series.commands.time, series.commands.voltage
        end = _end(series)
        if end > time[-1]:  # hold the last command to the end of the record
            time, volts = np.append(time, end), np.vstack([volts, volts[-1:]])
        return time, volts, 'steps-post'
    return None


def _end(series: TwinSeries) -> float:
    ends = [s.time[-1] for s in (series.joint_states, series.motor_states, series.telemetry,
                                 series.commands) if s is not None and len(s.time)]
    return float(max(ends))


def _level_story(joint: str, time: NDArray[np.float64], volts: NDArray[np.float64],
                 applied_before: bool) -> str:
    changed = np.flatnonzero(np.diff(volts) != 0) + 1
    if not len(changed):
        return f'{joint} {volts[0]:g} V'
    if len(changed) < _TITLE_LEVELS:
        # A voltage applied before its sample (telemetry) starts at the previous sample.
        start = time[changed - 1] if applied_before else time[changed]
        steps = ', '.join(f'{volts[i]:g} V at {t:.2f} s' for i, t in zip(changed, start,
                                                                          strict=True))
        return f'{joint} {volts[0]:g} V, {steps}'
    return f'{joint} {len(changed) + 1} levels in [{volts.min():g}, {volts.max():g}] V'


def describe_run(series: TwinSeries) -> str:
    """Say what was run: per joint, the voltage over time, and for how long.

    The same voltages as the plot's panel: telemetry ``voltage`` (what the plant applied,
    watchdog included; a command held while paused was never applied), else the recorded
    commands; times are seconds since the start of the axis.
    """
    from llrr_msgs_py.names import JOINT_NAMES

    if series.telemetry is not None:
        time, volts = series.telemetry.time, series.telemetry.fields['voltage']
    elif series.commands is not None:
        time, volts = series.commands.time, series.commands.voltage
    else:
        return 'no commands recorded'
    applied_before = series.telemetry is not None
    stories = [_level_story(j, time - series.start, volts[:, i], applied_before)
               for i, j in enumerate(JOINT_NAMES)]
    kind = 'simulated' if series.sim_time else 'recorded'
    return f'{"; ".join(stories)}; {_end(series) - series.start:.2f} s {kind}'


def twin_figure(series: TwinSeries, title: str) -> Figure:
    """Return the four-panel figure of ``series`` (x axis from the bag's first sample)."""
    from llrr_msgs_py.names import JOINT_NAMES

    figure = Figure(figsize=(8.5, 11.0), layout='constrained')
    axes: list[Axes] = list(figure.subplots(len(PANELS), 1, sharex=True, squeeze=False)[:, 0])
    for ax, panel in zip(axes, PANELS, strict=True):
        data = _panel_data(series, panel)
        if data is None:
            ax.text(0.5, 0.5, 'not recorded', ha='center', va='center', transform=ax.transAxes)
        else:
            time, values, drawstyle = data
            for j, joint in enumerate(JOINT_NAMES):
                style: dict[str, Any] = JOINT_STYLES[joint]
                ax.plot(time - series.start, values[:, j], label=joint, drawstyle=drawstyle,
                        **style)
        ax.set_ylabel(AXIS_LABELS[panel])
        ax.grid(True, alpha=0.3)
    pad_time_axis(axes[0], 0.0, _end(series) - series.start)
    finish_figure(figure, title, (
        f'simulated time t - t0 [s], t0 = {series.start:.3f} s (first joint state)'
        if series.sim_time else 'time since the start of the bag (reception) [s]'))
    return figure


def plot_bag(bag: Path | str, out: Path | str, title: str | None = None) -> Path:
    """Write a PNG of the twin bag ``bag`` (directory or ``.mcap`` file); return its path.

    :param title: what was run; default: the bag's name, :func:`describe_run` and the date.
    :raises BagError: if the bag holds none of the twin's topics or the PNG cannot be written.
    """
    series = twin_series(bag)
    if title is None:
        started = datetime.fromtimestamp(series.log_start / 1e9, UTC)
        title = (f'{Path(bag).name}, recorded {started:%Y-%m-%d %H:%M} UTC\n'
                 f'{describe_run(series)}')
    out = Path(out)
    try:
        save_png(twin_figure(series, title), out)
    except OSError as exc:
        raise BagError(f'cannot write {out}: {exc.strerror or exc}') from None
    return out
