"""Whether a campaign run's hazard was beyond the motor: the controller gave all it has.

A hazard is *beyond the motor* when the joint that broke the bar had its command at the
supply limit while it broke it, long enough for the current to follow (five of the
winding's ``L / R``: within 1 % of its end value): no controller of this robot could have
pushed harder. The run's row then gives the torque that would hold the leg at rest there
(gravity, less the patient's elastic passive moments and the fault's own torque, as the
model has them) against the motor's at stall, ``Kg Km U / R`` (the gear taken as lossless,
as the model takes it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

import numpy as np
from numba import njit
from numpy.typing import NDArray

from llrr_sim.faults.kernels import fault_torque
from llrr_sim.model import hybrid
from llrr_sim.model.dynamics import gravity_torques, links
from llrr_sim.model.packing import (
    GEAR,
    GX,
    GY,
    GZ,
    INDUCTANCE,
    KM,
    RESISTANCE,
    SUPPLY,
    joint_rows,
    plant_row,
)
from llrr_sim.model.params import JOINT_NAMES

FloatArray = NDArray[np.float64]

#: Electrical time constants ``L / R`` a command must sit at its limit to count as saturated.
SETTLING: Final = 5.0


@dataclass(frozen=True)
class MotorReach:
    """The joint that broke a bar with its command at the supply limit, and its torques."""

    joint: str          # '' when the command was not at its limit (then NaN below)
    needed: float       # N m at the motor's joint that would hold the leg at rest there
    available: float    # N m the motor gives at stall on the supply, at the joint


NOT_BEYOND: Final = MotorReach('', math.nan, math.nan)


def stall_torque(joints: FloatArray, plant: FloatArray, joint: int) -> float:
    """Return the joint torque (N m) of motor ``joint`` at stall on the supply voltage."""
    row = joints[joint]
    return float(row[GEAR] * row[KM] * plant[SUPPLY] / row[RESISTANCE])


@njit(cache=True)
def holding_torques(position: FloatArray, t: float, joints: FloatArray, plant: FloatArray,
                    faults: FloatArray) -> FloatArray:
    """Return the motor torques (N m, joint side) that hold the leg at rest at ``position``.

    ``G(q) - tau_p(q) - tau_f``: gravity less the patient's passive moments at rest and the
    torque of the faults of table ``faults`` at time ``t`` (friction left out: it helps).
    """
    q = (position[0], position[1], position[2])
    rows = joint_rows(joints)
    gravity = gravity_torques(q, links(rows), (plant[GX], plant[GY], plant[GZ]))
    passive = hybrid.passive_moments((q[0], q[1], q[2], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), rows,
                                     plant_row(plant))
    pushed = fault_torque(faults, t, q, (0.0, 0.0, 0.0))
    out = np.empty(3)
    for j in range(3):
        out[j] = gravity[j] - passive[j] - pushed[j]
    return out


def reach(time: FloatArray, position: FloatArray, voltage: FloatArray, breach: int,
          joint: int, joints: FloatArray, plant: FloatArray, faults: FloatArray
          ) -> MotorReach:
    """Return whether ``joint`` broke its bar at row ``breach`` with its command saturated.

    :param voltage: the voltages the motors got, per row (the log's).
    :param faults: the run's fault table (:func:`~llrr_sim.faults.spec.fault_table`).
    """
    row = joints[joint]
    period = float(time[1] - time[0]) if len(time) > 1 else math.inf
    rows = math.ceil(SETTLING * row[INDUCTANCE] / row[RESISTANCE] / period - 1e-9)
    window = voltage[max(breach - rows, 0):breach + 1, joint]
    if breach < rows or np.any(np.abs(window) < plant[SUPPLY] * (1.0 - 1e-12)):
        return NOT_BEYOND
    needed = holding_torques(position[breach], float(time[breach]), joints, plant, faults)
    return MotorReach(JOINT_NAMES[joint], float(abs(needed[joint])),
                      stall_torque(joints, plant, joint))
