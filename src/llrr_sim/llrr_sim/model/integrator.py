"""The fixed-step integrator: classical RK4 per mode, with events located inside the step.

A step of length ``h`` is integrated in the current modes. If an event function
(:func:`~llrr_sim.model.hybrid.event_values`) changes sign, the step fraction of the first
crossing is found by the Illinois variant of regula falsi, each trial re-integrating one RK4
step of that fraction from the step start; the state just past the crossing is taken, the
event applied (:func:`~llrr_sim.model.hybrid.handle_events`) and the rest of the step
integrated in the new modes, as often as events occur. Held joints have zero derivatives, so
their positions stay bit-identical. No data-dependent randomness or threads: deterministic.
"""

from __future__ import annotations

from typing import Final

import numpy as np
from numba import njit
from numpy.typing import NDArray

from llrr_sim.model.hybrid import N_JOINTS, N_STATE, derivative, accelerations, event_values
from llrr_sim.model.hybrid import handle_events, is_free

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

MAX_EVENTS_PER_STEP: Final = 64
# Events are located to this fraction of a step (1e-13 s at a 1 ms step).
LOCATION_TOLERANCE: Final = 1.0e-10


@njit(cache=True)
def rk4(x: FloatArray, voltage: FloatArray, modes: IntArray, dt: float, joints: FloatArray,
        plant: FloatArray) -> FloatArray:
    """Return the state after one classical Runge-Kutta step of ``dt`` in fixed modes."""
    k1 = derivative(x, voltage, modes, joints, plant)
    k2 = derivative(x + 0.5 * dt * k1, voltage, modes, joints, plant)
    k3 = derivative(x + 0.5 * dt * k2, voltage, modes, joints, plant)
    k4 = derivative(x + dt * k3, voltage, modes, joints, plant)
    return x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


@njit(cache=True)
def _events_at(x: FloatArray, modes: IntArray, joints: FloatArray,
               plant: FloatArray) -> FloatArray:
    held = False
    for j in range(N_JOINTS):
        held = held or not is_free(modes[j])
    torque = accelerations(x, modes, joints, plant)[1] if held else np.zeros(N_JOINTS)
    return event_values(x, modes, torque, joints, plant)


@njit(cache=True)
def _locate(x0: FloatArray, voltage: FloatArray, modes: IntArray, dt: float, event: int,
            g_start: float, g_end: float, joints: FloatArray, plant: FloatArray) -> float:
    """Return a step fraction just past the crossing of ``event`` (its function < 0 there)."""
    low, high = 0.0, 1.0
    g_low, g_high = g_start, g_end
    side = 0
    while high - low > LOCATION_TOLERANCE:
        fraction = (low * g_high - high * g_low) / (g_high - g_low)
        if not low < fraction < high:
            fraction = 0.5 * (low + high)
        g = _events_at(rk4(x0, voltage, modes, fraction * dt, joints, plant), modes, joints,
                       plant)[event]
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
def step(x: FloatArray, modes: IntArray, voltage: FloatArray, h: float, joints: FloatArray,
         plant: FloatArray) -> float:
    """Advance ``x`` and ``modes`` in place by ``h``; return the energy lost in impacts."""
    remaining = h
    lost = 0.0
    fired = np.zeros(2 * N_JOINTS, dtype=np.bool_)
    for _ in range(MAX_EVENTS_PER_STEP):
        g_start = _events_at(x, modes, joints, plant)
        trial = rk4(x, voltage, modes, remaining, joints, plant)
        g_end = _events_at(trial, modes, joints, plant)
        first, first_fraction = -1, 2.0
        for e in range(2 * N_JOINTS):
            if g_start[e] >= 0.0 and g_end[e] < 0.0:
                fraction = _locate(x, voltage, modes, remaining, e, g_start[e], g_end[e],
                                   joints, plant)
                if fraction < first_fraction:
                    first, first_fraction = e, fraction
        if first < 0:
            x[:] = trial
            return lost
        x[:] = rk4(x, voltage, modes, first_fraction * remaining, joints, plant)
        fired[:] = False
        fired[first] = True
        new_modes, impact_loss = handle_events(x, modes, fired, joints, plant)
        modes[:] = new_modes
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
        lost += step(x, modes, voltages[k], h, joints, plant)
        while sample < n_samples and sample_steps[sample] == k + 1:
            states[sample] = x
            mode_log[sample] = modes
            sample += 1
    return states, mode_log, lost


@njit(cache=True)
def advance(x: FloatArray, modes: IntArray, voltage: FloatArray, n_steps: int, h: float,
            joints: FloatArray, plant: FloatArray) -> float:
    """Integrate ``n_steps`` steps with a constant voltage, in place; return impact loss."""
    lost = 0.0
    for _ in range(n_steps):
        lost += step(x, modes, voltage, h, joints, plant)
    return lost
