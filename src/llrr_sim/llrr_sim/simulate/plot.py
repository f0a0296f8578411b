"""PNG plots of a simulated trajectory: one panel per quantity, one line per joint."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Final, Protocol

import numpy as np
from matplotlib.figure import Figure

from llrr_sim.model.params import JOINT_NAMES
from llrr_sim.simulate.output import QUANTITIES

AXIS_LABELS: Final = {
    'position': 'joint angle q [rad]',
    'velocity': 'joint speed dq/dt [rad/s]',
    'current': 'motor current i [A]',
    'effort': 'motor torque Kg Km i [N m]',
    'friction_torque': 'bearing torque:\nfriction or holding [N m]',
}


class Samples(Protocol):
    """Sampled outputs: ``time`` (N,) and, per plotted quantity, an (N, 3) attribute."""

    @property
    def time(self) -> np.ndarray:
        """Sample times, s."""


JOINT_COLOURS: Final = dict(zip(JOINT_NAMES, ('tab:blue', 'tab:orange', 'tab:green'), strict=True))


def trajectory_figure(trajectory: Samples, title: str,
                      quantities: Sequence[str] = QUANTITIES) -> Figure:
    """Return a figure with one panel per quantity, sharing the time axis."""
    figure = Figure(figsize=(8.0, 2.2 * len(quantities) + 0.8), layout='constrained')
    axes = figure.subplots(len(quantities), 1, sharex=True, squeeze=False)[:, 0]
    for ax, quantity in zip(axes, quantities, strict=True):
        values = getattr(trajectory, quantity)
        for index, joint in enumerate(JOINT_NAMES):
            ax.plot(trajectory.time, values[:, index], label=joint, color=JOINT_COLOURS[joint])
        ax.set_ylabel(AXIS_LABELS[quantity])
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc='best', ncols=len(JOINT_NAMES))
    axes[-1].set_xlabel('time t [s]')
    figure.suptitle(title)
    return figure


def save_png(figure: Figure, target: str | Path) -> None:
    """Write ``figure`` as a PNG image (whatever the file name's extension)."""
    figure.savefig(target, format='png', dpi=110)
