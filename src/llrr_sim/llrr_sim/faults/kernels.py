"""The fault table and the compiled functions that apply it, offline and live alike.

A fault table is a float array, one row per fault (:data:`N_COLUMNS`): its kind, its joint
(:data:`ALL_JOINTS` for every joint), its onset and end (s, ``inf`` for none; active while
``onset <= t < end``), up to :data:`N_VALUES` values in the order of its kind's parameters
(:mod:`llrr_sim.faults.spec`) and :data:`N_MEMORY` slots of memory (zeros to start; a frozen
encoder keeps its value there, a random fault its draw counter). Four functions apply it at
time ``t``; each leaves its inputs alone when no row is active:

* :func:`sensed`: what the controller is given (sensor faults);
* :func:`actuated`: the voltage the motors get instead of the command (drivers, supply,
  communication);
* :func:`fault_torque`: joint torque added to the plant (mechanics, patient);
* :func:`refresh_plant`: the joint table the plant is integrated with (open circuit, power
  loss and its brake, friction, a patient's sustained resistance), and the plant state it
  continues from.

The compiled closed loop (:func:`llrr_sim.control.law.closed_loop`) calls them once per
control period from the first onset on (inlined: a call would cost reference counting of the
arrays every period), and :func:`modes_hold` when a fault torque changes; the live twin
(:class:`llrr_sim.faults.live.LiveFaults`) once per integration chunk. Random faults draw
from a counter-based hash of their seed (splitmix64), so a run's draws depend neither on
threads nor on other runs.
"""

from __future__ import annotations

import math
from typing import Final

import numpy as np
from numba import njit
from numpy.typing import NDArray

from llrr_sim.model import hybrid
from llrr_sim.model.hybrid import Modes, State
from llrr_sim.model.packing import COULOMB, INDUCTANCE, STATIC, JointRows, PlantRow
from llrr_sim.model.vec3 import Vec

FloatArray = NDArray[np.float64]

# Table columns.
KIND: Final = 0
JOINT: Final = 1
ONSET: Final = 2
END: Final = 3
VALUE: Final = 4
N_VALUES: Final = 4
MEMORY: Final = VALUE + N_VALUES
N_MEMORY: Final = 2
N_COLUMNS: Final = MEMORY + N_MEMORY
ALL_JOINTS: Final = -1

# Kinds (their names, parameters and documentation: spec.KINDS, in this order).
ENCODER_FROZEN: Final = 0
ENCODER_OFFSET: Final = 1
ENCODER_NOISE: Final = 2
STATES_LOST: Final = 3
SENSOR_NAN: Final = 4
CURRENT_ZERO: Final = 5
OPEN_CIRCUIT: Final = 6
DRIVER_STUCK: Final = 7
SUPPLY_SAG: Final = 8
POWER_LOSS: Final = 9
FRICTION_JUMP: Final = 10
OBSTRUCTION: Final = 11
COMMAND_DELAY: Final = 12
COMMAND_DROP: Final = 13
SPASTIC_CATCH: Final = 14
CLONUS: Final = 15
SUSTAINED_RESISTANCE: Final = 16
VOLUNTARY_PUSH: Final = 17
N_KINDS: Final = 18

# Work array of :func:`actuated`: the voltage applied last, then a ring of the commands
# given (time, three voltages), newest at the head.
LAST_APPLIED: Final = 0
RING_HEAD: Final = 3
RING_COUNT: Final = 4
RING: Final = 5
RING_COLUMNS: Final = 4


@njit(cache=True)
def work_size(table: FloatArray, period: float) -> int:
    """Return the length of the work array :func:`actuated` needs for commands every ``period``.

    The ring holds every command of the longest delay, plus two.
    """
    longest = -1.0
    for f in range(table.shape[0]):
        if int(table[f, KIND]) == COMMAND_DELAY:
            longest = max(longest, table[f, VALUE])
    entries = math.ceil(longest / period) + 2 if longest >= 0.0 else 0
    return RING + RING_COLUMNS * entries


@njit(cache=True, inline='always')
def _active(table: FloatArray, f: int, t: float) -> bool:
    return bool(table[f, ONSET] <= t < table[f, END])


@njit(cache=True, inline='always')
def _applies(table: FloatArray, f: int, j: int) -> bool:
    joint = int(table[f, JOINT])
    return joint == ALL_JOINTS or joint == j


@njit(cache=True, inline='always')
def _with(v: Vec, j: int, value: float) -> Vec:
    return (value if j == 0 else v[0], value if j == 1 else v[1], value if j == 2 else v[2])


@njit(cache=True, inline='always')
def _mix(z: np.uint64) -> np.uint64:
    # splitmix64's finaliser.
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


@njit(cache=True)
def uniform(seed: float, counter: float) -> float:
    """Return the ``counter``-th uniform draw in (0, 1) of ``seed`` (both whole numbers)."""
    z = _mix(np.uint64(int(seed)) * np.uint64(0x9E3779B97F4A7C15)
             + np.uint64(int(counter)) + np.uint64(1))
    return (float(z >> np.uint64(11)) + 0.5) / 9007199254740992.0


@njit(cache=True)
def gaussian(seed: float, counter: float) -> float:
    """Return a standard normal draw from two :func:`uniform` draws (Box-Muller)."""
    u1 = uniform(seed, 2.0 * counter)
    u2 = uniform(seed, 2.0 * counter + 1.0)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


@njit(cache=True, inline='always')
def sensed(table: FloatArray, t: float, position: Vec, velocity: Vec, current: Vec
           ) -> tuple[Vec, Vec, Vec, bool]:
    """Return the measurement the controller is given at ``t`` and whether one arrives.

    A frozen encoder reads its value at onset (velocity 0, as derived from it); an offset
    adds to the position; noise adds ``sigma N(0, 1)`` per reading; NaN replaces the
    position; the current reading sticks at 0; states lost: nothing arrives (``False``).
    """
    delivered = True
    for f in range(table.shape[0]):
        if not _active(table, f, t):
            continue
        kind = int(table[f, KIND])
        if kind == STATES_LOST:
            delivered = False
            continue
        for j in range(3):
            if not _applies(table, f, j):
                continue
            if kind == ENCODER_FROZEN:
                if table[f, MEMORY] == 0.0:
                    table[f, MEMORY], table[f, MEMORY + 1] = 1.0, position[j]
                position = _with(position, j, table[f, MEMORY + 1])
                velocity = _with(velocity, j, 0.0)
            elif kind == ENCODER_OFFSET:
                position = _with(position, j, position[j] + table[f, VALUE])
            elif kind == ENCODER_NOISE:
                draw = gaussian(table[f, VALUE + 1], table[f, MEMORY])
                table[f, MEMORY] += 1.0
                position = _with(position, j, position[j] + table[f, VALUE] * draw)
            elif kind == SENSOR_NAN:
                position = _with(position, j, np.nan)
            elif kind == CURRENT_ZERO:
                current = _with(current, j, 0.0)
    return position, velocity, current, delivered


@njit(cache=True)
def _delayed(work: FloatArray, t: float, delay: float, j: int) -> float:
    # The newest command at least ``delay`` old for joint j; 0 before the first one.
    size = (work.shape[0] - RING) // RING_COLUMNS
    head, count = int(work[RING_HEAD]), int(work[RING_COUNT])
    for back in range(count):
        slot = RING + RING_COLUMNS * ((head - back) % size)
        if work[slot] <= t - delay + 1e-12:
            return float(work[slot + 1 + j])
    return 0.0


@njit(cache=True, inline='always')
def actuated(table: FloatArray, work: FloatArray, t: float, command: Vec, supply: float
             ) -> Vec:
    """Return the voltages the motors get at ``t`` for the controller's ``command``.

    In order: a delayed command is the newest at least ``delay`` old (0 before); a dropped
    one (probability ``p`` per command) leaves the previous voltage applied; a stuck driver
    applies its voltage; a sagging supply clamps to its voltage; an open motor circuit or a
    power loss gets none. ``work`` (:func:`work_size`, zeros to start) holds what is needed
    between calls.
    """
    size = (work.shape[0] - RING) // RING_COLUMNS
    if size > 0:
        head = (int(work[RING_HEAD]) + 1) % size
        slot = RING + RING_COLUMNS * head
        work[slot], work[slot + 1], work[slot + 2], work[slot + 3] = (
            t, command[0], command[1], command[2])
        work[RING_HEAD], work[RING_COUNT] = head, min(work[RING_COUNT] + 1.0, size)
    applied = command
    for f in range(table.shape[0]):
        if _active(table, f, t) and int(table[f, KIND]) == COMMAND_DELAY:
            for j in range(3):
                if _applies(table, f, j):
                    applied = _with(applied, j, _delayed(work, t, table[f, VALUE], j))
    for f in range(table.shape[0]):
        if not _active(table, f, t):
            continue
        kind = int(table[f, KIND])
        if kind == COMMAND_DROP:
            dropped = uniform(table[f, VALUE + 1], table[f, MEMORY]) < table[f, VALUE]
            table[f, MEMORY] += 1.0
            if dropped:
                for j in range(3):
                    if _applies(table, f, j):
                        applied = _with(applied, j, work[LAST_APPLIED + j])
    for f in range(table.shape[0]):
        if not _active(table, f, t):
            continue
        kind = int(table[f, KIND])
        for j in range(3):
            if not _applies(table, f, j):
                continue
            if kind == DRIVER_STUCK:
                applied = _with(applied, j, table[f, VALUE])
            elif kind == SUPPLY_SAG:
                sag = table[f, VALUE]
                applied = _with(applied, j, min(max(applied[j], -sag), sag))
    for f in range(table.shape[0]):
        kind = int(table[f, KIND])
        if _active(table, f, t) and (kind == OPEN_CIRCUIT or kind == POWER_LOSS):
            for j in range(3):
                if _applies(table, f, j):
                    applied = _with(applied, j, 0.0)
    for j in range(3):
        applied = _with(applied, j, min(max(applied[j], -supply), supply))
        work[LAST_APPLIED + j] = applied[j]
    return applied


@njit(cache=True, inline='always')
def _joint_torque(table: FloatArray, f: int, kind: int, t: float, q: float, qd: float) -> float:
    if kind == OBSTRUCTION:
        angle, stiffness, side = table[f, VALUE], table[f, VALUE + 1], table[f, VALUE + 2]
        return float(-stiffness * (q - angle)) if side * (q - angle) > 0.0 else 0.0
    if kind == SPASTIC_CATCH:
        threshold, gain = table[f, VALUE], table[f, VALUE + 1]
        return float(-gain * (max(qd - threshold, 0.0) - max(-qd - threshold, 0.0)))
    if kind == CLONUS:
        amplitude, frequency = table[f, VALUE], table[f, VALUE + 1]
        return float(amplitude * math.sin(2.0 * math.pi * frequency * (t - table[f, ONSET])))
    if kind == VOLUNTARY_PUSH:
        return float(table[f, VALUE])
    return 0.0


@njit(cache=True, inline='always')
def fault_torque(table: FloatArray, t: float, position: Vec, velocity: Vec) -> Vec:
    """Return the joint torque (N m) that mechanics and patient faults add at ``t``.

    An obstruction is a spring ``-k (q - angle)`` on the side ``side`` of its angle; a
    spastic catch resists ``gain (|qd| - threshold)`` above its threshold speed; clonus is
    ``A sin(2 pi f (t - onset))``; a voluntary push is a constant torque. (A sustained
    resistance is friction: :func:`faulted_joints`.)
    """
    tau = (0.0, 0.0, 0.0)
    for f in range(table.shape[0]):
        if not _active(table, f, t):
            continue
        kind = int(table[f, KIND])
        for j in range(3):
            if _applies(table, f, j):
                tau = _with(tau, j, tau[j] + _joint_torque(table, f, kind, t, position[j],
                                                           velocity[j]))
    return tau


@njit(cache=True, inline='always')
def plant_signature(table: FloatArray, t: float) -> int:
    """Return a number that changes whenever the set of active table-changing faults does."""
    signature = 0
    for f in range(table.shape[0]):
        kind = int(table[f, KIND])
        if (kind == OPEN_CIRCUIT or kind == POWER_LOSS or kind == FRICTION_JUMP
                or kind == SUSTAINED_RESISTANCE) and _active(table, f, t):
            signature += 1 << f
    return signature


@njit(cache=True)
def faulted_joints(table: FloatArray, t: float, nominal: FloatArray, out: FloatArray) -> None:
    """Write the joint table in force at ``t`` into ``out`` (``nominal`` changed by faults).

    An open motor circuit (alone, or every motor at a power loss) has an infinite
    inductance: with its current set to zero it stays zero, ``di/dt = (U - R i - Ke Kg qd) /
    L = 0``, and the motor gives no torque and no back-EMF braking. A power loss engages the
    holding brakes, if any: their torque adds to the static and Coulomb friction (the brake
    slips beyond it). A friction jump adds its torque to both, and so does a sustained
    resistance: a torque that opposes the motion whatever its speed, and holds the joint at
    rest up to itself, is dry friction, and the plant's stick-slip modes resolve it exactly
    (as a torque of the speed, held over the control period, it would be either a step at
    zero speed or, ramped, a damping too stiff for the period: the joint would chatter).
    """
    out[:] = nominal
    for f in range(table.shape[0]):
        if not _active(table, f, t):
            continue
        kind = int(table[f, KIND])
        for j in range(3):
            if not _applies(table, f, j):
                continue
            if kind == OPEN_CIRCUIT:
                out[j, INDUCTANCE] = np.inf
            elif kind == POWER_LOSS:
                out[j, INDUCTANCE] = np.inf
                out[j, STATIC] += table[f, VALUE + j]
                out[j, COULOMB] += table[f, VALUE + j]
            elif kind == FRICTION_JUMP or kind == SUSTAINED_RESISTANCE:
                out[j, STATIC] += table[f, VALUE]
                out[j, COULOMB] += table[f, VALUE]


@njit(cache=True)
def fault_plant(table: FloatArray, t: float, nominal: FloatArray, joints: FloatArray,
                x: FloatArray) -> None:
    """Write the joint table in force at ``t`` into ``joints``; zero open motors' currents in x.

    :func:`faulted_joints`, then the state (9,) the plant goes on from.
    """
    faulted_joints(table, t, nominal, joints)
    for j in range(3):
        if joints[j, INDUCTANCE] == np.inf:
            x[6 + j] = 0.0


@njit(cache=True)
def refresh_plant(table: FloatArray, t: float, signature: int, nominal: FloatArray,
                  joints: FloatArray, state: State, modes: Modes, plant: PlantRow,
                  held: Vec) -> tuple[int, bool, State, Modes]:
    """Bring ``joints`` and the plant state up to the faults active at ``t``.

    Returns the new signature (:func:`plant_signature`; ``signature`` is the last one, -1
    before the first call), whether anything changed, and the state and modes to go on from
    (:func:`fault_plant`; the modes of the joints at rest resolved again with the new
    friction, ``plant`` and the external torque ``held`` as the plant is integrated with).
    """
    now = plant_signature(table, t)
    if now == signature:
        return signature, False, state, modes
    x = np.array(state)
    fault_plant(table, t, nominal, joints, x)
    new_modes, _ = hybrid.handle_events(x, np.array(modes), np.zeros(6, np.bool_), joints,
                                        np.array(plant + held))
    return now, True, hybrid.as_state(x), hybrid.as_modes(new_modes)


@njit(cache=True, inline='always')
def modes_hold(state: State, modes: Modes, voltage: Vec, torque: Vec, joints: JointRows,
               plant: PlantRow) -> bool:
    """Return whether ``modes`` stay valid at ``state`` with the external ``torque``.

    True when no event function (:func:`~llrr_sim.model.hybrid.plant_events`) is negative
    and every joint at rest is held: then the integrator's resolving of the modes for a
    changed torque (:func:`llrr_sim.model.integrator.step`: events with a negative value,
    then the most held joints) would change nothing, and the closed loop may skip it. Fault
    torques change every period (clonus, a catch); resolving costs ten plant periods.
    """
    _, joint_torque = hybrid.plant_rates(state, voltage, modes, joints, plant, torque)
    events = hybrid.plant_events(state, modes, joint_torque, joints, plant)
    for e in range(6):
        if events[e] < 0.0:
            return False
    for j in range(3):
        if state[3 + j] == 0.0 and hybrid.is_free(modes[j]):
            return False
    return True
