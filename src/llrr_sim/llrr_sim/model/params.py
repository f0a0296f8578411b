"""Typed, validated plant parameters and their flat ROS parameter names.

Every value of the model is a field of :class:`JointParams` or :class:`PlantParams`. The
field metadata (unit, rule, description) is the single source of truth for validation, for
the ROS parameter descriptors of the plant node and for the names read from params files:
``<joint>.<field>`` for joint fields (``hip.mass``), ``<field>`` for plant-wide ones
(``gravity``).  Defaults are Table 2 of the paper; the joint limits are human ranges of
motion expressed in the paper's angle convention (see ``docs/model.md``).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Final

from llrr_sim.model.errors import ParameterError
from llrr_sim.model.passive import DISABLED, PassiveMoments

JOINT_NAMES: Final = ('hip', 'knee', 'ankle')

POSITIVE: Final = 'positive'
NONNEGATIVE: Final = 'nonnegative'
FINITE: Final = 'finite'


def _as_float(name: str, value: Any) -> float:
    # bool is an int subclass; a switch is never a number.
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(name, value, 'must be a number')
    return float(value)


def _check_number(name: str, value: Any, rule: str) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(name, value, 'must be a number')
    if not math.isfinite(value):
        raise ParameterError(name, value, 'must be finite')
    if rule == POSITIVE and not value > 0.0:
        raise ParameterError(name, value, 'must be > 0')
    if rule == NONNEGATIVE and not value >= 0.0:
        raise ParameterError(name, value, 'must be >= 0')


def _require(condition: bool, name: str, value: Any, rule: str) -> None:
    if not condition:
        raise ParameterError(name, value, rule)


def _spec(default: float, unit: str, rule: str, description: str) -> Any:
    metadata = {'unit': unit, 'rule': rule, 'description': description}
    return field(default=default, metadata=metadata)


@dataclass(frozen=True)
class JointParams:
    """One joint: its link, DH row, friction, DC motor with gearbox, limits.

    The link is a slender body along its x axis: mass, centre of mass on the axis and a
    transverse moment of inertia :attr:`link_inertia` (the paper's rod ``m l^2/12`` unless
    ``inertia`` is set).
    """

    mass: float = _spec(3.2, 'kg', POSITIVE, 'link mass m_i')
    length: float = _spec(0.4, 'm', POSITIVE, 'link length L_i, also the DH a_i')
    com_distance: float = _spec(
        0.2, 'm', NONNEGATIVE, 'distance a_i of the link centre of mass from joint i (Table 2)')
    inertia: float = _spec(
        0.0, 'kg m^2', NONNEGATIVE,
        'link moment of inertia about z through its centre of mass (transverse: about y too); '
        '0 = the slender-rod formula m l^2/12 of the paper')
    dh_alpha: float = _spec(0.0, 'rad', FINITE, 'DH twist alpha_i')
    dh_d: float = _spec(0.0, 'm', FINITE, 'DH offset d_i')
    dh_theta_offset: float = _spec(0.0, 'rad', FINITE, 'DH angle offset added to q_i')
    static_friction: float = _spec(0.9, 'N m', NONNEGATIVE, 'static friction F_s (joint side)')
    coulomb_friction: float = _spec(
        0.8, 'N m', NONNEGATIVE, 'Coulomb friction F_c (joint side), at most F_s')
    viscous_friction: float = _spec(
        1.2, 'N m s/rad', NONNEGATIVE, 'viscous friction b (joint side)')
    torque_constant: float = _spec(0.08, 'N m/A', POSITIVE, 'motor torque constant K_m')
    back_emf_constant: float = _spec(
        0.287, 'V s/rad', POSITIVE, 'motor back-EMF constant K_e (per motor rad/s)')
    inductance: float = _spec(0.0026, 'H', POSITIVE, 'armature inductance L_m')
    resistance: float = _spec(1.2, 'ohm', POSITIVE, 'armature resistance R_m')
    rotor_inertia: float = _spec(
        0.000025, 'kg m^2', NONNEGATIVE, 'rotor inertia I_m (motor side)')
    gear_ratio: float = _spec(19.0, '1', POSITIVE, 'gear ratio K_g = motor speed / joint speed')
    position_min: float = _spec(-math.pi, 'rad', FINITE, 'lower hard stop of q_i')
    position_max: float = _spec(math.pi, 'rad', FINITE, 'upper hard stop of q_i')
    initial_position: float = _spec(0.0, 'rad', FINITE, 'q_i at start and after reset')
    initial_velocity: float = _spec(0.0, 'rad/s', FINITE, 'dq_i/dt at start and after reset')

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            _check_number(f.name, getattr(self, f.name), f.metadata['rule'])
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
    gravity: tuple[float, float, float] = field(
        default=(0.0, -9.81, 0.0),
        metadata={'unit': 'm/s^2', 'rule': FINITE,
                  'description': 'gravity vector in the base frame (paper frames: y up)'})
    supply_voltage: float = _spec(
        24.0, 'V', POSITIVE, 'motor supply voltage; commands are clamped to +-supply_voltage')
    limits_enabled: bool = field(
        default=True, metadata={'unit': '', 'rule': 'bool',
                                'description': 'enforce position_min/position_max hard stops'})
    # Derived by the patient layer, not a flat ROS parameter (to_flat/from_flat skip it).
    passive: PassiveMoments = DISABLED

    def __post_init__(self) -> None:
        for name in JOINT_NAMES:
            if not isinstance(getattr(self, name), JointParams):
                raise ParameterError(name, getattr(self, name), 'must be a JointParams')
        if len(self.gravity) != 3:
            raise ParameterError('gravity', self.gravity, 'must have exactly 3 components')
        for value in self.gravity:
            _check_number('gravity', value, FINITE)
        _check_number('supply_voltage', self.supply_voltage, POSITIVE)
        if not isinstance(self.passive, PassiveMoments):
            raise ParameterError('passive', self.passive, 'must be a PassiveMoments')
        if not isinstance(self.limits_enabled, bool):
            raise ParameterError('limits_enabled', self.limits_enabled, 'must be a boolean')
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
    flat: dict[str, Any] = {}
    for name, joint in zip(JOINT_NAMES, params.joints, strict=True):
        for key in JOINT_FIELDS:
            flat[f'{name}.{key}'] = getattr(joint, key)
    flat['gravity'] = list(params.gravity)
    flat['supply_voltage'] = params.supply_voltage
    flat['limits_enabled'] = params.limits_enabled
    return flat


def from_flat(values: Mapping[str, Any], base: PlantParams | None = None) -> PlantParams:
    """Build parameters from flat ROS names, starting from ``base`` (default: Table 2).

    Names this model does not know are ignored (a params file also holds node settings);
    use :func:`unknown_names` to report them.

    :raises ParameterError: if a value has the wrong type or breaks a rule.
    """
    base = base or PlantParams()
    joints = []
    for name, joint in zip(JOINT_NAMES, base.joints, strict=True):
        changes = {key: _as_float(f'{name}.{key}', values[f'{name}.{key}'])
                   for key in JOINT_FIELDS if f'{name}.{key}' in values}
        joints.append(_replace(joint, name, changes))
    plant: dict[str, Any] = dict(zip(JOINT_NAMES, joints, strict=True))
    if 'gravity' in values:
        gravity = values['gravity']
        if isinstance(gravity, (str, bytes)) or not hasattr(gravity, '__len__'):
            raise ParameterError('gravity', gravity, 'must be a list of 3 numbers')
        plant['gravity'] = tuple(_as_float('gravity', v) for v in gravity)
    if 'supply_voltage' in values:
        plant['supply_voltage'] = _as_float('supply_voltage', values['supply_voltage'])
    if 'limits_enabled' in values:
        plant['limits_enabled'] = values['limits_enabled']
    return dataclasses.replace(base, **plant)


@functools.cache  # a constant: every load asks it once per name
def known_names() -> frozenset[str]:
    """Return every flat parameter name of the plant model."""
    return frozenset(to_flat(PlantParams()))


def unknown_names(values: Mapping[str, Any]) -> list[str]:
    """Return the names in ``values`` that are not plant parameters."""
    return sorted(set(values) - known_names())


def _replace(joint: JointParams, name: str, changes: dict[str, float]) -> JointParams:
    try:
        return dataclasses.replace(joint, **changes)
    except ParameterError as error:
        raise ParameterError(f'{name}.{error.name}', error.value, error.rule) from None
