"""The twin runtime driven by a fake clock, without ROS: pacing, watchdog, run states, faults.

Every expected number is derived from the clock the test sets (integer nanoseconds) and
from a bare :class:`Simulator` stepped by hand, never from the runtime itself.
"""

from __future__ import annotations

import numpy as np
import pytest

from llrr_sim.model.params import from_flat
from llrr_sim.model.simulator import Simulator
from llrr_sim.twin.commands import Verdict
from llrr_sim.twin.config import build_config
from llrr_sim.twin.runtime import MAX_WAIT_NS, TICK_BUDGET_NS, RunState, TwinRuntime

MS = 1_000_000
STEP = 0.0005
STEP_NS = 500_000
PER_PUBLISH = 20  # 100 Hz at 0.5 ms


class FakeClock:
    """Integer nanoseconds the test sets; ``cost_ns`` more at every read (a slow CPU)."""

    def __init__(self, cost_ns: int = 0) -> None:
        self.now = 0
        self.cost_ns = cost_ns

    def __call__(self) -> int:
        now = self.now
        self.now += self.cost_ns
        return now


def twin(clock: FakeClock, **values: object) -> TwinRuntime:
    settings = {'integration_step': STEP, 'publish_rate': 100.0, 'command_timeout': 0.3}
    return TwinRuntime(build_config({**settings, **values}), clock)


def sample_steps(outputs) -> list[int]:
    return [round(o.sample.time / STEP) for o in outputs]


def test_real_time_factor_one_follows_the_clock_and_publishes_every_grid_point():
    clock = FakeClock()
    runtime = twin(clock)
    clock.now = 7 * MS  # construction to first tick does not count
    assert runtime.tick() == []
    rng = np.random.default_rng(3)
    published = []
    while clock.now < 7 * MS + 3000 * MS:
        clock.now += int(rng.uniform(0.1, 25.0) * MS)
        published += runtime.tick()
    elapsed = clock.now - 7 * MS
    assert runtime.steps == elapsed // STEP_NS  # no drift over 3 s of irregular ticks
    assert sample_steps(published) == list(range(PER_PUBLISH, runtime.steps + 1, PER_PUBLISH))


def drive(runtime: TwinRuntime, clock: FakeClock, until_ns: int, wake_every_ns: int = 0
          ) -> list[tuple[int, list]]:
    """Run ``runtime`` as the plant node does: tick when ``wait_ns()`` is 0, else sleep that
    long, or only ``wake_every_ns`` when an input would wake it earlier. Return each tick's
    clock time and outputs."""
    ticks: list[tuple[int, list]] = []
    while clock.now < until_ns:
        wait = runtime.wait_ns()
        if wait == 0:
            ticks.append((clock.now, runtime.tick()))
            assert len(ticks) < 10**5, 'ticks due over and over: the driver would spin'
        else:
            clock.now += min(wait, wake_every_ns or wait)
    return ticks


@pytest.mark.parametrize(('factor', 'wake_every_ns'), [(1.0, 0), (0.5, 0), (1.0, 3 * MS + 1)])
def test_a_driver_sleeping_as_told_ticks_once_per_sample_exactly_when_it_is_due(
        factor, wake_every_ns):
    clock = FakeClock()
    runtime = twin(clock, real_time_factor=factor)
    ticks = drive(runtime, clock, 3000 * MS, wake_every_ns)
    first, *paced = ticks
    assert first == (0, [])  # the clock starts at the first tick
    period = round(PER_PUBLISH * STEP_NS / factor)  # clock ns per sample
    # One tick per sample, none idle, each at the very nanosecond its sample is owed.
    assert [t for t, _ in paced] == [k * period for k in range(1, len(paced) + 1)]
    assert [len(outputs) for _, outputs in paced] == [1] * len(paced)
    assert sample_steps(o for _, outputs in paced for o in outputs) == list(
        range(PER_PUBLISH, runtime.steps + 1, PER_PUBLISH))
    assert runtime.steps == round(paced[-1][0] * factor) // STEP_NS  # no drift


def test_after_a_stall_the_driver_catches_up_at_once_and_then_paces_again():
    clock = FakeClock()
    runtime = twin(clock)
    drive(runtime, clock, 100 * MS)  # the last tick at 90 ms; the 100 ms sample is due
    clock.now += 405 * MS  # the process was not scheduled for 405 ms
    ticks = drive(runtime, clock, 600 * MS)
    catch_up = ticks[0][1]
    assert ticks[0][0] == 505 * MS  # every missed sample (100 ... 500 ms) at once, in order
    assert [o.sample.time for o in catch_up] == pytest.approx(np.arange(0.1, 0.501, 0.01))
    assert [t for t, _ in ticks[1:]] == list(range(510 * MS, 600 * MS, 10 * MS))
    assert runtime.steps == 590 * MS // STEP_NS  # paced again, no step lost


def test_the_driver_waits_a_publish_period_paused_none_stepping_and_at_most_the_cap():
    clock = FakeClock()
    runtime = twin(clock, publish_rate=1.0, step_count=3)  # a sample per simulated second
    runtime.tick()
    assert runtime.wait_ns() == MAX_WAIT_NS  # the watchdog is looked at meanwhile
    runtime.pause()
    assert runtime.wait_ns() == 0  # nothing published yet: the paused sample is due
    runtime.tick()
    assert runtime.wait_ns() == MAX_WAIT_NS  # due again in 1 s, capped
    runtime.step()
    assert runtime.wait_ns() == 0
    (last,) = runtime.tick()
    assert runtime.steps == 3 and last.sample.time == 3 * STEP
    assert runtime.state is RunState.PAUSED and runtime.wait_ns() == MAX_WAIT_NS


def test_real_time_factor_zero_runs_as_fast_as_the_tick_budget_allows():
    clock = FakeClock(cost_ns=MS // 2)  # every chunk of integration costs 0.5 ms
    runtime = twin(clock, real_time_factor=0.0)
    runtime.tick()
    start, before = clock.now, runtime.steps
    outputs = runtime.tick()
    spent = clock.now - start
    assert spent <= TICK_BUDGET_NS + 2 * clock.cost_ns  # the budget stops it
    # One chunk per clock read: many times more simulated time than clock time.
    assert (runtime.steps - before) * STEP_NS > 5 * spent
    assert sample_steps(outputs) == list(range(before + PER_PUBLISH, runtime.steps + 1,
                                               PER_PUBLISH))


def test_catch_up_after_a_stall_takes_the_missed_steps_with_the_same_size():
    clock = FakeClock()
    runtime = twin(clock)
    runtime.tick()
    clock.now += 10 * MS
    runtime.tick()
    clock.cost_ns = MS  # the CPU is slow now: each chunk of 20 steps costs 1 ms
    clock.now += 400 * MS  # a stall: 800 steps owed
    before = runtime.steps
    first = runtime.tick()
    # The 10 ms budget cuts the catch-up: the clock is read after each chunk and passes
    # the deadline at the 11th read.
    assert runtime.steps - before == (TICK_BUDGET_NS // MS + 1) * PER_PUBLISH
    clock.cost_ns = 0
    clock.now += 10 * MS
    rest = runtime.tick()
    assert runtime.steps == clock.now // STEP_NS  # the whole backlog in the next tick
    steps = sample_steps(first + rest)
    assert steps == list(range(before + PER_PUBLISH, runtime.steps + 1, PER_PUBLISH)), 'gaps'


def test_watchdog_zeroes_each_joint_on_its_own_within_the_timeout_plus_one_tick():
    clock = FakeClock()
    runtime = twin(clock)
    runtime.tick()
    assert runtime.receive(0, 5.0) is Verdict.ACCEPTED  # hip: fed every 100 ms
    assert runtime.receive(1, -3.0) is Verdict.ACCEPTED  # knee: once, at t = 0
    knee_sent = clock.now
    commands = []
    for _ in range(60):  # 600 ms in 10 ms ticks
        clock.now += 10 * MS
        if clock.now % (100 * MS) == 0:
            runtime.receive(0, 5.0)
        commands += [(clock.now, o.command.copy()) for o in runtime.tick()]
    hip = [c[0] for _, c in commands]
    assert hip == [5.0] * len(commands), 'the fed hip must stay commanded'
    knee_on = [t for t, c in commands if c[1] == -3.0]
    knee_off = [t for t, c in commands if c[1] == 0.0]
    assert max(knee_on) <= knee_sent + 300 * MS  # held for the whole timeout
    assert min(knee_off) <= knee_sent + 300 * MS + 10 * MS  # zero within one more tick
    assert max(knee_on) < min(knee_off)
    report = runtime.report()
    np.testing.assert_array_equal(report.timed_out, [False, True, True])
    # The knee's -3 V was cut (a fault: warned once); the ankle never had a voltage to cut.
    np.testing.assert_array_equal(report.cut, [False, True, False])
    np.testing.assert_array_equal(report.newly_cut, [False, True, False])
    np.testing.assert_array_equal(runtime.report().newly_cut, [False, False, False])


def test_a_held_zero_volts_past_the_timeout_is_not_a_fault():
    """``llrr pub`` ends with 0 V: when that times out, nothing was cut (no warning)."""
    clock = FakeClock()
    runtime = twin(clock)
    runtime.tick()
    runtime.receive(0, 10.0)  # the pulse ...
    runtime.receive(1, 4.0)
    clock.now += 100 * MS
    runtime.receive(0, 0.0)  # ... ended with 0 V on the hip; the knee left at 4 V
    clock.now += 400 * MS  # past the 300 ms timeout of both
    runtime.tick()
    report = runtime.report()
    np.testing.assert_array_equal(report.timed_out, [True, True, True])
    np.testing.assert_array_equal(report.cut, [False, True, False])
    np.testing.assert_array_equal(report.newly_cut, [False, True, False])


def test_non_finite_command_is_rejected_counted_and_the_last_one_held():
    clock = FakeClock()
    runtime = twin(clock, command_timeout=0.0)
    runtime.receive(0, 2.0)
    assert runtime.receive(0, float('nan')) is Verdict.REJECTED
    assert runtime.receive(0, 1e9) is Verdict.OVER_SUPPLY
    runtime.tick()
    clock.now += 10 * MS
    (output,) = runtime.tick()
    assert output.command[0] == 1e9 and output.sample.voltage[0] == 24.0
    report = runtime.report()
    assert output.sample.saturated[0] and report.rejected == 1
    # the window's flags, each from its own row of the samples (none is at a hard stop yet)
    assert report.saturated.tolist() == [True, False, False] and not report.at_limit.any()


def test_a_combined_command_sets_all_three_joints_for_the_same_step_and_feeds_each_watchdog():
    clock = FakeClock()
    runtime = twin(clock)
    runtime.tick()
    for joint, volts in enumerate((1.0, 2.0, 3.0)):
        runtime.receive(joint, volts)
    clock.now += 10 * MS
    runtime.tick()
    clock.now += 3 * MS  # between two samples
    assert runtime.receive_all([4.0, -3.0, 30.0]) is Verdict.OVER_SUPPLY
    fed = clock.now
    outputs = []
    while clock.now < fed + 400 * MS:
        clock.now += 10 * MS
        outputs += [(clock.now, o) for o in runtime.tick()]
    reference = Simulator(from_flat({}), STEP)
    reference.advance([1.0, 2.0, 3.0], PER_PUBLISH)
    reference.advance([4.0, -3.0, 30.0], PER_PUBLISH)
    first = outputs[0][1]
    np.testing.assert_array_equal(first.sample.position, reference.sample().position)
    np.testing.assert_array_equal(first.sample.voltage, [4.0, -3.0, 24.0])
    held = [t for t, o in outputs if list(o.command) == [4.0, -3.0, 30.0]]
    zeroed = [t for t, o in outputs if not o.command.any()]
    assert held and zeroed and max(held) < min(zeroed), 'one watchdog time for all three'
    assert fed + 300 * MS - 10 * MS < min(zeroed) <= fed + 300 * MS + 10 * MS
    assert runtime.report().rejected == 0


@pytest.mark.parametrize('bad', [[5.0, 6.0], [5.0, float('nan'), 6.0], [1.0, 2.0, 3.0, 4.0],
                                 [float('inf')] * 3])
def test_a_combined_command_of_the_wrong_length_or_not_finite_changes_nothing(bad):
    clock = FakeClock()
    runtime = twin(clock)
    runtime.tick()
    runtime.receive(0, 2.0)
    runtime.receive(1, -1.0)
    clock.now += 200 * MS
    assert runtime.receive_all(bad) is Verdict.REJECTED
    clock.now += 50 * MS
    (*_, last) = runtime.tick()
    np.testing.assert_array_equal(last.command, [2.0, -1.0, 0.0])  # the held values kept
    clock.now += 100 * MS  # 350 ms after the hip and knee commands: timed out, not fed
    (*_, last) = runtime.tick()
    np.testing.assert_array_equal(last.command, [0.0, 0.0, 0.0])
    report = runtime.report()
    np.testing.assert_array_equal(report.timed_out, [True, True, True])
    assert report.rejected == 1


def test_pause_step_resume():
    clock = FakeClock()
    runtime = twin(clock, step_count=7)
    runtime.tick()
    assert not runtime.step().accepted  # running: refused
    assert runtime.state is RunState.RUNNING
    clock.now += 50 * MS
    runtime.tick()
    assert runtime.pause().accepted and runtime.state is RunState.PAUSED
    frozen = runtime.steps
    repeats = []
    for _ in range(10):
        clock.now += 5 * MS
        repeats += runtime.tick()
    assert runtime.steps == frozen
    assert len(repeats) == 5 and {o.sample.time for o in repeats} == {frozen * STEP}
    assert runtime.step().accepted and runtime.state is RunState.STEPPING
    clock.now += 1 * MS
    (last,) = runtime.tick()
    assert runtime.steps == frozen + 7 and last.sample.time == (frozen + 7) * STEP
    assert runtime.state is RunState.PAUSED
    clock.now += 1000 * MS  # a long pause is not caught up after resume
    assert runtime.resume().accepted and runtime.state is RunState.RUNNING
    clock.now += 30 * MS
    runtime.tick()
    assert runtime.steps == frozen + 7 + 60


def test_a_non_finite_state_faults_until_reset():
    clock = FakeClock()
    runtime = twin(clock)
    runtime.tick()
    degenerate = {f'{j}.{k}': v for j in ('hip', 'knee', 'ankle')
                  for k, v in (('mass', 1e-300), ('rotor_inertia', 0.0),
                               ('static_friction', 0.0), ('coulomb_friction', 0.0))}
    healthy = runtime.config
    runtime.configure(build_config({**degenerate, 'integration_step': STEP,
                                    'limits_enabled': False}))
    runtime.receive(0, 24.0)
    clock.now += 20 * MS
    assert runtime.tick() == []  # the non-finite sample is not published
    assert runtime.state is RunState.FAULTED and 'not finite' in runtime.fault
    for request in (runtime.resume, runtime.step):
        answer = request()
        assert not answer.accepted and 'call reset' in answer.message
    clock.now += 20 * MS
    assert runtime.tick() == [] and runtime.report().state is RunState.FAULTED
    runtime.configure(healthy)
    answer = runtime.reset()
    assert answer.accepted and runtime.state is RunState.RUNNING and runtime.fault == ''
    assert [o.sample.time for o in answer.outputs] == [0.0]
    clock.now += 10 * MS
    assert sample_steps(runtime.tick()) == [PER_PUBLISH]


@pytest.mark.parametrize('change', [{'hip.mass': 2.0}, {'ankle.mass': 1.0}])
def test_a_change_applies_from_the_next_step_keeping_the_state(change):
    """step, configure, step: bit-equal to Simulator.set_params on the same sequence."""
    clock = FakeClock()
    runtime = twin(clock, start_paused=True, step_count=300, command_timeout=0.0)
    runtime.receive(0, 10.0)
    runtime.receive(2, -6.0)
    runtime.step()
    runtime.tick()
    runtime.configure(build_config({'integration_step': STEP, 'publish_rate': 100.0,
                                    'start_paused': True, 'step_count': 300,
                                    'command_timeout': 0.0, **change}))
    runtime.step()
    (*_, last) = runtime.tick()
    reference = Simulator(from_flat({}), STEP)
    reference.advance([10.0, 0.0, -6.0], 300)
    reference.set_params(from_flat(change))
    reference.advance([10.0, 0.0, -6.0], 300)
    expected = reference.sample()
    for field in ('position', 'velocity', 'current', 'effort'):
        np.testing.assert_array_equal(getattr(last.sample, field), getattr(expected, field))
    unchanged = Simulator(from_flat({}), STEP)
    unchanged.advance([10.0, 0.0, -6.0], 600)
    assert np.abs(unchanged.sample().position - expected.position).max() > 1e-6, \
        'the change must be visible in the state'


def test_telemetry_carries_the_patients_passive_and_external_torque_per_joint():
    from pathlib import Path

    from llrr_msgs_py.conversions import TELEMETRY_FIELDS, telemetry, telemetry_rows
    from llrr_sim.model.simulator import passive_torque
    from llrr_sim.paramfile import load_params_files

    config = Path(__file__).resolve().parents[1] / 'config'
    values = load_params_files([config / 'llrr.yaml', config / 'patient_median.yaml'])
    clock = FakeClock()
    runtime = TwinRuntime(build_config(values), clock)
    runtime.push(1, 2.5)  # a hand on the knee
    for joint, volts in enumerate((4.0, -3.0, 2.0)):
        runtime.receive(joint, volts)
    outputs = []
    while len(outputs) < 5:
        clock.now += 10 * MS
        outputs += runtime.tick()
    for output in outputs:
        rows = output.telemetry_rows()
        assert set(rows) == set(TELEMETRY_FIELDS)
        back = telemetry_rows(telemetry(rows))  # through the contract's message
        sample = output.sample
        expected = passive_torque(runtime.params, sample.position, sample.velocity)
        assert np.abs(expected).max() > 0.1  # the patient's moments, not the empty robot's 0
        np.testing.assert_allclose(back['passive_torque'], expected, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(back['external_torque'], (0.0, 2.5, 0.0))


def test_a_parameter_change_packs_the_model_once_from_validation_to_simulator(monkeypatch):
    from llrr_sim.model import simulator

    calls = []
    real_pack = simulator.pack
    monkeypatch.setattr(simulator, 'pack', lambda params: calls.append(params) or
                        real_pack(params))
    clock = FakeClock()
    runtime = twin(clock)
    assert len(calls) == 1  # build_config checked it; the runtime's simulator took its tables
    heavier = build_config({'integration_step': STEP, 'hip.mass': 5.0})
    runtime.configure(heavier)
    assert len(calls) == 2 and calls[-1] is heavier.plant
    clock.now += 10 * MS
    runtime.tick()
    assert len(calls) == 2  # stepping packs nothing (the state is as set_params would keep
    # it: test_a_change_applies_from_the_next_step_keeping_the_state)
    with pytest.raises(ValueError, match='packed for a 0.0005 s step'):
        Simulator(heavier.packed, 0.001)
