"""The hybrid plant: joint modes, friction, motors, holding torques, mode resolution, impacts.

State ``x = (q, qd, i)`` (9 values). Each joint is in one mode: slipping forwards
(:data:`SLIP_POS`) or backwards (:data:`SLIP_NEG`) with friction ``-+Fc - b qd``; stuck
(:data:`STUCK`, ``qd = qdd = 0``, held by static friction up to ``Fs``); or held at its upper
(:data:`AT_MAX`) or lower (:data:`AT_MIN`) hard stop. The holding torques of the held joints
are solved from the fully coupled dynamics with their accelerations constrained to zero.
Everything here is compiled and shared by the fixed-step integrator and the reference solver.
"""

from __future__ import annotations

from typing import Final

import numpy as np
from numba import njit
from numpy.typing import NDArray

from llrr_sim.model.dynamics import bias, mass_matrix
from llrr_sim.model.packing import (
    COULOMB, GEAR, GX, GZ, INDUCTANCE, KE, KM, LIMITS, QMAX, QMIN, RESISTANCE, ROTOR, STATIC,
    VISCOUS,
)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

SLIP_POS: Final = 1
SLIP_NEG: Final = -1
STUCK: Final = 0
AT_MAX: Final = 2
AT_MIN: Final = -2

N_JOINTS: Final = 3
N_STATE: Final = 9
NO_EVENT: Final = 1.0e300


@njit(cache=True)
def is_free(mode: int) -> bool:
    """Return whether a joint in ``mode`` moves (slips)."""
    return mode == SLIP_POS or mode == SLIP_NEG


@njit(cache=True)
def total_inertia(q: FloatArray, joints: FloatArray) -> FloatArray:
    """Return ``M(q) + diag(Kg^2 Im)``: links plus the rotors seen through the gearboxes."""
    inertia = mass_matrix(q, joints)
    for j in range(q.shape[0]):
        inertia[j, j] += joints[j, GEAR] ** 2 * joints[j, ROTOR]
    return inertia


@njit(cache=True)
def solve_masked(matrix: FloatArray, rhs: FloatArray, free: NDArray[np.bool_]) -> FloatArray:
    """Solve ``matrix[F, F] x[F] = rhs[F]`` for the free set F; ``x`` is exactly 0 elsewhere.

    Cholesky on the symmetric positive definite block (a held joint's row and column are
    replaced by the identity, so its unknown is exactly ``0 / 1``).
    """
    n = rhs.shape[0]
    a = np.zeros((n, n))
    b = np.zeros(n)
    for r in range(n):
        if free[r]:
            b[r] = rhs[r]
            for c in range(n):
                if free[c]:
                    a[r, c] = matrix[r, c]
        else:
            a[r, r] = 1.0
    low = np.zeros((n, n))
    for r in range(n):
        for c in range(r + 1):
            s = a[r, c]
            for k in range(c):
                s -= low[r, k] * low[c, k]
            low[r, c] = np.sqrt(s) if r == c else s / low[c, c]
    y = np.zeros(n)
    for r in range(n):
        s = b[r]
        for k in range(r):
            s -= low[r, k] * y[k]
        y[r] = s / low[r, r]
    x = np.zeros(n)
    for r in range(n - 1, -1, -1):
        s = y[r]
        for k in range(r + 1, n):
            s -= low[k, r] * x[k]
        x[r] = s / low[r, r]
    return x


@njit(cache=True)
def accelerations(x: FloatArray, modes: IntArray, joints: FloatArray,
                  plant: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Return ``(qdd, joint_torque)`` in the given modes.

    ``joint_torque`` is the friction torque of a slipping joint (``-s Fc - b qd``) and the
    holding torque of a held one (friction plus hard stop), i.e. what the joint bearing
    applies so that ``(M + diag(Kg^2 Im)) qdd + h = Kg Km i + joint_torque``.
    """
    q = x[0:3]
    qd = x[3:6]
    inertia = total_inertia(q, joints)
    h = bias(q, qd, joints, plant[GX:GZ + 1])
    free = np.empty(N_JOINTS, dtype=np.bool_)
    torque = np.zeros(N_JOINTS)
    rhs = np.empty(N_JOINTS)
    for j in range(N_JOINTS):
        free[j] = is_free(modes[j])
        motor = joints[j, GEAR] * joints[j, KM] * x[6 + j]
        if free[j]:
            torque[j] = -modes[j] * joints[j, COULOMB] - joints[j, VISCOUS] * qd[j]
        rhs[j] = motor - h[j] + torque[j]
    qdd = solve_masked(inertia, rhs, free)
    for j in range(N_JOINTS):
        if not free[j]:
            motor = joints[j, GEAR] * joints[j, KM] * x[6 + j]
            torque[j] = np.dot(inertia[j], qdd) + h[j] - motor
    return qdd, torque


@njit(cache=True)
def current_rate(x: FloatArray, voltage: FloatArray, joints: FloatArray) -> FloatArray:
    """Return ``di/dt = (U - R i - Ke Kg qd) / L`` (eq. (22) in current; omega = Kg qd)."""
    rate = np.empty(N_JOINTS)
    for j in range(N_JOINTS):
        back_emf = joints[j, KE] * joints[j, GEAR] * x[3 + j]
        rate[j] = (voltage[j] - joints[j, RESISTANCE] * x[6 + j] - back_emf) / joints[
            j, INDUCTANCE]
    return rate


@njit(cache=True)
def derivative(x: FloatArray, voltage: FloatArray, modes: IntArray, joints: FloatArray,
               plant: FloatArray) -> FloatArray:
    """Return ``dx/dt`` of the 9-state plant in the given modes."""
    qdd, _ = accelerations(x, modes, joints, plant)
    dx = np.empty(N_STATE)
    dx[0:3] = x[3:6]
    dx[3:6] = qdd
    dx[6:9] = current_rate(x, voltage, joints)
    return dx


@njit(cache=True)
def holding_interval(mode: int, static: float) -> tuple[float, float]:
    """Return the range of joint torque a held joint can take: friction, plus a stop's push."""
    if mode == AT_MAX:
        return -np.inf, static
    if mode == AT_MIN:
        return -static, np.inf
    return -static, static


@njit(cache=True)
def event_values(x: FloatArray, modes: IntArray, torque: FloatArray, joints: FloatArray,
                 plant: FloatArray) -> FloatArray:
    """Return the 6 event functions, each >= 0 while the modes stay valid.

    Entry j: a slipping joint's ``s qd`` (velocity reaches zero) or a held joint's margin to
    its holding limit (break-away or release from a stop); entry 3 + j: a slipping joint's
    distance to the hard stop it moves towards (when limits are enabled).
    """
    values = np.full(2 * N_JOINTS, NO_EVENT)
    limits = plant[LIMITS] > 0.0
    for j in range(N_JOINTS):
        mode = modes[j]
        if is_free(mode):
            values[j] = mode * x[3 + j]
            if limits:
                values[3 + j] = (joints[j, QMAX] - x[j] if mode == SLIP_POS
                                 else x[j] - joints[j, QMIN])
        else:
            low, high = holding_interval(mode, joints[j, STATIC])
            values[j] = min(high - torque[j], torque[j] - low)
    return values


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

    The other slipping joints take the momentum-consistent velocity change
    ``M[F, F] dqd_F = M[F, joint] qd_joint`` (impulse only at the held joints); held joints
    stay at rest.
    """
    q = x[0:3]
    qd = x[3:6].copy()
    inertia = total_inertia(q, joints)
    energy_before = 0.5 * qd @ inertia @ qd
    free = np.empty(N_JOINTS, dtype=np.bool_)
    for j in range(N_JOINTS):
        free[j] = is_free(modes[j]) and j != joint and qd[j] != 0.0
    change = solve_masked(inertia, inertia[:, joint] * qd[joint], free)
    for j in range(N_JOINTS):
        if free[j]:
            qd[j] += change[j]
    qd[joint] = 0.0
    x[3:6] = qd
    return energy_before - 0.5 * qd @ inertia @ qd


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
