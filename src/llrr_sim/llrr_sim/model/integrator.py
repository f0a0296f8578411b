"""The fixed-step integrator: classical RK4 per mode, with events located inside the step.

A step of length ``h`` is integrated in the current modes. If an event function
(:func:`~llrr_sim.model.hybrid.plant_events`) changes sign over the step, the step fraction of
the first crossing is found by the Illinois variant of regula falsi, each trial
re-integrating one RK4 step of that fraction from the step start; the state just past the
crossing is taken, the event applied (:func:`~llrr_sim.model.hybrid.handle_events`) and the
rest of the step integrated in the new modes, as often as events occur. Held joints have
zero derivatives, so their positions stay bit-identical; with every joint held, the stages
evaluate only the motor currents. The derivative and the event functions at a step's end are
the next step's k1 and start values (4 plant evaluations per step). The external joint torque
is held over a step like the voltage; when it changes at a step boundary the modes of the
joints at rest are resolved again (a step in torque can break a stuck joint away). A motor
current below :data:`CURRENT_FLOOR` at a step's end is set to zero. The hot loop works on
tuples, the parameter tables included (:func:`~llrr_sim.model.packing.joint_rows`): no array
views, no reference counting. No randomness, no threads in a run: deterministic.
"""

from __future__ import annotations

from typing import Final

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from llrr_sim.model.hybrid import (
    N_JOINTS,
    N_STATE,
    Events,
    Modes,
    State,
    all_held,
    as_modes,
    as_state,
    current_rates,
    handle_events,
    plant_events,
    plant_rates,
)
from llrr_sim.model.packing import (
    EXTERNAL,
    JointRows,
    PlantRow,
    held_torque,
    joint_rows,
    plant_row,
)
from llrr_sim.model.vec3 import Vec

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

MAX_EVENTS_PER_STEP: Final = 64
# A motor current below this is zero (A). At rest the current decays as exp(-R t / L) into
# the subnormal range, where it sticks at a few 1e-324 A and every multiplication by it is
# slow on x86 (docs/model.md, "Subnormal currents").
CURRENT_FLOOR: Final = 1.0e-300
# Events are located to this fraction of a step (1e-13 s at a 1 ms step).
LOCATION_TOLERANCE: Final = 1.0e-10
# A caller-owned carry between calls of :func:`integrate`: slot 0 is 1 when the rest is
# valid, then the rates and the event functions at the state the last call ended in.
CARRY_VALID: Final = 0
CARRY_RATES: Final = 1
CARRY_EVENTS: Final = CARRY_RATES + N_STATE
CARRY_SIZE: Final = CARRY_EVENTS + 2 * N_JOINTS


@njit(cache=True, inline='always')
def _axpy(x: State, a: float, k: State) -> State:
    return (x[0] + a * k[0], x[1] + a * k[1], x[2] + a * k[2], x[3] + a * k[3],
            x[4] + a * k[4], x[5] + a * k[5], x[6] + a * k[6], x[7] + a * k[7],
            x[8] + a * k[8])


@njit(cache=True, inline='always')
def _combine(x: State, w: float, k1: State, k2: State, k3: State, k4: State) -> State:
    # x + w (k1 + 2 k2 + 2 k3 + k4), entry by entry.
    return _axpy(x, w, _axpy(_axpy(_axpy(k1, 2.0, k2), 2.0, k3), 1.0, k4))


@njit(cache=True, inline='always')
def _with_currents(k: State, di: Vec) -> State:
    return (k[0], k[1], k[2], k[3], k[4], k[5], di[0], di[1], di[2])


def _rk4(x: State, k1: State, voltage: Vec, modes: Modes, dt: float, joints: JointRows,
         plant: PlantRow, external: Vec) -> State:
    """Return the state after one classical RK4 step of ``dt``; ``k1`` is the rate at ``x``."""
    if all_held(modes):
        # q and qd stay put (their rates are exactly 0 in every stage), so the stages need
        # only the currents' rates (the full evaluations agree to rounding).
        k2 = _with_currents(k1, current_rates(_axpy(x, 0.5 * dt, k1), voltage, joints))
        k3 = _with_currents(k1, current_rates(_axpy(x, 0.5 * dt, k2), voltage, joints))
        k4 = _with_currents(k1, current_rates(_axpy(x, dt, k3), voltage, joints))
        return _combine(x, dt / 6.0, k1, k2, k3, k4)
    k2 = plant_rates(_axpy(x, 0.5 * dt, k1), voltage, modes, joints, plant, external)[0]
    k3 = plant_rates(_axpy(x, 0.5 * dt, k2), voltage, modes, joints, plant, external)[0]
    k4 = plant_rates(_axpy(x, dt, k3), voltage, modes, joints, plant, external)[0]
    return _combine(x, dt / 6.0, k1, k2, k3, k4)


#: :func:`_rk4` inlined into :func:`step` for its one RK4 step per step, and compiled once as
#: a function for the rarer steps of event location (inlining them would compile the same
#: stages three times over for no speed).
rk4_inlined = njit(cache=True, inline='always')(_rk4)
rk4 = njit(cache=True)(_rk4)


@njit(cache=True, inline='always')
def _flushed(current: float) -> float:
    return 0.0 if abs(current) < CURRENT_FLOOR else current


@njit(cache=True, inline='always')
def _flush_currents(x: State) -> State:
    # The step's end rates (the next k1) keep the unflushed current's: they differ by < 1e-300.
    return (x[0], x[1], x[2], x[3], x[4], x[5], _flushed(x[6]), _flushed(x[7]),
            _flushed(x[8]))


@njit(cache=True)
def _locate(x0: State, k1: State, voltage: Vec, modes: Modes, dt: float, event: int,
            g_start: float, g_end: float, joints: JointRows, plant: PlantRow,
            external: Vec) -> float:
    """Return a step fraction just past the crossing of ``event`` (its function < 0 there)."""
    low, high = 0.0, 1.0
    g_low, g_high = g_start, g_end
    side = 0
    while high - low > LOCATION_TOLERANCE:
        fraction = (low * g_high - high * g_low) / (g_high - g_low)
        if not low < fraction < high:
            fraction = 0.5 * (low + high)
        located = rk4(x0, k1, voltage, modes, fraction * dt, joints, plant, external)
        torque = plant_rates(located, voltage, modes, joints, plant, external)[1]
        g = plant_events(located, modes, torque, joints, plant)[event]
        if g < 0.0:
            high, g_high = fraction, g
            if side == -1:
                g_low *= 0.5
            side = -1
        else:
            low, g_low = fraction, g
            if side == 1:
                g_high *= 0.5
            side = 1
    return high


@njit(cache=True, inline='always')
def _carried(carry: FloatArray) -> tuple[State, Events]:
    c, e = CARRY_RATES, CARRY_EVENTS
    return ((carry[c], carry[c + 1], carry[c + 2], carry[c + 3], carry[c + 4], carry[c + 5],
             carry[c + 6], carry[c + 7], carry[c + 8]),
            (carry[e], carry[e + 1], carry[e + 2], carry[e + 3], carry[e + 4], carry[e + 5]))


@njit(cache=True)
def _record(states: FloatArray, mode_log: IntArray, row: int, x: State, modes: Modes) -> None:
    for i in range(N_STATE):
        states[row, i] = x[i]
    for j in range(N_JOINTS):
        mode_log[row, j] = modes[j]


@njit(cache=True)
def _apply_events(state: State, modes: Modes, fired: NDArray[np.bool_], joints: JointRows,
                  plant: PlantRow, external: Vec) -> tuple[State, Modes, float]:
    # handle_events on tuples (it works in place on arrays, the tables rebuilt from the
    # tuples); off the hot path.
    x = np.array(state)
    new_modes, impact_loss = handle_events(x, np.array(modes), fired, np.array(joints),
                                           np.array(plant + external))
    return as_state(x), as_modes(new_modes), impact_loss


@njit(cache=True)
def unstepped(x: FloatArray, modes: IntArray) -> tuple[State, Modes, State, Events, bool]:
    """Return ``x`` and ``modes`` as :func:`step` takes them, with no rates and events cached."""
    state = as_state(x)
    # bool(0), not False: a literal False would have step compiled a second time for it.
    return state, as_modes(modes), state, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0), bool(0)


@njit(cache=True)
def step(state: State, modes: Modes, k1: State, g_end: Events, cached: bool, voltage: Vec,
         torque: Vec, held: Vec, h: float, lost: float, joints: JointRows, plant: PlantRow
         ) -> tuple[State, Modes, State, Events, bool, float]:
    """Integrate one step of ``h`` with ``voltage`` and external ``torque`` held; tuples in, out.

    ``k1``/``g_end`` are the rates and event functions at ``state`` if ``cached`` (from the
    previous step's end; only the current rates are evaluated again for a new voltage).
    ``held`` is the external torque ``modes`` were resolved with (the previous step's
    ``torque``; they are resolved again when ``torque`` differs). Return the state, modes,
    end rates, end events, whether those are valid, and ``lost`` plus the kinetic energy lost
    in impacts. What :func:`integrate` does per step, and the closed loop per step without
    arrays (the tables as :func:`~llrr_sim.model.packing.joint_rows` and
    :func:`~llrr_sim.model.packing.plant_row` give them).
    """
    if torque[0] != held[0] or torque[1] != held[1] or torque[2] != held[2]:
        state, modes, impact_loss = _apply_events(state, modes,
                                                  np.zeros(2 * N_JOINTS, np.bool_), joints,
                                                  plant, torque)
        cached = False
        lost += impact_loss
    remaining = h
    events = 0
    while remaining > 0.0:
        if cached:
            # The rates and events at the previous step's end; only the current rates
            # see the new U (the events do not depend on U).
            k1 = _with_currents(k1, current_rates(state, voltage, joints))
            g_start = g_end
        else:
            k1, start_torque = plant_rates(state, voltage, modes, joints, plant, torque)
            g_start = plant_events(state, modes, start_torque, joints, plant)
        trial = rk4_inlined(state, k1, voltage, modes, remaining, joints, plant, torque)
        k_end, torque_end = plant_rates(trial, voltage, modes, joints, plant, torque)
        g_end = plant_events(trial, modes, torque_end, joints, plant)
        first, first_fraction = -1, 2.0
        for e in range(2 * N_JOINTS):
            if g_start[e] >= 0.0 and g_end[e] < 0.0:
                fraction = _locate(state, k1, voltage, modes, remaining, e, g_start[e],
                                   g_end[e], joints, plant, torque)
                if fraction < first_fraction:
                    first, first_fraction = e, fraction
        if first < 0:
            state, k1, cached = _flush_currents(trial), k_end, True
            break
        state = rk4(state, k1, voltage, modes, first_fraction * remaining, joints, plant,
                    torque)
        fired = np.zeros(2 * N_JOINTS, dtype=np.bool_)
        fired[first] = True
        state, modes, impact_loss = _apply_events(state, modes, fired, joints, plant, torque)
        cached = False
        lost += impact_loss
        remaining -= first_fraction * remaining
        events += 1
        if events > MAX_EVENTS_PER_STEP:
            raise RuntimeError('too many friction/stop events in one integration step')
    return state, modes, k1, g_end, cached, lost


@njit(cache=True)
def integrate(x: FloatArray, modes: IntArray, voltages: FloatArray, torques: FloatArray,
              n_steps: int, h: float, joints: FloatArray, plant: FloatArray,
              sample_steps: IntArray, states: FloatArray, mode_log: IntArray,
              carry: FloatArray) -> float:
    """Integrate ``n_steps`` steps (:func:`step`) in place; return the impact energy lost.

    Row ``k`` of ``voltages`` and of ``torques`` (external joint torque, N m) is held over
    step ``k`` (a single row holds for all). ``plant``'s external-torque columns hold the
    torque ``modes`` were resolved with; they are updated in place like ``x`` and ``modes``.
    The state and modes after the steps listed in ``sample_steps`` (ascending; 0 is before
    the first step) are written to ``states`` and ``mode_log``. ``carry``
    (:data:`CARRY_SIZE`) passes the end rates and events of one call on as the next call's
    start values, the way consecutive steps of one call do (the same numbers, one plant
    evaluation fewer): zeros before the first call, and ``carry[CARRY_VALID] = 0`` whenever
    the caller changes ``x``, ``modes``, ``joints`` or ``plant`` between calls.
    """
    state = as_state(x)
    current = as_modes(modes)
    n_samples = sample_steps.shape[0]
    sample = 0
    while sample < n_samples and sample_steps[sample] == 0:
        _record(states, mode_log, sample, state, current)
        sample += 1
    lost = 0.0
    cached = carry[CARRY_VALID] == 1.0
    k1, g_end = _carried(carry)
    rows, constants, held = joint_rows(joints), plant_row(plant), held_torque(plant)
    for k in range(n_steps):
        row = k if voltages.shape[0] > 1 else 0
        u = (voltages[row, 0], voltages[row, 1], voltages[row, 2])
        row = k if torques.shape[0] > 1 else 0
        torque = (torques[row, 0], torques[row, 1], torques[row, 2])
        state, current, k1, g_end, cached, lost = step(state, current, k1, g_end, cached, u,
                                                       torque, held, h, lost, rows, constants)
        held = torque
        while sample < n_samples and sample_steps[sample] == k + 1:
            _record(states, mode_log, sample, state, current)
            sample += 1
    for i in range(N_STATE):
        x[i] = state[i]
    for j in range(N_JOINTS):
        modes[j] = current[j]
        plant[EXTERNAL + j] = held[j]
    carry[CARRY_VALID] = 1.0 if cached else 0.0
    for i in range(N_STATE):
        carry[CARRY_RATES + i] = k1[i]
    for e in range(2 * N_JOINTS):
        carry[CARRY_EVENTS + e] = g_end[e]
    return lost


@njit(cache=True)
def run(x: FloatArray, modes: IntArray, voltages: FloatArray, torques: FloatArray, h: float,
        sample_steps: IntArray, joints: FloatArray, plant: FloatArray
        ) -> tuple[FloatArray, IntArray, float]:
    """Integrate ``len(voltages)`` steps (voltage and torque row k held over step k), in place.

    Return the states and modes recorded after the steps listed in ``sample_steps`` and the
    impact energy lost (see :func:`integrate`).
    """
    states = np.empty((sample_steps.shape[0], N_STATE))
    mode_log = np.empty((sample_steps.shape[0], N_JOINTS), dtype=np.int64)
    lost = integrate(x, modes, voltages, torques, voltages.shape[0], h, joints, plant,
                     sample_steps, states, mode_log, np.zeros(CARRY_SIZE))
    return states, mode_log, lost


@njit(cache=True)
def advance(x: FloatArray, modes: IntArray, voltage: FloatArray, torque: FloatArray,
            n_steps: int, h: float, joints: FloatArray, plant: FloatArray) -> float:
    """Integrate ``n_steps`` steps with a constant voltage and external torque, in place.

    Return the impact loss (see :func:`integrate`).
    """
    return integrate(x, modes, voltage.reshape(1, N_JOINTS), torque.reshape(1, N_JOINTS),
                     n_steps, h, joints, plant,
                     np.empty(0, dtype=np.int64), np.empty((0, N_STATE)),
                     np.empty((0, N_JOINTS), dtype=np.int64), np.zeros(CARRY_SIZE))


@njit(cache=True, parallel=True)
def run_batch(x: FloatArray, modes: IntArray, voltages: FloatArray, torques: FloatArray,
              h: float, sample_steps: IntArray, joints: FloatArray, plant: FloatArray
              ) -> tuple[FloatArray, IntArray]:
    """Run :func:`run` for each of ``B`` plants in parallel threads, in place.

    ``x`` (B, 9), ``modes`` (B, 3), ``voltages`` and ``torques`` (B, steps or 1, 3),
    ``joints`` (B, 3, columns), ``plant`` (B, columns). Each simulation is the same
    sequential computation as :func:`run`, so results do not depend on the thread count.
    """
    batch = x.shape[0]
    states = np.empty((batch, sample_steps.shape[0], N_STATE))
    mode_log = np.empty((batch, sample_steps.shape[0], N_JOINTS), dtype=np.int64)
    for b in prange(batch):
        states[b], mode_log[b], _ = run(x[b], modes[b], voltages[b], torques[b], h,
                                        sample_steps, joints[b], plant[b])
    return states, mode_log
