"""Thigh, shank and foot of a patient from body mass, height and sex (de Leva 1996).

Source: P. de Leva, "Adjustments to Zatsiorsky-Seluyanov's segment inertia parameters",
J. Biomech. 29(9):1223-1230, 1996, Table 4 (adjusted Zatsiorsky-Seluyanov, joint-centre
endpoints). Segment masses are fractions of body mass; centre-of-mass positions and radii of
gyration are fractions of the segment length; lengths are the table's mean lengths of its
reference subjects, scaled by the patient's height over theirs (stature 1.735 m female,
1.741 m male). The radius of gyration used is the table's "transverse" column, the axis of
flexion/extension (normal to the sagittal plane). Each value is documented, with its
cross-check, in ``docs/patient.md``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final, Protocol

SEXES: Final = ('female', 'male')


@dataclass(frozen=True)
class SegmentRow:
    """One row of de Leva's Table 4 for one sex.

    :ivar endpoints: proximal and distal landmarks the fractions refer to.
    :ivar length: mean segment length of the reference subjects [m].
    :ivar mass_fraction: segment mass over body mass.
    :ivar com_fraction: centre of mass from the proximal endpoint over the length.
    :ivar gyration_fraction: transverse radius of gyration about the centre of mass over the
        length.
    """

    endpoints: tuple[str, str]
    length: float
    mass_fraction: float
    com_fraction: float
    gyration_fraction: float


#: de Leva's reference statures [m].
REFERENCE_STATURE: Final = {'female': 1.735, 'male': 1.741}

#: Table 4 rows for the three segments the robot carries. The shank is the knee joint centre
#: to ankle joint centre variant (KJC-AJC), the robot's shank link between its two axes.
TABLE: Final = {
    'female': {
        'thigh': SegmentRow(('HJC', 'KJC'), 0.3685, 0.1478, 0.3612, 0.364),
        'shank': SegmentRow(('KJC', 'AJC'), 0.4386, 0.0481, 0.4352, 0.263),
        'foot': SegmentRow(('HEEL', 'TTIP'), 0.2283, 0.0129, 0.4014, 0.279),
    },
    'male': {
        'thigh': SegmentRow(('HJC', 'KJC'), 0.4222, 0.1416, 0.4095, 0.329),
        'shank': SegmentRow(('KJC', 'AJC'), 0.4403, 0.0433, 0.4395, 0.246),
        'foot': SegmentRow(('HEEL', 'TTIP'), 0.2581, 0.0137, 0.4415, 0.245),
    },
}

#: The ankle axis over the heel-toe line, as a fraction of the foot length from the heel.
#: Not in de Leva's table: an assumption (the malleoli lie about a quarter of the foot length
#: in front of the heel), used only to place the foot's centre of mass relative to the ankle.
ANKLE_FROM_HEEL: Final = 0.25

SEGMENT_NAMES: Final = ('thigh', 'shank', 'foot')


@dataclass(frozen=True)
class Segment:
    """A body segment in the frame of the robot link it is strapped to.

    :ivar name: ``thigh``, ``shank`` or ``foot``.
    :ivar mass: [kg].
    :ivar length: proximal to distal endpoint [m].
    :ivar com_distance: centre of mass from the link's joint axis, along the link [m].
    :ivar inertia: moment of inertia about the flexion axis through the centre of mass
        [kg m^2].
    """

    name: str
    mass: float
    length: float
    com_distance: float
    inertia: float


def scaled_length(sex: str, segment: str, height: float) -> float:
    """Return the segment length of a patient of ``height`` [m] by de Leva's proportions."""
    return TABLE[sex][segment].length * height / REFERENCE_STATURE[sex]


class Body(Protocol):
    """What a patient's segments follow from (:class:`~llrr_sim.patient.params.PatientParams`).

    A measured length of 0 means "not measured": the segment then scales with height.
    """

    @property
    def body_mass(self) -> float:
        """[kg]."""

    @property
    def height(self) -> float:
        """Stature [m]."""

    @property
    def sex(self) -> str:
        """One of :data:`SEXES`."""

    @property
    def thigh_length(self) -> float:
        """Measured hip-to-knee joint centre distance [m], or 0."""

    @property
    def shank_length(self) -> float:
        """Measured knee-to-ankle joint centre distance [m], or 0."""


def body_segments(body: Body) -> tuple[Segment, Segment, Segment]:
    """Return the thigh, shank and foot of a patient.

    Lengths scale with height unless measured lengths are given; masses scale with body mass.
    Thigh and shank have their proximal endpoint on the robot's joint axis (hip, knee). The
    foot's centre of mass is measured from the ankle axis along the heel-toe line
    (:data:`ANKLE_FROM_HEEL`); its small offset below that line is neglected.

    :raises KeyError: for an unknown ``sex`` (:class:`PatientParams` validates it first).
    """
    measured = {'thigh': body.thigh_length, 'shank': body.shank_length, 'foot': 0.0}
    result = []
    for name in SEGMENT_NAMES:
        row = TABLE[body.sex][name]
        length = measured[name] or scaled_length(body.sex, name, body.height)
        mass = row.mass_fraction * body.body_mass
        com_from_proximal = row.com_fraction
        if name == 'foot':
            com_from_proximal -= ANKLE_FROM_HEEL
        result.append(Segment(name=name, mass=mass, length=length,
                              com_distance=com_from_proximal * length,
                              inertia=mass * (row.gyration_fraction * length) ** 2))
    return result[0], result[1], result[2]
