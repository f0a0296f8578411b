"""``llrr demo`` beside another plant on its domain: it refuses in one line, starting nothing.

Before, it ran, printed the other plant's state and wrote a bag with two plants' traces
interleaved. Its names are the contract's (``/joint_states``, ``/<joint>/voltage``); a node
already publishing one of them is found once discovery has settled
(``PlantClient.occupants``).
"""

from __future__ import annotations

import subprocess

import pytest
from rosharness import Harness, fresh_domain, ros_env, script

pytestmark = pytest.mark.ros


def test_demo_refuses_to_start_beside_a_foreign_plant(tmp_path):
    from sensor_msgs.msg import JointState

    from llrr_msgs_py.qos import STATE_QOS

    domain, bag = fresh_domain(), tmp_path / 'demo'
    with Harness(domain, name='other_plant') as other:
        other.node.create_publisher(JointState, '/joint_states', STATE_QOS)
        with subprocess.Popen([script('llrr'), 'demo', '--bag', str(bag)],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                              env=ros_env(domain)) as demo:
            other.spin_until(lambda: demo.poll() is not None, timeout=120)
            _, stderr = demo.communicate()
    assert demo.returncode == 1
    assert stderr == (f'llrr demo: error: /other_plant already on ROS_DOMAIN_ID={domain} '
                      '(another plant?): stop it, or run the demo on another ROS_DOMAIN_ID\n')
    assert not bag.exists()
