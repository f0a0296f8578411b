"""The linear start: least squares on the inverse-dynamics regressor of the measured motion.

On the samples where a joint slips, its equation of motion and its motor's circuit

    J(q) qdd + h(q, qd) - Kg Km i + sign(qd) Fc + b qd = 0      (joint side)
    U - R i - L di/dt - Ke Kg qd = 0                             (motor)

are linear in the friction, motor and rotor parameters and, about the base values, in the
link masses, centres of mass and inertias. Velocities, accelerations and the current's
derivative come from Savitzky-Golay filters of the samples; the regressor columns are the
equation errors' derivatives (exact for the linear parameters, the Jacobian at the base for
the others), so one weighted linear least-squares solve gives the start of the
simulation-error fit. Static friction does not appear (it only acts while stuck): it stays
at its base value here.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Final

import numpy as np
from numba import njit
from numpy.typing import NDArray
from scipy.signal import savgol_filter  # type: ignore[import-untyped]

from llrr_sim.identify.recording import Recording
from llrr_sim.model import dynamics
from llrr_sim.model.packing import (
    COULOMB,
    GEAR,
    INDUCTANCE,
    KE,
    KM,
    RESISTANCE,
    ROTOR,
    VISCOUS,
    pack,
)
from llrr_sim.model.params import PlantParams

FloatArray = NDArray[np.float64]

#: Savitzky-Golay window, s (odd number of samples at least 7), and polynomial order.
SMOOTHING_WINDOW: Final = 0.021
SMOOTHING_ORDER: Final = 3
#: A joint slips in a sample when its smoothed speed exceeds this, rad/s.
SLIP_SPEED: Final = 0.05


@dataclass(frozen=True)
class Smoothed:
    """A recording's samples with derivatives, all (N, 3); ``current`` may be ``None``."""

    position: FloatArray
    velocity: FloatArray
    acceleration: FloatArray
    current: FloatArray | None
    current_rate: FloatArray | None
    voltage: FloatArray


def smooth(recording: Recording) -> Smoothed:
    """Return the Savitzky-Golay position, velocity, acceleration and current rate."""
    period = recording.period
    window = max(7, int(round(SMOOTHING_WINDOW / period)) | 1)
    window = min(window, (len(recording.time) - 1) | 1 if len(recording.time) % 2 == 0
                 else len(recording.time))

    def sg(values: FloatArray, deriv: int) -> FloatArray:
        result: FloatArray = savgol_filter(values, window, SMOOTHING_ORDER, deriv=deriv,
                                           delta=period, axis=0)
        return result

    current = recording.current
    # The voltage applied just before sample k was held from sample k - 1.
    voltage = np.vstack((recording.voltage[:1], recording.voltage[:-1]))
    return Smoothed(sg(recording.position, 0), sg(recording.position, 1),
                    sg(recording.position, 2), None if current is None else sg(current, 0),
                    None if current is None else sg(current, 1), voltage)


@njit(cache=True)
def _link_torques(q: FloatArray, qd: FloatArray, qdd: FloatArray, joints: FloatArray,
                  gravity: FloatArray) -> FloatArray:
    """``J(q) qdd + h(q, qd)`` per sample, rotors included, from the model's kernel."""
    out = np.empty_like(q)
    for k in range(q.shape[0]):
        tau = dynamics.inverse_dynamics(q[k], qd[k], qdd[k], joints, gravity)
        for j in range(3):
            out[k, j] = tau[j] + joints[j, GEAR] ** 2 * joints[j, ROTOR] * qdd[k, j]
    return out


def equation_errors(params: PlantParams, data: Smoothed) -> FloatArray:
    """Return the (N, 6) errors of the joint (N m) and motor (V) equations."""
    joints, plant = pack(params)
    mech = _link_torques(data.position, data.velocity, data.acceleration, joints,
                         np.ascontiguousarray(plant[0:3]))
    qd = data.velocity
    current = data.current if data.current is not None else np.zeros_like(qd)
    mech += -joints[:, GEAR] * joints[:, KM] * current + np.sign(qd) * joints[:, COULOMB] \
        + joints[:, VISCOUS] * qd
    rate = data.current_rate if data.current_rate is not None else np.zeros_like(qd)
    motor = data.voltage - joints[:, RESISTANCE] * current - joints[:, INDUCTANCE] * rate \
        - joints[:, KE] * joints[:, GEAR] * qd
    return np.hstack((mech, motor))


def linear_start(base: PlantParams, names: Sequence[str], data: Sequence[Smoothed],
                 params_at: Callable[[FloatArray], PlantParams]) -> FloatArray:
    """Return the relative values (value / base value) the regressor fit gives ``names``.

    :param params_at: relative values -> parameters (the fit's own mapping).
    """
    ones = np.ones(len(names))
    if not names or any(d.current is None for d in data):
        return ones  # without currents the motor torque, hence every equation, is unknown
    masks = [_used(d) for d in data]

    def errors(relative: FloatArray) -> FloatArray:
        params = params_at(relative)
        return np.concatenate([equation_errors(params, d) * mask for d, mask in
                               zip(data, masks, strict=True)])

    def stacked(relative: FloatArray) -> tuple[FloatArray, FloatArray]:
        e0 = errors(relative)
        columns = []
        for k in range(len(names)):
            shifted = relative.copy()
            shifted[k] += 1e-4
            columns.append((errors(shifted) - e0) / 1e-4)
        return e0, np.stack(columns, axis=-1)

    relative = ones
    for _ in range(2):  # the second pass weights each equation by its error
        e0, regressor = stacked(relative)
        scale = np.array([np.sqrt(np.mean(e0[:, c][e0[:, c] != 0.0] ** 2))
                          if np.any(e0[:, c] != 0.0) else 1.0 for c in range(6)])
        weights = 1.0 / np.maximum(scale, 1e-12)
        a = (regressor * weights[None, :, None]).reshape(-1, len(names))
        b = -(e0 * weights[None, :]).reshape(-1)
        # Truncated to the well-determined directions: a combination the samples cannot
        # fix (a joint's torque scale) keeps its base value instead of chasing the noise.
        norms = np.linalg.norm(a, axis=0)
        seen = norms > 0.0  # static friction has no column: it acts only while stuck
        step = np.zeros(len(names))
        step[seen], *_ = np.linalg.lstsq(a[:, seen] / norms[seen], b, rcond=1e-3)
        relative = np.clip(relative + step / np.where(seen, norms, 1.0), 0.5, 2.0)
    return relative


def _used(data: Smoothed) -> FloatArray:
    """1 for the equations used: a joint's while it slips, every motor's."""
    slipping = np.abs(data.velocity) > SLIP_SPEED
    mask: FloatArray = np.hstack((slipping, np.ones_like(slipping))).astype(np.float64)
    return mask
