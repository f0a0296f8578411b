"""The patient's parameters, their flat ROS names, and the plant they make.

Every field of :class:`PatientParams` is declared once (:func:`llrr_sim.schema.declare`)
with its whole flat name (``patient.height``, ``patient.spasticity.knee_extensors``, ...),
unit, description and valid range: the single source for validation, for the plant node's
parameters and for params files, all through :mod:`llrr_sim.schema` as for any settings
class. :func:`apply` straps the patient into the robot; :func:`effective_plant` does both
steps for flat values: values in, the plant the simulator integrates out.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Final

from llrr_sim import schema
from llrr_sim.model.params import JointParams, PlantParams
from llrr_sim.model.params import from_flat as plant_from_flat
from llrr_sim.model.passive import MAX_TERMS, PassiveMoments
from llrr_sim.patient.anthropometry import SEXES, Segment, body_segments
from llrr_sim.patient.elastic import paper_terms
from llrr_sim.patient.spasticity import GROUP_NAMES, MAS_GRADES, MUSCLE_GROUPS, reflex
from llrr_sim.schema import ParameterError, declare, within

PREFIX: Final = 'patient.'
_GRADE: Final = schema.one_of(MAS_GRADES, 'a MAS grade: 0, 1, 1.5 (1+), 2, 3 or 4')


def _number(name: str, default: float, unit: str, low: float, high: float, description: str,
            zero_allowed: bool = False) -> Any:
    return declare(default, unit, within(low, high, unit, zero_allowed=zero_allowed),
                   description, name=PREFIX + name)


def _grade(group: str) -> Any:
    return declare(0.0, 'MAS', _GRADE, f'Modified Ashworth Scale grade of the '
                   f'{group.replace("_", " ")} (0, 1, 1.5 for 1+, 2, 3, 4)',
                   name=f'{PREFIX}spasticity.{group}')


@dataclass(frozen=True)
class PatientParams:
    """A patient strapped into the robot: body size, measured lengths, damping, spasticity.

    Defaults: a 50th-percentile man (Hybrid III 50th male, 1.75 m, 78 kg), no spasticity,
    switched off.
    """

    enabled: bool = declare(
        False, '', schema.ANY,
        'strap the patient into the robot (false: the empty robot, bit for bit)',
        name=PREFIX + 'enabled')
    body_mass: float = _number('body_mass', 78.0, 'kg', 30.0, 200.0, 'body mass')
    height: float = _number('height', 1.75, 'm', 1.2, 2.2, 'body height (stature)')
    sex: str = declare('male', '', schema.one_of(SEXES),
                       'female or male: selects the column of the anthropometric table',
                       name=PREFIX + 'sex')
    thigh_length: float = _number(
        'thigh_length', 0.0, 'm', 0.25, 0.65,
        'measured hip-to-knee joint centre distance (0 = from height)', zero_allowed=True)
    shank_length: float = _number(
        'shank_length', 0.0, 'm', 0.25, 0.65,
        'measured knee-to-ankle joint centre distance (0 = from height)', zero_allowed=True)
    hip_damping: float = _number('damping.hip', 0.5, 'N m s/rad', 0.0, 20.0,
                                 'viscous damping of the relaxed hip')
    knee_damping: float = _number('damping.knee', 0.5, 'N m s/rad', 0.0, 20.0,
                                  'viscous damping of the relaxed knee')
    ankle_damping: float = _number('damping.ankle', 0.5, 'N m s/rad', 0.0, 20.0,
                                   'viscous damping of the relaxed ankle')
    hip_extensors: float = _grade('hip_extensors')
    hip_flexors: float = _grade('hip_flexors')
    knee_flexors: float = _grade('knee_flexors')
    knee_extensors: float = _grade('knee_extensors')
    ankle_plantarflexors: float = _grade('ankle_plantarflexors')
    ankle_dorsiflexors: float = _grade('ankle_dorsiflexors')
    gain_per_level: float = _number(
        'spasticity.gain_per_level', 1.5, 'N m s/rad', 0.0, 50.0,
        'stretch-reflex gain per MAS grade')
    threshold_speed: float = _number(
        'spasticity.threshold_speed', 1.0, 'rad/s', 0.01, 20.0,
        'stretch speed above which a MAS 1 muscle group resists (grade g: this / g)')

    def __post_init__(self) -> None:
        schema.validate(self)

    @property
    def damping(self) -> tuple[float, float, float]:
        """Joint damping hip, knee, ankle [N m s/rad]."""
        return (self.hip_damping, self.knee_damping, self.ankle_damping)

    def grade(self, group: str) -> float:
        """Return the MAS grade of muscle group ``group`` (see :data:`GROUP_NAMES`)."""
        value: float = getattr(self, group)
        return value


@functools.cache  # a constant: every load asks it once per name
def known_names() -> frozenset[str]:
    """Return every flat parameter name of the patient layer."""
    return schema.flat_names(PatientParams())


def to_flat(patient: PatientParams) -> dict[str, Any]:
    """Return ``patient`` under its flat names."""
    return schema.to_flat(patient)


def from_flat(values: Mapping[str, Any], base: PatientParams | None = None) -> PatientParams:
    """Build the patient from flat names (others are ignored), starting from ``base``.

    :raises ParameterError: naming the first value that breaks its rule.
    """
    return schema.from_flat(values, base or PatientParams())


def adjusted_link(joint: JointParams, length: float) -> JointParams:
    """Return the robot link set to ``length`` (the paper's thigh/shank adjustment).

    The link keeps its mass; its centre of mass keeps its fraction of the length and its
    inertia scales with the length squared, as a rod's does.
    """
    ratio = length / joint.length
    return dataclasses.replace(joint, length=length, com_distance=joint.com_distance * ratio,
                               inertia=joint.link_inertia * ratio ** 2)


def composite_link(joint: JointParams, segment: Segment) -> JointParams:
    """Return the link carrying ``segment``: one rigid body by the parallel-axis theorem.

    Mass and first moment add; the inertia about the common centre of mass is each body's
    own inertia plus its mass times the squared distance of its centre of mass from the
    common one. Both centres of mass lie on the link's axis.
    """
    mass = joint.mass + segment.mass
    com = (joint.mass * joint.com_distance + segment.mass * segment.com_distance) / mass
    inertia = (joint.link_inertia + joint.mass * (joint.com_distance - com) ** 2
               + segment.inertia + segment.mass * (segment.com_distance - com) ** 2)
    return dataclasses.replace(joint, mass=mass, com_distance=com, inertia=inertia)


def _table(rows: list[list[Any]]) -> Any:
    return tuple(tuple(row) for row in rows)


def passive_moments(patient: PatientParams) -> PassiveMoments:
    """Return the model's passive-moment coefficients for ``patient`` (enabled)."""
    scale, exponent_offset, exponent_gain, offset = [], [], [], []
    for joint in range(3):
        terms, constant = paper_terms(joint)
        padding = MAX_TERMS - len(terms)
        scale.append([t.scale for t in terms] + [0.0] * padding)
        exponent_offset.append([t.exponent_offset for t in terms] + [0.0] * padding)
        exponent_gain.append([t.exponent_gain for t in terms] + [(0.0, 0.0, 0.0)] * padding)
        offset.append(constant)
    reflexes = [[reflex(patient.grade(group), patient.gain_per_level, patient.threshold_speed)
                 for group in pair] for pair in MUSCLE_GROUPS]
    return PassiveMoments(
        offset=(offset[0], offset[1], offset[2]), scale=_table(scale),
        exponent_offset=_table(exponent_offset), exponent_gain=_table(exponent_gain),
        damping=patient.damping,
        spastic_gain=_table([[r.gain for r in pair] for pair in reflexes]),
        spastic_threshold=_table([[r.threshold for r in pair] for pair in reflexes]),
        enabled=True)


def apply(plant: PlantParams, patient: PatientParams) -> PlantParams:
    """Return the plant with ``patient`` strapped in (``plant`` itself when disabled).

    The thigh and shank links take the patient's lengths; each link becomes the composite of
    the robot link and its segment; the passive moments are switched on.

    :raises ParameterError: if the hard stops are off (the leg's range of motion is where
        the passive moments are valid; outside it their exponentials explode).
    """
    if not patient.enabled:
        return plant
    if not plant.limits_enabled:
        raise ParameterError('limits_enabled', False,
                             'must be true while patient.enabled is true (the leg has a range '
                             'of motion)')
    thigh, shank, foot = body_segments(patient)
    hip = composite_link(adjusted_link(plant.hip, thigh.length), thigh)
    knee = composite_link(adjusted_link(plant.knee, shank.length), shank)
    ankle = composite_link(plant.ankle, foot)
    return dataclasses.replace(plant, hip=hip, knee=knee, ankle=ankle,
                               passive=passive_moments(patient))


def effective_plant(values: Mapping[str, Any], base: PlantParams | None = None) -> PlantParams:
    """Return the plant that flat parameter ``values`` describe, patient included.

    Plant names (``hip.mass``, ...) and patient names (``patient.*``) may be mixed with others,
    which are ignored.

    :raises ParameterError: naming the first value that breaks its rule.
    """
    return apply(plant_from_flat(values, base), from_flat(values))


__all__ = ['GROUP_NAMES', 'PatientParams', 'apply', 'body_segments',
           'composite_link', 'effective_plant', 'from_flat', 'known_names',
           'passive_moments', 'to_flat']
