"""The controller node ``llrr-controller``: the ROS face of :mod:`llrr_sim.control`.

It only translates: ROS parameters (``exercise.*``, ``controller.*``, ``safety.*``) -> a
:class:`~llrr_sim.control.config.ControlConfig`; ``joint_states`` / ``motor_states`` ->
the measurement of :class:`~llrr_sim.control.controller.Controller`; a timer at
``controller.control_rate`` -> its ``step`` -> ``voltages`` or ``<joint>/voltage``
(:func:`combined_path`); ``joint_trajectory`` ->
``follow``; services ``~/start``, ``~/stop``, ``~/reset_fault``, ``~/emergency_stop`` (also a
``std_msgs/Bool`` topic), ``~/protective_stop``; its reference, error and
safety state -> ``~/reference``, ``~/error`` (``sensor_msgs/JointState``), ``~/safety``
(``std_msgs/String``, latched) and ``/diagnostics``.

The controller's model of the robot (for the feedforward and the motor check) is the plant
the one loader (:mod:`llrr_sim.loader`) builds from the ``llrr_plant`` sections of the node's
``--params-file`` files, patient included: the file the twin runs on, or the identified
parameters of a real robot.

Clocks (:class:`~llrr_sim.control.runtime.PeriodClock`, ROS-free): the controller runs on the
joint states' clock, one control period per fresh joint state at least a period after the
last one controlled. The voltage answers the state it was computed from at once, whatever the
real-time factor of a twin. The spin loop asks it about stale states
(:meth:`ControllerNode.turn`, no timer): when none is fresh for ``safety.sensor_timeout`` of
wall time, it runs the period itself, once per control period, which latches the fault and
holds the leg against gravity.

Cost at 1 kHz (docs/control.md): states are read straight from their CDR bytes, commands
go out pre-serialized (:mod:`llrr_msgs_py.serialized`), in one write per period where the
driver takes ``voltages`` (:func:`combined_path`), ``motor_states`` are taken once per
period instead of dispatched per message (:class:`~llrr_sim.nodes.polled.PolledSubscription`),
and the monitor
topics are published only while someone listens.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Mapping, Sequence, Set
from typing import Any, Final

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.event_handler import PublisherEventCallbacks, QoSPublisherMatchedInfo
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import HistoryPolicy, QoSProfile
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64, Float64MultiArray, String
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from llrr_msgs_py import names
from llrr_msgs_py.conversions import MessageError, seconds
from llrr_msgs_py.qos import (
    COMMAND_QOS,
    COMMAND_WRITER_QOS,
    DESCRIPTION_QOS,
    DIAGNOSTICS_QOS,
    STATE_QOS,
)
from llrr_msgs_py.serialized import (
    Float64Bytes,
    JointStateBytes,
    JointStateReader,
    VoltagesBytes,
)
from llrr_sim import schema
from llrr_sim.control import config as control_config
from llrr_sim.control.controller import Controller, steps_per_period
from llrr_sim.control.runtime import PeriodClock
from llrr_sim.control.safety import MotionRefused
from llrr_sim.control.trajectory import Motion, waypoint_motion
from llrr_sim.loader import PlantSettings, load_plant, rule_warnings
from llrr_sim.model import warmup
from llrr_sim.model.params import PlantParams
from llrr_sim.nodes.declare import DeclaredParameters, NodeHelp, command_line, ros_arguments
from llrr_sim.nodes.polled import PolledSubscription, read_joint_state
from llrr_sim.nodes.shutdown import events_executor, start_node
from llrr_sim.nodes.startup import start_parameter_services
from llrr_sim.paramfile import ParamsFileError
from llrr_sim.schema import ParameterSpec

REFERENCE_TOPIC: Final = '~/reference'
ERROR_TOPIC: Final = '~/error'
_DIAGNOSTICS_PERIOD: Final = 1.0
#: Seconds of samples without their own motor state before the node warns.
UNPAIRED_WARNING = 1.0
#: Motor states kept to pair with the joint states of their stamp: a node this many samples
#: behind its joint states still judges each with its current.
MOTOR_STATE_DEPTH: Final = 16
#: ``joint_states`` as the plant offers them, the newest kept.
NEWEST_STATE_QOS: Final = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                                     reliability=STATE_QOS.reliability,
                                     durability=STATE_QOS.durability)
#: ~/reference and ~/error go out every this many control periods (100 Hz at 1 kHz).
_MONITOR_DIVIDER: Final = 10
_ZEROS: Final = np.zeros(3)
#: The node name the ROS graph gives an endpoint whose node it has not learnt yet.
_UNKNOWN_NODE: Final = '_NODE_NAME_UNKNOWN_'
#: While the graph lacks a command subscription's node, look again this often (s).
_PATH_RECHECK: Final = 0.05


def parameter_specs() -> tuple[ParameterSpec, ...]:
    """Return the node's parameters: every declared field of :mod:`llrr_sim.control.config`."""
    return schema.specs(control_config.ControlConfig())


PARAMETER_SPECS: Final = parameter_specs()

HELP: Final = NodeHelp(
    prog='llrr-controller',
    summary='The LLRR joint controller: PID + model feedforward with a latching safety '
            'monitor. Subscribes joint_states, motor_states and joint_trajectory '
            '(trajectory_msgs/JointTrajectory), publishes voltages at '
            'controller.control_rate (<joint>/voltage to a driver without it), '
            '~/reference, ~/error, ~/safety and /diagnostics; '
            'services ~/start (the configured exercise), ~/stop, ~/reset_fault, '
            '~/emergency_stop (also a std_msgs/Bool topic), ~/protective_stop. The model '
            'comes from the llrr_plant sections of its params files.',
    specs=PARAMETER_SPECS,
    examples=(
        'llrr-controller --ros-args --params-file config/llrr.yaml '
        '--params-file config/cpm_knee.yaml',
        'llrr controller start   (or: ros2 service call /llrr_controller/start '
        'std_srvs/srv/Trigger)',
        'llrr controller move knee=-60 --time 2; llrr controller status',
    ),
    docs='docs/control.md')


def plant_model(params_files: Sequence[str]) -> PlantSettings:
    """Return the controller's model: the plant ``llrr-exercise`` builds from the same files.

    :raises ParamsFileError, ParameterError: for an unreadable file or a bad value.
    """
    return load_plant(params_files)


def _load_kernels(plant: PlantParams, config: control_config.ControlConfig) -> None:
    # Load (or compile) the control kernels now, not in the first control period.
    rehearsal = Controller(plant, config)
    rehearsal.step(0.0, [j.initial_position for j in plant.joints], np.zeros(3))
    try:
        rehearsal.plan_exercise()
    except MotionRefused:
        pass


class ControllerNode(Node):
    """The joint controller behind the topics a real motor driver honours."""

    def __init__(self, *, argv: Sequence[str] = (), **kwargs: Any) -> None:
        """Read the model, declare the parameters, create the ROS interfaces.

        :raises ParameterError: if a parameter breaks a rule.
        :raises UnknownParameterError: for a parameter the controller does not have.
        """
        super().__init__(names.CONTROLLER_NODE, start_parameter_services=False, **kwargs)
        command_line_args = [*argv, *(kwargs.get('cli_args') or ())]
        files = ros_arguments(command_line_args, self.get_name()).params_files
        model = plant_model(files)
        self._plant, self._integration_step = model.params, model.integration_step
        for warning in model.warnings:
            self.get_logger().warning(warning)
        self._declared = DeclaredParameters(
            self, PARAMETER_SPECS, self._build, self._apply, argv=command_line_args,
            before_build=lambda: warmup.ensure_compiled(self.get_logger().info))
        self._controller = Controller(self._plant, self._declared.config)
        self._warn_rules(self._declared.config)
        _load_kernels(self._plant, self._declared.config)
        self._position = np.full(3, math.nan)
        self._velocity = np.full(3, math.nan)
        self._currents: dict[float, np.ndarray] = {}  # by stamp, the newest last
        self._unpaired = 0  # periods without the current of their own stamp
        self._paired_at = math.inf  # stamp of the last sample controlled with its current
        self._timing = PeriodClock(time.monotonic)
        self._safety_text = ''
        self._safety_key = b''
        self._periods = 0

        # States come in and commands go out as CDR bytes (llrr_msgs_py.serialized): the
        # Python messages cost more than the control law at 1 kHz.
        self._reader = JointStateReader()
        self._voltage_cdr, self._voltages_cdr = Float64Bytes(), VoltagesBytes()
        self._reference_cdr, self._error_cdr = JointStateBytes(), JointStateBytes()
        # One write per period on `voltages` when that reaches every driver (combined_path),
        # else one per joint; chosen again whenever a command topic's subscriptions change.
        matched = PublisherEventCallbacks(matched=self._on_command_matched)
        self._pub_voltages = self.create_publisher(
            Float64MultiArray, names.VOLTAGES, COMMAND_WRITER_QOS, event_callbacks=matched)
        self._pub_voltage = [self.create_publisher(Float64, names.voltage_topic(j),
                                                   COMMAND_WRITER_QOS, event_callbacks=matched)
                             for j in names.JOINT_NAMES]
        self._combined = False
        self._path_check = math.inf  # steady time to choose the command path again
        self._pub_reference = self.create_publisher(JointState, REFERENCE_TOPIC, STATE_QOS)
        self._pub_error = self.create_publisher(JointState, ERROR_TOPIC, STATE_QOS)
        self._pub_safety = self.create_publisher(String, names.SAFETY_TOPIC, DESCRIPTION_QOS)
        self._pub_diagnostics = self.create_publisher(
            DiagnosticArray, names.DIAGNOSTICS, DIAGNOSTICS_QOS)
        # The newest joint state only: a node that fell behind (a loaded machine) controls the
        # leg where it is now, not through a backlog of old samples.
        self.create_subscription(JointState, names.JOINT_STATES, self._on_joint_states,
                                 NEWEST_STATE_QOS, raw=True)
        self._motor_states = PolledSubscription(self, JointState, names.MOTOR_STATES, STATE_QOS,
                                                depth=MOTOR_STATE_DEPTH)
        self.create_subscription(JointTrajectory, names.JOINT_TRAJECTORY, self._on_trajectory,
                                 COMMAND_QOS)
        for service, action in ((names.START_SERVICE, self._start),
                                (names.STOP_SERVICE, self._stop),
                                (names.RESET_FAULT_SERVICE, self._reset_fault),
                                (names.EMERGENCY_STOP, self._emergency_stop),
                                (names.PROTECTIVE_STOP_SERVICE, self._protective_stop)):
            self.create_service(Trigger, service, self._service(action))
        self.create_subscription(Bool, names.EMERGENCY_STOP, self._on_emergency_stop,
                                 COMMAND_QOS)
        self.create_timer(_DIAGNOSTICS_PERIOD, self._publish_diagnostics)
        self._choose_command_path()
        self._publish_safety()
        self.get_logger().info(
            f'ready: {self.get_fully_qualified_name()} at '
            f'{self._declared.config.controller.control_rate:g} Hz, feedforward '
            f'{self._declared.config.controller.feedforward}; model from '
            f'{", ".join(files) or "defaults (Table 2)"}')
        start_parameter_services(self)  # last: the sign that every service is up

    def destroy_node(self) -> None:
        """Destroy the polled subscription, then the node."""
        self._motor_states.destroy()
        super().destroy_node()

    # -- parameters ---------------------------------------------------------------------
    def _build(self, values: Mapping[str, Any]) -> control_config.ControlConfig:
        config = control_config.from_flat(values)
        steps_per_period(config.controller.control_rate, self._integration_step)
        return config

    def _apply(self, _old: control_config.ControlConfig, new: control_config.ControlConfig,
               changed: tuple[str, ...]) -> None:
        self._controller.configure(new)
        self.get_logger().info(f'parameters set: {", ".join(changed)}')
        self._warn_rules(new)

    def _warn_rules(self, config: control_config.ControlConfig) -> None:
        for warning in rule_warnings(config.safety):
            self.get_logger().warning(warning)

    # -- inputs -------------------------------------------------------------------------
    def _on_joint_states(self, data: bytes) -> None:
        read = self._reader.rows(data)  # laid out as the plant's: the rows, no message
        if read is None:
            self._on_other_joint_states(data)
            return
        stamp, rows = read
        self._measured(stamp, rows[0], rows[1])

    def _on_other_joint_states(self, data: bytes) -> None:
        try:
            arrays = read_joint_state(self._reader, data)
        except MessageError as error:
            self.get_logger().warning(f'joint_states ignored: {error}',
                                      throttle_duration_sec=1.0)
            return
        if arrays.position is None or arrays.velocity is None:
            self.get_logger().warning('joint_states ignored: no position or velocity',
                                      throttle_duration_sec=1.0)
            return
        self._measured(arrays.time, arrays.position, arrays.velocity)

    def _measured(self, stamp: float, position: np.ndarray, velocity: np.ndarray) -> None:
        due = self._timing.measured(stamp, self._controller.config.controller.control_period)
        if due is None:
            return  # not fresh: a paused plant repeats its last sample
        self._position, self._velocity = position, velocity
        if due:
            self._control(stamp)

    def _take_motor_states(self) -> None:
        currents = self._currents
        for data in self._motor_states.taken():
            # The plant's motor_states carry the currents in effort.
            read = self._reader.rows(data)
            if read is not None:
                currents[read[0]] = read[1][2]
                continue
            try:
                arrays = read_joint_state(self._reader, data)
            except MessageError:
                continue
            if arrays.effort is not None:
                currents[arrays.time] = arrays.effort
        while len(currents) > MOTOR_STATE_DEPTH:
            del currents[next(iter(currents))]

    def _paired_current(self) -> np.ndarray | None:
        """Return the current of the sample being controlled, None if it has none (yet).

        ``motor_states`` comes on a topic of its own, which DDS does not order with
        ``joint_states``: the node keeps the last :data:`MOTOR_STATE_DEPTH` motor states by
        stamp, and judges a sample with the current of its own stamp. One whose motor state
        has not come runs without a current (its current rules rest once): the last
        sample's current would be judged as this one's, and look like a driver fault.
        The plant publishes motor_states first, so that this is rare.
        """
        self._take_motor_states()
        stamp = self._timing.sample_time
        current = self._currents.get(stamp)
        if current is not None or not self._currents:  # none: a driver without them
            self._paired_at = stamp
            return current
        self._unpaired += 1
        if stamp - self._paired_at > UNPAIRED_WARNING:
            self.get_logger().warning(
                f'no motor_states stamped as its joint_states for {UNPAIRED_WARNING:g} s: '
                'the current rules rest (a driver must stamp both alike)',
                throttle_duration_sec=10.0)
        return None

    def _on_trajectory(self, msg: JointTrajectory) -> None:
        now = self._timing.now()
        controller = self._controller
        if not msg.points:  # joint_trajectory_controller: an empty trajectory stops
            controller.stop(now)
            return
        try:
            motion = _trajectory_motion(msg, controller.reference_state(now))
            controller.follow(now, motion)
        except (ValueError, MotionRefused) as error:
            self.get_logger().error(f'joint_trajectory refused: {error}')
            return
        self.get_logger().info(f'following a trajectory of {len(msg.points)} points, '
                               f'{motion.duration:.3g} s')

    # -- services -----------------------------------------------------------------------
    def _start(self) -> str:
        motion = self._controller.start_exercise(self._timing.now())
        reps = self._controller.config.exercise.repetitions
        return f'exercise started: {reps} repetitions, {motion.duration:.3g} s'

    def _stop(self) -> str:
        self._controller.stop(self._timing.now())
        return 'stopping'

    def _reset_fault(self) -> str:
        self._controller.reset_fault()
        return 'fault reset; holding the current posture (~/start to move)'

    def _emergency_stop(self) -> str:
        self._controller.emergency_stop(self._timing.now())
        return f'emergency stop: {self._controller.fault_text()}'

    def _protective_stop(self) -> str:
        self._controller.protective_stop(self._timing.now())
        return f'protective stop: {self._controller.fault_text()}'

    def _on_emergency_stop(self, msg: Bool) -> None:
        if msg.data:
            self._controller.emergency_stop(self._timing.now(), engaged=True)
            self.get_logger().error(f'emergency stop engaged: {self._controller.fault_text()}')
        else:
            self._controller.release_emergency_stop()
            self.get_logger().info('emergency stop released (still latched: ~/reset_fault)')
        self._publish_safety()

    def _service(self, action: Callable[[], str]
                 ) -> Callable[[Trigger.Request, Trigger.Response], Trigger.Response]:
        def serve(_request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
            try:
                response.success, response.message = True, action()
            except MotionRefused as refusal:
                response.success, response.message = False, str(refusal)
            self.get_logger().info(f'{response.message}')
            self._publish_safety()
            return response

        return serve

    # -- the command path ---------------------------------------------------------------
    def _on_command_matched(self, _info: QoSPublisherMatchedInfo) -> None:
        self._choose_command_path()

    def _choose_command_path(self) -> None:
        """Choose ``voltages`` or the per-joint topics by :func:`combined_path`.

        On a matched event, and again (:meth:`turn`) while the graph does not know every
        subscription's node (it may learn it after the subscription matched): until then
        the commands go per joint.
        """
        nodes = [self._subscriber_nodes(p) for p in (self._pub_voltages, *self._pub_voltage)]
        known = [n for n in nodes if n is not None]
        self._path_check = math.inf if len(known) == len(nodes) \
            else time.monotonic() + _PATH_RECHECK
        combined = len(known) == len(nodes) and self._pub_voltages.get_subscription_count() > 0 \
            and combined_path(known[0], known[1:])
        if combined != self._combined:
            self._combined = combined
            self.get_logger().info(f'commands on {self._command_topics()}')

    def _subscriber_nodes(self, publisher: Publisher) -> set[tuple[str, str]] | None:
        """Return the nodes subscribing, or None if the graph does not know them all yet."""
        endpoints = self.get_subscriptions_info_by_topic(publisher.topic_name)
        if len(endpoints) < publisher.get_subscription_count() or any(
                e.node_name == _UNKNOWN_NODE for e in endpoints):
            return None
        return {(e.node_namespace, e.node_name) for e in endpoints}

    def _command_topics(self) -> str:
        publishers = [self._pub_voltages] if self._combined else self._pub_voltage
        return ', '.join(p.topic_name for p in publishers)

    # -- the loop -----------------------------------------------------------------------
    def turn(self) -> float:
        """Run a control period if the joint states are stale; return the seconds until due.

        The process spins with it (``NodeProcess.spin_until_stopped``): the executor waits
        that long for a callback, so no 1 kHz timer wakes the node while states come in.
        Stale (none fresh for ``sensor_timeout``), it runs one period per control period,
        after one executor turn without waiting: a process that was not scheduled for that
        long may find fresh states queued, and they are not stale. While the graph does
        not know every command subscription's node, it chooses the command path again
        every ``_PATH_RECHECK``.
        """
        now = time.monotonic()
        if now >= self._path_check:
            self._choose_command_path()
        config = self._controller.config
        stale, wait = self._timing.watch(self._controller.mode != 'waiting',
                                        config.safety.sensor_timeout,
                                        config.controller.control_period)
        if stale:
            self._control(self._timing.now())
        return min(wait, self._path_check - now)

    def _control(self, now: float) -> None:
        controller = self._controller
        volts = controller.step(now, self._position, self._velocity, self._paired_current(),
                                stamp=self._timing.sample_time)
        if controller.mode == 'waiting':
            return  # nothing measured yet: command nothing
        if self._combined:
            self._pub_voltages.publish(self._voltages_cdr.pack(volts))
        else:
            for pub, value in zip(self._pub_voltage, volts, strict=True):
                pub.publish(self._voltage_cdr.pack(value))
        self._publish_safety()
        self._periods += 1
        if self._periods % _MONITOR_DIVIDER:
            return
        # Only for a listener: the monitor topics cost as much as the commands otherwise.
        reference = self._pub_reference.get_subscription_count()
        error = self._pub_error.get_subscription_count()
        if not (reference or error):
            return
        stamp = self.get_clock().now().nanoseconds * 1e-9
        if reference:
            self._pub_reference.publish(self._reference_cdr.pack(
                stamp, controller.reference, controller.reference_velocity, volts))
        if error:
            self._pub_error.publish(self._error_cdr.pack(
                stamp, controller.error, _ZEROS, _ZEROS))

    def _publish_safety(self) -> None:
        controller = self._controller
        key = controller.status_key
        if key == self._safety_key:
            return  # the text depends on nothing else: it has not changed
        self._safety_key = key
        text = f'{controller.mode}: {controller.fault_text()}' if controller.fault \
            else controller.mode
        if controller.completed and controller.mode == 'holding':
            text = 'holding: exercise completed'
        if text != self._safety_text:
            self._safety_text = text
            self._pub_safety.publish(String(data=text))
            if controller.fault:
                self.get_logger().error(f'safety fault: {controller.fault_text()}; holding '
                                        'the leg (call ~/reset_fault)')

    def _publish_diagnostics(self) -> None:
        controller = self._controller
        values = [KeyValue(key='mode', value=controller.mode),
                  KeyValue(key='command topics', value=self._command_topics()),
                  KeyValue(key='rejected non-finite', value=str(controller.rejected)),
                  KeyValue(key='control periods', value=str(self._periods)),
                  KeyValue(key='periods without their current', value=str(self._unpaired)),
                  KeyValue(key='safety events', value=str(len(controller.events)))]
        values += [KeyValue(key=f'{joint} error [rad]', value=f'{error:.6f}')
                   for joint, error in zip(names.JOINT_NAMES, controller.error, strict=True)]
        values += [KeyValue(key=f'{joint} heat [I2t]', value=f'{heat:.4f}')
                   for joint, heat in zip(names.JOINT_NAMES, controller.heat, strict=True)]
        if controller.stop_category is not None:
            values.append(KeyValue(key='stop category', value=str(controller.stop_category)))
        angle = controller.stopping_angle
        if angle is not None:
            values.append(KeyValue(key='drivers off', value=str(controller.drivers_off)))
            values.append(KeyValue(key='stop complete', value=str(controller.stop_complete)))
            values += [KeyValue(key=f'{joint} stopping angle [deg]',
                                value=f'{math.degrees(a):.3f}')
                       for joint, a in zip(names.JOINT_NAMES, angle, strict=True)]
        if controller.fault:
            level, message = DiagnosticStatus.ERROR, controller.fault_text()
        elif controller.mode == 'waiting':
            level, message = DiagnosticStatus.WARN, 'no joint states yet'
        else:
            level, message = DiagnosticStatus.OK, controller.mode
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [DiagnosticStatus(level=level, name=f'{names.CONTROLLER_NODE}: safety',
                                       message=message, hardware_id='llrr_sim',
                                       values=values)]
        self._pub_diagnostics.publish(msg)


def combined_path(combined: Set[tuple[str, str]],
                  per_joint: Sequence[Set[tuple[str, str]]]) -> bool:
    """Return whether a period's voltages go out on ``voltages`` alone.

    Yes when some node subscribes ``voltages`` and every node subscribing a per-joint
    topic subscribes it too (the twin takes both). Otherwise per joint: a real driver with
    only the per-joint topics is driven unchanged, even with a monitor on ``voltages``
    beside it. Never both: no driver gets a period's voltages twice.

    :param combined: the nodes (namespace, name) subscribing ``voltages``.
    :param per_joint: for each ``<joint>/voltage``, the nodes subscribing it.
    """
    return bool(combined) and all(nodes <= combined for nodes in per_joint)


def _trajectory_motion(msg: JointTrajectory,
                       reference: tuple[np.ndarray, np.ndarray, np.ndarray]) -> Motion:
    """Return the motion of ``msg`` from the reference state; joints not named hold."""
    position, velocity, acceleration = reference
    index = {name: k for k, name in enumerate(msg.joint_names)}
    unknown = sorted(set(index) - set(names.JOINT_NAMES))
    if unknown:
        raise ValueError(f'unknown joints {", ".join(unknown)}')
    times, positions, velocities = [], [], []
    for point in msg.points:
        t = seconds(point.time_from_start)
        if not math.isfinite(t) or t <= (times[-1] if times else 0.0):
            raise ValueError('time_from_start must increase strictly from > 0')
        goal, speed = position.copy(), np.zeros(3)
        for j, joint in enumerate(names.JOINT_NAMES):
            if joint in index:
                goal[j] = point.positions[index[joint]]
                if len(point.velocities):
                    speed[j] = point.velocities[index[joint]]
        if not (np.all(np.isfinite(goal)) and np.all(np.isfinite(speed))):
            raise ValueError('positions and velocities must be finite')
        times.append(t)
        positions.append(goal)
        velocities.append(speed if len(point.velocities) else None)
    return waypoint_motion(position, velocity, acceleration, times, positions, velocities)


def main(args: Sequence[str] | None = None) -> int:
    """Run the controller node until SIGINT/SIGTERM; a bad invocation exits with status 2."""
    _options, argv = command_line(HELP, args)
    started = start_node(lambda context: ControllerNode(context=context, argv=argv),
                         HELP.prog, argv, (ParamsFileError,), executor=events_executor)
    return 1 if started is None else started.spin_until_stopped(started.node.turn)


if __name__ == '__main__':
    sys.exit(main())
