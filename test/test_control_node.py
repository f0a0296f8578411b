"""The controller node against the plant node: the knee exercise through ROS, a trajectory."""

import math
import time

import numpy as np
import pytest
from rosharness import CONFIG, Harness, fresh_domain, node_process, ros_args, script

from llrr_sim import loader
from llrr_sim.control.closed_loop import run_exercise

pytestmark = pytest.mark.ros

# One repetition at 60 deg/s with short holds, from the start posture (5.6 s simulated),
# keeps the run short. The plant publishes at the control rate (the controller runs one
# period per state, as offline) at a quarter of real time: two 1 kHz processes on a shared
# 2-core machine then keep up, and the voltage answering a state reaches the plant before
# its next step. Samples still come in bursts there: the stale-state limit is 250 ms (its
# 50 ms bound is tested ROS-free, on a fake clock).
OVERRIDES = (('exercise.repetitions', 1), ('exercise.hold_time', 0.2),
             ('exercise.max_speed', 1.0), ('safety.sensor_timeout', 0.25))
START = (('knee.initial_position', -math.pi / 2),)
PLANT = (('publish_rate', 1000.0), ('real_time_factor', 0.25), ('start_paused', True), *START)
FILES = (CONFIG / 'llrr.yaml', CONFIG / 'cpm_knee.yaml')
MODEL_CURRENT_RULES_OFF = (('safety.max_current_error', 1000.0),
                           ('safety.plausibility_angle', 100.0),
                           ('safety.max_interaction_torque', [1000.0, 1000.0, 1000.0]),
                           ('safety.max_unexpected_torque', [1000.0, 1000.0, 1000.0]))


def _ros_args(*pairs):
    return ros_args(FILES, pairs)


@pytest.fixture
def twin_and_controller(tmp_path):
    domain = fresh_domain()
    # Paused, so that the leg does not fall before the controller holds it.
    plant = [script('llrr-plant'), *_ros_args(*PLANT)]
    controller = [script('llrr-controller'), *_ros_args(*OVERRIDES)]
    with node_process(plant, domain, log=tmp_path / 'plant.log'), \
            node_process(controller, domain, log=tmp_path / 'controller.log'), \
            Harness(domain) as harness:
        yield harness


def _recorder(harness):
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, Float64MultiArray, String

    from llrr_msgs_py.qos import COMMAND_QOS, DESCRIPTION_QOS, STATE_QOS

    log = {'reference': [], 'state': [], 'safety': [], 'error': [], 'voltages': [],
           'per joint': []}
    node = harness.node
    # This node takes both command paths, as the plant does: the controller keeps to one.
    node.create_subscription(Float64MultiArray, '/voltages',
                             lambda m: log['voltages'].append(m.data), COMMAND_QOS)
    for joint in ('hip', 'knee', 'ankle'):
        node.create_subscription(Float64, f'/{joint}/voltage',
                                 lambda m: log['per joint'].append(time.monotonic()),
                                 COMMAND_QOS)
    node.create_subscription(JointState, '/llrr_controller/reference',
                             lambda m: log['reference'].append(
                                 (time.monotonic(), np.array(m.position))), STATE_QOS)
    node.create_subscription(JointState, '/joint_states',
                             lambda m: log['state'].append(
                                 (time.monotonic(), np.array(m.position))), STATE_QOS)
    node.create_subscription(JointState, '/llrr_controller/error',
                             lambda m: log['error'].append(
                                 (time.monotonic(), np.array(m.position))), STATE_QOS)
    node.create_subscription(String, '/llrr_controller/safety',
                             lambda m: log['safety'].append(m.data), DESCRIPTION_QOS)
    return log


def _call(harness, service):
    from std_srvs.srv import Trigger

    client = harness.node.create_client(Trigger, service)
    harness.spin_until(lambda: client.service_is_ready(), timeout=60.0)
    future = client.call_async(Trigger.Request())
    harness.spin_until(future.done, timeout=10.0)
    return future.result()


def _reset_fault(harness, done):
    """Ask ``~/reset_fault`` until ``done(answer)``: while the states are not fresh yet (how
    long depends on the load), it answers that the stale state is still present."""
    answers = []

    def asked():
        answers.append(_call(harness, '/llrr_controller/reset_fault'))
        return done(answers[-1]) or harness.spin_for(0.1)

    harness.spin_until(asked, timeout=60.0)
    return answers[-1]


def _resume_and_hold(harness, log):
    # The paused plant repeats one sample: stale for the controller, which holds the leg
    # against gravity. Once the plant runs, the fault can be reset.
    harness.spin_until(lambda: any('stale_state' in text for text in log['safety']),
                       timeout=60.0)
    assert _call(harness, '/llrr_plant/resume').success
    answer = _reset_fault(harness, lambda answer: answer.success)
    assert answer.success, answer.message


def test_knee_exercise_through_ros_matches_the_offline_run(twin_and_controller):
    harness = twin_and_controller
    log = _recorder(harness)
    _resume_and_hold(harness, log)
    answer = _call(harness, '/llrr_controller/start')
    assert answer.success, answer.message
    started, since = time.monotonic(), len(log['safety'])
    combined = len(log['voltages'])
    harness.spin_until(lambda: 'holding: exercise completed' in log['safety'], timeout=40.0)
    # The plant takes the combined topic: one write per period, none per joint (after the
    # first second: the graph may learn late that the plant takes both).
    assert len(log['voltages']) - combined > 1000
    assert not [t for t in log['per joint'] if t > started + 1.0]
    # The controller's own error (reference - position), sampled every 10th period.
    errors = np.degrees(np.array([e for t, e in log['error'] if t >= started]))
    assert len(errors) > 300
    ros_rms = np.sqrt(np.mean(errors ** 2, axis=0))
    s = loader.load(FILES, [*OVERRIDES, *START])
    offline = run_exercise(s.plant.params, s.control, s.plant.integration_step)
    assert offline.completed
    offline_rms = np.degrees(np.sqrt(np.mean(offline.error ** 2, axis=0)))
    assert np.all(np.abs(ros_rms - offline_rms) <= 0.5), (ros_rms, offline_rms)
    assert not any('fault' in text for text in log['safety'][since:])


def test_one_trajectory_message_reaches_its_posture(twin_and_controller):
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from llrr_msgs_py.qos import COMMAND_QOS

    harness = twin_and_controller
    log = _recorder(harness)
    _resume_and_hold(harness, log)
    publisher = harness.node.create_publisher(JointTrajectory, '/joint_trajectory',
                                              COMMAND_QOS)
    harness.spin_until(lambda: publisher.get_subscription_count() > 0, timeout=20.0)
    since = len(log['safety'])
    goal = [math.radians(-55.0), math.radians(-70.0)]
    msg = JointTrajectory(joint_names=['hip', 'knee'], points=[JointTrajectoryPoint(
        positions=goal, time_from_start=Duration(sec=2, nanosec=0))])
    publisher.publish(msg)
    harness.spin_until(lambda: len(log['safety']) > since + 1, timeout=30.0)
    assert log['safety'][since:] == ['tracking', 'holding']
    harness.spin_until(lambda: np.allclose(log['state'][-1][1][:2], goal,
                                           atol=math.radians(0.2)), timeout=30.0)
    # Pausing the plant makes its joint states stale: a fault, and the leg is held.
    assert _call(harness, '/llrr_plant/pause').success
    harness.spin_until(lambda: 'stale_state' in log['safety'][-1], timeout=2.0)


def test_motor_currents_reach_the_current_check(tmp_path):
    """``motor_states`` is taken once per period, not dispatched: its currents must still
    reach the safety monitor (a limit below the current that holds the leg keeps a fault
    from being reset)."""
    domain = fresh_domain()
    plant = [script('llrr-plant'), *_ros_args(*PLANT)]
    controller = [script('llrr-controller'), *_ros_args(*OVERRIDES, ('safety.max_current', 1e-3))]
    with node_process(plant, domain, log=tmp_path / 'plant.log'), \
            node_process(controller, domain, log=tmp_path / 'controller.log'), \
            Harness(domain) as harness:
        log = _recorder(harness)
        harness.spin_until(lambda: any('stale_state' in text for text in log['safety']),
                           timeout=60.0)
        assert _call(harness, '/llrr_plant/resume').success
        # Holding the leg against gravity takes current: once the states are fresh, the
        # current is the violation still present.
        # (Until the current rules judged a fresh sample the reset is asked again. Currents
        # that never reach the check would let a reset succeed.)
        answer = _reset_fault(harness, lambda answer: answer.success
                              or 'fault still present: current' in answer.message)
        assert 'fault still present: current' in answer.message, answer.message


def test_nearly_every_period_at_1_khz_is_judged_with_its_own_current(tmp_path):
    """At 1 kHz in real time (a busy machine included), the node pairs the joint state it
    controls with the motor state of the same stamp: the current rules judge nearly every
    period (``/diagnostics``: ``periods without their current`` of ``control periods``).
    Run on the arrival of each joint state, with the newest motor state, nearly none were."""
    from diagnostic_msgs.msg import DiagnosticArray

    from llrr_msgs_py.qos import DIAGNOSTICS_QOS

    domain = fresh_domain()
    plant = [script('llrr-plant'), *_ros_args(('publish_rate', 1000.0), *START)]
    controller = [script('llrr-controller'), *_ros_args(*OVERRIDES)]
    counts: list[tuple[int, int]] = []

    def read(msg: DiagnosticArray) -> None:
        for status in msg.status:
            values = {v.key: v.value for v in status.values}
            if 'control periods' in values:
                counts.append((int(values['control periods']),
                               int(values['periods without their current'])))

    with node_process(plant, domain, log=tmp_path / 'plant.log'), \
            node_process(controller, domain, log=tmp_path / 'controller.log'), \
            Harness(domain) as harness:
        harness.node.create_subscription(DiagnosticArray, '/diagnostics', read, DIAGNOSTICS_QOS)
        harness.spin_until(lambda: counts and counts[-1][0] >= 3000, timeout=90.0)
    periods, unpaired = counts[-1]
    assert unpaired <= 0.02 * periods, f'{unpaired} of {periods} periods without their current'


def test_a_driver_with_only_the_per_joint_topics_gets_its_voltages_there(tmp_path):
    """A real driver subscribes only ``<joint>/voltage``: the controller commands it there,
    a monitor on ``voltages`` beside it notwithstanding, and never on both."""
    import rclpy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, Float64MultiArray

    from llrr_msgs_py import names
    from llrr_msgs_py.conversions import joint_state
    from llrr_msgs_py.qos import COMMAND_QOS, STATE_QOS

    domain = fresh_domain()
    controller = [script('llrr-controller'), *_ros_args(*OVERRIDES)]
    with node_process(controller, domain, log=tmp_path / 'controller.log'), \
            Harness(domain, name='driver') as harness:
        driver = harness.node
        got = {joint: [] for joint in names.JOINT_NAMES}
        for joint in names.JOINT_NAMES:
            driver.create_subscription(Float64, f'/{joint}/voltage',
                                       lambda m, j=joint: got[j].append(m.data), COMMAND_QOS)
        monitor = rclpy.create_node('monitor', context=harness.context)
        harness.executor.add_node(monitor)
        combined = []
        monitor.create_subscription(Float64MultiArray, '/voltages',
                                    lambda m: combined.append(m.data), COMMAND_QOS)
        states = driver.create_publisher(JointState, '/joint_states', STATE_QOS)
        posture = np.array([-math.pi / 2, -math.pi / 2, 0.0])
        stamp = [0.0]

        def publish_state():
            stamp[0] += 0.01
            states.publish(joint_state(stamp[0], posture, np.zeros(3), np.zeros(3)))

        driver.create_timer(0.01, publish_state)
        harness.spin_until(lambda: all(len(v) > 20 for v in got.values()), timeout=60.0)
        # The path is chosen again on matched events and while the graph is unsure: stay on
        # it for 50 more commands per joint, however long they take on a busy machine.
        counts = [len(v) for v in got.values()]
        harness.spin_until(lambda: all(len(v) > n + 50 for v, n in zip(
            got.values(), counts, strict=True)), timeout=120.0)
        assert not combined
        monitor.destroy_node()


def test_the_current_check_reads_the_current_row_of_motor_states(tmp_path):
    """A driver's ``motor_states`` carries motor angles in ``position`` and currents in
    ``effort``: the limit (10 A) lies between the two, so only the current row's 15 A on the
    knee may trip it, never the 2 A before or the motor angles (about 20 and 30 rad)."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, String

    from llrr_msgs_py.conversions import joint_state
    from llrr_msgs_py.qos import COMMAND_QOS, DESCRIPTION_QOS, STATE_QOS

    domain = fresh_domain()
    # No stale-state fault however late this driver's timer runs on a busy machine, and the
    # rules that compare the currents with the model out of the way (this driver's currents
    # answer no voltage: test_control_monitor.py has those rules).
    controller = [script('llrr-controller'), *_ros_args(
        *OVERRIDES, ('safety.max_current', 10.0), ('safety.sensor_timeout', 30.0),
        *MODEL_CURRENT_RULES_OFF)]
    with node_process(controller, domain, log=tmp_path / 'controller.log'), \
            Harness(domain, name='driver') as harness:
        driver = harness.node
        commands, safety = [], []
        driver.create_subscription(Float64, '/hip/voltage', commands.append, COMMAND_QOS)
        driver.create_subscription(String, '/llrr_controller/safety',
                                   lambda m: safety.append(m.data), DESCRIPTION_QOS)
        states = driver.create_publisher(JointState, '/joint_states', STATE_QOS)
        motors = driver.create_publisher(JointState, '/motor_states', STATE_QOS)
        posture = np.array([-math.pi / 3, -math.pi / 3, math.pi / 2])
        gear = 19.0
        stamp, switched = [0.0], []

        def publish():
            # 2 A until the controller has answered 50 states with its commands, then 15 A.
            if not switched and len(commands) >= 50:
                switched.append(stamp[0])
            stamp[0] += 0.01
            current = np.array([2.0, 15.0 if switched else 2.0, 2.0])
            motors.publish(joint_state(stamp[0], gear * posture, np.zeros(3), current))
            states.publish(joint_state(stamp[0], posture, np.zeros(3), np.zeros(3)))

        driver.create_timer(0.01, publish)
        harness.spin_until(lambda: any(text.startswith('fault') for text in safety),
                           timeout=120.0)
        fault = next(text for text in safety if text.startswith('fault'))
        assert fault.startswith('fault: current on knee: 15 at t = '), fault
        assert float(fault.split('t = ')[1].split()[0]) > switched[0]
    # Its limits leave the unexpected-torque rule out: the node says so, per joint.
    log = (tmp_path / 'controller.log').read_text()
    for joint in ('hip', 'knee', 'ankle'):
        assert f'safety.max_unexpected_torque of the {joint} (1000 N m) is not below' in log


def test_the_stops_through_ros_latch_report_the_stopping_angle_and_never_restart(
        twin_and_controller):
    from std_msgs.msg import Bool

    from llrr_msgs_py.qos import COMMAND_QOS

    harness = twin_and_controller
    log = _recorder(harness)
    _resume_and_hold(harness, log)
    # The protective stop (service): held under power, reset at once.
    answer = _call(harness, '/llrr_controller/protective_stop')
    assert answer.success and 'category 2' in answer.message, answer.message
    answer = _reset_fault(harness, lambda answer: answer.success)
    assert answer.success, answer.message
    # The emergency stop (topic, engaged): latched, no reset while engaged.
    button = harness.node.create_publisher(Bool, '/llrr_controller/emergency_stop', COMMAND_QOS)
    harness.spin_until(lambda: button.get_subscription_count() > 0, timeout=30.0)
    button.publish(Bool(data=True))
    harness.spin_until(lambda: any('emergency_stop (category 1)' in text
                                   for text in log['safety']), timeout=30.0)
    answer = _call(harness, '/llrr_controller/reset_fault')
    assert not answer.success and 'engaged' in answer.message, answer.message
    button.publish(Bool(data=False))
    # Held to rest, the drivers off, the leg (no brake) falls to rest: the stopping angle.
    harness.spin_until(lambda: any('stopping angle' in text for text in log['safety']),
                       timeout=90.0)
    final = next(text for text in log['safety'] if 'stopping angle' in text)
    assert 'drivers off' in final
    answer = _reset_fault(harness, lambda answer: answer.success)
    assert answer.success and '~/start' in answer.message, answer.message
    harness.spin_for(1.0)
    assert log['safety'][-1] == 'holding'   # no restart by itself
    answer = _call(harness, '/llrr_controller/emergency_stop')
    assert answer.success and 'emergency_stop (category 1)' in answer.message, answer.message
