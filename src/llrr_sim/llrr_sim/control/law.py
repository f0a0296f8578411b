"""The control law and the safety monitor of one control period, compiled.

One function, :func:`period`, does what happens at every control period, in the node
(through :func:`control_step`) and offline alike: take the measurement (or reject it), run
the safety checks, evaluate the reference, compute the motor voltages. Its memory is a float
array (:data:`N_STATE` slots, named below) and an event table, so the offline closed loop
runs in compiled code without Python in the loop: :func:`closed_loop` runs one exercise
against the plant, reducing it online to its metrics (:data:`N_METRICS` slots) and, when
given a log, logging every period; :func:`closed_loops` runs many, each by
:func:`closed_loop`, in numba's threads (here so that one file stamp keys numba's cache of
all). :mod:`llrr_sim.control.controller` is the Python face of it.

Voltage of joint ``j`` (``docs/control.md`` derives it from the model)::

    tau  = tau_ff + kp e + kd (qd_ref - qd) + integral,  e = q_ref - q
    U    = R / (Kg Km) * tau + Ke Kg qd_ref              (back-EMF term with feedforward only)

``tau_ff`` is ``G(q)`` plus friction ``s F + b qd_ref`` (``s`` ramps with ``qd_ref``, ``F``
the break-away ``Fs`` while the joint is at rest, else ``Fc``), plus ``M(q) qdd_ref +
V(q, qd_ref) + Kg^2 Im qdd_ref`` for computed torque. After a fault the leg is stopped by
the fault's stop category (``docs/safety.md``): category 2, every monitor fault and the
protective stop, holds it under power: the reference freezes at the measured posture and
trails the leg by at most ``max_tracking_error`` either way, gravity stays compensated; an
emergency stop takes the drivers off (0 V) at once (category 0) or after a category 2 hold
has brought the leg to rest (category 1), and measures the stopping angle.
"""

from __future__ import annotations

import math
from typing import Final

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from llrr_sim.control.config import MAX_LATENCY_PERIODS
from llrr_sim.control.trajectory import DURATION, START, sample_vec
from llrr_sim.faults import kernels as faulting
from llrr_sim.model import hybrid, integrator
from llrr_sim.model.dynamics import Links, gravity_torques, joint_torques, links
from llrr_sim.model.hybrid import State
from llrr_sim.model.packing import (
    COULOMB,
    GEAR,
    GX,
    GY,
    GZ,
    INDUCTANCE,
    KE,
    KM,
    RESISTANCE,
    ROTOR,
    STATIC,
    SUPPLY,
    VISCOUS,
    JointRows,
    PlantRow,
    as_tuple,
    held_torque,
    joint_rows,
    plant_row,
)
from llrr_sim.model.vec3 import Vec, add, sub

FloatArray = NDArray[np.float64]
#: A read-only table of three joint rows as tuples (the gains, the soft range) and the
#: settings as a tuple: arrays passed on in the loop are reference-counted every period.
Rows = tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]
Settings = tuple[float, ...]

N_JOINTS: Final = 3
ZERO: Final[Vec] = (0.0, 0.0, 0.0)

# Modes.
WAITING: Final = 0    # no valid measurement yet: no output
HOLDING: Final = 1    # holding a posture (before an exercise, after it, after a stop)
TRACKING: Final = 2   # following a motion
FAULT: Final = 3      # latched fault: stopped by its category (module docstring)

# Stop categories of IEC 60204-1 (state[STOP_CATEGORY]).
STOP_OFF: Final = 0         # drivers off at once
STOP_CONTROLLED: Final = 1  # hold until at rest (at most controller.stop_time), then off
STOP_HOLD: Final = 2        # hold under power
#: Seconds every joint must stay below friction_velocity for the leg to count as at rest
#: (a reversal or a leg that starts to fall passes through zero speed for milliseconds).
REST_TIME: Final = 0.2
#: Seconds over which the motor's motion seen by its back-EMF fades from the frozen-sensor
#: sum: at 30 deg/s a frozen reading passes 1 deg in 40 ms (the issue's bar: 100 ms), and
#: an old transient cannot add up with a new one.
PLAUSIBILITY_WINDOW: Final = 0.1
#: A rule checked by :func:`_check` clears its flag only once its measure is below this
#: share of its limit: a value hovering at the limit is one event, not one per crossing.
RELEASE: Final = 0.8

# Fault kinds, in the order of their checks.
RANGE: Final = 0
SPEED: Final = 1
TRACKING_ERROR: Final = 2
CURRENT: Final = 3
STALE: Final = 4
EMERGENCY_STOP: Final = 5     # requested (value: the category)
PROTECTIVE_STOP: Final = 6    # requested (value: 2)
INTERACTION: Final = 7        # estimated joint torque between robot and leg beyond the cap
FROZEN: Final = 8             # position constant while the motor current shows motion
CURRENT_MISMATCH: Final = 9   # measured current unlike the model's (power lost, open circuit)
UNCOMMANDED: Final = 10       # motion while none is commanded
OVERHEATING: Final = 11       # I2t heat of a winding at its continuous limit
IMPLAUSIBLE_POSITION: Final = 12  # a position step no motion of the joint can make
UNEXPECTED_TORQUE: Final = 13  # a torque on the leg beyond the model (push, obstruction)
N_KINDS: Final = 14
KIND_NAMES: Final = ('range_of_motion', 'speed', 'tracking_error', 'current', 'stale_state',
                     'emergency_stop', 'protective_stop', 'interaction_torque',
                     'frozen_sensor', 'implausible_current', 'motion_without_command',
                     'overheating', 'implausible_position', 'unexpected_torque')
ALL_JOINTS: Final = -1

# Feedforward choices (config.FEEDFORWARD_CHOICES in this order).
FF_NONE: Final = 0
FF_MODEL: Final = 1
FF_COMPUTED_TORQUE: Final = 2

# Gain table columns (one row per joint).
KP: Final = 0
KI: Final = 1
KD: Final = 2
INTEGRAL_LIMIT: Final = 3
N_GAINS: Final = 4

# Settings slots.
FEEDFORWARD: Final = 0
FRICTION_VELOCITY: Final = 1
MAX_SPEED: Final = 2
MAX_ERROR: Final = 3
MAX_CURRENT: Final = 4
SENSOR_TIMEOUT: Final = 5
PERIOD: Final = 6
MAX_INTERACTION: Final = 7     # per joint (3 slots)
PLAUSIBILITY_ANGLE: Final = 10
MAX_CURRENT_ERROR: Final = 11
HOLD_SPEED: Final = 12
RATED_CURRENT: Final = 13      # per joint
WINDING_TIME: Final = 16       # per joint
THERMAL_DERATE: Final = 19
EMERGENCY_CATEGORY: Final = 20
STOP_TIME: Final = 21
LATENCY_OUTPUTS: Final = 22    # outputs one measured period's voltage may come from
MAX_ACCELERATION: Final = 23   # per joint (3 slots): the most any torque can accelerate it
OBSERVER_GAIN: Final = 26      # K of the interaction torque's momentum observer (1/s)
MAX_UNEXPECTED: Final = 27     # per joint (3 slots): the largest residual torque allowed
N_SETTINGS: Final = 30

# State slots (three consecutive slots for per-joint values).
MODE: Final = 0
MOTION_START: Final = 1
EXERCISE: Final = 2        # 1 while the motion is an exercise (its end means completed)
COMPLETED: Final = 3
LAST_VALID: Final = 4      # stamp of the last accepted measurement
HAS_CURRENT: Final = 5
REJECTED: Final = 6        # measurements rejected (non-finite)
N_EVENTS: Final = 7
FAULT_KIND: Final = 8
FAULT_JOINT: Final = 9
FAULT_VALUE: Final = 10
FAULT_TIME: Final = 11
INTEGRAL: Final = 12
TARGET: Final = 15         # held posture
POSITION: Final = 18       # last accepted measurement
VELOCITY: Final = 21
MOTOR_CURRENT: Final = 24
VOLTAGE: Final = 27        # last output
REFERENCE: Final = 30      # reference position, velocity, acceleration
REFERENCE_VELOCITY: Final = 33
REFERENCE_ACCELERATION: Final = 36
ERROR: Final = 39
VIOLATED: Final = 42       # N_KINDS x N_JOINTS flags, for edge detection of events
STOP_CATEGORY: Final = VIOLATED + N_KINDS * N_JOINTS  # of the latched fault
STOP_START: Final = STOP_CATEGORY + 1      # time of the emergency stop
POWER_OFF: Final = STOP_CATEGORY + 2       # 1 once the drivers are off
ENGAGED: Final = STOP_CATEGORY + 3         # 1 while the emergency stop is held engaged
AT_REST_SINCE: Final = STOP_CATEGORY + 4   # since when every joint is at rest (inf: moving)
STOPPED: Final = STOP_CATEGORY + 5         # 1 once the stopped leg is at rest
STOP_POSITION: Final = STOP_CATEGORY + 6   # posture at the emergency stop
STOP_ANGLE: Final = STOP_CATEGORY + 9      # largest |position - STOP_POSITION| since
PREVIOUS_TIME: Final = STOP_CATEGORY + 12  # stamp of the measurement before the last
PREVIOUS_POSITION: Final = STOP_CATEGORY + 13
PREVIOUS_CURRENT: Final = STOP_CATEGORY + 16
FROZEN_ANGLE: Final = STOP_CATEGORY + 19   # motor motion (back-EMF) while q stays constant
HEAT: Final = STOP_CATEGORY + 22           # I2t heat per winding (1 = continuous limit)
INTERACTION_TORQUE: Final = STOP_CATEGORY + 25  # estimate of the last period
PREVIOUS_VELOCITY: Final = STOP_CATEGORY + 28
#: The last MAX_OUTPUTS outputs, newest at OUTPUT_COUNT mod MAX_OUTPUTS (rows of three): a
#: command may reach the driver periods late, so the voltage of a measured period is any of
#: the last LATENCY_OUTPUTS (docs/safety.md, "implausible current").
MAX_OUTPUTS: Final = MAX_LATENCY_PERIODS + 1
OUTPUT_COUNT: Final = STOP_CATEGORY + 31
UNPOWERED: Final = STOP_CATEGORY + 32      # 1: the latched fault found the motor unpowered
BLIND: Final = STOP_CATEGORY + 35         # 1: the joint's position reading is not trusted
ESTIMATE: Final = STOP_CATEGORY + 38      # dead-reckoned position (docs/safety.md, "blind")
MOTOR_SPEED: Final = STOP_CATEGORY + 41   # the motor's speed from its voltage equation
OBSERVED: Final = STOP_CATEGORY + 44      # the momentum observer's integral
RESIDUAL: Final = STOP_CATEGORY + 47      # its residual: the torque beyond the model
OUTPUTS: Final = STOP_CATEGORY + 50
N_STATE: Final = OUTPUTS + MAX_OUTPUTS * N_JOINTS

# Event table columns.
EVENT_TIME: Final = 0
EVENT_KIND: Final = 1
EVENT_JOINT: Final = 2
EVENT_VALUE: Final = 3
N_EVENT_COLUMNS: Final = 4
MAX_EVENTS: Final = 256

# Columns of the closed loop's log: time, reference, position, velocity, voltage, current.
LOG_TIME: Final = 0
LOG_REFERENCE: Final = 1
LOG_POSITION: Final = 4
LOG_VELOCITY: Final = 7
LOG_VOLTAGE: Final = 10
LOG_CURRENT: Final = 13
N_LOG: Final = 16

# Metrics slots of a closed-loop run, over the rows it would log (per joint: 3 slots).
ROWS: Final = 0
SQUARED_ERROR: Final = 1   # sum of (reference - position)^2
MAX_ABS_ERROR: Final = 4
PEAK_CURRENT: Final = 7
PEAK_VOLTAGE: Final = 10
SUPPLY_ENERGY: Final = 13  # sum of U (i_k + i_k+1) / 2 dt, the voltage held over the period
LAST_TIME: Final = 14
LAST_CURRENT: Final = 15   # of the previous row
LAST_VOLTAGE: Final = 18
#: Time of the first period in which an injected fault acted (inf: none did): the fault
#: kernels' output differed from their input, a reading, a voltage, the plant's joint table,
#: or a fault torque not zero. A fault may act later than its onset (an obstruction only
#: once the leg reaches it), and nothing can detect it before.
FAULT_ACTED: Final = 21
N_METRICS: Final = 22


@njit(cache=True, inline='always')
def _held_at(state: FloatArray, j: int) -> float:
    # Where the hold takes joint j to be: its reading, or its estimate if that is not trusted.
    return float(state[ESTIMATE + j] if state[BLIND + j] == 1.0 else state[POSITION + j])


@njit(cache=True, inline='always')
def _blind(state: FloatArray, j: int) -> None:
    # Joint j's reading is no longer trusted (until the fault is reset): hold it where the
    # estimate says it is.
    state[BLIND + j] = 1.0
    state[TARGET + j] = state[ESTIMATE + j]


@njit(cache=True)
def _record(state: FloatArray, events: FloatArray, now: float, kind: int, joint: int,
            value: float) -> None:
    flag = _flag(kind, joint)
    if state[flag] == 0.0:
        state[flag] = 1.0
        count = int(state[N_EVENTS])
        if count < events.shape[0]:
            events[count, EVENT_TIME] = now
            events[count, EVENT_KIND] = kind
            events[count, EVENT_JOINT] = joint
            events[count, EVENT_VALUE] = value
            state[N_EVENTS] = count + 1
    if state[MODE] != FAULT:
        state[MODE] = FAULT
        state[FAULT_KIND], state[FAULT_JOINT] = kind, joint
        state[FAULT_VALUE], state[FAULT_TIME] = value, now
        state[STOP_CATEGORY] = STOP_HOLD
        for j in range(N_JOINTS):  # the integral stays: the blind hold's bias (_hold_torque)
            state[TARGET + j] = _held_at(state, j)


@njit(cache=True)
def request_stop(state: FloatArray, events: FloatArray, now: float, kind: int,
                 category: int) -> None:
    """Latch a requested stop at ``now``: protective (category 2) or emergency (0 or 1).

    An emergency stop supersedes any latched fault and any stop but an emergency stop.
    """
    already = state[MODE] == FAULT and state[FAULT_KIND] == EMERGENCY_STOP
    _record(state, events, now, kind, ALL_JOINTS, float(category))
    if kind == PROTECTIVE_STOP:
        state[_flag(kind, ALL_JOINTS)] = 0.0  # a request, not a lasting violation
    if kind != EMERGENCY_STOP or already:
        return
    state[FAULT_KIND], state[FAULT_JOINT] = kind, ALL_JOINTS
    state[FAULT_VALUE], state[FAULT_TIME] = category, now
    state[STOP_CATEGORY], state[STOP_START] = category, now
    state[POWER_OFF] = 1.0 if category == STOP_OFF else 0.0
    state[STOPPED], state[AT_REST_SINCE] = 0.0, np.inf
    for j in range(N_JOINTS):
        state[STOP_POSITION + j] = state[POSITION + j]
        state[STOP_ANGLE + j] = 0.0


@njit(cache=True, inline='always')
def _flag(kind: int, joint: int) -> int:
    # The state slot of a violation's flag (scalars only: helpers that take arrays cost
    # reference counting in the monitor's loop, 0.2 us a period).
    return VIOLATED + kind * N_JOINTS + max(joint, 0)


@njit(cache=True, inline='always')
def _accept(state: FloatArray, position: Vec, velocity: Vec, current: Vec, has_current: bool,
            stamp: float) -> bool:
    finite = np.isfinite(stamp)
    for j in range(N_JOINTS):
        finite = finite and np.isfinite(position[j]) and np.isfinite(velocity[j])
        if has_current:
            finite = finite and np.isfinite(current[j])
    if not finite:
        state[REJECTED] += 1.0
        return False
    for j in range(N_JOINTS):
        state[POSITION + j], state[VELOCITY + j] = position[j], velocity[j]
        state[MOTOR_CURRENT + j] = current[j] if has_current else np.nan
    state[HAS_CURRENT] = 1.0 if has_current else 0.0
    state[LAST_VALID] = max(stamp, state[LAST_VALID]) if state[MODE] != WAITING else stamp
    return True


@njit(cache=True, inline='always')
def _reference(state: FloatArray, segments: FloatArray, now: float) -> None:
    if state[MODE] == TRACKING:
        t = now - state[MOTION_START]
        q, qd, qdd = sample_vec(segments, t)
        last = segments.shape[0] - 1
        if t >= segments[last, START] + segments[last, DURATION]:
            state[MODE] = HOLDING
            if state[EXERCISE] == 1.0:
                state[COMPLETED] = 1.0
            state[EXERCISE] = 0.0
            for j in range(N_JOINTS):
                state[TARGET + j] = q[j]
        else:
            for j in range(N_JOINTS):
                state[REFERENCE + j] = q[j]
                state[REFERENCE_VELOCITY + j] = qd[j]
                state[REFERENCE_ACCELERATION + j] = qdd[j]
    if state[MODE] != TRACKING:
        for j in range(N_JOINTS):
            state[REFERENCE + j] = state[TARGET + j]
            state[REFERENCE_VELOCITY + j] = 0.0
            state[REFERENCE_ACCELERATION + j] = 0.0


@njit(cache=True, inline='always')
def _monitor(state: FloatArray, events: FloatArray, now: float, settings: Settings,
             soft: Rows) -> None:
    age = now - state[LAST_VALID]
    if age > settings[SENSOR_TIMEOUT]:
        _record(state, events, now, STALE, ALL_JOINTS, age)
    else:
        if state[_flag(STALE, ALL_JOINTS)] == 1.0 and state[MODE] == FAULT:
            # The states are back (a restart, power back): hold where the leg is now.
            for j in range(N_JOINTS):
                state[TARGET + j] = _held_at(state, j)
        state[_flag(STALE, ALL_JOINTS)] = 0.0
    for j in range(N_JOINTS):
        q, qd = state[POSITION + j], state[VELOCITY + j]
        # Outside the soft range and not on the way back in (an approach may start outside).
        low, high = soft[j]
        if (q > high and qd > 0.0) or (q < low and qd < 0.0):
            _record(state, events, now, RANGE, j, q)
        elif low <= q <= high:
            state[_flag(RANGE, j)] = 0.0
        if abs(qd) > settings[MAX_SPEED]:
            _record(state, events, now, SPEED, j, qd)
        else:
            state[_flag(SPEED, j)] = 0.0
        error = state[REFERENCE + j] - q
        state[ERROR + j] = error
        if state[MODE] != FAULT and abs(error) > settings[MAX_ERROR]:
            _record(state, events, now, TRACKING_ERROR, j, error)
        elif abs(error) <= settings[MAX_ERROR]:
            state[_flag(TRACKING_ERROR, j)] = 0.0
        current = state[MOTOR_CURRENT + j]
        if state[HAS_CURRENT] == 1.0:  # a period without a current leaves its flag as it was
            _check(state, events, now, CURRENT, j, abs(current) / settings[MAX_CURRENT],
                   current)
        if state[MODE] == HOLDING and abs(qd) > settings[HOLD_SPEED]:
            _record(state, events, now, UNCOMMANDED, j, qd)
        else:
            state[_flag(UNCOMMANDED, j)] = 0.0


@njit(cache=True, inline='always')
def _check(state: FloatArray, events: FloatArray, now: float, kind: int, j: int,
           ratio: float, value: float) -> None:
    # ``ratio``: the rule's measure over its limit.
    if ratio > 1.0:
        _record(state, events, now, kind, j, value)
    elif ratio < RELEASE:
        state[_flag(kind, j)] = 0.0


@njit(cache=True, inline='always')
def _current_after(voltage: float, back_emf: float, current: float, fade: float,
                   resistance: float) -> float:
    # L di/dt + R i = U - Ke Kg qd over a period, from ``current``, solved exactly.
    settled = (voltage - back_emf) / resistance
    return settled + (current - settled) * fade


@njit(cache=True, inline='always')
def _output_range(state: FloatArray, j: int, count: int) -> tuple[float, float]:
    # The lowest and highest of joint j's last ``count`` outputs.
    newest = int(state[OUTPUT_COUNT])
    low = high = state[OUTPUTS + (newest % MAX_OUTPUTS) * N_JOINTS + j]
    for back in range(1, count):
        voltage = state[OUTPUTS + ((newest - back) % MAX_OUTPUTS) * N_JOINTS + j]
        low, high = min(low, voltage), max(high, voltage)
    return low, high


@njit(cache=True, inline='always')
def _remember(state: FloatArray, voltage: Vec) -> Vec:
    # The period's output, into the ring of the last MAX_OUTPUTS.
    newest = int(state[OUTPUT_COUNT]) + 1
    state[OUTPUT_COUNT] = newest
    row = OUTPUTS + (newest % MAX_OUTPUTS) * N_JOINTS
    for j in range(N_JOINTS):
        state[row + j] = voltage[j]
    return voltage


#: Seconds of the central difference along qd that gives dM/dt qd: its truncation error
#: grows with (h qd)^2, its rounding with eps |M qd| / h, both below 1e-9 N m here.
MOMENTUM_STEP: Final = 1e-5


@njit(cache=True, inline='always')
def _momentum(q: Vec, qd: Vec, chain: Links, joints: JointRows) -> Vec:
    # The generalized momentum p = (M(q) + diag(Kg^2 Im)) qd (links and rotors).
    p = joint_torques(q, ZERO, qd, chain, ZERO)
    return (p[0] + joints[0][GEAR] ** 2 * joints[0][ROTOR] * qd[0],
            p[1] + joints[1][GEAR] ** 2 * joints[1][ROTOR] * qd[1],
            p[2] + joints[2][GEAR] ** 2 * joints[2][ROTOR] * qd[2])


@njit(cache=True, inline='always')
def _momentum_rate(state: FloatArray, settings: Settings, chain: Links, joints: JointRows,
                   plant: PlantRow) -> tuple[Vec, Vec]:
    # dp/dt = Kg Km i + tau_p - F(qd) + C(q, qd)^T qd - G(q) + tau_ext, less the motors' and
    # the leg's unknown torques: C^T qd = dM/dt qd - V(q, qd) (M's rate along qd by a central
    # difference), the patient's passive moments tau_p as the model has them (returned too).
    q, qd = _slot(state, POSITION), _slot(state, VELOCITY)
    step = (MOMENTUM_STEP * qd[0], MOMENTUM_STEP * qd[1], MOMENTUM_STEP * qd[2])
    ahead = joint_torques(add(q, step), ZERO, qd, chain, ZERO)
    behind = joint_torques(sub(q, step), ZERO, qd, chain, ZERO)
    bias = joint_torques(q, qd, ZERO, chain, _gravity(plant))
    passive = hybrid.passive_moments((q[0], q[1], q[2], qd[0], qd[1], qd[2], 0.0, 0.0, 0.0),
                                     joints, plant)
    mass_rate = sub(ahead, behind)
    return ((_joint_rate(0, qd[0], mass_rate[0], bias[0], passive[0], settings, joints),
             _joint_rate(1, qd[1], mass_rate[1], bias[1], passive[1], settings, joints),
             _joint_rate(2, qd[2], mass_rate[2], bias[2], passive[2], settings, joints)),
            passive)


@njit(cache=True, inline='always')
def _joint_rate(j: int, qd: float, mass_rate: float, bias: float, passive: float,
                settings: Settings, joints: JointRows) -> float:
    # Joint j's term of :func:`_momentum_rate` (``mass_rate``: twice the step of M qd).
    row = joints[j]
    ramp = min(max(qd / settings[FRICTION_VELOCITY], -1.0), 1.0)
    friction = ramp * row[COULOMB] + row[VISCOUS] * qd
    return float(passive - friction + mass_rate / (2.0 * MOMENTUM_STEP) - bias)


@njit(cache=True, inline='always')
def _start_observer(state: FloatArray, joints: JointRows) -> None:
    # The momentum observer from the measurement just accepted (the first with a current,
    # or the first after periods without one): no interaction torque seen yet.
    momentum = _momentum(_slot(state, POSITION), _slot(state, VELOCITY), links(joints), joints)
    for j in range(N_JOINTS):
        state[OBSERVED + j] = momentum[j]
        state[RESIDUAL + j] = 0.0


@njit(cache=True, inline='always')
def _monitor_motors(state: FloatArray, events: FloatArray, now: float, dt: float,
                    settings: Settings, joints: JointRows, plant: PlantRow) -> None:
    # The checks on the measured motor currents, once per new measurement (``dt`` seconds
    # after the one before): interaction torque, frozen position, current against the
    # model's, I2t heat (docs/safety.md).
    chain = links(joints)
    momentum = _momentum(_slot(state, POSITION), _slot(state, VELOCITY), chain, joints)
    rate, passive = _momentum_rate(state, settings, chain, joints, plant)
    gain = settings[OBSERVER_GAIN]
    for j in range(N_JOINTS):
        row = joints[j]
        q, qd, i = state[POSITION + j], state[VELOCITY + j], state[MOTOR_CURRENT + j]
        i_before, voltage = state[PREVIOUS_CURRENT + j], state[VOLTAGE + j]
        # The torque on the joint beyond the model, by De Luca's momentum observer: the
        # residual r = K (p - integral of (dp/dt without it + r)) follows it with the lag
        # 1/K, without the acceleration (the motor torque from the period's mean current; an
        # implicit step, stable at any measurement period). Beyond its limit something the
        # exercise does not expect pushes or holds the leg. The leg's torque on the robot,
        # capped per patient, is that plus the passive moments the model gives the joint.
        drive = row[GEAR] * row[KM] * 0.5 * (i + i_before)
        base = state[OBSERVED + j] + (drive + rate[j]) * dt
        residual = gain * (momentum[j] - base) / (1.0 + gain * dt)
        state[OBSERVED + j] = base + residual * dt
        state[RESIDUAL + j] = residual
        _check(state, events, now, UNEXPECTED_TORQUE, j,
               abs(residual) / settings[MAX_UNEXPECTED + j], residual)
        external = residual + passive[j]
        state[INTERACTION_TORQUE + j] = external
        _check(state, events, now, INTERACTION, j,
               abs(external) / settings[MAX_INTERACTION + j], external)
        # The current the applied voltage and the measured speed give (L di/dt + R i = U -
        # Ke Kg qd, solved exactly over the period with the mean of the two speed readings;
        # a frozen position is the next rule's).
        ke = row[KE] * row[GEAR]
        moved = q - state[PREVIOUS_POSITION + j]
        speed = 0.5 * (qd + state[PREVIOUS_VELOCITY + j])
        # A period's voltage is some mix of the last LATENCY_OUTPUTS outputs (a command
        # reaches the driver up to safety.command_latency late), and the current at its end
        # grows with the voltage: implausible only outside the currents of the lowest and the
        # highest of them.
        low, high = _output_range(state, j, int(settings[LATENCY_OUTPUTS]))
        fade = math.exp(-row[RESISTANCE] * dt / row[INDUCTANCE])
        lowest = _current_after(low, ke * speed, i_before, fade, row[RESISTANCE])
        highest = _current_after(high, ke * speed, i_before, fade, row[RESISTANCE])
        error = i - highest if i > highest else min(i - lowest, 0.0)
        mismatch = abs(error) > settings[MAX_CURRENT_ERROR]
        _check(state, events, now, CURRENT_MISMATCH, j, abs(error) / settings[MAX_CURRENT_ERROR],
               error)
        if mismatch and state[MODE] == FAULT:
            state[TARGET + j] = q  # no power to hold: when it returns, hold where the leg is
            state[UNPOWERED + j] = 1.0
        # The joint angle the motor turned over the period, from its voltage equation (the
        # back-EMF is a second, motor-side speed sensor): Ke Kg dq = integral of U - R i - L di/dt.
        # Summed, fading over PLAUSIBILITY_WINDOW, while the position reading stays constant;
        # meaningless (reset) while the voltage does not reach the motor as commanded, and
        # at rest until the fault is reset once that was seen (a hold voltage too small for
        # the current rule would add up to a false frozen sensor on a leg without power).
        motor_step = (voltage * dt - row[RESISTANCE] * 0.5 * (i + i_before) * dt
                      - row[INDUCTANCE] * (i - i_before)) / ke
        state[MOTOR_SPEED + j] = motor_step / dt
        frozen = 0.0
        if moved == 0.0 and not mismatch and state[UNPOWERED + j] == 0.0:
            frozen = state[FROZEN_ANGLE + j] * (1.0 - dt / PLAUSIBILITY_WINDOW) + motor_step
        state[FROZEN_ANGLE + j] = frozen
        # The dead-reckoned position: the reading while it moves and is trusted; the motor's
        # own motion added up while the reading stays constant, or once it is not trusted.
        blind = state[BLIND + j] == 1.0
        state[ESTIMATE + j] = state[ESTIMATE + j] + motor_step if blind or moved == 0.0 else q
        frozen_ratio = abs(frozen) / settings[PLAUSIBILITY_ANGLE]
        if not blind and frozen_ratio > 1.0:
            _blind(state, j)
        _check(state, events, now, FROZEN, j, frozen_ratio, frozen)
        # A step of the reading beyond what the joint's largest acceleration allows from the
        # measured speeds (a slipped coupling, a miscounted index): the reading is not the
        # joint's; the estimate goes on from the reading before it, by the motor's motion.
        step_ratio = abs(moved - speed * dt) / (0.5 * settings[MAX_ACCELERATION + j] * dt * dt)
        if not blind and step_ratio > 1.0:
            state[ESTIMATE + j] = state[PREVIOUS_POSITION + j] + motor_step
            _blind(state, j)
        _check(state, events, now, IMPLAUSIBLE_POSITION, j, step_ratio, moved)
        heat = state[HEAT + j]
        heat += ((i / settings[RATED_CURRENT + j]) ** 2 - heat) * dt / settings[WINDING_TIME + j]
        state[HEAT + j] = heat
        if heat >= 1.0:
            _record(state, events, now, OVERHEATING, j, heat)
        elif heat < settings[THERMAL_DERATE]:
            state[_flag(OVERHEATING, j)] = 0.0


@njit(cache=True, inline='always')
def _slot(state: FloatArray, first: int) -> Vec:
    return state[first], state[first + 1], state[first + 2]


@njit(cache=True, inline='always')
def _gravity(plant: PlantRow) -> Vec:
    return plant[GX], plant[GY], plant[GZ]


@njit(cache=True, inline='always')
def _joint_feedforward(j: int, rigid: float, state: FloatArray, settings: Settings,
                       joints: JointRows, computed_torque: bool) -> float:
    # The rigid-body torque plus rotor inertia (computed torque) and friction of joint j.
    row = joints[j]
    qd_ref = state[REFERENCE_VELOCITY + j]
    tau = rigid
    if computed_torque:
        tau += row[GEAR] ** 2 * row[ROTOR] * state[REFERENCE_ACCELERATION + j]
    ramp = settings[FRICTION_VELOCITY]
    at_rest = abs(state[VELOCITY + j]) < ramp
    level = row[STATIC] if at_rest else row[COULOMB]
    direction = min(max(qd_ref / ramp, -1.0), 1.0)
    return float(tau + (direction * level + row[VISCOUS] * qd_ref))


@njit(cache=True, inline='always')
def _feedforward(state: FloatArray, settings: Settings, joints: JointRows,
                 plant: PlantRow) -> Vec:
    q = _slot(state, POSITION)
    computed_torque = int(settings[FEEDFORWARD]) == FF_COMPUTED_TORQUE
    if computed_torque:
        rigid = joint_torques(q, _slot(state, REFERENCE_VELOCITY),
                              _slot(state, REFERENCE_ACCELERATION), links(joints),
                              _gravity(plant))
    else:
        rigid = gravity_torques(q, links(joints), _gravity(plant))
    return (_joint_feedforward(0, rigid[0], state, settings, joints, computed_torque),
            _joint_feedforward(1, rigid[1], state, settings, joints, computed_torque),
            _joint_feedforward(2, rigid[2], state, settings, joints, computed_torque))


@njit(cache=True, inline='always')
def _hold_feedback(j: int, state: FloatArray, gains: Rows, band: float, elastic: float
                   ) -> float:
    # A spring about the target, which the leg drags along beyond ``band`` either way: a
    # spasm is yielded to beyond kp band and, when it lets go, the leg is returned at most
    # ``band``; a joint nobody pushes stays where it was (within its load over kp). The
    # target only ever lies where the leg has been. The patient's elastic moment
    # ``elastic`` of the model is held too (else the spring would carry it). A joint whose
    # reading is not trusted is held on its estimate, with the integral it had instead (the
    # model's error it was holding, the passive moments among it).
    q, qd, bias = state[POSITION + j], state[VELOCITY + j], -elastic
    if state[BLIND + j] == 1.0:
        q, qd, bias = state[ESTIMATE + j], state[MOTOR_SPEED + j], state[INTEGRAL + j]
    offset = q - state[TARGET + j]
    if offset > band:
        state[TARGET + j] = q - band
    elif offset < -band:
        state[TARGET + j] = q + band
    return float(gains[j][KP] * (state[TARGET + j] - q) - gains[j][KD] * qd + bias)


@njit(cache=True, inline='always')
def _hold_torque(state: FloatArray, gains: Rows, joints: JointRows, plant: PlantRow,
                 band: float, stale: bool) -> Vec:
    posture = (_held_at(state, 0), _held_at(state, 1), _held_at(state, 2))
    tau = gravity_torques(posture, links(joints), _gravity(plant))
    if stale:  # nothing measured: hold against gravity with the integral each joint had
        return (tau[0] + state[INTEGRAL], tau[1] + state[INTEGRAL + 1],
                tau[2] + state[INTEGRAL + 2])
    still = (posture[0], posture[1], posture[2], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    elastic = hybrid.passive_moments(still, joints, plant)
    return (tau[0] + _hold_feedback(0, state, gains, band, elastic[0]),
            tau[1] + _hold_feedback(1, state, gains, band, elastic[1]),
            tau[2] + _hold_feedback(2, state, gains, band, elastic[2]))


@njit(cache=True, inline='always')
def _stop(state: FloatArray, now: float, settings: Settings) -> bool:
    # The emergency stop's course; return whether the drivers are off. The stopping angle
    # is measured until the leg is at rest.
    at_rest = True
    for j in range(N_JOINTS):
        moved = abs(state[POSITION + j] - state[STOP_POSITION + j])
        state[STOP_ANGLE + j] = max(state[STOP_ANGLE + j], moved)
        at_rest = at_rest and abs(state[VELOCITY + j]) < settings[FRICTION_VELOCITY]
    if not at_rest:
        state[AT_REST_SINCE] = np.inf
    elif state[AT_REST_SINCE] == np.inf:
        state[AT_REST_SINCE] = now
    rested = now - state[AT_REST_SINCE] >= REST_TIME
    if state[POWER_OFF] == 0.0 and (rested or now - state[STOP_START] >= settings[STOP_TIME]):
        state[POWER_OFF] = 1.0  # category 1: stopped under power, now off
        state[AT_REST_SINCE] = np.inf
    elif state[POWER_OFF] == 1.0 and rested:
        state[STOPPED] = 1.0
    flag = _flag(EMERGENCY_STOP, ALL_JOINTS)
    state[flag] = 1.0 if state[ENGAGED] == 1.0 or state[STOPPED] == 0.0 else 0.0
    return bool(state[POWER_OFF] == 1.0)


def _period(state: FloatArray, events: FloatArray, segments: FloatArray, now: float,
           position: Vec, velocity: Vec, current: Vec, has_current: bool, stamp: float,
           gains: Rows, settings: Settings, soft: Rows, joints: JointRows,
           plant: PlantRow) -> Vec:
    """Run one control period at time ``now``; return the motor voltages (V).

    ``stamp`` is the measurement's time; a measurement with a non-finite value is rejected
    (counted in ``state[REJECTED]``) and the last accepted one stands in until it goes
    stale. ``gains``, ``settings`` and ``soft`` come as :func:`limits` gives them;
    ``joints``/``plant`` are the packed model tables (:func:`llrr_sim.model.packing.
    pack`, as :func:`~llrr_sim.model.packing.joint_rows` and
    :func:`~llrr_sim.model.packing.plant_row` give them) of the robot as the controller
    believes it to be. Tuples in and out, no allocation: the node (:func:`control_step`) and
    the offline loops call this.
    """
    return _remember(state, _output(state, events, segments, now, position, velocity, current,
                                    has_current, stamp, gains, settings, soft, joints, plant))


@njit(cache=True, inline='always')
def _output(state: FloatArray, events: FloatArray, segments: FloatArray, now: float,
            position: Vec, velocity: Vec, current: Vec, has_current: bool, stamp: float,
            gains: Rows, settings: Settings, soft: Rows, joints: JointRows,
            plant: PlantRow) -> Vec:
    # The period of :func:`_period` up to its output.
    measured_before = state[MODE] != WAITING and state[HAS_CURRENT] == 1.0
    accepted = _accept(state, position, velocity, current, has_current, stamp)
    if state[MODE] == WAITING:
        if not accepted:
            return ZERO
        state[MODE] = HOLDING
        for j in range(N_JOINTS):
            state[TARGET + j] = state[ESTIMATE + j] = position[j]
    _reference(state, segments, now)
    _monitor(state, events, now, settings, soft)
    if accepted and has_current:
        dt = stamp - state[PREVIOUS_TIME]
        if measured_before and dt > 0.0:
            _monitor_motors(state, events, now, dt, settings, joints, plant)
        elif not measured_before:
            _start_observer(state, joints)
        state[PREVIOUS_TIME] = stamp
        for j in range(N_JOINTS):
            state[PREVIOUS_POSITION + j] = position[j]
            state[PREVIOUS_VELOCITY + j] = velocity[j]
            state[PREVIOUS_CURRENT + j] = current[j]
    supply = plant[SUPPLY]
    if state[MODE] == FAULT:
        if state[STOP_CATEGORY] != STOP_HOLD and _stop(state, now, settings):
            for j in range(N_JOINTS):
                state[VOLTAGE + j] = 0.0
                state[REFERENCE + j] = state[TARGET + j] = state[POSITION + j]
            return ZERO
        stale = state[_flag(STALE, ALL_JOINTS)] == 1.0
        tau = _hold_torque(state, gains, joints, plant, settings[MAX_ERROR], stale)
        for j in range(N_JOINTS):
            row = joints[j]
            gain = row[RESISTANCE] / (row[GEAR] * row[KM])
            state[VOLTAGE + j] = min(max(gain * tau[j], -supply), supply)
            state[REFERENCE + j] = state[TARGET + j]
        return _slot(state, VOLTAGE)
    feedforward = settings[FEEDFORWARD] != FF_NONE
    tau_ff = _feedforward(state, settings, joints, plant) if feedforward else ZERO
    derate = settings[THERMAL_DERATE]
    derating = max(state[HEAT], state[HEAT + 1], state[HEAT + 2]) > derate
    hold = (gravity_torques(_slot(state, POSITION), links(joints), _gravity(plant))
            if derating else ZERO)
    for j in range(N_JOINTS):
        error = state[ERROR + j]
        error_rate = state[REFERENCE_VELOCITY + j] - state[VELOCITY + j]
        tau = (tau_ff[j] + gains[j][KP] * error + gains[j][KD] * error_rate
               + state[INTEGRAL + j])
        row = joints[j]
        gain = row[RESISTANCE] / (row[GEAR] * row[KM])
        u = gain * tau
        if feedforward:
            u += row[KE] * row[GEAR] * state[REFERENCE_VELOCITY + j]
        # A hot winding: the motion's voltage shrinks to the gravity hold's as the heat goes
        # from thermal_derate to 1 (where an overheating fault stops the motion).
        limit = supply
        if derating:
            share = min((1.0 - state[HEAT + j]) / (1.0 - derate), 1.0)
            limit = min(max(supply * share, abs(gain * hold[j])), supply)
        # Anti-windup: integrate unless saturated with the error pushing further out.
        if abs(u) <= limit or u * error < 0.0:
            integral_limit = gains[j][INTEGRAL_LIMIT]
            integral = state[INTEGRAL + j] + gains[j][KI] * error * settings[PERIOD]
            state[INTEGRAL + j] = min(max(integral, -integral_limit), integral_limit)
        state[VOLTAGE + j] = min(max(u, -limit), limit)
    return _slot(state, VOLTAGE)


#: :func:`_period` compiled as a function (the node's call), and inlined into the closed loop
#: (a call costs reference counting of its eight array arguments every period).
period = njit(cache=True)(_period)
period_inlined = njit(cache=True, inline='always')(_period)


@njit(cache=True, inline='always')
def limits(gains: FloatArray, settings: FloatArray, soft: FloatArray
           ) -> tuple[Rows, Settings, Rows]:
    """Return ``gains``, ``settings`` and ``soft`` (3, 2) as tuples (:func:`period` takes them)."""
    return ((as_tuple(gains[0], N_GAINS), as_tuple(gains[1], N_GAINS),
             as_tuple(gains[2], N_GAINS)),
            as_tuple(settings, N_SETTINGS),
            (as_tuple(soft[0], 2), as_tuple(soft[1], 2), as_tuple(soft[2], 2)))


@njit(cache=True)
def control_step(state: FloatArray, events: FloatArray, segments: FloatArray, now: float,
                 position: FloatArray, velocity: FloatArray, current: FloatArray,
                 has_current: bool, stamp: float, gains: FloatArray, settings: FloatArray,
                 soft: FloatArray, joints: FloatArray, plant: FloatArray) -> FloatArray:
    """Run :func:`period` with arrays (3,) in and out: the node's and ``Controller``'s call."""
    gain_rows, setting_values, soft_rows = limits(gains, settings, soft)
    return np.array(period(state, events, segments, now, (position[0], position[1], position[2]),
                           (velocity[0], velocity[1], velocity[2]),
                           (current[0], current[1], current[2]), has_current, stamp,
                           gain_rows, setting_values, soft_rows, joint_rows(joints),
                           plant_row(plant)))


@njit(cache=True, inline='always')
def _measure(metrics: FloatArray, log: FloatArray, k: int, t: float, state: FloatArray,
             x: State, voltage: Vec) -> None:
    # Row k: the time, reference, position, velocity, voltage (held over the period that
    # starts here) and current at period k's start, into the metrics and, if any, the log.
    if k > 0:
        energy = 0.0
        for j in range(N_JOINTS):
            mean_current = 0.5 * (x[6 + j] + metrics[LAST_CURRENT + j])
            energy += metrics[LAST_VOLTAGE + j] * mean_current * (t - metrics[LAST_TIME])
        metrics[SUPPLY_ENERGY] += energy
    metrics[ROWS] += 1.0
    metrics[LAST_TIME] = t
    for j in range(N_JOINTS):
        error = state[REFERENCE + j] - x[j]
        metrics[SQUARED_ERROR + j] += error * error
        metrics[MAX_ABS_ERROR + j] = max(metrics[MAX_ABS_ERROR + j], abs(error))
        metrics[PEAK_CURRENT + j] = max(metrics[PEAK_CURRENT + j], abs(x[6 + j]))
        metrics[PEAK_VOLTAGE + j] = max(metrics[PEAK_VOLTAGE + j], abs(voltage[j]))
        metrics[LAST_CURRENT + j] = x[6 + j]
        metrics[LAST_VOLTAGE + j] = voltage[j]
    if log.shape[0] > 0:
        log[k, LOG_TIME] = t
        for j in range(N_JOINTS):
            log[k, LOG_REFERENCE + j] = state[REFERENCE + j]
            log[k, LOG_POSITION + j] = x[j]
            log[k, LOG_VELOCITY + j] = x[3 + j]
            log[k, LOG_VOLTAGE + j] = voltage[j]
            log[k, LOG_CURRENT + j] = x[6 + j]


@njit(cache=True, inline='always')
def _differs(a: Vec, b: Vec) -> bool:
    return bool(a[0] != b[0] or a[1] != b[1] or a[2] != b[2])


@njit(cache=True)
def closed_loop(x: FloatArray, modes: NDArray[np.int64], h: float, steps: int,
                n_periods: int, joints: FloatArray, plant: FloatArray,
                disturbance_time: FloatArray, disturbance_torque: FloatArray,
                faults: FloatArray, state: FloatArray, events: FloatArray,
                segments: FloatArray, gains: FloatArray, settings: FloatArray,
                soft: FloatArray, model_joints: FloatArray, model_plant: FloatArray,
                fault_tail: float, metrics: FloatArray, log: FloatArray) -> int:
    """Run ``n_periods`` control periods of ``steps`` integration steps against the plant.

    The plant state ``x``/``modes`` (tables ``joints``/``plant``, only read) and the
    controller's ``state``/``events`` change in place. Row ``k`` (period ``k``'s start: time,
    reference, position, velocity, the voltage applied over the period, current) goes into
    ``metrics`` (zeros at the start, :data:`N_METRICS`) and, unless it has no rows, into
    ``log`` (:data:`N_LOG` columns). The disturbance is held (zero-order) from each of its
    times, zero before the first. ``faults`` is a fault table (:mod:`llrr_sim.faults.
    kernels`, only read; no rows for none): each period the plant's tables follow it, the
    controller is given the measurement it says, the plant gets its voltages and its torque
    besides the disturbance; the first period in which any of that differs from the run
    without faults goes into ``metrics`` (:data:`FAULT_ACTED`). The run ends ``fault_tail``
    seconds after a fault; the rows are returned.
    """
    row = -1
    voltage, torque = ZERO, ZERO
    # The plant between steps as tuples (only the steps change it): state, modes, the rates
    # and events at the last step's end, the external torque the modes were resolved with;
    # the tables as tuples too.
    plant_state, plant_modes, rates, event_values, cached = integrator.unstepped(x, modes)
    held = held_torque(plant)
    plant_rows, plant_constants = joint_rows(joints), plant_row(plant)
    model_rows, model_constants = joint_rows(model_joints), plant_row(model_plant)
    gain_rows, setting_values, soft_rows = limits(gains, settings, soft)
    lost = 0.0
    rows = n_periods + 1
    # Faults: their table's memory, the commands' ring, the plant's faulted joint table,
    # the last measurement that arrived and the fault torque of the period.
    faulty = faults.shape[0] > 0
    table = faults.copy()
    work = np.zeros(faulting.work_size(table, steps * h))
    first_onset = np.min(table[:, faulting.ONSET]) if faulty else np.inf
    faulted, signature = joints.copy(), -1
    seen = (ZERO, ZERO, ZERO, 0.0)
    fault_torque = ZERO
    metrics[FAULT_ACTED] = np.inf
    for k in range(n_periods + 1):
        t = k * steps * h
        if k < n_periods:
            measured = (plant_state[0:3], plant_state[3:6], plant_state[6:9], t)
            acting = faulty and t >= first_onset
            acted = False  # whether a kernel's output differs from its input this period
            if acting:
                if faulting.plant_signature(table, t) != signature:
                    signature, _, plant_state, plant_modes = faulting.refresh_plant(
                        table, t, signature, joints, faulted, plant_state, plant_modes,
                        plant_constants, held)
                    plant_rows, cached = joint_rows(faulted), False
                    acted = bool(np.any(faulted != joints))
                truth = (plant_state[0:3], plant_state[3:6], plant_state[6:9])
                sensed = faulting.sensed(table, t, truth[0], truth[1], truth[2])
                acted = (acted or not sensed[3] or _differs(sensed[0], truth[0])
                         or _differs(sensed[1], truth[1]) or _differs(sensed[2], truth[2]))
                # Nothing arrives: the controller has the last measurement that did.
                measured = (sensed[0], sensed[1], sensed[2], t) if sensed[3] else seen
            seen = measured
            voltage = period_inlined(state, events, segments, t, measured[0], measured[1],
                                     measured[2], True, measured[3], gain_rows,
                                     setting_values, soft_rows, model_rows, model_constants)
            if acting or work.shape[0] > faulting.RING:  # delays keep every command
                applied = faulting.actuated(table, work, t, voltage, plant_constants[SUPPLY])
                acted = acted or _differs(applied, voltage)
                voltage = applied
            if acting:
                fault_torque = faulting.fault_torque(table, t, plant_state[0:3],
                                                     plant_state[3:6])
                acted = acted or _differs(fault_torque, ZERO)
            if acted and metrics[FAULT_ACTED] == np.inf:
                metrics[FAULT_ACTED] = t
        _measure(metrics, log, k, t, state, plant_state, voltage)
        if k == n_periods or (state[MODE] == FAULT and t >= state[FAULT_TIME] + fault_tail):
            rows = k + 1
            break
        done = 0
        while done < steps:
            # Integrate up to the next change of the disturbance, or the period's end.
            now = (k * steps + done) * h
            while (row + 1 < disturbance_time.shape[0]
                   and disturbance_time[row + 1] <= now + 1e-9 * h):
                row += 1
                torque = (disturbance_torque[row, 0], disturbance_torque[row, 1],
                          disturbance_torque[row, 2])
            chunk = steps - done
            if row + 1 < disturbance_time.shape[0]:
                until = math.ceil((disturbance_time[row + 1] - now) / h - 1e-9)
                chunk = max(1, min(chunk, until))
            total = add(torque, fault_torque) if faulty else torque
            if faulty and (total[0] != held[0] or total[1] != held[1] or total[2] != held[2]) \
                    and faulting.modes_hold(plant_state, plant_modes, voltage, total,
                                            plant_rows, plant_constants):
                held, cached = total, False  # the rates change, the modes stand
            for _ in range(chunk):
                plant_state, plant_modes, rates, event_values, cached, lost = integrator.step(
                    plant_state, plant_modes, rates, event_values, cached, voltage, total,
                    held, h, lost, plant_rows, plant_constants)
                held = total
            done += chunk
    for i in range(hybrid.N_STATE):
        x[i] = plant_state[i]
    for j in range(N_JOINTS):
        modes[j] = plant_modes[j]
    return rows


def _closed_loops(x: FloatArray, modes: NDArray[np.int64], h: FloatArray,
                  steps: NDArray[np.int64], n_periods: NDArray[np.int64], joints: FloatArray,
                  plant: FloatArray, disturbance_rows: NDArray[np.int64],
                  disturbance_time: FloatArray, disturbance_torque: FloatArray,
                  fault_rows: NDArray[np.int64], faults: FloatArray, state: FloatArray,
                  events: FloatArray, segment_rows: NDArray[np.int64],
                  segments: FloatArray, gains: FloatArray, settings: FloatArray,
                  soft: FloatArray, model_joints: FloatArray, model_plant: FloatArray,
                  fault_tail: float, metrics: FloatArray) -> None:
    """Run :func:`closed_loop` for each of ``B`` exercises, without a log, in place.

    Per exercise ``b``, row ``b`` of each argument: of ``x`` (B, 9), ``modes`` (B, 3),
    ``h``, ``steps``, ``n_periods`` (B,), the tables (B, ...), ``state``, ``events``,
    ``metrics``. Its disturbance rows are ``disturbance_rows[b]:disturbance_rows[b + 1]``
    of ``disturbance_time``/``disturbance_torque``, its fault table
    ``fault_rows[b]:fault_rows[b + 1]`` of ``faults``, its motion's segments
    ``segment_rows[b]:segment_rows[b + 1]`` of ``segments``. Each exercise is the same
    sequential computation as alone: the results depend neither on the batch nor on the
    thread count.
    """
    no_log = np.empty((0, N_LOG))
    for b in prange(x.shape[0]):
        first, last = disturbance_rows[b], disturbance_rows[b + 1]
        closed_loop(x[b], modes[b], h[b], steps[b], n_periods[b], joints[b], plant[b],
                    disturbance_time[first:last], disturbance_torque[first:last],
                    faults[fault_rows[b]:fault_rows[b + 1]], state[b], events[b],
                    segments[segment_rows[b]:segment_rows[b + 1]], gains[b], settings[b],
                    soft[b], model_joints[b], model_plant[b], fault_tail, metrics[b], no_log)


#: :func:`_closed_loops` in numba's threads, and in the calling thread only (safe from
#: any thread, e.g. a worker's, with any threading layer): one source, two compilations.
closed_loops = njit(cache=True, parallel=True)(_closed_loops)
closed_loops_serial = njit(cache=True)(_closed_loops)
