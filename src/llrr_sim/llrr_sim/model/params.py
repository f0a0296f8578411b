"""Typed, validated plant parameters and their flat ROS parameter names.

Every value of the model is a field of :class:`JointParams` or :class:`PlantParams`,
declared once (:func:`llrr_sim.schema.declare`: unit, rule, description): the single source
of truth for validation, for the ROS parameters of the plant node and for the names read
from params files:
``<joint>.<field>`` for joint fields (``hip.mass``), ``<field>`` for plant-wide ones
(``gravity``).  Defaults are Table 2 of the paper; the joint limits are human ranges of
motion expressed in the paper's angle convention (see ``docs/model.md``).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Final

from llrr_sim import schema
from llrr_sim.model.passive import DISABLED, PassiveMoments
from llrr_sim.schema import FINITE, NONNEGATIVE, POSITIVE, ParameterError, declare

JOINT_NAMES: Final = ('hip', 'knee', 'ankle')


def _require(condition: bool, name: str, value: Any, rule: str) -> None:
    if not condition:
        raise ParameterError(name, value, rule)


@dataclass(frozen=True)
class JointParams:
    """One joint: its link, DH row, friction, DC motor with gearbox, limits.

    The link is a slender body along its x axis: mass, centre of mass on the axis and a
    transverse moment of inertia :attr:`link_inertia` (the paper's rod ``m l^2/12`` unless
    ``inertia`` is set).
    """

    mass: float = declare(3.2, 'kg', POSITIVE, 'link mass m_i')
    length: float = declare(0.4, 'm', POSITIVE, 'link length L_i, also the DH a_i')
    com_distance: float = declare(
        0.2, 'm', NONNEGATIVE, 'distance a_i of the link centre of mass from joint i (Table 2)')
    inertia: float = declare(
        0.0, 'kg m^2', NONNEGATIVE,
        'link moment of inertia about z through its centre of mass (transverse: about y too); '
        '0 = the slender-rod formula m l^2/12 of the paper')
    dh_alpha: float = declare(0.0, 'rad', FINITE, 'DH twist alpha_i')
    dh_d: float = declare(0.0, 'm', FINITE, 'DH offset d_i')
    dh_theta_offset: float = declare(0.0, 'rad', FINITE, 'DH angle offset added to q_i')
    static_friction: float = declare(0.9, 'N m', NONNEGATIVE, 'static friction F_s (joint side)')
    coulomb_friction: float = declare(
        0.8, 'N m', NONNEGATIVE, 'Coulomb friction F_c (joint side), at most F_s')
    viscous_friction: float = declare(
        1.2, 'N m s/rad', NONNEGATIVE, 'viscous friction b (joint side)')
    torque_constant: float = declare(0.08, 'N m/A', POSITIVE, 'motor torque constant K_m')
    back_emf_constant: float = declare(
        0.287, 'V s/rad', POSITIVE, 'motor back-EMF constant K_e (per motor rad/s)')
    inductance: float = declare(0.0026, 'H', POSITIVE, 'armature inductance L_m')
    resistance: float = declare(1.2, 'ohm', POSITIVE, 'armature resistance R_m')
    rotor_inertia: float = declare(
        0.000025, 'kg m^2', NONNEGATIVE, 'rotor inertia I_m (motor side)')
    gear_ratio: float = declare(19.0, '1', POSITIVE, 'gear ratio K_g = motor speed / joint speed')
    position_min: float = declare(-math.pi, 'rad', FINITE, 'lower hard stop of q_i')
    position_max: float = declare(math.pi, 'rad', FINITE, 'upper hard stop of q_i')
    initial_position: float = declare(
        0.0, 'rad', FINITE, 'q_i at start and after reset (applies at the next reset)')
    initial_velocity: float = declare(
        0.0, 'rad/s', FINITE, 'dq_i/dt at start and after reset (applies at the next reset)')

    def __post_init__(self) -> None:
        schema.validate(self)
        _require(self.com_distance <= self.length, 'com_distance', self.com_distance,
                 f'must lie within the link, 0 <= com_distance <= length = {self.length}')
        _require(self.coulomb_friction <= self.static_friction, 'coulomb_friction',
                 self.coulomb_friction,
                 f'must not exceed static_friction = {self.static_friction}')
        _require(self.position_min < self.position_max, 'position_min', self.position_min,
                 f'must be below position_max = {self.position_max}')

    @property
    def link_inertia(self) -> float:
        """The link's transverse inertia about its centre of mass: ``inertia``, or the rod's."""
        return self.inertia if self.inertia > 0.0 else rod_inertia(self.mass, self.length)


def rod_inertia(mass: float, length: float) -> float:
    """Return ``m l^2 / 12``, the paper's slender-rod inertia about the centre of mass.

    Evaluated in the order the fast-math kernels used when they computed it in every rate
    evaluation, ``(m / 12) (l l)``, so that packing it once changed no result by a bit.
    """
    return (mass * (1.0 / 12.0)) * (length * length)


# Table 2 columns that differ between joints, and human ranges of motion (docs/model.md).
_DEFAULT_JOINTS: Final = (
    JointParams(mass=3.2, length=0.4, com_distance=0.2,
                position_min=math.radians(-110.0), position_max=math.radians(30.0),
                initial_position=-math.pi / 2),
    JointParams(mass=3.1, length=0.48, com_distance=0.24,
                position_min=math.radians(-135.0), position_max=math.radians(5.0)),
    JointParams(mass=0.25, length=0.33, com_distance=0.165,
                position_min=math.radians(40.0), position_max=math.radians(110.0),
                initial_position=math.pi / 2),
)


@dataclass(frozen=True)
class PlantParams:
    """The whole plant: three joints (hip, knee, ankle) and the plant-wide values."""

    hip: JointParams = _DEFAULT_JOINTS[0]
    knee: JointParams = _DEFAULT_JOINTS[1]
    ankle: JointParams = _DEFAULT_JOINTS[2]
    gravity: tuple[float, float, float] = declare(
        (0.0, -9.81, 0.0), 'm/s^2', FINITE, 'gravity vector in the base frame (paper frames: '
        'y up)')
    supply_voltage: float = declare(
        24.0, 'V', POSITIVE, 'motor supply voltage; commands are clamped to +-supply_voltage')
    limits_enabled: bool = declare(True, '', schema.ANY,
                                   'enforce position_min/position_max hard stops')
    # Derived by the patient layer, not a flat ROS parameter (to_flat/from_flat skip it).
    passive: PassiveMoments = DISABLED

    def __post_init__(self) -> None:
        for name in JOINT_NAMES:
            if not isinstance(getattr(self, name), JointParams):
                raise ParameterError(name, getattr(self, name), 'must be a JointParams')
        if not isinstance(self.passive, PassiveMoments):
            raise ParameterError('passive', self.passive, 'must be a PassiveMoments')
        schema.validate(self)
        if self.limits_enabled:
            for name, joint in zip(JOINT_NAMES, self.joints, strict=True):
                _require(joint.position_min <= joint.initial_position <= joint.position_max,
                         f'{name}.initial_position', joint.initial_position,
                         f'must lie within [{joint.position_min}, {joint.position_max}] '
                         'while limits_enabled is true')

    @property
    def joints(self) -> tuple[JointParams, JointParams, JointParams]:
        """The joints in chain order hip, knee, ankle."""
        return (self.hip, self.knee, self.ankle)


JOINT_FIELDS: Final = tuple(f.name for f in dataclasses.fields(JointParams))


def flat_defaults() -> dict[str, Any]:
    """Return the default parameters under their flat ROS names."""
    return to_flat(PlantParams())


def to_flat(params: PlantParams) -> dict[str, Any]:
    """Return ``params`` as ``{'hip.mass': 3.2, ..., 'gravity': [...], ...}``."""
    return schema.to_flat(params)


def from_flat(values: Mapping[str, Any], base: PlantParams | None = None) -> PlantParams:
    """Build parameters from flat ROS names, starting from ``base`` (default: Table 2).

    Names this model does not know are ignored (a params file also holds node settings).

    :raises ParameterError: if a value has the wrong type or breaks a rule.
    """
    return schema.from_flat(values, base or PlantParams())


@functools.cache  # a constant: every load asks it once per name
def known_names() -> frozenset[str]:
    """Return every flat parameter name of the plant model."""
    return schema.flat_names(PlantParams())
