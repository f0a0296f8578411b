"""The simulator's CSV output: one row per sample, SI units."""

from __future__ import annotations

from typing import Final, TextIO

import numpy as np

from llrr_sim.model.params import JOINT_NAMES
from llrr_sim.model.simulator import Trajectory

# Per joint, in this order; units s, rad, rad/s, A, N m.
QUANTITIES: Final = ('position', 'velocity', 'current', 'effort')
CSV_COLUMNS: Final = ('time', *(f'{joint}_{quantity}' for joint in JOINT_NAMES
                                for quantity in QUANTITIES))


def trajectory_table(trajectory: Trajectory) -> np.ndarray:
    """Return the samples as an (N, 13) array in :data:`CSV_COLUMNS` order."""
    columns = [trajectory.time]
    for joint in range(len(JOINT_NAMES)):
        columns.extend(getattr(trajectory, quantity)[:, joint] for quantity in QUANTITIES)
    return np.column_stack(columns)


def write_csv(trajectory: Trajectory, stream: TextIO) -> None:
    """Write ``trajectory`` as CSV with the :data:`CSV_COLUMNS` header.

    Numbers are written in the shortest form that reads back to the same float, so a CSV
    holds exactly what was simulated.
    """
    stream.write(','.join(CSV_COLUMNS) + '\n')
    for row in trajectory_table(trajectory).tolist():
        stream.write(','.join(map(repr, row)) + '\n')
