"""Stored energies and power flows of the plant, for the energy balance.

Stored: kinetic ``1/2 qd^T (M + diag(Kg^2 Im)) qd``, potential ``-sum m_i g . r_ci`` and
magnetic ``1/2 L i^2``. Flows: electrical input ``U i``, resistive loss ``R i^2``, friction
loss ``-tau_f qd`` and the conversion loss ``(Ke - Km) i omega`` (motor speed
``omega = Kg qd``): with Table 2's ``Ke != Km`` the back-EMF absorbs ``Ke i omega`` while the
shaft delivers only ``Km i omega``. Impacts at hard stops lose kinetic energy too. The applied
joint torques put in work of their own: the passive moments ``tau_p . qd`` (not from a
potential in general, so counted as a flow, see :mod:`llrr_sim.model.passive`) and the
external torque ``tau_e . qd``.
"""

from __future__ import annotations

from typing import Final

import numpy as np
from numba import njit
from numpy.typing import NDArray

from llrr_sim.model.hybrid import as_state, passive_moments, total_inertia
from llrr_sim.model.kinematics import chain_frames
from llrr_sim.model.packing import (
    EXTERNAL,
    GEAR,
    GX,
    GZ,
    INDUCTANCE,
    KE,
    KM,
    MASS,
    RESISTANCE,
    joint_rows,
    plant_row,
)

FloatArray = NDArray[np.float64]


def stored_energy(x: FloatArray, joints: FloatArray, plant: FloatArray) -> float:
    """Return kinetic + potential + magnetic energy of state ``x``, J."""
    q, qd, current = x[0:3], x[3:6], x[6:9]
    kinetic = 0.5 * qd @ total_inertia(q, joints) @ qd
    coms = chain_frames(np.ascontiguousarray(q), joints)[2]
    potential = -float(np.sum(joints[:, MASS] * (coms @ plant[GX:GZ + 1])))
    magnetic = 0.5 * float(np.sum(joints[:, INDUCTANCE] * current ** 2))
    return float(kinetic) + potential + magnetic


FLOWS: Final = ('input', 'resistive', 'friction', 'conversion', 'passive', 'external')


@njit(cache=True)
def power_flows(x: FloatArray, voltage: FloatArray, torque: FloatArray, joints: FloatArray,
                plant: FloatArray) -> FloatArray:
    """Return the powers of :data:`FLOWS`, W.

    Losses count positive; the passive moments' and the external torque's power is the power
    they deliver to the plant.
    ``torque`` is the joint torque of :func:`~llrr_sim.model.hybrid.accelerations`
    (friction while slipping; no power while held).
    """
    flows = np.zeros(6)
    passive = passive_moments(as_state(x), joint_rows(joints), plant_row(plant))
    for j in range(3):
        qd, current = x[3 + j], x[6 + j]
        flows[0] += voltage[j] * current
        flows[1] += joints[j, RESISTANCE] * current ** 2
        flows[2] -= torque[j] * qd
        flows[3] += (joints[j, KE] - joints[j, KM]) * current * joints[j, GEAR] * qd
        flows[4] += passive[j] * qd
        flows[5] += plant[EXTERNAL + j] * qd
    return flows
