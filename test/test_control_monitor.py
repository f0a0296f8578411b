"""The monitor's stops and hazard rules (docs/safety.md), the controller against the model.

The controller is stepped against a :class:`~llrr_sim.model.simulator.Simulator` one
control period at a time (as the node steps it against the twin), so a test can cut the
power, freeze a reading or push the leg between two periods. Expected numbers come from
the simulated leg (positions, applied torques) or from the rule's own equation solved by
hand, not from the controller's read-outs.
"""

import math
from pathlib import Path

import numpy as np
import pytest

from llrr_sim import loader
from llrr_sim.control import law
from llrr_sim.control.controller import Controller
from llrr_sim.control.safety import MotionRefused
from llrr_sim.model.hybrid import passive_series
from llrr_sim.model.lagrange import gravity_vector
from llrr_sim.model.packing import pack
from llrr_sim.model.simulator import Simulator
from llrr_sim.schema import ParameterError

ROOT = Path(__file__).resolve().parents[1]
KNEE = 1
PERIOD = 1e-3


def setup(*overrides, example='cpm_knee', patient=None):
    files = [ROOT / 'config/llrr.yaml', ROOT / f'config/{example}.yaml']
    s = loader.load(files + ([ROOT / f'config/{patient}.yaml'] if patient else []),
                    [loader.parse_assignment(o) for o in overrides])
    plant = s.plant.params
    return plant, Controller(plant, s.control), Simulator(plant, s.plant.integration_step)


class Loop:
    """The controller and the leg, one control period per :meth:`run` step."""

    def __init__(self, *overrides, example='cpm_knee', patient=None):
        self.plant, self.controller, self.sim = setup(*overrides, example=example,
                                                      patient=patient)
        self.steps = round(PERIOD / self.sim.integration_step)
        self.time, self.position, self.velocity, self.voltage = [], [], [], []
        self.powered = True          # False: the motors get 0 V whatever is commanded
        self.torque = np.zeros(3)    # external joint torque on the leg
        self.frozen = None           # a joint whose position reading stays at its last value
        self.offset = np.zeros(3)    # added to the position readings
        self.lost = False            # True: no state arrives, the controller has the last one
        self.late = 0                # periods each command takes to reach the motors
        self._reading = None
        self._last = None
        self._sent = []

    def run(self, seconds):
        for _ in range(round(seconds / PERIOD)):
            s = self.sim.sample()
            reading = s.position + self.offset
            if self.frozen is not None and self._reading is not None:
                reading[self.frozen] = self._reading[self.frozen]
            if not self.lost or self._last is None:
                self._reading, self._last = reading, (s.velocity, s.current, s.time)
            velocity, current, stamp = self._last
            u = self.controller.step(s.time, self._reading, velocity, current, stamp)
            self.time.append(s.time)
            self.position.append(s.position.copy())
            self.velocity.append(s.velocity.copy())
            self.voltage.append(u.copy())
            self._sent.append(u.copy())
            applied = self._sent.pop(0) if len(self._sent) > self.late else np.zeros(3)
            self.sim.advance(applied if self.powered else np.zeros(3), self.steps, self.torque)
        return self

    @property
    def now(self):
        return self.sim.sample().time

    def since(self, t):
        k = np.searchsorted(np.array(self.time), t - 1e-9)
        return np.array(self.position[k:]), np.array(self.voltage[k:])


# Emergency and protective stops --------------------------------------------------------

def test_emergency_stop_category_0_cuts_the_drivers_at_once_and_measures_the_stop():
    loop = Loop('safety.emergency_stop_category=0').run(0.3)
    c = loop.controller
    onset = loop.now
    c.emergency_stop(onset)
    loop.run(0.2)
    assert c.mode == 'fault' and c.fault.kind == 'emergency_stop' and c.stop_category == 0
    _, volts = loop.since(onset)
    assert np.all(volts == 0.0)        # from the first period on: drivers off
    with pytest.raises(MotionRefused, match='not at rest'):
        c.reset_fault()                # the leg (no brake) is still falling
    for _ in range(100):
        if c.stop_complete:
            break
        loop.run(0.1)
    assert c.stop_complete and c.drivers_off
    positions, _ = loop.since(onset)
    moved = np.max(np.abs(positions - positions[0]), axis=0)
    assert moved[KNEE] > math.radians(5.0)   # without a brake the leg drops
    np.testing.assert_allclose(c.stopping_angle, moved, atol=1e-9)
    assert 'stopping angle' in c.fault_text()


def test_emergency_stop_category_1_stops_under_power_then_takes_the_drivers_off():
    loop = Loop('safety.emergency_stop_category=1', 'controller.stop_time=0.5').run(0.3)
    c = loop.controller
    onset = loop.now
    c.emergency_stop(onset)
    loop.run(0.6)
    _, volts = loop.since(onset)
    # Held under power first (the leg at rest, REST_TIME), then off, within stop_time.
    powered = np.any(volts != 0.0, axis=1)
    off = int(np.argmin(powered))
    assert np.all(powered[:off]) and not np.any(powered[off:])
    assert law.REST_TIME - 2 * PERIOD <= off * PERIOD <= 0.5 + PERIOD
    assert c.drivers_off and c.stop_category == 1


def test_emergency_stop_is_latched_needs_release_reset_and_a_start():
    loop = Loop('safety.emergency_stop_category=0').run(0.2)
    c = loop.controller
    c.emergency_stop(loop.now, engaged=True)
    c.protective_stop(loop.now)  # a later stop does not undo the emergency stop
    assert c.fault.kind == 'emergency_stop'
    for _ in range(100):
        if c.stop_complete:
            break
        loop.run(0.1)
    with pytest.raises(MotionRefused, match='engaged'):
        c.reset_fault()
    c.release_emergency_stop()
    assert c.mode == 'fault'     # released, still latched
    loop.run(0.1)
    c.reset_fault()
    assert c.mode == 'holding' and not c.drivers_off
    rest = c.position
    loop.run(0.5)
    # No restart by itself: after the reset the leg is held where it is, nothing moves.
    assert c.mode == 'holding'
    assert np.max(np.abs(np.array(loop.position[-500:]) - rest)) < math.radians(0.5)


def test_protective_stop_holds_the_leg_under_power():
    loop = Loop().run(0.2)
    c = loop.controller
    c.start_exercise(loop.now)
    loop.run(3.0)              # moving
    onset = loop.now
    c.protective_stop(onset)
    loop.run(2.0)
    assert c.fault.kind == 'protective_stop' and c.stop_category == 2 and not c.drivers_off
    positions, volts = loop.since(onset)
    assert np.all(np.any(volts != 0.0, axis=1))
    # Held, not dropped: within 1 deg of where the stop found the leg.
    assert np.max(np.abs(positions - positions[0])) < math.radians(1.0)
    c.reset_fault()            # a request, not a lasting violation
    assert c.mode == 'holding'




# Hazard rules ----------------------------------------------------------------------------

#: The unexpected-torque rule out of the way, for the interaction cap's tests.
NO_RESIDUAL_RULE = ('safety.max_unexpected_torque=[1000.0, 1000.0, 1000.0]',)


def test_interaction_torque_beyond_the_cap_is_a_fault_and_its_estimate_is_the_push():
    loop = Loop('safety.max_interaction_torque=[30.0, 8.0, 10.0]', *NO_RESIDUAL_RULE).run(0.5)
    loop.torque = np.array([0.0, 6.0, 0.0])   # below the cap: no fault
    loop.run(0.5)
    assert loop.controller.mode == 'holding'
    np.testing.assert_allclose(loop.controller.interaction_torque[KNEE], 6.0, atol=1.0)
    onset = loop.now
    loop.torque = np.array([0.0, 12.0, 0.0])
    loop.run(0.3)
    fault = loop.controller.fault
    assert fault is not None and (fault.kind, fault.joint) == ('interaction_torque', 'knee')
    assert onset < fault.time <= onset + 0.1
    assert 8.0 < fault.value < 12.0 + 1.0


def test_the_momentum_observer_follows_a_known_torque_on_the_accelerating_leg():
    # The small patient's knee 1 s into its first movement (speeding up, its passive
    # moments acting), pushed with a known 5 N m from one period on. Before the push the
    # estimate is zero (the model is the plant; a quasi-static one misses M qdd); then it
    # is the push low-passed at K: 1 - exp(-K t) of it (the implicit step's 1 - (1 + K
    # dt)^-n lies within 0.1 N m of that), the other joints unmoved by it (the coupling
    # through M is the model's). The joints that stick (hip, ankle) read their friction's reaction,
    # which no model knows: within their static friction.
    loop = _movement_start().run(1.0)
    c = loop.controller
    assert c.mode == 'tracking' and abs(loop.sim.sample().velocity[KNEE]) > 0.2
    sticking = [j.static_friction for j in loop.plant.joints]
    assert abs(c.residual_torque[KNEE]) < 0.02
    assert np.all(np.abs(c.residual_torque) <= sticking)
    push, gain = 5.0, c.config.safety.interaction_observer_gain
    loop.torque = np.array([0.0, push, 0.0])
    seen = []
    for _ in range(100):
        loop.run(PERIOD)
        seen.append(c.residual_torque.copy())
    seen = np.array(seen)
    t = PERIOD * np.arange(100)   # the torque acts from the first period's measurement on
    np.testing.assert_allclose(seen[:, KNEE], push * (1.0 - np.exp(-gain * t)), atol=0.1)
    assert abs(seen[-1, KNEE] - push) < 0.02
    assert np.all(np.abs(seen[-1]) <= np.array(sticking) + [0.0, push, 0.0])
    assert c.mode == 'tracking' and not c.events


def test_a_torque_beyond_the_model_is_an_unexpected_torque_fault_as_the_observer_sees_it():
    # The moving knee pushed below the limit (6 N m) is no fault; pushed with 8 N m, the
    # residual 8 (1 - exp(-K t)) passes 6 at t = ln(4) / K (13.9 ms at K = 100/s), give or
    # take the implicit step's lag (a period) and the measurement's period.
    loop = _movement_start().run(1.0)
    c = loop.controller
    limit = c.config.safety.max_unexpected_torque[KNEE]
    loop.torque = np.array([0.0, 0.7 * limit, 0.0])
    loop.run(0.2)
    assert c.mode == 'tracking' and not c.events
    loop.torque = np.zeros(3)
    loop.run(0.1)
    push, onset = 8.0, loop.now
    loop.torque = np.array([0.0, push, 0.0])
    loop.run(0.1)
    fault = c.fault
    assert fault is not None and (fault.kind, fault.joint) == ('unexpected_torque', 'knee')
    expected = math.log(push / (push - limit)) / c.config.safety.interaction_observer_gain
    assert expected - PERIOD <= fault.time - onset <= expected + 2 * PERIOD
    assert limit < fault.value < limit + 0.5


def test_a_torque_hovering_at_its_cap_is_one_event_not_one_per_crossing():
    loop = Loop('safety.max_interaction_torque=[30.0, 8.0, 10.0]', *NO_RESIDUAL_RULE).run(0.5)
    # The push alternates above the cap (9.5 N m) and below it, but above 0.8 of it (7.4
    # N m: the estimate stays within the static friction of 0.9 N m of it, over 6.4).
    for _ in range(5):
        loop.torque = np.array([0.0, 9.5, 0.0])
        loop.run(0.1)
        loop.torque = np.array([0.0, 7.4, 0.0])
        loop.run(0.1)
    events = [e for e in loop.controller.events if e.kind == 'interaction_torque']
    assert [e.joint for e in events] == ['knee']
    loop.torque = np.zeros(3)   # well below: over, and a new push is a new event
    loop.run(0.1)
    loop.torque = np.array([0.0, 9.5, 0.0])
    loop.run(0.1)
    assert sum(e.kind == 'interaction_torque' for e in loop.controller.events) == 2


def test_a_frozen_position_reading_while_the_motor_turns_is_a_fault_within_100_ms():
    loop = Loop().run(0.2)
    c = loop.controller
    c.start_exercise(loop.now)
    loop.run(1.2)             # mid-way to the start posture: the knee at about 30 deg/s
    onset = loop.now
    loop.frozen = KNEE
    loop.run(0.3)
    fault = c.fault
    assert fault is not None and (fault.kind, fault.joint) == ('frozen_sensor', 'knee')
    assert onset < fault.time <= onset + 0.1


def test_still_joint_with_its_current_at_rest_is_not_frozen():
    loop = Loop().run(2.0)   # holding: the readings are constant where the joints stick
    assert loop.controller.mode == 'holding' and not loop.controller.events


def _movement_start():
    # The small patient's knee CPM as the fault campaign's first onset finds it: 4.5 s after
    # the start, the knee begins to move from -90 towards -15 deg.
    loop = Loop(patient='patient_small').run(PERIOD)
    loop.controller.start_exercise(loop.now)
    return loop.run(4.5)


def _moved_since(loop, t):
    # Per joint, the largest angle the (true) leg moved from where it was at t.
    positions, _ = loop.since(t)
    return np.max(np.abs(positions - positions[0]), axis=0)


def test_the_hold_carries_the_patients_passive_moments():
    # The small patient's knee at the start of its first movement, strapped in at -88 deg:
    # its passive moment there (the model's) is over 5 N m, more than a degree of the hold's
    # spring (tau_p / kp). A protective stop holds it with that moment compensated, so the
    # knee moves a small part of that degree.
    loop = _movement_start()
    c, onset = loop.controller, loop.now
    state = np.concatenate([loop.sim.sample().position, np.zeros(6)])
    joints, table = pack(loop.plant)
    passive = passive_series(state[None, :], joints, table)[0]
    spring = c.config.controller.kp[KNEE]
    assert abs(passive[KNEE]) / spring > math.radians(1.0)
    c.protective_stop(onset)
    loop.run(1.5)
    assert c.fault.kind == 'protective_stop'
    assert _moved_since(loop, onset)[KNEE] < 0.25 * abs(passive[KNEE]) / spring


def test_after_a_frozen_knee_reading_the_hold_holds_on_the_motors_dead_reckoning():
    loop = _movement_start().run(0.3)   # the knee speeding up
    c, onset = loop.controller, loop.now
    loop.frozen = KNEE
    loop.run(2.0)
    fault = c.fault
    assert fault is not None and (fault.kind, fault.joint) == ('frozen_sensor', 'knee')
    assert onset < fault.time <= onset + 0.1
    # The knee is held where its motor says it is (the reading stays where it froze):
    # neither joint moves more than 5 deg (the campaign's drop bar) from the detection on.
    moved = _moved_since(loop, fault.time)
    assert np.all(moved < math.radians(5.0)), np.degrees(moved)
    true_knee = loop.sim.sample().position[KNEE]
    assert abs(c.state[law.ESTIMATE + KNEE] - true_knee) < math.radians(0.5)


def test_after_lost_states_the_blind_hold_keeps_the_torque_that_held_the_leg():
    loop = _movement_start()
    c, onset = loop.controller, loop.now
    loop.lost = True
    loop.run(2.0)
    fault = c.fault
    assert fault is not None and fault.kind == 'stale_state'
    assert fault.time <= onset + c.config.safety.sensor_timeout + 2 * PERIOD
    moved = _moved_since(loop, fault.time)
    assert np.all(moved < math.radians(5.0)), np.degrees(moved)


def test_a_position_step_no_joint_can_make_is_an_implausible_position_at_once():
    loop = _movement_start().run(1.0)   # the knee at about 20 deg/s
    c, onset = loop.controller, loop.now
    loop.offset = np.array([0.0, 0.1, 0.0])
    loop.run(1.0)
    fault = c.fault
    assert fault is not None and (fault.kind, fault.joint) == ('implausible_position', 'knee')
    assert fault.time == pytest.approx(onset, abs=1e-9)
    # Held on the motor's dead reckoning from the reading before the step (tracking on the
    # reading would move the knee 5.7 deg off its path): it stops where it is, and the hip
    # takes the knee's stop within 2 deg.
    moved = _moved_since(loop, fault.time)
    assert moved[KNEE] < math.radians(0.5) and np.all(moved < math.radians(2.0))
    true_knee = loop.sim.sample().position[KNEE]
    assert abs(c.state[law.ESTIMATE + KNEE] - true_knee) < math.radians(0.5)


def test_the_largest_acceleration_is_the_torques_in_bounds_on_the_rotor():
    plant, c, _ = setup()
    knee = plant.joints[KNEE]
    # Table 2: Kg Km 30 A at the knee, the shank (3.1 kg at 0.24 m) and foot (0.25 kg at
    # 0.48 + 0.165 m) stretched out, the 30 N m interaction cap; on Kg^2 Im.
    torque = 19.0 * 0.08 * 30.0 + 9.81 * (3.1 * 0.24 + 0.25 * 0.645) + 30.0
    expected = torque / (19.0 ** 2 * 2.5e-5)
    assert knee.mass == 3.1 and knee.rotor_inertia == 2.5e-5
    assert c.settings[law.MAX_ACCELERATION + KNEE] == pytest.approx(expected, rel=1e-9)


def test_power_lost_is_detected_and_when_it_returns_the_leg_is_held_where_it_is():
    loop = Loop().run(0.3)
    c = loop.controller
    onset = loop.now
    loop.powered = False      # the drivers' output at 0 V: the leg sinks (no brake)
    loop.run(1.0)
    fault = c.fault
    assert fault is not None and fault.kind == 'implausible_current'
    assert onset < fault.time <= onset + 0.1
    back = loop.now
    loop.powered = True
    loop.run(1.0)
    positions, _ = loop.since(back)
    # Power back: no motion (no pull back to where the leg was before the loss).
    assert np.max(np.abs(positions - positions[0])) < math.radians(0.5)
    assert c.mode == 'fault'
    c.reset_fault()
    loop.run(0.5)
    assert c.mode == 'holding'
    assert np.max(np.abs(np.array(loop.position[-500:]) - positions[0])) < math.radians(0.5)


def test_a_fault_is_reset_only_after_a_sample_the_current_rules_judged():
    """The node pairs a joint state with the motor currents of its stamp; a period whose
    currents have not come leaves the current rules' flags as they were. After a stale
    stretch (in which no period could be judged) a reset must wait for a judged sample, or it
    clears a fault that the current rules then find present."""
    plant, c, sim = setup('safety.max_current=1e-3')
    steps = round(PERIOD / sim.integration_step)
    paused = sim.sample()
    now = paused.time
    for _ in range(200):       # a paused plant repeats one sample: stale, never judged
        now += PERIOD
        u = c.step(now, paused.position, paused.velocity, paused.current, paused.time)
    assert c.fault is not None and c.fault.kind == 'stale_state'
    late = now - paused.time   # the plant runs again from where it paused

    def fresh(with_current):
        sim.advance(u, steps)
        s = sim.sample()
        return c.step(s.time + late, s.position, s.velocity,
                      s.current if with_current else None, s.time + late)

    u = fresh(with_current=False)
    with pytest.raises(MotionRefused, match='have not come yet'):
        c.reset_fault()
    for _ in range(2):   # a judged period follows one that had its current
        u = fresh(with_current=True)
    assert abs(sim.sample().current[KNEE]) > 1e-3   # holding the knee takes current
    with pytest.raises(MotionRefused, match='fault still present: current'):
        c.reset_fault()


@pytest.mark.parametrize('late', [1, 5, 19])
def test_commands_reaching_the_motors_up_to_command_latency_late_are_no_fault(late):
    # The exercise's start: the voltages change fastest while the knee accelerates from the
    # hold; each one reaches the motors `late` periods (ms) later, within the default 20 ms.
    loop = Loop()
    loop.late = late
    loop.run(0.2)
    loop.controller.start_exercise(loop.now)
    loop.run(1.5)
    assert loop.controller.mode == 'tracking', loop.controller.fault_text()


def test_a_command_later_than_command_latency_is_taken_for_a_driver_fault():
    # Holding with no latency allowed: from the first hold voltage, 5 ms late, the current
    # is not that of the voltage sent, and the rule cannot tell lateness from a driver fault.
    loop = Loop('safety.command_latency=0.0')
    loop.late = 5
    loop.run(0.2)
    assert loop.controller.fault is not None
    assert loop.controller.fault.kind == 'implausible_current'


def test_command_latency_beyond_the_kept_outputs_is_refused():
    with pytest.raises(ParameterError, match='at most 63 control periods'):
        setup('safety.command_latency=0.064')


def test_motion_while_none_is_commanded_is_a_fault_beyond_the_hold_speed():
    plant, c, _ = setup('safety.hold_speed=0.5')
    q = np.array([j.initial_position for j in plant.joints])
    c.step(0.0, q, np.zeros(3))
    c.step(0.001, q, np.array([0.0, 0.5, 0.0]))      # at the limit: allowed
    assert c.mode == 'holding'
    c.step(0.002, q, np.array([0.0, -0.5001, 0.0]))
    assert c.fault is not None and (c.fault.kind, c.fault.joint) == \
        ('motion_without_command', 'knee')


def _heated(time_constant, current, *overrides):
    # Holding with a constant measured current (the other current rules out of the way).
    plant, c, _ = setup(f'safety.winding_time_constant=[{time_constant}, {time_constant}, '
                        f'{time_constant}]', 'safety.rated_current=[10.0, 10.0, 10.0]',
                        'safety.max_current_error=1000.0', 'safety.plausibility_angle=100.0',
                        'safety.max_interaction_torque=[1000.0, 1000.0, 1000.0]',
                        'safety.max_unexpected_torque=[1000.0, 1000.0, 1000.0]', *overrides)
    q = np.array([j.initial_position for j in plant.joints])
    return c, q, np.array([0.0, current, 0.0])


def test_overheating_stops_when_the_i2t_heat_reaches_the_continuous_limit():
    # heat' = ((i / In)^2 - heat) / tau from 0: heat = (i / In)^2 (1 - exp(-t / tau)), 1 at
    # t = -tau ln(1 - (In / i)^2): 0.2877 s for tau = 1 s and i = 2 In.
    c, q, current = _heated(1.0, 20.0)
    expected = -math.log(1.0 - 0.25)
    t = 0.0
    while c.mode != 'fault' and t < 1.0:
        c.step(t, q, np.zeros(3), current)
        t = round(t + PERIOD, 9)
    assert (c.fault.kind, c.fault.joint) == ('overheating', 'knee')
    assert abs(c.fault.time - expected) <= 2 * PERIOD
    assert c.heat[0] == 0.0
    with pytest.raises(MotionRefused, match='overheating'):
        c.reset_fault()       # until it has cooled below safety.thermal_derate


def test_a_hot_winding_derates_the_motion_voltage_down_to_the_gravity_hold():
    c, q, current = _heated(1.0, 0.0)
    c.step(0.0, q, np.zeros(3), current)
    c.start_exercise(0.0)
    supply = c.plant.supply_voltage
    behind = q + np.array([0.0, math.radians(5.0), 0.0])   # kp e = 21.8 N m beyond gravity
    # What holds the leg against gravity there (the literal Lagrange gravity, independent of
    # the controller's).
    joints, _ = pack(c.plant)
    knee = c.plant.joints[KNEE]
    gain = knee.resistance / (knee.gear_ratio * knee.torque_constant)
    hold = abs(gain * gravity_vector(behind, joints, np.array(c.plant.gravity))[KNEE])

    # The reading jumps 5 deg behind at once: no joint can, so open the plausible-position
    # rule (this test is about the derating alone).
    c.settings[law.MAX_ACCELERATION:law.MAX_ACCELERATION + 3] = np.inf

    def knee_volts(heat, t):
        c.state[law.HEAT + KNEE] = heat
        c.state[law.INTEGRAL:law.INTEGRAL + 3] = 0.0
        return abs(c.step(t, behind, np.zeros(3), current)[KNEE])

    free = knee_volts(0.5, 0.001)       # cool: not derated
    assert 0.7 * supply < free < supply
    # The period first cools the winding (no current) by heat dt / tau (tau = 1 s), then
    # derates linearly from thermal_derate 0.8 (the whole supply) to 1 (none).
    heat = 0.9 * (1.0 - PERIOD)
    assert hold < 0.5 * supply
    assert knee_volts(0.9, 0.002) == pytest.approx((1.0 - heat) / 0.2 * supply)
    # At the limit: what holds the leg, never less.
    assert knee_volts(0.999, 0.003) == pytest.approx(hold)
