"""The plant node's faults over ROS: ~/inject_fault, ~/faults and ~/clear_faults (a process)."""

from __future__ import annotations

import json

import numpy as np
from test_plant_node import (
    EXACT,
    FIG5_FILES,
    PER_PUBLISH,
    file_params,
    params_args,
    reference_run,
    running_plant,
)


def test_a_fault_injected_over_ros_shows_in_the_joint_states_until_cleared(tmp_path):
    from std_msgs.msg import String

    from llrr_msgs_py import names
    from llrr_msgs_py.qos import COMMAND_QOS, DESCRIPTION_QOS

    def private(name: str) -> str:
        return names.private_service(names.PLANT_NODE, name)

    with running_plant(tmp_path / 'plant.log', *params_args(
            *FIG5_FILES, start_paused='true', command_timeout=0.0)) as probe:
        node, client = probe.harness.node, probe.client
        status: list[dict] = []
        node.create_subscription(String, private(names.FAULTS_TOPIC),
                                 lambda msg: status.append(json.loads(msg.data)),
                                 DESCRIPTION_QOS)
        inject = node.create_publisher(String, private(names.INJECT_FAULT_TOPIC), COMMAND_QOS)
        client.spin_until(lambda: status and inject.get_subscription_count(),
                          what='the faults topic and the inject subscription')
        assert status[-1] == {'faults': [], 'message': 'no faults', 'acted': None}

        inject.publish(String(data='{kind: encoder_offset, joint: hip, onset: 0, '
                                   'offset: 0.25}'))
        client.spin_until(lambda: status[-1]['faults'], what='the fault in force')
        assert status[-1]['faults'] == [{'kind': 'encoder_offset', 'joint': 'hip',
                                         'onset': 0.0, 'offset': 0.25}]
        assert status[-1]['acted'] is None  # paused: no sample read through it yet
        # The paused twin at 0 V from t = 0: the model's samples, the hip read 0.25 rad off;
        # the motor encoder is not the faulty one.
        expected = reference_run(file_params(FIG5_FILES), [0.0, 0.0, 0.0], 2)
        states, motors, _ = probe.run_steps(2 * PER_PUBLISH)
        offset = np.array([0.25, 0.0, 0.0])
        np.testing.assert_allclose([s.position for s in states],
                                   [e.position + offset for e in expected], rtol=0, atol=EXACT)
        np.testing.assert_allclose([m.position for m in motors],
                                   [e.motor_position for e in expected], rtol=0, atol=EXACT)
        # The first sample read through the offset is its first action: said once.
        client.spin_until(lambda: status[-1]['acted'] is not None, what='the first action')
        assert status[-1]['message'] == f"faults first acted at t = {status[-1]['acted']:.9g} s"

        inject.publish(String(data='[{kind: clonus, joint: elbow, onset: 0, amplitude: 1}]'))
        client.spin_until(lambda: status[-1]['message'].startswith('refused'),
                          what='the refusal')
        assert "unknown joint 'elbow'" in status[-1]['message']
        assert len(status[-1]['faults']) == 1  # the refused one changed nothing

        assert 'cleared' in client.trigger(names.CLEAR_FAULTS_SERVICE)
        client.spin_until(lambda: not status[-1]['faults'], what='no faults in force')
        expected = reference_run(file_params(FIG5_FILES), [0.0, 0.0, 0.0], 3)
        states, _, _ = probe.run_steps(PER_PUBLISH)
        np.testing.assert_allclose(states[-1].position, expected[-1].position, rtol=0,
                                   atol=EXACT)
