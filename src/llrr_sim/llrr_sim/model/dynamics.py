"""Rigid-body dynamics of the 3-joint chain, eq. (9)-(17), compiled for the hot path.

``M(q)`` is eq. (10) evaluated from the COM Jacobians of eq. (11)-(13); the bias
``h(q, qd) = V(q, qd) + G(q)`` comes from a recursive Newton-Euler pass instead of the
Christoffel sums of eq. (15): the tests prove both equal :mod:`llrr_sim.model.lagrange` (the
literal definitions, any number of joints) and Pinocchio to 1e-10. A link's inertia about
its centre of mass is ``I_c (I - x_i x_i^T)``, i.e. ``R_i diag(0, 1, 1) R_i^T I_c`` of
eq. (11), with ``I_c`` the packed :data:`~llrr_sim.model.packing.INERTIA` column (the rod's
``m l^2/12`` by default). Written for exactly three joints with 3-tuples
(:mod:`llrr_sim.model.vec3`): no heap allocation, about 0.08 us for M and h together
(:func:`rigid_body`, the plant's one call per evaluation).
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from llrr_sim.model.packing import (
    COM,
    COS_ALPHA,
    INERTIA,
    LENGTH,
    MASS,
    SIN_ALPHA,
    THETA_OFFSET,
    D,
    JointRow,
    JointRows,
    joint_rows,
)
from llrr_sim.model.vec3 import Vec, add, cross, dot, scale, sub

FloatArray = NDArray[np.float64]
Frame = tuple[Vec, Vec, Vec, Vec, Vec]
Matrix3 = tuple[float, float, float, float, float, float]
# One link's constants: (theta offset, cos alpha, sin alpha, length, d, COM distance, mass,
# transverse inertia I_c). The kernels pass tuples, not the table, to their inner functions
# (arrays passed between compiled functions are reference-counted).
Link = tuple[float, float, float, float, float, float, float, float]
Links = tuple[Link, Link, Link]


@njit(cache=True, inline='always')
def link_constants(row: JointRow) -> Link:
    """Return the :data:`Link` tuple of one joint row."""
    return (row[THETA_OFFSET], row[COS_ALPHA], row[SIN_ALPHA], row[LENGTH], row[D], row[COM],
            row[MASS], row[INERTIA])


@njit(cache=True, inline='always')
def links(joints: JointRows) -> Links:
    """Return the :data:`Link` tuples of the three joints."""
    return link_constants(joints[0]), link_constants(joints[1]), link_constants(joints[2])


@njit(cache=True)
def _next_frame(q: float, link: Link, x_axis: Vec, y_axis: Vec, z_axis: Vec,
                origin: Vec) -> Frame:
    # R_i = R_{i-1} Rz(theta) Rx(alpha); o_i = o_{i-1} + d z_{i-1} + a x_i.
    theta = q + link[0]
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = link[1], link[2]
    new_x = add(scale(ct, x_axis), scale(st, y_axis))
    turned_y = sub(scale(ct, y_axis), scale(st, x_axis))
    new_y = add(scale(ca, turned_y), scale(sa, z_axis))
    new_z = sub(scale(ca, z_axis), scale(sa, turned_y))
    length = link[3]
    new_origin = add(origin, add(scale(link[4], z_axis), scale(length, new_x)))
    com = sub(new_origin, scale(length - link[5], new_x))
    return new_x, new_y, new_z, new_origin, com


@njit(cache=True, inline='always')
def frames(q: Vec, l1: Link, l2: Link, l3: Link) -> tuple[Frame, Frame, Frame]:
    """Return, per link i = 1..3, ``(x_i, y_i, z_i, o_i, r_ci)`` in the base frame."""
    f1 = _next_frame(q[0], l1, (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0),
                     (0.0, 0.0, 0.0))
    f2 = _next_frame(q[1], l2, f1[0], f1[1], f1[2], f1[3])
    f3 = _next_frame(q[2], l3, f2[0], f2[1], f2[2], f2[3])
    return f1, f2, f3


@njit(cache=True)
def _term(link: Link, x_axis: Vec, lin_a: Vec, lin_b: Vec, z_a: Vec, z_b: Vec) -> float:
    # m J_T^T J_T + J_R^T I J_R entry (a, b) of link i, with I = I_c (1 - x x^T).
    rotation = dot(z_a, z_b) - dot(x_axis, z_a) * dot(x_axis, z_b)
    return link[6] * dot(lin_a, lin_b) + link[7] * rotation


@njit(cache=True, inline='always')
def mass_entries(l1: Link, l2: Link, l3: Link, f1: Frame, f2: Frame, f3: Frame) -> Matrix3:
    """Return ``(M00, M01, M02, M11, M12, M22)`` of eq. (10), links only."""
    z0: Vec = (0.0, 0.0, 1.0)
    o0: Vec = (0.0, 0.0, 0.0)
    x1, z1, o1, c1 = f1[0], f1[2], f1[3], f1[4]
    x2, z2, o2, c2 = f2[0], f2[2], f2[3], f2[4]
    x3, c3 = f3[0], f3[4]
    l10 = cross(z0, sub(c1, o0))
    l20, l21 = cross(z0, sub(c2, o0)), cross(z1, sub(c2, o1))
    l30, l31, l32 = cross(z0, sub(c3, o0)), cross(z1, sub(c3, o1)), cross(z2, sub(c3, o2))
    m00 = (_term(l1, x1, l10, l10, z0, z0) + _term(l2, x2, l20, l20, z0, z0)
           + _term(l3, x3, l30, l30, z0, z0))
    m01 = _term(l2, x2, l20, l21, z0, z1) + _term(l3, x3, l30, l31, z0, z1)
    m02 = _term(l3, x3, l30, l32, z0, z2)
    m11 = _term(l2, x2, l21, l21, z1, z1) + _term(l3, x3, l31, l31, z1, z1)
    m12 = _term(l3, x3, l31, l32, z1, z2)
    m22 = _term(l3, x3, l32, l32, z2, z2)
    return m00, m01, m02, m11, m12, m22


@njit(cache=True)
def _forward(w: Vec, dw: Vec, origin_acc: Vec, z: Vec, qd: float, qdd: float, base: Vec,
             frame: Frame) -> tuple[Vec, Vec, Vec, Vec]:
    # Angular velocity and acceleration of the link, then its COM and tip accelerations.
    dw = add(dw, add(scale(qdd, z), scale(qd, cross(w, z))))
    w = add(w, scale(qd, z))
    arm = sub(frame[4], base)
    com_acc = add(origin_acc, add(cross(dw, arm), cross(w, cross(w, arm))))
    link = sub(frame[3], base)
    tip_acc = add(origin_acc, add(cross(dw, link), cross(w, cross(w, link))))
    return w, dw, com_acc, tip_acc


@njit(cache=True)
def _backward(link: Link, force: Vec, moment: Vec, w: Vec, dw: Vec, com_acc: Vec, base: Vec,
              frame: Frame) -> tuple[Vec, Vec]:
    # Force and moment (about the link's joint) that the joint transmits to the link.
    x_axis = frame[0]
    inertia = link[7]
    i_alpha = scale(inertia, sub(dw, scale(dot(x_axis, dw), x_axis)))
    i_omega = scale(inertia, sub(w, scale(dot(x_axis, w), x_axis)))
    link_force = scale(link[6], com_acc)
    moment = add(add(moment, cross(sub(frame[3], base), force)),
                 add(cross(sub(frame[4], base), link_force), add(i_alpha, cross(w, i_omega))))
    return add(force, link_force), moment


@njit(cache=True, inline='always')
def rnea(qd: Vec, qdd: Vec, gravity: Vec, l1: Link, l2: Link, l3: Link, f1: Frame,
         f2: Frame, f3: Frame) -> Vec:
    """Return ``M qdd + V + G`` by recursive Newton-Euler in the base frame."""
    z0: Vec = (0.0, 0.0, 1.0)
    o0: Vec = (0.0, 0.0, 0.0)
    zero: Vec = (0.0, 0.0, 0.0)
    start: Vec = (-gravity[0], -gravity[1], -gravity[2])
    w1, dw1, a1, t1 = _forward(zero, zero, start, z0, qd[0], qdd[0], o0, f1)
    w2, dw2, a2, t2 = _forward(w1, dw1, t1, f1[2], qd[1], qdd[1], f1[3], f2)
    w3, dw3, a3, _ = _forward(w2, dw2, t2, f2[2], qd[2], qdd[2], f2[3], f3)
    force3, moment3 = _backward(l3, zero, zero, w3, dw3, a3, f2[3], f3)
    force2, moment2 = _backward(l2, force3, moment3, w2, dw2, a2, f1[3], f2)
    _, moment1 = _backward(l1, force2, moment2, w1, dw1, a1, o0, f1)
    return dot(z0, moment1), dot(f1[2], moment2), dot(f2[2], moment3)


@njit(cache=True)
def rigid_body(q: Vec, qd: Vec, gravity: Vec, chain: Links) -> tuple[Matrix3, Vec]:
    """Return the entries of ``M(q)`` (:func:`mass_entries`) and ``h(q, qd)``, frames shared.

    The plant's one call per evaluation: the helpers are inlined here, once, not into every
    caller (a call passing the frames costs more than the frames).
    """
    l1, l2, l3 = chain
    f1, f2, f3 = frames(q, l1, l2, l3)
    return (mass_entries(l1, l2, l3, f1, f2, f3),
            rnea(qd, (0.0, 0.0, 0.0), gravity, l1, l2, l3, f1, f2, f3))


@njit(cache=True)
def gravity_torques(q: Vec, chain: Links, gravity: Vec) -> Vec:
    """Return ``G(q)`` of eq. (16) for tuples (no allocation), without a Newton-Euler pass.

    ``G_j = dV/dq_j`` with ``V = -sum_i m_i g . r_ci``: ``G_j = -z_{j-1} . ((S_j - m_j o_{j-1})
    x g)``, ``S_j`` and ``m_j`` the first mass moment and the mass of links j..3.
    """
    l1, l2, l3 = chain
    f1, f2, f3 = frames(q, l1, l2, l3)
    mass3 = l3[6]
    mass2 = l2[6] + mass3
    moment3 = scale(mass3, f3[4])
    moment2 = add(scale(l2[6], f2[4]), moment3)
    moment1 = add(scale(l1[6], f1[4]), moment2)
    z0: Vec = (0.0, 0.0, 1.0)
    return (-dot(z0, cross(moment1, gravity)),
            -dot(f1[2], cross(sub(moment2, scale(mass2, f1[3])), gravity)),
            -dot(f2[2], cross(sub(moment3, scale(mass3, f2[3])), gravity)))


@njit(cache=True)
def mass_matrix(q: FloatArray, joints: FloatArray) -> FloatArray:
    """Return the link inertia matrix ``M(q)`` of eq. (10) (no rotor inertia)."""
    l1, l2, l3 = links(joint_rows(joints))
    f1, f2, f3 = frames((q[0], q[1], q[2]), l1, l2, l3)
    m00, m01, m02, m11, m12, m22 = mass_entries(l1, l2, l3, f1, f2, f3)
    return np.array(((m00, m01, m02), (m01, m11, m12), (m02, m12, m22)))


@njit(cache=True)
def joint_torques(q: Vec, qd: Vec, qdd: Vec, chain: Links, gravity: Vec) -> Vec:
    """Return ``M(q) qdd + V(q, qd) + G(q)`` for tuples (no allocation)."""
    l1, l2, l3 = chain
    f1, f2, f3 = frames(q, l1, l2, l3)
    return rnea(qd, qdd, gravity, l1, l2, l3, f1, f2, f3)


@njit(cache=True)
def inverse_dynamics(q: FloatArray, qd: FloatArray, qdd: FloatArray, joints: FloatArray,
                     gravity: FloatArray) -> FloatArray:
    """Return ``M(q) qdd + V(q, qd) + G(q)``."""
    return np.array(joint_torques((q[0], q[1], q[2]), (qd[0], qd[1], qd[2]),
                                  (qdd[0], qdd[1], qdd[2]), links(joint_rows(joints)),
                                  (gravity[0], gravity[1], gravity[2])))


@njit(cache=True)
def bias(q: FloatArray, qd: FloatArray, joints: FloatArray, gravity: FloatArray) -> FloatArray:
    """Return ``h = V(q, qd) + G(q)``."""
    return inverse_dynamics(q, qd, np.zeros(3), joints, gravity)


@njit(cache=True)
def gravity_torque(q: FloatArray, joints: FloatArray, gravity: FloatArray) -> FloatArray:
    """Return ``G(q)`` of eq. (16) (:func:`gravity_torques`)."""
    return np.array(gravity_torques((q[0], q[1], q[2]), links(joint_rows(joints)),
                                    (gravity[0], gravity[1], gravity[2])))
