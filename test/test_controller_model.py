"""The ROS controller's model of the robot is the plant ``llrr-exercise`` builds, patient included.

The defect this closes (issue 23): the controller node built its model from the plant
parameters alone, so with the median patient its hip link weighed the robot's 3.2 kg where the
leg-loaded plant has 14.2 kg; its ``~/start`` then accepted an exercise the motors cannot do.
"""

import dataclasses
import math

import numpy as np
import pytest
from rosharness import CONFIG, Harness, fresh_domain, node_process, ros_args, script

from llrr_sim import loader
from llrr_sim.control.closed_loop import TAIL, run_exercise
from llrr_sim.control.safety import MotionRefused
from llrr_sim.nodes.controller_node import plant_model

LLRR, KNEE = CONFIG / 'llrr.yaml', CONFIG / 'cpm_knee.yaml'
MEDIAN, SMALL = CONFIG / 'patient_median.yaml', CONFIG / 'patient_small.yaml'
# de Leva (1996), the male thigh: 14.16 % of the body mass (78 kg in patient_median.yaml).
MEDIAN_THIGH_MASS = 0.1416 * 78.0
ROBOT_HIP_MASS = 3.2  # config/llrr.yaml


def _leaves(value, prefix=''):
    """Return every scalar field of a nested dataclass under its dotted path."""
    if dataclasses.is_dataclass(value):
        found = {}
        for item in dataclasses.fields(value):
            found.update(_leaves(getattr(value, item.name), f'{prefix}{item.name}.'))
        return found
    return {prefix.rstrip('.'): value}


@pytest.mark.parametrize('files', [(LLRR, KNEE), (LLRR, MEDIAN, KNEE), (LLRR, SMALL, KNEE)])
def test_the_controller_node_builds_the_plant_llrr_exercise_builds(files):
    node = plant_model([str(path) for path in files])
    offline = loader.load(files).plant
    node_fields, offline_fields = _leaves(node.params), _leaves(offline.params)
    assert node_fields.keys() == offline_fields.keys()
    differ = [name for name in node_fields
              if not np.array_equal(node_fields[name], offline_fields[name])]
    assert not differ
    assert node.integration_step == offline.integration_step


def test_the_median_patients_thigh_is_in_the_controllers_hip_link():
    model = plant_model([str(LLRR), str(MEDIAN), str(KNEE)]).params
    assert model.hip.mass == pytest.approx(ROBOT_HIP_MASS + MEDIAN_THIGH_MASS, abs=0.01)
    assert model.passive.enabled


# -- through ROS ----------------------------------------------------------------------------
# The plant is paused and stepped by the test, one control period per ~/step, after the
# controller answered the previous sample: the loop runs on the plant's clock alone. No stale
# state then (a paused plant repeats its sample), and no command times out.
PERIOD_STEPS = 4                  # 250 Hz control on the 1 ms integration step
# Every monitor rule on: through the stepped loop a command may reach the plant a period or
# more late, within safety.command_latency.
CONTROL = (('controller.control_rate', 250.0), ('safety.sensor_timeout', 1000.0),
           ('exercise.repetitions', 1), ('exercise.hold_time', 0.2))
# For tracking, a shorter exercise: the leg strapped in at the start posture (no approach
# move) and the knee moving 15 deg (to 75 deg of flexion) instead of cpm_knee.yaml's 75:
# every period is a ~/step round trip. Offline, a controller with the robot's links only is
# 0.65 deg off on it (0.74 deg on the whole one), 2.6 times the bound of the test; 745
# periods instead of 3323.
START_KNEE = -1.5707963267948966  # cpm_knee.yaml's start posture, -90 deg
SHORT = (*CONTROL, ('exercise.end_posture',
                    [-1.0471975511965976, -1.3089969389957472, 1.5707963267948966]))
PLANT = (('publish_rate', 250.0), ('step_count', PERIOD_STEPS), ('start_paused', True),
         ('command_timeout', 0.0))
SHORT_PLANT = (*PLANT, ('knee.initial_position', START_KNEE))


def _twin(tmp_path, files, control, plant=PLANT):
    domain = fresh_domain()
    plant = node_process([script('llrr-plant'), *ros_args(files, plant)], domain,
                         log=tmp_path / 'plant.log')
    controller = node_process([script('llrr-controller'), *ros_args(files, control)], domain,
                              log=tmp_path / 'controller.log')
    return plant, controller, Harness(domain)


class _Loop:
    """The test's side of the stepped loop: its subscriptions and service clients."""

    def __init__(self, harness):
        from rclpy.event_handler import SubscriptionEventCallbacks
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64, Float64MultiArray, String
        from std_srvs.srv import Trigger

        from llrr_msgs_py.qos import COMMAND_QOS, DESCRIPTION_QOS, STATE_QOS

        self.harness, self.trigger = harness, Trigger
        self.states, self.answers, self.safety, self.matched = {}, 0, [], set()
        node = harness.node
        node.create_subscription(JointState, '/joint_states', self._on_state, STATE_QOS)
        # Both command paths, as the plant takes them: the controller answers each period on
        # one of them (voltages, or one message per joint), chosen as the graph says.
        for topic, msg_type in (('/voltages', Float64MultiArray), ('/hip/voltage', Float64)):
            events = SubscriptionEventCallbacks(
                matched=lambda info, topic=topic: self.matched.add(topic)
                if info.current_count else self.matched.discard(topic))
            node.create_subscription(msg_type, topic, self._on_answer, COMMAND_QOS,
                                     event_callbacks=events)
        for joint in ('knee', 'ankle'):
            node.create_subscription(Float64, f'/{joint}/voltage', lambda _m: None, COMMAND_QOS)
        node.create_subscription(String, '/llrr_controller/safety',
                                 lambda m: self.safety.append(m.data), DESCRIPTION_QOS)
        self.clients = {}

    def _on_answer(self, _msg):
        self.answers += 1

    def _on_state(self, msg):
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        self.states[round(stamp * 1e6)] = np.array(msg.position)  # by stamp: repeats collapse

    def call(self, service, timeout=60.0):
        client = self.clients.get(service)
        if client is None:
            client = self.clients[service] = self.harness.node.create_client(self.trigger,
                                                                             service)
            self.harness.spin_until(client.service_is_ready, timeout=timeout)
        future = client.call_async(self.trigger.Request())
        self.harness.spin_until(future.done, timeout=timeout)
        return future.result()

    def holding(self):
        """Wait until the controller holds the sample at t = 0 and both paths are matched."""
        self.harness.spin_until(lambda: 'holding' in self.safety
                                and self.matched == {'/voltages', '/hip/voltage'}, timeout=60.0)

    def step(self):
        """Step the plant one control period; wait for the controller's answer to it."""
        count = self.answers
        assert self.call('/llrr_plant/step').success
        self.harness.spin_until(lambda: self.answers > count, timeout=30.0)


@pytest.mark.ros
def test_the_ros_controller_refuses_the_exercise_llrr_exercise_refuses(tmp_path):
    files = (LLRR, MEDIAN, KNEE)
    settings = loader.load(files, CONTROL)
    with pytest.raises(MotionRefused) as offline:
        run_exercise(settings.plant.params, settings.control, settings.plant.integration_step)
    assert '27.44 V' in str(offline.value) and '21.60 V' in str(offline.value)
    plant, controller, harness = _twin(tmp_path, files, CONTROL)
    with plant, controller, harness:
        loop = _Loop(harness)
        loop.holding()
        answer = loop.call('/llrr_controller/start')
    assert not answer.success
    assert answer.message == str(offline.value)


@pytest.mark.ros
def test_with_the_small_patient_the_ros_controller_tracks_as_offline(tmp_path):
    files = (LLRR, SMALL, KNEE)
    settings = loader.load(files, (*SHORT, ('knee.initial_position', START_KNEE)))
    offline = run_exercise(settings.plant.params, settings.control,
                           settings.plant.integration_step)
    assert offline.completed
    period = PERIOD_STEPS * settings.plant.integration_step
    plant, controller, harness = _twin(tmp_path, files, SHORT, SHORT_PLANT)
    with plant, controller, harness:
        loop = _Loop(harness)
        loop.holding()
        answer = loop.call('/llrr_controller/start')
        assert answer.success, answer.message
        # The exercise starts on the controller's clock, the newest stamp plus the wall time
        # since it came: some whole periods and a fraction after t = 0 of the paused plant.
        # Step until it has completed, then offline's tail and a margin (the completion is
        # reported the period it happens or later; the alignment below needs the tail).
        while 'holding: exercise completed' not in loop.safety:
            loop.step()
            assert len(loop.states) < 20 * len(offline.time), \
                f'the exercise never completed: {loop.safety}'
        for _ in range(round(TAIL / period) + 25):
            loop.step()
    stamps = sorted(loop.states)
    ros = np.array([loop.states[s] for s in stamps])
    assert np.allclose(np.diff(stamps), period * 1e6, atol=1.0), 'a period was skipped'
    # Align offline's start with the ROS run's (the whole periods held before it), past the
    # settling of what the hold left: the leg sags a little while held before the start, and
    # the loop's slowest mode (integral over proportional gain, ki / kp = 5-6 /s) has decayed
    # that to under 1 % a second later.
    settle = round(1.0 / period)
    offline_after = offline.position[settle:]
    gaps = [np.max(np.abs(ros[n + settle:n + len(offline.position)] - offline_after))
            for n in range(len(ros) - len(offline.position) + 1)]
    gap = min(gaps)
    # What remains: the start fell within a period, so the reference (and the leg after it)
    # runs up to one period ahead of offline's, at most the fastest joint speed times a
    # period; twice that for what the settled hold left. A controller with another model of
    # the leg differs by its feedforward's error (0.7 deg on the knee with the robot's
    # links only, three times this bound; 0.03 deg with the loaded model).
    bound = 2.0 * np.max(np.abs(offline.velocity)) * period
    assert gap <= bound, (math.degrees(gap), math.degrees(bound))
