"""Forward kinematics of a general DH chain, eq. (1)-(8).

Joint ``i`` turns about ``z_{i-1}`` through ``o_{i-1}``; ``A_i = Rz(q_i + offset_i) Tz(d_i)
Tx(a_i) Rx(alpha_i)`` with ``a_i`` the link length. Link ``i`` is a slender rod along ``x_i``
ending at ``o_i`` (the next joint, or the foot tip for the last link), its centre of mass at
``o_i - (length_i - com_distance_i) x_i``.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from llrr_sim.model.packing import ALPHA, COM, LENGTH, THETA_OFFSET, D, pack
from llrr_sim.model.params import PlantParams

FloatArray = NDArray[np.float64]


@njit(cache=True)
def chain_frames(q: FloatArray, joints: FloatArray) -> tuple[FloatArray, FloatArray,
                                                           FloatArray]:
    """Return ``(rotations, origins, coms)`` of the chain at ``q``.

    ``rotations[i]`` is R_i (n+1, 3, 3) with R_0 = I, ``origins[i]`` is o_i (n+1, 3),
    ``coms[i]`` the centre of mass of link i+1 (n, 3).
    """
    n = q.shape[0]
    rotations = np.zeros((n + 1, 3, 3))
    origins = np.zeros((n + 1, 3))
    coms = np.zeros((n, 3))
    rotations[0, 0, 0] = 1.0
    rotations[0, 1, 1] = 1.0
    rotations[0, 2, 2] = 1.0
    for i in range(n):
        theta = q[i] + joints[i, THETA_OFFSET]
        ct, st = np.cos(theta), np.sin(theta)
        ca, sa = np.cos(joints[i, ALPHA]), np.sin(joints[i, ALPHA])
        # Rz(theta) Rx(alpha) in the parent frame.
        local = np.array(((ct, -st * ca, st * sa), (st, ct * ca, -ct * sa), (0.0, sa, ca)))
        parent = rotations[i]
        rotations[i + 1] = parent @ local
        x_axis = rotations[i + 1][:, 0]
        z_parent = parent[:, 2]
        origins[i + 1] = origins[i] + joints[i, D] * z_parent + joints[i, LENGTH] * x_axis
        coms[i] = origins[i + 1] - (joints[i, LENGTH] - joints[i, COM]) * x_axis
    return rotations, origins, coms


def joint_frames(params: PlantParams, q: FloatArray) -> FloatArray:
    """Return the transforms ``A_0 = I, A_1, ..., A_n`` of eq. (2), shape (n+1, 4, 4)."""
    return table_frames(pack(params)[0], q)


def table_frames(joints: FloatArray, q: ArrayLike) -> FloatArray:
    """Return :func:`joint_frames` of the packed joint table ``joints`` (``pack(params)[0]``).

    For a caller that draws one plant many times: packing it costs more than the chain.
    """
    rotations, origins, _ = chain_frames(np.asarray(q, dtype=float), joints)
    frames = np.zeros((len(origins), 4, 4))
    frames[:, :3, :3] = rotations
    frames[:, :3, 3] = origins
    frames[:, 3, 3] = 1.0
    return frames


def foot_tip(params: PlantParams, q: FloatArray) -> FloatArray:
    """Return the position of the foot tip ``o_3`` in the base frame."""
    return joint_frames(params, q)[-1, :3, 3]
