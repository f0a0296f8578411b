"""Faults in the twin: parsing, each kind against a derived expectation, offline and live."""

import dataclasses
import json
import math
import shlex
from pathlib import Path

import numpy as np
import pytest

from llrr_sim import loader
from llrr_sim.control.batch import ExerciseCase, run_batch
from llrr_sim.control.closed_loop import run_exercise, spasm
from llrr_sim.control.trajectory import sample
from llrr_sim.exercise import cli
from llrr_sim.faults import kernels
from llrr_sim.faults.spec import (
    KINDS,
    FaultError,
    fault_table,
    load_faults,
    parse_entry,
    parse_fault,
    parse_faults,
)
from llrr_sim.model import hybrid, sampling
from llrr_sim.model.packing import COULOMB, STATIC, pack
from llrr_sim.model.simulator import Simulator
from llrr_sim.twin.config import build_config
from llrr_sim.twin.runtime import TwinRuntime

ROOT = Path(__file__).resolve().parents[1]
HIP, KNEE, ANKLE = 0, 1, 2


def settings(*overrides, example='cpm_knee'):
    return loader.load([ROOT / 'config/llrr.yaml', ROOT / f'config/{example}.yaml'],
                       [('exercise.repetitions', 1), *overrides])


def run(*faults, duration=None, overrides=(), disturbance=None):
    s = settings(*overrides)
    return s, run_exercise(s.plant.params, s.control, s.plant.integration_step, disturbance,
                           duration=duration, faults=[parse_fault(f) for f in faults])


def row_at(result, t):
    return int(np.argmin(np.abs(result.time - t)))


# -- parsing ------------------------------------------------------------------------------
@pytest.mark.parametrize('raw, message', [
    ({'kind': 'clonnus', 'joint': 'knee', 'onset': 1}, 'did you mean clonus'),
    ({'kind': 'clonus', 'joint': 'elbow', 'onset': 1, 'amplitude': 2},
     "unknown joint 'elbow'"),
    ({'kind': 'clonus', 'joint': 'knee', 'onset': 1}, 'amplitude: required'),
    ({'kind': 'clonus', 'joint': 'knee', 'onset': 1, 'amplitude': 'x'},
     "amplitude: needs a finite number, got 'x'"),
    ({'kind': 'command_drop', 'joint': 'all', 'onset': 0, 'probability': 1.5},
     'outside [0, 1]'),
    ({'kind': 'supply_sag', 'joint': 'hip', 'onset': 0, 'voltage': 5},
     'acts on every joint'),
    ({'kind': 'obstruction', 'joint': 'all', 'onset': 0, 'angle': 0, 'stiffness': 1},
     'unknown joint'),
    ({'kind': 'encoder_offset', 'joint': 'hip', 'onset': 2, 'end': 1, 'offset': 0.1},
     'must be after the onset'),
    ({'kind': 'encoder_offset', 'joint': 'hip', 'onset': 0, 'offset': 0.1, 'offest': 1},
     'offest: not a parameter'),
    ({'kind': 'power_loss', 'onset': 0, 'brake': [1, 2]}, 'give one number or 3'),
    ({'kind': 'states_lost'}, 'onset: required'),
])
def test_a_bad_fault_is_one_line_naming_the_key(raw, message):
    with pytest.raises(FaultError) as error:
        parse_faults([raw])
    assert message in str(error.value) and '\n' not in str(error.value)
    assert str(error.value).startswith('faults[0]')


def test_a_fault_file_and_an_entry_read_the_same_fault(tmp_path):
    path = tmp_path / 'faults.yaml'
    path.write_text('faults:\n  - {kind: power_loss, onset: 1.5, brake: 40}\n'
                    '  - {kind: clonus, joint: knee, onset: 2, end: 5, amplitude: 4}\n')
    loss, clonus = load_faults(path)
    assert loss == parse_entry('power_loss,onset=1.5,brake=40')
    assert loss.values == (40.0, 40.0, 40.0) and loss.joint == kernels.ALL_JOINTS
    assert clonus.values == (4.0, 6.0) and clonus.end == 5.0 and clonus.joint == KNEE
    assert parse_fault(clonus.describe()) == clonus
    (tmp_path / 'bad.yaml').write_text('- {kind: clonus, joint: knee, onset: -1}\n')
    with pytest.raises(FaultError, match=r'bad.yaml: faults\[0\] \(clonus\).onset: must be >= 0'):
        load_faults(tmp_path / 'bad.yaml')


def test_every_kind_has_a_kernel_number_in_order():
    assert len(KINDS) == kernels.N_KINDS
    assert KINDS[kernels.VOLUNTARY_PUSH].name == 'voluntary_push'
    assert KINDS[kernels.POWER_LOSS].name == 'power_loss'
    assert max(len(kind.values) + 2 * any(v.per_joint for v in kind.values)
               for kind in KINDS) <= kernels.N_VALUES


# -- no faults, and faults that never act ---------------------------------------------------
def test_a_fault_that_never_acts_changes_no_bit_of_the_run():
    s, plain = run()
    _, idle = run({'kind': 'voluntary_push', 'joint': 'knee', 'onset': 1e6, 'torque': 5.0})
    for name in ('position', 'velocity', 'current', 'voltage', 'reference'):
        np.testing.assert_array_equal(getattr(idle, name), getattr(plain, name), err_msg=name)


def test_a_fault_acts_from_the_first_period_it_changes_anything():
    # The run without faults, or with one that never becomes active: no first action.
    assert math.isnan(run()[1].fault_acted)
    assert math.isnan(run({'kind': 'voluntary_push', 'joint': 'knee', 'onset': 1e6,
                           'torque': 5.0})[1].fault_acted)
    # An offset changes the reading at its onset; a clonus, A sin(2 pi f (t - onset)), is
    # 0 N m in the onset's period and pushes from the next (1 ms at 1 kHz).
    s, offset = run({'kind': 'encoder_offset', 'joint': 'knee', 'onset': 1.0, 'offset': 0.01})
    assert offset.fault_acted == pytest.approx(1.0, abs=1e-9)
    period = 1.0 / s.control.controller.control_rate
    _, clonus = run({'kind': 'clonus', 'joint': 'knee', 'onset': 0.5, 'amplitude': 4.0,
                     'frequency': 6.0}, duration=2.0)
    assert clonus.fault_acted == pytest.approx(0.5 + period, abs=1e-9)
    # A spastic catch resists only above its threshold speed: from the first period that
    # starts with the knee faster (the log's rows are the periods' starts).
    _, catch = run({'kind': 'spastic_catch', 'joint': 'knee', 'onset': 0.0, 'threshold': 0.3,
                    'gain': 30.0})
    faster = np.abs(catch.velocity[:, KNEE]) > 0.3
    assert faster.any() and catch.fault_acted == catch.time[np.argmax(faster)]


def test_a_voluntary_push_is_the_same_torque_as_a_disturbance():
    push = {'kind': 'voluntary_push', 'joint': 'knee', 'onset': 1.0, 'end': 1.5, 'torque': 6.0}
    _, faulted = run(push)
    _, disturbed = run(disturbance=spasm(KNEE, 6.0, 1.0, 0.5))
    np.testing.assert_allclose(faulted.position, disturbed.position, rtol=0, atol=1e-12)


def test_a_batch_runs_faults_as_single_runs_do():
    s = settings()
    faults = (parse_fault({'kind': 'clonus', 'joint': 'knee', 'onset': 2.0, 'amplitude': 3.0}),)
    cases = [ExerciseCase(s.plant.params, s.control, s.plant.integration_step),
             ExerciseCase(s.plant.params, s.control, s.plant.integration_step, faults=faults)]
    plain, faulted = run_batch(cases)
    alone = run_exercise(s.plant.params, s.control, s.plant.integration_step, faults=faults)
    assert faulted.final_position == tuple(alone.position[-1])
    assert plain.final_position != faulted.final_position


# -- sensors --------------------------------------------------------------------------------
def test_a_frozen_encoder_reads_a_constant_and_the_monitor_sees_the_reference_run_off():
    table = fault_table([parse_fault({'kind': 'encoder_frozen', 'joint': 'knee',
                                      'onset': 1.0})])
    seen = [kernels.sensed(table, t, (0.1, t, 0.3), (1.0, 2.0, 3.0), (0.0, 0.0, 0.0))
            for t in (0.5, 1.0, 1.5, 2.0)]
    assert [s[0][KNEE] for s in seen] == [0.5, 1.0, 1.0, 1.0]
    assert [s[1][KNEE] for s in seen] == [2.0, 0.0, 0.0, 0.0]
    assert all(s[0][HIP] == 0.1 and s[1][ANKLE] == 3.0 for s in seen)
    # In closed loop during the flexion, the controller's error is reference minus the frozen
    # reading: the tracking check would fire when that passes max_tracking_error. The
    # frozen-sensor rule (the motor moves by its back-EMF, the reading does not) is sooner.
    s = settings()
    probe = run_exercise(s.plant.params, s.control, s.plant.integration_step)
    onset = 3.5
    _, frozen = run({'kind': 'encoder_frozen', 'joint': 'knee', 'onset': onset})
    held = frozen.position[row_at(frozen, onset), KNEE]
    limit = s.control.safety.max_tracking_error
    period = 1.0 / s.control.controller.control_rate
    times = np.arange(onset, probe.motion.duration, period)
    error = np.array([sample(probe.motion.segments, t)[0][KNEE] for t in times]) - held
    expected = times[np.argmax(np.abs(error) > limit)]
    assert frozen.fault is not None and frozen.fault.kind == 'frozen_sensor'
    assert frozen.fault.joint == 'knee'
    assert onset < frozen.fault.time <= expected + 1.5 * period


def test_an_offset_jump_moves_the_held_leg_by_minus_the_offset_unseen_and_not_seen():
    s, plain = run(duration=None)
    end = plain.motion.duration + 0.1
    offset = 0.03
    jump = {'kind': 'encoder_offset', 'joint': 'knee', 'onset': end, 'offset': offset}
    # With the plausible-position rule opened (its bound grows with max_current), the
    # controller holds the reading where it was: the leg moves by -offset.
    opened = (('safety.max_current', 1e9),)
    _, shifted = run(jump, duration=end + 3.0, overrides=opened)
    _, reference = run(duration=end + 3.0, overrides=opened)
    assert shifted.fault is None
    drift = shifted.position[-1] - reference.position[-1]
    assert drift[KNEE] == pytest.approx(-offset, abs=0.05 * offset)
    # The other joints feel the knee's new posture only through the coupling.
    assert abs(drift[HIP]) < 0.02 * offset and abs(drift[ANKLE]) < 0.02 * offset
    # With it, the step is an implausible position at once, and the leg stays where it is.
    _, seen = run(jump, duration=end + 3.0)
    assert seen.fault is not None and seen.fault.kind == 'implausible_position'
    assert seen.fault.time == pytest.approx(end, abs=s.control.controller.control_period)
    drift = seen.position[-1] - reference.position[-1]
    assert np.all(np.abs(drift) < 0.05 * offset)


def test_noise_has_its_sigma_and_repeats_with_its_seed():
    def draws(seed):
        table = fault_table([parse_fault({'kind': 'encoder_noise', 'joint': 'hip',
                                          'onset': 0.0, 'sigma': 0.01, 'seed': seed})])
        return np.array([kernels.sensed(table, 0.0, (1.0, 0.0, 0.0), (0.0,) * 3,
                                        (0.0,) * 3)[0][HIP] for _ in range(20000)]) - 1.0

    first = draws(7)
    # 20000 normal draws: the sample sd is within 3 % of sigma, the mean within 4 sd/sqrt(n).
    assert np.std(first) == pytest.approx(0.01, rel=0.03)
    assert abs(np.mean(first)) < 4 * 0.01 / math.sqrt(20000)
    np.testing.assert_array_equal(draws(7), first)
    assert not np.array_equal(draws(8), first)


@pytest.mark.parametrize('kind', ['states_lost', 'sensor_nan'])
def test_states_lost_or_nan_stop_the_exercise_after_the_sensor_timeout(kind):
    onset = 2.0
    fault = {'kind': kind, 'onset': onset}
    if kind == 'sensor_nan':
        fault['joint'] = 'knee'
    s, result = run(fault)
    timeout = s.control.safety.sensor_timeout
    period = 1.0 / s.control.controller.control_rate
    assert result.fault is not None and result.fault.kind == 'stale_state'
    assert result.fault.time == pytest.approx(onset + timeout, abs=1.5 * period)
    assert (result.rejected > 0) == (kind == 'sensor_nan')


def test_a_current_reading_stuck_at_zero():
    table = fault_table([parse_fault({'kind': 'current_zero', 'joint': 'all', 'onset': 1.0})])
    before = kernels.sensed(table, 0.5, (0.0,) * 3, (0.0,) * 3, (1.0, 2.0, 3.0))
    after = kernels.sensed(table, 1.0, (0.0,) * 3, (0.0,) * 3, (1.0, 2.0, 3.0))
    assert before[2] == (1.0, 2.0, 3.0) and after[2] == (0.0, 0.0, 0.0)


# -- actuators and power -------------------------------------------------------------------
def test_an_open_circuit_carries_no_current():
    onset = 2.0
    _, result = run({'kind': 'open_circuit', 'joint': 'knee', 'onset': onset, 'end': 3.0})
    window = (result.time >= onset) & (result.time < 3.0)
    assert np.all(result.current[window, KNEE] == 0.0)
    assert np.all(result.voltage[window, KNEE] == 0.0)
    assert np.any(result.current[result.time > 3.01, KNEE] != 0.0)  # closed again


def test_a_stuck_driver_drives_into_the_stop_at_stall_current():
    s, result = run({'kind': 'driver_stuck', 'joint': 'knee', 'onset': 1.0, 'voltage': 6.0},
                    duration=4.0)
    knee = s.plant.params.knee
    assert np.all(result.voltage[result.time >= 1.0, KNEE] == 6.0)
    assert result.position[-1, KNEE] == knee.position_max
    # At rest on the stop there is no back-EMF: i = U / R.
    assert result.current[-1, KNEE] == pytest.approx(6.0 / knee.resistance, rel=1e-6)


def test_a_supply_sag_clamps_every_driver():
    _, plain = run()
    _, sagged = run({'kind': 'supply_sag', 'onset': 2.0, 'voltage': 1.5})
    assert np.max(np.abs(plain.voltage[plain.time >= 2.0])) > 1.5
    assert np.max(np.abs(sagged.voltage[sagged.time >= 2.0])) <= 1.5


def _open_leg(params):
    """The plant with every motor giving no torque and no back-EMF: what a power loss is."""
    # The parameters must be > 0: 1e-30 gives torques and back-EMF far below rounding.
    joints = [dataclasses.replace(j, torque_constant=1e-30, back_emf_constant=1e-30)
              for j in params.joints]
    return dataclasses.replace(params, hip=joints[0], knee=joints[1], ankle=joints[2])


def test_power_loss_without_a_brake_the_leg_falls_as_the_passive_dynamics_say():
    onset, span = 2.0, 0.4
    s, result = run({'kind': 'power_loss', 'onset': onset}, duration=onset + span)
    k = row_at(result, onset)
    params = s.plant.params
    start = [dataclasses.replace(j, initial_position=float(result.position[k, n]),
                                 initial_velocity=float(result.velocity[k, n]))
             for n, j in enumerate(_open_leg(params).joints)]
    sim = Simulator(dataclasses.replace(_open_leg(params), hip=start[0], knee=start[1],
                                        ankle=start[2]), s.plant.integration_step)
    expected = []
    for _ in range(len(result.time) - k - 1):
        sim.advance([0.0, 0.0, 0.0], 1)
        expected.append(sim.sample().position)
    np.testing.assert_allclose(result.position[k + 1:], expected, rtol=0, atol=1e-9)
    assert result.position[-1, HIP] - result.position[k, HIP] < -math.radians(5.0)


def test_power_loss_with_a_brake_holds_the_leg():
    onset = 2.0
    _, result = run({'kind': 'power_loss', 'onset': onset, 'brake': 40.0}, duration=5.0)
    k = row_at(result, onset)
    drop = np.max(np.abs(result.position[k:] - result.position[k]), axis=0)
    assert np.all(drop < math.radians(5.0))
    assert np.all(result.current[k:] == 0.0)


@pytest.mark.parametrize('brake', [0.0, 40.0])
def test_power_loss_is_one_fault_not_a_frozen_sensor_too(brake):
    # With the drivers off the leg lies still (braked, or on its stops) while the hold
    # voltages sent never reach the motors: the current rule sees the loss, and the
    # frozen-sensor rule must not take the voltages that never arrived for motion.
    _, result = run({'kind': 'power_loss', 'onset': 3.0, 'brake': brake})
    kinds = {event.kind for event in result.events}
    assert 'implausible_current' in kinds and 'frozen_sensor' not in kinds, kinds


def test_a_push_beyond_the_brake_breaks_the_held_hip_away():
    # Held by a 40 N m brake against about 12 N m of gravity, the hip must slip when a push
    # of 80 N m more than doubles what the brake holds (its modes resolved again when the
    # fault torque changes).
    onset = 2.0
    _, held = run({'kind': 'power_loss', 'onset': onset, 'brake': 40.0}, duration=3.5)
    _, pushed = run({'kind': 'power_loss', 'onset': onset, 'brake': 40.0},
                    {'kind': 'voluntary_push', 'joint': 'hip', 'onset': 3.0, 'torque': 80.0},
                    duration=3.5)
    k = row_at(held, 3.0)
    assert abs(held.position[-1, HIP] - held.position[k, HIP]) < math.radians(0.5)
    assert pushed.position[-1, HIP] - pushed.position[k, HIP] > math.radians(5.0)


# -- mechanics -----------------------------------------------------------------------------
def test_a_friction_jump_adds_to_static_and_coulomb_friction_and_can_hold_the_leg():
    s = settings()
    nominal, _ = pack(s.plant.params)
    table = fault_table([parse_fault({'kind': 'friction_jump', 'joint': 'hip', 'onset': 1.0,
                                      'torque': 40.0})])
    out = np.empty_like(nominal)
    kernels.faulted_joints(table, 1.0, nominal, out)
    assert out[HIP, STATIC] == nominal[HIP, STATIC] + 40.0
    assert out[HIP, COULOMB] == nominal[HIP, COULOMB] + 40.0
    np.testing.assert_array_equal(out[1:], nominal[1:])
    # A power loss with the hip's friction 40 N m higher: the hip holds as on a brake.
    onset = 2.0
    _, result = run({'kind': 'power_loss', 'onset': onset},
                    {'kind': 'friction_jump', 'joint': 'hip', 'onset': onset, 'torque': 40.0},
                    duration=4.0)
    k = row_at(result, onset)
    assert np.max(np.abs(result.position[k:, HIP] - result.position[k, HIP])) < math.radians(1)


def test_an_obstruction_stops_the_joint_at_angle_plus_torque_over_stiffness():
    # No gravity, a stuck driver pushing the knee up against a spring: at rest the motor
    # torque Kg Km U / R balances the spring within the static friction band.
    s = settings(('gravity', [0.0, 0.0, 0.0]))
    knee = s.plant.params.knee
    angle, stiffness, volts = -0.6, 2000.0, 8.0
    tau = knee.gear_ratio * knee.torque_constant * volts / knee.resistance
    result = run_exercise(s.plant.params, s.control, s.plant.integration_step, duration=4.0,
                          faults=[parse_fault(f) for f in (
                              {'kind': 'driver_stuck', 'joint': 'knee', 'onset': 1.0,
                               'voltage': volts},
                              {'kind': 'obstruction', 'joint': 'knee', 'onset': 0.0,
                               'angle': angle, 'stiffness': stiffness})])
    assert result.velocity[-1, KNEE] == 0.0
    assert result.position[-1, KNEE] == pytest.approx(angle + tau / stiffness,
                                                      abs=knee.static_friction / stiffness)
    assert tau / stiffness > 2 * knee.static_friction / stiffness  # the band is narrow


# -- communication -------------------------------------------------------------------------
def test_a_delayed_command_arrives_delay_later():
    period, delay = 0.001, 0.02
    table = fault_table([parse_fault({'kind': 'command_delay', 'joint': 'knee', 'onset': 0.0,
                                      'delay': delay})])
    work = np.zeros(kernels.work_size(table, period))
    out = [kernels.actuated(table, work, k * period, (k, float(k), -k), 24.0)
           for k in range(100)]
    lag = round(delay / period)
    # Clamped to the 24 V supply as any voltage; the other joints are not delayed.
    assert [u[KNEE] for u in out] == [0.0] * lag + [min(k, 24.0) for k in range(100 - lag)]
    assert [u[HIP] for u in out] == [min(k, 24.0) for k in range(100)]


def test_dropped_commands_keep_the_last_voltage_with_their_probability():
    table = fault_table([parse_fault({'kind': 'command_drop', 'joint': 'all', 'onset': 0.0,
                                      'probability': 0.3, 'seed': 5})])
    work = np.zeros(kernels.work_size(table, 0.001))
    out = np.array([kernels.actuated(table, work, 0.0, (float(k),) * 3, 1e9)[0]
                    for k in range(1, 10001)])
    dropped = out != np.arange(1, 10001)
    # Each command lost with p = 0.3: the count is binomial, sd sqrt(n p (1 - p)) = 46.
    assert abs(dropped.sum() - 3000) < 4 * 46
    kept = np.maximum.accumulate(np.where(dropped, 0.0, np.arange(1, 10001)))
    np.testing.assert_array_equal(out[dropped], kept[dropped])


# -- patient -------------------------------------------------------------------------------
def test_a_spastic_catch_resists_above_its_threshold_speed():
    table = fault_table([parse_fault({'kind': 'spastic_catch', 'joint': 'knee', 'onset': 0.0,
                                      'threshold': 0.5, 'gain': 20.0})])
    torque = [kernels.fault_torque(table, 1.0, (0.0,) * 3, (0.0, v, 0.0))[KNEE]
              for v in (0.4, 0.8, -0.4, -1.0)]
    assert torque == pytest.approx([0.0, -20.0 * 0.3, 0.0, 20.0 * 0.5])


def test_clonus_oscillates_at_its_frequency():
    frequency, rate = 6.5, 1000.0
    table = fault_table([parse_fault({'kind': 'clonus', 'joint': 'knee', 'onset': 1.0,
                                      'amplitude': 4.0, 'frequency': frequency})])
    times = 1.0 + np.arange(4000) / rate
    torque = np.array([kernels.fault_torque(table, t, (0.0,) * 3, (0.0,) * 3)[KNEE]
                       for t in times])
    spectrum = np.abs(np.fft.rfft(torque))
    assert np.fft.rfftfreq(len(torque), 1 / rate)[np.argmax(spectrum)] == frequency
    assert np.max(torque) == pytest.approx(4.0, rel=1e-3)
    # In closed loop the held knee shakes at that frequency.
    s, result = run({'kind': 'clonus', 'joint': 'knee', 'onset': 0.5, 'amplitude': 4.0,
                     'frequency': frequency}, duration=4.5)
    shake = result.velocity[result.time > 0.5, KNEE]
    freqs = np.fft.rfftfreq(len(shake), 1 / rate)
    power = np.abs(np.fft.rfft(shake - np.mean(shake)))
    band = freqs > 2.0
    assert freqs[band][np.argmax(power[band])] == pytest.approx(frequency, abs=0.3)


def test_a_sustained_resistance_is_dry_friction_and_the_knee_does_not_chatter():
    s = settings()
    nominal, plant = pack(s.plant.params)
    resistance, onset = 15.0, 4.5
    fault = {'kind': 'sustained_resistance', 'joint': 'knee', 'onset': onset,
             'torque': resistance}
    table = fault_table([parse_fault(fault)])
    assert kernels.fault_torque(table, onset, (0.0,) * 3, (0.0, 0.3, 0.0)) == (0.0,) * 3
    faulted = np.empty_like(nominal)
    kernels.faulted_joints(table, onset, nominal, faulted)
    # While the knee slides either way the bearing's torque is the resistance's more,
    # against the motion.
    for mode, speed in ((hybrid.SLIP_POS, 0.3), (hybrid.SLIP_NEG, -0.3)):
        x = np.array([0.0, -0.5, 0.0, 0.0, speed, 0.0, 0.0, 0.0, 0.0])
        modes = np.array([hybrid.STUCK, mode, hybrid.STUCK])
        _, plain_torque = hybrid.accelerations(x, modes, nominal, plant)
        _, faulted_torque = hybrid.accelerations(x, modes, faulted, plant)
        assert faulted_torque[KNEE] - plain_torque[KNEE] == pytest.approx(
            -math.copysign(resistance, speed), abs=1e-9)
    # The campaign's case (the small patient's knee CPM, resisted from the first movement
    # on, to the end of the run): the knee's speed reverses a few times in all, not every
    # period (a resistance ramped over 0.05 rad/s, held for the 1 ms period,
    # flipped it 78 times a second).
    small = loader.load([ROOT / 'config/llrr.yaml', ROOT / 'config/cpm_knee.yaml',
                         ROOT / 'config/patient_small.yaml'], [('exercise.repetitions', 1)])
    result = run_exercise(small.plant.params, small.control, small.plant.integration_step,
                          faults=[parse_fault(fault)])
    after = result.time > onset
    knee = result.velocity[after, KNEE]
    flips = np.count_nonzero(np.sign(knee[1:]) * np.sign(knee[:-1]) < 0)
    assert flips / (result.time[-1] - onset) < 2.0


# -- the live twin -------------------------------------------------------------------------
def _runtime():
    from llrr_sim.paramfile import load_params_files
    now = [0]
    values = load_params_files([ROOT / 'config/llrr.yaml'])
    runtime = TwinRuntime(build_config({**values, 'publish_rate': 100.0, 'start_paused': True,
                                        'command_timeout': 0.0, 'step_count': 10}), lambda: now[0])
    return runtime


def _step(runtime):
    runtime.step()
    return runtime.tick()


def test_the_live_twin_applies_the_same_faults():
    faulted, plain = _runtime(), _runtime()
    for twin in (faulted, plain):
        twin.receive_all([0.0, 3.0, 0.0])
        _step(twin)
    answer = faulted.inject_faults([
        parse_fault({'kind': 'encoder_offset', 'joint': 'hip', 'onset': 0.0, 'offset': 0.25})])
    assert answer.accepted and faulted.faults[0].onset == pytest.approx(plain.time)
    got, want = _step(faulted), _step(plain)
    rows, reference = got[-1].rows, want[-1].rows
    assert rows[sampling.POSITION, HIP] == reference[sampling.POSITION, HIP] + 0.25
    motor = sampling.MOTOR_POSITION
    np.testing.assert_array_equal(rows[motor], reference[motor])
    faulted.inject_faults([parse_fault({'kind': 'open_circuit', 'joint': 'knee', 'onset': 0}),
                           parse_fault({'kind': 'states_lost', 'onset': 0.05})])
    rows, reference = _step(faulted)[-1].rows, _step(plain)[-1].rows
    assert rows[sampling.CURRENT, KNEE] == 0.0 and reference[sampling.CURRENT, KNEE] != 0.0
    for _ in range(6):  # states lost from 50 ms after the injection: nothing published
        got = _step(faulted)
    assert got == []
    faulted.clear_faults()
    assert _step(faulted) and faulted.faults == ()
    assert faulted.tick() == []  # paused, the sample not yet due again


def test_the_live_twin_records_when_its_faults_first_act():
    # A push from 45 ms after the injection acts in the first chunk that starts at or after
    # it: chunks run from publish to publish (10 ms here), so at 50 ms; nothing before.
    twin = _runtime()
    twin.receive_all([0.0, 3.0, 0.0])
    _step(twin)
    start = twin.time
    twin.inject_faults([parse_fault({'kind': 'voluntary_push', 'joint': 'knee',
                                     'onset': 0.045, 'torque': 2.0})])
    while twin.time < start + 0.045:
        _step(twin)
        assert math.isnan(twin.fault_acted)
    _step(twin)
    assert twin.fault_acted == pytest.approx(start + 0.05, abs=1e-9)
    _step(twin)
    assert twin.fault_acted == pytest.approx(start + 0.05, abs=1e-9)  # the first, kept
    twin.clear_faults()
    assert math.isnan(twin.fault_acted)
    # A reading changed is an action too: an offset at once, in the next sample.
    twin.inject_faults([parse_fault({'kind': 'encoder_offset', 'joint': 'hip', 'onset': 0.0,
                                     'offset': 0.1})])
    before = twin.time
    _step(twin)
    assert before <= twin.fault_acted <= twin.time


def test_the_exercise_cli_takes_fault_files_and_entries(tmp_path, capsys):
    path = tmp_path / 'loss.yaml'
    path.write_text('{kind: states_lost, onset: 2.0}\n')
    args = ['--params', str(ROOT / 'config/llrr.yaml'), str(ROOT / 'config/cpm_knee.yaml'),
            '--set', 'exercise.repetitions=1', '--report', str(tmp_path / 'r.json')]
    assert cli.main([*args, '--fault', str(path)]) == cli.EXIT_FAULT
    events = json.loads((tmp_path / 'r.json').read_text())['safety_events']
    assert events[0]['kind'] == 'stale_state'
    assert cli.main([*args, '--fault', 'clonus,joint=kneee,onset=1,amplitude=2']) == 2
    assert "unknown joint 'kneee'" in capsys.readouterr().err


# -- studies -------------------------------------------------------------------------------
def _study(tmp_path, faults=None):
    import yaml

    spec = {'fixed': {'params': [str(ROOT / 'config/llrr.yaml'),
                                 str(ROOT / 'config/cpm_knee.yaml')],
                      'set': {'exercise.repetitions': 1}},
            'varied': {'knee.mass': {'distribution': 'uniform', 'low': 2.9, 'high': 3.1}},
            'sampling': {'method': 'lhs', 'runs': 2, 'seed': 1}, 'chunk_size': 2}
    if faults is not None:
        spec['faults'] = faults
    path = tmp_path / f'study{len(list(tmp_path.iterdir()))}.yaml'
    path.write_text(yaml.safe_dump(spec))
    return path


def test_a_study_injects_its_faults_into_every_run(tmp_path):
    from llrr_sim.trials.engine import run_chunk
    from llrr_sim.trials.spec import SpecError, load_study

    plain = load_study(_study(tmp_path))
    lost = load_study(_study(tmp_path, [{'kind': 'states_lost', 'onset': 2.0}]))
    assert lost.faults == (parse_fault({'kind': 'states_lost', 'onset': 2.0}),)
    assert lost.fingerprint() != plain.fingerprint()
    inputs = lost.inputs(lost.unit_design())
    assert [o.event_kinds[:1] for o in run_chunk(lost, inputs)] == [('stale_state',)] * 2
    assert all(not o.event_kinds for o in run_chunk(plain, inputs))
    # The command that replays a run alone carries the study's faults.
    from llrr_sim.trials.store import replay_command
    words = shlex.split(replay_command(lost, {name: column[0] for name, column in
                                              inputs.items()}))
    assert parse_entry(words[words.index('--fault') + 1]) == lost.faults[0]
    with pytest.raises(SpecError, match=r"faults\[0\] \(clonus\).joint: required") as error:
        load_study(_study(tmp_path, [{'kind': 'clonus', 'onset': 1, 'amplitude': 1}]))
    assert '\n' not in str(error.value)
