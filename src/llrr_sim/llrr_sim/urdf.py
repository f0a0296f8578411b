"""URDF of the leg built from the DH parameters, for robot_state_publisher and RViz.

Frame ``base_link`` is ROS-style (z up); the fixed joint ``base_to_paper`` turns it into the
paper's base frame (y up, joint axes along z), from which each joint follows the DH row
``Rot_z(q_i + theta_offset_i) Trans_z(d_i) Trans_x(a_i) Rot_x(alpha_i)`` with
``a_i = length_i``. Links are slender rods drawn as thin cylinders from joint i to joint
i + 1, with the link mass at ``com_distance`` and a rod's inertia ``m L^2 / 12``.
Joint limits are the hard stops (``continuous`` joints when ``limits_enabled`` is false);
effort and velocity limits are the motor's stall torque and no-load speed at the supply
voltage, joint side.
"""

from __future__ import annotations

import math
from typing import Final
from xml.etree import ElementTree

import numpy as np
from numpy.typing import NDArray

from llrr_sim.model.params import JOINT_NAMES, JointParams, PlantParams

ROBOT_NAME: Final = 'llrr'
BASE_LINK: Final = 'base_link'
PAPER_BASE: Final = 'paper_base'
TIP_LINK: Final = 'foot_tip'
ROD_RADIUS: Final = 0.02
_COLOURS: Final = ('0.85 0.35 0.2 1', '0.2 0.55 0.85 1', '0.3 0.75 0.35 1')


def link_name(joint: str) -> str:
    """Return the name of the link moved by ``joint`` (``'hip'`` -> ``'hip_link'``)."""
    return f'{joint}_link'


def _tip_transform(joint: JointParams) -> NDArray[np.float64]:
    # Trans_z(d) Trans_x(a) Rot_x(alpha): the part of the DH row after the joint rotation.
    ca, sa = math.cos(joint.dh_alpha), math.sin(joint.dh_alpha)
    return np.array([[1.0, 0.0, 0.0, joint.length],
                     [0.0, ca, -sa, 0.0],
                     [0.0, sa, ca, joint.dh_d],
                     [0.0, 0.0, 0.0, 1.0]])


def _rot_z(angle: float) -> NDArray[np.float64]:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0, 0.0], [s, c, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0],
                     [0.0, 0.0, 0.0, 1.0]])


def _origin(parent: ElementTree.Element, transform: NDArray[np.float64]) -> None:
    rotation = transform[:3, :3]
    pitch = math.asin(max(-1.0, min(1.0, -rotation[2, 0])))
    roll = math.atan2(rotation[2, 1], rotation[2, 2])
    yaw = math.atan2(rotation[1, 0], rotation[0, 0])
    ElementTree.SubElement(parent, 'origin', xyz=_numbers(transform[:3, 3]),
                           rpy=_numbers((roll, pitch, yaw)))


def _numbers(values: object) -> str:
    return ' '.join(f'{float(v) + 0.0:.12g}' for v in values)  # type: ignore[attr-defined]


def _link(robot: ElementTree.Element, name: str, joint: JointParams, colour: str) -> None:
    link = ElementTree.SubElement(robot, 'link', name=name)
    inertial = ElementTree.SubElement(link, 'inertial')
    ElementTree.SubElement(inertial, 'origin', xyz=_numbers((joint.com_distance, 0, 0)),
                           rpy='0 0 0')
    ElementTree.SubElement(inertial, 'mass', value=f'{joint.mass:.12g}')
    rod = joint.mass * joint.length ** 2 / 12.0
    ElementTree.SubElement(inertial, 'inertia', ixx='1e-6', ixy='0', ixz='0',
                           iyy=f'{rod:.12g}', iyz='0', izz=f'{rod:.12g}')
    for tag in ('visual', 'collision'):
        element = ElementTree.SubElement(link, tag)
        ElementTree.SubElement(element, 'origin', xyz=_numbers((joint.length / 2, 0, 0)),
                               rpy=_numbers((0, math.pi / 2, 0)))
        geometry = ElementTree.SubElement(element, 'geometry')
        ElementTree.SubElement(geometry, 'cylinder', radius=f'{ROD_RADIUS}',
                               length=f'{joint.length:.12g}')
        if tag == 'visual':
            material = ElementTree.SubElement(element, 'material', name=f'{name}_colour')
            ElementTree.SubElement(material, 'color', rgba=colour)


def urdf(params: PlantParams) -> str:
    """Return the URDF (XML text) of the leg described by ``params``."""
    robot = ElementTree.Element('robot', name=ROBOT_NAME)
    ElementTree.SubElement(robot, 'link', name=BASE_LINK)
    ElementTree.SubElement(robot, 'link', name=PAPER_BASE)
    fixed = ElementTree.SubElement(robot, 'joint', name='base_to_paper', type='fixed')
    ElementTree.SubElement(fixed, 'parent', link=BASE_LINK)
    ElementTree.SubElement(fixed, 'child', link=PAPER_BASE)
    ElementTree.SubElement(fixed, 'origin', xyz='0 0 0', rpy=_numbers((math.pi / 2, 0, 0)))
    parent, offset = PAPER_BASE, np.eye(4)
    for name, joint, colour in zip(JOINT_NAMES, params.joints, _COLOURS, strict=True):
        kind = 'revolute' if params.limits_enabled else 'continuous'
        element = ElementTree.SubElement(robot, 'joint', name=name, type=kind)
        ElementTree.SubElement(element, 'parent', link=parent)
        ElementTree.SubElement(element, 'child', link=link_name(name))
        _origin(element, offset @ _rot_z(joint.dh_theta_offset))
        ElementTree.SubElement(element, 'axis', xyz='0 0 1')
        stall_torque = (joint.gear_ratio * joint.torque_constant * params.supply_voltage
                        / joint.resistance)
        no_load_speed = params.supply_voltage / (joint.back_emf_constant * joint.gear_ratio)
        limit = ElementTree.SubElement(element, 'limit', effort=f'{stall_torque:.12g}',
                                       velocity=f'{no_load_speed:.12g}')
        if params.limits_enabled:
            limit.set('lower', f'{joint.position_min:.12g}')
            limit.set('upper', f'{joint.position_max:.12g}')
        _link(robot, link_name(name), joint, colour)
        parent, offset = link_name(name), _tip_transform(joint)
    ElementTree.SubElement(robot, 'link', name=TIP_LINK)
    tip = ElementTree.SubElement(robot, 'joint', name='ankle_to_tip', type='fixed')
    ElementTree.SubElement(tip, 'parent', link=parent)
    ElementTree.SubElement(tip, 'child', link=TIP_LINK)
    _origin(tip, offset)
    ElementTree.indent(robot)
    return ElementTree.tostring(robot, encoding='unicode', xml_declaration=True)
