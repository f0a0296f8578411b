"""``llrr-shadow`` as a process: it follows the states it is sent and flags an obstruction.

The test publishes what a robot (here: the model, exact, 100 Hz) would: commands, joint
states and motor states, and in one run the applied voltages (``telemetry``) too; the
node's prediction must equal them, its diagnostics stay OK, until the hip is held still
while the twin keeps moving (an obstruction): ERROR.
"""

from __future__ import annotations

import numpy as np
import pytest
from rosharness import Harness, fresh_domain, node_process, script

from llrr_sim.identify.excite import ExcitationSpec, design, run_excitation
from llrr_sim.model.params import PlantParams

RATE = 100.0
STEP = 1.0e-3


@pytest.mark.parametrize('applied', [False, True], ids=['commands', 'telemetry'])
def test_the_shadow_node_follows_the_robot_and_flags_an_obstruction(tmp_path, applied):
    """With telemetry the commands it is sent are a sample ahead (as if each overtook its
    sample's states): it must run on the applied voltages and ignore them."""
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, Float64MultiArray

    from llrr_msgs_py import names
    from llrr_msgs_py.conversions import TELEMETRY_FIELDS, joint_arrays, joint_state, telemetry
    from llrr_msgs_py.qos import COMMAND_QOS, DIAGNOSTICS_QOS, STATE_QOS

    nominal = PlantParams()
    run = run_excitation(nominal, nominal, design(nominal, ExcitationSpec(duration=20.0)),
                         rate=RATE, step=STEP)
    domain = fresh_domain()
    argv = [script('llrr-shadow'), '--ros-args', '-p', f'integration_step:={STEP}',
            '-p', 'warn_position:=[0.001, 0.001, 0.001]',
            '-p', 'error_position:=[0.002, 0.002, 0.002]']
    with node_process(argv, domain, log=tmp_path / 'shadow.log'), Harness(domain) as harness:
        node = harness.node
        states = node.create_publisher(JointState, names.JOINT_STATES, STATE_QOS)
        motors = node.create_publisher(JointState, names.MOTOR_STATES, STATE_QOS)
        commands = [node.create_publisher(Float64, names.voltage_topic(j), COMMAND_QOS)
                    for j in names.JOINT_NAMES]
        voltages = node.create_publisher(Float64MultiArray, names.VOLTAGES, COMMAND_QOS)
        reports = node.create_publisher(Float64MultiArray, names.TELEMETRY, STATE_QOS)
        predicted: dict[float, np.ndarray] = {}
        levels: list[int] = []
        node.create_subscription(
            JointState, names.SHADOW_JOINT_STATES,
            lambda m: predicted.__setitem__(round(joint_arrays(m).time, 6),
                                            joint_arrays(m).position), STATE_QOS)
        node.create_subscription(
            DiagnosticArray, names.DIAGNOSTICS,
            lambda m: levels.extend(s.level[0] for s in m.status
                                    if s.name.startswith(names.SHADOW_NODE)),
            DIAGNOSTICS_QOS)
        harness.spin_until(lambda: states.get_subscription_count() and
                           motors.get_subscription_count() and
                           voltages.get_subscription_count() and
                           reports.get_subscription_count() and
                           all(c.get_subscription_count() for c in commands), timeout=30)

        def send(k: int, position: np.ndarray) -> None:
            t = 1.0 + run.time[k]
            states.publish(joint_state(t, position, run.state[k, 3:6], np.zeros(3)))
            motors.publish(joint_state(t, 19 * position, 19 * run.state[k, 3:6],
                                       run.state[k, 6:9]))
            if applied:  # the voltage applied over the period up to this sample
                rows = dict.fromkeys(TELEMETRY_FIELDS, np.zeros(3))
                reports.publish(telemetry({**rows, 'voltage': run.voltage[max(k - 1, 0)]}))
            # A controller answers a state after reading it: the commands follow the
            # prediction of their sample, so they cannot overtake its states.
            try:
                harness.spin_until(lambda: round(t, 6) in predicted, timeout=10)
            except TimeoutError:
                # Telemetry has no stamp: voltages that overtake the first two samples'
                # states come before the stream knows the sampling period, and it gives
                # those samples up (SampleStream) rather than guess whose they are.
                if not (applied and k < 2):
                    raise
            # Held from this sample on, as the twin alignment rule says; every other sample
            # all three at once, as llrr-controller sends them.
            command = run.voltage[k + 1] if applied else run.voltage[k]
            if k % 2:
                voltages.publish(Float64MultiArray(data=command.tolist()))
            for j in [] if k % 2 else range(3):
                commands[j].publish(Float64(data=float(command[j])))
            harness.spin_for(0.004)

        follow = 300
        for k in range(follow):
            send(k, run.state[k, 0:3])
        harness.spin_until(lambda: round(1.0 + run.time[follow - 1], 6) in predicted)
        harness.spin_until(lambda: len(levels) >= 2)
        assert max(levels) == 0
        error = max(np.abs(predicted[round(1.0 + run.time[k], 6)] - run.state[k, 0:3]).max()
                    for k in range(1, follow) if round(1.0 + run.time[k], 6) in predicted)
        assert error < 1e-7  # the same model and steps give the same states
        held = run.state[follow, 0:3]
        levels.clear()
        for k in range(follow, follow + 150):  # the hip is blocked, the rest goes on
            send(k, np.array([held[0], *run.state[k, 1:3]]))
        harness.spin_until(lambda: 2 in levels, timeout=10)
