"""Safety monitor and configuration: refusals, stale states on a fake clock, NaN input."""

import math

import numpy as np
import pytest

from llrr_sim.control.config import ControlConfig, ExerciseConfig, SafetyConfig, from_flat
from llrr_sim.control.controller import Controller, steps_per_period
from llrr_sim.control.safety import CHECK_RATE, MotionRefused
from llrr_sim.control.trajectory import cpm_motion, sample
from llrr_sim.model.errors import ParameterError
from llrr_sim.model.params import JOINT_NAMES, PlantParams

PLANT = PlantParams()
SEATED = np.radians([-60.0, -60.0, 90.0])
ZERO = np.zeros(3)


def controller(**exercise):
    config = ControlConfig(exercise=ExerciseConfig(**exercise)) if exercise else ControlConfig()
    ctl = Controller(PLANT, config)
    ctl.step(0.0, SEATED, ZERO)
    return ctl


def test_exercise_leaving_the_soft_range_is_refused_with_joint_and_angle():
    # Knee hard stop +5 deg, rom_margin 5 deg: soft limit 0 deg; 2 deg of hyperextension.
    ctl = controller(end_posture=(-1.0, math.radians(2.0), 1.5))
    with pytest.raises(MotionRefused, match=r'knee at 2\.0 deg is outside the soft range'):
        ctl.start_exercise(0.0)
    assert ctl.mode == 'holding'


def test_exercise_beyond_the_motors_is_refused():
    # Horizontal thigh, straight leg: the hip needs about 28 N m of the 30.4 N m at stall
    # (Kg Km U / R on 24 V); with 10 % kept for the feedback, that is too much.
    stall = 19 * 0.08 * 24.0 / 1.2
    assert stall == pytest.approx(30.4)
    ctl = controller(start_posture=(-0.5, -0.5, 1.5), end_posture=(0.0, 0.0, 1.5))
    with pytest.raises(MotionRefused, match=r'hip would need .* beyond 21\.60 V'):
        ctl.start_exercise(0.0)
    # The same exercise on a 36 V supply is accepted.
    strong = Controller(PlantParams(supply_voltage=36.0), ctl.config)
    strong.step(0.0, SEATED, ZERO)
    strong.start_exercise(0.0)
    assert strong.mode == 'tracking'


def test_exercise_faster_than_the_safety_speed_is_refused():
    ctl = controller(max_speed=3.5)
    with pytest.raises(MotionRefused, match='exceeds safety.max_speed'):
        ctl.start_exercise(0.0)


def fast_plan(joint, speed):
    """A CPM plan from SEATED in which only ``joint`` moves (0.3 rad), peaking at ``speed``."""
    end = SEATED.copy()
    end[joint] -= 0.3
    return cpm_motion(SEATED, ExerciseConfig(start_posture=tuple(SEATED), end_posture=tuple(end),
                                             repetitions=1, max_speed=speed))


@pytest.mark.parametrize('joint', range(3))
def test_a_plan_too_fast_is_refused_whichever_joint_is_the_fastest(joint):
    ctl = controller()
    limit = ctl.config.safety.max_speed
    # Sampled at CHECK_RATE: the peak found is a little below 3.6 rad/s.
    refusal = rf'^{JOINT_NAMES[joint]} would move at 3\.5\d\d rad/s, above safety\.max_speed 3 '
    with pytest.raises(MotionRefused, match=refusal):
        ctl.follow(0.0, fast_plan(joint, 1.2 * limit))
    assert ctl.mode == 'holding'


@pytest.mark.parametrize('joint', range(3))
def test_a_plan_whose_sampled_peak_is_exactly_the_limit_is_accepted(joint):
    # The limit set to the largest speed the check finds on the plan (its own samples, at
    # CHECK_RATE): at the limit is allowed, only above it is refused.
    motion = fast_plan(joint, 1.0)
    times = np.linspace(0.0, motion.duration, max(2, math.ceil(motion.duration * CHECK_RATE)))
    speeds = np.array([np.abs(sample(motion.segments, t)[1]) for t in times])
    peak = float(speeds.max())
    assert int(np.argmax(speeds.max(axis=0))) == joint and peak > 0.99
    ctl = Controller(PLANT, ControlConfig(safety=SafetyConfig(max_speed=peak)))
    ctl.step(0.0, SEATED, ZERO)
    ctl.follow(0.0, motion)
    assert ctl.mode == 'tracking'


def test_an_exercise_at_exactly_the_speed_limit_is_accepted():
    # The CPM moves peak at exercise.max_speed: here the safety limit itself.
    speed = ExerciseConfig().max_speed
    ctl = Controller(PLANT, ControlConfig(safety=SafetyConfig(max_speed=speed)))
    ctl.step(0.0, SEATED, ZERO)
    ctl.start_exercise(0.0)
    assert ctl.mode == 'tracking'


@pytest.mark.parametrize('joint', range(3))
def test_the_running_speed_check_watches_each_joint_and_allows_exactly_the_limit(joint):
    # Holding, with the check of motion while none is commanded (hold_speed) out of the way.
    ctl = Controller(PLANT, ControlConfig(safety=SafetyConfig(hold_speed=100.0)))
    ctl.step(0.0, SEATED, ZERO)
    limit = ctl.config.safety.max_speed
    velocity = ZERO.copy()
    velocity[joint] = -limit
    ctl.step(0.001, SEATED, velocity)
    assert ctl.mode == 'holding' and ctl.events == []
    velocity[joint] = -1.01 * limit
    ctl.step(0.002, SEATED, velocity)
    fault = ctl.fault
    assert (fault.kind, fault.joint, fault.value) == ('speed', JOINT_NAMES[joint], -1.01 * limit)


def test_stale_joint_states_latch_a_fault_within_timeout_plus_one_period():
    ctl = controller()
    config = ctl.config
    period, timeout = config.controller.control_period, config.safety.sensor_timeout
    ctl.start_exercise(0.0)
    last_stamp = 0.3
    now = 0.0
    while now < last_stamp:  # fresh states every period
        ctl.step(now, SEATED, ZERO)
        now += period
    while ctl.mode != 'fault' and now < 1.0:  # the plant paused: the stamp stays
        ctl.step(now, SEATED, ZERO, stamp=last_stamp)
        now += period
    fault = ctl.fault
    assert fault is not None and fault.kind == 'stale_state' and fault.joint == 'all'
    assert last_stamp + timeout < fault.time <= last_stamp + timeout + period + 1e-9
    assert fault.value == pytest.approx(fault.time - last_stamp)
    # Without fresh states the fault hold is gravity compensation alone (no feedback).
    volts = ctl.step(now, SEATED, ZERO, stamp=last_stamp)
    assert np.all(np.abs(volts) < 24.0)
    with pytest.raises(MotionRefused, match='still present: stale_state'):
        ctl.reset_fault()
    ctl.step(now + period, SEATED, ZERO)
    ctl.reset_fault()
    assert ctl.mode == 'holding'


@pytest.mark.parametrize('field', ['position', 'velocity', 'current'])
def test_non_finite_measurement_is_rejected_and_never_reaches_the_motors(field):
    ctl = controller()
    ctl.start_exercise(0.0)
    good = ctl.step(0.001, SEATED, ZERO, ZERO)
    values = {'position': SEATED.copy(), 'velocity': ZERO.copy(), 'current': ZERO.copy()}
    values[field][1] = math.nan
    volts = ctl.step(0.002, values['position'], values['velocity'], values['current'])
    assert ctl.rejected == 1
    assert np.all(np.isfinite(volts)) and np.allclose(volts, good, atol=0.5)
    assert np.all(np.isfinite(ctl.position))
    # Only NaN from now on: stale within the timeout.
    now = 0.002
    while ctl.mode != 'fault':
        now += 0.001
        ctl.step(now, values['position'], values['velocity'], values['current'])
    assert ctl.fault.kind == 'stale_state'
    assert now <= 0.001 + ctl.config.safety.sensor_timeout + 0.001 + 1e-9


def test_first_measurement_non_finite_gives_no_output():
    ctl = Controller(PLANT, ControlConfig())
    volts = ctl.step(0.0, [math.nan, 0.0, 0.0], ZERO)
    assert ctl.mode == 'waiting' and np.all(volts == 0.0)
    with pytest.raises(MotionRefused, match='no joint states'):
        ctl.start_exercise(0.0)


@pytest.mark.parametrize(('name', 'value', 'rule'), [
    ('exercise.max_speed', math.nan, 'must be finite'),
    ('exercise.start_posture', [0.0, math.nan, 1.5], 'must be finite'),
    ('exercise.repetitions', 0, 'must be an integer >= 1'),
    ('exercise.repetitions', 2.5, 'must be an integer'),
    ('controller.kp', [1.0, 2.0], 'list of 3 numbers'),
    ('controller.kd', [1.0, -2.0, 0.0], 'must be >= 0'),
    ('controller.feedforward', 'yes', 'one of none, model, computed_torque'),
    ('safety.sensor_timeout', 0.0, 'must be > 0'),
    ('safety.motor_margin', 1.0, r'within \[0, 1\)'),
    ('safety.max_current', math.inf, 'must be finite'),
])
def test_configuration_rejects_bad_values(name, value, rule):
    with pytest.raises(ParameterError, match=rule):
        from_flat({name: value})


def test_control_period_must_be_a_whole_number_of_integration_steps():
    assert steps_per_period(1000.0, 0.0005) == 2
    assert steps_per_period(500.0, 0.001) == 2
    with pytest.raises(ParameterError, match='whole multiple'):
        steps_per_period(1500.0, 0.0005)
    with pytest.raises(ParameterError, match='whole multiple'):
        steps_per_period(4000.0, 0.0005)
