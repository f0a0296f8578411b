"""Parameters packed into flat float arrays for the compiled kernels.

The numba kernels take a ``(3, N_JOINT_COLUMNS)`` joint table and a plant vector; the column
constants below are the only place that knows the layout.
"""

from __future__ import annotations

import math
from typing import Final

import numpy as np
from numpy.typing import NDArray

from llrr_sim.model.params import JointParams, PlantParams

ALPHA: Final = 0
LENGTH: Final = 1
D: Final = 2
THETA_OFFSET: Final = 3
MASS: Final = 4
COM: Final = 5
STATIC: Final = 6
COULOMB: Final = 7
VISCOUS: Final = 8
KM: Final = 9
KE: Final = 10
INDUCTANCE: Final = 11
RESISTANCE: Final = 12
ROTOR: Final = 13
GEAR: Final = 14
QMIN: Final = 15
QMAX: Final = 16
COS_ALPHA: Final = 17
SIN_ALPHA: Final = 18
N_JOINT_COLUMNS: Final = 19

GX: Final = 0
GY: Final = 1
GZ: Final = 2
SUPPLY: Final = 3
LIMITS: Final = 4
N_PLANT_COLUMNS: Final = 5


def pack_joint(joint: JointParams) -> NDArray[np.float64]:
    """Return one row of the joint table."""
    row = np.empty(N_JOINT_COLUMNS)
    row[ALPHA] = joint.dh_alpha
    row[LENGTH] = joint.length
    row[D] = joint.dh_d
    row[THETA_OFFSET] = joint.dh_theta_offset
    row[MASS] = joint.mass
    row[COM] = joint.com_distance
    row[STATIC] = joint.static_friction
    row[COULOMB] = joint.coulomb_friction
    row[VISCOUS] = joint.viscous_friction
    row[KM] = joint.torque_constant
    row[KE] = joint.back_emf_constant
    row[INDUCTANCE] = joint.inductance
    row[RESISTANCE] = joint.resistance
    row[ROTOR] = joint.rotor_inertia
    row[GEAR] = joint.gear_ratio
    row[QMIN] = joint.position_min
    row[QMAX] = joint.position_max
    row[COS_ALPHA] = math.cos(joint.dh_alpha)
    row[SIN_ALPHA] = math.sin(joint.dh_alpha)
    return row


def pack(params: PlantParams) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Return ``(joints, plant)``: the joint table and the plant vector of ``params``."""
    joints = np.array([pack_joint(joint) for joint in params.joints])
    plant = np.empty(N_PLANT_COLUMNS)
    plant[GX:GZ + 1] = params.gravity
    plant[SUPPLY] = params.supply_voltage
    plant[LIMITS] = 1.0 if params.limits_enabled else 0.0
    return joints, plant
