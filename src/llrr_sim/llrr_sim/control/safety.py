"""Safety rules that apply before a motion starts, and the soft range of motion.

The rules that apply during motion run every control period in :mod:`llrr_sim.control.law`;
the reasons for both are in ``docs/control.md`` ("Safety").
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

import numpy as np
from numba import njit
from numpy.typing import NDArray

from llrr_sim.control.config import ControlConfig, SafetyConfig
from llrr_sim.control.trajectory import Motion, sample, sample_vec
from llrr_sim.model.dynamics import joint_torques, links
from llrr_sim.model.packing import (
    COULOMB,
    GEAR,
    KE,
    KM,
    RESISTANCE,
    ROTOR,
    VISCOUS,
    joint_rows,
    pack,
)
from llrr_sim.model.params import JOINT_NAMES, PlantParams

FloatArray = NDArray[np.float64]

#: Samples per second at which a motion's demand on the motors is checked.
CHECK_RATE: Final = 200.0


class MotionRefused(ValueError):
    """A motion breaks a safety rule before it starts; the message says which and why."""


@dataclass(frozen=True)
class SafetyEvent:
    """A safety violation: when, what, which joint (``'all'`` for stale states), the value."""

    time: float
    kind: str
    joint: str
    value: float


def soft_range(plant: PlantParams, safety: SafetyConfig) -> FloatArray:
    """Return the soft range ``(3, 2)``: the hard stops shrunk by ``safety.rom_margin``."""
    table = np.array([(j.position_min + safety.rom_margin, j.position_max - safety.rom_margin)
                      for j in plant.joints])
    for name, (low, high) in zip(JOINT_NAMES, table, strict=True):
        if not low < high:
            raise MotionRefused(f'safety.rom_margin {safety.rom_margin:g} rad leaves no soft '
                                f'range for the {name}')
    return table


def max_accelerations(plant: PlantParams, safety: SafetyConfig) -> FloatArray:
    """Return per joint the largest acceleration any torque in bounds can give it (rad/s^2).

    The monitor's plausible-position rule (``implausible_position``, docs/safety.md): the
    motor's torque at ``safety.max_current`` (beyond it the current rule fires), gravity with
    every link beyond the joint stretched out, and the leg's torque at the interaction cap,
    all on the smallest inertia the joint can have: its rotor through the gear (the links
    only add to it).
    """
    gravity = float(np.linalg.norm(plant.gravity))
    bounds = np.zeros(len(plant.joints))
    for j, joint in enumerate(plant.joints):
        reach, weight = 0.0, 0.0
        for link in plant.joints[j:]:
            weight += link.mass * (reach + link.com_distance)
            reach += link.length
        torque = (joint.gear_ratio * joint.torque_constant * safety.max_current
                  + gravity * weight + safety.max_interaction_torque[j])
        bounds[j] = torque / (joint.gear_ratio ** 2 * joint.rotor_inertia)
    return bounds


def check_posture(name: str, posture: FloatArray, soft: FloatArray) -> None:
    """Refuse ``posture`` (called ``name`` in the message) if it leaves the soft range."""
    for j, joint in enumerate(JOINT_NAMES):
        low, high = soft[j]
        if not low <= posture[j] <= high:
            raise MotionRefused(
                f'{name}: {joint} at {math.degrees(posture[j]):.1f} deg is outside the soft '
                f'range [{math.degrees(low):.1f}, {math.degrees(high):.1f}] deg')


def check_motion(motion: Motion, plant: PlantParams, config: ControlConfig,
                 soft: FloatArray) -> None:
    """Refuse ``motion`` if it leaves the soft range, is too fast or needs too much voltage.

    Every segment end must lie in the soft range (a quintic between two postures inside the
    range stays inside it; the first segment may start outside and move in). The voltage the
    model needs along the motion (inverse dynamics, Coulomb and viscous friction, back-EMF)
    must stay within ``(1 - safety.motor_margin) supply_voltage``, the rest being left to
    the feedback.

    :raises MotionRefused: with the reason.
    """
    safety = config.safety
    times = np.linspace(0.0, motion.duration, max(2, math.ceil(motion.duration * CHECK_RATE)))
    ends = motion.segments[:, 0] + motion.segments[:, 1]
    for t in ends:
        check_posture(f'the motion at t = {t:.2f} s', sample(motion.segments, t)[0], soft)
    joints, _ = pack(plant)
    speed, torque, volts = _demand(motion.segments, times, joints, np.array(plant.gravity))
    k, j = np.unravel_index(int(np.argmax(speed)), speed.shape)
    if speed[k, j] > safety.max_speed * (1.0 + 1e-9):
        raise MotionRefused(
            f'{JOINT_NAMES[j]} would move at {speed[k, j]:.3f} rad/s, above '
            f'safety.max_speed {safety.max_speed:g} rad/s')
    allowed = (1.0 - safety.motor_margin) * plant.supply_voltage
    k, j = np.unravel_index(int(np.argmax(np.abs(volts))), volts.shape)
    if abs(volts[k, j]) > allowed:
        raise MotionRefused(
            f'{JOINT_NAMES[j]} would need {abs(volts[k, j]):.2f} V ({abs(torque[k, j]):.1f} '
            f'N m) at t = {times[k]:.2f} s, beyond {allowed:.2f} V '
            f'({1 - safety.motor_margin:.0%} of supply_voltage {plant.supply_voltage:g} V)')


@njit(cache=True)
def _demand(segments: FloatArray, times: FloatArray, joints: FloatArray, gravity: FloatArray
            ) -> tuple[FloatArray, FloatArray, FloatArray]:
    # Speed, torque and voltage the model needs at each time (joint rows of the tables).
    n = times.shape[0]
    speed, torque, volts = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
    g = (gravity[0], gravity[1], gravity[2])
    chain = links(joint_rows(joints))
    for k in range(n):
        q, qd, qdd = sample_vec(segments, times[k])
        tau = joint_torques(q, qd, qdd, chain, g)
        for j in range(3):
            friction = np.sign(qd[j]) * joints[j, COULOMB] + joints[j, VISCOUS] * qd[j]
            torque[k, j] = tau[j] + joints[j, GEAR] ** 2 * joints[j, ROTOR] * qdd[j] + friction
            volts[k, j] = (joints[j, RESISTANCE] * torque[k, j] / (joints[j, GEAR] * joints[j, KM])
                           + joints[j, KE] * joints[j, GEAR] * qd[j])
            speed[k, j] = abs(qd[j])
    return speed, torque, volts
