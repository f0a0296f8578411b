"""Typed, validated configuration of the closed loop and its flat ROS parameter names.

Three groups, each a frozen dataclass whose field declarations (:func:`llrr_sim.schema.declare`,
unit, rule, description) are the one source of truth for validation and for the node's
parameters:
``exercise.*`` (:class:`ExerciseConfig`), ``controller.*`` (:class:`ControllerConfig`) and
``safety.*`` (:class:`SafetyConfig`). Per-joint values are 3-lists in the order hip, knee,
ankle (``controller.kp: [300.0, 150.0, 10.0]``); postures are ``[hip, knee, ankle]`` in rad
in the paper's frames (``docs/model.md``).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Final

from llrr_sim import schema
from llrr_sim.schema import COUNT, FINITE, FRACTION, NONNEGATIVE, POSITIVE
from llrr_sim.schema import declare as _spec

Triple = tuple[float, float, float]

#: ``safety.emergency_stop_category`` choices (IEC 60204-1): 0 drivers off at once, 1 a
#: controlled stop under power, then drivers off.
STOP_CATEGORIES: Final = (0, 1)

#: ``controller.feedforward`` choices: PID only; PID + gravity, friction and back-EMF of
#: the model; that + the inertial and velocity-coupling torques along the reference.
FEEDFORWARD_CHOICES: Final = ('none', 'model', 'computed_torque')

GROUPS: Final = ('exercise', 'controller', 'safety')
#: Control periods a command may be late (safety.command_latency): the outputs the monitor
#: keeps for the current rule.
MAX_LATENCY_PERIODS: Final = 63


@dataclass(frozen=True)
class ExerciseConfig:
    """A continuous-passive-motion exercise: start -> end -> start, repeated."""

    start_posture: Triple = _spec(
        (math.radians(-60.0), math.radians(-90.0), math.radians(90.0)), 'rad', FINITE,
        'posture [hip, knee, ankle] where each cycle starts and ends')
    end_posture: Triple = _spec(
        (math.radians(-60.0), math.radians(-15.0), math.radians(90.0)), 'rad', FINITE,
        'posture [hip, knee, ankle] at the turning point of each cycle')
    repetitions: int = _spec(3, '1', COUNT, 'cycles start -> end -> start')
    hold_time: float = _spec(1.0, 's', NONNEGATIVE, 'pause at each end of a movement')
    max_speed: float = _spec(
        math.radians(30.0), 'rad/s', POSITIVE,
        'peak speed of the fastest joint in each minimum-jerk movement')

    def __post_init__(self) -> None:
        schema.validate(self)


@dataclass(frozen=True)
class ControllerConfig:
    """Per-joint PID with anti-windup, model feedforward and the control rate."""

    control_rate: float = _spec(
        1000.0, 'Hz', POSITIVE, 'control frequency; its period is a whole number of '
        'integration steps', read_only=True)
    feedforward: str = _spec(
        'model', '', schema.one_of(FEEDFORWARD_CHOICES), 'none | model (gravity, friction, '
        'back-EMF) | computed_torque (model + inertia along the reference)')
    kp: Triple = _spec((400.0, 250.0, 20.0), 'N m/rad', NONNEGATIVE, 'proportional gains')
    ki: Triple = _spec((2000.0, 1500.0, 100.0), 'N m/(rad s)', NONNEGATIVE, 'integral gains')
    kd: Triple = _spec((10.0, 5.0, 0.2), 'N m s/rad', NONNEGATIVE, 'derivative gains (on the '
                       'velocity error)')
    integral_limit: Triple = _spec(
        (10.0, 6.0, 1.5), 'N m', NONNEGATIVE, 'largest torque the integral term may hold')
    friction_velocity: float = _spec(
        0.01, 'rad/s', POSITIVE, 'reference speed over which the friction feedforward ramps '
        'to its full value (smooths the reversal)')
    stop_time: float = _spec(1.0, 's', POSITIVE, 'duration of a controlled stop (~/stop)')

    def __post_init__(self) -> None:
        schema.validate(self)

    @property
    def control_period(self) -> float:
        """Seconds between two control updates."""
        return 1.0 / self.control_rate


@dataclass(frozen=True)
class SafetyConfig:
    """Limits of the safety monitor (``docs/control.md``, "Safety")."""

    rom_margin: float = _spec(
        math.radians(5.0), 'rad', NONNEGATIVE, 'the soft range of motion is the hard stops '
        'shrunk by this on each side')
    max_speed: float = _spec(
        3.0, 'rad/s', POSITIVE, 'largest joint speed (a runaway: the motors reach 4.4 rad/s '
        'unloaded on 24 V)')
    max_tracking_error: float = _spec(
        math.radians(6.0), 'rad', POSITIVE, 'largest |reference - position| per joint')
    max_current: float = _spec(
        30.0, 'A', POSITIVE, 'largest |motor current| (when measured; stall on 24 V: 20 A)')
    sensor_timeout: float = _spec(
        0.05, 's', POSITIVE, 'joint states older than this latch a stale-state fault')
    motor_margin: float = _spec(
        0.1, '1', FRACTION, 'share of supply_voltage an exercise must leave to the '
        'feedback: one that needs more is refused')
    # Stops, plausibility and motor heating (docs/safety.md, "Hazards and monitor rules").
    emergency_stop_category: int = _spec(
        1, '1', schema.one_of(STOP_CATEGORIES, '0 or 1 (IEC 60204-1 stop category)'),
        'emergency stop: 0 drivers off at once, 1 a controlled stop '
        '(hold until at rest, at most controller.stop_time), then drivers off')
    max_interaction_torque: Triple = _spec(
        (30.0, 30.0, 10.0), 'N m', POSITIVE, 'largest joint torque between robot and leg '
        '(the torque beyond the leg\'s weight and the friction, passive moments included: '
        'estimated from the motor currents and the model; set per patient)')
    interaction_observer_gain: float = _spec(
        100.0, '1/s', POSITIVE, 'gain K of the momentum observer that estimates the '
        'interaction torque from the motor currents and the model: it follows a torque '
        'step with the time constant 1/K')
    max_unexpected_torque: Triple = _spec(
        (6.0, 6.0, 3.0), 'N m', POSITIVE, 'largest torque on each joint beyond the model '
        '(the observer\'s residual; the model holds the patient\'s passive moments): beyond '
        'it the leg is pushed or held (an obstruction, the patient\'s push or resistance); '
        'set per patient')
    plausibility_angle: float = _spec(
        math.radians(1.0), 'rad', POSITIVE, 'motion the motor current shows (back-EMF) '
        'while the position reading stays constant, before a frozen-sensor fault')
    max_current_error: float = _spec(
        1.0, 'A', POSITIVE, 'largest |measured - model current| (the current the voltage '
        'applied and the measured motion give: power loss, open circuit, driver fault)')
    command_latency: float = _spec(
        0.02, 's', NONNEGATIVE, 'longest time a command may take to reach the drivers '
        '(transport, a driver\'s cycle): the current rule takes the voltage of a measured '
        'period to be any output of that long before; at most 63 control periods')
    hold_speed: float = _spec(
        0.5, 'rad/s', POSITIVE, 'largest joint speed while no motion is commanded')
    rated_current: Triple = _spec(
        (10.0, 10.0, 10.0), 'A', POSITIVE, 'continuous current of each motor: the I2t '
        'model heats to 1 at it')
    winding_time_constant: Triple = _spec(
        (40.0, 40.0, 40.0), 's', POSITIVE, 'thermal time constant of each motor winding '
        '(I2t model)')
    thermal_derate: float = _spec(
        0.8, '1', FRACTION, 'I2t heat (1 = the continuous limit) from which the motion\'s '
        'voltage is derated, to zero at 1, where the motor stops')

    def __post_init__(self) -> None:
        schema.validate(self)


@dataclass(frozen=True)
class ControlConfig:
    """The three groups together."""

    exercise: ExerciseConfig = field(default_factory=ExerciseConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)

    def __post_init__(self) -> None:
        periods = self.safety.command_latency / self.controller.control_period
        if periods > MAX_LATENCY_PERIODS * (1.0 + 1e-9):
            raise schema.ParameterError(
                'safety.command_latency', self.safety.command_latency,
                f'at most {MAX_LATENCY_PERIODS} control periods '
                f'({MAX_LATENCY_PERIODS * self.controller.control_period:g} s at '
                f'controller.control_rate {self.controller.control_rate:g} Hz)')


@functools.cache  # a constant: every load asks it once per name
def known_names() -> frozenset[str]:
    """Return every flat name (``exercise.repetitions``, ``controller.kp``, ...)."""
    return schema.flat_names(ControlConfig())


def to_flat(config: ControlConfig) -> dict[str, Any]:
    """Return ``config`` under its flat names; triples become lists (ROS arrays)."""
    return schema.to_flat(config)


def from_flat(values: Mapping[str, Any], base: ControlConfig | None = None) -> ControlConfig:
    """Build a configuration from flat names, starting from ``base`` (default: defaults).

    Names outside the three groups are ignored (a params file holds other nodes' values).

    :raises ParameterError: if a value has the wrong type or breaks a rule.
    """
    return schema.from_flat(values, base or ControlConfig())
