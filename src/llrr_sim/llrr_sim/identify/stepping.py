"""The model's compiled integrator started from any measured state (one place for it).

:class:`~llrr_sim.model.simulator.Simulator` starts from the parameters' initial state; the
identification (multiple shooting) and the shadow twin start from measured states instead.
Both go through :func:`run_from` and :class:`StateStepper`, which call the model's own
kernels (:func:`~llrr_sim.model.integrator.run_batch`, :func:`~llrr_sim.model.integrator.
advance`, :func:`~llrr_sim.model.hybrid.resolve_modes`): no second integrator.
"""

from __future__ import annotations

from typing import Final

import numpy as np
from numpy.typing import NDArray

from llrr_sim.model import hybrid, integrator
from llrr_sim.model.packing import LIMITS, QMAX, QMIN, pack
from llrr_sim.model.params import PlantParams
from llrr_sim.model.simulator import clamp_to_supply, validate_integration_step

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: The identification applies no external joint torque (one row, held over every step).
_NO_TORQUE: Final = np.zeros((1, hybrid.N_JOINTS))


def _placed(x: FloatArray, joints: FloatArray, plant: FloatArray) -> IntArray:
    """Return the modes of state ``x`` (put inside the stops), ``x`` corrected in place."""
    if plant[LIMITS] > 0.0:  # a measured angle past an enabled stop is on the stop
        for j in range(hybrid.N_JOINTS):
            low, high = joints[j, QMIN], joints[j, QMAX]
            if not low < x[j] < high:
                x[j] = min(max(x[j], low), high)
                x[3 + j] = 0.0
    unknown = np.zeros(hybrid.N_JOINTS, dtype=np.int64)
    return hybrid.resolve_modes(x, unknown, np.zeros(hybrid.N_JOINTS, dtype=np.bool_),
                                joints, plant)


def run_from(params: list[PlantParams], starts: FloatArray, voltages: FloatArray,
             sample_steps: IntArray, step: float) -> FloatArray:
    """Simulate ``B`` runs at once, each from its own state, with its own voltage table.

    :param params: one parameter set per run (B).
    :param starts: (B, 9) states ``(q, qd, i)``; a velocity exactly 0 lets the joint stick.
    :param voltages: (B, steps, 3) volts held over each integration step (clamped here).
    :param sample_steps: steps after which to sample (ascending; 0 = the start).
    :return: (B, samples, 9) states.
    """
    step = validate_integration_step(step)
    if not params:  # numba cannot type the arrays of an empty batch
        return np.zeros((0, len(sample_steps), hybrid.N_STATE))
    tables = [pack(p) for p in params]
    joints = np.array([t[0] for t in tables])
    plant = np.array([t[1] for t in tables])
    x = np.array(starts, dtype=np.float64)
    modes = np.array([_placed(x[b], joints[b], plant[b]) for b in range(len(params))])
    supply = np.array([p.supply_voltage for p in params])[:, None, None]
    volts = np.clip(np.asarray(voltages, dtype=np.float64), -supply, supply)
    no_torque = np.zeros((len(params), 1, hybrid.N_JOINTS))
    states, _ = integrator.run_batch(x, modes, np.ascontiguousarray(volts), no_torque, step,
                                     np.asarray(sample_steps, dtype=np.int64), joints, plant)
    result: FloatArray = states
    return result


class StateStepper:
    """One plant stepped with held voltages, whose state can be set to a measured one."""

    def __init__(self, params: PlantParams, step: float) -> None:
        self._step = validate_integration_step(step)
        self._params = params
        self._joints, self._plant = pack(params)
        self._x = np.zeros(hybrid.N_STATE)
        self._modes = np.zeros(hybrid.N_JOINTS, dtype=np.int64)

    @property
    def integration_step(self) -> float:
        """The fixed integration step, s."""
        return self._step

    @property
    def state(self) -> FloatArray:
        """A copy of ``(q, qd, i)``."""
        return self._x.copy()

    def set_state(self, position: FloatArray, velocity: FloatArray, current: FloatArray
                  ) -> None:
        """Continue from a measured state (modes resolved anew)."""
        self._x = np.concatenate((position, velocity, current)).astype(np.float64)
        self._modes = _placed(self._x, self._joints, self._plant)

    def advance(self, voltage: FloatArray, n_steps: int) -> None:
        """Integrate ``n_steps`` steps holding ``voltage`` (clamped to the supply)."""
        volts, _ = clamp_to_supply(voltage, self._params.supply_voltage)
        integrator.advance(self._x, self._modes, volts, _NO_TORQUE[0], int(n_steps),
                           self._step, self._joints, self._plant)

    def run(self, voltage: FloatArray, n_steps: int, every: int) -> FloatArray:
        """Integrate ``n_steps`` holding ``voltage``; return the states after every ``every``."""
        volts, _ = clamp_to_supply(voltage, self._params.supply_voltage)
        if n_steps % every:
            raise ValueError('n_steps must be a multiple of every')
        samples = np.arange(every, n_steps + 1, every, dtype=np.int64)
        states, _, _ = integrator.run(self._x, self._modes, np.tile(volts, (n_steps, 1)),
                                      _NO_TORQUE, self._step, samples, self._joints,
                                      self._plant)
        result: FloatArray = states
        return result
