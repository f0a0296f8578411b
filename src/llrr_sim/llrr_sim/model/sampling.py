"""The outputs of one plant sample as one block of rows, written by one compiled call.

A live twin publishes a sample every millisecond. Built with numpy operations on 3-vectors
(a dozen small arrays, a dataclass), one sample cost about 20 us of Python, more than the
integration steps it reports; :func:`advance_sampled` integrates and fills the block of
:data:`ROWS` (``(len(ROWS), 3)``, one row per output, joints hip, knee, ankle) in one call,
and :func:`sample_rows` fills it for the state as it is. The booleans are stored as 1.0 / 0.0.
:class:`~llrr_sim.model.simulator.Simulator` builds its samples from these rows and
:func:`~llrr_sim.model.simulator.simulate` its trajectories from :func:`series_rows`, both
through :func:`state_rows`, so the outputs have one definition.
"""

from __future__ import annotations

from typing import Final

import numpy as np
from numba import njit
from numpy.typing import NDArray

from llrr_sim.model import hybrid, integrator
from llrr_sim.model.packing import EXTERNAL, GEAR, KM, held_torque, joint_rows, plant_row

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: The rows of a sample block, in order: the joint states, the motor states (with the
#: current), then the telemetry of the sample (the voltage held over the last step, whether
#: it was clamped, the passive and the external joint torque).
ROWS: Final = ('position', 'velocity', 'effort', 'motor_position', 'motor_velocity',
               'current', 'friction_torque', 'stuck', 'voltage', 'at_limit', 'saturated',
               'passive_torque', 'external_torque')
POSITION, VELOCITY, EFFORT, MOTOR_POSITION, MOTOR_VELOCITY, CURRENT, FRICTION, STUCK, \
    VOLTAGE, AT_LIMIT, SATURATED, PASSIVE_TORQUE, EXTERNAL_TORQUE = range(len(ROWS))
BOOLEAN_ROWS: Final = (STUCK, AT_LIMIT, SATURATED)
SHAPE: Final = (len(ROWS), hybrid.N_JOINTS)


def new_block() -> FloatArray:
    """Return an (uninitialised) block for one sample's rows."""
    return np.empty(SHAPE)


@njit(cache=True, inline='always')
def state_rows(x: FloatArray, modes: IntArray, external: FloatArray, joints: FloatArray,
               plant: FloatArray, out: FloatArray) -> bool:
    """Write the rows that state ``x`` in ``modes`` defines alone into ``out``.

    They are the joint and motor states, ``stuck``, ``at_limit`` and the passive torque;
    ``external`` is the external torque held over the last step. The rows of the last
    step's voltage and of the friction are left as they are. Return whether ``x`` is finite.
    """
    passive = hybrid.passive_moments(hybrid.as_state(x), joint_rows(joints), plant_row(plant))
    finite = True
    for j in range(hybrid.N_JOINTS):
        gear = joints[j, GEAR]
        mode = modes[j]
        out[POSITION, j] = x[j]
        out[VELOCITY, j] = x[3 + j]
        out[EFFORT, j] = gear * joints[j, KM] * x[6 + j]
        out[MOTOR_POSITION, j] = gear * x[j]
        out[MOTOR_VELOCITY, j] = gear * x[3 + j]
        out[CURRENT, j] = x[6 + j]
        out[STUCK, j] = 1.0 if mode == hybrid.STUCK else 0.0
        out[AT_LIMIT, j] = 1.0 if abs(mode) == hybrid.AT_MAX else 0.0
        out[PASSIVE_TORQUE, j] = passive[j]
        out[EXTERNAL_TORQUE, j] = external[j]
        finite = finite and np.isfinite(x[j]) and np.isfinite(x[3 + j]) and \
            np.isfinite(x[6 + j])
    return finite


@njit(cache=True)
def sample_rows(x: FloatArray, modes: IntArray, voltage: FloatArray, saturated: FloatArray,
                joints: FloatArray, plant: FloatArray, out: FloatArray) -> bool:
    """Write the outputs of state ``x`` in ``modes`` into ``out``; return whether x is finite.

    ``voltage`` and ``saturated`` are the voltages held over the last step and whether each
    was clamped to the supply. At a hard stop the friction takes the pull-away part of the
    holding torque and the stop the rest.
    """
    finite = state_rows(x, modes, plant[EXTERNAL:EXTERNAL + hybrid.N_JOINTS], joints, plant,
                        out)
    _, torque = hybrid.plant_accelerations(hybrid.as_state(x), hybrid.as_modes(modes),
                                           joint_rows(joints), plant_row(plant),
                                           held_torque(plant))
    for j in range(hybrid.N_JOINTS):
        held = torque[j]
        if modes[j] == hybrid.AT_MAX:
            held = max(held, 0.0)
        elif modes[j] == hybrid.AT_MIN:
            held = min(held, 0.0)
        out[FRICTION, j] = held
        out[VOLTAGE, j] = voltage[j]
        out[SATURATED, j] = saturated[j]
    return finite


@njit(cache=True)
def series_rows(states: FloatArray, modes: IntArray, torques: FloatArray, held: IntArray,
                joints: FloatArray, plant: FloatArray, out: FloatArray) -> None:
    """Write :func:`state_rows` of each sample of a run into ``out`` (len(ROWS), N, joints).

    ``states`` (N, 9) and ``modes`` (N, 3) are the samples, ``torques[held[n]]`` the
    external torque held over the step before sample ``n``. Each row of ``out`` is an
    (N, joints) series; the rows :func:`state_rows` leaves are left as they are.
    """
    for n in range(states.shape[0]):
        state_rows(states[n], modes[n], torques[held[n]], joints, plant, out[:, n, :])


@njit(cache=True)
def advance_sampled(x: FloatArray, modes: IntArray, voltage: FloatArray, saturated: FloatArray,
                    torque: FloatArray, n_steps: int, h: float, joints: FloatArray,
                    plant: FloatArray, out: FloatArray) -> tuple[float, bool]:
    """Integrate ``n_steps`` holding ``voltage`` and write the sample rows into ``out``.

    ``voltage`` is what the motors get, already clamped to the supply by the one rule
    (:func:`~llrr_sim.model.simulator.clamp_to_supply`), ``saturated`` whether it was
    clamped; ``x`` and ``modes`` are advanced in place as by
    :func:`~llrr_sim.model.integrator.advance`. Return its impact loss and whether the
    new state is finite.

    :raises ValueError: if a torque is not finite (nothing changes).
    """
    for j in range(hybrid.N_JOINTS):
        if not np.isfinite(torque[j]):
            raise ValueError('external torques must be finite')
    lost = integrator.advance(x, modes, voltage, torque, n_steps, h, joints, plant)
    return lost, sample_rows(x, modes, voltage, saturated, joints, plant, out)
