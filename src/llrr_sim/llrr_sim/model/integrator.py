"""The fixed-step integrator: classical RK4 per mode, with events located inside the step.

A step of length ``h`` is integrated in the current modes. If an event function
(:func:`~llrr_sim.model.hybrid.event_values`) changes sign, the step fraction of the first
crossing is found by the Illinois variant of regula falsi, each trial re-integrating one RK4
step of that fraction from the step start; the state just past the crossing is taken, the
event applied (:func:`~llrr_sim.model.hybrid.handle_events`) and the rest of the step
integrated in the new modes, as often as events occur. Held joints have zero derivatives, so
their positions stay bit-identical. No randomness, no threads: deterministic.
"""

from __future__ import annotations

from typing import Final

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from llrr_sim.model.hybrid import (
    N_JOINTS,
    N_STATE,
    accelerations_into,
    derivative_into,
    event_values,
    event_values_into,
    handle_events,
    is_free,
)
from llrr_sim.model.packing import GEAR, INDUCTANCE, KE, RESISTANCE

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

MAX_EVENTS_PER_STEP: Final = 64
# Events are located to this fraction of a step (1e-13 s at a 1 ms step).
LOCATION_TOLERANCE: Final = 1.0e-10
# Scratch rows (length 9): k1..k4, stage, trial, located states, derivative at the trial
# state, joint torques at the start and at the trial state (first 3 entries), k1-valid flag,
# spare accelerations, stage joint torques, event functions at the start and the trial state.
(K1, K2, K3, K4, STAGE, TRIAL, LOCATED, K_END, TORQUE, TORQUE_END, FLAGS, SPARE,
 TORQUE_STAGE, G_START, G_END) = range(15)
SCRATCH_ROWS: Final = 15


@njit(cache=True)
def scratch_space() -> FloatArray:
    """Return the scratch array of :func:`step` (the derivative cache starts invalid)."""
    return np.zeros((SCRATCH_ROWS, N_STATE))


@njit(cache=True)
def rk4_from_k1(x: FloatArray, voltage: FloatArray, modes: IntArray, dt: float,
                joints: FloatArray, plant: FloatArray, scratch: FloatArray,
                out: FloatArray) -> None:
    """Write the state after one classical Runge-Kutta step of ``dt`` in fixed modes.

    ``scratch[K1]`` must hold the derivative at ``x`` (it is reused by every trial step of
    the event location).
    """
    torque = scratch[TORQUE_STAGE, 0:N_JOINTS]
    stage = scratch[STAGE]
    for r in range(3):
        weight = 1.0 if r == 2 else 0.5
        for s in range(N_STATE):
            stage[s] = x[s] + weight * dt * scratch[K1 + r, s]
        derivative_into(stage, voltage, modes, joints, plant, scratch[K2 + r], torque)
    for s in range(N_STATE):
        out[s] = x[s] + dt / 6.0 * (scratch[K1, s] + 2.0 * scratch[K2, s]
                                    + 2.0 * scratch[K3, s] + scratch[K4, s])


@njit(cache=True)
def _events_at(x: FloatArray, modes: IntArray, joints: FloatArray, plant: FloatArray,
               scratch: FloatArray, torque: FloatArray) -> FloatArray:
    for j in range(N_JOINTS):
        if not is_free(modes[j]):
            accelerations_into(x, modes, joints, plant, scratch[SPARE], 0, torque)
            break
    return event_values(x, modes, torque, joints, plant)


@njit(cache=True)
def _locate(x0: FloatArray, voltage: FloatArray, modes: IntArray, dt: float, event: int,
            g_start: float, g_end: float, joints: FloatArray, plant: FloatArray,
            scratch: FloatArray) -> float:
    """Return a step fraction just past the crossing of ``event`` (its function < 0 there)."""
    low, high = 0.0, 1.0
    g_low, g_high = g_start, g_end
    side = 0
    located = scratch[LOCATED]
    torque = np.zeros(N_JOINTS)
    while high - low > LOCATION_TOLERANCE:
        fraction = (low * g_high - high * g_low) / (g_high - g_low)
        if not low < fraction < high:
            fraction = 0.5 * (low + high)
        rk4_from_k1(x0, voltage, modes, fraction * dt, joints, plant, scratch, located)
        g = _events_at(located, modes, joints, plant, scratch, torque)[event]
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


@njit(cache=True)
def _start_derivative(x: FloatArray, voltage: FloatArray, modes: IntArray,
                      joints: FloatArray, plant: FloatArray, scratch: FloatArray) -> None:
    # k1 and the holding torques at x; after an event-free step they are those computed at
    # the previous trial state, and only the voltage-dependent current rates are redone.
    if scratch[FLAGS, 0] == 1.0:
        for j in range(N_JOINTS):
            back_emf = joints[j, KE] * joints[j, GEAR] * x[3 + j]
            scratch[K1, 6 + j] = (voltage[j] - joints[j, RESISTANCE] * x[6 + j]
                                  - back_emf) / joints[j, INDUCTANCE]
    else:
        derivative_into(x, voltage, modes, joints, plant, scratch[K1],
                        scratch[TORQUE, 0:N_JOINTS])


@njit(cache=True)
def step(x: FloatArray, modes: IntArray, voltage: FloatArray, h: float, joints: FloatArray,
         plant: FloatArray, scratch: FloatArray) -> float:
    """Advance ``x`` and ``modes`` in place by ``h``; return the energy lost in impacts."""
    remaining = h
    lost = 0.0
    trial = scratch[TRIAL]
    for _ in range(MAX_EVENTS_PER_STEP):
        _start_derivative(x, voltage, modes, joints, plant, scratch)
        g_start = scratch[G_START, 0:2 * N_JOINTS]
        event_values_into(x, modes, scratch[TORQUE, 0:N_JOINTS], joints, plant, g_start)
        rk4_from_k1(x, voltage, modes, remaining, joints, plant, scratch, trial)
        derivative_into(trial, voltage, modes, joints, plant, scratch[K_END],
                        scratch[TORQUE_END, 0:N_JOINTS])
        g_end = scratch[G_END, 0:2 * N_JOINTS]
        event_values_into(trial, modes, scratch[TORQUE_END, 0:N_JOINTS], joints, plant, g_end)
        first, first_fraction = -1, 2.0
        for e in range(2 * N_JOINTS):
            if g_start[e] >= 0.0 and g_end[e] < 0.0:
                fraction = _locate(x, voltage, modes, remaining, e, g_start[e], g_end[e],
                                   joints, plant, scratch)
                if fraction < first_fraction:
                    first, first_fraction = e, fraction
        if first < 0:
            x[:] = trial
            scratch[K1] = scratch[K_END]
            scratch[TORQUE] = scratch[TORQUE_END]
            scratch[FLAGS, 0] = 1.0
            return lost
        rk4_from_k1(x, voltage, modes, first_fraction * remaining, joints, plant, scratch,
                    trial)
        x[:] = trial
        fired = np.zeros(2 * N_JOINTS, dtype=np.bool_)
        fired[first] = True
        new_modes, impact_loss = handle_events(x, modes, fired, joints, plant)
        modes[:] = new_modes
        scratch[FLAGS, 0] = 0.0
        lost += impact_loss
        remaining -= first_fraction * remaining
        if remaining <= 0.0:
            return lost
    raise RuntimeError('too many friction/stop events in one integration step')


@njit(cache=True)
def run(x: FloatArray, modes: IntArray, voltages: FloatArray, h: float, sample_steps: IntArray,
        joints: FloatArray, plant: FloatArray) -> tuple[FloatArray, IntArray, float]:
    """Integrate ``len(voltages)`` steps (voltage row k held over step k), in place.

    Return the states and modes recorded after the steps listed in ``sample_steps`` (0 means
    before the first step; ascending) and the impact energy lost.
    """
    scratch = scratch_space()
    n_samples = sample_steps.shape[0]
    states = np.empty((n_samples, N_STATE))
    mode_log = np.empty((n_samples, N_JOINTS), dtype=np.int64)
    sample = 0
    lost = 0.0
    while sample < n_samples and sample_steps[sample] == 0:
        states[sample] = x
        mode_log[sample] = modes
        sample += 1
    for k in range(voltages.shape[0]):
        lost += step(x, modes, voltages[k], h, joints, plant, scratch)
        while sample < n_samples and sample_steps[sample] == k + 1:
            states[sample] = x
            mode_log[sample] = modes
            sample += 1
    return states, mode_log, lost


@njit(cache=True)
def advance(x: FloatArray, modes: IntArray, voltage: FloatArray, n_steps: int, h: float,
            joints: FloatArray, plant: FloatArray) -> float:
    """Integrate ``n_steps`` steps with a constant voltage, in place; return impact loss."""
    scratch = scratch_space()
    lost = 0.0
    for _ in range(n_steps):
        lost += step(x, modes, voltage, h, joints, plant, scratch)
    return lost


@njit(cache=True, parallel=True)
def run_batch(x: FloatArray, modes: IntArray, voltages: FloatArray, h: float,
              sample_steps: IntArray, joints: FloatArray, plant: FloatArray
              ) -> tuple[FloatArray, IntArray]:
    """Run :func:`run` for each of ``B`` plants in parallel threads, in place.

    ``x`` (B, 9), ``modes`` (B, 3), ``voltages`` (B, steps, 3), ``joints`` (B, 3, columns),
    ``plant`` (B, columns). Each simulation is the same sequential computation as
    :func:`run`, so results do not depend on the thread count.
    """
    batch = x.shape[0]
    states = np.empty((batch, sample_steps.shape[0], N_STATE))
    mode_log = np.empty((batch, sample_steps.shape[0], N_JOINTS), dtype=np.int64)
    for b in prange(batch):
        states[b], mode_log[b], _ = run(x[b], modes[b], voltages[b], h, sample_steps,
                                        joints[b], plant[b])
    return states, mode_log
