"""The joint controller: the compiled control law with a Python interface.

:class:`Controller` keeps the law's memory (:mod:`llrr_sim.control.law`), starts, stops and
replaces motions after the safety checks of :mod:`llrr_sim.control.safety`, and reports
its reference, errors, mode and safety events. Time is whatever clock the caller passes
(simulated time offline, the node's clock in ROS), so tests can drive it with a fake one.
"""

from __future__ import annotations

import math
from typing import Final

import numpy as np
from numpy.typing import ArrayLike, NDArray

from llrr_sim.control import law
from llrr_sim.control.config import FEEDFORWARD_CHOICES, ControlConfig
from llrr_sim.control.safety import (
    MotionRefused,
    SafetyEvent,
    check_motion,
    check_posture,
    max_accelerations,
    soft_range,
)
from llrr_sim.control.trajectory import Motion, cpm_motion, hold_motion, sample, stop_motion
from llrr_sim.model.errors import ParameterError
from llrr_sim.model.packing import pack
from llrr_sim.model.params import JOINT_NAMES, PlantParams

FloatArray = NDArray[np.float64]

MODE_NAMES: Final = ('waiting', 'holding', 'tracking', 'fault')
_STATUS_SLOTS: Final = np.array((law.MODE, law.COMPLETED, law.FAULT_KIND, law.FAULT_JOINT,
                                 law.FAULT_VALUE, law.FAULT_TIME, law.POWER_OFF, law.STOPPED))


def steps_per_period(control_rate: float, integration_step: float) -> int:
    """Return the integration steps in one control period.

    :raises ParameterError: unless the period is a whole multiple (>= 1) of the step.
    """
    ratio = 1.0 / (control_rate * integration_step)
    steps = round(ratio)
    if steps < 1 or abs(ratio - steps) > 1e-9 * ratio:
        raise ParameterError('controller.control_rate', control_rate,
                             f'its period must be a whole multiple of integration_step '
                             f'{integration_step:g} s (e.g. {1.0 / integration_step:g} Hz '
                             f'or {0.5 / integration_step:g} Hz)')
    return steps


def _vector(values: ArrayLike, what: str) -> FloatArray:
    array = np.asarray(values, dtype=float)
    if array.shape != (3,):
        raise ValueError(f'{what} must have 3 values (hip, knee, ankle), got {array.shape}')
    return array


class Controller:
    """Per-joint PID with model feedforward and a latching safety monitor.

    :param plant: the robot as the controller believes it to be (its model).
    :param config: exercise, controller and safety configuration.
    """

    def __init__(self, plant: PlantParams, config: ControlConfig) -> None:
        self.plant = plant
        self.joints, self.plant_table = pack(plant)
        self.configure(config)
        self.state = np.zeros(law.N_STATE)
        self.events_table = np.zeros((law.MAX_EVENTS, law.N_EVENT_COLUMNS))
        self.segments = hold_motion(np.zeros(3)).segments
        self.motion: Motion | None = None
        # The current rules judge a sample only with its current and the one before it (and
        # a later stamp); a reset waits until they judged one within the sensor timeout.
        self._currents_reported = False
        self._judged_at = -math.inf
        self._newest = -math.inf
        self._current_before = False

    def configure(self, config: ControlConfig) -> None:
        """Use ``config`` from the next period on; the state (and any fault) is kept."""
        self.config = config
        self.soft = soft_range(self.plant, config.safety)
        c, s = config.controller, config.safety
        self.gains = np.array([(c.kp[j], c.ki[j], c.kd[j], c.integral_limit[j])
                               for j in range(3)])
        self.settings = np.zeros(law.N_SETTINGS)
        self.settings[law.FEEDFORWARD] = FEEDFORWARD_CHOICES.index(c.feedforward)
        self.settings[law.FRICTION_VELOCITY] = c.friction_velocity
        self.settings[law.MAX_SPEED] = s.max_speed
        self.settings[law.MAX_ERROR] = s.max_tracking_error
        self.settings[law.MAX_CURRENT] = s.max_current
        self.settings[law.SENSOR_TIMEOUT] = s.sensor_timeout
        self.settings[law.PERIOD] = c.control_period
        self.settings[law.MAX_INTERACTION:law.MAX_INTERACTION + 3] = s.max_interaction_torque
        self.settings[law.OBSERVER_GAIN] = s.interaction_observer_gain
        self.settings[law.MAX_UNEXPECTED:law.MAX_UNEXPECTED + 3] = s.max_unexpected_torque
        self.settings[law.PLAUSIBILITY_ANGLE] = s.plausibility_angle
        self.settings[law.MAX_CURRENT_ERROR] = s.max_current_error
        self.settings[law.HOLD_SPEED] = s.hold_speed
        self.settings[law.RATED_CURRENT:law.RATED_CURRENT + 3] = s.rated_current
        self.settings[law.WINDING_TIME:law.WINDING_TIME + 3] = s.winding_time_constant
        self.settings[law.THERMAL_DERATE] = s.thermal_derate
        self.settings[law.EMERGENCY_CATEGORY] = s.emergency_stop_category
        self.settings[law.STOP_TIME] = c.stop_time
        # The outputs a measured period's voltage may come from: the last one and those of
        # command_latency before it.
        late = math.ceil(s.command_latency / c.control_period * (1.0 - 1e-9))
        self.settings[law.LATENCY_OUTPUTS] = 1 + late
        self.settings[law.MAX_ACCELERATION:law.MAX_ACCELERATION + 3] = max_accelerations(
            self.plant, s)

    # Control period ----------------------------------------------------------------------

    def step(self, now: float, position: ArrayLike, velocity: ArrayLike,
             current: ArrayLike | None = None, stamp: float | None = None) -> FloatArray:
        """Run one control period; return the voltages to command (V).

        :param now: the controller's clock (s).
        :param stamp: when the measurement was taken (default ``now``); used for staleness.
        A measurement with a non-finite value is rejected (:attr:`rejected`).
        """
        has_current = current is not None
        taken = float(now if stamp is None else stamp)
        self._currents_reported |= has_current
        if has_current and self._current_before and taken > self._newest:
            self._judged_at = taken
        self._current_before, self._newest = has_current, max(self._newest, taken)
        return law.control_step(
            self.state, self.events_table, self.segments, float(now),
            _vector(position, 'position'), _vector(velocity, 'velocity'),
            _vector(current, 'current') if current is not None else np.zeros(3), has_current,
            taken, self.gains, self.settings, self.soft,
            self.joints, self.plant_table)

    # Commands ----------------------------------------------------------------------------

    def plan_exercise(self) -> Motion:
        """Return the configured exercise from the current posture, checked.

        :raises MotionRefused: if it may not start (why in the message).
        """
        self._require_ready()
        motion = cpm_motion(self.position, self.config.exercise)
        if self.config.exercise.max_speed > self.config.safety.max_speed:
            raise MotionRefused(
                f'exercise.max_speed {self.config.exercise.max_speed:g} rad/s exceeds '
                f'safety.max_speed {self.config.safety.max_speed:g} rad/s')
        check_motion(motion, self.plant, self.config, self.soft)
        return motion

    def start_exercise(self, now: float) -> Motion:
        """Start the configured exercise from the current posture; return its motion.

        :raises MotionRefused: if it may not start.
        """
        motion = self.plan_exercise()
        self._begin(now, motion, exercise=True)
        return motion

    def follow(self, now: float, motion: Motion) -> None:
        """Replace whatever is tracked by ``motion`` (times relative to ``now``), checked.

        :raises MotionRefused: if it may not start.
        """
        self._require_ready()
        check_motion(motion, self.plant, self.config, self.soft)
        self._begin(now, motion, exercise=False)

    def stop(self, now: float) -> None:
        """Bring the reference to rest within ``controller.stop_time`` and hold there."""
        if self.mode != 'tracking':
            return
        q, qd, qdd = self.reference_state(now)
        motion = stop_motion(q, qd, qdd, self.config.controller.stop_time, self.soft[:, 0],
                             self.soft[:, 1])
        self._begin(now, motion, exercise=False)

    def emergency_stop(self, now: float, *, engaged: bool = False) -> None:
        """Latch an emergency stop of ``safety.emergency_stop_category`` (0 or 1).

        It supersedes any fault or stop latched before; a second one changes nothing. The
        stopping angle is measured until the leg is at rest (:attr:`stopping_angle`). With
        ``engaged`` (a held button) :meth:`reset_fault` is refused until
        :meth:`release_emergency_stop`. Never refused: with nothing measured yet there is
        nothing to hold, and the drivers go off at once (category 0).
        """
        if engaged:
            self.state[law.ENGAGED] = 1.0
        category = self.config.safety.emergency_stop_category
        law.request_stop(self.state, self.events_table, float(now), law.EMERGENCY_STOP,
                         law.STOP_OFF if self.mode == 'waiting' else category)

    def release_emergency_stop(self) -> None:
        """Release a held emergency stop: it stays latched until :meth:`reset_fault`."""
        self.state[law.ENGAGED] = 0.0

    def protective_stop(self, now: float) -> None:
        """Latch a protective stop: hold the leg under power (category 2) until reset.

        :raises MotionRefused: with no joint states yet (no posture to hold).
        """
        if self.mode == 'waiting':
            raise MotionRefused('no joint states received yet: no posture to hold')
        law.request_stop(self.state, self.events_table, float(now), law.PROTECTIVE_STOP,
                         law.STOP_HOLD)

    def reset_fault(self) -> None:
        """Leave a latched fault or stop and hold the current posture; nothing moves until a start.

        :raises MotionRefused: if not in a fault, or a violation is still present (or, with
            currents reported, the current rules judged no sample within the sensor timeout:
            they keep their last verdict, which may predate the fault's end or its return).
        """
        if self.mode != 'fault':
            raise MotionRefused('no fault to reset')
        if self.state[law.ENGAGED]:
            raise MotionRefused('the emergency stop is engaged; release it first')
        timeout = self.config.safety.sensor_timeout
        if self._currents_reported and self._newest - self._judged_at > timeout:
            raise MotionRefused(f'the motor currents of the latest samples have not come yet '
                                f'(the current rules judged none of the last {timeout:g} s); '
                                'ask again')
        present = self.state[law.VIOLATED:law.VIOLATED + law.N_KINDS * 3]
        if np.any(present):
            kinds = sorted({law.KIND_NAMES[int(k) // 3] for k in np.flatnonzero(present)})
            raise MotionRefused(f'fault still present: {", ".join(kinds)}'
                                + (' (the leg is not at rest yet)'
                                   if 'emergency_stop' in kinds else ''))
        check_posture('the current posture', self.position, self.soft)
        self.state[law.MODE] = law.HOLDING
        self.state[law.STOP_CATEGORY] = law.STOP_HOLD
        self.state[law.POWER_OFF] = 0.0
        self.state[law.TARGET:law.TARGET + 3] = self.position
        self.state[law.INTEGRAL:law.INTEGRAL + 3] = 0.0
        self.state[law.UNPOWERED:law.UNPOWERED + 3] = 0.0
        self.state[law.BLIND:law.BLIND + 3] = 0.0
        self.state[law.ESTIMATE:law.ESTIMATE + 3] = self.position

    def _require_ready(self) -> None:
        if self.mode == 'fault':
            raise MotionRefused(f'a fault is latched ({self.fault_text()}); reset it first')
        if self.mode == 'waiting':
            raise MotionRefused('no joint states received yet')

    def _begin(self, now: float, motion: Motion, *, exercise: bool) -> None:
        self.segments = np.ascontiguousarray(motion.segments)
        self.motion = motion if exercise else self.motion
        self.state[law.MODE] = law.TRACKING
        self.state[law.MOTION_START] = now
        self.state[law.EXERCISE] = 1.0 if exercise else 0.0
        self.state[law.COMPLETED] = 0.0

    # Read-outs ---------------------------------------------------------------------------

    @property
    def mode(self) -> str:
        """``waiting``, ``holding``, ``tracking`` or ``fault``."""
        return MODE_NAMES[int(self.state[law.MODE])]

    @property
    def position(self) -> FloatArray:
        """The last accepted measured position."""
        return self.state[law.POSITION:law.POSITION + 3].copy()

    @property
    def reference(self) -> FloatArray:
        """The reference position of the last period."""
        return self.state[law.REFERENCE:law.REFERENCE + 3].copy()

    def reference_state(self, now: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Return the reference position, velocity and acceleration at ``now``."""
        if self.mode == 'tracking':
            return sample(self.segments, now - self.state[law.MOTION_START])
        return self.reference, np.zeros(3), np.zeros(3)

    @property
    def reference_velocity(self) -> FloatArray:
        """The reference velocity of the last period."""
        return self.state[law.REFERENCE_VELOCITY:law.REFERENCE_VELOCITY + 3].copy()

    @property
    def error(self) -> FloatArray:
        """Reference minus measured position at the last period."""
        return self.state[law.ERROR:law.ERROR + 3].copy()

    @property
    def voltage(self) -> FloatArray:
        """The last commanded voltages."""
        return self.state[law.VOLTAGE:law.VOLTAGE + 3].copy()

    @property
    def status_key(self) -> bytes:
        """The slots :attr:`mode`, :attr:`completed` and :attr:`fault` are made of.

        While it compares equal, so do they: cheaper to compare every period than to build them.
        """
        return bytes(self.state[_STATUS_SLOTS].tobytes())

    @property
    def stop_category(self) -> int | None:
        """The stop category of the latched fault (0, 1, 2; IEC 60204-1), or ``None``."""
        return int(self.state[law.STOP_CATEGORY]) if self.mode == 'fault' else None

    @property
    def drivers_off(self) -> bool:
        """Whether an emergency stop has taken the drivers off (0 V commanded)."""
        return self.stop_category in (law.STOP_OFF, law.STOP_CONTROLLED) and \
            bool(self.state[law.POWER_OFF])

    @property
    def stopping_angle(self) -> FloatArray | None:
        """Per joint, the largest angle moved since a latched emergency stop (rad).

        Final once :attr:`stop_complete`; ``None`` without an emergency stop.
        """
        if self.stop_category not in (law.STOP_OFF, law.STOP_CONTROLLED):
            return None
        return self.state[law.STOP_ANGLE:law.STOP_ANGLE + 3].copy()

    @property
    def stop_complete(self) -> bool:
        """Whether the leg is at rest after an emergency stop with the drivers off."""
        return self.stopping_angle is not None and bool(self.state[law.STOPPED])

    @property
    def heat(self) -> FloatArray:
        """The I2t heat of each winding (1 = its continuous limit; 0 without currents)."""
        return self.state[law.HEAT:law.HEAT + 3].copy()

    @property
    def interaction_torque(self) -> FloatArray:
        """The leg's estimated torque on each joint: residual and passive moments (N m)."""
        return self.state[law.INTERACTION_TORQUE:law.INTERACTION_TORQUE + 3].copy()

    @property
    def residual_torque(self) -> FloatArray:
        """The momentum observer's torque on each joint beyond the model (N m; with currents)."""
        return self.state[law.RESIDUAL:law.RESIDUAL + 3].copy()

    @property
    def completed(self) -> bool:
        """Whether the last exercise ran to its end."""
        return bool(self.state[law.COMPLETED])

    @property
    def rejected(self) -> int:
        """Measurements rejected for a non-finite value."""
        return int(self.state[law.REJECTED])

    @property
    def events(self) -> list[SafetyEvent]:
        """Every safety violation so far, at its onset."""
        return events_from_table(self.events_table, int(self.state[law.N_EVENTS]))

    @property
    def fault(self) -> SafetyEvent | None:
        """The violation that latched the fault, or ``None``."""
        if self.mode != 'fault':
            return None
        s = self.state
        return _event(s[law.FAULT_TIME], s[law.FAULT_KIND], s[law.FAULT_JOINT],
                      s[law.FAULT_VALUE])

    def fault_text(self) -> str:
        """Describe the latched fault in one line ('' if none)."""
        fault = self.fault
        if fault is None:
            return ''
        if fault.kind == 'protective_stop':
            return f'protective_stop (category 2, holding) at t = {fault.time:.3f} s'
        if fault.kind != 'emergency_stop':
            return f'{fault.kind} on {fault.joint}: {fault.value:.4g} at t = {fault.time:.3f} s'
        text = f'emergency_stop (category {int(fault.value)}) at t = {fault.time:.3f} s'
        if self.drivers_off:
            text += '; drivers off'
        angle = self.stopping_angle
        if self.stop_complete and angle is not None:
            text += '; at rest, stopping angle ' + ', '.join(
                f'{joint} {math.degrees(a):.2f}' for joint, a in zip(JOINT_NAMES, angle,
                                                                     strict=True)) + ' deg'
        return text


def _event(time: float, kind: float, joint: float, value: float) -> SafetyEvent:
    j = int(joint)
    return SafetyEvent(time=float(time), kind=law.KIND_NAMES[int(kind)],
                       joint='all' if j == law.ALL_JOINTS else JOINT_NAMES[j],
                       value=float(value) if math.isfinite(value) else math.inf)


def events_from_table(table: FloatArray, count: int) -> list[SafetyEvent]:
    """Return the first ``count`` rows of an event table as events."""
    return [_event(*row) for row in table[:count]]
