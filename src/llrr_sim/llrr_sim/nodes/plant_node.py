"""The plant node ``llrr-plant``: the model behind the topics of :mod:`llrr_msgs_py`.

A thin adapter: declared parameters -> one typed config (:mod:`llrr_sim.nodes.settings`)
-> :class:`~llrr_sim.model.simulator.Simulator`. One timer advances the model by the whole
integration steps the wall clock owes (:class:`~llrr_sim.nodes.pacing.Pacer`) and publishes
at ``publish_rate`` in simulated time; services reset, pause, resume and step it.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence
from typing import Any, Final

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.exceptions import ParameterException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, String
from std_srvs.srv import Trigger

from llrr_msgs_py import names
from llrr_msgs_py.conversions import fill_joint_state, fill_telemetry
from llrr_msgs_py.qos import (
    CLOCK_QOS,
    COMMAND_QOS,
    DESCRIPTION_QOS,
    DIAGNOSTICS_QOS,
    STATE_QOS,
)
from llrr_sim.model.errors import ParameterError
from llrr_sim.model.simulator import PlantSample, Simulator
from llrr_sim.nodes.commands import CommandHold, Verdict
from llrr_sim.nodes.pacing import Pacer
from llrr_sim.nodes.settings import PARAMETER_SPECS, ParameterSpec, build_config
from llrr_sim.nodes.shutdown import StopRequest
from llrr_sim.urdf import urdf

#: Wall time one timer callback may spend integrating, so other callbacks still run.
TICK_BUDGET_NS: Final = 10_000_000
_WARN_PERIOD: Final = 1.0
_DIAGNOSTICS_PERIOD: Final = 1.0
_MAX_OWED_AT_FULL_SPEED: Final = 10**9


def _descriptor(spec: ParameterSpec) -> ParameterDescriptor:
    kind = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
            float: ParameterType.PARAMETER_DOUBLE,
            list: ParameterType.PARAMETER_DOUBLE_ARRAY}[type(spec.default)]
    unit = f' [{spec.unit}]' if spec.unit and spec.unit != '1' else ''
    descriptor = ParameterDescriptor(
        name=spec.name, type=kind, description=f'{spec.description}{unit}',
        additional_constraints=spec.rule, read_only=spec.read_only)
    if spec.lower_bound is not None:
        descriptor.floating_point_range = [
            FloatingPointRange(from_value=spec.lower_bound, to_value=float('inf'))]
    if kind == ParameterType.PARAMETER_INTEGER:
        descriptor.integer_range = [IntegerRange(from_value=1, to_value=2**62, step=1)]
    return descriptor


class PlantNode(Node):
    """The digital twin of the leg, paced to the wall clock."""

    def __init__(self, **kwargs: Any) -> None:
        """Declare the parameters, build the model, create the ROS interfaces.

        :raises ParameterError: if the parameters given at start-up break a rule.
        """
        super().__init__(names.PLANT_NODE, **kwargs)
        for spec in PARAMETER_SPECS:
            self.declare_parameter(spec.name, spec.default, _descriptor(spec))
        self._config = build_config(self._parameter_values())
        settings = self._config.node
        self._steps_per_publish = settings.steps_per_publish
        self._sim = Simulator(self._config.plant, settings.integration_step)
        self._commands = CommandHold(settings.command_timeout, self._config.plant.supply_voltage)
        self._paused = settings.start_paused
        self._pending_steps = 0
        self._faulted = ''
        self._last_publish_ns = 0
        self._description_due = True
        self._first_tick = True
        self._stats = _Stats()
        self._messages = _Messages()
        self._volts = np.zeros(len(names.JOINT_NAMES))
        self._timed_out = np.ones(len(names.JOINT_NAMES), dtype=bool)
        self._pacer = Pacer(settings.integration_step, settings.real_time_factor,
                            time.monotonic_ns(), 0)

        self._pub_joint_states = self.create_publisher(
            JointState, names.JOINT_STATES, STATE_QOS)
        self._pub_motor_states = self.create_publisher(
            JointState, names.MOTOR_STATES, STATE_QOS)
        self._pub_telemetry = self.create_publisher(
            Float64MultiArray, names.TELEMETRY, STATE_QOS)
        self._pub_clock = self.create_publisher(Clock, names.CLOCK, CLOCK_QOS)
        self._pub_description = self.create_publisher(
            String, names.ROBOT_DESCRIPTION, DESCRIPTION_QOS)
        self._pub_diagnostics = self.create_publisher(
            DiagnosticArray, names.DIAGNOSTICS, DIAGNOSTICS_QOS)
        for index, joint in enumerate(names.JOINT_NAMES):
            self.create_subscription(
                Float64, names.voltage_topic(joint),
                lambda msg, index=index: self._on_command(index, msg.data), COMMAND_QOS)
        self.create_service(Trigger, names.RESET_SERVICE, self._on_reset)
        self.create_service(Trigger, names.PAUSE_SERVICE, self._on_pause)
        self.create_service(Trigger, names.RESUME_SERVICE, self._on_resume)
        self.create_service(Trigger, names.STEP_SERVICE, self._on_step)
        self._tick_timer = self.create_timer(settings.tick_period, self._tick)
        self.create_timer(_DIAGNOSTICS_PERIOD, self._publish_diagnostics)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        for name in self._unknown_overrides():
            self.get_logger().warning(f'ignoring unknown parameter {name!r} from the params file')

    # -- parameters ---------------------------------------------------------------------
    def _parameter_values(self) -> dict[str, Any]:
        return {spec.name: self.get_parameter(spec.name).value for spec in PARAMETER_SPECS}

    def _unknown_overrides(self) -> list[str]:
        declared = {spec.name for spec in PARAMETER_SPECS} | {'use_sim_time'}
        return sorted(set(self._parameter_overrides) - declared)

    def _validate_parameters(self, changes: list[Parameter]) -> SetParametersResult:
        candidate = self._parameter_values()
        candidate.update({p.name: p.value for p in changes})
        try:
            build_config(candidate)
        except ParameterError as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, changes: list[Parameter]) -> None:
        old, new = self._config, build_config(self._parameter_values())
        self._config = new
        self._steps_per_publish = new.node.steps_per_publish
        if new.plant != old.plant:
            self._sim.set_params(new.plant)
            self._commands.supply_voltage = new.plant.supply_voltage
            self._description_due = True
        self._commands.timeout = new.node.command_timeout
        if new.node.real_time_factor != old.node.real_time_factor:
            self._pacer.rebase(time.monotonic_ns(), self._sim.steps, new.node.real_time_factor)
        if new.node.tick_period != old.node.tick_period:
            self.destroy_timer(self._tick_timer)
            self._tick_timer = self.create_timer(new.node.tick_period, self._tick)
        self.get_logger().info('parameters set: ' + ', '.join(
            f'{p.name}={p.value!r}' for p in changes))

    # -- commands -----------------------------------------------------------------------
    def _on_command(self, joint: int, volts: float) -> None:
        verdict = self._commands.receive(joint, volts, time.monotonic())
        name = names.JOINT_NAMES[joint]
        if verdict is Verdict.REJECTED:
            self._stats.rejected += 1
            self.get_logger().warning(
                f'{name}/voltage: rejected non-finite command {volts!r}; holding the last '
                'finite one', throttle_duration_sec=_WARN_PERIOD)
        elif verdict is Verdict.OVER_SUPPLY:
            supply = self._config.plant.supply_voltage
            self.get_logger().warning(
                f'{name}/voltage: {volts!r} V beyond the supply, clamped to +-{supply} V',
                throttle_duration_sec=_WARN_PERIOD)

    # -- services -----------------------------------------------------------------------
    def _on_reset(self, _request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        self._sim.reset()
        self._pending_steps = 0
        self._faulted = ''
        self._pacer.rebase(time.monotonic_ns(), self._sim.steps)
        self._publish(self._sim.sample())
        response.success, response.message = True, 'reset to the initial state, t = 0'
        return response

    def _on_pause(self, _request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        self._paused = True
        response.success, response.message = True, f'paused at t = {self._sim.time:.9g} s'
        return response

    def _on_resume(self, _request: Trigger.Request, response: Trigger.Response
                   ) -> Trigger.Response:
        if self._faulted:
            response.success, response.message = False, f'{self._faulted}; call reset'
            return response
        self._paused = False
        self._pending_steps = 0
        self._pacer.rebase(time.monotonic_ns(), self._sim.steps)
        response.success, response.message = True, f'resumed at t = {self._sim.time:.9g} s'
        return response

    def _on_step(self, _request: Trigger.Request, response: Trigger.Response
                 ) -> Trigger.Response:
        if not self._paused:
            response.success, response.message = False, 'not paused: call pause first'
            return response
        count = self._config.node.step_count
        self._pending_steps += count
        response.success = True
        response.message = (f'stepping {count} integration steps from t = '
                            f'{self._sim.time:.9g} s')
        return response

    # -- the loop -----------------------------------------------------------------------
    def _tick(self) -> None:
        now_ns = time.monotonic_ns()
        if self._first_tick:  # the wall clock starts with spinning, not with construction
            self._pacer.rebase(now_ns, self._sim.steps)
            self._first_tick = False
        if self._description_due:
            self._pub_description.publish(String(data=urdf(self._config.plant)))
            self._description_due = False
        volts = self._volts = self._commands.held(now_ns * 1e-9)
        deadline_ns = now_ns + TICK_BUDGET_NS
        if self._paused or self._faulted:
            if self._pending_steps and not self._faulted:
                self._pending_steps -= self._advance(self._pending_steps, volts, deadline_ns)
                if not self._pending_steps and not self._at_publish_boundary():
                    self._publish(self._sim.sample())
            elif now_ns - self._last_publish_ns >= 1e9 / self._config.node.publish_rate:
                self._publish(self._sim.sample())
            return
        if self._config.node.real_time_factor == 0.0:
            owed = _MAX_OWED_AT_FULL_SPEED
        else:
            owed = self._pacer.owed(now_ns, self._sim.steps)
        self._advance(owed, volts, deadline_ns)

    def _advance(self, owed: int, volts: np.ndarray, deadline_ns: int) -> int:
        """Take up to ``owed`` steps, publishing at each boundary, until the deadline."""
        per_publish = self._steps_per_publish
        done = 0
        while done < owed and not self._faulted:
            chunk = min(owed - done, per_publish - self._sim.steps % per_publish)
            self._sim.advance(volts, chunk)
            done += chunk
            if self._at_publish_boundary():
                self._publish(self._sim.sample())
            if time.monotonic_ns() > deadline_ns:
                break
        return done

    def _at_publish_boundary(self) -> bool:
        return self._sim.steps % self._steps_per_publish == 0

    def _publish(self, sample: PlantSample) -> None:
        # A finite sum proves the state finite (NaN and +-Inf propagate into it) at a third of
        # the cost of the elementwise check, which decides only when the sum overflows.
        total = float(sample.position.sum() + sample.velocity.sum() + sample.current.sum())
        if not math.isfinite(total) and not np.isfinite(np.concatenate(
                (sample.position, sample.velocity, sample.current))).all():
            self._faulted = f'model state not finite at t = {sample.time:.9g} s'
            self.get_logger().error(f'{self._faulted}; paused, not publishing it')
            return
        self._last_publish_ns = time.monotonic_ns()
        self._stats.note(sample)
        messages = self._messages
        self._pub_joint_states.publish(fill_joint_state(
            messages.joint_states, sample.time, sample.position, sample.velocity,
            sample.effort))
        self._pub_motor_states.publish(fill_joint_state(
            messages.motor_states, sample.time, sample.motor_position, sample.motor_velocity,
            sample.current))
        self._pub_telemetry.publish(fill_telemetry(messages.telemetry, {
            'friction_torque': sample.friction_torque, 'stuck': sample.stuck,
            'at_limit': sample.at_limit, 'command': self._volts, 'voltage': sample.voltage,
            'saturated': sample.saturated}))
        messages.clock.clock = messages.joint_states.header.stamp
        self._pub_clock.publish(messages.clock)

    # -- diagnostics --------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        now_ns = time.monotonic_ns()
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [self._watchdog_status(now_ns * 1e-9), self._stats.saturation_status(),
                      self._stats.limit_status(), self._rate_status(now_ns)]
        self._stats.clear()
        self._pub_diagnostics.publish(msg)

    def _watchdog_status(self, now: float) -> DiagnosticStatus:
        timed_out = self._commands.timed_out(now)
        newly = timed_out & ~self._timed_out
        self._timed_out = timed_out
        if newly.any() and self._commands.timeout > 0.0:
            self.get_logger().warning(
                'watchdog: no command within command_timeout = '
                f'{self._commands.timeout:g} s on '
                + ', '.join(j for j, n in zip(names.JOINT_NAMES, newly, strict=True) if n)
                + '; 0 V')
        values = [KeyValue(key=j, value='timed out: 0 V' if out else 'commanded')
                  for j, out in zip(names.JOINT_NAMES, timed_out, strict=True)]
        values.append(KeyValue(key='rejected non-finite', value=str(self._stats.rejected)))
        if not timed_out.any():
            return _status('watchdog', DiagnosticStatus.OK, 'all joints commanded', values)
        late = [j for j, out in zip(names.JOINT_NAMES, timed_out, strict=True) if out]
        return _status('watchdog', DiagnosticStatus.WARN,
                       'no command within command_timeout: ' + ', '.join(late), values)

    def _rate_status(self, now_ns: int) -> DiagnosticStatus:
        wanted = self._config.node.real_time_factor
        achieved = self._stats.achieved_factor(now_ns, self._sim.time)
        lag = self._pacer.lag(now_ns, self._sim.steps) if not self._paused else 0.0
        values = [KeyValue(key='real_time_factor', value=f'{wanted:g}'),
                  KeyValue(key='achieved', value=f'{achieved:.4g}'),
                  KeyValue(key='lag_s', value=f'{lag:.6f}'),
                  KeyValue(key='simulated_time_s', value=f'{self._sim.time:.6f}'),
                  KeyValue(key='paused', value=str(self._paused).lower())]
        if self._faulted:
            return _status('real-time factor', DiagnosticStatus.ERROR, self._faulted, values)
        if self._paused:
            return _status('real-time factor', DiagnosticStatus.OK, 'paused', values)
        behind = wanted > 0.0 and lag > 0.1
        return _status('real-time factor', DiagnosticStatus.WARN if behind else
                       DiagnosticStatus.OK, f'lagging {lag:.3f} s' if behind else 'on time',
                       values)


class _Messages:
    """One message per state topic, filled and published again at every sample."""

    def __init__(self) -> None:
        self.joint_states = JointState()
        self.motor_states = JointState()
        self.telemetry = Float64MultiArray()
        self.clock = Clock()


class _Stats:
    """What happened between two diagnostics messages."""

    def __init__(self) -> None:
        self.rejected = 0
        self._saturated = np.zeros(len(names.JOINT_NAMES), dtype=bool)
        self._at_limit = np.zeros(len(names.JOINT_NAMES), dtype=bool)
        self._since_ns = time.monotonic_ns()
        self._since_time: float | None = None

    def note(self, sample: PlantSample) -> None:
        self._saturated |= sample.saturated
        self._at_limit |= sample.at_limit
        if self._since_time is None:
            self._since_time = sample.time

    def achieved_factor(self, now_ns: int, sim_time: float) -> float:
        if self._since_time is None or now_ns == self._since_ns:
            return 0.0
        return (sim_time - self._since_time) / ((now_ns - self._since_ns) * 1e-9)

    def saturation_status(self) -> DiagnosticStatus:
        return _flag_status('saturation', self._saturated, 'clamped to +-supply_voltage')

    def limit_status(self) -> DiagnosticStatus:
        return _flag_status('limits', self._at_limit, 'held at a hard stop')

    def clear(self) -> None:
        self._saturated[:] = False
        self._at_limit[:] = False
        self._since_ns = time.monotonic_ns()
        self._since_time = None


def _flag_status(name: str, flags: np.ndarray, what: str) -> DiagnosticStatus:
    values = [KeyValue(key=j, value=what if f else 'no')
              for j, f in zip(names.JOINT_NAMES, flags, strict=True)]
    if flags.any():
        joints = ', '.join(j for j, f in zip(names.JOINT_NAMES, flags, strict=True) if f)
        return _status(name, DiagnosticStatus.WARN, f'{what}: {joints}', values)
    return _status(name, DiagnosticStatus.OK, 'none', values)


def _status(name: str, level: bytes, message: str, values: list[KeyValue]
            ) -> DiagnosticStatus:
    return DiagnosticStatus(level=level, name=f'{names.PLANT_NODE}: {name}', message=message,
                            hardware_id='llrr_sim', values=values)


def _spin(node: Node, executor_name: str, stop: StopRequest) -> None:
    if executor_name == 'events':
        # EventsExecutor.spin() never ran timers with this rclpy (shared/PLATFORM.md);
        # spin_once does, at a fraction of the SingleThreadedExecutor's CPU per wake-up.
        from rclpy.experimental import EventsExecutor

        executor: Executor = EventsExecutor()
    else:
        executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while not stop() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    finally:
        executor.shutdown()


def main(args: Sequence[str] | None = None) -> int:
    """Run the plant node until SIGINT/SIGTERM; a bad parameter exits with status 1.

    Spins rclpy's (experimental) EventsExecutor, about half the CPU of the
    SingleThreadedExecutor at 1 kHz; ``--executor single`` selects the latter (see
    docs/interface.md).
    """
    argv = list(sys.argv if args is None else args)
    parser = argparse.ArgumentParser(prog='llrr-plant', description='The LLRR plant node.')
    parser.add_argument('--executor', choices=('events', 'single'), default='events')
    options = parser.parse_args(remove_ros_args(argv)[1:])
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    stop = StopRequest()
    try:
        node = PlantNode()
    except (ParameterError, ParameterException) as error:
        print(f'llrr-plant: error: {error}', file=sys.stderr)
        rclpy.try_shutdown()
        return 1
    try:
        _spin(node, options.executor, stop)
    except ExternalShutdownException:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
