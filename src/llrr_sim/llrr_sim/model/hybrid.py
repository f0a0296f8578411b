"""The hybrid plant: joint modes, friction, motors, holding torques, mode resolution, impacts.

State ``x = (q, qd, i)`` (9 values). Each joint is in one mode: slipping forwards
(:data:`SLIP_POS`) or backwards (:data:`SLIP_NEG`) with friction ``-+Fc - b qd``; stuck
(:data:`STUCK`, ``qd = qdd = 0``, held by static friction up to ``Fs``); or held at its upper
(:data:`AT_MAX`) or lower (:data:`AT_MIN`) hard stop. The holding torques of the held joints
are solved from the fully coupled dynamics with their accelerations constrained to zero.
Applied joint torques (the external torque input and the passive moments of
:mod:`llrr_sim.model.passive`) enter beside the motor's, so holding torques, break-away and
mode resolution see them. Everything here is compiled and shared by the fixed-step
integrator and the reference solver.
"""

from __future__ import annotations

from typing import Final

import numpy as np
from numba import njit
from numpy.typing import NDArray

from llrr_sim.model.dynamics import Matrix3, links, mass_matrix, rigid_body
from llrr_sim.model.packing import (
    COULOMB,
    GEAR,
    GX,
    GY,
    GZ,
    INDUCTANCE,
    KE,
    KM,
    LIMITS,
    PASSIVE,
    PASSIVE_DAMPING,
    PASSIVE_EXPONENT,
    PASSIVE_GAIN,
    PASSIVE_OFFSET,
    PASSIVE_SCALE,
    QMAX,
    QMIN,
    RESISTANCE,
    ROTOR,
    SPASTIC_GAIN_NEG,
    SPASTIC_GAIN_POS,
    SPASTIC_THRESHOLD_NEG,
    SPASTIC_THRESHOLD_POS,
    STATIC,
    VISCOUS,
    JointRows,
    PlantRow,
    held_torque,
    joint_rows,
    plant_row,
)
from llrr_sim.model.passive import MAX_TERMS
from llrr_sim.model.vec3 import Vec

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

SLIP_POS: Final = 1
SLIP_NEG: Final = -1
STUCK: Final = 0
AT_MAX: Final = 2
AT_MIN: Final = -2

N_JOINTS: Final = 3
N_STATE: Final = 9
State = tuple[float, float, float, float, float, float, float, float, float]
Modes = tuple[int, int, int]
Events = tuple[float, float, float, float, float, float]
NO_EVENT: Final = 1.0e300


@njit(cache=True, inline='always')
def is_free(mode: int) -> bool:
    """Return whether a joint in ``mode`` moves (slips)."""
    return mode == SLIP_POS or mode == SLIP_NEG


@njit(cache=True, inline='always')
def all_held(modes: Modes) -> bool:
    """Return whether no joint slips: then ``qd = qdd = 0`` and only the currents move."""
    return not (is_free(modes[0]) or is_free(modes[1]) or is_free(modes[2]))


@njit(cache=True)
def total_inertia(q: FloatArray, joints: FloatArray) -> FloatArray:
    """Return ``M(q) + diag(Kg^2 Im)``: links plus the rotors seen through the gearboxes."""
    inertia = mass_matrix(q, joints)
    for j in range(q.shape[0]):
        inertia[j, j] += joints[j, GEAR] ** 2 * joints[j, ROTOR]
    return inertia


@njit(cache=True, error_model='numpy')
def solve_masked(a: Matrix3, b: Vec, free0: bool, free1: bool, free2: bool) -> Vec:
    """Solve ``A[F, F] x[F] = b[F]`` for the free set F; ``x`` is exactly 0 elsewhere.

    ``a`` holds ``(A00, A01, A02, A11, A12, A22)`` of a symmetric positive definite matrix.
    A held joint's row and column are replaced by the identity, so its unknown is exactly
    ``0 / 1``. Cramer's rule, ``x = adj(A) b / det(A)``: one division where a Cholesky
    solve chains three square roots and six divisions, on the critical path of every RK4
    stage (0.03 us of 0.15 us per plant evaluation); for the well-conditioned inertia
    matrices here (rotor inertias on the diagonal) as accurate. A singular matrix (say masses
    of 1e-300 and no rotors) gives non-finite values, not ``ZeroDivisionError``.
    """
    a00 = a[0] if free0 else 1.0
    a11 = a[3] if free1 else 1.0
    a22 = a[5] if free2 else 1.0
    a01 = a[1] if free0 and free1 else 0.0
    a02 = a[2] if free0 and free2 else 0.0
    a12 = a[4] if free1 and free2 else 0.0
    b0 = b[0] if free0 else 0.0
    b1 = b[1] if free1 else 0.0
    b2 = b[2] if free2 else 0.0
    c00 = a11 * a22 - a12 * a12
    c01 = a02 * a12 - a01 * a22
    c02 = a01 * a12 - a02 * a11
    c11 = a00 * a22 - a02 * a02
    c12 = a01 * a02 - a00 * a12
    c22 = a00 * a11 - a01 * a01
    inverse_det = 1.0 / (a00 * c00 + a01 * c01 + a02 * c02)
    return ((c00 * b0 + c01 * b1 + c02 * b2) * inverse_det,
            (c01 * b0 + c11 * b1 + c12 * b2) * inverse_det,
            (c02 * b0 + c12 * b1 + c22 * b2) * inverse_det)


@njit(cache=True, inline='always')
def _passive_moment(j: int, x: State, joints: JointRows) -> float:
    # tau_p of docs/model.md: elastic exponentials, damping, spastic resistance above v+-.
    row = joints[j]
    tau: float = row[PASSIVE_OFFSET]
    for k in range(MAX_TERMS):
        scale = row[PASSIVE_SCALE + k]
        if scale != 0.0:  # an unused term: no exp, no 0 * inf
            gain = PASSIVE_GAIN + 3 * k
            tau += scale * np.exp(row[PASSIVE_EXPONENT + k] + row[gain] * x[0]
                                  + row[gain + 1] * x[1] + row[gain + 2] * x[2])
    qd = x[3 + j]
    tau -= row[PASSIVE_DAMPING] * qd
    tau -= row[SPASTIC_GAIN_POS] * max(qd - row[SPASTIC_THRESHOLD_POS], 0.0)
    tau += row[SPASTIC_GAIN_NEG] * max(-qd - row[SPASTIC_THRESHOLD_NEG], 0.0)
    return tau


@njit(cache=True, inline='always')
def passive_moments(x: State, joints: JointRows, plant: PlantRow) -> Vec:
    """Return the passive joint moments ``tau_p`` at state ``x`` (zeros when disabled)."""
    if plant[PASSIVE] > 0.0:
        return _passive_moment(0, x, joints), _passive_moment(1, x, joints), _passive_moment(
            2, x, joints)
    return 0.0, 0.0, 0.0


@njit(cache=True, inline='always')
def applied_torques(x: State, joints: JointRows, plant: PlantRow, external: Vec) -> Vec:
    """Return the joint torques applied besides motor and friction: external + passive."""
    if plant[PASSIVE] > 0.0:
        passive = passive_moments(x, joints, plant)
        return (external[0] + passive[0], external[1] + passive[1], external[2] + passive[2])
    return external


@njit(cache=True, inline='always')
def plant_accelerations(x: State, modes: Modes, joints: JointRows, plant: PlantRow,
                        external: Vec) -> tuple[Vec, Vec]:
    """Return ``(qdd, joint_torque)`` of :func:`accelerations` for tuples.

    The hot path works on tuples (:data:`~llrr_sim.model.packing.JointRows`,
    ``external`` the external joint torque): no array views, no reference counting.
    """
    (m00, m01, m02, m11, m12, m22), h = rigid_body((x[0], x[1], x[2]), (x[3], x[4], x[5]),
                                                   (plant[GX], plant[GY], plant[GZ]),
                                                   links(joints))
    r0, r1, r2 = joints
    m00 += r0[GEAR] ** 2 * r0[ROTOR]
    m11 += r1[GEAR] ** 2 * r1[ROTOR]
    m22 += r2[GEAR] ** 2 * r2[ROTOR]
    free0, free1, free2 = is_free(modes[0]), is_free(modes[1]), is_free(modes[2])
    # Friction of the slipping joints: -s Fc - b qd.
    t0 = -modes[0] * r0[COULOMB] - r0[VISCOUS] * x[3] if free0 else 0.0
    t1 = -modes[1] * r1[COULOMB] - r1[VISCOUS] * x[4] if free1 else 0.0
    t2 = -modes[2] * r2[COULOMB] - r2[VISCOUS] * x[5] if free2 else 0.0
    # Motor torque through the gearbox plus the applied torques.
    applied = applied_torques(x, joints, plant, external)
    drive0 = r0[GEAR] * r0[KM] * x[6] + applied[0]
    drive1 = r1[GEAR] * r1[KM] * x[7] + applied[1]
    drive2 = r2[GEAR] * r2[KM] * x[8] + applied[2]
    a0, a1, a2 = solve_masked((m00, m01, m02, m11, m12, m22),
                              (drive0 - h[0] + t0, drive1 - h[1] + t1, drive2 - h[2] + t2),
                              free0, free1, free2)
    # Holding torque of a held joint: (M qdd)_j + h_j - Kg Km i_j - applied_j.
    if not free0:
        t0 = m00 * a0 + m01 * a1 + m02 * a2 + h[0] - drive0
    if not free1:
        t1 = m01 * a0 + m11 * a1 + m12 * a2 + h[1] - drive1
    if not free2:
        t2 = m02 * a0 + m12 * a1 + m22 * a2 + h[2] - drive2
    return (a0, a1, a2), (t0, t1, t2)


@njit(cache=True, inline='always')
def current_rates(x: State, voltage: Vec, joints: JointRows) -> Vec:
    """Return ``di/dt = (U - R i - Ke Kg qd) / L`` per motor.

    Eq. (22) written in current, with omega the motor speed ``Kg qd``.
    """
    r0, r1, r2 = joints
    return ((voltage[0] - r0[RESISTANCE] * x[6] - r0[KE] * r0[GEAR] * x[3]) / r0[INDUCTANCE],
            (voltage[1] - r1[RESISTANCE] * x[7] - r1[KE] * r1[GEAR] * x[4]) / r1[INDUCTANCE],
            (voltage[2] - r2[RESISTANCE] * x[8] - r2[KE] * r2[GEAR] * x[5]) / r2[INDUCTANCE])


@njit(cache=True, inline='always')
def plant_rates(x: State, voltage: Vec, modes: Modes, joints: JointRows, plant: PlantRow,
                external: Vec) -> tuple[State, Vec]:
    """Return ``(dx/dt, joint_torque)`` for tuples (:func:`plant_accelerations`)."""
    qdd, torque = plant_accelerations(x, modes, joints, plant, external)
    di = current_rates(x, voltage, joints)
    return (x[3], x[4], x[5], qdd[0], qdd[1], qdd[2], di[0], di[1], di[2]), torque


@njit(cache=True, inline='always')
def as_state(x: FloatArray) -> State:
    """Return the state array as a tuple."""
    return (x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8])


@njit(cache=True, inline='always')
def as_modes(modes: IntArray) -> Modes:
    """Return the modes array as a tuple."""
    return (modes[0], modes[1], modes[2])


@njit(cache=True)
def passive_series(states: FloatArray, joints: FloatArray, plant: FloatArray) -> FloatArray:
    """Return ``tau_p`` (N, 3) at each state row of ``states`` (N, 9)."""
    moments = np.zeros((states.shape[0], N_JOINTS))
    rows, constants = joint_rows(joints), plant_row(plant)
    for n in range(states.shape[0]):
        moments[n] = passive_moments(as_state(states[n]), rows, constants)
    return moments


@njit(cache=True)
def accelerations(x: FloatArray, modes: IntArray, joints: FloatArray,
                  plant: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Return ``(qdd, joint_torque)`` in the given modes.

    ``joint_torque`` is the friction torque of a slipping joint (``-s Fc - b qd``) and the
    holding torque of a held one (friction plus hard stop), i.e. what the joint bearing
    applies so that ``(M + diag(Kg^2 Im)) qdd + h = Kg Km i + applied + joint_torque``, with
    ``applied`` the external torque in ``plant`` plus the passive moments.
    """
    qdd, torque = plant_accelerations(as_state(x), as_modes(modes), joint_rows(joints),
                                      plant_row(plant), held_torque(plant))
    return np.array(qdd), np.array(torque)


@njit(cache=True, inline='always')
def holding_interval(mode: int, static: float) -> tuple[float, float]:
    """Return the range of joint torque a held joint can take: friction, plus a stop's push."""
    if mode == AT_MAX:
        return -np.inf, static
    if mode == AT_MIN:
        return -static, np.inf
    return -static, static


@njit(cache=True, inline='always')
def _event_pair(j: int, x: State, mode: int, torque: float, joints: JointRows,
                limits: bool) -> tuple[float, float]:
    row = joints[j]
    if is_free(mode):
        stop = NO_EVENT
        if limits:
            stop = row[QMAX] - x[j] if mode == SLIP_POS else x[j] - row[QMIN]
        return mode * x[3 + j], stop
    low, high = holding_interval(mode, row[STATIC])
    return min(high - torque, torque - low), NO_EVENT


@njit(cache=True, inline='always')
def plant_events(x: State, modes: Modes, torque: Vec, joints: JointRows,
                 plant: PlantRow) -> Events:
    """Return the 6 event functions, each >= 0 while the modes stay valid.

    Entry j: a slipping joint's ``s qd`` (velocity reaches zero) or a held joint's margin to
    its holding limit (break-away or release from a stop); entry 3 + j: a slipping joint's
    distance to the hard stop it moves towards (when limits are enabled).
    """
    limits = plant[LIMITS] > 0.0
    g0, g3 = _event_pair(0, x, modes[0], torque[0], joints, limits)
    g1, g4 = _event_pair(1, x, modes[1], torque[1], joints, limits)
    g2, g5 = _event_pair(2, x, modes[2], torque[2], joints, limits)
    return g0, g1, g2, g3, g4, g5


@njit(cache=True)
def event_values(x: FloatArray, modes: IntArray, torque: FloatArray, joints: FloatArray,
                 plant: FloatArray) -> FloatArray:
    """Return the event functions of :func:`plant_events` as an array."""
    return np.array(plant_events(as_state(x), as_modes(modes), (torque[0], torque[1], torque[2]),
                                 joint_rows(joints), plant_row(plant)))


@njit(cache=True)
def _violation(x: FloatArray, modes: IntArray, candidate: NDArray[np.bool_],
               joints: FloatArray, plant: FloatArray) -> tuple[bool, float]:
    qdd, torque = accelerations(x, modes, joints, plant)
    inertia_diag = np.diag(total_inertia(x[0:3], joints))
    consistent = True
    violation = 0.0
    for j in range(N_JOINTS):
        if not candidate[j]:
            continue
        mode = modes[j]
        if is_free(mode):
            push = mode * qdd[j] * inertia_diag[j]
            if not push > 0.0:
                consistent = False
                violation += -push
        else:
            low, high = holding_interval(mode, joints[j, STATIC])
            excess = max(torque[j] - high, low - torque[j], 0.0)
            if excess > 0.0:
                consistent = False
                violation += excess
    return consistent, violation


@njit(cache=True)
def resolve_modes(x: FloatArray, modes: IntArray, forbid_hold: NDArray[np.bool_],
                  joints: FloatArray, plant: FloatArray) -> IntArray:
    """Return consistent modes for every joint at rest (``qd == 0`` exactly).

    A moving joint slips in its direction of motion. For the joints at rest, every
    assignment held / slip+ / slip- (held at a stop / slip away from it, for a joint on a
    stop) is tried: held needs its holding torque within :func:`holding_interval`, slipping
    needs the acceleration it produces to point the way it slips. The consistent assignment
    with the most held joints wins, ties going to the first in enumeration order (hip
    first; held, then +, then -). ``forbid_hold`` excludes holding (a joint that just broke
    away). Should no assignment be consistent (degenerate ties), the least violating one is
    taken.
    """
    limits = plant[LIMITS] > 0.0
    options = np.zeros((N_JOINTS, 3), dtype=np.int64)
    counts = np.ones(N_JOINTS, dtype=np.int64)
    candidate = np.zeros(N_JOINTS, dtype=np.bool_)
    base = modes.copy()
    for j in range(N_JOINTS):
        velocity = x[3 + j]
        if velocity != 0.0:
            base[j] = SLIP_POS if velocity > 0.0 else SLIP_NEG
            options[j, 0] = base[j]
            continue
        candidate[j] = True
        if limits and x[j] >= joints[j, QMAX]:
            choices = (AT_MAX, SLIP_NEG, SLIP_NEG)
            counts[j] = 2
        elif limits and x[j] <= joints[j, QMIN]:
            choices = (AT_MIN, SLIP_POS, SLIP_POS)
            counts[j] = 2
        else:
            choices = (STUCK, SLIP_POS, SLIP_NEG)
            counts[j] = 3
        for k in range(3):
            options[j, k] = choices[k]
        if forbid_hold[j]:
            for k in range(counts[j] - 1):
                options[j, k] = options[j, k + 1]
            counts[j] -= 1
    total = counts[0] * counts[1] * counts[2]
    best = base.copy()
    best_consistent = False
    best_held = -1
    best_violation = np.inf
    trial = base.copy()
    for index in range(total):
        rest = index
        held_count = 0
        for j in range(N_JOINTS):
            trial[j] = options[j, rest % counts[j]] if candidate[j] else base[j]
            rest //= counts[j]
            if candidate[j] and not is_free(trial[j]):
                held_count += 1
        consistent, violation = _violation(x, trial, candidate, joints, plant)
        if consistent:
            if not best_consistent or held_count > best_held:
                best[:] = trial
                best_consistent, best_held = True, held_count
        elif not best_consistent and violation < best_violation:
            best[:] = trial
            best_violation = violation
    return best


@njit(cache=True)
def impact(x: FloatArray, modes: IntArray, joint: int, joints: FloatArray) -> float:
    """Stop ``joint`` dead (plastic impact at a hard stop); return the kinetic energy lost.

    The other moving joints take the momentum-consistent velocity change
    ``M[F, F] dqd_F = M[F, joint] qd_joint`` (impulses only at the held joints and the stop);
    held joints stay at rest.
    """
    qd = x[3:6].copy()
    inertia = total_inertia(x[0:3], joints)
    energy_before = 0.5 * qd @ inertia @ qd
    free = np.zeros(N_JOINTS)
    for j in range(N_JOINTS):
        if is_free(modes[j]) and j != joint and qd[j] != 0.0:
            free[j] = 1.0
    a = (inertia[0, 0], inertia[0, 1], inertia[0, 2], inertia[1, 1], inertia[1, 2],
         inertia[2, 2])
    push = inertia[:, joint] * qd[joint]
    change = solve_masked(a, (push[0], push[1], push[2]), free[0] > 0.0, free[1] > 0.0,
                          free[2] > 0.0)
    qd += np.array(change) * free
    qd[joint] = 0.0
    x[3:6] = qd
    return float(energy_before - 0.5 * qd @ inertia @ qd)


@njit(cache=True)
def handle_events(x: FloatArray, modes: IntArray, fired: NDArray[np.bool_],
                  joints: FloatArray, plant: FloatArray) -> tuple[IntArray, float]:
    """Apply the events ``fired`` (and any whose function is already < 0) at state ``x``.

    A slipping joint whose speed reached zero gets ``qd = 0`` exactly; a held joint past its
    holding limit may no longer be held; a joint reaching a stop is put exactly on it and
    stopped by :func:`impact`. Then the modes of all joints at rest are resolved. ``x`` is
    updated in place; return the new modes and the kinetic energy lost in impacts.
    """
    _, torque = accelerations(x, modes, joints, plant)
    values = event_values(x, modes, torque, joints, plant)
    forbid_hold = np.zeros(N_JOINTS, dtype=np.bool_)
    for j in range(N_JOINTS):
        if fired[j] or values[j] < 0.0:
            if is_free(modes[j]):
                x[3 + j] = 0.0
            else:
                forbid_hold[j] = True
    lost = 0.0
    for j in range(N_JOINTS):
        if fired[3 + j] or values[3 + j] < 0.0:
            x[j] = joints[j, QMAX] if modes[j] == SLIP_POS else joints[j, QMIN]
            lost += impact(x, modes, j, joints)
    return resolve_modes(x, modes, forbid_hold, joints, plant), lost
