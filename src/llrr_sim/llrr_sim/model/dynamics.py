"""Rigid-body dynamics of the chain, eq. (9)-(17), compiled for the hot path.

``M(q)`` is eq. (10) evaluated from the COM Jacobians of eq. (11)-(13); the bias
``h(q, qd) = V(q, qd) + G(q)`` comes from a recursive Newton-Euler pass (O(n)) instead of the
Christoffel sums of eq. (15): the tests prove both equal :mod:`llrr_sim.model.lagrange` (the
literal definitions) and Pinocchio to 1e-10. The rod's inertia about its centre of mass is
``m l^2/12 (I - x_i x_i^T)``, i.e. ``R_i diag(0, 1, 1) R_i^T m l^2/12`` of eq. (11).
Written with 3-tuples (:mod:`llrr_sim.model.vec3`) and one workspace array: about 0.2 us
for M and h together.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from llrr_sim.model.packing import ALPHA, COM, LENGTH, MASS, THETA_OFFSET, D
from llrr_sim.model.vec3 import Vec, add, cross, dot, scale, sub

FloatArray = NDArray[np.float64]

# Workspace rows: axes z_0..z_3, x_1..x_3 (row AXIS_X + i - 1), origins o_0..o_3, COMs of
# links 1-3.
AXIS_Z = 0
AXIS_X = 4
ORIGIN = 7
COM_ROW = 11
WORK_ROWS = 14


@njit(cache=True, inline='always')
def _row(work: FloatArray, r: int) -> Vec:
    return (work[r, 0], work[r, 1], work[r, 2])


@njit(cache=True, inline='always')
def _put(work: FloatArray, r: int, v: Vec) -> None:
    work[r, 0], work[r, 1], work[r, 2] = v


@njit(cache=True)
def frames(q: FloatArray, joints: FloatArray, work: FloatArray) -> None:
    """Fill ``work`` with the joint axes, link x axes, origins and centres of mass."""
    x_axis: Vec = (1.0, 0.0, 0.0)
    y_axis: Vec = (0.0, 1.0, 0.0)
    z_axis: Vec = (0.0, 0.0, 1.0)
    origin: Vec = (0.0, 0.0, 0.0)
    _put(work, AXIS_Z, z_axis)
    _put(work, ORIGIN, origin)
    for i in range(q.shape[0]):
        theta = q[i] + joints[i, THETA_OFFSET]
        ct, st = np.cos(theta), np.sin(theta)
        ca, sa = np.cos(joints[i, ALPHA]), np.sin(joints[i, ALPHA])
        new_x = add(scale(ct, x_axis), scale(st, y_axis))
        turned_y = sub(scale(ct, y_axis), scale(st, x_axis))
        y_axis = add(scale(ca, turned_y), scale(sa, z_axis))
        new_z = sub(scale(ca, z_axis), scale(sa, turned_y))
        length = joints[i, LENGTH]
        origin_new = add(origin, add(scale(joints[i, D], z_axis), scale(length, new_x)))
        _put(work, COM_ROW + i, sub(origin_new, scale(length - joints[i, COM], new_x)))
        x_axis, z_axis, origin = new_x, new_z, origin_new
        _put(work, AXIS_X + i, x_axis)
        _put(work, AXIS_Z + i + 1, z_axis)
        _put(work, ORIGIN + i + 1, origin)


@njit(cache=True, inline='always')
def rod_inertia(joints: FloatArray, i: int) -> float:
    """Return ``m_i l_i^2 / 12``, the rod's inertia about a transverse axis through its COM."""
    return joints[i, MASS] * joints[i, LENGTH] ** 2 / 12.0


@njit(cache=True)
def mass_from_frames(work: FloatArray, joints: FloatArray, inertia: FloatArray) -> None:
    """Write the link inertia matrix ``M(q)`` of eq. (10) (no rotors) into ``inertia``."""
    n = inertia.shape[0]
    inertia[:, :] = 0.0
    for i in range(n):
        mass = joints[i, MASS]
        rod = rod_inertia(joints, i)
        x_axis = _row(work, AXIS_X + i)
        com = _row(work, COM_ROW + i)
        for a in range(i + 1):
            z_a = _row(work, AXIS_Z + a)
            lin_a = cross(z_a, sub(com, _row(work, ORIGIN + a)))
            xa = dot(x_axis, z_a)
            for b in range(a + 1):
                z_b = _row(work, AXIS_Z + b)
                lin_b = cross(z_b, sub(com, _row(work, ORIGIN + b)))
                rot = dot(z_a, z_b) - xa * dot(x_axis, z_b)
                inertia[a, b] += mass * dot(lin_a, lin_b) + rod * rot
    for a in range(n):
        for b in range(a):
            inertia[b, a] = inertia[a, b]


@njit(cache=True)
def rnea_from_frames(qd: FloatArray, qdd: FloatArray | None, work: FloatArray,
                     joints: FloatArray, gravity: FloatArray, tau: FloatArray) -> None:
    """Write ``M qdd + V + G`` (recursive Newton-Euler, base frame) into ``tau``.

    ``qdd`` None means zero accelerations (the bias ``h``).
    """
    n = qd.shape[0]
    w: Vec = (0.0, 0.0, 0.0)
    dw: Vec = (0.0, 0.0, 0.0)
    origin_acc: Vec = (-gravity[0], -gravity[1], -gravity[2])
    # Link rows reuse the workspace after the frames: omega, alpha, COM acceleration.
    omega, alpha, acc = WORK_ROWS, WORK_ROWS + n, WORK_ROWS + 2 * n
    for i in range(n):
        z = _row(work, AXIS_Z + i)
        dw = add(dw, scale(qd[i], cross(w, z)))
        if qdd is not None:
            dw = add(dw, scale(qdd[i], z))
        w = add(w, scale(qd[i], z))
        base = _row(work, ORIGIN + i)
        arm = sub(_row(work, COM_ROW + i), base)
        _put(work, acc + i, add(origin_acc, add(cross(dw, arm), cross(w, cross(w, arm)))))
        link = sub(_row(work, ORIGIN + i + 1), base)
        origin_acc = add(origin_acc, add(cross(dw, link), cross(w, cross(w, link))))
        _put(work, omega + i, w)
        _put(work, alpha + i, dw)
    force: Vec = (0.0, 0.0, 0.0)
    moment: Vec = (0.0, 0.0, 0.0)
    for i in range(n - 1, -1, -1):
        x_axis = _row(work, AXIS_X + i)
        rod = rod_inertia(joints, i)
        w = _row(work, omega + i)
        dw = _row(work, alpha + i)
        # I_i v = rod (v - x (x . v)) for the slender rod.
        i_alpha = scale(rod, sub(dw, scale(dot(x_axis, dw), x_axis)))
        i_omega = scale(rod, sub(w, scale(dot(x_axis, w), x_axis)))
        link_force = scale(joints[i, MASS], _row(work, acc + i))
        base = _row(work, ORIGIN + i)
        moment = add(add(moment, cross(sub(_row(work, ORIGIN + i + 1), base), force)),
                     add(cross(sub(_row(work, COM_ROW + i), base), link_force),
                         add(i_alpha, cross(w, i_omega))))
        force = add(force, link_force)
        tau[i] = dot(_row(work, AXIS_Z + i), moment)


@njit(cache=True)
def workspace(n: int) -> FloatArray:
    """Return a workspace for :func:`frames` and :func:`rnea_from_frames` of ``n`` joints."""
    return np.zeros((WORK_ROWS + 3 * n, 3))


@njit(cache=True)
def mass_and_bias(q: FloatArray, qd: FloatArray, joints: FloatArray, gravity: FloatArray,
                  work: FloatArray, inertia: FloatArray, h: FloatArray) -> None:
    """Write ``M(q)`` into ``inertia`` and ``h = V(q, qd) + G(q)`` into ``h``."""
    frames(q, joints, work)
    mass_from_frames(work, joints, inertia)
    rnea_from_frames(qd, None, work, joints, gravity, h)


@njit(cache=True)
def mass_matrix(q: FloatArray, joints: FloatArray) -> FloatArray:
    """Return the link inertia matrix ``M(q)`` of eq. (10) (no rotor inertia)."""
    work = workspace(q.shape[0])
    frames(q, joints, work)
    inertia = np.empty((q.shape[0], q.shape[0]))
    mass_from_frames(work, joints, inertia)
    return inertia


@njit(cache=True)
def inverse_dynamics(q: FloatArray, qd: FloatArray, qdd: FloatArray, joints: FloatArray,
                     gravity: FloatArray) -> FloatArray:
    """Return ``M(q) qdd + V(q, qd) + G(q)``."""
    work = workspace(q.shape[0])
    frames(q, joints, work)
    tau = np.empty(q.shape[0])
    rnea_from_frames(qd, qdd, work, joints, gravity, tau)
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
