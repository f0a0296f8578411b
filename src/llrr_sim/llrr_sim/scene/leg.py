"""The leg in the robot as one scene description: frames and coloured primitives.

Both pictures of the twin draw from :func:`build_scene`: the live 3D view (``llrr view``,
Foxglove's FrameTransforms and SceneUpdate) and the 2D side view (``llrr animate``), so they
show the same shapes in the same colours. Nothing here knows ROS or Foxglove.

Frames are the DH frames of eq. (2), from :func:`llrr_sim.model.kinematics.joint_frames`:
frame ``i`` (``hip_dh``, ``knee_dh``, ``ankle_dh``) has its origin ``o_i`` at the distal end
of link ``i`` (the knee, the ankle, the foot tip) and turns with it; ``paper_base`` is
frame 0 (y up, joint axes along z). Every frame is given relative to ``paper_base``, so its
translation is the forward kinematics itself. ``world`` is ROS-style (z up): the fixed
rotation of the URDF's ``base_to_paper``.

Link ``i`` is drawn in frame ``i`` from ``o_{i-1}`` to the origin; the patient's segment
lies along it as a body-coloured capsule, the robot's link is a thin grey bar beside it
(on the patient's left, +z, towards a viewer of the side view). The range of motion of
joint ``i`` is drawn in frame ``i-1`` around its origin, where joint ``i`` turns:
the hard stops as a red arc, the soft range (the safety monitor's) as a green one over it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

from llrr_sim.control.config import SafetyConfig
from llrr_sim.loader import is_control_name, known_values, load
from llrr_sim.model.kinematics import joint_frames, table_frames
from llrr_sim.model.packing import pack
from llrr_sim.model.params import JOINT_NAMES, PlantParams
from llrr_sim.patient.anthropometry import Segment
from llrr_sim.patient.params import body_segments, effective_plant
from llrr_sim.patient.params import from_flat as patient_from_flat

FloatArray = NDArray[np.float64]
#: Values per joint: an array, or Python floats (what a live source reads, no arrays).
Values = FloatArray | tuple[float, ...]
RGBA = tuple[float, float, float, float]

WORLD: Final = 'world'
BASE: Final = 'paper_base'
#: The frame of each link (DH frame i), in chain order.
LINK_FRAMES: Final = tuple(f'{joint}_dh' for joint in JOINT_NAMES)
#: Suffix of the ghost leg's frames (the controller's reference posture).
REFERENCE_SUFFIX: Final = '_reference'

SKIN: Final[RGBA] = (0.93, 0.74, 0.60, 1.0)
ROBOT: Final[RGBA] = (0.35, 0.38, 0.45, 1.0)
JOINT: Final[RGBA] = (0.15, 0.15, 0.18, 1.0)
GHOST: Final[RGBA] = (0.25, 0.55, 1.0, 0.35)
HARD_RANGE: Final[RGBA] = (0.85, 0.1, 0.1, 0.8)
SOFT_RANGE: Final[RGBA] = (0.1, 0.65, 0.2, 0.9)
FAULT: Final[RGBA] = (0.9, 0.05, 0.05, 1.0)
SAFE: Final[RGBA] = (0.1, 0.55, 0.2, 1.0)
TORQUE: Final[RGBA] = (0.6, 0.1, 0.75, 1.0)
#: The foot tip's marker: a colour used by nothing else, so a test can find it in a frame.
FOOT_MARKER: Final[RGBA] = (1.0, 0.0, 1.0, 1.0)

#: Tissue density giving a segment's radius from its mass and length (a cylinder).
TISSUE_DENSITY: Final = 1050.0
ROBOT_LINK_RADIUS: Final = 0.01
JOINT_RADIUS: Final = 0.03
#: Radius of the range-of-motion arcs at hip, knee and ankle, m.
ARC_RADII: Final = (0.16, 0.13, 0.10)
ARC_POINTS: Final = 48
#: An external torque's arrow sweeps this angle per N m (at most :data:`MAX_SWEEP`).
SWEEP_PER_NM: Final = math.radians(12.0)
MAX_SWEEP: Final = math.radians(300.0)
#: Torques smaller than this (N m) draw no arrow.
TORQUE_THRESHOLD: Final = 0.05
#: Where the safety text stands in the base frame (above and behind the hip), m.
SAFETY_TEXT_POSITION: Final = np.array((-0.55, 0.25, 0.0))
#: Without a patient the leg is the robot only: its links, thicker.
BARE_LINK_RADIUS: Final = 0.03


@dataclass(frozen=True)
class Leg:
    """What the picture needs of the parameters: the plant, the patient's segments, ranges.

    ``plant`` is the plant the simulator integrates (the patient's lengths included);
    ``segments`` the thigh, shank and foot (``None``: no patient strapped in); ``soft_range``
    (3, 2) the safety monitor's range of motion, rad.
    """

    plant: PlantParams
    segments: tuple[Segment, Segment, Segment] | None
    soft_range: FloatArray

    @cached_property
    def joint_table(self) -> FloatArray:
        """The plant's packed joint table, once (a live view draws it 60 times a second)."""
        return pack(self.plant)[0]


def leg_from_values(values: Mapping[str, Any], safety: SafetyConfig | None = None) -> Leg:
    """Return the leg that flat parameter ``values`` describe (the plant node's names).

    The one place the picture builds its plant: the same :func:`effective_plant` the plant
    node and ``llrr-exercise`` integrate, so a patient's lengths are the simulated ones.

    :raises llrr_sim.model.errors.ParameterError: for an invalid value.
    """
    plant = effective_plant(values)
    patient = patient_from_flat(values)
    margin = (safety or SafetyConfig()).rom_margin
    soft = np.array([(j.position_min + margin, j.position_max - margin) for j in plant.joints])
    return Leg(plant, body_segments(patient) if patient.enabled else None, soft)


def load_leg(params_files: Iterable[str | Path], overrides: Sequence[tuple[str, Any]] = ()
             ) -> Leg:
    """Return the leg of params files and ``--set`` pairs, as the loader reads them.

    The loader checks every value and name (one error style with the tools); the plant side's
    flat values then go to :func:`leg_from_values`, the safety limits to the soft range.

    :raises llrr_sim.loader.LOAD_ERRORS: for an unreadable file, an invalid value or name.
    """
    files = list(params_files)
    settings = load(files, overrides)
    values = {name: value for name, value in (*known_values(files), *overrides)
              if not is_control_name(name)}
    return leg_from_values(values, settings.control.safety)


@dataclass(frozen=True)
class SafetyState:
    """The safety monitor's state: ``fault`` (or ``None``: all well) and its joint."""

    fault: str | None = None
    joint: str | None = None

    @property
    def text(self) -> str:
        """One line for the picture."""
        if self.fault is None:
            return 'safety: ok'
        return f'FAULT: {self.fault}' + (f' ({self.joint})' if self.joint else '')


@dataclass(frozen=True)
class Posture:
    """One moment to draw: joint angles (3,), and what goes with them when known.

    ``safety`` is ``None`` where no safety monitor runs (a plant driven open loop): no text.
    """

    position: Values
    reference: Values | None = None
    torque: Values | None = None
    safety: SafetyState | None = None


@dataclass(frozen=True)
class Frame:
    """A frame: ``matrix`` (4, 4) maps its coordinates to ``parent``'s."""

    name: str
    parent: str
    matrix: FloatArray


@dataclass(frozen=True)
class Capsule:
    """A rod from ``start`` to ``end`` (3,) of ``radius``: a link or a body segment."""

    start: FloatArray
    end: FloatArray
    radius: float
    colour: RGBA


@dataclass(frozen=True)
class Ball:
    """A sphere: a joint, or the foot tip's marker."""

    centre: FloatArray
    radius: float
    colour: RGBA


@dataclass(frozen=True)
class Polyline:
    """A line through ``points`` (N, 3): a range-of-motion arc, a torque arrow."""

    points: FloatArray
    width: float
    colour: RGBA


@dataclass(frozen=True)
class Label:
    """Text at ``position`` (3,), ``size`` m high, starting there or ``centred`` on it."""

    position: FloatArray
    text: str
    size: float
    colour: RGBA
    centred: bool = False


Shape = Capsule | Ball | Polyline | Label


@dataclass(frozen=True)
class Entity:
    """Shapes that move together, in the coordinates of ``frame``."""

    name: str
    frame: str
    shapes: tuple[Shape, ...]


@dataclass(frozen=True)
class Scene:
    """Frames and entities of one moment: ``paper_base`` in ``world``, the rest in it."""

    frames: tuple[Frame, ...]
    entities: tuple[Entity, ...]

    def frame(self, name: str) -> FloatArray:
        """Return the matrix (4, 4) from frame ``name`` to ``paper_base``."""
        if name == BASE:
            return np.eye(4)
        return next(f.matrix for f in self.frames if f.name == name)


def world_from_base() -> FloatArray:
    """Return the fixed transform paper frame (y up) -> ROS world (z up): Rx(pi/2).

    One read-only array: a live view sends it with every update, and building it anew cost
    as much as the chain's frames.
    """
    return _WORLD_FROM_BASE


def _rotation_about_x() -> FloatArray:
    matrix = np.eye(4)
    matrix[1:3, 1:3] = ((0.0, -1.0), (1.0, 0.0))
    matrix.setflags(write=False)
    return matrix


_WORLD_FROM_BASE: Final = _rotation_about_x()


def segment_radius(segment: Segment) -> float:
    """Return the radius of a cylinder of tissue with the segment's mass and length."""
    return math.sqrt(segment.mass / (TISSUE_DENSITY * math.pi * segment.length))


def build_scene(leg: Leg, posture: Posture) -> Scene:
    """Return the scene of ``leg`` at ``posture``: the leg, its ghost, arcs, arrows, text."""
    return Scene(scene_frames(leg, posture), scene_entities(leg, posture))


def scene_frames(leg: Leg, posture: Posture) -> tuple[Frame, ...]:
    """Return the frames at ``posture``: world, each link's, and the ghost's if referenced."""
    frames = [Frame(BASE, WORLD, world_from_base()),
              *_link_frames(table_frames(leg.joint_table, posture.position), '')]
    if posture.reference is not None:
        frames += _link_frames(table_frames(leg.joint_table, posture.reference),
                               REFERENCE_SUFFIX)
    return tuple(frames)


def scene_entities(leg: Leg, posture: Posture) -> tuple[Entity, ...]:
    """Return the entities of ``posture``, each in its frame.

    They do not depend on the joint angles (every shape moves with its frame): a live view
    sends them again only when :func:`entities_key` changes.
    """
    faulty = posture.safety.joint if posture.safety and posture.safety.fault else None
    entities = [_base_entity(posture.safety), *_leg_entities(leg, '', faulty),
                *_range_entities(leg)]
    if posture.reference is not None:
        entities += _leg_entities(leg, REFERENCE_SUFFIX, None)
    if posture.torque is not None:
        entities += _torque_entities(leg, posture.torque)
    return tuple(entities)


def entities_key(posture: Posture) -> tuple[Any, ...]:
    """Return what :func:`scene_entities` depends on besides the leg, to compare updates.

    Torques count to 0.1 N m (their label's digits).
    """
    torque = None if posture.torque is None else tuple(
        round(float(value), 1) for value in posture.torque)
    return (posture.safety, posture.reference is not None, torque)


def _link_frames(frames: FloatArray, suffix: str) -> list[Frame]:
    return [Frame(name + suffix, BASE, frames[i + 1]) for i, name in enumerate(LINK_FRAMES)]


def _parent_frame(i: int, suffix: str = '') -> str:
    return BASE if i == 0 else LINK_FRAMES[i - 1] + suffix


def _base_entity(safety: SafetyState | None) -> Entity:
    shapes: list[Shape] = [
        Capsule(np.array((-0.12, 0.12, 0.0)), np.zeros(3), 2 * ROBOT_LINK_RADIUS, ROBOT),
        Ball(np.zeros(3), JOINT_RADIUS, JOINT)]
    if safety is not None:
        shapes.append(Label(SAFETY_TEXT_POSITION, safety.text, 0.06,
                            SAFE if safety.fault is None else FAULT))
    return Entity('base', BASE, tuple(shapes))


def joint_in_link_frame(leg: Leg, i: int) -> FloatArray:
    """Return joint ``i`` (at ``o_{i-1}``) in link ``i``'s frame: fixed, whatever the angles."""
    frames = joint_frames(leg.plant, np.zeros(len(JOINT_NAMES)))
    return np.asarray(np.linalg.solve(frames[i + 1], np.append(frames[i][:3, 3], 1.0))[:3],
                      dtype=np.float64)


def _leg_entities(leg: Leg, suffix: str, faulty: str | None) -> list[Entity]:
    """Per link: the body segment, the robot link beside it, the next joint (or the tip)."""
    ghost = bool(suffix)
    entities = []
    for i, joint in enumerate(JOINT_NAMES):
        start, end = joint_in_link_frame(leg, i), np.zeros(3)
        shapes: list[Shape] = []
        if leg.segments is not None:
            segment = leg.segments[i]
            direction = (end - start) / np.linalg.norm(end - start)
            colour = FAULT if joint == faulty else (GHOST if ghost else SKIN)
            shapes.append(Capsule(start, start + segment.length * direction,
                                  segment_radius(segment), colour))
            if not ghost:
                side = np.array((0.0, 0.0, segment_radius(segment) + ROBOT_LINK_RADIUS))
                shapes.append(Capsule(start + side, end + side, ROBOT_LINK_RADIUS, ROBOT))
        else:
            colour = FAULT if joint == faulty else (GHOST if ghost else ROBOT)
            shapes.append(Capsule(start, end, BARE_LINK_RADIUS, colour))
        if not ghost:
            tip = i == len(JOINT_NAMES) - 1
            shapes.append(Ball(end, 0.6 * JOINT_RADIUS if tip else JOINT_RADIUS,
                               FOOT_MARKER if tip else JOINT))
        entities.append(Entity(f'{joint}_link{suffix}', LINK_FRAMES[i] + suffix, tuple(shapes)))
    return entities


def arc(radius: float, low: float, high: float, points: int = ARC_POINTS) -> FloatArray:
    """Return ``points`` points (N, 3) of a circular arc about z from angle low to high."""
    angles = np.linspace(low, high, points)
    return np.column_stack((radius * np.cos(angles), radius * np.sin(angles),
                            np.zeros(points)))


def _range_entities(leg: Leg) -> list[Entity]:
    """Arcs of joint i in frame i-1: q_i (plus its DH offset) from that frame's x axis.

    None when the hard stops are off (``limits_enabled`` false): there is no range.
    """
    if not leg.plant.limits_enabled:
        return []
    entities = []
    for i, joint in enumerate(leg.plant.joints):
        offset, radius = joint.dh_theta_offset, ARC_RADII[i]
        soft_low, soft_high = leg.soft_range[i] + offset
        shapes = (Polyline(arc(radius, joint.position_min + offset,
                               joint.position_max + offset), 0.006, HARD_RANGE),
                  Polyline(arc(radius, soft_low, soft_high), 0.012, SOFT_RANGE))
        entities.append(Entity(f'{JOINT_NAMES[i]}_range', _parent_frame(i), shapes))
    return entities


def _torque_entities(leg: Leg, torque: Values) -> list[Entity]:
    """Return a curved arrow about each joint pushed by an external torque: sense, size.

    Drawn in the link's frame around its joint, from the link's direction: it sweeps
    counter-clockwise for a positive torque (the sense of +q), :data:`SWEEP_PER_NM` per N m;
    the head marks where it pushes.
    """
    entities = []
    for i, value in enumerate(torque):
        if abs(value) < TORQUE_THRESHOLD:
            continue
        centre = joint_in_link_frame(leg, i)
        start = math.atan2(-centre[1], -centre[0])  # towards the link's far end
        sweep = math.copysign(min(abs(value) * SWEEP_PER_NM, MAX_SWEEP), value)
        radius = 1.35 * ARC_RADII[i]
        body = centre + arc(radius, start, start + sweep)
        tip_angle = start + sweep
        tangent = math.copysign(1.0, sweep) * np.array((-math.sin(tip_angle),
                                                        math.cos(tip_angle), 0.0))
        outward = np.array((math.cos(tip_angle), math.sin(tip_angle), 0.0))
        head_size = 0.35 * radius
        head = np.array((body[-1] - head_size * (tangent - 0.5 * outward), body[-1],
                         body[-1] - head_size * (tangent + 0.5 * outward)))
        middle = body[len(body) // 2]
        label = Label(centre + 1.6 * (middle - centre), f'{value:+.1f} N m', 0.06, TORQUE,
                      centred=True)
        shapes = (Polyline(body, 0.012, TORQUE), Polyline(head, 0.012, TORQUE), label)
        entities.append(Entity(f'{JOINT_NAMES[i]}_torque', LINK_FRAMES[i], shapes))
    return entities
