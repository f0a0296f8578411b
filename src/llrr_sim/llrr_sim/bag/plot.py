"""``llrr bag plot``: joint positions, velocities, motor currents and voltages of a twin bag.

Topics are found by the contract's names in any namespace: ``joint_states`` (position,
velocity), ``motor_states`` (effort = motor current), ``telemetry`` (row ``voltage``, the
voltage applied) or, without telemetry, the commands ``<joint>/voltage``. The time axis is
the log time since the start of the bag, shared by all topics.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from llrr_sim.bag.errors import BagError
from llrr_sim.bag.export import decoded
from llrr_sim.bag.reader import BagReader

Series = dict[str, tuple[list[float], list[list[float]]]]


def _collect(bag_dir: Path | str) -> tuple[Series, list[str]]:
    from llrr_msgs_py import names
    from llrr_msgs_py.conversions import telemetry_rows

    series: Series = {k: ([], []) for k in ('position', 'velocity', 'current', 'voltage')}
    commands: dict[str, tuple[list[float], list[float]]] = {}
    with BagReader(bag_dir) as reader:
        start = reader.info.starting_time
        wanted = [t for t in reader.topics if t.rsplit('/', 1)[-1] in (
            names.JOINT_STATES, names.MOTOR_STATES, names.TELEMETRY)
            or t.endswith('/voltage')]
        for message, msg in decoded(reader.messages(wanted)):
            t = (message.log_time - start) / 1e9
            leaf = message.topic.rsplit('/', 1)[-1]
            if leaf == names.JOINT_STATES:
                _append(series['position'], t, msg.position)
                _append(series['velocity'], t, msg.velocity)
            elif leaf == names.MOTOR_STATES:
                _append(series['current'], t, msg.effort)
            elif leaf == names.TELEMETRY:
                _append(series['voltage'], t, telemetry_rows(msg)['voltage'])
            else:
                joint = message.topic.rstrip('/').split('/')[-2]
                times, values = commands.setdefault(joint, ([], []))
                times.append(t)
                values.append(float(msg.data))
    if not series['voltage'][0] and commands:
        series['voltage'] = _hold_commands(commands, names.JOINT_NAMES)
    return series, list(names.JOINT_NAMES)


def _append(target: tuple[list[float], list[list[float]]], t: float, values: Any) -> None:
    if len(values) == 3:
        target[0].append(t)
        target[1].append([float(v) for v in values])


def _hold_commands(commands: dict[str, tuple[list[float], list[float]]],
                   joints: tuple[str, ...]) -> tuple[list[float], list[list[float]]]:
    """Merge per-joint command streams into one zero-order-held (N, 3) series."""
    times = sorted({t for ts, _ in commands.values() for t in ts})
    rows = []
    for t in times:
        row = []
        for joint in joints:
            ts, vs = commands.get(joint, ([], []))
            i = int(np.searchsorted(ts, t, side='right')) - 1
            row.append(vs[i] if i >= 0 else 0.0)
        rows.append(row)
    return times, rows


def plot_bag(bag_dir: Path | str, out: Path | str) -> Path:
    """Write a PNG with four panels (position, velocity, current, voltage) and return its path.

    :raises BagError: if the bag holds none of the twin's topics or the PNG cannot be written.
    """
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    series, joints = _collect(bag_dir)
    if not any(times for times, _ in series.values()):
        raise BagError(f'{bag_dir}: no joint_states, motor_states, telemetry or voltage topics')
    labels = {'position': 'position [rad]', 'velocity': 'velocity [rad/s]',
              'current': 'current [A]', 'voltage': 'voltage [V]'}
    fig, axes = plt.subplots(4, 1, sharex=True, figsize=(9, 10))
    for ax, (key, (times, values)) in zip(axes, series.items(), strict=True):
        if times:
            data = np.asarray(values)
            for j, joint in enumerate(joints):
                ax.plot(times, data[:, j], label=joint,
                        drawstyle='steps-post' if key == 'voltage' else 'default')
            ax.legend(loc='upper right')
        else:
            ax.text(0.5, 0.5, 'not recorded', ha='center', va='center', transform=ax.transAxes)
        ax.set_ylabel(labels[key])
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel('time since start of bag [s]')
    fig.suptitle(Path(bag_dir).name)
    fig.tight_layout()
    out = Path(out)
    try:
        fig.savefig(out, dpi=100)
    except OSError as exc:
        raise BagError(f'cannot write {out}: {exc.strerror or exc}') from None
    finally:
        plt.close(fig)
    return out
