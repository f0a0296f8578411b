"""The generated URDF against the paper's DH kinematics (eq. 5), read by Pinocchio."""

from __future__ import annotations

import dataclasses
import math
from xml.etree import ElementTree

import numpy as np
import pinocchio as pin
import pytest

from llrr_sim.model.params import PlantParams
from llrr_sim.urdf import PAPER_BASE, TIP_LINK, link_name, urdf


def _paper_tip(params: PlantParams, q: np.ndarray) -> np.ndarray:
    (l1, l2, l3), (t1, t12, t123) = [j.length for j in params.joints], np.cumsum(q)
    return np.array([l1 * math.cos(t1) + l2 * math.cos(t12) + l3 * math.cos(t123),
                     l1 * math.sin(t1) + l2 * math.sin(t12) + l3 * math.sin(t123), 0.0])


def _dh_tip(params: PlantParams, q: np.ndarray) -> np.ndarray:
    total = np.eye(4)
    for joint, angle in zip(params.joints, q, strict=True):
        theta, alpha = angle + joint.dh_theta_offset, joint.dh_alpha
        ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
        total = total @ np.array([[ct, -st * ca, st * sa, joint.length * ct],
                                  [st, ct * ca, -ct * sa, joint.length * st],
                                  [0.0, sa, ca, joint.dh_d], [0.0, 0.0, 0.0, 1.0]])
    return total[:3, 3]


def _tip_in_paper_base(params: PlantParams, q: np.ndarray) -> np.ndarray:
    model = pin.buildModelFromXML(urdf(params))
    data = model.createData()
    if params.limits_enabled:
        configuration = q
    else:  # continuous joints: (cos, sin) per joint
        configuration = np.ravel([(math.cos(a), math.sin(a)) for a in q])
    pin.framesForwardKinematics(model, data, configuration)
    base = data.oMf[model.getFrameId(PAPER_BASE)]
    tip = data.oMf[model.getFrameId(TIP_LINK)]
    return (base.inverse() * tip).translation


@pytest.mark.parametrize('seed', range(3))
def test_tip_follows_equation_5(seed):
    params = PlantParams()
    q = np.random.default_rng(seed).uniform(-1.5, 1.5, 3)
    np.testing.assert_allclose(_tip_in_paper_base(params, q), _paper_tip(params, q), atol=1e-9)


def test_general_dh_rows_and_continuous_joints():
    params = dataclasses.replace(
        PlantParams(), limits_enabled=False,
        knee=dataclasses.replace(PlantParams().knee, dh_alpha=0.4, dh_d=0.05,
                                 dh_theta_offset=0.3),
        ankle=dataclasses.replace(PlantParams().ankle, dh_alpha=-0.2, dh_d=-0.02))
    q = np.array([0.3, -0.7, 1.1])
    np.testing.assert_allclose(_tip_in_paper_base(params, q), _dh_tip(params, q), atol=1e-9)
    kinds = {j.get('name'): j.get('type') for j in ElementTree.fromstring(
        urdf(params).encode()).iter('joint')}
    assert [kinds[j] for j in ('hip', 'knee', 'ankle')] == ['continuous'] * 3


def test_limits_masses_and_base_orientation():
    params = PlantParams()
    model = pin.buildModelFromXML(urdf(params))
    np.testing.assert_allclose(model.lowerPositionLimit, [j.position_min for j in params.joints])
    np.testing.assert_allclose(model.upperPositionLimit, [j.position_max for j in params.joints])
    hip = params.hip
    np.testing.assert_allclose(model.effortLimit[0], hip.gear_ratio * hip.torque_constant
                               * params.supply_voltage / hip.resistance)
    for index, joint in enumerate(params.joints, start=1):
        assert model.inertias[index].mass == pytest.approx(joint.mass)
        np.testing.assert_allclose(model.inertias[index].lever, [joint.com_distance, 0, 0])
    # The paper's y (up) is the ROS base_link's z: the stretched leg points along x.
    data = model.createData()
    pin.framesForwardKinematics(model, data, np.array([math.pi / 2, 0.0, 0.0]))
    tip = data.oMf[model.getFrameId(TIP_LINK)].translation
    np.testing.assert_allclose(tip, [0.0, 0.0, sum(j.length for j in params.joints)],
                               atol=1e-9)
    assert model.getFrameId(link_name('knee')) < model.nframes
