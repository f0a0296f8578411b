"""PNG plots of a simulated trajectory: one panel per quantity, one line per joint.

The labels, joint line styles, legend and sign-convention caption defined here are shared by
every plot of the twin (``llrr-simulate --plot``, ``llrr bag plot``), so they read alike.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Final, Protocol

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from llrr_sim.model.params import JOINT_NAMES

AXIS_LABELS: Final = {
    'position': 'joint angle q [rad]',
    'velocity': 'joint speed dq/dt [rad/s]',
    'current': 'motor current i [A]',
    'effort': 'motor torque Kg Km i [N m]',
    'friction_torque': 'bearing torque:\nfriction or holding [N m]',
    'voltage': 'motor voltage u [V]',
}
#: The panels of a voltage-driven run, the same for ``llrr-simulate --plot`` and
#: ``llrr bag plot`` (the demo's plot): what drove the joints, and how they moved.
PANELS: Final = ('position', 'velocity', 'current', 'voltage')
#: Share of the time span left free at each end, so a step at the first or the last sample
#: is not drawn on the frame.
TIME_MARGIN: Final = 0.02
#: The angle convention of docs/model.md, and the sense of every other signed quantity.
SIGN_CONVENTION: Final = (
    "Signs (docs/model.md): angles counter-clockwise about the joint axes z, seen from the "
    "patient's left\nwith +x anterior; q = 0 stretches the leg forward (hanging hip: "
    "q = -pi/2). Speeds, currents,\ntorques and voltages are positive in the same sense: "
    "+u drives +q.")


class Samples(Protocol):
    """Sampled outputs: ``time`` (N,) and, per plotted quantity, an (N, 3) attribute."""

    @property
    def time(self) -> np.ndarray:
        """Sample times, s."""


#: Colour, dash and width per joint: equal values (two joints at 0 V) stay distinguishable.
JOINT_STYLES: Final = {
    'hip': {'color': 'tab:blue', 'linestyle': '-', 'linewidth': 2.4},
    'knee': {'color': 'tab:orange', 'linestyle': '--', 'linewidth': 1.8},
    'ankle': {'color': 'tab:green', 'linestyle': ':', 'linewidth': 1.8},
}


def finish_figure(figure: Figure, title: str, xlabel: str) -> None:
    """Add the title, one joint legend above the panels, the x label and the sign caption.

    :param figure: panels made with ``sharex``, lines labelled by joint.
    """
    axes = figure.axes
    axes[-1].set_xlabel(xlabel)
    figure.suptitle(title)
    handles, labels = next(((ax.get_legend_handles_labels() for ax in axes if ax.lines)),
                           ([], []))
    if handles:
        # One legend, above the first panel and outside the data.
        axes[0].legend(handles, labels, loc='lower center', bbox_to_anchor=(0.5, 1.0),
                       ncols=len(labels), frameon=False)
    figure.supxlabel(SIGN_CONVENTION, fontsize='small', color='0.3')


def pad_time_axis(ax: Axes, start: float, end: float) -> None:
    """Show ``start`` .. ``end`` with :data:`TIME_MARGIN` free at each side."""
    margin = TIME_MARGIN * max(end - start, 1e-9)
    ax.set_xlim(start - margin, end + margin)


def trajectory_figure(trajectory: Samples, title: str, quantities: Sequence[str] = PANELS,
                      inputs: Mapping[str, np.ndarray] | None = None) -> Figure:
    """Return a figure with one panel per quantity, sharing the time axis.

    :param inputs: (N, 3) values per sample of quantities the trajectory does not hold
        (``voltage``: the applied input), drawn held from each sample to the next.
    """
    figure = Figure(figsize=(8.0, 2.2 * len(quantities) + 1.4), layout='constrained')
    axes = figure.subplots(len(quantities), 1, sharex=True, squeeze=False)[:, 0]
    given = inputs or {}
    for ax, quantity in zip(axes, quantities, strict=True):
        values = given[quantity] if quantity in given else getattr(trajectory, quantity)
        drawstyle = 'steps-post' if quantity in given else 'default'
        for index, joint in enumerate(JOINT_NAMES):
            ax.plot(trajectory.time, values[:, index], label=joint, drawstyle=drawstyle,
                    **JOINT_STYLES[joint])
        ax.set_ylabel(AXIS_LABELS[quantity])
        ax.grid(True, alpha=0.3)
    pad_time_axis(axes[0], float(trajectory.time[0]), float(trajectory.time[-1]))
    finish_figure(figure, title, 'time t [s]')
    return figure


def shade_windows(axes: Sequence[Axes], windows: Sequence[tuple[float, float]],
                  label: str = 'fault window') -> None:
    """Shade each time window ``(start, end)`` (s) on every one of ``axes``; label it once.

    A fault's window runs from its onset to its end (``llrr-exercise --plot``, the fault
    campaign's worst cases).
    """
    for ax in axes:
        for n, (start, end) in enumerate(windows):
            ax.axvspan(start, end, color='tab:red', alpha=0.12, linewidth=0,
                       label=label if ax is axes[0] and n == 0 else None)


def save_png(figure: Figure, target: str | Path) -> None:
    """Write ``figure`` as a PNG image (whatever the file name's extension)."""
    figure.savefig(target, format='png', dpi=110)
