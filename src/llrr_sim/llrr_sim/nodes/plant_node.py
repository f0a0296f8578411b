"""The plant node ``llrr-plant``: the twin runtime behind the topics of :mod:`llrr_msgs_py`.

It only translates: ROS parameters -> one typed config (built by the one loader,
:func:`llrr_sim.loader.node_config`, as every tool builds its plant, through
:class:`~llrr_sim.nodes.declare.DeclaredParameters`), voltage messages -> commands of the
:class:`~llrr_sim.twin.runtime.TwinRuntime`, its ``wait_ns()`` -> how long the executor
waits before its next ``tick()``, the samples it returns -> ``joint_states``,
``motor_states``, ``telemetry`` and ``/clock`` (published pre-serialized,
:mod:`llrr_msgs_py.serialized`, and only while someone reads them), services -> its
requests, and its reports -> ``/diagnostics``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any, Final

import numpy as np
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.context import Context
from rclpy.event_handler import PublisherEventCallbacks, QoSPublisherMatchedInfo
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, String
from std_srvs.srv import Trigger

from llrr_msgs_py import names
from llrr_msgs_py.qos import (
    CLOCK_QOS,
    COMMAND_QOS,
    DESCRIPTION_QOS,
    DIAGNOSTICS_QOS,
    STATE_QOS,
)
from llrr_msgs_py.serialized import ClockBytes, JointStateBytes, TelemetryBytes
from llrr_sim.faults.spec import FaultError, parse_faults
from llrr_sim.loader import node_config
from llrr_sim.model import sampling
from llrr_sim.nodes.declare import DeclaredParameters, NodeHelp, command_line, ros_arguments
from llrr_sim.nodes.shutdown import events_executor, start_node
from llrr_sim.nodes.startup import start_parameter_services
from llrr_sim.twin.commands import Verdict
from llrr_sim.twin.config import PARAMETER_SPECS, TwinConfig
from llrr_sim.twin.runtime import (
    Answer,
    Output,
    Report,
    RunState,
    TwinRuntime,
    ensure_compiled,
)
from llrr_sim.urdf import urdf

_WARN_PERIOD: Final = 1.0
_DIAGNOSTICS_PERIOD: Final = 1.0

HELP: Final = NodeHelp(
    prog='llrr-plant',
    summary='The LLRR digital twin: the 3-DOF leg model behind ROS 2 topics. Subscribes to '
            '<joint>/voltage and voltages (all three at once), '
            'publishes joint_states, motor_states, telemetry, /clock, '
            'robot_description and /diagnostics; services ~/reset, ~/pause, ~/resume, '
            '~/step. Unknown parameters are refused (exit 2).',
    specs=PARAMETER_SPECS,
    examples=(
        'llrr-plant --ros-args --params-file config/llrr.yaml',
        'llrr-plant --ros-args --params-file config/llrr.yaml -p real_time_factor:=0.0',
        'llrr-plant --ros-args -r __ns:=/llrr -p start_paused:=true -p hip.mass:=2.5',
    ),
    docs='docs/interface.md (topics, services, parameters), docs/architecture.md')


class _StateTopic:
    """A state publisher that knows how many subscriptions it has matched.

    Kept by its matched events: a topic nobody reads costs nothing to skip (packing and
    publishing a sample nobody receives took a few microseconds per topic and sample).
    """

    def __init__(self, node: Node, msg_type: type, topic: str, qos: QoSProfile) -> None:
        self.publisher: Publisher = node.create_publisher(
            msg_type, topic, qos, event_callbacks=PublisherEventCallbacks(matched=self._matched))
        self.readers = self.publisher.get_subscription_count()

    def _matched(self, info: QoSPublisherMatchedInfo) -> None:
        self.readers = info.current_count


class PlantNode(Node):
    """The digital twin of the leg, paced to the wall clock.

    Its process spins with :meth:`turn` (``NodeProcess.spin_until_stopped``): the twin
    ticks only when a sample is due, and the executor sleeps in between, woken by commands
    and requests. No timer drives the physics.
    """

    def __init__(self, *, argv: Sequence[str] = (), **kwargs: Any) -> None:
        """Load the model kernels, declare the parameters, create the ROS interfaces.

        :param argv: the command line the context was initialised with (the ready line
            names its params files; unknown parameters are traced back to it).
        :raises ParameterError: if the parameters given at start-up break a rule.
        :raises UnknownParameterError: for a parameter the plant does not have.
        """
        super().__init__(names.PLANT_NODE, start_parameter_services=False, **kwargs)
        command_line_args = [*argv, *(kwargs.get('cli_args') or ())]
        self._params_files = ros_arguments(command_line_args, self.get_name()).params_files
        # The kernels load (or compile, saying so) once the parameter names are known good
        # and before the first model is built: no publisher exists yet, nothing comes late.
        self._declared = DeclaredParameters(
            self, PARAMETER_SPECS, node_config, self._apply, argv=command_line_args,
            before_build=lambda: ensure_compiled(self.get_logger().info))
        self._twin = TwinRuntime(self._declared.config, time.monotonic_ns)
        self._ready = False
        self._description_due = True
        self._logged_fault = ''
        self._told_acted = math.nan  # the faults' first action last published on ~/faults
        self._joint_states_cdr, self._motor_states_cdr = JointStateBytes(), JointStateBytes()
        self._telemetry_cdr, self._clock_cdr = TelemetryBytes(), ClockBytes()

        self._joint_states = _StateTopic(self, JointState, names.JOINT_STATES, STATE_QOS)
        self._motor_states = _StateTopic(self, JointState, names.MOTOR_STATES, STATE_QOS)
        self._telemetry = _StateTopic(self, Float64MultiArray, names.TELEMETRY, STATE_QOS)
        self._sim_clock = _StateTopic(self, Clock, names.CLOCK, CLOCK_QOS)
        self._pub_description = self.create_publisher(
            String, names.ROBOT_DESCRIPTION, DESCRIPTION_QOS)
        self._pub_diagnostics = self.create_publisher(
            DiagnosticArray, names.DIAGNOSTICS, DIAGNOSTICS_QOS)
        self.create_subscription(Float64MultiArray, names.VOLTAGES,
                                 lambda msg: self._on_voltages(msg.data), COMMAND_QOS)
        for index, joint in enumerate(names.JOINT_NAMES):
            self.create_subscription(
                Float64, names.voltage_topic(joint),
                lambda msg, index=index: self._on_command(index, msg.data), COMMAND_QOS)
            # Twin only (docs/control.md): a disturbance a real driver has no topic for.
            self.create_subscription(
                Float64, names.external_torque_topic(joint),
                lambda msg, index=index: self._on_torque(index, msg.data), COMMAND_QOS)
        for service, request in ((names.RESET_SERVICE, self._twin.reset),
                                 (names.PAUSE_SERVICE, self._twin.pause),
                                 (names.RESUME_SERVICE, self._twin.resume),
                                 (names.STEP_SERVICE, self._twin.step)):
            self.create_service(Trigger, service, self._service(request))
        self.create_timer(_DIAGNOSTICS_PERIOD, self._publish_diagnostics)
        # Twin only, like the external torque: faults in, their removal, those in force.
        self._pub_faults = self.create_publisher(String, names.FAULTS_TOPIC, DESCRIPTION_QOS)
        self.create_subscription(String, names.INJECT_FAULT_TOPIC,
                                 lambda msg: self._on_faults(msg.data), COMMAND_QOS)
        self.create_service(Trigger, names.CLEAR_FAULTS_SERVICE,
                            self._service(self._twin.clear_faults))
        self._publish_faults('no faults')
        start_parameter_services(self)  # last: the sign that every service is up

    # -- parameters ---------------------------------------------------------------------
    def _apply(self, old: TwinConfig, new: TwinConfig, changed: tuple[str, ...]) -> None:
        self._twin.configure(new)
        if new.plant != old.plant:
            self._description_due = True
        values = self._declared.values
        self.get_logger().info('parameters set: ' + ', '.join(
            f'{name}={values[name]!r}' for name in changed))

    # -- commands and requests ----------------------------------------------------------
    # Each input warns from its own line: rclpy throttles a warning per call site.
    def _on_command(self, joint: int, volts: float) -> None:
        topic = names.voltage_topic(names.JOINT_NAMES[joint])
        verdict = self._twin.receive(joint, volts)
        if verdict is Verdict.REJECTED:
            self.get_logger().warning(
                f'{topic}: rejected non-finite command {volts!r}; holding the last finite one',
                throttle_duration_sec=_WARN_PERIOD)
        elif verdict is Verdict.OVER_SUPPLY:
            self.get_logger().warning(self._clamped(topic, repr(volts)),
                                      throttle_duration_sec=_WARN_PERIOD)

    def _on_voltages(self, volts: Sequence[float]) -> None:
        verdict = self._twin.receive_all(volts)
        if verdict is Verdict.REJECTED:
            self.get_logger().warning(
                f'{names.VOLTAGES}: rejected {list(volts)!r}: needs {len(names.JOINT_NAMES)} '
                f'finite values ({", ".join(names.JOINT_NAMES)}); holding the last valid ones',
                throttle_duration_sec=_WARN_PERIOD)
        elif verdict is Verdict.OVER_SUPPLY:
            self.get_logger().warning(self._clamped(names.VOLTAGES, repr(list(volts))),
                                      throttle_duration_sec=_WARN_PERIOD)

    def _clamped(self, topic: str, shown: str) -> str:
        return (f'{topic}: {shown} V beyond the supply, clamped to '
                f'+-{self._twin.params.supply_voltage} V')

    def _on_torque(self, joint: int, torque: float) -> None:
        if not self._twin.push(joint, torque):
            self.get_logger().warning(
                f'{names.JOINT_NAMES[joint]}/external_torque: rejected non-finite {torque!r}',
                throttle_duration_sec=_WARN_PERIOD)

    def _on_faults(self, text: str) -> None:
        try:
            faults = parse_faults(yaml.safe_load(text), names.INJECT_FAULT_TOPIC)
        except yaml.YAMLError:
            message = f'{names.INJECT_FAULT_TOPIC}: not YAML or JSON: {text!r}'
        except FaultError as error:
            message = str(error)
        else:
            answer = self._twin.inject_faults(faults)
            self.get_logger().info(answer.message)
            self._publish_faults(answer.message)
            return
        self.get_logger().warning(f'fault refused: {message}')
        self._publish_faults(f'refused: {message}')

    def _publish_faults(self, message: str) -> None:
        acted = self._twin.fault_acted
        self._told_acted = acted
        self._pub_faults.publish(String(data=json.dumps(
            {'faults': [fault.describe() for fault in self._twin.faults], 'message': message,
             'acted': acted if math.isfinite(acted) else None})))

    def _service(self, request: Callable[[], Answer]
                 ) -> Callable[[Trigger.Request, Trigger.Response], Trigger.Response]:
        def serve(_request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
            answer = request()
            for output in answer.outputs:
                self._publish(output)
            if request in (self._twin.clear_faults, self._twin.reset):
                self._publish_faults(answer.message)
            response.success, response.message = answer.accepted, answer.message
            return response

        return serve

    # -- the loop -----------------------------------------------------------------------
    def turn(self) -> float:
        """Tick the twin if a tick is due and publish; return the seconds it may wait now.

        The spin loop waits that long in the executor, which runs callbacks meanwhile, and
        calls again after each one (a request may make a tick due at once).
        """
        if self._twin.wait_ns() == 0:
            self._tick()
        return self._twin.wait_ns() * 1e-9

    def _tick(self) -> None:
        if not self._ready:
            self._ready = True
            self._log_ready()
        if self._description_due:
            self._description_due = False
            self._pub_description.publish(String(data=urdf(self._twin.params)))
        for output in self._twin.tick():
            self._publish(output)
        acted = self._twin.fault_acted
        if math.isfinite(acted) and acted != self._told_acted:
            self._publish_faults(f'faults first acted at t = {acted:.9g} s')
        fault = self._twin.fault
        if fault != self._logged_fault:
            self._logged_fault = fault
            if fault:
                self.get_logger().error(f'{fault}; paused, not publishing it (call reset)')

    def _log_ready(self) -> None:
        settings = self._twin.config.settings
        files = ', '.join(self._params_files) or 'none'
        self.get_logger().info(
            f'ready: {self.get_fully_qualified_name()} (namespace {self.get_namespace()}), '
            f'integrating at {1.0 / settings.integration_step:g} Hz, publishing at '
            f'{settings.publish_rate:g} Hz, real_time_factor {settings.real_time_factor:g}'
            f'{", paused" if self._twin.state is RunState.PAUSED else ""}; '
            f'params files: {files}')

    def _publish(self, output: Output) -> None:
        simulated, rows = output.time, output.rows
        # motor_states first: a controller runs its period when the joint states come, and
        # judges the sample with its current only if that is in by then.
        if self._motor_states.readers:
            self._motor_states.publisher.publish(self._motor_states_cdr.pack(
                simulated, rows[sampling.MOTOR_POSITION], rows[sampling.MOTOR_VELOCITY],
                rows[sampling.CURRENT]))
        if self._joint_states.readers:
            self._joint_states.publisher.publish(self._joint_states_cdr.pack(
                simulated, rows[sampling.POSITION], rows[sampling.VELOCITY],
                rows[sampling.EFFORT]))
        if self._telemetry.readers:
            self._telemetry.publisher.publish(self._telemetry_cdr.pack(output.telemetry_rows()))
        if self._sim_clock.readers:
            self._sim_clock.publisher.publish(self._clock_cdr.pack(simulated))

    # -- diagnostics --------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        report = self._twin.report()
        if report.newly_cut.any() and report.command_timeout_ns > 0:
            self.get_logger().warning(
                f'watchdog: no command within command_timeout = '
                f'{report.command_timeout_ns * 1e-9:g} s on '
                f'{_joints(report.newly_cut)}; 0 V')
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [_watchdog_status(report),
                      _flag_status('saturation', report.saturated, 'clamped to +-supply_voltage'),
                      _flag_status('limits', report.at_limit, 'held at a hard stop'),
                      _rate_status(report)]
        self._pub_diagnostics.publish(msg)


def _joints(flags: np.ndarray) -> str:
    return ', '.join(j for j, flag in zip(names.JOINT_NAMES, flags, strict=True) if flag)


def _watchdog_status(report: Report) -> DiagnosticStatus:
    values = [KeyValue(key=j, value='timed out: 0 V' if cut else 'idle: 0 V' if out
                       else 'commanded')
              for j, out, cut in zip(names.JOINT_NAMES, report.timed_out, report.cut,
                                     strict=True)]
    values.append(KeyValue(key='rejected non-finite', value=str(report.rejected)))
    if not report.cut.any():  # a held 0 V that timed out is no fault
        return _status('watchdog', DiagnosticStatus.OK, 'no voltage cut', values)
    return _status('watchdog', DiagnosticStatus.WARN,
                   f'no command within command_timeout: {_joints(report.cut)}', values)


def _rate_status(report: Report) -> DiagnosticStatus:
    lag = report.lag_ns * 1e-9
    values = [KeyValue(key='real_time_factor', value=f'{report.real_time_factor:g}'),
              KeyValue(key='achieved', value=f'{report.achieved_factor:.4g}'),
              KeyValue(key='lag_s', value=f'{lag:.6f}'),
              KeyValue(key='simulated_time_s', value=f'{report.simulated_time:.6f}'),
              KeyValue(key='state', value=report.state.value)]
    if report.state is RunState.FAULTED:
        return _status('real-time factor', DiagnosticStatus.ERROR, report.fault, values)
    if report.state is not RunState.RUNNING:
        return _status('real-time factor', DiagnosticStatus.OK, report.state.value, values)
    behind = report.real_time_factor > 0.0 and lag > 0.1
    return _status('real-time factor', DiagnosticStatus.WARN if behind else
                   DiagnosticStatus.OK, f'lagging {lag:.3f} s' if behind else 'on time', values)


def _flag_status(name: str, flags: np.ndarray, what: str) -> DiagnosticStatus:
    values = [KeyValue(key=j, value=what if f else 'no')
              for j, f in zip(names.JOINT_NAMES, flags, strict=True)]
    if flags.any():
        return _status(name, DiagnosticStatus.WARN, f'{what}: {_joints(flags)}', values)
    return _status(name, DiagnosticStatus.OK, 'none', values)


def _status(name: str, level: bytes, message: str, values: list[KeyValue]
            ) -> DiagnosticStatus:
    return DiagnosticStatus(level=level, name=f'{names.PLANT_NODE}: {name}', message=message,
                            hardware_id='llrr_sim', values=values)


def _add_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        '--executor', choices=('events', 'single'), default='events',
        help="rclpy executor: 'events' (experimental EventsExecutor, about half the CPU at "
             "1 kHz; default) or 'single' (SingleThreadedExecutor)")


def _executor(name: str) -> Callable[[Context], Executor]:
    if name == 'events':
        return events_executor
    return lambda context: SingleThreadedExecutor(context=context)


def main(args: Sequence[str] | None = None) -> int:
    """Run the plant node until SIGINT/SIGTERM; a bad invocation exits with status 2."""
    options, argv = command_line(HELP, args, _add_options)
    started = start_node(lambda context: PlantNode(context=context, argv=argv), HELP.prog,
                         argv, (), executor=_executor(options.executor))
    return 1 if started is None else started.spin_until_stopped(started.node.turn)


if __name__ == '__main__':
    sys.exit(main())
