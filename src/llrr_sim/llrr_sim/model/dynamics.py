"""Rigid-body dynamics of the chain, eq. (9)-(17), compiled for the hot path.

``M(q)`` is eq. (10) evaluated column by column from the Jacobians of eq. (11)-(13); the bias
``h(q, qd) = V(q, qd) + G(q)`` comes from a recursive Newton-Euler pass (O(n)) instead of the
Christoffel sums of eq. (15): the tests prove both equal :mod:`llrr_sim.model.lagrange` (the
literal definitions) and Pinocchio. Rod inertia about the centre of mass is
``m l^2/12 (I - x_i x_i^T)``, i.e. ``R_i diag(0, 1, 1) R_i^T m l^2/12`` of eq. (11).
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from llrr_sim.model.kinematics import chain_frames
from llrr_sim.model.packing import LENGTH, MASS

FloatArray = NDArray[np.float64]


@njit(cache=True)
def rod_inertia(joints: FloatArray, i: int) -> float:
    """Return ``m_i l_i^2 / 12``, the rod's inertia about a transverse axis through its COM."""
    return joints[i, MASS] * joints[i, LENGTH] ** 2 / 12.0


@njit(cache=True)
def mass_matrix(q: FloatArray, joints: FloatArray) -> FloatArray:
    """Return the link inertia matrix ``M(q)`` of eq. (10) (no rotor inertia)."""
    n = q.shape[0]
    rotations, origins, coms = chain_frames(q, joints)
    inertia = np.zeros((n, n))
    for i in range(n):
        mass = joints[i, MASS]
        rod = rod_inertia(joints, i)
        x_axis = rotations[i + 1][:, 0]
        for a in range(i + 1):
            z_a = rotations[a][:, 2]
            lin_a = np.cross(z_a, coms[i] - origins[a])
            for b in range(a + 1):
                z_b = rotations[b][:, 2]
                lin_b = np.cross(z_b, coms[i] - origins[b])
                rot = np.dot(z_a, z_b) - np.dot(x_axis, z_a) * np.dot(x_axis, z_b)
                inertia[a, b] += mass * np.dot(lin_a, lin_b) + rod * rot
    for a in range(n):
        for b in range(a):
            inertia[b, a] = inertia[a, b]
    return inertia


@njit(cache=True)
def inverse_dynamics(q: FloatArray, qd: FloatArray, qdd: FloatArray, joints: FloatArray,
                     gravity: FloatArray) -> FloatArray:
    """Return ``M(q) qdd + V(q, qd) + G(q)`` by recursive Newton-Euler in the base frame."""
    n = q.shape[0]
    rotations, origins, coms = chain_frames(q, joints)
    omega = np.zeros((n, 3))
    alpha = np.zeros((n, 3))
    com_acc = np.zeros((n, 3))
    w = np.zeros(3)
    dw = np.zeros(3)
    origin_acc = -gravity
    for i in range(n):
        z = rotations[i][:, 2]
        w_new = w + z * qd[i]
        dw = dw + z * qdd[i] + np.cross(w, z) * qd[i]
        w = w_new
        arm = coms[i] - origins[i]
        com_acc[i] = origin_acc + np.cross(dw, arm) + np.cross(w, np.cross(w, arm))
        link = origins[i + 1] - origins[i]
        origin_acc = origin_acc + np.cross(dw, link) + np.cross(w, np.cross(w, link))
        omega[i] = w
        alpha[i] = dw
    tau = np.zeros(n)
    force = np.zeros(3)
    moment = np.zeros(3)
    for i in range(n - 1, -1, -1):
        x_axis = rotations[i + 1][:, 0]
        rod = rod_inertia(joints, i)
        # I_i v = rod (v - x (x . v)) for the slender rod.
        i_alpha = rod * (alpha[i] - x_axis * np.dot(x_axis, alpha[i]))
        i_omega = rod * (omega[i] - x_axis * np.dot(x_axis, omega[i]))
        link_force = joints[i, MASS] * com_acc[i]
        moment = (moment + np.cross(origins[i + 1] - origins[i], force)
                  + np.cross(coms[i] - origins[i], link_force) + i_alpha
                  + np.cross(omega[i], i_omega))
        force = force + link_force
        tau[i] = np.dot(rotations[i][:, 2], moment)
    return tau


@njit(cache=True)
def bias(q: FloatArray, qd: FloatArray, joints: FloatArray, gravity: FloatArray) -> FloatArray:
    """Return ``h = V(q, qd) + G(q)``."""
    return inverse_dynamics(q, qd, np.zeros(q.shape[0]), joints, gravity)


@njit(cache=True)
def gravity_torque(q: FloatArray, joints: FloatArray, gravity: FloatArray) -> FloatArray:
    """Return ``G(q)`` of eq. (16)."""
    zero = np.zeros(q.shape[0])
    return inverse_dynamics(q, zero, zero, joints, gravity)
