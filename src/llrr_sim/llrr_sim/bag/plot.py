"""``llrr bag plot``: joint positions, velocities, motor currents and voltages of a twin bag.

Topics are found by the contract's names in any namespace: ``joint_states`` (position,
velocity), ``motor_states`` (effort = motor current), ``telemetry`` (row ``voltage``, the
voltage applied) or, without telemetry, the commands ``<joint>/voltage``.

The time axis is the plant's simulated time when the bag has joint states (a paused or
stepped plant is plotted as it evolved): joint and motor states by their stamps, commands at
the stamp of the joint state received last before them. Telemetry has no stamp; the plant
publishes one per joint state, so the two recorded sequences are matched by index, shifted
by the offset that best agrees with their log times (reception order across topics is not
reliable while a stepped plant publishes in bursts). Without joint states the axis is the
log time since the start of the bag.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from llrr_sim.bag.errors import BagError
from llrr_sim.bag.export import decoded
from llrr_sim.bag.reader import BagReader

Series = dict[str, tuple[list[float], list[list[float]]]]


def _collect(bag_dir: Path | str) -> tuple[Series, list[str], bool]:
    from llrr_msgs_py import names
    from llrr_msgs_py.conversions import seconds, telemetry_rows

    series: Series = {k: ([], []) for k in ('position', 'velocity', 'current', 'voltage')}
    commands: dict[str, tuple[list[float], list[float]]] = {}
    telemetry: list[tuple[int, float, Any]] = []
    state_log: list[int] = []
    with BagReader(bag_dir) as reader:
        start = reader.info.starting_time
        leaves = {t: t.rsplit('/', 1)[-1] for t in reader.topics}
        wanted = [t for t, leaf in leaves.items() if leaf in (
            names.JOINT_STATES, names.MOTOR_STATES, names.TELEMETRY) or t.endswith('/voltage')]
        sim_time = any(leaves[t] == names.JOINT_STATES for t in wanted)
        now: float | None = None if sim_time else 0.0
        for message, msg in decoded(reader.messages(wanted)):
            leaf = leaves[message.topic]
            if not sim_time:
                now = (message.log_time - start) / 1e9
            if leaf == names.JOINT_STATES:
                now = seconds(msg.header.stamp)
                state_log.append(message.log_time)
                _append(series['position'], now, msg.position)
                _append(series['velocity'], now, msg.velocity)
            elif leaf == names.MOTOR_STATES:
                _append(series['current'], seconds(msg.header.stamp) if sim_time else now,
                        msg.effort)
            elif now is None:
                continue  # before the first joint state there is no simulated time yet
            elif leaf == names.TELEMETRY:
                telemetry.append((message.log_time, now, telemetry_rows(msg)['voltage']))
            else:
                joint = message.topic.rstrip('/').split('/')[-2]
                times, values = commands.setdefault(joint, ([], []))
                times.append(now)
                values.append(float(msg.data))
    if telemetry and sim_time:
        offset = _index_offset([t for t, _, _ in telemetry], state_log)
        stamps = series['position'][0]
        for i, (_, _, volts) in enumerate(telemetry):
            if 0 <= i + offset < len(stamps):
                _append(series['voltage'], stamps[i + offset], volts)
    else:
        for _, now, volts in telemetry:
            _append(series['voltage'], now, volts)
    if not series['voltage'][0] and commands:
        series['voltage'] = _hold_commands(commands, names.JOINT_NAMES)
    return series, list(names.JOINT_NAMES), sim_time


def _index_offset(log_a: list[int], log_b: list[int], search: int = 500) -> int:
    """Return ``k`` for which ``log_a[i]`` and ``log_b[i + k]`` agree best (median gap)."""
    a, b = np.asarray(log_a, dtype=np.int64), np.asarray(log_b, dtype=np.int64)
    best, best_gap = 0, np.inf
    for k in range(-min(search, len(a) - 1), min(search, len(b) - 1) + 1):
        lo, hi = max(0, -k), min(len(a), len(b) - k)
        if hi - lo < min(len(a), len(b)) // 2:
            continue
        gap = float(np.median(np.abs(a[lo:hi] - b[lo + k:hi + k])))
        if gap < best_gap:
            best, best_gap = k, gap
    return best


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

    series, joints, sim_time = _collect(bag_dir)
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
    axes[-1].set_xlabel('simulated time (joint_states stamps) [s]' if sim_time
                        else 'time since start of bag [s]')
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
