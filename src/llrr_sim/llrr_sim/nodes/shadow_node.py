"""The shadow twin node ``llrr-shadow``: the model in lockstep beside the robot (or a bag).

It only translates: ROS parameters -> one typed config, ``joint_states``, ``motor_states``,
the ``voltage`` row of ``telemetry`` (what the robot applied) and the ``<joint>/voltage``
and ``voltages`` commands (the three at once,
:func:`~llrr_sim.analysis.twin.joint_voltages`; used only while no telemetry came), each
message as it comes, into a :class:`~llrr_sim.identify.shadow.SampleStream` (which pairs
them into samples), the predictions -> ``shadow/joint_states`` and
``shadow/residuals``, and its report (levels once a full window of valid predictions is
in; the gaps, resets, unknown commands, lost states and unplaced losses) ->
``/diagnostics``. The same node runs against the live plant and a replayed bag, joined at
any moment: it only listens.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence
from copy import copy
from dataclasses import dataclass
from typing import Any, Final

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from llrr_msgs_py import names
from llrr_msgs_py.conversions import (
    MessageError,
    fill_joint_state,
    joint_arrays,
    telemetry_rows,
)
from llrr_msgs_py.qos import COMMAND_QOS, DIAGNOSTICS_QOS, STATE_QOS
from llrr_sim.analysis.twin import joint_voltages
from llrr_sim.identify.shadow import (
    DEFAULT_MAX_GAP,
    DEFAULT_RESYNC_PERIOD,
    DEFAULT_WINDOW,
    GAP_PERIODS,
    Level,
    LiveShadow,
    SampleStream,
    ShadowStep,
    ShadowTwin,
    Thresholds,
)
from llrr_sim.loader import load_plant
from llrr_sim.model import warmup
from llrr_sim.model.errors import ParameterError
from llrr_sim.model.params import PlantParams
from llrr_sim.nodes.declare import DeclaredParameters, NodeHelp, command_line
from llrr_sim.nodes.shutdown import events_executor, start_node
from llrr_sim.nodes.startup import start_parameter_services
from llrr_sim.paramfile import ParamsFileError
from llrr_sim.schema import NONNEGATIVE, POSITIVE, Kind, ParameterSpec, described
from llrr_sim.twin.config import TwinSettings

_DIAGNOSTICS_PERIOD: Final = 0.2
#: The commands as reliably queued as the states: with the commands' depth of 10 a loaded
#: shadow, stalled 0.1 s, lost 36 commands a joint in 1 s at 100 Hz (each one a residual).
_COMMANDS_IN: Final = copy(COMMAND_QOS)
_COMMANDS_IN.depth = STATE_QOS.depth

SPECS: Final = (
    ParameterSpec('params_files', [], Kind.STRING_ARRAY, '', described('readable params files'),
                  'params files of the twin (their llrr_plant sections, in order: base, then '
                  'llrr identify\'s output); empty: Table 2', read_only=True),
    ParameterSpec('integration_step', 1.0e-3, Kind.DOUBLE, 's', described('as the plant\'s'),
                  'fixed integration step of the shadow model', read_only=True),
    ParameterSpec('resync_period', DEFAULT_RESYNC_PERIOD, Kind.DOUBLE, 's', POSITIVE,
                  'put the twin back on the measured state this often'),
    ParameterSpec('window', DEFAULT_WINDOW, Kind.DOUBLE, 's', POSITIVE,
                  'residual rms window of the monitor; one full window of valid predictions '
                  'after every (re)sync before any level is raised'),
    ParameterSpec('max_gap', DEFAULT_MAX_GAP, Kind.DOUBLE, 's', POSITIVE,
                  f'a joint_states stamp gap beyond this (and {GAP_PERIODS:g} sample periods) '
                  'is lost data: resync and start the window again'),
    ParameterSpec('command_timeout', TwinSettings.command_timeout, Kind.DOUBLE, 's', NONNEGATIVE,
                  'the robot\'s watchdog: a command older than this is 0 V, and a joint with '
                  'no command for this long holds 0 V (0 = no watchdog)'),
    *(ParameterSpec(name, [], Kind.DOUBLE_ARRAY, unit, described('3 values or empty'),
                    f'{level} threshold of the windowed {what} residual rms per joint '
                    '(from llrr identify; empty: no monitoring)')
      for name, unit, level, what in (
          ('warn_position', 'rad', 'WARN', 'position'),
          ('error_position', 'rad', 'ERROR', 'position'),
          ('warn_current', 'A', 'WARN', 'current'),
          ('error_current', 'A', 'ERROR', 'current'))),
)

HELP: Final = NodeHelp(
    prog='llrr-shadow',
    summary='The shadow twin: runs the model beside the robot (or a replayed bag) from the '
            'voltages it reports applied (telemetry), or without those from its '
            '<joint>/voltage (or voltages) commands, re-synchronised to joint_states (and '
            'motor_states) every resync_period; publishes shadow/joint_states, '
            'shadow/residuals and /diagnostics (WARN, ERROR past the thresholds llrr '
            'identify derived).',
    specs=SPECS,
    examples=('llrr-shadow --ros-args --params-file config/identified.yaml '
              '-p "params_files:=[config/llrr.yaml, config/identified.yaml]"',),
    docs='docs/identification.md')


@dataclass(frozen=True)
class ShadowConfig:
    """The node's typed configuration."""

    params: PlantParams
    integration_step: float
    resync_period: float
    window: float
    max_gap: float
    command_timeout: float
    thresholds: Thresholds | None


def _triple(values: Mapping[str, Any], name: str) -> np.ndarray | None:
    given = values[name]
    if not given:
        return None
    if len(given) != 3 or not all(v > 0 for v in given):
        raise ParameterError(name, given, 'must be 3 positive values (or empty)')
    return np.array(given, dtype=float)


def build_config(values: Mapping[str, Any]) -> ShadowConfig:
    """Build and validate the configuration.

    :raises ParameterError: naming the first bad value.
    """
    try:
        params = load_plant(values['params_files']).params
    except ParamsFileError as error:
        raise ParameterError('params_files', values['params_files'], str(error)) from None
    for name in ('resync_period', 'window', 'max_gap'):
        if not values[name] > 0.0:
            raise ParameterError(name, values[name], 'must be > 0')
    if not values['command_timeout'] >= 0.0:
        raise ParameterError('command_timeout', values['command_timeout'], 'must be >= 0')
    position = (_triple(values, 'warn_position'), _triple(values, 'error_position'))
    current = (_triple(values, 'warn_current'), _triple(values, 'error_current'))
    thresholds = None
    if position[0] is not None and position[1] is not None:
        thresholds = Thresholds(position[0], position[1], current[0], current[1])
    ShadowTwin(params, values['integration_step'])  # checks the step against the motors
    return ShadowConfig(params, values['integration_step'], values['resync_period'],
                        values['window'], values['max_gap'], values['command_timeout'],
                        thresholds)


class ShadowNode(Node):
    """Listens to the robot's commands and states; publishes the twin's view of them."""

    def __init__(self, *, argv: Sequence[str] = (), **kwargs: Any) -> None:
        """Declare the parameters, build the twin, create the ROS interfaces.

        :param argv: the command line the context was initialised with (to trace unknown
            parameters back to it).
        """
        super().__init__(names.SHADOW_NODE, start_parameter_services=False, **kwargs)
        self._declared = DeclaredParameters(
            self, SPECS, build_config, self._apply,
            argv=[*argv, *(kwargs.get('cli_args') or ())],
            before_build=lambda: warmup.ensure_compiled(self.get_logger().info))
        self._build(self._declared.config)
        self._prediction = JointState()
        self._residuals = JointState()
        self._pub_prediction = self.create_publisher(JointState, names.SHADOW_JOINT_STATES,
                                                     STATE_QOS)
        self._pub_residuals = self.create_publisher(JointState, names.SHADOW_RESIDUALS,
                                                    STATE_QOS)
        self._pub_diagnostics = self.create_publisher(DiagnosticArray, names.DIAGNOSTICS,
                                                      DIAGNOSTICS_QOS)
        self.create_subscription(JointState, names.JOINT_STATES, self._on_joint_states,
                                 STATE_QOS)
        self.create_subscription(JointState, names.MOTOR_STATES, self._on_motor_states,
                                 STATE_QOS)
        self.create_subscription(Float64MultiArray, names.TELEMETRY, self._on_telemetry,
                                 STATE_QOS)
        for index, joint in enumerate(names.JOINT_NAMES):
            self.create_subscription(
                Float64, names.voltage_topic(joint),
                lambda msg, index=index: self._command(index, msg.data),
                _COMMANDS_IN)
        self.create_subscription(Float64MultiArray, names.VOLTAGES,
                                 lambda msg: self._on_voltages(msg.data), _COMMANDS_IN)
        self.create_timer(_DIAGNOSTICS_PERIOD, self._publish_diagnostics)
        self.get_logger().info(
            f'ready: {self.get_fully_qualified_name()}, resync every '
            f'{self._config.resync_period:g} s, '
            + ('thresholds from the fit' if self._config.thresholds else
               'no thresholds (monitoring off: give llrr identify\'s output)'))
        start_parameter_services(self)  # last: the sign that every service is up

    def _build(self, config: ShadowConfig) -> None:
        """Start a shadow of ``config`` (a parameter change starts from a new join)."""
        self._config = config
        self._shadow = LiveShadow(config.params, config.integration_step,
                                  resync_period=config.resync_period, window=config.window,
                                  thresholds=config.thresholds,
                                  command_timeout=config.command_timeout,
                                  max_gap=config.max_gap)
        self._stream = SampleStream(self._shadow)

    def _apply(self, _old: ShadowConfig, new: ShadowConfig, _changed: tuple[str, ...]) -> None:
        self._build(new)

    # -- commands and samples -----------------------------------------------------------
    def _on_voltages(self, values: Sequence[float]) -> None:
        row = joint_voltages(values)
        if row is None:
            self.get_logger().warning(
                f'{names.VOLTAGES}: ignored {list(values)!r}: needs {len(names.JOINT_NAMES)} '
                'finite values', throttle_duration_sec=1.0)
            return
        for index, volts in enumerate(row.tolist()):
            self._command(index, volts)

    def _on_joint_states(self, msg: JointState) -> None:
        try:
            arrays = joint_arrays(msg)
        except MessageError as error:
            self.get_logger().warning(f'joint_states: {error}', throttle_duration_sec=1.0)
            return
        if arrays.position is not None:
            self._publish(self._stream.joint_state(arrays.time, arrays.position,
                                                   arrays.velocity))

    def _on_motor_states(self, msg: JointState) -> None:
        try:
            arrays = joint_arrays(msg)
        except MessageError:
            return
        if arrays.effort is not None:
            self._publish(self._stream.motor_state(arrays.time, arrays.effort))

    def _on_telemetry(self, msg: Float64MultiArray) -> None:
        try:
            voltage = telemetry_rows(msg)['voltage']
        except MessageError as error:
            self.get_logger().warning(f'{names.TELEMETRY}: {error}', throttle_duration_sec=1.0)
            return
        self._publish(self._stream.applied(voltage))

    def _command(self, joint: int, volts: float) -> None:
        self._stream.command(joint, volts)

    def _publish(self, steps: list[ShadowStep]) -> None:
        for step in steps:
            self._publish_step(step)

    def _publish_step(self, step: ShadowStep) -> None:
        predicted = step.predicted
        self._pub_prediction.publish(fill_joint_state(
            self._prediction, step.time, predicted[0:3], predicted[3:6], predicted[6:9]))
        current = step.current_residual if step.current_residual is not None else np.zeros(3)
        self._pub_residuals.publish(fill_joint_state(
            self._residuals, step.time, step.position_residual, np.zeros(3), current))

    # -- diagnostics --------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [self._status()]
        self._pub_diagnostics.publish(msg)

    def _status(self) -> DiagnosticStatus:
        name = f'{names.SHADOW_NODE}: residual'
        report = self._shadow.report()
        values = [KeyValue(key='phase', value=report.phase),
                  KeyValue(key='time', value='' if report.time is None else f'{report.time:.6f}'),
                  KeyValue(key='gaps', value=str(report.gaps)),
                  KeyValue(key='resets', value=str(report.resets)),
                  KeyValue(key='unknown commands', value=str(report.unknown_commands)),
                  KeyValue(key='lost states', value=str(report.lost)),
                  KeyValue(key='unplaced', value=str(report.unplaced))]
        levels = report.levels
        for j, joint in enumerate(names.JOINT_NAMES):
            text = f'{report.rms_position[j]:.3g} rad' + (
                '' if report.rms_current is None else f', {report.rms_current[j]:.3g} A')
            values.append(KeyValue(key=joint, value=f'{Level(int(levels[j])).name}: {text}'))
        worst = int(levels.max())
        if self._config.thresholds is None:
            message = 'no thresholds: monitoring off'
        elif report.phase != 'monitoring':
            message = f'{report.phase} (nothing to compare yet)'
        elif worst == Level.OK:
            message = 'twin and robot agree'
        else:
            flagged = [j for j, lv in zip(names.JOINT_NAMES, levels, strict=True) if lv == worst]
            message = (f'{", ".join(flagged)}: residual beyond the fit\'s '
                       f'{Level(worst).name} threshold (friction, motor or obstruction?)')
            values.append(KeyValue(key='alarm since', value=f'{report.alarm_since:.6f}'))
        return DiagnosticStatus(level=bytes([worst]), name=name, message=message,
                                hardware_id='llrr', values=values)


def main(args: Sequence[str] | None = None) -> int:
    """Run the shadow node until SIGINT/SIGTERM; a bad invocation exits with status 2."""
    _, argv = command_line(HELP, args)
    started = start_node(lambda context: ShadowNode(context=context, argv=argv),
                         HELP.prog, argv, (), executor=events_executor)
    return 1 if started is None else started.spin_until_stopped()


if __name__ == '__main__':
    sys.exit(main())
